//! Multi-pass border detection per frame set at the paper's frame size
//! (1600×1200), decoding excluded, on 8-bit frames (converted once on load):
//! each step as the paper reports them, each on one thread (the stand-alone
//! denoise of the three lights into full images; the directional and
//! structured branches with their own denoising fused in; fusion), and the
//! whole set with the row bands on two threads.

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use data::calib::load_calibration;
use data::capture::load_capture;
use data::sim::{Scene, SimRequest, simulate};
use features::multipass::{Borders, Frame8, FrameSet8, MultipassDetector, MultipassMethod, MultipassParams};

type Frames = (Vec<Vec<u8>>, usize, usize, features::camera::Calibration);

fn frames() -> Option<Frames> {
    let out = std::env::temp_dir().join(format!("weldsight-bench-mp-{}", std::process::id()));
    let req = SimRequest {
        scene: Scene::Multipass,
        count: 9,
        seed: 7,
        shift: 0,
        out: out.clone(),
        without: Default::default(),
    };
    let summary = simulate(&req).ok()?;
    let imgs = summary.captures.iter().map(|p| load_capture(p).ok().map(|c| c.image)).collect::<Option<Vec<_>>>()?;
    let cal = load_calibration(&out.join(data::sim::CALIBRATION_FILE)).ok()?;
    let _ = std::fs::remove_dir_all(&out);
    let (w, h) = (imgs.first()?.width(), imgs.first()?.height());
    Some((imgs.iter().map(|g| g.to_u8()).collect(), w, h, cal))
}

fn bench(c: &mut Criterion) {
    let Some((f, w, h, cal)) = frames() else { return };
    let fr = |i: usize| f.get(i).map(|d| Frame8 { width: w, height: h, data: d });
    let Some(set) = (|| {
        Some(FrameSet8 { l1: [fr(0)?, fr(3)?, fr(6)?], l2: [fr(1)?, fr(4)?, fr(7)?], l3: [fr(2)?, fr(5)?, fr(8)?] })
    })() else {
        return;
    };
    let mut g = c.benchmark_group("multipass_1600x1200");
    for (name, method) in [("robust", MultipassMethod::Robust), ("paper", MultipassMethod::Paper)] {
        let Ok(mut det) = MultipassDetector::new(&cal, MultipassParams { method, ..Default::default() }) else {
            return;
        };
        let mut out = Borders::default();
        let mut den: [Vec<u8>; 3] = Default::default();
        g.bench_function(format!("{name}/frame_set_two_threads"), |b| {
            b.iter(|| det.detect8(black_box(&set), &mut out))
        });
        g.bench_function(format!("{name}/denoise"), |b| b.iter(|| det.step_denoise(black_box(&set), &mut den)));
        g.bench_function(format!("{name}/directional"), |b| b.iter(|| det.step_directional(black_box(&set))));
        g.bench_function(format!("{name}/structured"), |b| b.iter(|| det.step_structured(black_box(&set))));
        g.bench_function(format!("{name}/fusion"), |b| b.iter(|| det.step_fusion(&mut out)));
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
