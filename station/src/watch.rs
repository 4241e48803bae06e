//! A watched-directory source: each new capture with its sidecar
//! (`<stem>.png` + `<stem>.json`, both present) is submitted to the station,
//! and the pair is moved to `done/` (a stored result that was measured) or
//! `failed/` (a stored error result, or a refused capture, with a
//! `<stem>.error.txt` saying why) only after the answer came, which is
//! after the result was committed: a crash in between leaves the pair in
//! place, and the next scan re-submits it, answered from the store.
//!
//! Polling, not file-system events: a writer must put the sidecar in place
//! last (or rename both in), and a full queue pauses the scan until the next
//! tick (back pressure).

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::thread::JoinHandle;
use std::time::Duration;

use data::capture::{is_image_path, sidecar_path};

use crate::engine::{CaptureIn, Outcome, Refusal, Station, Ticket};
use crate::{Result, StationError};

/// Time between two scans of the directory.
pub const POLL_PERIOD: Duration = Duration::from_millis(50);

/// Where a watched pair went.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Moved {
    /// The capture's new path.
    pub image: PathBuf,
    /// Whether it went to `done/`.
    pub done: bool,
}

/// A running watcher; stops on [`Watcher::stop`] or drop.
#[derive(Debug)]
pub struct Watcher {
    stop: Arc<AtomicBool>,
    handle: Option<JoinHandle<()>>,
}

impl Watcher {
    /// Watches `dir` for the source `source` of `station`.
    pub fn start(station: Arc<Station>, source: &str, dir: &Path) -> Result<Self> {
        for sub in ["done", "failed"] {
            let d = dir.join(sub);
            std::fs::create_dir_all(&d).map_err(|e| StationError::Io { path: d.clone(), source: e })?;
        }
        let stop = Arc::new(AtomicBool::new(false));
        let (flag, dir, source) = (Arc::clone(&stop), dir.to_path_buf(), source.to_string());
        let handle = std::thread::Builder::new()
            .name(format!("watch-{source}"))
            .spawn(move || {
                let mut w = Scan { station, source, dir, pending: HashMap::new() };
                while !flag.load(Ordering::Relaxed) {
                    w.tick();
                    std::thread::sleep(POLL_PERIOD);
                }
                // Answers still due are awaited, so that no pair is left half handled.
                w.drain();
            })
            .map_err(|e| StationError::Io { path: PathBuf::from("watch thread"), source: e })?;
        Ok(Self { stop, handle: Some(handle) })
    }

    /// Stops scanning and waits for the answers still due.
    pub fn stop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(h) = self.handle.take() {
            let _ = h.join();
        }
    }
}

impl Drop for Watcher {
    fn drop(&mut self) {
        self.stop();
    }
}

struct Scan {
    station: Arc<Station>,
    source: String,
    dir: PathBuf,
    pending: HashMap<PathBuf, Ticket>,
}

impl Scan {
    fn tick(&mut self) {
        self.collect();
        let Ok(entries) = std::fs::read_dir(&self.dir) else { return };
        let mut images: Vec<PathBuf> = entries
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.is_file() && is_image_path(p) && sidecar_path(p).is_file())
            .filter(|p| !self.pending.contains_key(p))
            .collect();
        images.sort();
        for image in images {
            let (Ok(bytes), Ok(sidecar)) = (std::fs::read(&image), std::fs::read(sidecar_path(&image))) else {
                continue;
            };
            let name = image.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
            let cap = CaptureIn { source: Some(self.source.clone()), name, image: bytes, sidecar };
            match self.station.submit(cap) {
                Ok(t) => {
                    self.pending.insert(image, t);
                }
                // Back pressure: the rest waits for the next scan.
                Err(Refusal::QueueFull) | Err(Refusal::ShuttingDown) => break,
                Err(r) => {
                    settle(&image, &Err(r));
                }
            }
        }
    }

    fn collect(&mut self) {
        let done: Vec<PathBuf> = self
            .pending
            .iter()
            .filter_map(|(p, t)| t.try_answer().map(|o| (p.clone(), o)))
            .map(|(p, o)| {
                settle(&p, &o);
                p
            })
            .collect();
        for p in done {
            self.pending.remove(&p);
        }
    }

    fn drain(&mut self) {
        let timeout = self.station.answer_timeout();
        for (p, t) in self.pending.drain() {
            let o = t.wait(timeout);
            if o != Err(Refusal::TimedOut) {
                settle(&p, &o);
            }
        }
    }
}

/// Moves a pair by its outcome; returns where the image went.
fn settle(image: &Path, outcome: &Outcome) -> Option<Moved> {
    let ok = match outcome {
        Ok(a) => a.row.ok,
        // Not taken now: left in place for the next scan.
        Err(Refusal::QueueFull | Refusal::ShuttingDown | Refusal::TimedOut | Refusal::Store(_)) => return None,
        Err(_) => false,
    };
    let dir = image.parent()?.join(if ok { "done" } else { "failed" });
    let name = image.file_name()?;
    let side = sidecar_path(image);
    let target = dir.join(name);
    if let Err(r) = outcome {
        let stem = image.file_stem()?.to_string_lossy().into_owned();
        let _ = std::fs::write(dir.join(format!("{stem}.error.txt")), format!("{}: {r}\n", r.reason()));
    }
    std::fs::rename(image, &target).ok()?;
    if let Some(sname) = side.file_name() {
        let _ = std::fs::rename(&side, dir.join(sname));
    }
    Some(Moved { image: target, done: ok })
}
