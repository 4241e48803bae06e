//! `calibrate camera --report` and `calibrate laser --report` on a small
//! simulated target set, `calibrate hand-eye --report` on sphere profiles: each page is written, self-contained, carries its
//! section titles and plots, and renders in headless Chromium without
//! console errors to a screenshot that is not blank. The corner-coverage
//! plot holds one mark per detected corner. `--corners` writes mrcal's corners
//! file (every corner, by frame), and `evaluate calibration` judges the file
//! as `--truth` did (the truth against itself: exact; a missing file: exit 1
//! naming it). The screenshots stay under the
//! target dir's `tmp/calibration-shots/` for a person to look at.
//!
//! Needs Debian's `chromium`, which `.ci/run` installs.

use std::path::{Path, PathBuf};

use infer::report::calibration::{CAMERA_SECTIONS, HAND_EYE_SECTIONS, LASER_SECTIONS};

mod common;

use common::{TempDir, TestResult, describe, screenshot, weldsight};

fn shots() -> std::io::Result<PathBuf> {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("calibration-shots");
    std::fs::create_dir_all(&dir)?;
    Ok(dir)
}

fn s(p: &Path) -> String {
    p.display().to_string()
}

fn run_ok(args: &[&str]) -> TestResult {
    let o = weldsight().args(args).output()?;
    if !o.status.success() {
        return Err(format!("weldsight {}: {}", args.join(" "), describe(&o)).into());
    }
    Ok(())
}

fn check_page(html: &str, sections: &[&str]) -> TestResult {
    assert!(html.starts_with("<!DOCTYPE html>"), "not an HTML page");
    assert!(!html.contains("src=\"http") && !html.contains("<script"), "the page must be self-contained");
    assert!(!html.contains("plot-error"), "a plot could not be drawn");
    for t in sections {
        assert!(html.contains(&format!("<h2>{t}</h2>")), "the report lacks the section {t}");
    }
    Ok(())
}

