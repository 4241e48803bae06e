//! The per-set passes of the method on 8-bit frames, fused and split in row
//! bands (papers/multipass-fusion-zeng.txt §4–6): the directional pass makes
//! each row of K = |Eq2(L1) − Eq2(L2)| from the raw frames into a ring of
//! three rows, takes its Sobel row and ranks it ([`DlsBand`]); the
//! structured pass makes the rows `r − D`, `r`, `r + D` of Eq1(L3) and keeps
//! each column's strongest ridge ([`RidgeBand`], the rows of Eq1 made once
//! each into a ring of `2D + 1` rows). No full-size intermediate image is
//! written. Each core adds blocks of rows (taken in increasing order) to its
//! own band ([`DlsBand::add_rows`], [`RidgeBand::add_rows`]); the cores'
//! counts add up and their ridges combine (an equal ridge keeps the upper
//! row, as the sequential scan does).
//!
//! Contract: on frames that are 8-bit captures (the simulator's and the
//! paper's), the column counts are exactly those of the 16-bit pipeline
//! (every value is 257 times smaller, so the ranking and its ties are the
//! same) and saturation is counted at [`super::SATURATED_U8`]. Proptests
//! check the banded passes against the plain references (Eq. 1–2
//! reference, [`super::directional::sobel_reference`],
//! [`crate::signal::rank::top_n_reference`], and
//! [`super::structured::Structured::thin_ridge`]).
//!
//! The row kernels are also compiled for AVX2 by the `multiversion` crate and
//! picked at run time (CPUs without AVX2 run the SSE2 build of the same
//! code): integer arithmetic only, so both builds give the same values.

use std::ops::Range;

use super::directional::sobel_rows_u8;
use crate::signal::rank::TopNSmall;

/// An 8-bit frame: `width × height` row-major pixels.
#[derive(Debug, Clone, Copy)]
pub struct Frame8<'a> {
    /// Width in pixels.
    pub width: usize,
    /// Height in pixels.
    pub height: usize,
    /// Row-major pixels (`width × height` expected).
    pub data: &'a [u8],
}

