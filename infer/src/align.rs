//! The alignment CNN in the station: an exported ONNX model (from `weldsight
//! export align`) run by ONNX Runtime through `ort` (`load-dynamic`); Burn is
//! not linked.
//!
//! The model file alone is enough: its `metadata_props` give the input size,
//! pitches, line width, stripe extractor and normalisation
//! ([`models::align_meta::AlignMeta`]), and the preprocessing is rebuilt
//! from them. The input's shape in the graph must be `[batch, 1, rows, cols]`
//! as the metadata says, or the model is refused.
//!
//! The ONNX Runtime library (1.31.1, from the `onnxruntime` wheel) is looked
//! for in this order: `--ort-lib`, `ORT_DYLIB_PATH`, the Python package
//! `onnxruntime` (`python3`), weldsight's cache directory. `ort` panics when
//! the library cannot be loaded, so the file is checked first (exists, is an
//! ELF shared object) and a clear error returned instead.

use std::path::{Path, PathBuf};
use std::time::Instant;

use data::align::AlignPreprocessor;
use features::align_input::{AlignInputParams, StripeSource};
use features::butt_joint::JointLabel;
use models::align_meta::AlignMeta;
use models::onnx_props::read_metadata_props;
use ort::session::Session;
use ort::value::TensorRef;
use serde::Serialize;

use crate::record::Record;
use crate::{InferError, Result};

/// The ONNX Runtime version `ort` 2.0.0-rc.15 is built for (API 31).
pub const ORT_VERSION: &str = "1.31.1";
/// The library's file name in the wheel (`onnxruntime/capi/`).
pub const ORT_LIB_FILE: &str = "libonnxruntime.so.1.31.1";
/// Environment variable naming the library (as `ort` reads it).
pub const ORT_ENV: &str = "ORT_DYLIB_PATH";
/// Table columns of `infer align` records.
pub const ALIGN_COLUMNS: &[&str] = &["class", "p_misaligned", "elapsed_us"];

/// weldsight's cache directory of the library: `$XDG_CACHE_HOME` or `~/.cache`, `/weldsight/onnxruntime-1.31.1`.
pub fn ort_cache_dir() -> Option<PathBuf> {
    let base = std::env::var_os("XDG_CACHE_HOME")
        .map(PathBuf::from)
        .or_else(|| std::env::var_os("HOME").map(|h| PathBuf::from(h).join(".cache")))?;
    Some(base.join("weldsight").join(format!("onnxruntime-{ORT_VERSION}")))
}

/// The library inside an installed Python `onnxruntime` package, if `python3` has one.
pub fn python_ort_library() -> Option<PathBuf> {
    let out = std::process::Command::new("python3")
        .args(["-c", "import onnxruntime, os; print(os.path.dirname(onnxruntime.__file__))"])
        .stderr(std::process::Stdio::null())
        .output()
        .ok()?;
    if !out.status.success() {
        return None;
    }
    let dir = PathBuf::from(String::from_utf8_lossy(&out.stdout).trim());
    let lib = dir.join("capi").join(ORT_LIB_FILE);
    lib.is_file().then_some(lib)
}

/// Finds the library: `explicit`, then `ORT_DYLIB_PATH`, then the Python
/// package, then the cache. An explicit path or variable that is set but
/// wrong is an error (it is not silently skipped).
pub fn find_ort_library(explicit: Option<&Path>) -> Result<PathBuf> {
    if let Some(p) = explicit {
        check_library(p, "--ort-lib")?;
        return Ok(p.to_path_buf());
    }
    if let Some(p) = std::env::var_os(ORT_ENV).filter(|v| !v.is_empty()) {
        let p = PathBuf::from(p);
        check_library(&p, ORT_ENV)?;
        return Ok(p);
    }
    if let Some(p) = python_ort_library() {
        return Ok(p);
    }
    if let Some(p) = ort_cache_dir().map(|d| d.join(ORT_LIB_FILE)).filter(|p| p.is_file()) {
        return Ok(p);
    }
    Err(InferError::OrtLibrary(format!(
        "{ORT_LIB_FILE} not found (searched --ort-lib, {ORT_ENV}, the python3 package `onnxruntime`, {}); \
         install it with `python3 -m pip install onnxruntime=={ORT_VERSION}` or pass --ort-lib PATH",
        ort_cache_dir().map_or("the cache".into(), |d| d.display().to_string())
    )))
}

/// Checks that `path` is an ELF shared object before `ort` tries (and panics).
pub fn check_library(path: &Path, from: &str) -> Result<()> {
    let mut head = [0u8; 4];
    let ok = std::fs::File::open(path).and_then(|mut f| std::io::Read::read_exact(&mut f, &mut head));
    match ok {
        Err(e) => Err(InferError::OrtLibrary(format!("{} (from {from}): {e}", path.display()))),
        Ok(()) if head != *b"\x7fELF" => Err(InferError::OrtLibrary(format!(
            "{} (from {from}) is not a shared library; expected {ORT_LIB_FILE} from the onnxruntime {ORT_VERSION} wheel",
            path.display()
        ))),
        Ok(()) => Ok(()),
    }
}

