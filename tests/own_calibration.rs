//! A measurement with the calibration weldsight produced itself (issue 16's
//! Done-when): a bead set is simulated with its sensor (camera + laser
//! plane, the truth in its `calib.toml`); a target set is simulated with the
//! same sensor (`data::sim::target::simulate_targets_with`, laser frames
//! included); `calibrate camera` then `calibrate laser` produce a
//! calibration from the targets alone; the beads are measured once with the
//! true calibration and once with the produced one. The width and height
//! mean absolute errors against the truth must agree within 10 %, and a
//! deliberately poor calibration must not (the check can fail).

use std::path::Path;

use data::calib::{load_calibration, save_calibration};
use data::sim::target::{TargetRequest, simulate_targets_with};
use data::sim::{CALIBRATION_FILE, Scene, SimRequest, simulate};
use features::calib::laser::LaserCalibParams;
use infer::calibrate::{CalibInputs, CameraJob, calibrate_dir};
use infer::calibrate_laser::{LaserJob, calibrate_laser_dir};
use infer::evaluate::measure::{EvalMethod, evaluate_dir};

mod common;

use common::{TempDir, TestResult};

/// Bead captures measured.
const BEADS: usize = 60;
/// Target placements (the 20).
const POSES: usize = 20;
/// Depths the board is placed at (mm): around the bead sensor's ≈ 72 mm stand-off.
const DEPTH_MM: [f64; 2] = [55.0, 95.0];
/// Largest relative difference of the two mean errors.
const TOLERANCE: f64 = 0.10;

/// Mean |error| of `width_mm` and `height_mm` of the bead section.
fn bead_errors(dir: &Path) -> Result<[f64; 2], Box<dyn std::error::Error>> {
    let report = evaluate_dir(dir, EvalMethod::Robust)?;
    let bead = report.sections.iter().find(|s| s.what == "bead").ok_or("no bead section")?;
    assert!(bead.failed * 10 <= bead.inputs, "{} of {} beads failed: {:?}", bead.failed, bead.inputs, bead.failures);
    let mean = |name: &str| {
        bead.quantities.iter().find(|(n, _)| n == name).map(|(_, q)| q.mean_abs).ok_or(format!("no {name}"))
    };
    Ok([mean("width_mm")?, mean("height_mm")?])
}

/// Copies the files of `from` (not directories) into `to`.
fn copy_files(from: &Path, to: &Path) -> std::io::Result<()> {
    std::fs::create_dir_all(to)?;
    for entry in std::fs::read_dir(from)? {
        let p = entry?.path();
        if let Some(name) = p.file_name().filter(|_| p.is_file()) {
            std::fs::copy(&p, to.join(name))?;
        }
    }
    Ok(())
}

#[test]
fn beads_measured_with_the_own_calibration_are_as_accurate_as_with_the_true_one() -> TestResult {
    let tmp = TempDir::new("own-calib")?;
    let beads = tmp.join("beads");
    let seed = 16_016;
    simulate(&SimRequest {
        scene: Scene::Bead,
        count: BEADS,
        seed,
        shift: 0,
        out: beads.clone(),
        without: Default::default(),
    })?;
    let truth = load_calibration(&beads.join(CALIBRATION_FILE))?;

    let targets = tmp.join("targets");
    let req = TargetRequest {
        count: POSES,
        seed: seed + 1,
        shift: 0,
        laser: true,
        cross: false,
        hand_eye: false,
        out: targets.clone(),
    };
    simulate_targets_with(&req, &truth, DEPTH_MM)?;
    let camera_file = tmp.join("camera.toml");
    let camera = calibrate_dir(&CameraJob {
        dir: targets.clone(),
        target: None,
        out: camera_file.clone(),
        flags: Default::default(),
        outlier_k: 4.0,
        truth: Some(targets.join(data::sim::target::TRUTH_FILE)),
    })?;
    let own_file = tmp.join("own.toml");
    let laser = calibrate_laser_dir(&LaserJob {
        inputs: CalibInputs {
            calib: Some(camera_file),
            truth: Some(targets.join(data::sim::target::TRUTH_FILE)),
            ..CalibInputs::new(&targets)
        },
        out: own_file.clone(),
        cross: false,
        params: LaserCalibParams::default(),
    })?;
    let field = camera.judged.as_ref().ok_or("no error field")?;
    let plane = laser.planes.first().ok_or("no plane")?;
    let tri = plane.judged.ok_or("no triangulation error")?;
    eprintln!(
        "camera: {} frames, rms {:.4} px, error field mean {:.4} max {:.4} px; laser: {} placements, \
         triangulation error mean {:.4} max {:.4} mm",
        camera.frames.len(),
        camera.rms_px,
        field.mean,
        field.max,
        plane.placements.len(),
        tri.mean_mm,
        tri.max_mm
    );

    // The same captures, measured with the produced calibration.
    let own_beads = tmp.join("beads-own");
    copy_files(&beads, &own_beads)?;
    let mut own = load_calibration(&own_file)?;
    // The bead measurement does not use the scale; kept as the truth's so
    // that only the calibrated camera and plane differ.
    own.mm_per_px = truth.mm_per_px;
    save_calibration(&own, &own_beads.join(CALIBRATION_FILE))?;

    let with_truth = bead_errors(&beads)?;
    let with_own = bead_errors(&own_beads)?;
    for (k, name) in ["width", "height"].iter().enumerate() {
        let (t, o) = (with_truth[k], with_own[k]);
        eprintln!("{name}: mean |error| {t:.4} mm with the true calibration, {o:.4} mm with the produced one");
        assert!(
            (o - t).abs() <= TOLERANCE * t,
            "{name}: {o:.4} mm with the produced calibration, {t:.4} with the true"
        );
    }

    // The measurement does rest on the calibration: a plane 3 % too far
    // (a poor calibration) moves the width error well beyond the tolerance.
    let mut poor = truth.clone();
    if let Some(p) = poor.laser_planes.first_mut() {
        p.d_mm *= 1.03;
    }
    save_calibration(&poor, &own_beads.join(CALIBRATION_FILE))?;
    let with_poor = bead_errors(&own_beads)?;
    eprintln!("with a plane 3 % too far: width {:.4} mm, height {:.4} mm", with_poor[0], with_poor[1]);
    assert!(
        (with_poor[0] - with_truth[0]).abs() > TOLERANCE * with_truth[0],
        "a poor calibration should change the width error: {with_poor:?} vs {with_truth:?}"
    );
    Ok(())
}
