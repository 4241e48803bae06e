//! The multi-pass tracking runtime: a stream of strobed frames (L1 `dls-left`,
//! L2 `dls-right`, L3 `sls`, named by each sidecar's `light`) in, one
//! [`Record`] per frame set out, with `borders_u_px`, `borders_mm`,
//! `layer_hint`, `pass_height_mm`, the step times and `elapsed_us`
//! (the method alone, decoding excluded). Each frame is narrowed to
//! 8 bits once on load (the captures are 8-bit files) into a reused buffer.
//!
//! A frame set closes at each L3 frame and holds the last three frames of
//! each light (papers/multipass-fusion-zeng.txt §4, Eq. 1–2). The first sets
//! of a stream only fill that history (two L3 frames, no record). A frame
//! without a light, a set missing frames of a light, frames of another size
//! than the calibration and a set saturated by the arc each yield an error
//! record naming the frame set and the stream goes on.

use std::path::{Path, PathBuf};
use std::time::Instant;

use data::calib::load_calibration;
use data::capture::{Capture, load_capture};
use features::multipass::{Borders, Frame8, FrameSet8, MultipassDetector, MultipassParams};
use serde_json::{Map, json};

use crate::record::Record;
use crate::{InferError, Result};

/// Table columns of the records.
pub const COLUMNS: &[&str] = &["borders_u_px", "layer_hint", "elapsed_us"];
/// Frames in a strobe cycle (L1, L2, L3).
const CYCLE: u64 = 3;
/// Frames of one light a set needs.
const HISTORY: usize = 3;

/// Which light lit a frame: 0 L1, 1 L2, 2 L3.
fn light_index(name: &str) -> Option<usize> {
    match name {
        "dls-left" => Some(0),
        "dls-right" => Some(1),
        "sls" => Some(2),
        _ => None,
    }
}

/// An 8-bit frame converted once on load (the captures are 8-bit files).
#[derive(Debug, Default)]
struct Frame8Buf {
    width: usize,
    height: usize,
    data: Vec<u8>,
}

/// A tracker over one stream.
#[derive(Debug)]
pub struct MultipassTracker {
    detector: MultipassDetector,
    /// Last frames of each light: (sequence, path, 8-bit frame), oldest
    /// first; a frame leaving the history lends its buffer to the next.
    history: [Vec<(u64, PathBuf, Frame8Buf)>; 3],
    borders: Borders,
    sets_seen: usize,
}

impl MultipassTracker {
    /// A tracker for the calibration file `calib`.
    pub fn new(calib: &Path, params: MultipassParams) -> Result<Self> {
        let cal = load_calibration(calib)?;
        let detector = MultipassDetector::new(&cal, params)?;
        Ok(Self { detector, history: [Vec::new(), Vec::new(), Vec::new()], borders: Borders::default(), sets_seen: 0 })
    }

    /// Feeds one frame file; returns a record when it closes a frame set (or fails).
    pub fn push_path(&mut self, path: &Path) -> Option<Record> {
        let name = path.display().to_string();
        match load_capture(path) {
            Ok(c) => self.push(c, &name),
            Err(e) => Some(Record::failed(name, e)),
        }
    }

