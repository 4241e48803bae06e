//! `calibrate camera --report` and `calibrate laser --report` on a small
//! simulated target set, `calibrate hand-eye --report` on sphere profiles: each page is written, self-contained, carries its
//! section titles and plots, and renders in headless Chromium without
//! console errors to a screenshot that is not blank. The corner-coverage
//! plot holds one mark per detected corner. The screenshots stay under the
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
    run_ok(&["calibrate", "camera", &s(&set), "--out", &s(&camera), "--report", &s(&camera_page)])?;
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
