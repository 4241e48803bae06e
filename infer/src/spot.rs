//! The spot-weld station: a nugget capture in, its failure mode out. The
//! model file (JSON, [`SpotEnsemble`]) is loaded and checked once (format
//! version, checksum); each capture goes through the nugget feature chain
//! ([`features::nugget`]) and the fuzzy SVM ensemble with reused buffers.
//! `elapsed_us` times features plus ensemble (decoding excluded). With an
//! overlay directory ([`SpotStation::with_overlay`]) each classified capture
//! is drawn there (ellipses and the fusion zone's edge points,
//! [`crate::overlay`]); a failed write keeps the record.

use std::collections::BTreeMap;
use std::path::Path;
use std::time::Instant;

use data::capture::{Kind, load_capture};
use features::fit::ellipse::Ellipse;
use features::image::GrayImage;
use features::nugget::{FEATURE_NAMES, NuggetMeasurement, NuggetParams, NuggetScratch, measure_nugget};
use models::fsvm::ensemble::{Prediction, SpotEnsemble};
use serde::Serialize;

use crate::overlay::{OverlaySink, draw_nugget};
use crate::record::Record;
use crate::{InferError, Result};

/// Columns of spot records in the table.
pub const SPOT_COLUMNS: &[&str] = &["failure_mode", "elapsed_us"];

/// Loads and checks a model file.
pub fn load_model(path: &Path) -> Result<SpotEnsemble> {
    let text =
        std::fs::read_to_string(path).map_err(|source| InferError::ModelFile { path: path.to_path_buf(), source })?;
    SpotEnsemble::from_json(&text).map_err(|source| InferError::SpotModel { path: path.to_path_buf(), source })
}

/// A feature further than this many training standard deviations from the
/// training mean is far out (simulated nuggets, shift 0 and 1, against a
/// shift-0 model: the second-furthest feature at most 3.2).
pub const OOD_MAX_Z: f64 = 8.0;
/// This many far-out features mark an image the model was not trained on.
pub const OOD_MIN_FEATURES: usize = 2;

/// When at least [`OOD_MIN_FEATURES`] standardised features are beyond
/// [`OOD_MAX_Z`]: how many, and the index and value of the furthest.
pub fn out_of_distribution(z: &[f64]) -> Option<(usize, usize, f64)> {
    let far = z.iter().filter(|z| !(z.abs() <= OOD_MAX_Z)).count();
    let (i, &worst) = z.iter().enumerate().max_by(|a, b| a.1.abs().total_cmp(&b.1.abs()))?;
    (far >= OOD_MIN_FEATURES).then_some((far, i, worst))
}

/// A spot-weld station: one model, buffers reused.
#[derive(Debug)]
pub struct SpotStation {
    model: SpotEnsemble,
    params: NuggetParams,
    scratch: NuggetScratch,
    z: Vec<f64>,
    overlay: OverlaySink,
}

impl SpotStation {
    /// A station for a loaded model.
    pub fn new(model: SpotEnsemble, params: NuggetParams) -> Result<Self> {
        params.validate()?;
        if model.feature_names.iter().map(String::as_str).ne(FEATURE_NAMES.iter().copied()) {
            return Err(InferError::ModelFeatures {
                found: model.feature_names.join(", "),
                expected: FEATURE_NAMES.join(", "),
            });
        }
        Ok(Self { model, params, scratch: NuggetScratch::new(), z: Vec::new(), overlay: OverlaySink::default() })
    }

    /// Draws each classified capture into `dir` (`<stem>.png`, [`crate::overlay`]).
    pub fn with_overlay(mut self, dir: Option<&Path>) -> Self {
        self.overlay = OverlaySink::new(dir);
        self
    }

    /// The overlays that could not be written since the last call, one sentence each.
    pub fn take_overlay_errors(&mut self) -> Vec<String> {
        self.overlay.take_errors()
    }

    /// Features and failure mode of one image. An image with at least
    /// [`OOD_MIN_FEATURES`] features further than [`OOD_MAX_Z`] training
    /// standard deviations out is refused: it is not a nugget the model
    /// knows, and any class would be a guess. (One feature alone may be far
    /// out on a real nugget where the training data hardly varied it.)
    pub fn classify_image(&mut self, img: &GrayImage) -> Result<(NuggetMeasurement, Prediction)> {
        let m = measure_nugget(img, &self.params, &mut self.scratch)?;
        let p = self.model.predict_with(&m.features, &mut self.z)?;
        // `predict_with` leaves the standardised features in `z`.
        if let Some((far, i, z)) = out_of_distribution(&self.z) {
            return Err(InferError::OutOfDistribution {
                far,
                limit: OOD_MAX_Z,
                feature: FEATURE_NAMES.get(i).copied().unwrap_or("?"),
                value: m.features.get(i).copied().unwrap_or(f64::NAN),
                z,
            });
        }
        Ok((m, p))
    }

