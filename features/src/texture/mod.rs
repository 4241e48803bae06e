//! Texture features as maps over an image, for comparison with the fusion
//! method (papers/multipass-fusion-zeng.txt §1: Du et al.'s Haralick "energy"
//! and "entropy" from a grey-level co-occurrence matrix, and Zeng et al.'s
//! first Hu invariant moment, which those papers use to find weld borders).
//!
//! Contract: each map holds one value per sample of a grid with step
//! `step` px, the window `window × window` centred on the sample (samples
//! whose window leaves the image are `NaN`). The GLCM quantises grey values
//! to `levels` levels, counts horizontal neighbour pairs (offset (1, 0))
//! symmetrically and normalises to probabilities P; energy = Σ P², entropy
//! = −Σ P ln P. Hu's φ₁ = η₂₀ + η₀₂ with the grey values as mass. These are
//! report tools, not on the per-frame path.

use crate::{FeatureError, Result};

/// A map on a sample grid.
#[derive(Debug, Clone, PartialEq)]
pub struct TextureMap {
    /// Samples across.
    pub cols: usize,
    /// Samples down.
    pub rows: usize,
    /// Grid step (px); sample (i, j) is pixel (i·step, j·step).
    pub step: usize,
    /// Row-major values.
    pub values: Vec<f64>,
}

impl TextureMap {
    /// Mean of each column of samples over the finite values (`NaN` if none).
    pub fn column_profile(&self) -> Vec<f64> {
        (0..self.cols)
            .map(|i| {
                let (mut s, mut n) = (0.0, 0usize);
                for j in 0..self.rows {
                    if let Some(&v) = self.values.get(j * self.cols + i)
                        && v.is_finite()
                    {
                        s += v;
                        n += 1;
                    }
                }
                if n > 0 { s / n as f64 } else { f64::NAN }
            })
            .collect()
    }
}

fn check(img: &[u16], w: usize, h: usize, window: usize, step: usize) -> Result<()> {
    if img.len() != w * h || w == 0 || h == 0 {
        return Err(FeatureError::Image { width: w, height: h, problem: format!("{} pixels given", img.len()) });
    }
    if window < 2 || step == 0 {
        return Err(FeatureError::param(
            "window",
            format!("window {window}, step {step}; expected window >= 2, step >= 1"),
        ));
    }
    Ok(())
}

/// Haralick energy and entropy maps from the GLCM of each window.
pub fn glcm_maps(
    img: &[u16],
    w: usize,
    h: usize,
    window: usize,
    step: usize,
    levels: usize,
) -> Result<[TextureMap; 2]> {
    check(img, w, h, window, step)?;
    if !(2..=64).contains(&levels) {
        return Err(FeatureError::param("levels", format!("{levels}; expected 2..=64")));
    }
    let q: Vec<usize> = img.iter().map(|&p| (usize::from(p) * levels) >> 16).collect();
    let (cols, rows) = (w.div_ceil(step), h.div_ceil(step));
    let (mut energy, mut entropy) = (vec![f64::NAN; cols * rows], vec![f64::NAN; cols * rows]);
    let half = window / 2;
    let mut m = vec![0u32; levels * levels];
    for j in 0..rows {
        for i in 0..cols {
            let (u, v) = (i * step, j * step);
            if u < half || v < half || u + half + 1 >= w || v + half >= h {
                continue;
            }
            m.iter_mut().for_each(|x| *x = 0);
            let mut pairs = 0u32;
            for y in v - half..=v + half {
                for x in u - half..u + half {
                    let (a, b) = (q[y * w + x], q[y * w + x + 1]);
                    m[a * levels + b] += 1;
                    m[b * levels + a] += 1;
                    pairs += 2;
                }
            }
            let (mut e, mut s) = (0.0, 0.0);
            for &c in &m {
                if c > 0 {
                    let p = f64::from(c) / f64::from(pairs);
                    e += p * p;
                    s -= p * p.ln();
                }
            }
            energy[j * cols + i] = e;
            entropy[j * cols + i] = s;
        }
    }
    Ok([TextureMap { cols, rows, step, values: energy }, TextureMap { cols, rows, step, values: entropy }])
}

