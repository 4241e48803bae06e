//! Training of the alignment CNN (Cruz et al. 2020 §3): Adam on labelled
//! butt-joint captures, validated after every epoch, stopped early when the
//! validation loss has not improved for `patience` epochs (the paper: 20),
//! and the best epoch's weights restored.
//!
//! Data: a dataset in either layout of FORMATS.md §3 with the labels
//! `aligned` and `misaligned`; a missing `val` split is drawn from `train`
//! (seeded, per label). Every capture is preprocessed once
//! ([`data::align::AlignPreprocessor`]); captures that cannot be read or have
//! no usable stripe are listed in [`TrainSummary::skipped`] and the rest is
//! used. Augmentation, drawn per sample and epoch from the seed, keeps the
//! label true: brightness, pixel noise, shifts of ±1 row or column (the step
//! between the plates is unchanged), and stripe dropouts (blank columns).
//!
//! Runs on Burn's pure-Rust CPU backend (`flex`) with autodiff. The same
//! seed gives the same shuffling, augmentation, initial weights and model.

use std::path::{Path, PathBuf};
use std::time::Instant;

use burn::nn::loss::CrossEntropyLossConfig;
use burn::optim::{AdamConfig, GradientsParams};
use burn::prelude::*;
use data::align::AlignPreprocessor;
use data::dataset::{Dataset, Split, SplitParams};
use features::align_input::{AlignInputParams, StripeSource};
use infer::progress::{NoProgress, Progress};
use models::align_cnn::{AlignCnn, AlignCnnConfig, save_bundle};
use models::align_meta::{AlignMeta, CLASS_NAMES, Fnv1a};
use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution as _, Normal};

use crate::{Result, TrainError};

/// The paper's early-stopping patience (epochs).
pub const DEFAULT_PATIENCE: usize = 20;
/// Default largest number of epochs.
pub const DEFAULT_EPOCHS: usize = 200;
/// Default batch size.
pub const DEFAULT_BATCH: usize = 32;
/// Default Adam learning rate (Keras' default, which the paper used).
pub const DEFAULT_LR: f64 = 1e-3;
/// Range of the brightness factor of the augmentation.
const AUG_BRIGHTNESS: [f32; 2] = [0.75, 1.25];
/// Standard deviation of the pixel noise of the augmentation (input units, line peak ≈ 1).
const AUG_NOISE: f32 = 0.03;
/// Probability that a sample gets a stripe dropout.
const AUG_DROPOUT_P: f64 = 0.3;
/// Longest stripe dropout (columns).
const AUG_DROPOUT_MAX_COLS: usize = 3;
/// File of the per-epoch metrics in the model directory.
pub const METRICS_FILE: &str = "metrics.json";
/// Validation batch size.
const EVAL_BATCH: usize = 256;

/// Parameters of [`train_align`].
#[derive(Debug, Clone, PartialEq)]
pub struct AlignTrainParams {
    /// Largest number of epochs.
    pub epochs: usize,
    /// Batch size.
    pub batch: usize,
    /// Adam learning rate.
    pub lr: f64,
    /// Seed of the split, shuffling, augmentation and initial weights.
    pub seed: u64,
    /// Epochs without a better validation loss before stopping.
    pub patience: usize,
    /// Fraction of `train` drawn as `val` when the dataset has no `val` split.
    pub val_fraction: f64,
    /// Calibration overriding the captures' sidecars.
    pub calib: Option<PathBuf>,
    /// Stripe extractor of the input.
    pub source: StripeSource,
    /// Report each epoch's figures as a note of the progress.
    pub progress: bool,
}

impl Default for AlignTrainParams {
    fn default() -> Self {
        Self {
            epochs: DEFAULT_EPOCHS,
            batch: DEFAULT_BATCH,
            lr: DEFAULT_LR,
            seed: 0,
            patience: DEFAULT_PATIENCE,
            val_fraction: 0.2,
            calib: None,
            source: StripeSource::Robust,
            progress: true,
        }
    }
}

