//! Robust default only: border refinement. The 101-point Savitzky–Golay
//! second derivative of §6 peaks at a border only when the curvature around
//! it is symmetric; next to a side wall (whose top edge is a strong kink of
//! the other sign within 50 px) its peak is pulled by up to ~10 px, and that
//! kink's side lobes make false candidates. A short (31-point) second
//! derivative, computed once along the stripe, moves each fused border to
//! its own peak within [`SEARCH_PX`] and drops borders whose short-filter
//! curvature is not clearly above the stripe's noise ([`MIN_SNR`] robust
//! sigmas).
//!
//! Contract: a border whose short window leaves the stripe, or whose peak is
//! at the edge of the search, keeps the long filter's column.

/// How far the refinement may move a border (px).
pub const SEARCH_PX: usize = 14;
/// Least short-filter curvature of a border, in robust sigmas of the curve.
pub const MIN_SNR: f64 = 3.0;

/// `out[u] = sign · Σ c[k] rows[u + k − m]`, `NaN` where the window leaves the stripe.
pub fn short_derivative(rows: &[f64], coeffs: &[f64], sign: f64, out: &mut Vec<f64>) {
    let m = coeffs.len() / 2;
    out.clear();
    out.extend((0..rows.len()).map(|u| {
        let Some(start) = u.checked_sub(m) else { return f64::NAN };
        match rows.get(start..start + coeffs.len()) {
            Some(win) if win.iter().all(|v| v.is_finite()) => {
                sign * win.iter().zip(coeffs).map(|(v, k)| v * k).sum::<f64>()
            }
            _ => f64::NAN,
        }
    }));
}

/// Robust sigma (1.4826 · MAD) of the finite values of `x`; `scratch` is reused.
pub fn robust_sigma(x: &[f64], scratch: &mut Vec<f64>) -> f64 {
    scratch.clear();
    scratch.extend(x.iter().copied().filter(|v| v.is_finite()));
    if scratch.is_empty() {
        return f64::INFINITY;
    }
    let mid = scratch.len() / 2;
    scratch.select_nth_unstable_by(mid, f64::total_cmp);
    let med = scratch[mid];
    scratch.iter_mut().for_each(|v| *v = (*v - med).abs());
    scratch.select_nth_unstable_by(mid, f64::total_cmp);
    crate::stats::MAD_TO_SIGMA * scratch[mid]
}

/// The peak of the short derivative `d2` within `search_px` of `u0`, by a
/// parabola through its neighbours: `(u, d2)`; `None` when a value in the
/// search is missing or the peak is at its edge.
pub fn fine_peak(d2: &[f64], u0: f64, search_px: usize) -> Option<(f64, f64)> {
    let c = u0.round() as usize;
    let lo = c.checked_sub(search_px + 1)?;
    let vals = d2.get(lo..=c + search_px + 1)?;
    if vals.iter().any(|v| !v.is_finite()) {
        return None;
    }
    let (i, &v) = vals.iter().enumerate().max_by(|a, b| a.1.total_cmp(b.1))?;
    if i <= 1 || i + 2 >= vals.len() {
        return None;
    }
    Some((lo as f64 + crate::signal::peaks::parabolic_vertex(vals, i), v))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn finds_the_kink_between_two_parabolas() -> std::result::Result<(), Box<dyn std::error::Error>> {
        // Kink at 103 between two flanks of equal curvature and different slopes.
        let b = 103.0;
        let flank = |c2: f64| {
            (0..200)
                .map(move |u| {
                    let t = u as f64 - b;
                    if t < 0.0 { 500.0 - 0.30 * t - 0.004 * t * t } else { 500.0 + 0.05 * t - c2 * t * t }
                })
                .collect::<Vec<f64>>()
        };
        let rows = flank(0.004);
        let c = crate::signal::savgol::savgol_coefficients(31, 3, 2)?;
        let mut d2 = Vec::new();
        short_derivative(&rows, &c, 1.0, &mut d2);
        assert!(d2[10].is_nan() && d2[15].is_finite());
        let got = fine_peak(&d2, 110.0, 12).ok_or("no peak")?;
        assert!((got.0 - b).abs() < 0.3 && got.1 > 0.0, "{got:?}");
        // Unequal curvatures pull the short filter's peak by about a pixel.
        let mut d2b = Vec::new();
        short_derivative(&flank(0.001), &c, 1.0, &mut d2b);
        let got = fine_peak(&d2b, 110.0, 12).ok_or("no peak")?;
        assert!((got.0 - b).abs() < 2.5, "{got:?}");
        // The search's edge is not a peak.
        assert!(fine_peak(&d2, 112.0, 3).is_none());
        let mut s = Vec::new();
        assert!((robust_sigma(&[1.0, 2.0, 3.0, 4.0, 100.0], &mut s) - 1.4826).abs() < 1e-12);
        Ok(())
    }
}
