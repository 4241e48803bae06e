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
//! (Burn's burnpack weights) and `meta.json` ([`AlignMeta`]), each written
//! atomically (a temporary file renamed over the old one; burnpack's writer
//! does the same). Weights that are not finite are refused on load and on
//! export, and the exported file carries a checksum
//! ([`crate::onnx_props::CHECKSUM_KEY`]).

use std::path::{Path, PathBuf};

use burn::nn::conv::{Conv2d, Conv2dConfig};
use burn::nn::pool::{MaxPool2d, MaxPool2dConfig};
use burn::nn::{Dropout, DropoutConfig, Linear, LinearConfig, PaddingConfig2d};
use burn::prelude::*;
use burn::tensor::activation::relu;
use burn_onnx::export::{AxisSpec, InputSpec, OnnxExporter};

use crate::ModelError;
use crate::align_meta::AlignMeta;
use crate::onnx_props::{append_checksum, append_metadata_props, check_finite_weights, rename_graph_io};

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

/// Checks that every weight of `model` is finite; `origin` names the file
/// in errors.
pub fn check_finite(model: &AlignCnn, origin: &Path) -> crate::Result<()> {
    struct Finite {
        path: Vec<String>,
        bad: Option<String>,
    }
    impl burn::module::ModuleVisitor for Finite {
        fn enter_module(&mut self, name: &str, _container_type: &str) {
            self.path.push(name.to_string());
        }
        fn exit_module(&mut self, _name: &str, _container_type: &str) {
            self.path.pop();
        }
        fn visit_float<const D: usize>(&mut self, param: &burn::module::Param<Tensor<D>>) {
            if self.bad.is_some() {
                return;
            }
            let name = self.path.iter().filter(|p| !p.is_empty()).cloned().collect::<Vec<_>>().join(".");
            match param.val().into_data().try_to_vec::<f32>() {
                Ok(v) => {
                    if let Some((i, x)) = v.iter().enumerate().find(|(_, x)| !x.is_finite()) {
                        self.bad = Some(format!("weight `{name}` holds {x} at index {i}; expected finite weights"));
                    }
                }
                Err(e) => self.bad = Some(format!("weight `{name}` cannot be read as f32: {e:?}")),
            }
        }
    }
    let mut v = Finite { path: Vec::new(), bad: None };
    model.visit(&mut v);
    match v.bad {
        Some(problem) => Err(ModelError::Format { path: origin.to_path_buf(), problem }),
        None => Ok(()),
    }
}

/// A model directory's files.
pub fn bundle_paths(dir: &Path) -> [PathBuf; 3] {
    [dir.join(CONFIG_FILE), dir.join(WEIGHTS_FILE), dir.join(META_FILE)]
}

/// Saves config, weights and metadata into `dir` (created), each file
/// atomically; refuses weights that are not finite and metadata that does
/// not validate, before anything is written.
pub fn save_bundle(dir: &Path, config: &AlignCnnConfig, model: &AlignCnn, meta: &AlignMeta) -> crate::Result<()> {
    let [c, w, m] = bundle_paths(dir);
    check_finite(model, &w)?;
    meta.validate().map_err(|e| ModelError::Format { path: m.clone(), problem: e.to_string() })?;
    std::fs::create_dir_all(dir).map_err(|source| ModelError::Io { path: dir.into(), source })?;
    let text = serde_json::to_string_pretty(config)
        .map_err(|e| ModelError::Format { path: c.clone(), problem: e.to_string() })?;
    crate::atomic::write_atomic(&c, text.as_bytes())?;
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
    check_finite(&model, &w)?;
    let meta = AlignMeta::load(&m)?;
    Ok((config, model, meta))
}

/// Name of the exported model's input: the `[batch, 1, rows, cols]` stripe
/// image of `features::align_input`.
pub const ONNX_INPUT_NAME: &str = "stripe_image";
/// Name of the exported model's output: `[batch, 2]` class probabilities,
/// `aligned` then `misaligned`.
pub const ONNX_OUTPUT_NAME: &str = "class_probabilities";

