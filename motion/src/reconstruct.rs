//! The weld in 3-D from a buffer of laser profiles and robot poses, after
//! Ge et al., "A Efficient System based on Model Segmentation for Weld Seam
//! Grinding Robot", §3.2–3.3 (each section segmented and buffered, "combined
//! with the robot position" into the weld's 3-D shape) and §4.2 (the seam's
//! pose, Eq. 8–13, in [`crate::seam_frame`]).
//!
//! Per profile ([`Reconstructor::push`]): the section is segmented by
//! `features::profile::segment_profile`'s method (the single-profile
//! measurement, through a `ProfileSegmenter` that keeps its buffers) and
//! its start and end (the toes) and crest are mapped into the base frame by
//! `base_from_tool · tool_from_camera · camera_from_laserplane` (the laser
//! plane's frame of FORMATS.md §5). A profile whose segmentation fails is
//! skipped and reported, never fatal; a pose that is not a rotation is an
//! error.
//!
//! Along the seam ([`Reconstructor::finish`]):
//! 1. The station parameter `s`: the toes' midpoints are smoothed over the
//!    profile index (local quadratic, tricube weights, a window of
//!    [`ReconstructParams::smoothing_mm`] converted to profiles by the median
//!    spacing) and `s` is the arc length of the smoothed midpoints.
//! 2. Toe, crest and midpoint lines and the per-profile width and height are
//!    smoothed over `s` by local quadratic regression within ±`smoothing_mm`
//!    (at least [`MIN_WINDOW`] profiles; near the ends of the seam the window
//!    reaches inward to hold as many profiles as an inner one; the crest line
//!    written, which the grinding path follows, over [`CREST_WIDEN`] times the
//!    window, while the height is read on the crest of the window). Robustly: a profile whose toe,
//!    crest, width or height lies more than `outlier_k` median residuals (and
//!    at least `outlier_floor_mm`) from the smoothed lines is dropped and
//!    reported, and the lines are fitted again ([`ROBUST_PASSES`] passes).
//! 3. At each kept profile's station: the seam direction `r` is the midpoint
//!    line's derivative (Eq. 8); the cross-section is the plane through the
//!    midpoint normal to `r`; each smoothed line is carried along its own
//!    tangent into that plane; the width is the toe-to-toe distance there,
//!    the height the crest's distance from the toe–toe chord there (so a
//!    laser plane that leans from the cross-section costs nothing); the seam
//!    frame (Eq. 9–10) from `r` and the toe chord. The per-profile width and
//!    height, read in the cross-section, are kept too (`*_raw_mm`).
//!
//! Contract: poses `X_base = R · X_tool + t` in mm, profiles `(x, z)` in the
//! laser-plane frame in mm, in scan order along the seam (one direction, no
//! reversal). On simulated seams (`data::sim::seam`, 400 profiles 0.5 mm
//! apart, pose noise 0.05 mm / 0.05° per axis) the toe lines are within 0.1
//! mm of the truth and width and height along the seam within the
//! single-profile accuracy (figures in docs/motion.md). Fewer than
//! [`ReconstructParams::min_profiles`] usable profiles is an error.

use features::calib::Pose;
use features::calib::hand_eye::PlaneFrame;
use features::camera::LaserPlane;
use features::profile::{ProfileParams, ProfileSegmentation, ProfileSegmenter};
use nalgebra::{Matrix3, Rotation3, Vector3};
use serde::Serialize;

use crate::seam_frame::{SeamAngles, SeamFrame, check_pose, check_pose_with, vec3};
use crate::{MotionError, Result};

/// Default half-width of the smoothing window along the seam, mm.
pub const DEFAULT_SMOOTHING_MM: f64 = 10.0;
/// Default outlier factor: residuals above this many times the median residual.
pub const DEFAULT_OUTLIER_K: f64 = 6.0;
/// Default smallest residual that makes a profile an outlier, mm.
pub const DEFAULT_OUTLIER_FLOOR_MM: f64 = 0.3;
/// Default fewest usable profiles of a weld.
pub const DEFAULT_MIN_PROFILES: usize = 5;
/// Fewest profiles in a smoothing window (the window widens to hold them).
pub const MIN_WINDOW: usize = 8;
/// Fit-and-reject passes of the robust smoothing.
pub const ROBUST_PASSES: usize = 3;
/// Default largest difference between a profile's and its pose's timestamps, µs.
pub const DEFAULT_TIME_TOL_US: i64 = 1000;
/// The crest line is smoothed over this many times the window: across a
/// flat cap top the crest is the least defined point of a section (it
/// wanders across the seam by tenths of a mm between sections), and the
/// grinding path follows it. The height is read on the crest smoothed over
/// the window itself (a wider one would bias it where the height varies).
pub const CREST_WIDEN: f64 = 2.0;
/// Growth of a smoothing window that holds too few profiles.
const WIDEN: f64 = 1.5;
/// Channels smoothed together: first toe, second toe, crest, midpoint (3 each), width, height.
const CHANNELS: usize = 14;

