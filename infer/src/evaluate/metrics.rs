//! Error statistics of measured quantities against truth, label accuracy,
//! and the confusion matrix of classifiers.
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

/// A confusion matrix over named classes: `counts[truth][predicted]`.
///
/// The one confusion type of the project: the alignment CNN's binary one
/// ([`Confusion::from_pairs`]: class 0 negative, class 1 positive, i.e.
/// `misaligned`) and the spot-weld modes' 7×7 one ([`Confusion::new`] and
/// [`Confusion::add`]). Ratios are NaN when their denominator is zero.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize)]
pub struct Confusion {
    /// Class names, row and column order.
    pub classes: Vec<String>,
    /// `counts[truth][predicted]`.
    pub counts: Vec<Vec<usize>>,
}

/// Class names of a binary [`Confusion`] (index 0 negative, 1 positive).
pub const BINARY_CLASSES: [&str; 2] = ["negative", "positive"];

fn ratio(num: usize, den: usize) -> f64 {
    if den == 0 { f64::NAN } else { num as f64 / den as f64 }
}

impl Confusion {
    /// An empty matrix over `classes`.
    pub fn new(classes: Vec<String>) -> Self {
        let n = classes.len();
        Self { classes, counts: vec![vec![0; n]; n] }
    }

    /// Binary counts of `(truth, predicted)` pairs: 1 is positive, anything
    /// else negative.
    pub fn from_pairs(pairs: impl IntoIterator<Item = (usize, usize)>) -> Self {
        let mut c = Self::new(BINARY_CLASSES.iter().map(|s| s.to_string()).collect());
        for (t, p) in pairs {
            c.add(usize::from(t == 1), usize::from(p == 1));
        }
        c
    }

    /// Counts one `(truth, predicted)` pair; false (and nothing counted) when
    /// either index is not a class.
    pub fn add(&mut self, truth: usize, predicted: usize) -> bool {
        match self.counts.get_mut(truth).and_then(|r| r.get_mut(predicted)) {
            Some(c) => {
                *c += 1;
                true
            }
            None => false,
        }
    }

    /// Counts one `(truth, predicted)` pair by class name; false (and
    /// nothing counted) when either is not a class.
    pub fn add_named(&mut self, truth: &str, predicted: &str) -> bool {
        let at = |name: &str| self.classes.iter().position(|c| c == name);
        match (at(truth), at(predicted)) {
            (Some(t), Some(p)) => self.add(t, p),
            _ => false,
        }
    }

    /// The count of `(truth, predicted)` (0 outside the matrix).
    pub fn count(&self, truth: usize, predicted: usize) -> usize {
        self.counts.get(truth).and_then(|r| r.get(predicted)).copied().unwrap_or(0)
    }

    /// Pairs counted.
    pub fn total(&self) -> usize {
        self.counts.iter().flatten().sum()
    }

    /// Fraction on the diagonal (NaN when empty).
    pub fn accuracy(&self) -> f64 {
        ratio((0..self.counts.len()).map(|i| self.count(i, i)).sum(), self.total())
    }

    /// Precision of class `k`: right among those predicted `k`.
    pub fn precision_of(&self, k: usize) -> f64 {
        ratio(self.count(k, k), self.counts.iter().map(|r| r.get(k).copied().unwrap_or(0)).sum())
    }

    /// Recall of class `k`: right among those truly `k`.
    pub fn recall_of(&self, k: usize) -> f64 {
        ratio(self.count(k, k), self.counts.get(k).map_or(0, |r| r.iter().sum()))
    }

    /// Precision of the positive class 1 (binary matrices).
    pub fn precision(&self) -> f64 {
        self.precision_of(1)
    }

    /// Recall of the positive class 1 (binary matrices).
    pub fn recall(&self) -> f64 {
        self.recall_of(1)
    }

    /// Precision and recall of each class, in class order.
    pub fn precision_recall(&self) -> Vec<(String, f64, f64)> {
        self.classes
            .iter()
            .enumerate()
            .map(|(k, name)| (name.clone(), self.precision_of(k), self.recall_of(k)))
            .collect()
    }

    /// Adds another matrix's counts over the same classes; false (and
    /// nothing added) when the classes differ.
    pub fn merge(&mut self, other: &Self) -> bool {
        if self.classes != other.classes {
            return false;
        }
        for (r, o) in self.counts.iter_mut().zip(&other.counts) {
            for (c, v) in r.iter_mut().zip(o) {
                *c += v;
            }
        }
        true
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

    #[test]
    fn confusion_of_a_hand_counted_case() {
        let c = Confusion::from_pairs([(1, 1), (1, 0), (0, 0), (0, 0), (0, 1)]);
        assert_eq!(c.counts, vec![vec![2, 1], vec![1, 1]]);
        assert_eq!(c.total(), 5);
        assert!((c.accuracy() - 0.6).abs() < 1e-12);
        assert!((c.precision() - 0.5).abs() < 1e-12);
        assert!((c.recall() - 0.5).abs() < 1e-12);
        assert!(Confusion::from_pairs([]).accuracy().is_nan());
        // Three classes: a hand-counted 3×3.
        let mut m = Confusion::new(vec!["a".into(), "b".into(), "c".into()]);
        for (t, p) in [(0, 0), (0, 0), (0, 1), (1, 1), (2, 1), (2, 2)] {
            assert!(m.add(t, p));
        }
        assert!(!m.add(3, 0));

        assert_eq!(m.total(), 6);
        assert!((m.accuracy() - 4.0 / 6.0).abs() < 1e-12);
        let pr = m.precision_recall();
        assert_eq!(pr[1].0, "b");
        assert!((pr[1].1 - 1.0 / 3.0).abs() < 1e-12 && (pr[1].2 - 1.0).abs() < 1e-12);
        assert!((pr[0].1 - 1.0).abs() < 1e-12 && (pr[0].2 - 2.0 / 3.0).abs() < 1e-12);
        let mut b = Confusion::from_pairs([(1, 1)]);
        assert!(b.merge(&c) && b.count(1, 1) == 2);
        assert!(!b.merge(&m));
        // By name: unknown names are not counted.
        let mut n = Confusion::new(vec!["a".into(), "b".into()]);
        assert!(!n.add_named("a", "z") && !n.add_named("z", "a"));
        assert!(n.add_named("b", "a"));
        assert_eq!(n.counts, vec![vec![0, 0], vec![1, 0]]);
    }
}
