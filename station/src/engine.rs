//! The station's engine: a bounded queue in front of worker threads (one
//! per core by default), one typed pipeline per source and worker (a stream
//! source's frames measured in their turn by its one stream state,
//! [`crate::streams`]), the store, and the part verdicts.
//!
//! A capture is checked before it is queued (size, sidecar, source, kind,
//! already stored), so that a bad one is answered at once with a reason and
//! never takes a worker; a full queue answers [`Refusal::QueueFull`] (back
//! pressure: the caller retries, HTTP says 429). A worker decodes the bytes
//! with `data`'s capture decoding, runs the pipeline on the decoded image
//! in memory (no scratch file), and commits the result and its part's state
//! in one transaction; only then is the caller answered and the event sent
//! to the listeners (MQTT, the page). A pipeline over the per-capture time limit gives an error
//! result instead of its late verdict. Shutdown stops taking captures and
//! drains the queue.

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::mpsc::{Receiver, RecvTimeoutError, Sender, SyncSender, TrySendError};
use std::sync::{Arc, Mutex, MutexGuard, PoisonError};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use data::capture::{Kind, Sidecar, decode_image_bytes, parse_sidecar};
use infer::measure::StripeStation;
use serde_json::{Value, json};

use crate::config::{SourceConfig, SourceKind, StationConfig};
use crate::id::capture_id;
use crate::metrics::Metrics;
use crate::parts::{FrameVerdict, PartState, PartVerdict};
use crate::pipeline::Pipeline;
use crate::store::{NewResult, PartRow, ResultRow, Store, now_us};
use crate::streams::{Drawing, StreamSource};
use crate::{Result, StationError};

/// How often open parts are checked against their timeout.
const REAPER_PERIOD: Duration = Duration::from_millis(100);
/// Captures kept in memory for the page's overlays (the last ones committed).
pub const RECENT_CAPTURES: usize = 16;
/// Events kept in memory for a page that opens ([`Station::recent_events`]).
pub const RECENT_EVENTS: usize = 200;

/// A committed capture kept for its overlay.
struct Recent {
    id: String,
    source: usize,
    name: String,
    image: Vec<u8>,
    sidecar: Sidecar,
    /// A stream frame's detections (other sources are measured again to be drawn).
    drawing: Option<Drawing>,
}

/// One capture as it arrives.
#[derive(Debug, Clone)]
pub struct CaptureIn {
    /// The source it came from; `None` picks the first source of the
    /// sidecar's kind.
    pub source: Option<String>,
    /// A name for people and the §4 `capture` field (the file name).
    pub name: String,
    /// The encoded image.
    pub image: Vec<u8>,
    /// The sidecar JSON.
    pub sidecar: Vec<u8>,
}

/// Why a capture was not taken; each is counted under [`Refusal::reason`].
#[derive(Debug, Clone, PartialEq)]
pub enum Refusal {
    /// Larger than `station.upload_limit_bytes`.
    Oversized {
        /// Bytes received.
        size: usize,
        /// The limit.
        limit: usize,
    },
    /// No source of that name, or none for the sidecar's kind.
    UnknownSource(String),
    /// The sidecar cannot be read: not JSON, no or an unknown `kind`, a key of the wrong type.
    BadSidecar(String),
    /// The sidecar's kind is not the source's (a mislabelled capture).
    WrongKind(String),
    /// The image cannot be decoded.
    Corrupt(String),
    /// The queue is full; try again later.
    QueueFull,
    /// The station is shutting down.
    ShuttingDown,
    /// The results store failed (the capture was not stored; send it again).
    Store(String),
    /// No result within the time allowed (the capture may still be committed;
    /// sending it again is answered from the store).
    TimedOut,
}

impl Refusal {
    /// The reason's name, as counted in `/metrics`.
    pub fn reason(&self) -> &'static str {
        match self {
            Self::Oversized { .. } => "oversized",
            Self::UnknownSource(_) => "unknown-source",
            Self::BadSidecar(_) => "bad-sidecar",
            Self::WrongKind(_) => "wrong-kind",
            Self::Corrupt(_) => "corrupt",
            Self::QueueFull => "queue-full",
            Self::ShuttingDown => "shutting-down",
            Self::Store(_) => "store-error",
            Self::TimedOut => "timed-out",
        }
    }
}

