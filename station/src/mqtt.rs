//! MQTT output (FORMATS.md §6): each committed result and each decided part
//! is published to the line's broker, which is how a PLC or an MES listens.
//!
//! A small MQTT 3.1.1 client of its own (OASIS MQTT 3.1.1, §3.1 CONNECT,
//! §3.3 PUBLISH, §3.4 PUBACK, §3.12 PINGREQ, §3.14 DISCONNECT) on a plain TCP
//! socket, publishing only, at QoS 0 or 1: the station needs no more, and
//! owning the outbox is what lets it keep the messages of a broker that is
//! away. The publisher listens to the engine's events, which are sent only
//! after a result (and its part's state) is committed, so a message never
//! announces a verdict the store does not hold.
//!
//! Delivery contract: QoS 1, at least once while the station runs. Messages
//! wait in an outbox (`mqtt.queue_capacity`) while the broker is away; a
//! message sent but not acknowledged when the connection drops is sent
//! again (DUP set) after the reconnection, so a subscriber may see a
//! message twice (its `id` tells). A message beyond the outbox's capacity
//! is dropped and counted; messages not yet acknowledged when the station
//! is killed are lost (the store keeps the results: `GET /v1/results?since=`
//! catches up). The station never waits for the broker: a broker that is
//! down costs reconnection attempts (every `mqtt.reconnect_ms`), counted in
//! `/metrics`.

use std::collections::{BTreeMap, VecDeque};
use std::io::{ErrorKind, Read, Write};
use std::net::{TcpStream, ToSocketAddrs};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{Receiver, RecvTimeoutError};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use serde_json::Value;

use crate::config::MqttConfig;
use crate::engine::{Event, Station};
use crate::{Result, StationError};

/// Messages sent and not yet acknowledged at once (the client's send window).
pub const MAX_INFLIGHT: usize = 64;
/// How long a TCP connect or the broker's CONNACK may take.
pub const CONNECT_TIMEOUT: Duration = Duration::from_secs(2);
/// How long the publisher waits for an event or a packet before it looks again.
const POLL: Duration = Duration::from_millis(5);
/// How long a stopping publisher keeps trying to deliver what is queued.
pub const DRAIN_TIMEOUT: Duration = Duration::from_secs(3);
/// Largest remaining length MQTT can encode (§2.2.3).
const MAX_REMAINING: usize = 268_435_455;

/// The publisher's counters, shown in `/metrics`.
#[derive(Debug, Default)]
pub struct MqttCounters {
    /// Messages the broker acknowledged (QoS 1) or that were written (QoS 0).
    pub published: AtomicU64,
    /// Messages dropped because the outbox was full.
    pub dropped: AtomicU64,
    /// Successful connections after the first.
    pub reconnects: AtomicU64,
    /// Failed connection attempts and lost connections.
    pub connection_errors: AtomicU64,
    /// Messages sent again after a reconnection.
    pub resent: AtomicU64,
    /// 1 while connected.
    pub connected: AtomicU64,
    /// Messages waiting in the outbox or for their acknowledgement.
    pub queued: AtomicU64,
}

/// `%`-encodes the characters a topic level cannot hold (`/ # + %` and NUL),
/// so that a source or part name is always exactly one level.
pub fn topic_level(name: &str) -> String {
    let mut out = String::with_capacity(name.len());
    for c in name.chars() {
        match c {
            '/' | '#' | '+' | '%' | '\0' => out.push_str(&format!("%{:02X}", c as u32)),
            c => out.push(c),
        }
    }
    out
}

/// The topic of a source's results: `<prefix>/<station>/result/<source>`.
pub fn result_topic(prefix: &str, station: &str, source: &str) -> String {
    format!("{prefix}/{}/result/{}", topic_level(station), topic_level(source))
}

/// The topic of a part's verdict: `<prefix>/<station>/part/<part>`.
pub fn part_topic(prefix: &str, station: &str, part: &str) -> String {
    format!("{prefix}/{}/part/{}", topic_level(station), topic_level(part))
}

/// A message to publish.
#[derive(Debug, Clone, PartialEq)]
struct Message {
    topic: String,
    payload: Vec<u8>,
    /// Sent before and not acknowledged: goes again with DUP set.
    dup: bool,
}

