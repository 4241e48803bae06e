//! Finite differences of sampled signals, as in the LPG paper (§2.3, Eq. 2–3):
//! `f'(x) ≈ (f(x+h) − f(x−h)) / 2h`, `f''(x) ≈ (f(x+h) − 2f(x) + f(x−h)) / h²`.
//!
//! Contract: a sample whose stencil reaches a missing value or the border is
//! `None`, never extrapolated.
//!
//! Submodules hold the 1-D kernels of the multi-pass method
//! (papers/multipass-fusion-zeng.txt §5–7): [`fft`] (radix-2 FFT and FFT
//! convolution), [`fir`] (window-design FIR low-pass, Hamming), [`savgol`]
//! (Savitzky–Golay derivative filters), [`peaks`] (local maxima, thresholds,
//! non-maximum suppression, confidence intervals) and [`rank`] (the N largest
//! values of a row); [`hough`] is the line Hough transform of the cross-line
//! laser, [`noise`] holds the robust noise σ and running median of
//! the profile segmentation.

pub mod fft;
pub mod fir;
pub mod hough;
pub mod noise;
pub mod peaks;
pub mod rank;
pub mod savgol;

/// Central first difference with step `h` samples.
pub fn first_difference(f: &[Option<f64>], h: usize, out: &mut Vec<Option<f64>>) {
    out.clear();
    out.extend((0..f.len()).map(|i| {
        let (a, b) = (f.get(i.checked_sub(h)?)?, f.get(i + h)?);
        Some((b.as_ref()? - a.as_ref()?) / (2.0 * h as f64))
    }));
}

/// Central second difference with step `h` samples.
pub fn second_difference(f: &[Option<f64>], h: usize, out: &mut Vec<Option<f64>>) {
    out.clear();
    out.extend((0..f.len()).map(|i| {
        let (a, c, b) = (f.get(i.checked_sub(h)?)?, f.get(i)?, f.get(i + h)?);
        Some((b.as_ref()? - 2.0 * c.as_ref()? + a.as_ref()?) / (h * h) as f64)
    }));
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn differences_of_a_parabola_are_exact() {
        let f: Vec<Option<f64>> = (0..20).map(|i| Some(3.0 * (i as f64).powi(2) - i as f64)).collect();
        let (mut d1, mut d2) = (Vec::new(), Vec::new());
        first_difference(&f, 2, &mut d1);
        second_difference(&f, 2, &mut d2);
        assert_eq!(d1[0], None);
        assert!(d1[5].is_some_and(|d| (d - 29.0).abs() < 1e-12));
        assert!(d2.iter().skip(2).take(16).all(|d| d.is_some_and(|d| (d - 6.0).abs() < 1e-12)));
        let mut g = f.clone();
        g[10] = None;
        second_difference(&g, 2, &mut d2);
        assert!(d2[8].is_none() && d2[12].is_none() && d2[10].is_none() && d2[9].is_some());
    }
}
