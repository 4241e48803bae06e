//! The station's load test (issue 17): two simulated 60 fps cameras (bead
//! and butt joint, 640×480, a pool of pre-generated captures each, every
//! capture with its own sidecar and so its own id) send over HTTP on
//! loopback to a station in this process (SQLite store, WAL,
//! `synchronous = FULL`) for 10 minutes at 120 captures/s, then as fast as
//! 4 connections go for the saturation figure; the store is compared with
//! what was sent. Prints the figures (and a JSON line); exits non-zero on a
//! lost or duplicated capture.
//!
//! `cargo bench --bench station_load` (10 minutes); shorter:
//! `STATION_LOAD_SECONDS=60 cargo bench --bench station_load`. Other knobs:
//! `STATION_LOAD_RATE` (captures/s, both cameras together, default 120),
//! `STATION_LOAD_SATURATION_SECONDS` (default 20), `STATION_LOAD_WORKERS`
//! (default 2), `STATION_LOAD_POOL` (captures per camera, default 60),
//! `STATION_LOAD_DB` (a `postgres://…` URL instead of the SQLite file),
//! `STATION_LOAD_PART_FRAMES` (frames of a part, default 60 as the LPG
//! paper's vessels; 0 sends no part),
//! `STATION_LOAD_SYNC` (`full`, the default, or `normal`: SQLite's
//! `station.sqlite_synchronous`).

use std::sync::Arc;
use std::time::Duration;

use station::config::StationConfig;
use station::engine::Station;
use station::http::HttpServer;
use station::load::{LoadParams, bead_and_joint_cameras, load_station_toml, run};

/// The run's directory, removed at the end.
struct TempDir(std::path::PathBuf);

impl TempDir {
    fn path(&self) -> &std::path::Path {
        &self.0
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

fn env_f64(name: &str, default: f64) -> f64 {
    std::env::var(name).ok().and_then(|v| v.parse().ok()).unwrap_or(default)
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    // `cargo bench` passes `--bench`; a filter that is not ours skips the run.
    let args: Vec<String> = std::env::args().skip(1).filter(|a| !a.starts_with("--")).collect();
    if args.iter().any(|a| !"station_load".contains(a.as_str())) {
        return Ok(());
    }
    let seconds = env_f64("STATION_LOAD_SECONDS", 600.0);
    let rate = env_f64("STATION_LOAD_RATE", 120.0);
    let saturation = env_f64("STATION_LOAD_SATURATION_SECONDS", 20.0);
    let workers = env_f64("STATION_LOAD_WORKERS", 2.0) as usize;
    let pool = env_f64("STATION_LOAD_POOL", 60.0) as usize;
    let frames_per_part = env_f64("STATION_LOAD_PART_FRAMES", 60.0) as u64;
    let nanos = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH)?.as_nanos();
    let dir = TempDir(std::env::temp_dir().join(format!("weldsight-station-load-{}-{nanos}", std::process::id())));
    std::fs::create_dir_all(dir.path())?;
    eprintln!("station_load: simulating {pool} bead and {pool} joint captures (640x480) before timing…");
    let cameras = bead_and_joint_cameras(dir.path(), pool, rate / 2.0, 17_001)?;
    let db = std::env::var("STATION_LOAD_DB").unwrap_or_else(|_| "sqlite:load.db".into());
    let sync = std::env::var("STATION_LOAD_SYNC").unwrap_or_else(|_| "full".into());
    let text = load_station_toml("127.0.0.1:0", &db, workers, &format!("sqlite_synchronous = \"{sync}\""));
    let config = StationConfig::parse(&text, &dir.path().join("station.toml"), dir.path())?;
    let addr = config.listen_addr()?;
    let station = Arc::new(Station::start(config, None)?);
    let server = HttpServer::start(Arc::clone(&station), addr, false)?;
    eprintln!(
        "station_load: {seconds} s at {rate} captures/s, then {saturation} s of saturation, {workers} workers, store {db} (sqlite_synchronous {sync}), a part every {frames_per_part} frames of a camera"
    );
    let report = run(&LoadParams {
        addr: server.addr(),
        cameras,
        duration: Duration::from_secs_f64(seconds),
        connections_per_camera: 8,
        saturation: Duration::from_secs_f64(saturation),
        saturation_connections: 4,
        sequence_base: 0,
        frames_per_part,
    })?;
    server.stop()?;
    station.shutdown();
    print!("{}", report.text());
    println!("{}", serde_json::to_string(&report)?);
    if report.lost > 0 || report.duplicated > 0 || report.answered != report.sent {
        return Err(format!(
            "{} lost, {} duplicated, {} of {} answered",
            report.lost, report.duplicated, report.answered, report.sent
        )
        .into());
    }
    Ok(())
}
