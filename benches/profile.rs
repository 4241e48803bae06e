//! Profile segmentation (`features::profile`, Ge et al. §3) on the profiles
//! of `data::sim::profile`, robust and paper methods, shift 0 and 1: `large`,
//! the first [`SET`] seeds of each shift whose profile has at least
//! [`LARGE_POINTS`] valid points (the simulator's largest, 750–900 points;
//! it never draws 1,000), and `mixed`, the first [`SET`] seeds whatever their
//! size (about 250 points on average). Each iteration segments the next
//! profile of the set in turn, so the reported time is per profile.
//! `segment_profile` is the one-shot call; `segmenter` keeps a
//! `ProfileSegmenter` (its scratch buffers) across profiles, as a seam
//! reconstruction does.

use std::cell::Cell;
use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use data::sim::profile::simulate_profile;
use features::profile::{ProfileMethod, ProfileParams, segment_profile};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// Profiles per set.
const SET: usize = 16;
/// Fewest valid points of a profile in the `large` set.
const LARGE_POINTS: usize = 750;

type Profile = Vec<Option<[f64; 2]>>;

/// The first [`SET`] simulated profiles of `shift` with at least `min_points` valid points.
fn profiles(shift: u8, min_points: usize) -> Vec<Profile> {
    (0u64..100_000)
        .map(|seed| simulate_profile(&mut ChaCha8Rng::seed_from_u64(1_000_000 * u64::from(shift) + seed), shift))
        .filter(|p| p.points.iter().flatten().count() >= min_points)
        .map(|p| p.points)
        .take(SET)
        .collect()
}

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("profile");
    for (shift, size, min_points) in
        [(0u8, "large", LARGE_POINTS), (1, "large", LARGE_POINTS), (0, "mixed", 0), (1, "mixed", 0)]
    {
        let set = profiles(shift, min_points);
        let points: usize = set.iter().map(|p| p.iter().flatten().count()).sum();
        eprintln!(
            "shift {shift} {size}: {} profiles, {} valid points on average",
            set.len(),
            points / set.len().max(1)
        );
        for (name, method) in [("robust", ProfileMethod::Robust), ("paper", ProfileMethod::Paper)] {
            let p = ProfileParams { method, ..Default::default() };
            let next = Cell::new(0usize);
            let pick = || {
                let k = next.get();
                next.set((k + 1) % set.len().max(1));
                set.get(k)
            };
            g.bench_function(format!("{name}_shift{shift}_{size}"), |b| {
                b.iter(|| pick().map(|pts| segment_profile(black_box(pts), &p).is_ok()))
            });
            // segmenter-begin
            let mut seg = features::profile::ProfileSegmenter::default();
            g.bench_function(format!("{name}_shift{shift}_{size}_segmenter"), |b| {
                b.iter(|| pick().map(|pts| seg.segment(black_box(pts), &p).is_ok()))
            });
            // segmenter-end
        }
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