impl std::fmt::Display for Refusal {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Oversized { size, limit } => {
                write!(f, "the capture is {size} bytes, over the limit of {limit} (station.upload_limit_bytes)")
            }
            Self::UnknownSource(m) | Self::BadSidecar(m) | Self::WrongKind(m) | Self::Corrupt(m) | Self::Store(m) => {
                f.write_str(m)
            }
            Self::QueueFull => f.write_str("the station's queue is full; send the capture again shortly"),
            Self::ShuttingDown => f.write_str("the station is shutting down"),
            Self::TimedOut => {
                f.write_str("no result in the time allowed; send the capture again for its stored result")
            }
        }
    }
}

impl std::error::Error for Refusal {}

/// A stored result, as the caller is answered.
#[derive(Debug, Clone, PartialEq)]
pub struct Answer {
    /// The stored row.
    pub row: ResultRow,
    /// Whether the capture was already stored (answered from the store).
    pub duplicate: bool,
    /// The part's verdict, when this capture decided its part.
    pub part_verdict: Option<PartVerdict>,
}

impl Answer {
    /// The §4 result object with `id` and, when decided, `part_verdict`.
    pub fn json(&self) -> Value {
        let mut v = serde_json::from_str::<Value>(&self.row.result).unwrap_or_else(|_| json!({}));
        if let Value::Object(m) = &mut v {
            m.insert("id".into(), json!(self.row.id));
            if let Some(p) = self.part_verdict {
                m.insert("part_verdict".into(), json!(p.as_str()));
            }
        }
        v
    }
}

/// What a submission eventually gives.
pub type Outcome = std::result::Result<Answer, Refusal>;

/// A submitted capture's pending answer.
#[derive(Debug)]
pub struct Ticket {
    /// The capture's id.
    pub id: String,
    rx: Receiver<Outcome>,
}

impl Ticket {
    /// Waits up to `timeout` for the answer.
    pub fn wait(&self, timeout: Duration) -> Outcome {
        match self.rx.recv_timeout(timeout) {
            Ok(o) => o,
            Err(RecvTimeoutError::Timeout) => Err(Refusal::TimedOut),
            Err(RecvTimeoutError::Disconnected) => Err(Refusal::ShuttingDown),
        }
    }

    /// The answer, when it has come.
    pub fn try_answer(&self) -> Option<Outcome> {
        match self.rx.try_recv() {
            Ok(o) => Some(o),
            Err(std::sync::mpsc::TryRecvError::Empty) => None,
            Err(std::sync::mpsc::TryRecvError::Disconnected) => Some(Err(Refusal::ShuttingDown)),
        }
    }

    fn ready(id: String, outcome: Outcome) -> Self {
        let (tx, rx) = std::sync::mpsc::channel();
        let _ = tx.send(outcome);
        Self { id, rx }
    }
}

struct Job {
    id: String,
    source: usize,
    name: String,
    image: Vec<u8>,
    sidecar: Sidecar,
    part: Option<String>,
    /// A stream source's turn ([`crate::streams`]).
    turn: Option<u64>,
    submitted: Instant,
    reply: Sender<Outcome>,
}

struct OpenPart {
    source: usize,
    state: PartState,
}

/// A part's state in memory, locked on its own: the frames of one part are
/// committed one at a time (the stored part and the one in memory move
/// together), while other parts' frames go on and share the store's group
/// commits. `None`: not in memory (new, or decided and being forgotten).
type PartSlot = Arc<Mutex<Option<OpenPart>>>;

/// A stored result or part verdict, for listeners (MQTT, the page); sent
/// only once it is committed.
#[derive(Debug, Clone, PartialEq)]
pub enum Event {
    /// A result was committed.
    Result(Box<ResultEvent>),
    /// A part was decided: `{part, source, verdict, frames, frames_inspected, deciding_capture, captures}`.
    Part(Value),
}

/// A committed result as its listeners see it.
#[derive(Debug, Clone, PartialEq)]
pub struct ResultEvent {
    /// The stored row.
    pub row: ResultRow,
    /// The part's verdict, when this capture decided its part.
    pub part_verdict: Option<PartVerdict>,
    /// Submission to commit (µs).
    pub latency_us: u64,
}

