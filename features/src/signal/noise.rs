//! Robust noise level of a sampled curve from second differences: the residual
//! of each sample against the chord of its two neighbours, normalised to unit
//! variance for white noise, and 1.4826 times the median of its absolute value
//! (the MAD estimate of σ, robust to the curve's kinks and to spikes).
//!
//! Contract: σ in the units of z; 0 when fewer than three samples with a
//! non-zero x span remain.

use crate::stats::{MAD_TO_SIGMA, median};

/// Robust σ of the z noise of `(x, z)` samples (module doc).
pub fn noise_sigma(pts: &[[f64; 2]]) -> f64 {
    noise_sigma_in(pts, &mut Vec::new())
}

/// [`noise_sigma`] with a caller-kept buffer `r` (no allocation once it is warm).
pub fn noise_sigma_in(pts: &[[f64; 2]], r: &mut Vec<f64>) -> f64 {
    r.clear();
    r.extend(pts.windows(3).filter_map(|w| {
        let (a, b, c) = (w.first()?, w.get(1)?, w.get(2)?);
        let span = c[0] - a[0];
        if !(span.abs() > 1e-12) {
            return None;
        }
        let wc = (b[0] - a[0]) / span;
        let wa = 1.0 - wc;
        let res = b[1] - (wa * a[1] + wc * c[1]);
        Some(res.abs() / (1.0 + wa * wa + wc * wc).sqrt())
    }));
    median(r).map_or(0.0, |m| MAD_TO_SIGMA * m)
}

/// Running median of `v` over `2 · half + 1` samples (fewer at the ends).
pub fn running_median(v: &[f64], half: usize) -> Vec<f64> {
    let mut buf = Vec::with_capacity(2 * half + 1);
    (0..v.len())
        .map(|i| {
            let lo = i.saturating_sub(half);
            let hi = (i + half + 1).min(v.len());
            buf.clear();
            buf.extend_from_slice(v.get(lo..hi).unwrap_or(&[]));
            median(&mut buf).unwrap_or(0.0)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_straight_line_has_no_noise_and_alternating_noise_is_measured() {
        let line: Vec<[f64; 2]> = (0..20).map(|i| [f64::from(i), 3.0 * f64::from(i)]).collect();
        assert_eq!(noise_sigma(&line), 0.0);
        // ±e alternating: each chord residual is 2e, normalised by √(1 + ¼ + ¼).
        let e = 0.01;
        let zig: Vec<[f64; 2]> = (0..20).map(|i| [f64::from(i), if i % 2 == 0 { e } else { -e }]).collect();
        let want = MAD_TO_SIGMA * 2.0 * e / 1.5f64.sqrt();
        assert!((noise_sigma(&zig) - want).abs() < 1e-12);
        assert_eq!(noise_sigma(&line[..2]), 0.0);
    }

    #[test]
    fn running_median_removes_a_spike_and_keeps_the_ends() {
        let v = [1.0, 2.0, 30.0, 4.0, 5.0];
        assert_eq!(running_median(&v, 1), vec![1.5, 2.0, 4.0, 5.0, 4.5]);
    }
}
