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
    server.stop()?;
    station.shutdown();
    Ok(())
}
