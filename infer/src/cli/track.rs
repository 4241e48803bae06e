//! `weldsight track narrow-butt|multipass`: a directory of strobed frames
//! and how to run it (the same arguments as `evaluate narrow-butt|multipass`),
//! tracked by [`crate::narrow_butt`] or [`crate::multipass`] and printed
//! one record per frame (set).

use std::io::Write;
use std::path::PathBuf;

use clap::{Args, Subcommand};
use features::multipass::MultipassParams;

use super::{CliError, Method, overlay_warnings, print_records};
use crate::multipass::MultipassResult;
use crate::narrow_butt::StreamOptions;
use crate::progress::terminal::Bar;
use crate::record::{Format, Record};

/// `weldsight track …`.
#[derive(Debug, Subcommand)]
pub enum TrackCommand {
    /// Narrow-butt groove, workpiece plane and 3-D groove point from a strobed USLS / cross-laser stream.
    #[command(
        after_help = "Example:\n  weldsight simulate narrow-butt --frames 10 --seed 1 --out nb\n  weldsight track narrow-butt nb --stage nb/stage.csv"
    )]
    NarrowButt(NarrowButtArgs),
    /// Multi-pass bead borders from strobed L1 / L2 / L3 frames (one record per frame set).
    #[command(
        after_help = "Example:\n  weldsight simulate multipass --frames 30 --seed 1 --out mp\n  weldsight track multipass mp --format json"
    )]
    Multipass(StreamArgs),
}

/// A stream of frames and how to run it (`track` and `evaluate`).
#[derive(Debug, Args)]
pub struct StreamArgs {
    /// Calibration file (TOML or JSON) with the laser plane(s); optional when the frames' sidecars name one.
    #[arg(long)]
    pub calib: Option<PathBuf>,
    /// Output format.
    #[arg(long, value_enum, default_value_t)]
    pub format: Format,
    /// Method: robust (weldsight's default) or paper (the paper's chain as written).
    #[arg(long, value_enum, default_value_t)]
    pub method: Method,
    /// Directory to write one PNG per frame (set) into (`<stem>.png`), the detections drawn on it.
    #[arg(long, value_name = "DIR")]
    pub overlay: Option<PathBuf>,
    /// Directory of frames with sidecars (`light`, `sequence`; `truth` to evaluate).
    pub frames_dir: PathBuf,
}

/// A narrow-butt stream: a [`StreamArgs`] and the stage displacements.
#[derive(Debug, Args)]
pub struct NarrowButtArgs {
    /// The frames and how to run them.
    #[command(flatten)]
    pub stream: StreamArgs,
    /// Stage displacements, CSV `sequence,lx_mm,ly_mm`, for the 3-D groove path (Eq. 23).
    #[arg(long)]
    pub stage: Option<PathBuf>,
}

impl From<&NarrowButtArgs> for StreamOptions {
    fn from(a: &NarrowButtArgs) -> Self {
        Self {
            calib: a.stream.calib.clone(),
            stage: a.stage.clone(),
            overlay: a.stream.overlay.clone(),
            ..crate::evaluate::narrow_butt::stream_options(a.stream.method == Method::Robust)
        }
    }
}

impl TrackCommand {
    /// Tracks the stream and writes a record per frame (set); true when one
    /// failed or an overlay could not be written (warned of on `err`).
    pub fn run(&self, out: &mut dyn Write, err: &mut dyn Write) -> Result<bool, CliError> {
        match self {
            Self::NarrowButt(a) => {
                let opts = StreamOptions::from(a);
                let (records, bad) =
                    Bar::new().spin("track", || crate::narrow_butt::track_stream(&a.stream.frames_dir, &opts))?;
                let failed = print_records(out, err, &records, a.stream.format, crate::narrow_butt::COLUMNS)?;
                Ok(overlay_warnings(err, &bad)? | failed)
            }
            Self::Multipass(a) => {
                let (records, bad) = a.track_multipass(err)?;
                Ok(print_records(out, err, &records, a.format, crate::multipass::COLUMNS)? | bad)
            }
        }
    }
}

impl StreamArgs {
    /// The multi-pass records, and whether an overlay could not be written (warned of on `err`).
    pub fn track_multipass(&self, err: &mut dyn Write) -> Result<(Vec<Record<MultipassResult>>, bool), CliError> {
        let params = MultipassParams { method: self.method.into(), ..Default::default() };
        let (dir, calib, overlay) = (&self.frames_dir, self.calib.as_deref(), self.overlay.as_deref());
        let (records, bad) =
            Bar::new().spin("track", || crate::multipass::track_dir_with(dir, calib, params, overlay))?;
        Ok((records, overlay_warnings(err, &bad)?))
    }
}
