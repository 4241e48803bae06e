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
        infer::report::spot::SpotReport {
            data: self.data.clone(),
            model: self.model.clone(),
            captures: self.captures,
            confusion: conf(&self.confusion),
            plain: self.plain.as_ref().map(conf),
            label_noise: self.label_noise.clone(),
            salt_pepper: self.salt_pepper.clone(),
        }
        .html()
    }
}
