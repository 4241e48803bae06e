//! `weldsight reconstruct weld`: a directory of laser profiles and the robot's
//! poses into the weld in the robot's base frame (the grinding paper's
//! §3.2–3.3 and §4.2; the algorithm is `motion::reconstruct`).
//!
//! Reads (FORMATS.md §5 "Seam profiles"): the profile CSVs of `--profiles`
//! (`x_mm,z_mm` in the laser-plane frame, in file-name order; CSVs with an
//! `r00` or `s_mm` column are poses or stations, not profiles), the poses from
//! `--poses` (one row per profile, in the same order) or else from each
//! profile's sidecar `robot_pose`, and the calibration (`--calib`: the light
//! plane and the required `tool_from_camera`). Profiles and poses must agree
//! in count, in sequence numbers and, where both carry one, in timestamp.
//!
//! Writes into `--out`: [`CLOUD_FILE`] (every profile point in the base
//! frame, ASCII PLY with the profile's index), [`STATIONS_FILE`] (one row per
//! station: toes, crest, width, height, seam frame and Eq. 11–13 angles) and
//! [`SUMMARY_FILE`] (the [`ReconstructReport`]).

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use data::calib::load_calibration;
use data::capture::sidecar_path;
use data::profile_csv::read_profile_csv;
use features::calib::Pose;
use motion::MotionError;
use motion::reconstruct::{
    DEFAULT_SMOOTHING_MM, DEFAULT_TIME_TOL_US, Mount, ReconstructParams, Reconstructor, Skipped, Station, Weld,
    check_pairing, plane_point, segment_buffer,
};
use motion::seam_frame::{SeamAngles, SeamFrame, checked_pose};
use serde::{Deserialize, Serialize};

use crate::{InferError, Result};

/// The point cloud written by `reconstruct weld`.
pub const CLOUD_FILE: &str = "weld.ply";
/// The stations written by `reconstruct weld` (read by `plan grind`).
pub const STATIONS_FILE: &str = "stations.csv";
/// The summary written by `reconstruct weld`.
pub const SUMMARY_FILE: &str = "weld.json";
/// The columns of [`STATIONS_FILE`].
pub const STATIONS_HEADER: [&str; 30] = [
    "index",
    "s_mm",
    "first_toe_x_mm",
    "first_toe_y_mm",
    "first_toe_z_mm",
    "second_toe_x_mm",
    "second_toe_y_mm",
    "second_toe_z_mm",
    "crest_x_mm",
    "crest_y_mm",
    "crest_z_mm",
    "width_mm",
    "height_mm",
    "width_raw_mm",
    "height_raw_mm",
    "origin_x_mm",
    "origin_y_mm",
    "origin_z_mm",
    "r_x",
    "r_y",
    "r_z",
    "n_x",
    "n_y",
    "n_z",
    "m_x",
    "m_y",
    "m_z",
    "theta_deg",
    "gamma_deg",
    "phi_deg",
];
/// The columns a poses CSV must have (`sequence` and `timestamp_us` are optional).
pub const POSE_COLUMNS: [&str; 12] =
    ["x_mm", "y_mm", "z_mm", "r00", "r01", "r02", "r10", "r11", "r12", "r20", "r21", "r22"];

/// A `reconstruct weld` request.
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(feature = "cli", derive(clap::Args))]
pub struct ReconstructRequest {
    /// Directory of profile CSVs (x_mm,z_mm in the laser-plane frame), in scan order by file name.
    #[cfg_attr(feature = "cli", arg(long))]
    pub profiles: PathBuf,
    /// Robot poses CSV (base_from_tool, one row per profile); default: each profile sidecar's robot_pose.
    #[cfg_attr(feature = "cli", arg(long))]
    pub poses: Option<PathBuf>,
    /// Calibration (TOML or JSON) with the light plane and tool_from_camera.
    #[cfg_attr(feature = "cli", arg(long))]
    pub calib: PathBuf,
    /// Output directory: weld.ply, stations.csv, weld.json.
    #[cfg_attr(feature = "cli", arg(long))]
    pub out: PathBuf,
    /// Half-width of the smoothing window along the seam, mm.
    #[cfg_attr(feature = "cli", arg(long, default_value_t = DEFAULT_SMOOTHING_MM))]
    pub smoothing_mm: f64,
    /// Largest gap between a profile's and its pose's timestamps, µs.
    #[cfg_attr(feature = "cli", arg(long, default_value_t = DEFAULT_TIME_TOL_US))]
    pub time_tolerance_us: i64,
}

