//! weldsight's training and evaluation: accuracy of measurements against
//! ground truth (the figures `weldsight evaluate measure` prints), and the
//! alignment CNN's training loop ([`align`]; its evaluation report is
//! `infer::report::align`), the spot-weld failure-mode ensemble ([`spot`];
//! its report is `infer::report::spot`), and the demo that runs every
//! pipeline ([`demo`]).

pub mod align;
#[cfg(feature = "cli")]
pub mod cli;
pub mod demo;
mod error;
pub mod spot;

pub use error::TrainError;

/// Result type of this crate's fallible functions.
pub type Result<T> = std::result::Result<T, TrainError>;