/// Parameters of the reconstruction.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReconstructParams {
    /// The single-profile segmentation (default: `ProfileParams::default()`, the robust method).
    pub segmentation: ProfileParams,
    /// Half-width of the smoothing window along the seam, mm. Default [`DEFAULT_SMOOTHING_MM`] (10).
    pub smoothing_mm: f64,
    /// Outlier factor. Default [`DEFAULT_OUTLIER_K`] (6).
    pub outlier_k: f64,
    /// Smallest outlier residual, mm. Default [`DEFAULT_OUTLIER_FLOOR_MM`] (0.3).
    pub outlier_floor_mm: f64,
    /// Fewest usable profiles. Default [`DEFAULT_MIN_PROFILES`] (5).
    pub min_profiles: usize,
}

impl Default for ReconstructParams {
    fn default() -> Self {
        Self {
            segmentation: ProfileParams::default(),
            smoothing_mm: DEFAULT_SMOOTHING_MM,
            outlier_k: DEFAULT_OUTLIER_K,
            outlier_floor_mm: DEFAULT_OUTLIER_FLOOR_MM,
            min_profiles: DEFAULT_MIN_PROFILES,
        }
    }
}

impl ReconstructParams {
    /// Checks every parameter; the error names it.
    pub fn validate(&self) -> Result<()> {
        self.segmentation.validate().map_err(|e| MotionError::param("segmentation", e.to_string()))?;
        let positive = |name: &str, x: f64| {
            if x > 0.0 && x.is_finite() {
                Ok(())
            } else {
                Err(MotionError::param(name, format!("{x}; expected a finite value > 0")))
            }
        };
        positive("smoothing_mm", self.smoothing_mm)?;
        positive("outlier_k", self.outlier_k)?;
        positive("outlier_floor_mm", self.outlier_floor_mm)?;
        if self.min_profiles < 3 {
            return Err(MotionError::param("min_profiles", format!("{}; expected at least 3", self.min_profiles)));
        }
        Ok(())
    }
}

/// The profiler's mount: `tool_from_camera` (hand-eye) and the light plane's frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Mount {
    tool_from_plane: Pose,
}

impl Mount {
    /// The mount of a hand-eye result and the light plane the profiles are in.
    pub fn new(tool_from_camera: &Pose, plane: &LaserPlane) -> Result<Self> {
        check_pose(tool_from_camera, "tool_from_camera")?;
        let f = PlaneFrame::of(plane).map_err(|e| MotionError::input("laser plane", e.to_string()))?;
        let camera_from_plane = Pose {
            rotation: Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[f.x_axis, f.z_axis, f.normal])),
            translation: f.origin,
        };
        Ok(Self { tool_from_plane: tool_from_camera.compose(&camera_from_plane) })
    }

    /// `base_from_laserplane` for a robot pose.
    pub fn base_from_plane(&self, base_from_tool: &Pose) -> Pose {
        base_from_tool.compose(&self.tool_from_plane)
    }
}

/// A profile point `(x, z)` in the base frame, through `base_from_laserplane`.
pub fn plane_point(base_from_plane: &Pose, p: [f64; 2]) -> Vector3<f64> {
    base_from_plane.apply(&Vector3::new(p[0], p[1], 0.0))
}

/// One profile measured and put in the base frame (mm).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ProfileMeasure {
    /// The profile's place in the input.
    pub index: usize,
    /// The weld's start (the first toe along the laser line).
    pub first_toe: [f64; 3],
    /// The weld's end (the second toe).
    pub second_toe: [f64; 3],
    /// The crest.
    pub crest: [f64; 3],
    /// Unit vector from the weld toward the sensor (the plane's `-z`).
    pub toward_sensor: [f64; 3],
    /// Width in the laser plane (Eq. 4), mm.
    pub width_plane_mm: f64,
    /// Height in the laser plane, mm.
    pub height_plane_mm: f64,
}

fn arr(v: &Vector3<f64>) -> [f64; 3] {
    [v.x, v.y, v.z]
}

/// A segmentation mapped into the base frame (the per-profile work without
/// the segmentation itself).
pub fn map_segmentation(index: usize, seg: &ProfileSegmentation, base_from_plane: &Pose) -> ProfileMeasure {
    ProfileMeasure {
        index,
        first_toe: arr(&plane_point(base_from_plane, seg.start_mm)),
        second_toe: arr(&plane_point(base_from_plane, seg.end_mm)),
        crest: arr(&plane_point(base_from_plane, seg.crest_mm)),
        // The plane pose's second axis is the profile's z (the range, away from the sensor).
        toward_sensor: arr(&-(base_from_plane.rotation * Vector3::y())),
        width_plane_mm: seg.width_mm,
        height_plane_mm: seg.height_mm,
    }
}

/// A profile left out of the weld, and why.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Skipped {
    /// The profile's place in the input.
    pub index: usize,
    /// Why (the segmentation's error, or the outlier's residual).
    pub reason: String,
}

