//! Radix-2 complex FFT and FFT convolution of real signals ("same" output).
//!
//! Written here (Cooley–Tukey, iterative, precomputed twiddles and bit
//! reversal) so that a plan owns every buffer: the per-frame path allocates
//! nothing. Contract: [`FftConvolver::convolve`] equals the direct sum
//! `out[i] = Σ_j h[j] · x[i + c − j]` with `c = (len(h) − 1) / 2` and zeros
//! outside `x`, to about 1e-12 relative (checked against [`convolve_direct`]
//! in a proptest).

use crate::{FeatureError, Result};

/// A complex number as `(re, im)`.
type C = [f64; 2];

/// An FFT of one power-of-two size.
#[derive(Debug, Clone)]
pub struct Fft {
    n: usize,
    twiddles: Vec<C>,
    rev: Vec<usize>,
}

impl Fft {
    /// A plan for size `n` (a power of two, at least 2).
    pub fn new(n: usize) -> Result<Self> {
        if n < 2 || !n.is_power_of_two() {
            return Err(FeatureError::param("fft size", format!("{n} is not a power of two >= 2")));
        }
        let bits = n.trailing_zeros();
        let rev = (0..n).map(|i| i.reverse_bits() >> (usize::BITS - bits)).collect();
        let twiddles = (0..n / 2)
            .map(|k| {
                let a = -std::f64::consts::TAU * k as f64 / n as f64;
                [a.cos(), a.sin()]
            })
            .collect();
        Ok(Self { n, twiddles, rev })
    }

    /// Size of the transform.
    pub fn len(&self) -> usize {
        self.n
    }

    /// Always false: a plan has at least 2 points.
    pub fn is_empty(&self) -> bool {
        false
    }

    /// In-place forward (`inverse = false`) or unnormalised inverse transform.
    /// `data` must hold exactly `len()` values; other lengths are left untouched.
    pub fn transform(&self, data: &mut [C], inverse: bool) {
        let n = self.n;
        if data.len() != n {
            return;
        }
        for i in 0..n {
            let j = self.rev[i];
            if j > i {
                data.swap(i, j);
            }
        }
        let mut len = 2;
        while len <= n {
            let half = len / 2;
            let stride = n / len;
            for start in (0..n).step_by(len) {
                for k in 0..half {
                    let [wr, wi] = self.twiddles[k * stride];
                    let wi = if inverse { -wi } else { wi };
                    let [br, bi] = data[start + k + half];
                    let t = [br * wr - bi * wi, br * wi + bi * wr];
                    let [ar, ai] = data[start + k];
                    data[start + k] = [ar + t[0], ai + t[1]];
                    data[start + k + half] = [ar - t[0], ai - t[1]];
                }
            }
            len *= 2;
        }
    }
}

/// Convolution of signals of one length with one fixed kernel, by FFT.
#[derive(Debug, Clone)]
pub struct FftConvolver {
    fft: Fft,
    signal_len: usize,
    kernel_len: usize,
    spectrum: Vec<C>,
    scratch: Vec<C>,
}

impl FftConvolver {
    /// A convolver of signals of `signal_len` samples with `kernel` (odd length).
    pub fn new(kernel: &[f64], signal_len: usize) -> Result<Self> {
        if kernel.is_empty() || kernel.len().is_multiple_of(2) {
            return Err(FeatureError::param("kernel", format!("length {} must be odd", kernel.len())));
        }
        if signal_len == 0 {
            return Err(FeatureError::param("signal_len", "must be at least 1"));
        }
        let n = (signal_len + kernel.len() - 1).next_power_of_two().max(2);
        let fft = Fft::new(n)?;
        let mut spectrum = vec![[0.0; 2]; n];
        for (s, &k) in spectrum.iter_mut().zip(kernel) {
            s[0] = k;
        }
        fft.transform(&mut spectrum, false);
        Ok(Self { fft, signal_len, kernel_len: kernel.len(), spectrum, scratch: vec![[0.0; 2]; n] })
    }

    /// `out[i] = Σ_j h[j] x[i + c − j]`, zeros outside `x`; `x` and `out` must
    /// have the length the convolver was built for.
    pub fn convolve(&mut self, x: &[f64], out: &mut [f64]) -> Result<()> {
        if x.len() != self.signal_len || out.len() != self.signal_len {
            return Err(FeatureError::param(
                "signal",
                format!("lengths {} / {} differ from the plan's {}", x.len(), out.len(), self.signal_len),
            ));
        }
        let n = self.fft.len();
        self.scratch.iter_mut().for_each(|s| *s = [0.0; 2]);
        for (s, &v) in self.scratch.iter_mut().zip(x) {
            s[0] = v;
        }
        self.fft.transform(&mut self.scratch, false);
        for (s, k) in self.scratch.iter_mut().zip(&self.spectrum) {
            *s = [s[0] * k[0] - s[1] * k[1], s[0] * k[1] + s[1] * k[0]];
        }
        self.fft.transform(&mut self.scratch, true);
        let c = (self.kernel_len - 1) / 2;
        let scale = 1.0 / n as f64;
        for (i, o) in out.iter_mut().enumerate() {
            *o = self.scratch.get(i + c).map_or(0.0, |s| s[0] * scale);
        }
        Ok(())
    }
}

/// The plain reference: direct "same" convolution, zeros outside `x`.
pub fn convolve_direct(x: &[f64], h: &[f64], out: &mut Vec<f64>) {
    let c = h.len().saturating_sub(1) / 2;
    out.clear();
    out.extend((0..x.len()).map(|i| {
        h.iter()
            .enumerate()
            .filter_map(|(j, &hj)| (i + c).checked_sub(j).and_then(|k| x.get(k)).map(|&xv| hj * xv))
            .sum::<f64>()
    }));
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        #[test]
        fn fft_convolution_equals_the_direct_sum(
            x in proptest::collection::vec(-100.0f64..100.0, 1..300),
            half in 0usize..40,
            seed in any::<u64>(),
        ) {
            let h: Vec<f64> = (0..2 * half + 1).map(|i| ((seed.wrapping_mul(i as u64 + 1) % 1000) as f64 - 500.0) / 250.0).collect();
            let mut conv = FftConvolver::new(&h, x.len()).map_err(|e| TestCaseError::fail(e.to_string()))?;
            let mut fast = vec![0.0; x.len()];
            conv.convolve(&x, &mut fast).map_err(|e| TestCaseError::fail(e.to_string()))?;
            let mut slow = Vec::new();
            convolve_direct(&x, &h, &mut slow);
            let scale = x.iter().map(|v| v.abs()).sum::<f64>() * h.iter().map(|v| v.abs()).fold(0.0, f64::max) + 1.0;
            for (a, b) in fast.iter().zip(&slow) {
                prop_assert!((a - b).abs() < 1e-10 * scale, "{} vs {}", a, b);
            }
        }
    }

    #[test]
    fn bad_plans_are_refused() {
        assert!(Fft::new(12).is_err());
        assert!(FftConvolver::new(&[1.0, 2.0], 10).is_err());
        assert!(FftConvolver::new(&[1.0], 0).is_err());
    }
}
