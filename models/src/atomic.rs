//! Atomic file writes for model files: `fsio`'s (the one implementation,
//! shared with `data`), the error naming the model file. A failed write
//! leaves the old model, never a truncated one.

use std::path::Path;

use crate::{ModelError, Result};

/// Writes `bytes` to `path` atomically; on error the old file is untouched
/// and no temporary file is left behind.
pub(crate) fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    fsio::write_atomic(path, bytes).map_err(|source| ModelError::Io { path: path.into(), source })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_failed_write_names_the_model_file() -> std::result::Result<(), Box<dyn std::error::Error>> {
        let dir = tempfile::tempdir()?;
        let blocked = dir.path().join("config.json");
        std::fs::create_dir_all(blocked.join("x"))?;
        match write_atomic(&blocked, b"{}") {
            Err(ModelError::Io { path, .. }) => assert_eq!(path, blocked),
            other => return Err(format!("expected an I/O error naming the file, got {other:?}").into()),
        }
        Ok(())
    }
}
