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
//!
//! With an overlay directory ([`MultipassTracker::with_overlay`],
//! [`track_dir_with`]) each measured set's borders are drawn on its L3 frame,
//! named after that frame ([`crate::overlay`]); a failed write keeps the record.

use std::path::{Path, PathBuf};
use std::time::Instant;

use data::calib::load_calibration;
use data::capture::{Capture, load_capture};
use features::multipass::{Borders, Frame8, FrameSet8, MultipassDetector, MultipassParams};
use serde::Serialize;

use crate::overlay::{OverlaySink, draw_borders};
use crate::record::Record;
use crate::{InferError, Result};

/// Table columns of the records.
pub const COLUMNS: &[&str] = &["borders_u_px", "layer_hint", "elapsed_us"];
/// Frames in a strobe cycle (L1, L2, L3).
const CYCLE: u64 = 3;
/// Frames of one light a set needs.
const HISTORY: usize = 3;

/// The lights of a stream as sidecars name them: L1, L2 and L3.
pub const LIGHTS: [&str; 3] = ["dls-left", "dls-right", "sls"];

/// Which light lit a frame: 0 L1, 1 L2, 2 L3.
pub fn light_index(name: &str) -> Option<usize> {
    LIGHTS.iter().position(|l| *l == name)
}

/// An 8-bit frame converted once on load (the captures are 8-bit files).
#[derive(Debug, Clone, Default)]
struct Frame8Buf {
    width: usize,
    height: usize,
    data: Vec<u8>,
}

/// A tracker over one stream (a clone of a fresh one is another fresh one,
/// its detector's ray table shared).
#[derive(Debug, Clone)]
pub struct MultipassTracker {
    detector: MultipassDetector,
    /// Last frames of each light: (sequence, path, 8-bit frame), oldest
    /// first; a frame leaving the history lends its buffer to the next.
    history: [Vec<(u64, PathBuf, Frame8Buf)>; 3],
    borders: Borders,
    sets_seen: usize,
    overlay: OverlaySink,
}

impl MultipassTracker {
    /// A tracker for the calibration file `calib`.
    pub fn new(calib: &Path, params: MultipassParams) -> Result<Self> {
        let cal = load_calibration(calib)?;
        let detector = MultipassDetector::new(&cal, params)?;
        Ok(Self {
            detector,
            history: [Vec::new(), Vec::new(), Vec::new()],
            borders: Borders::default(),
            sets_seen: 0,
            overlay: OverlaySink::default(),
        })
    }

    /// Draws each measured set's borders into `dir`, on its L3 frame
    /// (`<stem of the L3 frame>.png`, [`crate::overlay`]).
    pub fn with_overlay(mut self, dir: Option<&Path>) -> Self {
        self.overlay = OverlaySink::new(dir);
        self
    }

    /// The overlays that could not be written since the last call, one sentence each.
    pub fn take_overlay_errors(&mut self) -> Vec<String> {
        self.overlay.take_errors()
    }

    /// Feeds one frame file; returns a record when it closes a frame set (or fails).
    pub fn push_path(&mut self, path: &Path) -> Option<Record<MultipassResult>> {
        let name = path.display().to_string();
        match load_capture(path) {
            Ok(c) => self.push(c, &name),
            Err(e) => Some(Record::failed(name, e)),
        }
    }

    /// Feeds one decoded frame (`name` labels its records).
    pub fn push(&mut self, capture: Capture, name: &str) -> Option<Record<MultipassResult>> {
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
                if let Some((_, l3, f)) = self.history[2].last() {
                    self.overlay.draw(l3, || {
                        let pts: Vec<[f64; 2]> = b.u_px.iter().zip(&b.v_px).map(|(&u, &v)| [u, v]).collect();
                        draw_borders(f.width, f.height, &f.data, &pts)
                    });
                }
                let result = MultipassResult {
                    sequence: seq,
                    borders_u_px: b.u_px.iter().map(|u| (u * 100.0).round() / 100.0).collect(),
                    borders_v_px: b.v_px.clone(),
                    borders_mm: b.mm.clone(),
                    layer_hint: b.layer_hint.clone(),
                    pass_height_mm: b.pass_height_mm.clone(),
                    step_us: StepUs {
                        denoise: b.times.denoise_us.round(),
                        directional: b.times.directional_us.round(),
                        structured: b.times.structured_us.round(),
                        fusion: b.times.fusion_us.round(),
                    },
                    elapsed_us,
                };
                Record::ok(name, result)
            }
        })
    }
}

/// What one frame gave a stream that answers every frame (the station).
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(untagged)]
pub enum MultipassFrame {
    /// The frame closed a frame set: its borders.
    Set(MultipassResult),
    /// The frame was taken into the history without closing a set.
    Held(HeldFrame),
}

