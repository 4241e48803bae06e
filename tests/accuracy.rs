//! Accuracy of the measurement pipelines against simulated truth, on small
//! seeded sets (regression guards; the full-size figures come from
//! `weldsight evaluate measure` on 500 captures and are in the README).

use std::path::{Path, PathBuf};

use data::capture::load_sidecar;
use data::sim::Scene;
use features::bead::{AcceptanceLimits, BeadMethod, BeadParams};
use features::butt_joint::JointParams;
use infer::measure::{StripeStation, StripeTask};

mod common;

use common::{TempDir, TestResult, sim_set as sim};
/// Relative width errors, relative height errors, and the count of failures.
type BeadErrors = (Vec<f64>, Vec<f64>, usize);

fn mean(v: &[f64]) -> f64 {
    v.iter().sum::<f64>() / v.len().max(1) as f64
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    v.get(v.len() / 2).copied().unwrap_or(f64::NAN)
}

/// Relative width and height errors of the measured beads, and the count that failed.
fn bead_errors(paths: &[PathBuf], method: BeadMethod) -> Result<BeadErrors, Box<dyn std::error::Error>> {
    let params = BeadParams { method, ..BeadParams::default() };
    let mut station = StripeStation::new(StripeTask::Bead(params, AcceptanceLimits::default()), None);
    let (mut w, mut h, mut failed) = (Vec::new(), Vec::new(), 0);
    for p in paths {
        let r = station.measure(p);
        let truth = load_sidecar(p)?.and_then(|s| s.bead_truth()).ok_or("simulated capture without truth")?;
        match r.value().and_then(|v| v.bead()).map(|b| (b.width_mm, b.height_mm)) {
            Some((mw, mh)) => {
                w.push(((mw - truth.width_mm) / truth.width_mm).abs());
                h.push(((mh - truth.height_mm) / truth.height_mm).abs());
            }
            _ => failed += 1,
        }
    }
    Ok((w, h, failed))
}

#[test]
fn robust_bead_method_is_accurate_at_shift_0() -> TestResult {
    let dir = TempDir::new("accuracy-bead0")?;
    let paths = sim(Scene::Bead, 60, 424_242, 0, dir.path())?;
    let (w, h, failed) = bead_errors(&paths, BeadMethod::Robust)?;
    // The simulator draws four cap families since issue 19; the smooth bells
    // with long, shallow skirts are now and then refused by the robust toe
    // (2 of these 60): at most 2, until the bell flank model lands.
    assert!(failed <= 2, "{failed} of 60 simulated beads not measured");
    // The floors are 1.5 % and 2.0 % on 500 captures; 60 captures
    // scatter more. Since issue 19 a quarter of the captures are bell caps,
    // measured about 5.8 % narrow (2.13 % over these 60); the other families
    // are held to 1.5 % in tests/bead_families.rs.
    assert!(mean(&w) < 0.025, "mean relative width error {:.4}", mean(&w));
    assert!(mean(&h) < 0.025, "mean relative height error {:.4}", mean(&h));
    Ok(())
}

#[test]
fn paper_derivative_method_runs_and_is_worse() -> TestResult {
    let dir = TempDir::new("accuracy-beadpaper")?;
    let paths = sim(Scene::Bead, 30, 515_151, 0, dir.path())?;
    let (mut w, _, failed) = bead_errors(&paths, BeadMethod::Derivative)?;
    let (robust_w, _, _) = bead_errors(&paths, BeadMethod::Robust)?;
    assert!(failed <= 3, "{failed} of 30 failed");
    // The faithful baseline locates most beads (median error well under a
    // bead's width) but is far less accurate than the default.
    assert!(median(&mut w) < 0.2, "median relative width error {:.3}", median(&mut w));
    assert!(mean(&w) > mean(&robust_w));
    Ok(())
}

