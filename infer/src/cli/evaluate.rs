//! `weldsight evaluate measure|narrow-butt|multipass|align`: a labelled
//! directory measured, tracked or classified and compared with its truth,
//! the summary printed (a table or one JSON object); `evaluate
//! calibration`: a camera calibration judged against the true camera. `evaluate spot` needs
//! the training stack's features and comparisons: its arguments are here,
//! its run is the `train` crate's.

use std::io::Write;
use std::path::PathBuf;

use clap::{Args, Subcommand};

use super::infer::OrtArgs;
use super::track::{NarrowButtArgs, StreamArgs};
use super::{CliError, SeamAxisArg, StripeMethod, overlay_warnings, summary};
use crate::evaluate::align::{AlignEvalJob, AlignSummary, evaluate_align};
use crate::narrow_butt::StreamOptions;
use crate::progress::terminal::Bar;
use crate::record::Format;

/// What `evaluate spot` says when weldsight was built without the training stack.
pub const SPOT_NEEDS_TRAINING: &str =
    "evaluate spot needs weldsight built with the `training` feature (cargo build --features training)";

/// `weldsight evaluate …`.
#[derive(Debug, Subcommand)]
pub enum EvaluateCommand {
    /// Measure a simulated or labelled directory and compare with its truth.
    #[command(
        after_help = "Examples:\n  weldsight evaluate measure beads\n  weldsight evaluate measure beads --report beads.html\n  weldsight evaluate measure profiles --method derivative --format json"
    )]
    Measure {
        /// The directory (captures with sidecars, profile CSVs with sidecars).
        dir: PathBuf,
        /// Method for stripes (the profile method follows: robust, or paper for derivative).
        #[arg(long, value_enum, default_value_t)]
        method: StripeMethod,
        /// Output format of the summary.
        #[arg(long, value_enum, default_value_t)]
        format: Format,
        /// HTML report to write: per quantity, a histogram of the error and the error against the truth.
        #[arg(long)]
        report: Option<PathBuf>,
        /// The weld's axis, when known.
        #[command(flatten)]
        seam: SeamAxisArg,
    },
    /// Track a simulated narrow-butt stream and compare with its truth.
    #[command(
        after_help = "Example:\n  weldsight simulate narrow-butt --frames 10 --seed 1 --out nb\n  weldsight evaluate narrow-butt nb"
    )]
    NarrowButt(NarrowButtArgs),
    /// Track a simulated multi-pass stream and compare its borders with the truth.
    #[command(
        after_help = "Example:\n  weldsight simulate multipass --frames 30 --seed 1 --out mp\n  weldsight evaluate multipass mp"
    )]
    Multipass(StreamArgs),
    /// Classify a labelled directory of nuggets with a spot-weld model.
    #[command(
        after_help = "Example:\n  weldsight evaluate spot nuggets-test --model spot.json --train nuggets --report report.html"
    )]
    Spot(SpotArgs),
    /// Evaluate the alignment CNN on labelled captures and write an HTML report.
    #[command(after_help = "Example:\n  weldsight evaluate align joints --model align.onnx --report align-report.html")]
    Align {
        /// The model and ONNX Runtime.
        #[command(flatten)]
        ort: OrtArgs,
        /// Directory of labelled captures (a dataset, or captures with sidecar truth).
        data: PathBuf,
        /// The HTML report to write.
        #[arg(long)]
        report: PathBuf,
        /// The training's metrics.json (default: beside the model, or in its model directory).
        #[arg(long)]
        metrics: Option<PathBuf>,
        /// Output format of the summary.
        #[arg(long, value_enum, default_value_t)]
        format: Format,
    },
    /// Judge a camera calibration (weldsight's, OpenCV's or another tool's) against the true camera.
    #[command(
        after_help = "The error field of FORMATS.md §5: the pixel distance between where the two cameras put the same ray,\nover a 16 px grid of the image, after the small rotation of the camera frame that best aligns them.\n\nExample:\n  weldsight simulate target --count 20 --seed 7 --out t7\n  weldsight evaluate calibration opencv.yml --truth t7/truth-calib.toml"
    )]
    Calibration {
        /// The calibration to judge (TOML, or an OpenCV FileStorage .yml/.yaml/.xml/.json).
        calib: PathBuf,
        /// The true calibration (a simulated set's truth-calib.toml).
        #[arg(long)]
        truth: PathBuf,
        /// Output format of the summary.
        #[arg(long, value_enum, default_value_t)]
        format: Format,
    },
}