/// The message of an engine event: its topic and JSON payload.
pub fn event_message(prefix: &str, station: &str, e: &Event) -> (String, Value) {
    match e {
        Event::Result(r) => (result_topic(prefix, station, &r.row.source), r.message(station)),
        Event::Part(p) => {
            let part = p.get("part").and_then(Value::as_str).unwrap_or_default();
            let mut v = p.clone();
            if let Value::Object(m) = &mut v {
                m.insert("station".into(), Value::String(station.to_string()));
            }
            (part_topic(prefix, station, part), v)
        }
    }
}

/// The running publisher; stops (delivering what it can within
/// [`DRAIN_TIMEOUT`]) on [`MqttPublisher::stop`] or drop.
#[derive(Debug)]
pub struct MqttPublisher {
    stop: Arc<AtomicBool>,
    handle: Option<JoinHandle<()>>,
}

impl MqttPublisher {
    /// Publishes `station`'s events from now on, by its `[mqtt]` table;
    /// `None` when the configuration has none.
    pub fn start(station: &Station) -> Result<Option<Self>> {
        let Some(cfg) = station.config().mqtt.clone() else { return Ok(None) };
        let (host, port) = cfg.host_port().ok_or_else(|| StationError::Config {
            file: Default::default(),
            key: "mqtt.broker".into(),
            message: format!("expected host:port, got `{}`", cfg.broker),
        })?;
        let name = station.config().station.name.clone();
        let client_id = cfg.client_id.clone().unwrap_or_else(|| format!("weldsight-{name}"));
        let events = station.subscribe();
        let counters = station.metrics().mqtt();
        let stop = Arc::new(AtomicBool::new(false));
        let flag = Arc::clone(&stop);
        let handle = std::thread::Builder::new()
            .name("station-mqtt".into())
            .spawn(move || {
                let mut p = Publisher {
                    cfg,
                    host,
                    port,
                    client_id,
                    station: name,
                    counters,
                    outbox: VecDeque::new(),
                    conn: None,
                    inflight: BTreeMap::new(),
                    next_pkid: 1,
                    connected_once: false,
                    last_attempt: None,
                };
                p.run(&events, &flag);
            })
            .map_err(|e| StationError::Io { path: "mqtt thread".into(), source: e })?;
        Ok(Some(Self { stop, handle: Some(handle) }))
    }

    /// Stops: the events already emitted are delivered if the broker takes
    /// them within [`DRAIN_TIMEOUT`], then the client disconnects.
    pub fn stop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(h) = self.handle.take() {
            let _ = h.join();
        }
    }
}

impl Drop for MqttPublisher {
    fn drop(&mut self) {
        self.stop();
    }
}

struct Conn {
    stream: TcpStream,
    buf: Vec<u8>,
    last_sent: Instant,
    last_heard: Instant,
}

struct Publisher {
    cfg: MqttConfig,
    host: String,
    port: u16,
    client_id: String,
    station: String,
    counters: Arc<MqttCounters>,
    outbox: VecDeque<Message>,
    conn: Option<Conn>,
    inflight: BTreeMap<u16, Message>,
    next_pkid: u16,
    connected_once: bool,
    last_attempt: Option<Instant>,
}

impl Publisher {
    fn run(&mut self, events: &Receiver<Event>, stop: &AtomicBool) {
        let mut stopping_since: Option<Instant> = None;
        loop {
            let idle = self.conn.is_none() || (self.outbox.is_empty() && self.inflight.is_empty());
            match events.recv_timeout(if idle { POLL } else { Duration::ZERO }) {
                Ok(e) => {
                    self.enqueue(&e);
                    while let Ok(e) = events.try_recv() {
                        self.enqueue(&e);
                    }
                }
                Err(RecvTimeoutError::Timeout) => {}
                Err(RecvTimeoutError::Disconnected) => {
                    stopping_since.get_or_insert_with(Instant::now);
                }
            }
            if stop.load(Ordering::Relaxed) {
                let since = *stopping_since.get_or_insert_with(Instant::now);
                let done = self.outbox.is_empty() && self.inflight.is_empty();
                if done || since.elapsed() > DRAIN_TIMEOUT {
                    self.disconnect();
                    return;
                }
            }
            if self.conn.is_none() {
                self.try_connect();
            }
            if self.conn.is_some()
                && let Err(e) = self.pump()
            {
                self.lost(&e);
            }
            self.counters.queued.store((self.outbox.len() + self.inflight.len()) as u64, Ordering::Relaxed);
        }
    }

