//! The commands' arguments beside the requests they fill (the `cli` feature:
//! clap derives, and progress bars on a terminal): each command converts
//! its arguments to its library request and runs it, printing to the
//! streams it is given (results on `out`; warnings and a table's failed
//! captures on `err`), and says whether a capture failed (exit status 1).
//! The binary only parses and dispatches; a [`CliError::Usage`] is a
//! command line whose values are unusable (exit status 2).

pub mod calibrate;
pub mod evaluate;
pub mod infer;
pub mod measure;
pub mod motion;
pub mod simulate;
pub mod track;

use std::io::Write;
use std::path::Path;

use clap::{Args, ValueEnum};
use serde::Serialize;

pub use data::cli::at_least_one;

use crate::InferError;
use crate::output::Input;
use crate::progress::terminal::Bar;
use crate::record::{Format, Record, write_records};

/// Why a command did not run to its end.
#[derive(Debug)]
pub enum CliError {
    /// The command line's values are unusable (exit status 2, like clap's own errors).
    Usage(String),
    /// The work failed (exit status 1); the message is the error's.
    Failed(Box<dyn std::error::Error + Send + Sync>),
    /// The work failed, said in context (`training on DIR`), the error as its source.
    Context(String, Box<dyn std::error::Error + Send + Sync>),
}

impl CliError {
    /// A usage error with the message of `e`.
    pub fn usage(e: impl std::fmt::Display) -> Self {
        Self::Usage(e.to_string())
    }

    /// A failure.
    pub fn failed(e: impl std::error::Error + Send + Sync + 'static) -> Self {
        Self::Failed(Box::new(e))
    }

    /// Whether the command line was at fault.
    pub fn is_usage(&self) -> bool {
        matches!(self, Self::Usage(_))
    }
}

impl std::fmt::Display for CliError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Usage(m) | Self::Context(m, _) => f.write_str(m),
            Self::Failed(e) => e.fmt(f),
        }
    }
}

impl std::error::Error for CliError {
    /// The failure itself, so that a chain of causes (and a closed pipe's
    /// `io::Error`) is found behind it.
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            Self::Usage(_) => None,
            Self::Failed(e) | Self::Context(_, e) => Some(e.as_ref()),
        }
    }
}

impl From<InferError> for CliError {
    fn from(e: InferError) -> Self {
        Self::failed(e)
    }
}

impl From<data::DataError> for CliError {
    fn from(e: data::DataError) -> Self {
        Self::failed(e)
    }
}

impl From<std::io::Error> for CliError {
    fn from(e: std::io::Error) -> Self {
        Self::failed(e)
    }
}

impl From<serde_json::Error> for CliError {
    fn from(e: serde_json::Error) -> Self {
        Self::failed(e)
    }
}

/// weldsight's default method, or the paper's as written.
#[derive(Debug, Clone, Copy, ValueEnum, Default, PartialEq, Eq)]
pub enum Method {
    /// weldsight's default (sub-pixel, robust fits).
    #[default]
    Robust,
    /// The paper's method as written.
    Paper,
}

impl From<Method> for features::profile::ProfileMethod {
    fn from(m: Method) -> Self {
        match m {
            Method::Robust => Self::Robust,
            Method::Paper => Self::Paper,
        }
    }
}

impl From<Method> for features::multipass::MultipassMethod {
    fn from(m: Method) -> Self {
        match m {
            Method::Robust => Self::Robust,
            Method::Paper => Self::Paper,
        }
    }
}

impl From<Method> for features::align_input::StripeSource {
    fn from(m: Method) -> Self {
        match m {
            Method::Robust => Self::Robust,
            Method::Paper => Self::Paper,
        }
    }
}

/// Stripe method of bead measurement and evaluation.
#[derive(Debug, Clone, Copy, ValueEnum, Default, PartialEq, Eq)]
pub enum StripeMethod {
    /// weldsight's default: sub-pixel ridge stripe, robust base fits, hinge toes.
    #[default]
    Robust,
    /// The LPG paper's second-derivative method on the one-pixel stripe.
    Derivative,
}

impl From<StripeMethod> for features::bead::BeadMethod {
    fn from(m: StripeMethod) -> Self {
        match m {
            StripeMethod::Robust => Self::Robust,
            StripeMethod::Derivative => Self::Derivative,
        }
    }
}

impl From<StripeMethod> for crate::evaluate::measure::EvalMethod {
    fn from(m: StripeMethod) -> Self {
        match m {
            StripeMethod::Robust => Self::Robust,
            StripeMethod::Derivative => Self::Paper,
        }
    }
}

/// The weld's direction in the robot's base frame.
#[derive(Debug, Args)]
pub struct SeamAxisArg {
    /// The weld's direction `X,Y,Z` in the robot's base frame: captures with a `robot_pose`, measured with a
    /// calibration that has `tool_from_camera`, are measured in the weld's true cross-section (FORMATS.md §2).
    #[arg(long, value_name = "X,Y,Z", value_parser = direction)]
    pub seam_axis: Option<[f64; 3]>,
}

