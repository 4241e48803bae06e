//! Laser-profile sequences along a weld seam, with the robot's poses and the
//! weld's truth: the grinding paper's scan (Ge et al., §3.2–3.3: a profiler on
//! the robot sweeps the seam, each section goes into a buffer with the robot's
//! pose) and its hand-eye mount (§2.2), for `reconstruct weld` and `plan
//! grind` (FORMATS.md §5 "Seam profiles").
//!
//! The workpiece is a flat plate with a straight butt weld, or the outer wall
//! of a cylinder (radius [`CYLINDER_RADIUS_MM`]) with a circumferential weld
//! over its top (the seam bends in the vertical plane; across it the wall is
//! straight). The weld is described in seam coordinates: `s` the arc length
//! along the centreline, `v` across it (the axis `b = n × t`), `h` along the
//! outward normal `n` of the base surface. Its cap, on level base metal, spans
//! `v_c(s) ± w(s)/2` with height `H(s)`: the meniscus shape of
//! `profile.rs` (a bump on the chord, apex at 40–60 % of the width, flank
//! exponents 1.8–3), with the centre meandering by up to ±0.6 mm and the
//! width (8–13 mm) and height (1–2.5 mm) varying slowly along the seam
//! (sinusoids of up to 1 mm and 0.25 mm, wavelengths 60–160 mm).
//!
//! The robot carries the profiler along the seam at [`SPEED_MM_S`], one
//! profile every [`STATION_SPACING_MM`]. The tool frame is the grinding
//! wheel's TCP: `z` toward the work, `x` along the travel; the profiler's
//! light plane cuts the weld 30–50 mm ahead of it (the paper's bracket holds
//! the sensor beside the wheel), and `tool_from_camera` is that mount with up
//! to 1° and 1 mm of drawn misalignment. The light plane leans from the
//! cross-section by a drawn roll, pitch and yaw (±3°, shift 1: ±6°) plus a
//! slow wobble of 1°, and the seam wanders in the profile by ±1 mm across and
//! ±2 mm in range: what a robot following a taught path does. Each profile is
//! sampled like `profile.rs` does ([`profiler_scan`]: pitch 0.05–0.1 mm, σ
//! 0.005–0.02 mm, rare dropouts; shift 1: σ 0.03 mm, 1 % dropouts, spikes at
//! [`SPIKE_RATE`] and 1–3 dropout runs of [`DROPOUT_RUN_MIN_MM`]–
//! [`DROPOUT_RUN_MAX_MM`], as in `profile.rs`).
//!
//! Pose noise (optional): the recorded `base_from_tool` is the true one
//! composed on the tool side with a random rigid motion, `T_rec = T_true ·
//! (exp([ω]×), τ)`, `ω` and `τ` isotropic Gaussians with σ
//! [`POSE_NOISE_DEG`] (per axis, degrees) and [`POSE_NOISE_MM`] (per axis,
//! mm), independent per profile. It is drawn from its own random stream, so a
//! set with noise holds the same profiles as the set without it.
//!
//! Truth is exact from the model: per profile, the cross-section at the
//! station where the light plane crosses the centreline, the two toes and the
//! crest in the base frame, the width (toe to toe) and height (largest
//! distance from the toe–toe chord, here the cap's `H`), the seam's tangent
//! and normal. Randomness: seam-wide draws from stream 0 of the seed, profile
//! `i` from stream `i + 1`, its pose noise from stream `NOISE_STREAM + i`.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use features::calib::Pose;
use features::calib::hand_eye::PlaneFrame;
use features::camera::{Calibration, Camera, LaserPlane, RigidTransform};
use nalgebra::{Rotation3, Vector3};
use rand::Rng;
use serde::{Deserialize, Serialize};

use super::noise::{gauss, uniform};
use super::profile::{DROPOUT_RUN_MAX_MM, DROPOUT_RUN_MIN_MM, SPIKE_RATE, profiler_scan};
use super::rng_for;
use crate::calib::save_calibration;
use crate::capture::sidecar_path;
use crate::error::write_file;
use crate::profile_csv::write_profile_csv;
use crate::{DataError, Result};