    fn enqueue(&mut self, e: &Event) {
        let (topic, payload) = event_message(&self.cfg.topic_prefix, &self.station, e);
        if self.outbox.len() + self.inflight.len() >= self.cfg.queue_capacity {
            self.counters.dropped.fetch_add(1, Ordering::Relaxed);
            return;
        }
        self.outbox.push_back(Message { topic, payload: payload.to_string().into_bytes(), dup: false });
    }

    fn try_connect(&mut self) {
        let wait = Duration::from_millis(self.cfg.reconnect_ms);
        if self.last_attempt.is_some_and(|t| t.elapsed() < wait) {
            return;
        }
        self.last_attempt = Some(Instant::now());
        match self.connect() {
            Ok(c) => {
                self.conn = Some(c);
                self.counters.connected.store(1, Ordering::Relaxed);
                if self.connected_once {
                    self.counters.reconnects.fetch_add(1, Ordering::Relaxed);
                }
                self.connected_once = true;
                // A new session (clean): what was sent and not acknowledged goes again, first.
                let unacked: Vec<Message> = std::mem::take(&mut self.inflight).into_values().collect();
                self.counters.resent.fetch_add(unacked.len() as u64, Ordering::Relaxed);
                for mut m in unacked.into_iter().rev() {
                    m.dup = true;
                    self.outbox.push_front(m);
                }
            }
            Err(_) => {
                self.counters.connection_errors.fetch_add(1, Ordering::Relaxed);
            }
        }
    }

    fn connect(&self) -> std::io::Result<Conn> {
        let addr = (self.host.as_str(), self.port)
            .to_socket_addrs()?
            .next()
            .ok_or_else(|| std::io::Error::new(ErrorKind::NotFound, "the broker's name resolves to no address"))?;
        let mut stream = TcpStream::connect_timeout(&addr, CONNECT_TIMEOUT)?;
        stream.set_nodelay(true)?;
        stream.write_all(&connect_packet(&self.client_id, self.cfg.keep_alive_s)?)?;
        stream.set_read_timeout(Some(CONNECT_TIMEOUT))?;
        let mut head = [0u8; 4];
        stream.read_exact(&mut head)?;
        // CONNACK: 0x20, remaining length 2, flags, return code (§3.2).
        if head[0] != 0x20 || head[1] != 2 {
            return Err(std::io::Error::new(ErrorKind::InvalidData, "the broker did not answer CONNACK"));
        }
        if head[3] != 0 {
            return Err(std::io::Error::new(
                ErrorKind::ConnectionRefused,
                format!("the broker refused the connection (return code {})", head[3]),
            ));
        }
        stream.set_read_timeout(Some(POLL))?;
        let now = Instant::now();
        Ok(Conn { stream, buf: Vec::new(), last_sent: now, last_heard: now })
    }