impl ResultEvent {
    /// The message (MQTT payload, the page's event): the stored row's
    /// columns and the §4 result object as stored, under `result`.
    pub fn message(&self, station: &str) -> Value {
        let r = &self.row;
        let result = serde_json::from_str::<Value>(&r.result).unwrap_or(Value::Null);
        json!({
            "station": station,
            "id": r.id,
            "seq": r.seq,
            "source": r.source,
            "kind": r.kind,
            "part": r.part,
            "ok": r.ok,
            "verdict": r.verdict,
            "part_verdict": self.part_verdict.map(PartVerdict::as_str),
            "committed_at_us": r.committed_at_us,
            "latency_us": self.latency_us,
            "result": result,
        })
    }
}

struct Shared {
    config: StationConfig,
    store: Store,
    metrics: Metrics,
    parts: Mutex<HashMap<String, PartSlot>>,
    depth: AtomicUsize,
    stopping: AtomicBool,
    listeners: Mutex<Vec<Sender<Event>>>,
    recent: Mutex<std::collections::VecDeque<Recent>>,
    events: Mutex<std::collections::VecDeque<Value>>,
    drawers: Mutex<HashMap<usize, StripeStation>>,
    /// Per source: its stream state when it is a stream source.
    streams: Vec<Option<StreamSource>>,
}

fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(PoisonError::into_inner)
}

/// The running station.
pub struct Station {
    shared: Arc<Shared>,
    tx: Mutex<Option<SyncSender<Job>>>,
    workers: Mutex<Vec<JoinHandle<()>>>,
    reaper: Mutex<Option<JoinHandle<()>>>,
}

impl std::fmt::Debug for Station {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Station").field("name", &self.shared.config.station.name).finish()
    }
}

impl Station {
    /// Opens the store at `db` (the configuration's `station.db` when
    /// `None`), checks every source's pipeline, resumes the open parts and
    /// starts the workers.
    pub fn start(config: StationConfig, db: Option<&str>) -> Result<Self> {
        let full = config.station.sqlite_synchronous == crate::config::SqliteSync::Full;
        let store = Store::open_with(db.unwrap_or(&config.station.db), full)?;
        Self::with_store(config, store)
    }