impl ReconstructRequest {
    /// A request with the default smoothing and time tolerance.
    pub fn new(profiles: PathBuf, poses: Option<PathBuf>, calib: PathBuf, out: PathBuf) -> Self {
        Self { profiles, poses, calib, out, smoothing_mm: DEFAULT_SMOOTHING_MM, time_tolerance_us: DEFAULT_TIME_TOL_US }
    }
}

/// Minimum, mean and maximum of a quantity along the seam.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Spread {
    /// Smallest value.
    pub min: f64,
    /// Mean.
    pub mean: f64,
    /// Largest value.
    pub max: f64,
}

impl Spread {
    fn of(v: impl Iterator<Item = f64>) -> Self {
        let (mut min, mut max, mut sum, mut n) = (f64::INFINITY, f64::NEG_INFINITY, 0.0, 0usize);
        for x in v {
            min = min.min(x);
            max = max.max(x);
            sum += x;
            n += 1;
        }
        Self { min, mean: if n > 0 { sum / n as f64 } else { f64::NAN }, max }
    }
}

/// What `reconstruct weld` found and wrote.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ReconstructReport {
    /// Profiles read.
    pub profiles: usize,
    /// Stations of the weld.
    pub stations: usize,
    /// Seam length, mm.
    pub length_mm: f64,
    /// Width along the seam (smoothed lines), mm.
    pub width_mm: Spread,
    /// Height along the seam (smoothed lines), mm.
    pub height_mm: Spread,
    /// Profiles left out and why (file name in `reason`).
    pub skipped: Vec<Skipped>,
    /// Where the poses came from (`poses.csv` or `sidecars`).
    pub poses_from: String,
    /// The files written.
    pub files: Vec<PathBuf>,
}

impl ReconstructReport {
    /// The line the command prints.
    pub fn line(&self) -> String {
        format!(
            "{} stations along {:.1} mm from {} profiles ({} skipped): width {:.3}–{:.3} mm (mean {:.3}), \
             height {:.3}–{:.3} mm (mean {:.3}); wrote {}",
            self.stations,
            self.length_mm,
            self.profiles,
            self.skipped.len(),
            self.width_mm.min,
            self.width_mm.max,
            self.width_mm.mean,
            self.height_mm.min,
            self.height_mm.max,
            self.height_mm.mean,
            self.files.iter().map(|p| p.display().to_string()).collect::<Vec<_>>().join(", ")
        )
    }
}

/// One profile file with what its sidecar says.
#[derive(Debug, Clone)]
pub struct ProfileFile {
    /// The CSV.
    pub path: PathBuf,
    /// Its points `(x, z)`, `None` where missing.
    pub points: Vec<Option<[f64; 2]>>,
    /// The sidecar's `sequence`.
    pub sequence: Option<u64>,
    /// The sidecar's `timestamp_us`.
    pub timestamp_us: Option<i64>,
    /// The sidecar's `robot_pose`, checked.
    pub robot_pose: Option<Pose>,
}

/// One row of a poses CSV.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PoseRow {
    /// `sequence`, when given.
    pub sequence: Option<u64>,
    /// `timestamp_us`, when given.
    pub timestamp_us: Option<i64>,
    /// `base_from_tool`.
    pub pose: Pose,
}

#[derive(Debug, Deserialize)]
struct PoseJson {
    rotation: [[f64; 3]; 3],
    translation_mm: [f64; 3],
}

#[derive(Debug, Deserialize)]
struct ProfileSidecar {
    #[serde(default)]
    sequence: Option<u64>,
    #[serde(default)]
    timestamp_us: Option<i64>,
    #[serde(default)]
    robot_pose: Option<PoseJson>,
}

fn motion_error(e: MotionError) -> InferError {
    InferError::Motion(e)
}

