//! Argument parsing and dispatch.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{Context, Result};
use clap::{Args, Parser, Subcommand, ValueEnum};
use data::capture::collect_captures;
use data::sim::{Scene, SimRequest, simulate};
use features::bead::{AcceptanceLimits, BeadMethod, BeadParams};
use features::butt_joint::JointParams;
use features::profile::{ProfileMethod, ProfileParams};
use infer::evaluate::measure::{EvalMethod, evaluate_dir};
use infer::measure::{PROFILE_COLUMNS, StripeStation, StripeTask, measure_profile};
use infer::record::{Format, Record, write_json_line, write_records};
use serde::Serialize;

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

pub(crate) fn usage(e: impl std::fmt::Display) -> anyhow::Error {
    anyhow::Error::new(UsageError(e.to_string()))
}

/// Vision-based weld inspection: laser-stripe bead and joint measurement,
/// laser-profile segmentation, and a capture simulator with ground truth.
#[derive(Debug, Parser)]
#[command(name = "weldsight", version, about)]
pub struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Simulate labelled captures with ground truth.
    #[command(
        after_help = "Examples:\n  weldsight simulate bead --count 20 --seed 1 --out beads\n  weldsight simulate butt-joint --count 20 --seed 1 --shift 1 --out joints\n  weldsight simulate nugget --count 350 --seed 1 --camera vga --out nuggets"
    )]
    Simulate(SimulateArgs),
    /// Measure captures or profiles.
    #[command(subcommand)]
    Measure(MeasureCommand),
    /// Compare measurements with the truth in a directory.
    #[command(subcommand)]
    Evaluate(EvaluateCommand),
    /// Track seams over a stream of frames.
    #[command(subcommand)]
    Track(TrackCommand),
    /// Train a learned model.
    #[command(subcommand)]
    Train(TrainCommand),
    /// Export a trained model to ONNX.
    #[command(subcommand)]
    Export(crate::align_cli::ExportCommand),
    /// Run a learned model on captures.
    #[command(subcommand)]
    Infer(InferCommand),
    /// Calibrate from checkerboard captures (FORMATS.md §5).
    #[command(subcommand)]
    Calibrate(crate::calibrate::CalibrateCommand),
    /// Simulate, measure and evaluate end to end.
    #[command(after_help = "Examples:\n  weldsight demo\n  weldsight demo --count 3 --out /tmp/demo")]
    Demo(DemoArgs),
}

#[derive(Debug, Clone, Copy, ValueEnum, Default, PartialEq, Eq)]
enum MultipassMethodArg {
    /// weldsight's default: sub-pixel stripe and borders, gap-aware candidates.
    #[default]
    Robust,
    /// Zeng et al.'s steps as written.
    Paper,
}

#[derive(Debug, Subcommand)]
enum TrackCommand {
    /// Narrow-butt groove, workpiece plane and 3-D groove point from a strobed USLS / cross-laser stream.
    NarrowButt(crate::narrow_butt::NarrowButtArgs),
    /// Multi-pass bead borders from strobed L1 / L2 / L3 frames (one record per frame set).
    #[command(
        after_help = "Example:\n  weldsight simulate multipass --frames 30 --seed 1 --out mp\n  weldsight track multipass mp --format json"
    )]
    Multipass(MultipassArgs),
}

/// A multi-pass stream and how to run it (`track` and `evaluate`).
#[derive(Debug, Args)]
struct MultipassArgs {
    /// Calibration file (TOML or JSON) with the laser plane; optional when the frames' sidecars name one.
    #[arg(long)]
    calib: Option<PathBuf>,
    /// Output format.
    #[arg(long, value_enum, default_value_t)]
    format: OutputFormat,
    /// Method.
    #[arg(long, value_enum, default_value_t)]
    method: MultipassMethodArg,
    /// Directory of frames with sidecars (`light`, `sequence`; `truth` to evaluate).
    frames_dir: PathBuf,
}

impl MultipassArgs {
    fn track(&self) -> Result<Vec<Record<infer::multipass::MultipassResult>>> {
        let method = match self.method {
            MultipassMethodArg::Robust => features::multipass::MultipassMethod::Robust,
            MultipassMethodArg::Paper => features::multipass::MultipassMethod::Paper,
        };
        let params = features::multipass::MultipassParams { method, ..Default::default() };
        Ok(infer::multipass::track_dir(&self.frames_dir, self.calib.as_deref(), params)?)
    }
}

