//! Laser profiles of a calibration sphere at robot poses, for the sphere
//! hand-eye method of the grinding paper (Ge et al., §2.2; FORMATS.md §5
//! "Sphere profiles"), with the truth kept apart in `truth-calib.toml`.
//!
//! What a user has is what a laser profiler gives: one `(x, z)` profile per
//! robot pose, in the light plane's frame, not an image; so each pose is a
//! profile CSV (`x_mm,z_mm`) with a sidecar holding the robot's
//! `base_from_tool`. A sphere of known diameter (25.4 mm, the paper's) sits
//! on a post on the table; the sensor (a camera and light plane drawn per set
//! like the target simulator's rig, and a drawn `tool_from_camera`) looks
//! down at it. The first half of the poses keep one tool rotation and only
//! translate (toward and away from the sphere too, so that the cuts fall on
//! both sides of its centre), the rest are tilted up to 25° about random
//! axes. Each cut is the circle where the plane meets the sphere; the part
//! both lit (facing the plane's origin, where the projector is) and seen by
//! the camera (facing it, inside the image) is sampled every 0.05 mm along
//! the arc, with Gaussian noise along z (0.02 mm; shift 1: 0.04 mm, coarser
//! sampling and a few dropouts and spikes). Robot poses are exact.
//!
//! The reader of the format, [`load_sphere_profiles`], is here too.

use std::path::{Path, PathBuf};

use features::calib::Pose;
use features::calib::hand_eye::PlaneFrame;
use features::camera::{Calibration, Camera, LaserPlane, RigidTransform, Vec3};
use nalgebra::{Rotation3, Unit, Vector3};
use rand::Rng;
use serde::{Deserialize, Serialize};

use super::noise::{gauss, uniform};
use super::rng_for;
use super::target::{TRUTH_FILE, draw_rig_sheet, draw_tool_from_camera};
use crate::calib::save_calibration;
use crate::capture::sidecar_path;
use crate::error::write_file;
use crate::profile_csv::{read_profile_csv, write_profile_csv};
use crate::{DataError, Result};

/// The sidecar kind of a sphere profile.
pub const SPHERE_KIND: &str = "sphere";
/// The sensor's calibration written beside the profiles (camera and light
/// plane, no hand-eye): what a user has before calibrating it.
pub const SENSOR_CALIB_FILE: &str = "calib.toml";
/// Diameter of the simulated sphere (mm), the paper's standard ball.
pub const SPHERE_DIAMETER_MM: f64 = 25.4;
/// Profile noise along z (mm, 1 sigma), shift 0 and shift 1.
pub const PROFILE_NOISE_MM: [f64; 2] = [0.02, 0.04];
/// Sampling step along the arc (mm), shift 0 and shift 1.
const STEP_MM: [f64; 2] = [0.05, 0.1];
/// Fraction of points lost, shift 0 and shift 1.
const DROPOUT: [f64; 2] = [0.01, 0.03];
/// Fraction of points that are spikes (1 mm off), shift 1 only.
const SPIKES: f64 = 0.005;
/// Least poses of a set: 4 translation-only moves and 2 rotated poses.
pub const MIN_POSES: usize = 6;
/// Largest tilt of a rotated pose from the translation-only rotation (degrees).
const MAX_TILT_DEG: f64 = 25.0;
/// Largest angle between a lit / seen surface normal and the ray to the
/// projector / camera (degrees): beyond it a profiler loses the surface.
const MAX_INCIDENCE_DEG: f64 = 75.0;
/// Least visible arc for a pose (degrees of the circle).
const MIN_ARC_DEG: f64 = 60.0;
/// Pixels kept free at the image border.
const BORDER_PX: f64 = 5.0;
/// Pose draws tried before giving up.
const POSE_TRIES: usize = 2000;

/// A request for a sphere set.
#[derive(Debug, Clone)]
pub struct SphereRequest {
    /// Robot poses (at least [`MIN_POSES`]); half translation-only, half rotated.
    pub count: usize,
    /// Seed of everything.
    pub seed: u64,
    /// 0: 0.02 mm profiles; 1: 0.04 mm, coarser, with dropouts and spikes.
    pub shift: u8,
    /// Output directory (created).
    pub out: PathBuf,
}

/// Ground truth of one simulated profile.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SphereTruth {
    /// The sphere's centre in the camera frame (mm).
    pub centre_camera_mm: [f64; 3],
}