impl AlignTrainParams {
    /// Checks the ranges.
    pub fn validate(&self) -> Result<()> {
        let bad = |name, problem: String| Err(TrainError::Param { name, problem });
        if self.epochs == 0 {
            return bad("epochs", "expected at least 1".into());
        }
        if !(1..=4096).contains(&self.batch) {
            return bad("batch", format!("expected 1..=4096, got {}", self.batch));
        }
        if !(self.lr > 0.0 && self.lr < 1.0) {
            return bad("lr", format!("expected (0, 1), got {}", self.lr));
        }
        if self.patience == 0 {
            return bad("patience", "expected at least 1".into());
        }
        Ok(())
    }
}

pub use infer::report::align::{EpochMetrics, MetricsFile};

/// What [`train_align`] did.
#[derive(Debug, Clone)]
pub struct TrainSummary {
    /// The metrics as written.
    pub metrics: MetricsFile,
    /// Captures left out, with the reason.
    pub skipped: Vec<(PathBuf, String)>,
    /// Wall time of the training loop (s), preprocessing excluded.
    pub train_seconds: f64,
    /// Wall time of loading and preprocessing (s).
    pub load_seconds: f64,
}

/// Preprocessed samples of one split: inputs (row-major, concatenated) and class indices.
#[derive(Debug, Clone, Default)]
pub struct Samples {
    /// `len × rows × cols` values.
    pub x: Vec<f32>,
    /// Class index per sample (0 aligned, 1 misaligned).
    pub y: Vec<usize>,
    /// The capture of each sample.
    pub paths: Vec<PathBuf>,
}

impl Samples {
    /// Number of samples.
    pub fn len(&self) -> usize {
        self.y.len()
    }

    /// True when there are none.
    pub fn is_empty(&self) -> bool {
        self.y.is_empty()
    }
}

/// Class index of a label, or `None` for an unknown one.
pub fn class_index(label: &str) -> Option<usize> {
    CLASS_NAMES.iter().position(|c| *c == label)
}

/// Preprocesses `items` on all cores; returns the inputs in order and the failures.
pub fn preprocess(
    items: &[(PathBuf, usize)],
    params: &AlignInputParams,
    calib: Option<&Path>,
    hash: Option<&mut Fnv1a>,
) -> Result<(Samples, Vec<(PathBuf, String)>)> {
    let n = params.len();
    let threads = std::thread::available_parallelism().map_or(1, |t| t.get()).clamp(1, 8);
    let chunk = items.len().div_ceil(threads).max(1);
    type Part = (Vec<Option<Vec<f32>>>, Vec<Option<String>>, Vec<u64>);
    let parts: Vec<Result<Part>> = std::thread::scope(|scope| {
        let handles: Vec<_> = items
            .chunks(chunk)
            .map(|part| {
                scope.spawn(move || -> Result<Part> {
                    let mut pre = AlignPreprocessor::new(params.clone(), calib)?;
                    let (mut xs, mut errs, mut hashes) = (Vec::new(), Vec::new(), Vec::new());
                    for (path, _) in part {
                        let mut h = Fnv1a::default();
                        let mut out = vec![0.0f32; n];
                        let r = std::fs::read(path)
                            .map_err(|e| format!("cannot read {}: {e}", path.display()))
                            .and_then(|bytes| {
                                h.update(&bytes);
                                pre.from_bytes(&bytes, path, &mut out).map_err(|e| e.to_string())
                            });
                        hashes.push(u64::from_str_radix(&h.hex(), 16).unwrap_or(0));
                        match r {
                            Ok(_) => {
                                xs.push(Some(out));
                                errs.push(None);
                            }
                            Err(e) => {
                                xs.push(None);
                                errs.push(Some(e));
                            }
                        }
                    }
                    Ok((xs, errs, hashes))
                })
            })
            .collect();
        handles.into_iter().map(|h| h.join().unwrap_or_else(|_| Ok((Vec::new(), Vec::new(), Vec::new())))).collect()
    });
    let mut samples = Samples::default();
    let mut skipped = Vec::new();
    let mut hashes = Vec::with_capacity(items.len());
    let mut it = items.iter();
    for part in parts {
        let (xs, errs, hs) = part?;
        hashes.extend(hs);
        for (x, e) in xs.into_iter().zip(errs) {
            let Some((path, y)) = it.next() else { break };
            match (x, e) {
                (Some(x), _) => {
                    samples.x.extend_from_slice(&x);
                    samples.y.push(*y);
                    samples.paths.push(path.clone());
                }
                (None, e) => skipped.push((path.clone(), e.unwrap_or_default())),
            }
        }
    }
    if let Some(h) = hash {
        for ((path, y), fh) in items.iter().zip(&hashes) {
            h.update(path.file_name().map(|f| f.to_string_lossy().into_owned()).unwrap_or_default().as_bytes());
            h.update(&[*y as u8]);
            h.update(&fh.to_le_bytes());
        }
    }
    Ok((samples, skipped))
}

