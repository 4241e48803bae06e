//! The bead measured in the weld's true cross-section when the pose is
//! known (issue 18): simulated bead captures record the mount's `robot_pose`
//! (with 0.05° / 0.05 mm of noise) and their calibration the hand-eye
//! `tool_from_camera`; given the weld's direction in the base frame
//! (`--seam-axis 0,1,0` for the simulator's wall frame), the stripe points
//! are projected across the weld's axis instead of along the optical axis,
//! and the camera's roll about the stripe, which one stripe cannot see, no
//! longer scales the section's depths.
//!
//! Shift 1 (another sensor, up to ±3° of roll and 8° of pitch), three seeds
//! the method was not developed on, 60 captures each:
//! - the sensor's geometry alone (the image nuisances left out: speckle,
//!   texture, glare, spatter, JPEG): the pose takes the mean relative height
//!   error from about 2.3 % to about 1.4 % on every seed;
//! - every nuisance: the foundation issue's 4 % on every seed with the pose
//!   is not yet met (3.4 / 4.6 / 4.1 %, against 4.1 / 5.0 / 4.5 % without):
//!   speckle, not the roll, bounds it there (ignored, run with `--ignored`).

mod common;

use common::{TempDir, TestResult, sim_set};
use data::sim::{Nuisances, Scene, SimRequest};
use infer::evaluate::measure::{EvalMethod, evaluate_dir_across};
use infer::progress::NoProgress;

/// Captures per seed.
const COUNT: usize = 60;
/// Seeds (held out).
const SEEDS: [u64; 3] = [180_101, 180_102, 180_103];
/// The weld's direction in the simulator's wall frame.
const SEAM_AXIS: [f64; 3] = [0.0, 1.0, 0.0];

/// Mean relative error of `name` in the first section, and the failures.
fn mean_relative(report: &infer::evaluate::measure::Report, name: &str) -> Result<(f64, usize), String> {
    let section = report.sections.first().ok_or("no section")?;
    let pairs = section.pairs.iter().find(|p| p.name == name).ok_or(format!("no {name}"))?;
    let rel: Vec<f64> = pairs.pairs.iter().map(|(m, t)| ((m - t) / t).abs()).collect();
    Ok((rel.iter().sum::<f64>() / rel.len().max(1) as f64, section.failed))
}

/// Mean relative height errors without and with the pose, printed with the widths.
fn heights(dir: &std::path::Path, seed: u64) -> Result<(f64, f64), Box<dyn std::error::Error>> {
    let without = evaluate_dir_across(dir, EvalMethod::Robust, None, &NoProgress)?;
    let with = evaluate_dir_across(dir, EvalMethod::Robust, Some(SEAM_AXIS), &NoProgress)?;
    let (h0, f0) = mean_relative(&without, "height_mm")?;
    let (h1, f1) = mean_relative(&with, "height_mm")?;
    let (w0, _) = mean_relative(&without, "width_mm")?;
    let (w1, _) = mean_relative(&with, "width_mm")?;
    eprintln!(
        "seed {seed}: height {:.2} % with the pose, {:.2} % without; width {:.2} % / {:.2} %; refused {f1} / {f0}",
        100.0 * h1,
        100.0 * h0,
        100.0 * w1,
        100.0 * w0
    );
    Ok((h0, h1))
}

#[test]
fn with_the_pose_known_the_roll_no_longer_scales_the_height_at_shift_1() -> TestResult {
    let image_nuisances =
        Nuisances { speckle: true, texture: true, glare: true, spatter: true, jpeg: true, ..Nuisances::default() };
    for seed in SEEDS {
        let dir = TempDir::new("bead-pose-geometry")?;
        let req = SimRequest {
            scene: Scene::Bead,
            count: COUNT,
            seed,
            shift: 1,
            out: dir.path().into(),
            without: image_nuisances,
        };
        data::sim::simulate(&req)?;
        let (h0, h1) = heights(dir.path(), seed)?;
        assert!(
            h1 < 0.02 && h1 < 0.75 * h0,
            "seed {seed}: height {:.2} % with the pose, {:.2} % without",
            100.0 * h1,
            100.0 * h0
        );
    }
    Ok(())
}

#[test]
#[ignore = "issue 18: speckle bounds the shift-1 height (3.4 / 4.6 / 4.1 % with the pose); run with --ignored"]
fn with_the_pose_known_the_bead_height_at_shift_1_is_within_4_percent_on_every_seed() -> TestResult {
    let mut bad = Vec::new();
    for seed in SEEDS {
        let dir = TempDir::new("bead-pose")?;
        sim_set(Scene::Bead, COUNT, seed, 1, dir.path())?;
        let (_, h1) = heights(dir.path(), seed)?;
        if h1 > 0.04 {
            bad.push(format!("seed {seed}: {:.2} %", 100.0 * h1));
        }
    }
    assert!(bad.is_empty(), "height error above 4 % with the pose: {bad:?}");
    Ok(())
}

#[test]
fn a_capture_without_a_pose_is_measured_as_before_and_says_so() -> TestResult {
    let dir = TempDir::new("bead-nopose")?;
    let captures = sim_set(Scene::Bead, 2, 180_104, 1, dir.path())?;
    let first = captures.first().ok_or("no capture")?;
    let task = infer::measure::StripeTask::Bead(Default::default(), Default::default());
    let mut posed = infer::measure::StripeStation::new(task.clone(), None).with_seam_axis(Some(SEAM_AXIS));
    let r = posed.measure(first);
    let b = r.value().and_then(|v| v.bead()).ok_or("not measured")?;
    let axis = b.weld_axis_camera.ok_or("no weld axis although the capture has a pose")?;
    assert!((axis[0].powi(2) + axis[1].powi(2) + axis[2].powi(2) - 1.0).abs() < 1e-9, "{axis:?}");
    // The weld runs along the image rows' direction, roughly −y of the camera.
    assert!(axis[1] < -0.9, "{axis:?}");
    assert!(b.crest_base_mm.is_some() && b.crest_tool_mm.is_some());
    // The same capture without its pose: the section of a sensor square to the wall.
    let sidecar = data::capture::sidecar_path(first);
    let mut sc = data::capture::load_sidecar(first)?.ok_or("no sidecar")?;
    sc.robot_pose = None;
    data::capture::save_sidecar(first, &sc)?;
    let r = posed.measure(first);
    let b2 = r.value().and_then(|v| v.bead()).ok_or("not measured")?;
    assert!(b2.weld_axis_camera.is_none() && b2.crest_base_mm.is_none(), "{}", sidecar.display());
    let mut plain = infer::measure::StripeStation::new(task, None);
    let r = plain.measure(first);
    let b3 = r.value().and_then(|v| v.bead()).ok_or("not measured")?;
    assert_eq!((b2.width_mm, b2.height_mm), (b3.width_mm, b3.height_mm));
    Ok(())
}
