//! Result records: one per capture, each carrying its pipeline's typed result
//! or the error sentence, printed as JSON Lines (`--format json`) or as a
//! table for people (docs/FORMATS.md §4).
//!
//! The one rule every pipeline passes through: a result with a non-finite
//! number anywhere in it never leaves as `ok: true` ([`Record::new`] turns it
//! into an error record naming the field), since a station acts on verdicts.

use std::io::Write;

use serde::Serialize;
use serde_json::{Map, Value, json};

use crate::finite::first_non_finite;

/// One capture's result: `T` when it succeeded, the error sentence otherwise.
#[derive(Debug, Clone, PartialEq)]
pub struct Record<T> {
    capture: String,
    outcome: Result<T, String>,
}

impl<T: Serialize> Record<T> {
    /// A record from a pipeline's outcome. A result holding a non-finite
    /// number becomes an error record naming the field.
    pub fn new<E: std::fmt::Display>(capture: impl Into<String>, outcome: Result<T, E>) -> Self {
        let capture = capture.into();
        let outcome = match outcome {
            Ok(value) => match first_non_finite(&value) {
                None => Ok(value),
                Some(field) => Err(format!(
                    "the result's `{field}` is not a finite number; no measurement or verdict is given for this capture"
                )),
            },
            Err(e) => Err(e.to_string()),
        };
        Self { capture, outcome }
    }

    /// A successful record (still checked for non-finite numbers).
    pub fn ok(capture: impl Into<String>, value: T) -> Self {
        Self::new::<String>(capture, Ok(value))
    }

    /// The rule applied again, after a result was completed in place.
    pub(crate) fn rechecked(self) -> Self {
        Self::new(self.capture, self.outcome)
    }
}

impl<T> Record<T> {
    /// A failed record.
    pub fn failed(capture: impl Into<String>, error: impl std::fmt::Display) -> Self {
        Self { capture: capture.into(), outcome: Err(error.to_string()) }
    }

    /// The input path, as given.
    pub fn capture(&self) -> &str {
        &self.capture
    }

    /// Whether the capture succeeded.
    pub fn is_ok(&self) -> bool {
        self.outcome.is_ok()
    }

    /// The result, when the capture succeeded.
    pub fn value(&self) -> Option<&T> {
        self.outcome.as_ref().ok()
    }

    /// The result, mutable (a stream completes its frames' results late, then
    /// applies the finite rule again with [`Record::rechecked`]).
    pub(crate) fn value_mut(&mut self) -> Option<&mut T> {
        self.outcome.as_mut().ok()
    }

    /// The error sentence, when the capture failed.
    pub fn error(&self) -> Option<&str> {
        self.outcome.as_ref().err().map(String::as_str)
    }

    /// The outcome, by value.
    pub fn into_outcome(self) -> Result<T, String> {
        self.outcome
    }
}

impl<T: Serialize> Record<T> {
    /// The JSON object: `capture`, `ok`, `error` when failed, then the
    /// result's fields (a result that is not an object goes under `value`).
    pub fn to_json(&self) -> Value {
        let mut m = Map::new();
        m.insert("capture".into(), json!(self.capture));
        m.insert("ok".into(), json!(self.is_ok()));
        match &self.outcome {
            Err(e) => {
                m.insert("error".into(), json!(e));
            }
            Ok(v) => match serde_json::to_value(v) {
                Ok(Value::Object(fields)) => m.extend(fields),
                Ok(other) => {
                    m.insert("value".into(), other);
                }
                Err(e) => {
                    m.insert("ok".into(), json!(false));
                    m.insert("error".into(), json!(format!("the result cannot be written as JSON: {e}")));
                }
            },
        }
        Value::Object(m)
    }
}

impl<T: Serialize> Serialize for Record<T> {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        self.to_json().serialize(s)
    }
}

/// How records are printed (`--format`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "cli", derive(clap::ValueEnum))]
pub enum Format {
    /// Aligned columns.
    #[default]
    Table,
    /// JSON Lines.
    Json,
}

/// Writes one record as a JSON line.
pub fn write_json_line<T: Serialize>(out: &mut dyn Write, record: &Record<T>) -> std::io::Result<()> {
    writeln!(out, "{}", record.to_json())
}