    /// Sends what the window allows, reads acknowledgements, keeps the connection alive.
    fn pump(&mut self) -> std::io::Result<()> {
        let qos = self.cfg.qos;
        let keep_alive = Duration::from_secs(self.cfg.keep_alive_s);
        let Some(conn) = self.conn.as_mut() else { return Ok(()) };
        while (qos == 0 || self.inflight.len() < MAX_INFLIGHT)
            && let Some(m) = self.outbox.pop_front()
        {
            if qos == 0 {
                conn.stream.write_all(&publish_packet(&m, None)?)?;
                self.counters.published.fetch_add(1, Ordering::Relaxed);
            } else {
                let mut pkid = self.next_pkid;
                // Packet ids run 1..=65535 and skip those still in flight.
                while self.inflight.contains_key(&pkid) {
                    pkid = pkid.checked_add(1).unwrap_or(1);
                }
                self.next_pkid = pkid.checked_add(1).unwrap_or(1);
                let packet = publish_packet(&m, Some(pkid))?;
                self.inflight.insert(pkid, m);
                conn.stream.write_all(&packet)?;
            }
            conn.last_sent = Instant::now();
        }
        let mut chunk = [0u8; 4096];
        match conn.stream.read(&mut chunk) {
            Ok(0) => return Err(std::io::Error::new(ErrorKind::UnexpectedEof, "the broker closed the connection")),
            Ok(n) => {
                conn.buf.extend_from_slice(chunk.get(..n).unwrap_or_default());
                conn.last_heard = Instant::now();
            }
            Err(e) if matches!(e.kind(), ErrorKind::WouldBlock | ErrorKind::TimedOut | ErrorKind::Interrupted) => {}
            Err(e) => return Err(e),
        }
        while let Some((header, body, used)) = next_packet(&conn.buf)? {
            if header >> 4 == 4
                && let [a, b, ..] = body[..]
            {
                // PUBACK (§3.4): the broker has the message.
                if self.inflight.remove(&u16::from_be_bytes([a, b])).is_some() {
                    self.counters.published.fetch_add(1, Ordering::Relaxed);
                }
            }
            conn.buf.drain(..used);
        }
        if conn.last_heard.elapsed() > keep_alive + keep_alive / 2 {
            return Err(std::io::Error::new(ErrorKind::TimedOut, "the broker stopped answering"));
        }
        if conn.last_sent.elapsed() >= keep_alive / 2 {
            conn.stream.write_all(&[0xC0, 0])?; // PINGREQ
            conn.last_sent = Instant::now();
        }
        Ok(())
    }

    fn lost(&mut self, _e: &std::io::Error) {
        self.conn = None;
        self.counters.connected.store(0, Ordering::Relaxed);
        self.counters.connection_errors.fetch_add(1, Ordering::Relaxed);
    }

    fn disconnect(&mut self) {
        if let Some(mut c) = self.conn.take() {
            let _ = c.stream.write_all(&[0xE0, 0]); // DISCONNECT
        }
        self.counters.connected.store(0, Ordering::Relaxed);
        self.counters.queued.store((self.outbox.len() + self.inflight.len()) as u64, Ordering::Relaxed);
    }
}

fn too_long() -> std::io::Error {
    std::io::Error::new(ErrorKind::InvalidInput, "an MQTT packet over 256 MiB")
}

/// The variable-length "remaining length" (§2.2.3).
fn remaining_length(mut n: usize, out: &mut Vec<u8>) -> std::io::Result<()> {
    if n > MAX_REMAINING {
        return Err(too_long());
    }
    loop {
        let mut byte = (n % 128) as u8;
        n /= 128;
        if n > 0 {
            byte |= 0x80;
        }
        out.push(byte);
        if n == 0 {
            return Ok(());
        }
    }
}

/// A UTF-8 string with its 2-byte length (§1.5.3).
fn string(s: &str, out: &mut Vec<u8>) -> std::io::Result<()> {
    let n = u16::try_from(s.len()).map_err(|_| too_long())?;
    out.extend_from_slice(&n.to_be_bytes());
    out.extend_from_slice(s.as_bytes());
    Ok(())
}

fn packet(header: u8, body: &[u8]) -> std::io::Result<Vec<u8>> {
    let mut out = Vec::with_capacity(body.len() + 5);
    out.push(header);
    remaining_length(body.len(), &mut out)?;
    out.extend_from_slice(body);
    Ok(out)
}

/// CONNECT, protocol level 4 (3.1.1), clean session (§3.1).
fn connect_packet(client_id: &str, keep_alive_s: u64) -> std::io::Result<Vec<u8>> {
    let mut body = Vec::new();
    string("MQTT", &mut body)?;
    body.push(4);
    body.push(0x02);
    body.extend_from_slice(&u16::try_from(keep_alive_s).unwrap_or(u16::MAX).to_be_bytes());
    string(client_id, &mut body)?;
    packet(0x10, &body)
}

