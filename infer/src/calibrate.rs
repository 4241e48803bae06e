//! `weldsight calibrate camera` as a library call: the board's corners in
//! every ambient frame of a target set ([`data::target::detect_views`]),
//! Zhang's closed form refined by Levenberg–Marquardt with outlier
//! rejection ([`features::calib::calibrate_camera`]), the calibration file
//! written atomically, and a summary: per-frame and overall RMS (px),
//! outliers, the frames skipped and why, the error field expected from the
//! corner noise and, with a true calibration, the error field against it
//! (FORMATS.md §5). [`CameraReport::json`] and [`CameraReport::table`] are
//! the command's two outputs.

use std::fmt::Write as _;
use std::path::PathBuf;
use std::time::Instant;

use data::calib::{load_calibration, save_calibration};
use data::target::{detect_views, load_target, load_target_frames, target_path};
use features::calib::corners::CornerParams;
use features::calib::error_field::expected_error_field;
use features::calib::refine::MIN_VIEWS;
use features::calib::{CalibFlags, ErrorField, RefineParams, calibrate_camera, error_field};
use features::camera::{Calibration, Camera};
use serde_json::json;

use crate::{InferError, Result};

/// What `calibrate camera` is asked to do (with the `cli` feature, its
/// command-line arguments too).
#[derive(Debug, Clone)]
#[cfg_attr(feature = "cli", derive(clap::Args))]
pub struct CameraJob {
    /// Directory of target captures with their sidecars.
    pub dir: PathBuf,
    /// Target description (`target.toml`); default: the sidecars' `target`, else DIR/target.toml.
    #[cfg_attr(feature = "cli", arg(long))]
    pub target: Option<PathBuf>,
    /// Calibration file to write (`.toml`, `.json`, or OpenCV's `.yml`/`.xml`), atomically.
    #[cfg_attr(feature = "cli", arg(long))]
    pub out: PathBuf,
    /// Which parameters are held (OpenCV's flags).
    #[cfg_attr(feature = "cli", command(flatten))]
    pub flags: CameraFlags,
    /// Corners farther than K·σ from their reprojection are rejected and the fit redone (0 or less: keep all).
    #[cfg_attr(feature = "cli", arg(long, value_name = "K", default_value_t = 4.0))]
    pub outlier_k: f64,
    /// A true calibration to judge the result by (the error field of FORMATS.md §5).
    #[cfg_attr(feature = "cli", arg(long))]
    pub truth: Option<PathBuf>,
}

/// The inputs of `calibrate laser` and `calibrate hand-eye`.
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(feature = "cli", derive(clap::Args))]
pub struct CalibInputs {
    /// Directory of the captures with their sidecars: target frames (ambient and laser, with robot poses for
    /// hand-eye), or sphere profiles.
    pub dir: PathBuf,
    /// The calibration to start from (any format; the camera, and for sphere profiles its light plane);
    /// default: the sidecars' `calibration`.
    #[cfg_attr(feature = "cli", arg(long))]
    pub calib: Option<PathBuf>,
    /// Target description (`target.toml`) of target frames; default: the sidecars' `target`, else DIR/target.toml.
    #[cfg_attr(feature = "cli", arg(long))]
    pub target: Option<PathBuf>,
    /// A true calibration to judge the result by (FORMATS.md §5).
    #[cfg_attr(feature = "cli", arg(long))]
    pub truth: Option<PathBuf>,
}

impl CalibInputs {
    /// The inputs in `dir`, the calibration and target from the sidecars, no truth.
    pub fn new(dir: impl Into<PathBuf>) -> Self {
        Self { dir: dir.into(), calib: None, target: None, truth: None }
    }
}

