//! `weldsight calibrate hand-eye`: `tool_from_camera` from a directory of
//! captures taken at robot poses (FORMATS.md §5), by one of two methods
//! chosen by what the directory holds:
//!
//! - sphere profiles (CSVs with `kind = "sphere"` sidecars): the grinding
//!   paper's sphere method ([`features::calib::hand_eye::sphere_hand_eye`]),
//!   the profiles read in the light plane of the given calibration;
//! - target frames with `robot_pose`: the board's pose in each ambient frame
//!   (corners, then PnP with the given camera) and AX = XB
//!   ([`features::calib::hand_eye::target_hand_eye`]).
//!
//! The input calibration is kept, camera and every other table, with
//! `[tool_from_camera]` set, and written atomically; nothing is written on
//! an error. `--truth` judges the result by the rotation angle (degrees) and
//! the translation distance (mm) from the true transform.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::time::Instant;

use data::calib::{load_calibration, save_calibration};
use data::sim::sphere::{SphereFile, load_sphere_profiles};
use data::target::{Skipped, detect_views, load_target, load_target_frames, named_by_sidecars, target_path};
use features::calib::Pose;
use features::calib::corners::CornerParams;
use features::calib::hand_eye::{
    HandEye, HandEyeParams, MIN_PROFILE_POINTS, PlaneFrame, ProfileFit, SphereProfile, rotation_angle_deg,
    sphere_hand_eye, target_hand_eye,
};
use features::calib::refine::board_pose;
use features::camera::{Calibration, Vec3};
use serde::Serialize;
use serde_json::json;

use crate::calibrate::CalibInputs;
use crate::{InferError, Result};

/// What to calibrate (with the `cli` feature, `calibrate hand-eye`'s arguments too).
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(feature = "cli", derive(clap::Args))]
pub struct HandEyeJob {
    /// Sphere profiles or target frames with robot poses, the sensor's calibration, the target, the truth
    /// (with `tool_from_camera`).
    #[cfg_attr(feature = "cli", command(flatten))]
    pub inputs: CalibInputs,
    /// Calibration to write: the input's, with `[tool_from_camera]`.
    #[cfg_attr(feature = "cli", arg(long))]
    pub out: PathBuf,
    /// The sphere's diameter (mm); default: the sidecars' `sphere_diameter_mm`.
    #[cfg_attr(feature = "cli", arg(long = "sphere-diameter"))]
    pub sphere_diameter_mm: Option<f64>,
    /// The methods' parameters.
    #[cfg_attr(feature = "cli", arg(skip))]
    pub params: HandEyeParams,
}

/// One pose used.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PoseUse {
    /// The profile's or frame's file name.
    pub name: String,
    /// RMS residual of the refinement at this pose (mm).
    pub rms_mm: f64,
    /// Sphere profiles: what the circle fit found.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub profile: Option<ProfileSummary>,
}

/// A sphere profile's circle and side.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ProfileSummary {
    /// Points kept by the circle fit.
    pub points: usize,
    /// The circle's radius (mm).
    pub circle_radius_mm: f64,
    /// The sphere centre's signed distance from the light plane (mm).
    pub offset_mm: f64,
    /// A translation-only move.
    pub translation_only: bool,
}

impl From<&ProfileFit> for ProfileSummary {
    fn from(p: &ProfileFit) -> Self {
        Self {
            points: p.points,
            circle_radius_mm: p.circle_radius_mm,
            offset_mm: p.offset_mm,
            translation_only: p.translation_only,
        }
    }
}

/// The error against a true transform.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct HandEyeError {
    /// Angle of the rotation between the result and the truth (degrees).
    pub rotation_deg: f64,
    /// Distance between the translations (mm).
    pub translation_mm: f64,
    /// The same for the closed form (degrees).
    pub closed_form_rotation_deg: f64,
    /// The same for the closed form (mm).
    pub closed_form_translation_mm: f64,
}

/// The result of [`calibrate_hand_eye_dir`].
#[derive(Debug, Clone, PartialEq)]
pub struct HandEyeReport {
    /// `sphere` or `target`.
    pub method: &'static str,
    /// Where the calibration was written.
    pub out: PathBuf,
    /// The transform and its statistics.
    pub result: HandEye,
    /// Each pose used, in input order.
    pub poses: Vec<PoseUse>,
    /// Captures left out, with why.
    pub skipped: Vec<Skipped>,
    /// Sphere method: the diameter used (mm) and the sphere's centre in the base.
    pub sphere: Option<(f64, Vec3)>,
    /// Against `truth`, when given.
    pub judged: Option<HandEyeError>,
    /// Wall time (s).
    pub total_s: f64,
}

