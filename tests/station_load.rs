//! CI's short version of the station's load test (benches/station_load.rs
//! runs the 10 minutes at 120 captures/s): two simulated cameras
//! send 640×480 bead and joint captures over HTTP on loopback for 20 s at a
//! fixed rate, then 3 s as fast as 4 connections go; every capture sent is
//! answered and stored exactly once, nothing else is stored. It asserts on
//! loss and duplicates only, not on latency (the figures are printed).

use std::sync::Arc;
use std::time::Duration;

use station::config::StationConfig;
use station::engine::Station;
use station::http::HttpServer;
use station::load::{LoadParams, bead_and_joint_cameras, load_station_toml, run};

mod common;

/// Captures per second, both cameras together.
const RATE: f64 = 40.0;
/// Length of the fixed-rate phase.
const SECONDS: f64 = 20.0;
/// Frames of a part (a vessel), as the bench sends them.
const FRAMES_PER_PART: u64 = 60;

#[test]
fn twenty_seconds_of_load_lose_and_duplicate_nothing() -> common::TestResult {
    let dir = common::TempDir::new("station-load")?;
    let cameras = bead_and_joint_cameras(dir.path(), 8, RATE / 2.0, 17_101)?;
    let text = load_station_toml("127.0.0.1:0", "sqlite:load.db", 2, "");
    let config = StationConfig::parse(&text, &dir.join("station.toml"), dir.path())?;
    let addr = config.listen_addr()?;
    let station = Arc::new(Station::start(config, None)?);
    let server = HttpServer::start(Arc::clone(&station), addr, false)?;
    let report = run(&LoadParams {
        addr: server.addr(),
        cameras,
        duration: Duration::from_secs_f64(SECONDS),
        connections_per_camera: 4,
        saturation: Duration::from_secs(3),
        saturation_connections: 4,
        sequence_base: 0,
        frames_per_part: FRAMES_PER_PART,
    })?;
    eprint!("{}", report.text());
    assert_eq!(report.sent, (RATE * SECONDS) as usize);
    assert_eq!(report.answered, report.sent, "every capture is answered");
    assert!(report.saturation_answered > 0);
    assert_eq!(report.lost, 0, "sent captures missing from the store");
    assert_eq!(report.duplicated, 0, "captures stored twice");
    assert_eq!(report.foreign, 0, "stored results nobody sent");
    let stored = station.store().results_since(None, 100_000)?.unwrap_or_default().len();
    assert_eq!(stored, report.sent + report.saturation_answered);
    // Every frame counted in its part once under concurrent commits: a
    // part's inspected frames are its measured captures in commit order up
    // to the one that decided it (all of them while it is open), and a part
    // accepted or warned has exactly its 60.
    let results = station.store().results_since(None, 100_000)?.unwrap_or_default();
    let parts = station.store().parts()?;
    assert!(parts.len() >= 2 * (SECONDS as usize * RATE as usize / 2) / FRAMES_PER_PART as usize);
    for p in &parts {
        let caps: Vec<_> = results.iter().filter(|r| r.part.as_deref() == Some(p.part.as_str())).collect();
        let upto = match &p.deciding {
            Some(d) => caps
                .iter()
                .position(|r| &r.id == d)
                .ok_or_else(|| format!("{}: deciding capture not stored", p.part))?,
            None => caps.len().saturating_sub(1),
        };
        let measured = caps.iter().take(upto + 1).filter(|r| r.ok).count() as i64;
        assert_eq!(p.inspected, measured, "part {} ({})", p.part, p.verdict);
        if p.verdict == "accept" || p.verdict == "warn" {
            assert_eq!(p.inspected, FRAMES_PER_PART as i64, "part {}", p.part);
        }
    }
    server.stop()?;
    station.shutdown();
    Ok(())
}