/// The weld at one station (one kept profile), base frame (mm).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Station {
    /// The profile's place in the input.
    pub index: usize,
    /// Arc length along the seam from the first kept profile, mm.
    pub s_mm: f64,
    /// The seam frame (Eq. 8–10) at the midpoint between the toes.
    pub frame: SeamFrame,
    /// The paper's Euler angles of the frame's `n` (Eq. 11–13).
    pub angles: SeamAngles,
    /// The first toe line in the cross-section.
    pub first_toe: [f64; 3],
    /// The second toe line in the cross-section.
    pub second_toe: [f64; 3],
    /// The crest line in the cross-section.
    pub crest: [f64; 3],
    /// Toe-to-toe distance in the cross-section, smoothed lines, mm.
    pub width_mm: f64,
    /// Crest's distance from the toe–toe chord in the cross-section, smoothed lines, mm.
    pub height_mm: f64,
    /// This profile's own width, read in the cross-section, mm.
    pub width_raw_mm: f64,
    /// This profile's own height, read in the cross-section, mm.
    pub height_raw_mm: f64,
}

/// The reconstructed weld.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Weld {
    /// Profiles given.
    pub profiles: usize,
    /// The stations, in scan order.
    pub stations: Vec<Station>,
    /// Profiles left out (failed segmentation, outliers), in input order.
    pub skipped: Vec<Skipped>,
    /// Seam length from the first to the last station, mm.
    pub length_mm: f64,
}

/// Collects profiles and reconstructs the weld (module doc).
#[derive(Debug, Clone)]
pub struct Reconstructor {
    params: ReconstructParams,
    mount: Mount,
    measures: Vec<ProfileMeasure>,
    skipped: Vec<Skipped>,
    next: usize,
    segmenter: ProfileSegmenter,
}

impl Reconstructor {
    /// A reconstructor for one seam.
    pub fn new(params: ReconstructParams, mount: Mount) -> Result<Self> {
        params.validate()?;
        Ok(Self {
            params,
            mount,
            measures: Vec::new(),
            skipped: Vec::new(),
            next: 0,
            segmenter: ProfileSegmenter::new(),
        })
    }

    /// Adds the next profile: segments it and maps it into the base frame. A
    /// failed segmentation is recorded as skipped; a pose that is not a
    /// rotation is an error.
    pub fn push(&mut self, points: &[Option<[f64; 2]>], base_from_tool: &Pose) -> Result<()> {
        // The pose first: a bad one is not worth a segmentation.
        self.check_pose(base_from_tool)?;
        let seg = self.segmenter.segment(points, &self.params.segmentation);
        self.add(seg.as_ref(), base_from_tool);
        Ok(())
    }

    /// Adds the next profile by its segmentation's outcome (from
    /// [`segment_buffer`]): as [`Reconstructor::push`] after the segmentation.
    pub fn push_segmented(
        &mut self,
        seg: std::result::Result<&ProfileSegmentation, &features::FeatureError>,
        base_from_tool: &Pose,
    ) -> Result<()> {
        self.check_pose(base_from_tool)?;
        self.add(seg, base_from_tool);
        Ok(())
    }

    /// The segmentation parameters.
    pub fn params(&self) -> &ReconstructParams {
        &self.params
    }

    /// Adds the next profile's segmentation (already computed).
    pub fn push_segmentation(&mut self, seg: &ProfileSegmentation, base_from_tool: &Pose) -> Result<()> {
        self.push_segmented(Ok(seg), base_from_tool)
    }

    /// The next profile's pose checked as a rotation, the error naming the profile.
    fn check_pose(&self, base_from_tool: &Pose) -> Result<()> {
        let index = self.next;
        check_pose_with(base_from_tool, || format!("profile {index}: robot pose"))
    }

    /// Records the next profile (its pose checked): mapped into the base
    /// frame, or skipped when its segmentation failed.
    fn add(&mut self, seg: std::result::Result<&ProfileSegmentation, &features::FeatureError>, base_from_tool: &Pose) {
        let index = self.next;
        match seg {
            Ok(seg) => {
                let plane = self.mount.base_from_plane(base_from_tool);
                self.measures.push(map_segmentation(index, seg, &plane));
            }
            Err(e) => self.skipped.push(Skipped { index, reason: format!("segmentation failed: {e}") }),
        }
        self.next += 1;
    }

    /// Adds a profile that is known to be unusable (a missing file, a bad row).
    pub fn push_skipped(&mut self, reason: impl Into<String>) {
        self.skipped.push(Skipped { index: self.next, reason: reason.into() });
        self.next += 1;
    }

    /// The per-profile measurements so far.
    pub fn measures(&self) -> &[ProfileMeasure] {
        &self.measures
    }

    /// The weld along the seam (module doc).
    pub fn finish(&self) -> Result<Weld> {
        reconstruct(&self.measures, &self.skipped, self.next, &self.params)
    }
}

