//! `weldsight measure bead|butt-joint|profile`: the stripe captures and
//! acceptance limits of a command line, measured by a [`StripeStation`] (or
//! [`measure_profile`]) and printed record by record.

use std::io::Write;
use std::path::PathBuf;

use clap::{Args, Subcommand};
use features::bead::{AcceptanceLimits, BeadParams};
use features::butt_joint::JointParams;
use features::profile::ProfileParams;

use super::{CliError, Method, SeamAxisArg, StripeMethod, emit};
use crate::measure::{PROFILE_COLUMNS, StripeStation, StripeTask, measure_profile};
use crate::output::expand_inputs;
use crate::record::Format;

/// Captures to measure (the place for `--overlay DIR` too).
#[derive(Debug, Args)]
pub struct StripeArgs {
    /// Calibration file (TOML or JSON); optional when the captures' sidecars name one.
    #[arg(long)]
    pub calib: Option<PathBuf>,
    /// Output format.
    #[arg(long, value_enum, default_value_t)]
    pub format: Format,
    /// Directory to write one PNG per capture into (`<stem>.png`), the detections drawn on it.
    #[arg(long, value_name = "DIR")]
    pub overlay: Option<PathBuf>,
    /// The weld's axis, when known.
    #[command(flatten)]
    pub seam: SeamAxisArg,
    /// Captures or directories of captures.
    #[arg(required = true)]
    pub inputs: Vec<PathBuf>,
}

/// A bead's acceptance limits.
#[derive(Debug, Args)]
pub struct LimitArgs {
    /// Lower height limit (mm): below it, reject.
    #[arg(long, default_value_t = features::bead::MIN_HEIGHT_MM)]
    pub min_height: f64,
    /// Upper height limit (mm): above it, warn.
    #[arg(long, default_value_t = features::bead::MAX_HEIGHT_MM)]
    pub max_height: f64,
    /// Lower width limit (mm): below it, reject.
    #[arg(long, default_value_t = features::bead::MIN_WIDTH_MM)]
    pub min_width: f64,
    /// Upper width limit (mm): above it, warn.
    #[arg(long, default_value_t = features::bead::MAX_WIDTH_MM)]
    pub max_width: f64,
}

impl From<&LimitArgs> for AcceptanceLimits {
    fn from(l: &LimitArgs) -> Self {
        Self { height_mm: [l.min_height, l.max_height], width_mm: [l.min_width, l.max_width] }
    }
}

/// `weldsight measure …`.
#[derive(Debug, Subcommand)]
pub enum MeasureCommand {
    /// Bead width and height, with the accept / warn / reject rules.
    #[command(
        after_help = "Examples:\n  weldsight measure bead beads\n  weldsight measure bead beads --format json --method derivative --min-width 6.5"
    )]
    Bead {
        /// The captures and how to print them.
        #[command(flatten)]
        stripe: StripeArgs,
        /// Method.
        #[arg(long, value_enum, default_value_t)]
        method: StripeMethod,
        /// The acceptance limits.
        #[command(flatten)]
        limits: LimitArgs,
    },
    /// Butt-joint misalignment, gap and alignment label.
    #[command(after_help = "Example:\n  weldsight measure butt-joint joints --calib joints/calib.toml --threshold 1.0")]
    ButtJoint {
        /// The captures and how to print them.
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
        format: Format,
        /// Method: robust (the paper's walks refined by hinge fits) or paper (least squares as written).
        #[arg(long, value_enum, default_value_t)]
        method: Method,
        /// The segmentation threshold d_s (mm).
        #[arg(long, default_value_t = features::profile::DEFAULT_DS_MM)]
        ds: f64,
        /// Profile CSV files.
        #[arg(required = true)]
        files: Vec<PathBuf>,
    },
}

