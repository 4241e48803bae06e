//! Dispatch: each command maps its arguments to a library call and prints
//! the result (JSON Lines or a table on stdout; errors of a table, progress
//! and notes on stderr); the input helper and the record writers are
//! [`infer::output`]'s.

use std::io::Write;
use std::path::Path;
use std::process::ExitCode;

#[cfg(feature = "training")]
use anyhow::Context;
use anyhow::Result;
use data::sim::{Scene, SimRequest, simulate};
use features::bead::{AcceptanceLimits, BeadMethod, BeadParams};
use features::butt_joint::JointParams;
use features::multipass::{MultipassMethod, MultipassParams};
use features::profile::{ProfileMethod, ProfileParams};
use infer::align::{ALIGN_COLUMNS, AlignSession, find_ort_library};
use infer::evaluate::align::{AlignEvalJob, AlignSummary, evaluate_align};
use infer::evaluate::measure::{EvalMethod, evaluate_dir_across};
use infer::measure::{PROFILE_COLUMNS, StripeStation, StripeTask, measure_profile};
use infer::narrow_butt::StreamOptions;
use infer::output::{Input, expand_inputs};
use infer::progress::terminal::Bar;
use infer::record::{Format, Record, write_records};
use serde::Serialize;
#[cfg(not(feature = "training"))]
use serde_json::Value;

use crate::cli::*;

/// Exit status when some capture failed.
pub const EXIT_FAILED: u8 = 1;
/// Exit status for bad usage.
pub const EXIT_USAGE: u8 = 2;

/// A command line whose values are unusable (exit status 2, like clap's own errors).
#[derive(Debug)]
pub struct UsageError(pub String);

impl std::fmt::Display for UsageError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for UsageError {}

fn usage(e: impl std::fmt::Display) -> anyhow::Error {
    anyhow::Error::new(UsageError(e.to_string()))
}

fn exit(failed: bool) -> ExitCode {
    if failed { ExitCode::from(EXIT_FAILED) } else { ExitCode::SUCCESS }
}

impl From<OutputFormat> for Format {
    fn from(f: OutputFormat) -> Self {
        match f {
            OutputFormat::Table => Format::Table,
            OutputFormat::Json => Format::Json,
        }
    }
}

/// Prints a summary: one JSON object, or its table text.
fn summary<T: Serialize>(format: OutputFormat, value: &T, table: impl FnOnce() -> String) -> Result<()> {
    let mut out = std::io::stdout().lock();
    match format {
        OutputFormat::Json => writeln!(out, "{}", serde_json::to_string(value)?)?,
        OutputFormat::Table => write!(out, "{}", table())?,
    }
    Ok(())
}

