//! weldsight's data on disk: calibration files, captures and their sidecars,
//! datasets, laser-profile CSVs, and the capture simulator (FORMATS.md).

pub mod align;
mod atomic;
pub mod calib;
pub mod capture;
pub mod dataset;
mod error;
mod pool;
pub mod profile_csv;
pub mod sim;
pub mod target;
pub mod truth;

pub use atomic::{write_atomic, write_atomic_with};
pub use error::DataError;

/// Result type of this crate.
pub type Result<T> = std::result::Result<T, DataError>;
