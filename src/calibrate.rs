//! `weldsight calibrate camera` and `weldsight simulate target`: argument
//! types and the calls into `data` (target sets, files) and `features`
//! (corners, Zhang, Levenberg–Marquardt, error field).

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

use anyhow::{Context, Result};
use clap::{Args, Subcommand};
use data::calib::{load_calibration, save_calibration};
use data::sim::target::{TRUTH_FILE, TargetRequest, simulate_targets};
use data::target::{detect_views, load_target, load_target_frames, target_path};
use features::calib::corners::CornerParams;
use features::calib::error_field::expected_error_field;
use features::calib::{CalibFlags, RefineParams, calibrate_camera, error_field};
use features::camera::Calibration;
use serde_json::json;

use crate::cli::OutputFormat;

/// `weldsight calibrate …`.
#[derive(Debug, Subcommand)]
pub enum CalibrateCommand {
    /// Camera intrinsics and distortion from checkerboard captures (FORMATS.md §5).
    Camera(CameraArgs),
}

/// Arguments of `calibrate camera`.
#[derive(Debug, Args)]
pub struct CameraArgs {
    /// Target description (`target.toml`); default: the sidecars' `target`, else DIR/target.toml.
    #[arg(long)]
    pub target: Option<PathBuf>,
    /// Calibration file to write (`.toml` or `.json`), atomically.
    #[arg(long)]
    pub out: PathBuf,
    /// Hold k1 at 0 (OpenCV's CALIB_FIX_K1).
    #[arg(long)]
    pub fix_k1: bool,
    /// Hold k2 at 0 (CALIB_FIX_K2).
    #[arg(long)]
    pub fix_k2: bool,
    /// Hold k3 at 0 (CALIB_FIX_K3).
    #[arg(long)]
    pub fix_k3: bool,
    /// Hold p1 = p2 = 0 (CALIB_ZERO_TANGENT_DIST).
    #[arg(long)]
    pub zero_tangent_dist: bool,
    /// Hold the principal point at the image centre (CALIB_FIX_PRINCIPAL_POINT).
    #[arg(long)]
    pub fix_principal_point: bool,
    /// Corners farther than K·σ from their reprojection are rejected and the fit redone (0: keep all).
    #[arg(long, default_value_t = 4.0)]
    pub outlier_k: f64,
    /// A true calibration to judge the result by (the error field of FORMATS.md §5).
    #[arg(long)]
    pub truth: Option<PathBuf>,
    /// Output: a table for people, or one JSON summary object.
    #[arg(long, value_enum, default_value_t)]
    pub format: OutputFormat,
    /// Directory of target captures with their sidecars.
    pub dir: PathBuf,
}

/// Runs a `calibrate` command, printing to stdout.
pub fn run(cmd: &CalibrateCommand) -> Result<ExitCode> {
    let stdout = std::io::stdout();
    let mut out = stdout.lock();
    match cmd {
        CalibrateCommand::Camera(a) => camera(a, &mut out),
    }
}

impl CameraArgs {
    fn params(&self) -> RefineParams {
        RefineParams {
            flags: CalibFlags {
                fix_focal_length: false,
                fix_principal_point: self.fix_principal_point,
                fix_k1: self.fix_k1,
                fix_k2: self.fix_k2,
                fix_k3: self.fix_k3,
                zero_tangent_dist: self.zero_tangent_dist,
            },
            outlier_k: if self.outlier_k > 0.0 { self.outlier_k } else { f64::INFINITY },
            ..RefineParams::default()
        }
    }
}