/// The sidecar kind of a seam profile: a bead section (FORMATS.md §2).
pub const SEAM_KIND: &str = "bead";
/// The calibration written beside the profiles: camera, light plane and the
/// true `tool_from_camera`.
pub const SEAM_CALIB_FILE: &str = "calib.toml";
/// The robot poses of the profiles (recorded: with pose noise when asked).
pub const POSES_FILE: &str = "poses.csv";
/// The true robot poses (the same as [`POSES_FILE`] without pose noise).
pub const TRUE_POSES_FILE: &str = "truth-poses.csv";
/// The weld's truth per profile station.
pub const SEAM_TRUTH_FILE: &str = "seam-truth.csv";
/// The header of [`POSES_FILE`]: `base_from_tool`, `X_base = R · X_tool + t`,
/// `R` row-major.
pub const POSES_HEADER: &str = "sequence,timestamp_us,x_mm,y_mm,z_mm,r00,r01,r02,r10,r11,r12,r20,r21,r22";
/// The header of [`SEAM_TRUTH_FILE`].
pub const TRUTH_HEADER: &str = "sequence,s_mm,left_toe_x_mm,left_toe_y_mm,left_toe_z_mm,right_toe_x_mm,right_toe_y_mm,\
right_toe_z_mm,crest_x_mm,crest_y_mm,crest_z_mm,width_mm,height_mm,tangent_x,tangent_y,tangent_z,normal_x,normal_y,normal_z";
/// Distance along the seam between two profiles, mm.
pub const STATION_SPACING_MM: f64 = 0.5;
/// The robot's speed along the seam, mm/s (one profile every 10 ms).
pub const SPEED_MM_S: f64 = 50.0;
/// Timestamp of the first profile, µs.
pub const FIRST_TIMESTAMP_US: i64 = 1_700_000_000_000_000;
/// Radius range of the cylinder of a curved seam, mm.
pub const CYLINDER_RADIUS_MM: (f64, f64) = (300.0, 600.0);
/// Pose noise: σ of each component of the translation error, mm.
pub const POSE_NOISE_MM: f64 = 0.05;
/// Pose noise: σ of each component of the rotation-vector error, degrees.
pub const POSE_NOISE_DEG: f64 = 0.05;
/// Random stream of profile `i`'s pose noise: `NOISE_STREAM + i`.
pub const NOISE_STREAM: u64 = 1 << 32;
/// Fewest profiles of a seam (the reconstruction smooths over windows).
pub const MIN_PROFILES: usize = 20;
/// Most profiles of a seam.
pub const MAX_PROFILES: usize = 100_000;
/// Half-width of the scanned line, mm.
const HALF_SPAN_MM: f64 = 18.0;
/// Range searched on each side of the seam's expected range, mm.
const RANGE_SEARCH_MM: f64 = 15.0;
/// Bisection steps of a range search.
const BISECTIONS: usize = 60;
/// Steepest cap flank allowed at a toe, degrees (a profiler must see it, and
/// `profile.rs` keeps contact angles within 10–65°).
const MAX_FLANK_DEG: f64 = 55.0;
/// Flattest cap flank allowed at a toe, degrees.
const MIN_FLANK_DEG: f64 = 12.0;
/// Tries at drawing a cap within the flank limits.
const CAP_TRIES: usize = 1000;

/// A request for a seam set.
#[derive(Debug, Clone)]
pub struct SeamRequest {
    /// Profiles along the seam ([`MIN_PROFILES`]..=[`MAX_PROFILES`]); the seam
    /// is `(count - 1) · STATION_SPACING_MM` long.
    pub count: usize,
    /// Seed of everything.
    pub seed: u64,
    /// 0: clean profiles and ±3° of plane tilt; 1: noisier, spikes, dropout runs, ±6°.
    pub shift: u8,
    /// A circumferential weld on a cylinder instead of a straight one on a plate.
    pub curved: bool,
    /// Record the poses with noise ([`POSE_NOISE_MM`], [`POSE_NOISE_DEG`]).
    pub pose_noise: bool,
    /// Output directory (created).
    pub out: PathBuf,
}

/// What a profile's sidecar says the weld is, in the light plane's frame
/// where the plane cuts it, and in the cross-section.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SeamProfileTruth {
    /// Width in the weld's cross-section at this profile's station, mm.
    pub width_mm: f64,
    /// Height in the weld's cross-section at this profile's station, mm.
    pub height_mm: f64,
    /// Where the plane crosses the first toe line, `(x_mm, z_mm)`.
    pub start_mm: [f64; 2],
    /// Where the plane crosses the second toe line, `(x_mm, z_mm)`.
    pub end_mm: [f64; 2],
    /// The station: arc length along the seam's centreline, mm.
    pub station_mm: f64,
}

/// The sidecar of a seam profile (`<stem>.json` beside `<stem>.csv`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SeamSidecar {
    /// Always [`SEAM_KIND`].
    pub kind: String,
    /// The calibration, relative to the sidecar.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub calibration: Option<String>,
    /// The profile's place in the scan.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sequence: Option<u64>,
    /// When it was taken, µs.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub timestamp_us: Option<i64>,
    /// The robot's recorded `base_from_tool` when it was taken.
    pub robot_pose: RigidTransform,
    /// Ground truth (simulated profiles).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub truth: Option<SeamProfileTruth>,
}

/// The truth at one profile's station, base frame (mm).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StationTruth {
    /// The profile's sequence number.
    pub sequence: usize,
    /// Arc length along the centreline, mm.
    pub s_mm: f64,
    /// The toe at smaller `v` (across the seam, along `b = n × t`).
    pub left_toe: [f64; 3],
    /// The toe at larger `v`.
    pub right_toe: [f64; 3],
    /// The cap's highest point.
    pub crest: [f64; 3],
    /// Toe-to-toe distance, mm.
    pub width_mm: f64,
    /// Largest distance from the toe–toe chord, mm.
    pub height_mm: f64,
    /// Unit tangent of the seam.
    pub tangent: [f64; 3],
    /// Unit outward normal of the base surface.
    pub normal: [f64; 3],
}

