//! Progress bars with ETA on standard error (indicatif), for the library
//! loops' [`Progress`] reports. When standard error is not a terminal the
//! bars are hidden (indicatif's hidden draw target), so pipes and tests see
//! none; notes (a training epoch's figures) are then plain lines on
//! standard error. Nothing here writes to standard output.

use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use super::Progress;
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};

/// How often a bar redraws, and a directory watcher counts.
const TICK: Duration = Duration::from_millis(200);

/// A progress bar on standard error (hidden when it is not a terminal).
pub struct Bar {
    bar: ProgressBar,
    tty: bool,
}

impl Bar {
    /// A bar with no stage yet.
    pub fn new() -> Self {
        let tty = std::io::stderr().is_terminal();
        let target = if tty { ProgressDrawTarget::stderr() } else { ProgressDrawTarget::hidden() };
        let bar = ProgressBar::with_draw_target(Some(0), target);
        let style = ProgressStyle::with_template("{msg:>24} [{bar:32}] {pos}/{len} {elapsed} ETA {eta}")
            .map(|s| s.progress_chars("=> "))
            .unwrap_or_else(|_| ProgressStyle::default_bar());
        bar.set_style(style);
        Self { bar, tty }
    }

    /// A bar of one stage.
    pub fn stage(what: &str, total: usize) -> Self {
        let b = Self::new();
        Progress::stage(&b, what, total);
        b
    }

    /// One more step done.
    pub fn inc(&self) {
        self.bar.inc(1);
    }

    /// Runs `work` under a spinner with the time taken (for loops that
    /// report no progress of their own).
    pub fn spin<T>(&self, what: &str, work: impl FnOnce() -> T) -> T {
        self.bar.set_style(
            ProgressStyle::with_template("{spinner} {msg} {elapsed}")
                .unwrap_or_else(|_| ProgressStyle::default_spinner()),
        );
        self.bar.set_message(what.to_string());
        if self.tty {
            self.bar.enable_steady_tick(TICK);
        }
        work()
    }

    /// Runs `work` while a thread counts the sidecars (`*.json`) appearing in
    /// `dir`, `total` expected: the progress of a simulation, which reports
    /// none itself.
    pub fn watch_dir<T>(&self, what: &str, dir: &Path, total: usize, work: impl FnOnce() -> T) -> T {
        Progress::stage(self, what, total);
        let done = AtomicBool::new(false);
        std::thread::scope(|s| {
            if self.tty {
                s.spawn(|| {
                    while !done.load(Ordering::Relaxed) {
                        self.set(count_sidecars(dir).min(total));
                        std::thread::sleep(TICK);
                    }
                });
            }
            let out = work();
            done.store(true, Ordering::Relaxed);
            out
        })
    }
}

fn count_sidecars(dir: &Path) -> usize {
    std::fs::read_dir(dir).map_or(0, |entries| {
        entries
            .filter_map(|e| e.ok().map(|e| PathBuf::from(e.file_name())))
            .filter(|p| p.extension().is_some_and(|x| x == "json"))
            .count()
    })
}

impl Progress for Bar {
    fn stage(&self, what: &str, total: usize) {
        self.bar.reset();
        self.bar.set_length(total as u64);
        self.bar.set_message(what.to_string());
        if self.tty {
            self.bar.enable_steady_tick(TICK);
        }
    }

    fn set(&self, done: usize) {
        self.bar.set_position(done as u64);
    }

    fn note(&self, line: &str) {
        if self.tty {
            self.bar.println(line);
        } else {
            eprintln!("{line}");
        }
    }
}

impl Default for Bar {
    fn default() -> Self {
        Self::new()
    }
}

impl Drop for Bar {
    fn drop(&mut self) {
        self.bar.finish_and_clear();
    }
}
