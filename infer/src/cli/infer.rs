//! `weldsight infer align|vessel|spot`: a learned model (the exported
//! alignment CNN on ONNX Runtime, or the spot-weld ensemble) run on
//! captures, one record per capture (or vessel).

use std::io::Write;
use std::path::PathBuf;

use clap::{Args, Subcommand};

use super::{CliError, at_least_one, emit, print_records};
use crate::align::{ALIGN_COLUMNS, AlignSession, find_ort_library};
use crate::output::expand_inputs;
use crate::progress::terminal::Bar;
use crate::record::Format;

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

impl OrtArgs {
    /// The model's session on the library found ([`find_ort_library`]), one thread.
    pub fn open(&self) -> crate::Result<AlignSession> {
        let lib = find_ort_library(self.ort_lib.as_deref())?;
        AlignSession::open(&self.model, &lib, 1)
    }
}

/// `weldsight infer …`.
#[derive(Debug, Subcommand)]
pub enum InferCommand {
    /// Classify butt-joint captures as aligned or misaligned.
    #[command(after_help = "Example:\n  weldsight infer align --model align.onnx joints --format json")]
    Align {
        /// The model and ONNX Runtime.
        #[command(flatten)]
        ort: OrtArgs,
        /// Captures per ONNX Runtime run (at least 1).
        #[arg(long, default_value_t = 64, value_parser = at_least_one)]
        batch: usize,
        /// Output format.
        #[arg(long, value_enum, default_value_t)]
        format: Format,
        /// Captures or directories of captures.
        #[arg(required = true)]
        inputs: Vec<PathBuf>,
    },
    /// Accept or reject vessels: the first misaligned frame rejects a vessel.
    #[command(after_help = "Example:\n  weldsight infer vessel --model align.onnx vessel-01 vessel-02")]
    Vessel {
        /// The model and ONNX Runtime.
        #[command(flatten)]
        ort: OrtArgs,
        /// Output format.
        #[arg(long, value_enum, default_value_t)]
        format: Format,
        /// One directory per vessel, or a manifest.csv with `path` and `vessel` columns.
        #[arg(required = true)]
        inputs: Vec<PathBuf>,
    },
    /// Failure mode of nugget captures.
    #[command(after_help = "Example:\n  weldsight infer spot --model spot.json nuggets/nugget_00003.png --format json")]
    Spot {
        /// Model file (from `train spot`).
        #[arg(long)]
        model: PathBuf,
        /// Output format.
        #[arg(long, value_enum, default_value_t)]
        format: Format,
        /// Directory to write one PNG per capture into (`<stem>.png`), the ellipses drawn on it.
        #[arg(long, value_name = "DIR")]
        overlay: Option<PathBuf>,
        /// Captures or directories of captures.
        #[arg(required = true)]
        inputs: Vec<PathBuf>,
    },
}

impl InferCommand {
    /// Runs the model and writes a record per capture (or vessel); true
    /// when one failed or an overlay could not be written (warned of on `err`).
    pub fn run(&self, out: &mut dyn Write, err: &mut dyn Write) -> Result<bool, CliError> {
        match self {
            Self::Align { ort, batch, format, inputs } => {
                let mut session = ort.open()?;
                let (mut paths, mut records) = (Vec::new(), Vec::new());
                for item in expand_inputs(inputs) {
                    match item {
                        Ok(p) => paths.push(p),
                        Err(r) => records.push(r),
                    }
                }
                let bar = Bar::new();
                let calib = ort.calib.as_deref();
                records.extend(crate::align::classify_with(&mut session, &paths, calib, *batch, &bar)?);
                drop(bar);
                print_records(out, err, &records, *format, ALIGN_COLUMNS)
            }
            Self::Vessel { ort, format, inputs } => {
                let mut session = ort.open()?;
                let records = crate::vessel::inspect_inputs(&mut session, inputs, ort.calib.as_deref(), &Bar::new())?;
                print_records(out, err, &records, *format, crate::vessel::VESSEL_COLUMNS)
            }
            Self::Spot { model, format, overlay, inputs } => {
                let m = crate::spot::load_model(model)?;
                let mut station = crate::spot::SpotStation::new(m, features::nugget::NuggetParams::default())?
                    .with_overlay(overlay.as_deref());
                emit(expand_inputs(inputs), *format, crate::spot::SPOT_COLUMNS, out, err, |p| {
                    let r = station.classify(p);
                    (r, station.take_overlay_errors())
                })
            }
        }
    }
}
