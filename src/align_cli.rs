//! The alignment CNN's commands: `train align`, `export align`, `infer
//! align`, `infer vessel`, `evaluate align`, the ONNX Runtime set-up, and
//! the demo's part.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{Context, Result, bail};
use clap::{Args, Subcommand, ValueEnum};
use data::capture::{collect_captures, load_sidecar};
use data::dataset::{Dataset, SplitParams};
use features::align_input::StripeSource;
use features::butt_joint::JointParams;
use infer::align::{ALIGN_COLUMNS, AlignSession, ORT_LIB_FILE, ORT_VERSION, find_ort_library, ort_cache_dir};
use infer::measure::{StripeStation, StripeTask};
use infer::record::Record;
use infer::vessel::{VESSEL_COLUMNS, inspect_vessel, vessel_frames};
use train::align::{AlignTrainParams, class_index, read_metrics, train_align};
use train::report::{EvalItem, base64, render_report};

use crate::cli::{EXIT_FAILED, OutputFormat, usage};

/// Stripe extractor of the CNN input.
#[derive(Debug, Clone, Copy, ValueEnum, Default, PartialEq, Eq)]
pub enum StripeArg {
    /// weldsight's sub-pixel ridge centre.
    #[default]
    Robust,
    /// The paper's Bradley–Roth, biggest object, one pixel per column.
    Paper,
}

/// `weldsight train …`.
#[derive(Debug, Subcommand)]
pub enum TrainCommand {
    /// Train the alignment CNN on labelled butt-joint captures.
    Align(TrainAlignArgs),
}

/// Options of `train align`.
#[derive(Debug, Args)]
pub struct TrainAlignArgs {
    /// Dataset directory (manifest.csv or ImageFolder), labels `aligned` / `misaligned`.
    #[arg(long)]
    pub data: PathBuf,
    /// Model directory to write.
    #[arg(long)]
    pub out: PathBuf,
    /// Largest number of epochs.
    #[arg(long, default_value_t = train::align::DEFAULT_EPOCHS)]
    pub epochs: usize,
    /// Batch size.
    #[arg(long, default_value_t = train::align::DEFAULT_BATCH)]
    pub batch: usize,
    /// Adam learning rate.
    #[arg(long, default_value_t = train::align::DEFAULT_LR)]
    pub lr: f64,
    /// Seed of the split, shuffling, augmentation and initial weights.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Early-stopping patience (epochs without a better validation loss).
    #[arg(long, default_value_t = train::align::DEFAULT_PATIENCE)]
    pub patience: usize,
    /// Calibration overriding the sidecars.
    #[arg(long)]
    pub calib: Option<PathBuf>,
    /// Stripe extractor of the input.
    #[arg(long, value_enum, default_value_t)]
    pub stripe: StripeArg,
}

/// `weldsight export …`.
#[derive(Debug, Subcommand)]
pub enum ExportCommand {
    /// Export a trained alignment CNN to ONNX.
    Align {
        /// Model directory written by `train align`.
        model_dir: PathBuf,
        /// The ONNX file to write.
        #[arg(long)]
        out: PathBuf,
    },
}

/// Options shared by the ONNX Runtime commands.
#[derive(Debug, Args)]
pub struct OrtArgs {
    /// The ONNX model written by `export align`.
    #[arg(long)]
    pub model: PathBuf,
    /// ONNX Runtime library (libonnxruntime.so.1.31.1); else ORT_DYLIB_PATH, then the python3 package.
    #[arg(long)]
    pub ort_lib: Option<PathBuf>,
    /// Calibration overriding the sidecars.
    #[arg(long)]
    pub calib: Option<PathBuf>,
}

/// `weldsight infer …`.
#[derive(Debug, Subcommand)]
pub enum InferCommand {
    /// Classify butt-joint captures as aligned or misaligned.
    Align {
        #[command(flatten)]
        ort: OrtArgs,
        /// Captures per ONNX Runtime run.
        #[arg(long, default_value_t = 64)]
        batch: usize,
        /// Output format.
        #[arg(long, value_enum, default_value_t)]
        format: OutputFormat,
        /// Captures or directories of captures.
        #[arg(required = true)]
        inputs: Vec<PathBuf>,
    },
    /// Accept or reject vessels: the first misaligned frame rejects a vessel.
    Vessel {
        #[command(flatten)]
        ort: OrtArgs,
        /// Output format.
        #[arg(long, value_enum, default_value_t)]
        format: OutputFormat,
        /// One directory per vessel, or a manifest.csv with `path` and `vessel` columns.
        #[arg(required = true)]
        inputs: Vec<PathBuf>,
    },
}