fn name(p: &Path) -> String {
    p.file_name().map_or_else(|| p.display().to_string(), |n| n.to_string_lossy().into_owned())
}

fn io(path: &Path, source: std::io::Error) -> InferError {
    InferError::Io { path: path.to_path_buf(), source }
}

fn header_fields(line: &str) -> Vec<String> {
    line.split(',').map(|f| f.trim().trim_matches('"').to_string()).collect()
}

/// The profile CSVs of a directory (module doc), sorted by name.
pub fn profile_csvs(dir: &Path) -> Result<Vec<PathBuf>> {
    let mut out = Vec::new();
    for entry in std::fs::read_dir(dir).map_err(|e| io(dir, e))? {
        let p = entry.map_err(|e| io(dir, e))?.path();
        if !p.extension().is_some_and(|e| e.eq_ignore_ascii_case("csv")) {
            continue;
        }
        let text = std::fs::read_to_string(&p).map_err(|e| io(&p, e))?;
        let head = header_fields(text.lines().find(|l| !l.trim().is_empty()).unwrap_or(""));
        let has = |k: &str| head.iter().any(|h| h == k);
        if has("x_mm") && has("z_mm") && !has("r00") && !has("s_mm") {
            out.push(p);
        }
    }
    out.sort();
    Ok(out)
}

/// Reads a profile CSV and its sidecar, if any (a malformed sidecar or a
/// `robot_pose` that is not a rotation is an error naming it).
pub fn load_profile(path: &Path) -> Result<ProfileFile> {
    let points = read_profile_csv(path)?;
    let side = sidecar_path(path);
    let (mut sequence, mut timestamp_us, mut robot_pose) = (None, None, None);
    match std::fs::read_to_string(&side) {
        Ok(text) => {
            let s: ProfileSidecar =
                serde_json::from_str(&text).map_err(|e| InferError::Evaluate(format!("{}: {e}", side.display())))?;
            sequence = s.sequence;
            timestamp_us = s.timestamp_us;
            if let Some(p) = s.robot_pose {
                let what = format!("{}: robot_pose", side.display());
                robot_pose = Some(checked_pose(p.rotation, p.translation_mm, &what).map_err(motion_error)?);
            }
        }
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
        Err(e) => return Err(io(&side, e)),
    }
    Ok(ProfileFile { path: path.to_path_buf(), points, sequence, timestamp_us, robot_pose })
}

/// Reads a poses CSV (FORMATS.md §5 "Seam profiles"): columns by name,
/// [`POSE_COLUMNS`] required; each rotation checked.
pub fn load_poses(path: &Path) -> Result<Vec<PoseRow>> {
    let text = std::fs::read_to_string(path).map_err(|e| io(path, e))?;
    let bad = |line: usize, what: String| InferError::Evaluate(format!("{} line {line}: {what}", path.display()));
    let mut lines = text.lines().enumerate().filter(|(_, l)| !l.trim().is_empty());
    let Some((_, head)) = lines.next() else {
        return Err(InferError::Evaluate(format!(
            "{}: empty; expected a header and one row per profile",
            path.display()
        )));
    };
    let head = header_fields(head);
    let col = |k: &str| head.iter().position(|h| h == k);
    let mut cols = [0usize; 12];
    for (c, k) in cols.iter_mut().zip(POSE_COLUMNS) {
        *c = col(k).ok_or_else(|| bad(1, format!("no `{k}` column; expected {}", POSE_COLUMNS.join(","))))?;
    }
    let (seq_col, time_col) = (col("sequence"), col("timestamp_us"));
    let mut rows = Vec::new();
    for (k, line) in lines {
        let f: Vec<&str> = line.split(',').map(str::trim).collect();
        let num = |c: usize, what: &str| -> Result<f64> {
            let cell = f.get(c).copied().unwrap_or("");
            cell.parse::<f64>().map_err(|_| bad(k + 1, format!("`{what}` is `{cell}`; expected a number")))
        };
        let mut v = [0.0; 12];
        for ((x, &c), what) in v.iter_mut().zip(&cols).zip(POSE_COLUMNS) {
            *x = num(c, what)?;
        }
        let int = |c: Option<usize>, what: &str| -> Result<Option<i64>> {
            match c.and_then(|c| f.get(c)).copied().filter(|s| !s.is_empty()) {
                None => Ok(None),
                Some(s) => s
                    .parse::<i64>()
                    .map(Some)
                    .map_err(|_| bad(k + 1, format!("`{what}` is `{s}`; expected an integer"))),
            }
        };
        let sequence = int(seq_col, "sequence")?.map(|s| s.max(0) as u64);
        let timestamp_us = int(time_col, "timestamp_us")?;
        let rot = [[v[3], v[4], v[5]], [v[6], v[7], v[8]], [v[9], v[10], v[11]]];
        let pose = checked_pose(rot, [v[0], v[1], v[2]], &format!("{} line {}", path.display(), k + 1))
            .map_err(motion_error)?;
        rows.push(PoseRow { sequence, timestamp_us, pose });
    }
    Ok(rows)
}