/// `calibrate camera`: detect, calibrate, write, report.
pub fn camera(a: &CameraArgs, out: &mut dyn Write) -> Result<ExitCode> {
    let start = Instant::now();
    let frames = load_target_frames(&a.dir)?;
    let tpath = target_path(&a.dir, &frames, a.target.as_deref());
    let (_, board) = load_target(&tpath)?;
    let found = detect_views(&frames, &board, &CornerParams::default());
    let detect_s = start.elapsed().as_secs_f64();
    if found.views.len() < features::calib::refine::MIN_VIEWS {
        let why: Vec<String> = found.skipped.iter().map(|s| format!("{}: {}", s.frame, s.why)).collect();
        anyhow::bail!(
            "{}: the board was found in {} frame(s); calibration needs at least {} usable frames{}{}",
            a.dir.display(),
            found.views.len(),
            features::calib::refine::MIN_VIEWS,
            if why.is_empty() { "" } else { "; skipped " },
            why.join("; ")
        );
    }
    let (w, h) = found.size;
    let cal = calibrate_camera(&board, &found.views, w, h, &a.params())
        .with_context(|| format!("calibrating from {}", a.dir.display()))?;
    let total_s = start.elapsed().as_secs_f64();
    let expected = expected_error_field(&cal.camera, &cal.covariance)?;
    let judged = match &a.truth {
        Some(p) => {
            let truth = load_calibration(p)?;
            Some(error_field(&cal.camera, &truth.camera)?)
        }
        None => None,
    };
    let calibration =
        Calibration { mm_per_px: None, camera: cal.camera.clone(), laser_planes: vec![], tool_from_camera: None };
    save_calibration(&calibration, &a.out)?;
    let frames_json: Vec<serde_json::Value> = found
        .views
        .iter()
        .zip(&cal.view_rms)
        .zip(&cal.inliers)
        .map(|((v, rms), keep)| {
            json!({ "frame": v.name, "corners": keep.iter().filter(|k| **k).count(),
                    "outliers": keep.iter().filter(|k| !**k).count(), "rms_px": rms })
        })
        .collect();
    match a.format {
        OutputFormat::Json => {
            let summary = json!({
                "ok": true,
                "out": a.out.display().to_string(),
                "frames": frames_json,
                "skipped": found.skipped,
                "rms_px": cal.rms,
                "sigma_px": cal.sigma,
                "outliers": cal.outliers,
                "camera": cal.camera,
                "expected_error_px": { "mean": expected.mean, "max": expected.max, "rms": expected.rms },
                "error_field_px": judged.as_ref().map(|f| json!({ "mean": f.mean, "max": f.max, "rms": f.rms })),
                "seconds": { "detection": detect_s, "total": total_s },
            });
            writeln!(out, "{summary}")?;
        }
        OutputFormat::Table => {
            writeln!(out, "{:<32} {:>7} {:>8} {:>8}", "frame", "corners", "outliers", "rms_px")?;
            for f in &frames_json {
                writeln!(
                    out,
                    "{:<32} {:>7} {:>8} {:>8.4}",
                    f["frame"].as_str().unwrap_or(""),
                    f["corners"],
                    f["outliers"],
                    f["rms_px"].as_f64().unwrap_or(f64::NAN)
                )?;
            }
            for s in &found.skipped {
                writeln!(out, "skipped {}: {}", s.frame, s.why)?;
            }
            let c = &cal.camera;
            writeln!(
                out,
                "overall rms {:.4} px over {} frames, {} outliers rejected; sigma {:.4} px",
                cal.rms,
                found.views.len(),
                cal.outliers,
                cal.sigma
            )?;
            writeln!(
                out,
                "camera {}x{}: fx {:.3} fy {:.3} cx {:.3} cy {:.3} distortion {:?}",
                c.width,
                c.height,
                c.fx,
                c.fy,
                c.cx,
                c.cy,
                c.distortion.iter().map(|k| format!("{k:.6}")).collect::<Vec<_>>()
            )?;
            writeln!(
                out,
                "expected error from the corner noise: mean {:.4} px, max {:.4} px",
                expected.mean, expected.max
            )?;
            if let Some(f) = &judged {
                writeln!(out, "error field against the truth: mean {:.4} px, max {:.4} px", f.mean, f.max)?;
            }
            writeln!(out, "wrote {} ({total_s:.2} s, detection {detect_s:.2} s)", a.out.display())?;
        }
    }
    Ok(ExitCode::SUCCESS)
}

/// `simulate target`: a checkerboard set with its truth in `truth-calib.toml`.
pub fn simulate_target(
    count: usize,
    seed: u64,
    shift: u8,
    laser: bool,
    hand_eye: bool,
    dir: &Path,
) -> Result<ExitCode> {
    let req = TargetRequest { count, seed, shift, laser, hand_eye, out: dir.to_path_buf() };
    let sum = simulate_targets(&req)?;
    println!(
        "wrote {} target poses ({} frames) to {}; the truth is in {}",
        sum.ambient.len(),
        sum.ambient.len() + sum.laser.len(),
        dir.display(),
        dir.join(TRUTH_FILE).display()
    );
    Ok(ExitCode::SUCCESS)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn args(dir: &Path, out: &Path) -> CameraArgs {
        CameraArgs {
            target: None,
            out: out.to_path_buf(),
            fix_k1: false,
            fix_k2: false,
            fix_k3: false,
            zero_tangent_dist: false,
            fix_principal_point: false,
            outlier_k: 4.0,
            truth: Some(dir.join(TRUTH_FILE)),
            format: OutputFormat::Json,
            dir: dir.to_path_buf(),
        }
    }

    #[test]
    fn calibrate_camera_reports_frames_skips_and_refuses_too_few() -> Result<()> {
        let dir = std::env::temp_dir().join(format!("weldsight-cli-calib-{}", std::process::id()));
        simulate_targets(&TargetRequest {
            count: 6,
            seed: 77,
            shift: 0,
            laser: false,
            hand_eye: false,
            out: dir.clone(),
        })?;
        // A frame with no board in it.
        let blank = features::image::GrayImage::zeros(640, 480)?;
        data::capture::save_png8(&blank, &dir.join("target_900_ambient.png"))?;
        let cal = dir.join("out").join("calib.toml");
        let mut buf = Vec::new();
        camera(&args(&dir, &cal), &mut buf)?;
        let v: serde_json::Value = serde_json::from_slice(&buf)?;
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
        let mut a = args(&few, &cal2);
        a.truth = None;
        let e = camera(&a, &mut Vec::new()).err().map(|e| format!("{e:#}")).unwrap_or_default();
        assert!(e.contains("at least 3 usable frames") && e.contains("target_900_ambient.png"), "{e}");
        assert!(!cal2.exists());
        std::fs::remove_dir_all(&dir).ok();
        Ok(())
    }
}