/// The parameters `calibrate camera` may hold, as OpenCV's flags name them.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
#[cfg_attr(feature = "cli", derive(clap::Args))]
pub struct CameraFlags {
    /// Hold k1 at 0 (OpenCV's CALIB_FIX_K1).
    #[cfg_attr(feature = "cli", arg(long))]
    pub fix_k1: bool,
    /// Hold k2 at 0 (CALIB_FIX_K2).
    #[cfg_attr(feature = "cli", arg(long))]
    pub fix_k2: bool,
    /// Hold k3 at 0 (CALIB_FIX_K3).
    #[cfg_attr(feature = "cli", arg(long))]
    pub fix_k3: bool,
    /// Hold p1 = p2 = 0 (CALIB_ZERO_TANGENT_DIST).
    #[cfg_attr(feature = "cli", arg(long))]
    pub zero_tangent_dist: bool,
    /// Hold the principal point at the image centre (CALIB_FIX_PRINCIPAL_POINT).
    #[cfg_attr(feature = "cli", arg(long))]
    pub fix_principal_point: bool,
}

impl CameraFlags {
    /// The solver's flags (the focal length is always free).
    pub fn to_calib(self) -> CalibFlags {
        CalibFlags {
            fix_focal_length: false,
            fix_principal_point: self.fix_principal_point,
            fix_k1: self.fix_k1,
            fix_k2: self.fix_k2,
            fix_k3: self.fix_k3,
            zero_tangent_dist: self.zero_tangent_dist,
        }
    }
}

/// One frame used: corners kept, outliers, RMS reprojection error (px).
#[derive(Debug, Clone, serde::Serialize)]
pub struct FrameFit {
    /// The frame's file name.
    pub frame: String,
    /// Corners kept.
    pub corners: usize,
    /// Corners rejected as outliers.
    pub outliers: usize,
    /// RMS reprojection error of the kept corners (px).
    pub rms_px: f64,
}

/// The result of a camera calibration, as the command reports it.
#[derive(Debug, Clone)]
pub struct CameraReport {
    /// The file written.
    pub out: PathBuf,
    /// The frames used.
    pub frames: Vec<FrameFit>,
    /// Frames skipped, with the reason.
    pub skipped: Vec<data::target::Skipped>,
    /// Overall RMS reprojection error (px).
    pub rms_px: f64,
    /// Estimated corner noise σ (px).
    pub sigma_px: f64,
    /// Corners rejected in all.
    pub outliers: usize,
    /// The calibrated camera.
    pub camera: Camera,
    /// The error field expected from the corner noise (px).
    pub expected: ErrorField,
    /// The error field against the truth, when one was given (px).
    pub judged: Option<ErrorField>,
    /// The detected corners of each used frame (px), in [`Self::frames`]' order.
    pub corners: Vec<Vec<[f64; 2]>>,
    /// Each corner's residual `observed − projected` (px), per frame.
    pub residuals: Vec<Vec<[f64; 2]>>,
    /// Whether each corner was kept (false: rejected as an outlier), per frame.
    pub inliers: Vec<Vec<bool>>,
    /// Seconds of corner detection.
    pub detect_s: f64,
    /// Seconds in all.
    pub total_s: f64,
}