#[test]
fn joint_misalignment_and_labels_match_truth_at_shift_0() -> TestResult {
    let dir = TempDir::new("accuracy-joint0")?;
    let paths = sim(Scene::ButtJoint, 60, 737_373, 0, dir.path())?;
    let mut station = StripeStation::new(StripeTask::Joint(JointParams::default()), None);
    let (mut errors, mut correct, mut covered, mut flagged) = (Vec::new(), 0, 0, 0);
    for p in &paths {
        let r = station.measure(p);
        let truth = load_sidecar(p)?.and_then(|s| s.joint_truth()).ok_or("simulated capture without truth")?;
        let j = r.value().and_then(|v| v.joint()).ok_or("joint not measured")?;
        let e = (j.misalignment_mm - truth.misalignment_mm).abs();
        errors.push(e);
        let right = j.label.as_str() == truth.label.as_str();
        correct += usize::from(right);
        // The per-capture uncertainty covers the truth (95 % by design), and
        // a joint whose label is wrong is one sent to a second look.
        covered += usize::from(e <= 1.96 * j.misalignment_uncertainty_mm);
        flagged += usize::from(j.second_look);
        assert!(right || j.second_look, "{}: a wrong label without second_look: {:?}", p.display(), r.to_json());
    }
    assert!(mean(&errors) < 0.05, "misalignment MAE {:.4} mm", mean(&errors));
    assert!(correct >= 58, "{correct} of 60 labels right");
    assert!(covered >= 54, "the 95 % uncertainty covers {covered} of 60 errors");
    assert!(flagged <= 6, "{flagged} of 60 joints sent to a second look");
    Ok(())
}

/// The joint's image column and row from a simulated capture's sidecar.
fn joint_px(capture: &Path) -> Result<[f64; 2], Box<dyn std::error::Error>> {
    let v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(capture.with_extension("json"))?)?;
    let px = |k: usize| v["truth"]["joint_px"][k].as_f64().ok_or("sidecar without joint_px");
    Ok([px(0)?, px(1)?])
}

/// Saturates columns `u0..u1` of the capture over ±25 rows around row `v`, in place.
fn paint_glare(capture: &Path, u0: u32, u1: u32, v: f64) -> TestResult {
    let mut img = image::open(capture)?.to_luma8();
    let rows = (v - 25.0).max(0.0) as u32..((v + 25.0) as u32).min(img.height());
    for y in rows {
        for x in u0..u1.min(img.width()) {
            img.put_pixel(x, y, image::Luma([255]));
        }
    }
    img.save(capture)?;
    Ok(())
}

#[test]
fn glare_over_the_joint_fails_the_capture_and_glare_on_a_plate_does_not() -> TestResult {
    let dir = TempDir::new("accuracy-jointglare")?;
    let paths = sim(Scene::ButtJoint, 2, 606_060, 0, dir.path())?;
    let mut station = StripeStation::new(StripeTask::Joint(JointParams::default()), None);
    let (Some(over), Some(beside)) = (paths.first(), paths.get(1)) else {
        return Err("two captures expected".into());
    };
    // Saturated from 60 columns left of the joint up to it: the left plate's
    // edge and the gap are hidden, and the capture must say so.
    let [u, v] = joint_px(over)?;
    paint_glare(over, (u - 60.0) as u32, (u - 1.0) as u32, v)?;
    let r = station.measure(over);
    let error = r.error().unwrap_or_default().to_string();
    assert!(!r.is_ok() && error.contains("glare hides the joint"), "{:?}", r.to_json());
    // The same glare 100 columns away from the joint leaves a plate gap the
    // fits bridge: the joint is measured as before.
    let truth = load_sidecar(beside)?.and_then(|s| s.joint_truth()).ok_or("simulated capture without truth")?;
    let [u, v] = joint_px(beside)?;
    paint_glare(beside, (u - 160.0) as u32, (u - 100.0) as u32, v)?;
    let r = station.measure(beside);
    let j = r.value().and_then(|v| v.joint()).ok_or_else(|| format!("not measured: {:?}", r.error()))?;
    let (m, g) = (j.misalignment_mm, j.gap_mm);
    assert!((m - truth.misalignment_mm).abs() < 0.05, "misalignment {m:.3} mm, truth {:.3}", truth.misalignment_mm);
    assert!((g - truth.gap_mm).abs() < 0.5, "gap {g:.3} mm, truth {:.3}", truth.gap_mm);
    Ok(())
}

