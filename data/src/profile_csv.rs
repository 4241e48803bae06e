//! Laser-profile CSV files (FORMATS.md §2 "Laser profiles"): a header with
//! `x_mm` and `z_mm` (in any position, extra columns allowed), then one point
//! per line in order along the laser line. A non-finite value or an empty cell
//! is a missing point (`None`), not an error. Also the small CSV record
//! splitter the dataset manifest uses.

use std::path::Path;

use crate::error::write_file;
use crate::{DataError, Result};

/// Decimal places written for coordinates (well below a micrometre).
const DECIMALS: usize = 6;

/// Splits one CSV line into fields: comma-separated, whitespace around a
/// field trimmed, a field in double quotes may contain commas and `""` for a
/// quote. Quoted fields spanning lines are not supported.
pub(crate) fn split_record(line: &str) -> std::result::Result<Vec<String>, String> {
    let mut fields = Vec::new();
    let mut chars = line.trim_end_matches(['\r', '\n']).chars().peekable();
    loop {
        while chars.next_if(|c| *c == ' ' || *c == '\t').is_some() {}
        let mut field = String::new();
        if chars.next_if_eq(&'"').is_some() {
            loop {
                match chars.next() {
                    Some('"') if chars.next_if_eq(&'"').is_some() => field.push('"'),
                    Some('"') => break,
                    Some(c) => field.push(c),
                    None => return Err("unterminated quoted field".into()),
                }
            }
            while chars.next_if(|c| *c == ' ' || *c == '\t').is_some() {}
            match chars.next() {
                None => {
                    fields.push(field);
                    return Ok(fields);
                }
                Some(',') => fields.push(field),
                Some(c) => return Err(format!("unexpected `{c}` after a quoted field")),
            }
        } else {
            loop {
                match chars.next() {
                    None => {
                        fields.push(field.trim_end().to_string());
                        return Ok(fields);
                    }
                    Some(',') => break,
                    Some(c) => field.push(c),
                }
            }
            fields.push(field.trim_end().to_string());
        }
    }
}

/// Non-empty lines of a CSV text with their 1-based line numbers; a leading
/// byte-order mark is dropped.
pub(crate) fn csv_lines(text: &str) -> impl Iterator<Item = (usize, &str)> {
    let text = text.strip_prefix('\u{feff}').unwrap_or(text);
    text.lines().enumerate().map(|(i, l)| (i + 1, l)).filter(|(_, l)| !l.trim().is_empty())
}

/// Parses one coordinate: empty or non-finite → `None`, malformed → error.
fn coordinate(cell: &str) -> std::result::Result<Option<f64>, String> {
    if cell.is_empty() {
        return Ok(None);
    }
    match cell.parse::<f64>() {
        Ok(x) => Ok(x.is_finite().then_some(x)),
        Err(_) => Err(format!("`{cell}` is not a number")),
    }
}

/// Parses profile CSV text; `origin` names the file in errors.
pub fn parse_profile_csv(text: &str, origin: &Path) -> Result<Vec<Option<[f64; 2]>>> {
    let mut lines = csv_lines(text);
    let Some((header_line, header)) = lines.next() else {
        return Err(DataError::parse(origin, "empty file; expected a header with x_mm,z_mm"));
    };
    let columns = split_record(header).map_err(|e| DataError::parse(origin, format!("line {header_line}: {e}")))?;
    let find = |name: &str| {
        columns.iter().position(|c| c == name).ok_or_else(|| {
            DataError::parse(
                origin,
                format!(
                    "line {header_line}: header has no column `{name}`; expected x_mm and z_mm, found `{}`",
                    columns.join(",")
                ),
            )
        })
    };
    let (ix, iz) = (find("x_mm")?, find("z_mm")?);
    let mut points = Vec::new();
    for (line, record) in lines {
        let cells = split_record(record).map_err(|e| DataError::parse(origin, format!("line {line}: {e}")))?;
        let cell = |i: usize, name: &str| {
            cells.get(i).map(String::as_str).ok_or_else(|| {
                DataError::parse(origin, format!("line {line}: {} fields, no value for `{name}`", cells.len()))
            })
        };
        let parse = |i: usize, name: &str| {
            coordinate(cell(i, name)?)
                .map_err(|e| DataError::parse(origin, format!("line {line}, column `{name}`: {e}")))
        };
        let (x, z) = (parse(ix, "x_mm")?, parse(iz, "z_mm")?);
        points.push(x.zip(z).map(|(x, z)| [x, z]));
    }
    if points.is_empty() {
        return Err(DataError::parse(origin, "no points after the header"));
    }
    Ok(points)
}