/// The process's ONNX Runtime environment and the library it loaded: ONNX
/// Runtime allows one environment per process, so it is built once and shared.
static ENVIRONMENT: std::sync::OnceLock<std::result::Result<(PathBuf, ort::environment::Environment), String>> =
    std::sync::OnceLock::new();

/// Loads the ONNX Runtime library and builds the environment (once per
/// process; later calls with another library are refused).
pub fn ort_environment(lib: &Path) -> Result<ort::environment::Environment> {
    check_library(lib, "the library search")?;
    let entry = ENVIRONMENT.get_or_init(|| {
        let builder = ort::init_from(lib).map_err(|e| format!("{}: {e}", lib.display()))?;
        builder.build().map(|env| (lib.to_path_buf(), env)).map_err(|e| format!("{}: {e}", lib.display()))
    });
    match entry {
        Ok((loaded, env)) if loaded == lib => Ok(env.clone()),
        Ok((loaded, _)) => Err(InferError::OrtLibrary(format!(
            "{} was asked for, but this process already loaded {}",
            lib.display(),
            loaded.display()
        ))),
        Err(e) => Err(InferError::OrtLibrary(e.clone())),
    }
}

/// An exported alignment model in an ONNX Runtime session.
pub struct AlignSession {
    session: Session,
    meta: AlignMeta,
    path: PathBuf,
    input: String,
    _env: ort::environment::Environment,
}

impl std::fmt::Debug for AlignSession {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("AlignSession").field("path", &self.path).field("meta", &self.meta).finish()
    }
}

impl AlignSession {
    /// Opens `model` with the library `lib`, on `threads` intra-op threads.
    pub fn open(model: &Path, lib: &Path, threads: usize) -> Result<Self> {
        let bytes = std::fs::read(model).map_err(|e| data::DataError::Io { path: model.into(), source: e })?;
        let meta = AlignMeta::from_props(&read_metadata_props(&bytes, model)?)?;
        let env = ort_environment(lib)?;
        let ort_err = |e: ort::Error| InferError::Ort(format!("{}: {e}", model.display()));
        let session = Session::builder(&env)
            .map_err(ort_err)?
            .with_intra_threads(threads.max(1))
            .map_err(|e| InferError::Ort(format!("{}: {e}", model.display())))?
            .commit_from_memory(&bytes)
            .map_err(ort_err)?;
        let shape_err = |problem: String| InferError::ModelShape { path: model.into(), problem };
        let [input] = session.inputs() else {
            return Err(shape_err(format!("{} inputs; expected 1", session.inputs().len())));
        };
        let dims: Vec<i64> = input.dtype().tensor_shape().map(|s| s.to_vec()).unwrap_or_default();
        let want = [meta.rows as i64, meta.cols as i64];
        let fits = matches!(dims[..], [_, 1, r, c] if [r, c] == want);
        if !fits {
            return Err(shape_err(format!(
                "input `{}` has shape {dims:?}; expected [batch, 1, {}, {}] as its metadata and the preprocessing give",
                input.name(),
                meta.rows,
                meta.cols
            )));
        }
        if session.outputs().len() != 1 {
            return Err(shape_err(format!("{} outputs; expected 1 (class probabilities)", session.outputs().len())));
        }
        let input = input.name().to_string();
        Ok(Self { session, meta, path: model.to_path_buf(), input, _env: env })
    }

    /// The model's metadata.
    pub fn meta(&self) -> &AlignMeta {
        &self.meta
    }

    /// The preprocessing the metadata describes.
    pub fn input_params(&self) -> Result<AlignInputParams> {
        let source = StripeSource::parse(&self.meta.stripe_source).ok_or_else(|| models::ModelError::Metadata {
            key: "weldsight.stripe_source".into(),
            problem: format!("`{}`; expected `robust` or `paper`", self.meta.stripe_source),
        })?;
        Ok(AlignInputParams {
            rows: self.meta.rows,
            cols: self.meta.cols,
            row_pitch_mm: self.meta.row_pitch_mm,
            col_pitch_mm: self.meta.col_pitch_mm,
            line_sigma_rows: self.meta.line_sigma_rows,
            source,
            ..AlignInputParams::default()
        })
    }

    /// Values per input image.
    pub fn input_len(&self) -> usize {
        self.meta.rows * self.meta.cols
    }

    /// Normalises raw inputs in place as the model was trained.
    pub fn normalise(&self, x: &mut [f32]) {
        let (m, s) = (self.meta.input_mean, self.meta.input_std);
        for v in x {
            *v = (*v - m) / s;
        }
    }