/// The sidecar of a sphere profile (`<stem>.json` beside `<stem>.csv`).
/// Unknown keys are ignored.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SphereSidecar {
    /// Always `sphere`.
    pub kind: String,
    /// The sphere's diameter (mm), when the set records it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sphere_diameter_mm: Option<f64>,
    /// The sensor's calibration (camera and light plane), relative to the sidecar.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub calibration: Option<String>,
    /// The robot's `base_from_tool` when the profile was taken.
    pub robot_pose: RigidTransform,
    /// Ground truth (simulated profiles).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub truth: Option<SphereTruth>,
}

/// One profile read back: the CSV, its sidecar and its points.
#[derive(Debug, Clone, PartialEq)]
pub struct SphereFile {
    /// The profile CSV.
    pub profile: PathBuf,
    /// Its sidecar.
    pub sidecar: SphereSidecar,
    /// The profile's points `(x, z)` (mm), missing points dropped.
    pub points: Vec<[f64; 2]>,
}

impl SphereFile {
    /// The file name, for reports.
    pub fn name(&self) -> String {
        self.profile
            .file_name()
            .map_or_else(|| self.profile.display().to_string(), |n| n.to_string_lossy().into_owned())
    }
}

/// What a sphere simulation wrote.
#[derive(Debug, Clone)]
pub struct SphereSummary {
    /// The profile CSVs, in pose order.
    pub profiles: Vec<PathBuf>,
    /// How many of them are translation-only moves (the first ones).
    pub translation_only: usize,
    /// The true calibration (also in `truth-calib.toml`).
    pub truth: Calibration,
}

impl SphereSummary {
    /// The line `simulate sphere` prints.
    pub fn line(&self, out: &Path) -> String {
        format!(
            "wrote {} sphere profiles ({} translation-only) to {}; the sensor's calibration is {}, the truth {}",
            self.profiles.len(),
            self.translation_only,
            out.display(),
            out.join(SENSOR_CALIB_FILE).display(),
            out.join(TRUTH_FILE).display()
        )
    }
}

/// The set-wide draws.
#[derive(Debug, Clone)]
struct Rig {
    camera: Camera,
    plane: LaserPlane,
    frame: PlaneFrame,
    tool_from_camera: Pose,
    centre_base: Vec3,
    /// `base_from_camera`'s rotation of the translation-only moves (looking down).
    down: Rotation3<f64>,
}

fn draw_rig<R: Rng>(rng: &mut R, shift: u8) -> Result<Rig> {
    let (w, h, f) =
        if shift == 0 { (640, 480, uniform(rng, 690.0, 740.0)) } else { (1280, 1024, uniform(rng, 1050.0, 1150.0)) };
    let camera = Camera {
        width: w,
        height: h,
        fx: f * uniform(rng, 0.995, 1.005),
        fy: f * uniform(rng, 0.995, 1.005),
        cx: 0.5 * f64::from(w) - 0.5 + uniform(rng, -8.0, 8.0),
        cy: 0.5 * f64::from(h) - 0.5 + uniform(rng, -8.0, 8.0),
        distortion: vec![uniform(rng, -0.18, 0.02), uniform(rng, -0.05, 0.08), 0.0, 0.0, 0.0],
    };
    let (plane, _) = draw_rig_sheet(rng, 100.0);
    let frame = PlaneFrame::of(&plane).map_err(|e| DataError::dataset(Path::new("sphere rig"), e.to_string()))?;
    let tool_from_camera = draw_tool_from_camera(rng);
    let radius = 0.5 * SPHERE_DIAMETER_MM;
    let centre_base =
        Vector3::new(uniform(rng, 500.0, 700.0), uniform(rng, -150.0, 150.0), uniform(rng, 0.0, 50.0) + 30.0 + radius);
    let down =
        Rotation3::from_axis_angle(&Vector3::z_axis(), uniform(rng, -std::f64::consts::PI, std::f64::consts::PI))
            * Rotation3::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI);
    Ok(Rig { camera, plane, frame, tool_from_camera, centre_base, down })
}

/// One pose's draw: the camera's rotation in the base, the sphere's centre
/// in the camera frame, and the visible arc in the plane frame.
struct Cut {
    base_from_camera: Pose,
    centre_camera: Vec3,
    arc: Vec<[f64; 2]>,
}

