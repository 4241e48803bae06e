//! `weldsight demo`: every pipeline end to end on freshly simulated data —
//! bead, butt joint and profile sets at shift 0 and 1 measured and compared
//! with their truth (both method families), narrow-butt and multi-pass
//! streams tracked by both chains, the spot-weld ensemble trained and
//! evaluated (with the noise curves), the alignment CNN trained, exported
//! to ONNX and run through ONNX Runtime beside the geometric measurement,
//! a camera calibrated from a simulated checkerboard set against its
//! truth, and the motion layer (a seam reconstructed from profiles and robot
//! poses, its grinding path, the seam-tracking loop). It writes every set, model and report under one directory and
//! ends with where the reports are.
//!
//! Sizes: [`DemoPlan::quick`] (the default) is sized to run in about three
//! minutes after the build on a 2-core machine; [`DemoPlan::full`] is the
//! large run (the figures of docs/RESULTS.md are of that size). Every set
//! has its own seed derived from the demo's seed, so a run is repeatable.

use std::io::Write;
use std::path::{Path, PathBuf};

use data::capture::load_sidecar;
use data::sim::nugget::NuggetCamera;
use data::sim::seam::{SeamRequest, simulate_seam};
use data::sim::target::{TRUTH_FILE, TargetRequest, simulate_targets};
use data::sim::{Scene, SimRequest, simulate};
use features::bead::{AcceptanceLimits, BeadParams};
use features::butt_joint::JointParams;
use features::multipass::{MultipassMethod, MultipassParams};
use features::nugget::NuggetParams;
use infer::align::AlignSession;
use infer::calibrate::{CameraJob, calibrate_dir};
use infer::evaluate::align::{AlignEvalJob, AlignSummary, evaluate_align};
use infer::evaluate::measure::{EvalMethod, evaluate_dir_with};
use infer::evaluate::multipass::BorderScore;
use infer::evaluate::narrow_butt::{stream_accuracy, stream_options};
use infer::measure::{StripeStation, StripeTask};
use infer::motion::grind::{DEFAULT_SAMPLE_MM, DEFAULT_U_STEP_MM, GrindRequest, plan_grind};
use infer::motion::reconstruct::{ReconstructRequest, reconstruct_weld};
use infer::motion::tracking::{TrackingArgs, TrackingRequest};
use infer::narrow_butt::{StreamOptions, track_stream};
use infer::progress::Progress;
use infer::spot::SpotStation;

use crate::align::{AlignTrainParams, TrainSummary, train_align_with};
use crate::{Result, TrainError};

/// Captures of each set that get an overlay picture.
pub const OVERLAY_CAPTURES: usize = 6;
/// Captures per stripe set of the default run.
pub const QUICK_COUNT: usize = 40;
/// Captures per stripe set of the `--full` run.
pub const FULL_COUNT: usize = 100;
/// Sensors (simulation seeds) of the alignment CNN's training set.
pub const ALIGN_SENSORS: u64 = 4;

/// How large each part of the demo is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct DemoPlan {
    /// Captures per bead, butt-joint and profile set.
    pub stripe_count: usize,
    /// Frames per narrow-butt stream (1600×1200 frames: the slowest to simulate).
    pub narrow_butt_frames: usize,
    /// Frames of the multi-pass stream (three lights per set).
    pub multipass_frames: usize,
    /// Nugget captures of the spot-weld training set.
    pub spot_train: usize,
    /// Nugget captures of each spot-weld test set.
    pub spot_test: usize,
    /// Butt-joint captures of the CNN's training set.
    pub align_train: usize,
    /// The CNN's largest number of epochs.
    pub align_epochs: usize,
    /// Board poses of the calibration set.
    pub target_poses: usize,
}

impl DemoPlan {
    /// The default run, scaled by `count` (captures per stripe set; 40 when
    /// not given, [`QUICK_COUNT`]): every part at a size that shows it working.
    pub fn quick(count: usize) -> Self {
        Self {
            stripe_count: count,
            narrow_butt_frames: count.div_ceil(4).clamp(4, 12),
            multipass_frames: 3 * (2 + count.div_ceil(20)),
            spot_train: (4 * count).max(28),
            spot_test: count.max(14),
            align_train: (count * 10).clamp(60, 400),
            align_epochs: 10,
            target_poses: 8,
        }
    }