/// Options of `evaluate align`.
#[derive(Debug, Args)]
pub struct EvaluateAlignArgs {
    #[command(flatten)]
    pub ort: OrtArgs,
    /// Directory of labelled captures (a dataset, or captures with sidecar truth).
    pub data: PathBuf,
    /// The HTML report to write.
    #[arg(long)]
    pub report: PathBuf,
    /// The training's metrics.json (default: beside the model, or in its model directory).
    #[arg(long)]
    pub metrics: Option<PathBuf>,
    /// Output format of the summary.
    #[arg(long, value_enum, default_value_t)]
    pub format: OutputFormat,
}

/// Runs `train align`.
pub fn train_cmd(cmd: &TrainCommand) -> Result<ExitCode> {
    let TrainCommand::Align(a) = cmd;
    let p = AlignTrainParams {
        epochs: a.epochs,
        batch: a.batch,
        lr: a.lr,
        seed: a.seed,
        patience: a.patience,
        calib: a.calib.clone(),
        source: match a.stripe {
            StripeArg::Robust => StripeSource::Robust,
            StripeArg::Paper => StripeSource::Paper,
        },
        ..AlignTrainParams::default()
    };
    p.validate().map_err(usage)?;
    train_and_report(&a.data, &a.out, &p)
}

fn train_and_report(data: &Path, out: &Path, p: &AlignTrainParams) -> Result<ExitCode> {
    let s = train_align(data, out, p).with_context(|| format!("training on {}", data.display()))?;
    let mut o = std::io::stdout().lock();
    for (path, why) in &s.skipped {
        writeln!(o, "skipped {}: {why}", path.display())?;
    }
    let best = s.metrics.epochs.iter().find(|e| e.epoch == s.metrics.best_epoch);
    writeln!(
        o,
        "trained on {} captures (validation {}), {} skipped; {} epochs in {:.1} s (preprocessing {:.1} s); \
         best epoch {}: validation loss {:.4}, accuracy {:.2} %{}",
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
    )?;
    writeln!(o, "model written to {}", out.display())?;
    Ok(if s.skipped.is_empty() { ExitCode::SUCCESS } else { ExitCode::from(EXIT_FAILED) })
}

/// Runs `export align`.
pub fn export_cmd(cmd: &ExportCommand) -> Result<ExitCode> {
    let ExportCommand::Align { model_dir, out } = cmd;
    export(model_dir, out)?;
    println!("exported {} to {}", model_dir.display(), out.display());
    Ok(ExitCode::SUCCESS)
}

fn export(model_dir: &Path, out: &Path) -> Result<()> {
    let device = burn::tensor::Device::flex();
    let (config, model, meta) = models::align_cnn::load_bundle(model_dir, &device)?;
    let bytes = models::align_cnn::export_onnx(&config, &model, &meta)?;
    if let Some(dir) = out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    data::write_atomic(out, &bytes)?;
    Ok(())
}

fn open_session(a: &OrtArgs) -> Result<AlignSession> {
    let lib = find_ort_library(a.ort_lib.as_deref())?;
    Ok(AlignSession::open(&a.model, &lib, 1)?)
}

/// Runs `infer align` / `infer vessel`.
pub fn infer_cmd(cmd: &InferCommand) -> Result<ExitCode> {
    match cmd {
        InferCommand::Align { ort, batch, format, inputs } => {
            if *batch == 0 {
                bail!(usage("--batch must be at least 1"));
            }
            let mut session = open_session(ort)?;
            let mut records = Vec::new();
            let mut paths = Vec::new();
            for item in crate::cli::expand_inputs(inputs) {
                match item {
                    Ok(p) => paths.push(p),
                    Err(r) => records.push(r),
                }
            }
            records.extend(infer::align::classify(&mut session, &paths, ort.calib.as_deref(), *batch)?);
            crate::cli::print_records(&records, (*format).into(), ALIGN_COLUMNS)
        }
        InferCommand::Vessel { ort, format, inputs } => {
            let mut session = open_session(ort)?;
            let mut records = Vec::new();
            for input in inputs {
                match vessel_frames(input) {
                    Ok(vessels) => {
                        for (id, frames) in vessels {
                            records.push(inspect_vessel(&mut session, &id, &frames, ort.calib.as_deref())?);
                        }
                    }
                    Err(e) => records.push(Record::failed(input.display().to_string(), e)),
                }
            }
            crate::cli::print_records(&records, (*format).into(), VESSEL_COLUMNS)
        }
    }
}