    /// Starts on an opened store.
    pub fn with_store(config: StationConfig, store: Store) -> Result<Self> {
        let mut streams = Vec::with_capacity(config.sources.len());
        for s in &config.sources {
            if s.kind.is_stream() {
                streams.push(Some(StreamSource::open(s)?));
            } else {
                Pipeline::new(s, config.station.ort_lib.as_deref())?;
                streams.push(None);
            }
        }
        let mut parts = HashMap::new();
        for p in store.open_parts()? {
            if let Some(source) = config.sources.iter().position(|s| s.name == p.source) {
                let state = PartState {
                    expected: u32::try_from(p.expected).unwrap_or(u32::MAX),
                    inspected: u32::try_from(p.inspected).unwrap_or(0),
                    warned: p.warned,
                    verdict: PartVerdict::Open,
                    deciding: None,
                    last_frame_us: p.last_frame_us,
                };
                parts.insert(p.part, Arc::new(Mutex::new(Some(OpenPart { source, state }))));
            }
        }
        let workers = config
            .station
            .workers
            .unwrap_or_else(|| std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1));
        let (tx, rx) = std::sync::mpsc::sync_channel::<Job>(config.station.queue_capacity);
        let shared = Arc::new(Shared {
            config,
            store,
            metrics: Metrics::default(),
            parts: Mutex::new(parts),
            depth: AtomicUsize::new(0),
            stopping: AtomicBool::new(false),
            listeners: Mutex::new(Vec::new()),
            recent: Mutex::new(std::collections::VecDeque::with_capacity(RECENT_CAPTURES + 1)),
            events: Mutex::new(std::collections::VecDeque::with_capacity(RECENT_EVENTS + 1)),
            drawers: Mutex::new(HashMap::new()),
            streams,
        });
        let rx = Arc::new(Mutex::new(rx));
        let mut handles = Vec::new();
        for i in 0..workers {
            let (shared, rx) = (Arc::clone(&shared), Arc::clone(&rx));
            let mut pipelines = HashMap::new();
            for (k, s) in shared.config.sources.iter().enumerate().filter(|(_, s)| !s.kind.is_stream()) {
                pipelines.insert(k, Pipeline::new(s, shared.config.station.ort_lib.as_deref())?);
            }
            let h = std::thread::Builder::new()
                .name(format!("station-worker-{i}"))
                .spawn(move || worker(&shared, &rx, pipelines))
                .map_err(|e| StationError::Io { path: PathBuf::from("worker thread"), source: e })?;
            handles.push(h);
        }
        let reaper_shared = Arc::clone(&shared);
        let reaper = std::thread::Builder::new()
            .name("station-parts".into())
            .spawn(move || reaper(&reaper_shared))
            .map_err(|e| StationError::Io { path: PathBuf::from("parts thread"), source: e })?;
        Ok(Self { shared, tx: Mutex::new(Some(tx)), workers: Mutex::new(handles), reaper: Mutex::new(Some(reaper)) })
    }

    /// The configuration.
    pub fn config(&self) -> &StationConfig {
        &self.shared.config
    }

    /// The store.
    pub fn store(&self) -> &Store {
        &self.shared.store
    }

    /// The counters.
    pub fn metrics(&self) -> &Metrics {
        &self.shared.metrics
    }

    /// Captures waiting for a worker.
    pub fn queue_depth(&self) -> usize {
        self.shared.depth.load(Ordering::Relaxed)
    }

    /// Whether shutdown has begun.
    pub fn is_stopping(&self) -> bool {
        self.shared.stopping.load(Ordering::Relaxed)
    }

    /// The Prometheus text of the counters.
    pub fn metrics_text(&self) -> String {
        self.shared.metrics.render(&self.shared.config.station.name, self.queue_depth())
    }

    /// Events (committed results, decided parts) from now on.
    pub fn subscribe(&self) -> Receiver<Event> {
        let (tx, rx) = std::sync::mpsc::channel();
        lock(&self.shared.listeners).push(tx);
        rx
    }

    /// The PNG of one of the last [`RECENT_CAPTURES`] committed captures
    /// with its detections drawn over it (`infer::overlay`; a spot capture
    /// in grey); `None` when the capture is not among them. The capture is
    /// measured again for the drawing, off the workers' path; a stream
    /// frame, which cannot be, is drawn from the detections kept with it.
    pub fn overlay_png(&self, id: &str) -> Option<std::result::Result<Vec<u8>, String>> {
        let sh = &self.shared;
        let (source, name, bytes, sidecar, drawing) = {
            let recent = lock(&sh.recent);
            let r = recent.iter().find(|r| r.id == id)?;
            (r.source, r.name.clone(), r.image.clone(), r.sidecar.clone(), r.drawing.clone())
        };
        Some(self.draw(source, &name, &bytes, &sidecar, drawing.as_ref()))
    }

    /// The last [`RECENT_EVENTS`] events as the page reads them, oldest
    /// first: `{"type": "result", ...}` ([`ResultEvent::message`]) or
    /// `{"type": "part", ...}`.
    pub fn recent_events(&self) -> Vec<Value> {
        lock(&self.shared.events).iter().cloned().collect()
    }

    /// The ids of the last committed captures kept for overlays, newest last.
    pub fn recent_ids(&self) -> Vec<String> {
        lock(&self.shared.recent).iter().map(|r| r.id.clone()).collect()
    }

    fn draw(
        &self,
        source: usize,
        name: &str,
        bytes: &[u8],
        sidecar: &Sidecar,
        drawing: Option<&Drawing>,
    ) -> std::result::Result<Vec<u8>, String> {
        let sh = &self.shared;
        let cfg = sh.config.sources.get(source).ok_or("no such source")?;
        let image = decode_image_bytes(bytes, Path::new(name)).map_err(|e| e.to_string())?;
        let drawn = match cfg.kind {
            SourceKind::Bead | SourceKind::ButtJoint => {
                let mut drawers = lock(&sh.drawers);
                let st = match drawers.entry(source) {
                    std::collections::hash_map::Entry::Occupied(e) => e.into_mut(),
                    std::collections::hash_map::Entry::Vacant(v) => {
                        let Pipeline::Stripe(st) = Pipeline::stripe(cfg).map_err(|e| e.to_string())? else {
                            return Err("not a stripe source".into());
                        };
                        v.insert(*st)
                    }
                };
                let (_, drawn) = st.measure_image_drawn(name, &image, Some(sidecar));
                drawn.unwrap_or_else(|| infer::overlay::grey_rgb(&image))
            }
            SourceKind::NarrowButt | SourceKind::Multipass => {
                drawing.map_or_else(|| infer::overlay::grey_rgb(&image), |d| d.render(&image))
            }
            SourceKind::Spot => infer::overlay::grey_rgb(&image),
        };
        let mut out = std::io::Cursor::new(Vec::new());
        drawn.write_to(&mut out, image::ImageFormat::Png).map_err(|e| e.to_string())?;
        Ok(out.into_inner())
    }

    /// A part's verdict and its captures' ids; `None` when no capture named it.
    pub fn part(&self, part: &str) -> Result<Option<Value>> {
        let Some(row) = self.shared.store.part(part)? else { return Ok(None) };
        let captures = self.shared.store.part_captures(part)?;
        Ok(Some(part_json(&row, &captures)))
    }

    /// Checks a capture and queues it; a refusal is counted and returned at
    /// once, a capture already stored is answered from the store.
    pub fn submit(&self, cap: CaptureIn) -> std::result::Result<Ticket, Refusal> {
        let r = self.prepare(cap);
        if let Err(e) = &r {
            self.shared.metrics.count(e.reason());
        }
        r
    }

    /// Submits and waits for the answer (queue wait plus the time limit).
    pub fn process(&self, cap: CaptureIn) -> Outcome {
        let ticket = self.submit(cap)?;
        let out = ticket.wait(self.answer_timeout());
        if let Err(e) = &out
            && *e == Refusal::TimedOut
        {
            self.shared.metrics.count(e.reason());
        }
        out
    }

    /// How long a caller waits for a queued capture: the whole queue's
    /// time limits spread over the workers, and one more.
    pub fn answer_timeout(&self) -> Duration {
        let st = &self.shared.config.station;
        let workers = st.workers.unwrap_or(1).max(1) as u64;
        Duration::from_millis(st.capture_time_limit_ms * (st.queue_capacity as u64 / workers + 2))
    }

    fn prepare(&self, cap: CaptureIn) -> std::result::Result<Ticket, Refusal> {
        let sh = &self.shared;
        if sh.stopping.load(Ordering::Relaxed) {
            return Err(Refusal::ShuttingDown);
        }
        let size = cap.image.len() + cap.sidecar.len();
        let limit = sh.config.station.upload_limit_bytes;
        if size > limit {
            return Err(Refusal::Oversized { size, limit });
        }
        let origin = PathBuf::from(format!("{} (sidecar)", cap.name));
        let text = std::str::from_utf8(&cap.sidecar)
            .map_err(|_| Refusal::BadSidecar(format!("{}: the sidecar is not UTF-8 text", origin.display())))?;
        let sidecar = parse_sidecar(text, &origin).map_err(|e| Refusal::BadSidecar(e.to_string()))?;
        let part = sidecar_part(text, &origin)?;
        let source = self.resolve_source(cap.source.as_deref(), sidecar.kind)?;
        let stream = sh.streams.get(source).and_then(Option::as_ref);
        if let Some(st) = stream {
            st.check_sidecar(&sidecar, &origin)?;
        }
        let id = capture_id(&cap.image, &cap.sidecar);
        match sh.store.result(&id) {
            Ok(Some(row)) => {
                sh.metrics.count("duplicate");
                return Ok(Ticket::ready(id, Ok(Answer { row, duplicate: true, part_verdict: None })));
            }
            Ok(None) => {}
            Err(e) => return Err(Refusal::Store(format!("the store could not be read: {e}"))),
        }
        let (reply, rx) = std::sync::mpsc::channel();
        let mut job = Job {
            id: id.clone(),
            source,
            name: cap.name,
            image: cap.image,
            sidecar,
            part,
            turn: None,
            submitted: Instant::now(),
            reply,
        };
        let guard = lock(&self.tx);
        let Some(tx) = guard.as_ref() else { return Err(Refusal::ShuttingDown) };
        sh.depth.fetch_add(1, Ordering::Relaxed);
        // A stream frame's turn is its place in the queue: taken under the queue's lock.
        job.turn = stream.map(StreamSource::take_turn);
        match tx.try_send(job) {
            Ok(()) => Ok(Ticket { id, rx }),
            Err(e) => {
                if let Some(st) = stream {
                    st.give_back_turn();
                }
                sh.depth.fetch_sub(1, Ordering::Relaxed);
                Err(match e {
                    TrySendError::Full(_) => Refusal::QueueFull,
                    TrySendError::Disconnected(_) => Refusal::ShuttingDown,
                })
            }
        }
    }

    fn resolve_source(&self, name: Option<&str>, kind: Kind) -> std::result::Result<usize, Refusal> {
        let sources = &self.shared.config.sources;
        let i = match name {
            Some(n) => sources.iter().position(|s| s.name == n).ok_or_else(|| {
                let known: Vec<&str> = sources.iter().map(|s| s.name.as_str()).collect();
                Refusal::UnknownSource(format!("no source `{n}`; the station has {}", known.join(", ")))
            })?,
            None => sources.iter().position(|s| s.kind.capture_kind() == kind).ok_or_else(|| {
                Refusal::UnknownSource(format!("no source takes captures of kind `{}`", kind.as_str()))
            })?,
        };
        let s = sources.get(i).ok_or_else(|| Refusal::UnknownSource(String::from("no such source")))?;
        if s.kind.capture_kind() != kind {
            return Err(Refusal::WrongKind(format!(
                "the sidecar says `{}` but source `{}` takes `{}` captures",
                kind.as_str(),
                s.name,
                s.kind.capture_kind().as_str()
            )));
        }
        Ok(i)
    }

    /// Stops taking captures, lets the workers finish every queued one, and
    /// waits for them.
    pub fn shutdown(&self) {
        self.shared.stopping.store(true, Ordering::Relaxed);
        drop(lock(&self.tx).take());
        for h in lock(&self.workers).drain(..) {
            let _ = h.join();
        }
        if let Some(h) = lock(&self.reaper).take() {
            let _ = h.join();
        }
    }
}

