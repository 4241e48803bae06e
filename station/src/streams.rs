//! The stream sources (narrow-butt, multipass): frames whose measurement
//! needs the frames before them, so that the workers, which run captures in
//! parallel, must take a stream source's frames one at a time and in order.
//!
//! Each queued frame of a stream source takes a turn when it is queued (the
//! queue's order); a worker that dequeues it decodes it, waits for that
//! turn, measures the frame with the state the earlier frames left, and
//! passes the turn on before the result is committed (the commits still share the store's
//! group commits). Every dequeued frame passes its turn on, whatever it
//! gives, so the next is never left waiting.
//!
//! A source keeps one stream per part (captures without a `part` share one):
//! a new part is a new weld, and its stream starts empty. At most
//! [`MAX_STREAMS`] streams are kept per source, the least recently used one
//! forgotten first. The state lives in memory only: after a restart a
//! stream starts again (a narrow-butt USLS frame is answered without its 3-D
//! point until a laser frame has come, a multipass stream fills its history
//! again), and a capture committed before the restart is answered from the
//! store as before.
//!
//! - narrow-butt ([`infer::narrow_butt::NarrowButtStream`]): a USLS frame's
//!   groove is put on the planes of the laser frames before it, extrapolated
//!   in the frame number, so its result is the one `weldsight track
//!   narrow-butt` gives it on the frames up to it (the station cannot wait
//!   for the next laser frame). A groove placed in 3-D is an accepted frame
//!   of its part; one found without a plane warns; a laser frame is pending.
//! - multipass ([`infer::multipass::MultipassTracker`]): an L3 frame closing
//!   a frame set gives the set's borders, an accepted frame of its part;
//!   every other frame is answered as held (pending) with what it waits for.

use std::collections::hash_map::Entry;
use std::collections::{HashMap, VecDeque};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Condvar, Mutex, MutexGuard, PoisonError};
use std::time::{Duration, Instant};

use data::capture::{Capture, Sidecar, decode_image_bytes};
use features::image::GrayImage;
use features::narrow_butt::cross_laser::StripeLine;
use image::RgbImage;
use infer::multipass::{MultipassFrame, MultipassTracker};
use infer::narrow_butt::{FrameResult, Light, NarrowButtStream, StreamOptions};
use infer::record::Record;
use serde_json::Value;

use crate::config::{SourceConfig, SourceKind};
use crate::engine::Refusal;
use crate::parts::FrameVerdict;
use crate::{Result, StationError};

/// Streams kept per source (one per part).
pub const MAX_STREAMS: usize = 32;
/// Frame numbers a stream remembers, to refuse a frame number given twice.
const SEEN_SEQUENCES: usize = 64;

/// What a stream frame's detections need to be drawn later (the page's overlay).
#[derive(Debug, Clone)]
pub enum Drawing {
    /// A USLS frame's groove: its centre and width per row.
    Groove {
        /// Centre column per row.
        centres: Vec<Option<f64>>,
        /// Width per row (px).
        widths: Vec<Option<f64>>,
    },
    /// A laser frame's two stripes.
    CrossLaser(Vec<StripeLine>),
    /// A frame set's border points (u, v) on its L3 frame.
    Borders(Vec<[f64; 2]>),
}

impl Drawing {
    /// The frame with the detections drawn over it.
    pub fn render(&self, img: &GrayImage) -> RgbImage {
        match self {
            Self::Groove { centres, widths } => infer::overlay::draw_groove(img, centres, widths),
            Self::CrossLaser(lines) => infer::overlay::draw_cross_laser(img, lines),
            Self::Borders(points) => infer::overlay::draw_borders(img.width(), img.height(), &img.to_u8(), points),
        }
    }
}

/// A stream frame's outcome.
#[derive(Debug)]
pub struct StreamOutput {
    /// The §4 result object.
    pub result: Value,
    /// How the frame counts for its part.
    pub frame: FrameVerdict,
    /// What to draw on the page.
    pub drawing: Option<Drawing>,
    /// Time of the measurement alone (the wait for the turn excluded).
    pub spent: Duration,
}