/// Reads and parses a profile CSV file.
pub fn read_profile_csv(path: &Path) -> Result<Vec<Option<[f64; 2]>>> {
    let text = std::fs::read_to_string(path).map_err(|e| DataError::io(path, e))?;
    parse_profile_csv(&text, path)
}

/// Writes a profile CSV with the header `x_mm,z_mm` and 6 decimals; missing
/// (or non-finite) points are written as `nan,nan`. Creates missing parent
/// directories.
pub fn write_profile_csv(path: &Path, points: &[Option<[f64; 2]>]) -> Result<()> {
    use std::fmt::Write as _;
    let mut text = String::with_capacity(16 + points.len() * 24);
    text.push_str("x_mm,z_mm\n");
    for p in points {
        match p {
            Some([x, z]) if x.is_finite() && z.is_finite() => {
                let _ = writeln!(text, "{x:.DECIMALS$},{z:.DECIMALS$}");
            }
            _ => text.push_str("nan,nan\n"),
        }
    }
    write_file(path, text.as_bytes())
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::PathBuf;

    type TestResult = std::result::Result<(), Box<dyn std::error::Error>>;

    fn err_of(text: &str) -> String {
        parse_profile_csv(text, Path::new("p.csv")).err().map(|e| e.to_string()).unwrap_or_default()
    }

    #[test]
    fn profile_csv_reads_nan_lines_and_extra_columns() -> TestResult {
        let text = "\u{feff}index,z_mm,intensity,x_mm\r\n\
                    0,100.5,12,-3.25\r\n\
                    1,nan,0,-3.0\r\n\
                    \r\n\
                    2,101.0,9,inf\r\n\
                    3,,0,-2.5\r\n\
                    4,NaN,0,\r\n\
                    5,\"99.75\",3,-2.0\r\n\
                    6,1e2,3,-1.5\r\n";
        let pts = parse_profile_csv(text, Path::new("p.csv"))?;
        assert_eq!(pts, vec![Some([-3.25, 100.5]), None, None, None, None, Some([-2.0, 99.75]), Some([-1.5, 100.0])]);
        Ok(())
    }

    #[test]
    fn profile_csv_errors_name_the_line() {
        let e = err_of("x_mm,z_mm\n1.0,2.0\n1.5,abc\n");
        assert!(e.contains("p.csv") && e.contains("line 3") && e.contains("z_mm"), "{e}");
        let e = err_of("x,z_mm\n1,2\n");
        assert!(e.contains("`x_mm`"), "{e}");
        let e = err_of("x_mm,z_mm\n");
        assert!(e.contains("no points"), "{e}");
        let e = err_of("");
        assert!(e.contains("header"), "{e}");
        let e = err_of("x_mm,z_mm\n1.0,2.0\n3.0\n");
        assert!(e.contains("line 3"), "{e}");
        let e = err_of("x_mm,z_mm\n\"1.0,2.0\n");
        assert!(e.contains("line 2") && e.contains("unterminated"), "{e}");
    }

    #[test]
    fn profile_csv_round_trips() -> TestResult {
        let dir = std::env::temp_dir().join(format!(
            "weldsight-profile-{}-{}",
            std::process::id(),
            std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_nanos())
        ));
        let path: PathBuf = dir.join("sub/profile.csv");
        let pts = vec![Some([-1.234_567, 80.5]), None, Some([f64::NAN, 3.0]), Some([2.0, 81.000_001])];
        write_profile_csv(&path, &pts)?;
        let text = std::fs::read_to_string(&path)?;
        assert_eq!(text, "x_mm,z_mm\n-1.234567,80.500000\nnan,nan\nnan,nan\n2.000000,81.000001\n");
        let back = read_profile_csv(&path)?;
        assert_eq!(back, vec![Some([-1.234_567, 80.5]), None, None, Some([2.0, 81.000_001])]);
        assert!(matches!(read_profile_csv(&dir.join("none.csv")), Err(DataError::Io { .. })));
        std::fs::remove_dir_all(&dir).ok();
        Ok(())
    }

    #[test]
    fn profile_csv_splits_quoted_records() {
        assert_eq!(
            split_record(r#" a , "b, c" ,"say ""hi""",,"#),
            Ok(vec!["a".into(), "b, c".into(), "say \"hi\"".into(), String::new(), String::new()])
        );
        assert!(split_record(r#""a"x"#).is_err());
    }
}