#[test]
fn hand_eye_calibration_maps_the_crest_to_the_tool_frame() -> TestResult {
    let dir = TempDir::new("accuracy-handeye")?;
    let paths = sim(Scene::Bead, 1, 99, 0, dir.path())?;
    let calib_path = dir.path().join(data::sim::CALIBRATION_FILE);
    let mut cal = data::calib::load_calibration(&calib_path)?;
    // A quarter turn about z and a shift: X_tool = R · X_cam + t.
    cal.tool_from_camera = Some(features::camera::RigidTransform {
        rotation: [[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]],
        translation_mm: [10.0, -5.0, 120.0],
    });
    let tool_calib = dir.path().join("tool.toml");
    data::calib::save_calibration(&cal, &tool_calib)?;
    let params = BeadParams::default();
    let mut station = StripeStation::new(StripeTask::Bead(params, AcceptanceLimits::default()), Some(&tool_calib));
    let path = paths.first().ok_or("no capture")?;
    let r = station.measure(path);
    let bead = r.value().and_then(|v| v.bead()).ok_or("bead not measured")?;
    let cam = bead.crest_camera_mm;
    let tool = bead.crest_tool_mm.ok_or("no tool point")?;
    let expect = [-cam[1] + 10.0, cam[0] - 5.0, cam[2] + 120.0];
    for (t, e) in tool.iter().zip(expect) {
        assert!((t - e).abs() < 1e-9, "{tool:?} vs {expect:?}");
    }
    Ok(())
}

/// Copies the captures of `src` into `dst` with each image passed through
/// `edit`, their sidecars beside them and `cal` as the calibration.
fn rewrite_set(
    src: &[PathBuf],
    dst: &Path,
    cal: &features::camera::Calibration,
    edit: impl Fn(image::GrayImage) -> image::GrayImage,
) -> Result<Vec<PathBuf>, Box<dyn std::error::Error>> {
    std::fs::create_dir_all(dst)?;
    data::calib::save_calibration(cal, &dst.join(data::sim::CALIBRATION_FILE))?;
    let mut out = Vec::new();
    for p in src {
        let name = p.file_name().ok_or("capture without a file name")?;
        let to = dst.join(name);
        edit(image::open(p)?.to_luma8()).save(&to)?;
        std::fs::copy(p.with_extension("json"), to.with_extension("json"))?;
        out.push(to);
    }
    Ok(out)
}

#[test]
fn robust_bead_method_holds_on_another_camera_and_exposure() -> TestResult {
    // Captures the simulator did not make: the same scenes seen by a camera
    // with twice the resolution (the images upsampled, the intrinsics
    // scaled), and over-exposed three times so the stripe saturates.
    let dir = TempDir::new("accuracy-beadcamera")?;
    let paths = sim(Scene::Bead, 40, 434_343, 0, &dir.path().join("sim"))?;
    let cal = data::calib::load_calibration(&dir.path().join("sim").join(data::sim::CALIBRATION_FILE))?;
    let mut big = cal.clone();
    big.mm_per_px = cal.mm_per_px.map(|s| s / 2.0);
    let c = &mut big.camera;
    (c.width, c.height) = (2 * c.width, 2 * c.height);
    (c.fx, c.fy) = (2.0 * c.fx, 2.0 * c.fy);
    // Pixel centres at integer coordinates: u' = 2u + ½.
    (c.cx, c.cy) = (2.0 * c.cx + 0.5, 2.0 * c.cy + 0.5);
    let upsampled = rewrite_set(&paths, &dir.path().join("2x"), &big, |img| {
        let (w, h) = (2 * img.width(), 2 * img.height());
        image::imageops::resize(&img, w, h, image::imageops::FilterType::Triangle)
    })?;
    let saturated = rewrite_set(&paths, &dir.path().join("bright"), &cal, |mut img| {
        img.pixels_mut().for_each(|p| p.0[0] = p.0[0].saturating_mul(3));
        img
    })?;
    let (w0, h0, _) = bead_errors(&paths, BeadMethod::Robust)?;
    for (name, set) in [("2x camera", &upsampled), ("saturated", &saturated)] {
        let (w, h, failed) = bead_errors(set, BeadMethod::Robust)?;
        assert_eq!(failed, 0, "{name}: every bead is measured");
        // The shift-0 floors scaled for 40 captures, and no worse than a
        // third above the simulator's own captures.
        assert!(mean(&w) < 0.02 && mean(&w) < 1.34 * mean(&w0), "{name}: width {:.4} vs {:.4}", mean(&w), mean(&w0));
        assert!(mean(&h) < 0.025 && mean(&h) < 1.34 * mean(&h0), "{name}: height {:.4} vs {:.4}", mean(&h), mean(&h0));
    }
    Ok(())
}
