//! Spot-weld nugget inspection, after papers/spot-weld-fsvm-2020.txt §5–6:
//! Sobel gradient and a threshold, dilation with linear horizontal and
//! vertical structuring elements, hole filling, border clearing, perimeter
//! pixels; the outer ellipse (heat-affected zone) by a direct least-squares
//! conic fit ([`crate::fit::ellipse`]); the inscribed rectangle from the foci
//! and latera recta (Eq. 10–11) in which the inner contour (fusion zone) is
//! searched in the rectangle's own, rotated frame; the surface relief (bright
//! ridges, dark hollows); and the §6 features (centre offset `e`, Eq. 12, the
//! area relations, troughs and spatter, counts and areas) plus the shape,
//! intensity and sheet-distortion features that separate the seven modes.
//!
//! Two methods: [`NuggetMethod::Paper`] is the paper's chain as written (the
//! location-based selection of pixels, one fit, the foci rectangle), kept as
//! the baseline. It breaks on spatter beside the outer contour (the selection
//! keeps the pixels nearest the image border, i.e. the spatter) and on nearly
//! circular nuggets (the foci meet, the rectangle has no width).
//! [`NuggetMethod::Robust`] (default) keeps the largest filled component,
//! trims outliers of the fit by their Sampson distance and refines each
//! contour point to sub-pixel along rays of the first fit, and searches the
//! inner contour in the largest inscribed rectangle (±a/√2, ±b/√2); it
//! removes impulse noise (salt and pepper, dust) with a 3×3 median first.
//!
//! The chain runs on the image reduced by an integer factor to at most
//! [`NuggetParams::work_height`] rows (box average); ellipses are returned in
//! the input image's pixels. Contract (simulated nuggets, shift 0): outer
//! centre within 1 px, axes within 2 %. Errors: an image too small, black or
//! saturated is an image error; no nugget is a `NotFound` error.
//!
//! The kernels are written here (no crate offers Sobel, linear dilation and
//! hole filling over reusable buffers in this frame budget, DEPENDENCIES.md):
//! all per-frame buffers live in [`NuggetScratch`].

mod relief;

use crate::fit::ellipse::{Ellipse, fit_ellipse, sampson_distance};
use crate::image::{BinaryImage, Components, FULL_SCALE, GrayImage, label_components};
use crate::{FeatureError, Result};

/// Number of features in [`NuggetMeasurement::features`].
pub const N_FEATURES: usize = 13;

/// Names of the features, in order (stable: models store them).
pub const FEATURE_NAMES: [&str; N_FEATURES] = [
    "centre_offset_e",
    "outer_axis_ratio",
    "inner_axis_ratio",
    "fusion_to_haz_area",
    "outer_fit_rms",
    "trough_count",
    "trough_area",
    "largest_trough_area",
    "largest_trough_elongation",
    "ridge_area",
    "spatter_count",
    "spatter_area",
    "sheet_distortion",
];

/// Smallest image side accepted (px).
pub const MIN_SIDE_PX: usize = 64;
/// Share of pixels at or above [`SATURATED_LEVEL`] beyond which the image is saturated.
pub const SATURATED_SHARE: f64 = 0.3;
/// Level counted as saturated (fraction of full scale).
pub const SATURATED_LEVEL: f64 = 0.98;
/// The 99th percentile below this fraction of full scale means a black image.
pub const BLACK_LEVEL: f64 = 0.04;
/// The nugget's filled area must be at least this share of the image.
pub const MIN_NUGGET_SHARE: f64 = 0.004;

/// Rows of the segmentation image at most (the working image is reduced further to this).
pub const SEG_HEIGHT: usize = 260;

/// Radial spans (fractions of the current fit's radius) of the outer contour's refinement passes.
const OUTER_SPANS: [[f64; 2]; 2] = [[0.6, 1.5], [0.9, 1.1]];

/// Which chain.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum NuggetMethod {
    /// Largest component, trimmed and refined fits, largest inscribed rectangle.
    #[default]
    Robust,
    /// The paper's chain as written.
    Paper,
}

/// Parameters, with the defaults used in weldsight's tests and figures.
#[derive(Debug, Clone, PartialEq)]
pub struct NuggetParams {
    /// The chain.
    pub method: NuggetMethod,
    /// Gradient threshold as a fraction of the 99.5th percentile of the Sobel magnitude (0.3).
    pub grad_fraction: f64,
    /// Length of the linear structuring elements, in working pixels (5; at least 3 on the segmentation copy).
    pub dilate_len: usize,
    /// Rays of the sub-pixel contour refinement (120).
    pub rays: usize,
    /// Outliers: points farther than this many median Sampson distances are dropped (3.0).
    pub trim: f64,
    /// Rows of the working image at most (500): larger images are reduced by an integer factor.
    pub work_height: usize,
    /// Trough / ridge / spatter contrast, in 8-bit DN against the local level (28).
    pub relief_dn: f64,
}

impl Default for NuggetParams {
    fn default() -> Self {
        Self {
            method: NuggetMethod::Robust,
            grad_fraction: 0.3,
            dilate_len: 5,
            rays: 120,
            trim: 3.0,
            work_height: 500,
            relief_dn: 28.0,
        }
    }
}

impl NuggetParams {
    /// Checks every field.
    pub fn validate(&self) -> Result<()> {
        if !(self.grad_fraction > 0.0 && self.grad_fraction < 1.0) {
            return Err(FeatureError::param(
                "grad_fraction",
                format!("expected in (0, 1), got {}", self.grad_fraction),
            ));
        }
        if !(1..=31).contains(&self.dilate_len) {
            return Err(FeatureError::param("dilate_len", format!("expected 1..=31 px, got {}", self.dilate_len)));
        }
        if !(16..=4096).contains(&self.rays) {
            return Err(FeatureError::param("rays", format!("expected 16..=4096, got {}", self.rays)));
        }
        if !(self.trim >= 1.0 && self.trim.is_finite()) {
            return Err(FeatureError::param("trim", format!("expected ≥ 1, got {}", self.trim)));
        }
        if self.work_height < MIN_SIDE_PX {
            return Err(FeatureError::param(
                "work_height",
                format!("expected ≥ {MIN_SIDE_PX}, got {}", self.work_height),
            ));
        }
        if !(self.relief_dn > 0.0 && self.relief_dn < 255.0) {
            return Err(FeatureError::param("relief_dn", format!("expected in (0, 255) DN, got {}", self.relief_dn)));
        }
        Ok(())
    }
}

/// The result on one capture.
#[derive(Debug, Clone, PartialEq)]
pub struct NuggetMeasurement {
    /// Heat-affected zone (input pixels).
    pub outer: Ellipse,
    /// Fusion zone (input pixels).
    pub inner: Ellipse,
    /// The features, named by [`FEATURE_NAMES`].
    pub features: [f64; N_FEATURES],
    /// Contour points the outer fit used.
    pub outer_points: usize,
}

