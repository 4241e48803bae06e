//! End-to-end tests of the `weldsight` binary on simulated captures: the files
//! the simulator writes, the JSON Lines of the measuring commands checked
//! against the sidecars' truth, the error lines of bad input (the batch goes
//! on), and the exit statuses (0 all good, 1 some capture failed, 2 bad usage).

use std::error::Error;
use std::path::{Path, PathBuf};

use serde_json::Value;

mod common;

use common::{TempDir, TestResult, describe, json_lines, weldsight};

/// Relative tolerance of measured widths and heights against the truth.
const REL_TOL: f64 = 0.10;
/// Tolerance of the profile's weld start and end points (mm, each coordinate).
const POINT_TOL_MM: f64 = 0.5;
/// Tolerance of the butt-joint misalignment (mm).
const MISALIGNMENT_TOL_MM: f64 = 0.3;
/// Truth misalignments this close to the 1.0 mm threshold may get either label.
const LABEL_MARGIN_MM: f64 = 0.2;
/// The alignment threshold of FORMATS.md (mm).
const ALIGNMENT_THRESHOLD_MM: f64 = 1.0;

/// Runs `weldsight simulate KIND --count N --seed S --out DIR` and checks it succeeded.
fn simulate(kind: &str, count: usize, seed: u64, out: &Path) -> TestResult {
    let o = weldsight()
        .args(["simulate", kind, "--count", &count.to_string(), "--seed", &seed.to_string(), "--out"])
        .arg(out)
        .output()?;
    assert!(o.status.success(), "simulate failed: {}", describe(&o));
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(stdout.contains(&format!("wrote {count} captures")), "{}", describe(&o));
    Ok(())
}

/// The sidecar `<stem>.json` of a capture or profile, parsed.
fn sidecar(capture: &Path) -> Result<Value, Box<dyn Error>> {
    let path = capture.with_extension("json");
    let text = std::fs::read_to_string(&path).map_err(|e| format!("{}: {e}", path.display()))?;
    Ok(serde_json::from_str(&text)?)
}

fn num(v: &Value, key: &str) -> Result<f64, Box<dyn Error>> {
    v.get(key).and_then(Value::as_f64).ok_or_else(|| format!("`{key}` is not a number in {v}").into())
}

fn text<'a>(v: &'a Value, key: &str) -> Result<&'a str, Box<dyn Error>> {
    v.get(key).and_then(Value::as_str).ok_or_else(|| format!("`{key}` is not a string in {v}").into())
}

/// A `[x, y]` array of two numbers.
fn pair(v: &Value) -> Option<[f64; 2]> {
    match v.as_array()?.as_slice() {
        [a, b] => Some([a.as_f64()?, b.as_f64()?]),
        _ => None,
    }
}

fn within_rel(measured: f64, truth: f64, rel: f64) -> bool {
    measured.is_finite() && (measured - truth).abs() <= rel * truth.abs()
}

/// The record's `truth` from the sidecar of the capture it names.
fn truth_of(record: &Value) -> Result<Value, Box<dyn Error>> {
    let capture = PathBuf::from(text(record, "capture")?);
    sidecar(&capture)?
        .get("truth")
        .cloned()
        .ok_or_else(|| format!("{}: sidecar has no truth", capture.display()).into())
}

fn sorted_files(dir: &Path, ext: &str) -> Result<Vec<PathBuf>, Box<dyn Error>> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(dir)?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|e| e == ext))
        .collect();
    v.sort();
    Ok(v)
}

/// Checks one bead record's fields and types (FORMATS.md §4); returns (width, height).
fn check_bead_record(r: &Value) -> Result<(f64, f64), Box<dyn Error>> {
    assert!(r.get("ok") == Some(&Value::Bool(true)), "not ok: {r}");
    let (w, h) = (num(r, "width_mm")?, num(r, "height_mm")?);
    assert!(w.is_finite() && w > 0.0 && h.is_finite(), "{r}");
    let toes = r.get("toes_px").and_then(Value::as_array).ok_or_else(|| format!("no toes_px array in {r}"))?;
    assert!(toes.len() == 2 && toes.iter().all(|t| pair(t).is_some()), "toes_px is not [[u,v],[u,v]]: {r}");
    assert!(r.get("crest_px").and_then(pair).is_some(), "crest_px is not [u,v]: {r}");
    let verdict = text(r, "verdict")?;
    assert!(["accept", "warn", "reject"].contains(&verdict), "verdict `{verdict}`: {r}");
    let reasons = r.get("reasons").and_then(Value::as_array).ok_or_else(|| format!("no reasons array in {r}"))?;
    assert!(reasons.iter().all(Value::is_string), "{r}");
    assert!((verdict == "accept") == reasons.is_empty(), "a verdict other than accept needs reasons: {r}");
    assert!(r.get("elapsed_us").and_then(Value::as_u64).is_some(), "elapsed_us is not an integer: {r}");
    Ok((w, h))
}

