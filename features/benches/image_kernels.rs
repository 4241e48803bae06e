//! Benchmarks of the per-frame image kernels of Cruz et al. (2020) §2.1 on a
//! synthetic laser-stripe frame: integral image + Bradley–Roth threshold,
//! 8-connected labelling, and the whole one-pixel-line pipeline, at 640×480
//! (the paper's working size) and 1600×1200.

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use weldsight_features::image::{
    BinaryImage, BradleyRoth, Components, GrayImage, IntegralImage, bradley_roth, label_components,
};
use weldsight_features::stripe::one_pixel::{OnePixelScratch, paper_stripe};

/// A frame crossed by a bright Gaussian stripe (σ = 2.5 px) with a
/// bead-shaped bump in the middle, on a background of level `black` plus
/// `noise` (uniform, 0..noise); seeded, so every run sees the same frame.
/// With noise, Bradley–Roth turns the flat background into speckle (the
/// method's worst case for labelling); on a black background only the
/// stripe survives.
fn stripe_frame(w: usize, h: usize, black: f64, noise: f64) -> GrayImage {
    let mut state = 0x9E37_79B9_7F4A_7C15u64;
    let mut uniform = move || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        (state >> 11) as f64 / (1u64 << 53) as f64
    };
    let mut data = Vec::with_capacity(w * h);
    for v in 0..h {
        for u in 0..w {
            let x = (u as f64 - w as f64 / 2.0) / (w as f64 / 10.0);
            let centre = h as f64 * 0.5 - h as f64 * 0.06 * (-x * x).exp();
            let d = (v as f64 - centre) / 2.5;
            let value = black + noise * uniform() + 55_000.0 * (-0.5 * d * d).exp();
            data.push(value.min(65_535.0) as u16);
        }
    }
    GrayImage::new(w, h, data).unwrap_or_else(|_| std::process::abort())
}

fn kernels(c: &mut Criterion) {
    for (w, h) in [(640, 480), (1600, 1200)] {
        for (name, black, noise) in [("noisy", 2_000.0, 1_024.0), ("dark", 0.0, 0.0)] {
            let img = stripe_frame(w, h, black, noise);
            let p = BradleyRoth::default();
            let mut integral = IntegralImage::new();
            let mut bin = BinaryImage::new();
            if bradley_roth(&img, &p, &mut integral, &mut bin).is_err() {
                std::process::abort();
            }
            let id = format!("{w}x{h}/{name}");
            if name == "noisy" {
                c.bench_function(&format!("integral/{w}x{h}"), |b| {
                    b.iter(|| integral.compute(black_box(&img)));
                });
                c.bench_function(&format!("bradley_roth/{w}x{h}"), |b| {
                    b.iter(|| bradley_roth(black_box(&img), &p, &mut integral, &mut bin));
                });
            }
            let mut comps = Components::new();
            c.bench_function(&format!("label_components/{id}"), |b| {
                b.iter(|| label_components(black_box(&bin), &mut comps));
            });
            let mut scratch = OnePixelScratch::new();
            let mut line = Vec::new();
            c.bench_function(&format!("paper_stripe/{id}"), |b| {
                b.iter(|| paper_stripe(black_box(&img), &p, &mut scratch, &mut line));
            });
        }
    }
}

criterion_group!(benches, kernels);
criterion_main!(benches);