/// PUBLISH (§3.3): QoS 1 with a packet id, QoS 0 without.
fn publish_packet(m: &Message, pkid: Option<u16>) -> std::io::Result<Vec<u8>> {
    let mut body = Vec::with_capacity(m.topic.len() + m.payload.len() + 4);
    string(&m.topic, &mut body)?;
    let mut header = 0x30;
    if let Some(id) = pkid {
        header |= 0x02;
        body.extend_from_slice(&id.to_be_bytes());
    }
    if m.dup && pkid.is_some() {
        header |= 0x08;
    }
    body.extend_from_slice(&m.payload);
    packet(header, &body)
}

/// The first whole packet in `buf`: its fixed header byte, its body, and the
/// bytes it takes; `None` while it is incomplete.
fn next_packet(buf: &[u8]) -> std::io::Result<Option<(u8, &[u8], usize)>> {
    let Some(&header) = buf.first() else { return Ok(None) };
    let (mut len, mut shift, mut i) = (0usize, 0u32, 1usize);
    loop {
        let Some(&b) = buf.get(i) else { return Ok(None) };
        len += usize::from(b & 0x7F) << shift;
        i += 1;
        if b & 0x80 == 0 {
            break;
        }
        shift += 7;
        if shift > 21 {
            return Err(std::io::Error::new(ErrorKind::InvalidData, "a malformed MQTT remaining length"));
        }
    }
    match buf.get(i..i + len) {
        Some(body) => Ok(Some((header, body, i + len))),
        None => Ok(None),
    }
}

/// A minimal subscriber for tests and tools: connects, subscribes to one
/// filter at QoS 1, and yields `(topic, payload)` as they come (each
/// acknowledged).
#[derive(Debug)]
pub struct Subscriber {
    stream: TcpStream,
    buf: Vec<u8>,
}

impl Subscriber {
    /// Connects to `broker` (`host:port`) as `client_id` and subscribes to
    /// `filter`; returns once the broker granted the subscription.
    pub fn connect(broker: &str, client_id: &str, filter: &str) -> std::io::Result<Self> {
        let addr = broker
            .to_socket_addrs()?
            .next()
            .ok_or_else(|| std::io::Error::new(ErrorKind::NotFound, "no address for the broker"))?;
        let mut stream = TcpStream::connect_timeout(&addr, CONNECT_TIMEOUT)?;
        stream.write_all(&connect_packet(client_id, 60)?)?;
        stream.set_read_timeout(Some(CONNECT_TIMEOUT))?;
        let mut head = [0u8; 4];
        stream.read_exact(&mut head)?;
        if head[0] != 0x20 || head[3] != 0 {
            return Err(std::io::Error::new(ErrorKind::ConnectionRefused, "the broker refused the subscriber"));
        }
        let mut body = vec![0, 1];
        string(filter, &mut body)?;
        body.push(1);
        stream.write_all(&packet(0x82, &body)?)?;
        let mut s = Self { stream, buf: Vec::new() };
        let deadline = Instant::now() + CONNECT_TIMEOUT;
        while Instant::now() < deadline {
            if let Some((h, body)) = s.packet(CONNECT_TIMEOUT)?
                && h >> 4 == 9
            {
                // SUBACK: granted QoS or 0x80 (failure).
                return match body.get(2) {
                    Some(0x80) | None => Err(std::io::Error::other("the broker refused the subscription")),
                    Some(_) => Ok(s),
                };
            }
        }
        Err(std::io::Error::new(ErrorKind::TimedOut, "no SUBACK"))
    }

    fn packet(&mut self, timeout: Duration) -> std::io::Result<Option<(u8, Vec<u8>)>> {
        let deadline = Instant::now() + timeout;
        loop {
            if let Some((h, body, used)) = next_packet(&self.buf)? {
                let out = (h, body.to_vec());
                self.buf.drain(..used);
                return Ok(Some(out));
            }
            let left = deadline.saturating_duration_since(Instant::now());
            if left.is_zero() {
                return Ok(None);
            }
            self.stream.set_read_timeout(Some(left.max(Duration::from_millis(1))))?;
            let mut chunk = [0u8; 8192];
            match self.stream.read(&mut chunk) {
                Ok(0) => return Err(std::io::Error::new(ErrorKind::UnexpectedEof, "the broker closed")),
                Ok(n) => self.buf.extend_from_slice(chunk.get(..n).unwrap_or_default()),
                Err(e) if matches!(e.kind(), ErrorKind::WouldBlock | ErrorKind::TimedOut) => return Ok(None),
                Err(e) => return Err(e),
            }
        }
    }

