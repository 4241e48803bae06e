//! Helpers shared by the integration tests (`mod common;` in each file): a
//! temporary directory removed on drop, the binary under test, the
//! description of a run for assertion messages, JSON Lines parsing, a
//! simulated set, and the headless-Chromium screenshot of an HTML report.
//! Each test binary uses a part of them.
#![allow(dead_code)]

use std::error::Error;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use serde_json::Value;

/// Result of a test.
pub type TestResult = Result<(), Box<dyn Error>>;

/// The unique-directory maker of `data`'s unit tests, shared by these.
#[path = "../../data/src/test_util.rs"]
mod test_util;

/// A fresh directory under the system's temp dir, unique per process, call
/// and time, removed (with its contents) when dropped.
pub struct TempDir(PathBuf);

impl TempDir {
    /// Creates `weldsight-TAG-…` under the temp dir.
    pub fn new(tag: &str) -> std::io::Result<Self> {
        test_util::temp_dir(tag).map(Self)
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

/// A simulated bead set and a butt-joint set (every nuisance on, shift 0)
/// in one temporary directory, as the station tests feed them.
pub struct StripeSets {
    /// The directory, `bead/` and `joint/` inside.
    pub dir: TempDir,
    /// The bead captures.
    pub beads: Vec<PathBuf>,
    /// The butt-joint captures.
    pub joints: Vec<PathBuf>,
}

/// `count` bead captures (seed `seeds[0]`) and `count` joint captures (seed `seeds[1]`).
pub fn stripe_sets(tag: &str, count: usize, seeds: [u64; 2]) -> Result<StripeSets, Box<dyn Error>> {
    let dir = TempDir::new(tag)?;
    let beads = sim_set(data::sim::Scene::Bead, count, seeds[0], 0, &dir.join("bead"))?;
    let joints = sim_set(data::sim::Scene::ButtJoint, count, seeds[1], 0, &dir.join("joint"))?;
    Ok(StripeSets { dir, beads, joints })
}

/// Chromium, as `.ci/run` installs it.
pub fn chromium() -> Option<PathBuf> {
    ["/usr/bin/chromium", "/usr/bin/chromium-browser"].into_iter().map(PathBuf::from).find(|p| p.is_file())
}

/// Renders the HTML `page` in headless Chromium into the PNG `shot` (the
/// window `width` × `height` px) and checks it: Chromium succeeded, logged
/// no console error, and the screenshot is not blank (a grey range over 100
/// levels and more than 1000 dark pixels: text and axes were drawn).
pub fn screenshot(page: &Path, shot: &Path, (width, height): (u32, u32)) -> TestResult {
    let chrome = chromium().ok_or("chromium is not installed (.ci/run installs Debian's chromium)")?;
    let profile = shot.with_extension("chromium-profile");
    let o = Command::new(&chrome)
        .args(["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking"])
        .args(["--disable-component-update", "--disable-sync", "--no-first-run", "--enable-logging=stderr", "--v=0"])
        .arg(format!("--user-data-dir={}", profile.display()))
        .arg(format!("--screenshot={}", shot.display()))
        .arg(format!("--window-size={width},{height}"))
        .arg(format!("file://{}", page.display()))
        .output()?;
    let _ = std::fs::remove_dir_all(&profile);
    if !o.status.success() {
        return Err(format!("chromium on {}: {}", page.display(), describe(&o)).into());
    }
    let log = String::from_utf8_lossy(&o.stderr);
    let console_errors: Vec<&str> =
        log.lines().filter(|l| l.contains("CONSOLE") && (l.contains("ERROR") || l.contains("Uncaught"))).collect();
    if !console_errors.is_empty() {
        return Err(format!("{}: console errors: {console_errors:?}", page.display()).into());
    }
    let img = image::open(shot)?.to_luma8();
    let (min, max) = img.pixels().fold((255u8, 0u8), |(lo, hi), p| (lo.min(p.0[0]), hi.max(p.0[0])));
    let dark = img.pixels().filter(|p| p.0[0] < 128).count();
    if !(max > min + 100 && dark > 1000) {
        return Err(format!("{}: blank screenshot: grey {min}..{max}, {dark} dark pixels", shot.display()).into());
    }
    Ok(())
}
