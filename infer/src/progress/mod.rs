//! Progress of long library loops (evaluating a directory, extracting a
//! training set's features, training, classifying in batches), reported
//! through a small trait so that the library crates draw nothing: the
//! binary draws the bars ([`terminal`], indicatif, behind the `terminal`
//! feature), a test can count the calls, and
//! [`NoProgress`] ignores them.
//!
//! Contract: a loop calls [`Progress::stage`] once with its name and the
//! number of steps, then [`Progress::set`] with the number of steps done so
//! far (never more than the total), from any thread (the trait is `Sync`;
//! calls from several threads may arrive slightly out of order). A loop with several stages (features of
//! the training set, then of the test set) calls `stage` again for each.

use std::sync::atomic::{AtomicUsize, Ordering};

#[cfg(feature = "terminal")]
pub mod terminal;

/// Receives the progress of a long loop.
pub trait Progress: Sync {
    /// A stage of `total` steps begins (`what` names it for people).
    fn stage(&self, what: &str, total: usize);
    /// `done` of the stage's steps are finished.
    fn set(&self, done: usize);
    /// A line for people about the work (an epoch's figures); the default drops it.
    fn note(&self, _line: &str) {}
}

/// Ignores progress.
#[derive(Debug, Clone, Copy, Default)]
pub struct NoProgress;

impl Progress for NoProgress {
    fn stage(&self, _what: &str, _total: usize) {}
    fn set(&self, _done: usize) {}
}

/// Counts finished steps of one stage across threads and reports each.
pub struct Ticker<'a> {
    done: AtomicUsize,
    progress: &'a dyn Progress,
}

impl<'a> Ticker<'a> {
    /// Starts the stage `what` of `total` steps on `progress`.
    pub fn new(progress: &'a dyn Progress, what: &str, total: usize) -> Self {
        progress.stage(what, total);
        Self { done: AtomicUsize::new(0), progress }
    }

    /// One more step is finished.
    pub fn tick(&self) {
        let done = self.done.fetch_add(1, Ordering::Relaxed) + 1;
        self.progress.set(done);
    }
}

#[cfg(test)]
pub(crate) mod testing {
    //! A recorder of the calls, for the tests of the loops.

    use std::sync::Mutex;

    use super::Progress;

    /// Every call, in order: `(stage name, total)` and the `set` values.
    #[derive(Debug, Default)]
    pub(crate) struct Recorder {
        pub(crate) stages: Mutex<Vec<(String, usize)>>,
        pub(crate) sets: Mutex<Vec<usize>>,
    }

    impl Progress for Recorder {
        fn stage(&self, what: &str, total: usize) {
            if let Ok(mut s) = self.stages.lock() {
                s.push((what.to_string(), total));
            }
        }
        fn set(&self, done: usize) {
            if let Ok(mut s) = self.sets.lock() {
                s.push(done);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::testing::Recorder;
    use super::*;

    #[test]
    fn ticks_from_several_threads_count_every_step_once() {
        let rec = Recorder::default();
        let t = Ticker::new(&rec, "work", 40);
        std::thread::scope(|s| {
            for _ in 0..4 {
                s.spawn(|| (0..10).for_each(|_| t.tick()));
            }
        });
        assert_eq!(rec.stages.lock().map(|s| s.clone()).unwrap_or_default(), vec![("work".to_string(), 40)]);
        let mut sets = rec.sets.lock().map(|s| s.clone()).unwrap_or_default();
        sets.sort_unstable();
        assert_eq!(sets, (1..=40).collect::<Vec<_>>());
    }
}
