use thiserror::Error;

/// Everything that can go wrong with a model file or its metadata.
#[derive(Debug, Error)]
pub enum ModelError {
    /// A file that cannot be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: std::path::PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// A file that is not what it should be (not ONNX, missing metadata, bad config).
    #[error("{path}: {problem}")]
    Format {
        /// The file.
        path: std::path::PathBuf,
        /// What is wrong and what was expected.
        problem: String,
    },
    /// A metadata key that is missing or unusable.
    #[error("model metadata `{key}`: {problem}")]
    Metadata {
        /// The key in `metadata_props`.
        key: String,
        /// What is wrong and what was expected.
        problem: String,
    },
    /// Burn or the ONNX exporter failed.
    #[error("{what}: {problem}")]
    Backend {
        /// What was being done.
        what: &'static str,
        /// The backend's message.
        problem: String,
    },
}
