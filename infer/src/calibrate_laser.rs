//! `weldsight calibrate laser`: the light plane from a directory of target
//! captures (FORMATS.md §5) and an already calibrated camera. Each `ambient`
//! frame gives the board's pose (corners, then PnP with the camera), the
//! `laser` frame of the same `pose` number gives the stripe on the board
//! (`features::calib::laser`), and the points of every placement are fitted
//! by one robust plane. With `--cross` (a cross-line laser) each laser frame
//! has two stripes, grouped by the plane they lie on and fitted by two planes
//! (`line-u`, `line-v`; `features::calib::laser::fit_cross_planes`). The
//! input calibration is kept, camera and every other table, with its
//! `laser_planes` replaced by the fitted plane(s), and written atomically.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::time::Instant;

use data::calib::{load_calibration, save_calibration};
use data::capture::decode_image;
use data::target::{Skipped, detect_views, load_target, load_target_frames, named_by_sidecars, target_path};
use features::calib::Pose;
use features::calib::corners::CornerParams;
use features::calib::laser::{
    LaserCalibParams, LaserScratch, PlaneFit, StripePoint, cross_stripe_points_on_target, expected_error_over_image,
    fit_cross_planes, fit_laser_plane, jackknife_error_over_image, stripe_points_on_target, triangulation_error,
};
use features::calib::refine::board_pose;
use features::camera::{Calibration, Camera, LaserPlane, Vec3};
use serde::Serialize;

use crate::calibrate::CalibInputs;
use crate::{InferError, Result};

/// What to calibrate (with the `cli` feature, `calibrate laser`'s arguments too).
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(feature = "cli", derive(clap::Args))]
pub struct LaserJob {
    /// The target frames (`ambient` and `laser`), the camera's calibration, the target, the truth.
    #[cfg_attr(feature = "cli", command(flatten))]
    pub inputs: CalibInputs,
    /// Calibration to write: the input's, with the fitted plane(s) as `laser_planes`.
    #[cfg_attr(feature = "cli", arg(long))]
    pub out: PathBuf,
    /// A cross-line laser: two stripes in each laser frame, two planes written (`line-u`, `line-v`).
    #[cfg_attr(feature = "cli", arg(long))]
    pub cross: bool,
    /// The fit's parameters.
    #[cfg_attr(feature = "cli", arg(skip))]
    pub params: LaserCalibParams,
}

/// One placement's stripe.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PlacementFit {
    /// The laser frame's file name.
    pub frame: String,
    /// The placement's `pose` number.
    pub pose: u64,
    /// Stripe points on the board.
    pub points: usize,
    /// Of those, rejected as outliers by the plane fit.
    pub outliers: usize,
    /// RMS distance of the kept points to the plane (mm).
    pub rms_mm: f64,
}

/// The triangulation error against a true calibration.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct TriangulationError {
    /// Mean 3-D distance between calibrated and true points (mm).
    pub mean_mm: f64,
    /// Largest distance (mm).
    pub max_mm: f64,
    /// Grid pixels counted (those in the working range).
    pub pixels: usize,
    /// The working range: depths of the target placements (mm).
    pub z_range_mm: [f64; 2],
}

/// One fitted light plane.
#[derive(Debug, Clone, PartialEq)]
pub struct PlaneResult {
    /// The fitted plane with its statistics and uncertainty.
    pub fit: PlaneFit,
    /// Each placement used.
    pub placements: Vec<PlacementFit>,
    /// The stripe points of every placement (mm, camera frame), placement
    /// after placement in [`Self::placements`]' order; `fit.kept` says
    /// which were kept.
    pub points: Vec<Vec3>,
    /// The expected triangulation error over the image in the working
    /// range, `[mean, max]` (mm, 1 sigma): the jackknife over placements
    /// (with at least 3), else the first-order propagation of the fit.
    pub predicted_mm: Option<[f64; 2]>,
    /// Against the truth's plane of the same name (else the one nearest in
    /// direction), when a truth is given.
    pub judged: Option<TriangulationError>,
}

