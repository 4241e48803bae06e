//! Per-row grey-level steps of the robust chain: the dark mask against the
//! row's upper quartile, the sub-pixel half-level crossings of a row's grey
//! profile, the screening of the centre trace, block-mean decimation for
//! the coarse search, and the paper's separation degree J (Eq. 2).

use super::{
    BASE_PX, EDGE_MARGIN_PX, Groove, MIN_CONTRAST, QUARTILE_STEP, Roi, TRACE_OUTLIER_PX, TRACE_WIDTH_SWING,
    TRACE_WIDTH_WINDOW_ROWS, TRACE_WINDOW_ROWS,
};
use crate::Result;
use crate::image::{BinaryImage, Components, GrayImage};

/// Block means of `f`×`f` pixels (the right and bottom remainders dropped)
/// into `out`, reusing its buffer; `sums` is scratch.
pub(super) fn decimate(img: &GrayImage, f: usize, out: &mut Option<GrayImage>, sums: &mut Vec<u32>) -> Result<()> {
    let (cw, ch) = (img.width() / f.max(1), img.height() / f.max(1));
    let mut buf = match out.take() {
        Some(g) if g.width() == cw && g.height() == ch => g,
        Some(g) => {
            let mut d = g.into_data();
            d.clear();
            d.resize(cw * ch, 0);
            GrayImage::new(cw, ch, d)?
        }
        None => GrayImage::zeros(cw, ch)?,
    };
    let n = (f * f) as u32;
    for (cv, dst) in buf.data_mut().chunks_exact_mut(cw).enumerate() {
        sums.clear();
        sums.resize(cw, 0);
        for v in cv * f..(cv + 1) * f {
            let Some(row) = img.row(v) else { continue };
            for (s, blk) in sums.iter_mut().zip(row.chunks_exact(f)) {
                *s += blk.iter().map(|&x| u32::from(x)).sum::<u32>();
            }
        }
        for (d, &s) in dst.iter_mut().zip(sums.iter()) {
            *d = u16::try_from(s / n).unwrap_or(u16::MAX);
        }
    }
    *out = Some(buf);
    Ok(())
}

/// Rows whose centre is farther than [`TRACE_OUTLIER_PX`] from the running
/// median of the trace (±[`TRACE_WINDOW_ROWS`]), or whose width is as far
/// from the running median of the widths (±[`TRACE_WIDTH_WINDOW_ROWS`], a
/// symmetric window, shorter near the ends of the trace), lose their centre:
/// a scratch or spatter touching the groove moves the crossings there; so do
/// rows whose width is more than [`TRACE_WIDTH_SWING`] of the trace's median
/// width off it (a stain merged with the groove over many rows). A
/// spatter streak along one edge narrows the groove over tens of rows; the
/// gap between the plates opens and closes over hundreds, which the running
/// median follows (a median of the whole trace would drop most rows of a
/// groove whose width swings).
pub(super) fn drop_trace_outliers(out: &mut Groove, roi: Roi, window: &mut Vec<f64>, keep: &mut Vec<bool>) {
    let (first, end) = (roi.v0, roi.v0 + roi.h);
    // Widths first: a sorted window slides down the rows, `keep` holds each
    // row's verdict. The window is symmetric about its row (rows v ± k, k up
    // to the half-window), so a width that changes linearly has its own
    // value as the median even at the ends of the trace.
    window.clear();
    window.extend((first..end).filter_map(|r| out.width_at(r)));
    let m = window.len() / 2;
    let median_width = (!window.is_empty()).then(|| *window.select_nth_unstable_by(m, f64::total_cmp).1);
    let swing = median_width.map_or(f64::INFINITY, |m| TRACE_WIDTH_SWING * m);
    keep.clear();
    window.clear();
    let (mut lo, mut hi) = (first, first);
    for v in first..end {
        let k = TRACE_WIDTH_WINDOW_ROWS.min(v - first).min(end - 1 - v);
        while hi <= v + k {
            if let Some(x) = out.width_at(hi) {
                let at = window.partition_point(|y| y.total_cmp(&x).is_lt());
                window.insert(at, x);
            }
            hi += 1;
        }
        while lo < v - k {
            if let Some(x) = out.width_at(lo) {
                let at = window.partition_point(|y| y.total_cmp(&x).is_lt());
                if at < window.len() {
                    window.remove(at);
                }
            }
            lo += 1;
        }
        let ok_width = match (out.width_at(v), window.get(window.len() / 2), median_width) {
            (Some(wd), Some(&m), Some(g)) => (wd - m).abs() <= TRACE_OUTLIER_PX && (wd - g).abs() <= swing,
            _ => true,
        };
        keep.push(ok_width);
    }
    for (v, k) in (first..end).zip(keep.iter_mut()) {
        let Some(c) = out.centre_at(v) else {
            *k = false;
            continue;
        };
        window.clear();
        let lo = v.saturating_sub(TRACE_WINDOW_ROWS).max(first);
        let hi = (v + TRACE_WINDOW_ROWS).min(end - 1);
        window.extend((lo..=hi).filter_map(|r| out.centre_at(r)));
        let m = window.len() / 2;
        let med = if window.is_empty() { c } else { *window.select_nth_unstable_by(m, f64::total_cmp).1 };
        *k &= (c - med).abs() <= TRACE_OUTLIER_PX;
    }
    for (v, &k) in (first..end).zip(keep.iter()) {
        if !k {
            if let Some(c) = out.centres.get_mut(v) {
                *c = None;
            }
            if let Some(w) = out.widths_px.get_mut(v) {
                *w = None;
            }
        }
    }
}

