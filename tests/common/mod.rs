//! Helpers shared by the integration tests (`mod common;` in each file): a
//! temporary directory removed on drop, the binary under test, the
//! description of a run for assertion messages, JSON Lines parsing, and a
//! simulated set. Each test binary uses a part of them.
#![allow(dead_code)]

use std::error::Error;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::atomic::{AtomicUsize, Ordering};

use serde_json::Value;

/// Result of a test.
pub type TestResult = Result<(), Box<dyn Error>>;

/// A fresh directory under the system's temp dir, unique per process, call
/// and time, removed (with its contents) when dropped.
pub struct TempDir(PathBuf);

impl TempDir {
    /// Creates `weldsight-TAG-…` under the temp dir.
    pub fn new(tag: &str) -> std::io::Result<Self> {
        static COUNTER: AtomicUsize = AtomicUsize::new(0);
        let nanos = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_nanos());
        let dir = std::env::temp_dir().join(format!(
            "weldsight-{tag}-{}-{nanos}-{}",
            std::process::id(),
            COUNTER.fetch_add(1, Ordering::Relaxed)
        ));
        std::fs::create_dir_all(&dir)?;
        Ok(Self(dir))
    }

    /// A path inside the directory.
    pub fn join(&self, p: impl AsRef<Path>) -> PathBuf {
        self.0.join(p)
    }

    /// The directory.
    pub fn path(&self) -> &Path {
        &self.0
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// The `weldsight` binary of this build.
pub fn weldsight() -> Command {
    Command::new(env!("CARGO_BIN_EXE_weldsight"))
}

/// Status, stdout and stderr, for assertion messages.
pub fn describe(o: &Output) -> String {
    format!(
        "status {:?}\n--- stdout\n{}\n--- stderr\n{}",
        o.status.code(),
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

/// Every non-empty line of stdout, parsed as JSON (an error names the line).
pub fn json_lines(o: &Output) -> Result<Vec<Value>, Box<dyn Error>> {
    let text = String::from_utf8(o.stdout.clone())?;
    let mut v = Vec::new();
    for line in text.lines().filter(|l| !l.trim().is_empty()) {
        v.push(serde_json::from_str(line).map_err(|e| format!("not JSON: {line}: {e}"))?);
    }
    Ok(v)
}

/// Simulates `count` captures of `scene` into `dir` (every nuisance on); the capture files.
pub fn sim_set(
    scene: data::sim::Scene,
    count: usize,
    seed: u64,
    shift: u8,
    dir: &Path,
) -> Result<Vec<PathBuf>, Box<dyn Error>> {
    let req = data::sim::SimRequest { scene, count, seed, shift, out: dir.to_path_buf(), without: Default::default() };
    Ok(data::sim::simulate(&req)?.captures)
}
