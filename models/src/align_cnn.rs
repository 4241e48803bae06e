//! The alignment CNN of Cruz et al. (2020) §2.2, Fig. 5, in Burn: input →
//! Conv2d (64 filters 3×3, ReLU) → MaxPool 2×2 → Dropout → Flatten → Dense
//! 128 (ReLU) → Dense 2 → softmax, classes `aligned` / `misaligned`.
//!
//! Input size and model size: the paper's 320×480 input gives a flatten of
//! 64·160·240 ≈ 2.5 M values and ≈ 315 M weights in the first dense layer.
//! Here the input is the 32×16 stripe image of weldsight's `align_input`
//! preprocessing (the joint window in millimetres, sub-pixel line): the
//! flatten is 64·16·8 = 8192, the whole model ≈ 1.05 M weights, 4.2 MB in
//! f32 (≤ 5 MB), and an Adam step at batch 32 takes milliseconds instead of
//! the ≈ 0.8 s of a 1×64×96 input. The trade-off: the window sees ±12 mm
//! around the joint at 1.5 mm per column (the levelled plates are flat, so
//! little is lost across) and ±2 mm of height at 0.125 mm per row (a 1 mm
//! step is 8 rows, read to a fraction of a row from the line's intensity
//! profile); plates beyond ±2 mm of the middle level (steps over 4 mm) are
//! drawn at the border rows, still plainly misaligned.
//!
//! ONNX: [`AlignCnn::probabilities`] is the exported graph. burn-onnx refuses
//! `softmax` (and `max_dim`, `mean_dim`, `clamp`), so the softmax is written
//! as `e = exp(z − max z)`, `e / Σ e` with the maximum taken by
//! `max_dim_with_indices`, which lowers (ReduceMax, Sub, Exp, ReduceSum,
//! Div) and cannot overflow. Dropout is
//! identity at inference and is not traced (the module is put in validation
//! mode first). `metadata_props` are appended by [`crate::onnx_props`].
//!
//! Files of a model directory: `config.json` (this config), `model.bpk`
//! (Burn's burnpack weights) and `meta.json` ([`AlignMeta`]).

use std::path::{Path, PathBuf};

use burn::nn::conv::{Conv2d, Conv2dConfig};
use burn::nn::pool::{MaxPool2d, MaxPool2dConfig};
use burn::nn::{Dropout, DropoutConfig, Linear, LinearConfig, PaddingConfig2d};
use burn::prelude::*;
use burn::tensor::activation::relu;
use burn_onnx::export::{AxisSpec, InputSpec, OnnxExporter};

use crate::ModelError;
use crate::align_meta::AlignMeta;
use crate::onnx_props::append_metadata_props;

/// File of the config in a model directory.
pub const CONFIG_FILE: &str = "config.json";
/// File of the weights in a model directory.
pub const WEIGHTS_FILE: &str = "model.bpk";
/// File of the metadata in a model directory.
pub const META_FILE: &str = "meta.json";

/// The network's hyper-parameters (defaults: the paper's layers on a 32×16 input).
#[derive(Config, Debug, PartialEq)]
pub struct AlignCnnConfig {
    /// Input rows.
    #[config(default = 32)]
    pub rows: usize,
    /// Input columns.
    #[config(default = 16)]
    pub cols: usize,
    /// Convolution filters (the paper: 64).
    #[config(default = 64)]
    pub filters: usize,
    /// Hidden dense units (the paper: 128).
    #[config(default = 128)]
    pub hidden: usize,
    /// Dropout probability after the pooling.
    #[config(default = 0.25)]
    pub dropout: f64,
}

impl AlignCnnConfig {
    /// Checks the sizes: even input sides (2×2 pooling), at least 4 each.
    pub fn validate(&self) -> crate::Result<()> {
        let bad = |key: &str, problem: String| ModelError::Metadata { key: key.into(), problem };
        if self.rows < 4 || self.cols < 4 || !self.rows.is_multiple_of(2) || !self.cols.is_multiple_of(2) {
            return Err(bad("rows/cols", format!("expected even sides ≥ 4, got {}x{}", self.rows, self.cols)));
        }
        if self.filters == 0 || self.hidden == 0 {
            return Err(bad("filters/hidden", "expected at least 1 each".into()));
        }
        if !(0.0..1.0).contains(&self.dropout) {
            return Err(bad("dropout", format!("expected [0, 1), got {}", self.dropout)));
        }
        Ok(())
    }

    /// Values after the pooling (the first dense layer's inputs).
    pub fn flatten_len(&self) -> usize {
        self.filters * (self.rows / 2) * (self.cols / 2)
    }

    /// Number of weights.
    pub fn parameters(&self) -> usize {
        self.filters * 9 + self.filters + self.flatten_len() * self.hidden + self.hidden + self.hidden * 2 + 2
    }

    /// Builds the network with fresh weights on `device` (seed the device first).
    pub fn init(&self, device: &Device) -> AlignCnn {
        AlignCnn {
            conv: Conv2dConfig::new([1, self.filters], [3, 3])
                .with_padding(PaddingConfig2d::Explicit(1, 1, 1, 1))
                .init(device),
            pool: MaxPool2dConfig::new([2, 2]).init(),
            dropout: DropoutConfig::new(self.dropout).init(),
            fc1: LinearConfig::new(self.flatten_len(), self.hidden).init(device),
            fc2: LinearConfig::new(self.hidden, 2).init(device),
        }
    }
}