/// Exports `model` to ONNX bytes: opset 18, a dynamic batch axis named
/// `batch`, input [`ONNX_INPUT_NAME`], softmax probabilities out as
/// [`ONNX_OUTPUT_NAME`], `meta` in `metadata_props`, then the
/// file's checksum ([`crate::onnx_props::CHECKSUM_KEY`]). Refuses metadata
/// that does not validate and weights that are not finite.
pub fn export_onnx(config: &AlignCnnConfig, model: &AlignCnn, meta: &AlignMeta) -> crate::Result<Vec<u8>> {
    meta.validate()?;
    let origin = Path::new("the exported model");
    check_finite(model, origin)?;
    let device = Device::flex();
    let model = model.valid();
    let sample = Tensor::<4>::zeros([1, 1, config.rows, config.cols], &device);
    let validation = Tensor::<4>::zeros([3, 1, config.rows, config.cols], &device);
    let specs = [InputSpec::new([AxisSpec::dynamic("batch"), AxisSpec::Static, AxisSpec::Static, AxisSpec::Static])];
    let onnx = OnnxExporter::new()
        .export_dynamic(&model, sample, validation, &specs, |m: &AlignCnn, x: Tensor<4>| m.probabilities(x))
        .map_err(|e| ModelError::Backend { what: "ONNX export", problem: format!("{e:?}") })?;
    let mut bytes = rename_graph_io(&onnx.into_bytes(), ONNX_INPUT_NAME, ONNX_OUTPUT_NAME, origin)?;
    check_finite_weights(&bytes, origin)?;
    append_metadata_props(&mut bytes, &meta.to_props());
    append_checksum(&mut bytes);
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

    fn meta(c: &AlignCnnConfig) -> AlignMeta {
        crate::align_meta::test_meta(c.rows, c.cols)
    }

    /// The model with every weight of `fc2` set to `value`.
    fn with_fc2(c: &AlignCnnConfig, device: &Device, value: f32) -> AlignCnn {
        let mut m = c.init(device);
        let w = m.fc2.weight.val();
        m.fc2.weight = burn::module::Param::from_tensor(w.ones_like() * value);
        m
    }

    #[test]
    fn exported_models_carry_a_checksum_and_finite_weights() -> crate::Result<()> {
        let device = Device::flex();
        device.seed(11);
        let c = AlignCnnConfig::new().with_rows(8).with_cols(8).with_filters(2).with_hidden(4);
        let meta = meta(&c);
        let bytes = export_onnx(&c, &c.init(&device), &meta)?;
        let p = Path::new("m.onnx");
        assert_eq!(AlignMeta::from_onnx(&bytes, p)?, meta);
        let names = crate::onnx_props::graph_io_names(&bytes);
        assert_eq!(names, Some((vec![ONNX_INPUT_NAME.to_string()], vec![ONNX_OUTPUT_NAME.to_string()])));
        // A byte of the graph changed after export: refused by the checksum.
        let mut forged = bytes.clone();
        if let Some(b) = forged.get_mut(bytes.len() / 3) {
            *b ^= 0x01;
        }
        let e = AlignMeta::from_onnx(&forged, p).err().map(|e| e.to_string()).unwrap_or_default();
        assert!(e.contains("m.onnx") && (e.contains("checksum mismatch") || e.contains("not an ONNX")), "{e}");
        // NaN weights are neither exported nor saved.
        let nan = with_fc2(&c, &device, f32::NAN);
        let e = export_onnx(&c, &nan, &meta).err().map(|e| e.to_string()).unwrap_or_default();
        assert!(e.contains("fc2") && e.contains("NaN"), "{e}");
        // A zero spread of the inputs is refused at export too.
        let zero = AlignMeta { input_std: 0.0, ..meta.clone() };
        let e = export_onnx(&c, &c.init(&device), &zero).err().map(|e| e.to_string()).unwrap_or_default();
        assert!(e.contains("weldsight.input_std"), "{e}");
        Ok(())
    }

    #[test]
    fn a_bundle_with_nan_weights_is_refused_on_load_and_not_written() -> crate::Result<()> {
        let device = Device::flex();
        device.seed(12);
        let c = AlignCnnConfig::new().with_rows(8).with_cols(8).with_filters(2).with_hidden(4);
        let nanos = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_nanos());
        let dir = std::env::temp_dir().join(format!("weldsight-bundle-{}-{nanos}", std::process::id()));
        let good = c.init(&device);
        save_bundle(&dir, &c, &good, &meta(&c))?;
        let (c2, _, m2) = load_bundle(&dir, &device)?;
        assert_eq!((c2, m2), (c.clone(), meta(&c)));
        let nan = with_fc2(&c, &device, f32::NAN);
        assert!(save_bundle(&dir, &c, &nan, &meta(&c)).is_err(), "NaN weights are not saved");
        load_bundle(&dir, &device)?;
        // Written behind save_bundle's back: refused on load, naming the file.
        nan.save_file(dir.join(WEIGHTS_FILE))
            .map_err(|e| ModelError::Format { path: dir.clone(), problem: format!("{e:?}") })?;
        let e = load_bundle(&dir, &device).err().map(|e| e.to_string()).unwrap_or_default();
        assert!(e.contains("model.bpk") && e.contains("fc2") && e.contains("NaN"), "{e}");
        std::fs::remove_dir_all(&dir).ok();
        Ok(())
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
