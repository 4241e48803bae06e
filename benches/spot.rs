//! Spot welds: features plus ensemble per capture at the paper's frame size
//! (1292×964, decoding excluded), and training of the ensemble on 800 and
//! 10 000 samples. The training rows are the features of 140 simulated
//! captures (20 per mode), resampled with a seeded jitter of 5 % of each
//! feature's spread; `WELDSIGHT_SPOT_ROWS=FILE` also writes the 10 000 rows
//! as CSV (label first) for timing scikit-learn on the same data.

use std::hint::black_box;
use std::path::Path;

use criterion::{Criterion, criterion_group, criterion_main};
use data::capture::load_capture;
use data::sim::nugget::NuggetCamera;
use data::sim::{Scene, SimRequest, simulate};
use features::nugget::{NuggetParams, NuggetScratch, measure_nugget};
use rand::{Rng, SeedableRng};
use train::spot::{default_params, extract_dir, train_rows, usable};

fn sim(dir: &Path, camera: NuggetCamera, count: usize, seed: u64) -> Option<Vec<std::path::PathBuf>> {
    simulate(&SimRequest {
        scene: Scene::Nugget(camera),
        count,
        seed,
        shift: 0,
        out: dir.to_path_buf(),
        without: Default::default(),
    })
    .ok()
    .map(|s| s.captures)
}

fn resample(x: &[Vec<f64>], y: &[String], n: usize, seed: u64) -> (Vec<Vec<f64>>, Vec<String>) {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let dim = x.first().map_or(0, Vec::len);
    let sd: Vec<f64> = (0..dim)
        .map(|d| {
            let m = x.iter().map(|r| r[d]).sum::<f64>() / x.len() as f64;
            (x.iter().map(|r| (r[d] - m).powi(2)).sum::<f64>() / x.len() as f64).sqrt()
        })
        .collect();
    (0..n)
        .map(|_| {
            let k = rng.random_range(0..x.len());
            let row =
                x[k].iter().zip(&sd).map(|(v, s)| v + 0.05 * s * (rng.random::<f64>() * 2.0 - 1.0) * 1.7).collect();
            (row, y[k].clone())
        })
        .unzip()
}

fn bench(c: &mut Criterion) {
    let root = std::env::temp_dir().join(format!("weldsight-bench-spot-{}", std::process::id()));
    let Some(paper) = sim(&root.join("paper"), NuggetCamera::Paper, 7, 11) else { return };
    let Some(_) = sim(&root.join("rows"), NuggetCamera::Vga, 140, 12) else { return };
    let Ok(samples) = extract_dir(&root.join("rows"), &NuggetParams::default(), None) else { return };
    let (x, y) = usable(&samples);
    let Ok(model) = train_rows(&x, &y, &default_params()) else { return };
    let images: Vec<_> = paper.iter().filter_map(|p| load_capture(p).ok().map(|c| c.image)).collect();
    let params = NuggetParams::default();
    let mut scratch = NuggetScratch::new();
    let mut z = Vec::new();
    let mut g = c.benchmark_group("spot_1292x964");
    let mut k = 0usize;
    g.bench_function("features_plus_ensemble", |b| {
        b.iter(|| {
            k = (k + 1) % images.len().max(1);
            let img = &images[k];
            measure_nugget(black_box(img), &params, &mut scratch)
                .ok()
                .and_then(|m| model.predict_with(&m.features, &mut z).ok())
        })
    });
    let paper_params = NuggetParams { method: features::nugget::NuggetMethod::Paper, ..NuggetParams::default() };
    g.bench_function("features_paper_chain", |b| {
        b.iter(|| {
            k = (k + 1) % images.len().max(1);
            measure_nugget(black_box(&images[k]), &paper_params, &mut scratch).ok()
        })
    });
    g.finish();
    let mut g = c.benchmark_group("spot_training");
    g.sample_size(10);
    let (x800, y800) = resample(&x, &y, 800, 1);
    g.bench_function("train_800", |b| b.iter(|| train_rows(black_box(&x800), &y800, &default_params()).ok()));
    let (x10k, y10k) = resample(&x, &y, 10_000, 2);
    if let Ok(path) = std::env::var("WELDSIGHT_SPOT_ROWS") {
        let text: String = x10k
            .iter()
            .zip(&y10k)
            .map(|(r, l)| format!("{l},{}\n", r.iter().map(|v| format!("{v:e}")).collect::<Vec<_>>().join(",")))
            .collect();
        let _ = std::fs::write(path, text);
    }
    g.bench_function("train_10000", |b| b.iter(|| train_rows(black_box(&x10k), &y10k, &default_params()).ok()));
    g.finish();
    let _ = std::fs::remove_dir_all(&root);
}

criterion_group!(benches, bench);
criterion_main!(benches);