/// The error field of a calibration against the truth (`evaluate calibration`).
#[derive(Debug, serde::Serialize)]
pub struct CalibrationJudgement {
    /// The calibration judged.
    pub calib: String,
    /// Mean of the error field (px).
    pub mean_px: f64,
    /// Largest error of the field (px).
    pub max_px: f64,
    /// RMS of the field (px).
    pub rms_px: f64,
}

/// `weldsight evaluate spot`'s arguments.
#[derive(Debug, Args)]
pub struct SpotArgs {
    /// Model file (from `train spot`).
    #[arg(long)]
    pub model: PathBuf,
    /// The labelled directory.
    pub data: PathBuf,
    /// Training directory: adds the plain SVM and the noise curves (needs the `training` feature).
    #[arg(long)]
    pub train: Option<PathBuf>,
    /// HTML report to write.
    #[arg(long)]
    pub report: Option<PathBuf>,
    /// Seed of the injected noise.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Output format of the summary.
    #[arg(long, value_enum, default_value_t)]
    pub format: Format,
}

impl EvaluateCommand {
    /// Evaluates and writes the summary to `out` (and a report where asked);
    /// true when a capture or frame failed, or an overlay could not be
    /// written (warned of on `err`). `evaluate spot` is a usage error here
    /// ([`SPOT_NEEDS_TRAINING`]): the `train` crate runs it.
    pub fn run(&self, out: &mut dyn Write, err: &mut dyn Write) -> Result<bool, CliError> {
        match self {
            Self::Measure { dir, method, format, report: html, seam } => {
                let report =
                    crate::evaluate::measure::evaluate_dir_across(dir, (*method).into(), seam.seam_axis, &Bar::new())?;
                if let Some(path) = html {
                    crate::report::measure::write(&report, path)?;
                }
                summary(out, *format, &report, || report.table())?;
                Ok(report.failed() > 0)
            }
            Self::NarrowButt(a) => {
                let opts = StreamOptions::from(a);
                let bar = Bar::new();
                let (_, acc) = bar
                    .spin("evaluate", || crate::evaluate::narrow_butt::stream_accuracy(&a.stream.frames_dir, &opts))?;
                drop(bar);
                summary(out, a.stream.format, &acc, || acc.table())?;
                Ok(overlay_warnings(err, &acc.overlay_errors)? | (acc.failed > 0))
            }
            Self::Multipass(a) => {
                let (records, bad) = a.track_multipass(err)?;
                let score = crate::evaluate::multipass::BorderScore::of(&records)?;
                let line = || format!("multipass in {}: {}\n", a.frames_dir.display(), score.line());
                summary(out, a.format, &score, line)?;
                Ok(score.failed > 0 || bad)
            }
            Self::Spot(_) => Err(CliError::usage(SPOT_NEEDS_TRAINING)),
            Self::Calibration { calib, truth, format } => {
                let est = data::calib::load_calibration(calib)?;
                let tru = data::calib::load_calibration(truth)?;
                let against = || format!("{} against {}", calib.display(), truth.display());
                let f = features::calib::error_field::error_field(&est.camera, &tru.camera)
                    .map_err(|e| crate::InferError::Calibration(format!("{}: {e}", against())))?;
                let j = CalibrationJudgement {
                    calib: calib.display().to_string(),
                    mean_px: f.mean,
                    max_px: f.max,
                    rms_px: f.rms,
                };
                summary(out, *format, &j, || {
                    format!(
                        "{}: error field mean {:.4} px, max {:.4} px, rms {:.4} px\n",
                        j.calib, j.mean_px, j.max_px, j.rms_px
                    )
                })?;
                Ok(false)
            }
            Self::Align { ort, data, report, metrics, format } => {
                let mut session = ort.open()?;
                let job = AlignEvalJob {
                    model: ort.model.clone(),
                    data: data.clone(),
                    calib: ort.calib.clone(),
                    report: report.clone(),
                    metrics: metrics.clone(),
                };
                let items = evaluate_align(&mut session, &job, &Bar::new())?;
                let s = AlignSummary::of(&items);
                summary(out, *format, &s, || format!("{}\nreport written to {}\n", s.line(), job.report.display()))?;
                Ok(items.iter().any(|i| i.p_misaligned.is_none()))
            }
        }
    }
}
