use thiserror::Error;

/// Everything that can go wrong while training, evaluating or reporting
/// (the crate's one error enum: the alignment CNN, the spot-weld ensemble,
/// the demo).
#[derive(Debug, Error)]
pub enum TrainError {
    /// The dataset cannot be read.
    #[error(transparent)]
    Data(#[from] data::DataError),
    /// The model cannot be built, saved or exported.
    #[error(transparent)]
    Model(#[from] models::ModelError),
    /// The spot-weld ensemble cannot be trained, saved or run.
    #[error(transparent)]
    Fsvm(#[from] models::fsvm::ModelError),
    /// A pipeline, an evaluation or a report of `infer` failed.
    #[error(transparent)]
    Infer(#[from] infer::InferError),
    /// A dataset that cannot train the model (empty, one class, unknown labels).
    #[error("dataset {path}: {problem}")]
    Dataset {
        /// The dataset directory.
        path: std::path::PathBuf,
        /// What is wrong and what was expected.
        problem: String,
    },
    /// A training parameter outside its range.
    #[error("parameter `{name}`: {problem}")]
    Param {
        /// The parameter (the CLI option's name).
        name: &'static str,
        /// What is wrong and what was expected.
        problem: String,
    },
    /// An output (model, report) that cannot be written.
    #[error("cannot write the {what} {path}: {source}")]
    Write {
        /// What the file is (`model`, `report`).
        what: &'static str,
        /// The file.
        path: std::path::PathBuf,
        /// The cause (it names the file too).
        source: data::DataError,
    },
    /// A file that cannot be written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: std::path::PathBuf,
        /// The cause.
        source: std::io::Error,
    },
}
