//! Canny edge detection (Canny 1986), the edge step of Zeng et al. (2016)
//! §2.2, step 2, laid out as imageproc's `edges::canny`: Gaussian blur
//! (kernel radius ⌈2σ⌉, borders clamped), 3×3 Sobel gradients, magnitude
//! `√(gx² + gy²)`, non-maximum suppression along the gradient direction
//! quantised to 0/45/90/135°, and hysteresis (8-connected).
//!
//! Contract: thresholds are gradient magnitudes in 8-bit units (pixels are
//! read as `value / 257`), so the same numbers work here and in imageproc
//! (largest possible magnitude ≈ 1140). The outermost pixel ring is never an
//! edge. All buffers live in [`CannyScratch`] and are reused across frames.
//! Written here because imageproc's canny takes 180 ms at 1600×1200
//! (DEPENDENCIES.md): this one keeps the blur in f32 without intermediate
//! 8-bit rounding and fuses the passes; a property test holds it to
//! imageproc's output.
//!
//! The integer Sobel kernels of the multi-pass method's directional branch
//! (Zeng et al. §5) are here too: [`sobel_row`], [`sobel_rows`] and the
//! vectorised 8-bit [`sobel_rows_u8`], `|Gx| + |Gy|` of the 3×3 kernels with
//! the first and last columns 0, each equal to [`sobel_reference`] (proptests),
//! and the f32 whole-image [`sobel_l1`] of the nugget method, all from one
//! scalar kernel.

use super::{BinaryImage, GrayImage};
use crate::{FeatureError, Result};

/// imageproc's fixed blur.
pub const DEFAULT_SIGMA: f32 = 1.4;

/// Canny parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CannyParams {
    /// Gaussian σ in pixels (> 0).
    pub sigma: f32,
    /// Low hysteresis threshold (8-bit gradient units).
    pub low: f32,
    /// High hysteresis threshold (≥ low).
    pub high: f32,
}

impl CannyParams {
    /// Checks σ > 0 and 0 ≤ low ≤ high, all finite.
    pub fn validate(&self) -> Result<()> {
        if !(self.sigma > 0.0 && self.sigma.is_finite()) {
            return Err(FeatureError::param("sigma", format!("expected a finite σ > 0 px, got {}", self.sigma)));
        }
        if !(self.low >= 0.0 && self.low <= self.high && self.high.is_finite()) {
            return Err(FeatureError::param(
                "low/high",
                format!("expected 0 <= low <= high, finite; got {} and {}", self.low, self.high),
            ));
        }
        Ok(())
    }
}

/// Buffers of [`canny`].
#[derive(Debug, Clone, Default)]
pub struct CannyScratch {
    kernel: Vec<f32>,
    tmp: Vec<f32>,
    blur: Vec<f32>,
    mag: Vec<f32>,
    stack: Vec<usize>,
}

impl CannyScratch {
    /// Empty scratch.
    pub fn new() -> Self {
        Self::default()
    }
}

fn gaussian_kernel(sigma: f32, out: &mut Vec<f32>) {
    let r = (2.0 * sigma).ceil() as usize;
    out.clear();
    for i in 0..=2 * r {
        let x = i as f32 - r as f32;
        out.push((-(x * x) / (2.0 * sigma * sigma)).exp());
    }
    let sum: f32 = out.iter().sum();
    out.iter_mut().for_each(|k| *k /= sum);
}