/// Segments a buffer of profiles on `threads` threads at once (each with its
/// own `ProfileSegmenter`, over a contiguous share of the buffer), the
/// outcomes in the buffer's order: the same as segmenting them one by one
/// (each segmentation depends on its profile alone), in about `1 / threads`
/// of the time. This is how a whole seam keeps up with a profiler: the
/// profiles are independent until [`Reconstructor::finish`]. `threads` 0 or 1
/// segments on the calling thread.
pub fn segment_buffer(
    profiles: &[&[Option<[f64; 2]>]],
    params: &ProfileParams,
    threads: usize,
) -> Vec<std::result::Result<ProfileSegmentation, features::FeatureError>> {
    let run = |share: &[&[Option<[f64; 2]>]]| {
        let mut segmenter = ProfileSegmenter::new();
        share.iter().map(|p| segmenter.segment(p, params)).collect::<Vec<_>>()
    };
    let threads = threads.clamp(1, profiles.len().max(1));
    if threads == 1 {
        return run(profiles);
    }
    let share = profiles.len().div_ceil(threads);
    std::thread::scope(|scope| {
        let handles: Vec<_> = profiles.chunks(share).map(|c| scope.spawn(move || run(c))).collect();
        let mut out = Vec::with_capacity(profiles.len());
        for h in handles {
            match h.join() {
                Ok(v) => out.extend(v),
                // A segmentation that panicked (a bug) panics here, as it would have one by one.
                Err(e) => std::panic::resume_unwind(e),
            }
        }
        out
    })
}

/// Checks that profiles and poses pair up: as many of each, and where both
/// carry a timestamp (µs), within `tol_us` of each other and increasing.
pub fn check_pairing(profile_us: &[Option<i64>], pose_us: &[Option<i64>], tol_us: i64) -> Result<()> {
    if profile_us.len() != pose_us.len() {
        return Err(MotionError::input(
            "profiles and poses",
            format!("{} profiles but {} poses; expected one pose per profile", profile_us.len(), pose_us.len()),
        ));
    }
    let mut last: Option<i64> = None;
    for (k, (a, b)) in profile_us.iter().zip(pose_us).enumerate() {
        if let (Some(a), Some(b)) = (a, b) {
            let gap = a.abs_diff(*b);
            if gap > tol_us.unsigned_abs() {
                return Err(MotionError::input(
                    format!("profile {k}"),
                    format!("taken at {a} µs but its pose at {b} µs, {gap} µs apart; expected at most {tol_us} µs"),
                ));
            }
        }
        if let Some(a) = a {
            if last.is_some_and(|l| *a <= l) {
                return Err(MotionError::input(
                    format!("profile {k}"),
                    format!("taken at {a} µs, not after the profile before it; expected profiles in scan order"),
                ));
            }
            last = Some(*a);
        }
    }
    Ok(())
}

/// A local quadratic fit's value and derivative per channel.
type Fit = ([f64; CHANNELS], [f64; CHANNELS]);

/// The channels of a measure: toes, crest, midpoint, and width and height
/// read in the cross-section normal to `r`.
fn channels(m: &ProfileMeasure, r: &Vector3<f64>) -> [f64; CHANNELS] {
    let (a, b, c) = (vec3(m.first_toe), vec3(m.second_toe), vec3(m.crest));
    let mid = (a + b) * 0.5;
    let (w, h) = cross_section(&a, &b, &c, r);
    [a.x, a.y, a.z, b.x, b.y, b.z, c.x, c.y, c.z, mid.x, mid.y, mid.z, w, h]
}

/// Width and height of toes `a`, `b` and crest `c` projected on the plane normal to `r`.
fn cross_section(a: &Vector3<f64>, b: &Vector3<f64>, c: &Vector3<f64>, r: &Vector3<f64>) -> (f64, f64) {
    let flat = |v: Vector3<f64>| v - r * v.dot(r);
    let chord = flat(b - a);
    let w = chord.norm();
    let rise = flat(c - a);
    let h = if w > 0.0 { (rise - chord * (rise.dot(&chord) / (w * w))).norm() } else { rise.norm() };
    (w, h)
}