/// Dark pixels: below `fraction` of the row's upper quartile.
pub(super) fn dark_mask(img: &GrayImage, fraction: f64, hist: &mut Vec<u32>, out: &mut BinaryImage) {
    let (w, h) = (img.width(), img.height());
    out.resize(w, h);
    hist.clear();
    hist.resize(256, 0);
    let data = out.data_mut();
    for v in 0..h {
        let Some(row) = img.row(v) else { continue };
        hist.iter_mut().for_each(|c| *c = 0);
        // Every 4th pixel is plenty for a quartile.
        let mut total = 0u32;
        for &x in row.iter().step_by(QUARTILE_STEP) {
            if let Some(c) = hist.get_mut(usize::from(x >> 8)) {
                *c += 1;
            }
            total += 1;
        }
        let target = (w.div_ceil(QUARTILE_STEP) * 3 / 4) as u32;
        // The smallest bin whose cumulative count exceeds `target` (255 if
        // none), found from the bright end: the base metal is bright, so
        // only the top few bins are visited. Below bin i the cumulative
        // count is `total - above - hist[i]`.
        let q = quantile_bin(hist, total, target);
        let thr = ((q as f64 + 0.5) * 256.0 * fraction) as u32;
        if let Some(dst) = data.get_mut(v * w..(v + 1) * w) {
            for (d, &x) in dst.iter_mut().zip(row) {
                *d = u8::from(u32::from(x) < thr);
            }
        }
    }
}

/// The smallest bin of `hist` (`total` counts) whose cumulative count
/// exceeds `target`, 255 if none; searched from the bright end: the base
/// metal is bright, so only the top few bins are visited. Below bin i the
/// cumulative count is `total - above - hist[i]`.
pub(super) fn quantile_bin(hist: &[u32], total: u32, target: u32) -> usize {
    if total <= target {
        return 255;
    }
    let mut above = 0u32;
    for (i, &c) in hist.iter().enumerate().rev() {
        if total.saturating_sub(above).saturating_sub(c) <= target {
            return i;
        }
        above = above.saturating_add(c);
    }
    255
}

/// Sub-pixel half-level crossings around the span `lo..=hi` of a row:
/// `(centre, width)` in ROI columns, or `None` without contrast.
pub(super) fn subpixel_crossings(row: &[u16], lo: usize, hi: usize) -> Option<(f64, f64)> {
    let w = row.len();
    let at = |u: usize| row.get(u).map(|&x| f64::from(x) / 65535.0);
    let a = lo.saturating_sub(EDGE_MARGIN_PX);
    let b = (hi + EDGE_MARGIN_PX).min(w - 1);
    let side_mean = |from: usize, to: usize| {
        let (s, n) = (from..to).filter_map(at).fold((0.0, 0usize), |(s, n), x| (s + x, n + 1));
        (n > 0).then(|| s / n as f64)
    };
    let left = side_mean(a.saturating_sub(BASE_PX), a);
    let right = side_mean(b + 1, (b + 1 + BASE_PX).min(w));
    let (bl, br) = match (left, right) {
        (Some(l), Some(r)) => (l, r),
        (Some(l), None) => (l, l),
        (None, Some(r)) => (r, r),
        (None, None) => return None,
    };
    // Floor: the darkest 3-pixel mean inside the span. The integer sums
    // find the darkest positions (no division per pixel); the mean is then
    // taken in floating point there, as it always was, so the floor is the
    // same to the bit.
    if hi >= w {
        return None;
    }
    let sum3 = |u: usize| {
        let q = |k: usize| u32::from(row.get(k).copied().unwrap_or(0));
        q(u.saturating_sub(1)) + q(u) + q((u + 1).min(w - 1))
    };
    // One pass: a position is evaluated in floating point when its sum is
    // within 2 of the least so far; every position within 2 of the final
    // least is among them, and the others evaluated are larger.
    let (mut least, mut floor) = (u32::MAX, f64::INFINITY);
    for u in lo..=hi {
        let s3 = sum3(u);
        if s3 <= least.saturating_add(2) {
            least = least.min(s3);
            let m = (at(u.saturating_sub(1))? + at(u)? + at((u + 1).min(w - 1))?) / 3.0;
            floor = floor.min(m);
        }
    }
    if !(bl - floor >= MIN_CONTRAST && br - floor >= MIN_CONTRAST) {
        return None;
    }
    let (hl, hr) = ((bl + floor) / 2.0, (br + floor) / 2.0);
    let mut xl = None;
    for u in a + 1..=b {
        let (p, q) = (at(u - 1)?, at(u)?);
        if p >= hl && q < hl {
            xl = Some((u - 1) as f64 + (p - hl) / (p - q));
            break;
        }
    }
    let mut xr = None;
    for u in (a..b).rev() {
        let (p, q) = (at(u)?, at(u + 1)?);
        if q >= hr && p < hr {
            xr = Some(u as f64 + (hr - p) / (q - p));
            break;
        }
    }
    let (xl, xr) = (xl?, xr?);
    (xr > xl).then_some((0.5 * (xl + xr), xr - xl))
}