    /// The large run, scaled by `count` ([`FULL_COUNT`] when not given).
    pub fn full(count: usize) -> Self {
        Self {
            stripe_count: count,
            narrow_butt_frames: (2 * count).clamp(4, 40),
            multipass_frames: 3 * (2 + count.div_ceil(10)),
            spot_train: (4 * count).max(28),
            spot_test: (2 * count).max(14),
            align_train: (count * 20).clamp(60, 2000),
            align_epochs: crate::align::DEFAULT_EPOCHS,
            target_poses: 20,
        }
    }
}

/// Where the demo wrote what people look at.
#[derive(Debug, Clone, Default)]
pub struct DemoOutputs {
    /// The HTML reports, with what each is of.
    pub reports: Vec<(String, PathBuf)>,
    /// The calibration file the camera part wrote.
    pub calibration: Option<PathBuf>,
    /// The directory of the overlay pictures (one folder per set).
    pub overlays: Option<PathBuf>,
}

fn sim(scene: Scene, count: usize, seed: u64, shift: u8, out: PathBuf) -> Result<PathBuf> {
    let req = SimRequest { scene, count, seed, shift, out: out.clone(), without: Default::default() };
    simulate(&req).map_err(|e| TrainError::Dataset { path: out.clone(), problem: format!("simulating: {e}") })?;
    Ok(out)
}

fn io(dir: &Path) -> impl Fn(std::io::Error) -> TrainError + '_ {
    move |source| TrainError::Io { path: dir.to_path_buf(), source }
}

/// Runs the demo in `root` with the ONNX Runtime library `ort_lib`,
/// printing each part's figures on `out` as it finishes.
pub fn run_demo(
    root: &Path,
    plan: &DemoPlan,
    seed: u64,
    ort_lib: &Path,
    out: &mut dyn Write,
    progress: &dyn Progress,
) -> Result<DemoOutputs> {
    let mut outputs = DemoOutputs::default();
    let e = io(root);
    for (name, report) in stripe_sets(root, plan, seed, out, progress)? {
        outputs.reports.push((format!("measurements against truth on {name}"), report));
    }
    narrow_butt(root, plan, seed, out)?;
    multipass(root, plan, seed, out)?;
    let spot = spot(root, plan, seed, out, progress)?;
    outputs.reports.push(("spot-weld ensemble".into(), spot));
    for (name, report) in align(root, plan, seed, ort_lib, out, progress)? {
        outputs.reports.push((format!("alignment CNN on {name}"), report));
    }
    outputs.calibration = Some(calibration(root, plan, seed, out)?);
    outputs.reports.push(("seam-tracking loop".into(), motion(root, plan, seed, out)?));
    outputs.overlays = Some(overlays(root, out)?);
    writeln!(out, "Measure one set yourself: weldsight measure bead {}", root.join("bead-shift0").display())
        .map_err(&e)?;
    Ok(outputs)
}