/// Reusable buffers of the chain.
#[derive(Debug, Clone, Default)]
pub struct NuggetScratch {
    w: usize,
    h: usize,
    acc: Vec<u32>,
    work: Vec<f32>,
    smooth: Vec<f32>,
    cols: Vec<f32>,
    coarse: Vec<f32>,
    grad: Vec<f32>,
    mask: BinaryImage,
    tmp: Vec<u8>,
    stack: Vec<usize>,
    comps: Components,
    points: Vec<[f64; 2]>,
    kept: Vec<[f64; 2]>,
    dist: Vec<f64>,
    profile: Vec<f32>,
    deriv: Vec<f32>,
    col_top: Vec<u32>,
    col_bottom: Vec<u32>,
    relief: relief::ReliefScratch,
}

impl NuggetScratch {
    /// Empty buffers; they grow on the first frame.
    pub fn new() -> Self {
        Self::default()
    }
}

fn check_exposure(img: &GrayImage) -> Result<()> {
    let (w, h) = (img.width(), img.height());
    if w < MIN_SIDE_PX || h < MIN_SIDE_PX {
        return Err(FeatureError::Image {
            width: w,
            height: h,
            problem: format!("too small; expected at least {MIN_SIDE_PX}x{MIN_SIDE_PX} pixels"),
        });
    }
    // Four interleaved histograms, summed after: runs of equal pixels do
    // not chain each increment on the one before (store forwarding).
    let mut hists = [[0usize; 256]; 4];
    // Every 7th pixel, as four per chunk of 28.
    let chunks = img.data().chunks_exact(28);
    let rest = chunks.remainder();
    let [h0, h1, h2, h3] = &mut hists;
    for c in chunks {
        h0[usize::from(c[0] >> 8)] += 1;
        h1[usize::from(c[7] >> 8)] += 1;
        h2[usize::from(c[14] >> 8)] += 1;
        h3[usize::from(c[21] >> 8)] += 1;
    }
    for &p in rest.iter().step_by(7) {
        h0[usize::from(p >> 8)] += 1;
    }
    let mut hist = [0usize; 256];
    for (i, bin) in hist.iter_mut().enumerate() {
        *bin = hists.iter().map(|h| h[i]).sum();
    }
    let n: usize = hist.iter().sum();
    let sat_bin = (SATURATED_LEVEL * 255.0) as usize;
    let sat: usize = hist.iter().skip(sat_bin).sum();
    if sat as f64 > SATURATED_SHARE * n as f64 {
        return Err(FeatureError::Image {
            width: w,
            height: h,
            problem: format!(
                "saturated: {:.0} % of pixels at full scale; expected a lit, unsaturated nugget",
                100.0 * sat as f64 / n.max(1) as f64
            ),
        });
    }
    let mut acc = 0;
    let mut p99 = 255;
    for (i, &c) in hist.iter().enumerate() {
        acc += c;
        if acc as f64 >= 0.99 * n as f64 {
            p99 = i;
            break;
        }
    }
    if (p99 as f64) < BLACK_LEVEL * 255.0 {
        return Err(FeatureError::Image {
            width: w,
            height: h,
            problem: format!("black: 99 % of pixels below {p99} DN; expected a lit nugget"),
        });
    }
    Ok(())
}

/// Reduces by `k` (box average) into DN (0–255 floats): one pass over the
/// input, the block sums in integers (`acc`, reused; at k = 2 the two rows
/// of a block are read together, no accumulator), then one scale per
/// output pixel. Equal to [`reduce_reference`] (the sums are exact either way).
fn reduce(img: &GrayImage, k: usize, acc: &mut Vec<u32>, out: &mut Vec<f32>) -> (usize, usize) {
    let (w, h) = (img.width() / k, img.height() / k);
    // Every element is written below: no clearing (no memset per frame).
    out.resize(w * h, 0.0);
    acc.clear();
    acc.resize(w, 0);
    let scale = 1.0 / (257.0 * (k * k) as f32);
    let src = img.data();
    let iw = img.width();
    if k == 2 {
        // Both input rows at once: the four-pixel sums straight into the
        // output (the same integer sums, no accumulator to clear per row).
        for (v, row) in out.chunks_exact_mut(w.max(1)).enumerate().take(h) {
            let base = 2 * v * iw;
            let (Some(l0), Some(l1)) = (src.get(base..base + 2 * w), src.get(base + iw..base + iw + 2 * w)) else {
                row.iter_mut().for_each(|o| *o = 0.0);
                continue;
            };
            for ((o, p), q) in row.iter_mut().zip(l0.chunks_exact(2)).zip(l1.chunks_exact(2)) {
                let a = u32::from(p[0]) + u32::from(p[1]) + u32::from(q[0]) + u32::from(q[1]);
                *o = a as f32 * scale;
            }
        }
        return (w, h);
    }
    for (v, row) in out.chunks_exact_mut(w.max(1)).enumerate().take(h) {
        acc.iter_mut().for_each(|a| *a = 0);
        for dv in 0..k {
            let base = (v * k + dv) * iw;
            let Some(line) = src.get(base..base + w * k) else { continue };
            for (a, chunk) in acc.iter_mut().zip(line.chunks_exact(k)) {
                *a += chunk.iter().map(|&p| u32::from(p)).sum::<u32>();
            }
        }
        for (o, &a) in row.iter_mut().zip(acc.iter()) {
            *o = a as f32 * scale;
        }
    }
    (w, h)
}

/// The plain reduction (the reference of [`reduce`]'s proptest).
#[cfg(test)]
fn reduce_reference(img: &GrayImage, k: usize, out: &mut Vec<f32>) -> (usize, usize) {
    let (w, h) = (img.width() / k, img.height() / k);
    out.clear();
    out.resize(w * h, 0.0);
    let scale = 1.0 / (257.0 * (k * k) as f32);
    let src = img.data();
    let iw = img.width();
    for v in 0..h {
        let row = &mut out[v * w..(v + 1) * w];
        for dv in 0..k {
            let base = (v * k + dv) * iw;
            if let Some(line) = src.get(base..base + w * k) {
                for (o, chunk) in row.iter_mut().zip(line.chunks_exact(k)) {
                    *o += chunk.iter().map(|&p| f32::from(p)).sum::<f32>();
                }
            }
        }
        row.iter_mut().for_each(|o| *o *= scale);
    }
    (w, h)
}