/// The labelled captures of a directory: a dataset's samples (every split),
/// else every capture with a butt-joint sidecar label.
fn labelled(dir: &Path) -> Result<Vec<(PathBuf, Option<usize>)>> {
    if let Ok(ds) = Dataset::open(dir, &SplitParams { val_fraction: 0.0, ..SplitParams::default() }) {
        return Ok(ds.samples.iter().map(|s| (s.path.clone(), class_index(&s.label))).collect());
    }
    let paths = collect_captures(&[dir.to_path_buf()])?;
    Ok(paths
        .into_iter()
        .map(|p| {
            let t = load_sidecar(&p).ok().flatten().and_then(|s| s.joint_truth()).and_then(|t| class_index(&t.label));
            (p, t)
        })
        .collect())
}

/// Evaluates a model on a directory and writes the report; returns the items.
pub fn evaluate_align(a: &EvaluateAlignArgs) -> Result<Vec<EvalItem>> {
    let mut session = open_session(&a.ort)?;
    let items = labelled(&a.data)?;
    let paths: Vec<PathBuf> = items.iter().map(|(p, _)| p.clone()).collect();
    let records = infer::align::classify(&mut session, &paths, a.ort.calib.as_deref(), 64)?;
    let mut station = StripeStation::new(StripeTask::Joint(JointParams::default()), a.ort.calib.as_deref());
    let mut out = Vec::with_capacity(items.len());
    for ((path, truth), rec) in items.iter().zip(&records) {
        let geo = station.measure(path);
        let geo = geo.value().and_then(|g| g.joint());
        let truth_mm = load_sidecar(path).ok().flatten().and_then(|s| s.joint_truth()).map(|t| t.misalignment_mm);
        let p = rec.value().map(|r| r.p_misaligned);
        let mut it = EvalItem {
            capture: path.display().to_string(),
            truth: *truth,
            misalignment_mm: truth_mm,
            p_misaligned: p,
            error: rec.error().map(str::to_string),
            geometric: geo.and_then(|g| class_index(g.label.as_str())),
            geometric_mm: geo.map(|g| g.misalignment_mm),
            image_uri: None,
        };
        let wrong = match (it.truth, p) {
            (Some(t), Some(p)) => t != train::report::cnn_class(p),
            _ => p.is_none(),
        };
        if wrong && let Ok(bytes) = std::fs::read(path) {
            let mime = if path.extension().is_some_and(|e| e.eq_ignore_ascii_case("png")) { "png" } else { "jpeg" };
            it.image_uri = Some(format!("data:image/{mime};base64,{}", base64(&bytes)));
        }
        out.push(it);
    }
    let metrics_path = a.metrics.clone().or_else(|| {
        let dir = a.ort.model.parent().unwrap_or(Path::new("."));
        [dir.join("metrics.json"), dir.join("model").join("metrics.json")].into_iter().find(|p| p.is_file())
    });
    let metrics = match &metrics_path {
        Some(p) => Some(read_metrics(p.parent().unwrap_or(Path::new(".")))?),
        None => None,
    };
    let meta = session.meta();
    let notes = vec![
        format!(
            "Model {} (weldsight {}, training data {}, input {}×{}, stripe {}). Data {}.",
            a.ort.model.display(),
            meta.weldsight_version,
            meta.data_hash,
            meta.rows,
            meta.cols,
            meta.stripe_source,
            a.data.display()
        ),
        "Positive class: misaligned (|misalignment| ≥ 1.0 mm). The geometric column is `measure butt-joint` on the same captures.".into(),
    ];
    let html = render_report("weldsight: alignment CNN evaluation", &out, metrics.as_ref(), &notes);
    data::write_atomic(&a.report, html.as_bytes())?;
    Ok(out)
}