/// What a seam simulation wrote.
#[derive(Debug, Clone)]
pub struct SeamSummary {
    /// The profile CSVs, in scan order.
    pub profiles: Vec<PathBuf>,
    /// The seam's length, mm.
    pub length_mm: f64,
    /// The cylinder's radius of a curved seam, mm.
    pub radius_mm: Option<f64>,
    /// The truth per station (also in [`SEAM_TRUTH_FILE`]).
    pub truth: Vec<StationTruth>,
    /// The true calibration (also in [`SEAM_CALIB_FILE`]).
    pub calibration: Calibration,
}

impl SeamSummary {
    /// The line `simulate seam` prints.
    pub fn line(&self, out: &Path) -> String {
        let shape = match self.radius_mm {
            Some(r) => format!("a circumferential weld on a cylinder of radius {r:.1} mm"),
            None => "a straight weld on a plate".into(),
        };
        format!(
            "wrote {} profiles along {:.1} mm of {shape} to {} (poses in {}, truth in {})",
            self.profiles.len(),
            self.length_mm,
            out.display(),
            out.join(POSES_FILE).display(),
            out.join(SEAM_TRUTH_FILE).display()
        )
    }
}

/// A slow sinusoid `mean + amp · sin(2π s / wavelength + phase)`.
#[derive(Debug, Clone, Copy)]
struct Wave {
    mean: f64,
    amp: f64,
    wavelength: f64,
    phase: f64,
}

impl Wave {
    fn draw<R: Rng>(rng: &mut R, mean: (f64, f64), amp: f64, wavelength: (f64, f64)) -> Self {
        Self {
            mean: uniform(rng, mean.0, mean.1),
            amp: uniform(rng, 0.0, amp),
            wavelength: uniform(rng, wavelength.0, wavelength.1),
            phase: uniform(rng, 0.0, std::f64::consts::TAU),
        }
    }

    fn at(&self, s: f64) -> f64 {
        self.mean + self.amp * (std::f64::consts::TAU * s / self.wavelength + self.phase).sin()
    }

    fn max(&self) -> f64 {
        self.mean + self.amp
    }

    fn min(&self) -> f64 {
        self.mean - self.amp
    }
}

/// The cap along the seam.
#[derive(Debug, Clone, Copy)]
struct Cap {
    width: Wave,
    height: Wave,
    centre: Wave,
    apex: f64,
    expo_s: f64,
    expo_e: f64,
}

impl Cap {
    fn draw<R: Rng>(rng: &mut R) -> Self {
        let mut cap = Self::candidate(rng);
        for _ in 0..CAP_TRIES {
            if cap.flanks_ok() {
                break;
            }
            cap = Self::candidate(rng);
        }
        cap
    }

    fn candidate<R: Rng>(rng: &mut R) -> Self {
        Self {
            width: Wave::draw(rng, (8.0, 13.0), 1.0, (60.0, 160.0)),
            height: Wave::draw(rng, (1.0, 2.5), 0.25, (60.0, 160.0)),
            centre: Wave { mean: 0.0, ..Wave::draw(rng, (0.0, 0.0), 0.6, (80.0, 200.0)) },
            apex: uniform(rng, 0.4, 0.6),
            expo_s: uniform(rng, 1.8, 3.0),
            expo_e: uniform(rng, 1.8, 3.0),
        }
    }

    /// The flank slopes at the toes stay within [`MIN_FLANK_DEG`]–[`MAX_FLANK_DEG`]
    /// over the drawn ranges of width and height.
    fn flanks_ok(&self) -> bool {
        let steep = |h: f64, w: f64| {
            let s = (h * self.expo_s / (self.apex * w)).atan().to_degrees();
            let e = (h * self.expo_e / ((1.0 - self.apex) * w)).atan().to_degrees();
            (s, e)
        };
        let (s_hi, e_hi) = steep(self.height.max(), self.width.min());
        let (s_lo, e_lo) = steep(self.height.min(), self.width.max());
        s_hi.max(e_hi) <= MAX_FLANK_DEG && s_lo.min(e_lo) >= MIN_FLANK_DEG
    }

    /// The bump on the chord, 0 at the toes and 1 at the apex (`profile.rs`'s shape).
    fn shape(&self, xi: f64) -> f64 {
        if !(0.0..=1.0).contains(&xi) {
            0.0
        } else if xi < self.apex {
            1.0 - ((self.apex - xi) / self.apex).powf(self.expo_s)
        } else {
            1.0 - ((xi - self.apex) / (1.0 - self.apex)).powf(self.expo_e)
        }
    }

    /// The toes' `v` at station `s`.
    fn toes(&self, s: f64) -> (f64, f64) {
        let (c, w) = (self.centre.at(s), self.width.at(s));
        (c - 0.5 * w, c + 0.5 * w)
    }

    /// Height of the cap above the base surface at `(s, v)`.
    fn h(&self, s: f64, v: f64) -> f64 {
        let (lo, hi) = self.toes(s);
        self.height.at(s) * self.shape((v - lo) / (hi - lo))
    }
}