/// The bead, butt-joint and profile sets, measured and compared with their
/// truth; the robust method's report of each shift-0 set is written to
/// `measure-report-SET.html` in `root` (set name, report path).
fn stripe_sets(
    root: &Path,
    plan: &DemoPlan,
    seed: u64,
    out: &mut dyn Write,
    progress: &dyn Progress,
) -> Result<Vec<(String, PathBuf)>> {
    let e = io(root);
    let sets = [
        ("bead-shift0", Scene::Bead, 0u8),
        ("bead-shift1", Scene::Bead, 1),
        ("joint-shift0", Scene::ButtJoint, 0),
        ("joint-shift1", Scene::ButtJoint, 1),
        ("profile-shift0", Scene::Profile, 0),
        ("profile-shift1", Scene::Profile, 1),
    ];
    let mut reports = Vec::new();
    for (i, (name, scene, shift)) in sets.iter().enumerate() {
        let dir = sim(*scene, plan.stripe_count, seed + i as u64, *shift, root.join(name))?;
        writeln!(out, "== {name}: {} simulated captures in {}", plan.stripe_count, dir.display()).map_err(&e)?;
        let methods: &[EvalMethod] =
            if *scene == Scene::ButtJoint { &[EvalMethod::Robust] } else { &[EvalMethod::Robust, EvalMethod::Paper] };
        for &method in methods {
            let report = evaluate_dir_with(&dir, method, progress)?;
            write!(out, "{}", report.table()).map_err(&e)?;
            if *shift == 0 && method == EvalMethod::Robust {
                let html = root.join(format!("measure-report-{name}.html"));
                infer::report::measure::write(&report, &html)?;
                writeln!(out, "report written to {}", html.display()).map_err(&e)?;
                reports.push((name.to_string(), html));
            }
        }
        writeln!(out).map_err(&e)?;
    }
    Ok(reports)
}

fn narrow_butt(root: &Path, plan: &DemoPlan, seed: u64, out: &mut dyn Write) -> Result<()> {
    let e = io(root);
    for (k, shift) in [0u8, 1].into_iter().enumerate() {
        let name = format!("narrow-butt-shift{shift}");
        let frames = plan.narrow_butt_frames;
        let dir = sim(Scene::NarrowButt, frames, seed + 100 + k as u64, shift, root.join(&name))?;
        writeln!(out, "== {name}: {frames} simulated frames (USLS and cross laser) in {}", dir.display())
            .map_err(&e)?;
        for (label, robust) in [("robust", true), ("paper", false)] {
            let (_, acc) = stream_accuracy(&dir, &stream_options(robust))?;
            writeln!(out, "-- method {label}").map_err(&e)?;
            write!(out, "{}", acc.table()).map_err(&e)?;
        }
        writeln!(out).map_err(&e)?;
    }
    let nb = root.join("narrow-butt-shift0");
    writeln!(
        out,
        "Track a stream yourself: weldsight track narrow-butt {} --stage {}",
        nb.display(),
        nb.join(data::sim::narrow_butt::STAGE_FILE).display()
    )
    .map_err(&e)?;
    Ok(())
}

fn multipass(root: &Path, plan: &DemoPlan, seed: u64, out: &mut dyn Write) -> Result<()> {
    let e = io(root);
    let frames = plan.multipass_frames;
    let dir = sim(Scene::Multipass, frames, seed + 100, 0, root.join("multipass-shift0"))?;
    writeln!(out, "== multipass-shift0: {frames} simulated frames in {}", dir.display()).map_err(&e)?;
    for (name, method) in [("robust", MultipassMethod::Robust), ("paper", MultipassMethod::Paper)] {
        let params = MultipassParams { method, ..Default::default() };
        let records = infer::multipass::track_dir(&dir, None, params)?;
        writeln!(out, "multipass {name}: {}", BorderScore::of(&records)?.line()).map_err(&e)?;
    }
    writeln!(out).map_err(&e)?;
    Ok(())
}