#[test]
fn simulate_bead_writes_captures_sidecars_calibration_profiles_and_manifest() -> TestResult {
    let dir = TempDir::new("sim-bead")?;
    let d = dir.join("D");
    simulate("bead", 3, 5, &d)?;
    assert!(sorted_files(&d, "png")?.len() == 3, "expected 3 PNGs in {}", d.display());
    for i in 0..3 {
        let png = d.join(format!("bead_{i:05}.png"));
        let bytes = std::fs::read(&png)?;
        assert!(bytes.starts_with(b"\x89PNG\r\n\x1a\n"), "{} is not a PNG", png.display());
        let sc = sidecar(&png)?;
        assert!(text(&sc, "kind")? == "bead", "{sc}");
        assert!(text(&sc, "calibration")? == "calib.toml", "{sc}");
        let truth = sc.get("truth").ok_or("sidecar has no truth")?;
        assert!(num(truth, "width_mm")? > 0.0 && num(truth, "height_mm")? > 0.0, "{truth}");
        let csv = std::fs::read_to_string(png.with_extension("csv"))?;
        let mut lines = csv.lines();
        assert!(lines.next().is_some_and(|h| h.starts_with("x_mm,z_mm")), "profile CSV header: {csv:.40}");
        let points: Vec<Vec<f64>> = lines
            .map(|l| l.split(',').map(str::parse::<f64>).collect::<Result<Vec<_>, _>>())
            .collect::<Result<_, _>>()?;
        assert!(points.len() > 100 && points.iter().all(|p| p.len() >= 2), "profile CSV has {} points", points.len());
    }
    let calib = std::fs::read_to_string(d.join("calib.toml"))?;
    for key in ["[camera]", "fx = ", "[[laser_planes]]", "normal = ", "d_mm = "] {
        assert!(calib.contains(key), "calib.toml lacks `{key}`:\n{calib}");
    }
    let manifest = std::fs::read_to_string(d.join("manifest.csv"))?;
    let rows: Vec<&str> = manifest.lines().collect();
    assert!(rows.first() == Some(&"path,label,split") && rows.len() == 4, "manifest:\n{manifest}");
    for (i, row) in rows.iter().skip(1).enumerate() {
        let cols: Vec<&str> = row.split(',').collect();
        let name = format!("bead_{i:05}.png");
        assert!(cols.first() == Some(&name.as_str()), "manifest row {row}");
        let truth_verdict =
            sidecar(&d.join(&name))?.pointer("/truth/verdict").and_then(Value::as_str).map(String::from);
        assert!(
            cols.get(1).map(|s| s.to_string()) == truth_verdict,
            "manifest label of {row} vs sidecar {truth_verdict:?}"
        );
    }
    Ok(())
}

#[test]
fn same_seed_gives_identical_files_and_another_seed_different_ones() -> TestResult {
    let dir = TempDir::new("seed")?;
    let (a, b, c) = (dir.join("A"), dir.join("B"), dir.join("C"));
    simulate("bead", 2, 5, &a)?;
    simulate("bead", 2, 5, &b)?;
    simulate("bead", 2, 6, &c)?;
    for name in ["calib.toml", "manifest.csv"] {
        assert!(std::fs::read(a.join(name))? == std::fs::read(b.join(name))?, "{name} differs for the same seed");
    }
    for i in 0..2 {
        for ext in ["png", "json", "csv"] {
            let name = format!("bead_{i:05}.{ext}");
            let (fa, fb, fc) =
                (std::fs::read(a.join(&name))?, std::fs::read(b.join(&name))?, std::fs::read(c.join(&name))?);
            assert!(fa == fb, "{name} differs between two runs with seed 5");
            assert!(fa != fc, "{name} is the same with seeds 5 and 6");
        }
    }
    Ok(())
}

