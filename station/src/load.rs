//! The station's load generator (issue 17's load test): captures sent over
//! HTTP on loopback at a fixed rate by simulated cameras, each capture's
//! end-to-end latency (from its scheduled send time to its answer, so a
//! station that falls behind is charged for the wait: no coordinated
//! omission), then a saturation phase (as fast as a few connections go),
//! and the store compared with what was sent: none lost, none duplicated.
//!
//! The captures are prepared before any timing: a pool of encoded images
//! per camera, each sent with a sidecar of its own (`sequence`,
//! `timestamp_us`), so that every capture has its own id while the pool
//! stays small. Used by `benches/station_load.rs` (10 minutes at 120
//! captures/s) and `tests/station_load.rs` (CI's short run).
//!
//! [`HttpClient`] is a small HTTP/1.1 client over one kept-alive
//! `TcpStream` (multipart upload and GET), enough for these tools and tests.

use std::collections::HashMap;
use std::io::{BufRead, BufReader, ErrorKind, Read, Write};
use std::net::{SocketAddr, TcpStream};
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use serde_json::Value;

use crate::id::capture_id;

/// The multipart boundary of [`HttpClient::post_capture`].
const BOUNDARY: &str = "weldsight-load-boundary-5e1d";
/// How long a request may take before the client gives up on its connection.
const IO_TIMEOUT: Duration = Duration::from_secs(30);
/// Pause before a capture refused with 429 or 503 is sent again.
pub const RETRY_PAUSE: Duration = Duration::from_millis(20);

/// An HTTP reply.
#[derive(Debug, Clone)]
pub struct Reply {
    /// Status code.
    pub status: u16,
    /// The body.
    pub body: Vec<u8>,
}

impl Reply {
    /// The body as JSON.
    pub fn json(&self) -> std::io::Result<Value> {
        serde_json::from_slice(&self.body).map_err(|e| std::io::Error::new(ErrorKind::InvalidData, e))
    }
}

/// One kept-alive connection to a station (reconnects when it drops).
#[derive(Debug)]
pub struct HttpClient {
    addr: SocketAddr,
    conn: Option<BufReader<TcpStream>>,
}

impl HttpClient {
    /// A client of the station at `addr` (connects on first use).
    pub fn new(addr: SocketAddr) -> Self {
        Self { addr, conn: None }
    }

    fn stream(&mut self) -> std::io::Result<&mut BufReader<TcpStream>> {
        if self.conn.is_none() {
            let s = TcpStream::connect_timeout(&self.addr, IO_TIMEOUT)?;
            s.set_nodelay(true)?;
            s.set_read_timeout(Some(IO_TIMEOUT))?;
            s.set_write_timeout(Some(IO_TIMEOUT))?;
            self.conn = Some(BufReader::new(s));
        }
        self.conn.as_mut().ok_or_else(|| std::io::Error::other("no connection"))
    }

    /// One request; on an error the connection is dropped (the next request reconnects).
    pub fn request(
        &mut self,
        method: &str,
        path: &str,
        content_type: Option<&str>,
        body: &[u8],
    ) -> std::io::Result<Reply> {
        let mut head = format!("{method} {path} HTTP/1.1\r\nHost: {}\r\nContent-Length: {}\r\n", self.addr, body.len());
        if let Some(t) = content_type {
            head.push_str(&format!("Content-Type: {t}\r\n"));
        }
        head.push_str("\r\n");
        let r = self.exchange(head.as_bytes(), body);
        if r.is_err() {
            self.conn = None;
        }
        r
    }