    /// Probabilities of `misaligned` for `batch` normalised inputs in `x`, into `out` (cleared).
    pub fn run(&mut self, x: &[f32], out: &mut Vec<f32>) -> Result<()> {
        let n = self.input_len();
        let batch = x.len() / n.max(1);
        if batch == 0 || batch * n != x.len() {
            return Err(InferError::Ort(format!("{} values is not a whole batch of {n}", x.len())));
        }
        let shape = [batch, 1, self.meta.rows, self.meta.cols];
        let t = TensorRef::from_array_view((shape, x)).map_err(|e| InferError::Ort(e.to_string()))?;
        let outputs = self
            .session
            .run(ort::inputs![self.input.as_str() => t])
            .map_err(|e| InferError::Ort(format!("{}: {e}", self.path.display())))?;
        let (_, first) = outputs.iter().next().ok_or_else(|| InferError::Ort("the model gave no output".into()))?;
        let (dims, p) = first.try_extract_tensor::<f32>().map_err(|e| InferError::Ort(e.to_string()))?;
        if dims.len() != 2 || dims.get(1) != Some(&2) || p.len() != 2 * batch {
            return Err(InferError::ModelShape {
                path: self.path.clone(),
                problem: format!("output shape {:?}; expected [{batch}, 2]", dims.to_vec()),
            });
        }
        out.clear();
        out.extend(p.chunks_exact(2).map(|pair| pair[1]));
        Ok(())
    }
}

/// The CNN's decision on one joint.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct AlignResult {
    /// `aligned` or `misaligned` (at p = 0.5).
    pub class: JointLabel,
    /// The model's probability of `misaligned`.
    pub p_misaligned: f64,
    /// Time of preprocessing and the model (µs; decoding excluded).
    pub elapsed_us: u64,
}

/// Probability at or above which a joint is `misaligned`.
pub const MISALIGNED_AT: f64 = 0.5;

impl AlignResult {
    /// The decision on the model's probability of `misaligned` `p`, taken
    /// in `elapsed_us`: a `p` that is not a finite number in [0, 1] is an
    /// error, never a class.
    pub fn from_probability(p: f64, elapsed_us: u64) -> std::result::Result<Self, String> {
        if !(0.0..=1.0).contains(&p) {
            return Err(format!("the model gave p_misaligned = {p}, not a probability in [0, 1]; no class is given"));
        }
        let class = if p >= MISALIGNED_AT { JointLabel::Misaligned } else { JointLabel::Aligned };
        Ok(Self { class, p_misaligned: p, elapsed_us })
    }
}

/// Classifies captures in batches: preprocesses each (failures become error
/// records), runs the model on the good ones `batch` at a time. A
/// probability that is not a finite number in [0, 1] is an error record,
/// never a class.
pub fn classify(
    session: &mut AlignSession,
    paths: &[PathBuf],
    calib: Option<&Path>,
    batch: usize,
) -> Result<Vec<Record<AlignResult>>> {
    classify_with(session, paths, calib, batch, &crate::progress::NoProgress)
}

/// [`classify`], reporting one step per capture preprocessed.
pub fn classify_with(
    session: &mut AlignSession,
    paths: &[PathBuf],
    calib: Option<&Path>,
    batch: usize,
    progress: &dyn crate::progress::Progress,
) -> Result<Vec<Record<AlignResult>>> {
    let tick = crate::progress::Ticker::new(progress, "classify", paths.len());
    let mut pre = AlignPreprocessor::new(session.input_params()?, calib)?;
    let n = session.input_len();
    let mut records = Vec::with_capacity(paths.len());
    let mut x = Vec::with_capacity(batch.max(1) * n);
    let mut pending: Vec<(usize, u64)> = Vec::new();
    let mut probs = Vec::new();
    let mut one = vec![0.0f32; n];
    let flush = |session: &mut AlignSession,
                 x: &mut Vec<f32>,
                 pending: &mut Vec<(usize, u64)>,
                 records: &mut Vec<Record<AlignResult>>,
                 probs: &mut Vec<f32>|
     -> Result<()> {
        if pending.is_empty() {
            return Ok(());
        }
        let t = Instant::now();
        session.run(x, probs)?;
        let per = t.elapsed().as_micros() as u64 / pending.len() as u64;
        for (&(i, pre_us), &p) in pending.iter().zip(probs.iter()) {
            let Some(r) = records.get_mut(i) else { continue };
            let name = r.capture().to_string();
            *r = Record::new(name, AlignResult::from_probability(f64::from(p), pre_us + per));
        }
        x.clear();
        pending.clear();
        Ok(())
    };
    for (i, path) in paths.iter().enumerate() {
        let name = path.display().to_string();
        // Decoding is excluded from `elapsed_us`, as in the measurement records.
        let drawn = data::capture::decode_image(path).and_then(|img| {
            let t = Instant::now();
            pre.from_image(&img, path, &mut one).map(|_| t)
        });
        match drawn {
            Ok(t) => {
                session.normalise(&mut one);
                x.extend_from_slice(&one);
                pending.push((i, t.elapsed().as_micros() as u64));
                records.push(Record::failed(name, "not classified"));
            }
            Err(e) => records.push(Record::failed(name, e)),
        }
        if pending.len() >= batch.max(1) {
            flush(session, &mut x, &mut pending, &mut records, &mut probs)?;
        }
        tick.tick();
    }
    flush(session, &mut x, &mut pending, &mut records, &mut probs)?;
    Ok(records)
}
