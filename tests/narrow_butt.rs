//! End-to-end tests of the narrow-butt stream (issue 5): accuracy of
//! `evaluate narrow-butt` on simulated streams against the sidecars' truth
//! (the Done-when floors at shift 0), and `track narrow-butt` on bad input:
//! a frame without a groove, a saturated frame, laser frames with one stripe
//! or none, a calibration with a single plane; the user's bright-plate
//! stream (issue 19) and the simulator's bright, clean plates.

mod common;

use std::path::{Path, PathBuf};

use data::calib::{load_calibration, save_calibration};
use data::capture::{Kind, Sidecar, save_png8, save_sidecar};
use data::sim::Scene;
use data::sim::narrow_butt::{Plate, PlateLook};
use features::image::GrayImage;
use infer::evaluate::narrow_butt::stream_accuracy;
use infer::narrow_butt::{Light, StreamOptions};
use serde_json::Value;

use common::{TempDir, TestResult, describe, json_lines, sim_set, weldsight};

fn sim(dir: &Path, frames: usize, seed: u64, shift: u8) -> TestResult {
    sim_set(Scene::NarrowButt, frames, seed, shift, dir)?;
    Ok(())
}

// The accuracy floors at shift 0 (12.5 µm/px): centre ≤ 0.5 px median
// and ≤ 2 px max, groove point ≤ 0.05 mm, plane normal ≤ 0.2°.
#[test]
fn shift0_stream_meets_the_accuracy_floors() -> TestResult {
    let dir = TempDir::new("acc")?;
    for (k, seed) in [101u64, 202].into_iter().enumerate() {
        let d = dir.join(format!("s{k}"));
        sim(&d, 8, seed, 0)?;
        let (records, acc) = stream_accuracy(&d, &StreamOptions::default())?;
        let usls_ok = records.iter().filter(|r| r.value().is_some_and(|v| v.light() == Light::Usls)).count();
        assert_eq!(usls_ok, 4, "seed {seed}: every USLS frame is measured: {acc:?}");
        assert!(acc.laser_frames >= 3, "seed {seed}: {acc:?}");
        assert!(acc.rows > 1500, "seed {seed}: {acc:?}");
        assert!(
            acc.centre_err_px.map_or(f64::INFINITY, |x| x[0]) <= 0.5
                && acc.centre_err_px.map_or(f64::INFINITY, |x| x[1]) <= 2.0,
            "seed {seed}: {acc:?}"
        );
        assert!(acc.point_err_mm.map_or(f64::INFINITY, |x| x[1]) <= 0.05, "seed {seed}: {acc:?}");
        assert!(acc.normal_err_deg.map_or(f64::INFINITY, |x| x[1]) <= 0.2, "seed {seed}: {acc:?}");
        assert!(acc.width_err_mm.map_or(f64::INFINITY, |x| x[1]) <= 0.02, "seed {seed}: {acc:?}");
    }
    Ok(())
}

/// Asserts the groove floors on a stream: no USLS frame refused,
/// centre ≤ 0.5 px median and ≤ 2 px max, and a centre on most rows.
fn assert_groove_floors(dir: &Path, usls: usize, min_rows: usize, what: &str) -> TestResult {
    let (records, acc) = stream_accuracy(dir, &StreamOptions::default())?;
    let refused: Vec<String> = records
        .iter()
        .filter(|r| r.value().is_none())
        .map(|r| format!("{}: {}", r.capture(), r.error().unwrap_or_default()))
        .collect();
    assert!(refused.is_empty(), "{what}: refused {refused:?}");
    assert_eq!(acc.usls_frames, usls, "{what}: {acc:?}");
    assert!(acc.rows >= min_rows, "{what}: {} rows with a centre, expected {min_rows}: {acc:?}", acc.rows);
    let [med, max] = acc.centre_err_px.ok_or("no centre measured")?;
    assert!(med <= 0.5 && max <= 2.0, "{what}: centre error median {med} px, max {max} px: {acc:?}");
    Ok(())
}