/// Draws one augmented copy of `src` into `dst` (both `rows × cols`):
/// mirrored left–right and up–down at random (the plates swap sides, or the
/// higher becomes the lower: the size of the step, and so the label, stays),
/// shifted by up to a row and a column, scaled in brightness, with noise and
/// sometimes a stripe dropout.
fn augment(src: &[f32], dst: &mut [f32], rows: usize, cols: usize, rng: &mut ChaCha8Rng, noise: &Normal<f32>) {
    let (flip_r, flip_c) = (rng.random_bool(0.5), rng.random_bool(0.5));
    let dr = rng.random_range(-1i32..=1) as isize;
    let dc = rng.random_range(-1i32..=1) as isize;
    let gain: f32 = rng.random_range(AUG_BRIGHTNESS[0]..AUG_BRIGHTNESS[1]);
    let drop = if rng.random_bool(AUG_DROPOUT_P) {
        let len = rng.random_range(1..=AUG_DROPOUT_MAX_COLS);
        let start = rng.random_range(0..cols);
        Some((start, start + len))
    } else {
        None
    };
    for r in 0..rows {
        for c in 0..cols {
            let (r0, c0) = (if flip_r { rows - 1 - r } else { r }, if flip_c { cols - 1 - c } else { c });
            let (sr, sc) = (r0 as isize - dr, c0 as isize - dc);
            let v = if !(0..rows as isize).contains(&sr) || !(0..cols as isize).contains(&sc) {
                0.0
            } else {
                src.get(sr as usize * cols + sc as usize).copied().unwrap_or(0.0)
            };
            let dropped = drop.is_some_and(|(a, b)| c >= a && c < b);
            let v = if dropped { 0.0 } else { (v * gain + noise.sample(rng)).max(0.0) };
            if let Some(d) = dst.get_mut(r * cols + c) {
                *d = v;
            }
        }
    }
}

/// Normalises in place: `(x − mean) / std`.
fn normalise(x: &mut [f32], mean: f32, std: f32) {
    for v in x {
        *v = (*v - mean) / std;
    }
}

/// Mean and standard deviation of all values (std at least 1e-6).
fn moments(x: &[f32]) -> (f32, f32) {
    let n = x.len().max(1) as f64;
    let mean = x.iter().map(|&v| f64::from(v)).sum::<f64>() / n;
    let var = x.iter().map(|&v| (f64::from(v) - mean).powi(2)).sum::<f64>() / n;
    (mean as f32, (var.sqrt() as f32).max(1e-6))
}

/// Probabilities of misalignment of preprocessed, normalised inputs.
pub fn predict(model: &AlignCnn, x: &[f32], rows: usize, cols: usize, device: &Device) -> Result<Vec<f32>> {
    let n = rows * cols;
    let mut out = Vec::with_capacity(x.len() / n.max(1));
    for chunk in x.chunks(EVAL_BATCH * n) {
        let b = chunk.len() / n;
        let t = Tensor::<4>::from_data(TensorData::new(chunk.to_vec(), [b, 1, rows, cols]), device);
        let p = model.probabilities(t).into_data();
        let v = p
            .as_slice::<f32>()
            .map_err(|e| models::ModelError::Backend { what: "reading probabilities", problem: format!("{e:?}") })?;
        out.extend(v.chunks(2).map(|pair| pair.get(1).copied().unwrap_or(f32::NAN)));
    }
    Ok(out)
}