/// Box-average reduction of a float image by `m`.
fn reduce_f32(src: &[f32], w: usize, h: usize, m: usize, out: &mut Vec<f32>) -> (usize, usize) {
    let (cw, ch) = (w / m, h / m);
    out.clear();
    out.resize(cw * ch, 0.0);
    let scale = 1.0 / (m * m) as f32;
    for v in 0..ch {
        let row = &mut out[v * cw..(v + 1) * cw];
        for dv in 0..m {
            let base = (v * m + dv) * w;
            if let Some(line) = src.get(base..base + cw * m) {
                if m == 2 {
                    for (o, pair) in row.iter_mut().zip(line.chunks_exact(2)) {
                        *o += pair[0] + pair[1];
                    }
                } else {
                    for (o, chunk) in row.iter_mut().zip(line.chunks_exact(m)) {
                        *o += chunk.iter().sum::<f32>();
                    }
                }
            }
        }
        row.iter_mut().for_each(|o| *o *= scale);
    }
    (cw, ch)
}

/// The plain float reduction (the reference of [`reduce_f32`]'s proptest).
#[cfg(test)]
fn reduce_f32_reference(src: &[f32], w: usize, h: usize, m: usize, out: &mut Vec<f32>) -> (usize, usize) {
    let (cw, ch) = (w / m, h / m);
    out.clear();
    out.resize(cw * ch, 0.0);
    let scale = 1.0 / (m * m) as f32;
    for v in 0..ch {
        for u in 0..cw {
            let mut sum = 0.0f32;
            for dv in 0..m {
                for du in 0..m {
                    sum += src[(v * m + dv) * w + u * m + du];
                }
            }
            out[v * cw + u] = sum * scale;
        }
    }
    (cw, ch)
}

/// Makes `out` the length of `src` and copies what a 3×3 filter leaves
/// unwritten: the first and last rows and columns (and anything past
/// `w·h`); the interior is left to the filter, so that no frame copies the
/// whole image. `false` (and `out` a full copy) when the image is smaller
/// than 3×3 or `src` shorter than `w·h`.
fn copy_border(src: &[f32], w: usize, h: usize, out: &mut Vec<f32>) -> bool {
    if w < 3 || h < 3 || src.len() < w * h {
        out.clear();
        out.extend_from_slice(src);
        return false;
    }
    out.resize(src.len(), 0.0);
    let last = (h - 1) * w;
    out[..w].copy_from_slice(&src[..w]);
    out[last..].copy_from_slice(&src[last..]);
    for v in 1..h - 1 {
        out[v * w] = src[v * w];
        out[v * w + w - 1] = src[v * w + w - 1];
    }
    true
}

/// Smaller of two (one `minps`: no NaN handling, the inputs are finite).
#[inline(always)]
fn lo(a: f32, b: f32) -> f32 {
    if a < b { a } else { b }
}

/// Larger of two (one `maxps`).
#[inline(always)]
fn hi(a: f32, b: f32) -> f32 {
    if a > b { a } else { b }
}

/// Median of three.
#[inline(always)]
fn med3(a: f32, b: f32, c: f32) -> f32 {
    hi(lo(a, b), lo(hi(a, b), c))
}

/// 3×3 median (impulse noise: salt and pepper, dust), borders copied.
///
/// The median of nine is the median of (the largest of the three column
/// minima, the median of the column medians, the smallest of the column
/// maxima), the last stage of Paeth's network (Graphics Gems, 1990); each
/// column of three is sorted once per output row (in `cols`, reused) and
/// serves three windows, so a pixel costs 18 min/max instead of the
/// network's 38. Shifted slices of equal length keep both loops free of
/// bounds checks so that they vectorise; min/max are plain comparisons
/// (`minps`/`maxps`), exact for finite inputs (the reduced image is). Equal
/// to [`median3_reference`] (the network per pixel), proptest below.
pub fn median3(src: &[f32], w: usize, h: usize, cols: &mut Vec<f32>, out: &mut Vec<f32>) {
    if !copy_border(src, w, h, out) {
        return;
    }
    cols.clear();
    cols.resize(3 * w, 0.0);
    let n = w - 2;
    for v in 1..h - 1 {
        let (up, mid, dn) = (&src[(v - 1) * w..v * w], &src[v * w..(v + 1) * w], &src[(v + 1) * w..(v + 2) * w]);
        let (cl, rest) = cols.split_at_mut(w);
        let (cm, ch) = rest.split_at_mut(w);
        let ch = &mut ch[..w];
        for i in 0..w {
            let (a, b, c) = (up[i], mid[i], dn[i]);
            let (l, m) = (lo(a, b), hi(a, b));
            let (m, x) = (lo(m, c), hi(m, c));
            let (l, m) = (lo(l, m), hi(l, m));
            cl[i] = l;
            cm[i] = m;
            ch[i] = x;
        }
        let o = &mut out[v * w + 1..v * w + 1 + n];
        let (l0, l1, l2) = (&cl[..n], &cl[1..n + 1], &cl[2..n + 2]);
        let (m0, m1, m2) = (&cm[..n], &cm[1..n + 1], &cm[2..n + 2]);
        let (h0, h1, h2) = (&ch[..n], &ch[1..n + 1], &ch[2..n + 2]);
        for i in 0..n {
            let a = hi(hi(l0[i], l1[i]), l2[i]);
            let b = med3(m0[i], m1[i], m2[i]);
            let c = lo(lo(h0[i], h1[i]), h2[i]);
            o[i] = med3(a, b, c);
        }
    }
}

/// Median of nine by the 19-exchange network of Paeth (Graphics Gems, 1990),
/// branch-free (min/max).
#[cfg(test)]
#[inline(always)]
fn median9(p: [f32; 9]) -> f32 {
    let [mut p0, mut p1, mut p2, mut p3, mut p4, mut p5, mut p6, mut p7, mut p8] = p;
    macro_rules! s {
        ($a:ident, $b:ident) => {{
            let lo = $a.min($b);
            $b = $a.max($b);
            $a = lo;
        }};
    }
    s!(p1, p2);
    s!(p4, p5);
    s!(p7, p8);
    s!(p0, p1);
    s!(p3, p4);
    s!(p6, p7);
    s!(p1, p2);
    s!(p4, p5);
    s!(p7, p8);
    s!(p0, p3);
    s!(p5, p8);
    s!(p4, p7);
    s!(p3, p6);
    s!(p1, p4);
    s!(p2, p5);
    s!(p4, p7);
    s!(p4, p2);
    s!(p6, p4);
    let _ = (p0, p1, p3, p5, p6, p7, p8);
    // The last exchange, of which only the lower value is needed.
    p4.min(p2)
}

/// The 3×3 median by the network per pixel (the reference of [`median3`]'s
/// proptest), borders copied.
#[cfg(test)]
fn median3_reference(src: &[f32], w: usize, h: usize, out: &mut Vec<f32>) {
    out.clear();
    out.extend_from_slice(src);
    if w < 3 || h < 3 || src.len() < w * h {
        return;
    }
    let n = w - 2;
    for v in 1..h - 1 {
        let (up, mid, dn) = (&src[(v - 1) * w..v * w], &src[v * w..(v + 1) * w], &src[(v + 1) * w..(v + 2) * w]);
        let o = &mut out[v * w + 1..v * w + 1 + n];
        let (u0, u1, u2) = (&up[..n], &up[1..n + 1], &up[2..n + 2]);
        let (m0, m1, m2) = (&mid[..n], &mid[1..n + 1], &mid[2..n + 2]);
        let (d0, d1, d2) = (&dn[..n], &dn[1..n + 1], &dn[2..n + 2]);
        for i in 0..n {
            o[i] = median9([u0[i], u1[i], u2[i], m0[i], m1[i], m2[i], d0[i], d1[i], d2[i]]);
        }
    }
}