impl Drop for Station {
    fn drop(&mut self) {
        self.shutdown();
    }
}

/// The sidecar's optional `part` (FORMATS.md §2): a non-empty string.
fn sidecar_part(text: &str, origin: &Path) -> std::result::Result<Option<String>, Refusal> {
    let v: Value = serde_json::from_str(text).map_err(|e| Refusal::BadSidecar(format!("{}: {e}", origin.display())))?;
    match v.get("part") {
        None | Some(Value::Null) => Ok(None),
        Some(Value::String(s)) if !s.is_empty() => Ok(Some(s.clone())),
        Some(other) => Err(Refusal::BadSidecar(format!(
            "{}: key `part`: expected a non-empty string, got {other}",
            origin.display()
        ))),
    }
}

fn part_json(row: &PartRow, captures: &[String]) -> Value {
    json!({
        "part": row.part,
        "source": row.source,
        "verdict": row.verdict,
        "frames": row.expected,
        "frames_inspected": row.inspected,
        "deciding_capture": row.deciding,
        "captures": captures,
    })
}

fn part_row(part: &str, source: &SourceConfig, s: &PartState) -> PartRow {
    PartRow {
        part: part.to_string(),
        source: source.name.clone(),
        expected: i64::from(s.expected),
        inspected: i64::from(s.inspected),
        warned: s.warned,
        verdict: s.verdict.as_str().to_string(),
        deciding: s.deciding.clone(),
        last_frame_us: s.last_frame_us,
        updated_at_us: 0,
    }
}

