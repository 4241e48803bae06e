//! The station's MQTT output over real connections to the project's
//! Mosquitto (127.0.0.1:1883): a test subscriber receives one message per
//! committed result and per decided part, and each matches what the store
//! holds; with the broker away (a TCP relay the test cuts) the station goes
//! on answering, counts the lost connection, reconnects, and the messages
//! of the outage still arrive.
//!
//! Each test publishes under a topic prefix of its own (process id and
//! time), so that parallel runs on one broker do not see each other.

use std::collections::BTreeMap;
use std::error::Error;
use std::io::{Read, Write};
use std::net::{Shutdown, TcpListener, TcpStream};
use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use serde_json::Value;
use station::config::StationConfig;
use station::engine::{CaptureIn, Station};
use station::mqtt::{MqttPublisher, Subscriber};

mod common;

type R = common::TestResult;
type Res<T> = Result<T, Box<dyn Error>>;

/// The project's broker.
const BROKER: &str = "127.0.0.1:1883";

fn unique(tag: &str) -> String {
    let nanos = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_nanos());
    format!("{tag}-{}-{nanos}", std::process::id())
}

/// Simulated bead and joint sets (seeded).
type Fixture = common::StripeSets;

fn fixture(tag: &str, count: usize) -> Res<Fixture> {
    common::stripe_sets(tag, count, [7301, 7302])
}

fn config(f: &Fixture, broker: &str, prefix: &str) -> Res<StationConfig> {
    let text = format!(
        r#"
[station]
name = "mqtt-cell"
workers = 2

[mqtt]
broker = "{broker}"
topic_prefix = "{prefix}"
reconnect_ms = 100
keep_alive_s = 2

[[source]]
name = "bead-cam"
kind = "bead"
calibration = "bead/calib.toml"
frames_per_part = 2

[[source]]
name = "joint/cam"
kind = "butt-joint"
calibration = "joint/calib.toml"
"#
    );
    Ok(StationConfig::parse(&text, Path::new("station.toml"), f.dir.path())?)
}

fn capture(path: &Path, part: Option<&str>) -> Res<CaptureIn> {
    let image = std::fs::read(path)?;
    let mut sidecar: Value = serde_json::from_slice(&std::fs::read(path.with_extension("json"))?)?;
    if let (Some(p), Value::Object(m)) = (part, &mut sidecar) {
        m.insert("part".into(), Value::String(p.into()));
    }
    let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    Ok(CaptureIn { source: None, name, image, sidecar: serde_json::to_vec(&sidecar)? })
}

/// Messages on `sub` until `n` distinct ones came (a resend counts once) or `timeout`.
fn collect(sub: &mut Subscriber, n: usize, timeout: Duration) -> Res<BTreeMap<String, (String, Value)>> {
    let mut got = BTreeMap::new();
    collect_into(sub, &mut got, n, timeout)?;
    Ok(got)
}

/// Adds messages to `got` until it holds `n` distinct ones or `timeout`
/// passes. A message sent again (QoS 1: its acknowledgement was lost in a
/// cut) lands on the key it already has, so it is not counted twice.
fn collect_into(sub: &mut Subscriber, got: &mut BTreeMap<String, (String, Value)>, n: usize, timeout: Duration) -> R {
    let start = Instant::now();
    while got.len() < n && start.elapsed() < timeout {
        if let Some((topic, payload)) = sub.next(Duration::from_millis(200))? {
            let v: Value = serde_json::from_slice(&payload)?;
            let key = match v.get("id").and_then(Value::as_str) {
                Some(id) => format!("result:{id}"),
                None => format!("part:{}", v["part"].as_str().unwrap_or_default()),
            };
            got.insert(key, (topic, v));
        }
    }
    Ok(())
}