#[test]
fn measure_bead_json_lines_match_the_truth() -> TestResult {
    let dir = TempDir::new("bead")?;
    let d = dir.join("D");
    simulate("bead", 3, 5, &d)?;
    let o = weldsight().args(["measure", "bead", "--format", "json"]).arg(&d).output()?;
    assert!(o.status.code() == Some(0), "{}", describe(&o));
    let records = json_lines(&o)?;
    assert!(records.len() == 3, "expected 3 lines: {}", describe(&o));
    let mut by_capture = Vec::new();
    for r in &records {
        let (w, h) = check_bead_record(r)?;
        let truth = truth_of(r)?;
        let (tw, th) = (num(&truth, "width_mm")?, num(&truth, "height_mm")?);
        assert!(within_rel(w, tw, REL_TOL), "width {w} vs truth {tw}: {r}");
        assert!(within_rel(h, th, REL_TOL), "height {h} vs truth {th}: {r}");
        by_capture.push((text(r, "capture")?.to_string(), w, h));
    }
    let mut names: Vec<String> = by_capture
        .iter()
        .filter_map(|(c, ..)| Path::new(c).file_name().map(|n| n.to_string_lossy().into_owned()))
        .collect();
    names.sort();
    assert!(names == ["bead_00000.png", "bead_00001.png", "bead_00002.png"], "captures {names:?}");

    // An explicit calibration, the one the sidecars name, gives the same numbers.
    let o = weldsight()
        .args(["measure", "bead", "--format", "json", "--calib"])
        .arg(d.join("calib.toml"))
        .arg(&d)
        .output()?;
    assert!(o.status.code() == Some(0), "{}", describe(&o));
    let again = json_lines(&o)?;
    assert!(again.len() == 3, "{}", describe(&o));
    for r in &again {
        let (w, h) = check_bead_record(r)?;
        let c = text(r, "capture")?;
        assert!(by_capture.iter().any(|(c0, w0, h0)| c0 == c && *w0 == w && *h0 == h), "--calib changed {c}: {r}");
    }

    // The table for people: a header and one row per capture.
    let o = weldsight().args(["measure", "bead"]).arg(&d).output()?;
    assert!(o.status.code() == Some(0), "{}", describe(&o));
    let table = String::from_utf8(o.stdout.clone())?;
    let rows: Vec<&str> = table.lines().collect();
    assert!(rows.len() == 4, "{table}");
    let header = rows.first().copied().unwrap_or_default();
    for col in ["capture", "ok", "width_mm", "height_mm", "verdict"] {
        assert!(header.split_whitespace().any(|h| h == col), "header lacks {col}: {table}");
    }
    for name in &names {
        assert!(
            rows.iter().skip(1).any(|r| r.contains(name.as_str()) && r.contains("yes")),
            "no ok row for {name}: {table}"
        );
    }
    Ok(())
}

#[test]
fn measure_butt_joint_json_lines_match_the_truth_and_evaluate_summarises_them() -> TestResult {
    let dir = TempDir::new("joint")?;
    let j = dir.join("J");
    simulate("butt-joint", 4, 5, &j)?;
    let mut labels = Vec::new();
    for calib in [None, Some(j.join("calib.toml"))] {
        let mut cmd = weldsight();
        cmd.args(["measure", "butt-joint", "--format", "json"]);
        if let Some(c) = &calib {
            cmd.arg("--calib").arg(c);
        }
        let o = cmd.arg(&j).output()?;
        assert!(o.status.code() == Some(0), "{}", describe(&o));
        let records = json_lines(&o)?;
        assert!(records.len() == 4, "{}", describe(&o));
        let mut compared = 0;
        let mut these = Vec::new();
        for r in &records {
            assert!(r.get("ok") == Some(&Value::Bool(true)), "{r}");
            let (m, g) = (num(r, "misalignment_mm")?, num(r, "gap_mm")?);
            assert!(m.is_finite() && g.is_finite() && g >= 0.0, "{r}");
            let label = text(r, "label")?;
            assert!(["aligned", "misaligned"].contains(&label), "label `{label}`: {r}");
            assert!(r.get("elapsed_us").and_then(Value::as_u64).is_some(), "{r}");
            let truth = truth_of(r)?;
            let tm = num(&truth, "misalignment_mm")?;
            assert!((m - tm).abs() <= MISALIGNMENT_TOL_MM, "misalignment {m} vs truth {tm}: {r}");
            if (tm.abs() - ALIGNMENT_THRESHOLD_MM).abs() > LABEL_MARGIN_MM {
                assert!(label == text(&truth, "label")?, "label {label} vs truth {truth}: {r}");
                compared += 1;
            }
            these.push((text(r, "capture")?.to_string(), label.to_string()));
        }
        assert!(compared > 0, "no capture had a misalignment clear of the threshold; pick another seed");
        labels.push(these);
    }
    assert!(labels.first() == labels.get(1), "--calib changed the labels: {labels:?}");

    let o = weldsight().args(["evaluate", "measure"]).arg(&j).output()?;
    assert!(o.status.code() == Some(0), "{}", describe(&o));
    let table = String::from_utf8(o.stdout.clone())?;
    for row in ["misalignment_mm", "gap_mm"] {
        assert!(table.lines().any(|l| l.trim_start().starts_with(row)), "no {row} row:\n{table}");
    }
    assert!(table.contains("label accuracy") && table.contains("4 inputs, 0 failed"), "{table}");
    Ok(())
}