fn emit(sh: &Shared, e: &Event) {
    {
        let mut events = lock(&sh.events);
        events.push_back(page_event(&sh.config.station.name, e));
        while events.len() > RECENT_EVENTS {
            events.pop_front();
        }
    }
    lock(&sh.listeners).retain(|l| l.send(e.clone()).is_ok());
}

/// An event as the page reads it: the message with its `type`.
pub fn page_event(station: &str, e: &Event) -> Value {
    let (kind, mut v) = match e {
        Event::Result(r) => ("result", r.message(station)),
        Event::Part(p) => ("part", p.clone()),
    };
    if let Value::Object(m) = &mut v {
        m.insert("type".into(), json!(kind));
    }
    v
}

fn worker(sh: &Shared, rx: &Mutex<Receiver<Job>>, mut pipelines: HashMap<usize, Pipeline>) {
    loop {
        let job = match lock(rx).recv() {
            Ok(j) => j,
            Err(_) => return,
        };
        sh.depth.fetch_sub(1, Ordering::Relaxed);
        let out = handle(sh, &job, &mut pipelines);
        match &out {
            Ok(a) => {
                sh.metrics.count(if a.duplicate {
                    "duplicate"
                } else if a.row.ok {
                    "ok"
                } else {
                    "failed"
                });
                sh.metrics.observe(job.submitted.elapsed());
            }
            Err(e) => sh.metrics.count(e.reason()),
        }
        let _ = job.reply.send(out);
    }
}