/// The base frame's points of every profile, as an ASCII PLY.
fn ply(cloud: &[(usize, [f64; 3])]) -> String {
    let mut s = String::with_capacity(64 + cloud.len() * 40);
    s.push_str("ply\nformat ascii 1.0\ncomment weldsight reconstruct weld: profile points, robot base frame, mm\n");
    let _ = write!(
        s,
        "element vertex {}\nproperty double x\nproperty double y\nproperty double z\nproperty int profile\nend_header\n",
        cloud.len()
    );
    for (i, p) in cloud {
        let _ = writeln!(s, "{:.4} {:.4} {:.4} {i}", p[0], p[1], p[2]);
    }
    s
}

/// The stations as [`STATIONS_FILE`].
pub fn stations_csv(stations: &[Station]) -> String {
    let mut s = STATIONS_HEADER.join(",");
    s.push('\n');
    for st in stations {
        let _ = write!(s, "{},{:.6}", st.index, st.s_mm);
        for p in [st.first_toe, st.second_toe, st.crest] {
            let _ = write!(s, ",{:.6},{:.6},{:.6}", p[0], p[1], p[2]);
        }
        let _ = write!(s, ",{:.6},{:.6},{:.6},{:.6}", st.width_mm, st.height_mm, st.width_raw_mm, st.height_raw_mm);
        let f = &st.frame;
        let _ = write!(s, ",{:.6},{:.6},{:.6}", f.origin[0], f.origin[1], f.origin[2]);
        for p in [f.direction, f.normal, f.approach] {
            let _ = write!(s, ",{:.9},{:.9},{:.9}", p[0], p[1], p[2]);
        }
        let a = &st.angles;
        let _ = writeln!(s, ",{:.6},{:.6},{:.6}", a.theta_deg, a.gamma_deg, a.phi_deg);
    }
    s
}

/// Reads a [`STATIONS_FILE`] back (columns by name).
pub fn load_stations(path: &Path) -> Result<Vec<Station>> {
    let text = std::fs::read_to_string(path).map_err(|e| io(path, e))?;
    let bad = |line: usize, what: String| InferError::Evaluate(format!("{} line {line}: {what}", path.display()));
    let mut lines = text.lines().enumerate().filter(|(_, l)| !l.trim().is_empty());
    let head = header_fields(lines.next().map_or("", |(_, l)| l));
    let mut cols = [0usize; 30];
    for (c, k) in cols.iter_mut().zip(STATIONS_HEADER) {
        *c = head.iter().position(|h| h == k).ok_or_else(|| bad(1, format!("no `{k}` column")))?;
    }
    let mut out = Vec::new();
    for (k, line) in lines {
        let f: Vec<&str> = line.split(',').map(str::trim).collect();
        let mut v = [0.0; 30];
        for ((x, &c), what) in v.iter_mut().zip(&cols).zip(STATIONS_HEADER) {
            let cell = f.get(c).copied().unwrap_or("");
            *x = cell
                .parse::<f64>()
                .ok()
                .filter(|x| x.is_finite())
                .ok_or_else(|| bad(k + 1, format!("`{what}` is `{cell}`; expected a number")))?;
        }
        let p = |j: usize| [v[j], v[j + 1], v[j + 2]];
        let frame = SeamFrame { origin: p(15), direction: p(18), normal: p(21), approach: p(24) };
        out.push(Station {
            index: v[0].max(0.0) as usize,
            s_mm: v[1],
            frame,
            angles: SeamAngles { theta_deg: v[27], gamma_deg: v[28], phi_deg: v[29] },
            first_toe: p(2),
            second_toe: p(5),
            crest: p(8),
            width_mm: v[11],
            height_mm: v[12],
            width_raw_mm: v[13],
            height_raw_mm: v[14],
        });
    }
    Ok(out)
}

