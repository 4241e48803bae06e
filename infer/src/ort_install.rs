//! Installing the ONNX Runtime library when [`find_ort_library`] finds none
//! (the demo's first run on a fresh machine): `python3 -m pip install
//! onnxruntime==1.31.1`, else `pip download` of the wheel into weldsight's
//! cache directory and unzipping the one library out of it (a wheel is a
//! zip file; Python's `zipfile` reads it, so no zip crate is needed for one
//! file). Every step is said on `say` before it runs.

use std::io::Write;
use std::path::PathBuf;
use std::process::Command;

use crate::align::{ORT_LIB_FILE, ORT_VERSION, find_ort_library, ort_cache_dir};
use crate::{InferError, Result};

fn lib_err(problem: String) -> InferError {
    InferError::OrtLibrary(problem)
}

/// Finds the ONNX Runtime library, or installs it (see the module doc),
/// saying on `say` what it does. An error names the step that failed and
/// what to do instead (`--ort-lib`).
pub fn ensure_ort_library(say: &mut dyn Write) -> Result<PathBuf> {
    if let Ok(p) = find_ort_library(None) {
        return Ok(p);
    }
    let spec = format!("onnxruntime=={ORT_VERSION}");
    let io = |e: std::io::Error| lib_err(format!("writing the installer's messages: {e}"));
    writeln!(say, "ONNX Runtime {ORT_VERSION} not found; installing it: python3 -m pip install {spec}").map_err(io)?;
    let ok = Command::new("python3").args(["-m", "pip", "install", "--quiet", &spec]).status();
    if ok.is_ok_and(|s| s.success())
        && let Ok(p) = find_ort_library(None)
    {
        return Ok(p);
    }
    let cache = ort_cache_dir().ok_or_else(|| lib_err("no cache directory (HOME is not set)".into()))?;
    std::fs::create_dir_all(&cache).map_err(|e| lib_err(format!("creating {}: {e}", cache.display())))?;
    writeln!(say, "pip install failed; downloading the wheel into {} and unpacking {ORT_LIB_FILE}", cache.display())
        .map_err(io)?;
    let status = Command::new("python3")
        .args(["-m", "pip", "download", "--quiet", &spec, "--no-deps", "--only-binary=:all:", "-d"])
        .arg(&cache)
        .status()
        .map_err(|e| lib_err(format!("running python3 -m pip download: {e}")))?;
    if !status.success() {
        return Err(lib_err(format!("could not download {spec} with pip; install it yourself or pass --ort-lib")));
    }
    let script = format!(
        "import zipfile,glob,sys,os\nw=sorted(glob.glob(os.path.join(sys.argv[1],'onnxruntime-{ORT_VERSION}-*.whl')))[0]\n\
         z=zipfile.ZipFile(w)\nopen(os.path.join(sys.argv[1],'{ORT_LIB_FILE}'),'wb').write(z.read('onnxruntime/capi/{ORT_LIB_FILE}'))\n"
    );
    let status = Command::new("python3")
        .args(["-c", &script])
        .arg(&cache)
        .status()
        .map_err(|e| lib_err(format!("running python3 to unpack the wheel: {e}")))?;
    if !status.success() {
        return Err(lib_err(format!("could not unpack {ORT_LIB_FILE} from the wheel in {}", cache.display())));
    }
    find_ort_library(None)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// With the library findable (CI installs the wheel), nothing is
    /// installed and nothing is said; the path found is an ELF library.
    #[test]
    fn a_findable_library_is_returned_without_installing() -> std::result::Result<(), Box<dyn std::error::Error>> {
        let Ok(expected) = find_ort_library(None) else {
            // No library on this machine: the installer would run pip,
            // which a unit test must not do. CI has the library.
            assert!(std::env::var_os("CI").is_none(), "CI installs onnxruntime {ORT_VERSION}");
            return Ok(());
        };
        let mut said = Vec::new();
        let p = ensure_ort_library(&mut said)?;
        assert_eq!(p, expected);
        assert!(said.is_empty(), "{}", String::from_utf8_lossy(&said));
        crate::align::check_library(&p, "test")?;
        Ok(())
    }
}
