//! The command line's top level (clap): the commands, their help and
//! examples. Each command's arguments are derived beside the library
//! request they fill (`infer::cli`, `train::cli`, `data::cli`); `run.rs`
//! dispatches to them.

use std::path::PathBuf;

use clap::{Args, Parser, Subcommand};

/// Vision-based weld inspection: laser-stripe bead and joint measurement,
/// laser-profile segmentation, and a capture simulator with ground truth.
#[derive(Debug, Parser)]
#[command(name = "weldsight", version, about)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Debug, Subcommand)]
pub enum Command {
    /// Simulate labelled captures with ground truth.
    #[command(
        after_help = "Examples:\n  weldsight simulate bead --count 20 --seed 1 --out beads\n  weldsight simulate butt-joint --count 20 --seed 1 --shift 1 --out joints\n  weldsight simulate nugget --count 350 --seed 1 --camera vga --out nuggets"
    )]
    Simulate(infer::cli::simulate::SimulateArgs),
    /// Measure captures or profiles.
    #[command(subcommand)]
    Measure(infer::cli::measure::MeasureCommand),
    /// Compare measurements with the truth in a directory.
    #[command(subcommand)]
    Evaluate(infer::cli::evaluate::EvaluateCommand),
    /// Track seams over a stream of frames.
    #[command(subcommand)]
    Track(infer::cli::track::TrackCommand),
    /// Train a learned model.
    #[cfg(feature = "training")]
    #[command(subcommand)]
    Train(train::cli::TrainCommand),
    /// Export a trained model to ONNX.
    #[cfg(feature = "training")]
    #[command(subcommand)]
    Export(train::cli::ExportCommand),
    /// Run a learned model on captures.
    #[command(subcommand)]
    Infer(infer::cli::infer::InferCommand),
    /// Calibrate from checkerboard captures (FORMATS.md §5).
    #[command(subcommand)]
    Calibrate(infer::cli::calibrate::CalibrateCommand),
    /// Run the inspection station: captures in (HTTP, watched directories), results stored, verdicts served (docs/station.md).
    #[command(
        after_help = "Examples:\n  weldsight station --config station.toml\n  weldsight station --config station.toml --db postgres://postgres@127.0.0.1:5432/test"
    )]
    Station(StationArgs),
    /// Robot kinematics: forward, inverse (every branch), camera standoff pose (docs/motion.md).
    #[command(
        subcommand,
        after_help = "Examples:\n  weldsight robot fk --dh docs/robot.toml --joints 0,0,0,0,0,0 --deg\n  weldsight robot ik --dh docs/robot.toml --pose 450,0,100,0,180,0\n  weldsight robot standoff --dh docs/robot.toml --point 450,0,-200 --normal 0,0,1 --standoff 150"
    )]
    Robot(infer::motion::robot::RobotCommand),
    /// Reconstruct a weld in 3-D from laser profiles and robot poses (docs/motion.md).
    #[command(subcommand)]
    Reconstruct(infer::cli::motion::ReconstructCommand),
    /// Plan robot paths over a reconstructed weld (docs/motion.md).
    #[command(subcommand)]
    Plan(infer::cli::motion::PlanCommand),
    /// Simulate, measure, train and evaluate every pipeline end to end.
    #[cfg(feature = "training")]
    #[command(
        after_help = "Examples:\n  weldsight demo\n  weldsight demo --count 3 --out /tmp/demo\n  weldsight demo --full"
    )]
    Demo(train::cli::DemoArgs),
}

/// `weldsight station`.
#[derive(Debug, Args)]
pub struct StationArgs {
    /// The station's configuration (docs/station.md).
    #[arg(long)]
    pub config: PathBuf,
    /// Results store, overriding `station.db`: `sqlite:PATH` or `postgres://…`.
    #[arg(long)]
    pub db: Option<String>,
}