/// Canny edges of `img` into `out` (1 = edge).
pub fn canny(img: &GrayImage, p: &CannyParams, s: &mut CannyScratch, out: &mut BinaryImage) -> Result<()> {
    p.validate()?;
    let (w, h) = (img.width(), img.height());
    let n = w * h;
    gaussian_kernel(p.sigma, &mut s.kernel);
    let r = s.kernel.len() / 2;
    s.tmp.resize(n, 0.0);
    s.blur.resize(n, 0.0);
    s.mag.resize(n, 0.0);
    out.resize(w, h);
    let scale = 1.0 / 257.0;
    // Horizontal blur, borders clamped.
    for (src, dst) in img.data().chunks_exact(w).zip(s.tmp.chunks_exact_mut(w)) {
        for (u, d) in dst.iter_mut().enumerate() {
            let mut acc = 0.0;
            if u >= r && u + r < w {
                if let Some(win) = src.get(u - r..=u + r) {
                    for (k, &x) in s.kernel.iter().zip(win) {
                        acc += k * f32::from(x);
                    }
                }
            } else {
                for (i, k) in s.kernel.iter().enumerate() {
                    let uu = (u + i).saturating_sub(r).min(w - 1);
                    acc += k * src.get(uu).map_or(0.0, |&x| f32::from(x));
                }
            }
            *d = acc * scale;
        }
    }
    // Vertical blur.
    for v in 0..h {
        if let Some(dst) = s.blur.get_mut(v * w..(v + 1) * w) {
            dst.fill(0.0);
            for (i, &k) in s.kernel.iter().enumerate() {
                let vv = (v + i).saturating_sub(r).min(h - 1);
                if let Some(src) = s.tmp.get(vv * w..(vv + 1) * w) {
                    for (d, &x) in dst.iter_mut().zip(src) {
                        *d += k * x;
                    }
                }
            }
        }
    }
    if w < 3 || h < 3 {
        return Ok(());
    }
    // Sobel magnitude and non-maximum suppression need the neighbours' magnitudes:
    // first the magnitudes (clamped borders), then the suppression.
    let b = &s.blur;
    let at = |u: usize, v: usize| b.get(v * w + u).copied().unwrap_or(0.0);
    let grad = |u: usize, v: usize| {
        let (ul, ur) = (u.saturating_sub(1), (u + 1).min(w - 1));
        let (vu, vd) = (v.saturating_sub(1), (v + 1).min(h - 1));
        let gx = (at(ur, vu) + 2.0 * at(ur, v) + at(ur, vd)) - (at(ul, vu) + 2.0 * at(ul, v) + at(ul, vd));
        let gy = (at(ul, vd) + 2.0 * at(u, vd) + at(ur, vd)) - (at(ul, vu) + 2.0 * at(u, vu) + at(ur, vu));
        (gx, gy)
    };
    for v in 0..h {
        for u in 0..w {
            let (gx, gy) = grad(u, v);
            if let Some(m) = s.mag.get_mut(v * w + u) {
                *m = gx.hypot(gy);
            }
        }
    }
    // tan(22.5°) and tan(67.5°).
    const T1: f32 = 0.414_213_57;
    const T2: f32 = 2.414_213_6;
    let mag = &s.mag;
    let m = |u: usize, v: usize| mag.get(v * w + u).copied().unwrap_or(0.0);
    // Suppressed magnitudes go into `tmp` (reused).
    s.tmp.fill(0.0);
    for v in 1..h - 1 {
        for u in 1..w - 1 {
            let (gx, gy) = grad(u, v);
            let c = m(u, v);
            if c <= 0.0 {
                continue;
            }
            let (ax, ay) = (gx.abs(), gy.abs());
            let (a, bb) = if ay <= T1 * ax {
                (m(u - 1, v), m(u + 1, v))
            } else if ay >= T2 * ax {
                (m(u, v - 1), m(u, v + 1))
            } else if (gx > 0.0) == (gy > 0.0) {
                (m(u + 1, v + 1), m(u - 1, v - 1))
            } else {
                (m(u - 1, v + 1), m(u + 1, v - 1))
            };
            if c >= a
                && c >= bb
                && let Some(t) = s.tmp.get_mut(v * w + u)
            {
                *t = c;
            }
        }
    }
    // Hysteresis from the strong pixels, 8-connected.
    let thin = &s.tmp;
    let data = out.data_mut();
    s.stack.clear();
    for v in 1..h - 1 {
        for u in 1..w - 1 {
            let i = v * w + u;
            if thin.get(i).is_some_and(|&x| x >= p.high) && data.get(i) == Some(&0) {
                if let Some(d) = data.get_mut(i) {
                    *d = 1;
                }
                s.stack.push(i);
                while let Some(j) = s.stack.pop() {
                    let (ju, jv) = (j % w, j / w);
                    for dv in 0..3 {
                        for du in 0..3 {
                            let (nu, nv) = ((ju + du).wrapping_sub(1), (jv + dv).wrapping_sub(1));
                            if nu == 0 || nv == 0 || nu >= w - 1 || nv >= h - 1 {
                                continue;
                            }
                            let k = nv * w + nu;
                            if thin.get(k).is_some_and(|&x| x >= p.low)
                                && let Some(d) = data.get_mut(k)
                                && *d == 0
                            {
                                *d = 1;
                                s.stack.push(k);
                            }
                        }
                    }
                }
            }
        }
    }
    Ok(())
}

