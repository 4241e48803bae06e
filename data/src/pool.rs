//! The simulators' and readers' work pool: `count` independent jobs spread
//! over the machine's cores on scoped threads, each thread with its own
//! scratch, results in job order (so the output does not depend on the
//! thread count). std's scoped threads are enough here; rayon would add a
//! dependency to `data` for one loop.

use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};

/// Runs `job(scratch, i)` for `i` in `0..count` on up to the machine's
/// cores, each thread with a scratch from `init`; the results in the order
/// of `i`. A panicking job panics the caller, as scoped threads do; `None`
/// when a result was lost (a poisoned lock).
pub(crate) fn map_indexed<S, T: Send>(
    count: usize,
    init: impl Fn() -> S + Sync,
    job: impl Fn(&mut S, usize) -> T + Sync,
) -> Option<Vec<T>> {
    let next = AtomicUsize::new(0);
    let results: Mutex<Vec<(usize, T)>> = Mutex::new(Vec::with_capacity(count));
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get()).min(count).max(1);
    std::thread::scope(|scope| {
        for _ in 0..threads {
            scope.spawn(|| {
                let mut scratch = init();
                loop {
                    let i = next.fetch_add(1, Ordering::Relaxed);
                    if i >= count {
                        break;
                    }
                    let r = job(&mut scratch, i);
                    if let Ok(mut all) = results.lock() {
                        all.push((i, r));
                    }
                }
            });
        }
    });
    let mut all = results.into_inner().ok()?;
    if all.len() != count {
        return None;
    }
    all.sort_by_key(|(i, _)| *i);
    Some(all.into_iter().map(|(_, r)| r).collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn results_come_in_job_order_with_per_thread_scratch() {
        let out = map_indexed(101, Vec::<usize>::new, |seen, i| {
            seen.push(i);
            i * i
        });
        assert_eq!(out, Some((0..101).map(|i| i * i).collect::<Vec<_>>()));
        assert_eq!(map_indexed(0, || (), |_, i| i), Some(Vec::new()));
    }
}