#[test]
fn measure_profile_json_lines_match_the_truth() -> TestResult {
    let dir = TempDir::new("profile")?;
    let (d, p) = (dir.join("D"), dir.join("P"));
    simulate("bead", 2, 5, &d)?;
    simulate("profile", 2, 3, &p)?;
    // The profile CSVs only: manifest.csv is a CSV too, but not a profile.
    let mut files: Vec<PathBuf> = sorted_files(&d, "csv")?;
    files.extend(sorted_files(&p, "csv")?);
    files.retain(|f| f.file_stem().is_some_and(|s| s != "manifest"));
    assert!(files.len() == 4, "{files:?}");
    let o = weldsight().args(["measure", "profile", "--format", "json"]).args(&files).output()?;
    assert!(o.status.code() == Some(0), "{}", describe(&o));
    let records = json_lines(&o)?;
    assert!(records.len() == 4, "{}", describe(&o));
    for (r, f) in records.iter().zip(&files) {
        assert!(text(r, "capture")? == f.display().to_string(), "records out of order: {r}");
        assert!(r.get("ok") == Some(&Value::Bool(true)), "{r}");
        let truth = truth_of(r)?;
        for key in ["width_mm", "height_mm"] {
            let (m, t) = (num(r, key)?, num(&truth, key)?);
            assert!(within_rel(m, t, REL_TOL), "{key} {m} vs truth {t}: {r}");
        }
        for key in ["start_mm", "end_mm"] {
            let m = r.get(key).and_then(pair).ok_or_else(|| format!("`{key}` is not [x, z]: {r}"))?;
            let t = truth.get(key).and_then(pair).ok_or_else(|| format!("truth has no {key}: {truth}"))?;
            assert!(m.iter().zip(t).all(|(a, b)| (a - b).abs() <= POINT_TOL_MM), "{key} {m:?} vs truth {t:?}: {r}");
        }
        assert!(r.get("elapsed_us").and_then(Value::as_u64).is_some(), "{r}");
    }
    Ok(())
}

/// A directory with one simulated bead capture, `good.png` with its sidecar, and `calib.toml`.
fn one_bead(tag: &str) -> Result<(TempDir, PathBuf), Box<dyn Error>> {
    let dir = TempDir::new(tag)?;
    let d = dir.join("D");
    simulate("bead", 1, 11, &d)?;
    let good = d.join("good.png");
    std::fs::rename(d.join("bead_00000.png"), &good)?;
    std::fs::rename(d.join("bead_00000.json"), good.with_extension("json"))?;
    Ok((dir, good))
}

/// Writes the sidecar of `capture`: the good capture's, with `key` set to `value`.
fn write_sidecar(good: &Path, capture: &Path, key: &str, value: &str) -> TestResult {
    let mut sc = sidecar(good)?;
    let obj = sc.as_object_mut().ok_or("sidecar is not an object")?;
    obj.insert(key.into(), Value::String(value.into()));
    std::fs::write(capture.with_extension("json"), serde_json::to_string_pretty(&sc)?)?;
    Ok(())
}

/// Writes a copy of the good capture's calibration with the line starting
/// with `key = ` replaced by `key = value`.
fn write_calibration(good: &Path, name: &str, key: &str, value: &str) -> Result<PathBuf, Box<dyn Error>> {
    let dir = good.parent().ok_or("no parent")?;
    let text = std::fs::read_to_string(dir.join("calib.toml"))?;
    let prefix = format!("{key} = ");
    let mut replaced = 0;
    let lines: Vec<String> = text
        .lines()
        .map(|l| {
            if l.starts_with(&prefix) {
                replaced += 1;
                format!("{key} = {value}")
            } else {
                l.to_string()
            }
        })
        .collect();
    assert!(replaced == 1, "calib.toml has {replaced} lines `{prefix}`:\n{text}");
    let path = dir.join(name);
    std::fs::write(&path, lines.join("\n") + "\n")?;
    Ok(path)
}

/// Measures `bad` then `good` as beads: exit status 1, an error line for
/// `bad` whose sentence contains every `expected` piece, and `good` still
/// measured.
fn check_bad_then_good(extra: &[&str], bad: &Path, good: &Path, expected: &[&str]) -> TestResult {
    let o = weldsight().args(["measure", "bead", "--format", "json"]).args(extra).arg(bad).arg(good).output()?;
    assert!(o.status.code() == Some(1), "expected exit status 1: {}", describe(&o));
    let records = json_lines(&o)?;
    let [first, second] = records.as_slice() else {
        return Err(format!("expected 2 lines: {}", describe(&o)).into());
    };
    assert!(text(first, "capture")? == bad.display().to_string(), "{first}");
    assert!(first.get("ok") == Some(&Value::Bool(false)), "{first}");
    let error = text(first, "error")?;
    for piece in expected {
        assert!(error.contains(piece), "error does not mention `{piece}`: {error}");
    }
    assert!(text(second, "capture")? == good.display().to_string(), "{second}");
    check_bead_record(second)?;
    Ok(())
}

#[test]
fn truncated_png_gives_an_error_line_and_the_batch_goes_on() -> TestResult {
    let (_dir, good) = one_bead("truncated")?;
    let bad = good.with_file_name("truncated.png");
    let bytes = std::fs::read(&good)?;
    std::fs::write(&bad, bytes.get(..bytes.len() / 2).ok_or("empty PNG")?)?;
    std::fs::copy(good.with_extension("json"), bad.with_extension("json"))?;
    check_bad_then_good(&[], &bad, &good, &["cannot decode", &bad.display().to_string()])
}

