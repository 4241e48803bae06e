//! Order statistics shared by the methods and their evaluation: the median
//! (two conventions, both O(n) by selection), median and maximum together,
//! and the factor that turns a median absolute deviation into a Gaussian
//! standard deviation; and the integrated autocorrelation time of a series
//! of residuals (how many neighbouring samples count as one). Written here
//! because std has no selection-based median and the numeric crates in the
//! build (nalgebra) have none of these either.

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

/// The integrated autocorrelation time `τ = 1 + 2·Σₖ ρₖ` of `series` (its
/// mean removed), summed over lags 1..=`max_lag` while `ρₖ` stays positive
/// (Geyer's initial positive sequence, which keeps the noise of the far
/// lags out): the variance of a mean or a fitted coefficient of correlated
/// samples is `τ` times that of as many independent ones. 1 for white noise,
/// about `(1 + ρ)/(1 − ρ)` for a first-order autoregression; at least 1.
/// Series shorter than 4 give 1.
pub fn autocorrelation_time(series: &[f64], max_lag: usize) -> f64 {
    let n = series.len();
    if n < 4 {
        return 1.0;
    }
    let mean = series.iter().sum::<f64>() / n as f64;
    let c0: f64 = series.iter().map(|x| (x - mean) * (x - mean)).sum();
    if !(c0 > 0.0) {
        return 1.0;
    }
    let mut tau = 1.0;
    for k in 1..=max_lag.min(n / 2) {
        let ck: f64 = series.iter().zip(&series[k..]).map(|(a, b)| (a - mean) * (b - mean)).sum();
        let rho = ck / c0;
        if !(rho > 0.0) {
            break;
        }
        tau += 2.0 * rho;
    }
    tau
}

#[cfg(test)]
mod tests {
    use proptest::prelude::*;

    use super::*;

    #[test]
    fn autocorrelation_time_is_one_for_white_noise_and_grows_with_correlation() {
        let mut state = 99u64;
        let mut u = || {
            state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            ((state >> 11) as f64) / (1u64 << 53) as f64 - 0.5
        };
        let white: Vec<f64> = (0..4000).map(|_| u()).collect();
        let t = autocorrelation_time(&white, 30);
        assert!((0.9..1.2).contains(&t), "white noise: {t}");
        // AR(1) with rho 0.6: tau = 1.6 / 0.4 = 4.
        let mut x = 0.0;
        let ar: Vec<f64> = (0..20000)
            .map(|_| {
                x = 0.6 * x + u();
                x
            })
            .collect();
        let t = autocorrelation_time(&ar, 40);
        assert!((3.4..4.6).contains(&t), "AR(1) 0.6: {t}");
        assert_eq!(autocorrelation_time(&[1.0, 2.0], 10), 1.0);
        assert_eq!(autocorrelation_time(&[3.0; 10], 10), 1.0);
    }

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