// Issue 19 item 3: the user's bright, clean plate (a saturated base metal,
// the groove a sharp dark line whose width swings 47–66 px along the seam).
// Its USLS frames were refused "groove not found within 150 rows of the
// middle row": the width screen dropped every row whose width was 1.5 px
// off the frame's median width.
#[test]
fn reported_bright_plate_stream() -> TestResult {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/reported/narrow-butt-bright");
    // The first frame's 1200 rows and the tracked frame's 600, 95 % of them.
    assert_groove_floors(&dir, 2, 1710, "reported narrow-butt-bright")
}

// The simulator's bright, clean plates with a swinging groove width, on
// seeds picked by their look (the first two from 1900 on; not the seeds the
// fix was developed on).
#[test]
fn simulated_bright_clean_plates_meet_the_floors() -> TestResult {
    let dir = TempDir::new("bright")?;
    let seeds: Vec<u64> = (1900u64..)
        .filter(|&s| {
            let l = PlateLook::of_seed(s, 0);
            l.plate == Plate::Bright && l.clean && l.width_swing >= 0.15
        })
        .take(2)
        .collect();
    for seed in seeds {
        let d = dir.join(format!("s{seed}"));
        sim(&d, 6, seed, 0)?;
        // Frame 0 whole (1200 rows), frames 2 and 4 tracked (600 each).
        assert_groove_floors(&d, 3, 2200, &format!("seed {seed}"))?;
    }
    Ok(())
}

/// A 1600×1200 frame from a function of the pixel, with its sidecar.
fn frame(dir: &Path, name: &str, light: &str, seq: u64, f: impl Fn(usize, usize) -> u8) -> TestResult {
    let (w, h) = (1600, 1200);
    let px: Vec<u8> = (0..w * h).map(|i| f(i % w, i / w)).collect();
    let img = GrayImage::from_u8(w, h, &px)?;
    let path = dir.join(name);
    save_png8(&img, &path)?;
    let s = Sidecar {
        kind: Kind::NarrowButt,
        calibration: None,
        light: Some(light.into()),
        sequence: Some(seq),
        timestamp_us: None,
        robot_pose: None,
        stage_mm: None,
        truth: None,
    };
    save_sidecar(&path, &s)?;
    Ok(())
}

#[test]
fn bad_frames_give_clear_records_and_the_stream_goes_on() -> TestResult {
    let dir = TempDir::new("bad")?;
    let good = dir.join("good");
    sim(&good, 4, 7, 0)?;
    let bad = dir.join("bad");
    std::fs::create_dir_all(&bad)?;
    // Good frames 0 and 1, then the bad ones.
    for i in 0..2 {
        for ext in ["png", "json"] {
            std::fs::copy(good.join(format!("nb_{i:05}.{ext}")), bad.join(format!("nb_{i:05}.{ext}")))?;
        }
    }
    frame(&bad, "nb_00002.png", "usls", 2, |_, _| 235)?;
    frame(&bad, "nb_00003.png", "laser", 3, |_, v| {
        let d = (v as f64 - 600.0) / 4.0;
        (10.0 + 240.0 * (-0.5 * d * d).exp()) as u8
    })?;
    frame(&bad, "nb_00004.png", "usls", 4, |_, _| 255)?;
    frame(&bad, "nb_00005.png", "laser", 5, |_, _| 8)?;
    let calib = good.join("calib.toml");
    let o = weldsight().args(["track", "narrow-butt", "--format", "json", "--calib"]).arg(&calib).arg(&bad).output()?;
    assert_eq!(o.status.code(), Some(1), "{}", describe(&o));
    let lines = json_lines(&o)?;
    assert_eq!(lines.len(), 6, "{}", describe(&o));
    let by = |n: &str| lines.iter().find(|l| l["capture"].as_str().is_some_and(|c| c.ends_with(n)));
    let first = by("nb_00000.png").ok_or("no record for frame 0")?;
    assert_eq!(first["ok"], Value::Bool(true), "{first}");
    assert!(first["groove_point_mm"].is_array(), "{first}");
    for (name, needle) in [
        ("nb_00002.png", "groove not found"),
        ("nb_00004.png", "groove not found"),
        ("nb_00003.png", "found 1 of the 2 stripes"),
        ("nb_00005.png", "found 0 of the 2 stripes"),
    ] {
        let r = by(name).ok_or("missing record")?;
        assert_eq!(r["ok"], Value::Bool(false), "{r}");
        let e = r["error"].as_str().unwrap_or_default();
        assert!(e.contains(needle), "{name}: {e}");
    }

    // A calibration with one plane: laser frames fail and say why; USLS
    // frames keep their groove and say what is missing.
    let mut one = load_calibration(&calib)?;
    one.laser_planes.truncate(1);
    let one_path = dir.join("one-plane.toml");
    save_calibration(&one, &one_path)?;
    let o =
        weldsight().args(["track", "narrow-butt", "--format", "json", "--calib"]).arg(&one_path).arg(&good).output()?;
    assert_eq!(o.status.code(), Some(1), "{}", describe(&o));
    for l in json_lines(&o)? {
        if l["light"] == "usls" {
            assert_eq!(l["ok"], Value::Bool(true), "{l}");
            assert!(l["groove_u_px"].is_number() && l["missing"].as_str().is_some_and(|m| m.contains("plane")), "{l}");
        } else {
            assert!(l["error"].as_str().is_some_and(|e| e.contains("needs 2 light planes")), "{l}");
        }
    }

    // Bad usage: exit 2.
    let o = weldsight().args(["track", "narrow-butt", "--method", "nope"]).arg(&good).output()?;
    assert_eq!(o.status.code(), Some(2), "{}", describe(&o));
    Ok(())
}