#[derive(Debug, Subcommand)]
enum TrainCommand {
    #[command(flatten)]
    Align(crate::align_cli::TrainCommand),
    /// The spot-weld failure-mode ensemble (fuzzy SVMs) on nugget captures.
    #[command(after_help = "Example:\n  weldsight train spot --data nuggets --out spot.json")]
    Spot {
        /// Dataset directory (captures with sidecars, or ImageFolder / manifest).
        #[arg(long)]
        data: PathBuf,
        /// Model file to write (JSON).
        #[arg(long)]
        out: PathBuf,
    },
}

#[derive(Debug, Subcommand)]
enum InferCommand {
    #[command(flatten)]
    Onnx(crate::align_cli::InferCommand),
    /// Failure mode of nugget captures.
    #[command(after_help = "Example:\n  weldsight infer spot --model spot.json nuggets/nugget_00003.png --format json")]
    Spot {
        /// Model file (from `train spot`).
        #[arg(long)]
        model: PathBuf,
        /// Output format.
        #[arg(long, value_enum, default_value_t)]
        format: OutputFormat,
        /// Captures or directories of captures.
        #[arg(required = true)]
        inputs: Vec<PathBuf>,
    },
}

#[derive(Debug, Clone, Copy, ValueEnum, Default)]
enum NuggetCameraArg {
    /// The paper's camera, 1292x964.
    #[default]
    Paper,
    /// 640x480.
    Vga,
}

#[derive(Debug, Clone, Copy, ValueEnum)]
enum SimKind {
    /// Laser stripe over a butt joint before welding.
    ButtJoint,
    /// Laser stripe over a finished bead (plus its profile CSV).
    Bead,
    /// Laser-profiler sections of welds between bevelled plates.
    Profile,
    /// A strobed narrow-butt stream (USLS and cross-laser frames alternating, 1600x1200).
    NarrowButt,
    /// Strobed L1 / L2 / L3 frames of a multi-pass weld (one stream; see --frames).
    Multipass,
    /// Resistance spot-weld nuggets in seven failure modes.
    Nugget,
    /// Checkerboard calibration-target captures with truth (truth-calib.toml).
    Target,
}

#[derive(Debug, Args)]
struct SimulateArgs {
    /// What to simulate.
    kind: SimKind,
    /// Number of captures.
    #[arg(long, default_value_t = 100)]
    count: usize,
    /// Seed of every random choice.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Output directory.
    #[arg(long)]
    out: PathBuf,
    /// Domain: 0 the paper's conditions, 1 harder (tilt, another camera, glare, spatter, JPEG).
    #[arg(long, default_value_t = 0, value_parser = clap::value_parser!(u8).range(0..=1))]
    shift: u8,
    /// Frames of a stream (narrow-butt, multipass); overrides --count.
    #[arg(long)]
    frames: Option<usize>,
    /// Camera of nugget captures.
    #[arg(long, value_enum, default_value_t)]
    camera: NuggetCameraArg,
    /// Nuisances to leave out of bead and butt-joint captures, comma-separated
    /// (speckle, texture, glare, spatter, jpeg, tilt, roll); the rest of each
    /// capture is the same as with every nuisance, so the two sets compare.
    #[arg(long, value_parser = data::sim::Nuisances::parse, default_value = "")]
    without: data::sim::Nuisances,
    /// Target sets: a laser frame per pose (the room dimmed, the stripe on the board).
    #[arg(long)]
    laser: bool,
    /// Target sets: the robot's pose (`robot_pose`) in each sidecar, for hand-eye calibration.
    #[arg(long)]
    hand_eye: bool,
}

#[derive(Debug, Clone, Copy, ValueEnum, Default)]
pub(crate) enum OutputFormat {
    /// Aligned columns.
    #[default]
    Table,
    /// JSON Lines.
    Json,
}

impl From<OutputFormat> for Format {
    fn from(f: OutputFormat) -> Self {
        match f {
            OutputFormat::Table => Format::Table,
            OutputFormat::Json => Format::Json,
        }
    }
}

#[derive(Debug, Clone, Copy, ValueEnum, Default, PartialEq, Eq)]
enum StripeMethod {
    /// weldsight's default: sub-pixel ridge stripe, robust base fits, hinge toes.
    #[default]
    Robust,
    /// The LPG paper's second-derivative method on the one-pixel stripe.
    Derivative,
}

