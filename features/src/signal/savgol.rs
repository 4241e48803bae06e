//! Savitzky–Golay derivative filters: the least-squares polynomial of
//! `order` over a window of `2m + 1` samples, differentiated at the centre
//! (papers/multipass-fusion-zeng.txt §6 uses order 3, 101 points, the second
//! derivative).
//!
//! Contract: [`savgol_coefficients`] returns `c` with
//! `f^(d)(i) ≈ Σ_k c[k] f(i + k − m)` for unit sample spacing; it is exact
//! on polynomials of degree ≤ `order`. As a convolution kernel it is
//! `h[j] = c[2m − j]`.

use nalgebra::{DMatrix, DVector};

use crate::{FeatureError, Result};

/// Coefficients of the `deriv`-th derivative of an `order` polynomial over `window` points (odd).
pub fn savgol_coefficients(window: usize, order: usize, deriv: usize) -> Result<Vec<f64>> {
    if window.is_multiple_of(2) || window <= order {
        return Err(FeatureError::param("window", format!("{window}; expected odd and larger than the order {order}")));
    }
    if deriv > order {
        return Err(FeatureError::param("deriv", format!("{deriv}; expected at most the order {order}")));
    }
    let m = (window / 2) as f64;
    // Scaled abscissae keep the normal matrix well conditioned.
    let a = DMatrix::from_fn(window, order + 1, |r, c| ((r as f64 - m) / m).powi(c as i32));
    let ata = a.transpose() * &a;
    let inv = ata.try_inverse().ok_or_else(|| FeatureError::param("window", "singular Savitzky–Golay system"))?;
    let mut e = DVector::zeros(order + 1);
    e[deriv] = 1.0;
    let row = a * (inv * e);
    let fact: f64 = (1..=deriv).map(|k| k as f64).product();
    Ok(row.iter().map(|v| v * fact / m.powi(deriv as i32)).collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    type R = std::result::Result<(), Box<dyn std::error::Error>>;

    #[test]
    fn second_derivative_of_a_cubic_is_exact() -> R {
        let c = savgol_coefficients(101, 3, 2)?;
        let f = |x: f64| 0.002 * x.powi(3) - 0.3 * x * x + 2.0 * x + 7.0;
        for i in [50.0, 80.0, 133.0] {
            let d2: f64 = c.iter().enumerate().map(|(k, ck)| ck * f(i + k as f64 - 50.0)).sum();
            let expect = 0.012 * i - 0.6;
            assert!((d2 - expect).abs() < 1e-9, "{d2} vs {expect}");
        }
        // The smoothing filter (d = 0) sums to 1, derivative filters to 0.
        assert!((savgol_coefficients(11, 2, 0)?.iter().sum::<f64>() - 1.0).abs() < 1e-12);
        assert!(c.iter().sum::<f64>().abs() < 1e-12);
        assert!(savgol_coefficients(10, 3, 2).is_err() && savgol_coefficients(5, 3, 4).is_err());
        Ok(())
    }
}