/// Sobel `|Gx| + |Gy|` of row `r` (1 ≤ r < h − 1) of a `w`-wide image into `out` (`w` values, ends 0).
pub fn sobel_row(img: &[u16], w: usize, r: usize, out: &mut [u32]) {
    out.iter_mut().for_each(|o| *o = 0);
    let (Some(up), Some(mid), Some(dn)) = (
        r.checked_sub(1).and_then(|p| img.get(p * w..(p + 1) * w)),
        img.get(r * w..(r + 1) * w),
        img.get((r + 1) * w..(r + 2) * w),
    ) else {
        return;
    };
    sobel_rows(up, mid, dn, out);
}

/// Sobel `|Gx| + |Gy|` of the middle of three rows into `out` (ends 0).
pub fn sobel_rows(up: &[u16], mid: &[u16], dn: &[u16], out: &mut [u32]) {
    let Some(w) = zero_ends(up, mid, dn, out) else {
        return;
    };
    sobel_centres((up, mid, dn), &mut out[1..w - 1], i32::from, |g| g);
}

/// Checks that three rows and `out` fit (`w ≥ 3` each, `out` at least `w`)
/// and zeroes `out`'s two ends; the row width, `None` when they do not fit.
fn zero_ends<T, O: Default>(up: &[T], mid: &[T], dn: &[T], out: &mut [O]) -> Option<usize> {
    let w = up.len();
    if w < 3 || mid.len() != w || dn.len() != w || out.len() < w {
        return None;
    }
    out[0] = O::default();
    out[w - 1] = O::default();
    Some(w)
}

/// Pixel arithmetic of the Sobel kernels: exact integers (`i32`, magnitude
/// `u32`) or `f32`; `twice` is `2 · x` in that arithmetic.
trait SobelArith: Copy + std::ops::Add<Output = Self> + std::ops::Sub<Output = Self> {
    /// The magnitude type.
    type Mag;
    fn twice(self) -> Self;
    /// `|gx| + |gy|`.
    fn l1(gx: Self, gy: Self) -> Self::Mag;
}

impl SobelArith for i32 {
    type Mag = u32;
    fn twice(self) -> Self {
        2 * self
    }
    fn l1(gx: Self, gy: Self) -> u32 {
        gx.unsigned_abs() + gy.unsigned_abs()
    }
}

impl SobelArith for f32 {
    type Mag = f32;
    fn twice(self) -> Self {
        2.0 * self
    }
    fn l1(gx: Self, gy: Self) -> f32 {
        gx.abs() + gy.abs()
    }
}

