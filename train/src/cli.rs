//! The training commands' arguments beside the parameters they fill (the
//! `cli` feature: clap derives): `weldsight train align|spot`,
//! `export align`, `demo`, and the run of `evaluate spot` (its arguments
//! are infer's, [`infer::cli::evaluate::SpotArgs`]). Each run prints to the
//! stream it is given and says whether something was skipped or failed
//! (exit status 1); unusable values are [`CliError::Usage`].

use std::io::Write;
use std::path::PathBuf;

use clap::{Args, Subcommand};
use infer::cli::evaluate::SpotArgs;
use infer::cli::{CliError, Method, at_least_one};
use infer::progress::terminal::Bar;

use crate::TrainError;
use crate::align::AlignTrainParams;
use crate::demo::DemoPlan;

impl From<TrainError> for CliError {
    fn from(e: TrainError) -> Self {
        CliError::failed(e)
    }
}

/// `weldsight train …`.
#[derive(Debug, Subcommand)]
pub enum TrainCommand {
    /// Train the alignment CNN on labelled butt-joint captures.
    #[command(after_help = "Example:\n  weldsight train align --data joints --out align-model --epochs 20")]
    Align(TrainAlignArgs),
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
    #[arg(long, default_value_t = crate::align::DEFAULT_EPOCHS)]
    pub epochs: usize,
    /// Batch size.
    #[arg(long, default_value_t = crate::align::DEFAULT_BATCH)]
    pub batch: usize,
    /// Adam learning rate.
    #[arg(long, default_value_t = crate::align::DEFAULT_LR)]
    pub lr: f64,
    /// Seed of the split, shuffling, augmentation and initial weights.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Early-stopping patience (epochs without a better validation loss).
    #[arg(long, default_value_t = crate::align::DEFAULT_PATIENCE)]
    pub patience: usize,
    /// Calibration overriding the sidecars.
    #[arg(long)]
    pub calib: Option<PathBuf>,
    /// Stripe extractor of the input: robust (sub-pixel ridge centre) or paper (Bradley–Roth, biggest object).
    #[arg(long, value_enum, default_value_t)]
    pub stripe: Method,
}

impl From<&TrainAlignArgs> for AlignTrainParams {
    fn from(a: &TrainAlignArgs) -> Self {
        Self {
            epochs: a.epochs,
            batch: a.batch,
            lr: a.lr,
            seed: a.seed,
            patience: a.patience,
            calib: a.calib.clone(),
            source: a.stripe.into(),
            ..Default::default()
        }
    }
}

impl TrainCommand {
    /// Trains and writes the model and its summary lines; true when captures were skipped (`train align`).
    pub fn run(&self, out: &mut dyn Write) -> Result<bool, CliError> {
        match self {
            Self::Align(a) => {
                let p = AlignTrainParams::from(a);
                p.validate().map_err(CliError::usage)?;
                let s = crate::align::train_align_with(&a.data, &a.out, &p, &Bar::new())
                    .map_err(|e| CliError::Context(format!("training on {}", a.data.display()), Box::new(e)))?;
                write!(out, "{}", crate::demo::train_lines(&s, &a.out))?;
                Ok(!s.skipped.is_empty())
            }
            Self::Spot { data, out: model } => {
                let t = crate::spot::train_dir(data, model, &Bar::new())?;
                write!(out, "{}", t.summary(model))?;
                Ok(false)
            }
        }
    }
}

/// `weldsight export …`.
#[derive(Debug, Subcommand)]
pub enum ExportCommand {
    /// Export a trained alignment CNN to ONNX.
    #[command(after_help = "Example:\n  weldsight export align align-model --out align.onnx")]
    Align {
        /// Model directory written by `train align`.
        model_dir: PathBuf,
        /// The ONNX file to write.
        #[arg(long)]
        out: PathBuf,
    },
}