/// Weighted local quadratic regression at `t0` over the `active` samples
/// (sorted by `t`), tricube weights within `±h`, widened to hold
/// `min_count` samples (at least [`MIN_WINDOW`]): near the ends of the seam
/// the window reaches further inward, so that an end station is fitted on as
/// many profiles as an inner one. Falls back to a local line, then a mean.
fn local_fit(
    t: &[f64],
    values: &[[f64; CHANNELS]],
    active: &[usize],
    t0: f64,
    h: f64,
    min_count: usize,
) -> Option<Fit> {
    let at = |k: usize| active.get(k).and_then(|&i| t.get(i)).copied().unwrap_or(f64::NAN);
    let mut h = h;
    let (mut lo, mut hi);
    loop {
        lo = active.partition_point(|&i| t.get(i).is_some_and(|x| *x < t0 - h));
        hi = active.partition_point(|&i| t.get(i).is_some_and(|x| *x <= t0 + h));
        let all = lo == 0 && hi == active.len();
        if hi - lo >= min_count.max(MIN_WINDOW) || all {
            break;
        }
        h *= WIDEN;
    }
    // Weights reach zero at the window's edge: keep the edge inside.
    let reach = (lo..hi).map(|k| (at(k) - t0).abs()).fold(0.0, f64::max);
    let h = h.max(reach * 1.0001).max(f64::MIN_POSITIVE);
    let mut s = [0.0f64; 5];
    let mut rhs = [[0.0f64; 3]; CHANNELS];
    for k in lo..hi {
        let (Some(&i), d) = (active.get(k), at(k) - t0) else { continue };
        let Some(v) = values.get(i) else { continue };
        let u = (d.abs() / h).min(1.0);
        let w = (1.0 - u * u * u).powi(3);
        let mut p = w;
        for sk in s.iter_mut() {
            *sk += p;
            p *= d;
        }
        for (r, y) in rhs.iter_mut().zip(v) {
            r[0] += w * y;
            r[1] += w * y * d;
            r[2] += w * y * d * d;
        }
    }
    let quad = Matrix3::new(s[0], s[1], s[2], s[1], s[2], s[3], s[2], s[3], s[4]);
    let mut value = [0.0; CHANNELS];
    let mut slope = [0.0; CHANNELS];
    let scale = s[2].max(f64::MIN_POSITIVE);
    if let Some(inv) = quad.try_inverse().filter(|_| quad.determinant().abs() > 1e-12 * scale.powi(3)) {
        for (c, r) in rhs.iter().enumerate() {
            let beta = inv * Vector3::new(r[0], r[1], r[2]);
            value[c] = beta.x;
            slope[c] = beta.y;
        }
    } else {
        let det = s[0] * s[2] - s[1] * s[1];
        if !(s[0] > 0.0) {
            return None;
        }
        for (c, r) in rhs.iter().enumerate() {
            if det.abs() > 1e-12 * s[0] * s[2].max(f64::MIN_POSITIVE) {
                slope[c] = (s[0] * r[1] - s[1] * r[0]) / det;
                value[c] = (r[0] - slope[c] * s[1]) / s[0];
            } else {
                value[c] = r[0] / s[0];
            }
        }
    }
    Some((value, slope))
}

fn v3(x: &[f64; CHANNELS], at: usize) -> Vector3<f64> {
    Vector3::new(x[at], x[at + 1], x[at + 2])
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v.get(v.len() / 2).copied().unwrap_or(0.0)
}

/// The arc length of the midpoint line smoothed over the profile index
/// (`t`, fitted on the `active` profiles, evaluated at every profile).
fn arc_length(t: &[f64], values: &[[f64; CHANNELS]], active: &[usize], h: f64, count: usize) -> Result<Vec<f64>> {
    let mut s = Vec::with_capacity(t.len());
    let mut prev: Option<Vector3<f64>> = None;
    let mut acc = 0.0;
    for &t0 in t {
        let (v, _) = local_fit(t, values, active, t0, h, count)
            .ok_or_else(|| MotionError::input("profiles", "the midpoint line cannot be fitted"))?;
        let mid = v3(&v, MID);
        if let Some(p) = prev {
            acc += (mid - p).norm();
        }
        prev = Some(mid);
        s.push(acc);
    }
    Ok(s)
}

/// Offsets of the first toe, second toe, crest and midpoint channels.
const FIRST: usize = 0;
const SECOND: usize = 3;
const CREST: usize = 6;
const MID: usize = 9;
const WIDTH: usize = 12;
const HEIGHT: usize = 13;