/// Separation degree J = |μ₁ − μ₂| / √(σ₁² + σ₂²) of the base metal (every
/// pixel of the ROI outside the groove region) and the groove region.
pub(super) fn separation(img: &GrayImage, comps: &Components, label: u32) -> f64 {
    // Integer sums of 8-bit values: exact, and vectorisable. Within a chunk
    // of 4096 pixels the sums fit u32 (4096 · 255² < 2³²), four lanes wide.
    let (mut s, mut ss, mut n) = ([0u64; 2], [0u64; 2], [0u64; 2]);
    for (px, lb) in img.data().chunks(4096).zip(comps.labels().chunks(4096)) {
        let (mut s1, mut ss1, mut n1) = (0u32, 0u32, 0u32);
        let (mut s0, mut ss0) = (0u32, 0u32);
        for (&x, &l) in px.iter().zip(lb) {
            let x = u32::from(x >> 8);
            let g = u32::from(l == label);
            let xg = x * g;
            s1 += xg;
            ss1 += xg * x;
            n1 += g;
            s0 += x;
            ss0 += x * x;
        }
        s[1] += u64::from(s1);
        ss[1] += u64::from(ss1);
        n[1] += u64::from(n1);
        s[0] += u64::from(s0 - s1);
        ss[0] += u64::from(ss0 - ss1);
        n[0] += px.len() as u64 - u64::from(n1);
    }
    let stats = |k: usize| {
        let nn = n[k].max(1) as f64;
        let m = s[k] as f64 / nn;
        (m, (ss[k] as f64 / nn - m * m).max(0.0))
    };
    let ((m1, v1), (m2, v2)) = (stats(0), stats(1));
    let den = (v1 + v2).sqrt();
    if den > 0.0 { (m1 - m2).abs() / den } else { f64::INFINITY }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The plain upward scan [`quantile_bin`] replaces.
    fn quantile_bin_reference(hist: &[u32], target: u32) -> usize {
        let mut acc = 0u32;
        for (i, &c) in hist.iter().enumerate() {
            acc += c;
            if acc > target {
                return i;
            }
        }
        255
    }

    proptest::proptest! {
        #[test]
        fn quantile_bin_matches_reference(
            hist in proptest::collection::vec(proptest::prop_oneof![proptest::prelude::Just(0u32), 0u32..20], 256),
            frac in 0.0f64..1.2,
        ) {
            let total: u32 = hist.iter().sum();
            let target = (f64::from(total) * frac) as u32;
            proptest::prop_assert_eq!(quantile_bin(&hist, total, target), quantile_bin_reference(&hist, target));
        }
    }

    proptest::proptest! {
        #[test]
        fn decimate_matches_block_means(w in 1usize..40, h in 1usize..40, f in 1usize..6, seed in 0u64..1000) {
            let px: Vec<u16> = (0..w * h).map(|i| ((i as u64 * 2654435761 + seed * 40503) % 65536) as u16).collect();
            let img = GrayImage::new(w, h, px).map_err(|e| proptest::test_runner::TestCaseError::fail(e.to_string()))?;
            let (cw, ch) = (w / f, h / f);
            let mut out = None;
            let mut sums = Vec::new();
            let r = decimate(&img, f, &mut out, &mut sums);
            if cw == 0 || ch == 0 {
                proptest::prop_assert!(r.is_err());
            } else {
                proptest::prop_assert!(r.is_ok());
                let d = out.ok_or_else(|| proptest::test_runner::TestCaseError::fail("no output"))?;
                for cv in 0..ch {
                    for cu in 0..cw {
                        let mut s = 0u32;
                        for v in cv * f..cv * f + f {
                            for u in cu * f..cu * f + f {
                                s += u32::from(img.get(u, v).unwrap_or(0));
                            }
                        }
                        proptest::prop_assert_eq!(d.get(cu, cv), Some((s / (f * f) as u32) as u16));
                    }
                }
            }
        }
    }

    /// A groove trace of `h` rows: straight centre at 800.25, width
    /// `width(v)`, every row found.
    fn trace(h: usize, width: impl Fn(usize) -> f64) -> Groove {
        Groove {
            centres: (0..h).map(|_| Some(800.25)).collect(),
            widths_px: (0..h).map(|v| Some(width(v))).collect(),
            ..Groove::default()
        }
    }

    // A gap that opens and closes along the seam (±9.5 px over 600 rows, as
    // the reported bright plate): every row is kept. Against the median width
    // of the whole trace, 80 % of the rows were dropped, every one within 150
    // rows above the middle row.
    #[test]
    fn a_groove_whose_width_swings_keeps_every_row() {
        let h = 1200;
        let mut g = trace(h, |v| 56.5 + 9.5 * (std::f64::consts::TAU * v as f64 / 600.0).cos());
        let roi = Roi { u0: 0, v0: 0, w: 1600, h };
        drop_trace_outliers(&mut g, roi, &mut Vec::new(), &mut Vec::new());
        let kept = g.centres.iter().flatten().count();
        assert_eq!(kept, h, "{} rows dropped", h - kept);
    }

    // A spatter streak along one edge for 40 rows: the groove is 4 px
    // narrower there and its centre 2 px off; those rows lose their centre,
    // the others keep theirs, on a constant and on a swinging width.
    #[test]
    fn a_streak_along_one_edge_is_dropped() {
        let h = 600;
        for swing in [0.0, 6.0] {
            let base = move |v: usize| 30.0 + swing * (std::f64::consts::TAU * v as f64 / 500.0).sin();
            let streak = 300..340;
            let mut g = trace(h, |v| base(v) - if streak.contains(&v) { 4.0 } else { 0.0 });
            for v in streak.clone() {
                g.centres[v] = Some(802.25);
            }
            let roi = Roi { u0: 0, v0: 0, w: 1600, h };
            drop_trace_outliers(&mut g, roi, &mut Vec::new(), &mut Vec::new());
            for v in 0..h {
                assert_eq!(g.centre_at(v).is_none(), streak.contains(&v), "swing {swing}: row {v}");
                assert_eq!(g.width_at(v).is_none(), streak.contains(&v), "swing {swing}: row {v}");
            }
        }
    }

    /// The running median of the widths by sorting every window afresh.
    fn sliding_reference(widths: &[Option<f64>], half: usize) -> Vec<Option<f64>> {
        (0..widths.len())
            .map(|v| {
                let k = half.min(v).min(widths.len() - 1 - v);
                let (lo, hi) = (v - k, v + k);
                let mut w: Vec<f64> = widths[lo..=hi].iter().flatten().copied().collect();
                w.sort_by(f64::total_cmp);
                w.get(w.len() / 2).copied()
            })
            .collect()
    }

    proptest::proptest! {
        // The sliding window drops exactly the rows the plain running median
        // (sorted per row) drops.
        #[test]
        fn sliding_width_screen_matches_reference(
            widths in proptest::collection::vec(proptest::prop_oneof![9 => proptest::option::weighted(0.9, 20.0f64..26.0), 1 => proptest::option::of(30.0f64..60.0)], 1..400),
        ) {
            let h = widths.len();
            let mut g = Groove {
                centres: widths.iter().map(|w| w.map(|_| 500.0)).collect(),
                widths_px: widths.clone(),
                ..Groove::default()
            };
            let med = sliding_reference(&widths, TRACE_WIDTH_WINDOW_ROWS);
            let mut all: Vec<f64> = widths.iter().flatten().copied().collect();
            all.sort_by(f64::total_cmp);
            let global = all.get(all.len() / 2).copied();
            drop_trace_outliers(&mut g, Roi { u0: 0, v0: 0, w: 1000, h }, &mut Vec::new(), &mut Vec::new());
            for v in 0..h {
                let keep = match (widths[v], med[v], global) {
                    (Some(w), Some(m), Some(g)) => (w - m).abs() <= TRACE_OUTLIER_PX && (w - g).abs() <= TRACE_WIDTH_SWING * g,
                    _ => false,
                };
                proptest::prop_assert_eq!(g.width_at(v).is_some(), keep, "row {}", v);
            }
        }
    }
}
