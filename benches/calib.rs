//! Camera calibration speed on simulated target sets (seed 11, FORMATS.md
//! §5): corner detection of one frame at 640×480 (shift 0) and 1280×1024
//! (shift 1, strong distortion), caller-held scratch, decoding excluded;
//! and the whole camera calibration of 20 frames as `calibrate camera`
//! does it (detection of every frame on the work pool, Zhang's closed form,
//! Levenberg–Marquardt with outlier rejection), with file decoding, for
//! both cameras; and the solve alone from the detected corners.

use std::hint::black_box;
use std::path::Path;

use criterion::{Criterion, criterion_group, criterion_main};
use data::capture::decode_image;
use data::sim::target::{TargetRequest, simulate_targets};
use data::target::{detect_views, load_target, load_target_frames};
use features::calib::corners::{CornerParams, CornerScratch, detect_board_with};
use features::calib::{RefineParams, calibrate_camera};

/// Poses of the calibration benchmark (the 20).
const POSES: usize = 20;

fn bench(c: &mut Criterion) {
    let base = std::env::temp_dir().join(format!("weldsight-bench-calib-{}", std::process::id()));
    for (shift, size) in [(0u8, "640x480"), (1, "1280x1024")] {
        let dir = base.join(size);
        let req = TargetRequest {
            count: POSES,
            seed: 11,
            shift,
            laser: false,
            cross: false,
            hand_eye: false,
            out: dir.clone(),
        };
        if let Err(e) = simulate_targets(&req) {
            eprintln!("calib bench: simulating {size}: {e}");
            continue;
        }
        bench_set(c, &dir, size);
    }
    let _ = std::fs::remove_dir_all(&base);
}

fn bench_set(c: &mut Criterion, dir: &Path, size: &str) {
    let Ok(frames) = load_target_frames(dir) else { return };
    let Ok((_, board)) = load_target(&dir.join(data::target::TARGET_FILE)) else { return };
    let params = CornerParams::default();
    let Some(first) = frames.iter().find(|f| f.is_ambient()) else { return };
    let Ok(img) = decode_image(&first.image) else { return };
    let mut scratch = CornerScratch::new();
    if detect_board_with(&img, &board, &params, &mut scratch).is_err() {
        eprintln!("calib bench: no board in {}", first.name());
        return;
    }
    let mut g = c.benchmark_group("calib");
    g.sample_size(10);
    g.bench_function(format!("corners_{size}"), |b| {
        b.iter(|| detect_board_with(black_box(&img), &board, &params, &mut scratch).is_ok())
    });
    let refine = RefineParams::default();
    let found = detect_views(&frames, &board, &params);
    let (w, h) = found.size;
    g.bench_function(format!("calibrate_{POSES}_frames_{size}"), |b| {
        b.iter(|| {
            let found = detect_views(black_box(&frames), &board, &params);
            calibrate_camera(&board, &found.views, w, h, &refine).is_ok()
        })
    });
    g.bench_function(format!("solve_{POSES}_frames_{size}"), |b| {
        b.iter(|| calibrate_camera(&board, black_box(&found.views), w, h, &refine).is_ok())
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