/// The result of [`calibrate_laser_dir`].
#[derive(Debug, Clone, PartialEq)]
pub struct LaserReport {
    /// Where the calibration was written.
    pub out: PathBuf,
    /// The fitted planes in the order written: one, or a cross laser's two.
    pub planes: Vec<PlaneResult>,
    /// Frames left out, with why.
    pub skipped: Vec<Skipped>,
    /// What the user should know about the result (a cross-line laser
    /// calibrated as one plane).
    pub warnings: Vec<String>,
    /// The working range: depths of the target placements (mm).
    pub z_range_mm: [f64; 2],
    /// Wall time (s).
    pub total_s: f64,
}

fn views_error(dir: &Path, problem: String) -> InferError {
    InferError::TargetViews { dir: dir.to_path_buf(), problem }
}

/// The camera calibration: `explicit`, else the first sidecar's
/// `calibration`, relative to its frame.
fn camera_calibration(job: &LaserJob, frames: &[data::target::TargetFrame]) -> Result<Calibration> {
    let path = match &job.inputs.calib {
        Some(p) => p.clone(),
        None => named_by_sidecars(frames, |s| s.calibration.as_deref()).ok_or_else(|| {
            views_error(
                &job.inputs.dir,
                "no camera calibration: pass --calib (from `weldsight calibrate camera`) or name one in the \
                     sidecars' `calibration`"
                    .into(),
            )
        })?,
    };
    Ok(load_calibration(&path)?)
}

