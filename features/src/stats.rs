//! Order statistics shared by the methods and their evaluation: the median
//! (two conventions, both O(n) by selection), median and maximum together,
//! and the factor that turns a median absolute deviation into a Gaussian
//! standard deviation. Written here because std has no selection-based
//! median and the numeric crates in the build (nalgebra) have none either.

/// 1.4826 · MAD estimates σ of Gaussian data (1 / Φ⁻¹(3/4)).
pub const MAD_TO_SIGMA: f64 = 1.4826;

/// The median of `v` (reordered): the middle value, or the mean of the two
/// middle values of an even count; `None` when empty.
pub fn median(v: &mut [f64]) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    let (m, odd) = (v.len() / 2, v.len() % 2 == 1);
    let (low, mid, _) = v.select_nth_unstable_by(m, f64::total_cmp);
    let mid = *mid;
    if odd { Some(mid) } else { Some((low.iter().copied().fold(f64::NEG_INFINITY, f64::max) + mid) / 2.0) }
}

/// The upper median of `v` (reordered): the value of rank `len / 2`;
/// `None` when empty.
pub fn upper_median(v: &mut [f64]) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    let k = v.len() / 2;
    Some(*v.select_nth_unstable_by(k, f64::total_cmp).1)
}

/// The upper median and the maximum of `v` (reordered); `None` when empty.
pub fn median_max(v: &mut [f64]) -> Option<[f64; 2]> {
    let med = upper_median(v)?;
    let max = v.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    Some([med, max])
}

#[cfg(test)]
mod tests {
    use proptest::prelude::*;

    use super::*;

    #[test]
    fn medians_by_hand() {
        assert_eq!(median(&mut []), None);
        assert_eq!(median(&mut [3.0, 1.0, 2.0]), Some(2.0));
        assert_eq!(median(&mut [4.0, 1.0, 3.0, 2.0]), Some(2.5));
        assert_eq!(upper_median(&mut [4.0, 1.0, 3.0, 2.0]), Some(3.0));
        assert_eq!(median_max(&mut [0.031, 0.041, 0.02]), Some([0.031, 0.041]));
        assert_eq!(median_max(&mut []), None);
    }

    proptest! {
        /// Selection gives what sorting gives.
        #[test]
        fn selection_matches_sorting(v in proptest::collection::vec(-1e6f64..1e6, 1..60)) {
            let mut sorted = v.clone();
            sorted.sort_by(f64::total_cmp);
            let n = sorted.len();
            let want = if n % 2 == 1 { sorted[n / 2] } else { (sorted[n / 2 - 1] + sorted[n / 2]) / 2.0 };
            prop_assert_eq!(median(&mut v.clone()), Some(want));
            prop_assert_eq!(upper_median(&mut v.clone()), Some(sorted[n / 2]));
            prop_assert_eq!(median_max(&mut v.clone()), Some([sorted[n / 2], sorted[n - 1]]));
        }
    }
}