#[derive(Debug, Clone, Copy, ValueEnum, Default, PartialEq, Eq)]
enum SegmentMethod {
    /// weldsight's default: the paper's walks refined by hinge fits.
    #[default]
    Robust,
    /// The grinding paper's least-squares segmentation as written.
    Paper,
}

#[derive(Debug, Args)]
struct StripeArgs {
    /// Calibration file (TOML or JSON); optional when the captures' sidecars name one.
    #[arg(long)]
    calib: Option<PathBuf>,
    /// Output format.
    #[arg(long, value_enum, default_value_t)]
    format: OutputFormat,
    /// Captures or directories of captures.
    #[arg(required = true)]
    inputs: Vec<PathBuf>,
}

#[derive(Debug, Args)]
struct LimitArgs {
    /// Lower height limit (mm): below it, reject.
    #[arg(long, default_value_t = features::bead::MIN_HEIGHT_MM)]
    min_height: f64,
    /// Upper height limit (mm): above it, warn.
    #[arg(long, default_value_t = features::bead::MAX_HEIGHT_MM)]
    max_height: f64,
    /// Lower width limit (mm): below it, reject.
    #[arg(long, default_value_t = features::bead::MIN_WIDTH_MM)]
    min_width: f64,
    /// Upper width limit (mm): above it, warn.
    #[arg(long, default_value_t = features::bead::MAX_WIDTH_MM)]
    max_width: f64,
}

impl LimitArgs {
    fn limits(&self) -> Result<AcceptanceLimits> {
        let l = AcceptanceLimits {
            height_mm: [self.min_height, self.max_height],
            width_mm: [self.min_width, self.max_width],
        };
        l.validate().map_err(usage)?;
        Ok(l)
    }
}

#[derive(Debug, Subcommand)]
enum MeasureCommand {
    /// Bead width and height, with the accept / warn / reject rules.
    #[command(
        after_help = "Examples:\n  weldsight measure bead beads\n  weldsight measure bead beads --format json --method derivative --min-width 6.5"
    )]
    Bead {
        #[command(flatten)]
        stripe: StripeArgs,
        /// Method.
        #[arg(long, value_enum, default_value_t)]
        method: StripeMethod,
        #[command(flatten)]
        limits: LimitArgs,
    },
    /// Butt-joint misalignment, gap and alignment label.
    #[command(after_help = "Example:\n  weldsight measure butt-joint joints --calib joints/calib.toml --threshold 1.0")]
    ButtJoint {
        #[command(flatten)]
        stripe: StripeArgs,
        /// Misalignment at or above which the joint is misaligned (mm).
        #[arg(long, default_value_t = features::butt_joint::MISALIGNMENT_THRESHOLD_MM)]
        threshold: f64,
    },
    /// Weld start, end, width and height of laser-profile CSVs (x_mm,z_mm).
    #[command(after_help = "Example:\n  weldsight measure profile profiles/profile_*.csv --method paper --ds 0.15")]
    Profile {
        /// Output format.
        #[arg(long, value_enum, default_value_t)]
        format: OutputFormat,
        /// Method.
        #[arg(long, value_enum, default_value_t)]
        method: SegmentMethod,
        /// The segmentation threshold d_s (mm).
        #[arg(long, default_value_t = features::profile::DEFAULT_DS_MM)]
        ds: f64,
        /// Profile CSV files.
        #[arg(required = true)]
        files: Vec<PathBuf>,
    },
}

