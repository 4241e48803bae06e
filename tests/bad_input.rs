//! Bad input through the `weldsight` binary (issue 21): each case once
//! panicked, allocated without bound or passed in silence; now each is an
//! error that names the file and what was expected, and a batch goes on with
//! the next capture.

use std::error::Error;
use std::path::{Path, PathBuf};

use serde_json::Value;

mod common;

use common::{TempDir, TestResult, describe, json_lines, weldsight};

/// One simulated bead capture `D/good.png` with its sidecar and `D/calib.toml`.
fn one_bead(tag: &str) -> Result<(TempDir, PathBuf), Box<dyn Error>> {
    let dir = TempDir::new(tag)?;
    let d = dir.join("D");
    let o = weldsight().args(["simulate", "bead", "--count", "1", "--seed", "11", "--out"]).arg(&d).output()?;
    assert!(o.status.success(), "simulate failed: {}", describe(&o));
    let good = d.join("good.png");
    std::fs::rename(d.join("bead_00000.png"), &good)?;
    std::fs::rename(d.join("bead_00000.json"), good.with_extension("json"))?;
    Ok((dir, good))
}

/// The good capture's sidecar with `key` set to `value`, written for `capture`.
fn write_sidecar(good: &Path, capture: &Path, key: &str, value: Value) -> TestResult {
    let mut sc: Value = serde_json::from_str(&std::fs::read_to_string(good.with_extension("json"))?)?;
    sc.as_object_mut().ok_or("sidecar is not an object")?.insert(key.into(), value);
    std::fs::write(capture.with_extension("json"), serde_json::to_string_pretty(&sc)?)?;
    Ok(())
}

/// Measures `bad` then `good` as beads: exit status 1 (not a panic's 101
/// or an abort), an error line for `bad` containing every `expected` piece,
/// and `good` still measured.
fn check_bad_then_good(bad: &Path, good: &Path, expected: &[&str]) -> TestResult {
    let o = weldsight().args(["measure", "bead", "--format", "json"]).arg(bad).arg(good).output()?;
    assert_eq!(o.status.code(), Some(1), "{}", describe(&o));
    let records = json_lines(&o)?;
    let [first, second] = records.as_slice() else {
        return Err(format!("expected 2 lines: {}", describe(&o)).into());
    };
    assert_eq!(first["capture"], Value::String(bad.display().to_string()), "{first}");
    assert_eq!(first["ok"], Value::Bool(false), "{first}");
    let error = first["error"].as_str().ok_or("no error sentence")?;
    for piece in expected {
        assert!(error.contains(piece), "error does not mention `{piece}`: {error}");
    }
    assert_eq!(second["ok"], Value::Bool(true), "{second}");
    Ok(())
}

#[test]
fn a_calibration_with_a_huge_image_size_is_an_error_line_not_a_panic() -> TestResult {
    let (_dir, good) = one_bead("huge-calib")?;
    let d = good.parent().ok_or("no parent")?;
    let text = std::fs::read_to_string(d.join("calib.toml"))?;
    // 4e9 overflowed the ray table's size (a panic, exit 101); 100000 asked
    // for 160 GB (an abort).
    for (name, key, value) in [("w4e9", "width", "4000000000"), ("h1e5", "height", "100000")] {
        let edited: Vec<String> = text
            .lines()
            .map(|l| if l.starts_with(&format!("{key} = ")) { format!("{key} = {value}") } else { l.to_string() })
            .collect();
        assert!(edited.iter().any(|l| l == &format!("{key} = {value}")), "no `{key} =` line in calib.toml");
        let calib = d.join(format!("{name}.toml"));
        std::fs::write(&calib, edited.join("\n") + "\n")?;
        let bad = d.join(format!("{name}.png"));
        std::fs::copy(&good, &bad)?;
        write_sidecar(&good, &bad, "calibration", Value::String(format!("{name}.toml")))?;
        check_bad_then_good(
            &bad,
            &good,
            &[&calib.display().to_string(), &format!("camera.{key}"), "MAX_IMAGE_SIDE_PX"],
        )?;
    }
    Ok(())
}

/// CRC-32 of PNG chunks (ISO 3309), bit by bit.
fn crc32(bytes: &[u8]) -> u32 {
    let mut c = u32::MAX;
    for &b in bytes {
        c ^= u32::from(b);
        for _ in 0..8 {
            c = if c & 1 == 1 { 0xEDB8_8320 ^ (c >> 1) } else { c >> 1 };
        }
    }
    !c
}

#[test]
fn a_png_header_claiming_20000_square_is_refused_naming_the_limit() -> TestResult {
    assert_eq!(crc32(b"123456789"), 0xCBF4_3926, "the published CRC-32 check value");
    let (_dir, good) = one_bead("huge-png")?;
    let bad = good.with_file_name("huge.png");
    let mut png = std::fs::read(&good)?;
    assert_eq!(png.get(12..16), Some(&b"IHDR"[..]), "the first chunk of a PNG is IHDR");
    png.splice(16..24, 20_000u32.to_be_bytes().into_iter().chain(20_000u32.to_be_bytes()));
    let crc = crc32(png.get(12..29).ok_or("short PNG")?);
    png.splice(29..33, crc.to_be_bytes());
    std::fs::write(&bad, &png)?;
    std::fs::copy(good.with_extension("json"), bad.with_extension("json"))?;
    check_bad_then_good(&bad, &good, &[&bad.display().to_string(), "20000x20000", "MAX_IMAGE_SIDE_PX"])
}

#[test]
fn a_truth_of_the_wrong_type_is_an_error_naming_the_sidecar_and_key() -> TestResult {
    let (_dir, good) = one_bead("truth-type")?;
    for (name, truth, key) in [
        ("list", serde_json::json!([1, 2]), "`truth`"),
        ("text", serde_json::json!({"width_mm": "8", "height_mm": 1.0}), "`truth.width_mm`"),
    ] {
        let bad = good.with_file_name(format!("{name}.png"));
        std::fs::copy(&good, &bad)?;
        write_sidecar(&good, &bad, "truth", truth)?;
        check_bad_then_good(&bad, &good, &[&bad.with_extension("json").display().to_string(), key])?;
    }
    Ok(())
}

#[test]
fn train_spot_refuses_a_manifest_label_outside_the_seven_modes() -> TestResult {
    let dir = TempDir::new("spot-label")?;
    let data = dir.join("data");
    let o = weldsight()
        .args(["simulate", "nugget", "--camera", "vga", "--count", "3", "--seed", "4", "--out"])
        .arg(&data)
        .output()?;
    assert!(o.status.success(), "{}", describe(&o));
    let manifest = data.join("manifest.csv");
    let text = std::fs::read_to_string(&manifest)?;
    let mut lines: Vec<String> = text.lines().map(str::to_string).collect();
    let row = lines.get_mut(2).ok_or("manifest has fewer than 2 rows")?;
    let mut cells: Vec<String> = row.split(',').map(str::to_string).collect();
    *cells.get_mut(1).ok_or("row without a label")? = "bogus".into();
    *row = cells.join(",");
    std::fs::write(&manifest, lines.join("\n") + "\n")?;
    let model = dir.join("m.json");
    let o = weldsight().args(["train", "spot", "--data"]).arg(&data).arg("--out").arg(&model).output()?;
    assert!(!o.status.success(), "{}", describe(&o));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains(&manifest.display().to_string()) && err.contains("line 3") && err.contains("`bogus`"),
        "{}",
        describe(&o)
    );
    assert!(!model.exists(), "no model is written from a bad dataset");
    Ok(())
}
