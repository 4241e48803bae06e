//! Feature standardisation `(x − mean) / std`, fitted on the training set
//! and stored with the model. A constant feature gets std 1.

use serde::{Deserialize, Serialize};

/// Per-feature mean and standard deviation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Standardizer {
    /// Means.
    pub mean: Vec<f64>,
    /// Standard deviations (population), 1 where a feature is constant.
    pub std: Vec<f64>,
}

/// A standard deviation below this is taken as a constant feature.
const MIN_STD: f64 = 1e-12;

impl Standardizer {
    /// Fits on rows of equal length; `None` for no rows.
    pub fn fit(x: &[Vec<f64>]) -> Option<Self> {
        let n = x.len();
        let dim = x.first()?.len();
        let mut mean = vec![0.0; dim];
        for row in x {
            for (m, v) in mean.iter_mut().zip(row) {
                *m += v / n as f64;
            }
        }
        let mut var = vec![0.0; dim];
        for row in x {
            for ((s, v), m) in var.iter_mut().zip(row).zip(&mean) {
                *s += (v - m) * (v - m) / n as f64;
            }
        }
        let std = var.into_iter().map(|v| if v.sqrt() > MIN_STD { v.sqrt() } else { 1.0 }).collect();
        Some(Self { mean, std })
    }

    /// Standardises one row into `out`.
    pub fn transform_into(&self, x: &[f64], out: &mut Vec<f64>) {
        out.clear();
        out.extend(x.iter().zip(&self.mean).zip(&self.std).map(|((v, m), s)| (v - m) / s));
    }

    /// Standardises one row.
    pub fn transform(&self, x: &[f64]) -> Vec<f64> {
        let mut out = Vec::with_capacity(x.len());
        self.transform_into(x, &mut out);
        out
    }
}