/// Runs a parsed command line and returns the exit status.
pub fn run(cli: Cli) -> Result<ExitCode> {
    match cli.command {
        Command::Simulate(a) => simulate_cmd(&a),
        Command::Measure(MeasureCommand::Bead { stripe, method, limits }) => {
            let method = if method == StripeMethod::Robust { BeadMethod::Robust } else { BeadMethod::Derivative };
            let l = AcceptanceLimits {
                height_mm: [limits.min_height, limits.max_height],
                width_mm: [limits.min_width, limits.max_width],
            };
            l.validate().map_err(usage)?;
            measure_stripes(StripeTask::Bead(BeadParams { method, ..BeadParams::default() }, l), &stripe)
        }
        Command::Measure(MeasureCommand::ButtJoint { stripe, threshold }) => {
            let params = JointParams { threshold_mm: threshold, ..JointParams::default() };
            params.validate().map_err(usage)?;
            measure_stripes(StripeTask::Joint(params), &stripe)
        }
        Command::Measure(MeasureCommand::Profile { format, method, ds, files }) => {
            let method = if method == Method::Robust { ProfileMethod::Robust } else { ProfileMethod::Paper };
            let params = ProfileParams { method, ds_mm: ds, ..ProfileParams::default() };
            params.validate().map_err(usage)?;
            emit(files.into_iter().map(Ok).collect(), format.into(), PROFILE_COLUMNS, |p| measure_profile(p, &params))
        }
        Command::Evaluate(EvaluateCommand::Measure { dir, method, format, report: html, seam }) => {
            let m = if method == StripeMethod::Robust { EvalMethod::Robust } else { EvalMethod::Paper };
            let report = evaluate_dir_across(&dir, m, seam.seam_axis, &Bar::new())?;
            if let Some(path) = &html {
                infer::report::measure::write(&report, path)?;
            }
            summary(format, &report, || report.table())?;
            Ok(exit(report.failed() > 0))
        }
        Command::Evaluate(EvaluateCommand::NarrowButt(a)) => {
            let bar = Bar::new();
            let (_, acc) = bar.spin("evaluate", || {
                infer::evaluate::narrow_butt::stream_accuracy(&a.stream.frames_dir, &stream_options(&a))
            })?;
            drop(bar);
            summary(a.stream.format, &acc, || acc.table())?;
            let bad = overlay_warnings(acc.overlay_errors.clone());
            Ok(exit(acc.failed > 0 || bad))
        }
        Command::Track(TrackCommand::NarrowButt(a)) => {
            let (records, bad) = Bar::new()
                .spin("track", || infer::narrow_butt::track_stream(&a.stream.frames_dir, &stream_options(&a)))?;
            let code = print_records(&records, a.stream.format.into(), infer::narrow_butt::COLUMNS)?;
            Ok(if overlay_warnings(bad) { exit(true) } else { code })
        }
        Command::Track(TrackCommand::Multipass(a)) => {
            let (records, bad) = track_multipass(&a)?;
            let code = print_records(&records, a.format.into(), infer::multipass::COLUMNS)?;
            Ok(if bad { exit(true) } else { code })
        }
        Command::Evaluate(EvaluateCommand::Multipass(a)) => {
            let (records, bad) = track_multipass(&a)?;
            let score = infer::evaluate::multipass::BorderScore::of(&records)?;
            summary(a.format, &score, || format!("multipass in {}: {}\n", a.frames_dir.display(), score.line()))?;
            Ok(exit(score.failed > 0 || bad))
        }
        Command::Evaluate(EvaluateCommand::Spot { model, data, train, report, seed, format }) => {
            let (r, text, failed) = evaluate_spot(&model, &data, train.as_deref(), report.as_deref(), seed)?;
            summary(format, &r, || text)?;
            Ok(exit(failed))
        }
        Command::Evaluate(EvaluateCommand::Align { ort, data, report, metrics, format }) => {
            let mut session = open_session(&ort)?;
            let job = AlignEvalJob { model: ort.model.clone(), data, calib: ort.calib.clone(), report, metrics };
            let items = evaluate_align(&mut session, &job, &Bar::new())?;
            let s = AlignSummary::of(&items);
            summary(format, &s, || format!("{}\nreport written to {}\n", s.line(), job.report.display()))?;
            Ok(exit(items.iter().any(|i| i.p_misaligned.is_none())))
        }
        #[cfg(feature = "training")]
        Command::Train(TrainCommand::Align(a)) => {
            let p = train::align::AlignTrainParams {
                epochs: a.epochs,
                batch: a.batch,
                lr: a.lr,
                seed: a.seed,
                patience: a.patience,
                calib: a.calib.clone(),
                source: match a.stripe {
                    Method::Robust => features::align_input::StripeSource::Robust,
                    Method::Paper => features::align_input::StripeSource::Paper,
                },
                ..Default::default()
            };
            p.validate().map_err(usage)?;
            let s = train::align::train_align_with(&a.data, &a.out, &p, &Bar::new())
                .with_context(|| format!("training on {}", a.data.display()))?;
            write!(std::io::stdout().lock(), "{}", train::demo::train_lines(&s, &a.out))?;
            Ok(exit(!s.skipped.is_empty()))
        }
        #[cfg(feature = "training")]
        Command::Train(TrainCommand::Spot { data, out }) => {
            let t = train::spot::train_dir(&data, &out, &Bar::new())?;
            write!(std::io::stdout().lock(), "{}", t.summary(&out))?;
            Ok(ExitCode::SUCCESS)
        }
        #[cfg(feature = "training")]
        Command::Export(ExportCommand::Align { model_dir, out }) => {
            train::align::export_onnx_file(&model_dir, &out)?;
            println!("exported {} to {}", model_dir.display(), out.display());
            Ok(ExitCode::SUCCESS)
        }
        Command::Infer(InferCommand::Align { ort, batch, format, inputs }) => {
            let mut session = open_session(&ort)?;
            let (mut paths, mut records) = (Vec::new(), Vec::new());
            for item in expand_inputs(&inputs) {
                match item {
                    Ok(p) => paths.push(p),
                    Err(r) => records.push(r),
                }
            }
            let bar = Bar::new();
            records.extend(infer::align::classify_with(&mut session, &paths, ort.calib.as_deref(), batch, &bar)?);
            drop(bar);
            print_records(&records, format.into(), ALIGN_COLUMNS)
        }
        Command::Infer(InferCommand::Vessel { ort, format, inputs }) => {
            let mut session = open_session(&ort)?;
            let records = infer::vessel::inspect_inputs(&mut session, &inputs, ort.calib.as_deref(), &Bar::new())?;
            print_records(&records, format.into(), infer::vessel::VESSEL_COLUMNS)
        }
        Command::Infer(InferCommand::Spot { model, format, overlay, inputs }) => {
            let m = infer::spot::load_model(&model)?;
            let mut station = infer::spot::SpotStation::new(m, features::nugget::NuggetParams::default())?
                .with_overlay(overlay.as_deref());
            let mut bad = false;
            let code = emit(expand_inputs(&inputs), format.into(), infer::spot::SPOT_COLUMNS, |p| {
                let r = station.classify(p);
                bad |= overlay_warnings(station.take_overlay_errors());
                r
            })?;
            Ok(if bad { exit(true) } else { code })
        }
        Command::Calibrate(CalibrateCommand::Camera(a)) => {
            let r = Bar::new().spin("calibrate", || infer::calibrate::calibrate_dir(&a.job))?;
            if let Some(path) = &a.report {
                infer::report::calibration::write_camera(&r, path)?;
            }
            match a.format {
                CameraFormat::Table => summary(OutputFormat::Table, &r.json(), || r.table())?,
                CameraFormat::Json => summary(OutputFormat::Json, &r.json(), || r.table())?,
                CameraFormat::Opencv => print!("{}", r.opencv_yaml()),
            }
            Ok(ExitCode::SUCCESS)
        }
        Command::Calibrate(CalibrateCommand::Laser(a)) => {
            let r = Bar::new().spin("calibrate laser", || infer::calibrate_laser::calibrate_laser_dir(&a.job))?;
            if let Some(path) = &a.report {
                infer::report::calibration::write_laser(&r, path)?;
            }
            summary(a.format, &r.json(), || r.table())?;
            Ok(ExitCode::SUCCESS)
        }
        Command::Calibrate(CalibrateCommand::HandEye(a)) => {
            let r =
                Bar::new().spin("calibrate hand-eye", || infer::calibrate_hand_eye::calibrate_hand_eye_dir(&a.job))?;
            if let Some(path) = &a.report {
                infer::report::calibration::write_hand_eye(&r, path)?;
            }
            summary(a.format, &r.json(), || r.table())?;
            Ok(ExitCode::SUCCESS)
        }
        Command::Robot(cmd) => {
            infer::motion::robot::run(&cmd, &mut std::io::stdout().lock(), &mut std::io::stderr().lock())?;
            Ok(ExitCode::SUCCESS)
        }
        Command::Reconstruct(ReconstructCommand::Weld(r)) => {
            let (report, _) =
                Bar::new().spin("reconstruct weld", || infer::motion::reconstruct::reconstruct_weld(&r))?;
            println!("{}", report.line());
            Ok(ExitCode::SUCCESS)
        }
        Command::Plan(PlanCommand::Grind(r)) => {
            let report = Bar::new().spin("plan grind", || infer::motion::grind::plan_grind(&r))?;
            println!("{}", report.line());
            Ok(ExitCode::SUCCESS)
        }
        Command::Station(a) => {
            station::service::serve(&a.config, a.db.as_deref())?;
            Ok(ExitCode::SUCCESS)
        }
        #[cfg(feature = "training")]
        Command::Demo(a) => demo(&a),
    }
}