/// `|Gx| + |Gy|` of the centres of three rows, plain: `o[i]` is the centre
/// `i + 1` (the rows hold at least `o.len() + 2` values; fewer: nothing is
/// written), pixels read through `at` and stored through `put`.
#[inline]
fn sobel_centres<T: Copy, A: SobelArith, O>(
    (up, mid, dn): (&[T], &[T], &[T]),
    o: &mut [O],
    at: impl Fn(T) -> A,
    put: impl Fn(A::Mag) -> O,
) {
    let n = o.len();
    let (Some(ul), Some(uc), Some(ur)) = (up.get(..n), up.get(1..n + 1), up.get(2..n + 2)) else {
        return;
    };
    let (Some(ml), Some(mr)) = (mid.get(..n), mid.get(2..n + 2)) else {
        return;
    };
    let (Some(dl), Some(dc), Some(dr)) = (dn.get(..n), dn.get(1..n + 1), dn.get(2..n + 2)) else {
        return;
    };
    let v = |s: &[T], i: usize| at(s[i]);
    for i in 0..n {
        let gx = (v(ur, i) + v(mr, i).twice() + v(dr, i)) - (v(ul, i) + v(ml, i).twice() + v(dl, i));
        let gy = (v(dl, i) + v(dc, i).twice() + v(dr, i)) - (v(ul, i) + v(uc, i).twice() + v(ur, i));
        o[i] = put(A::l1(gx, gy));
    }
}

/// Sobel `|Gx| + |Gy|` of a `w × h` f32 image into `out` (resized to `w·h`),
/// border pixels 0 (all 0 when the image is smaller than 3×3 or `src` short).
pub fn sobel_l1(src: &[f32], w: usize, h: usize, out: &mut Vec<f32>) {
    if w < 3 || h < 3 || src.len() < w * h {
        out.clear();
        out.resize(w * h, 0.0);
        return;
    }
    // The interior is written below; only the border is zeroed.
    out.resize(w * h, 0.0);
    out[..w].iter_mut().for_each(|x| *x = 0.0);
    out[(h - 1) * w..].iter_mut().for_each(|x| *x = 0.0);
    for v in 1..h - 1 {
        let rows = (&src[(v - 1) * w..v * w], &src[v * w..(v + 1) * w], &src[(v + 1) * w..(v + 2) * w]);
        let o = &mut out[v * w..(v + 1) * w];
        o[0] = 0.0;
        o[w - 1] = 0.0;
        sobel_centres(rows, &mut o[1..w - 1], |p: f32| p, |g| g);
    }
}

/// [`sobel_rows`] of 8-bit rows in 16-bit arithmetic (`|Gx| + |Gy|` ≤ 2040),
/// separably over blocks of 32 centres: the vertical sums `up + 2 mid + dn`
/// and differences `dn − up` of 34 columns, then `Gx = V[i+1] − V[i−1]` and
/// `Gy = D[i−1] + 2 D[i] + D[i+1]` (fixed-size arrays: vectorised); the tail
/// columns plainly.
#[multiversion::multiversion(targets("x86_64+avx2"))]
pub fn sobel_rows_u8(up: &[u8], mid: &[u8], dn: &[u8], out: &mut [u16]) {
    const B: usize = 32;
    let Some(w) = zero_ends(up, mid, dn, out) else {
        return;
    };
    let n = w - 2;
    let whole = n - n % B;
    for (k, o) in out[1..1 + whole].chunks_exact_mut(B).enumerate() {
        let i = k * B;
        let arr = |s: &[u8]| -> Option<[u8; B + 2]> { s.get(i..i + B + 2).and_then(|x| x.try_into().ok()) };
        let (Some(u), Some(m), Some(d)) = (arr(up), arr(mid), arr(dn)) else {
            continue;
        };
        let Ok(o) = <&mut [u16; B]>::try_from(o) else {
            continue;
        };
        let (mut v, mut dv) = ([0i16; B + 2], [0i16; B + 2]);
        for j in 0..B + 2 {
            v[j] = i16::from(u[j]) + 2 * i16::from(m[j]) + i16::from(d[j]);
            dv[j] = i16::from(d[j]) - i16::from(u[j]);
        }
        for j in 0..B {
            let gx = v[j + 2] - v[j];
            let gy = dv[j] + 2 * dv[j + 1] + dv[j + 2];
            o[j] = gx.unsigned_abs() + gy.unsigned_abs();
        }
    }
    // The tail: at most 2040, so the u16 conversion never saturates.
    let tail = &mut out[1 + whole..w - 1];
    let rows = (&up[whole..], &mid[whole..], &dn[whole..]);
    sobel_centres(rows, tail, i32::from, |g| u16::try_from(g).unwrap_or(u16::MAX));
}