/// The base surface and the seam's centreline on it.
#[derive(Debug, Clone, Copy)]
enum Base {
    /// A plate: centreline `origin + s · t`, normal `n`, across `b = n × t`.
    Plate { origin: Vector3<f64>, t: Vector3<f64>, n: Vector3<f64> },
    /// A cylinder of axis `axis` through `centre`: the centreline is the
    /// circle at angle `phi0 + s / radius` in the plane spanned by `u1`, `u2`.
    Cylinder { centre: Vector3<f64>, axis: Vector3<f64>, u1: Vector3<f64>, u2: Vector3<f64>, radius: f64, phi0: f64 },
}

/// A station's centreline point and axes `(c, t, b, n)`.
type SeamFrame = (Vector3<f64>, Vector3<f64>, Vector3<f64>, Vector3<f64>);

impl Base {
    fn frame(&self, s: f64) -> SeamFrame {
        match *self {
            Base::Plate { origin, t, n } => (origin + t * s, t, n.cross(&t), n),
            Base::Cylinder { centre, axis, u1, u2, radius, phi0 } => {
                let phi = phi0 + s / radius;
                let n = u1 * phi.cos() + u2 * phi.sin();
                let t = -u1 * phi.sin() + u2 * phi.cos();
                (centre + n * radius, t, axis, n)
            }
        }
    }

    /// Seam coordinates `(s, v, h)` of a point.
    fn coords(&self, p: &Vector3<f64>) -> (f64, f64, f64) {
        match *self {
            Base::Plate { origin, t, n } => {
                let d = p - origin;
                (d.dot(&t), d.dot(&n.cross(&t)), d.dot(&n))
            }
            Base::Cylinder { centre, axis, u1, u2, radius, phi0 } => {
                let d = p - centre;
                let v = d.dot(&axis);
                let radial = d - axis * v;
                let phi = radial.dot(&u2).atan2(radial.dot(&u1));
                (radius * (phi - phi0), v, radial.norm() - radius)
            }
        }
    }

    fn radius(&self) -> Option<f64> {
        match *self {
            Base::Plate { .. } => None,
            Base::Cylinder { radius, .. } => Some(radius),
        }
    }
}

/// The set-wide draws.
#[derive(Debug, Clone)]
struct Rig {
    camera: Camera,
    plane: LaserPlane,
    /// `camera_from_laserplane`: the plane frame as a pose (`x`, `z`, normal as columns).
    camera_from_plane: Pose,
    tool_from_camera: Pose,
    /// Where the plane's view centre is, in the plane frame.
    aim: [f64; 2],
    base: Base,
    cap: Cap,
    /// Plane tilt from the cross-section (roll about t, pitch about b, yaw about n), radians.
    tilt: [Wave; 3],
    /// The seam's wander in the profile, across (x) and in range (z), mm.
    wander: [Wave; 2],
    pitch: f64,
    noise: f64,
    dropout: f64,
}

/// The light plane's frame as a pose: `X_cam = origin + x · x_axis + z · z_axis + w · normal`.
fn plane_pose(frame: &PlaneFrame) -> Pose {
    let m = nalgebra::Matrix3::from_columns(&[frame.x_axis, frame.z_axis, frame.normal]);
    Pose { rotation: Rotation3::from_matrix_unchecked(m), translation: frame.origin }
}

