//! Per-frame narrow-butt processing at the paper's 1600×1200 (Zeng et al.
//! 2016 report < 10 ms per USLS frame and < 5 ms per laser frame on an
//! i7-3610), decoding excluded, on a simulated stream: the USLS groove with
//! ROI tracking and on the first (full) frame, the paper's chain on a full
//! frame, and the cross-laser plane.

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use data::calib::load_calibration;
use data::capture::load_capture;
use data::sim::{Scene, SimRequest, simulate};
use features::camera::RayTable;
use features::narrow_butt::{
    CrossLaser, CrossLaserParams, CrossLaserScratch, Groove, GrooveMethod, GrooveParams, GrooveTracker,
    measure_cross_laser,
};

fn bench(c: &mut Criterion) {
    let out = std::env::temp_dir().join(format!("weldsight-bench-nb-{}", std::process::id()));
    let req = SimRequest {
        scene: Scene::NarrowButt,
        count: 4,
        seed: 11,
        shift: 0,
        out: out.clone(),
        without: Default::default(),
    };
    let Ok(summary) = simulate(&req) else { return };
    let frames: Vec<_> = summary.captures.iter().filter_map(|p| load_capture(p).ok()).map(|c| c.image).collect();
    let Ok(cal) = load_calibration(&out.join(data::sim::CALIBRATION_FILE)) else { return };
    let _ = std::fs::remove_dir_all(&out);
    let (Some(usls), Some(laser)) = (frames.first(), frames.get(1)) else { return };
    let Ok(rays) = RayTable::new(&cal.camera) else { return };

    let mut g = c.benchmark_group("narrow_butt_1600x1200");
    let mut groove = Groove::default();
    let Ok(mut tracker) = GrooveTracker::new(GrooveParams::default()) else { return };
    g.bench_function("usls_first_full_frame", |b| {
        b.iter(|| {
            tracker.reset();
            tracker.detect(black_box(usls), &mut groove)
        })
    });
    let _ = tracker.detect(usls, &mut groove);
    g.bench_function("usls_roi_tracking", |b| b.iter(|| tracker.detect(black_box(usls), &mut groove)));
    let paper = GrooveParams { method: GrooveMethod::Paper, ..GrooveParams::default() };
    let Ok(mut paper_tracker) = GrooveTracker::new(paper) else { return };
    g.bench_function("usls_paper_full_frame", |b| {
        b.iter(|| {
            paper_tracker.reset();
            paper_tracker.detect(black_box(usls), &mut groove)
        })
    });
    let _ = paper_tracker.detect(usls, &mut groove);
    g.bench_function("usls_paper_roi", |b| b.iter(|| paper_tracker.detect(black_box(usls), &mut groove)));
    let lp = CrossLaserParams::default();
    let mut ls = CrossLaserScratch::new();
    let mut lo = CrossLaser::default();
    g.bench_function("laser_plane", |b| {
        b.iter(|| measure_cross_laser(black_box(laser), &cal.laser_planes, &rays, &lp, None, &mut ls, &mut lo))
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
