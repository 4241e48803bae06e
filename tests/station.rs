//! The station's engine end to end on simulated captures: each capture
//! stored once with the verdict the typed pipeline gives for the same file,
//! refusals answered with their reason and counted without stopping the
//! station, part verdicts, back pressure and a draining shutdown, the
//! watched directory's ordering (moved only once committed), and the same
//! rows in SQLite and in the real PostgreSQL.

use std::error::Error;
use std::path::Path;
use std::sync::Arc;
use std::time::{Duration, Instant};

use infer::measure::{StripeStation, StripeTask};
use serde_json::Value;
use station::config::StationConfig;
use station::engine::{CaptureIn, Refusal, Station};
use station::id::capture_id;
use station::store::{ResultRow, Store};
use station::watch::Watcher;

mod common;

type R = common::TestResult;
type Res<T> = Result<T, Box<dyn Error>>;

const PG_URL: &str = "postgres://postgres@127.0.0.1:5432/test";

/// Simulated bead and joint sets (seeded).
type Fixture = common::StripeSets;

fn fixture(tag: &str, count: usize) -> Res<Fixture> {
    common::stripe_sets(tag, count, [7101, 7102])
}

impl Fixture {
    fn config(&self, extra_station: &str, extra_bead: &str) -> Res<StationConfig> {
        let text = format!(
            r#"
[station]
name = "test-cell"
db = "sqlite:station.db"
{extra_station}

[[source]]
name = "bead-cam"
kind = "bead"
calibration = "bead/calib.toml"
{extra_bead}

[[source]]
name = "joint-cam"
kind = "butt-joint"
calibration = "joint/calib.toml"
"#
        );
        Ok(StationConfig::parse(&text, Path::new("station.toml"), self.dir.path())?)
    }
}

fn capture(path: &Path, source: Option<&str>, part: Option<&str>) -> Res<CaptureIn> {
    let image = std::fs::read(path)?;
    let mut sidecar: Value = serde_json::from_slice(&std::fs::read(path.with_extension("json"))?)?;
    if let (Some(p), Value::Object(m)) = (part, &mut sidecar) {
        m.insert("part".into(), Value::String(p.into()));
    }
    let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    Ok(CaptureIn { source: source.map(str::to_string), name, image, sidecar: serde_json::to_vec(&sidecar)? })
}

/// What the typed pipeline says of the file itself: the bead verdict or the joint label.
fn direct_verdict(task: StripeTask, path: &Path) -> Option<String> {
    let mut st = StripeStation::new(task, None);
    let v = st.measure(path).to_json();
    v.get("verdict").or_else(|| v.get("label")).and_then(Value::as_str).map(str::to_string)
}

#[test]
fn each_capture_is_stored_once_with_the_pipelines_verdict() -> R {
    let f = fixture("station-engine", 6)?;
    let st = Station::start(f.config("workers = 2", "")?, None)?;
    let mut ids = Vec::new();
    for (paths, source, task) in [
        (&f.beads, "bead-cam", StripeTask::Bead(Default::default(), Default::default())),
        (&f.joints, "joint-cam", StripeTask::Joint(Default::default())),
    ] {
        for p in paths {
            let cap = capture(p, Some(source), None)?;
            let id = capture_id(&cap.image, &cap.sidecar);
            let a = st.process(cap.clone()).map_err(|e| format!("{}: {e}", p.display()))?;
            assert_eq!(a.row.id, id);
            assert!(!a.duplicate);
            assert!(a.row.ok, "{}: {}", p.display(), a.row.result);
            assert_eq!(a.row.verdict, direct_verdict(task.clone(), p), "{}", p.display());
            let json = a.json();
            assert_eq!(json["id"], Value::String(id.clone()));
            assert_eq!(json["capture"].as_str(), p.file_name().and_then(|n| n.to_str()));
            // Sent again: answered from the store, the same row.
            let again = st.process(cap)?;
            assert!(again.duplicate);
            assert_eq!(again.row, a.row);
            ids.push(id);
        }
    }
    let rows = st.store().results_since(None, 1000)?.unwrap_or_default();
    assert_eq!(rows.iter().map(|r| r.id.clone()).collect::<Vec<_>>(), ids, "one row per capture, in commit order");
    assert_eq!(rows.iter().map(|r| r.seq).collect::<Vec<_>>(), (1..=12).collect::<Vec<i64>>());
    assert_eq!(st.metrics().outcome("ok"), 12);
    assert_eq!(st.metrics().outcome("duplicate"), 12);
    Ok(())
}