fn cross_entropy(p_mis: &[f32], y: &[usize]) -> (f64, f64) {
    let mut loss = 0.0;
    let mut right = 0;
    for (&p, &t) in p_mis.iter().zip(y) {
        let p = f64::from(p).clamp(1e-7, 1.0 - 1e-7);
        loss -= if t == 1 { p.ln() } else { (1.0 - p).ln() };
        right += usize::from((p >= 0.5) == (t == 1));
    }
    let n = y.len().max(1) as f64;
    (loss / n, right as f64 / n)
}

/// Trains on the dataset in `data_dir` and writes the model directory `out`
/// (`config.json`, `model.bpk`, `meta.json`, `metrics.json`).
pub fn train_align(data_dir: &Path, out: &Path, p: &AlignTrainParams) -> Result<TrainSummary> {
    train_align_with(data_dir, out, p, &NoProgress)
}

/// [`train_align`], reporting each epoch as a stage of its batches, and
/// (with [`AlignTrainParams::progress`]) each epoch's figures as a note.
pub fn train_align_with(
    data_dir: &Path,
    out: &Path,
    p: &AlignTrainParams,
    progress: &dyn Progress,
) -> Result<TrainSummary> {
    p.validate()?;
    let split = SplitParams { seed: p.seed, val_fraction: p.val_fraction, test_fraction: 0.0 };
    let ds = Dataset::open(data_dir, &split)?;
    let bad = |problem: String| TrainError::Dataset { path: data_dir.to_path_buf(), problem };
    for l in ds.labels() {
        if class_index(&l).is_none() {
            return Err(bad(format!("label `{l}`; expected only `aligned` and `misaligned`")));
        }
    }
    let items = |s: Split| -> Vec<(PathBuf, usize)> {
        ds.split(s).filter_map(|x| Some((x.path.clone(), class_index(&x.label)?))).collect()
    };
    let (train_items, val_items) = (items(Split::Train), items(Split::Val));
    let input = AlignInputParams { source: p.source, ..AlignInputParams::default() };
    let (rows, cols) = (input.rows, input.cols);
    let t_load = Instant::now();
    let mut hash = Fnv1a::default();
    let (mut train, mut skipped) = preprocess(&train_items, &input, p.calib.as_deref(), Some(&mut hash))?;
    let (mut val, skipped_val) = preprocess(&val_items, &input, p.calib.as_deref(), Some(&mut hash))?;
    skipped.extend(skipped_val);
    let load_seconds = t_load.elapsed().as_secs_f64();
    for (name, s) in [("train", &train), ("val", &val)] {
        if s.is_empty() {
            return Err(bad(format!(
                "no usable `{name}` capture ({} skipped: {})",
                skipped.len(),
                skipped.first().map_or(String::new(), |(p, e)| format!("{}: {e}", p.display()))
            )));
        }
    }
    let counts = [0, 1].map(|c| train.y.iter().filter(|&&y| y == c).count());
    if counts.contains(&0) {
        let only = if counts[0] > 0 { CLASS_NAMES[0] } else { CLASS_NAMES[1] };
        return Err(bad(format!(
            "single-class dataset: every usable training capture is `{only}`; expected both `aligned` and `misaligned`"
        )));
    }
    let (mean, std) = moments(&train.x);
    let train_raw = train.x.clone();
    normalise(&mut train.x, mean, std);
    normalise(&mut val.x, mean, std);

    let config = AlignCnnConfig::new().with_rows(rows).with_cols(cols);
    config.validate()?;
    let device = Device::flex().autodiff();
    device.seed(p.seed);
    let mut model = config.init(&device);
    let mut optim = AdamConfig::new().init();
    let loss_fn = CrossEntropyLossConfig::new().init(&device);
    let mut rng = ChaCha8Rng::seed_from_u64(p.seed);
    rng.set_stream(1);
    let noise =
        Normal::new(0.0f32, AUG_NOISE).map_err(|e| TrainError::Param { name: "noise", problem: e.to_string() })?;
    std::fs::create_dir_all(out).map_err(|source| TrainError::Io { path: out.into(), source })?;

    let n = rows * cols;
    let mut order: Vec<usize> = (0..train.len()).collect();
    let mut metrics = MetricsFile {
        epochs: Vec::new(),
        best_epoch: 0,
        stopped_early: false,
        train_samples: train.len(),
        val_samples: val.len(),
    };
    let mut best: Option<(f64, AlignCnn)> = None;
    let mut since_best = 0;
    let t0 = Instant::now();
    let mut batch_x = Vec::with_capacity(p.batch * n);
    let mut batch_y = Vec::with_capacity(p.batch);
    let mut aug = vec![0.0f32; n];
    let batches = train.len().div_ceil(p.batch);
    for epoch in 1..=p.epochs {
        progress.stage(&format!("epoch {epoch}/{}", p.epochs), batches);
        order.shuffle(&mut rng);
        let (mut loss_sum, mut right, mut seen) = (0.0, 0usize, 0usize);
        for (bi, idx) in order.chunks(p.batch).enumerate() {
            batch_x.clear();
            batch_y.clear();
            for &i in idx {
                let src = train_raw.get(i * n..(i + 1) * n).unwrap_or(&[]);
                augment(src, &mut aug, rows, cols, &mut rng, &noise);
                normalise(&mut aug, mean, std);
                batch_x.extend_from_slice(&aug);
                batch_y.push(train.y.get(i).copied().unwrap_or(0) as i64);
            }
            let b = batch_y.len();
            let x = Tensor::<4>::from_data(TensorData::new(batch_x.clone(), [b, 1, rows, cols]), &device);
            let y = Tensor::<1, Int>::from_data(TensorData::new(batch_y.clone(), [b]), &device);
            let logits = model.logits(x);
            let loss = loss_fn.forward(logits.clone(), y.clone());
            let pred = logits.argmax(1).flatten::<1>(0, 1);
            let ok: i64 = pred.equal(y).int().sum().into_scalar();
            let lv: f32 = loss.clone().into_scalar();
            let grads = GradientsParams::from_grads(loss.backward(), &model);
            model = optim.step(p.lr, model, grads);
            loss_sum += f64::from(lv) * b as f64;
            right += ok as usize;
            seen += b;
            progress.set(bi + 1);
        }
        let valid = model.valid();
        let p_val = predict(&valid, &val.x, rows, cols, &valid_device(&device))?;
        let (val_loss, val_accuracy) = cross_entropy(&p_val, &val.y);
        let m = EpochMetrics {
            epoch,
            train_loss: loss_sum / seen.max(1) as f64,
            train_accuracy: right as f64 / seen.max(1) as f64,
            val_loss,
            val_accuracy,
            seconds: t0.elapsed().as_secs_f64(),
        };
        let improved = best.as_ref().is_none_or(|(l, _)| val_loss < *l);
        if p.progress {
            progress.note(&format!(
                "epoch {:>3}/{}: train loss {:.4} acc {:.2} % | val loss {:.4} acc {:.2} % | {:.0} s{}",
                m.epoch,
                p.epochs,
                m.train_loss,
                100.0 * m.train_accuracy,
                m.val_loss,
                100.0 * m.val_accuracy,
                m.seconds,
                if improved { " *" } else { "" }
            ));
        }
        metrics.epochs.push(m);
        if improved {
            best = Some((val_loss, valid));
            metrics.best_epoch = epoch;
            since_best = 0;
        } else {
            since_best += 1;
        }
        write_metrics(out, &metrics)?;
        if since_best >= p.patience {
            metrics.stopped_early = epoch < p.epochs;
            break;
        }
    }
    let train_seconds = t0.elapsed().as_secs_f64();
    write_metrics(out, &metrics)?;
    let Some((_, best_model)) = best else {
        return Err(bad("no epoch ran".into()));
    };
    let meta = AlignMeta {
        rows,
        cols,
        row_pitch_mm: input.row_pitch_mm,
        col_pitch_mm: input.col_pitch_mm,
        line_sigma_rows: input.line_sigma_rows,
        stripe_source: input.source.as_str().to_string(),
        input_mean: mean,
        input_std: std,
        classes: CLASS_NAMES.iter().map(|c| c.to_string()).collect(),
        threshold_mm: features::butt_joint::MISALIGNMENT_THRESHOLD_MM,
        weldsight_version: env!("CARGO_PKG_VERSION").to_string(),
        data_hash: hash.hex(),
    };
    save_bundle(out, &config, &best_model, &meta)?;
    Ok(TrainSummary { metrics, skipped, train_seconds, load_seconds })
}

