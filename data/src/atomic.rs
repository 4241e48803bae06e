//! Atomic file writes: every file weldsight writes goes to a temporary file in
//! the target's directory, is flushed to disk, then renamed over the target,
//! so that a full disk or a crash leaves either the old file or the new one,
//! never a truncated mix (issue 21). The write itself is `fsio`'s (shared
//! with `models`); this module names the path in a [`DataError`].

use std::path::Path;

use crate::{DataError, Result};

/// Writes `bytes` to `path` atomically, creating missing parent directories
/// first. On any error the old file (if any) is left as it was and no
/// temporary file is left behind.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    fsio::write_atomic(path, bytes).map_err(|e| DataError::io(path, e))
}

/// Like [`write_atomic`], but `fill` writes the content into the temporary
/// file (for encoders that stream). An error from `fill` aborts the write:
/// the temporary file is removed and the target is untouched.
pub fn write_atomic_with(path: &Path, fill: impl FnOnce(&mut std::fs::File) -> std::io::Result<()>) -> Result<()> {
    fsio::write_atomic_with(path, fill).map_err(|e| DataError::io(path, e))
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::Write;
    use std::path::PathBuf;

    type TestResult = std::result::Result<(), Box<dyn std::error::Error>>;

    fn temp_dir(tag: &str) -> std::io::Result<PathBuf> {
        crate::test_util::temp_dir(&format!("atomic-{tag}"))
    }

    fn entries(dir: &Path) -> std::io::Result<Vec<String>> {
        let mut names: Vec<String> = std::fs::read_dir(dir)?
            .map(|e| e.map(|e| e.file_name().to_string_lossy().into_owned()))
            .collect::<std::io::Result<_>>()?;
        names.sort();
        Ok(names)
    }

    #[test]
    fn a_write_that_fails_midway_leaves_the_old_file_and_no_temp_file() -> TestResult {
        let dir = temp_dir("fail")?;
        let path = dir.join("model.json");
        std::fs::write(&path, b"the old model, complete")?;
        // The writer dies after half the content, as a full disk would.
        let r = write_atomic_with(&path, |f| {
            f.write_all(b"the new mo")?;
            Err(std::io::Error::other("No space left on device"))
        });
        let e = r.err().map(|e| e.to_string()).unwrap_or_default();
        assert!(e.contains("model.json") && e.contains("No space left"), "{e}");
        assert_eq!(std::fs::read(&path)?, b"the old model, complete");
        assert_eq!(entries(&dir)?, ["model.json"]);
        std::fs::remove_dir_all(&dir).ok();
        Ok(())
    }

    #[test]
    fn a_target_that_cannot_be_replaced_leaves_no_temp_file() -> TestResult {
        let dir = temp_dir("dir")?;
        // A non-empty directory where the file should go: the rename fails.
        let target = dir.join("out.png");
        std::fs::create_dir_all(target.join("inside"))?;
        assert!(matches!(write_atomic(&target, b"png"), Err(DataError::Io { .. })));
        assert_eq!(entries(&dir)?, ["out.png"]);
        assert!(target.join("inside").is_dir());
        std::fs::remove_dir_all(&dir).ok();
        Ok(())
    }

    #[test]
    fn a_successful_write_replaces_the_content_and_creates_parents() -> TestResult {
        let dir = temp_dir("ok")?;
        let path = dir.join("a/b/c.toml");
        write_atomic(&path, b"first, and longer than the second")?;
        write_atomic(&path, b"second")?;
        assert_eq!(std::fs::read(&path)?, b"second");
        assert_eq!(entries(&dir.join("a/b"))?, ["c.toml"]);
        #[cfg(unix)]
        {
            use std::os::unix::fs::PermissionsExt;
            let plain = dir.join("plain");
            std::fs::write(&plain, b"x")?;
            let mode = |p: &Path| std::fs::metadata(p).map(|m| m.permissions().mode() & 0o777);
            assert_eq!(mode(&path)?, mode(&plain)?, "the permissions of a plain write, not a temp file's 0600");
        }
        std::fs::remove_dir_all(&dir).ok();
        Ok(())
    }
}