fn simulate_cmd(a: &SimulateArgs) -> Result<ExitCode> {
    // Old captures beside new ones would not be in the new manifest.
    data::sim::ensure_empty(&a.out).map_err(usage)?;
    let bar = Bar::new();
    let scene = match a.kind {
        SimKind::Target => {
            let req = data::sim::target::TargetRequest {
                count: a.count,
                seed: a.seed,
                shift: a.shift,
                laser: a.laser,
                hand_eye: a.hand_eye,
                out: a.out.clone(),
            };
            let frames = if a.laser { 2 * a.count } else { a.count };
            let sum = bar.watch_dir("simulate", &a.out, frames, || data::sim::target::simulate_targets(&req))?;
            drop(bar);
            println!("{}", sum.line(&a.out));
            return Ok(ExitCode::SUCCESS);
        }
        SimKind::Sphere => {
            let req =
                data::sim::sphere::SphereRequest { count: a.count, seed: a.seed, shift: a.shift, out: a.out.clone() };
            let sum = bar.spin("simulate", || data::sim::sphere::simulate_sphere(&req))?;
            drop(bar);
            println!("{}", sum.line(&a.out));
            return Ok(ExitCode::SUCCESS);
        }
        SimKind::Seam => {
            let req = data::sim::seam::SeamRequest {
                count: a.count,
                seed: a.seed,
                shift: a.shift,
                curved: a.curved,
                pose_noise: a.pose_noise,
                out: a.out.clone(),
            };
            let sum = bar.spin("simulate", || data::sim::seam::simulate_seam(&req))?;
            drop(bar);
            println!("{}", sum.line(&a.out));
            return Ok(ExitCode::SUCCESS);
        }
        SimKind::Tracking => {
            drop(bar);
            let req =
                infer::motion::tracking::TrackingRequest { out: a.out.clone(), seed: a.seed, args: a.tracking.clone() };
            infer::motion::tracking::run(&req, infer::record::Format::Table, &mut std::io::stdout().lock())?;
            return Ok(ExitCode::SUCCESS);
        }
        SimKind::ButtJoint => Scene::ButtJoint,
        SimKind::Bead => Scene::Bead,
        SimKind::Profile => Scene::Profile,
        SimKind::NarrowButt => Scene::NarrowButt,
        SimKind::Multipass => Scene::Multipass,
        SimKind::Nugget => Scene::Nugget(match a.camera {
            NuggetCameraArg::Paper => data::sim::nugget::NuggetCamera::Paper,
            NuggetCameraArg::Vga => data::sim::nugget::NuggetCamera::Vga,
        }),
    };
    let count = a.frames.unwrap_or(if scene == Scene::Multipass { 30 } else { a.count });
    let req = SimRequest { scene, count, seed: a.seed, shift: a.shift, out: a.out.clone(), without: a.without };
    let sum = bar.watch_dir("simulate", &a.out, count, || simulate(&req))?;
    drop(bar);
    println!("wrote {} captures to {}", sum.captures.len(), a.out.display());
    Ok(ExitCode::SUCCESS)
}

