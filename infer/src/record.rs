//! Result records: one per capture, printed as JSON Lines (`--format json`)
//! or as a table for people (FORMATS.md §4).

use std::io::Write;

use serde_json::{Map, Value, json};

/// One capture's result.
#[derive(Debug, Clone, PartialEq)]
pub struct Record {
    /// The input path, as given.
    pub capture: String,
    /// The fields of the result (empty when the capture failed).
    pub fields: Map<String, Value>,
    /// The error sentence when the capture failed.
    pub error: Option<String>,
}

impl Record {
    /// A successful record.
    pub fn ok(capture: impl Into<String>, fields: Map<String, Value>) -> Self {
        Self { capture: capture.into(), fields, error: None }
    }

    /// A failed record.
    pub fn failed(capture: impl Into<String>, error: impl std::fmt::Display) -> Self {
        Self { capture: capture.into(), fields: Map::new(), error: Some(error.to_string()) }
    }

    /// Whether the capture succeeded.
    pub fn is_ok(&self) -> bool {
        self.error.is_none()
    }

    /// The JSON object: `capture`, `ok`, `error` when failed, then the fields.
    pub fn to_json(&self) -> Value {
        let mut m = Map::new();
        m.insert("capture".into(), json!(self.capture));
        m.insert("ok".into(), json!(self.is_ok()));
        if let Some(e) = &self.error {
            m.insert("error".into(), json!(e));
        }
        for (k, v) in &self.fields {
            m.insert(k.clone(), v.clone());
        }
        Value::Object(m)
    }

    /// A number field, if present.
    pub fn number(&self, key: &str) -> Option<f64> {
        self.fields.get(key).and_then(Value::as_f64)
    }

    /// A string field, if present.
    pub fn text(&self, key: &str) -> Option<&str> {
        self.fields.get(key).and_then(Value::as_str)
    }
}

/// How records are printed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Format {
    /// Aligned columns for people.
    #[default]
    Table,
    /// JSON Lines.
    Json,
}

/// Writes records in JSON Lines or as a table with the given columns.
pub fn write_records(out: &mut dyn Write, records: &[Record], format: Format, columns: &[&str]) -> std::io::Result<()> {
    match format {
        Format::Json => {
            for r in records {
                writeln!(out, "{}", r.to_json())?;
            }
        }
        Format::Table => {
            let mut rows: Vec<Vec<String>> = Vec::with_capacity(records.len() + 1);
            let mut header = vec!["capture".to_string(), "ok".to_string()];
            header.extend(columns.iter().map(|c| c.to_string()));
            rows.push(header);
            for r in records {
                let mut row = vec![r.capture.clone(), if r.is_ok() { "yes".into() } else { "NO".into() }];
                for c in columns {
                    row.push(match r.fields.get(*c) {
                        Some(Value::Number(n)) if n.is_u64() || n.is_i64() => n.to_string(),
                        Some(Value::Number(n)) => n.as_f64().map_or_else(|| n.to_string(), |x| format!("{x:.3}")),
                        Some(Value::String(s)) => s.clone(),
                        Some(Value::Array(a)) if a.is_empty() => String::new(),
                        Some(v) => v.to_string(),
                        None => String::new(),
                    });
                }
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
                if let Some(e) = &r.error {
                    writeln!(out, "error: {}: {e}", r.capture)?;
                }
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn json_lines_carry_capture_ok_and_error() -> Result<(), Box<dyn std::error::Error>> {
        let mut f = Map::new();
        f.insert("width_mm".into(), json!(8.0));
        let records = vec![Record::ok("a.png", f), Record::failed("b.png", "cannot decode")];
        let mut buf = Vec::new();
        write_records(&mut buf, &records, Format::Json, &[])?;
        let text = String::from_utf8(buf)?;
        let lines: Vec<Value> = text.lines().map(serde_json::from_str).collect::<Result<_, _>>()?;
        assert_eq!(lines[0]["ok"], json!(true));
        assert_eq!(lines[0]["width_mm"], json!(8.0));
        assert_eq!(lines[1]["ok"], json!(false));
        assert_eq!(lines[1]["error"], json!("cannot decode"));
        let mut table = Vec::new();
        write_records(&mut table, &records, Format::Table, &["width_mm"])?;
        let t = String::from_utf8(table)?;
        assert!(t.contains("8.000") && t.contains("error: b.png: cannot decode"));
        Ok(())
    }
}