/// The spot-weld part: a training set and test sets at shift 0 and 1,
/// trained, evaluated with the report (and the noise curves) at shift 0.
fn spot(root: &Path, plan: &DemoPlan, seed: u64, out: &mut dyn Write, progress: &dyn Progress) -> Result<PathBuf> {
    let e = io(root);
    let sets = [
        ("nugget-train", plan.spot_train, 0u8, seed),
        ("nugget-test-shift0", plan.spot_test, 0, seed + 1),
        ("nugget-test-shift1", plan.spot_test, 1, seed + 2),
    ];
    for (name, n, shift, s) in sets {
        let dir = sim(Scene::Nugget(NuggetCamera::Vga), n, s, shift, root.join(name))?;
        writeln!(out, "== {name}: {n} simulated nugget captures in {}", dir.display()).map_err(&e)?;
    }
    let model = root.join("spot-model.json");
    let train_dir = root.join("nugget-train");
    crate::spot::train_dir(&train_dir, &model, progress)?;
    writeln!(out, "trained the spot-weld ensemble: {}", model.display()).map_err(&e)?;
    let report = root.join("spot-report.html");
    let test0 = root.join("nugget-test-shift0");
    let r = crate::spot::evaluate_spot(&model, &test0, Some(&train_dir), Some(&report), seed, progress)?;
    write!(out, "{}", crate::spot::summary(&r)).map_err(&e)?;
    let test1 = root.join("nugget-test-shift1");
    let r1 = crate::spot::evaluate_spot(&model, &test1, None, None, seed, progress)?;
    write!(out, "{}", crate::spot::summary(&r1)).map_err(&e)?;
    writeln!(
        out,
        "  (shift 1 draws other cameras', ring lights' and coatings' looks that this shift-0 training set \
         lacks: train on a station's own captures, or on both shifts; docs/RESULTS.md)"
    )
    .map_err(&e)?;
    writeln!(out, "report: {}", report.display()).map_err(&e)?;
    Ok(report)
}

/// Overlays (the detections drawn on the captures, `--overlay`) of the
/// first [`OVERLAY_CAPTURES`] captures of each shift-0 set, one folder per
/// set under `root/overlays`; returns that directory.
fn overlays(root: &Path, out: &mut dyn Write) -> Result<PathBuf> {
    let e = io(root);
    let dir = root.join("overlays");
    let first = |set: &str| -> Result<Vec<PathBuf>> {
        let mut paths = data::capture::collect_captures(&[root.join(set)])?;
        paths.truncate(OVERLAY_CAPTURES);
        Ok(paths)
    };
    let mut failures = Vec::new();
    for (set, task) in [
        ("bead-shift0", StripeTask::Bead(BeadParams::default(), AcceptanceLimits::default())),
        ("joint-shift0", StripeTask::Joint(JointParams::default())),
    ] {
        let mut station = StripeStation::new(task, None).with_overlay(Some(&dir.join(set)));
        for p in first(set)? {
            station.measure(&p);
        }
        failures.extend(station.take_overlay_errors());
    }
    let model = infer::spot::load_model(&root.join("spot-model.json"))?;
    let mut spot =
        SpotStation::new(model, NuggetParams::default())?.with_overlay(Some(&dir.join("nugget-test-shift0")));
    for p in first("nugget-test-shift0")? {
        spot.classify(&p);
    }
    failures.extend(spot.take_overlay_errors());
    let nb = StreamOptions { overlay: Some(dir.join("narrow-butt-shift0")), ..stream_options(true) };
    failures.extend(track_stream(&root.join("narrow-butt-shift0"), &nb)?.1);
    let mp = dir.join("multipass-shift0");
    let params = MultipassParams::default();
    failures.extend(infer::multipass::track_dir_with(&root.join("multipass-shift0"), None, params, Some(&mp))?.1);
    if let Some(first) = failures.first() {
        let problem = format!("{} overlays not written; the first: {first}", failures.len());
        return Err(TrainError::Io { path: dir, source: std::io::Error::other(problem) });
    }
    writeln!(out, "== overlays (the detections drawn on the captures) in {}", dir.display()).map_err(&e)?;
    Ok(dir)
}

/// The lines `train align` prints after training.
pub fn train_lines(s: &TrainSummary, out_dir: &Path) -> String {
    let mut o = String::new();
    for (path, why) in &s.skipped {
        o.push_str(&format!("skipped {}: {why}\n", path.display()));
    }
    let best = s.metrics.epochs.iter().find(|e| e.epoch == s.metrics.best_epoch);
    o.push_str(&format!(
        "trained on {} captures (validation {}), {} skipped; {} epochs in {:.1} s (preprocessing {:.1} s); \
         best epoch {}: validation loss {:.4}, accuracy {:.2} %{}\n",
        s.metrics.train_samples,
        s.metrics.val_samples,
        s.skipped.len(),
        s.metrics.epochs.len(),
        s.train_seconds,
        s.load_seconds,
        s.metrics.best_epoch,
        best.map_or(f64::NAN, |e| e.val_loss),
        best.map_or(f64::NAN, |e| 100.0 * e.val_accuracy),
        if s.metrics.stopped_early { " (stopped early)" } else { "" }
    ));
    o.push_str(&format!("model written to {}\n", out_dir.display()));
    o
}

