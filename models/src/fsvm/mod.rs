//! The fuzzy SVM (Lin & Wang, IEEE TNN 2002): a C-SVM whose samples carry
//! memberships `s_i`, so that each has its own box `0 ≤ α_i ≤ s_i·C`
//! ([`membership`]), solved by SMO with second-order working-set selection
//! ([`smo`], LIBSVM's algorithm), with linear, RBF and polynomial kernels
//! ([`kernel`]) and standardised features ([`scale`]); and the spot-weld
//! failure-mode ensemble built from it ([`ensemble`], the paper's §6).
//!
//! Contract: with every `s_i = 1` the machine is LIBSVM's / scikit-learn's
//! `SVC` (decision values within 1e-3 at ε = 1e-6) and makes linfa-svm's
//! decisions; `decision(x) = Σ α_i y_i K(x_i, x) − ρ`, positive for the
//! class labelled +1.

pub mod ensemble;
pub mod kernel;
pub mod membership;
pub mod scale;
mod smo;

use serde::{Deserialize, Serialize};
use thiserror::Error;

pub use kernel::Kernel;
pub use membership::Membership;
pub use scale::Standardizer;

/// Everything that can go wrong in the models.
#[derive(Debug, Error)]
pub enum ModelError {
    /// A parameter outside its range.
    #[error("parameter `{name}`: {problem}")]
    Param {
        /// The parameter.
        name: &'static str,
        /// What is wrong and what was expected.
        problem: String,
    },
    /// Training data that cannot be used.
    #[error("training data: {0}")]
    Data(String),
    /// A feature vector that cannot be classified.
    #[error("feature `{name}` (index {index}) is {value}; expected a finite number")]
    Feature {
        /// Index in the vector.
        index: usize,
        /// Name of the feature.
        name: String,
        /// The value.
        value: f64,
    },
    /// A feature vector of the wrong length.
    #[error("feature vector has {found} values; the model expects {expected}")]
    FeatureCount {
        /// Expected length.
        expected: usize,
        /// Given length.
        found: usize,
    },
    /// The solver did not converge.
    #[error("SMO did not converge in {0} iterations")]
    NotConverged(usize),
    /// A model file of another format version.
    #[error("model format version {found}; this weldsight reads version {expected}")]
    Version {
        /// Version in the file.
        found: u32,
        /// Version this code reads.
        expected: u32,
    },
    /// A model file whose checksum does not match its contents.
    #[error("model checksum {found} does not match its contents ({expected}): the file was changed after training")]
    Checksum {
        /// Recomputed.
        expected: String,
        /// In the file.
        found: String,
    },
    /// Malformed JSON.
    #[error("model JSON: {0}")]
    Json(String),
}

/// Result type of this module.
pub type Result<T> = std::result::Result<T, ModelError>;

/// Parameters of one fuzzy SVM.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct FsvmParams {
    /// Penalty C (10).
    pub c: f64,
    /// Kernel (RBF, γ = 1 / number of features, scikit-learn's `"scale"` on standardised data).
    pub kernel: Kernel,
    /// Memberships (Lin & Wang, δ = 0.1).
    pub membership: Membership,
    /// Stopping tolerance ε on the maximal violation (1e-3, LIBSVM's default).
    pub eps: f64,
    /// Kernel cache size in MiB (100).
    pub cache_mb: usize,
    /// Iteration limit (10⁷).
    pub max_iter: usize,
}

impl FsvmParams {
    /// Defaults for `dim` standardised features.
    pub fn for_dim(dim: usize) -> Self {
        Self {
            c: 10.0,
            kernel: Kernel::Rbf { gamma: 1.0 / dim.max(1) as f64 },
            membership: Membership::LinWang { delta: 0.1 },
            eps: 1e-3,
            cache_mb: 100,
            max_iter: 10_000_000,
        }
    }

    /// Checks every field.
    pub fn validate(&self) -> Result<()> {
        if !(self.c > 0.0 && self.c.is_finite()) {
            return Err(ModelError::Param {
                name: "c",
                problem: format!("expected a positive number, got {}", self.c),
            });
        }
        if !(self.eps > 0.0 && self.eps < 1.0) {
            return Err(ModelError::Param { name: "eps", problem: format!("expected in (0, 1), got {}", self.eps) });
        }
        if self.cache_mb == 0 {
            return Err(ModelError::Param { name: "cache_mb", problem: "expected at least 1 MiB".into() });
        }
        self.kernel.validate().map_err(|problem| ModelError::Param { name: "kernel", problem })?;
        self.membership.validate().map_err(|problem| ModelError::Param { name: "membership", problem })
    }
}

/// A trained binary machine.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BinaryFsvm {
    /// Kernel.
    pub kernel: Kernel,
    /// Support vectors (standardised features).
    pub sv: Vec<Vec<f64>>,
    /// `α_i y_i` of each support vector.
    pub coef: Vec<f64>,
    /// Bias ρ.
    pub rho: f64,
}

