use thiserror::Error;

/// Everything that can go wrong while training or reporting.
#[derive(Debug, Error)]
pub enum TrainError {
    /// The dataset cannot be read.
    #[error(transparent)]
    Data(#[from] data::DataError),
    /// The model cannot be built, saved or exported.
    #[error(transparent)]
    Model(#[from] models::ModelError),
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
    /// A file that cannot be written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: std::path::PathBuf,
        /// The cause.
        source: std::io::Error,
    },
}