/// The network.
#[derive(Module, Debug)]
pub struct AlignCnn {
    conv: Conv2d,
    pool: MaxPool2d,
    dropout: Dropout,
    fc1: Linear,
    fc2: Linear,
}

impl AlignCnn {
    /// Logits `[batch, 2]` of normalised inputs `[batch, 1, rows, cols]`.
    pub fn logits(&self, x: Tensor<4>) -> Tensor<2> {
        let x = self.pool.forward(relu(self.conv.forward(x)));
        let x = self.dropout.forward(x);
        let x: Tensor<2> = x.flatten(1, 3);
        self.fc2.forward(relu(self.fc1.forward(x)))
    }

    /// Class probabilities `[batch, 2]` (softmax of the logits, exportable).
    pub fn probabilities(&self, x: Tensor<4>) -> Tensor<2> {
        let z = self.logits(x);
        // `z − max z` so that `exp` cannot overflow; the exporter lowers
        // `max_dim_with_indices` (ReduceMax + ArgMax) but not `max_dim`.
        let (max, _) = z.clone().max_dim_with_indices(1);
        let z = z - max;
        let e = z.exp();
        e.clone() / e.sum_dim(1)
    }
}

/// A model directory's files.
pub fn bundle_paths(dir: &Path) -> [PathBuf; 3] {
    [dir.join(CONFIG_FILE), dir.join(WEIGHTS_FILE), dir.join(META_FILE)]
}

/// Saves config, weights and metadata into `dir` (created).
pub fn save_bundle(dir: &Path, config: &AlignCnnConfig, model: &AlignCnn, meta: &AlignMeta) -> crate::Result<()> {
    std::fs::create_dir_all(dir).map_err(|source| ModelError::Io { path: dir.into(), source })?;
    let [c, w, m] = bundle_paths(dir);
    config.save(&c).map_err(|source| ModelError::Io { path: c.clone(), source })?;
    model
        .clone()
        .save_file(&w)
        .map_err(|e| ModelError::Format { path: w.clone(), problem: format!("saving the weights: {e:?}") })?;
    meta.save(&m)
}

/// Loads a model directory written by [`save_bundle`], on `device`.
pub fn load_bundle(dir: &Path, device: &Device) -> crate::Result<(AlignCnnConfig, AlignCnn, AlignMeta)> {
    let [c, w, m] = bundle_paths(dir);
    for p in [&c, &w, &m] {
        if !p.is_file() {
            return Err(ModelError::Format {
                path: p.clone(),
                problem: "missing; expected a model directory written by `weldsight train align`".into(),
            });
        }
    }
    let config = AlignCnnConfig::load(&c)
        .map_err(|e| ModelError::Format { path: c.clone(), problem: format!("not an alignment CNN config: {e}") })?;
    config.validate()?;
    let model = config
        .init(device)
        .try_load_file(&w)
        .map_err(|e| ModelError::Format { path: w.clone(), problem: format!("weights do not load: {e:?}") })?;
    let meta = AlignMeta::load(&m)?;
    Ok((config, model, meta))
}

/// Exports `model` to ONNX bytes: opset 18, a dynamic batch axis named
/// `batch`, softmax probabilities out, `meta` in `metadata_props`.
pub fn export_onnx(config: &AlignCnnConfig, model: &AlignCnn, meta: &AlignMeta) -> crate::Result<Vec<u8>> {
    let device = Device::flex();
    let model = model.valid();
    let sample = Tensor::<4>::zeros([1, 1, config.rows, config.cols], &device);
    let validation = Tensor::<4>::zeros([3, 1, config.rows, config.cols], &device);
    let specs = [InputSpec::new([AxisSpec::dynamic("batch"), AxisSpec::Static, AxisSpec::Static, AxisSpec::Static])];
    let onnx = OnnxExporter::new()
        .export_dynamic(&model, sample, validation, &specs, |m: &AlignCnn, x: Tensor<4>| m.probabilities(x))
        .map_err(|e| ModelError::Backend { what: "ONNX export", problem: format!("{e:?}") })?;
    let mut bytes = onnx.into_bytes();
    append_metadata_props(&mut bytes, &meta.to_props());
    Ok(bytes)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_model_is_under_five_megabytes() {
        let c = AlignCnnConfig::new();
        assert_eq!(c.flatten_len(), 64 * 16 * 8);
        assert!(c.parameters() * 4 <= 5_000_000, "{} parameters", c.parameters());
    }

    #[test]
    fn probabilities_sum_to_one() -> crate::Result<()> {
        let device = Device::flex();
        device.seed(7);
        let c = AlignCnnConfig::new();
        let m = c.init(&device).valid();
        let x = Tensor::<4>::random([4, 1, 32, 16], burn::tensor::Distribution::Default, &device);
        let p = m.probabilities(x).into_data();
        let v = p.as_slice::<f32>().map_err(|e| ModelError::Backend { what: "read", problem: format!("{e:?}") })?;
        assert_eq!(v.len(), 8);
        for pair in v.chunks(2) {
            assert!((pair[0] + pair[1] - 1.0).abs() < 1e-6, "{pair:?}");
        }
        Ok(())
    }
}