/// Every result message matches its stored row, every part message its stored part.
fn check_against_store(st: &Station, prefix: &str, got: &BTreeMap<String, (String, Value)>) -> R {
    let rows = st.store().results_since(None, 1000)?.unwrap_or_default();
    for r in &rows {
        let (topic, v) = got.get(&format!("result:{}", r.id)).ok_or_else(|| format!("no message for {}", r.id))?;
        let level = r.source.replace('/', "%2F");
        assert_eq!(topic, &format!("{prefix}/mqtt-cell/result/{level}"));
        assert_eq!(v["seq"], r.seq);
        assert_eq!(v["source"], r.source.as_str());
        assert_eq!(v["kind"], r.kind.as_str());
        assert_eq!(v["ok"], r.ok);
        assert_eq!(v["verdict"].as_str(), r.verdict.as_deref());
        assert_eq!(v["part"].as_str(), r.part.as_deref());
        assert_eq!(v["committed_at_us"], r.committed_at_us);
        assert_eq!(v["result"], serde_json::from_str::<Value>(&r.result)?, "{}", r.id);
    }
    let parts: Vec<_> = st.store().parts()?.into_iter().filter(|p| p.verdict != "open").collect();
    for p in &parts {
        let (topic, v) =
            got.get(&format!("part:{}", p.part)).ok_or_else(|| format!("no message for part {}", p.part))?;
        assert_eq!(topic, &format!("{prefix}/mqtt-cell/part/{}", p.part));
        assert_eq!(v["verdict"], p.verdict.as_str());
        assert_eq!(v["frames_inspected"], p.inspected);
        // The captures up to the decision (frames after it are stored but change nothing).
        let stored = st.store().part_captures(&p.part)?;
        let told: Vec<String> = serde_json::from_value(v["captures"].clone())?;
        assert!(!told.is_empty() && stored.starts_with(&told), "part {}: {told:?} against {stored:?}", p.part);
        assert_eq!(v["deciding_capture"].as_str(), p.deciding.as_deref());
    }
    assert_eq!(got.len(), rows.len() + parts.len(), "messages beyond the stored rows");
    Ok(())
}

#[test]
fn a_subscriber_receives_each_stored_verdict_and_part_verdict() -> R {
    let f = fixture("station-mqtt", 4)?;
    let prefix = unique("wstest");
    let mut sub = Subscriber::connect(BROKER, &unique("sub"), &format!("{prefix}/#"))?;
    let st = Station::start(config(&f, BROKER, &prefix)?, None)?;
    let mut publisher = MqttPublisher::start(&st)?.ok_or("no publisher for an [mqtt] table")?;
    for (i, p) in f.beads.iter().enumerate() {
        let part = format!("vessel-{}", i / 2);
        st.process(capture(p, Some(&part))?).map_err(|e| e.to_string())?;
    }
    for p in &f.joints {
        st.process(capture(p, None)?).map_err(|e| e.to_string())?;
    }
    // A duplicate is answered from the store and publishes nothing new.
    st.process(capture(&f.joints[0], None)?).map_err(|e| e.to_string())?;
    // 8 results and 2 parts (two frames each).
    let got = collect(&mut sub, 10, Duration::from_secs(20))?;
    check_against_store(&st, &prefix, &got)?;
    assert_eq!(got.len(), 10);
    // Nothing else comes (the duplicate).
    assert_eq!(sub.next(Duration::from_millis(500))?.map(|(t, _)| t), None);
    publisher.stop();
    let m = st.metrics_text();
    assert!(m.contains("weldsight_mqtt_published_total{station=\"mqtt-cell\"} 10"), "{m}");
    assert!(m.contains("weldsight_mqtt_dropped_total{station=\"mqtt-cell\"} 0"), "{m}");
    Ok(())
}

/// A TCP relay to the broker that the test can cut (closing every
/// connection and refusing new ones) and restore.
struct Relay {
    port: u16,
    down: Arc<AtomicBool>,
    conns: Arc<Mutex<Vec<TcpStream>>>,
}

