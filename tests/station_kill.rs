//! `kill -9` of the station binary during a run (issue 17): two clients
//! upload captures over HTTP while the station is killed with SIGKILL at
//! seeded random moments (at least 3 kills) and restarted; each client
//! sends a capture again until it is answered. At the end, in SQLite and in
//! PostgreSQL alike: every result a client was answered with is stored, as
//! answered (no committed result lost); no capture is stored twice; every
//! capture has exactly one result; commit order has no hole; every part's
//! stored state counts exactly its stored frames. Bead, butt-joint and
//! narrow-butt stream captures are mixed (a stream source's turns start
//! again with each station).

use std::collections::{BTreeMap, HashMap};
use std::error::Error;
use std::net::{SocketAddr, TcpListener};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use data::sim::{Scene, SimRequest, simulate};
use rand::{Rng, SeedableRng};
use serde_json::Value;
use station::id::capture_id;
use station::load::HttpClient;
use station::store::Store;

mod common;

type R = common::TestResult;
type Res<T> = Result<T, Box<dyn Error>>;

const PG_URL: &str = "postgres://postgres@127.0.0.1:5432/test";
/// Kills per run (the issue asks for at least 3).
const KILLS: usize = 4;
/// Frames per part in this test's configuration.
const FRAMES_PER_PART: usize = 3;

/// A capture ready to upload.
struct Cap {
    name: String,
    image: Vec<u8>,
    sidecar: Vec<u8>,
    id: String,
}

/// `count` simulated captures of each kind, each sent `variants` times with
/// its own `sequence` (so its own id): enough captures that the run lasts
/// through the kills.
fn captures(dir: &common::TempDir, count: usize, variants: usize) -> Res<Vec<Cap>> {
    let mut out = Vec::new();
    // A few narrow-butt stream frames too (large images; a stream source's turns across restarts).
    let scenes = [
        (Scene::Bead, "bead", 7401, count),
        (Scene::ButtJoint, "joint", 7402, count),
        (Scene::NarrowButt, "nb", 7403, 2),
    ];
    for (scene, sub, seed, count) in scenes {
        let s =
            simulate(&SimRequest { scene, count, seed, shift: 0, out: dir.join(sub), without: Default::default() })?;
        for v in 0..variants {
            for (i, p) in s.captures.iter().enumerate() {
                let image = std::fs::read(p)?;
                let mut sc: Value = serde_json::from_slice(&std::fs::read(p.with_extension("json"))?)?;
                sc["sequence"] = Value::from(v * count + i);
                if scene == Scene::Bead {
                    sc["part"] = Value::String(format!("vessel-{v}-{}", i / FRAMES_PER_PART));
                }
                let sidecar = serde_json::to_vec(&sc)?;
                let id = capture_id(&image, &sidecar);
                let name = format!("{sub}-{v:02}-{i:03}.png");
                out.push(Cap { name, image, sidecar, id });
            }
        }
    }
    Ok(out)
}

fn free_port() -> Res<u16> {
    Ok(TcpListener::bind("127.0.0.1:0")?.local_addr()?.port())
}

struct Proc {
    child: Child,
}

