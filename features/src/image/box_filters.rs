//! Float-image kernels of the spot-weld nugget chain ([`crate::nugget`]),
//! on row-major `f32` images in 8-bit DN: the integer box reduction of a
//! [`GrayImage`] and of a float image, the 3×3 median (Paeth's network,
//! column-sorted), the 3×3 binomial smoothing, the L1 Sobel magnitude, a
//! histogram quantile and bilinear sampling.
//!
//! Contract: every kernel writes into a caller-owned buffer that it resizes
//! (no allocation once warm); the 3×3 filters copy the outermost pixel ring
//! (Sobel zeroes it); each fast kernel equals its plain reference (proptests
//! below: exactly, or within 1e-4 relative for the float reduction). Written
//! here because no crate offers them over reusable buffers in the nugget
//! chain's frame budget (DEPENDENCIES.md).

use super::GrayImage;

/// Reduces by `k` (box average) into DN (0–255 floats): one pass over the
/// input, the block sums in integers (`acc`, reused; at k = 2 the two rows
/// of a block are read together, no accumulator), then one scale per
/// output pixel. Equal to [`reduce_reference`] (the sums are exact either way).
pub fn reduce(img: &GrayImage, k: usize, acc: &mut Vec<u32>, out: &mut Vec<f32>) -> (usize, usize) {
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
pub fn reduce_f32(src: &[f32], w: usize, h: usize, m: usize, out: &mut Vec<f32>) -> (usize, usize) {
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
pub fn copy_border(src: &[f32], w: usize, h: usize, out: &mut Vec<f32>) -> bool {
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
    if copy_border(src, w, h, out) {
        window3(src, w, h, out, median9);
    }
}

/// `out[v, u] = f(the 3×3 window at (v, u))` for every inner pixel, the
/// window in row order; shifted row slices, so no bounds checks in the loop
/// (`f` inlines). The caller has sized `out` and set its border.
#[inline(always)]
fn window3(src: &[f32], w: usize, h: usize, out: &mut [f32], f: impl Fn([f32; 9]) -> f32) {
    let n = w - 2;
    for v in 1..h - 1 {
        let (up, mid, dn) = (&src[(v - 1) * w..v * w], &src[v * w..(v + 1) * w], &src[(v + 1) * w..(v + 2) * w]);
        let o = &mut out[v * w + 1..v * w + 1 + n];
        let (u0, u1, u2) = (&up[..n], &up[1..n + 1], &up[2..n + 2]);
        let (m0, m1, m2) = (&mid[..n], &mid[1..n + 1], &mid[2..n + 2]);
        let (d0, d1, d2) = (&dn[..n], &dn[1..n + 1], &dn[2..n + 2]);
        for i in 0..n {
            o[i] = f([u0[i], u1[i], u2[i], m0[i], m1[i], m2[i], d0[i], d1[i], d2[i]]);
        }
    }
}

/// 3×3 binomial smoothing, borders copied; shifted row slices (no bounds
/// checks), the same sum in the same order as [`smooth3_reference`].
pub fn smooth3(src: &[f32], w: usize, h: usize, out: &mut Vec<f32>) {
    if copy_border(src, w, h, out) {
        window3(src, w, h, out, |[u0, u1, u2, m0, m1, m2, d0, d1, d2]| {
            (u0 + 2.0 * u1 + u2 + 2.0 * (m0 + 2.0 * m1 + m2) + d0 + 2.0 * d1 + d2) / 16.0
        });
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

/// Sobel magnitude `|gx| + |gy|`; border pixels 0 (the kernel lives in [`super::edges`]).
pub use super::edges::sobel_l1;

/// The `q` quantile of non-negative finite values by a 1024-bin histogram
/// (plain comparisons for the maximum and truncation through i32: the same
/// values as `f32::max` and `as usize` on such inputs, in fewer instructions).
pub fn percentile(values: &[f32], q: f64) -> f32 {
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

/// Bilinear sample at `(x, y)`; `None` outside `[0, w−1) × [0, h−1)`.
pub fn bilinear(img: &[f32], w: usize, h: usize, x: f64, y: f64) -> Option<f32> {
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

#[cfg(test)]
mod tests {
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
