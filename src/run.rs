//! Dispatch: each command runs its arguments' library call (`infer::cli`,
//! `train::cli`), results on stdout, warnings, a table's failed captures
//! and progress on stderr; the exit status says whether a capture failed.

use std::process::ExitCode;

use anyhow::Result;
#[cfg(feature = "training")]
use infer::cli::evaluate::EvaluateCommand;

use crate::cli::{Cli, Command};

/// Exit status when some capture failed.
pub const EXIT_FAILED: u8 = 1;
/// Exit status for bad usage.
pub const EXIT_USAGE: u8 = 2;

/// Runs a parsed command line and returns the exit status.
pub fn run(cli: Cli) -> Result<ExitCode> {
    let (out, err) = (&mut std::io::stdout(), &mut std::io::stderr());
    let failed = match cli.command {
        Command::Simulate(a) => a.run(out).map(|()| false)?,
        Command::Measure(c) => c.run(out, err)?,
        #[cfg(feature = "training")]
        Command::Evaluate(EvaluateCommand::Spot(a)) => train::cli::evaluate_spot(&a, out)?,
        Command::Evaluate(c) => c.run(out, err)?,
        Command::Track(c) => c.run(out, err)?,
        #[cfg(feature = "training")]
        Command::Train(c) => c.run(out)?,
        #[cfg(feature = "training")]
        Command::Export(c) => c.run(out).map(|()| false)?,
        Command::Infer(c) => c.run(out, err)?,
        Command::Calibrate(c) => c.run(out).map(|()| false)?,
        Command::Station(a) => station::service::serve(&a.config, a.db.as_deref()).map(|()| false)?,
        Command::Robot(c) => infer::motion::robot::run(&c, out, err).map(|()| false)?,
        Command::Reconstruct(c) => c.run(out).map(|()| false)?,
        Command::Plan(c) => c.run(out).map(|()| false)?,
        #[cfg(feature = "training")]
        Command::Demo(a) => a.run(out).map(|()| false)?,
    };
    Ok(if failed { ExitCode::from(EXIT_FAILED) } else { ExitCode::SUCCESS })
}
