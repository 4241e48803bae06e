//! Atomic file writes for model files (the `data` crate's rule, without a
//! dependency on `data`): write a temporary file in the target's directory,
//! flush it to disk, rename it over the target. A failed write leaves the old
//! model, never a truncated one.

use std::io::Write;
use std::path::Path;

use crate::{ModelError, Result};

/// Writes `bytes` to `path` atomically; on error the old file is untouched
/// and no temporary file is left behind.
pub(crate) fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    let io = |source| ModelError::Io { path: path.into(), source };
    let name = path.file_name().ok_or_else(|| io(std::io::Error::other("the path names no file")))?;
    let dir = path.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new("."));
    let mut prefix = std::ffi::OsString::from(".");
    prefix.push(name);
    prefix.push(".");
    let mut builder = tempfile::Builder::new();
    builder.prefix(&prefix).suffix(".tmp");
    // Ordinary permissions (0666 less the umask), not the 0600 of a temp file.
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        builder.permissions(std::fs::Permissions::from_mode(0o666));
    }
    let mut tmp = builder.tempfile_in(dir).map_err(io)?;
    tmp.as_file_mut().write_all(bytes).map_err(io)?;
    tmp.as_file_mut().flush().map_err(io)?;
    tmp.as_file().sync_all().map_err(io)?;
    tmp.persist(path).map_err(|e| io(e.error))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn replaces_the_content_and_leaves_no_temp_file_even_when_it_fails()
    -> std::result::Result<(), Box<dyn std::error::Error>> {
        let nanos = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_nanos());
        let dir = std::env::temp_dir().join(format!("weldsight-models-atomic-{}-{nanos}", std::process::id()));
        std::fs::create_dir_all(&dir)?;
        let path = dir.join("meta.json");
        write_atomic(&path, b"a longer first version")?;
        write_atomic(&path, b"second")?;
        assert_eq!(std::fs::read(&path)?, b"second");
        // A non-empty directory in the way: the rename fails, nothing is left.
        let blocked = dir.join("config.json");
        std::fs::create_dir_all(blocked.join("x"))?;
        assert!(matches!(write_atomic(&blocked, b"{}"), Err(ModelError::Io { .. })));
        let mut names: Vec<_> = std::fs::read_dir(&dir)?.filter_map(|e| e.ok()).map(|e| e.file_name()).collect();
        names.sort();
        assert_eq!(names, ["config.json", "meta.json"]);
        std::fs::remove_dir_all(&dir).ok();
        Ok(())
    }
}