#[derive(Clone)]
enum Tracker {
    NarrowButt(Box<NarrowButtStream>),
    Multipass(Box<MultipassTracker>),
}

struct Stream {
    tracker: Tracker,
    seen: VecDeque<u64>,
    used: u64,
}

#[derive(Default)]
struct Turns {
    serving: u64,
    clock: u64,
    streams: HashMap<Option<String>, Stream>,
}

/// One stream source: its turns and its streams.
pub struct StreamSource {
    kind: SourceKind,
    /// A fresh stream, opened once: a new part's stream is a clone of it
    /// (no calibration read or ray table built under the turns' lock, and
    /// one ray table per source).
    fresh: Tracker,
    next_turn: AtomicU64,
    state: Mutex<Turns>,
    turn: Condvar,
}

impl std::fmt::Debug for StreamSource {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("StreamSource").field("kind", &self.kind).finish()
    }
}

/// A turn being served: passed on when dropped.
struct Turn<'a> {
    source: &'a StreamSource,
    turns: MutexGuard<'a, Turns>,
}

impl Drop for Turn<'_> {
    fn drop(&mut self) {
        self.turns.serving = self.turns.serving.wrapping_add(1);
        self.source.turn.notify_all();
    }
}

impl StreamSource {
    /// The source `s` of a stream kind, its calibration checked by opening its fresh stream.
    pub fn open(s: &SourceConfig) -> Result<Self> {
        let fail = |message: String| StationError::Pipeline { source_name: s.name.clone(), message };
        let calibration = s.calibration.as_deref().ok_or_else(|| fail("no calibration".into()))?;
        let fresh = match s.kind {
            SourceKind::NarrowButt => {
                let o = StreamOptions::default();
                NarrowButtStream::new(calibration, o.groove, o.laser).map(|s| Tracker::NarrowButt(Box::new(s)))
            }
            _ => MultipassTracker::new(calibration, features::multipass::MultipassParams::default())
                .map(|t| Tracker::Multipass(Box::new(t))),
        }
        .map_err(|e| fail(e.to_string()))?;
        Ok(Self {
            kind: s.kind,
            fresh,
            next_turn: AtomicU64::new(0),
            state: Mutex::new(Turns::default()),
            turn: Condvar::new(),
        })
    }

    /// Checks that a sidecar gives what a frame of this stream needs.
    pub fn check_sidecar(&self, sidecar: &Sidecar, origin: &Path) -> std::result::Result<(), Refusal> {
        let (lights, ok) = match self.kind {
            SourceKind::NarrowButt => ("usls or laser", sidecar.light.as_deref().and_then(Light::parse).is_some()),
            _ => (
                "dls-left, dls-right or sls",
                sidecar.light.as_deref().and_then(infer::multipass::light_index).is_some(),
            ),
        };
        if !ok || sidecar.sequence.is_none() {
            return Err(Refusal::BadSidecar(format!(
                "{}: a {} stream frame needs `light` ({lights}) and `sequence` in its sidecar; got light {}, sequence {}",
                origin.display(),
                self.kind.as_str(),
                sidecar.light.as_deref().map_or("none".to_string(), |l| format!("`{l}`")),
                sidecar.sequence.map_or("none".to_string(), |s| s.to_string()),
            )));
        }
        Ok(())
    }

    /// The next turn, taken while the capture is queued (under the queue's lock).
    pub fn take_turn(&self) -> u64 {
        self.next_turn.fetch_add(1, Ordering::SeqCst)
    }

    /// Gives back the turn just taken when the capture could not be queued
    /// (under the same lock, so no other turn was taken since).
    pub fn give_back_turn(&self) {
        self.next_turn.fetch_sub(1, Ordering::SeqCst);
    }