#[test]
fn zero_byte_image_gives_an_error_line_and_the_batch_goes_on() -> TestResult {
    let (_dir, good) = one_bead("empty")?;
    let bad = good.with_file_name("empty.png");
    std::fs::write(&bad, b"")?;
    std::fs::copy(good.with_extension("json"), bad.with_extension("json"))?;
    check_bad_then_good(&[], &bad, &good, &["empty", &bad.display().to_string()])
}

#[test]
fn image_without_a_stripe_gives_an_error_line_and_the_batch_goes_on() -> TestResult {
    let (_dir, good) = one_bead("black")?;
    let bad = good.with_file_name("black.png");
    image::GrayImage::new(640, 480).save(&bad)?;
    std::fs::copy(good.with_extension("json"), bad.with_extension("json"))?;
    check_bad_then_good(&[], &bad, &good, &["stripe not found"])
}

#[test]
fn capture_without_sidecar_or_calib_gives_an_error_line() -> TestResult {
    let (_dir, good) = one_bead("nocalib")?;
    let bad = good.with_file_name("alone.png");
    std::fs::copy(&good, &bad)?;
    check_bad_then_good(&[], &bad, &good, &["no calibration", "--calib", &bad.display().to_string()])
}

#[test]
fn zero_focal_length_is_rejected_naming_camera_fx() -> TestResult {
    let (_dir, good) = one_bead("fx0")?;
    let calib = write_calibration(&good, "fx0.toml", "fx", "0.0")?;
    let bad = good.with_file_name("fx0.png");
    std::fs::copy(&good, &bad)?;
    write_sidecar(&good, &bad, "calibration", "fx0.toml")?;
    let calib_name = calib.display().to_string();
    check_bad_then_good(&[], &bad, &good, &["camera.fx", &calib_name])?;
    // Passed with --calib, it is one error before any capture, not one per capture.
    let o = weldsight()
        .args(["measure", "bead", "--format", "json", "--calib"])
        .arg(&calib)
        .arg(&good)
        .arg(&good)
        .output()?;
    assert!(o.status.code() == Some(1), "{}", describe(&o));
    assert!(json_lines(&o)?.is_empty(), "{}", describe(&o));
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(stderr.matches("camera.fx").count(), 1, "{}", describe(&o));
    assert!(stderr.contains(&calib_name), "{}", describe(&o));
    Ok(())
}

#[test]
fn nan_focal_length_is_rejected_naming_camera_fx() -> TestResult {
    let (_dir, good) = one_bead("fxnan")?;
    let calib = write_calibration(&good, "fxnan.toml", "fx", "nan")?;
    let bad = good.with_file_name("fxnan.png");
    std::fs::copy(&good, &bad)?;
    write_sidecar(&good, &bad, "calibration", "fxnan.toml")?;
    check_bad_then_good(&[], &bad, &good, &["camera.fx", "finite", &calib.display().to_string()])
}

#[test]
fn laser_plane_through_the_camera_centre_is_rejected_naming_d_mm() -> TestResult {
    let (_dir, good) = one_bead("d0")?;
    let calib = write_calibration(&good, "d0.toml", "d_mm", "0.0")?;
    let bad = good.with_file_name("d0.png");
    std::fs::copy(&good, &bad)?;
    write_sidecar(&good, &bad, "calibration", "d0.toml")?;
    check_bad_then_good(&[], &bad, &good, &["laser_planes[0].d_mm", &calib.display().to_string()])
}

#[test]
fn sidecar_with_an_unknown_kind_is_rejected_by_name() -> TestResult {
    let (_dir, good) = one_bead("kind")?;
    let bad = good.with_file_name("weldx.png");
    std::fs::copy(&good, &bad)?;
    write_sidecar(&good, &bad, "kind", "weld-x")?;
    check_bad_then_good(
        &[],
        &bad,
        &good,
        &["unknown kind", "weld-x", &bad.with_extension("json").display().to_string()],
    )
}

#[test]
fn csv_that_is_not_a_profile_gives_an_error_line_and_the_batch_goes_on() -> TestResult {
    let (_dir, good) = one_bead("notprofile")?;
    let d = good.parent().ok_or("no parent")?;
    let (bad, profile) = (d.join("manifest.csv"), d.join("bead_00000.csv"));
    let o = weldsight().args(["measure", "profile", "--format", "json"]).arg(&bad).arg(&profile).output()?;
    assert!(o.status.code() == Some(1), "{}", describe(&o));
    let records = json_lines(&o)?;
    let [first, second] = records.as_slice() else {
        return Err(format!("expected 2 lines: {}", describe(&o)).into());
    };
    assert!(first.get("ok") == Some(&Value::Bool(false)), "{first}");
    let error = text(first, "error")?;
    assert!(error.contains("x_mm") && error.contains(&bad.display().to_string()), "{error}");
    assert!(second.get("ok") == Some(&Value::Bool(true)) && num(second, "width_mm")? > 0.0, "{second}");
    Ok(())
}

