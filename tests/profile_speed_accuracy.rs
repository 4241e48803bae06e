//! The profile segmentation's stream path (issue 18: a seam reconstructs at
//! the profiler's rate): a warm `ProfileSegmenter` gives the same results as
//! `segment_profile` and makes no allocation on a profile it has segmented
//! before (dhat's heap profiler in testing mode), on simulated profiles of
//! both shifts, both methods, flat and vessel walls; and its results are
//! within the accuracy contract of `features::profile` against the
//! simulator's truth. One test in this file: the profiler's counts are
//! process-wide.

use data::sim::profile::simulate_profile;
use features::profile::{ProfileMethod, ProfileParams, ProfileSegmenter, segment_profile};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

#[global_allocator]
static ALLOCATOR: dhat::Alloc = dhat::Alloc;

mod common;

use common::TestResult;

/// Profiles per shift.
const PROFILES: u64 = 60;

#[test]
fn warm_segmenter_matches_and_does_not_allocate() -> TestResult {
    // Made before the profiler starts: only the segmentation is counted.
    let sims: Vec<_> = [0u8, 1]
        .iter()
        .flat_map(|&shift| {
            (0..PROFILES).map(move |i| {
                (shift, simulate_profile(&mut ChaCha8Rng::seed_from_u64(77_000 + 1000 * u64::from(shift) + i), shift))
            })
        })
        .collect();
    let _profiler = dhat::Profiler::builder().testing().build();
    // The counter sees a cold segmenter's buffers being made.
    if let Some((_, s)) = sims.first() {
        let before = dhat::HeapStats::get().total_blocks;
        let _ = ProfileSegmenter::new().segment(&s.points, &ProfileParams::default());
        assert!(dhat::HeapStats::get().total_blocks > before, "a cold segmenter allocated nothing");
    }
    for method in [ProfileMethod::Robust, ProfileMethod::Paper] {
        let p = ProfileParams { method, ..Default::default() };
        let mut seg = ProfileSegmenter::new();
        // Warm-up: every profile once; the one-shot call must agree.
        let mut warm = Vec::with_capacity(sims.len());
        for (_, s) in &sims {
            let r = seg.segment(&s.points, &p);
            let one = segment_profile(&s.points, &p);
            assert_eq!(r.as_ref().ok(), one.as_ref().ok(), "{method:?}: segmenter and segment_profile differ");
            warm.push(r.ok());
        }
        let mut errors = [Vec::new(), Vec::new()];
        for ((shift, s), want) in sims.iter().zip(&warm) {
            let before = dhat::HeapStats::get().total_blocks;
            let got = seg.segment(&s.points, &p);
            let n = dhat::HeapStats::get().total_blocks - before;
            let Some(want) = want else { continue };
            let got = got?;
            assert_eq!(&got, want, "{method:?}: a second pass gave another result");
            assert_eq!(n, 0, "{method:?}: {n} allocations on a warm profile");
            if let Some(e) = errors.get_mut(usize::from(*shift)) {
                e.push(((got.width_mm - s.truth.width_mm).abs(), (got.height_mm - s.truth.height_mm).abs()));
            }
        }
        if method == ProfileMethod::Robust {
            // The module's contract: mean |error| ≤ 0.1 mm width, 0.05 mm height at
            // shift 0; all profiles segmented.
            for (shift, e) in errors.iter().enumerate() {
                assert_eq!(e.len() as u64, PROFILES, "shift {shift}: a profile was not segmented");
                let mean = |f: fn(&(f64, f64)) -> f64| e.iter().map(f).sum::<f64>() / e.len() as f64;
                let (w, h) = (mean(|v| v.0), mean(|v| v.1));
                let (wl, hl) = if shift == 0 { (0.1, 0.05) } else { (0.2, 0.1) };
                assert!(w <= wl && h <= hl, "shift {shift}: mean |err| width {w:.4} height {h:.4} mm");
            }
        }
    }
    Ok(())
}
