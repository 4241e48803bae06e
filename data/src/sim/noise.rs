//! Random fields for the simulator: hash-based value noise, separable
//! Gaussian blur, fully developed laser speckle, Gaussian samples.
//!
//! Written here rather than taken from a crate: the simulator needs a few
//! deterministic, seedable fields over f32 buffers, and no crate offers them
//! over plain slices without pulling in an image-processing stack.

use rand::Rng;
use rand_distr::StandardNormal;

/// A standard normal sample.
pub fn gauss<R: Rng>(rng: &mut R) -> f64 {
    rng.sample::<f64, _>(StandardNormal)
}

/// Uniform sample in `[lo, hi)`; `lo` when the range is empty.
pub fn uniform<R: Rng>(rng: &mut R, lo: f64, hi: f64) -> f64 {
    lo + (hi - lo) * rng.random::<f64>()
}

fn splitmix(mut x: u64) -> u64 {
    x = x.wrapping_add(0x9E37_79B9_7F4A_7C15);
    x = (x ^ (x >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    x = (x ^ (x >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    x ^ (x >> 31)
}

/// Smooth value noise in `[0, 1)` over the plane, deterministic in `seed`.
#[derive(Debug, Clone, Copy)]
pub struct ValueNoise {
    seed: u64,
}

impl ValueNoise {
    /// A noise field for `seed`.
    pub fn new(seed: u64) -> Self {
        Self { seed }
    }

    fn lattice(&self, ix: i64, iy: i64) -> f64 {
        let h = splitmix(self.seed ^ splitmix((ix as u64).wrapping_mul(0x1F1F_1F1F) ^ (iy as u64).rotate_left(32)));
        (h >> 11) as f64 / (1u64 << 53) as f64
    }

    /// Value at `(x, y)` in lattice units (features about one unit wide).
    pub fn at(&self, x: f64, y: f64) -> f64 {
        let (fx, fy) = (x.floor(), y.floor());
        let (tx, ty) = (x - fx, y - fy);
        let (sx, sy) = (tx * tx * (3.0 - 2.0 * tx), ty * ty * (3.0 - 2.0 * ty));
        let (ix, iy) = (fx as i64, fy as i64);
        let a = self.lattice(ix, iy);
        let b = self.lattice(ix + 1, iy);
        let c = self.lattice(ix, iy + 1);
        let d = self.lattice(ix + 1, iy + 1);
        (a + (b - a) * sx) * (1.0 - sy) + (c + (d - c) * sx) * sy
    }

    /// Sum of `octaves` octaves, normalised to `[0, 1)`.
    pub fn fractal(&self, x: f64, y: f64, octaves: u32) -> f64 {
        let (mut sum, mut norm, mut amp, mut f) = (0.0, 0.0, 1.0, 1.0);
        for o in 0..octaves {
            sum += amp * ValueNoise::new(self.seed.wrapping_add(u64::from(o) * 7919)).at(x * f, y * f);
            norm += amp;
            amp *= 0.5;
            f *= 2.0;
        }
        sum / norm
    }
}

/// Separable Gaussian blur of a row-major f32 buffer, borders clamped.
pub fn gaussian_blur(data: &mut [f32], width: usize, height: usize, sigma: f64) {
    if !(sigma > 0.05) || width == 0 || height == 0 || data.len() != width * height {
        return;
    }
    let radius = (3.0 * sigma).ceil() as isize;
    let kernel: Vec<f32> = (-radius..=radius).map(|i| (-(i * i) as f64 / (2.0 * sigma * sigma)).exp() as f32).collect();
    let norm: f32 = kernel.iter().sum();
    let kernel: Vec<f32> = kernel.iter().map(|k| k / norm).collect();
    let mut tmp = vec![0.0f32; data.len()];
    let clamp = |i: isize, n: usize| i.clamp(0, n as isize - 1) as usize;
    for v in 0..height {
        let row = &data[v * width..(v + 1) * width];
        for u in 0..width {
            let mut acc = 0.0;
            for (k, w) in kernel.iter().enumerate() {
                acc += w * row[clamp(u as isize + k as isize - radius, width)];
            }
            tmp[v * width + u] = acc;
        }
    }
    for v in 0..height {
        for u in 0..width {
            let mut acc = 0.0;
            for (k, w) in kernel.iter().enumerate() {
                acc += w * tmp[clamp(v as isize + k as isize - radius, height) * width + u];
            }
            data[v * width + u] = acc;
        }
    }
}

/// Fully developed speckle: |complex Gaussian field|², the field band-limited
/// by the aperture (blur `grain_px`), normalised to mean 1.
pub fn speckle<R: Rng>(rng: &mut R, width: usize, height: usize, grain_px: f64) -> Vec<f32> {
    let n = width * height;
    let mut re: Vec<f32> = (0..n).map(|_| gauss(rng) as f32).collect();
    let mut im: Vec<f32> = (0..n).map(|_| gauss(rng) as f32).collect();
    gaussian_blur(&mut re, width, height, grain_px);
    gaussian_blur(&mut im, width, height, grain_px);
    let mut out: Vec<f32> = re.iter().zip(&im).map(|(a, b)| a * a + b * b).collect();
    let mean = out.iter().map(|&x| f64::from(x)).sum::<f64>() / n.max(1) as f64;
    if mean > 0.0 {
        let inv = (1.0 / mean) as f32;
        out.iter_mut().for_each(|x| *x *= inv);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn blur_preserves_mean_and_speckle_has_unit_mean() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let s = speckle(&mut rng, 64, 48, 1.0);
        let mean = s.iter().map(|&x| f64::from(x)).sum::<f64>() / s.len() as f64;
        assert!((mean - 1.0).abs() < 1e-4);
        // Fully developed speckle has contrast (std / mean) near 1.
        let var = s.iter().map(|&x| (f64::from(x) - 1.0).powi(2)).sum::<f64>() / s.len() as f64;
        assert!(var.sqrt() > 0.6 && var.sqrt() < 1.4, "contrast {}", var.sqrt());
        let mut flat = vec![2.0f32; 100];
        gaussian_blur(&mut flat, 10, 10, 1.5);
        assert!(flat.iter().all(|&x| (x - 2.0).abs() < 1e-5));
    }

    #[test]
    fn value_noise_is_deterministic_and_bounded() {
        let a = ValueNoise::new(9);
        for i in 0..100 {
            let (x, y) = (i as f64 * 0.37, i as f64 * -0.21);
            let v = a.fractal(x, y, 3);
            assert!((0.0..1.0).contains(&v));
            assert_eq!(v, ValueNoise::new(9).fractal(x, y, 3));
        }
    }
}