fn views_error(dir: &Path, problem: String) -> InferError {
    InferError::TargetViews { dir: dir.to_path_buf(), problem }
}

fn skipped_text(skipped: &[Skipped]) -> String {
    if skipped.is_empty() {
        return String::new();
    }
    let why: Vec<String> = skipped.iter().map(|s| format!("{}: {}", s.frame, s.why)).collect();
    format!("; skipped {}", why.join("; "))
}

/// The sensor's calibration: `explicit`, else the one `named` by a sidecar.
fn sensor_calibration(job: &HandEyeJob, named: Option<PathBuf>) -> Result<Calibration> {
    let path = job.inputs.calib.clone().or(named).ok_or_else(|| {
        views_error(
            &job.inputs.dir,
            "no sensor calibration: pass --calib (the camera, and for sphere profiles its light plane) or name \
             one in the sidecars' `calibration`"
                .into(),
        )
    })?;
    Ok(load_calibration(&path)?)
}

struct Solved {
    method: &'static str,
    result: HandEye,
    poses: Vec<PoseUse>,
    skipped: Vec<Skipped>,
    sphere: Option<(f64, Vec3)>,
}

fn sphere_method(job: &HandEyeJob, files: &[SphereFile], calibration: &Calibration) -> Result<Solved> {
    let diameter = match job.sphere_diameter_mm {
        Some(d) => d,
        None => files.iter().find_map(|f| f.sidecar.sphere_diameter_mm).ok_or_else(|| {
            views_error(&job.inputs.dir, "the sphere's diameter is not known: pass --sphere-diameter MM".into())
        })?,
    };
    if !(diameter > 0.0 && diameter.is_finite()) {
        return Err(views_error(
            &job.inputs.dir,
            format!("--sphere-diameter is {diameter}; expected a diameter > 0 mm"),
        ));
    }
    let plane = calibration
        .main_plane()
        .map_err(|e| views_error(&job.inputs.dir, format!("sphere profiles are read in the light plane: {e}")))?;
    let frame = PlaneFrame::of(plane)?;
    let mut skipped = Vec::new();
    let mut profiles = Vec::new();
    for f in files {
        if f.points.len() < MIN_PROFILE_POINTS {
            skipped.push(Skipped {
                frame: f.name(),
                why: format!("{} points on the profile, expected at least {MIN_PROFILE_POINTS}", f.points.len()),
            });
            continue;
        }
        profiles.push(SphereProfile {
            name: f.name(),
            points: f.points.clone(),
            base_from_tool: Pose::from_rigid(&f.sidecar.robot_pose),
        });
    }
    let r = sphere_hand_eye(&profiles, &frame, 0.5 * diameter, &job.params)
        .map_err(|e| views_error(&job.inputs.dir, format!("{e}{}", skipped_text(&skipped))))?;
    let poses = r
        .profiles
        .iter()
        .zip(&r.hand_eye.pose_rms_mm)
        .map(|(p, rms)| PoseUse { name: p.name.clone(), rms_mm: *rms, profile: Some(p.into()) })
        .collect();
    Ok(Solved { method: "sphere", result: r.hand_eye, poses, skipped, sphere: Some((diameter, r.centre_base_mm)) })
}

fn target_method(job: &HandEyeJob) -> Result<(Solved, Calibration)> {
    let frames = load_target_frames(&job.inputs.dir).map_err(|e| {
        views_error(
            &job.inputs.dir,
            format!("neither sphere profiles (CSV with `kind = \"sphere\"` sidecars) nor target frames: {e}"),
        )
    })?;
    let (_, board) = load_target(&target_path(&job.inputs.dir, &frames, job.inputs.target.as_deref()))?;
    let calibration = sensor_calibration(job, named_by_sidecars(&frames, |s| s.calibration.as_deref()))?;
    let found = detect_views(&frames, &board, &CornerParams::default());
    let mut skipped = found.skipped.clone();
    let (mut names, mut robot, mut camera_from_target) = (Vec::new(), Vec::new(), Vec::new());
    for (view, frame) in found.views.iter().zip(&found.frames) {
        let Some(rp) = &frame.sidecar.robot_pose else {
            skipped.push(Skipped { frame: frame.name(), why: "no `robot_pose` in its sidecar".into() });
            continue;
        };
        if let Err(e) = rp.validate("robot_pose") {
            skipped.push(Skipped { frame: frame.name(), why: e.to_string() });
            continue;
        }
        match board_pose(&board, &calibration.camera, view) {
            Ok(p) => {
                names.push(frame.name());
                robot.push(Pose::from_rigid(rp));
                camera_from_target.push(p);
            }
            Err(e) => skipped.push(Skipped { frame: frame.name(), why: format!("no board pose: {e}") }),
        }
    }
    let result = target_hand_eye(&robot, &camera_from_target, &board.object_points(), &job.params)
        .map_err(|e| views_error(&job.inputs.dir, format!("{e}{}", skipped_text(&skipped))))?;
    let poses = names
        .into_iter()
        .zip(&result.pose_rms_mm)
        .map(|(name, rms)| PoseUse { name, rms_mm: *rms, profile: None })
        .collect();
    Ok((Solved { method: "target", result, poses, skipped, sphere: None }, calibration))
}