/// Calibrates the light plane (see the module doc) and writes the
/// calibration to `job.out`.
pub fn calibrate_laser_dir(job: &LaserJob) -> Result<LaserReport> {
    let start = Instant::now();
    job.params.validate()?;
    let frames = load_target_frames(&job.inputs.dir)?;
    let (_, board) = load_target(&target_path(&job.inputs.dir, &frames, job.inputs.target.as_deref()))?;
    let mut calibration = camera_calibration(job, &frames)?;
    let camera = calibration.camera.clone();
    let found = detect_views(&frames, &board, &CornerParams::default());
    let mut skipped = found.skipped.clone();
    let mut poses: BTreeMap<u64, Pose> = BTreeMap::new();
    for (view, frame) in found.views.iter().zip(&found.frames) {
        let Some(number) = frame.sidecar.pose else {
            skipped.push(Skipped { frame: frame.name(), why: "no `pose` number to pair it with a laser frame".into() });
            continue;
        };
        match board_pose(&board, &camera, view) {
            Ok(p) => {
                poses.insert(number, p);
            }
            Err(e) => skipped.push(Skipped { frame: frame.name(), why: format!("no board pose: {e}") }),
        }
    }
    let mut scratch = LaserScratch::default();
    let mut stripe: Vec<StripePoint> = Vec::new();
    let mut cross: [Vec<StripePoint>; 2] = Default::default();
    let mut used: Vec<Used> = Vec::new();
    // Single-plane runs: frames that show two stripes on the board.
    let mut crossed = 0usize;
    for frame in frames.iter().filter(|f| !f.is_ambient()) {
        let Some(number) = frame.sidecar.pose else {
            skipped.push(Skipped { frame: frame.name(), why: "a laser frame without a `pose` number".into() });
            continue;
        };
        let Some(pose) = poses.get(&number) else {
            skipped.push(Skipped {
                frame: frame.name(),
                why: format!("no ambient frame of pose {number} with the board found"),
            });
            continue;
        };
        let img = match decode_image(&frame.image) {
            Ok(img) => img,
            Err(e) => {
                skipped.push(Skipped { frame: frame.name(), why: e.to_string() });
                continue;
            }
        };
        if (img.width() as u32, img.height() as u32) != (camera.width, camera.height) {
            skipped.push(Skipped {
                frame: frame.name(),
                why: format!(
                    "image is {}x{}, the calibration's camera {}x{}",
                    img.width(),
                    img.height(),
                    camera.width,
                    camera.height
                ),
            });
            continue;
        }
        let few = |n: usize, which: &str| {
            format!(
                "no stripe on the target: {n} {which}points on the board, expected at least {}",
                job.params.min_points_per_pose
            )
        };
        if job.cross {
            let dirs =
                match cross_stripe_points_on_target(&img, &camera, &board, pose, &job.params, &mut scratch, &mut cross)
                {
                    Ok(d) => d,
                    Err(e) => {
                        skipped.push(Skipped { frame: frame.name(), why: e.to_string() });
                        continue;
                    }
                };
            if let Some((k, line)) = cross.iter().enumerate().find(|(_, l)| l.len() < job.params.min_points_per_pose) {
                skipped.push(Skipped { frame: frame.name(), why: few(line.len(), &format!("stripe {} ", k + 1)) });
                continue;
            }
            let [a, b] = &cross;
            used.push(Used { frame: frame.name(), pose: number, lines: [points_of(a), points_of(b)], dirs });
        } else {
            if let Err(e) = stripe_points_on_target(&img, &camera, &board, pose, &job.params, &mut scratch, &mut stripe)
            {
                skipped.push(Skipped { frame: frame.name(), why: e.to_string() });
                continue;
            }
            if stripe.len() < job.params.min_points_per_pose {
                skipped.push(Skipped { frame: frame.name(), why: few(stripe.len(), "stripe ") });
                continue;
            }
            used.push(Used {
                frame: frame.name(),
                pose: number,
                lines: [points_of(&stripe), Vec::new()],
                dirs: [0.0; 2],
            });
            // A second stripe on the board: a cross-line laser calibrated as one plane.
            let two = cross_stripe_points_on_target(&img, &camera, &board, pose, &job.params, &mut scratch, &mut cross)
                .is_ok_and(|_| cross.iter().all(|l| l.len() >= job.params.min_points_per_pose));
            crossed += usize::from(two);
        }
    }
    if used.len() < 2 {
        let why: Vec<String> = skipped.iter().map(|s| format!("{}: {}", s.frame, s.why)).collect();
        return Err(views_error(
            &job.inputs.dir,
            format!(
                "{} laser frame(s) with the stripe{} on a located board; a plane needs at least 2 placements{}{}",
                used.len(),
                if job.cross { "s" } else { "" },
                if why.is_empty() { "" } else { "; skipped " },
                why.join("; ")
            ),
        ));
    }
    let z_range_mm = used
        .iter()
        .flat_map(|u| u.lines.iter().flatten())
        .fold([f64::INFINITY, f64::NEG_INFINITY], |r, p| [r[0].min(p.z), r[1].max(p.z)]);
    let truth = job.inputs.truth.as_ref().map(|p| load_calibration(p)).transpose()?;
    let judge = |plane: &LaserPlane| -> Result<Option<TriangulationError>> {
        let Some(truth) = &truth else { return Ok(None) };
        let true_plane = matching_plane(truth, plane)?;
        Ok(triangulation_error(&camera, plane, &truth.camera, true_plane, z_range_mm)
            .map(|(mean_mm, max_mm, pixels)| TriangulationError { mean_mm, max_mm, pixels, z_range_mm }))
    };
    let fitted = |fit: PlaneFit, points: Vec<Vec3>, spans: Vec<(usize, std::ops::Range<usize>)>| {
        plane_result(&camera, fit, points, &spans, &used, z_range_mm).and_then(|mut r| {
            r.judged = judge(&r.fit.plane)?;
            Ok(r)
        })
    };
    let bad_fit =
        |e: features::FeatureError| views_error(&job.inputs.dir, format!("the laser plane could not be fitted: {e}"));
    let planes = if job.cross {
        let lines: Vec<[Vec<Vec3>; 2]> = used.iter().map(|u| u.lines.clone()).collect();
        let dirs: Vec<[f64; 2]> = used.iter().map(|u| u.dirs).collect();
        let [a, b] = fit_cross_planes(&lines, &dirs, &job.params).map_err(bad_fit)?;
        vec![fitted(a.fit, a.points, a.spans)?, fitted(b.fit, b.points, b.spans)?]
    } else {
        let mut points = Vec::new();
        let mut spans = Vec::with_capacity(used.len());
        for (i, u) in used.iter().enumerate() {
            let from = points.len();
            points.extend_from_slice(&u.lines[0]);
            spans.push((i, from..points.len()));
        }
        let fit = fit_laser_plane(&points, &job.params).map_err(bad_fit)?;
        vec![fitted(fit, points, spans)?]
    };
    calibration.laser_planes = planes.iter().map(|p| p.fit.plane.clone()).collect();
    save_calibration(&calibration, &job.out)?;
    let mut warnings = Vec::new();
    if !job.cross && crossed >= 2 && 2 * crossed >= used.len() {
        warnings.push(format!(
            "{crossed} of the {} laser frames used show two stripes on the board: a cross-line laser? Only one plane \
             was fitted (the stripe nearer the image's rows; the other's points are outliers); --cross fits both",
            used.len()
        ));
    }
    Ok(LaserReport {
        out: job.out.clone(),
        planes,
        skipped,
        warnings,
        z_range_mm,
        total_s: start.elapsed().as_secs_f64(),
    })
}