    /// Sends a request's `head` and `body` and reads the reply.
    fn exchange(&mut self, head: &[u8], body: &[u8]) -> std::io::Result<Reply> {
        let s = self.stream()?;
        let w = s.get_mut();
        w.write_all(head)?;
        w.write_all(body)?;
        let mut line = String::new();
        s.read_line(&mut line)?;
        let status: u16 = line
            .split(' ')
            .nth(1)
            .and_then(|c| c.parse().ok())
            .ok_or_else(|| std::io::Error::new(ErrorKind::InvalidData, format!("no status line: `{line}`")))?;
        let (mut length, mut close) = (None, false);
        loop {
            line.clear();
            if s.read_line(&mut line)? == 0 {
                return Err(std::io::Error::new(ErrorKind::UnexpectedEof, "the reply's headers end early"));
            }
            let l = line.trim_end();
            if l.is_empty() {
                break;
            }
            if let Some((k, v)) = l.split_once(':') {
                let (k, v) = (k.trim().to_ascii_lowercase(), v.trim());
                if k == "content-length" {
                    length = v.parse::<usize>().ok();
                } else if k == "connection" && v.eq_ignore_ascii_case("close") {
                    close = true;
                }
            }
        }
        let mut body = Vec::new();
        match length {
            Some(n) => {
                body.resize(n, 0);
                s.read_exact(&mut body)?;
            }
            None => {
                s.read_to_end(&mut body)?;
                close = true;
            }
        }
        if close {
            self.conn = None;
        }
        Ok(Reply { status, body })
    }

    /// `POST /v1/captures` with the image and sidecar as multipart parts.
    pub fn post_capture(&mut self, name: &str, image: &[u8], sidecar: &[u8]) -> std::io::Result<Reply> {
        let body = multipart(name, image, sidecar);
        self.request("POST", "/v1/captures", Some(&format!("multipart/form-data; boundary={BOUNDARY}")), &body)
    }

    /// `GET path`.
    pub fn get(&mut self, path: &str) -> std::io::Result<Reply> {
        self.request("GET", path, None, b"")
    }
}

/// The multipart body of an upload.
pub fn multipart(name: &str, image: &[u8], sidecar: &[u8]) -> Vec<u8> {
    let mut b = Vec::with_capacity(image.len() + sidecar.len() + 400);
    b.extend_from_slice(
        format!(
            "--{BOUNDARY}\r\nContent-Disposition: form-data; name=\"image\"; filename=\"{name}\"\r\n\
             Content-Type: application/octet-stream\r\n\r\n"
        )
        .as_bytes(),
    );
    b.extend_from_slice(image);
    b.extend_from_slice(
        format!("\r\n--{BOUNDARY}\r\nContent-Disposition: form-data; name=\"sidecar\"\r\nContent-Type: application/json\r\n\r\n")
            .as_bytes(),
    );
    b.extend_from_slice(sidecar);
    b.extend_from_slice(format!("\r\n--{BOUNDARY}--\r\n").as_bytes());
    b
}

/// Every stored result's id, paging `GET /v1/results` (commit order).
pub fn stored_ids(addr: SocketAddr) -> std::io::Result<Vec<String>> {
    let mut c = HttpClient::new(addr);
    let mut ids: Vec<String> = Vec::new();
    loop {
        let path = match ids.last() {
            Some(last) => format!("/v1/results?since={last}&limit=10000"),
            None => "/v1/results?limit=10000".to_string(),
        };
        let r = c.get(&path)?;
        if r.status != 200 {
            return Err(std::io::Error::other(format!("GET {path}: {}", String::from_utf8_lossy(&r.body))));
        }
        let before = ids.len();
        for line in r.body.split(|&b| b == b'\n').filter(|l| !l.is_empty()) {
            let v: Value = serde_json::from_slice(line).map_err(|e| std::io::Error::new(ErrorKind::InvalidData, e))?;
            ids.push(v.get("id").and_then(Value::as_str).unwrap_or_default().to_string());
        }
        if ids.len() == before {
            return Ok(ids);
        }
    }
}

/// One camera of the load: a pool of encoded captures and its frame rate.
#[derive(Debug, Clone)]
pub struct Camera {
    /// The camera's name (in the sidecar's `light`-free `sequence` space and the report).
    pub name: String,
    /// Frames per second.
    pub fps: f64,
    /// Encoded images and their sidecars (JSON objects), sent in turn.
    pub pool: Vec<(Arc<Vec<u8>>, Value)>,
}

