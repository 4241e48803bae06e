//! `weldsight reconstruct weld` and `weldsight plan grind`: the requests of
//! [`crate::motion::reconstruct`] and [`crate::motion::grind`] (their own
//! clap arguments) run under a spinner, their one-line summaries printed.
//! `weldsight robot` is [`crate::motion::robot::run`].

use std::io::Write;

use clap::Subcommand;

use super::CliError;
use crate::motion::grind::GrindRequest;
use crate::motion::reconstruct::ReconstructRequest;
use crate::progress::terminal::Bar;

/// `weldsight reconstruct …`.
#[derive(Debug, Subcommand)]
pub enum ReconstructCommand {
    /// Toe and crest lines, width, height and seam frame along the seam (weld.ply, stations.csv, weld.json).
    #[command(
        after_help = "Example:\n  weldsight simulate seam --count 60 --seed 1 --out seam\n  weldsight reconstruct weld --profiles seam --calib seam/calib.toml --out weld"
    )]
    Weld(ReconstructRequest),
}

/// `weldsight plan …`.
#[derive(Debug, Subcommand)]
pub enum PlanCommand {
    /// The grinding paper's B-spline path (U step 15 mm, V step = wheel width) as robot poses (CSV).
    #[command(after_help = "Example:\n  weldsight plan grind --weld weld --wheel-width 10 --out path.csv")]
    Grind(GrindRequest),
}

impl ReconstructCommand {
    /// Reconstructs (writing the weld's files) and prints the summary line.
    pub fn run(&self, out: &mut dyn Write) -> Result<(), CliError> {
        let Self::Weld(r) = self;
        let (report, _) = Bar::new().spin("reconstruct weld", || crate::motion::reconstruct::reconstruct_weld(r))?;
        Ok(writeln!(out, "{}", report.line())?)
    }
}

impl PlanCommand {
    /// Plans (writing the path's CSV) and prints the summary line.
    pub fn run(&self, out: &mut dyn Write) -> Result<(), CliError> {
        let Self::Grind(r) = self;
        let report = Bar::new().spin("plan grind", || crate::motion::grind::plan_grind(r))?;
        Ok(writeln!(out, "{}", report.line())?)
    }
}