fn stream_options(a: &NarrowButtArgs) -> StreamOptions {
    StreamOptions {
        calib: a.stream.calib.clone(),
        stage: a.stage.clone(),
        overlay: a.stream.overlay.clone(),
        ..infer::evaluate::narrow_butt::stream_options(a.stream.method == Method::Robust)
    }
}

/// The records, and whether an overlay could not be written (reported on standard error).
fn track_multipass(a: &StreamArgs) -> Result<(Vec<Record<infer::multipass::MultipassResult>>, bool)> {
    let method = if a.method == Method::Robust { MultipassMethod::Robust } else { MultipassMethod::Paper };
    let params = MultipassParams { method, ..Default::default() };
    let (dir, calib, overlay) = (&a.frames_dir, a.calib.as_deref(), a.overlay.as_deref());
    let (records, bad) = Bar::new().spin("track", || infer::multipass::track_dir_with(dir, calib, params, overlay))?;
    Ok((records, overlay_warnings(bad)))
}

/// Prints each overlay that could not be written as a warning on standard
/// error (its measurement stands in the output); true when there was one,
/// which makes the exit status 1.
fn overlay_warnings(errors: Vec<String>) -> bool {
    for e in &errors {
        eprintln!("warning: {e}");
    }
    !errors.is_empty()
}