/// Detects, calibrates, writes the calibration file, and reports. Fewer
/// than [`MIN_VIEWS`] usable frames is an error naming the skipped ones,
/// and no file is written.
pub fn calibrate_dir(job: &CameraJob) -> Result<CameraReport> {
    let start = Instant::now();
    let frames = load_target_frames(&job.dir)?;
    let tpath = target_path(&job.dir, &frames, job.target.as_deref());
    let (_, board) = load_target(&tpath)?;
    let found = detect_views(&frames, &board, &CornerParams::default());
    let detect_s = start.elapsed().as_secs_f64();
    if found.views.len() < MIN_VIEWS {
        let why: Vec<String> = found.skipped.iter().map(|s| format!("{}: {}", s.frame, s.why)).collect();
        return Err(InferError::TargetViews {
            dir: job.dir.clone(),
            problem: format!(
                "the board was found in {} frame(s); calibration needs at least {MIN_VIEWS} usable frames{}{}",
                found.views.len(),
                if why.is_empty() { "" } else { "; skipped " },
                why.join("; ")
            ),
        });
    }
    let (w, h) = found.size;
    let outlier_k = if job.outlier_k > 0.0 { job.outlier_k } else { f64::INFINITY };
    let params = RefineParams { flags: job.flags.to_calib(), outlier_k, ..RefineParams::default() };
    let cal = calibrate_camera(&board, &found.views, w, h, &params)
        .map_err(|source| InferError::Calibrate { dir: job.dir.clone(), source })?;
    let total_s = start.elapsed().as_secs_f64();
    let expected = expected_error_field(&cal.camera, &cal.covariance)?;
    let judged = match &job.truth {
        Some(p) => Some(error_field(&cal.camera, &load_calibration(p)?.camera)?),
        None => None,
    };
    let calibration =
        Calibration { mm_per_px: None, camera: cal.camera.clone(), laser_planes: vec![], tool_from_camera: None };
    save_calibration(&calibration, &job.out)?;
    let frames = found
        .views
        .iter()
        .zip(&cal.view_rms)
        .zip(&cal.inliers)
        .map(|((v, &rms_px), keep)| FrameFit {
            frame: v.name.clone(),
            corners: keep.iter().filter(|k| **k).count(),
            outliers: keep.iter().filter(|k| !**k).count(),
            rms_px,
        })
        .collect();
    Ok(CameraReport {
        out: job.out.clone(),
        frames,
        corners: found.views.iter().map(|v| v.points.clone()).collect(),
        residuals: cal.residuals,
        inliers: cal.inliers,
        skipped: found.skipped,
        rms_px: cal.rms,
        sigma_px: cal.sigma,
        outliers: cal.outliers,
        camera: cal.camera,
        expected,
        judged,
        detect_s,
        total_s,
    })
}

impl CameraReport {
    /// The one-object JSON summary (`--format json`).
    pub fn json(&self) -> serde_json::Value {
        let field = |f: &ErrorField| json!({ "mean": f.mean, "max": f.max, "rms": f.rms });
        json!({
            "ok": true,
            "out": self.out.display().to_string(),
            "frames": self.frames,
            "skipped": self.skipped,
            "rms_px": self.rms_px,
            "sigma_px": self.sigma_px,
            "outliers": self.outliers,
            "camera": self.camera,
            "expected_error_px": field(&self.expected),
            "error_field_px": self.judged.as_ref().map(field),
            "seconds": { "detection": self.detect_s, "total": self.total_s },
        })
    }

    /// The detected corners as mrcal's corners file (vnl: `filename x y
    /// level`, every corner of each used frame in the board's order, x
    /// fastest, level 0), for `mrcal-calibrate-cameras --corners-cache`:
    /// mrcal solving on weldsight's corners.
    pub fn mrcal_corners(&self) -> String {
        let mut s = String::from("# filename x y level\n");
        for (f, pts) in self.frames.iter().zip(&self.corners) {
            for p in pts {
                let _ = writeln!(s, "{} {:.6} {:.6} 0", f.frame, p[0], p[1]);
            }
        }
        s
    }

    /// The camera as an OpenCV FileStorage YAML (`--format opencv`; `cv::FileStorage` reads it).
    pub fn opencv_yaml(&self) -> String {
        let cal = features::camera::Calibration {
            mm_per_px: None,
            camera: self.camera.clone(),
            laser_planes: vec![],
            tool_from_camera: None,
        };
        data::opencv::to_opencv(&cal, data::opencv::OpenCvSyntax::Yaml)
    }