#[derive(Debug, Subcommand)]
enum EvaluateCommand {
    /// Measure a simulated or labelled directory and compare with its truth.
    #[command(
        after_help = "Examples:\n  weldsight evaluate measure beads\n  weldsight evaluate measure profiles --method derivative --format json"
    )]
    Measure {
        /// The directory (captures with sidecars, profile CSVs with sidecars).
        dir: PathBuf,
        /// Method for stripes (the profile method follows: robust, or paper for derivative).
        #[arg(long, value_enum, default_value_t)]
        method: StripeMethod,
        /// Output format of the summary.
        #[arg(long, value_enum, default_value_t)]
        format: OutputFormat,
    },
    /// Track a simulated narrow-butt stream and compare with its truth.
    NarrowButt(crate::narrow_butt::NarrowButtArgs),
    /// Track a simulated multi-pass stream and compare its borders with the truth.
    #[command(
        after_help = "Example:\n  weldsight simulate multipass --frames 30 --seed 1 --out mp\n  weldsight evaluate multipass mp"
    )]
    Multipass(MultipassArgs),
    /// Classify a labelled directory of nuggets with a spot-weld model.
    #[command(
        after_help = "Example:\n  weldsight evaluate spot nuggets-test --model spot.json --train nuggets --report report.html"
    )]
    Spot {
        /// Model file (from `train spot`).
        #[arg(long)]
        model: PathBuf,
        /// The labelled directory.
        data: PathBuf,
        /// Training directory: adds the plain SVM and the noise curves.
        #[arg(long)]
        train: Option<PathBuf>,
        /// HTML report to write.
        #[arg(long)]
        report: Option<PathBuf>,
        /// Seed of the injected noise.
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Output format of the summary.
        #[arg(long, value_enum, default_value_t)]
        format: OutputFormat,
    },
    /// Evaluate the alignment CNN on labelled captures and write an HTML report.
    Align(crate::align_cli::EvaluateAlignArgs),
}

#[derive(Debug, Args)]
struct DemoArgs {
    /// Working directory of the demo.
    #[arg(long, default_value = "demo-out")]
    out: PathBuf,
    /// Captures per simulated set.
    #[arg(long, default_value_t = 100)]
    count: usize,
    /// Seed of the demo's data sets.
    #[arg(long, default_value_t = 2026)]
    seed: u64,
}

/// Runs a parsed command line and returns the exit status.
pub fn run(cli: Cli) -> Result<ExitCode> {
    match cli.command {
        Command::Simulate(a) => {
            let scene = match a.kind {
                SimKind::ButtJoint => Scene::ButtJoint,
                SimKind::Bead => Scene::Bead,
                SimKind::Profile => Scene::Profile,
                SimKind::NarrowButt => Scene::NarrowButt,
                SimKind::Multipass => Scene::Multipass,
                SimKind::Target if a.count == 0 => return Err(usage("--count must be at least 1")),
                SimKind::Target => {
                    return crate::calibrate::simulate_target(a.count, a.seed, a.shift, a.laser, a.hand_eye, &a.out);
                }
                SimKind::Nugget => Scene::Nugget(match a.camera {
                    NuggetCameraArg::Paper => data::sim::nugget::NuggetCamera::Paper,
                    NuggetCameraArg::Vga => data::sim::nugget::NuggetCamera::Vga,
                }),
            };
            let count = match a.frames {
                Some(frames) => frames,
                None if scene == Scene::Multipass => 30,
                None => a.count,
            };
            if count == 0 {
                return Err(usage("--count (or --frames) must be at least 1"));
            }
            // Old captures beside new ones would not be in the new manifest.
            if let Ok(mut entries) = std::fs::read_dir(&a.out)
                && entries.next().is_some()
            {
                return Err(usage(format!(
                    "{} is not empty; simulate into a new or empty directory, so that its manifest lists every capture in it",
                    a.out.display()
                )));
            }
            let req = SimRequest { scene, count, seed: a.seed, shift: a.shift, out: a.out.clone(), without: a.without };
            let summary = simulate(&req)?;
            println!("wrote {} captures to {}", summary.captures.len(), a.out.display());
            Ok(ExitCode::SUCCESS)
        }
        Command::Measure(MeasureCommand::Bead { stripe, method, limits }) => {
            let params = BeadParams { method: bead_method(method), ..BeadParams::default() };
            measure_stripes(StripeTask::Bead(params, limits.limits()?), &stripe)
        }
        Command::Measure(MeasureCommand::ButtJoint { stripe, threshold }) => {
            let params = JointParams { threshold_mm: threshold, ..JointParams::default() };
            params.validate().map_err(usage)?;
            measure_stripes(StripeTask::Joint(params), &stripe)
        }
        Command::Measure(MeasureCommand::Profile { format, method, ds, files }) => {
            let params = ProfileParams { method: profile_method(method), ds_mm: ds, ..ProfileParams::default() };
            params.validate().map_err(usage)?;
            let records: Vec<Record<_>> = files.iter().map(|f| measure_profile(f, &params)).collect();
            print_records(&records, format.into(), PROFILE_COLUMNS)
        }
        Command::Evaluate(EvaluateCommand::Measure { dir, method, format }) => {
            let m = match method {
                StripeMethod::Robust => EvalMethod::Robust,
                StripeMethod::Derivative => EvalMethod::Paper,
            };
            let report = evaluate_dir(&dir, m)?;
            let mut out = std::io::stdout().lock();
            match format {
                OutputFormat::Json => writeln!(out, "{}", serde_json::to_string(&report)?)?,
                OutputFormat::Table => write!(out, "{}", report.table())?,
            }
            Ok(if report.failed() > 0 { ExitCode::from(EXIT_FAILED) } else { ExitCode::SUCCESS })
        }
        Command::Evaluate(EvaluateCommand::NarrowButt(a)) => crate::narrow_butt::evaluate(&a),
        Command::Track(TrackCommand::NarrowButt(a)) => crate::narrow_butt::track(&a),
        Command::Track(TrackCommand::Multipass(a)) => {
            print_records(&a.track()?, a.format.into(), infer::multipass::COLUMNS)
        }
        Command::Evaluate(EvaluateCommand::Multipass(a)) => {
            let score = infer::evaluate::multipass::BorderScore::of(&a.track()?)?;
            let mut out = std::io::stdout().lock();
            match a.format {
                OutputFormat::Json => writeln!(out, "{}", serde_json::to_string(&score)?)?,
                OutputFormat::Table => writeln!(out, "multipass in {}: {}", a.frames_dir.display(), score.line())?,
            }
            Ok(if score.failed > 0 { ExitCode::from(EXIT_FAILED) } else { ExitCode::SUCCESS })
        }
        Command::Evaluate(EvaluateCommand::Spot { model, data, train, report, seed, format }) => {
            let r = crate::spot::evaluate_spot(&model, &data, train.as_deref(), report.as_deref(), seed)?;
            let mut out = std::io::stdout().lock();
            match format {
                OutputFormat::Json => writeln!(out, "{}", serde_json::to_string(&r)?)?,
                OutputFormat::Table => write!(out, "{}", crate::spot::summary(&r))?,
            }
            Ok(if r.captures.1 > 0 { ExitCode::from(EXIT_FAILED) } else { ExitCode::SUCCESS })
        }
        Command::Evaluate(EvaluateCommand::Align(a)) => crate::align_cli::evaluate_cmd(&a),
        Command::Train(TrainCommand::Align(c)) => crate::align_cli::train_cmd(&c),
        Command::Export(c) => crate::align_cli::export_cmd(&c),
        Command::Infer(InferCommand::Onnx(c)) => crate::align_cli::infer_cmd(&c),
        Command::Train(TrainCommand::Spot { data, out }) => crate::spot::train_spot(&data, &out, false),
        Command::Infer(InferCommand::Spot { model, format, inputs }) => {
            crate::spot::infer_spot(&model, &inputs, format.into())
        }
        Command::Calibrate(c) => crate::calibrate::run(&c),
        Command::Demo(a) => demo(&a),
    }
}