/// 3×3 binomial smoothing, borders copied; shifted row slices (no bounds
/// checks), the same sum in the same order as [`smooth3_reference`].
fn smooth3(src: &[f32], w: usize, h: usize, out: &mut Vec<f32>) {
    if !copy_border(src, w, h, out) {
        return;
    }
    let n = w - 2;
    for v in 1..h - 1 {
        let (up, mid, dn) = (&src[(v - 1) * w..v * w], &src[v * w..(v + 1) * w], &src[(v + 1) * w..(v + 2) * w]);
        let o = &mut out[v * w + 1..v * w + 1 + n];
        let (u0, u1, u2) = (&up[..n], &up[1..n + 1], &up[2..n + 2]);
        let (m0, m1, m2) = (&mid[..n], &mid[1..n + 1], &mid[2..n + 2]);
        let (d0, d1, d2) = (&dn[..n], &dn[1..n + 1], &dn[2..n + 2]);
        for i in 0..n {
            let s = u0[i] + 2.0 * u1[i] + u2[i] + 2.0 * (m0[i] + 2.0 * m1[i] + m2[i]) + d0[i] + 2.0 * d1[i] + d2[i];
            o[i] = s / 16.0;
        }
    }
}

/// The plain smoothing (the reference of [`smooth3`]'s proptest).
#[cfg(test)]
fn smooth3_reference(src: &[f32], w: usize, h: usize, out: &mut Vec<f32>) {
    out.clear();
    out.extend_from_slice(src);
    for v in 1..h.saturating_sub(1) {
        for u in 1..w - 1 {
            let i = v * w + u;
            let s = src[i - w - 1]
                + 2.0 * src[i - w]
                + src[i - w + 1]
                + 2.0 * (src[i - 1] + 2.0 * src[i] + src[i + 1])
                + src[i + w - 1]
                + 2.0 * src[i + w]
                + src[i + w + 1];
            out[i] = s / 16.0;
        }
    }
}

/// Sobel magnitude `|gx| + |gy|`; border pixels 0.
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
        out[v * w] = 0.0;
        out[v * w + w - 1] = 0.0;
    }
    for v in 1..h - 1 {
        let (up, mid, dn) = (&src[(v - 1) * w..v * w], &src[v * w..(v + 1) * w], &src[(v + 1) * w..(v + 2) * w]);
        let o = &mut out[v * w..(v + 1) * w];
        for u in 1..w - 1 {
            let gx = (up[u + 1] + 2.0 * mid[u + 1] + dn[u + 1]) - (up[u - 1] + 2.0 * mid[u - 1] + dn[u - 1]);
            let gy = (dn[u - 1] + 2.0 * dn[u] + dn[u + 1]) - (up[u - 1] + 2.0 * up[u] + up[u + 1]);
            o[u] = gx.abs() + gy.abs();
        }
    }
}

/// Dilation of a binary row-major mask by a centred line of `len` pixels,
/// horizontal then vertical (the paper's two linear structuring elements).
/// Each pass is an OR of shifted copies (row slices horizontally, whole rows
/// vertically), so both loops are branch-free and vectorise; equal to the
/// per-pixel reference (proptest `dilation_matches_the_reference`).
pub fn dilate_lines(mask: &mut [u8], w: usize, h: usize, len: usize, tmp: &mut Vec<u8>) {
    let r = len / 2;
    tmp.clear();
    tmp.resize(w * h, 0);
    if w == 0 || h == 0 || mask.len() < w * h {
        return;
    }
    for (row, out) in mask.chunks_exact(w).zip(tmp.chunks_exact_mut(w)) {
        // out[u] = OR of row[u − r ..= u + r] (clipped): each shift d adds
        // row[u + d] to out[u] and row[u − d] to out[u].
        for (o, &m) in out.iter_mut().zip(row) {
            *o = u8::from(m != 0);
        }
        for d in 1..=r.min(w - 1) {
            for (o, &m) in out[..w - d].iter_mut().zip(&row[d..]) {
                *o |= u8::from(m != 0);
            }
            for (o, &m) in out[d..].iter_mut().zip(&row[..w - d]) {
                *o |= u8::from(m != 0);
            }
        }
    }
    for v in 0..h {
        let (a, b) = (v.saturating_sub(r), (v + r).min(h - 1));
        let out = &mut mask[v * w..(v + 1) * w];
        out.iter_mut().for_each(|x| *x = 0);
        for src in tmp[a * w..(b + 1) * w].chunks_exact(w) {
            for (o, &t) in out.iter_mut().zip(src) {
                *o |= t;
            }
        }
    }
}

/// Flood fill from the border over pixels equal to `value`, marking them 2
/// (4-connected). Scanline fill: a seed grows into its whole run along the
/// row, and each run seeds the runs of `value` it touches in the rows above
/// and below, so a pixel is tested a few times instead of being pushed by
/// each of its four neighbours (and no division per pixel). The filled set is
/// the 4-connected component of the border seeds, whatever the order:
/// equal to [`flood_from_border_reference`] (proptest).
fn flood_from_border(mask: &mut [u8], w: usize, h: usize, value: u8, stack: &mut Vec<usize>) {
    if w == 0 || h == 0 || mask.len() < w * h {
        return;
    }
    stack.clear();
    for u in 0..w {
        stack.push(u);
        stack.push((h - 1) * w + u);
    }
    for v in 0..h {
        stack.push(v * w);
        stack.push(v * w + w - 1);
    }
    while let Some(i) = stack.pop() {
        if mask.get(i) != Some(&value) {
            continue;
        }
        let (v, row0) = (i / w, i - i % w);
        let Some(row) = mask.get_mut(row0..row0 + w) else { continue };
        let u = i - row0;
        // The run through u.
        let mut a = u;
        while a > 0 && row[a - 1] == value {
            a -= 1;
        }
        let mut b = u;
        while b + 1 < w && row[b + 1] == value {
            b += 1;
        }
        row[a..=b].iter_mut().for_each(|m| *m = 2);
        // One seed per run of `value` in the neighbouring rows over [a, b].
        for nv in [v.wrapping_sub(1), v + 1] {
            if nv >= h {
                continue;
            }
            let base = nv * w;
            let Some(next) = mask.get(base + a..=base + b) else { continue };
            let mut inside = false;
            for (k, &m) in next.iter().enumerate() {
                let on = m == value;
                if on && !inside {
                    stack.push(base + a + k);
                }
                inside = on;
            }
        }
    }
}

