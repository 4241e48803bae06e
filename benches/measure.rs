//! Per-capture measurement at the LPG paper's frame size (640×480), decoding
//! excluded: the robust bead and joint methods and the paper's derivative
//! method, on simulated captures.

use std::hint::black_box;
use std::path::PathBuf;

use criterion::{Criterion, criterion_group, criterion_main};
use data::calib::load_calibration;
use data::capture::load_capture;
use data::sim::{Scene, SimRequest, simulate};
use features::bead::{BeadMethod, BeadParams, BeadScratch, measure_bead};
use features::butt_joint::{JointParams, JointScratch, measure_joint};
use features::section::StripeGeometry;

fn capture(scene: Scene, name: &str) -> Option<(features::image::GrayImage, StripeGeometry)> {
    let out = std::env::temp_dir().join(format!("weldsight-bench-{name}-{}", std::process::id()));
    let req = SimRequest { scene, count: 1, seed: 7, shift: 0, out: out.clone(), without: Default::default() };
    let summary = simulate(&req).ok()?;
    let path: PathBuf = summary.captures.first()?.clone();
    let cap = load_capture(&path).ok()?;
    let cal = load_calibration(&out.join(data::sim::CALIBRATION_FILE)).ok()?;
    let geo = StripeGeometry::new(&cal).ok()?;
    let _ = std::fs::remove_dir_all(&out);
    Some((cap.image, geo))
}

fn bench(c: &mut Criterion) {
    let Some((bead, bead_geo)) = capture(Scene::Bead, "bead") else { return };
    let Some((joint, joint_geo)) = capture(Scene::ButtJoint, "joint") else { return };
    let mut g = c.benchmark_group("measure_640x480");
    let robust = BeadParams::default();
    let mut scratch = BeadScratch::new();
    g.bench_function("bead_robust", |b| b.iter(|| measure_bead(black_box(&bead), &bead_geo, &robust, &mut scratch)));
    let paper = BeadParams { method: BeadMethod::Derivative, ..BeadParams::default() };
    g.bench_function("bead_derivative_paper", |b| {
        b.iter(|| measure_bead(black_box(&bead), &bead_geo, &paper, &mut scratch))
    });
    let jp = JointParams::default();
    let mut js = JointScratch::new();
    g.bench_function("joint", |b| b.iter(|| measure_joint(black_box(&joint), &joint_geo, &jp, &mut js)));
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
