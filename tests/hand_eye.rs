//! `weldsight calibrate hand-eye` end to end on simulated sets (seeds not
//! used while developing): the sphere method within issue 16's bound
//! (0.05°, 0.1 mm with 0.02 mm profile noise), the AX = XB target method
//! with the camera calibrated from the same frames, and bad input refused
//! by name with nothing written.

mod common;

use std::path::Path;

use common::{TempDir, TestResult, describe, weldsight};
use serde_json::Value;

fn run(args: &[&str]) -> Result<std::process::Output, Box<dyn std::error::Error>> {
    Ok(weldsight().args(args).output()?)
}

fn path(p: &Path) -> &str {
    p.to_str().unwrap_or_default()
}

/// Runs `calibrate hand-eye` with `--format json` and returns the summary.
fn hand_eye(dir: &Path, extra: &[&str]) -> Result<Value, Box<dyn std::error::Error>> {
    let out = dir.join("hand-eye.toml");
    let truth = dir.join("truth-calib.toml");
    let mut args = vec!["calibrate", "hand-eye", path(dir), "--out", path(&out), "--truth", path(&truth)];
    args.extend_from_slice(extra);
    args.extend_from_slice(&["--format", "json"]);
    let o = run(&args)?;
    assert!(o.status.success(), "{}", describe(&o));
    let v: Value = serde_json::from_slice(&o.stdout)?;
    assert!(out.exists(), "the calibration is written");
    Ok(v)
}

fn judged(v: &Value) -> Result<(f64, f64, f64, f64), Box<dyn std::error::Error>> {
    let j = &v["judged"];
    let f = |k: &str| j[k].as_f64().ok_or_else(|| format!("no {k} in {v}"));
    Ok((f("rotation_deg")?, f("translation_mm")?, f("closed_form_rotation_deg")?, f("closed_form_translation_mm")?))
}

#[test]
fn the_sphere_method_meets_the_issue_bound() -> TestResult {
    for (seed, shift, bound) in [(9161u64, "0", [0.05, 0.1]), (9163, "1", [0.1, 0.2])] {
        let dir = TempDir::new("hand-eye-sphere")?;
        let o = run(&[
            "simulate",
            "sphere",
            "--count",
            "20",
            "--seed",
            &seed.to_string(),
            "--shift",
            shift,
            "--out",
            path(dir.path()),
        ])?;
        assert!(o.status.success(), "{}", describe(&o));
        let v = hand_eye(dir.path(), &[])?;
        let (rot, tr, rot0, tr0) = judged(&v)?;
        eprintln!(
            "sphere seed {seed} shift {shift}: rotation {rot:.4}° translation {tr:.4} mm (closed form {rot0:.4}° {tr0:.4} mm), \
             rms {} mm, jackknife {}° {} mm",
            v["rms_mm"], v["rotation_std_deg"], v["translation_std_mm"]
        );
        assert_eq!(v["method"], "sphere");
        assert!(rot <= bound[0] && tr <= bound[1], "seed {seed}: {rot}° {tr} mm");
        // The written file keeps the sensor's camera and plane.
        let text = std::fs::read_to_string(dir.join("hand-eye.toml"))?;
        assert!(text.contains("[tool_from_camera]") && text.contains("[[laser_planes]]") && text.contains("[camera]"));
    }
    Ok(())
}

#[test]
fn the_target_method_with_a_calibrated_camera() -> TestResult {
    let dir = TempDir::new("hand-eye-target")?;
    let o = run(&["simulate", "target", "--hand-eye", "--count", "20", "--seed", "9162", "--out", path(dir.path())])?;
    assert!(o.status.success(), "{}", describe(&o));
    let camera = dir.join("camera.toml");
    let o = run(&["calibrate", "camera", path(dir.path()), "--out", path(&camera)])?;
    assert!(o.status.success(), "{}", describe(&o));
    let v = hand_eye(dir.path(), &["--calib", path(&camera)])?;
    let (rot, tr, rot0, tr0) = judged(&v)?;
    eprintln!(
        "target seed 9162, calibrated camera: rotation {rot:.4}° translation {tr:.4} mm (closed form {rot0:.4}° {tr0:.4} mm), \
         rms {} mm, jackknife {}° {} mm",
        v["rms_mm"], v["rotation_std_deg"], v["translation_std_mm"]
    );
    assert_eq!(v["method"], "target");
    assert!(rot <= 0.1 && tr <= 0.2, "{rot}° {tr} mm");
    let truth = dir.join("truth-calib.toml");
    let v = hand_eye(dir.path(), &["--calib", path(&truth)])?;
    let (rot, tr, _, _) = judged(&v)?;
    eprintln!("target seed 9162, true camera: rotation {rot:.4}° translation {tr:.4} mm");
    assert!(rot <= 0.05 && tr <= 0.1, "{rot}° {tr} mm");
    Ok(())
}

#[test]
fn sets_that_cannot_fix_the_transform_are_refused_and_nothing_is_written() -> TestResult {
    // Sphere profiles without the rotated poses: the translation is undetermined.
    let dir = TempDir::new("hand-eye-bad")?;
    let o = run(&["simulate", "sphere", "--count", "12", "--seed", "9164", "--out", path(dir.path())])?;
    assert!(o.status.success(), "{}", describe(&o));
    for i in 6..12 {
        std::fs::remove_file(dir.join(format!("sphere_{i:03}.csv")))?;
        std::fs::remove_file(dir.join(format!("sphere_{i:03}.json")))?;
    }
    let out = dir.join("out.toml");
    let o = run(&["calibrate", "hand-eye", path(dir.path()), "--out", path(&out)])?;
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && err.contains("undetermined"), "{}", describe(&o));
    assert!(!out.exists());
    // Target frames without robot poses.
    let dir = TempDir::new("hand-eye-norobot")?;
    let o = run(&["simulate", "target", "--count", "4", "--seed", "9165", "--out", path(dir.path())])?;
    assert!(o.status.success(), "{}", describe(&o));
    let truth = dir.join("truth-calib.toml");
    let o = run(&["calibrate", "hand-eye", "--calib", path(&truth), path(dir.path()), "--out", path(&out)])?;
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && err.contains("robot_pose") && err.contains("at least 3"), "{}", describe(&o));
    assert!(!out.exists());
    Ok(())
}