/// Calibrates `tool_from_camera` (see the module doc) and writes the
/// calibration to `job.out`.
pub fn calibrate_hand_eye_dir(job: &HandEyeJob) -> Result<HandEyeReport> {
    let start = Instant::now();
    job.params.validate()?;
    let files = load_sphere_profiles(&job.inputs.dir)?;
    let (solved, mut calibration) = if files.is_empty() {
        target_method(job)?
    } else {
        let named = files.iter().find_map(|f| {
            let name = f.sidecar.calibration.as_deref()?;
            Some(f.profile.parent().map_or_else(|| PathBuf::from(name), |d| d.join(name)))
        });
        let calibration = sensor_calibration(job, named)?;
        (sphere_method(job, &files, &calibration)?, calibration)
    };
    let judged = match &job.inputs.truth {
        Some(path) => {
            let truth = load_calibration(path)?;
            let t = truth.tool_from_camera.as_ref().ok_or_else(|| {
                InferError::Calibration(format!(
                    "{}: the truth has no `tool_from_camera` to judge the hand-eye result by",
                    path.display()
                ))
            })?;
            let t = Pose::from_rigid(t);
            let err = |p: &Pose| (rotation_angle_deg(&p.rotation, &t.rotation), (p.translation - t.translation).norm());
            let (r, d) = err(&solved.result.tool_from_camera);
            let (rc, dc) = err(&solved.result.closed_form);
            Some(HandEyeError {
                rotation_deg: r,
                translation_mm: d,
                closed_form_rotation_deg: rc,
                closed_form_translation_mm: dc,
            })
        }
        None => None,
    };
    calibration.tool_from_camera = Some(solved.result.tool_from_camera.to_rigid());
    save_calibration(&calibration, &job.out)?;
    Ok(HandEyeReport {
        method: solved.method,
        out: job.out.clone(),
        result: solved.result,
        poses: solved.poses,
        skipped: solved.skipped,
        sphere: solved.sphere,
        judged,
        total_s: start.elapsed().as_secs_f64(),
    })
}

fn pose_json(p: &Pose) -> serde_json::Value {
    let r = p.to_rigid();
    json!({ "rotation": r.rotation, "translation_mm": r.translation_mm })
}

impl HandEyeReport {
    /// The summary object of `--format json`.
    pub fn json(&self) -> serde_json::Value {
        let r = &self.result;
        json!({
            "method": self.method,
            "out": self.out.display().to_string(),
            "tool_from_camera": pose_json(&r.tool_from_camera),
            "closed_form": pose_json(&r.closed_form),
            "poses": self.poses,
            "skipped": self.skipped,
            "rms_mm": r.rms_mm,
            "rotation_std_deg": r.rotation_std_deg,
            "translation_std_mm": r.translation_std_mm,
            "iterations": r.iterations,
            "sphere_diameter_mm": self.sphere.map(|s| s.0),
            "sphere_centre_base_mm": self.sphere.map(|s| [s.1.x, s.1.y, s.1.z]),
            "judged": self.judged,
            "total_s": self.total_s,
        })
    }