/// The plain device under an autodiff one (validation runs without gradients).
fn valid_device(device: &Device) -> Device {
    device.clone().inner()
}

fn write_metrics(out: &Path, m: &MetricsFile) -> Result<()> {
    let path = out.join(METRICS_FILE);
    let text = serde_json::to_string_pretty(m)
        .map_err(|e| TrainError::Io { path: path.clone(), source: std::io::Error::other(e) })?;
    Ok(data::write_atomic(&path, text.as_bytes())?)
}

/// Exports the model directory written by [`train_align`] to an ONNX file
/// (`export align`), written atomically.
pub fn export_onnx_file(model_dir: &Path, out: &Path) -> Result<()> {
    let device = Device::flex();
    let (config, model, meta) = models::align_cnn::load_bundle(model_dir, &device)?;
    let bytes = models::align_cnn::export_onnx(&config, &model, &meta)?;
    Ok(data::write_atomic(out, &bytes)?)
}

/// Reads `metrics.json` of a model directory.
pub fn read_metrics(model_dir: &Path) -> Result<MetricsFile> {
    let path = model_dir.join(METRICS_FILE);
    let text = std::fs::read_to_string(&path).map_err(|source| TrainError::Io { path: path.clone(), source })?;
    serde_json::from_str(&text).map_err(|e| TrainError::Io { path, source: std::io::Error::other(e) })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn augmentation_keeps_the_size_of_the_step() {
        // A line at row 2 on the left half and row 5 on the right: after any
        // augmentation (mirrored, shifted) the brightest rows of the two
        // halves differ by 3 wherever both show, and both mirrorings occur.
        let (rows, cols) = (8, 8);
        let mut src = vec![0.0f32; rows * cols];
        for c in 0..cols {
            src[(if c < 4 { 2 } else { 5 }) * cols + c] = 1.0;
        }
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let noise = Normal::new(0.0f32, 0.0).unwrap_or_else(|_| unreachable!());
        let mut dst = vec![0.0f32; rows * cols];
        let mut signs = std::collections::BTreeSet::new();
        for _ in 0..40 {
            augment(&src, &mut dst, rows, cols, &mut rng, &noise);
            let peak = |c: usize| {
                (0..rows)
                    .max_by(|&a, &b| dst[a * cols + c].total_cmp(&dst[b * cols + c]))
                    .filter(|&r| dst[r * cols + c] > 0.0)
            };
            if let (Some(l), Some(r)) = (peak(1), peak(6)) {
                assert_eq!(r.abs_diff(l), 3);
                signs.insert(r > l);
            }
        }
        assert_eq!(signs.len(), 2, "the step is seen both ways up");
    }

    #[test]
    fn cross_entropy_of_a_hand_computed_case() {
        let (loss, acc) = cross_entropy(&[0.9, 0.2], &[1, 1]);
        assert!((loss - (-(0.9f64.ln() + 0.2f64.ln()) / 2.0)).abs() < 1e-6);
        assert!((acc - 0.5).abs() < 1e-12);
    }
}
