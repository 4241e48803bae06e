//! End-to-end tests of the narrow-butt stream (issue 5): accuracy of
//! `evaluate narrow-butt` on simulated streams against the sidecars' truth
//! (the Done-when floors at shift 0), and `track narrow-butt` on bad input:
//! a frame without a groove, a saturated frame, laser frames with one stripe
//! or none, a calibration with a single plane.

use std::error::Error;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::atomic::{AtomicUsize, Ordering};

use data::calib::{load_calibration, save_calibration};
use data::capture::{Kind, Sidecar, save_png8, save_sidecar};
use data::sim::{Scene, SimRequest, simulate};
use features::image::GrayImage;
use infer::evaluate::narrow_butt::stream_accuracy;
use infer::narrow_butt::{Light, StreamOptions};
use serde_json::Value;

type TestResult = Result<(), Box<dyn Error>>;

/// A fresh directory under the system's temp dir, removed when dropped.
struct TempDir(PathBuf);

impl TempDir {
    fn new(tag: &str) -> std::io::Result<Self> {
        static COUNTER: AtomicUsize = AtomicUsize::new(0);
        let nanos = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_nanos());
        let dir = std::env::temp_dir().join(format!(
            "weldsight-nb-{tag}-{}-{nanos}-{}",
            std::process::id(),
            COUNTER.fetch_add(1, Ordering::Relaxed)
        ));
        std::fs::create_dir_all(&dir)?;
        Ok(Self(dir))
    }

    fn join(&self, p: impl AsRef<Path>) -> PathBuf {
        self.0.join(p)
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

fn weldsight() -> Command {
    Command::new(env!("CARGO_BIN_EXE_weldsight"))
}

fn describe(o: &Output) -> String {
    format!(
        "status {:?}\n--- stdout\n{}\n--- stderr\n{}",
        o.status.code(),
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

fn json_lines(o: &Output) -> Result<Vec<Value>, Box<dyn Error>> {
    Ok(String::from_utf8(o.stdout.clone())?.lines().map(serde_json::from_str).collect::<Result<_, _>>()?)
}

fn sim(dir: &Path, frames: usize, seed: u64, shift: u8) -> TestResult {
    simulate(&SimRequest {
        scene: Scene::NarrowButt,
        count: frames,
        seed,
        shift,
        out: dir.to_path_buf(),
        without: Default::default(),
    })?;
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
    sim(&dir.0, 6, 9, 0)?;
    let o = weldsight()
        .args(["track", "narrow-butt", "--format", "json", "--stage"])
        .arg(dir.join("stage.csv"))
        .arg(&dir.0)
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
