//! The spot-weld evaluation report, drawn by [`infer::report::spot`]; this
//! module keeps the report's fields in [`crate::spot`]'s types.

use serde::Serialize;

use crate::spot::{Confusion, NoisePoint};

/// Everything the report shows.
#[derive(Debug, Clone, Serialize)]
pub struct SpotReport {
    /// The evaluated directory.
    pub data: String,
    /// The model file.
    pub model: String,
    /// Captures evaluated, and captures whose features failed.
    pub captures: (usize, usize),
    /// The model's confusion matrix.
    pub confusion: Confusion,
    /// The plain SVM trained on the same data, when a training set was given.
    pub plain: Option<Confusion>,
    /// Accuracy against label noise.
    pub label_noise: Vec<NoisePoint>,
    /// Accuracy against salt-and-pepper noise.
    pub salt_pepper: Vec<NoisePoint>,
}

impl SpotReport {
    /// The HTML page ([`infer::report::spot::SpotReport::html`]).
    pub fn html(&self) -> String {
        let conf =
            |c: &Confusion| infer::evaluate::metrics::Confusion { classes: c.modes.clone(), counts: c.counts.clone() };
        let curve = |v: &[NoisePoint]| -> Vec<infer::report::spot::NoisePoint> {
            v.iter().map(|p| infer::report::spot::NoisePoint { level: p.level, fsvm: p.fsvm, svm: p.svm }).collect()
        };
        infer::report::spot::SpotReport {
            data: self.data.clone(),
            model: self.model.clone(),
            captures: self.captures,
            confusion: conf(&self.confusion),
            plain: self.plain.as_ref().map(conf),
            label_noise: curve(&self.label_noise),
            salt_pepper: curve(&self.salt_pepper),
        }
        .html()
    }
}