fn draw_rig<R: Rng>(rng: &mut R, req: &SeamRequest) -> Result<Rig> {
    let f = uniform(rng, 690.0, 740.0);
    let camera = Camera {
        width: 640,
        height: 480,
        fx: f,
        fy: f,
        cx: 319.5 + uniform(rng, -5.0, 5.0),
        cy: 239.5 + uniform(rng, -5.0, 5.0),
        distortion: vec![0.0; 5],
    };
    let (plane, through) = super::target::draw_rig_sheet(rng, 100.0);
    let frame = PlaneFrame::of(&plane).map_err(|e| DataError::dataset(&req.out, e.to_string()))?;
    let camera_from_plane = plane_pose(&frame);
    let aim = frame.to_plane(&through);
    // The nominal mount: the plane's normal along the tool's x (the travel),
    // its range axis along the tool's z, the aim point `lookahead` ahead of the TCP.
    let lookahead = uniform(rng, 30.0, 50.0);
    let r_tp = nalgebra::Matrix3::from_columns(&[Vector3::y(), Vector3::z(), Vector3::x()]);
    let r_tp = Rotation3::from_matrix_unchecked(r_tp);
    let tool_from_plane = Pose {
        rotation: r_tp,
        translation: Vector3::new(lookahead, 0.0, 0.0) - r_tp * Vector3::new(aim[0], aim[1], 0.0),
    };
    let misalign = Pose {
        rotation: Rotation3::new(Vector3::new(gauss(rng), gauss(rng), gauss(rng)) * (0.5f64.to_radians())),
        translation: Vector3::new(uniform(rng, -1.0, 1.0), uniform(rng, -1.0, 1.0), uniform(rng, -1.0, 1.0)),
    };
    let tool_from_camera = misalign.compose(&tool_from_plane).compose(&camera_from_plane.inverse());
    let yaw = uniform(rng, -std::f64::consts::PI, std::f64::consts::PI);
    let along = Vector3::new(yaw.cos(), yaw.sin(), 0.0);
    let base = if req.curved {
        let radius = uniform(rng, CYLINDER_RADIUS_MM.0, CYLINDER_RADIUS_MM.1);
        let length = (req.count.saturating_sub(1)) as f64 * STATION_SPACING_MM;
        // The seam runs over the top of the cylinder, centred on it.
        let phi0 = std::f64::consts::FRAC_PI_2 + 0.5 * length / radius;
        let axis = along;
        let u1 = Vector3::z().cross(&axis);
        let centre = Vector3::new(uniform(rng, 500.0, 700.0), uniform(rng, -100.0, 100.0), 100.0 - radius);
        Base::Cylinder { centre, axis, u1, u2: Vector3::z(), radius, phi0 }
    } else {
        let origin = Vector3::new(uniform(rng, 500.0, 600.0), uniform(rng, -100.0, 100.0), uniform(rng, 50.0, 150.0));
        Base::Plate { origin, t: along, n: Vector3::z() }
    };
    let cap = Cap::draw(rng);
    let max_tilt = if req.shift > 0 { 6.0f64 } else { 3.0 };
    let tilt = [0, 1, 2].map(|_| {
        let w = Wave::draw(rng, (-max_tilt, max_tilt), 1.0, (50.0, 150.0));
        Wave { mean: w.mean.to_radians(), amp: w.amp.to_radians(), ..w }
    });
    let wander = [Wave::draw(rng, (0.0, 0.0), 1.0, (40.0, 120.0)), Wave::draw(rng, (0.0, 0.0), 2.0, (40.0, 120.0))];
    let pitch = uniform(rng, 0.05, 0.1);
    let (noise, dropout) =
        if req.shift > 0 { (0.03, 0.01) } else { (uniform(rng, 0.005, 0.02), uniform(rng, 0.0, 0.005)) };
    Ok(Rig { camera, plane, camera_from_plane, tool_from_camera, aim, base, cap, tilt, wander, pitch, noise, dropout })
}

/// The true `base_from_laserplane` of the profile at station `s`.
fn base_from_plane(rig: &Rig, s: f64) -> Pose {
    let (c, t, b, n) = rig.base.frame(s);
    let seam = Rotation3::from_matrix_unchecked(nalgebra::Matrix3::from_columns(&[t, b, n]));
    let [roll, pitch, yaw] = rig.tilt.map(|w| w.at(s));
    let tilt = Rotation3::from_axis_angle(&Vector3::z_axis(), yaw)
        * Rotation3::from_axis_angle(&Vector3::y_axis(), pitch)
        * Rotation3::from_axis_angle(&Vector3::x_axis(), roll);
    // Plane axes in seam coordinates: x = -b, z (range) = -n, normal = t.
    let nominal = nalgebra::Matrix3::from_columns(&[-Vector3::y(), -Vector3::z(), Vector3::x()]);
    let rotation = seam * tilt * Rotation3::from_matrix_unchecked(nominal);
    let at = Vector3::new(rig.aim[0] + rig.wander[0].at(s), rig.aim[1] + rig.wander[1].at(s), 0.0);
    Pose { rotation, translation: c - rotation * at }
}