/// A frame taken into a stream's history, measured with the set a later
/// L3 frame closes.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct HeldFrame {
    /// Its light (`dls-left`, `dls-right`, `sls`).
    pub light: &'static str,
    /// Its frame number.
    pub sequence: u64,
    /// What the stream waits for before the frame is measured.
    pub waiting_for: String,
}

impl MultipassTracker {
    /// [`MultipassTracker::push`], answering every frame: a frame that
    /// closes no set is [`MultipassFrame::Held`], saying what it waits for.
    pub fn push_each(&mut self, capture: Capture, name: &str) -> Record<MultipassFrame> {
        let sidecar = capture.sidecar.as_ref();
        let light = sidecar.and_then(|s| s.light.as_deref()).and_then(light_index);
        let sequence = sidecar.and_then(|s| s.sequence);
        let Some(r) = self.push(capture, name) else {
            let (Some(li), Some(sequence)) = (light, sequence) else {
                return Record::failed(name, "the frame closed no set and has no light or sequence");
            };
            let waiting_for = if li == 2 {
                format!(
                    "frame set {} of the {HISTORY} a stream fills before its first borders (each set's last {HISTORY} frames of each light)",
                    self.sets_seen
                )
            } else {
                "the sls frame that closes its frame set".to_string()
            };
            let light = LIGHTS.get(li).copied().unwrap_or("sls");
            return Record::ok(name, MultipassFrame::Held(HeldFrame { light, sequence, waiting_for }));
        };
        let capture = r.capture().to_string();
        Record::new(capture, r.into_outcome().map(MultipassFrame::Set))
    }
}

/// The bead borders of one frame set.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MultipassResult {
    /// Sequence number of the L3 frame that closed the set.
    pub sequence: u64,
    /// Border columns at the middle row, left to right (px, 0.01 px).
    pub borders_u_px: Vec<f64>,
    /// Border rows (px).
    pub borders_v_px: Vec<f64>,
    /// Border points in the camera frame (mm), where the laser plane gives one.
    pub borders_mm: Vec<Option<[f64; 3]>>,
    /// Layer of each border, as the fusion guesses it.
    pub layer_hint: Vec<u8>,
    /// Height of each pass (mm).
    pub pass_height_mm: Vec<f64>,
    /// Time of each step (µs).
    pub step_us: StepUs,
    /// Time of the method alone (µs).
    pub elapsed_us: u64,
}

/// Time of each multipass step (µs).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct StepUs {
    /// Arc and spatter removal.
    pub denoise: f64,
    /// Directional-light borders.
    pub directional: f64,
    /// Structured-light borders.
    pub structured: f64,
    /// Fusion.
    pub fusion: f64,
}

/// Tracks the frames of `dir` (sorted by their sidecars' `sequence`) with
/// `calib`, or with the calibration the first sidecar names.
pub fn track_dir(dir: &Path, calib: Option<&Path>, params: MultipassParams) -> Result<Vec<Record<MultipassResult>>> {
    track_dir_with(dir, calib, params, None).map(|(records, _)| records)
}

/// [`track_dir`], drawing each measured set into `overlay` when given;
/// returns the records and the overlays that could not be written.
pub fn track_dir_with(
    dir: &Path,
    calib: Option<&Path>,
    params: MultipassParams,
    overlay: Option<&Path>,
) -> Result<(Vec<Record<MultipassResult>>, Vec<String>)> {
    let paths = data::capture::collect_captures(&[dir.to_path_buf()])?;
    let calib = match calib {
        Some(c) => c.to_path_buf(),
        None => paths
            .iter()
            .find_map(|p| {
                let s = data::capture::load_sidecar(p).ok().flatten()?;
                data::capture::calibration_path(p, &s)
            })
            .ok_or_else(|| InferError::NoCalibration { path: dir.to_path_buf() })?,
    };
    let mut tracker = MultipassTracker::new(&calib, params)?.with_overlay(overlay);
    // Order by sequence without decoding: sidecars only.
    let mut keyed: Vec<(u64, PathBuf)> = paths
        .into_iter()
        .enumerate()
        .map(|(i, p)| {
            let seq = data::capture::load_sidecar(&p).ok().flatten().and_then(|s| s.sequence).unwrap_or(i as u64);
            (seq, p)
        })
        .collect();
    keyed.sort_by(|a, b| a.0.cmp(&b.0).then_with(|| a.1.cmp(&b.1)));
    let mut records = Vec::new();
    let mut last: Option<&(u64, PathBuf)> = None;
    for frame in &keyed {
        match last {
            // Two frames claiming one sequence number: the stream's order is unknown there.
            Some((seq, first)) if *seq == frame.0 => records.push(Record::failed(
                frame.1.display().to_string(),
                format!(
                    "sequence {seq} is also the sequence of {}; each frame of a stream needs its own",
                    first.display()
                ),
            )),
            _ => {
                records.extend(tracker.push_path(&frame.1));
                last = Some(frame);
            }
        }
    }
    Ok((records, tracker.take_overlay_errors()))
}
