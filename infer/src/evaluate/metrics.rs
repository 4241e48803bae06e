//! Error statistics of measured quantities against truth, and label accuracy.
//!
//! Contract: absolute errors in the quantity's unit; relative errors as
//! fractions of |truth| (pairs with |truth| < 1e-9 are left out of the
//! relative statistics); medians of even counts are the mean of the middle two.

use serde::Serialize;

/// Summary of `|measured − truth|` over a set of captures.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ErrorStats {
    /// Pairs.
    pub n: usize,
    /// Mean absolute error.
    pub mean_abs: f64,
    /// Median absolute error.
    pub median_abs: f64,
    /// Largest absolute error.
    pub max_abs: f64,
    /// Mean relative error (fraction).
    pub mean_rel: f64,
    /// Median relative error (fraction).
    pub median_rel: f64,
    /// Largest relative error (fraction).
    pub max_rel: f64,
    /// Mean signed error (bias).
    pub bias: f64,
}

fn median(v: &mut [f64]) -> f64 {
    features::stats::median(v).unwrap_or(f64::NAN)
}

impl ErrorStats {
    /// Statistics of `(measured, truth)` pairs; `None` when there are none.
    pub fn from_pairs(pairs: &[(f64, f64)]) -> Option<Self> {
        let finite: Vec<(f64, f64)> = pairs.iter().copied().filter(|(m, t)| m.is_finite() && t.is_finite()).collect();
        if finite.is_empty() {
            return None;
        }
        let mut abs: Vec<f64> = finite.iter().map(|(m, t)| (m - t).abs()).collect();
        let mut rel: Vec<f64> =
            finite.iter().filter(|(_, t)| t.abs() > 1e-9).map(|(m, t)| ((m - t) / t).abs()).collect();
        let n = finite.len();
        let bias = finite.iter().map(|(m, t)| m - t).sum::<f64>() / n as f64;
        let mean = |v: &[f64]| if v.is_empty() { f64::NAN } else { v.iter().sum::<f64>() / v.len() as f64 };
        let max = |v: &[f64]| v.iter().copied().fold(f64::NAN, f64::max);
        Some(Self {
            n,
            mean_abs: mean(&abs),
            max_abs: max(&abs),
            median_abs: median(&mut abs),
            mean_rel: mean(&rel),
            max_rel: max(&rel),
            median_rel: median(&mut rel),
            bias,
        })
    }
}

/// Share of equal labels.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Agreement {
    /// Pairs compared.
    pub n: usize,
    /// Equal pairs.
    pub equal: usize,
}

impl Agreement {
    /// Counts equal `(predicted, truth)` pairs.
    pub fn from_pairs<T: PartialEq>(pairs: &[(T, T)]) -> Self {
        Self { n: pairs.len(), equal: pairs.iter().filter(|(a, b)| a == b).count() }
    }

    /// Fraction equal, NaN when empty.
    pub fn fraction(&self) -> f64 {
        if self.n == 0 { f64::NAN } else { self.equal as f64 / self.n as f64 }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn statistics_match_a_hand_computed_case() {
        let s = ErrorStats::from_pairs(&[(1.1, 1.0), (1.8, 2.0), (4.0, 4.0), (f64::NAN, 1.0)]);
        assert!(s.is_some());
        if let Some(s) = s {
            assert_eq!(s.n, 3);
            assert!((s.mean_abs - 0.1).abs() < 1e-12);
            assert!((s.median_abs - 0.1).abs() < 1e-12);
            assert!((s.max_abs - 0.2).abs() < 1e-12);
            assert!((s.mean_rel - (0.1 + 0.1) / 3.0).abs() < 1e-12);
            assert!((s.bias - (0.1 - 0.2) / 3.0).abs() < 1e-12);
        }
        assert!(ErrorStats::from_pairs(&[]).is_none());
        let a = Agreement::from_pairs(&[("a", "a"), ("b", "a")]);
        assert!((a.fraction() - 0.5).abs() < 1e-12);
    }
}
