//! Least-median-of-squares line (Rousseeuw 1984, breakdown 50 %), written here
//! for the profile seeds: a bounded, evenly spread subset of point pairs
//! (deterministic, no random sampling), then a least-squares refit on the
//! inliers, centred on the first point for conditioning.
//!
//! Contract: `z = slope · x + intercept` in the points' units; `None` for
//! fewer than two points with distinct x. The refit falls back to the LMedS
//! pair line when the inliers are degenerate.

use crate::fit::LineSums;
use crate::stats::{MAD_TO_SIGMA, median};

/// A least-median-of-squares line.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LmedsLine {
    /// dz/dx.
    pub slope: f64,
    /// z at x = 0.
    pub intercept: f64,
    /// The smallest median squared residual of a pair line (before the refit).
    pub median_sq: f64,
}

impl LmedsLine {
    /// z on the line at `x`.
    pub fn at(&self, x: f64) -> f64 {
        self.slope * x + self.intercept
    }
}

/// LMedS line of `pts`: of the lines through pairs of points (at most
/// `max_pairs` pairs, evenly spread), the one with the smallest median squared
/// residual (over at most `eval_points` points, evenly spread), refitted by
/// least squares on the points within `inlier_k` robust σ
/// (`1.4826 · √median`) of it.
pub fn fit_line_lmeds(pts: &[[f64; 2]], max_pairs: usize, eval_points: usize, inlier_k: f64) -> Option<LmedsLine> {
    let n = pts.len();
    let stride = (n * n / 2).div_ceil(max_pairs.max(1)).max(1);
    let eval_step = n.div_ceil(eval_points.max(1)).max(1);
    let mut res = Vec::with_capacity(n);
    let mut best: Option<(f64, f64, f64)> = None;
    let mut k = 0usize;
    for (i, a) in pts.iter().enumerate() {
        for b in pts.iter().skip(i + 1) {
            k += 1;
            let dx = b[0] - a[0];
            if !k.is_multiple_of(stride) || !(dx.abs() > 1e-12) {
                continue;
            }
            let slope = (b[1] - a[1]) / dx;
            let intercept = a[1] - slope * a[0];
            res.clear();
            res.extend(pts.iter().step_by(eval_step).map(|q| (q[1] - (slope * q[0] + intercept)).powi(2)));
            if let Some(m) = median(&mut res)
                && best.is_none_or(|b| m < b.0)
            {
                best = Some((m, slope, intercept));
            }
        }
    }
    let (med, slope, intercept) = best?;
    refit_inliers(pts, med, slope, intercept, inlier_k)
}

/// The least-squares refit of the points within `inlier_k` robust σ of the
/// LMedS line (`med` its median squared residual), the LMedS line itself
/// when fewer than two are or the fit degenerates. Shared by
/// [`fit_line_lmeds`] and the profile's allocation-free LMedS.
pub fn refit_inliers(pts: &[[f64; 2]], med: f64, slope: f64, intercept: f64, inlier_k: f64) -> Option<LmedsLine> {
    let thr = inlier_k * MAD_TO_SIGMA * med.sqrt();
    let [x0, z0] = *pts.first()?;
    let mut sums = LineSums::default();
    for q in pts {
        if (q[1] - (slope * q[0] + intercept)).abs() <= thr {
            sums.add(q[0] - x0, q[1] - z0);
        }
    }
    let refit = (sums.n >= 2.0 && sums.det() > 1e-300)
        .then(|| {
            let (s, a) = sums.line();
            (s, z0 + a - s * x0)
        })
        .filter(|(s, c)| s.is_finite() && c.is_finite());
    let (slope, intercept) = refit.unwrap_or((slope, intercept));
    Some(LmedsLine { slope, intercept, median_sq: med })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn recovers_a_line_with_a_third_of_the_points_off_it() -> Result<(), String> {
        // z = 0.5x + 2 on 30 points, every third lifted by 5: LMedS ignores them.
        let pts: Vec<[f64; 2]> = (0..30)
            .map(|i| {
                let x = f64::from(i) * 0.1;
                [x, 0.5 * x + 2.0 + if i % 3 == 0 { 5.0 } else { 0.0 }]
            })
            .collect();
        let l = fit_line_lmeds(&pts, 400, 100, 2.5).ok_or("no line")?;
        assert!((l.slope - 0.5).abs() < 1e-9 && (l.intercept - 2.0).abs() < 1e-9, "{l:?}");
        assert!(l.median_sq < 1e-18 && (l.at(2.0) - 3.0).abs() < 1e-9);
        assert!(fit_line_lmeds(&pts[..1], 400, 100, 2.5).is_none());
        Ok(())
    }
}