/// What to run.
#[derive(Debug, Clone)]
pub struct LoadParams {
    /// The station.
    pub addr: SocketAddr,
    /// The cameras, sending at once.
    pub cameras: Vec<Camera>,
    /// Length of the fixed-rate phase.
    pub duration: Duration,
    /// Concurrent connections per camera (a send waits for a free one).
    pub connections_per_camera: usize,
    /// Length of the saturation phase (zero: none).
    pub saturation: Duration,
    /// Connections of the saturation phase.
    pub saturation_connections: usize,
    /// A first sequence number, so that captures of two runs on one store differ.
    pub sequence_base: u64,
    /// Frames of a part (a vessel: the sidecar's `part`, a new one every
    /// this many frames of a camera, as a line inspects them); 0 sends
    /// captures without a part.
    pub frames_per_part: u64,
}

/// Latency percentiles (ms).
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize)]
pub struct Percentiles {
    /// Median.
    pub p50: f64,
    /// 90th percentile.
    pub p90: f64,
    /// 99th percentile.
    pub p99: f64,
    /// The slowest.
    pub max: f64,
}

impl Percentiles {
    /// Nearest-rank percentiles of `samples` (µs), in ms.
    pub fn of(samples: &mut [u64]) -> Self {
        samples.sort_unstable();
        let at = |q: f64| -> f64 {
            if samples.is_empty() {
                return f64::NAN;
            }
            let rank = ((q * samples.len() as f64).ceil() as usize).clamp(1, samples.len());
            samples.get(rank - 1).copied().unwrap_or(0) as f64 / 1000.0
        };
        Self { p50: at(0.5), p90: at(0.9), p99: at(0.99), max: at(1.0) }
    }
}

/// What a load run measured.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct LoadReport {
    /// Captures sent in the fixed-rate phase.
    pub sent: usize,
    /// Of them answered 200.
    pub answered: usize,
    /// The rate asked for (captures/s).
    pub offered_rate: f64,
    /// The rate answered (captures/s) over the phase.
    pub achieved_rate: f64,
    /// End-to-end latency (scheduled send to answer) of the fixed-rate phase.
    pub latency_ms: Percentiles,
    /// The station's own pipeline time (`elapsed_us` of the answers), ms.
    pub method_ms: Percentiles,
    /// Sends refused with 429 or 503 and sent again.
    pub retries: u64,
    /// Captures answered at saturation.
    pub saturation_answered: usize,
    /// Throughput at saturation (captures/s).
    pub saturation_rate: f64,
    /// Latency at saturation (send to answer).
    pub saturation_latency_ms: Percentiles,
    /// Sent captures with no stored result.
    pub lost: usize,
    /// Ids stored more than once, and stored ids that were never sent.
    pub duplicated: usize,
    /// Stored results not sent by this run (from before it).
    pub foreign: usize,
    /// Answers that were not `ok` (measured) results.
    pub not_measured: usize,
}

struct Shot {
    name: String,
    image: Arc<Vec<u8>>,
    sidecar: Vec<u8>,
    id: String,
    /// When it is due, from the start of its phase.
    offset: Duration,
}

#[derive(Default)]
struct Tally {
    latencies_us: Vec<u64>,
    method_us: Vec<u64>,
    answered: Vec<String>,
    not_measured: usize,
}

/// Sends one capture until it is answered (200), retrying on 429, 503 and
/// dropped connections; the answer's JSON.
fn send(c: &mut HttpClient, s: &Shot, retries: &AtomicU64, deadline: Instant) -> std::io::Result<Value> {
    loop {
        match c.post_capture(&s.name, &s.image, &s.sidecar) {
            Ok(r) if r.status == 200 => return r.json(),
            Ok(r) if r.status == 429 || r.status == 503 => {}
            Ok(r) => {
                return Err(std::io::Error::other(format!(
                    "{}: HTTP {}: {}",
                    s.name,
                    r.status,
                    String::from_utf8_lossy(&r.body)
                )));
            }
            Err(e) if Instant::now() > deadline => return Err(e),
            Err(_) => {}
        }
        if Instant::now() > deadline {
            return Err(std::io::Error::new(ErrorKind::TimedOut, format!("{}: not answered in time", s.name)));
        }
        retries.fetch_add(1, Ordering::Relaxed);
        std::thread::sleep(RETRY_PAUSE);
    }
}

