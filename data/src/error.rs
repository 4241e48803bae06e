//! The one error type of the `data` crate: every variant names the file at
//! fault and says what was wrong and what was expected.

use std::path::{Path, PathBuf};

use thiserror::Error;

/// Everything that can go wrong reading or writing weldsight's files.
#[derive(Debug, Error)]
pub enum DataError {
    /// The file system refused a read or a write.
    #[error("cannot read/write {}: {source}", path.display())]
    Io {
        /// The file or directory.
        path: PathBuf,
        /// The operating system's error.
        source: std::io::Error,
    },
    /// An image file could not be decoded, or has no pixels.
    #[error("cannot decode image {}: {problem}", path.display())]
    Decode {
        /// The image file.
        path: PathBuf,
        /// What the decoder found wrong.
        problem: String,
    },
    /// A TOML, JSON or CSV file is malformed or does not follow its schema.
    #[error("cannot parse {}: {problem}", path.display())]
    Parse {
        /// The file.
        path: PathBuf,
        /// The line, column or field at fault and what was expected.
        problem: String,
    },
    /// A calibration parsed but cannot be used.
    #[error("calibration {}: {source}", path.display())]
    Calibration {
        /// The calibration file.
        path: PathBuf,
        /// The validation error, which names the field.
        source: features::FeatureError,
    },
    /// A capture's sidecar has a value outside the schema (FORMATS.md §2).
    #[error("sidecar {}: {problem}", path.display())]
    Sidecar {
        /// The sidecar file.
        path: PathBuf,
        /// The key at fault and what was expected.
        problem: String,
    },
    /// A dataset directory or manifest cannot be used (FORMATS.md §3).
    #[error("dataset {}: {problem}", path.display())]
    Dataset {
        /// The dataset directory or manifest.
        path: PathBuf,
        /// What is wrong and what was expected.
        problem: String,
    },
    /// A capture whose content the algorithm cannot use (no stripe, no joint).
    #[error("{}: {source}", path.display())]
    Features {
        /// The capture.
        path: PathBuf,
        /// The algorithm's error, which names what was not found.
        source: features::FeatureError,
    },
    /// An image could not be encoded for writing.
    #[error("cannot encode image {}: {problem}", path.display())]
    Encode {
        /// The file being written.
        path: PathBuf,
        /// What the encoder found wrong.
        problem: String,
    },
}

impl DataError {
    pub(crate) fn io(path: &Path, source: std::io::Error) -> Self {
        Self::Io { path: path.to_path_buf(), source }
    }

    pub(crate) fn decode(path: &Path, problem: impl Into<String>) -> Self {
        Self::Decode { path: path.to_path_buf(), problem: problem.into() }
    }

    pub(crate) fn parse(path: &Path, problem: impl Into<String>) -> Self {
        Self::Parse { path: path.to_path_buf(), problem: problem.into() }
    }

    pub(crate) fn sidecar(path: &Path, problem: impl Into<String>) -> Self {
        Self::Sidecar { path: path.to_path_buf(), problem: problem.into() }
    }

    pub(crate) fn dataset(path: &Path, problem: impl Into<String>) -> Self {
        Self::Dataset { path: path.to_path_buf(), problem: problem.into() }
    }

    pub(crate) fn encode(path: &Path, problem: impl Into<String>) -> Self {
        Self::Encode { path: path.to_path_buf(), problem: problem.into() }
    }
}

/// Writes `bytes` to `path` atomically ([`crate::write_atomic`]), creating
/// missing parent directories first.
pub(crate) fn write_file(path: &Path, bytes: &[u8]) -> crate::Result<()> {
    crate::write_atomic(path, bytes)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn messages_name_the_file() {
        let e = DataError::sidecar(Path::new("a/b.json"), "unknown kind `foo`");
        assert_eq!(e.to_string(), "sidecar a/b.json: unknown kind `foo`");
        let e = DataError::io(Path::new("x.png"), std::io::ErrorKind::NotFound.into());
        assert!(e.to_string().starts_with("cannot read/write x.png: "), "{e}");
    }
}
