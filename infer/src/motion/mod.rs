//! The motion commands' files and requests: D-H tables and poses read, point
//! clouds, per-station CSVs, robot paths and tracking reports written. The
//! algorithms are the `motion` crate's.

pub mod grind;
pub mod reconstruct;
pub mod robot;
pub mod tracking;