impl ExportCommand {
    /// Exports the model and says so.
    pub fn run(&self, out: &mut dyn Write) -> Result<(), CliError> {
        let Self::Align { model_dir, out: onnx } = self;
        crate::align::export_onnx_file(model_dir, onnx)?;
        Ok(writeln!(out, "exported {} to {}", model_dir.display(), onnx.display())?)
    }
}

/// `weldsight evaluate spot`: classifies the labelled directory, writes the
/// report where asked and the summary to `out`; true when a capture failed.
pub fn evaluate_spot(a: &SpotArgs, out: &mut dyn Write) -> Result<bool, CliError> {
    let (train, report) = (a.train.as_deref(), a.report.as_deref());
    let r = crate::spot::evaluate_spot(&a.model, &a.data, train, report, a.seed, &Bar::new())?;
    infer::cli::summary(out, a.format, &r, || crate::spot::summary(&r))?;
    Ok(r.captures.1 > 0)
}

/// `weldsight demo`'s arguments.
#[derive(Debug, Args)]
pub struct DemoArgs {
    /// Working directory of the demo.
    #[arg(long, default_value = "demo-out")]
    pub out: PathBuf,
    /// Captures per simulated stripe set (default 40, or 100 with --full); the other sets scale with it.
    #[arg(long, value_parser = at_least_one)]
    pub count: Option<usize>,
    /// Seed of the demo's data sets.
    #[arg(long, default_value_t = 2026)]
    pub seed: u64,
    /// The large run: more captures and frames, the CNN trained to early stopping (takes longer).
    #[arg(long)]
    pub full: bool,
}

impl DemoArgs {
    /// The plan: quick, or `--full`, with `--count` captures per stripe set.
    pub fn plan(&self) -> DemoPlan {
        match (self.full, self.count) {
            (false, c) => DemoPlan::quick(c.unwrap_or(crate::demo::QUICK_COUNT)),
            (true, c) => DemoPlan::full(c.unwrap_or(crate::demo::FULL_COUNT)),
        }
    }

    /// Runs the demo (installing ONNX Runtime when none is found), printing
    /// each part's figures as it finishes and then where its reports,
    /// calibration and overlays are.
    pub fn run(&self, out: &mut dyn Write) -> Result<(), CliError> {
        let plan = self.plan();
        let lib = infer::ort_install::ensure_ort_library(out)?;
        let bar = Bar::new();
        let o = crate::demo::run_demo(&self.out, &plan, self.seed, &lib, out, &bar)?;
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
        writeln!(out, "Every set, model and report is under {}", self.out.display())?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[derive(Parser)]
    struct Line {
        #[command(subcommand)]
        train: TrainCommand,
    }

    #[test]
    fn train_align_fills_the_parameters_and_refuses_a_zero_batch() -> Result<(), Box<dyn std::error::Error>> {
        let args = ["train", "align", "--data", "d", "--out", "o", "--epochs", "3", "--stripe", "paper"];
        let Line { train: TrainCommand::Align(a) } = Line::try_parse_from(args)? else {
            return Err("not train align".into());
        };
        let p = AlignTrainParams::from(&a);
        assert_eq!((p.epochs, p.batch, p.seed), (3, crate::align::DEFAULT_BATCH, 0));
        assert_eq!(p.source, features::align_input::StripeSource::Paper);
        let line = Line::try_parse_from(["train", "align", "--data", "d", "--out", "o", "--batch", "0"])?;
        let e = line.train.run(&mut Vec::new()).err();
        assert!(e.as_ref().is_some_and(CliError::is_usage), "{e:?}");
        Ok(())
    }

    #[test]
    fn the_demo_plan_follows_full_and_count() {
        let quick = DemoArgs { out: "d".into(), count: None, seed: 1, full: false };
        assert_eq!(quick.plan(), DemoPlan::quick(crate::demo::QUICK_COUNT));
        let full = DemoArgs { count: Some(7), full: true, ..quick };
        assert_eq!(full.plan(), DemoPlan::full(7));
    }
}
