//! The vessel decision of Cruz et al. (2020) §2.2: the frames of one vessel
//! (the paper takes 60, at 6° steps) are classified one at a time, in order;
//! the first misaligned frame rejects the vessel and stops its inspection,
//! otherwise the vessel is accepted. A frame that cannot be inspected (no
//! stripe, unreadable) also stops it: the vessel gets the verdict `error`,
//! since an uninspected joint cannot be accepted.
//!
//! Input: a directory of one vessel's frames (ordered by the sidecar's
//! `sequence`, then by name), or a `manifest.csv` with the columns `path` and
//! `vessel` (plain comma-separated, no quoted fields; frames in row order).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use data::capture::{collect_captures, load_sidecar};
use serde_json::{Map, json};

use crate::align::{AlignSession, class_of, classify};
use crate::record::Record;
use crate::{InferError, Result};

/// Table columns of `infer vessel` records.
pub const VESSEL_COLUMNS: &[&str] = &["verdict", "frames_inspected", "frames", "deciding_frame"];

/// The vessels of an input: `(vessel id, frames in order)`.
pub fn vessel_frames(input: &Path) -> Result<Vec<(String, Vec<PathBuf>)>> {
    if input.is_file() {
        return manifest_vessels(input);
    }
    let manifest = input.join("manifest.csv");
    if manifest.is_file() && has_vessel_column(&manifest)? {
        return manifest_vessels(&manifest);
    }
    let mut frames: Vec<(u64, PathBuf)> = collect_captures(&[input.to_path_buf()])?
        .into_iter()
        .map(|p| (load_sidecar(&p).ok().flatten().and_then(|s| s.sequence).unwrap_or(u64::MAX), p))
        .collect();
    frames.sort();
    Ok(vec![(input.display().to_string(), frames.into_iter().map(|(_, p)| p).collect())])
}

fn read(path: &Path) -> Result<String> {
    std::fs::read_to_string(path).map_err(|e| InferError::Data(data::DataError::Io { path: path.into(), source: e }))
}

fn has_vessel_column(manifest: &Path) -> Result<bool> {
    Ok(read(manifest)?.lines().next().is_some_and(|h| h.split(',').any(|c| c.trim() == "vessel")))
}

fn manifest_vessels(manifest: &Path) -> Result<Vec<(String, Vec<PathBuf>)>> {
    let text = read(manifest)?;
    let bad = |problem: String| InferError::Data(data::DataError::Parse { path: manifest.to_path_buf(), problem });
    let mut lines = text.lines().enumerate().filter(|(_, l)| !l.trim().is_empty());
    let (_, header) = lines.next().ok_or_else(|| bad("empty; expected a header with `path` and `vessel`".into()))?;
    let cols: Vec<&str> = header.split(',').map(str::trim).collect();
    let find = |name: &str| {
        cols.iter()
            .position(|c| *c == name)
            .ok_or_else(|| bad(format!("header `{header}` has no column `{name}`; expected at least `path,vessel`")))
    };
    let (ip, iv) = (find("path")?, find("vessel")?);
    let dir = manifest.parent().unwrap_or(Path::new("."));
    let mut order: Vec<String> = Vec::new();
    let mut by: BTreeMap<String, Vec<PathBuf>> = BTreeMap::new();
    for (n, line) in lines {
        let cells: Vec<&str> = line.split(',').map(str::trim).collect();
        let (Some(p), Some(v)) = (cells.get(ip), cells.get(iv)) else {
            return Err(bad(format!("line {}: expected {} fields like the header", n + 1, cols.len())));
        };
        if p.is_empty() || v.is_empty() {
            return Err(bad(format!("line {}: empty `path` or `vessel`", n + 1)));
        }
        if !by.contains_key(*v) {
            order.push(v.to_string());
        }
        by.entry(v.to_string()).or_default().push(dir.join(p));
    }
    Ok(order.into_iter().filter_map(|v| by.remove(&v).map(|f| (v, f))).collect())
}

/// Inspects one vessel: frames one at a time, stopping at the first
/// misaligned (reject) or uninspectable (error) frame.
pub fn inspect_vessel(
    session: &mut AlignSession,
    id: &str,
    frames: &[PathBuf],
    calib: Option<&Path>,
) -> Result<Record> {
    if frames.is_empty() {
        return Ok(Record::failed(id, "no frames; expected the captures of one vessel"));
    }
    let mut inspected = 0;
    for frame in frames {
        let r = classify(session, std::slice::from_ref(frame), calib, 1)?;
        inspected += 1;
        let Some(rec) = r.into_iter().next() else { continue };
        let mut f = Map::new();
        f.insert("frames".into(), json!(frames.len()));
        f.insert("frames_inspected".into(), json!(inspected));
        f.insert("deciding_frame".into(), json!(frame.display().to_string()));
        match class_of(&rec) {
            Some(("misaligned", p)) => {
                f.insert("verdict".into(), json!("reject"));
                f.insert("p_misaligned".into(), json!(p));
                return Ok(Record::ok(id, f));
            }
            Some(_) => {}
            None => {
                let why = rec.error.unwrap_or_default();
                return Ok(Record {
                    capture: id.to_string(),
                    fields: f,
                    error: Some(format!(
                        "frame {} could not be inspected, vessel not accepted: {why}",
                        frame.display()
                    )),
                });
            }
        }
    }
    let mut f = Map::new();
    f.insert("verdict".into(), json!("accept"));
    f.insert("frames".into(), json!(frames.len()));
    f.insert("frames_inspected".into(), json!(inspected));
    f.insert("deciding_frame".into(), serde_json::Value::Null);
    Ok(Record::ok(id, f))
}