/// The CNN part: a training set from several simulated sensors (one per
/// seed, so that the model does not learn one calibration's look), trained,
/// exported, and evaluated on the demo's two joint sets (one report each).
fn align(
    root: &Path,
    plan: &DemoPlan,
    seed: u64,
    ort_lib: &Path,
    out: &mut dyn Write,
    progress: &dyn Progress,
) -> Result<Vec<(String, PathBuf)>> {
    let e = io(root);
    writeln!(out, "== alignment CNN (ONNX Runtime library {})", ort_lib.display()).map_err(&e)?;
    let train_dir = root.join("align-train");
    let mut manifest = String::from("path,label,split\n");
    for k in 0..ALIGN_SENSORS {
        let part = format!("sensor{k}");
        let n = plan.align_train / ALIGN_SENSORS as usize;
        let req = SimRequest {
            scene: Scene::ButtJoint,
            count: n,
            seed: seed + 100 + k,
            shift: 0,
            out: train_dir.join(&part),
            without: Default::default(),
        };
        let simulated = simulate(&req)
            .map_err(|err| TrainError::Dataset { path: req.out.clone(), problem: format!("simulating: {err}") })?;
        for c in &simulated.captures {
            let label = load_sidecar(c)?.and_then(|s| s.joint_truth()).map(|t| t.label).unwrap_or_default();
            let name = c.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
            manifest.push_str(&format!("{part}/{name},{label},train\n"));
        }
    }
    data::write_atomic(&train_dir.join("manifest.csv"), manifest.as_bytes())?;
    writeln!(
        out,
        "simulated {} training captures (shift 0, {ALIGN_SENSORS} sensors, seeds {}..{}) in {}",
        plan.align_train,
        seed + 100,
        seed + 99 + ALIGN_SENSORS,
        train_dir.display()
    )
    .map_err(&e)?;
    let model_dir = root.join("align-model");
    let p = AlignTrainParams { epochs: plan.align_epochs, seed, progress: true, ..AlignTrainParams::default() };
    let s = train_align_with(&train_dir, &model_dir, &p, progress)?;
    write!(out, "{}", train_lines(&s, &model_dir)).map_err(&e)?;
    let onnx = root.join("align.onnx");
    crate::align::export_onnx_file(&model_dir, &onnx)?;
    writeln!(out, "exported {}", onnx.display()).map_err(&e)?;
    let mut session = AlignSession::open(&onnx, ort_lib, 1)?;
    let mut reports = Vec::new();
    for name in ["joint-shift0", "joint-shift1"] {
        let report = root.join(format!("align-report-{name}.html"));
        let job = AlignEvalJob {
            model: onnx.clone(),
            data: root.join(name),
            calib: None,
            report: report.clone(),
            metrics: Some(model_dir.join(crate::align::METRICS_FILE)),
        };
        writeln!(out, "-- {name}").map_err(&e)?;
        let items = evaluate_align(&mut session, &job, progress)?;
        writeln!(out, "{}", AlignSummary::of(&items).line()).map_err(&e)?;
        writeln!(out, "report written to {}", report.display()).map_err(&e)?;
        reports.push((name.to_string(), report));
    }
    Ok(reports)
}