fn cell(v: Option<&Value>) -> String {
    match v {
        Some(Value::Number(n)) if n.is_u64() || n.is_i64() => n.to_string(),
        Some(Value::Number(n)) => n.as_f64().map_or_else(|| n.to_string(), |x| format!("{x:.3}")),
        Some(Value::String(s)) => s.clone(),
        Some(Value::Array(a)) if a.is_empty() => String::new(),
        Some(Value::Null) | None => String::new(),
        Some(v) => v.to_string(),
    }
}

/// Writes records in JSON Lines, or as a table with the given columns. The
/// table's error lines go to `errors` (standard error in the CLI), so that
/// standard output holds the table alone.
pub fn write_records<T: Serialize>(
    out: &mut dyn Write,
    errors: &mut dyn Write,
    records: &[Record<T>],
    format: Format,
    columns: &[&str],
) -> std::io::Result<()> {
    match format {
        Format::Json => {
            for r in records {
                write_json_line(out, r)?;
            }
        }
        Format::Table => {
            let mut rows: Vec<Vec<String>> = Vec::with_capacity(records.len() + 1);
            let mut header = vec!["capture".to_string(), "ok".to_string()];
            header.extend(columns.iter().map(|c| c.to_string()));
            rows.push(header);
            for r in records {
                let json = r.to_json();
                let mut row = vec![r.capture.clone(), if r.is_ok() { "yes".into() } else { "NO".into() }];
                row.extend(columns.iter().map(|c| cell(json.get(*c))));
                rows.push(row);
            }
            let n = rows.first().map_or(0, Vec::len);
            let widths: Vec<usize> =
                (0..n).map(|i| rows.iter().map(|r| r.get(i).map_or(0, String::len)).max().unwrap_or(0)).collect();
            for row in &rows {
                let line: Vec<String> = row.iter().zip(&widths).map(|(c, w)| format!("{c:<w$}")).collect();
                writeln!(out, "{}", line.join("  ").trim_end())?;
            }
            for r in records {
                if let Some(e) = r.error() {
                    writeln!(errors, "error: {}: {e}", r.capture)?;
                }
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Debug, Clone, PartialEq, Serialize)]
    struct Width {
        width_mm: f64,
        verdict: &'static str,
    }

    #[test]
    fn json_lines_carry_capture_ok_and_error() -> Result<(), Box<dyn std::error::Error>> {
        let records = vec![
            Record::ok("a.png", Width { width_mm: 8.0, verdict: "accept" }),
            Record::failed("b.png", "cannot decode"),
        ];
        let (mut buf, mut err) = (Vec::new(), Vec::new());
        write_records(&mut buf, &mut err, &records, Format::Json, &[])?;
        let text = String::from_utf8(buf)?;
        let lines: Vec<Value> = text.lines().map(serde_json::from_str).collect::<Result<_, _>>()?;
        assert_eq!(lines[0]["ok"], json!(true));
        assert_eq!(lines[0]["width_mm"], json!(8.0));
        assert_eq!(lines[1]["ok"], json!(false));
        assert_eq!(lines[1]["error"], json!("cannot decode"));
        assert!(err.is_empty());
        let (mut table, mut err) = (Vec::new(), Vec::new());
        write_records(&mut table, &mut err, &records, Format::Table, &["width_mm", "verdict"])?;
        let t = String::from_utf8(table)?;
        assert!(t.contains("8.000") && t.contains("accept"), "{t}");
        assert!(!t.contains("cannot decode"), "errors go to the error stream, not the table: {t}");
        assert_eq!(String::from_utf8(err)?, "error: b.png: cannot decode\n");
        Ok(())
    }

    #[test]
    fn a_result_with_a_non_finite_number_is_never_ok() {
        let r = Record::ok("nan.png", Width { width_mm: f64::NAN, verdict: "accept" });
        assert!(!r.is_ok());
        assert!(r.value().is_none());
        let e = r.error().unwrap_or_default();
        assert!(e.contains("`width_mm`") && e.contains("not a finite number"), "{e}");
        let j = r.to_json();
        assert_eq!(j["ok"], json!(false));
        assert!(j.get("verdict").is_none(), "no verdict leaves with a NaN: {j}");
        let r = Record::new("inf.png", Ok::<_, String>(Width { width_mm: f64::INFINITY, verdict: "warn" }));
        assert!(!r.is_ok());
        let fine = Record::new("ok.png", Ok::<_, String>(Width { width_mm: 7.5, verdict: "warn" }));
        assert_eq!(fine.value().map(|w| w.width_mm), Some(7.5));
    }
}