impl BinaryFsvm {
    /// Trains on rows `x`, labels `y` (±1) and memberships `s` (`None`: from `params.membership`).
    pub fn train(x: &[Vec<f64>], y: &[f64], s: Option<&[f64]>, params: &FsvmParams) -> Result<Self> {
        params.validate()?;
        let n = x.len();
        if n < 2 || y.len() != n {
            return Err(ModelError::Data(format!(
                "{n} samples and {} labels; expected at least 2 of each, as many",
                y.len()
            )));
        }
        let dim = x.first().map_or(0, Vec::len);
        if dim == 0 || x.iter().any(|r| r.len() != dim) {
            return Err(ModelError::Data("rows of unequal or zero length".into()));
        }
        if let Some((i, v)) = x.iter().enumerate().find_map(|(i, r)| r.iter().find(|v| !v.is_finite()).map(|v| (i, *v)))
        {
            return Err(ModelError::Data(format!("sample {i} has the value {v}; expected finite features")));
        }
        if y.iter().any(|&v| v != 1.0 && v != -1.0) {
            return Err(ModelError::Data("labels must be +1 or -1".into()));
        }
        if !y.contains(&1.0) || !y.contains(&-1.0) {
            return Err(ModelError::Data("both classes are needed".into()));
        }
        let memberships = match s {
            Some(s) if s.len() == n && s.iter().all(|v| *v > 0.0 && *v <= 1.0) => s.to_vec(),
            Some(_) => return Err(ModelError::Data(format!("expected {n} memberships in (0, 1]"))),
            None => params.membership.memberships(x, y),
        };
        let c: Vec<f64> = memberships.iter().map(|si| si * params.c).collect();
        let mut cache = smo::KernelCache::new(x, params.kernel, params.cache_mb);
        let sol = smo::solve(&mut cache, y, &c, params.eps, params.max_iter)
            .ok_or(ModelError::NotConverged(params.max_iter))?;
        let (mut sv, mut coef) = (Vec::new(), Vec::new());
        for ((a, yi), xi) in sol.alpha.iter().zip(y).zip(x) {
            if *a > 0.0 {
                sv.push(xi.clone());
                coef.push(a * yi);
            }
        }
        let _ = sol.iterations;
        Ok(Self { kernel: params.kernel, sv, coef, rho: sol.rho })
    }

    /// Signed decision value; positive for the +1 class.
    pub fn decision(&self, x: &[f64]) -> f64 {
        self.sv.iter().zip(&self.coef).map(|(s, c)| c * self.kernel.eval(s, x)).sum::<f64>() - self.rho
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_hand_computed_two_point_machine() -> Result<()> {
        // Points ±1 on a line, linear kernel, C large: w = 1, ρ = 0, α = ½ each.
        let x = vec![vec![1.0], vec![-1.0]];
        let y = vec![1.0, -1.0];
        let p = FsvmParams {
            c: 100.0,
            kernel: Kernel::Linear,
            membership: Membership::None,
            eps: 1e-9,
            ..FsvmParams::for_dim(1)
        };
        let m = BinaryFsvm::train(&x, &y, None, &p)?;
        assert!((m.decision(&[0.5]) - 0.5).abs() < 1e-9);
        assert!(m.rho.abs() < 1e-9);
        assert!(m.coef.iter().all(|c| (c.abs() - 0.5).abs() < 1e-9));
        // A membership caps its α at s·C.
        let s = [0.001, 1.0];
        let p2 = FsvmParams { c: 1.0, ..p };
        let m2 = BinaryFsvm::train(&x, &y, Some(&s), &p2)?;
        assert!(m2.coef.iter().all(|c| c.abs() <= 0.001 + 1e-12));
        Ok(())
    }

    #[test]
    fn bad_training_data_is_an_error() {
        let p = FsvmParams::for_dim(1);
        assert!(BinaryFsvm::train(&[vec![1.0], vec![f64::NAN]], &[1.0, -1.0], None, &p).is_err());
        assert!(BinaryFsvm::train(&[vec![1.0], vec![2.0]], &[1.0, 1.0], None, &p).is_err());
        assert!(BinaryFsvm::train(&[vec![1.0]], &[1.0], None, &p).is_err());
        assert!(FsvmParams { c: -1.0, ..p }.validate().is_err());
        assert!(FsvmParams { kernel: Kernel::Rbf { gamma: 0.0 }, ..p }.validate().is_err());
    }

    #[test]
    fn memberships_decay_with_distance() {
        let x = vec![vec![0.0], vec![1.0], vec![10.0], vec![20.0], vec![21.0]];
        let y = vec![1.0, 1.0, 1.0, -1.0, -1.0];
        let s = Membership::LinWang { delta: 0.1 }.memberships(&x, &y);
        // Class +1: centre 11/3; the outlier at 10 has the smallest membership.
        assert!(s[2] < s[1] && s[2] < s[0]);
        assert!((s[2] - (1.0 - (10.0 - 11.0 / 3.0) / ((10.0 - 11.0 / 3.0) + 0.1))).abs() < 1e-12);
        let e = Membership::Exponential { beta: 0.5 }.memberships(&x, &y);
        assert!((e[3] - 2.0 / (1.0 + 0.25f64.exp())).abs() < 1e-12);
        assert!(Membership::None.memberships(&x, &y).iter().all(|&v| v == 1.0));
    }
}