/// A capture's measurement: the §4 JSON, the stored verdict, the part's
/// frame verdict, a stream frame's drawing and the time it took.
type Measured = (Value, Option<String>, FrameVerdict, Option<Drawing>, Duration);

/// Measures a capture: a stream frame in its turn, any other with the worker's pipeline.
fn measure(sh: &Shared, job: &Job, pipelines: &mut HashMap<usize, Pipeline>) -> std::result::Result<Measured, Refusal> {
    if let Some(turn) = job.turn {
        let st = sh.streams.get(job.source).and_then(Option::as_ref);
        let st = st.ok_or_else(|| Refusal::UnknownSource("no such stream source".into()))?;
        let out = st.run(turn, &job.name, &job.image, &job.sidecar, job.part.as_deref())?;
        return Ok((out.result, None, out.frame, out.drawing, out.spent));
    }
    let image = decode_image_bytes(&job.image, Path::new(&job.name)).map_err(|e| Refusal::Corrupt(e.to_string()))?;
    let pipeline = pipelines.get_mut(&job.source).ok_or_else(|| Refusal::UnknownSource("no such source".into()))?;
    let t = Instant::now();
    let (result, verdict, frame) = pipeline.run(&job.name, &job.sidecar, &image);
    Ok((result, verdict, frame, None, t.elapsed()))
}

fn handle(sh: &Shared, job: &Job, pipelines: &mut HashMap<usize, Pipeline>) -> Outcome {
    // Measured first: a stream frame's turn is passed on whatever follows.
    let measured = measure(sh, job, pipelines);
    let source = sh.config.sources.get(job.source).ok_or_else(|| Refusal::UnknownSource("no such source".into()))?;
    let (mut result, mut verdict, mut frame, mut drawing, spent) = measured?;
    let limit = Duration::from_millis(sh.config.station.capture_time_limit_ms);
    if spent > limit {
        result = json!({
            "capture": job.name,
            "ok": false,
            "error": format!(
                "the pipeline took {} ms, over the station's limit of {} ms (station.capture_time_limit_ms); no verdict is given",
                spent.as_millis(),
                limit.as_millis()
            ),
        });
        verdict = None;
        frame = FrameVerdict::Failed;
        drawing = None;
    }
    let ok = result.get("ok").and_then(Value::as_bool).unwrap_or(false);
    let new = NewResult {
        id: job.id.clone(),
        source: source.name.clone(),
        part: job.part.clone(),
        kind: source.kind.as_str().to_string(),
        ok,
        verdict,
        result: result.to_string(),
    };
    let store_err = |e: StationError| Refusal::Store(format!("the result could not be stored: {e}"));
    let Some(part) = &job.part else {
        let (row, fresh) = sh.store.commit(&new, None).map_err(store_err)?;
        return finish(sh, job, row, fresh, None, None, drawing);
    };
    let slot = Arc::clone(lock(&sh.parts).entry(part.clone()).or_default());
    let out = commit_part_frame(sh, job, part, &slot, &new, frame, drawing);
    forget_if_empty(sh, part, &slot);
    out
}