/// The plain flood fill, pixel by pixel (the reference of [`flood_from_border`]'s proptest).
#[cfg(test)]
fn flood_from_border_reference(mask: &mut [u8], w: usize, h: usize, value: u8, stack: &mut Vec<usize>) {
    stack.clear();
    for u in 0..w {
        stack.push(u);
        stack.push((h - 1) * w + u);
    }
    for v in 0..h {
        stack.push(v * w);
        stack.push(v * w + w - 1);
    }
    while let Some(i) = stack.pop() {
        if mask.get(i) != Some(&value) {
            continue;
        }
        mask[i] = 2;
        let (u, v) = (i % w, i / w);
        if u > 0 {
            stack.push(i - 1);
        }
        if u + 1 < w {
            stack.push(i + 1);
        }
        if v > 0 {
            stack.push(i - w);
        }
        if v + 1 < h {
            stack.push(i + w);
        }
    }
}

/// Fills holes (background not reached from the border becomes foreground).
pub fn fill_holes(mask: &mut [u8], w: usize, h: usize, stack: &mut Vec<usize>) {
    flood_from_border(mask, w, h, 0, stack);
    for m in mask.iter_mut() {
        *m = u8::from(*m != 2);
    }
}

/// Removes the objects connected to the image border.
pub fn clear_border(mask: &mut [u8], w: usize, h: usize, stack: &mut Vec<usize>) {
    flood_from_border(mask, w, h, 1, stack);
    for m in mask.iter_mut() {
        *m = u8::from(*m == 1);
    }
}

/// The `q` quantile of non-negative finite values by a 1024-bin histogram
/// (plain comparisons for the maximum and truncation through i32: the same
/// values as `f32::max` and `as usize` on such inputs, in fewer instructions).
fn percentile(values: &[f32], q: f64) -> f32 {
    let max = values.iter().copied().fold(0.0f32, hi);
    if !(max > 0.0) {
        return 0.0;
    }
    const BINS: usize = 1024;
    let mut hist = [0usize; BINS];
    let scale = (BINS - 1) as f32 / max;
    for &x in values {
        if let Some(c) = hist.get_mut((x * scale) as i32 as usize) {
            *c += 1;
        }
    }
    let target = q * values.len() as f64;
    let mut acc = 0usize;
    for (i, &c) in hist.iter().enumerate() {
        acc += c;
        if acc as f64 >= target {
            return i as f32 / scale;
        }
    }
    max
}

fn bilinear(img: &[f32], w: usize, h: usize, x: f64, y: f64) -> Option<f32> {
    if !(x >= 0.0 && y >= 0.0 && x < (w - 1) as f64 && y < (h - 1) as f64) {
        return None;
    }
    // 0 ≤ x, y < side − 1 here: through i64 the truncation is one
    // instruction (the same value as `as usize`).
    let (u, v) = (x as i64 as usize, y as i64 as usize);
    let (fx, fy) = ((x - u as f64) as f32, (y - v as f64) as f32);
    let i = v * w + u;
    let (a, b, c, d) = (*img.get(i)?, *img.get(i + 1)?, *img.get(i + w)?, *img.get(i + w + 1)?);
    Some((a * (1.0 - fx) + b * fx) * (1.0 - fy) + (c * (1.0 - fx) + d * fx) * fy)
}

/// Fits, drops points beyond `trim` median Sampson distances, refits (twice).
fn trimmed_fit(
    points: &[[f64; 2]],
    trim: f64,
    kept: &mut Vec<[f64; 2]>,
    dist: &mut Vec<f64>,
) -> Option<(Ellipse, f64)> {
    let mut el = fit_ellipse(points)?;
    kept.clear();
    kept.extend_from_slice(points);
    for _ in 0..3 {
        dist.clear();
        dist.extend(kept.iter().map(|p| sampson_distance(&el, *p)));
        // The median by selection in a copy kept in the same buffer (no allocation).
        let n = dist.len();
        dist.extend_from_within(..n);
        let med = match dist.get_mut(n..) {
            Some(copy) if !copy.is_empty() => *copy.select_nth_unstable_by(n / 2, f64::total_cmp).1,
            _ => return None,
        };
        let limit = (trim * med).max(0.75);
        let before = kept.len();
        let mut i = 0;
        kept.retain(|_| {
            let keep = dist.get(i).is_some_and(|&d| d <= limit);
            i += 1;
            keep
        });
        if kept.len() < 8 {
            return None;
        }
        el = fit_ellipse(kept)?;
        if kept.len() == before {
            break;
        }
    }
    let rms = (kept.iter().map(|p| sampson_distance(&el, *p).powi(2)).sum::<f64>() / kept.len() as f64).sqrt();
    Some((el, rms))
}

/// Rays with a limit stop at this normalised radius of the limiting ellipse.
const LIMIT_RHO: f64 = 0.97;

/// Which way the intensity steps at an edge, going outwards.
#[derive(Clone, Copy, PartialEq)]
enum Step {
    /// Dark inside, bright outside (the heat-affected zone against the sheet).
    Brighter,
    /// Bright inside, dark outside (the imprint against the heat-affected zone).
    Darker,
}

