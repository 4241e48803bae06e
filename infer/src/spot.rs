//! The spot-weld station: a nugget capture in, its failure mode out. The
//! model file (JSON, [`SpotEnsemble`]) is loaded and checked once (format
//! version, checksum); each capture goes through the nugget feature chain
//! ([`features::nugget`]) and the fuzzy SVM ensemble with reused buffers.
//! `elapsed_us` times features plus ensemble (decoding excluded).

use std::path::Path;
use std::time::Instant;

use data::capture::{Kind, load_capture};
use features::fit::ellipse::Ellipse;
use features::image::GrayImage;
use features::nugget::{FEATURE_NAMES, NuggetMeasurement, NuggetParams, NuggetScratch, measure_nugget};
use models::fsvm::ensemble::{Prediction, SpotEnsemble};
use serde_json::{Map, Value, json};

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

/// A spot-weld station: one model, buffers reused.
#[derive(Debug)]
pub struct SpotStation {
    model: SpotEnsemble,
    params: NuggetParams,
    scratch: NuggetScratch,
    z: Vec<f64>,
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
        Ok(Self { model, params, scratch: NuggetScratch::new(), z: Vec::new() })
    }

    /// Features and failure mode of one image.
    pub fn classify_image(&mut self, img: &GrayImage) -> Result<(NuggetMeasurement, Prediction)> {
        let m = measure_nugget(img, &self.params, &mut self.scratch)?;
        let p = self.model.predict_with(&m.features, &mut self.z)?;
        Ok((m, p))
    }

    /// Classifies one capture; never fails, a problem becomes an error record.
    pub fn classify(&mut self, path: &Path) -> Record {
        let name = path.display().to_string();
        match self.try_classify(path) {
            Ok(f) => Record::ok(name, f),
            Err(e) => Record::failed(name, e),
        }
    }

    fn try_classify(&mut self, path: &Path) -> Result<Map<String, Value>> {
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
        Ok(fields(&m, &p, elapsed))
    }
}

fn ellipse_json(e: &Ellipse) -> Value {
    json!({ "cx": e.cx, "cy": e.cy, "a": e.a, "b": e.b, "angle_deg": e.angle_deg })
}

/// The record fields of one classified capture.
pub fn fields(m: &NuggetMeasurement, p: &Prediction, elapsed_us: u64) -> Map<String, Value> {
    let mut f = Map::new();
    f.insert("failure_mode".into(), json!(p.mode));
    let votes: Map<String, Value> = p.votes.iter().map(|(k, v)| (k.clone(), json!(v))).collect();
    f.insert("votes".into(), Value::Object(votes));
    let dist: Map<String, Value> = p.distances.iter().map(|(k, v)| (k.clone(), json!(v))).collect();
    f.insert("distances".into(), Value::Object(dist));
    f.insert("outer".into(), ellipse_json(&m.outer));
    f.insert("inner".into(), ellipse_json(&m.inner));
    let feats: Map<String, Value> =
        FEATURE_NAMES.iter().zip(&m.features).map(|(k, v)| (k.to_string(), json!(v))).collect();
    f.insert("features".into(), Value::Object(feats));
    f.insert("elapsed_us".into(), json!(elapsed_us));
    f
}

#[cfg(test)]
mod tests {
    use models::fsvm::FsvmParams;
    use models::fsvm::ensemble::DEFAULT_GROUPS;

    use super::*;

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
