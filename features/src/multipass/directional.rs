//! The directional-light branch (papers/multipass-fusion-zeng.txt §5, §7 step
//! 2): the absolute difference K = |L1 − L2|, its Sobel gradient, the N = 50
//! largest gradient points of each row, their count per column, a 101-tap
//! Hamming FIR low-pass (cut-off 0.01), peaks above 10 % of the maximum, NMS
//! at 50 px, and each peak's confidence interval where the curve stays at or
//! above 50 % of the peak.
//!
//! Contract: the gradient magnitude is `|Gx| + |Gy|` of the 3×3 Sobel
//! kernels (the L1 norm: integer, and it ranks points like the L2 norm to
//! within a factor √2); the first and last rows and columns have no gradient.
//! The Sobel kernels are `image::edges`' ([`sobel_row`], checked against
//! [`sobel_reference`] in a proptest there).

pub use crate::image::edges::{sobel_reference, sobel_row, sobel_rows, sobel_rows_u8};
use crate::signal::fft::FftConvolver;
use crate::signal::peaks::{interval_above, local_maxima, non_maximum_suppression};
use crate::signal::rank::TopN;

/// A peak of the directional curve with its confidence interval (columns).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DirectionalPeak {
    /// Column of the peak.
    pub u: usize,
    /// Filtered count at the peak.
    pub value: f64,
    /// First column of the interval.
    pub lo: usize,
    /// Last column of the interval.
    pub hi: usize,
}

/// `out[i] = |a[i] − b[i]|`.
pub fn abs_difference(a: &[u16], b: &[u16], out: &mut [u16]) {
    for ((o, &x), &y) in out.iter_mut().zip(a).zip(b) {
        *o = x.abs_diff(y);
    }
}

/// Scratch and plans of the directional branch for one frame width.
#[derive(Debug, Clone)]
pub struct Directional {
    pub(crate) grad: Vec<u32>,
    /// Column counts of the last frame set.
    pub counts: Vec<u32>,
    pub(crate) curve: Vec<f64>,
    ring: Vec<u16>,
    /// The filtered column counts of the last frame set (Fig. 13).
    pub filtered: Vec<f64>,
    maxima: Vec<usize>,
    items: Vec<(f64, f64)>,
    topn: TopN,
    fir: FftConvolver,
}

impl Directional {
    /// Scratch for frames `width` wide, with the FIR taps `fir`.
    pub fn new(width: usize, fir: &[f64]) -> crate::Result<Self> {
        Ok(Self {
            grad: vec![0; width],
            counts: vec![0; width],
            curve: vec![0.0; width],
            ring: Vec::with_capacity(3 * width),
            filtered: vec![0.0; width],
            maxima: Vec::with_capacity(width / 2),
            items: Vec::with_capacity(width / 2),
            topn: TopN::default(),
            fir: FftConvolver::new(fir, width)?,
        })
    }

    /// Column counts of the `top_n` largest Sobel points of each row of `k`.
    pub fn count_columns(&mut self, k: &[u16], w: usize, h: usize, top_n: usize) {
        self.counts.iter_mut().for_each(|c| *c = 0);
        self.topn.reset();
        for r in 1..h.saturating_sub(1) {
            sobel_row(k, w, r, &mut self.grad);
            self.rank_row(top_n);
        }
    }

    /// [`Self::count_columns`] of `K = |a − b|` without storing K: its rows
    /// are made three at a time in a ring (the same counts, one image less
    /// of memory traffic).
    pub fn count_columns_of_difference(&mut self, a: &[u16], b: &[u16], w: usize, h: usize, top_n: usize) {
        self.counts.iter_mut().for_each(|c| *c = 0);
        self.topn.reset();
        if h < 3 || a.len() < w * h || b.len() < w * h {
            return;
        }
        self.ring.resize(3 * w, 0);
        for r in 0..2 {
            abs_difference(&a[r * w..(r + 1) * w], &b[r * w..(r + 1) * w], &mut self.ring[r * w..(r + 1) * w]);
        }
        for r in 1..h - 1 {
            let nxt = (r + 1) % 3;
            abs_difference(
                &a[(r + 1) * w..(r + 2) * w],
                &b[(r + 1) * w..(r + 2) * w],
                &mut self.ring[nxt * w..(nxt + 1) * w],
            );
            let (p, m) = ((r + 2) % 3, r % 3);
            let ring = &self.ring;
            sobel_rows(
                &ring[p * w..(p + 1) * w],
                &ring[m * w..(m + 1) * w],
                &ring[nxt * w..(nxt + 1) * w],
                &mut self.grad,
            );
            self.rank_row(top_n);
        }
    }

    fn rank_row(&mut self, top_n: usize) {
        // The border columns carry no gradient: rank the interior only.
        let n = self.grad.len();
        if n >= 2 {
            self.topn.accumulate(&self.grad[1..n - 1], top_n, &mut self.counts[1..n - 1]);
        }
    }

    /// Filters the counts and finds the valid peaks with their intervals.
    pub fn peaks(
        &mut self,
        peak_fraction: f64,
        nms_px: f64,
        interval_fraction: f64,
        out: &mut Vec<DirectionalPeak>,
    ) -> crate::Result<()> {
        out.clear();
        for (c, &n) in self.curve.iter_mut().zip(&self.counts) {
            *c = f64::from(n);
        }
        self.fir.convolve(&self.curve, &mut self.filtered)?;
        local_maxima(&self.filtered, &mut self.maxima);
        let top = self.maxima.iter().filter_map(|&i| self.filtered.get(i).copied()).fold(0.0, f64::max);
        self.items.clear();
        for &i in &self.maxima {
            let v = self.filtered.get(i).copied().unwrap_or(0.0);
            if v >= peak_fraction * top && v > 0.0 {
                self.items.push((i as f64, v));
            }
        }
        non_maximum_suppression(&mut self.items, nms_px);
        for &(u, value) in &self.items {
            let u = u as usize;
            if let Some((lo, hi)) = interval_above(&self.filtered, u, interval_fraction) {
                out.push(DirectionalPeak { u, value, lo, hi });
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        #[test]
        fn ring_of_differences_counts_like_the_stored_image(
            w in 3usize..60, h in 3usize..12, n in 1usize..20, seed in any::<u64>()
        ) {
            let px = |i: usize, s: u64| (s.wrapping_mul(6364136223846793005).wrapping_add(i as u64 * 1442695040888963407) >> 52) as u16;
            let a: Vec<u16> = (0..w * h).map(|i| px(i, seed)).collect();
            let b: Vec<u16> = (0..w * h).map(|i| px(i, seed ^ 0xABCD)).collect();
            let mut k = vec![0u16; w * h];
            abs_difference(&a, &b, &mut k);
            let mut d = Directional::new(w.max(3), &[1.0]).map_err(|e| TestCaseError::fail(e.to_string()))?;
            d.count_columns(&k, w, h, n);
            let stored = d.counts.clone();
            d.count_columns_of_difference(&a, &b, w, h, n);
            prop_assert_eq!(stored, d.counts.clone());
        }
    }
}