/// The profiles paired with their poses (module doc).
fn paired_poses(req: &ReconstructRequest, files: &[ProfileFile]) -> Result<(Vec<Pose>, String)> {
    let Some(path) = &req.poses else {
        let mut poses = Vec::with_capacity(files.len());
        for f in files {
            let pose = f.robot_pose.ok_or_else(|| {
                InferError::Evaluate(format!(
                    "{}: its sidecar has no robot_pose, and no --poses was given; expected one pose per profile",
                    f.path.display()
                ))
            })?;
            poses.push(pose);
        }
        return Ok((poses, "sidecars".into()));
    };
    let rows = load_poses(path)?;
    let profile_us: Vec<Option<i64>> = files.iter().map(|f| f.timestamp_us).collect();
    let pose_us: Vec<Option<i64>> = rows.iter().map(|r| r.timestamp_us).collect();
    check_pairing(&profile_us, &pose_us, req.time_tolerance_us).map_err(|e| {
        let e = e.to_string();
        // Name the file behind `profile k`.
        let named = files.iter().enumerate().find_map(|(k, f)| {
            e.starts_with(&format!("profile {k}:")).then(|| e.replacen(&format!("profile {k}"), &name(&f.path), 1))
        });
        InferError::Evaluate(format!("{} and {}: {}", req.profiles.display(), path.display(), named.unwrap_or(e)))
    })?;
    for (f, r) in files.iter().zip(&rows) {
        if let (Some(a), Some(b)) = (f.sequence, r.sequence)
            && a != b
        {
            return Err(InferError::Evaluate(format!(
                "{}: sequence {a}, but its row in {} has sequence {b}; expected the poses in the profiles' order",
                f.path.display(),
                path.display()
            )));
        }
    }
    Ok((rows.into_iter().map(|r| r.pose).collect(), name(path)))
}