/// The visible part of the circle where the plane cuts the sphere centred
/// at `s` (camera frame), sampled every `step` mm, sorted by x.
fn visible_arc(rig: &Rig, s: &Vec3, step: f64) -> Vec<[f64; 2]> {
    let radius = 0.5 * SPHERE_DIAMETER_MM;
    let offset = rig.plane.distance(s);
    let r2 = radius * radius - offset * offset;
    if r2 <= 0.0 {
        return Vec::new();
    }
    let r = r2.sqrt();
    let c = s - rig.frame.normal * offset;
    let cos_max = MAX_INCIDENCE_DEG.to_radians().cos();
    let (w, h) = (f64::from(rig.camera.width), f64::from(rig.camera.height));
    let samples = ((std::f64::consts::TAU * r / step).ceil() as usize).max(8);
    let mut arc = Vec::new();
    for k in 0..samples {
        let t = std::f64::consts::TAU * k as f64 / samples as f64;
        let q = c + (rig.frame.x_axis * t.cos() + rig.frame.z_axis * t.sin()) * r;
        let normal = (q - s) / radius;
        let faces = |from: &Vec3| (from - q).normalize().dot(&normal) >= cos_max;
        let in_image = rig.camera.project(&q).is_some_and(|(u, v)| {
            u >= BORDER_PX && v >= BORDER_PX && u <= w - 1.0 - BORDER_PX && v <= h - 1.0 - BORDER_PX
        });
        if faces(&rig.frame.origin) && faces(&Vec3::zeros()) && in_image {
            arc.push(rig.frame.to_plane(&q));
        }
    }
    arc.sort_by(|a, b| a[0].total_cmp(&b[0]));
    // The arc must subtend enough of the circle for its centre and radius.
    let span = arc.len() as f64 / samples as f64 * 360.0;
    if span < MIN_ARC_DEG { Vec::new() } else { arc }
}

fn draw_cut<R: Rng>(rng: &mut R, rig: &Rig, rotated: bool, step: f64) -> Option<Cut> {
    let radius = 0.5 * SPHERE_DIAMETER_MM;
    for _ in 0..POSE_TRIES {
        let rotation = if rotated {
            let phi = uniform(rng, 0.0, std::f64::consts::TAU);
            let axis = Unit::new_normalize(Vector3::new(phi.cos(), phi.sin(), uniform(rng, -0.5, 0.5)));
            Rotation3::from_axis_angle(&axis, uniform(rng, 8.0, MAX_TILT_DEG).to_radians()) * rig.down
        } else {
            rig.down
        };
        // The cut's centre in the plane at a depth of 85-115 mm, the sphere's
        // centre 1.5-10 mm to either side of the plane.
        let depth = uniform(rng, 85.0, 115.0);
        let z = (depth - rig.frame.origin.z) / rig.frame.z_axis.z;
        let c = rig.frame.to_camera([uniform(rng, -6.0, 6.0), z]);
        let side = if rng.random::<bool>() { 1.0 } else { -1.0 };
        let s = c + rig.frame.normal * (side * uniform(rng, 1.5, 10.0));
        let base_from_camera = Pose { rotation, translation: rig.centre_base - rotation * s };
        // The camera stays above the sphere.
        if base_from_camera.translation.z < rig.centre_base.z + radius + 20.0 {
            continue;
        }
        let arc = visible_arc(rig, &s, step);
        if !arc.is_empty() {
            return Some(Cut { base_from_camera, centre_camera: s, arc });
        }
    }
    None
}