#[test]
fn bad_usage_exits_with_status_2() -> TestResult {
    let dir = TempDir::new("usage")?;
    let never = dir.join("never");
    let never_s = never.display().to_string();
    let cases: [&[&str]; 8] = [
        &["frobnicate"],
        &["simulate", "bead", "--shift", "3", "--out", &never_s],
        &["simulate", "weld-x", "--out", &never_s],
        &["simulate", "bead"],
        &["measure", "bead"],
        &["measure", "bead", "--format", "xml", &never_s],
        &["measure", "profile"],
        &["evaluate", "measure"],
    ];
    for args in cases {
        let o = weldsight().args(args).output()?;
        assert!(o.status.code() == Some(2), "{args:?}: {}", describe(&o));
        assert!(o.stdout.is_empty(), "{args:?}: {}", describe(&o));
        assert!(String::from_utf8_lossy(&o.stderr).contains("error"), "{args:?}: {}", describe(&o));
    }
    assert!(!never.exists(), "a refused simulate wrote {never_s}");
    let o = weldsight().args(["simulate", "bead", "--shift", "3", "--out", &never_s]).output()?;
    assert!(String::from_utf8_lossy(&o.stderr).contains("--shift"), "{}", describe(&o));
    Ok(())
}

#[test]
fn evaluate_measure_prints_a_table_and_json() -> TestResult {
    let dir = TempDir::new("evaluate")?;
    let d = dir.join("D");
    simulate("bead", 3, 21, &d)?;
    let o = weldsight().args(["evaluate", "measure"]).arg(&d).output()?;
    assert!(o.status.code() == Some(0), "{}", describe(&o));
    let table = String::from_utf8(o.stdout.clone())?;
    assert!(table.contains("bead [robust]") && table.contains("profile [robust]"), "{table}");
    for quantity in ["width_mm", "height_mm"] {
        // One row per section: bead captures and their profile CSVs.
        let rows: Vec<Vec<&str>> = table
            .lines()
            .map(|l| l.split_whitespace().collect::<Vec<_>>())
            .filter(|c| c.first() == Some(&quantity))
            .collect();
        assert!(rows.len() == 2, "expected two {quantity} rows:\n{table}");
        for cols in &rows {
            // quantity n mean|e| med|e| max|e| mean% med% max% bias
            assert!(cols.get(1) == Some(&"3"), "n of {cols:?}");
            let max_pct: f64 = cols.get(7).ok_or("short row")?.parse()?;
            assert!(max_pct < 100.0 * REL_TOL, "{quantity} max error {max_pct} %:\n{table}");
        }
    }

    let o = weldsight().args(["evaluate", "measure", "--format", "json"]).arg(&d).output()?;
    assert!(o.status.code() == Some(0), "{}", describe(&o));
    let [report] =
        json_lines(&o)?.try_into().map_err(|v: Vec<Value>| format!("expected one JSON object, got {}", v.len()))?;
    let sections = report.get("sections").and_then(Value::as_array).ok_or_else(|| format!("no sections: {report}"))?;
    let whats: Vec<&str> = sections.iter().filter_map(|s| s.get("what").and_then(Value::as_str)).collect();
    assert!(whats == ["bead", "profile"], "{whats:?}");
    for s in sections {
        assert!(
            s.get("inputs").and_then(Value::as_u64) == Some(3) && s.get("failed").and_then(Value::as_u64) == Some(0),
            "{s}"
        );
        let quantities = s.get("quantities").and_then(Value::as_array).ok_or_else(|| format!("no quantities: {s}"))?;
        let names: Vec<&str> = quantities.iter().filter_map(|q| q.get(0).and_then(Value::as_str)).collect();
        assert!(names == ["width_mm", "height_mm"], "{names:?}");
        for q in quantities {
            let stats = q.get(1).ok_or("no stats")?;
            assert!(num(stats, "max_rel")? < REL_TOL, "{q}");
        }
    }
    Ok(())
}

#[test]
fn table_mode_keeps_errors_off_standard_output() -> TestResult {
    let (_dir, good) = one_bead("tablerr")?;
    let bad = good.with_file_name("alone.png");
    std::fs::copy(&good, &bad)?;
    let o = weldsight().args(["measure", "bead"]).arg(&bad).arg(&good).output()?;
    assert!(o.status.code() == Some(1), "{}", describe(&o));
    let stdout = String::from_utf8_lossy(&o.stdout);
    let stderr = String::from_utf8_lossy(&o.stderr);
    // The table has a header and one row per capture, the failed one marked NO.
    assert_eq!(stdout.lines().count(), 3, "{}", describe(&o));
    assert!(stdout.lines().any(|l| l.contains("alone.png") && l.contains("NO")), "{}", describe(&o));
    assert!(!stdout.contains("no calibration"), "{}", describe(&o));
    assert!(stderr.contains("alone.png") && stderr.contains("no calibration"), "{}", describe(&o));
    Ok(())
}

