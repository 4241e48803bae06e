//! Atomic file writes, the one implementation that `data` (captures,
//! calibrations, reports) and `models` (model files) both use: write a
//! temporary file in the target's directory, flush it to disk, rename it
//! over the target, so that a full disk or a crash leaves either the old
//! file or the new one, never a truncated mix.
//!
//! Why a crate of its own: `models` depends on no workspace crate but
//! `features` (pure algorithms, no file I/O), and `data` does not depend on
//! `models`; this is the bottom both can stand on. Errors are plain
//! [`std::io::Error`]s; each caller names the path in its own error type.
//! The temporary file and the rename are [`tempfile`]'s.

use std::fs::File;
use std::io::Write;
use std::path::Path;

/// Writes the content that `fill` produces to `path` atomically, creating
/// missing parent directories first. On any error (of `fill` too) the old
/// file, if any, is left as it was and no temporary file is left behind.
/// The new file gets ordinary permissions (0666 less the umask on Unix),
/// not the 0600 of a temporary file.
pub fn write_atomic_with(path: &Path, fill: impl FnOnce(&mut File) -> std::io::Result<()>) -> std::io::Result<()> {
    let name = path.file_name().ok_or_else(|| std::io::Error::other("the path names no file"))?;
    let dir = match path.parent().filter(|p| !p.as_os_str().is_empty()) {
        Some(parent) => {
            std::fs::create_dir_all(parent)?;
            parent
        }
        None => Path::new("."),
    };
    let mut prefix = std::ffi::OsString::from(".");
    prefix.push(name);
    prefix.push(".");
    let mut builder = tempfile::Builder::new();
    builder.prefix(&prefix).suffix(".tmp");
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        builder.permissions(std::fs::Permissions::from_mode(0o666));
    }
    let mut tmp = builder.tempfile_in(dir)?;
    fill(tmp.as_file_mut())?;
    tmp.as_file_mut().flush()?;
    tmp.as_file().sync_all()?;
    tmp.persist(path).map_err(|e| e.error)?;
    Ok(())
}

/// [`write_atomic_with`] of a byte string.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    write_atomic_with(path, |f| f.write_all(bytes))
}

#[cfg(test)]
mod tests {
    use super::*;

    type TestResult = std::result::Result<(), Box<dyn std::error::Error>>;

    fn names(dir: &Path) -> std::io::Result<Vec<String>> {
        let mut n: Vec<String> =
            std::fs::read_dir(dir)?.filter_map(|e| e.ok()).map(|e| e.file_name().to_string_lossy().into()).collect();
        n.sort();
        Ok(n)
    }

    #[test]
    fn replaces_the_content_and_creates_missing_parents() -> TestResult {
        let dir = tempfile::tempdir()?;
        let path = dir.path().join("a").join("b").join("meta.json");
        write_atomic(&path, b"a longer first version")?;
        write_atomic(&path, b"second")?;
        assert_eq!(std::fs::read(&path)?, b"second");
        assert_eq!(names(&dir.path().join("a").join("b"))?, ["meta.json"]);
        Ok(())
    }

    #[test]
    fn a_failed_fill_or_rename_leaves_the_old_file_and_no_temp_file() -> TestResult {
        let dir = tempfile::tempdir()?;
        let path = dir.path().join("model.json");
        write_atomic(&path, b"old")?;
        let e = write_atomic_with(&path, |f| {
            f.write_all(b"the new mo")?;
            Err(std::io::Error::other("disk full"))
        });
        assert!(e.is_err());
        assert_eq!(std::fs::read(&path)?, b"old");
        // A non-empty directory in the way: the rename fails, nothing is left.
        let blocked = dir.path().join("config.json");
        std::fs::create_dir_all(blocked.join("x"))?;
        assert!(write_atomic(&blocked, b"{}").is_err());
        assert_eq!(names(dir.path())?, ["config.json", "model.json"]);
        Ok(())
    }

    #[test]
    fn a_path_without_a_file_name_is_an_error() {
        assert!(write_atomic(Path::new("/"), b"x").is_err());
    }

    #[cfg(unix)]
    #[test]
    fn the_new_file_has_the_permissions_of_a_plain_write() -> TestResult {
        use std::os::unix::fs::PermissionsExt;
        let dir = tempfile::tempdir()?;
        let (path, plain) = (dir.path().join("calib.toml"), dir.path().join("plain"));
        write_atomic(&path, b"x")?;
        std::fs::write(&plain, b"x")?;
        let mode = |p: &Path| std::fs::metadata(p).map(|m| m.permissions().mode() & 0o777);
        assert_eq!(mode(&path)?, mode(&plain)?, "not a temp file's 0600");
        Ok(())
    }
}