/// The range `z` at which the plane's line at `x` meets the weld, or NaN.
fn range_at(rig: &Rig, pose: &Pose, x: f64, z_mid: f64) -> f64 {
    let gap = |z: f64| {
        let (s, v, h) = rig.base.coords(&pose.apply(&Vector3::new(x, z, 0.0)));
        h - rig.cap.h(s, v)
    };
    let (mut lo, mut hi) = (z_mid - RANGE_SEARCH_MM, z_mid + RANGE_SEARCH_MM);
    // Above the surface near the sensor, below it far away.
    if !(gap(lo) > 0.0 && gap(hi) < 0.0) {
        return f64::NAN;
    }
    for _ in 0..BISECTIONS {
        let mid = 0.5 * (lo + hi);
        if gap(mid) > 0.0 {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    0.5 * (lo + hi)
}

/// Where the plane `pose` crosses the toe at `v = toe(s)`, in the plane frame:
/// a root of the toe point's signed distance to the plane near station `s0`.
fn toe_in_plane(rig: &Rig, pose: &Pose, s0: f64, first: bool) -> [f64; 2] {
    let point = |s: f64| {
        let (c, _, b, _) = rig.base.frame(s);
        let (lo, hi) = rig.cap.toes(s);
        c + b * if first { lo } else { hi }
    };
    let local = |s: f64| pose.inverse().apply(&point(s));
    let (mut lo, mut hi) = (s0 - 20.0, s0 + 20.0);
    let sign = local(hi).z > local(lo).z;
    for _ in 0..BISECTIONS {
        let mid = 0.5 * (lo + hi);
        if (local(mid).z > 0.0) == sign {
            hi = mid;
        } else {
            lo = mid;
        }
    }
    let q = local(0.5 * (lo + hi));
    [q.x, q.y]
}

fn station_truth(rig: &Rig, i: usize, s: f64) -> StationTruth {
    let (c, t, b, n) = rig.base.frame(s);
    let (lo, hi) = rig.cap.toes(s);
    let w = hi - lo;
    let crest_v = lo + rig.cap.apex * w;
    let h = rig.cap.height.at(s);
    let arr = |p: Vector3<f64>| [p.x, p.y, p.z];
    StationTruth {
        sequence: i,
        s_mm: s,
        left_toe: arr(c + b * lo),
        right_toe: arr(c + b * hi),
        crest: arr(c + b * crest_v + n * h),
        width_mm: w,
        height_mm: h,
        tangent: arr(t),
        normal: arr(n),
    }
}

/// Shift-1 corruption with `profile.rs`'s constants: spikes of 0.2–2 mm at
/// [`SPIKE_RATE`], then 1–3 dropout runs.
fn corrupt<R: Rng>(points: &mut [Option<[f64; 2]>], pitch: f64, rng: &mut R) {
    for q in points.iter_mut().flatten() {
        if rng.random::<f64>() < SPIKE_RATE {
            let sign = if rng.random::<bool>() { 1.0 } else { -1.0 };
            q[1] += sign * uniform(rng, 0.2, 2.0);
        }
    }
    for _ in 0..rng.random_range(1..=3) {
        let len = (uniform(rng, DROPOUT_RUN_MIN_MM, DROPOUT_RUN_MAX_MM) / pitch).ceil() as usize;
        let at = rng.random_range(0..points.len().max(1));
        for q in points.iter_mut().skip(at).take(len) {
            *q = None;
        }
    }
}

/// A random rigid motion with σ [`POSE_NOISE_DEG`] / [`POSE_NOISE_MM`] per axis.
fn pose_noise<R: Rng>(rng: &mut R) -> Pose {
    let w = Vector3::new(gauss(rng), gauss(rng), gauss(rng)) * POSE_NOISE_DEG.to_radians();
    let t = Vector3::new(gauss(rng), gauss(rng), gauss(rng)) * POSE_NOISE_MM;
    Pose { rotation: Rotation3::new(w), translation: t }
}

/// One simulated profile: points, recorded and true `base_from_tool`, truth.
struct Simulated {
    points: Vec<Option<[f64; 2]>>,
    recorded: Pose,
    true_pose: Pose,
    truth: SeamProfileTruth,
}

fn simulate_one(req: &SeamRequest, rig: &Rig, i: usize, s: f64) -> Simulated {
    let mut rng = rng_for(req.seed, i as u64 + 1);
    let plane = base_from_plane(rig, s);
    let z_mid = rig.aim[1] + rig.wander[1].at(s);
    let x_mid = rig.aim[0] + rig.wander[0].at(s);
    let surface = |x: f64| range_at(rig, &plane, x, z_mid);
    let mut points = profiler_scan(
        &surface,
        x_mid - HALF_SPAN_MM,
        x_mid + HALF_SPAN_MM,
        rig.pitch,
        rig.noise,
        rig.dropout,
        &mut rng,
    );
    if req.shift > 0 {
        corrupt(&mut points, rig.pitch, &mut rng);
    }
    let true_pose = plane.compose(&rig.camera_from_plane.inverse()).compose(&rig.tool_from_camera.inverse());
    let recorded = if req.pose_noise {
        true_pose.compose(&pose_noise(&mut rng_for(req.seed, NOISE_STREAM + i as u64)))
    } else {
        true_pose
    };
    let st = station_truth(rig, i, s);
    let truth = SeamProfileTruth {
        width_mm: st.width_mm,
        height_mm: st.height_mm,
        start_mm: toe_in_plane(rig, &plane, s, true),
        end_mm: toe_in_plane(rig, &plane, s, false),
        station_mm: s,
    };
    Simulated { points, recorded, true_pose, truth }
}

/// Appends one pose row of [`POSES_HEADER`].
pub fn push_pose_row(text: &mut String, sequence: usize, timestamp_us: i64, pose: &Pose) {
    let t = pose.translation;
    let m = pose.rotation.matrix();
    let _ = write!(text, "{sequence},{timestamp_us},{:.6},{:.6},{:.6}", t.x, t.y, t.z);
    for r in 0..3 {
        for c in 0..3 {
            let _ = write!(text, ",{:.12}", m[(r, c)]);
        }
    }
    text.push('\n');
}

fn truth_row(text: &mut String, t: &StationTruth) {
    let _ = write!(text, "{},{:.6}", t.sequence, t.s_mm);
    for p in [t.left_toe, t.right_toe, t.crest] {
        let _ = write!(text, ",{:.6},{:.6},{:.6}", p[0], p[1], p[2]);
    }
    let _ = write!(text, ",{:.6},{:.6}", t.width_mm, t.height_mm);
    for p in [t.tangent, t.normal] {
        let _ = write!(text, ",{:.9},{:.9},{:.9}", p[0], p[1], p[2]);
    }
    text.push('\n');
}

/// Simulates a seam set: `seam_NNNNN.csv` profiles with sidecars, [`POSES_FILE`],
/// [`TRUE_POSES_FILE`], [`SEAM_TRUTH_FILE`] and [`SEAM_CALIB_FILE`].
pub fn simulate_seam(req: &SeamRequest) -> Result<SeamSummary> {
    if !(MIN_PROFILES..=MAX_PROFILES).contains(&req.count) {
        return Err(DataError::dataset(
            &req.out,
            format!("asked for {} seam profiles; expected {MIN_PROFILES}..={MAX_PROFILES}", req.count),
        ));
    }
    if req.shift > 1 {
        return Err(DataError::dataset(&req.out, format!("shift {} does not exist; expected 0 or 1", req.shift)));
    }
    std::fs::create_dir_all(&req.out).map_err(|e| DataError::io(&req.out, e))?;
    let rig = draw_rig(&mut rng_for(req.seed, 0), req)?;
    let calibration = Calibration {
        mm_per_px: None,
        camera: rig.camera.clone(),
        laser_planes: vec![rig.plane.clone()],
        tool_from_camera: Some(rig.tool_from_camera.to_rigid()),
    };
    save_calibration(&calibration, &req.out.join(SEAM_CALIB_FILE))?;
    let mut poses = format!("{POSES_HEADER}\n");
    let mut true_poses = format!("{POSES_HEADER}\n");
    let mut truth_text = format!("{TRUTH_HEADER}\n");
    let mut profiles = Vec::with_capacity(req.count);
    let mut truth = Vec::with_capacity(req.count);
    let step_us = (STATION_SPACING_MM / SPEED_MM_S * 1e6).round() as i64;
    for i in 0..req.count {
        let s = i as f64 * STATION_SPACING_MM;
        let sim = simulate_one(req, &rig, i, s);
        let timestamp_us = FIRST_TIMESTAMP_US + i as i64 * step_us;
        let stem = format!("seam_{i:05}");
        let csv = req.out.join(format!("{stem}.csv"));
        write_profile_csv(&csv, &sim.points)?;
        let sidecar = SeamSidecar {
            kind: SEAM_KIND.into(),
            calibration: Some(SEAM_CALIB_FILE.into()),
            sequence: Some(i as u64),
            timestamp_us: Some(timestamp_us),
            robot_pose: sim.recorded.to_rigid(),
            truth: Some(sim.truth),
        };
        let path = sidecar_path(&csv);
        let mut text = serde_json::to_string_pretty(&sidecar).map_err(|e| DataError::parse(&path, e.to_string()))?;
        text.push('\n');
        write_file(&path, text.as_bytes())?;
        push_pose_row(&mut poses, i, timestamp_us, &sim.recorded);
        push_pose_row(&mut true_poses, i, timestamp_us, &sim.true_pose);
        let st = station_truth(&rig, i, s);
        truth_row(&mut truth_text, &st);
        truth.push(st);
        profiles.push(csv);
    }
    write_file(&req.out.join(POSES_FILE), poses.as_bytes())?;
    write_file(&req.out.join(TRUE_POSES_FILE), true_poses.as_bytes())?;
    write_file(&req.out.join(SEAM_TRUTH_FILE), truth_text.as_bytes())?;
    let length_mm = (req.count - 1) as f64 * STATION_SPACING_MM;
    Ok(SeamSummary { profiles, length_mm, radius_mm: rig.base.radius(), truth, calibration })
}

/// Reads a [`SEAM_TRUTH_FILE`] back.
pub fn load_seam_truth(path: &Path) -> Result<Vec<StationTruth>> {
    let text = std::fs::read_to_string(path).map_err(|e| DataError::io(path, e))?;
    let mut lines = text.lines();
    if lines.next().map(str::trim) != Some(TRUTH_HEADER) {
        return Err(DataError::parse(path, format!("expected the header `{TRUTH_HEADER}`")));
    }
    let mut out = Vec::new();
    for (k, line) in lines.enumerate().filter(|(_, l)| !l.trim().is_empty()) {
        let v: Vec<f64> = line
            .split(',')
            .map(|f| f.trim().parse::<f64>())
            .collect::<std::result::Result<_, _>>()
            .map_err(|e| DataError::parse(path, format!("line {}: {e}", k + 2)))?;
        let Some(v) = v.get(..19) else {
            return Err(DataError::parse(path, format!("line {}: expected 19 fields", k + 2)));
        };
        let p = |j: usize| [v[j], v[j + 1], v[j + 2]];
        out.push(StationTruth {
            sequence: v[0] as usize,
            s_mm: v[1],
            left_toe: p(2),
            right_toe: p(5),
            crest: p(8),
            width_mm: v[11],
            height_mm: v[12],
            tangent: p(13),
            normal: p(16),
        });
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::calib::load_calibration;
    use crate::profile_csv::read_profile_csv;

    type TestResult = std::result::Result<(), Box<dyn std::error::Error>>;

    fn v3(a: [f64; 3]) -> Vector3<f64> {
        Vector3::new(a[0], a[1], a[2])
    }

    /// The profiles lie on the true weld: each point, mapped through the
    /// recorded pose, the calibration's hand-eye and the plane frame, is on
    /// the modelled surface; the sidecar's toes map onto the truth's toe
    /// lines; a noisy set holds the same profiles with other poses.
    #[test]
    fn profiles_chain_to_the_true_weld() -> TestResult {
        for curved in [false, true] {
            let dir = tempfile::tempdir()?;
            let req = SeamRequest { count: 40, seed: 3, shift: 0, curved, pose_noise: false, out: dir.path().into() };
            let sum = simulate_seam(&req)?;
            assert_eq!(sum.profiles.len(), 40);
            assert_eq!(sum.radius_mm.is_some(), curved);
            let cal = load_calibration(&dir.path().join(SEAM_CALIB_FILE))?;
            let x = Pose::from_rigid(cal.tool_from_camera.as_ref().ok_or("no hand-eye")?);
            let frame = plane_pose(&PlaneFrame::of(cal.main_plane()?)?);
            let truth = load_seam_truth(&dir.path().join(SEAM_TRUTH_FILE))?;
            assert_eq!(truth.len(), 40);
            let rig = draw_rig(&mut rng_for(3, 0), &req)?;
            for (csv, t) in sum.profiles.iter().zip(&truth) {
                let side: SeamSidecar = serde_json::from_str(&std::fs::read_to_string(sidecar_path(csv))?)?;
                let chain = Pose::from_rigid(&side.robot_pose).compose(&x).compose(&frame);
                let pts: Vec<[f64; 2]> = read_profile_csv(csv)?.into_iter().flatten().collect();
                assert!(pts.len() > 300, "{} points", pts.len());
                let mut worst = 0.0f64;
                for p in &pts {
                    let (s, v, h) = rig.base.coords(&chain.apply(&Vector3::new(p[0], p[1], 0.0)));
                    worst = worst.max((h - rig.cap.h(s, v)).abs());
                }
                // σ ≤ 0.02 mm along a ray within a few degrees of the normal.
                assert!(worst < 0.12, "{}: a point {worst} mm off the weld", csv.display());
                let pt = side.truth.ok_or("no truth")?;
                for (q, toe) in [(pt.start_mm, t.left_toe), (pt.end_mm, t.right_toe)] {
                    let d = (chain.apply(&Vector3::new(q[0], q[1], 0.0)) - v3(toe)).norm();
                    // The plane meets the toe line within a mm of the station.
                    assert!(d < 1.0, "toe {d} mm from the station's");
                }
                let chord = v3(t.right_toe) - v3(t.left_toe);
                assert!((chord.norm() - t.width_mm).abs() < 1e-4);
                assert!(chord.dot(&v3(t.tangent)).abs() < 1e-4 && v3(t.normal).dot(&v3(t.tangent)).abs() < 1e-9);
            }
            let noisy_dir = tempfile::tempdir()?;
            simulate_seam(&SeamRequest { pose_noise: true, out: noisy_dir.path().into(), ..req.clone() })?;
            let name = "seam_00007.csv";
            assert_eq!(std::fs::read(dir.path().join(name))?, std::fs::read(noisy_dir.path().join(name))?);
            let clean = std::fs::read_to_string(dir.path().join(POSES_FILE))?;
            let noisy = std::fs::read_to_string(noisy_dir.path().join(POSES_FILE))?;
            assert_ne!(clean, noisy);
            assert_eq!(clean, std::fs::read_to_string(noisy_dir.path().join(TRUE_POSES_FILE))?);
        }
        Ok(())
    }

    /// The pose noise has the documented σ per axis.
    #[test]
    fn pose_noise_has_its_sigma() {
        let mut rng = rng_for(9, 0);
        let n = 4000;
        let (mut t2, mut w2) = (0.0, 0.0);
        for _ in 0..n {
            let p = pose_noise(&mut rng);
            t2 += p.translation.norm_squared();
            w2 += p.rotation.scaled_axis().norm_squared();
        }
        let t = (t2 / (3.0 * n as f64)).sqrt();
        let w = (w2 / (3.0 * n as f64)).sqrt().to_degrees();
        assert!((t - POSE_NOISE_MM).abs() < 0.003 && (w - POSE_NOISE_DEG).abs() < 0.003, "{t} mm {w} deg");
    }

    #[test]
    fn bad_requests_are_errors() -> TestResult {
        let dir = tempfile::tempdir()?;
        let req = SeamRequest { count: 5, seed: 1, shift: 0, curved: false, pose_noise: false, out: dir.path().into() };
        assert!(simulate_seam(&req).is_err_and(|e| e.to_string().contains("20..=")));
        assert!(
            simulate_seam(&SeamRequest { count: 30, shift: 2, ..req })
                .is_err_and(|e| e.to_string().contains("shift 2"))
        );
        Ok(())
    }
}