fn write_pose(req: &SphereRequest, rig: &Rig, i: usize, rotated: bool) -> Result<PathBuf> {
    let mut rng = rng_for(req.seed, i as u64 + 1);
    let k = usize::from(req.shift.min(1));
    let step = STEP_MM.get(k).copied().unwrap_or(0.05);
    let cut = draw_cut(&mut rng, rig, rotated, step).ok_or_else(|| {
        DataError::dataset(&req.out, format!("pose {i}: no sensor placement sees an arc of the sphere"))
    })?;
    let noise = PROFILE_NOISE_MM.get(k).copied().unwrap_or(0.02);
    let dropout = DROPOUT.get(k).copied().unwrap_or(0.0);
    let points: Vec<Option<[f64; 2]>> = cut
        .arc
        .iter()
        .map(|p| {
            let lost = rng.random::<f64>() < dropout;
            let spike = req.shift > 0 && rng.random::<f64>() < SPIKES;
            let z = p[1] + noise * gauss(&mut rng) + if spike { 1.0 } else { 0.0 };
            (!lost).then_some([p[0], z])
        })
        .collect();
    let base_from_tool = cut.base_from_camera.compose(&rig.tool_from_camera.inverse());
    let stem = format!("sphere_{i:03}");
    let csv = req.out.join(format!("{stem}.csv"));
    write_profile_csv(&csv, &points)?;
    let c = cut.centre_camera;
    let sidecar = SphereSidecar {
        kind: SPHERE_KIND.into(),
        sphere_diameter_mm: Some(SPHERE_DIAMETER_MM),
        calibration: Some(SENSOR_CALIB_FILE.into()),
        robot_pose: base_from_tool.to_rigid(),
        truth: Some(SphereTruth { centre_camera_mm: [c.x, c.y, c.z] }),
    };
    let path = sidecar_path(&csv);
    let mut text = serde_json::to_string_pretty(&sidecar).map_err(|e| DataError::parse(&path, e.to_string()))?;
    text.push('\n');
    write_file(&path, text.as_bytes())?;
    Ok(csv)
}

/// Simulates a sphere set: the profiles with their sidecars, the sensor's
/// calibration in [`SENSOR_CALIB_FILE`] and the truth in `truth-calib.toml`.
pub fn simulate_sphere(req: &SphereRequest) -> Result<SphereSummary> {
    if req.count < MIN_POSES {
        return Err(DataError::dataset(
            &req.out,
            format!("asked for {} sphere poses; the sphere method needs at least {MIN_POSES}", req.count),
        ));
    }
    if req.shift > 1 {
        return Err(DataError::dataset(&req.out, format!("shift {} does not exist; expected 0 or 1", req.shift)));
    }
    std::fs::create_dir_all(&req.out).map_err(|e| DataError::io(&req.out, e))?;
    let rig = draw_rig(&mut rng_for(req.seed, 0), req.shift)?;
    let sensor = Calibration {
        mm_per_px: None,
        camera: rig.camera.clone(),
        laser_planes: vec![rig.plane.clone()],
        tool_from_camera: None,
    };
    save_calibration(&sensor, &req.out.join(SENSOR_CALIB_FILE))?;
    let truth = Calibration { tool_from_camera: Some(rig.tool_from_camera.to_rigid()), ..sensor };
    save_calibration(&truth, &req.out.join(TRUTH_FILE))?;
    let translation_only = req.count.div_ceil(2).max(4);
    let profiles =
        (0..req.count).map(|i| write_pose(req, &rig, i, i >= translation_only)).collect::<Result<Vec<PathBuf>>>()?;
    Ok(SphereSummary { profiles, translation_only, truth })
}

/// Reads a sphere profile's sidecar; `None` when there is none or it is of
/// another kind. A malformed sidecar or robot pose is an error naming the file.
fn load_sphere_sidecar(csv: &Path) -> Result<Option<SphereSidecar>> {
    let path = sidecar_path(csv);
    let text = match std::fs::read_to_string(&path) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
        Err(e) => return Err(DataError::io(&path, e)),
    };
    let value: serde_json::Value = serde_json::from_str(&text).map_err(|e| DataError::sidecar(&path, e.to_string()))?;
    if value.get("kind").and_then(|k| k.as_str()) != Some(SPHERE_KIND) {
        return Ok(None);
    }
    let s: SphereSidecar = serde_json::from_value(value).map_err(|e| DataError::sidecar(&path, e.to_string()))?;
    s.robot_pose.validate("robot_pose").map_err(|e| DataError::sidecar(&path, e.to_string()))?;
    if let Some(d) = s.sphere_diameter_mm
        && !(d > 0.0 && d.is_finite())
    {
        return Err(DataError::sidecar(&path, format!("`sphere_diameter_mm` is {d}; expected a diameter > 0 mm")));
    }
    Ok(Some(s))
}