    fn wait(&self, turn: u64) -> Turn<'_> {
        let mut turns = self.state.lock().unwrap_or_else(PoisonError::into_inner);
        while turns.serving != turn {
            turns = self.turn.wait(turns).unwrap_or_else(PoisonError::into_inner);
        }
        Turn { source: self, turns }
    }

    /// Waits for `turn`, decodes the capture and measures it in its part's
    /// stream; the turn is passed on however it ends.
    pub fn run(
        &self,
        turn: u64,
        name: &str,
        bytes: &[u8],
        sidecar: &Sidecar,
        part: Option<&str>,
    ) -> std::result::Result<StreamOutput, Refusal> {
        // Decoded before the turn (in parallel with the frames ahead of it);
        // a capture that cannot be decoded still takes its turn and passes it on.
        let image = decode_image_bytes(bytes, Path::new(name));
        let mut t = self.wait(turn);
        let image = image.map_err(|e| Refusal::Corrupt(e.to_string()))?;
        let failed = |e: String| StreamOutput {
            result: Record::<()>::failed(name, e).to_json(),
            frame: FrameVerdict::Failed,
            drawing: None,
            spent: Duration::ZERO,
        };
        let Some(sequence) = sidecar.sequence else {
            return Ok(failed("the sidecar has no `sequence`".into()));
        };
        let turns = &mut *t.turns;
        turns.clock += 1;
        let key = part.map(str::to_string);
        if !turns.streams.contains_key(&key) {
            while turns.streams.len() >= MAX_STREAMS {
                let oldest = turns.streams.iter().min_by_key(|(_, s)| s.used).map(|(k, _)| k.clone());
                let Some(oldest) = oldest else { break };
                turns.streams.remove(&oldest);
            }
        }
        let stream = match turns.streams.entry(key) {
            Entry::Occupied(e) => e.into_mut(),
            Entry::Vacant(v) => v.insert(Stream { tracker: self.fresh.clone(), seen: VecDeque::new(), used: 0 }),
        };
        stream.used = turns.clock;
        if stream.seen.contains(&sequence) {
            return Ok(failed(format!(
                "frame number {sequence} was already taken by this stream; each frame of a stream needs its own `sequence`"
            )));
        }
        stream.seen.push_back(sequence);
        while stream.seen.len() > SEEN_SEQUENCES {
            stream.seen.pop_front();
        }
        let start = Instant::now();
        Ok(match &mut stream.tracker {
            Tracker::NarrowButt(nb) => {
                let light = sidecar.light.as_deref().and_then(Light::parse).unwrap_or(Light::Usls);
                let rec = nb.push(name, light, sequence, sidecar.stage_mm, &image);
                let spent = start.elapsed();
                let frame = match rec.value() {
                    Some(FrameResult::Usls(u)) if u.missing.is_none() => FrameVerdict::Accept,
                    Some(FrameResult::Usls(_)) => FrameVerdict::Warn,
                    Some(FrameResult::Laser(_)) => FrameVerdict::Pending,
                    None => FrameVerdict::Failed,
                };
                let drawing = rec.is_ok().then(|| match light {
                    Light::Usls => Drawing::Groove {
                        centres: nb.last_groove().centres.clone(),
                        widths: nb.last_groove().widths_px.clone(),
                    },
                    Light::Laser => Drawing::CrossLaser(nb.last_cross_laser().lines.clone()),
                });
                StreamOutput { result: rec.to_json(), frame, drawing, spent }
            }
            Tracker::Multipass(mp) => {
                let capture = Capture { path: PathBuf::from(name), image, sidecar: Some(sidecar.clone()) };
                let rec = mp.push_each(capture, name);
                let spent = start.elapsed();
                let (frame, drawing) = match rec.value() {
                    Some(MultipassFrame::Set(s)) => (
                        FrameVerdict::Accept,
                        Some(Drawing::Borders(
                            s.borders_u_px.iter().zip(&s.borders_v_px).map(|(&u, &v)| [u, v]).collect(),
                        )),
                    ),
                    Some(MultipassFrame::Held(_)) => (FrameVerdict::Pending, None),
                    None => (FrameVerdict::Failed, None),
                };
                StreamOutput { result: rec.to_json(), frame, drawing, spent }
            }
        })
    }
}