    /// Classifies one capture; never fails, a problem becomes an error record.
    pub fn classify(&mut self, path: &Path) -> Record<NuggetResult> {
        Record::new(path.display().to_string(), self.try_classify(path))
    }

    fn try_classify(&mut self, path: &Path) -> Result<NuggetResult> {
        let capture = load_capture(path)?;
        if let Some(sc) = &capture.sidecar
            && sc.kind != Kind::Nugget
        {
            return Err(InferError::WrongKind {
                path: path.to_path_buf(),
                expected: Kind::Nugget.as_str(),
                found: sc.kind.as_str(),
            });
        }
        let t = Instant::now();
        let (m, p) = self.classify_image(&capture.image)?;
        let elapsed = t.elapsed().as_micros() as u64;
        self.overlay.draw(path, || {
            let mut edge = Vec::new();
            self.scratch.fusion_edge_points(&mut edge);
            draw_nugget(&capture.image, &m.outer, &m.inner, &edge)
        });
        Ok(NuggetResult::new(&m, &p, elapsed))
    }
}

/// An ellipse as results give it (px, degrees; `a >= b`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct EllipseResult {
    /// Centre column (px).
    pub cx: f64,
    /// Centre row (px).
    pub cy: f64,
    /// Semi-major axis (px).
    pub a: f64,
    /// Semi-minor axis (px).
    pub b: f64,
    /// Angle of the major axis (degrees).
    pub angle_deg: f64,
}

impl From<&Ellipse> for EllipseResult {
    fn from(e: &Ellipse) -> Self {
        Self { cx: e.cx, cy: e.cy, a: e.a, b: e.b, angle_deg: e.angle_deg }
    }
}

/// A nugget's failure mode, with the ensemble's votes and the features.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct NuggetResult {
    /// The winning failure mode.
    pub failure_mode: String,
    /// Every mode's vote.
    pub votes: BTreeMap<String, f64>,
    /// Signed distance to each group's hyperplane.
    pub distances: BTreeMap<String, f64>,
    /// The nugget's outer ellipse.
    pub outer: EllipseResult,
    /// The nugget's inner ellipse.
    pub inner: EllipseResult,
    /// The feature vector, by name.
    pub features: BTreeMap<String, f64>,
    /// Time of features and ensemble (µs).
    pub elapsed_us: u64,
}

impl NuggetResult {
    /// The result of one classified nugget.
    pub fn new(m: &NuggetMeasurement, p: &Prediction, elapsed_us: u64) -> Self {
        Self {
            failure_mode: p.mode.clone(),
            votes: p.votes.iter().cloned().collect(),
            distances: p.distances.iter().cloned().collect(),
            outer: (&m.outer).into(),
            inner: (&m.inner).into(),
            features: FEATURE_NAMES.iter().zip(&m.features).map(|(k, v)| (k.to_string(), *v)).collect(),
            elapsed_us,
        }
    }
}

#[cfg(test)]
mod tests {
    use models::fsvm::FsvmParams;
    use models::fsvm::ensemble::DEFAULT_GROUPS;

    use super::*;

    /// Hand-computed: one feature far out is a real nugget the training
    /// hardly varied; two are an image the model does not know.
    #[test]
    fn two_far_features_mark_an_image_the_model_does_not_know() {
        assert_eq!(out_of_distribution(&[0.5, -3.2, 37.6, 1.0]), None);
        assert_eq!(out_of_distribution(&[0.5, -9.0, 37.6, 1.0]), Some((2, 2, 37.6)));
        assert_eq!(out_of_distribution(&[-40.0, 8.5, 0.0]), Some((2, 0, -40.0)));
        assert_eq!(out_of_distribution(&[8.0, -8.0]), None, "the limit itself is inside");
        assert_eq!(out_of_distribution(&[]), None);
    }

    /// A model trained on another feature set (here two made-up features) is
    /// refused with an error naming both feature lists, not a calibration error.
    #[test]
    fn a_model_of_other_features_is_refused() -> std::result::Result<(), Box<dyn std::error::Error>> {
        let modes = ["deformed", "skidding", "normal", "expulsion", "blowhole", "pitting", "crack"];
        let (mut x, mut y) = (Vec::new(), Vec::new());
        for (i, m) in modes.iter().enumerate() {
            for j in 0..4 {
                x.push(vec![i as f64 + 0.1 * j as f64, (i * i) as f64 - 0.2 * j as f64]);
                y.push(m.to_string());
            }
        }
        let model = SpotEnsemble::train(&x, &y, &["width", "height"], &DEFAULT_GROUPS, &FsvmParams::for_dim(2))?;
        match SpotStation::new(model, NuggetParams::default()) {
            Err(InferError::ModelFeatures { found, expected }) => {
                assert_eq!(found, "width, height");
                assert!(expected.starts_with("centre_offset_e, "), "{expected}");
                Ok(())
            }
            other => Err(format!("expected a feature mismatch, got {other:?}").into()),
        }
    }
}