    /// The table for people.
    pub fn table(&self) -> String {
        let mut s = format!("{:<32} {:>7} {:>8} {:>8}\n", "frame", "corners", "outliers", "rms_px");
        for f in &self.frames {
            let _ = writeln!(s, "{:<32} {:>7} {:>8} {:>8.4}", f.frame, f.corners, f.outliers, f.rms_px);
        }
        for k in &self.skipped {
            let _ = writeln!(s, "skipped {}: {}", k.frame, k.why);
        }
        let c = &self.camera;
        let _ = writeln!(
            s,
            "overall rms {:.4} px over {} frames, {} outliers rejected; sigma {:.4} px",
            self.rms_px,
            self.frames.len(),
            self.outliers,
            self.sigma_px
        );
        let _ = writeln!(
            s,
            "camera {}x{}: fx {:.3} fy {:.3} cx {:.3} cy {:.3} distortion {:?}",
            c.width,
            c.height,
            c.fx,
            c.fy,
            c.cx,
            c.cy,
            c.distortion.iter().map(|k| format!("{k:.6}")).collect::<Vec<_>>()
        );
        let _ = writeln!(
            s,
            "expected error from the corner noise: mean {:.4} px, max {:.4} px",
            self.expected.mean, self.expected.max
        );
        if let Some(f) = &self.judged {
            let _ = writeln!(s, "error field against the truth: mean {:.4} px, max {:.4} px", f.mean, f.max);
        }
        let _ = writeln!(s, "wrote {} ({:.2} s, detection {:.2} s)", self.out.display(), self.total_s, self.detect_s);
        s
    }
}

#[cfg(test)]
mod tests {
    use std::path::Path;

    use data::sim::target::{TRUTH_FILE, TargetRequest, simulate_targets};

    use super::*;

    fn job(dir: &Path, out: &Path) -> CameraJob {
        CameraJob {
            dir: dir.to_path_buf(),
            target: None,
            out: out.to_path_buf(),
            flags: CameraFlags::default(),
            outlier_k: 4.0,
            truth: Some(dir.join(TRUTH_FILE)),
        }
    }

    #[test]
    fn calibrate_camera_reports_frames_skips_and_refuses_too_few() -> std::result::Result<(), Box<dyn std::error::Error>>
    {
        let dir = std::env::temp_dir().join(format!("weldsight-infer-calib-{}", std::process::id()));
        std::fs::remove_dir_all(&dir).ok();
        simulate_targets(&TargetRequest {
            count: 6,
            seed: 77,
            shift: 0,
            laser: false,
            cross: false,
            hand_eye: false,
            out: dir.clone(),
        })?;
        // A frame with no board in it.
        let blank = features::image::GrayImage::zeros(640, 480)?;
        data::capture::save_png8(&blank, &dir.join("target_900_ambient.png"))?;
        let cal = dir.join("out").join("calib.toml");
        let v = calibrate_dir(&job(&dir, &cal))?.json();
        assert_eq!(v["frames"].as_array().map(Vec::len), Some(6), "{v}");
        assert_eq!(v["skipped"][0]["frame"], "target_900_ambient.png");
        assert!(v["skipped"][0]["why"].as_str().is_some_and(|w| w.contains("checkerboard not found")));
        assert!(v["error_field_px"]["mean"].as_f64().is_some_and(|m| m < 0.5), "{v}");
        assert!(load_calibration(&cal).is_ok());

        // Two usable frames: an error that names the skipped ones, and no file.
        let few = dir.join("few");
        std::fs::create_dir_all(&few)?;
        for entry in std::fs::read_dir(&dir)? {
            let p = entry?.path();
            let name = p.file_name().and_then(|n| n.to_str()).unwrap_or("").to_string();
            if name.starts_with("target_000")
                || name.starts_with("target_001")
                || name.starts_with("target_900")
                || name == "target.toml"
            {
                std::fs::copy(&p, few.join(&name))?;
            }
        }
        let cal2 = few.join("calib.toml");
        let mut j = job(&few, &cal2);
        j.truth = None;
        let e = calibrate_dir(&j).err().map(|e| e.to_string()).unwrap_or_default();
        assert!(e.contains("at least 3 usable frames") && e.contains("target_900_ambient.png"), "{e}");
        assert!(!cal2.exists());
        std::fs::remove_dir_all(&dir).ok();
        Ok(())
    }
}