/// The sphere profiles of a directory (CSVs whose sidecar has `kind =
/// "sphere"`), sorted by file name; empty when there are none.
pub fn load_sphere_profiles(dir: &Path) -> Result<Vec<SphereFile>> {
    let entries = std::fs::read_dir(dir).map_err(|e| DataError::io(dir, e))?;
    let mut csvs: Vec<PathBuf> = Vec::new();
    for entry in entries {
        let p = entry.map_err(|e| DataError::io(dir, e))?.path();
        if p.extension().is_some_and(|e| e.eq_ignore_ascii_case("csv")) {
            csvs.push(p);
        }
    }
    csvs.sort();
    let mut out = Vec::new();
    for profile in csvs {
        let Some(sidecar) = load_sphere_sidecar(&profile)? else { continue };
        let points = read_profile_csv(&profile)?.into_iter().flatten().collect();
        out.push(SphereFile { profile, sidecar, points });
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::calib::load_calibration;

    type TestResult = std::result::Result<(), Box<dyn std::error::Error>>;

    /// The profiles lie on the true sphere (through the sensor's plane frame
    /// and the truth's centre), the robot poses chain to one sphere centre
    /// in the base, and the same seed gives the same set.
    #[test]
    fn simulated_profiles_lie_on_the_true_sphere() -> TestResult {
        let out = std::env::temp_dir().join(format!("weldsight-sphere-sim-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&out);
        let sum = simulate_sphere(&SphereRequest { count: 10, seed: 77, shift: 0, out: out.clone() })?;
        assert_eq!((sum.profiles.len(), sum.translation_only), (10, 5));
        let sensor = load_calibration(&out.join(SENSOR_CALIB_FILE))?;
        assert!(sensor.tool_from_camera.is_none());
        let truth = load_calibration(&out.join(TRUTH_FILE))?;
        let x = Pose::from_rigid(truth.tool_from_camera.as_ref().ok_or("no hand-eye truth")?);
        let frame = PlaneFrame::of(sensor.main_plane()?)?;
        let files = load_sphere_profiles(&out)?;
        assert_eq!(files.len(), 10);
        let mut centres = Vec::new();
        for f in &files {
            let s = f.sidecar.truth.as_ref().ok_or("no truth")?.centre_camera_mm;
            let s = Vec3::new(s[0], s[1], s[2]);
            assert!(f.points.len() > 150, "{}: {} points", f.name(), f.points.len());
            let rms = (f.points.iter().map(|p| ((frame.to_camera(*p) - s).norm() - 12.7).powi(2)).sum::<f64>()
                / f.points.len() as f64)
                .sqrt();
            assert!(rms > 0.01 && rms < 0.03, "{}: rms {rms}", f.name());
            let t = Pose::from_rigid(&f.sidecar.robot_pose);
            centres.push(t.compose(&x).apply(&s));
        }
        let first = centres.first().copied().ok_or("no profile")?;
        assert!(centres.iter().all(|c| (c - first).norm() < 1e-6), "the chain moves the sphere");
        let rotations: Vec<_> = files.iter().map(|f| Pose::from_rigid(&f.sidecar.robot_pose).rotation).collect();
        // The same rotation up to rounding (an angle near zero from `angle_to`'s acos
        // would read rounding of 1e-16 as 1e-8 rad).
        assert!(rotations.iter().take(5).all(|r| (r.matrix() - rotations[0].matrix()).norm() < 1e-12));
        assert!(rotations.iter().skip(5).all(|r| r.angle_to(&rotations[0]) > 5f64.to_radians()));
        let again = out.join("again");
        simulate_sphere(&SphereRequest { count: 10, seed: 77, shift: 0, out: again.clone() })?;
        assert_eq!(std::fs::read(&sum.profiles[3])?, std::fs::read(again.join("sphere_003.csv"))?);
        let _ = std::fs::remove_dir_all(&out);
        Ok(())
    }

    #[test]
    fn too_few_poses_and_bad_sidecars_are_errors() -> TestResult {
        let out = std::env::temp_dir().join(format!("weldsight-sphere-bad-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&out);
        let e = simulate_sphere(&SphereRequest { count: 3, seed: 1, shift: 0, out: out.clone() }).err();
        assert!(e.is_some_and(|e| e.to_string().contains("at least 6")));
        simulate_sphere(&SphereRequest { count: 6, seed: 1, shift: 1, out: out.clone() })?;
        std::fs::write(
            out.join("sphere_002.json"),
            r#"{"kind": "sphere", "robot_pose": {"rotation": [[2,0,0],[0,1,0],[0,0,1]], "translation_mm": [0,0,0]}}"#,
        )?;
        let e = load_sphere_profiles(&out).err().map(|e| e.to_string()).unwrap_or_default();
        assert!(e.contains("sphere_002.json") && e.contains("robot_pose.rotation"), "{e}");
        let _ = std::fs::remove_dir_all(&out);
        Ok(())
    }
}