impl Relay {
    fn start() -> Res<Self> {
        let listener = TcpListener::bind("127.0.0.1:0")?;
        let port = listener.local_addr()?.port();
        let down = Arc::new(AtomicBool::new(false));
        let conns: Arc<Mutex<Vec<TcpStream>>> = Arc::new(Mutex::new(Vec::new()));
        let (d, c) = (Arc::clone(&down), Arc::clone(&conns));
        std::thread::spawn(move || {
            for client in listener.incoming().flatten() {
                if d.load(Ordering::SeqCst) {
                    let _ = client.shutdown(Shutdown::Both);
                    continue;
                }
                let Ok(upstream) = TcpStream::connect(BROKER) else { continue };
                let pipe = |mut a: TcpStream, mut b: TcpStream| {
                    std::thread::spawn(move || {
                        let mut buf = [0u8; 16384];
                        while let Ok(n) = a.read(&mut buf) {
                            if n == 0 || b.write_all(&buf[..n]).is_err() {
                                break;
                            }
                        }
                        let _ = a.shutdown(Shutdown::Both);
                        let _ = b.shutdown(Shutdown::Both);
                    });
                };
                if let (Ok(c1), Ok(u1), Ok(c2), Ok(u2)) =
                    (client.try_clone(), upstream.try_clone(), client.try_clone(), upstream.try_clone())
                {
                    if let Ok(mut list) = c.lock() {
                        list.push(c2);
                        list.push(u2);
                    }
                    pipe(c1, upstream);
                    pipe(u1, client);
                }
            }
        });
        Ok(Self { port, down, conns })
    }

    fn cut(&self) {
        self.down.store(true, Ordering::SeqCst);
        if let Ok(mut list) = self.conns.lock() {
            for s in list.drain(..) {
                let _ = s.shutdown(Shutdown::Both);
            }
        }
    }

    fn restore(&self) {
        self.down.store(false, Ordering::SeqCst);
    }
}

fn metric(st: &Station, name: &str) -> f64 {
    let text = st.metrics_text();
    text.lines()
        .find(|l| l.starts_with(&format!("weldsight_{name}{{")))
        .and_then(|l| l.rsplit(' ').next())
        .and_then(|v| v.parse().ok())
        .unwrap_or(f64::NAN)
}

#[test]
fn the_station_outlives_its_broker_and_catches_up() -> R {
    let f = fixture("station-mqtt-down", 3)?;
    let prefix = unique("wsdown");
    let relay = Relay::start()?;
    let mut sub = Subscriber::connect(BROKER, &unique("sub"), &format!("{prefix}/#"))?;
    // The broker is away from the start.
    relay.cut();
    let st = Station::start(config(&f, &format!("127.0.0.1:{}", relay.port), &prefix)?, None)?;
    let mut publisher = MqttPublisher::start(&st)?.ok_or("no publisher")?;
    let started = Instant::now();
    let a = st.process(capture(&f.beads[0], None)?).map_err(|e| e.to_string())?;
    assert!(a.row.ok, "the station answers while the broker is away");
    while metric(&st, "mqtt_connection_errors_total") < 1.0 && started.elapsed() < Duration::from_secs(10) {
        std::thread::sleep(Duration::from_millis(20));
    }
    assert!(metric(&st, "mqtt_connection_errors_total") >= 1.0, "{}", st.metrics_text());
    assert_eq!(metric(&st, "mqtt_connected"), 0.0);
    // The broker comes; the first message goes out.
    relay.restore();
    let got = collect(&mut sub, 1, Duration::from_secs(10))?;
    assert_eq!(got.len(), 1, "the message held during the outage did not arrive");
    // Cut again mid-run: captures keep being answered, and their messages arrive after the reconnection.
    relay.cut();
    for p in f.beads[1..].iter().chain(&f.joints) {
        st.process(capture(p, None)?).map_err(|e| e.to_string())?;
    }
    std::thread::sleep(Duration::from_millis(300));
    relay.restore();
    // Until all six are in: the first one may come again, its acknowledgement lost in the cut.
    let mut all = got;
    collect_into(&mut sub, &mut all, 6, Duration::from_secs(15))?;
    check_against_store(&st, &prefix, &all)?;
    assert_eq!(all.len(), 6);
    assert!(metric(&st, "mqtt_reconnects_total") >= 1.0, "{}", st.metrics_text());
    assert_eq!(metric(&st, "mqtt_connected"), 1.0);
    publisher.stop();
    Ok(())
}