/// A direction `X,Y,Z`: three finite numbers, not all zero.
pub fn direction(s: &str) -> Result<[f64; 3], String> {
    let v: Vec<f64> = s
        .split(',')
        .map(|x| x.trim().parse::<f64>())
        .collect::<Result<_, _>>()
        .map_err(|e| format!("`{s}`: {e}; expected three numbers X,Y,Z"))?;
    match v.as_slice() {
        [x, y, z] if v.iter().all(|c| c.is_finite()) && v.iter().any(|c| *c != 0.0) => Ok([*x, *y, *z]),
        _ => Err(format!("`{s}` is not a direction; expected three finite numbers X,Y,Z, not all zero")),
    }
}

/// Writes a summary: one JSON object, or its table text.
pub fn summary<T: Serialize>(
    out: &mut dyn Write,
    format: Format,
    value: &T,
    table: impl FnOnce() -> String,
) -> Result<(), CliError> {
    match format {
        Format::Json => writeln!(out, "{}", serde_json::to_string(value)?)?,
        Format::Table => write!(out, "{}", table())?,
    }
    Ok(())
}

/// Writes records ([`write_records`]); true when one of them failed.
pub fn print_records<T: Serialize>(
    out: &mut dyn Write,
    err: &mut dyn Write,
    records: &[Record<T>],
    format: Format,
    columns: &[&str],
) -> Result<bool, CliError> {
    write_records(out, err, records, format, columns)?;
    Ok(!records.iter().all(Record::is_ok))
}

/// Writes each overlay that could not be written as a warning (its
/// measurement stands in the output); true when there was one, which makes
/// the exit status 1.
pub fn overlay_warnings(err: &mut dyn Write, errors: &[String]) -> std::io::Result<bool> {
    for e in errors {
        writeln!(err, "warning: {e}")?;
    }
    Ok(!errors.is_empty())
}

/// [`crate::output::emit`] under a bar: `one` gives each capture's record
/// and the overlays it could not write, warned of as they come (before a
/// table's failed captures). True when a capture failed or a warning was given.
pub(crate) fn emit<T: Serialize>(
    items: Vec<Input<T>>,
    format: Format,
    columns: &[&str],
    out: &mut dyn Write,
    err: &mut dyn Write,
    mut one: impl FnMut(&Path) -> (Record<T>, Vec<String>),
) -> Result<bool, CliError> {
    let bar = Bar::new();
    let mut table_errors = Vec::new();
    let mut warned = Ok(false);
    let failed = crate::output::emit(items, format, columns, &bar, out, &mut table_errors, |p| {
        let (record, warnings) = one(p);
        if let Ok(any) = warned {
            warned = overlay_warnings(err, &warnings).map(|w| any | w);
        }
        record
    })?;
    err.write_all(&table_errors)?;
    drop(bar);
    Ok(failed | warned?)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Serialize)]
    struct Count {
        n: u32,
    }

    #[test]
    fn a_summary_is_one_json_object_or_the_table_text() -> Result<(), CliError> {
        let mut out = Vec::new();
        summary(&mut out, Format::Json, &Count { n: 3 }, || "unused".into())?;
        summary(&mut out, Format::Table, &Count { n: 3 }, || "n = 3\n".into())?;
        assert_eq!(String::from_utf8_lossy(&out), "{\"n\":3}\nn = 3\n");
        Ok(())
    }

    #[test]
    fn warnings_come_as_they_are_found_and_a_tables_errors_after_them() -> Result<(), CliError> {
        let dir = std::env::temp_dir();
        let items: Vec<Input<Count>> = vec![Ok(dir.join("a.png")), Ok(dir.join("b.png"))];
        let (mut out, mut err) = (Vec::new(), Vec::new());
        let failed = emit(items, Format::Table, &["n"], &mut out, &mut err, |p| {
            if p.ends_with("a.png") {
                (Record::ok("a.png", Count { n: 1 }), vec!["a.png: no room for the overlay".into()])
            } else {
                (Record::failed("b.png", "unreadable"), Vec::new())
            }
        })?;
        assert!(failed);
        let err = String::from_utf8_lossy(&err);
        assert_eq!(err, "warning: a.png: no room for the overlay\nerror: b.png: unreadable\n");
        assert!(String::from_utf8_lossy(&out).lines().any(|l| l.starts_with("a.png") && l.ends_with('1')));
        Ok(())
    }

    #[test]
    fn a_usage_error_has_no_source_and_a_failure_keeps_its_own() {
        use std::error::Error as _;
        let u = CliError::usage("bad --ds");
        assert!(u.is_usage() && u.source().is_none() && u.to_string() == "bad --ds");
        let io = std::io::Error::new(std::io::ErrorKind::BrokenPipe, "pipe closed");
        let f = CliError::from(io);
        assert!(!f.is_usage() && f.to_string() == "pipe closed");
        let kind = f.source().and_then(|s| s.downcast_ref::<std::io::Error>()).map(std::io::Error::kind);
        assert_eq!(kind, Some(std::io::ErrorKind::BrokenPipe), "a closed pipe is found behind the error");
        assert!(direction("0,0,0").is_err() && direction("1, 0,0").is_ok() && at_least_one("0").is_err());
    }
}