/// A placement used: its laser frame, its pose number, its line(s) of
/// points on the board (one, or a cross laser's two) and (cross) the lines'
/// image directions.
struct Used {
    frame: String,
    pose: u64,
    lines: [Vec<Vec3>; 2],
    dirs: [f64; 2],
}

/// The 3-D points of stripe points.
fn points_of(stripe: &[StripePoint]) -> Vec<Vec3> {
    stripe.iter().map(|p| p.point).collect()
}

/// The plane of `truth` that `plane` is judged against: the one of the same
/// name, else the one nearest in direction.
fn matching_plane<'a>(truth: &'a Calibration, plane: &LaserPlane) -> Result<&'a LaserPlane> {
    if let Some(p) = truth.laser_planes.iter().find(|p| p.name == plane.name) {
        return Ok(p);
    }
    let n = plane.normal();
    let nearest =
        truth.laser_planes.iter().max_by(|a, b| a.normal().dot(&n).abs().total_cmp(&b.normal().dot(&n).abs()));
    match nearest {
        Some(p) => Ok(p),
        None => Ok(truth.main_plane()?),
    }
}

/// One plane's result: its placements (`spans`: per placement, its index in
/// `used` and its range of `points`) and the predicted error.
fn plane_result(
    camera: &Camera,
    fit: PlaneFit,
    points: Vec<Vec3>,
    spans: &[(usize, std::ops::Range<usize>)],
    used: &[Used],
    z_range_mm: [f64; 2],
) -> Result<PlaneResult> {
    let n = Vec3::from(fit.plane.normal);
    let placements = spans
        .iter()
        .filter_map(|(i, range)| {
            let Used { frame, pose, .. } = used.get(*i)?;
            let kept: Vec<f64> = range
                .clone()
                .filter(|&i| fit.kept.get(i).copied().unwrap_or(false))
                .filter_map(|i| points.get(i).map(|p| (p.dot(&n) - fit.plane.d_mm).powi(2)))
                .collect();
            Some(PlacementFit {
                frame: frame.clone(),
                pose: *pose,
                points: range.len(),
                outliers: range.len() - kept.len(),
                rms_mm: if kept.is_empty() { 0.0 } else { (kept.iter().sum::<f64>() / kept.len() as f64).sqrt() },
            })
        })
        .collect();
    let groups: Vec<std::ops::Range<usize>> = spans.iter().map(|(_, r)| r.clone()).collect();
    let predicted_mm = jackknife_error_over_image(camera, &points, &fit.kept, &groups, &fit.plane, z_range_mm)
        .or_else(|| expected_error_over_image(camera, &fit, z_range_mm))
        .map(|(mean, max)| [mean, max]);
    Ok(PlaneResult { fit, placements, points, predicted_mm, judged: None })
}