/// Along rays from `centre` at radii `[r0, r1]·R(θ)` of `guide`, the sub-pixel
/// edge of the wanted step; `outermost` takes the outermost strong edge.
#[allow(clippy::too_many_arguments)]
fn ray_edges(
    img: &[f32],
    w: usize,
    h: usize,
    centre: [f64; 2],
    guide: &Ellipse,
    span: [f64; 2],
    rays: usize,
    step: Step,
    outermost: bool,
    limit: Option<&Ellipse>,
    profile: &mut Vec<f32>,
    deriv: &mut Vec<f32>,
    out: &mut Vec<[f64; 2]>,
) {
    out.clear();
    // The limit's frame once (its rotation's sine and cosine), then ρ² per sample.
    let lim = limit.map(|l| {
        let (ls, lc) = l.angle_deg.to_radians().sin_cos();
        (l.cx, l.cy, lc, ls, 1.0 / l.a, 1.0 / l.b)
    });
    let beyond = |x: f64, y: f64| {
        lim.is_some_and(|(lx, ly, lc, ls, ia, ib)| {
            let (du, dv) = (x - lx, y - ly);
            let (p, q) = ((lc * du + ls * dv) * ia, (-ls * du + lc * dv) * ib);
            p * p + q * q > LIMIT_RHO * LIMIT_RHO
        })
    };
    for k in 0..rays {
        let theta = k as f64 * std::f64::consts::TAU / rays as f64;
        let (s, c) = theta.sin_cos();
        let r = guide.radius_along(theta);
        let (ra, rb) = (span[0] * r, span[1] * r);
        let ds = 0.5;
        let n = ((rb - ra) / ds) as usize;
        profile.clear();
        for i in 0..=n {
            let t = ra + i as f64 * ds;
            let (x, y) = (centre[0] + t * c, centre[1] + t * s);
            if beyond(x, y) {
                break;
            }
            match bilinear(img, w, h, x, y) {
                Some(p) => profile.push(p),
                None => break,
            }
        }
        if profile.len() < 5 {
            continue;
        }
        // Derivative by the central difference over ±1 px (±2 samples),
        // once per sample into `deriv` (0 where a neighbour is missing).
        let sign = if step == Step::Brighter { 1.0 } else { -1.0 };
        deriv.clear();
        deriv.resize(profile.len(), 0.0);
        if let (Some(ahead), Some(behind), Some(dst)) =
            (profile.get(4..), profile.get(..profile.len() - 4), deriv.get_mut(2..profile.len() - 2))
        {
            for ((o, &a), &b) in dst.iter_mut().zip(ahead).zip(behind) {
                *o = sign * (a - b);
            }
        }
        let d = |i: usize| -> f32 { deriv.get(i).copied().unwrap_or(0.0) };
        let m = profile.len() - 2;
        let best = deriv.get(2..m).unwrap_or(&[]).iter().copied().fold(0.0f32, f32::max);
        if !(best > 2.0) {
            continue;
        }
        let pick = if outermost {
            (2..m).rev().find(|&i| {
                let di = d(i);
                di >= 0.6 * best && di >= d(i - 1) && di >= d(i + 1).max(0.0)
            })
        } else {
            (2..m).find(|&i| d(i) == best)
        };
        let Some(i) = pick else { continue };
        // Parabola through the three derivatives around the peak.
        let (y0, y1, y2) = (f64::from(d(i - 1)), f64::from(d(i)), f64::from(d(i + 1)));
        let den = y0 - 2.0 * y1 + y2;
        let off = if den.abs() > 1e-9 { (0.5 * (y0 - y2) / den).clamp(-1.0, 1.0) } else { 0.0 };
        let t = ra + (i as f64 + off) * ds;
        out.push([centre[0] + t * c, centre[1] + t * s]);
    }
}

/// The corners of the rectangle inscribed in `el` in which the inner contour
/// is searched, in the ellipse's own frame (half-width, half-height): the
/// paper's foci and latera recta `(√(a²−b²), b²/a)`, or the largest inscribed
/// rectangle `(a/√2, b/√2)`.
pub fn inscribed_rectangle(el: &Ellipse, method: NuggetMethod) -> [f64; 2] {
    match method {
        NuggetMethod::Paper => [el.focal_distance(), el.b * el.b / el.a],
        NuggetMethod::Robust => [el.a / std::f64::consts::SQRT_2, el.b / std::f64::consts::SQRT_2],
    }
}

