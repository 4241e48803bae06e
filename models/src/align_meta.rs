//! What the alignment CNN needs besides its weights: the input it was trained
//! on (size, pitches, line width, stripe extractor), the normalisation, the
//! class names, the weldsight version and a hash of the training data. Saved
//! as `meta.json` beside the Burn weights and as ONNX `metadata_props`
//! (keys `weldsight.*`), so that the ONNX file alone is enough to run it.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use crate::{ModelError, Result};

/// The two classes, in output order.
pub const CLASS_NAMES: [&str; 2] = ["aligned", "misaligned"];
/// Prefix of the model's keys in `metadata_props`.
pub const KEY_PREFIX: &str = "weldsight.";

/// Preprocessing and provenance of a trained alignment model.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AlignMeta {
    /// Input rows.
    pub rows: usize,
    /// Input columns.
    pub cols: usize,
    /// Row pitch of the input (mm).
    pub row_pitch_mm: f64,
    /// Column pitch of the input (mm).
    pub col_pitch_mm: f64,
    /// Width of the drawn line (standard deviation, rows).
    pub line_sigma_rows: f64,
    /// Stripe extractor: `robust` or `paper`.
    pub stripe_source: String,
    /// Normalisation: the network sees `(x − input_mean) / input_std`.
    pub input_mean: f32,
    /// See `input_mean`.
    pub input_std: f32,
    /// Class names in output order.
    pub classes: Vec<String>,
    /// Misalignment threshold of the labels (mm).
    pub threshold_mm: f64,
    /// Version of weldsight that trained it.
    pub weldsight_version: String,
    /// FNV-1a hash (hex) of the training set: file names, labels and bytes.
    pub data_hash: String,
}

impl AlignMeta {
    /// The `metadata_props` entries.
    pub fn to_props(&self) -> Vec<(String, String)> {
        let p = |k: &str, v: String| (format!("{KEY_PREFIX}{k}"), v);
        vec![
            p("input_shape", format!("1,{},{}", self.rows, self.cols)),
            p("row_pitch_mm", self.row_pitch_mm.to_string()),
            p("col_pitch_mm", self.col_pitch_mm.to_string()),
            p("line_sigma_rows", self.line_sigma_rows.to_string()),
            p("stripe_source", self.stripe_source.clone()),
            p("input_mean", self.input_mean.to_string()),
            p("input_std", self.input_std.to_string()),
            p("classes", self.classes.join(",")),
            p("threshold_mm", self.threshold_mm.to_string()),
            p("version", self.weldsight_version.clone()),
            p("data_hash", self.data_hash.clone()),
        ]
    }

    /// Reads the entries written by [`Self::to_props`]; other keys are ignored.
    pub fn from_props(props: &[(String, String)]) -> Result<Self> {
        let map: BTreeMap<&str, &str> =
            props.iter().filter_map(|(k, v)| Some((k.strip_prefix(KEY_PREFIX)?, v.as_str()))).collect();
        let get = |k: &str| {
            map.get(k).copied().ok_or_else(|| ModelError::Metadata {
                key: format!("{KEY_PREFIX}{k}"),
                problem: "missing; expected a model exported by `weldsight export align`".into(),
            })
        };
        fn num<T: std::str::FromStr>(k: &str, v: &str) -> Result<T> {
            v.parse().map_err(|_| ModelError::Metadata {
                key: format!("{KEY_PREFIX}{k}"),
                problem: format!("`{v}` is not a number"),
            })
        }
        let shape = get("input_shape")?;
        let dims: Vec<usize> = shape.split(',').map(|d| num("input_shape", d.trim())).collect::<Result<_>>()?;
        let [1, rows, cols] = dims[..] else {
            return Err(ModelError::Metadata {
                key: format!("{KEY_PREFIX}input_shape"),
                problem: format!("`{shape}`: expected `1,ROWS,COLS`"),
            });
        };
        Ok(Self {
            rows,
            cols,
            row_pitch_mm: num("row_pitch_mm", get("row_pitch_mm")?)?,
            col_pitch_mm: num("col_pitch_mm", get("col_pitch_mm")?)?,
            line_sigma_rows: num("line_sigma_rows", get("line_sigma_rows")?)?,
            stripe_source: get("stripe_source")?.to_string(),
            input_mean: num("input_mean", get("input_mean")?)?,
            input_std: num("input_std", get("input_std")?)?,
            classes: get("classes")?.split(',').map(str::to_string).collect(),
            threshold_mm: num("threshold_mm", get("threshold_mm")?)?,
            weldsight_version: get("version")?.to_string(),
            data_hash: get("data_hash")?.to_string(),
        })
    }

    /// Loads `meta.json`.
    pub fn load(path: &std::path::Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(|source| ModelError::Io { path: path.into(), source })?;
        serde_json::from_str(&text).map_err(|e| ModelError::Format { path: path.into(), problem: e.to_string() })
    }

    /// Writes `meta.json`.
    pub fn save(&self, path: &std::path::Path) -> Result<()> {
        let text = serde_json::to_string_pretty(self)
            .map_err(|e| ModelError::Format { path: path.into(), problem: e.to_string() })?;
        std::fs::write(path, text).map_err(|source| ModelError::Io { path: path.into(), source })
    }
}

/// 64-bit FNV-1a, the hash of [`AlignMeta::data_hash`].
#[derive(Debug, Clone, Copy)]
pub struct Fnv1a(u64);

impl Default for Fnv1a {
    fn default() -> Self {
        Self(0xcbf2_9ce4_8422_2325)
    }
}

impl Fnv1a {
    /// Feeds bytes.
    pub fn update(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.0 ^= u64::from(b);
            self.0 = self.0.wrapping_mul(0x0000_0100_0000_01b3);
        }
    }

    /// The hash as 16 hex digits.
    pub fn hex(&self) -> String {
        format!("{:016x}", self.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn meta() -> AlignMeta {
        AlignMeta {
            rows: 32,
            cols: 16,
            row_pitch_mm: 0.125,
            col_pitch_mm: 1.5,
            line_sigma_rows: 1.0,
            stripe_source: "robust".into(),
            input_mean: 0.05,
            input_std: 0.2,
            classes: CLASS_NAMES.iter().map(|s| s.to_string()).collect(),
            threshold_mm: 1.0,
            weldsight_version: "0.1.0".into(),
            data_hash: "0123456789abcdef".into(),
        }
    }

    #[test]
    fn props_round_trip() -> Result<()> {
        let m = meta();
        assert_eq!(AlignMeta::from_props(&m.to_props())?, m);
        Ok(())
    }

    #[test]
    fn missing_key_is_named() {
        let mut props = meta().to_props();
        props.retain(|(k, _)| k != "weldsight.input_std");
        let e = AlignMeta::from_props(&props);
        assert!(e.is_err_and(|e| e.to_string().contains("weldsight.input_std")));
    }

    #[test]
    fn fnv1a_matches_the_published_test_vector() {
        // FNV-1a 64 of "a" is af63dc4c8601ec8c (Fowler, Noll, Vo test suite).
        let mut h = Fnv1a::default();
        h.update(b"a");
        assert_eq!(h.hex(), "af63dc4c8601ec8c");
    }
}