impl PlaneResult {
    /// This plane's part of the summary object.
    fn json(&self) -> serde_json::Value {
        let p = &self.fit.plane;
        serde_json::json!({
            "plane": { "name": p.name, "normal": p.normal, "d_mm": p.d_mm },
            "rms_mm": self.fit.rms_mm,
            "points": self.fit.inliers + self.fit.outliers,
            "outliers": self.fit.outliers,
            "normal_std_deg": self.fit.normal_std_deg,
            "d_std_mm": self.fit.d_std_mm,
            "placements": self.placements,
            "predicted_error_mm": self.predicted_mm,
            "judged": self.judged,
        })
    }

    /// This plane's lines of the table.
    fn table(&self, s: &mut String, z_range_mm: [f64; 2]) {
        let _ = writeln!(s, "{:<28} {:>5} {:>7} {:>9} {:>9}", "laser frame", "pose", "points", "outliers", "rms_mm");
        for p in &self.placements {
            let _ = writeln!(s, "{:<28} {:>5} {:>7} {:>9} {:>9.4}", p.frame, p.pose, p.points, p.outliers, p.rms_mm);
        }
        let f = &self.fit;
        let _ = writeln!(
            s,
            "plane {}: normal [{:.6}, {:.6}, {:.6}], d {:.4} mm; rms {:.4} mm over {} points ({} outliers); \
             uncertainty: normal {:.4}°, d {:.4} mm (1 sigma)",
            f.plane.name,
            f.plane.normal[0],
            f.plane.normal[1],
            f.plane.normal[2],
            f.plane.d_mm,
            f.rms_mm,
            f.inliers,
            f.outliers,
            f.normal_std_deg,
            f.d_std_mm
        );
        if let Some([mean, max]) = self.predicted_mm {
            let _ = writeln!(
                s,
                "expected triangulation error from the fit: {mean:.4} mm mean, {max:.4} mm max (1 sigma, depth {:.0}-{:.0} mm)",
                z_range_mm[0], z_range_mm[1]
            );
        }
        if let Some(j) = &self.judged {
            let _ = writeln!(
                s,
                "against the truth: triangulation error {:.4} mm mean, {:.4} mm max over {} pixels (depth {:.0}-{:.0} mm)",
                j.mean_mm, j.max_mm, j.pixels, j.z_range_mm[0], j.z_range_mm[1]
            );
        }
    }
}

impl LaserReport {
    /// The summary object of `--format json`: the first plane's fields at
    /// the top (as before a cross laser had two), every plane in `planes`.
    pub fn json(&self) -> serde_json::Value {
        let mut v = self.planes.first().map_or_else(|| serde_json::json!({}), PlaneResult::json);
        if let Some(o) = v.as_object_mut() {
            o.insert("out".into(), self.out.display().to_string().into());
            o.insert("planes".into(), self.planes.iter().map(PlaneResult::json).collect());
            o.insert("skipped".into(), serde_json::json!(self.skipped));
            o.insert("warnings".into(), serde_json::json!(self.warnings));
            o.insert("z_range_mm".into(), serde_json::json!(self.z_range_mm));
            o.insert("total_s".into(), serde_json::json!(self.total_s));
        }
        v
    }