fn shot(cam: &Camera, k: u64, base: u64, frames_per_part: u64, offset: Duration) -> Shot {
    let n = cam.pool.len().max(1);
    let (image, sidecar) = cam.pool.get((k as usize) % n).cloned().unwrap_or_default();
    let mut sidecar = sidecar;
    if let Value::Object(m) = &mut sidecar {
        m.insert("sequence".into(), Value::from(base + k));
        m.insert("timestamp_us".into(), Value::from(((base + k) as f64 * 1e6 / cam.fps) as u64));
        if let Some(part) = (base + k).checked_div(frames_per_part) {
            m.insert("part".into(), Value::from(format!("{}-{part:08}", cam.name)));
        }
    }
    let sidecar = sidecar.to_string().into_bytes();
    let id = capture_id(&image, &sidecar);
    Shot { name: format!("{}-{:07}.png", cam.name, base + k), image, sidecar, id, offset }
}

/// Runs the fixed-rate phase, then the saturation phase, then compares the
/// store (`GET /v1/results`) with what was sent.
pub fn run(p: &LoadParams) -> std::io::Result<LoadReport> {
    // Every capture prepared before the clock starts.
    let mut plans: Vec<Vec<Shot>> = Vec::new();
    let mut offered = 0.0;
    for (ci, cam) in p.cameras.iter().enumerate() {
        let frames = (p.duration.as_secs_f64() * cam.fps).floor() as u64;
        offered += cam.fps;
        let base = p.sequence_base + (ci as u64) * 100_000_000;
        let plan = (0..frames)
            .map(|k| shot(cam, k, base, p.frames_per_part, Duration::from_secs_f64(k as f64 / cam.fps)))
            .collect();
        plans.push(plan);
    }
    let sent: usize = plans.iter().map(Vec::len).sum();
    let mut sent_ids: Vec<String> = plans.iter().flatten().map(|s| s.id.clone()).collect();
    let retries = Arc::new(AtomicU64::new(0));
    let tally = Arc::new(Mutex::new(Tally::default()));
    let failure: Arc<Mutex<Option<std::io::Error>>> = Arc::new(Mutex::new(None));
    // The clock starts once every capture is prepared (ids included).
    let t0 = Instant::now() + Duration::from_millis(200);
    let deadline = t0 + p.duration + Duration::from_secs(120);
    std::thread::scope(|scope| {
        for plan in &plans {
            let next = Arc::new(AtomicUsize::new(0));
            for _ in 0..p.connections_per_camera.max(1) {
                let (next, retries, tally, failure) =
                    (Arc::clone(&next), Arc::clone(&retries), Arc::clone(&tally), Arc::clone(&failure));
                scope.spawn(move || {
                    let mut c = HttpClient::new(p.addr);
                    loop {
                        let Some(s) = plan.get(next.fetch_add(1, Ordering::Relaxed)) else { return };
                        let now = Instant::now();
                        let due = t0 + s.offset;
                        if due > now {
                            std::thread::sleep(due - now);
                        }
                        match send(&mut c, s, &retries, deadline) {
                            Ok(v) => {
                                let lat = due.elapsed().as_micros() as u64;
                                let mut t = tally.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
                                t.latencies_us.push(lat);
                                if let Some(e) = v.get("elapsed_us").and_then(Value::as_u64) {
                                    t.method_us.push(e);
                                }
                                if v.get("ok").and_then(Value::as_bool) != Some(true) {
                                    t.not_measured += 1;
                                }
                                t.answered.push(v.get("id").and_then(Value::as_str).unwrap_or_default().to_string());
                            }
                            Err(e) => {
                                let mut f = failure.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
                                f.get_or_insert(e);
                                return;
                            }
                        }
                    }
                });
            }
        }
    });
    if let Some(e) = failure.lock().unwrap_or_else(std::sync::PoisonError::into_inner).take() {
        return Err(e);
    }
    let phase_end = Instant::now();
    let mut t = std::mem::take(&mut *tally.lock().unwrap_or_else(std::sync::PoisonError::into_inner));
    let answered = t.answered.len();
    let achieved_rate = answered as f64 / phase_end.duration_since(t0).as_secs_f64().max(1e-9);
    let latency_ms = Percentiles::of(&mut t.latencies_us);
    let method_ms = Percentiles::of(&mut t.method_us);
    let not_measured = t.not_measured;

    // Saturation: as fast as the connections go, cameras' pools in turn.
    let (mut saturation_answered, mut saturation_rate, mut saturation_latency_ms) = (0, 0.0, Percentiles::default());
    if !p.saturation.is_zero() && !p.cameras.is_empty() {
        let stop = AtomicBool::new(false);
        let counter = AtomicU64::new(0);
        let lat: Mutex<Vec<u64>> = Mutex::new(Vec::new());
        let ids: Mutex<Vec<String>> = Mutex::new(Vec::new());
        let start = Instant::now();
        let base = p.sequence_base + 50_000_000;
        std::thread::scope(|scope| {
            for _ in 0..p.saturation_connections.max(1) {
                scope.spawn(|| {
                    let mut c = HttpClient::new(p.addr);
                    while !stop.load(Ordering::Relaxed) && start.elapsed() < p.saturation {
                        let k = counter.fetch_add(1, Ordering::Relaxed);
                        let ci = (k as usize) % p.cameras.len();
                        let Some(cam) = p.cameras.get(ci) else { return };
                        let s = shot(cam, k, base + (ci as u64) * 100_000_000, p.frames_per_part, Duration::ZERO);
                        let sent_at = Instant::now();
                        match send(&mut c, &s, &AtomicU64::new(0), sent_at + Duration::from_secs(60)) {
                            Ok(_) => {
                                lat.lock()
                                    .unwrap_or_else(std::sync::PoisonError::into_inner)
                                    .push(sent_at.elapsed().as_micros() as u64);
                                ids.lock().unwrap_or_else(std::sync::PoisonError::into_inner).push(s.id);
                            }
                            Err(_) => stop.store(true, Ordering::Relaxed),
                        }
                    }
                });
            }
        });
        let elapsed = start.elapsed().as_secs_f64();
        let mut lat = lat.into_inner().unwrap_or_else(std::sync::PoisonError::into_inner);
        saturation_answered = lat.len();
        saturation_rate = saturation_answered as f64 / elapsed.max(1e-9);
        saturation_latency_ms = Percentiles::of(&mut lat);
        sent_ids.extend(ids.into_inner().unwrap_or_else(std::sync::PoisonError::into_inner));
    }

    // The store against what was sent.
    let stored = stored_ids(p.addr)?;
    let mut counts: HashMap<&str, usize> = HashMap::new();
    for id in &stored {
        *counts.entry(id.as_str()).or_insert(0) += 1;
    }
    let sent_set: std::collections::HashSet<&str> = sent_ids.iter().map(String::as_str).collect();
    let lost = sent_set.iter().filter(|id| !counts.contains_key(**id)).count();
    let duplicated = counts.values().filter(|&&n| n > 1).count();
    let foreign = counts.keys().filter(|id| !sent_set.contains(**id)).count();
    Ok(LoadReport {
        sent,
        answered,
        offered_rate: offered,
        achieved_rate,
        latency_ms,
        method_ms,
        retries: retries.load(Ordering::Relaxed),
        saturation_answered,
        saturation_rate,
        saturation_latency_ms,
        lost,
        duplicated: duplicated + (sent_set.len() != sent_ids.len()) as usize,
        foreign,
        not_measured,
    })
}