    /// Feeds one decoded frame (`name` labels its records).
    pub fn push(&mut self, capture: Capture, name: &str) -> Option<Record> {
        let Some(sidecar) = capture.sidecar.as_ref() else {
            return Some(Record::failed(name, "no sidecar; a multipass frame needs one naming its `light`"));
        };
        let Some(light) = sidecar.light.as_deref() else {
            return Some(Record::failed(name, "the sidecar has no `light`; expected dls-left, dls-right or sls"));
        };
        let Some(li) = light_index(light) else {
            return Some(Record::failed(
                name,
                format!("light `{light}` is not a multipass light; expected dls-left, dls-right or sls"),
            ));
        };
        let Some(seq) = sidecar.sequence else {
            return Some(Record::failed(name, "the sidecar has no `sequence`; a stream needs frame numbers"));
        };
        let hist = &mut self.history[li];
        let mut buf = if hist.len() >= HISTORY { hist.remove(0).2 } else { Frame8Buf::default() };
        let img = &capture.image;
        (buf.width, buf.height) = (img.width(), img.height());
        buf.data.clear();
        buf.data.extend(img.data().iter().map(|&p| ((u32::from(p) + 128) / 257) as u8));
        hist.push((seq, capture.path.clone(), buf));
        if li != 2 {
            return None;
        }
        self.sets_seen += 1;
        // Each light's three frames must be the ones of the last three strobe cycles.
        let oldest = seq.saturating_sub(CYCLE * HISTORY as u64 - 1);
        let complete =
            self.history.iter().all(|h| h.len() == HISTORY && h.iter().all(|(s, _, _)| *s >= oldest && *s <= seq));
        if !complete {
            if self.sets_seen < HISTORY && seq < CYCLE * HISTORY as u64 {
                return None;
            }
            let missing: Vec<&str> = ["dls-left", "dls-right", "sls"]
                .iter()
                .zip(&self.history)
                .filter(|(_, h)| !(h.len() == HISTORY && h.iter().all(|(s, _, _)| *s >= oldest && *s <= seq)))
                .map(|(n, _)| *n)
                .collect();
            return Some(Record::failed(
                name,
                format!(
                    "frame set ending at sequence {seq}: missing {} frame(s) among sequences {oldest}..={seq}; expected 3 of each light",
                    missing.join(" and ")
                ),
            ));
        }
        let img = |l: usize, i: usize| {
            self.history[l].get(i).map(|(_, _, g)| Frame8 { width: g.width, height: g.height, data: &g.data })
        };
        let (Some(a1), Some(b1), Some(c1), Some(a2), Some(b2), Some(c2), Some(a3), Some(b3), Some(c3)) =
            (img(0, 0), img(0, 1), img(0, 2), img(1, 0), img(1, 1), img(1, 2), img(2, 0), img(2, 1), img(2, 2))
        else {
            return Some(Record::failed(name, "frame history is incomplete"));
        };
        let set = FrameSet8 { l1: [a1, b1, c1], l2: [a2, b2, c2], l3: [a3, b3, c3] };
        let t0 = Instant::now();
        let r = self.detector.detect8(&set, &mut self.borders);
        let elapsed_us = t0.elapsed().as_micros() as u64;
        Some(match r {
            Err(e) => Record::failed(name, format!("frame set ending at sequence {seq}: {}", InferError::from(e))),
            Ok(()) => {
                let b = &self.borders;
                let mut f = Map::new();
                f.insert("sequence".into(), json!(seq));
                f.insert(
                    "borders_u_px".into(),
                    json!(b.u_px.iter().map(|u| (u * 100.0).round() / 100.0).collect::<Vec<_>>()),
                );
                f.insert("borders_v_px".into(), json!(b.v_px));
                f.insert("borders_mm".into(), json!(b.mm));
                f.insert("layer_hint".into(), json!(b.layer_hint));
                f.insert("pass_height_mm".into(), json!(b.pass_height_mm));
                f.insert(
                    "step_us".into(),
                    json!({
                        "denoise": b.times.denoise_us.round(),
                        "directional": b.times.directional_us.round(),
                        "structured": b.times.structured_us.round(),
                        "fusion": b.times.fusion_us.round(),
                    }),
                );
                f.insert("elapsed_us".into(), json!(elapsed_us));
                Record::ok(name, f)
            }
        })
    }
}