#[test]
fn bad_captures_are_refused_with_a_reason_and_counted() -> R {
    let f = fixture("station-refuse", 2)?;
    let st = Station::start(f.config("upload_limit_bytes = 2000000", "")?, None)?;
    let good = capture(&f.beads[0], Some("bead-cam"), None)?;
    let mut corrupt = good.clone();
    corrupt.image = b"\x89PNG\r\n\x1a\nnot really".to_vec();
    let mut oversized = good.clone();
    oversized.image = vec![0; 2_000_001];
    let mut unknown_kind = good.clone();
    unknown_kind.sidecar = br#"{"kind": "weld-seam"}"#.to_vec();
    let mut not_json = good.clone();
    not_json.sidecar = b"{kind: bead".to_vec();
    let mut bad_part = good.clone();
    bad_part.sidecar = br#"{"kind": "bead", "part": 17}"#.to_vec();
    let mislabelled = CaptureIn { source: Some("joint-cam".into()), ..good.clone() };
    let unknown_source = CaptureIn { source: Some("cam-9".into()), ..good.clone() };
    let cases = [
        (corrupt, "corrupt", "cannot decode"),
        (oversized, "oversized", "upload_limit_bytes"),
        (unknown_kind, "bad-sidecar", "weld-seam"),
        (not_json, "bad-sidecar", "sidecar"),
        (bad_part, "bad-sidecar", "`part`"),
        (mislabelled, "wrong-kind", "joint-cam"),
        (unknown_source, "unknown-source", "cam-9"),
    ];
    for (cap, reason, says) in cases {
        match st.process(cap) {
            Ok(a) => return Err(format!("accepted a {reason} capture: {}", a.row.result).into()),
            Err(e) => {
                assert_eq!(e.reason(), reason, "{e}");
                assert!(e.to_string().contains(says), "`{e}` does not say `{says}`");
            }
        }
    }
    let text = st.metrics_text();
    for (reason, n) in [("corrupt", 1), ("oversized", 1), ("bad-sidecar", 3), ("wrong-kind", 1), ("unknown-source", 1)]
    {
        let line = format!("weldsight_captures_total{{station=\"test-cell\",outcome=\"{reason}\"}} {n}");
        assert!(text.contains(&line), "missing `{line}` in\n{text}");
    }
    // Still running: a good capture (its source picked by its kind) is measured.
    let a = st.process(CaptureIn { source: None, ..good })?;
    assert!(a.row.ok);
    assert_eq!(a.row.source, "bead-cam");
    assert_eq!(st.store().results_since(None, 100)?.map(|r| r.len()), Some(1), "refusals are not stored");
    Ok(())
}

