//! `weldsight station`: the configuration loaded and checked, the engine,
//! the HTTP listener and the watched directories started, and on SIGINT or
//! SIGTERM a shutdown in the order that loses nothing: the listener stops
//! taking requests and finishes those in flight, the watchers settle their
//! pairs, the engine drains its queue, and the MQTT publisher delivers what
//! is queued (within its drain timeout).

use std::path::Path;
use std::sync::Arc;

use crate::Result;
use crate::config::StationConfig;
use crate::engine::Station;
use crate::http::HttpServer;
use crate::mqtt::MqttPublisher;
use crate::watch::Watcher;

/// Runs the station of the configuration file `config` until a signal;
/// `db` overrides `station.db`.
pub fn serve(config: &Path, db: Option<&str>) -> Result<()> {
    let config = StationConfig::load(config)?;
    let addr = config.listen_addr()?;
    let station = Arc::new(Station::start(config, db)?);
    let mut mqtt = MqttPublisher::start(&station)?;
    let server = HttpServer::start(Arc::clone(&station), addr, true)?;
    let mut watchers = Vec::new();
    for s in &station.config().sources {
        if let Some(dir) = &s.watch {
            watchers.push(Watcher::start(Arc::clone(&station), &s.name, dir)?);
        }
    }
    eprintln!(
        "station `{}` listening on http://{} ({} source(s), store {})",
        station.config().station.name,
        server.addr(),
        station.config().sources.len(),
        if station.store().is_postgres() { "PostgreSQL" } else { "SQLite" }
    );
    let served = server.wait();
    for w in &mut watchers {
        w.stop();
    }
    station.shutdown();
    if let Some(m) = &mut mqtt {
        m.stop();
    }
    eprintln!("station `{}` stopped", station.config().station.name);
    served
}