    /// The next message, waiting up to `timeout`; `None` when none came.
    pub fn next(&mut self, timeout: Duration) -> std::io::Result<Option<(String, Vec<u8>)>> {
        let deadline = Instant::now() + timeout;
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            let Some((h, body)) = self.packet(left)? else { return Ok(None) };
            if h >> 4 != 3 {
                continue;
            }
            let qos = (h >> 1) & 3;
            let bad = || std::io::Error::new(ErrorKind::InvalidData, "a malformed PUBLISH");
            let n = usize::from(u16::from_be_bytes([*body.first().ok_or_else(bad)?, *body.get(1).ok_or_else(bad)?]));
            let topic = String::from_utf8_lossy(body.get(2..2 + n).ok_or_else(bad)?).into_owned();
            let mut at = 2 + n;
            if qos > 0 {
                let id = body.get(at..at + 2).ok_or_else(bad)?;
                self.stream.write_all(&[0x40, 2, id[0], id[1]])?; // PUBACK
                at += 2;
            }
            return Ok(Some((topic, body.get(at..).unwrap_or_default().to_vec())));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn remaining_length_encodes_as_the_spec_table() -> std::io::Result<()> {
        // §2.2.3's table: 127 one byte, 128 two, 16383 two, 16384 three, 2097152 four.
        for (n, bytes) in [
            (0usize, vec![0x00]),
            (127, vec![0x7F]),
            (128, vec![0x80, 0x01]),
            (16_383, vec![0xFF, 0x7F]),
            (16_384, vec![0x80, 0x80, 0x01]),
            (2_097_152, vec![0x80, 0x80, 0x80, 0x01]),
            (MAX_REMAINING, vec![0xFF, 0xFF, 0xFF, 0x7F]),
        ] {
            let mut out = Vec::new();
            remaining_length(n, &mut out)?;
            assert_eq!(out, bytes, "{n}");
        }
        assert!(remaining_length(MAX_REMAINING + 1, &mut Vec::new()).is_err());
        Ok(())
    }

    #[test]
    fn packets_round_trip_through_the_reader() -> std::io::Result<()> {
        let mut m = Message { topic: "weldsight/a/result/cam".into(), payload: vec![b'x'; 300], dup: false };
        m.dup = true;
        assert_eq!(publish_packet(&m, Some(7))?[0], 0x3A, "DUP set on a resend");
        m.dup = false;
        let p = publish_packet(&m, Some(7))?;
        assert_eq!(p[0], 0x32);
        let mut buf = p.clone();
        buf.extend_from_slice(&[0x40, 2, 0, 7]);
        let (h, body, used) = next_packet(&buf)?.ok_or_else(|| std::io::Error::other("incomplete"))?;
        assert_eq!((h, used, body.len()), (0x32, p.len(), 2 + m.topic.len() + 2 + 300));
        assert_eq!(&body[2..2 + m.topic.len()], m.topic.as_bytes());
        assert_eq!(next_packet(&buf[used..])?, Some((0x40, &[0u8, 7][..], 4)));
        assert_eq!(next_packet(&p[..p.len() - 1])?, None, "an incomplete packet waits");
        let c = connect_packet("weldsight-x", 5)?;
        assert_eq!(&c[..12], &[0x10, 23, 0, 4, b'M', b'Q', b'T', b'T', 4, 0x02, 0, 5]);
        Ok(())
    }

    #[test]
    fn names_are_one_topic_level() {
        assert_eq!(topic_level("cam-1"), "cam-1");
        assert_eq!(topic_level("a/b#c+d%e"), "a%2Fb%23c%2Bd%25e");
        assert_eq!(result_topic("weldsight", "cell/3", "bead"), "weldsight/cell%2F3/result/bead");
        assert_eq!(part_topic("plant/x", "cell", "vessel+1"), "plant/x/cell/part/vessel%2B1");
    }
}