#[test]
fn stage_csv_gives_the_groove_path() -> TestResult {
    let dir = TempDir::new("path")?;
    sim(dir.path(), 6, 9, 0)?;
    let o = weldsight()
        .args(["track", "narrow-butt", "--format", "json", "--stage"])
        .arg(dir.join("stage.csv"))
        .arg(dir.path())
        .output()?;
    assert_eq!(o.status.code(), Some(0), "{}", describe(&o));
    let mut n = 0;
    for l in json_lines(&o)? {
        if l["light"] != "usls" {
            continue;
        }
        let side: Value = serde_json::from_str(&std::fs::read_to_string(
            PathBuf::from(l["capture"].as_str().ok_or("no capture")?).with_extension("json"),
        )?)?;
        let (m, t) = (&l["path_point_mm"], &side["truth"]["path_point_mm"]);
        for k in 0..3 {
            let (a, b) = (m[k].as_f64().ok_or("no path point")?, t[k].as_f64().ok_or("no truth")?);
            assert!((a - b).abs() < 0.05, "{l}\ntruth {t}");
        }
        n += 1;
    }
    assert_eq!(n, 3);
    Ok(())
}

#[test]
fn two_frames_with_one_sequence_number_are_an_error_not_a_silent_order() -> TestResult {
    let dir = TempDir::new("dupseq")?;
    let d = dir.join("s");
    sim(&d, 4, 77, 0)?;
    // Frame 2 claims frame 1's number.
    let sidecar = d.join("nb_00002.json");
    let mut v: Value = serde_json::from_str(&std::fs::read_to_string(&sidecar)?)?;
    v["sequence"] = Value::from(1u64);
    std::fs::write(&sidecar, serde_json::to_string_pretty(&v)?)?;
    let o = weldsight().args(["track", "narrow-butt", "--format", "json"]).arg(&d).output()?;
    assert_eq!(o.status.code(), Some(1), "{}", describe(&o));
    let lines = json_lines(&o)?;
    let dup: Vec<&Value> =
        lines.iter().filter(|r| r["error"].as_str().is_some_and(|e| e.contains("sequence 1 is also"))).collect();
    assert_eq!(dup.len(), 1, "{}", describe(&o));
    assert_eq!(lines.len(), 4, "every frame has its line: {}", describe(&o));
    Ok(())
}