fn bead_method(m: StripeMethod) -> BeadMethod {
    match m {
        StripeMethod::Robust => BeadMethod::Robust,
        StripeMethod::Derivative => BeadMethod::Derivative,
    }
}

fn profile_method(m: SegmentMethod) -> ProfileMethod {
    match m {
        SegmentMethod::Robust => ProfileMethod::Robust,
        SegmentMethod::Paper => ProfileMethod::Paper,
    }
}

fn measure_stripes(task: StripeTask, a: &StripeArgs) -> Result<ExitCode> {
    let columns = task.columns();
    let mut station = StripeStation::new(task, a.calib.as_deref());
    // A bad --calib is one error, not one per capture.
    station.check_calibration()?;
    let items = expand_inputs(&a.inputs);
    emit(items, a.format.into(), columns, |p| station.measure(p))
}

/// Files and directories to captures: a directory expands to its images; a
/// path that cannot be read becomes an error line like any bad capture.
pub(crate) fn expand_inputs<T>(inputs: &[PathBuf]) -> Vec<std::result::Result<PathBuf, Record<T>>> {
    let mut items = Vec::new();
    for input in inputs {
        if input.is_dir() {
            match collect_captures(std::slice::from_ref(input)) {
                Ok(paths) => items.extend(paths.into_iter().map(Ok)),
                Err(e) => items.push(Err(Record::failed(input.display().to_string(), e))),
            }
        } else {
            items.push(Ok(input.clone()));
        }
    }
    items
}

