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
use features::butt_joint::JointLabel;
use serde::Serialize;

use crate::align::{AlignSession, classify};
use crate::progress::{Progress, Ticker};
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

/// A vessel's verdict.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum VesselVerdict {
    /// Every frame aligned.
    Accept,
    /// A frame misaligned.
    Reject,
}

/// The decision on one vessel.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct VesselResult {
    /// Accept or reject.
    pub verdict: VesselVerdict,
    /// Frames of the vessel.
    pub frames: usize,
    /// Frames classified before the decision.
    pub frames_inspected: usize,
    /// The frame that rejected the vessel.
    pub deciding_frame: Option<String>,
    /// Its probability of `misaligned`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub p_misaligned: Option<f64>,
}

/// Inspects one vessel: frames one at a time, stopping at the first
/// misaligned (reject) or uninspectable (error) frame.
pub fn inspect_vessel(
    session: &mut AlignSession,
    id: &str,
    frames: &[PathBuf],
    calib: Option<&Path>,
) -> Result<Record<VesselResult>> {
    if frames.is_empty() {
        return Ok(Record::failed(id, "no frames; expected the captures of one vessel"));
    }
    for (i, frame) in frames.iter().enumerate() {
        let r = classify(session, std::slice::from_ref(frame), calib, 1)?;
        let Some(rec) = r.into_iter().next() else { continue };
        match rec.into_outcome() {
            Ok(a) if a.class == JointLabel::Misaligned => {
                let result = VesselResult {
                    verdict: VesselVerdict::Reject,
                    frames: frames.len(),
                    frames_inspected: i + 1,
                    deciding_frame: Some(frame.display().to_string()),
                    p_misaligned: Some(a.p_misaligned),
                };
                return Ok(Record::ok(id, result));
            }
            Ok(_) => {}
            Err(why) => {
                return Ok(Record::failed(
                    id,
                    format!(
                        "frame {} ({} of {}) could not be inspected, vessel not accepted: {why}",
                        frame.display(),
                        i + 1,
                        frames.len()
                    ),
                ));
            }
        }
    }
    let result = VesselResult {
        verdict: VesselVerdict::Accept,
        frames: frames.len(),
        frames_inspected: frames.len(),
        deciding_frame: None,
        p_misaligned: None,
    };
    Ok(Record::ok(id, result))
}

/// Inspects every vessel of the inputs (directories or manifests, see the
/// module doc), in order: an input whose vessels cannot be listed becomes
/// an error record and the batch goes on with the next. One `vessels` stage
/// per input is reported to `progress`.
pub fn inspect_inputs(
    session: &mut AlignSession,
    inputs: &[PathBuf],
    calib: Option<&Path>,
    progress: &dyn Progress,
) -> Result<Vec<Record<VesselResult>>> {
    let mut records = Vec::new();
    for input in inputs {
        match vessel_frames(input) {
            Ok(vessels) => {
                let tick = Ticker::new(progress, "vessels", vessels.len());
                for (id, frames) in vessels {
                    records.push(inspect_vessel(session, &id, &frames, calib)?);
                    tick.tick();
                }
            }
            Err(e) => records.push(Record::failed(input.display().to_string(), e)),
        }
    }
    Ok(records)
}
