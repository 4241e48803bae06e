//! `weldsight calibrate camera|laser|hand-eye`: the jobs of
//! [`crate::calibrate`], [`crate::calibrate_laser`] and
//! [`crate::calibrate_hand_eye`] (their own clap arguments), with the
//! report and output format of each command.

use std::io::Write;
use std::path::PathBuf;

use clap::{Args, Subcommand, ValueEnum};

use super::{CliError, summary};
use crate::progress::terminal::Bar;
use crate::record::Format;

/// `weldsight calibrate …`.
#[derive(Debug, Subcommand)]
pub enum CalibrateCommand {
    /// Camera intrinsics and distortion from checkerboard captures (FORMATS.md §5).
    #[command(
        after_help = "Example:\n  weldsight simulate target --count 20 --seed 7 --out target\n  weldsight calibrate camera target --out calib.toml --truth target/truth-calib.toml"
    )]
    Camera(CameraArgs),
    /// The laser plane from ambient + laser frames of a target and a calibrated camera.
    #[command(
        after_help = "Example:\n  weldsight simulate target --laser --count 20 --seed 7 --out target\n  weldsight calibrate camera target --out camera.toml\n  weldsight calibrate laser --calib camera.toml target --out calib.toml --truth target/truth-calib.toml"
    )]
    Laser(LaserArgs),
    /// `tool_from_camera` from sphere profiles or target frames taken at robot poses.
    #[command(
        after_help = "Examples:\n  weldsight simulate sphere --count 20 --seed 7 --out sphere\n  weldsight calibrate hand-eye sphere --out calib.toml --truth sphere/truth-calib.toml\n  weldsight simulate target --hand-eye --count 20 --seed 7 --out target\n  weldsight calibrate hand-eye --calib target/truth-calib.toml target --out calib.toml"
    )]
    HandEye(HandEyeArgs),
}

/// `weldsight calibrate hand-eye`.
#[derive(Debug, Args)]
pub struct HandEyeArgs {
    /// What to calibrate.
    #[command(flatten)]
    pub job: crate::calibrate_hand_eye::HandEyeJob,
    /// Also write an HTML report (the transform, its spread and error, per-pose RMS, the poses), atomically.
    #[arg(long)]
    pub report: Option<PathBuf>,
    /// Output: a table for people, or one JSON summary object.
    #[arg(long, value_enum, default_value_t)]
    pub format: Format,
}

/// `weldsight calibrate laser`.
#[derive(Debug, Args)]
pub struct LaserArgs {
    /// What to calibrate.
    #[command(flatten)]
    pub job: crate::calibrate_laser::LaserJob,
    /// Also write an HTML report (points on the plane, residual histogram, per-placement RMS), atomically.
    #[arg(long)]
    pub report: Option<PathBuf>,
    /// Output: a table for people, or one JSON summary object.
    #[arg(long, value_enum, default_value_t)]
    pub format: Format,
}

/// What `calibrate camera` prints.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, ValueEnum)]
pub enum CameraFormat {
    /// Per-frame and overall RMS, for people.
    #[default]
    Table,
    /// One JSON summary object.
    Json,
    /// The calibration as an OpenCV FileStorage YAML (`cv::FileStorage` reads it).
    Opencv,
}

/// `weldsight calibrate camera`.
#[derive(Debug, Args)]
pub struct CameraArgs {
    /// What to calibrate.
    #[command(flatten)]
    pub job: crate::calibrate::CameraJob,
    /// Output: a table, one JSON summary object, or the calibration as OpenCV YAML.
    #[arg(long, value_enum, default_value_t)]
    pub format: CameraFormat,
    /// Also write an HTML report (corner coverage, residuals, per-frame RMS, expected-error map), atomically.
    #[arg(long)]
    pub report: Option<PathBuf>,
    /// Also write the detected corners as mrcal's corners file (`mrcal-calibrate-cameras --corners-cache`), atomically.
    #[arg(long)]
    pub corners: Option<PathBuf>,
}

impl CalibrateCommand {
    /// Calibrates (the job writes its calibration file), writes the report
    /// where asked and the summary to `out`.
    pub fn run(&self, out: &mut dyn Write) -> Result<(), CliError> {
        match self {
            Self::Camera(a) => {
                let r = Bar::new().spin("calibrate", || crate::calibrate::calibrate_dir(&a.job))?;
                if let Some(path) = &a.report {
                    crate::report::calibration::write_camera(&r, path)?;
                }
                if let Some(path) = &a.corners {
                    data::write_atomic(path, r.mrcal_corners().as_bytes())?;
                }
                match a.format {
                    CameraFormat::Table => summary(out, Format::Table, &r.json(), || r.table()),
                    CameraFormat::Json => summary(out, Format::Json, &r.json(), || r.table()),
                    CameraFormat::Opencv => Ok(write!(out, "{}", r.opencv_yaml())?),
                }
            }
            Self::Laser(a) => {
                let r = Bar::new().spin("calibrate laser", || crate::calibrate_laser::calibrate_laser_dir(&a.job))?;
                if let Some(path) = &a.report {
                    crate::report::calibration::write_laser(&r, path)?;
                }
                summary(out, a.format, &r.json(), || r.table())
            }
            Self::HandEye(a) => {
                let r = Bar::new()
                    .spin("calibrate hand-eye", || crate::calibrate_hand_eye::calibrate_hand_eye_dir(&a.job))?;
                if let Some(path) = &a.report {
                    crate::report::calibration::write_hand_eye(&r, path)?;
                }
                summary(out, a.format, &r.json(), || r.table())
            }
        }
    }
}
