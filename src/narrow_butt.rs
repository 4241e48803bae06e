//! `weldsight track narrow-butt` and `weldsight evaluate narrow-butt`: argument
//! types and the calls into `infer::narrow_butt`.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{Context, Result};
use clap::{Args, ValueEnum};
use data::sim::{Scene, SimRequest, simulate};
use features::narrow_butt::{CrossLaserParams, GrooveMethod, GrooveParams};
use infer::evaluate::narrow_butt::stream_accuracy;
use infer::narrow_butt::{COLUMNS, StreamOptions, track_stream};
use infer::record::Format;

use crate::cli::EXIT_FAILED;

/// Which chain runs on the frames.
#[derive(Debug, Clone, Copy, ValueEnum, Default, PartialEq, Eq)]
pub enum NarrowButtMethod {
    /// weldsight's default: dark threshold, span rule, sub-pixel groove edges, robust plane refit.
    #[default]
    Robust,
    /// The paper's chain: Canny, closing, minimum APR, region centre, single plane fit.
    Paper,
}

/// Arguments of `track narrow-butt`.
#[derive(Debug, Args)]
pub struct NarrowButtArgs {
    /// Calibration (two laser planes, tool_from_camera); optional when the frames' sidecars name one.
    #[arg(long)]
    pub calib: Option<PathBuf>,
    /// Stage displacements, CSV `sequence,lx_mm,ly_mm`, for the 3-D groove path (Eq. 23).
    #[arg(long)]
    pub stage: Option<PathBuf>,
    /// Method.
    #[arg(long, value_enum, default_value_t)]
    pub method: NarrowButtMethod,
    /// Output: `table` or `json` (JSON Lines).
    #[arg(long, default_value = "table", value_parser = ["table", "json"])]
    pub format: String,
    /// Directory of the stream's frames (USLS and laser, alternating).
    pub frames_dir: PathBuf,
}

impl NarrowButtArgs {
    fn options(&self) -> StreamOptions {
        let groove = GrooveParams {
            method: match self.method {
                NarrowButtMethod::Robust => GrooveMethod::Robust,
                NarrowButtMethod::Paper => GrooveMethod::Paper,
            },
            ..GrooveParams::default()
        };
        let laser = CrossLaserParams { robust: self.method == NarrowButtMethod::Robust, ..CrossLaserParams::default() };
        StreamOptions { groove, laser, calib: self.calib.clone(), stage: self.stage.clone() }
    }

    fn format(&self) -> Format {
        if self.format == "json" { Format::Json } else { Format::Table }
    }
}

/// Runs `track narrow-butt`: one record per frame; exit 1 when a frame failed.
pub fn track(a: &NarrowButtArgs) -> Result<ExitCode> {
    let records = track_stream(&a.frames_dir, &a.options())?;
    crate::cli::print_records(&records, a.format(), COLUMNS)
}

/// Runs `evaluate narrow-butt`: accuracy against the sidecars' truth.
pub fn evaluate(a: &NarrowButtArgs) -> Result<ExitCode> {
    let (_, acc) = stream_accuracy(&a.frames_dir, &a.options())?;
    let mut out = std::io::stdout().lock();
    if a.format() == Format::Json {
        writeln!(out, "{}", serde_json::to_string(&acc)?)?;
    } else {
        write!(out, "{}", acc.table())?;
    }
    Ok(if acc.failed > 0 { ExitCode::from(EXIT_FAILED) } else { ExitCode::SUCCESS })
}

/// Frames of a demo stream: two per `--count`, at least 4 and at most 40
/// (1600×1200 frames are large).
fn demo_frames(count: usize) -> usize {
    (2 * count).clamp(4, 40)
}

/// The demo's narrow-butt part: a stream at shift 0 and one at shift 1,
/// tracked and compared with the truth by both methods.
pub fn demo(root: &Path, count: usize, seed: u64, out: &mut dyn Write) -> Result<()> {
    for (k, shift) in [0u8, 1].into_iter().enumerate() {
        let name = format!("narrow-butt-shift{shift}");
        let dir = root.join(&name);
        let frames = demo_frames(count);
        let req = SimRequest {
            scene: Scene::NarrowButt,
            count: frames,
            seed: seed + 100 + k as u64,
            shift,
            out: dir.clone(),
            without: Default::default(),
        };
        simulate(&req).with_context(|| format!("simulating {}", dir.display()))?;
        writeln!(out, "== {name}: {frames} simulated frames (USLS and cross laser) in {}", dir.display())?;
        for (label, method) in [("robust", NarrowButtMethod::Robust), ("paper", NarrowButtMethod::Paper)] {
            let args =
                NarrowButtArgs { calib: None, stage: None, method, format: "table".into(), frames_dir: dir.clone() };
            let (_, acc) = stream_accuracy(&dir, &args.options())?;
            writeln!(out, "-- method {label}")?;
            write!(out, "{}", acc.table())?;
        }
        writeln!(out)?;
    }
    writeln!(
        out,
        "Track a stream yourself: weldsight track narrow-butt {} --stage {}",
        root.join("narrow-butt-shift0").display(),
        root.join("narrow-butt-shift0").join(data::sim::narrow_butt::STAGE_FILE).display()
    )?;
    Ok(())
}