/// Tracks the frames of `dir` (sorted by their sidecars' `sequence`) with `calib`.
pub fn track_dir(dir: &Path, calib: &Path, params: MultipassParams) -> Result<Vec<Record>> {
    let paths = data::capture::collect_captures(&[dir.to_path_buf()])?;
    let mut tracker = MultipassTracker::new(calib, params)?;
    // Order by sequence without decoding: sidecars only.
    let mut keyed: Vec<(u64, PathBuf)> = paths
        .into_iter()
        .enumerate()
        .map(|(i, p)| {
            let seq = data::capture::load_sidecar(&p).ok().flatten().and_then(|s| s.sequence).unwrap_or(i as u64);
            (seq, p)
        })
        .collect();
    keyed.sort_by_key(|(s, _)| *s);
    Ok(keyed.iter().filter_map(|(_, p)| tracker.push_path(p)).collect())
}

/// Border accuracy of records against their frames' sidecar truth.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct BorderScore {
    /// Frame sets scored (failed sets count their truth as missed).
    pub sets: usize,
    /// Truth borders.
    pub truth: usize,
    /// Detected borders.
    pub detected: usize,
    /// Detections matched to a truth border within [`MATCH_PX`].
    pub matched: usize,
    /// 3-D errors of the matched borders (mm), sorted.
    pub errors_mm: Vec<f64>,
}

/// A detection matches a truth border within this many columns.
pub const MATCH_PX: f64 = 25.0;

impl BorderScore {
    /// Scores `records` (from [`track_dir`]); records without truth are skipped.
    pub fn of(records: &[Record]) -> Self {
        let mut s = Self::default();
        for r in records {
            let truth = data::capture::load_sidecar(Path::new(&r.capture)).ok().flatten().and_then(|c| c.truth);
            let Some(t) = truth else { continue };
            let nums = |v: &serde_json::Value| -> Vec<f64> {
                v.as_array().map(|a| a.iter().filter_map(serde_json::Value::as_f64).collect()).unwrap_or_default()
            };
            let tu = nums(&t["borders_u_px"]);
            let tm: Vec<Vec<f64>> =
                t["borders_mm"].as_array().map(|a| a.iter().map(nums).collect()).unwrap_or_default();
            s.sets += 1;
            s.truth += tu.len();
            if !r.is_ok() {
                continue;
            }
            let du = r.fields.get("borders_u_px").map(nums).unwrap_or_default();
            let dm: Vec<Vec<f64>> = r
                .fields
                .get("borders_mm")
                .and_then(|v| v.as_array())
                .map(|a| a.iter().map(nums).collect())
                .unwrap_or_default();
            s.detected += du.len();
            let mut used = vec![false; du.len()];
            for (i, u) in tu.iter().enumerate() {
                let best = du
                    .iter()
                    .enumerate()
                    .filter(|(j, _)| !used.get(*j).copied().unwrap_or(true))
                    .min_by(|a, b| (a.1 - u).abs().total_cmp(&(b.1 - u).abs()));
                if let Some((j, d)) = best
                    && (d - u).abs() < MATCH_PX
                    && let (Some(p), Some(q)) = (dm.get(j), tm.get(i))
                    && p.len() == 3
                    && q.len() == 3
                {
                    if let Some(x) = used.get_mut(j) {
                        *x = true;
                    }
                    s.matched += 1;
                    s.errors_mm.push(p.iter().zip(q).map(|(a, b)| (a - b) * (a - b)).sum::<f64>().sqrt());
                }
            }
        }
        s.errors_mm.sort_by(f64::total_cmp);
        s
    }

    /// A one-line summary: median and max error, recall, false borders.
    pub fn line(&self) -> String {
        let med = self.errors_mm.get(self.errors_mm.len() / 2).copied().unwrap_or(f64::NAN);
        let max = self.errors_mm.last().copied().unwrap_or(f64::NAN);
        format!(
            "{} sets, {} borders: 3-D error median {med:.3} mm, max {max:.3} mm; recall {:.1} %, false borders {:.1} %",
            self.sets,
            self.truth,
            100.0 * self.matched as f64 / self.truth.max(1) as f64,
            100.0 * (self.detected - self.matched) as f64 / self.detected.max(1) as f64
        )
    }
}