/// Runs `one` on each capture and prints the records: JSON Lines as they
/// come (a station reads them live), a table at the end; errors of the
/// table go to standard error. Exit 1 when any capture failed.
pub(crate) fn emit<T: Serialize>(
    items: Vec<std::result::Result<PathBuf, Record<T>>>,
    format: Format,
    columns: &[&str],
    mut one: impl FnMut(&Path) -> Record<T>,
) -> Result<ExitCode> {
    let mut out = std::io::stdout().lock();
    let mut failed = false;
    let mut table = Vec::new();
    for item in items {
        let r = match item {
            Ok(p) => one(&p),
            Err(r) => r,
        };
        failed |= !r.is_ok();
        if format == Format::Json {
            write_json_line(&mut out, &r)?;
        } else {
            table.push(r);
        }
    }
    if format == Format::Table {
        write_records(&mut out, &mut std::io::stderr().lock(), &table, format, columns)?;
    }
    Ok(if failed { ExitCode::from(EXIT_FAILED) } else { ExitCode::SUCCESS })
}

pub(crate) fn print_records<T: Serialize>(records: &[Record<T>], format: Format, columns: &[&str]) -> Result<ExitCode> {
    let mut out = std::io::stdout().lock();
    write_records(&mut out, &mut std::io::stderr().lock(), records, format, columns)?;
    Ok(if records.iter().all(Record::is_ok) { ExitCode::SUCCESS } else { ExitCode::from(EXIT_FAILED) })
}

fn demo(a: &DemoArgs) -> Result<ExitCode> {
    if a.count == 0 {
        return Err(usage("--count must be at least 1"));
    }
    let sets = [
        ("bead-shift0", Scene::Bead, 0u8),
        ("bead-shift1", Scene::Bead, 1),
        ("joint-shift0", Scene::ButtJoint, 0),
        ("joint-shift1", Scene::ButtJoint, 1),
        ("profile-shift0", Scene::Profile, 0),
        ("profile-shift1", Scene::Profile, 1),
    ];
    let mut out = std::io::stdout().lock();
    for (i, (name, scene, shift)) in sets.iter().enumerate() {
        let dir = a.out.join(name);
        let req = SimRequest {
            scene: *scene,
            count: a.count,
            seed: a.seed + i as u64,
            shift: *shift,
            out: dir.clone(),
            without: Default::default(),
        };
        simulate(&req).with_context(|| format!("simulating {}", dir.display()))?;
        writeln!(out, "== {name}: {} simulated captures in {}", a.count, dir.display())?;
        let methods: &[EvalMethod] =
            if *scene == Scene::ButtJoint { &[EvalMethod::Robust] } else { &[EvalMethod::Robust, EvalMethod::Paper] };
        for &method in methods {
            let report = evaluate_dir(&dir, method)?;
            write!(out, "{}", report.table())?;
        }
        writeln!(out)?;
    }
    crate::narrow_butt::demo(&a.out, a.count, a.seed, &mut out)?;
    // Multi-pass stream: a few frame sets, more with --count.
    let frames = 3 * (2 + a.count.div_ceil(10));
    let dir = a.out.join("multipass-shift0");
    let req = SimRequest {
        scene: Scene::Multipass,
        count: frames,
        seed: a.seed + 100,
        shift: 0,
        out: dir.clone(),
        without: Default::default(),
    };
    simulate(&req).with_context(|| format!("simulating {}", dir.display()))?;
    writeln!(out, "== multipass-shift0: {frames} simulated frames in {}", dir.display())?;
    for (name, method) in [
        ("robust", features::multipass::MultipassMethod::Robust),
        ("paper", features::multipass::MultipassMethod::Paper),
    ] {
        let params = features::multipass::MultipassParams { method, ..Default::default() };
        let records = infer::multipass::track_dir(&dir, None, params)?;
        writeln!(out, "multipass {name}: {}", infer::evaluate::multipass::BorderScore::of(&records)?.line())?;
    }
    writeln!(out)?;
    crate::spot::demo_spot(&a.out, a.count, a.seed, &mut out)?;
    drop(out);
    let joints = [a.out.join("joint-shift0"), a.out.join("joint-shift1")];
    crate::align_cli::demo_align(&a.out, a.count, a.seed, &joints)?;
    let mut out = std::io::stdout().lock();
    writeln!(out, "Measure one set yourself: weldsight measure bead {}", display(&a.out.join("bead-shift0")))?;
    Ok(ExitCode::SUCCESS)
}

fn display(p: &Path) -> String {
    p.display().to_string()
}