/// The weld from per-profile measures (module doc).
pub fn reconstruct(
    measures: &[ProfileMeasure],
    skipped: &[Skipped],
    profiles: usize,
    params: &ReconstructParams,
) -> Result<Weld> {
    params.validate()?;
    if measures.len() < params.min_profiles {
        return Err(MotionError::input(
            "profiles",
            format!(
                "{} of {profiles} profiles could be measured; a weld needs at least {}",
                measures.len(),
                params.min_profiles
            ),
        ));
    }
    let n = measures.len();
    let all: Vec<usize> = (0..n).collect();
    // 1. s from the midpoints smoothed over the profile index.
    let index: Vec<f64> = measures.iter().map(|m| m.index as f64).collect();
    let zero = Vector3::zeros();
    let raw: Vec<[f64; CHANNELS]> = measures.iter().map(|m| channels(m, &zero)).collect();
    let spacing = median(
        measures
            .windows(2)
            .map(|w| {
                let (a, b) = (&w[0], &w[1]);
                let mid = |m: &ProfileMeasure| (vec3(m.first_toe) + vec3(m.second_toe)) * 0.5;
                (mid(b) - mid(a)).norm() / (b.index.saturating_sub(a.index)).max(1) as f64
            })
            .collect(),
    );
    let h_index = if spacing > 0.0 { params.smoothing_mm / spacing } else { MIN_WINDOW as f64 };
    // Profiles in a full window: what an end station's window is widened to hold.
    let count = ((2.0 * h_index).floor() as usize + 1).max(MIN_WINDOW);
    let mut s = arc_length(&index, &raw, &all, h_index, count)?;
    // 2. Robust smoothing over s.
    let h = params.smoothing_mm;
    let mut active = all.clone();
    let mut values = raw;
    let mut outlier = vec![None::<f64>; n];
    let mut threshold = f64::INFINITY;
    for pass in 0..ROBUST_PASSES {
        if pass > 0 {
            s = arc_length(&index, &values, &active, h_index, count)?;
        }
        // The cross-section channels need the direction: refresh them from the current fit.
        let mut fits = Vec::with_capacity(n);
        for &s0 in &s {
            fits.push(local_fit(&s, &values, &active, s0, h, count));
        }
        for (k, m) in measures.iter().enumerate() {
            if let Some(Some((_, d))) = fits.get(k) {
                let r = v3(d, MID);
                let r = if r.norm() > 0.0 { r / r.norm() } else { r };
                if let Some(slot) = values.get_mut(k) {
                    *slot = channels(m, &r);
                }
            }
        }
        let mut residual = vec![0.0; n];
        for k in 0..n {
            let (Some(Some((fit, _))), Some(v)) = (fits.get(k), values.get(k)) else { continue };
            let mut worst = 0.0f64;
            for at in [FIRST, SECOND, CREST] {
                worst = worst.max((v3(v, at) - v3(fit, at)).norm());
            }
            for at in [WIDTH, HEIGHT] {
                worst = worst.max((v[at] - fit[at]).abs());
            }
            residual[k] = worst;
        }
        let typical = median(active.iter().filter_map(|&k| residual.get(k).copied()).collect());
        threshold = (params.outlier_k * typical).max(params.outlier_floor_mm);
        let next: Vec<usize> = (0..n).filter(|&k| residual.get(k).is_some_and(|r| *r <= threshold)).collect();
        for k in 0..n {
            outlier[k] = residual.get(k).copied().filter(|r| *r > threshold);
        }
        if next == active || next.len() < params.min_profiles {
            active = if next.len() < params.min_profiles { active } else { next };
            break;
        }
        active = next;
    }
    s = arc_length(&index, &values, &active, h_index, count)?;
    // 3. Stations.
    let mut stations = Vec::with_capacity(active.len());
    let s0 = active.first().and_then(|&k| s.get(k)).copied().unwrap_or(0.0);
    for &k in &active {
        let (Some(m), Some(&sk), Some(v)) = (measures.get(k), s.get(k), values.get(k)) else { continue };
        let (fit, d) = local_fit(&s, &values, &active, sk, h, count).ok_or_else(|| {
            MotionError::input(format!("profile {}", m.index), "the seam lines cannot be fitted here")
        })?;
        let mid = v3(&fit, MID);
        let tangent = v3(&d, MID);
        let r = tangent.try_normalize(0.0).ok_or_else(|| {
            MotionError::input(format!("profile {}", m.index), "the seam does not advance here (zero direction)")
        })?;
        let to_plane = |at: usize| {
            let (p, dp) = (v3(&fit, at), v3(&d, at));
            let along = dp.dot(&r);
            if along.abs() > 1e-9 { p - dp * ((p - mid).dot(&r) / along) } else { p - r * (p - mid).dot(&r) }
        };
        // The crest over a wider window (module doc).
        let wide = local_fit(&s, &values, &active, sk, CREST_WIDEN * h, CREST_WIDEN as usize * count);
        let (cf, cd) = wide.map_or((v3(&fit, CREST), v3(&d, CREST)), |(f, dd)| (v3(&f, CREST), v3(&dd, CREST)));
        let along = cd.dot(&r);
        let wide_c =
            if along.abs() > 1e-9 { cf - cd * ((cf - mid).dot(&r) / along) } else { cf - r * (cf - mid).dot(&r) };
        let (a, b) = (to_plane(FIRST), to_plane(SECOND));
        // The height is read on the crest of the window; the crest line written (the one the
        // grinding path follows) is the wide window's.
        let narrow_c = to_plane(CREST);
        let c = wide_c;
        let (width, height) = cross_section(&a, &b, &narrow_c, &r);
        let frame = SeamFrame::new(mid, r, b - a, vec3(m.toward_sensor))
            .map_err(|e| MotionError::input(format!("profile {}", m.index), e.to_string()))?;
        stations.push(Station {
            index: m.index,
            s_mm: sk - s0,
            frame,
            angles: frame.angles(),
            first_toe: arr(&a),
            second_toe: arr(&b),
            crest: arr(&c),
            width_mm: width,
            height_mm: height,
            width_raw_mm: v[WIDTH],
            height_raw_mm: v[HEIGHT],
        });
    }
    let mut skipped: Vec<Skipped> = skipped.to_vec();
    let mut kept = vec![false; n];
    for &k in &active {
        if let Some(x) = kept.get_mut(k) {
            *x = true;
        }
    }
    for (k, m) in measures.iter().enumerate() {
        if kept.get(k).copied().unwrap_or(true) {
            continue;
        }
        let reason = match outlier.get(k).copied().flatten() {
            Some(r) => format!("outlier: {r:.3} mm from the smoothed seam lines (limit {threshold:.3} mm)"),
            None => "outlier: left out by an earlier pass of the robust smoothing".into(),
        };
        skipped.push(Skipped { index: m.index, reason });
    }
    skipped.sort_by_key(|x| x.index);
    let length_mm = stations.last().map_or(0.0, |st| st.s_mm);
    Ok(Weld { profiles, stations, skipped, length_mm })
}