/// One frame set of 8-bit frames: the last three of each light, oldest first.
#[derive(Debug, Clone, Copy)]
pub struct FrameSet8<'a> {
    /// Left directional light, t−2, t−1, t.
    pub l1: [Frame8<'a>; 3],
    /// Right directional light.
    pub l2: [Frame8<'a>; 3],
    /// Laser.
    pub l3: [Frame8<'a>; 3],
}

fn row_of(f: &[u8], w: usize, r: usize) -> &[u8] {
    f.get(r * w..(r + 1) * w).unwrap_or(&[])
}

/// One row of K = |Eq2(L1) − Eq2(L2)| from the rows of the three frames of
/// each light; returns the saturated pixels (≥ `level`) of Eq2(L1), Eq2(L2).
#[multiversion::multiversion(targets("x86_64+avx2"))]
pub fn difference_row(l1: [&[u8]; 3], l2: [&[u8]; 3], out: &mut [u8], level: u8) -> [usize; 2] {
    let ([a, b, c], [d, e, f]) = (l1, l2);
    let n = [a.len(), b.len(), c.len(), d.len(), e.len(), f.len(), out.len()].into_iter().min().unwrap_or(0);
    let (a, b, c, d, e, f) = (&a[..n], &b[..n], &c[..n], &d[..n], &e[..n], &f[..n]);
    let out = &mut out[..n];
    let (mut s1, mut s2) = (0usize, 0usize);
    // Blocks of 32 of fixed length (arrays: no bounds check) keep the counts
    // in 8-bit lanes, 16 pixels per SSE2 instruction; the tail pixel by pixel.
    let mut o_blocks = out.chunks_exact_mut(BLOCK);
    let mut blocks = a
        .chunks_exact(BLOCK)
        .zip(b.chunks_exact(BLOCK))
        .zip(c.chunks_exact(BLOCK))
        .zip(d.chunks_exact(BLOCK))
        .zip(e.chunks_exact(BLOCK))
        .zip(f.chunks_exact(BLOCK));
    for (o, (((((a, b), c), d), e), f)) in o_blocks.by_ref().zip(blocks.by_ref()) {
        let arr = |s: &[u8]| -> Option<[u8; BLOCK]> { s.try_into().ok() };
        let (Some(a), Some(b), Some(c), Some(d), Some(e), Some(f)) = (arr(a), arr(b), arr(c), arr(d), arr(e), arr(f))
        else {
            continue;
        };
        let Ok(o) = <&mut [u8; BLOCK]>::try_from(o) else {
            continue;
        };
        let (mut t1, mut t2) = (0u8, 0u8);
        for j in 0..BLOCK {
            let x = b[j].min(a[j].max(c[j]));
            let y = e[j].min(d[j].max(f[j]));
            o[j] = x.abs_diff(y);
            t1 += u8::from(x >= level);
            t2 += u8::from(y >= level);
        }
        s1 += usize::from(t1);
        s2 += usize::from(t2);
    }
    let tail = n - n % BLOCK;
    for (i, o) in o_blocks.into_remainder().iter_mut().enumerate() {
        let k = tail + i;
        let px = |s: &[u8]| s.get(k).copied().unwrap_or(0);
        let x = px(b).min(px(a).max(px(c)));
        let y = px(e).min(px(d).max(px(f)));
        *o = x.abs_diff(y);
        s1 += usize::from(x >= level);
        s2 += usize::from(y >= level);
    }
    [s1, s2]
}

/// Tallest frame of the ridge pass (its rows are kept in 16 bits).
pub const MAX_HEIGHT: usize = u16::MAX as usize;

/// Pixels per block of the row kernels (their counts fit 8 bits).
const BLOCK: usize = 32;

/// One band of rows of the directional pass: its column counts and saturation.
#[derive(Debug, Clone)]
pub struct DlsBand {
    ring: Vec<u8>,
    grad: Vec<u16>,
    topn: TopNSmall,
    /// Column counts of the band's gradient rows.
    pub counts: Vec<u32>,
    /// Saturated pixels of Eq2(L1) and Eq2(L2) in the band's rows.
    pub saturated: [usize; 2],
}

/// The frame pair [`DlsBand`] reads: the three 8-bit planes of L1 and of L2,
/// the frame size, N of the ranking and the saturation level.
#[derive(Debug, Clone, Copy)]
pub struct DlsFrame<'a> {
    /// L1's planes (`w × h` each).
    pub l1: [&'a [u8]; 3],
    /// L2's planes (`w × h` each).
    pub l2: [&'a [u8]; 3],
    /// Frame width, pixels.
    pub w: usize,
    /// Frame height, pixels.
    pub h: usize,
    /// Sobel points ranked per row (N).
    pub top_n: usize,
    /// Saturation level of Eq2.
    pub level: u8,
}

impl DlsBand {
    /// Scratch for frames `width` wide.
    pub fn new(width: usize) -> Self {
        Self {
            ring: vec![0; 3 * width],
            grad: vec![0; width],
            topn: TopNSmall::default(),
            counts: vec![0; width],
            saturated: [0; 2],
        }
    }

    /// Counts the `top_n` largest Sobel points of each gradient row whose
    /// centre lies in `own` (rows 1 ≤ r < h − 1) and the saturation of
    /// Eq2(L1), Eq2(L2) in the rows of `own`. Frames shorter than `w × h`
    /// give no counts.
    pub fn run(&mut self, f: &DlsFrame<'_>, own: Range<usize>) {
        self.reset(f.w);
        self.add_rows(f, own);
    }

    /// Clears the counts and the saturation (before the first [`Self::add_rows`]).
    pub fn reset(&mut self, w: usize) {
        self.counts.clear();
        self.counts.resize(w, 0);
        self.saturated = [0; 2];
        self.topn.reset();
    }

    /// [`Self::run`] without clearing: adds the rows of `own` to the counts
    /// and saturation of the rows added before (a core's blocks of rows).
    pub fn add_rows(&mut self, f: &DlsFrame<'_>, own: Range<usize>) {
        let DlsFrame { l1, l2, w, h, top_n, level } = *f;
        let (c0, c1) = (own.start.max(1), own.end.min(h.saturating_sub(1)));
        let n = w * h;
        if w < 3 || self.counts.len() != w || l1.iter().chain(&l2).any(|f| f.len() < n) {
            return;
        }
        self.ring.resize(3 * w, 0);
        self.grad.resize(w, 0);
        if c0 >= c1 {
            // No gradient row: only the saturation of the band's rows.
            for r in own.start..own.end.min(h) {
                self.k_row(l1, l2, w, r, &own, level);
            }
            return;
        }
        // Rows c0 − 1 ..= c1 are made once each: every row of `own` is counted once.
        for r in c0 - 1..=c0 {
            self.k_row(l1, l2, w, r, &own, level);
        }
        for r in c0..c1 {
            self.k_row(l1, l2, w, r + 1, &own, level);
            let slot = |k: usize| k % 3 * w..(k % 3 + 1) * w;
            let ring = &self.ring;
            sobel_rows_u8(&ring[slot(r + 2)], &ring[slot(r)], &ring[slot(r + 1)], &mut self.grad);
            self.topn.accumulate(&self.grad[1..w - 1], top_n, &mut self.counts[1..w - 1]);
        }
    }

    fn k_row(&mut self, l1: [&[u8]; 3], l2: [&[u8]; 3], w: usize, r: usize, own: &Range<usize>, level: u8) {
        let Some(out) = self.ring.get_mut(r % 3 * w..(r % 3 + 1) * w) else {
            return;
        };
        let s = difference_row(l1.map(|f| row_of(f, w, r)), l2.map(|f| row_of(f, w, r)), out, level);
        if own.contains(&r) {
            self.saturated[0] += s[0];
            self.saturated[1] += s[1];
        }
    }
}

/// Eq. 1 (k = 3) of one row: `out = min(a, b, c)`; returns its maximum and saturated pixels.
#[multiversion::multiversion(targets("x86_64+avx2"))]
pub fn minimum_row(l3: [&[u8]; 3], out: &mut [u8], level: u8) -> (u8, usize) {
    let [a, b, c] = l3;
    let n = [a.len(), b.len(), c.len(), out.len()].into_iter().min().unwrap_or(0);
    let (a, b, c, out) = (&a[..n], &b[..n], &c[..n], &mut out[..n]);
    let (mut peak, mut count) = (0u8, 0usize);
    // As in [`difference_row`]: fixed blocks vectorise, the tail pixel by pixel.
    let mut o_blocks = out.chunks_exact_mut(BLOCK);
    let mut blocks = a.chunks_exact(BLOCK).zip(b.chunks_exact(BLOCK)).zip(c.chunks_exact(BLOCK));
    for (o, ((a, b), c)) in o_blocks.by_ref().zip(blocks.by_ref()) {
        let arr = |s: &[u8]| -> Option<[u8; BLOCK]> { s.try_into().ok() };
        let (Some(a), Some(b), Some(c)) = (arr(a), arr(b), arr(c)) else {
            continue;
        };
        let Ok(o) = <&mut [u8; BLOCK]>::try_from(o) else {
            continue;
        };
        let (mut t, mut p) = (0u8, 0u8);
        for j in 0..BLOCK {
            let m = a[j].min(b[j]).min(c[j]);
            o[j] = m;
            p = p.max(m);
            t += u8::from(m >= level);
        }
        peak = peak.max(p);
        count += usize::from(t);
    }
    let tail = n - n % BLOCK;
    for (i, o) in o_blocks.into_remainder().iter_mut().enumerate() {
        let px = |s: &[u8]| s.get(tail + i).copied().unwrap_or(0);
        let m = px(a).min(px(b)).min(px(c));
        *o = m;
        peak = peak.max(m);
        count += usize::from(m >= level);
    }
    (peak, count)
}

/// One band of rows of the structured pass: each column's strongest ridge
/// `2p(r) − p(r−D) − p(r+D)` of Eq1(L3) (0 and row 0 where none is positive),
/// the band's maximum and saturation. The rows of Eq1 are made once each into
/// a ring of `2D + 1` rows.
#[derive(Debug, Clone)]
pub struct RidgeBand {
    ring: Vec<u8>,
    /// Strongest ridge per column.
    pub best: Vec<i16>,
    /// Its row (16 bits: eight columns per SSE2 instruction).
    pub best_row: Vec<u16>,
    /// Maximum of Eq1(L3) over the band's rows.
    pub peak: u8,
    /// Saturated pixels of Eq1(L3) in the band's rows.
    pub saturated: usize,
}

impl RidgeBand {
    /// Scratch for frames `width` wide.
    pub fn new(width: usize) -> Self {
        Self {
            ring: vec![0; (2 * super::structured::RIDGE_OFFSET + 1) * width],
            best: vec![0; width],
            best_row: vec![0; width],
            peak: 0,
            saturated: 0,
        }
    }

    /// Runs over the rows of `own` with the ridge offset `d`.
    pub fn run(&mut self, l3: [&[u8]; 3], w: usize, h: usize, own: Range<usize>, d: usize, level: u8) {
        self.reset(w);
        self.add_rows(l3, w, h, own, d, level);
    }

    /// Clears the ridges, the maximum and the saturation.
    pub fn reset(&mut self, w: usize) {
        self.best.clear();
        self.best.resize(w, 0);
        self.best_row.clear();
        self.best_row.resize(w, 0);
        (self.peak, self.saturated) = (0, 0);
    }

    /// [`Self::run`] without clearing: adds the rows of `own`, which must lie
    /// below the rows added before (an equal ridge keeps the earlier row).
    pub fn add_rows(&mut self, l3: [&[u8]; 3], w: usize, h: usize, own: Range<usize>, d: usize, level: u8) {
        let end = own.end.min(h);
        if l3.iter().any(|f| f.len() < w * h) || h > MAX_HEIGHT || own.start >= end || self.best.len() != w {
            return;
        }
        let slots = 2 * d + 1;
        self.ring.resize(slots * w, 0);
        // Ridge centres of the band and the rows of Eq1 they and the band need.
        let (lo, hi) = (own.start.max(d), end.min(h.saturating_sub(d)));
        let (first, last) = if lo < hi { (own.start.min(lo - d), end.max(hi + d)) } else { (own.start, end) };
        for q in first..last {
            let slot = q % slots * w;
            let Some(out) = self.ring.get_mut(slot..slot + w) else {
                return;
            };
            let (p, s) = minimum_row(l3.map(|f| row_of(f, w, q)), out, level);
            if own.start <= q && q < end {
                self.peak = self.peak.max(p);
                self.saturated += s;
            }
            // Row q completes the ridge of centre q − D.
            let Some(r) = q.checked_sub(d).filter(|r| lo <= *r && *r < hi) else {
                continue;
            };
            let at = |k: usize| self.ring.get(k % slots * w..(k % slots + 1) * w).unwrap_or(&[]);
            let (up, mid, dn) = (at(r - d), at(r), at(q));
            let r16 = r as u16;
            let n = w.min(up.len()).min(mid.len()).min(dn.len());
            let (up, mid, dn) = (&up[..n], &mid[..n], &dn[..n]);
            let (best, rows) = (&mut self.best[..n], &mut self.best_row[..n]);
            ridge_row([up, mid, dn], r16, best, rows);
        }
    }
}

/// Keeps each column's stronger of its best ridge and `2 mid − up − dn` of
/// row `r` (an equal ridge keeps the earlier row); slices of equal length.
#[multiversion::multiversion(targets("x86_64+avx2"))]
fn ridge_row(rows3: [&[u8]; 3], r: u16, best: &mut [i16], rows: &mut [u16]) {
    let [up, mid, dn] = rows3;
    let n = [up.len(), mid.len(), dn.len(), best.len(), rows.len()].into_iter().min().unwrap_or(0);
    let (up, mid, dn, best, rows) = (&up[..n], &mid[..n], &dn[..n], &mut best[..n], &mut rows[..n]);
    // Branch-free, so that it is vectorised.
    for i in 0..n {
        let ridge = (2 * i16::from(mid[i]) - i16::from(up[i]) - i16::from(dn[i])).max(0);
        // All ones where the ridge is stronger (bit masks: no branch, no conditional store).
        let m = u16::from(ridge > best[i]).wrapping_neg();
        best[i] = best[i].max(ridge);
        rows[i] = (r & m) | (rows[i] & !m);
    }
}

/// Eq. 2 on L1 and L2 and Eq. 1 on L3 of 8-bit frames into full images
/// (the stand-alone denoising step; `detect` fuses it into the passes).
#[multiversion::multiversion(targets("x86_64+avx2"))]
pub fn denoise_images(l1: [&[u8]; 3], l2: [&[u8]; 3], l3: [&[u8]; 3], out: &mut [Vec<u8>; 3]) {
    let n = l1.iter().chain(&l2).chain(&l3).map(|f| f.len()).min().unwrap_or(0);
    for o in out.iter_mut() {
        o.resize(n, 0);
    }
    let [o1, o2, o3] = out;
    for (o, [a, b, c]) in [(o1, l1), (o2, l2)] {
        for (((o, &x), &y), &z) in o.iter_mut().zip(a).zip(b).zip(c) {
            *o = y.min(x.max(z));
        }
    }
    let [a, b, c] = l3;
    for (((o, &x), &y), &z) in o3.iter_mut().zip(a).zip(b).zip(c) {
        *o = x.min(y).min(z);
    }
}

#[cfg(test)]
mod tests {
    use super::super::denoise::reference;
    use super::super::directional::sobel_reference;
    use super::super::structured::Structured;
    use super::super::{SATURATED, SATURATED_U8};
    use super::*;
    use crate::signal::rank::top_n_reference;
    use proptest::prelude::*;

    fn frames(w: usize, h: usize, seed: u64, k: usize) -> Vec<Vec<u8>> {
        (0..k as u64)
            .map(|f| {
                (0..w * h)
                    .map(|i| {
                        let x = (seed ^ (f << 40))
                            .wrapping_mul(6364136223846793005)
                            .wrapping_add(i as u64 * 1442695040888963407);
                        // Mostly mid-grey, some saturated pixels.
                        let v = (x >> 56) as u8;
                        if v > 250 { 255 } else { v / 2 + (i % 7) as u8 * 10 }
                    })
                    .collect()
            })
            .collect()
    }

    fn wide(f: &[u8]) -> Vec<u16> {
        f.iter().map(|&p| u16::from(p) * 257).collect()
    }

    proptest! {
        #[test]
        fn banded_directional_pass_equals_the_16_bit_reference(
            w in 3usize..50, h in 3usize..14, n in 1usize..20, split in 0usize..14, seed in any::<u64>()
        ) {
            let f = frames(w, h, seed, 6);
            let w16: Vec<Vec<u16>> = f.iter().map(|x| wide(x)).collect();
            let (mut d1, mut d2) = (Vec::new(), Vec::new());
            reference(&[&w16[0], &w16[1], &w16[2]], true, &mut d1);
            reference(&[&w16[3], &w16[4], &w16[5]], true, &mut d2);
            let k: Vec<u16> = d1.iter().zip(&d2).map(|(a, b)| a.abs_diff(*b)).collect();
            let mut slow = vec![0u32; w];
            for v in 1..h - 1 {
                let row: Vec<u32> = (1..w - 1).map(|u| sobel_reference(&k, w, h, u, v)).collect();
                top_n_reference(&row, n, &mut slow[1..w - 1]);
            }
            let mid = split.min(h);
            let (mut a, mut b) = (DlsBand::new(w), DlsBand::new(w));
            let l1 = [&f[0][..], &f[1][..], &f[2][..]];
            let l2 = [&f[3][..], &f[4][..], &f[5][..]];
            let fr = DlsFrame { l1, l2, w, h, top_n: n, level: SATURATED_U8 };
            a.run(&fr, 0..mid);
            b.run(&fr, mid..h);
            let fast: Vec<u32> = a.counts.iter().zip(&b.counts).map(|(x, y)| x + y).collect();
            prop_assert_eq!(fast, slow);
            prop_assert_eq!(a.saturated[0] + b.saturated[0], d1.iter().filter(|&&v| v >= SATURATED).count());
            prop_assert_eq!(a.saturated[1] + b.saturated[1], d2.iter().filter(|&&v| v >= SATURATED).count());
        }

        #[test]
        fn blocks_shared_by_two_cores_equal_one_pass(
            w in 101usize..130, h in 26usize..70, blocks in 1usize..9, who in any::<u16>(), seed in any::<u64>()
        ) {
            // Blocks of rows handed to two bands in some order (each band's in
            // increasing order), as `detect8`'s two cores take them.
            let f = frames(w, h, seed, 9);
            let l1 = [&f[0][..], &f[1][..], &f[2][..]];
            let l2 = [&f[3][..], &f[4][..], &f[5][..]];
            let l3 = [&f[6][..], &f[7][..], &f[8][..]];
            let d = super::super::structured::RIDGE_OFFSET;
            let (mut one, mut r1) = (DlsBand::new(w), RidgeBand::new(w));
            let fr = DlsFrame { l1, l2, w, h, top_n: 7, level: SATURATED_U8 };
            one.run(&fr, 0..h);
            r1.run(l3, w, h, 0..h, d, SATURATED_U8);
            let mut bands = [DlsBand::new(w), DlsBand::new(w)];
            let mut ridges = [RidgeBand::new(w), RidgeBand::new(w)];
            for (b, r) in bands.iter_mut().zip(ridges.iter_mut()) {
                b.reset(w);
                r.reset(w);
            }
            for k in 0..blocks {
                let i = usize::from(who >> (k % 16) & 1);
                let rows = k * h / blocks..(k + 1) * h / blocks;
                bands[i].add_rows(&fr, rows.clone());
                ridges[i].add_rows(l3, w, h, rows, d, SATURATED_U8);
            }
            let [a, b] = &bands;
            let counts: Vec<u32> = a.counts.iter().zip(&b.counts).map(|(x, y)| x + y).collect();
            prop_assert_eq!(counts, one.counts.clone());
            prop_assert_eq!([a.saturated[0] + b.saturated[0], a.saturated[1] + b.saturated[1]], one.saturated);
            let sg = vec![0.0; 101];
            let mut fast = Structured::new(w, &sg).map_err(|e| TestCaseError::fail(e.to_string()))?;
            let mut slow = Structured::new(w, &sg).map_err(|e| TestCaseError::fail(e.to_string()))?;
            let [x, y] = &ridges;
            // Either order of the two bands gives the one pass's ridges.
            fast.ridge_from_bands([y, x], l3, w, h, 0.25);
            slow.ridge_from_bands([&r1, &RidgeBand::new(w)], l3, w, h, 0.25);
            for (p, q) in fast.rows.iter().zip(&slow.rows) {
                prop_assert!(p.is_nan() == q.is_nan() && (p.is_nan() || (p - q).abs() < 1e-12), "{p} vs {q}");
            }
            prop_assert_eq!((x.peak.max(y.peak), x.saturated + y.saturated), (r1.peak, r1.saturated));
        }

        #[test]
        fn banded_ridge_equals_the_16_bit_thinning(
            w in 101usize..140, h in 26usize..60, split in 0usize..60, seed in any::<u64>()
        ) {
            let mut f = frames(w, h, seed, 3);
            // A stripe, so that ridges exist.
            for (k, fr) in f.iter_mut().enumerate() {
                for u in 0..w {
                    let r = (h / 2 + (u * 7 + k) % 5).min(h - 1);
                    if let Some(p) = fr.get_mut(r * w + u) {
                        *p = 240;
                    }
                }
            }
            let w16: Vec<Vec<u16>> = f.iter().map(|x| wide(x)).collect();
            let mut den = Vec::new();
            reference(&[&w16[0], &w16[1], &w16[2]], false, &mut den);
            let sg = vec![0.0; 101];
            let mut slow = Structured::new(w, &sg).map_err(|e| TestCaseError::fail(e.to_string()))?;
            // 0.25 of the maximum is exact at both scales.
            slow.thin_ridge(&den, w, h, 0.25);
            let mut fast = Structured::new(w, &sg).map_err(|e| TestCaseError::fail(e.to_string()))?;
            let l3 = [&f[0][..], &f[1][..], &f[2][..]];
            let mid = split.min(h);
            let (mut a, mut b) = (RidgeBand::new(w), RidgeBand::new(w));
            a.run(l3, w, h, 0..mid, super::super::structured::RIDGE_OFFSET, SATURATED_U8);
            b.run(l3, w, h, mid..h, super::super::structured::RIDGE_OFFSET, SATURATED_U8);
            fast.ridge_from_bands([&a, &b], l3, w, h, 0.25);
            for (x, y) in fast.rows.iter().zip(&slow.rows) {
                prop_assert!(x.is_nan() == y.is_nan() && (x.is_nan() || (x - y).abs() < 1e-9), "{x} vs {y}");
            }
            let peak = den.iter().copied().max().unwrap_or(0);
            prop_assert_eq!(u16::from(a.peak.max(b.peak)) * 257, peak);
            prop_assert_eq!(a.saturated + b.saturated, den.iter().filter(|&&v| v >= SATURATED).count());
        }
    }
}