#[test]
fn simulate_refuses_a_zero_count_and_a_directory_that_is_not_empty() -> TestResult {
    let dir = TempDir::new("simguard")?;
    let d = dir.join("D");
    let o = weldsight().args(["simulate", "bead", "--count", "0", "--out"]).arg(&d).output()?;
    assert!(o.status.code() == Some(2), "{}", describe(&o));
    assert!(String::from_utf8_lossy(&o.stderr).contains("--count"), "{}", describe(&o));
    assert!(!d.exists(), "a refused simulate wrote {}", d.display());
    simulate("bead", 3, 5, &d)?;
    let before = std::fs::read_dir(&d)?.count();
    let o = weldsight().args(["simulate", "bead", "--count", "1", "--seed", "9", "--out"]).arg(&d).output()?;
    assert!(o.status.code() == Some(2), "{}", describe(&o));
    assert!(String::from_utf8_lossy(&o.stderr).contains("not empty"), "{}", describe(&o));
    assert_eq!(std::fs::read_dir(&d)?.count(), before, "a refused simulate changed {}", d.display());
    Ok(())
}

#[test]
fn multipass_streams_track_and_evaluate_with_the_sidecars_calibration() -> TestResult {
    let dir = TempDir::new("mpcli")?;
    let d = dir.join("mp");
    let o = weldsight().args(["simulate", "multipass", "--frames", "12", "--seed", "4", "--out"]).arg(&d).output()?;
    assert!(o.status.success(), "{}", describe(&o));
    // No --calib: the sidecars name the calibration, as for every other command.
    let o = weldsight().args(["track", "multipass", "--format", "json"]).arg(&d).output()?;
    assert!(o.status.success(), "{}", describe(&o));
    let records = json_lines(&o)?;
    assert!(!records.is_empty(), "{}", describe(&o));
    for r in &records {
        assert!(r.get("ok") == Some(&Value::Bool(true)), "{r}");
        let u = r.get("borders_u_px").and_then(Value::as_array).ok_or("no borders")?;
        let t = truth_of(r)?;
        let tu = t.get("borders_u_px").and_then(Value::as_array).ok_or("no truth borders")?;
        assert_eq!(u.len(), tu.len(), "{r}");
    }
    let o = weldsight().args(["evaluate", "multipass", "--format", "json"]).arg(&d).output()?;
    assert!(o.status.success(), "{}", describe(&o));
    let [score] =
        json_lines(&o)?.try_into().map_err(|v: Vec<Value>| format!("one object expected, got {}", v.len()))?;
    let (truth, matched) = (num(&score, "truth")?, num(&score, "matched")?);
    assert!(truth > 0.0 && matched / truth >= 0.95, "{score}");
    let o = weldsight().args(["evaluate", "multipass"]).arg(&d).output()?;
    assert!(o.status.success() && String::from_utf8_lossy(&o.stdout).contains("recall"), "{}", describe(&o));
    Ok(())
}

#[test]
fn help_of_every_command_shows_an_example() -> TestResult {
    let commands: &[&[&str]] = &[
        &["simulate"],
        &["measure", "bead"],
        &["measure", "butt-joint"],
        &["measure", "profile"],
        &["evaluate", "measure"],
        &["evaluate", "narrow-butt"],
        &["evaluate", "multipass"],
        &["evaluate", "spot"],
        &["evaluate", "align"],
        &["track", "narrow-butt"],
        &["track", "multipass"],
        &["train", "align"],
        &["train", "spot"],
        &["export", "align"],
        &["infer", "align"],
        &["infer", "vessel"],
        &["infer", "spot"],
        &["calibrate", "camera"],
        &["calibrate", "laser"],
        &["demo"],
    ];
    for cmd in commands {
        let o = weldsight().args(*cmd).arg("--help").output()?;
        assert!(o.status.success(), "{cmd:?}: {}", describe(&o));
        let help = String::from_utf8_lossy(&o.stdout);
        let example = help.lines().skip_while(|l| !l.starts_with("Example")).nth(1).unwrap_or("");
        assert!(example.trim_start().starts_with("weldsight "), "{cmd:?} has no example:\n{help}");
    }
    Ok(())
}

#[test]
fn a_bad_calib_is_one_error_not_one_per_capture() -> TestResult {
    let dir = TempDir::new("badcalib-once")?;
    let d = dir.join("D");
    simulate("bead", 3, 31, &d)?;
    let missing = dir.join("no-such-calib.toml");
    for format in ["table", "json"] {
        let o = weldsight().args(["measure", "bead", "--format", format, "--calib"]).arg(&missing).arg(&d).output()?;
        assert!(o.status.code() == Some(1), "{}", describe(&o));
        let stderr = String::from_utf8_lossy(&o.stderr);
        assert_eq!(stderr.matches("no-such-calib.toml").count(), 1, "{}", describe(&o));
        assert!(o.stdout.is_empty(), "no record is measured with a bad --calib: {}", describe(&o));
    }
    Ok(())
}