/// Hu's first invariant moment φ₁ = η₂₀ + η₀₂ of each window.
pub fn hu_first_map(img: &[u16], w: usize, h: usize, window: usize, step: usize) -> Result<TextureMap> {
    check(img, w, h, window, step)?;
    let (cols, rows) = (w.div_ceil(step), h.div_ceil(step));
    let mut out = vec![f64::NAN; cols * rows];
    let half = window / 2;
    for j in 0..rows {
        for i in 0..cols {
            let (u, v) = (i * step, j * step);
            if u < half || v < half || u + half >= w || v + half >= h {
                continue;
            }
            let (mut m00, mut mx, mut my) = (0.0, 0.0, 0.0);
            for y in v - half..=v + half {
                for x in u - half..=u + half {
                    let p = f64::from(img[y * w + x]);
                    m00 += p;
                    mx += p * x as f64;
                    my += p * y as f64;
                }
            }
            if m00 <= 0.0 {
                continue;
            }
            let (cx, cy) = (mx / m00, my / m00);
            let (mut mu20, mut mu02) = (0.0, 0.0);
            for y in v - half..=v + half {
                for x in u - half..=u + half {
                    let p = f64::from(img[y * w + x]);
                    mu20 += p * (x as f64 - cx).powi(2);
                    mu02 += p * (y as f64 - cy).powi(2);
                }
            }
            out[j * cols + i] = (mu20 + mu02) / (m00 * m00);
        }
    }
    Ok(TextureMap { cols, rows, step, values: out })
}

/// Separation degree of a column profile at the borders: |mean within
/// `radius` columns of a border − mean elsewhere| / standard deviation
/// elsewhere, over the columns in `range` (Zeng et al.'s criterion for
/// choosing a texture feature). `borders` and `range` in profile columns.
pub fn separation(profile: &[f64], borders: &[f64], radius: f64, range: (usize, usize)) -> f64 {
    let (mut near, mut far) = (Vec::new(), Vec::new());
    for (i, &p) in profile.iter().enumerate().take(range.1.min(profile.len())).skip(range.0) {
        if !p.is_finite() {
            continue;
        }
        if borders.iter().any(|&b| (i as f64 - b).abs() <= radius) { near.push(p) } else { far.push(p) }
    }
    let mean = |x: &[f64]| x.iter().sum::<f64>() / x.len().max(1) as f64;
    let (mn, mf) = (mean(&near), mean(&far));
    let sd = (far.iter().map(|v| (v - mf).powi(2)).sum::<f64>() / far.len().max(1) as f64).sqrt();
    if near.is_empty() || far.is_empty() || !(sd > 0.0) { 0.0 } else { (mn - mf).abs() / sd }
}

#[cfg(test)]
mod tests {
    use super::*;

    type R = std::result::Result<(), Box<dyn std::error::Error>>;

    #[test]
    fn glcm_and_hu_by_hand() -> R {
        // Vertical stripes 0, 65535, 0, …: every horizontal pair is (0, 1) or
        // (1, 0) at 2 levels, so P = ½ on two cells: energy ½, entropy ln 2.
        let (w, h) = (9, 9);
        let img: Vec<u16> = (0..w * h).map(|i| if i % w % 2 == 0 { 0 } else { 65535 }).collect();
        let [e, s] = glcm_maps(&img, w, h, 5, 1, 2)?;
        let k = 4 * e.cols + 4;
        assert!((e.values[k] - 0.5).abs() < 1e-12 && (s.values[k] - 2f64.ln()).abs() < 1e-12);
        assert!(e.values[0].is_nan());
        // A uniform n×n window of unit mass per pixel: φ₁ = (n² − 1) / (6 n²).
        let flat = vec![1u16; w * h];
        let hu = hu_first_map(&flat, w, h, 5, 1)?;
        assert!((hu.values[k] - 24.0 / 150.0).abs() < 1e-12);
        assert!(glcm_maps(&img, w, h, 5, 0, 2).is_err() && hu_first_map(&img[..10], w, h, 5, 1).is_err());
        // Separation: a profile that is 1 at the borders and noise elsewhere.
        let prof: Vec<f64> = (0..100).map(|i| if i == 30 || i == 70 { 10.0 } else { (i % 3) as f64 }).collect();
        assert!(separation(&prof, &[30.0, 70.0], 0.0, (0, 100)) > 5.0);
        assert_eq!(separation(&prof, &[], 0.0, (0, 100)), 0.0);
        Ok(())
    }
}
