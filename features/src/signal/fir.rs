//! FIR low-pass design by the window method with a Hamming window (as
//! MATLAB's `fir1`), used by the multi-pass method's directional branch
//! (papers/multipass-fusion-zeng.txt §5: 101 taps, cut-off 0.01).
//!
//! Contract: `cutoff` is relative to the Nyquist frequency (`fir1`'s
//! convention, 0 < cutoff < 1); the taps are symmetric and sum to 1 (unit
//! gain at DC).

use crate::{FeatureError, Result};

/// Hamming window of `n` points: `0.54 − 0.46 cos(2πk / (n − 1))`.
pub fn hamming(n: usize) -> Vec<f64> {
    if n < 2 {
        return vec![1.0; n];
    }
    (0..n).map(|k| 0.54 - 0.46 * (std::f64::consts::TAU * k as f64 / (n - 1) as f64).cos()).collect()
}

/// Windowed-sinc low-pass of `taps` taps (odd) with `cutoff` relative to Nyquist.
pub fn lowpass_hamming(taps: usize, cutoff: f64) -> Result<Vec<f64>> {
    if taps.is_multiple_of(2) || taps < 3 {
        return Err(FeatureError::param("taps", format!("{taps}; expected an odd number >= 3")));
    }
    if !(cutoff > 0.0 && cutoff < 1.0) {
        return Err(FeatureError::param("cutoff", format!("{cutoff}; expected 0 < cutoff < 1 (relative to Nyquist)")));
    }
    let m = (taps - 1) as f64 / 2.0;
    let w = hamming(taps);
    let mut h: Vec<f64> = w
        .iter()
        .enumerate()
        .map(|(k, wk)| {
            let t = k as f64 - m;
            let sinc = if t == 0.0 {
                1.0
            } else {
                (std::f64::consts::PI * cutoff * t).sin() / (std::f64::consts::PI * cutoff * t)
            };
            cutoff * sinc * wk
        })
        .collect();
    let sum: f64 = h.iter().sum();
    h.iter_mut().for_each(|v| *v /= sum);
    Ok(h)
}

#[cfg(test)]
mod tests {
    use super::*;

    type R = std::result::Result<(), Box<dyn std::error::Error>>;

    #[test]
    fn the_papers_filter_is_symmetric_unit_gain_and_passes_slow_signals() -> R {
        let h = lowpass_hamming(101, 0.01)?;
        assert_eq!(h.len(), 101);
        assert!((h.iter().sum::<f64>() - 1.0).abs() < 1e-12);
        assert!(h.iter().zip(h.iter().rev()).all(|(a, b)| (a - b).abs() < 1e-15));
        // Gain at frequency f (cycles/sample): |Σ h_k e^{-2πifk}|.
        let gain = |f: f64| {
            let (re, im) = h.iter().enumerate().fold((0.0, 0.0), |(re, im), (k, v)| {
                let a = std::f64::consts::TAU * f * k as f64;
                (re + v * a.cos(), im - v * a.sin())
            });
            (re * re + im * im).sqrt()
        };
        // A Hamming main lobe is 4/N wide: fine texture (10 px period) is gone.
        assert!(gain(0.002) > 0.95 && gain(0.1) < 0.01, "{} {}", gain(0.002), gain(0.1));
        assert!(lowpass_hamming(100, 0.01).is_err() && lowpass_hamming(101, 1.5).is_err());
        Ok(())
    }
}