fn spawn(config: &Path, db: &str, addr: SocketAddr, log: &Path) -> Res<Proc> {
    let log = std::fs::OpenOptions::new().create(true).append(true).open(log)?;
    let child = Command::new(env!("CARGO_BIN_EXE_weldsight"))
        .args(["station", "--config"])
        .arg(config)
        .args(["--db", db])
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(log)
        .spawn()?;
    let mut p = Proc { child };
    let start = Instant::now();
    loop {
        if let Ok(r) = HttpClient::new(addr).get("/v1/health")
            && r.status == 200
        {
            return Ok(p);
        }
        if let Some(status) = p.child.try_wait()? {
            return Err(format!("the station exited at start: {status}").into());
        }
        if start.elapsed() > Duration::from_secs(30) {
            let _ = p.child.kill();
            return Err("the station did not answer /v1/health within 30 s".into());
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// The run: clients upload every capture until answered while the station
/// is killed `KILLS` times; returns the answers (id -> result JSON without `id`).
fn run(tag: &str, db: &str, extra: &str, seed: u64) -> Res<(BTreeMap<String, Value>, Vec<Cap>, common::TempDir)> {
    let dir = common::TempDir::new(tag)?;
    let caps = captures(&dir, 12, 30)?;
    let port = free_port()?;
    let addr: SocketAddr = format!("127.0.0.1:{port}").parse()?;
    let config = dir.join("station.toml");
    std::fs::write(
        &config,
        format!(
            "[station]\nname = \"kill-cell\"\nlisten = \"{addr}\"\nworkers = 2\n{extra}\n\n\
             [[source]]\nname = \"bead-cam\"\nkind = \"bead\"\ncalibration = \"bead/calib.toml\"\nframes_per_part = {FRAMES_PER_PART}\n\n\
             [[source]]\nname = \"joint-cam\"\nkind = \"butt-joint\"\ncalibration = \"joint/calib.toml\"\n\n\
             [[source]]\nname = \"nb-cam\"\nkind = \"narrow-butt\"\ncalibration = \"nb/calib.toml\"\n"
        ),
    )?;
    let log = dir.join("station.log");
    let station = Arc::new(Mutex::new(spawn(&config, db, addr, &log)?));
    let answers: Arc<Mutex<BTreeMap<String, Value>>> = Arc::new(Mutex::new(BTreeMap::new()));
    let finished = Arc::new(AtomicUsize::new(0));
    let caps = Arc::new(caps);
    let mut clients = Vec::new();
    for c in 0..2usize {
        let (caps, answers, finished) = (Arc::clone(&caps), Arc::clone(&answers), Arc::clone(&finished));
        clients.push(std::thread::spawn(move || -> Result<(), String> {
            let mut http = HttpClient::new(addr);
            let deadline = Instant::now() + Duration::from_secs(240);
            for cap in caps.iter().skip(c).step_by(2) {
                loop {
                    if Instant::now() > deadline {
                        return Err(format!("{}: not answered in 240 s", cap.name));
                    }
                    match http.post_capture(&cap.name, &cap.image, &cap.sidecar) {
                        Ok(r) if r.status == 200 => {
                            let mut v = r.json().map_err(|e| e.to_string())?;
                            if v["id"] != cap.id.as_str() {
                                return Err(format!("{}: answered with id {}", cap.name, v["id"]));
                            }
                            if let Value::Object(m) = &mut v {
                                m.remove("id");
                                m.remove("part_verdict");
                            }
                            if let Ok(mut a) = answers.lock() {
                                a.insert(cap.id.clone(), v);
                            }
                            break;
                        }
                        // Killed mid-request, restarting, queue full: send it again.
                        _ => std::thread::sleep(Duration::from_millis(30)),
                    }
                }
            }
            finished.fetch_add(1, Ordering::Relaxed);
            Ok(())
        }));
    }
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let (mut kills, mut during) = (0, 0);
    // Each kill at a seeded moment within its share of the run, by answers
    // received, not by the clock: on a fast machine the clients would
    // otherwise be done before the kills, and the test would test nothing.
    let total = caps.len();
    let share = total / (KILLS + 1);
    while kills < KILLS {
        let target = kills * share + share / 2 + rng.random_range(0..share.max(2) / 2);
        let waited = Instant::now();
        while answers.lock().map_err(|_| "lock")?.len() < target
            && finished.load(Ordering::Relaxed) < 2
            && waited.elapsed() < Duration::from_secs(60)
        {
            std::thread::sleep(Duration::from_millis(2));
        }
        let mut st = station.lock().map_err(|_| "lock")?;
        if finished.load(Ordering::Relaxed) < 2 {
            during += 1;
        }
        st.child.kill()?; // SIGKILL
        st.child.wait()?;
        kills += 1;
        *st = spawn(&config, db, addr, &log)?;
    }
    for c in clients {
        c.join().map_err(|_| "a client panicked")??;
    }
    assert!(during >= 3, "only {during} of {KILLS} kills came while the clients were sending");
    // Every capture sent once more: answered from the store, the same result.
    let mut http = HttpClient::new(addr);
    for cap in caps.iter() {
        let r = http.post_capture(&cap.name, &cap.image, &cap.sidecar)?;
        assert_eq!(r.status, 200, "{}", String::from_utf8_lossy(&r.body));
        let mut v = r.json()?;
        if let Value::Object(m) = &mut v {
            m.remove("id");
            m.remove("part_verdict");
        }
        let answered = answers.lock().map_err(|_| "lock")?.get(&cap.id).cloned();
        assert_eq!(Some(v), answered, "{}: a re-send is not answered with the committed result", cap.name);
    }
    let mut st = station.lock().map_err(|_| "lock")?;
    st.child.kill()?;
    st.child.wait()?;
    drop(st);
    let answers = answers.lock().map_err(|_| "lock")?.clone();
    let caps = Arc::try_unwrap(caps).map_err(|_| "captures still shared")?;
    Ok((answers, caps, dir))
}

/// The checks on the store after the run.
fn check(store: &Store, answers: &BTreeMap<String, Value>, caps: &[Cap]) -> R {
    let rows = store.results_since(None, 100_000)?.unwrap_or_default();
    let mut per_id: HashMap<&str, usize> = HashMap::new();
    for r in &rows {
        *per_id.entry(r.id.as_str()).or_insert(0) += 1;
    }
    assert!(per_id.values().all(|&n| n == 1), "a capture stored twice");
    assert_eq!(rows.len(), caps.len(), "every capture has exactly one result");
    for c in caps {
        assert_eq!(per_id.get(c.id.as_str()), Some(&1), "{} has no result", c.name);
    }
    assert_eq!(rows.iter().map(|r| r.seq).collect::<Vec<_>>(), (1..=rows.len() as i64).collect::<Vec<_>>());
    for r in &rows {
        let answered = answers.get(&r.id).ok_or_else(|| format!("{} stored but never answered", r.id))?;
        let stored: Value = serde_json::from_str(&r.result)?;
        assert_eq!(&stored, answered, "{}: the stored result is not the one answered", r.id);
    }
    for p in store.parts()? {
        let frames: Vec<_> = rows.iter().filter(|r| r.part.as_deref() == Some(p.part.as_str())).collect();
        assert_eq!(frames.len(), FRAMES_PER_PART, "part {}", p.part);
        // Frames that count (parts.rs): measured ones in commit order, up to
        // the rejecting one, at most the part's frames.
        let counted = match &p.deciding {
            Some(d) => frames.iter().position(|r| &r.id == d).map_or(0, |i| i + 1),
            None => frames.len(),
        };
        let measured = frames.iter().take(counted).filter(|r| r.ok).count().min(FRAMES_PER_PART) as i64;
        assert_eq!(p.inspected, measured, "part {}: inspected frames against its stored frames", p.part);
        if frames.iter().all(|r| r.ok) {
            assert_ne!(p.verdict, "open", "part {} has every frame but no verdict", p.part);
        }
    }
    Ok(())
}

#[test]
fn sigkill_loses_nothing_in_sqlite() -> R {
    let probe = common::TempDir::new("station-kill-db")?;
    let db_path: PathBuf = probe.join("kill.db");
    let db = format!("sqlite:{}", db_path.display());
    let (answers, caps, _dir) = run("station-kill-sqlite", &db, "", 0x5151)?;
    check(&Store::open(&db)?, &answers, &caps)
}

/// `synchronous = NORMAL` (the WAL not synced per commit) keeps every
/// commit across a crash of the process as well.
#[test]
fn sigkill_loses_nothing_in_sqlite_synchronous_normal() -> R {
    let probe = common::TempDir::new("station-kill-db-normal")?;
    let db = format!("sqlite:{}", probe.join("kill.db").display());
    let (answers, caps, _dir) = run("station-kill-normal", &db, "sqlite_synchronous = \"normal\"", 0x7272)?;
    check(&Store::open(&db)?, &answers, &caps)
}

#[test]
fn sigkill_loses_nothing_in_postgres() -> R {
    let schema = format!("kill_test_{}", std::process::id());
    // The schema made and migrated here; the station reaches it through the search path.
    drop(Store::open_postgres(PG_URL, Some(&schema))?);
    let db = format!("{PG_URL}?options=-csearch_path%3D{schema}");
    let out = run("station-kill-pg", &db, "", 0x9090);
    let checked =
        out.and_then(|(answers, caps, _dir)| check(&Store::open_postgres(PG_URL, Some(&schema))?, &answers, &caps));
    Store::drop_postgres_schema(PG_URL, &schema)?;
    checked
}
