//! `weldsight simulate`: the simulator's arguments ([`data::cli::SimArgs`])
//! and the tracking loop's ([`TrackingArgs`]), run into an empty directory
//! with the progress of the files appearing, and one summary line printed.

use std::io::Write;

use clap::Args;
use data::cli::{SimArgs, SimJob};

use super::CliError;
use crate::motion::tracking::{TrackingArgs, TrackingRequest};
use crate::progress::terminal::Bar;
use crate::record::Format;

/// `weldsight simulate`'s arguments.
#[derive(Debug, Args)]
pub struct SimulateArgs {
    /// What to simulate.
    #[command(flatten)]
    pub sim: SimArgs,
    /// The tracking loop's options (`simulate tracking`).
    #[command(flatten)]
    pub tracking: TrackingArgs,
}

impl SimulateArgs {
    /// Simulates into `--out`, which must be empty or absent (old captures
    /// beside new ones would not be in the new manifest: a usage error), and
    /// writes the summary (the tracking loop: its runs' table) to `out`.
    pub fn run(&self, out: &mut dyn Write) -> Result<(), CliError> {
        let a = &self.sim;
        data::sim::ensure_empty(&a.out).map_err(CliError::usage)?;
        let bar = Bar::new();
        let line = match a.job() {
            SimJob::Targets(req) => {
                let frames = if req.laser { 2 * req.count } else { req.count };
                let sum = bar.watch_dir("simulate", &a.out, frames, || data::sim::target::simulate_targets(&req))?;
                sum.line(&a.out)
            }
            SimJob::Sphere(req) => bar.spin("simulate", || data::sim::sphere::simulate_sphere(&req))?.line(&a.out),
            SimJob::Seam(req) => bar.spin("simulate", || data::sim::seam::simulate_seam(&req))?.line(&a.out),
            SimJob::Tracking => {
                drop(bar);
                let req = TrackingRequest { out: a.out.clone(), seed: a.seed, args: self.tracking.clone() };
                crate::motion::tracking::run(&req, Format::Table, out)?;
                return Ok(());
            }
            SimJob::Captures(req) => {
                let sum = bar.watch_dir("simulate", &a.out, req.count, || data::sim::simulate(&req))?;
                format!("wrote {} captures to {}", sum.captures.len(), a.out.display())
            }
        };
        drop(bar);
        Ok(writeln!(out, "{line}")?)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[derive(Parser)]
    struct Line {
        #[command(flatten)]
        simulate: SimulateArgs,
    }

    #[test]
    fn profiles_are_simulated_once_into_an_empty_directory() -> Result<(), Box<dyn std::error::Error>> {
        let dir = tempfile::tempdir()?;
        let set = dir.path().join("profiles");
        let args = ["simulate", "profile", "--count", "2", "--seed", "3", "--out", set.to_str().ok_or("path")?];
        let line = Line::try_parse_from(args)?;
        let mut out = Vec::new();
        line.simulate.run(&mut out)?;
        assert_eq!(String::from_utf8(out)?, format!("wrote 2 captures to {}\n", set.display()));
        let again = line.simulate.run(&mut Vec::new()).err();
        assert!(again.as_ref().is_some_and(CliError::is_usage), "a set is not written over another: {again:?}");
        Ok(())
    }
}
