//! Fuzzy memberships `s_i ∈ (0, 1]` of the training samples: how much each
//! sample's slack is penalised (C_i = s_i·C). Lin & Wang (IEEE TNN 2002):
//! `s_i = 1 − d_i / (r + δ)`, with `d_i` the distance of the sample to its
//! class centre and `r` the largest such distance in the class. Batuwita &
//! Palade (IEEE TFS 2010), exponential decay: `s_i = 2 / (1 + exp(β d_i))`.
//! Outliers far from their class (label noise, salt-and-pepper features) get
//! small memberships and so little say in the hyperplane.

use serde::{Deserialize, Serialize};

/// Smallest membership handed to the solver (keeps every box non-empty).
pub const MIN_MEMBERSHIP: f64 = 1e-3;

/// How memberships are assigned.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "kebab-case")]
pub enum Membership {
    /// Every `s_i = 1`: the plain SVM.
    None,
    /// Lin & Wang's linear decay with the class-centre distance.
    LinWang {
        /// δ > 0, keeps the farthest sample's membership above 0.
        delta: f64,
    },
    /// Batuwita & Palade's exponential decay.
    Exponential {
        /// β ∈ (0, 1]: decay per unit distance.
        beta: f64,
    },
}

impl Membership {
    /// Checks the parameters.
    pub fn validate(&self) -> Result<(), String> {
        match *self {
            Membership::None => Ok(()),
            Membership::LinWang { delta } if !(delta > 0.0 && delta.is_finite()) => {
                Err(format!("membership delta: expected a positive number, got {delta}"))
            }
            Membership::Exponential { beta } if !(beta > 0.0 && beta <= 1.0) => {
                Err(format!("membership beta: expected in (0, 1], got {beta}"))
            }
            _ => Ok(()),
        }
    }

    /// Memberships of samples `x` with labels `y` (±1), in `(0, 1]`.
    pub fn memberships(&self, x: &[Vec<f64>], y: &[f64]) -> Vec<f64> {
        if *self == Membership::None {
            return vec![1.0; x.len()];
        }
        let dim = x.first().map_or(0, Vec::len);
        let mut s = vec![1.0; x.len()];
        for class in [1.0, -1.0] {
            let members: Vec<usize> = (0..x.len()).filter(|&i| y.get(i) == Some(&class)).collect();
            if members.is_empty() {
                continue;
            }
            let mut centre = vec![0.0; dim];
            for &i in &members {
                for (c, v) in centre.iter_mut().zip(&x[i]) {
                    *c += v / members.len() as f64;
                }
            }
            let dist: Vec<f64> = members
                .iter()
                .map(|&i| x[i].iter().zip(&centre).map(|(a, b)| (a - b) * (a - b)).sum::<f64>().sqrt())
                .collect();
            let r = dist.iter().copied().fold(0.0, f64::max);
            for (&i, &d) in members.iter().zip(&dist) {
                let v = match *self {
                    Membership::None => 1.0,
                    Membership::LinWang { delta } => 1.0 - d / (r + delta),
                    Membership::Exponential { beta } => 2.0 / (1.0 + (beta * d).exp()),
                };
                if let Some(si) = s.get_mut(i) {
                    *si = v.clamp(MIN_MEMBERSHIP, 1.0);
                }
            }
        }
        s
    }
}
