//! The edge between the pipelines and a terminal or a station: files and
//! directories turned into captures ([`expand_inputs`]), and records written
//! as they come ([`emit`]): JSON Lines one per capture, as soon as it is
//! measured (a station reads them live), or a table at the end with its
//! errors on the error stream (FORMATS.md §4).

use std::io::Write;
use std::path::{Path, PathBuf};

use data::capture::collect_captures;
use serde::Serialize;

use crate::progress::Progress;
use crate::record::{Format, Record, write_json_line, write_records};

/// A capture to run, or the error record of an input that could not be read.
pub type Input<T> = std::result::Result<PathBuf, Record<T>>;

/// Files and directories to captures: a directory expands to its images in
/// name order; a directory that cannot be listed becomes an error record,
/// like any bad capture, so that a batch goes on with the next input. A
/// file is passed on as it is (reading it is the pipeline's work).
pub fn expand_inputs<T>(inputs: &[PathBuf]) -> Vec<Input<T>> {
    let mut items = Vec::new();
    for input in inputs {
        if input.is_dir() {
            match collect_captures(std::slice::from_ref(input)) {
                Ok(paths) => items.extend(paths.into_iter().map(Ok)),
                Err(e) => items.push(Err(Record::failed(input.display().to_string(), e))),
            }
        } else {
            items.push(Ok(input.clone()));
        }
    }
    items
}

/// Runs `one` on each capture and writes the records: JSON Lines to `out`
/// as they come, or at the end a table to `out` with the failed captures on
/// `errors`. Reports one `measure` stage to `progress`. Returns whether any
/// capture failed (the exit status tells).
pub fn emit<T: Serialize>(
    items: Vec<Input<T>>,
    format: Format,
    columns: &[&str],
    progress: &dyn Progress,
    out: &mut dyn Write,
    errors: &mut dyn Write,
    mut one: impl FnMut(&Path) -> Record<T>,
) -> std::io::Result<bool> {
    let mut failed = false;
    let mut table = Vec::new();
    progress.stage("measure", items.len());
    for (done, item) in items.into_iter().enumerate() {
        let r = match item {
            Ok(p) => one(&p),
            Err(r) => r,
        };
        progress.set(done + 1);
        failed |= !r.is_ok();
        if format == Format::Json {
            write_json_line(out, &r)?;
        } else {
            table.push(r);
        }
    }
    if format == Format::Table {
        write_records(out, errors, &table, format, columns)?;
    }
    Ok(failed)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::progress::NoProgress;

    #[derive(Serialize)]
    struct Size {
        bytes: u64,
    }

    fn size(p: &Path) -> Record<Size> {
        Record::new(p.display().to_string(), std::fs::metadata(p).map(|m| Size { bytes: m.len() }))
    }

    #[test]
    fn json_lines_come_one_per_capture_and_a_missing_file_is_a_failed_record() -> Result<(), Box<dyn std::error::Error>>
    {
        let dir = tempfile::tempdir()?;
        let a = dir.path().join("a.png");
        std::fs::write(&a, b"12345")?;
        let missing = dir.path().join("missing.png");
        let items = expand_inputs::<Size>(&[a.clone(), missing]);
        assert_eq!(items.len(), 2);
        let (mut out, mut err) = (Vec::new(), Vec::new());
        let failed = emit(items, Format::Json, &["bytes"], &NoProgress, &mut out, &mut err, size)?;
        assert!(failed, "a missing file is a failed capture");
        let text = String::from_utf8(out)?;
        let lines: Vec<serde_json::Value> = text.lines().map(serde_json::from_str).collect::<Result<_, _>>()?;
        assert_eq!(lines.len(), 2, "{text}");
        assert_eq!(lines[0]["bytes"], 5, "{text}");
        assert_eq!(lines[1]["ok"], false, "{text}");
        assert!(err.is_empty(), "JSON Lines keep errors in the records");
        Ok(())
    }

    #[test]
    fn a_table_puts_the_failed_captures_on_the_error_stream() -> Result<(), Box<dyn std::error::Error>> {
        let dir = tempfile::tempdir()?;
        let a = dir.path().join("a.png");
        std::fs::write(&a, b"123")?;
        let items = vec![Ok(a), Ok(dir.path().join("gone.png"))];
        let (mut out, mut err) = (Vec::new(), Vec::new());
        let failed = emit(items, Format::Table, &["bytes"], &NoProgress, &mut out, &mut err, size)?;
        assert!(failed);
        let (out, err) = (String::from_utf8(out)?, String::from_utf8(err)?);
        let row = out.lines().find(|l| l.contains("a.png")).unwrap_or_default();
        assert!(row.contains("yes") && row.trim_end().ends_with('3'), "table: {out}");
        assert!(err.contains("gone.png") && !err.contains("a.png"), "the error stream holds the failed capture: {err}");
        Ok(())
    }
}
