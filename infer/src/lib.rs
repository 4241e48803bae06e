//! weldsight's runtime: the measurement pipelines a station runs on each
//! capture (decode, calibration, method, decision) and the result records
//! they print (FORMATS.md §4).

pub mod align;
pub mod calibrate;
pub mod calibrate_hand_eye;
pub mod calibrate_laser;
#[cfg(feature = "cli")]
pub mod cli;
mod error;
pub mod evaluate;
pub mod finite;
pub mod measure;
pub mod motion;
pub mod multipass;
pub mod narrow_butt;
pub mod ort_install;
pub mod output;
pub mod overlay;
pub mod progress;
pub mod record;
pub mod report;
pub mod spot;
pub mod vessel;

pub use error::InferError;

/// Result type of this crate.
pub type Result<T> = std::result::Result<T, InferError>;