#[test]
fn camera_and_laser_reports_render_with_their_sections() -> TestResult {
    let tmp = TempDir::new("calib-report")?;
    let set = tmp.join("target");
    run_ok(&["simulate", "target", "--laser", "--count", "8", "--seed", "8103", "--out", &s(&set)])?;
    let camera = tmp.join("camera.toml");
    let camera_page = tmp.join("camera.html");
    let corners = tmp.join("corners.vnl");
    let o = weldsight()
        .args(["calibrate", "camera", &s(&set), "--out", &s(&camera), "--report", &s(&camera_page)])
        .args(["--corners", &s(&corners), "--truth", &s(&set.join("truth-calib.toml")), "--format", "json"])
        .output()?;
    assert!(o.status.success(), "{}", describe(&o));
    let summary: serde_json::Value = serde_json::from_slice(&o.stdout)?;
    // mrcal's corners file: every corner of every frame used, named by its frame.
    let vnl = std::fs::read_to_string(&corners)?;
    let rows: Vec<&str> = vnl.lines().filter(|l| !l.starts_with('#')).collect();
    assert_eq!(rows.len(), 8 * 88, "one row per corner");
    for r in &rows {
        let f: Vec<&str> = r.split(' ').collect();
        assert!(f.len() == 4 && set.join(f[0]).is_file() && f[3] == "0", "{r}");
        assert!(f[1].parse::<f64>().is_ok_and(|u| (0.0..640.0).contains(&u)), "{r}");
    }
    // evaluate calibration judges a file as calibrate camera --truth did; the truth against itself is exact.
    let judge = |calib: &Path| -> Result<serde_json::Value, Box<dyn std::error::Error>> {
        let o = weldsight()
            .args(["evaluate", "calibration", &s(calib), "--truth", &s(&set.join("truth-calib.toml"))])
            .args(["--format", "json"])
            .output()?;
        assert!(o.status.success(), "{}", describe(&o));
        Ok(serde_json::from_slice(&o.stdout)?)
    };
    let j = judge(&camera)?;
    assert_eq!(j["mean_px"].as_f64(), summary["error_field_px"]["mean"].as_f64(), "{j} {summary}");
    assert_eq!(j["max_px"].as_f64(), summary["error_field_px"]["max"].as_f64());
    let exact = judge(&set.join("truth-calib.toml"))?;
    assert!(exact["max_px"].as_f64().is_some_and(|m| m < 1e-9), "{exact}");
    // A calibration whose error field is not finite is an error, not a result.
    let wild = tmp.join("wild.toml");
    std::fs::write(
        &wild,
        "[camera]\nwidth = 640\nheight = 480\nfx = 695.0\nfy = 699.0\ncx = 323.0\ncy = 241.0\ndistortion = [1e300, 0.0, 0.0, 0.0, 0.0]\n",
    )?;
    let o = weldsight().args(["evaluate", "calibration", &s(&wild), "--truth", &s(&camera)]).output()?;
    assert_eq!(o.status.code(), Some(1), "{}", describe(&o));
    assert!(String::from_utf8_lossy(&o.stderr).contains("not finite"), "{}", describe(&o));
    let o = weldsight().args(["evaluate", "calibration", "missing.toml", "--truth", &s(&camera)]).output()?;
    assert_eq!(o.status.code(), Some(1), "{}", describe(&o));
    assert!(String::from_utf8_lossy(&o.stderr).contains("missing.toml"), "{}", describe(&o));
    let html = std::fs::read_to_string(&camera_page)?;
    check_page(&html, &CAMERA_SECTIONS)?;
    // Coverage, arrows, residual scatter, RMS bars, expected-error map.
    assert!(html.matches("<svg").count() >= 5, "{} plots", html.matches("<svg").count());
    for label in ["u (px)", "v (px)", "RMS (px)", "Colour key (px)", "Expected projection error"] {
        assert!(html.contains(label), "the camera report lacks {label}");
    }
    // Every corner of the 8 frames (11 × 8 inner corners each) is counted in
    // the coverage plot's title, and each kept one is one dot on it.
    let coverage = html.split("<h2>Corner coverage</h2>").nth(1).and_then(|r| r.split("<h2>").next()).unwrap_or("");
    let counts = coverage.split("Corners of all 8 frames (").nth(1).and_then(|r| r.split(')').next()).unwrap_or("");
    let numbers: Vec<usize> = counts.split(|c: char| !c.is_ascii_digit()).filter_map(|w| w.parse().ok()).collect();
    assert_eq!(numbers.len(), 2, "coverage title: {counts}");
    assert_eq!(numbers.iter().sum::<usize>(), 8 * 88, "{counts}");
    assert_eq!(coverage.matches("<circle").count(), numbers[0], "one dot per kept corner");
    screenshot(&camera_page, &shots()?.join("camera.png"), (1400, 3600))?;

    let laser = tmp.join("laser.toml");
    let laser_page = tmp.join("laser.html");
    run_ok(&[
        "calibrate",
        "laser",
        "--calib",
        &s(&camera),
        &s(&set),
        "--out",
        &s(&laser),
        "--report",
        &s(&laser_page),
    ])?;
    let html = std::fs::read_to_string(&laser_page)?;
    check_page(&html, &LASER_SECTIONS)?;
    assert!(html.matches("<svg").count() >= 3);
    for label in ["distance to the plane (mm)", "along the first in-plane axis (mm)", "RMS (mm)", "points"] {
        assert!(html.contains(label), "the laser report lacks {label}");
    }
    screenshot(&laser_page, &shots()?.join("laser.png"), (1400, 2000))?;
    Ok(())
}

#[test]
fn the_hand_eye_report_renders_with_its_sections_and_every_pose() -> TestResult {
    let tmp = TempDir::new("hand-eye-report")?;
    let set = tmp.join("sphere");
    run_ok(&["simulate", "sphere", "--count", "12", "--seed", "8104", "--out", &s(&set)])?;
    let page = tmp.join("hand-eye.html");
    let truth = set.join("truth-calib.toml");
    let out = tmp.join("calib.toml");
    run_ok(&["calibrate", "hand-eye", &s(&set), "--out", &s(&out), "--truth", &s(&truth), "--report", &s(&page)])?;
    let html = std::fs::read_to_string(&page)?;
    check_page(&html, &HAND_EYE_SECTIONS)?;
    for label in ["tool_from_camera", "error against the truth", "RMS (mm)", "circle radius (mm)"] {
        assert!(html.contains(label), "the hand-eye report lacks {label}");
    }
    // One row per profile used in the pose table.
    let poses = html.split("<h2>Poses</h2>").nth(1).unwrap_or("");
    let used = std::fs::read_dir(&set)?
        .filter_map(|e| e.ok())
        .filter(|e| e.path().extension().is_some_and(|x| x == "csv"))
        .count();
    assert_eq!(poses.matches("<tr><td>").count(), used, "a row per pose");
    screenshot(&page, &shots()?.join("hand-eye.png"), (1400, 1800))?;
    Ok(())
}