#[test]
fn parts_follow_their_frames_and_time_out() -> R {
    let f = fixture("station-parts", 4)?;
    let st = Station::start(f.config("workers = 1", "frames_per_part = 3\npart_timeout_s = 0.3")?, None)?;
    let verdicts: Vec<Option<String>> = f.beads[..3]
        .iter()
        .map(|p| direct_verdict(StripeTask::Bead(Default::default(), Default::default()), p))
        .collect();
    // The rules by hand: the first rejecting frame decides, else warn if any warned, else accept.
    let first_reject = verdicts.iter().position(|v| v.as_deref() == Some("reject"));
    let expected = match first_reject {
        Some(_) => "reject",
        None if verdicts.iter().any(|v| v.as_deref() == Some("warn")) => "warn",
        None => "accept",
    };
    let deciding = first_reject.unwrap_or(2);
    let mut ids = Vec::new();
    for (i, p) in f.beads[..3].iter().enumerate() {
        let a = st.process(capture(p, None, Some("vessel-1"))?)?;
        ids.push(a.row.id.clone());
        let pv = a.json().get("part_verdict").and_then(Value::as_str).map(str::to_string);
        if i == deciding {
            assert_eq!(pv.as_deref(), Some(expected), "frame {i} decides the part");
        } else {
            assert_eq!(pv, None, "frame {i} does not decide the part");
        }
    }
    let part = st.part("vessel-1")?.ok_or("part vessel-1 missing")?;
    assert_eq!(part["verdict"], expected);
    assert_eq!(part["captures"], serde_json::json!(ids));
    // One frame of three, then nothing: incomplete after the timeout.
    st.process(capture(&f.beads[3], None, Some("vessel-2"))?)?;
    assert_eq!(st.part("vessel-2")?.ok_or("part vessel-2 missing")?["verdict"], "open");
    std::thread::sleep(Duration::from_millis(700));
    assert_eq!(st.part("vessel-2")?.ok_or("part vessel-2 missing")?["verdict"], "incomplete");
    assert_eq!(st.part("vessel-9")?, None);
    Ok(())
}

#[test]
fn a_full_queue_pushes_back_and_shutdown_drains() -> R {
    let f = fixture("station-queue", 8)?;
    let st = Station::start(f.config("workers = 1\nqueue_capacity = 2", "")?, None)?;
    let mut tickets = Vec::new();
    let mut full = 0;
    for p in &f.beads {
        match st.submit(capture(p, None, None)?) {
            Ok(t) => tickets.push(t),
            Err(Refusal::QueueFull) => full += 1,
            Err(e) => return Err(e.to_string().into()),
        }
    }
    assert!(full > 0, "8 captures at once into a queue of 2 with one worker: none refused");
    assert!(tickets.len() >= 2);
    st.shutdown();
    assert_eq!(st.submit(capture(&f.beads[0], None, None)?).err(), Some(Refusal::ShuttingDown));
    for t in &tickets {
        let a = t.try_answer().ok_or("a queued capture was not answered by the drain")?.map_err(|e| e.to_string())?;
        assert_eq!(a.row.id, t.id);
    }
    assert_eq!(st.store().results_since(None, 100)?.map(|r| r.len()), Some(tickets.len()));
    assert_eq!(st.metrics().outcome("queue-full"), full);
    Ok(())
}

