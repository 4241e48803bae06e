//! Kernels of the SVM: linear `x·z`, RBF `exp(−γ|x−z|²)` and polynomial
//! `(γ x·z + c₀)^d`, as in LIBSVM and scikit-learn's `SVC`.

use serde::{Deserialize, Serialize};

/// A kernel and its parameters.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "lowercase")]
pub enum Kernel {
    /// `x·z`.
    Linear,
    /// `exp(−γ |x − z|²)`.
    Rbf {
        /// γ > 0.
        gamma: f64,
    },
    /// `(γ x·z + c₀)^degree`.
    Poly {
        /// γ > 0.
        gamma: f64,
        /// c₀.
        coef0: f64,
        /// Degree ≥ 1.
        degree: u32,
    },
}

impl Kernel {
    /// The kernel's value.
    pub fn eval(&self, x: &[f64], z: &[f64]) -> f64 {
        match *self {
            Kernel::Linear => dot(x, z),
            Kernel::Rbf { gamma } => {
                let d2: f64 = x.iter().zip(z).map(|(a, b)| (a - b) * (a - b)).sum();
                (-gamma * d2).exp()
            }
            Kernel::Poly { gamma, coef0, degree } => (gamma * dot(x, z) + coef0).powi(degree as i32),
        }
    }

    /// Checks the parameters.
    pub fn validate(&self) -> Result<(), String> {
        match *self {
            Kernel::Linear => Ok(()),
            Kernel::Rbf { gamma } | Kernel::Poly { gamma, .. } if !(gamma > 0.0 && gamma.is_finite()) => {
                Err(format!("kernel gamma: expected a positive finite number, got {gamma}"))
            }
            Kernel::Poly { degree, coef0, .. } if degree == 0 || degree > 10 || !coef0.is_finite() => {
                Err(format!("polynomial kernel: expected degree 1..=10 and a finite coef0, got {degree}, {coef0}"))
            }
            _ => Ok(()),
        }
    }
}

fn dot(x: &[f64], z: &[f64]) -> f64 {
    x.iter().zip(z).map(|(a, b)| a * b).sum()
}