/// Two 60 fps cameras as the load test has them: a bead camera and
/// a butt-joint camera, each with a pool of `pool` simulated 640×480
/// captures (shift 0, seeded) written under `dir/bead` and `dir/joint`
/// with their calibrations; `fps` each.
pub fn bead_and_joint_cameras(dir: &std::path::Path, pool: usize, fps: f64, seed: u64) -> std::io::Result<Vec<Camera>> {
    use data::sim::{Scene, SimRequest, simulate};
    let mut cams = Vec::new();
    for (scene, name, s) in [(Scene::Bead, "bead", seed), (Scene::ButtJoint, "joint", seed + 1)] {
        let req =
            SimRequest { scene, count: pool, seed: s, shift: 0, out: dir.join(name), without: Default::default() };
        let sim = simulate(&req).map_err(|e| std::io::Error::other(e.to_string()))?;
        let mut images = Vec::new();
        for p in &sim.captures {
            let sidecar: Value = serde_json::from_slice(&std::fs::read(p.with_extension("json"))?)
                .map_err(|e| std::io::Error::new(ErrorKind::InvalidData, e))?;
            images.push((Arc::new(std::fs::read(p)?), sidecar));
        }
        cams.push(Camera { name: format!("{name}-cam"), fps, pool: images });
    }
    Ok(cams)
}