    /// The table `calibrate laser` prints.
    pub fn table(&self) -> String {
        let mut s = String::new();
        for p in &self.planes {
            p.table(&mut s, self.z_range_mm);
        }
        for k in &self.skipped {
            let _ = writeln!(s, "skipped {}: {}", k.frame, k.why);
        }
        for w in &self.warnings {
            let _ = writeln!(s, "warning: {w}");
        }
        let _ = writeln!(s, "wrote {} ({:.2} s)", self.out.display(), self.total_s);
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use data::sim::target::{TRUTH_FILE, TargetRequest, simulate_targets};

    fn temp(tag: &str) -> std::io::Result<PathBuf> {
        let dir = std::env::temp_dir().join(format!("weldsight-laser-{tag}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir)?;
        Ok(dir)
    }

    /// Simulated target sets: with the true camera, the fitted plane
    /// triangulates within the 0.01 mm mean / 0.05 mm max, the
    /// predicted uncertainty is of the size of the measured error, and the
    /// rest of the calibration file is kept.
    #[test]
    fn simulated_laser_frames_give_the_true_plane() -> std::result::Result<(), Box<dyn std::error::Error>> {
        for seed in [31u64, 32] {
            let dir = temp(&format!("sim{seed}"))?;
            let req = TargetRequest {
                count: 20,
                seed,
                shift: 0,
                laser: true,
                cross: false,
                hand_eye: false,
                out: dir.clone(),
            };
            simulate_targets(&req)?;
            let truth = dir.join(TRUTH_FILE);
            // The camera as calibrated, with a hand-eye table that must survive.
            let mut cal = load_calibration(&truth)?;
            cal.laser_planes.clear();
            cal.tool_from_camera = Some(features::camera::RigidTransform::identity());
            let camera_file = dir.join("camera.toml");
            save_calibration(&cal, &camera_file)?;
            let job = LaserJob {
                inputs: CalibInputs { calib: Some(camera_file), truth: Some(truth.clone()), ..CalibInputs::new(&dir) },
                out: dir.join("out.toml"),
                cross: false,
                params: LaserCalibParams::default(),
            };
            let report = calibrate_laser_dir(&job)?;
            eprintln!("{}", report.table());
            let [plane] = report.planes.as_slice() else { return Err("not one plane".into()) };
            assert!(report.warnings.is_empty(), "seed {seed}: {:?}", report.warnings);
            let judged = plane.judged.ok_or("no judgement")?;
            assert!(plane.placements.len() >= 6, "seed {seed}: {:?}", report.skipped);
            assert!(judged.mean_mm <= 0.01 && judged.max_mm <= 0.05, "seed {seed}: {judged:?}");
            let written = load_calibration(&job.out)?;
            assert_eq!(written.laser_planes.len(), 1);
            assert_eq!(written.tool_from_camera, cal.tool_from_camera);
            assert_eq!(written.camera, cal.camera);
            // The predicted d uncertainty is not far from what was achieved.
            let true_plane = load_calibration(&truth)?.main_plane()?.clone();
            let d_err = (plane.fit.plane.d_mm - true_plane.d_mm).abs();
            assert!(d_err <= 5.0 * plane.fit.d_std_mm + 1e-3, "seed {seed}: d off {d_err}, std {}", plane.fit.d_std_mm);
            let _ = std::fs::remove_dir_all(&dir);
        }
        Ok(())
    }

    /// A cross-line laser (`simulate target --laser --cross`): both planes
    /// are found, named as the truth's, each within the single plane's
    /// floor at shift 0 (twice it on the high-resolution camera) and within
    /// 0.05° of its true direction.
    #[test]
    fn a_cross_laser_gives_both_planes() -> std::result::Result<(), Box<dyn std::error::Error>> {
        for (seed, shift) in [(41u64, 0u8), (42, 1)] {
            let dir = temp(&format!("cross{seed}"))?;
            let req =
                TargetRequest { count: 20, seed, shift, laser: true, cross: true, hand_eye: false, out: dir.clone() };
            simulate_targets(&req)?;
            let truth_file = dir.join(TRUTH_FILE);
            let truth = load_calibration(&truth_file)?;
            assert_eq!(truth.laser_planes.len(), 2);
            let mut cal = truth.clone();
            cal.laser_planes.clear();
            let camera_file = dir.join("camera.toml");
            save_calibration(&cal, &camera_file)?;
            let job = LaserJob {
                inputs: CalibInputs { calib: Some(camera_file), truth: Some(truth_file), ..CalibInputs::new(&dir) },
                out: dir.join("out.toml"),
                cross: true,
                params: LaserCalibParams::default(),
            };
            let report = calibrate_laser_dir(&job)?;
            eprintln!("{}", report.table());
            assert_eq!(report.planes.len(), 2);
            for (p, t) in report.planes.iter().zip(&truth.laser_planes) {
                assert_eq!(p.fit.plane.name, t.name);
                let j = p.judged.ok_or("no judgement")?;
                assert!(p.placements.len() >= 6, "seed {seed} {}: {:?}", t.name, report.skipped);
                // The single plane's floor is 0.01 mm mean at shift 0; the
                // high-resolution camera's stripes are wider in pixels.
                let (mean, max) = if shift == 0 { (0.01, 0.05) } else { (0.02, 0.1) };
                assert!(j.mean_mm <= mean && j.max_mm <= max, "seed {seed} {}: {j:?}", t.name);
                let angle = p.fit.plane.normal().dot(&t.normal()).clamp(-1.0, 1.0).acos().to_degrees();
                assert!(angle < 0.05, "seed {seed} {}: normal off by {angle}°", t.name);
            }
            let written = load_calibration(&job.out)?;
            let names: Vec<&str> = written.laser_planes.iter().map(|p| p.name.as_str()).collect();
            assert_eq!(names, ["line-u", "line-v"]);
            assert!(report.warnings.is_empty(), "seed {seed}: {:?}", report.warnings);
            // The same frames as one plane: fitted, and the user is told why it is only one.
            let single = calibrate_laser_dir(&LaserJob { cross: false, ..job.clone() })?;
            assert_eq!(single.planes.len(), 1);
            let w = single.warnings.join(" ");
            assert!(w.contains("two stripes") && w.contains("--cross"), "seed {seed}: {w:?}");
            let _ = std::fs::remove_dir_all(&dir);
        }
        Ok(())
    }

    #[test]
    fn a_set_without_laser_frames_is_a_clear_error() -> std::result::Result<(), Box<dyn std::error::Error>> {
        let dir = temp("nolaser")?;
        let req = TargetRequest {
            count: 4,
            seed: 5,
            shift: 0,
            laser: false,
            cross: false,
            hand_eye: false,
            out: dir.clone(),
        };
        simulate_targets(&req)?;
        let job = LaserJob {
            inputs: CalibInputs { calib: Some(dir.join(TRUTH_FILE)), ..CalibInputs::new(&dir) },
            out: dir.join("out.toml"),
            cross: false,
            params: LaserCalibParams::default(),
        };
        let e = calibrate_laser_dir(&job).err().map(|e| e.to_string()).unwrap_or_default();
        assert!(e.contains("0 laser frame(s)") && e.contains("at least 2 placements"), "{e}");
        assert!(!job.out.exists(), "nothing is written on an error");
        let cross = LaserJob { cross: true, ..job.clone() };
        let e = calibrate_laser_dir(&cross).err().map(|e| e.to_string()).unwrap_or_default();
        assert!(e.contains("0 laser frame(s) with the stripes") && e.contains("at least 2 placements"), "{e}");
        assert!(!cross.out.exists(), "nothing is written on an error");
        let mut no_calib = job;
        no_calib.inputs.calib = None;
        let e = calibrate_laser_dir(&no_calib).err().map(|e| e.to_string()).unwrap_or_default();
        assert!(e.contains("no camera calibration"), "{e}");
        let _ = std::fs::remove_dir_all(&dir);
        Ok(())
    }
}