/// Measures one nugget capture.
pub fn measure_nugget(img: &GrayImage, params: &NuggetParams, s: &mut NuggetScratch) -> Result<NuggetMeasurement> {
    params.validate()?;
    check_exposure(img)?;
    let k = img.height().div_ceil(params.work_height).max(1);
    let (w, h) = reduce(img, k, &mut s.acc, &mut s.work);
    s.w = w;
    s.h = h;
    if w < MIN_SIDE_PX / 2 || h < MIN_SIDE_PX / 2 {
        return Err(FeatureError::Image {
            width: img.width(),
            height: img.height(),
            problem: "too small after reduction".into(),
        });
    }
    if params.method == NuggetMethod::Robust {
        median3(&s.work, w, h, &mut s.cols, &mut s.smooth);
        std::mem::swap(&mut s.work, &mut s.smooth);
    }
    smooth3(&s.work, w, h, &mut s.smooth);
    // Segmentation on a coarser copy (at most SEG_HEIGHT rows); the contour
    // is then refined on the working image.
    let m = h.div_ceil(SEG_HEIGHT).max(1);
    let (cw, ch) = reduce_f32(&s.smooth, w, h, m, &mut s.coarse);
    if cw < 8 || ch < 8 {
        return Err(FeatureError::Image {
            width: img.width(),
            height: img.height(),
            problem: "too small after reduction".into(),
        });
    }
    sobel_l1(&s.coarse, cw, ch, &mut s.grad);
    let t = params.grad_fraction as f32 * percentile(&s.grad, 0.995);
    s.mask.resize(cw, ch);
    for (m, &g) in s.mask.data_mut().iter_mut().zip(&s.grad) {
        *m = u8::from(g > t);
    }
    dilate_lines(s.mask.data_mut(), cw, ch, params.dilate_len.div_ceil(m).max(3), &mut s.tmp);
    fill_holes(s.mask.data_mut(), cw, ch, &mut s.stack);
    clear_border(s.mask.data_mut(), cw, ch, &mut s.stack);
    label_components(&s.mask, &mut s.comps);
    let not_found = |why: String| FeatureError::not_found("spot-weld nugget", why);
    let (label, size) = s.comps.largest().ok_or_else(|| not_found("no closed contour inside the image".into()))?;
    if (size as f64) < MIN_NUGGET_SHARE * (cw * ch) as f64 {
        return Err(not_found(format!(
            "the largest closed contour covers {size} px, expected at least {:.0}",
            MIN_NUGGET_SHARE * (cw * ch) as f64
        )));
    }
    // Perimeter pixels.
    s.points.clear();
    let labels = s.comps.labels();
    let lab = |u: usize, v: usize| labels.get(v * cw + u).copied().unwrap_or(0);
    match params.method {
        NuggetMethod::Robust => {
            // The largest object's outermost pixels per row and per column.
            for v in 0..ch {
                let row = labels.get(v * cw..(v + 1) * cw).unwrap_or(&[]);
                if let (Some(a), Some(b)) =
                    (row.iter().position(|&l| l == label), row.iter().rposition(|&l| l == label))
                {
                    s.points.push([a as f64, v as f64]);
                    s.points.push([b as f64, v as f64]);
                }
            }
            // Per column, the first and last rows holding it: one pass over
            // the rows (contiguous, branch-free) instead of a strided search
            // per column.
            const NONE: u32 = u32::MAX;
            s.col_top.clear();
            s.col_top.resize(cw, NONE);
            s.col_bottom.clear();
            s.col_bottom.resize(cw, 0);
            for (v, row) in labels.chunks_exact(cw.max(1)).take(ch).enumerate() {
                let v = u32::try_from(v).unwrap_or(NONE);
                for ((t, b), &l) in s.col_top.iter_mut().zip(s.col_bottom.iter_mut()).zip(row) {
                    let hit = l == label;
                    *t = (*t).min(if hit { v } else { NONE });
                    *b = if hit { v } else { *b };
                }
            }
            for (u, (&a, &b)) in s.col_top.iter().zip(&s.col_bottom).enumerate() {
                if a != NONE {
                    s.points.push([u as f64, f64::from(a)]);
                    s.points.push([u as f64, f64::from(b)]);
                }
            }
        }
        NuggetMethod::Paper => {
            // Location-based selection: in each half row, the perimeter pixel
            // of any object nearest the image border.
            let per = |u: usize, v: usize| {
                lab(u, v) != 0
                    && (u == 0
                        || v == 0
                        || u + 1 == cw
                        || v + 1 == ch
                        || lab(u - 1, v) == 0
                        || lab(u + 1, v) == 0
                        || lab(u, v - 1) == 0
                        || lab(u, v + 1) == 0)
            };
            for v in 0..ch {
                if let Some(a) = (0..cw / 2).find(|&u| per(u, v)) {
                    s.points.push([a as f64, v as f64]);
                }
                if let Some(b) = (cw / 2..cw).rev().find(|&u| per(u, v)) {
                    s.points.push([b as f64, v as f64]);
                }
            }
        }
    }
    let to_fine = |x: f64| (x + 0.5) * m as f64 - 0.5;
    for p in &mut s.points {
        *p = [to_fine(p[0]), to_fine(p[1])];
    }
    let (mut outer, mut outer_rms) = match params.method {
        NuggetMethod::Robust => trimmed_fit(&s.points, params.trim, &mut s.kept, &mut s.dist),
        NuggetMethod::Paper => fit_ellipse(&s.points).map(|e| {
            let rms =
                (s.points.iter().map(|p| sampson_distance(&e, *p).powi(2)).sum::<f64>() / s.points.len() as f64).sqrt();
            (e, rms)
        }),
    }
    .ok_or_else(|| not_found("the contour points fit no ellipse".into()))?;
    let mut outer_points = s.points.len();
    if params.method == NuggetMethod::Robust {
        let mut pts = std::mem::take(&mut s.points);
        // A wide search first (the component may hold only part of the
        // zone), then a narrow one around its fit.
        for span in OUTER_SPANS {
            ray_edges(
                &s.smooth,
                w,
                h,
                [outer.cx, outer.cy],
                &outer,
                span,
                params.rays,
                Step::Brighter,
                false,
                None,
                &mut s.profile,
                &mut s.deriv,
                &mut pts,
            );
            if let Some((e, rms)) = trimmed_fit(&pts, params.trim, &mut s.kept, &mut s.dist) {
                outer = e;
                outer_rms = rms;
                outer_points = s.kept.len();
            }
        }
        s.points = pts;
    }
    let sane = |e: &Ellipse| {
        e.is_valid() && e.b > 4.0 && e.b / e.a > 0.3 && e.cx > 0.0 && e.cy > 0.0 && e.cx < w as f64 && e.cy < h as f64
    };
    if !sane(&outer) {
        return Err(not_found(format!(
            "the outer contour fits an implausible ellipse ({:.1} x {:.1} px at {:.1}, {:.1})",
            outer.a, outer.b, outer.cx, outer.cy
        )));
    }
    // Inner contour: rays in the rectangle's frame, from the outer centre.
    let rect = inscribed_rectangle(&outer, params.method);
    let rect_limit = |p: &[f64; 2]| {
        let [x, y] = outer.to_local(p[0], p[1]);
        x.abs() <= rect[0] && y.abs() <= rect[1]
    };
    let mut pts = std::mem::take(&mut s.points);
    ray_edges(
        &s.smooth,
        w,
        h,
        [outer.cx, outer.cy],
        &outer,
        [0.12, 0.97],
        params.rays,
        Step::Darker,
        true,
        Some(&outer),
        &mut s.profile,
        &mut s.deriv,
        &mut pts,
    );
    pts.retain(rect_limit);
    let first = match params.method {
        NuggetMethod::Robust => trimmed_fit(&pts, params.trim, &mut s.kept, &mut s.dist).map(|x| x.0),
        NuggetMethod::Paper => fit_ellipse(&pts),
    };
    let mut inner = first.ok_or_else(|| {
        not_found(format!(
            "the fusion zone's contour ({} edge points in the inscribed rectangle) fits no ellipse",
            pts.len()
        ))
    })?;
    if params.method == NuggetMethod::Robust {
        ray_edges(
            &s.smooth,
            w,
            h,
            [inner.cx, inner.cy],
            &inner,
            [0.7, 1.3],
            params.rays,
            Step::Darker,
            false,
            Some(&outer),
            &mut s.profile,
            &mut s.deriv,
            &mut pts,
        );
        if let Some((e, _)) = trimmed_fit(&pts, params.trim, &mut s.kept, &mut s.dist) {
            inner = e;
        }
    }
    s.points = pts;
    if !(inner.is_valid() && inner.b > 2.0) {
        return Err(not_found("the fusion zone's contour fits an implausible ellipse".into()));
    }
    let r = relief::relief(&s.smooth, w, h, &outer, &inner, params.relief_dn as f32, &mut s.relief);
    let e = (outer.cx - inner.cx).hypot(outer.cy - inner.cy);
    let features = [
        e / outer.a,
        outer.b / outer.a,
        inner.b / inner.a,
        inner.area() / outer.area(),
        outer_rms / outer.b,
        (r.trough_count as f64).ln_1p(),
        r.trough_area / inner.area(),
        r.largest_trough / inner.area(),
        r.largest_elongation,
        r.ridge_area / inner.area(),
        (r.spatter_count as f64).ln_1p(),
        r.spatter_area / outer.area(),
        r.sheet_distortion,
    ];
    let scale = |e: Ellipse| Ellipse {
        cx: (e.cx + 0.5) * k as f64 - 0.5,
        cy: (e.cy + 0.5) * k as f64 - 0.5,
        a: e.a * k as f64,
        b: e.b * k as f64,
        angle_deg: e.angle_deg,
    };
    if features.iter().any(|x| !x.is_finite()) {
        return Err(not_found("a feature of the nugget is not finite".into()));
    }
    let _ = FULL_SCALE;
    Ok(NuggetMeasurement { outer: scale(outer), inner: scale(inner), features, outer_points })
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn dilate_reference(mask: &[u8], w: usize, h: usize, len: usize) -> Vec<u8> {
        let r = len as isize / 2;
        let mut horiz = vec![0u8; w * h];
        for v in 0..h as isize {
            for u in 0..w as isize {
                horiz[(v * w as isize + u) as usize] = u8::from((-r..=r).any(|d| {
                    let x = u + d;
                    x >= 0 && x < w as isize && mask[(v * w as isize + x) as usize] != 0
                }));
            }
        }
        let mut out = vec![0u8; w * h];
        for v in 0..h as isize {
            for u in 0..w as isize {
                out[(v * w as isize + u) as usize] = u8::from((-r..=r).any(|d| {
                    let y = v + d;
                    y >= 0 && y < h as isize && horiz[(y * w as isize + u) as usize] != 0
                }));
            }
        }
        out
    }

    proptest! {
        #[test]
        fn dilation_matches_the_reference(bits in proptest::collection::vec(0u8..2, 12 * 9), len in 1usize..8) {
            let mut m = bits.clone();
            let mut tmp = Vec::new();
            dilate_lines(&mut m, 12, 9, len, &mut tmp);
            prop_assert_eq!(m, dilate_reference(&bits, 12, 9, len));
        }
    }

    proptest! {
        #[test]
        fn scanline_flood_matches_the_reference(
            (w, h, bits) in (1usize..14, 1usize..11).prop_flat_map(|(w, h)| {
                (Just(w), Just(h), proptest::collection::vec(0u8..2, w * h))
            }),
            value in 0u8..2,
        ) {
            let (mut a, mut b) = (bits.clone(), bits);
            let (mut s1, mut s2) = (Vec::new(), Vec::new());
            flood_from_border(&mut a, w, h, value, &mut s1);
            flood_from_border_reference(&mut b, w, h, value, &mut s2);
            prop_assert_eq!(a, b);
        }
    }

    #[test]
    fn holes_fill_and_border_objects_clear() {
        let (w, h) = (8, 6);
        #[rustfmt::skip]
        let mut m: Vec<u8> = vec![
            1,0,0,0,0,0,0,0,
            1,0,1,1,1,1,0,0,
            0,0,1,0,0,1,0,0,
            0,0,1,0,0,1,0,0,
            0,0,1,1,1,1,0,0,
            0,0,0,0,0,0,0,0,
        ];
        let mut stack = Vec::new();
        fill_holes(&mut m, w, h, &mut stack);
        assert_eq!(m.iter().filter(|&&x| x == 1).count(), 16 + 2);
        clear_border(&mut m, w, h, &mut stack);
        assert_eq!(m.iter().filter(|&&x| x == 1).count(), 16);
        assert_eq!(m[0], 0);
    }

    #[test]
    fn rectangles_follow_the_paper_and_the_largest_inscribed() {
        let e = Ellipse { cx: 0.0, cy: 0.0, a: 5.0, b: 4.0, angle_deg: 10.0 };
        let p = inscribed_rectangle(&e, NuggetMethod::Paper);
        assert!((p[0] - 3.0).abs() < 1e-12 && (p[1] - 3.2).abs() < 1e-12);
        let r = inscribed_rectangle(&e, NuggetMethod::Robust);
        // Its corner lies on the ellipse.
        assert!(((r[0] / 5.0).powi(2) + (r[1] / 4.0).powi(2) - 1.0).abs() < 1e-12);
    }

    #[test]
    fn bad_images_are_errors() -> std::result::Result<(), FeatureError> {
        let mut s = NuggetScratch::new();
        let p = NuggetParams::default();
        let black = GrayImage::zeros(200, 150)?;
        assert!(matches!(measure_nugget(&black, &p, &mut s), Err(FeatureError::Image { .. })));
        let white = GrayImage::new(200, 150, vec![u16::MAX; 200 * 150])?;
        let e = measure_nugget(&white, &p, &mut s);
        assert!(matches!(&e, Err(FeatureError::Image { problem, .. }) if problem.contains("saturated")));
        // A flat grey sheet with texture but no nugget.
        let sheet: Vec<u16> = (0..200 * 150).map(|i| 30000 + ((i * 7919) % 1000) as u16).collect();
        let e = measure_nugget(&GrayImage::new(200, 150, sheet)?, &p, &mut s);
        assert!(matches!(e, Err(FeatureError::NotFound { .. })), "{e:?}");
        assert!(measure_nugget(&GrayImage::zeros(20, 20)?, &p, &mut s).is_err());
        Ok(())
    }
}