/// Runs `evaluate align` and prints the summary.
pub fn evaluate_cmd(a: &EvaluateAlignArgs) -> Result<ExitCode> {
    let items = evaluate_align(a)?;
    match a.format {
        OutputFormat::Table => print_summary(&items, &a.report)?,
        OutputFormat::Json => {
            let s = summary(&items);
            writeln!(std::io::stdout().lock(), "{}", serde_json::to_string(&s)?)?;
        }
    }
    Ok(if items.iter().all(|i| i.p_misaligned.is_some()) { ExitCode::SUCCESS } else { ExitCode::from(EXIT_FAILED) })
}

/// The figures of an alignment evaluation (`--format json`).
#[derive(Debug, serde::Serialize)]
struct AlignSummary {
    captures: usize,
    cnn_failed: usize,
    cnn_accuracy: f64,
    cnn_precision: f64,
    cnn_recall: f64,
    band_mm: [f64; 2],
    band_captures: usize,
    cnn_band_accuracy: f64,
    geometric_accuracy: f64,
    geometric_band_accuracy: f64,
}

fn summary(items: &[EvalItem]) -> AlignSummary {
    use train::report::{BAND_MM, Confusion, band_accuracy, cnn_class};
    let cnn = Confusion::from_pairs(items.iter().filter_map(|it| Some((it.truth?, cnn_class(it.p_misaligned?)))));
    let geo = Confusion::from_pairs(items.iter().filter_map(|it| Some((it.truth?, it.geometric?))));
    let (bc, bg) = band_accuracy(items, BAND_MM);
    AlignSummary {
        captures: items.len(),
        cnn_failed: items.iter().filter(|i| i.p_misaligned.is_none()).count(),
        cnn_accuracy: cnn.accuracy(),
        cnn_precision: cnn.precision(),
        cnn_recall: cnn.recall(),
        band_mm: BAND_MM,
        band_captures: bc.total(),
        cnn_band_accuracy: bc.accuracy(),
        geometric_accuracy: geo.accuracy(),
        geometric_band_accuracy: bg.accuracy(),
    }
}

fn print_summary(items: &[EvalItem], report: &Path) -> Result<()> {
    let s = summary(items);
    let mut o = std::io::stdout().lock();
    writeln!(
        o,
        "captures {} (CNN failed {}): CNN accuracy {:.2} % (precision {:.2} %, recall {:.2} %), \
         in {}–{} mm {:.2} % of {}; geometric accuracy {:.2} %, in band {:.2} %",
        s.captures,
        s.cnn_failed,
        100.0 * s.cnn_accuracy,
        100.0 * s.cnn_precision,
        100.0 * s.cnn_recall,
        s.band_mm[0],
        s.band_mm[1],
        100.0 * s.cnn_band_accuracy,
        s.band_captures,
        100.0 * s.geometric_accuracy,
        100.0 * s.geometric_band_accuracy
    )?;
    writeln!(o, "report written to {}", report.display())?;
    Ok(())
}