/// Commits a frame of `part` with the part's new state, holding the
/// part's slot across the commit.
fn commit_part_frame(
    sh: &Shared,
    job: &Job,
    part: &str,
    slot: &PartSlot,
    new: &NewResult,
    frame: FrameVerdict,
    drawing: Option<Drawing>,
) -> Outcome {
    let store_err = |e: StationError| Refusal::Store(format!("the result could not be stored: {e}"));
    let source = sh.config.sources.get(job.source).ok_or_else(|| Refusal::UnknownSource("no such source".into()))?;
    let mut held = lock(slot);
    let known = held.as_ref().map(|p| p.state.clone());
    let mut state = match known {
        Some(s) => s,
        None => match sh.store.part(part).map_err(store_err)? {
            // A part already decided keeps its verdict.
            Some(row) if row.verdict != "open" => {
                let (row, fresh) = sh.store.commit(new, None).map_err(store_err)?;
                drop(held);
                return finish(sh, job, row, fresh, None, None, drawing);
            }
            _ => PartState::new(source.frames_per_part, now_us()),
        },
    };
    let decided = state.add(&job.id, frame, now_us());
    let prow = part_row(part, source, &state);
    let (row, fresh) = sh.store.commit(new, Some(&prow)).map_err(store_err)?;
    if fresh {
        *held = (!state.verdict.is_decided()).then_some(OpenPart { source: job.source, state });
    }
    drop(held);
    let decided = if fresh { decided } else { None };
    finish(sh, job, row, fresh, decided, decided.map(|_| (part, prow)), drawing)
}

/// Removes `part` from memory when its slot is still `slot` and holds no
/// state (decided, or a frame that could not be committed); a slot in use
/// is left to its user.
fn forget_if_empty(sh: &Shared, part: &str, slot: &PartSlot) {
    let mut parts = lock(&sh.parts);
    if let Some(s) = parts.get(part)
        && Arc::ptr_eq(s, slot)
        && s.try_lock().is_ok_and(|held| held.is_none())
    {
        parts.remove(part);
    }
}

fn finish(
    sh: &Shared,
    job: &Job,
    row: ResultRow,
    fresh: bool,
    part_verdict: Option<PartVerdict>,
    decided: Option<(&str, PartRow)>,
    drawing: Option<Drawing>,
) -> Outcome {
    let answer = Answer { row, duplicate: !fresh, part_verdict };
    if fresh {
        let latency_us = job.submitted.elapsed().as_micros() as u64;
        {
            let mut recent = lock(&sh.recent);
            recent.push_back(Recent {
                id: job.id.clone(),
                source: job.source,
                name: job.name.clone(),
                image: job.image.clone(),
                sidecar: job.sidecar.clone(),
                drawing,
            });
            while recent.len() > RECENT_CAPTURES {
                recent.pop_front();
            }
        }
        emit(sh, &Event::Result(Box::new(ResultEvent { row: answer.row.clone(), part_verdict, latency_us })));
        if let Some((part, prow)) = decided {
            let captures = sh.store.part_captures(part).unwrap_or_default();
            emit(sh, &Event::Part(part_json(&prow, &captures)));
        }
    }
    Ok(answer)
}

fn reaper(sh: &Shared) {
    while !sh.stopping.load(Ordering::Relaxed) {
        std::thread::sleep(REAPER_PERIOD);
        let now = now_us();
        let mut expired = Vec::new();
        {
            let mut parts = lock(&sh.parts);
            parts.retain(|part, slot| {
                // A part whose frame is being committed is not timing out.
                let mut held = match slot.try_lock() {
                    Ok(h) => h,
                    Err(std::sync::TryLockError::Poisoned(p)) => p.into_inner(),
                    Err(std::sync::TryLockError::WouldBlock) => return true,
                };
                let Some(p) = held.as_mut() else { return false };
                let Some(source) = sh.config.sources.get(p.source) else { return false };
                let timeout_us = (source.part_timeout_s * 1e6) as i64;
                if !p.state.expire(now, timeout_us) {
                    return true;
                }
                // Stored while the part's slot is held, so that a frame
                // waiting for it finds the part decided.
                let row = part_row(part, source, &p.state);
                if sh.store.put_part(&row).is_ok() {
                    expired.push(row);
                }
                *held = None;
                false
            });
        }
        for row in &expired {
            let captures = sh.store.part_captures(&row.part).unwrap_or_default();
            emit(sh, &Event::Part(part_json(row, &captures)));
        }
    }
}