/// The calibration part: a simulated checkerboard set (640×480), the camera
/// calibrated from it and judged against the set's true calibration.
fn calibration(root: &Path, plan: &DemoPlan, seed: u64, out: &mut dyn Write) -> Result<PathBuf> {
    let e = io(root);
    let dir = root.join("target-shift0");
    let req = TargetRequest {
        count: plan.target_poses,
        seed: seed + 200,
        shift: 0,
        laser: false,
        cross: false,
        hand_eye: false,
        out: dir.clone(),
    };
    simulate_targets(&req)?;
    writeln!(out, "\n== target-shift0: {} simulated checkerboard poses in {}", plan.target_poses, dir.display())
        .map_err(&e)?;
    let cal = root.join("camera-calib.toml");
    let job = CameraJob {
        dir: dir.clone(),
        target: None,
        out: cal.clone(),
        flags: Default::default(),
        outlier_k: 4.0,
        truth: Some(dir.join(TRUTH_FILE)),
    };
    let r = calibrate_dir(&job)?;
    let judged = r.judged.as_ref().map_or(String::new(), |f| {
        format!("; error field against the truth: mean {:.4} px, max {:.4} px", f.mean, f.max)
    });
    writeln!(
        out,
        "camera calibrated from {} frames: rms {:.4} px{judged}; wrote {}",
        r.frames.len(),
        r.rms_px,
        cal.display()
    )
    .map_err(&e)?;
    writeln!(out, "Calibrate yourself: weldsight calibrate camera {} --out calib.toml", dir.display()).map_err(&e)?;
    Ok(cal)
}

/// The motion layer: a curved seam's profiles at recorded robot poses (with
/// pose noise) reconstructed in the base frame, the grinding path over it,
/// and the narrow-butt seam-tracking loop (step, straight and S-curved
/// seams) with its report; returns the report's path.
fn motion(root: &Path, plan: &DemoPlan, seed: u64, out: &mut dyn Write) -> Result<PathBuf> {
    let e = io(root);
    let dir = root.join("seam-shift0");
    let profiles = (5 * plan.stripe_count).clamp(60, 400);
    let req =
        SeamRequest { count: profiles, seed: seed + 300, shift: 0, curved: true, pose_noise: true, out: dir.clone() };
    let sum = simulate_seam(&req)?;
    writeln!(out, "\n== seam-shift0: {}", sum.line(&dir)).map_err(&e)?;
    let weld = root.join("seam-weld");
    let (rec, _) = reconstruct_weld(&ReconstructRequest::new(dir.clone(), None, dir.join("calib.toml"), weld.clone()))?;
    writeln!(out, "reconstructed: {}", rec.line()).map_err(&e)?;
    let path = root.join("grind-path.csv");
    let grind = GrindRequest {
        weld: weld.clone(),
        wheel_width: DEMO_WHEEL_WIDTH_MM,
        u_step: DEFAULT_U_STEP_MM,
        sample: DEFAULT_SAMPLE_MM,
        out: path,
    };
    let g = plan_grind(&grind)?;
    writeln!(out, "grinding path: {}", g.line()).map_err(&e)?;
    let tracking = root.join("tracking");
    writeln!(out, "\n== seam tracking (narrow-butt §5: step, straight and S-curved seams) in {}", tracking.display())
        .map_err(&e)?;
    let req = TrackingRequest { out: tracking.clone(), seed: seed + 301, args: TrackingArgs::default() };
    infer::motion::tracking::run(&req, infer::record::Format::Table, out)?;
    Ok(tracking.join("report.html"))
}

/// The grinding wheel's width of the demo's path (mm).
const DEMO_WHEEL_WIDTH_MM: f64 = 4.0;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_quick_plan_is_smaller_than_the_full_one_in_every_part() {
        for count in [3, 40, 100] {
            let (q, f) = (DemoPlan::quick(count), DemoPlan::full(count));
            assert_eq!(q.stripe_count, f.stripe_count);
            assert!(q.narrow_butt_frames <= f.narrow_butt_frames && q.narrow_butt_frames >= 4, "{q:?}");
            assert!(q.multipass_frames <= f.multipass_frames && q.multipass_frames % 3 == 0, "{q:?}");
            assert!(q.spot_train <= f.spot_train && q.spot_test <= f.spot_test, "{q:?}");
            assert!(q.align_train <= f.align_train && q.align_epochs < f.align_epochs, "{q:?}");
            // Every sensor of the CNN's set gets captures of both classes' worth.
            assert!(q.align_train / ALIGN_SENSORS as usize >= 15, "{q:?}");
        }
    }
}
