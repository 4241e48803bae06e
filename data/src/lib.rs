//! weldsight's data on disk: calibration files, captures and their sidecars,
//! datasets, laser-profile CSVs, and the capture simulator (FORMATS.md).

/// `Display` (the name) and `FromStr` (the error lists the valid names) for a
/// closed set of named values with an `ALL` array and `as_str`; `$what` names
/// the set in the error, e.g. `unknown kind `foo`; expected one of …`.
macro_rules! named_values {
    ($t:ty, $what:literal) => {
        impl std::fmt::Display for $t {
            fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                f.write_str(self.as_str())
            }
        }

        impl std::str::FromStr for $t {
            type Err = String;

            /// Parses a name; the error lists the valid names.
            fn from_str(s: &str) -> std::result::Result<Self, Self::Err> {
                <$t>::ALL.into_iter().find(|k| k.as_str() == s).ok_or_else(|| {
                    format!(
                        concat!("unknown ", $what, " `{}`; expected one of {}"),
                        s,
                        <$t>::ALL.map(|k| k.as_str()).join(", ")
                    )
                })
            }
        }
    };
}

pub mod align;
mod atomic;
pub mod calib;
pub mod capture;
#[cfg(feature = "cli")]
pub mod cli;
pub mod dataset;
mod error;
pub mod opencv;
mod pool;
pub mod profile_csv;
pub mod sim;
pub mod target;
#[cfg(test)]
mod test_util;
pub mod truth;

pub use atomic::{write_atomic, write_atomic_with};
pub use error::DataError;

/// Result type of this crate.
pub type Result<T> = std::result::Result<T, DataError>;