#[cfg(test)]
mod tests {
    use super::*;
    use features::profile::RegionFit;

    type TestResult = std::result::Result<(), Box<dyn std::error::Error>>;

    fn region() -> RegionFit {
        RegionFit { first: 0, last: 0, slope: 0.0, intercept: 0.0 }
    }

    /// A segmentation with the given toes and crest in the plane frame.
    fn seg(start: [f64; 2], end: [f64; 2], crest: [f64; 2]) -> ProfileSegmentation {
        let w = ((end[0] - start[0]).powi(2) + (end[1] - start[1]).powi(2)).sqrt();
        ProfileSegmentation {
            start_mm: start,
            end_mm: end,
            width_mm: w,
            height_mm: 0.0,
            a: region(),
            c: None,
            d: None,
            b: region(),
            crest_mm: crest,
        }
    }

    /// The identity mount with the plane `z = 100` of the camera: the plane
    /// frame is x = camera x, z = camera y direction... built from the plane
    /// frame the same way the simulator does, so only the chain is tested.
    fn mount() -> Result<Mount> {
        let plane = LaserPlane { name: "main".into(), normal: [0.0, -0.5, 0.8660254037844386], d_mm: 60.0 };
        Mount::new(&Pose::identity(), &plane)
    }

    /// Robot poses that put the plane across a straight seam along base x
    /// (plane normal = x, plane z = -z, plane x = -y), the seam at plane
    /// `(0, 100)`, so hand-computed base points follow.
    fn pose_at(m: &Mount, x: f64, yaw: f64) -> Pose {
        let want_rot = Rotation3::from_axis_angle(&Vector3::z_axis(), yaw)
            * Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[-Vector3::y(), -Vector3::z(), Vector3::x()]));
        let want = Pose {
            rotation: want_rot,
            translation: Vector3::new(x, 0.0, 0.0) - want_rot * Vector3::new(0.0, 100.0, 0.0),
        };
        // base_from_tool = want ∘ (tool_from_plane)⁻¹.
        want.compose(&m.tool_from_plane.inverse())
    }

    /// A straight seam along x, toes at y = ∓5 (plane x = ±5), crest 2 mm up:
    /// exact stations, width 10 and height 2 whatever the plane's yaw; one
    /// profile with a toe 3 mm off is reported as an outlier; one failed
    /// segmentation is reported.
    #[test]
    fn a_straight_seam_with_a_leaning_plane_is_exact() -> TestResult {
        let m = mount()?;
        let mut rec = Reconstructor::new(ReconstructParams::default(), m)?;
        for i in 0..60 {
            let x = 0.5 * i as f64;
            let yaw = 4f64.to_radians() * (0.1 * i as f64).sin();
            let pose = pose_at(&m, x, yaw);
            if i == 17 {
                rec.push(&[None; 10], &pose)?;
                continue;
            }
            // In the leaning plane the toes at y = ∓5 are at plane x = ±5 / cos(yaw).
            let k = 1.0 / yaw.cos();
            let off = if i == 30 { 3.0 } else { 0.0 };
            rec.push_segmentation(&seg([-5.0 * k - off, 100.0], [5.0 * k, 100.0], [0.0, 98.0]), &pose)?;
        }
        let weld = rec.finish()?;
        assert_eq!(weld.profiles, 60);
        let reasons: Vec<(usize, bool)> =
            weld.skipped.iter().map(|s| (s.index, s.reason.starts_with("outlier"))).collect();
        assert_eq!(reasons, vec![(17, false), (30, true)], "{:?}", weld.skipped);
        assert_eq!(weld.stations.len(), 58);
        for st in &weld.stations {
            assert!((st.width_mm - 10.0).abs() < 1e-6 && (st.height_mm - 2.0).abs() < 1e-6, "{st:?}");
            assert!((st.width_raw_mm - 10.0).abs() < 1e-6);
            let x = 0.5 * st.index as f64;
            assert!((vec3(st.first_toe) - Vector3::new(x, 5.0, 0.0)).norm() < 1e-6, "{:?}", st.first_toe);
            assert!((vec3(st.crest) - Vector3::new(x, 0.0, 2.0)).norm() < 1e-6);
            assert!((vec3(st.frame.direction) - Vector3::x()).norm() < 1e-9);
            assert!((vec3(st.frame.approach) - Vector3::z()).norm() < 1e-9, "{:?}", st.frame);
            assert!((st.s_mm - (x - 0.0)).abs() < 1e-6);
        }
        assert!((weld.length_mm - 29.5).abs() < 1e-6);
        Ok(())
    }

    #[test]
    fn bad_poses_pairings_and_too_few_profiles_are_errors() -> TestResult {
        let m = mount()?;
        let mut rec = Reconstructor::new(ReconstructParams::default(), m)?;
        let mut bad = pose_at(&m, 0.0, 0.0);
        bad.rotation = Rotation3::from_matrix_unchecked(bad.rotation.matrix() * 1.1);
        let e = rec.push_segmentation(&seg([-5.0, 100.0], [5.0, 100.0], [0.0, 98.0]), &bad);
        assert!(e.is_err_and(
            |e| e.to_string().contains("profile 0: robot pose") && e.to_string().contains("not a rotation")
        ));
        rec.push_segmentation(&seg([-5.0, 100.0], [5.0, 100.0], [0.0, 98.0]), &pose_at(&m, 0.0, 0.0))?;
        assert!(rec.finish().is_err_and(|e| e.to_string().contains("at least 5")));
        let e = check_pairing(&[Some(0), Some(10)], &[Some(0)], 5);
        assert!(e.is_err_and(|e| e.to_string().contains("2 profiles but 1 poses")));
        let e = check_pairing(&[Some(0), Some(10)], &[Some(0), Some(30)], 5);
        assert!(e.is_err_and(|e| e.to_string().contains("profile 1") && e.to_string().contains("20 µs apart")));
        let e = check_pairing(&[Some(10), Some(10)], &[None, None], 5);
        assert!(e.is_err_and(|e| e.to_string().contains("not after")));
        check_pairing(&[Some(0), None, Some(20)], &[Some(2), Some(9), None], 5)?;
        let p = ReconstructParams { smoothing_mm: 0.0, ..Default::default() };
        assert!(Reconstructor::new(p, m).is_err_and(|e| e.to_string().contains("smoothing_mm")));
        Ok(())
    }

    /// The local fit reproduces a quadratic exactly and its derivative.
    #[test]
    fn the_local_fit_is_exact_on_quadratics() {
        let t: Vec<f64> = (0..30).map(|k| 0.7 * k as f64).collect();
        let values: Vec<[f64; CHANNELS]> = t.iter().map(|x| [1.0 + 2.0 * x - 0.3 * x * x; CHANNELS]).collect();
        let active: Vec<usize> = (0..30).collect();
        for t0 in [0.0, 5.3, 20.3] {
            let fit = local_fit(&t, &values, &active, t0, 3.0, MIN_WINDOW);
            let (v, d) = fit.unwrap_or(([f64::NAN; CHANNELS], [f64::NAN; CHANNELS]));
            assert!((v[0] - (1.0 + 2.0 * t0 - 0.3 * t0 * t0)).abs() < 1e-8, "{t0}: {}", v[0]);
            assert!((d[5] - (2.0 - 0.6 * t0)).abs() < 1e-8);
        }
    }
    /// A buffer segmented on several threads gives each profile's own
    /// segmentation, in order, failures included.
    #[test]
    fn a_buffer_segments_as_one_by_one() {
        // Beads of varying height and width on a flat plate, a little noise,
        // and every fifth profile too short to segment.
        let profiles: Vec<Vec<Option<[f64; 2]>>> = (0..23u32)
            .map(|k| {
                let n = if k % 5 == 4 { 6 } else { 400 };
                let (h, w) = (1.0 + 0.05 * f64::from(k), 3.0 + 0.1 * f64::from(k % 7));
                (0..n)
                    .map(|i| {
                        let x = -10.0 + 0.05 * f64::from(i);
                        let bead = if x.abs() < w { h * (1.0 - (x / w).powi(2)) } else { 0.0 };
                        let noise = 0.004 * ((f64::from(i * 7919 + k * 104_729) * 0.618).fract() - 0.5);
                        Some([x, 100.0 - bead + noise])
                    })
                    .collect()
            })
            .collect();
        let buffer: Vec<&[Option<[f64; 2]>]> = profiles.iter().map(Vec::as_slice).collect();
        let params = ProfileParams::default();
        let one_by_one: Vec<_> =
            buffer.iter().map(|p| features::profile::segment_profile(p, &params).map_err(|e| e.to_string())).collect();
        assert!(one_by_one.iter().filter(|r| r.is_ok()).count() >= 15, "{one_by_one:?}");
        assert!(one_by_one.iter().any(|r| r.is_err()));
        for threads in [0, 1, 2, 3, 7, 50] {
            let got: Vec<_> =
                segment_buffer(&buffer, &params, threads).into_iter().map(|r| r.map_err(|e| e.to_string())).collect();
            assert_eq!(got, one_by_one, "{threads} threads");
        }
        assert!(segment_buffer(&[], &params, 4).is_empty());
    }
}