    /// The table `calibrate hand-eye` prints.
    pub fn table(&self) -> String {
        let mut s = String::new();
        let r = &self.result;
        match self.sphere {
            Some((d, c)) => {
                let _ = writeln!(
                    s,
                    "sphere method: {} profiles, sphere {d} mm at [{:.3}, {:.3}, {:.3}] mm in the base",
                    self.poses.len(),
                    c.x,
                    c.y,
                    c.z
                );
                let _ = writeln!(
                    s,
                    "{:<20} {:>6} {:>10} {:>10} {:>11} {:>8}",
                    "profile", "points", "radius_mm", "offset_mm", "translation", "rms_mm"
                );
            }
            None => {
                let _ = writeln!(s, "target method (AX = XB): {} frames with robot poses", self.poses.len());
                let _ = writeln!(s, "{:<28} {:>8}", "frame", "rms_mm");
            }
        }
        for p in &self.poses {
            match &p.profile {
                Some(f) => {
                    let _ = writeln!(
                        s,
                        "{:<20} {:>6} {:>10.4} {:>10.4} {:>11} {:>8.4}",
                        p.name,
                        f.points,
                        f.circle_radius_mm,
                        f.offset_mm,
                        if f.translation_only { "yes" } else { "no" },
                        p.rms_mm
                    );
                }
                None => {
                    let _ = writeln!(s, "{:<28} {:>8.4}", p.name, p.rms_mm);
                }
            }
        }
        for k in &self.skipped {
            let _ = writeln!(s, "skipped {}: {}", k.frame, k.why);
        }
        let t = r.tool_from_camera.to_rigid();
        let _ = writeln!(s, "tool_from_camera: rotation {:?}, translation {:?} mm", t.rotation, t.translation_mm);
        let _ = writeln!(
            s,
            "refined from the closed form by {:.4}° and {:.4} mm; residual rms {:.4} mm ({} iterations)",
            rotation_angle_deg(&r.closed_form.rotation, &r.tool_from_camera.rotation),
            (r.closed_form.translation - r.tool_from_camera.translation).norm(),
            r.rms_mm,
            r.iterations
        );
        if let (Some(a), Some(b)) = (r.rotation_std_deg, r.translation_std_mm) {
            let _ = writeln!(s, "uncertainty (jackknife over poses, 1 sigma): rotation {a:.4}°, translation {b:.4} mm");
        }
        if let Some(j) = &self.judged {
            let _ = writeln!(
                s,
                "against the truth: rotation {:.4}°, translation {:.4} mm (closed form {:.4}°, {:.4} mm)",
                j.rotation_deg, j.translation_mm, j.closed_form_rotation_deg, j.closed_form_translation_mm
            );
        }
        let _ = writeln!(s, "wrote {} ({:.2} s)", self.out.display(), self.total_s);
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use data::sim::sphere::{SENSOR_CALIB_FILE, SphereRequest, simulate_sphere};
    use data::sim::target::TRUTH_FILE;

    type TestResult = std::result::Result<(), Box<dyn std::error::Error>>;

    fn temp(tag: &str) -> std::io::Result<PathBuf> {
        let dir = std::env::temp_dir().join(format!("weldsight-hand-eye-{tag}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir)?;
        Ok(dir)
    }

    fn job(dir: &Path) -> HandEyeJob {
        HandEyeJob {
            inputs: CalibInputs { truth: Some(dir.join(TRUTH_FILE)), ..CalibInputs::new(dir) },
            out: dir.join("out.toml"),
            sphere_diameter_mm: None,
            params: HandEyeParams::default(),
        }
    }

    /// The sphere set's sidecars name the sensor's calibration and the
    /// diameter; the result is within the bound and the rest of the
    /// calibration is kept.
    #[test]
    fn a_simulated_sphere_set_calibrates_and_keeps_the_sensor() -> TestResult {
        let dir = temp("sphere")?;
        simulate_sphere(&SphereRequest { count: 16, seed: 61, shift: 0, out: dir.clone() })?;
        let report = calibrate_hand_eye_dir(&job(&dir))?;
        eprintln!("{}", report.table());
        let j = report.judged.ok_or("no judgement")?;
        assert!(j.rotation_deg < 0.05 && j.translation_mm < 0.1, "{j:?}");
        let written = load_calibration(&dir.join("out.toml"))?;
        let sensor = load_calibration(&dir.join(SENSOR_CALIB_FILE))?;
        assert_eq!((written.camera, written.laser_planes), (sensor.camera, sensor.laser_planes));
        assert!(written.tool_from_camera.is_some());
        let v = report.json();
        assert_eq!(v["method"], "sphere");
        assert_eq!(v["poses"].as_array().map(Vec::len), Some(16));
        let _ = std::fs::remove_dir_all(&dir);
        Ok(())
    }

    #[test]
    fn a_wrong_diameter_or_no_truth_table_is_a_clear_error() -> TestResult {
        let dir = temp("bad")?;
        simulate_sphere(&SphereRequest { count: 8, seed: 62, shift: 0, out: dir.clone() })?;
        let small = HandEyeJob { sphere_diameter_mm: Some(10.0), ..job(&dir) };
        let e = calibrate_hand_eye_dir(&small).err().map(|e| e.to_string()).unwrap_or_default();
        assert!(e.contains("diameter"), "{e}");
        assert!(!dir.join("out.toml").exists(), "nothing is written on an error");
        let mut no_truth = job(&dir);
        no_truth.inputs.truth = Some(dir.join(SENSOR_CALIB_FILE));
        let e = calibrate_hand_eye_dir(&no_truth).err().map(|e| e.to_string()).unwrap_or_default();
        assert!(e.contains("tool_from_camera"), "{e}");
        let _ = std::fs::remove_dir_all(&dir);
        Ok(())
    }
}