/// A `station.toml` for [`bead_and_joint_cameras`]' directory: the two
/// sources, `workers` workers, listening on `listen`, storing in `db`, and
/// the `[station]` lines `extra`.
pub fn load_station_toml(listen: &str, db: &str, workers: usize, extra: &str) -> String {
    format!(
        "[station]\nname = \"load-cell\"\nlisten = \"{listen}\"\ndb = \"{db}\"\nworkers = {workers}\n{extra}\n\n\
         [[source]]\nname = \"bead-cam\"\nkind = \"bead\"\ncalibration = \"bead/calib.toml\"\n\n\
         [[source]]\nname = \"joint-cam\"\nkind = \"butt-joint\"\ncalibration = \"joint/calib.toml\"\n"
    )
}

impl LoadReport {
    /// The report in words, one figure a line.
    pub fn text(&self) -> String {
        let p = |x: &Percentiles| {
            format!("p50 {:.2} ms, p90 {:.2} ms, p99 {:.2} ms, max {:.2} ms", x.p50, x.p90, x.p99, x.max)
        };
        format!(
            "fixed rate: {} sent at {:.0}/s, {} answered ({:.1}/s), {} retried after 429/503\n\
             end-to-end latency: {}\n\
             pipeline time (elapsed_us): {}\n\
             saturation: {} answered, {:.1} captures/s, latency {}\n\
             store: {} lost, {} duplicated, {} not from this run, {} answered but not measured\n",
            self.sent,
            self.offered_rate,
            self.answered,
            self.achieved_rate,
            self.retries,
            p(&self.latency_ms),
            p(&self.method_ms),
            self.saturation_answered,
            self.saturation_rate,
            p(&self.saturation_latency_ms),
            self.lost,
            self.duplicated,
            self.foreign,
            self.not_measured,
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nearest_rank_percentiles() {
        let mut v: Vec<u64> = (1..=100).map(|i| i * 1000).collect();
        let p = Percentiles::of(&mut v);
        assert_eq!((p.p50, p.p90, p.p99, p.max), (50.0, 90.0, 99.0, 100.0));
        let mut one = vec![2500];
        assert_eq!(Percentiles::of(&mut one).p99, 2.5);
        assert!(Percentiles::of(&mut []).p50.is_nan());
    }

    #[test]
    fn each_shot_has_its_own_id() {
        let cam = Camera {
            name: "c".into(),
            fps: 60.0,
            pool: vec![(Arc::new(vec![1, 2, 3]), serde_json::json!({"kind": "bead"}))],
        };
        let (a, b) = (shot(&cam, 0, 0, 0, Duration::ZERO), shot(&cam, 1, 0, 0, Duration::ZERO));
        assert_ne!(a.id, b.id, "one pool image, two captures");
        assert_eq!(a.id, capture_id(&[1, 2, 3], &a.sidecar));
        let v: Value = serde_json::from_slice(&b.sidecar).unwrap_or_default();
        assert_eq!((v["sequence"].as_u64(), v["kind"].as_str(), v.get("part")), (Some(1), Some("bead"), None));
        // With parts: a new one every 60 frames.
        let part = |k| {
            let v: Value = serde_json::from_slice(&shot(&cam, k, 0, 60, Duration::ZERO).sidecar).unwrap_or_default();
            v["part"].as_str().map(str::to_string)
        };
        assert_eq!(part(0).as_deref(), Some("c-00000000"));
        assert_eq!(part(59), part(0));
        assert_eq!(part(60).as_deref(), Some("c-00000001"));
    }
}