impl MeasureCommand {
    /// Checks the parameters (a usage error), measures every input and
    /// writes the records; true when a capture failed or an overlay could not be written.
    pub fn run(&self, out: &mut dyn Write, err: &mut dyn Write) -> Result<bool, CliError> {
        match self {
            Self::Bead { stripe, method, limits } => {
                let limits = AcceptanceLimits::from(limits);
                limits.validate().map_err(CliError::usage)?;
                let params = BeadParams { method: (*method).into(), ..BeadParams::default() };
                stripe.measure(StripeTask::Bead(params, limits), out, err)
            }
            Self::ButtJoint { stripe, threshold } => {
                let params = JointParams { threshold_mm: *threshold, ..JointParams::default() };
                params.validate().map_err(CliError::usage)?;
                stripe.measure(StripeTask::Joint(params), out, err)
            }
            Self::Profile { format, method, ds, files } => {
                let params = ProfileParams { method: (*method).into(), ds_mm: *ds, ..ProfileParams::default() };
                params.validate().map_err(CliError::usage)?;
                let items = files.iter().cloned().map(Ok).collect();
                emit(items, *format, PROFILE_COLUMNS, out, err, |p| (measure_profile(p, &params), Vec::new()))
            }
        }
    }
}

impl StripeArgs {
    /// Runs `task` on every input: a bad `--calib` is one error, not one per capture.
    pub fn measure(&self, task: StripeTask, out: &mut dyn Write, err: &mut dyn Write) -> Result<bool, CliError> {
        let columns = task.columns();
        let mut station = StripeStation::new(task, self.calib.as_deref())
            .with_overlay(self.overlay.as_deref())
            .with_seam_axis(self.seam.seam_axis);
        station.check_calibration()?;
        emit(expand_inputs(&self.inputs), self.format, columns, out, err, |p| {
            let r = station.measure(p);
            (r, station.take_overlay_errors())
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[derive(Parser)]
    struct Line {
        #[command(subcommand)]
        measure: MeasureCommand,
    }

    fn run(args: &[&str]) -> Result<(bool, String, String), Box<dyn std::error::Error>> {
        let line = Line::try_parse_from(std::iter::once("measure").chain(args.iter().copied()))?;
        let (mut out, mut err) = (Vec::new(), Vec::new());
        let failed = line.measure.run(&mut out, &mut err)?;
        Ok((failed, String::from_utf8(out)?, String::from_utf8(err)?))
    }

    #[test]
    fn a_profile_is_measured_and_a_missing_one_is_a_failed_record() -> Result<(), Box<dyn std::error::Error>> {
        let dir = tempfile::tempdir()?;
        let req = data::sim::SimRequest {
            scene: data::sim::Scene::Profile,
            count: 1,
            seed: 1,
            shift: 0,
            out: dir.path().join("p"),
            without: Default::default(),
        };
        let csv = data::sim::simulate(&req)?.captures.into_iter().next().ok_or("no profile simulated")?;
        let missing = dir.path().join("missing.csv");
        let (failed, out, err) =
            run(&["profile", "--format", "json", &csv.display().to_string(), &missing.display().to_string()])?;
        assert!(failed, "the missing profile fails");
        let lines: Vec<serde_json::Value> = out.lines().map(serde_json::from_str).collect::<Result<_, _>>()?;
        assert_eq!(lines.len(), 2, "{out}");
        assert_eq!(lines[0]["ok"], true, "{out}");
        assert!(lines[0]["width_mm"].as_f64().is_some_and(|w| w > 0.0), "{out}");
        assert_eq!(lines[1]["ok"], false, "{out}");
        assert!(err.is_empty(), "JSON Lines keep their errors: {err}");
        Ok(())
    }

    #[test]
    fn unusable_limits_and_thresholds_are_usage_errors() -> Result<(), Box<dyn std::error::Error>> {
        let line = Line::try_parse_from(["measure", "bead", "x.png", "--min-width", "9", "--max-width", "3"])?;
        let e = line.measure.run(&mut Vec::new(), &mut Vec::new()).err();
        assert!(e.as_ref().is_some_and(CliError::is_usage), "{e:?}");
        let line = Line::try_parse_from(["measure", "profile", "p.csv", "--ds", "0"])?;
        let e = line.measure.run(&mut Vec::new(), &mut Vec::new()).err();
        assert!(e.as_ref().is_some_and(CliError::is_usage), "{e:?}");
        Ok(())
    }
}