#[cfg(test)]
mod median_tests {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        #[test]
        fn reduction_matches_the_reference(
            vals in proptest::collection::vec(any::<u16>(), 13 * 11),
            k in 1usize..5,
        ) {
            let Ok(img) = GrayImage::new(13, 11, vals) else { return Err(TestCaseError::fail("image")) };
            let (mut a, mut b, mut acc) = (Vec::new(), Vec::new(), Vec::new());
            let fast = reduce(&img, k, &mut acc, &mut a);
            let plain = reduce_reference(&img, k, &mut b);
            prop_assert_eq!(fast, plain);
            prop_assert_eq!(a, b);
        }

        #[test]
        fn float_reduction_matches_the_reference(
            vals in proptest::collection::vec(0.0f32..255.0, 13 * 11),
            m in 1usize..5,
        ) {
            let (mut a, mut b) = (Vec::new(), Vec::new());
            prop_assert_eq!(reduce_f32(&vals, 13, 11, m, &mut a), reduce_f32_reference(&vals, 13, 11, m, &mut b));
            for (x, y) in a.iter().zip(&b) {
                prop_assert!((x - y).abs() <= 1e-4 * y.abs().max(1.0), "{} vs {}", x, y);
            }
        }

        #[test]
        fn smoothing_matches_the_reference(
            vals in proptest::collection::vec(0.0f32..255.0, 9 * 6),
        ) {
            let (mut a, mut b) = (Vec::new(), Vec::new());
            smooth3(&vals, 9, 6, &mut a);
            smooth3_reference(&vals, 9, 6, &mut b);
            prop_assert_eq!(a, b);
        }

        #[test]
        fn median_matches_the_network(
            (w, h, vals) in (1usize..12, 1usize..9).prop_flat_map(|(w, h)| {
                // Few levels, so that windows hold ties.
                (Just(w), Just(h), proptest::collection::vec((0u8..6).prop_map(|x| f32::from(x) * 0.25), w * h))
            }),
        ) {
            let (mut a, mut b, mut cols) = (Vec::new(), Vec::new(), Vec::new());
            median3(&vals, w, h, &mut cols, &mut a);
            median3_reference(&vals, w, h, &mut b);
            prop_assert_eq!(a.iter().map(|x| x.to_bits()).collect::<Vec<_>>(), b.iter().map(|x| x.to_bits()).collect::<Vec<_>>());
        }

        #[test]
        fn median_matches_the_network_on_any_levels(vals in proptest::collection::vec(0.0f32..255.0, 17 * 6)) {
            let (mut a, mut b, mut cols) = (Vec::new(), Vec::new(), Vec::new());
            median3(&vals, 17, 6, &mut cols, &mut a);
            median3_reference(&vals, 17, 6, &mut b);
            prop_assert_eq!(a, b);
        }

        #[test]
        fn median_matches_sorting(vals in proptest::collection::vec(0.0f32..255.0, 7 * 5)) {
            let (mut out, mut cols) = (Vec::new(), Vec::new());
            median3(&vals, 7, 5, &mut cols, &mut out);
            for v in 1..4 {
                for u in 1..6 {
                    let mut n: Vec<f32> = (0..9).map(|k| vals[(v + k / 3 - 1) * 7 + u + k % 3 - 1]).collect();
                    n.sort_by(f32::total_cmp);
                    prop_assert_eq!(out[v * 7 + u], n[4]);
                }
            }
        }
    }
}