/// Finds the ONNX Runtime library, or installs it: `python3 -m pip install
/// onnxruntime==1.31.1`, else `pip download` of the wheel into the cache
/// and unzipping the one library out of it. Says what it does.
pub fn ensure_ort_library() -> Result<PathBuf> {
    if let Ok(p) = find_ort_library(None) {
        return Ok(p);
    }
    let spec = format!("onnxruntime=={ORT_VERSION}");
    println!("ONNX Runtime {ORT_VERSION} not found; installing it: python3 -m pip install {spec}");
    let ok = std::process::Command::new("python3").args(["-m", "pip", "install", "--quiet", &spec]).status();
    if ok.is_ok_and(|s| s.success())
        && let Ok(p) = find_ort_library(None)
    {
        return Ok(p);
    }
    let cache = ort_cache_dir().context("no cache directory (HOME is not set)")?;
    std::fs::create_dir_all(&cache).with_context(|| format!("creating {}", cache.display()))?;
    println!("pip install failed; downloading the wheel into {} and unpacking {ORT_LIB_FILE}", cache.display());
    let status = std::process::Command::new("python3")
        .args(["-m", "pip", "download", "--quiet", &spec, "--no-deps", "--only-binary=:all:", "-d"])
        .arg(&cache)
        .status()
        .context("running python3 -m pip download")?;
    if !status.success() {
        bail!("could not download {spec} with pip; install it yourself or pass --ort-lib");
    }
    let script = format!(
        "import zipfile,glob,sys,os\nw=sorted(glob.glob(os.path.join(sys.argv[1],'onnxruntime-{ORT_VERSION}-*.whl')))[0]\n\
         z=zipfile.ZipFile(w)\nopen(os.path.join(sys.argv[1],'{ORT_LIB_FILE}'),'wb').write(z.read('onnxruntime/capi/{ORT_LIB_FILE}'))\n"
    );
    let status = std::process::Command::new("python3").args(["-c", &script]).arg(&cache).status()?;
    if !status.success() {
        bail!("could not unpack {ORT_LIB_FILE} from the wheel in {}", cache.display());
    }
    Ok(find_ort_library(None)?)
}

/// Sensors (simulation seeds) of the demo's training set.
const DEMO_SENSORS: u64 = 4;

/// The demo's part: simulate a training set, train, export, classify the
/// demo's held-out joint sets and write their reports. `count` scales it.
pub fn demo_align(out_dir: &Path, count: usize, seed: u64, joint_sets: &[PathBuf]) -> Result<()> {
    let mut o = std::io::stdout().lock();
    let lib = ensure_ort_library()?;
    writeln!(o, "== alignment CNN (ONNX Runtime library {})", lib.display())?;
    // Several simulated sensors (one per seed) so that the model does not
    // learn one calibration's look; one manifest over all of them.
    let n_train = (count * 20).clamp(60, 2000);
    let train_dir = out_dir.join("align-train");
    std::fs::create_dir_all(&train_dir).with_context(|| format!("creating {}", train_dir.display()))?;
    let mut manifest = String::from("path,label,split\n");
    for k in 0..DEMO_SENSORS {
        let part = format!("sensor{k}");
        let req = data::sim::SimRequest {
            scene: data::sim::Scene::ButtJoint,
            count: n_train / DEMO_SENSORS as usize,
            seed: seed + 100 + k,
            shift: 0,
            out: train_dir.join(&part),
            without: Default::default(),
        };
        let sim = data::sim::simulate(&req).with_context(|| format!("simulating {}", req.out.display()))?;
        for c in &sim.captures {
            let label = load_sidecar(c)?.and_then(|s| s.joint_truth()).map(|t| t.label).unwrap_or_default();
            let name = c.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
            manifest.push_str(&format!("{part}/{name},{label},train\n"));
        }
    }
    data::write_atomic(&train_dir.join("manifest.csv"), manifest.as_bytes())?;
    writeln!(
        o,
        "simulated {n_train} training captures (shift 0, {DEMO_SENSORS} sensors, seeds {}..{}) in {}",
        seed + 100,
        seed + 99 + DEMO_SENSORS,
        train_dir.display()
    )?;
    let model_dir = out_dir.join("align-model");
    let small = count < 100;
    let p = AlignTrainParams {
        epochs: if small { 4 } else { train::align::DEFAULT_EPOCHS },
        seed,
        progress: !small,
        ..AlignTrainParams::default()
    };
    drop(o);
    train_and_report(&train_dir, &model_dir, &p)?;
    let onnx = out_dir.join("align.onnx");
    export(&model_dir, &onnx)?;
    let mut o = std::io::stdout().lock();
    writeln!(o, "exported {}", onnx.display())?;
    drop(o);
    for set in joint_sets {
        let name = set.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
        let report = out_dir.join(format!("align-report-{name}.html"));
        let a = EvaluateAlignArgs {
            ort: OrtArgs { model: onnx.clone(), ort_lib: Some(lib.clone()), calib: None },
            data: set.clone(),
            report: report.clone(),
            metrics: Some(model_dir.join("metrics.json")),
            format: OutputFormat::Table,
        };
        println!("-- {name}");
        let items = evaluate_align(&a)?;
        print_summary(&items, &report)?;
    }
    Ok(())
}