/// Progress bars go to a terminal only: with standard error a pipe (as
/// here), a long command's standard error holds no bar, and its standard
/// output only the JSON Lines.
#[test]
fn progress_bars_stay_off_pipes_and_out_of_the_json_lines() -> TestResult {
    let dir = TempDir::new("bars")?;
    let d = dir.join("D");
    let o = weldsight().args(["simulate", "bead", "--count", "6", "--seed", "8", "--out"]).arg(&d).output()?;
    assert!(o.status.success(), "{}", describe(&o));
    assert!(o.stderr.is_empty(), "simulate drew on a pipe: {}", describe(&o));
    for args in [&["measure", "bead", "--format", "json"][..], &["evaluate", "measure", "--format", "json"]] {
        let o = weldsight().args(args).arg(&d).output()?;
        assert!(o.status.success(), "{args:?}: {}", describe(&o));
        assert!(o.stderr.is_empty(), "{args:?} drew on a pipe: {}", describe(&o));
        let lines = json_lines(&o)?;
        assert!(!lines.is_empty() && lines.iter().all(Value::is_object), "{args:?}: {}", describe(&o));
    }
    Ok(())
}

#[test]
fn narrow_butt_streams_evaluate_as_one_json_object() -> TestResult {
    let dir = TempDir::new("nbjson")?;
    let d = dir.join("nb");
    let o = weldsight().args(["simulate", "narrow-butt", "--frames", "4", "--seed", "3", "--out"]).arg(&d).output()?;
    assert!(o.status.success(), "{}", describe(&o));
    for method in ["robust", "paper"] {
        let o =
            weldsight().args(["evaluate", "narrow-butt", "--format", "json", "--method", method]).arg(&d).output()?;
        assert!(o.status.success(), "{method}: {}", describe(&o));
        let [acc] =
            json_lines(&o)?.try_into().map_err(|v: Vec<Value>| format!("one object expected, got {}", v.len()))?;
        assert!(num(&acc, "usls_frames")? + num(&acc, "laser_frames")? == 4.0, "{acc}");
        assert!(num(&acc, "failed")? == 0.0, "{acc}");
    }
    Ok(())
}

/// `calibrate laser` from a simulated set with the camera given as an
/// OpenCV YAML (written by `calibrate camera --format opencv`'s sibling,
/// `--out cam.yml`): the plane is written into a TOML calibration that keeps
/// the camera, and the JSON summary carries the judged error; a set without
/// laser frames is an error naming why, and writes nothing.
#[test]
fn calibrate_laser_from_target_frames_with_an_opencv_camera() -> TestResult {
    let dir = TempDir::new("calib-laser")?;
    let set = dir.join("T");
    let o = weldsight()
        .args(["simulate", "target", "--laser", "--count", "6", "--seed", "16017", "--out"])
        .arg(&set)
        .output()?;
    assert!(o.status.success(), "{}", describe(&o));
    let truth = set.join("truth-calib.toml");
    // The true camera as an OpenCV file (camera only).
    let text = std::fs::read_to_string(&truth)?;
    let camera_only: String = text.split("[[laser_planes]]").next().unwrap_or_default().to_string();
    let cam_toml = dir.join("cam.toml");
    std::fs::write(&cam_toml, camera_only)?;
    let o = weldsight().args(["calibrate", "camera"]).arg(&set).arg("--out").arg(dir.join("cam.yml")).output()?;
    assert!(o.status.success(), "{}", describe(&o));
    let out = dir.join("calib.toml");
    let o = weldsight()
        .args(["calibrate", "laser", "--format", "json", "--calib"])
        .arg(dir.join("cam.yml"))
        .arg(&set)
        .arg("--out")
        .arg(&out)
        .arg("--truth")
        .arg(&truth)
        .output()?;
    assert!(o.status.success(), "{}", describe(&o));
    let v: Value = serde_json::from_slice(&o.stdout)?;
    let mean = v["judged"]["mean_mm"].as_f64().ok_or("no judged error")?;
    assert!(mean < 0.2, "triangulation error {mean} mm with a 6-placement camera calibration");
    let written = std::fs::read_to_string(&out)?;
    assert!(written.contains("[camera]") && written.contains("[[laser_planes]]"), "{written}");
    // Without laser frames: an error, nothing written.
    let plain = dir.join("P");
    let o = weldsight().args(["simulate", "target", "--count", "3", "--seed", "3", "--out"]).arg(&plain).output()?;
    assert!(o.status.success(), "{}", describe(&o));
    let none = dir.join("none.toml");
    let o = weldsight()
        .args(["calibrate", "laser", "--calib"])
        .arg(&cam_toml)
        .arg(&plain)
        .arg("--out")
        .arg(&none)
        .output()?;
    assert!(!o.status.success() && String::from_utf8_lossy(&o.stderr).contains("laser frame"), "{}", describe(&o));
    assert!(!none.exists());
    Ok(())
}