/// Reads the profiles and poses, reconstructs the weld and writes its files.
pub fn reconstruct_weld(req: &ReconstructRequest) -> Result<(ReconstructReport, Weld)> {
    let cal = load_calibration(&req.calib)?;
    let hand_eye = cal.tool_from_camera.as_ref().ok_or_else(|| {
        InferError::Calibration(format!(
            "{}: no [tool_from_camera]; reconstruct weld needs the hand-eye (weldsight calibrate hand-eye)",
            req.calib.display()
        ))
    })?;
    let plane = cal.main_plane().map_err(|e| InferError::Calibration(format!("{}: {e}", req.calib.display())))?;
    let mount = Mount::new(&Pose::from_rigid(hand_eye), plane).map_err(motion_error)?;
    let csvs = profile_csvs(&req.profiles)?;
    if csvs.is_empty() {
        return Err(InferError::Evaluate(format!("{}: no profile CSVs (x_mm,z_mm)", req.profiles.display())));
    }
    let files = csvs.iter().map(|p| load_profile(p)).collect::<Result<Vec<_>>>()?;
    let (poses, poses_from) = paired_poses(req, &files)?;
    let params = ReconstructParams { smoothing_mm: req.smoothing_mm, ..ReconstructParams::default() };
    let mut rec = Reconstructor::new(params, mount).map_err(motion_error)?;
    // The profiles are segmented on every core at once, then pushed in order.
    let buffer: Vec<&[Option<[f64; 2]>]> = files.iter().map(|f| f.points.as_slice()).collect();
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
    let segs = segment_buffer(&buffer, &rec.params().segmentation, threads);
    let mut cloud = Vec::new();
    for (k, ((f, pose), seg)) in files.iter().zip(&poses).zip(&segs).enumerate() {
        rec.push_segmented(seg.as_ref(), pose)
            .map_err(|e| InferError::Evaluate(format!("{}: {e}", f.path.display())))?;
        let to_base = mount.base_from_plane(pose);
        cloud.extend(f.points.iter().flatten().map(|p| {
            let q = plane_point(&to_base, *p);
            (k, [q.x, q.y, q.z])
        }));
    }
    let mut weld = rec.finish().map_err(|e| InferError::Evaluate(format!("{}: {e}", req.profiles.display())))?;
    for s in &mut weld.skipped {
        if let Some(f) = files.get(s.index) {
            s.reason = format!("{}: {}", name(&f.path), s.reason);
        }
    }
    std::fs::create_dir_all(&req.out).map_err(|e| io(&req.out, e))?;
    let (cloud_path, stations_path, summary_path) =
        (req.out.join(CLOUD_FILE), req.out.join(STATIONS_FILE), req.out.join(SUMMARY_FILE));
    data::write_atomic(&cloud_path, ply(&cloud).as_bytes())?;
    data::write_atomic(&stations_path, stations_csv(&weld.stations).as_bytes())?;
    let report = ReconstructReport {
        profiles: weld.profiles,
        stations: weld.stations.len(),
        length_mm: weld.length_mm,
        width_mm: Spread::of(weld.stations.iter().map(|s| s.width_mm)),
        height_mm: Spread::of(weld.stations.iter().map(|s| s.height_mm)),
        skipped: weld.skipped.clone(),
        poses_from,
        files: vec![cloud_path, stations_path, summary_path.clone()],
    };
    let json = serde_json::to_string_pretty(&report).map_err(|e| InferError::Evaluate(e.to_string()))?;
    data::write_atomic(&summary_path, format!("{json}\n").as_bytes())?;
    Ok((report, weld))
}

#[cfg(test)]
mod tests {
    use super::*;
    use data::sim::seam::{POSES_FILE, SEAM_CALIB_FILE, SEAM_TRUTH_FILE, SeamRequest, load_seam_truth, simulate_seam};
    use nalgebra::Vector3;

    type TestResult = std::result::Result<(), Box<dyn std::error::Error>>;

    fn v3(a: [f64; 3]) -> Vector3<f64> {
        Vector3::new(a[0], a[1], a[2])
    }

    /// Distance from `p` to the polyline through `pts`, its end segments
    /// extended (a station just beyond the first truth point is measured
    /// across the line, not along it).
    fn to_line(p: &Vector3<f64>, pts: &[Vector3<f64>]) -> f64 {
        let last = pts.len().saturating_sub(2);
        pts.windows(2)
            .enumerate()
            .map(|(k, w)| {
                let ab = w[1] - w[0];
                let t = (p - w[0]).dot(&ab) / ab.norm_squared();
                let lo = if k == 0 { f64::NEG_INFINITY } else { 0.0 };
                let hi = if k == last { f64::INFINITY } else { 1.0 };
                (w[0] + ab * t.clamp(lo, hi) - p).norm()
            })
            .fold(f64::INFINITY, f64::min)
    }

    /// Errors of a reconstruction against the simulator's truth (all printed).
    #[derive(Debug)]
    #[allow(dead_code)]
    pub(crate) struct Errors {
        pub toe_max: f64,
        pub toe_mean: f64,
        pub crest_max: f64,
        pub width_mean: f64,
        pub width_max: f64,
        pub height_mean: f64,
        pub height_max: f64,
        pub width_raw_mean: f64,
        pub height_raw_mean: f64,
        pub stations: usize,
        pub skipped: usize,
        /// The profile index of the worst toe-line station.
        pub toe_worst_at: usize,
    }