#[test]
fn a_watched_pair_is_moved_only_after_its_result_is_committed() -> R {
    let f = fixture("station-watch", 4)?;
    let inbox = f.dir.join("inbox");
    std::fs::create_dir_all(&inbox)?;
    let st = Arc::new(Station::start(f.config("", "")?, None)?);
    // Each pair's id, computed from the files as they were dropped in.
    let mut expected = Vec::new();
    for p in &f.beads {
        let name = p.file_name().ok_or("no file name")?;
        std::fs::copy(p, inbox.join(name))?;
        std::fs::copy(p.with_extension("json"), inbox.join(name).with_extension("json"))?;
        expected.push((
            inbox.join("done").join(name),
            capture_id(&std::fs::read(p)?, &std::fs::read(p.with_extension("json"))?),
        ));
    }
    std::fs::write(inbox.join("broken.png"), b"not an image")?;
    std::fs::write(inbox.join("broken.json"), br#"{"kind": "bead"}"#)?;
    let mut w = Watcher::start(Arc::clone(&st), "bead-cam", &inbox)?;
    let start = Instant::now();
    let left = |d: &Path| -> usize {
        std::fs::read_dir(d).map(|e| e.filter_map(|e| e.ok()).filter(|e| e.path().is_file()).count()).unwrap_or(0)
    };
    while left(&inbox) > 0 && start.elapsed() < Duration::from_secs(30) {
        // Every pair already moved has its row in the store.
        for (moved, id) in &expected {
            if moved.exists() {
                assert!(st.store().result(id)?.is_some(), "{} moved before its result was committed", moved.display());
            }
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    w.stop();
    assert_eq!(left(&inbox), 0, "pairs left in the inbox");
    for (moved, id) in &expected {
        let row = st.store().result(id)?.ok_or("a watched capture has no result")?;
        let dir = if row.ok { "done" } else { "failed" };
        let at = inbox.join(dir).join(moved.file_name().ok_or("no name")?);
        assert!(at.exists() && at.with_extension("json").exists(), "{} missing", at.display());
    }
    assert!(inbox.join("failed/broken.png").exists() && inbox.join("failed/broken.json").exists());
    let why = std::fs::read_to_string(inbox.join("failed/broken.error.txt"))?;
    assert!(why.starts_with("corrupt:"), "{why}");
    Ok(())
}

/// A stored row as compared across backends: id, seq, source, part, ok, verdict, result.
type Comparable = (String, i64, String, Option<String>, bool, Option<String>, Value);

/// The rows as compared across backends: the result without its timings.
fn comparable(rows: Vec<ResultRow>) -> Res<Vec<Comparable>> {
    rows.into_iter()
        .map(|r| {
            let mut v: Value = serde_json::from_str(&r.result)?;
            if let Value::Object(m) = &mut v {
                m.remove("elapsed_us");
            }
            Ok((r.id, r.seq, r.source, r.part, r.ok, r.verdict, v))
        })
        .collect()
}

#[test]
fn sqlite_and_postgres_stations_store_the_same_rows() -> R {
    let f = fixture("station-pg", 3)?;
    let schema = format!("station_test_{}", std::process::id());
    let mut runs = Vec::new();
    for pg in [false, true] {
        let config = f.config("workers = 1", "frames_per_part = 2")?;
        let store = if pg { Store::open_postgres(PG_URL, Some(&schema))? } else { Store::open(&config.station.db)? };
        assert_eq!(store.is_postgres(), pg);
        let st = Station::with_store(config, store)?;
        let run = (|| -> Res<_> {
            for (i, p) in f.beads.iter().chain(&f.joints).enumerate() {
                let part = (i < 3).then_some("vessel-a");
                st.process(capture(p, None, part)?).map_err(|e| e.to_string())?;
                st.process(capture(p, None, part)?).map_err(|e| e.to_string())?;
            }
            let rows = comparable(st.store().results_since(None, 100)?.unwrap_or_default())?;
            let parts: Vec<_> =
                st.store().parts()?.into_iter().map(|p| (p.part, p.verdict, p.inspected, p.deciding)).collect();
            Ok((rows, parts))
        })();
        drop(st);
        if pg {
            Store::drop_postgres_schema(PG_URL, &schema)?;
        }
        runs.push(run?);
    }
    let (pg, sqlite) = (runs.pop().ok_or("no run")?, runs.pop().ok_or("no run")?);
    assert_eq!(sqlite.0.len(), 6);
    assert_eq!(sqlite.1.len(), 1);
    assert_eq!(sqlite, pg);
    Ok(())
}

#[test]
fn a_source_with_a_seam_axis_measures_posed_captures_across_the_weld() -> R {
    let f = fixture("station-seam-axis", 2)?;
    let st = Station::start(f.config("", "seam_axis = [0.0, 1.0, 0.0]")?, None)?;
    let task = StripeTask::Bead(Default::default(), Default::default());
    for p in &f.beads {
        let a = st.process(capture(p, Some("bead-cam"), None)?)?;
        assert!(a.row.ok, "{}: {}", p.display(), a.row.result);
        let stored: Value = serde_json::from_str(&a.row.result)?;
        // The simulated captures carry their robot_pose: the section was taken across the weld...
        assert!(stored.get("weld_axis_camera").is_some_and(Value::is_array), "{stored}");
        assert!(stored.get("crest_base_mm").is_some_and(Value::is_array), "{stored}");
        // ...and the stored height is the library's across-weld height, not the plain one.
        let across = StripeStation::new(task.clone(), None).with_seam_axis(Some([0.0, 1.0, 0.0])).measure(p).to_json();
        assert_eq!(stored["height_mm"], across["height_mm"], "{}", p.display());
        let plain = StripeStation::new(task.clone(), None).measure(p).to_json();
        assert!(plain.get("weld_axis_camera").is_none());
    }
    Ok(())
}