/// The plain reference Sobel at one pixel (0 on the image border).
pub fn sobel_reference(img: &[u16], w: usize, h: usize, u: usize, v: usize) -> u32 {
    if u == 0 || v == 0 || u + 1 >= w || v + 1 >= h {
        return 0;
    }
    let p = |du: isize, dv: isize| {
        i32::from(img.get((v as isize + dv) as usize * w + (u as isize + du) as usize).copied().unwrap_or(0))
    };
    let gx = p(1, -1) + 2 * p(1, 0) + p(1, 1) - p(-1, -1) - 2 * p(-1, 0) - p(-1, 1);
    let gy = p(-1, 1) + 2 * p(0, 1) + p(1, 1) - p(-1, -1) - 2 * p(0, -1) - p(1, -1);
    gx.unsigned_abs() + gy.unsigned_abs()
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        #[test]
        fn sobel_l1_of_f32_equals_the_integer_reference(
            w in 1usize..40, h in 1usize..12, seed in any::<u64>()
        ) {
            let img: Vec<u16> = (0..w * h).map(|i| (seed.wrapping_mul(6364136223846793005).wrapping_add(i as u64 * 1442695040888963407) >> 52) as u16).collect();
            let f: Vec<f32> = img.iter().map(|&p| f32::from(p)).collect();
            let mut out = vec![7.0f32; 3];
            sobel_l1(&f, w, h, &mut out);
            prop_assert_eq!(out.len(), w * h);
            for v in 0..h {
                for u in 0..w {
                    let want = if w < 3 || h < 3 { 0 } else { sobel_reference(&img, w, h, u, v) };
                    prop_assert_eq!(out[v * w + u], want as f32);
                }
            }
        }

        #[test]
        fn sobel_rows_u8_equals_the_reference(
            w in 3usize..140, seed in any::<u64>()
        ) {
            let img: Vec<u8> = (0..w * 3).map(|i| (seed.wrapping_mul(6364136223846793005).wrapping_add(i as u64 * 1442695040888963407) >> 56) as u8).collect();
            let wide: Vec<u16> = img.iter().map(|&p| u16::from(p)).collect();
            let mut row = vec![0u16; w];
            sobel_rows_u8(&img[..w], &img[w..2 * w], &img[2 * w..], &mut row);
            for u in 0..w {
                prop_assert_eq!(u32::from(row[u]), sobel_reference(&wide, w, 3, u, 1));
            }
        }

        #[test]
        fn sobel_row_equals_the_reference(
            w in 3usize..40, h in 3usize..12, seed in any::<u64>()
        ) {
            let img: Vec<u16> = (0..w * h).map(|i| (seed.wrapping_mul(6364136223846793005).wrapping_add(i as u64 * 1442695040888963407) >> 48) as u16).collect();
            let mut row = vec![0u32; w];
            for v in 1..h - 1 {
                sobel_row(&img, w, v, &mut row);
                for u in 0..w {
                    prop_assert_eq!(row[u], sobel_reference(&img, w, h, u, v));
                }
            }
        }

        // Blocky random scenes: imageproc's canny as the reference, with
        // low = high so that imageproc's hysteresis, which follows only 6 of
        // the 8 neighbours, does not enter. What remains is its 8-bit
        // truncation to 8 bits after each blur pass, so nearly every edge pixel agrees
        // within one pixel.
        #[test]
        fn agrees_with_imageproc(
            (w, h, blocks) in (24usize..72, 24usize..60).prop_flat_map(|(w, h)| {
                (Just(w), Just(h), proptest::collection::vec((0usize..64, 0usize..56, 4usize..30, 4usize..30, prop_oneof![0u8..=10, 245u8..=255]), 1..6))
            }),
            noise_seed in 0u64..1000,
        ) {
            // Blocks contrast with the background by ≥ 117 and with each other by
            // ≤ 10 or ≥ 235, so every edge strength sits far from the threshold
            // and rounding cannot flip it.
            let mut px = vec![128u8; w * h];
            for &(x0, y0, bw, bh, val) in &blocks {
                for v in y0.min(h)..(y0 + bh).min(h) {
                    for u in x0.min(w)..(x0 + bw).min(w) {
                        px[v * w + u] = val;
                    }
                }
            }
            let mut state = noise_seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1;
            for p in &mut px {
                state ^= state << 13; state ^= state >> 7; state ^= state << 17;
                *p = p.saturating_add((state % 5) as u8);
            }
            let params = CannyParams { sigma: DEFAULT_SIGMA, low: 60.0, high: 60.0 };
            let img = GrayImage::from_u8(w, h, &px).map_err(|e| TestCaseError::fail(e.to_string()))?;
            let mut s = CannyScratch::new();
            let mut ours = BinaryImage::new();
            canny(&img, &params, &mut s, &mut ours).map_err(|e| TestCaseError::fail(e.to_string()))?;
            let theirs_img = image::GrayImage::from_raw(w as u32, h as u32, px.clone()).ok_or_else(|| TestCaseError::fail("size"))?;
            let theirs = imageproc::edges::canny(&theirs_img, params.low, params.high);
            let theirs: Vec<bool> = theirs.as_raw().iter().map(|&p| p != 0).collect();
            let near = |set: &dyn Fn(usize, usize) -> bool, u: usize, v: usize| {
                (v.saturating_sub(1)..=(v + 1).min(h - 1)).any(|vv| (u.saturating_sub(1)..=(u + 1).min(w - 1)).any(|uu| set(uu, vv)))
            };
            let t = |u: usize, v: usize| theirs[v * w + u];
            let o = |u: usize, v: usize| ours.get(u, v) == Some(true);
            let (mut n_o, mut miss_o, mut n_t, mut miss_t) = (0, 0, 0, 0);
            for v in 0..h {
                for u in 0..w {
                    if o(u, v) { n_o += 1; if !near(&t, u, v) { miss_o += 1; } }
                    if t(u, v) { n_t += 1; if !near(&o, u, v) { miss_t += 1; } }
                }
            }
            prop_assert!(miss_o * 10 <= n_o || miss_o <= 4, "{miss_o} of our {n_o} edge pixels have no imageproc edge within 1 px");
            prop_assert!(miss_t * 10 <= n_t || miss_t <= 4, "{miss_t} of imageproc's {n_t} edge pixels have none of ours within 1 px");
        }
    }

    #[test]
    fn a_step_gives_one_thin_edge() -> Result<()> {
        let (w, h) = (40, 20);
        let px: Vec<u8> = (0..w * h).map(|i| if i % w < 20 { 20 } else { 220 }).collect();
        let img = GrayImage::from_u8(w, h, &px)?;
        let mut out = BinaryImage::new();
        canny(&img, &CannyParams { sigma: 1.4, low: 40.0, high: 90.0 }, &mut CannyScratch::new(), &mut out)?;
        for v in 2..h - 2 {
            let cols: Vec<usize> = (0..w).filter(|&u| out.get(u, v) == Some(true)).collect();
            assert!((1..=2).contains(&cols.len()) && cols.iter().all(|c| (19..=20).contains(c)), "row {v}: {cols:?}");
        }
        Ok(())
    }
}