    /// Simulates a seam, reconstructs it from `poses.csv` (or the sidecars)
    /// and measures it against the truth: toe and crest lines as distances to
    /// the true polylines, width and height at each station against the truth
    /// interpolated at the station's profile.
    pub(crate) fn run(
        seed: u64,
        shift: u8,
        curved: bool,
        pose_noise: bool,
        sidecars: bool,
    ) -> std::result::Result<Errors, Box<dyn std::error::Error>> {
        let dir = std::env::temp_dir()
            .join(format!("weldsight-recon-{seed}-{shift}-{curved}-{pose_noise}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let sim = SeamRequest { count: 400, seed, shift, curved, pose_noise, out: dir.join("sim") };
        simulate_seam(&sim)?;
        let poses = (!sidecars).then(|| sim.out.join(POSES_FILE));
        let req = ReconstructRequest::new(sim.out.clone(), poses, sim.out.join(SEAM_CALIB_FILE), dir.join("weld"));
        let (report, weld) = reconstruct_weld(&req)?;
        let truth = load_seam_truth(&sim.out.join(SEAM_TRUTH_FILE))?;
        let left: Vec<Vector3<f64>> = truth.iter().map(|t| v3(t.left_toe)).collect();
        let right: Vec<Vector3<f64>> = truth.iter().map(|t| v3(t.right_toe)).collect();
        let crest: Vec<Vector3<f64>> = truth.iter().map(|t| v3(t.crest)).collect();
        let (mut toe, mut crest_e, mut w, mut h, mut wr, mut hr) = (vec![], vec![], vec![], vec![], vec![], vec![]);
        for st in &weld.stations {
            let (a, b) = (v3(st.first_toe), v3(st.second_toe));
            // Which truth line is which toe: the nearer one.
            let (da, db) = (to_line(&a, &left).min(to_line(&a, &right)), to_line(&b, &left).min(to_line(&b, &right)));
            toe.push(da.max(db));
            crest_e.push(to_line(&v3(st.crest), &crest));
            let t = truth.get(st.index).ok_or("no truth for a station")?;
            w.push((st.width_mm - t.width_mm).abs());
            h.push((st.height_mm - t.height_mm).abs());
            wr.push((st.width_raw_mm - t.width_mm).abs());
            hr.push((st.height_raw_mm - t.height_mm).abs());
        }
        let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len().max(1) as f64;
        let max = |v: &[f64]| v.iter().copied().fold(0.0, f64::max);
        let _ = std::fs::remove_dir_all(&dir);
        Ok(Errors {
            toe_max: max(&toe),
            toe_mean: mean(&toe),
            crest_max: max(&crest_e),
            width_mean: mean(&w),
            width_max: max(&w),
            height_mean: mean(&h),
            height_max: max(&h),
            width_raw_mean: mean(&wr),
            height_raw_mean: mean(&hr),
            stations: report.stations,
            skipped: report.skipped.len(),
            toe_worst_at: weld
                .stations
                .get(toe.iter().enumerate().max_by(|a, b| a.1.total_cmp(b.1)).map_or(0, |(k, _)| k))
                .map_or(0, |st| st.index),
        })
    }

    /// The done-when of issue 18 on simulated seams: toe lines within 0.1 mm,
    /// width and height along the seam within the single-profile accuracy
    /// (`features::profile`: mean |error| ≤ 0.1 / 0.05 mm at shift 0, 0.2 /
    /// 0.1 mm at shift 1), with and without 0.05 mm / 0.05° pose noise, on a
    /// straight and a curved seam.
    #[test]
    fn simulated_seams_reconstruct_within_the_contract() -> TestResult {
        for (seed, shift, curved, noise) in
            [(1, 0, false, false), (2, 0, true, false), (3, 0, false, true), (4, 0, true, true), (5, 1, true, true)]
        {
            let e = run(seed, shift, curved, noise, seed % 2 == 0)?;
            println!("seed {seed} shift {shift} curved {curved} pose noise {noise}: {e:?}");
            let (wl, hl) = if shift == 0 { (0.1, 0.05) } else { (0.2, 0.1) };
            assert!(e.stations + e.skipped == 400 && e.stations > 380, "{e:?}");
            assert!(e.toe_max < 0.1, "toe line {e:?}");
            assert!(e.width_mean < wl && e.height_mean < hl, "{e:?}");
            assert!(e.width_raw_mean < wl && e.height_raw_mean < hl, "{e:?}");
        }
        Ok(())
    }

    #[test]
    fn mismatched_or_bad_poses_are_clear_errors() -> TestResult {
        let dir = tempfile::tempdir()?;
        let sim =
            SeamRequest { count: 30, seed: 8, shift: 0, curved: false, pose_noise: false, out: dir.path().join("sim") };
        simulate_seam(&sim)?;
        let calib = sim.out.join(SEAM_CALIB_FILE);
        let poses = std::fs::read_to_string(sim.out.join(POSES_FILE))?;
        let lines: Vec<&str> = poses.lines().collect();
        let run = |text: String| -> String {
            let p = dir.path().join("poses-test.csv");
            if std::fs::write(&p, text).is_err() {
                return "write failed".into();
            }
            let req = ReconstructRequest::new(sim.out.clone(), Some(p), calib.clone(), dir.path().join("out"));
            reconstruct_weld(&req).err().map(|e| e.to_string()).unwrap_or_default()
        };
        // One pose short.
        let e = run(lines[..lines.len() - 1].join("\n"));
        assert!(e.contains("30 profiles but 29 poses"), "{e}");
        // A timestamp off by 5 ms.
        let shifted: Vec<String> = lines
            .iter()
            .enumerate()
            .map(|(k, l)| {
                if k != 4 {
                    return l.to_string();
                }
                let mut f: Vec<String> = l.split(',').map(String::from).collect();
                if let Some(t) = f.get_mut(1) {
                    *t = (t.parse::<i64>().unwrap_or(0) + 5000).to_string();
                }
                f.join(",")
            })
            .collect();
        let e = run(shifted.join("\n"));
        assert!(e.contains("seam_00003.csv") && e.contains("5000 µs apart"), "{e}");
        // A rotation scaled by 2.
        let scaled: Vec<String> = lines
            .iter()
            .enumerate()
            .map(|(k, l)| {
                if k != 2 {
                    return l.to_string();
                }
                let mut f: Vec<String> = l.split(',').map(String::from).collect();
                if let Some(r) = f.get_mut(5) {
                    *r = (r.parse::<f64>().unwrap_or(0.0) * 2.0 + 0.5).to_string();
                }
                f.join(",")
            })
            .collect();
        let e = run(scaled.join("\n"));
        assert!(e.contains("line 3") && e.contains("not a rotation"), "{e}");
        // A calibration without the hand-eye.
        let text = std::fs::read_to_string(&calib)?;
        let cut = text.find("[tool_from_camera]").ok_or("no hand-eye in the simulated calibration")?;
        let no_he = dir.path().join("no-hand-eye.toml");
        std::fs::write(&no_he, &text[..cut])?;
        let req = ReconstructRequest::new(sim.out.clone(), None, no_he, dir.path().join("out"));
        let e = reconstruct_weld(&req).err().map(|e| e.to_string()).unwrap_or_default();
        assert!(e.contains("tool_from_camera"), "{e}");
        Ok(())
    }

    /// The stations written are the stations read back.
    #[test]
    fn stations_round_trip() -> TestResult {
        let dir = tempfile::tempdir()?;
        let sim =
            SeamRequest { count: 40, seed: 2, shift: 0, curved: true, pose_noise: false, out: dir.path().join("sim") };
        simulate_seam(&sim)?;
        let req = ReconstructRequest::new(sim.out.clone(), None, sim.out.join(SEAM_CALIB_FILE), dir.path().join("w"));
        let (report, weld) = reconstruct_weld(&req)?;
        assert_eq!(report.poses_from, "sidecars");
        let back = load_stations(&dir.path().join("w").join(STATIONS_FILE))?;
        assert_eq!(back.len(), weld.stations.len());
        for (a, b) in back.iter().zip(&weld.stations) {
            assert_eq!(a.index, b.index);
            assert!((v3(a.crest) - v3(b.crest)).norm() < 1e-5 && (a.width_mm - b.width_mm).abs() < 1e-5);
            assert!((v3(a.frame.approach) - v3(b.frame.approach)).norm() < 1e-8);
        }
        let ply = std::fs::read_to_string(dir.path().join("w").join(CLOUD_FILE))?;
        assert!(ply.starts_with("ply\nformat ascii 1.0\n") && ply.contains("end_header"));
        Ok(())
    }
}
