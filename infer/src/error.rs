use std::path::PathBuf;

use thiserror::Error;

/// Everything that can go wrong while running a pipeline on a capture.
#[derive(Debug, Error)]
pub enum InferError {
    /// Reading a capture, calibration or profile failed.
    #[error(transparent)]
    Data(#[from] data::DataError),
    /// The method failed on the capture.
    #[error(transparent)]
    Feature(#[from] features::FeatureError),
    /// No calibration could be found for a capture.
    #[error("capture {path}: no calibration; pass --calib or give the capture a sidecar naming one")]
    NoCalibration {
        /// The capture.
        path: PathBuf,
    },
    /// A calibration that cannot be used (the message names the file and field).
    #[error("{0}")]
    Calibration(String),
    /// A capture whose sidecar says it is of another kind.
    #[error("capture {path}: its sidecar says kind `{found}`, but it was measured as `{expected}`")]
    WrongKind {
        /// The capture.
        path: PathBuf,
        /// Kind asked for.
        expected: &'static str,
        /// Kind in the sidecar.
        found: &'static str,
    },
    /// A spot-weld model that cannot be used.
    #[error("model {path}: {source}")]
    SpotModel {
        /// The model file.
        path: PathBuf,
        /// What is wrong with it.
        source: models::fsvm::ModelError,
    },
    /// A spot-weld model trained on other features than the chain extracts.
    #[error("spot-weld model: its features ({found}) are not the ones weldsight extracts ({expected})")]
    ModelFeatures {
        /// The features the model was trained on.
        found: String,
        /// The features of the nugget chain.
        expected: String,
    },
    /// A spot-weld model file that cannot be read.
    #[error("model {path}: {source}")]
    ModelFile {
        /// The model file.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// A feature vector the model refuses.
    #[error(transparent)]
    Classify(#[from] models::fsvm::ModelError),
    /// A model file or its metadata cannot be used.
    #[error(transparent)]
    Model(#[from] models::ModelError),
    /// The ONNX Runtime library cannot be found or loaded.
    #[error("ONNX Runtime library: {0}")]
    OrtLibrary(String),
    /// ONNX Runtime refused a model or a run.
    #[error("ONNX Runtime: {0}")]
    Ort(String),
    /// A nugget image unlike any the model was trained on.
    #[error(
        "not a nugget this model knows: {far} features lie more than {limit} standard deviations from its training data (`{feature}` = {value:.4} is {z:.1} out); no failure mode is given"
    )]
    OutOfDistribution {
        /// Features far out.
        far: usize,
        /// The limit (standard deviations).
        limit: f64,
        /// The feature furthest out.
        feature: &'static str,
        /// Its value.
        value: f64,
        /// Its standardised value.
        z: f64,
    },
    /// A directory that cannot be evaluated (no truth, or another kind).
    #[error("{0}")]
    Evaluate(String),
    /// A target set with too few usable frames (the problem names the skipped ones).
    #[error("{dir}: {problem}")]
    TargetViews {
        /// The target set's directory.
        dir: PathBuf,
        /// What was found and what is needed.
        problem: String,
    },
    /// The camera calibration's fit failed.
    #[error("calibrating from {dir}: {source}")]
    Calibrate {
        /// The target set's directory.
        dir: PathBuf,
        /// Why the fit failed.
        source: features::FeatureError,
    },
    /// A file that cannot be written or read (a report, a model, a set).
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// A model whose input is not what the preprocessing produces.
    #[error("model {path}: {problem}")]
    ModelShape {
        /// The model file.
        path: PathBuf,
        /// The shapes found and expected.
        problem: String,
    },
    /// A motion computation failed (reconstruction, grinding path, kinematics).
    #[error(transparent)]
    Motion(#[from] motion::MotionError),
}