fn open_session(a: &OrtArgs) -> Result<AlignSession> {
    let lib = find_ort_library(a.ort_lib.as_deref())?;
    Ok(AlignSession::open(&a.model, &lib, 1)?)
}

/// `evaluate spot`: the report, its summary lines, and whether a capture failed.
#[cfg(feature = "training")]
fn evaluate_spot(
    model: &Path,
    data: &Path,
    train: Option<&Path>,
    report: Option<&Path>,
    seed: u64,
) -> Result<(infer::report::spot::SpotReport, String, bool)> {
    let r = train::spot::evaluate_spot(model, data, train, report, seed, &Bar::new())?;
    let (s, failed) = (train::spot::summary(&r), r.captures.1 > 0);
    Ok((r, s, failed))
}

/// `evaluate spot` without the training stack: refused (its features and
/// comparisons live in `train`).
#[cfg(not(feature = "training"))]
fn evaluate_spot(_: &Path, _: &Path, _: Option<&Path>, _: Option<&Path>, _: u64) -> Result<(Value, String, bool)> {
    Err(usage("evaluate spot needs weldsight built with the `training` feature (cargo build --features training)"))
}

fn measure_stripes(task: StripeTask, a: &StripeArgs) -> Result<ExitCode> {
    let columns = task.columns();
    let mut station = StripeStation::new(task, a.calib.as_deref())
        .with_overlay(a.overlay.as_deref())
        .with_seam_axis(a.seam.seam_axis);
    // A bad --calib is one error, not one per capture.
    station.check_calibration()?;
    let mut bad = false;
    let code = emit(expand_inputs(&a.inputs), a.format.into(), columns, |p| {
        let r = station.measure(p);
        bad |= overlay_warnings(station.take_overlay_errors());
        r
    })?;
    Ok(if bad { exit(true) } else { code })
}

/// [`infer::output::emit`] on standard output and error, with a bar.
fn emit<T: Serialize>(
    items: Vec<Input<T>>,
    format: Format,
    columns: &[&str],
    one: impl FnMut(&Path) -> Record<T>,
) -> Result<ExitCode> {
    let bar = Bar::new();
    let failed = infer::output::emit(
        items,
        format,
        columns,
        &bar,
        &mut std::io::stdout().lock(),
        &mut std::io::stderr().lock(),
        one,
    )?;
    Ok(exit(failed))
}

fn print_records<T: Serialize>(records: &[Record<T>], format: Format, columns: &[&str]) -> Result<ExitCode> {
    let mut out = std::io::stdout().lock();
    write_records(&mut out, &mut std::io::stderr().lock(), records, format, columns)?;
    Ok(exit(!records.iter().all(Record::is_ok)))
}

#[cfg(feature = "training")]
fn demo(a: &DemoArgs) -> Result<ExitCode> {
    let plan = match (a.full, a.count) {
        (false, c) => train::demo::DemoPlan::quick(c.unwrap_or(train::demo::QUICK_COUNT)),
        (true, c) => train::demo::DemoPlan::full(c.unwrap_or(train::demo::FULL_COUNT)),
    };
    let lib = infer::ort_install::ensure_ort_library(&mut std::io::stdout().lock())?;
    let bar = Bar::new();
    let mut out = std::io::stdout().lock();
    let o = train::demo::run_demo(&a.out, &plan, a.seed, &lib, &mut out, &bar)?;
    drop(bar);
    writeln!(out, "\nReports (open them in a browser):")?;
    for (what, path) in &o.reports {
        writeln!(out, "  {what}: {}", path.display())?;
    }
    if let Some(c) = &o.calibration {
        writeln!(out, "Camera calibration: {}", c.display())?;
    }
    if let Some(d) = &o.overlays {
        writeln!(out, "Overlays (the detections drawn on captures, PNG): {}", d.display())?;
    }
    writeln!(out, "Every set, model and report is under {}", a.out.display())?;
    Ok(ExitCode::SUCCESS)
}
