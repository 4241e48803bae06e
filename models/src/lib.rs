//! weldsight's learned models: the fuzzy SVM and the spot-weld failure-mode
//! ensemble ([`fsvm`]); the alignment CNN of Cruz et al. (2020) in Burn
//! (behind the `burn` feature: training and ONNX export), and the metadata
//! that travels inside its exported ONNX file (always available, so that the
//! runtime can read a model without compiling Burn).

#[cfg(feature = "burn")]
pub mod align_cnn;
pub mod align_meta;
mod atomic;
mod error;
pub mod fsvm;
pub mod onnx_props;

pub use error::ModelError;

/// Result type of this crate.
pub type Result<T> = std::result::Result<T, ModelError>;
