//! Multi-pass border detection per frame set at the paper's frame size
//! (1600×1200), decoding excluded: each step as the paper reports them
//! (denoise, directional branch, structured branch, fusion), each on one
//! thread, and the whole set with the two branches on two threads.

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use data::calib::load_calibration;
use data::capture::load_capture;
use data::sim::{Scene, SimRequest, simulate};
use features::image::GrayImage;
use features::multipass::{Borders, FrameSet, MultipassDetector, MultipassMethod, MultipassParams};

fn frames() -> Option<(Vec<GrayImage>, features::camera::Calibration)> {
    let out = std::env::temp_dir().join(format!("weldsight-bench-mp-{}", std::process::id()));
    let req = SimRequest { scene: Scene::Multipass, count: 9, seed: 7, shift: 0, out: out.clone() };
    let summary = simulate(&req).ok()?;
    let imgs = summary.captures.iter().map(|p| load_capture(p).ok().map(|c| c.image)).collect::<Option<Vec<_>>>()?;
    let cal = load_calibration(&out.join(data::sim::CALIBRATION_FILE)).ok()?;
    let _ = std::fs::remove_dir_all(&out);
    Some((imgs, cal))
}

fn bench(c: &mut Criterion) {
    let Some((f, cal)) = frames() else { return };
    let Some(set) = (|| {
        Some(FrameSet {
            l1: [f.first()?, f.get(3)?, f.get(6)?],
            l2: [f.get(1)?, f.get(4)?, f.get(7)?],
            l3: [f.get(2)?, f.get(5)?, f.get(8)?],
        })
    })() else {
        return;
    };
    let mut g = c.benchmark_group("multipass_1600x1200");
    for (name, method) in [("robust", MultipassMethod::Robust), ("paper", MultipassMethod::Paper)] {
        let Ok(mut det) = MultipassDetector::new(&cal, MultipassParams { method, ..Default::default() }) else {
            return;
        };
        let mut out = Borders::default();
        g.bench_function(format!("{name}/frame_set_two_threads"), |b| b.iter(|| det.detect(black_box(&set), &mut out)));
        g.bench_function(format!("{name}/denoise"), |b| b.iter(|| det.step_denoise(black_box(&set))));
        g.bench_function(format!("{name}/directional"), |b| b.iter(|| det.step_directional()));
        g.bench_function(format!("{name}/structured"), |b| b.iter(|| det.step_structured()));
        g.bench_function(format!("{name}/fusion"), |b| b.iter(|| det.step_fusion(&mut out)));
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
