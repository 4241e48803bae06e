//! The alignment CNN in the station: ONNX Runtime inference at batch 1 and
//! batch 64 (per-capture time and throughput), and the preprocessing of one
//! 640×480 capture (stripe, triangulation, joint, wall fit, drawing) on its
//! own, decoding excluded. The model is the default architecture with seeded
//! initial weights: the speed does not depend on the weight values.

use std::hint::black_box;

use burn::tensor::Device;
use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use data::align::AlignPreprocessor;
use data::capture::load_capture;
use data::sim::{Scene, SimRequest, simulate};
use features::align_input::AlignInputParams;
use infer::align::{AlignSession, find_ort_library};
use models::align_cnn::{AlignCnnConfig, export_onnx};
use models::align_meta::{AlignMeta, CLASS_NAMES};

fn bench(c: &mut Criterion) {
    let dir = std::env::temp_dir().join(format!("weldsight-bench-align-{}", std::process::id()));
    let req = SimRequest {
        scene: Scene::ButtJoint,
        count: 1,
        seed: 11,
        shift: 0,
        out: dir.clone(),
        without: Default::default(),
    };
    let Some(path) = simulate(&req).ok().and_then(|s| s.captures.first().cloned()) else { return };
    let Ok(capture) = load_capture(&path) else { return };
    let params = AlignInputParams::default();
    let Ok(mut pre) = AlignPreprocessor::new(params.clone(), None) else { return };
    let mut input = vec![0.0f32; params.len()];
    if pre.from_image(&capture.image, &path, &mut input).is_err() {
        return;
    }
    let mut g = c.benchmark_group("align");
    g.bench_function("preprocess_640x480", |b| {
        b.iter(|| pre.from_image(black_box(&capture.image), &path, &mut input).is_ok())
    });
    let device = Device::flex();
    device.seed(5);
    let config = AlignCnnConfig::new();
    let meta = AlignMeta {
        rows: params.rows,
        cols: params.cols,
        row_pitch_mm: params.row_pitch_mm,
        col_pitch_mm: params.col_pitch_mm,
        line_sigma_rows: params.line_sigma_rows,
        stripe_source: "robust".into(),
        input_mean: 0.0,
        input_std: 1.0,
        classes: CLASS_NAMES.iter().map(|s| s.to_string()).collect(),
        threshold_mm: 1.0,
        weldsight_version: env!("CARGO_PKG_VERSION").into(),
        data_hash: "bench".into(),
    };
    let Ok(bytes) = export_onnx(&config, &config.init(&device), &meta) else { return };
    let onnx = dir.join("bench.onnx");
    if std::fs::write(&onnx, bytes).is_err() {
        return;
    }
    let Ok(lib) = find_ort_library(None) else {
        eprintln!("no ONNX Runtime library (set ORT_DYLIB_PATH): ort benches skipped");
        return;
    };
    let Ok(mut session) = AlignSession::open(&onnx, &lib, 1) else { return };
    let mut out = Vec::new();
    g.bench_function("ort_batch1", |b| b.iter(|| session.run(black_box(&input), &mut out).is_ok()));
    let batch: Vec<f32> = (0..64).flat_map(|_| input.iter().copied()).collect();
    g.throughput(Throughput::Elements(64));
    g.bench_function("ort_batch64", |b| b.iter(|| session.run(black_box(&batch), &mut out).is_ok()));
    g.finish();
    let _ = std::fs::remove_dir_all(&dir);
}

criterion_group!(benches, bench);
criterion_main!(benches);
