//! `weldsight plan grind`: the grinding path over a weld reconstructed by
//! `reconstruct weld` (its `stations.csv`), written as robot poses (the
//! grinding paper's §4.1–4.2; the algorithm is `motion::grind`).
//!
//! The poses CSV ([`PATH_HEADER`], FORMATS.md §5 "Seam profiles"): one row
//! per waypoint, pass by pass: the pass, the waypoint's place in it, its
//! station `s_mm` along the seam and offset across it, whether it is a U-step
//! point (`knot`), the TCP's `base_from_tool` (position and row-major
//! rotation) and KUKA's `A, B, C` of that rotation (degrees).

use std::fmt::Write as _;
use std::path::PathBuf;

#[cfg(feature = "cli")]
pub use motion::grind::{DEFAULT_SAMPLE_MM, DEFAULT_U_STEP_MM};
use motion::grind::{GrindParams, GrindPath, plan_grind as plan};
use serde::Serialize;

use super::reconstruct::{STATIONS_FILE, load_stations};
use crate::{InferError, Result};

/// The header of a grinding path's poses CSV.
pub const PATH_HEADER: &str =
    "pass,index,s_mm,offset_mm,knot,x_mm,y_mm,z_mm,r00,r01,r02,r10,r11,r12,r20,r21,r22,a_deg,b_deg,c_deg";

/// A `plan grind` request.
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(feature = "cli", derive(clap::Args))]
pub struct GrindRequest {
    /// Directory written by `reconstruct weld` (its stations.csv), or the stations CSV itself.
    #[cfg_attr(feature = "cli", arg(long))]
    pub weld: PathBuf,
    /// Width of the grinding wheel: the V step across the seam, mm.
    #[cfg_attr(feature = "cli", arg(long))]
    pub wheel_width: f64,
    /// Largest U step along the seam, mm (the paper's 15 mm).
    #[cfg_attr(feature = "cli", arg(long, default_value_t = DEFAULT_U_STEP_MM))]
    pub u_step: f64,
    /// Largest spacing of the written waypoints along a pass, mm.
    #[cfg_attr(feature = "cli", arg(long, default_value_t = DEFAULT_SAMPLE_MM))]
    pub sample: f64,
    /// The poses CSV to write.
    #[cfg_attr(feature = "cli", arg(long))]
    pub out: PathBuf,
}

/// What `plan grind` planned and wrote.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct GrindReport {
    /// The path: its steps, passes, checks and poses.
    pub path: GrindPath,
    /// The poses CSV.
    pub out: PathBuf,
}

impl GrindReport {
    /// The line the command prints.
    pub fn line(&self) -> String {
        format!(
            "{} passes {:.2} mm apart, {} U steps of {:.3} mm each; C2 jumps at the knots {:.1e} / {:.1e} / {:.1e} \
             (C, C', C''), {:.4} mm from the crest; {} poses written to {}",
            self.path.passes,
            self.path.v_step_mm,
            self.path.steps_per_pass.saturating_sub(1),
            self.path.u_step_mm,
            self.path.jumps.position,
            self.path.jumps.first,
            self.path.jumps.second,
            self.path.crest_deviation_mm,
            self.path.waypoints.len(),
            self.out.display()
        )
    }
}

/// The path's poses as a CSV ([`PATH_HEADER`]).
pub fn path_csv(path: &GrindPath) -> String {
    let mut s = String::with_capacity(64 + path.waypoints.len() * 200);
    s.push_str(PATH_HEADER);
    s.push('\n');
    for w in &path.waypoints {
        let _ = write!(s, "{},{},{:.6},{:.6},{}", w.pass, w.index, w.s_mm, w.offset_mm, u8::from(w.knot));
        let _ = write!(s, ",{:.6},{:.6},{:.6}", w.position[0], w.position[1], w.position[2]);
        for r in w.rotation.iter().flatten() {
            let _ = write!(s, ",{r:.9}");
        }
        let _ = writeln!(s, ",{:.6},{:.6},{:.6}", w.abc_deg[0], w.abc_deg[1], w.abc_deg[2]);
    }
    s
}

/// Reads the stations, plans the path and writes its poses.
pub fn plan_grind(req: &GrindRequest) -> Result<GrindReport> {
    let stations_path = if req.weld.is_dir() { req.weld.join(STATIONS_FILE) } else { req.weld.clone() };
    let stations = load_stations(&stations_path)?;
    let params = GrindParams { u_step_mm: req.u_step, wheel_width_mm: req.wheel_width, sample_mm: req.sample };
    let path =
        plan(&stations, &params).map_err(|e| InferError::Evaluate(format!("{}: {e}", stations_path.display())))?;
    if let Some(dir) = req.out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(|source| InferError::Io { path: dir.to_path_buf(), source })?;
    }
    data::write_atomic(&req.out, path_csv(&path).as_bytes())?;
    Ok(GrindReport { path, out: req.out.clone() })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::motion::reconstruct::{ReconstructRequest, reconstruct_weld};
    use data::sim::seam::{SEAM_CALIB_FILE, SeamRequest, simulate_seam};

    type TestResult = std::result::Result<(), Box<dyn std::error::Error>>;

    /// Over a reconstructed curved seam with pose noise: C2 at the knots,
    /// within 0.05 mm of the reconstructed crest, U steps of at most 15 mm
    /// (all equal), V steps of the wheel's width, and a CSV a reader can parse.
    #[test]
    fn a_path_over_a_reconstructed_seam_is_c2_and_follows_the_crest() -> TestResult {
        let dir = tempfile::tempdir()?;
        let sim =
            SeamRequest { count: 400, seed: 11, shift: 0, curved: true, pose_noise: true, out: dir.path().join("sim") };
        simulate_seam(&sim)?;
        let weld_dir = dir.path().join("weld");
        let req = ReconstructRequest::new(sim.out.clone(), None, sim.out.join(SEAM_CALIB_FILE), weld_dir.clone());
        reconstruct_weld(&req)?;
        let out = dir.path().join("path.csv");
        let g = GrindRequest { weld: weld_dir, wheel_width: 4.0, u_step: 15.0, sample: 1.0, out: out.clone() };
        let report = plan_grind(&g)?;
        println!("{}", report.line());
        let path = &report.path;
        assert!(path.jumps.position < 1e-6 && path.jumps.first < 1e-5 && path.jumps.second < 1e-5, "{:?}", path.jumps);
        assert!(path.crest_deviation_mm < 0.05, "{}", path.crest_deviation_mm);
        assert!(path.u_step_mm <= 15.0 && path.u_step_mm > 14.0, "{}", path.u_step_mm);
        for w in path.offsets_mm.windows(2) {
            assert!((w[1] - w[0] - 4.0).abs() < 1e-12);
        }
        let text = std::fs::read_to_string(&out)?;
        let mut lines = text.lines();
        assert_eq!(lines.next(), Some(PATH_HEADER));
        let rows: Vec<Vec<f64>> =
            lines.map(|l| l.split(',').map(|f| f.parse::<f64>().unwrap_or(f64::NAN)).collect()).collect();
        assert_eq!(rows.len(), path.waypoints.len());
        assert!(rows.iter().all(|r| r.len() == 20 && r.iter().all(|x| x.is_finite())));
        let knots = rows.iter().filter(|r| r[0] == 0.0 && r[4] == 1.0).count();
        assert_eq!(knots, path.steps_per_pass);
        let e = plan_grind(&GrindRequest { wheel_width: -1.0, ..g.clone() }).err().map(|e| e.to_string());
        assert!(e.is_some_and(|e| e.contains("wheel_width_mm")));
        Ok(())
    }
}
