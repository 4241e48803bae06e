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
/// Most input values (`rows × cols`) a model may ask for: far above the
/// 32×16 of the default model, far below what would exhaust memory.
pub const MAX_INPUT_VALUES: usize = 1 << 20;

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
    /// Checks every value a model's input and output depend on: sizes,
    /// pitches and the line width positive, the normalisation finite with
    /// `input_std > 0` (a zero spread turns every input into NaN or ±inf and
    /// every output into a made-up class), the known stripe extractor and
    /// the two classes in order. Errors name the `weldsight.*` key.
    pub fn validate(&self) -> Result<()> {
        let bad = |k: &str, problem: String| ModelError::Metadata { key: format!("{KEY_PREFIX}{k}"), problem };
        let values = self.rows.checked_mul(self.cols).filter(|&n| n <= MAX_INPUT_VALUES);
        if self.rows == 0 || self.cols == 0 || values.is_none() {
            return Err(bad(
                "input_shape",
                format!(
                    "`1,{},{}`: expected positive sides with at most {MAX_INPUT_VALUES} values (MAX_INPUT_VALUES)",
                    self.rows, self.cols
                ),
            ));
        }
        let positive = [
            ("row_pitch_mm", self.row_pitch_mm),
            ("col_pitch_mm", self.col_pitch_mm),
            ("line_sigma_rows", self.line_sigma_rows),
            ("threshold_mm", self.threshold_mm),
            ("input_std", f64::from(self.input_std)),
        ];
        for (k, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                return Err(bad(k, format!("`{v}`: expected a finite number > 0")));
            }
        }
        if !self.input_mean.is_finite() {
            return Err(bad("input_mean", format!("`{}`: expected a finite number", self.input_mean)));
        }
        if features::align_input::StripeSource::parse(&self.stripe_source).is_none() {
            return Err(bad("stripe_source", format!("`{}`: expected `robust` or `paper`", self.stripe_source)));
        }
        if self.classes != CLASS_NAMES {
            return Err(bad("classes", format!("`{}`: expected `{}`", self.classes.join(","), CLASS_NAMES.join(","))));
        }
        Ok(())
    }

    /// The metadata of an exported ONNX model: reads `metadata_props`
    /// (verifying the file's checksum and that its weights are finite,
    /// [`crate::onnx_props::read_metadata_props`]), then [`Self::from_props`].
    pub fn from_onnx(bytes: &[u8], origin: &std::path::Path) -> Result<Self> {
        Self::from_props(&crate::onnx_props::read_metadata_props(bytes, origin)?)
    }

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

    /// Reads the entries written by [`Self::to_props`] and validates them
    /// ([`Self::validate`]); other keys are ignored. The file's checksum,
    /// [`crate::onnx_props::CHECKSUM_KEY`], must be among them (it is
    /// verified against the file's bytes by
    /// [`crate::onnx_props::read_metadata_props`]).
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
        let meta = Self {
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
        };
        get("checksum")?;
        meta.validate()?;
        Ok(meta)
    }

    /// Loads and validates `meta.json`.
    pub fn load(path: &std::path::Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(|source| ModelError::Io { path: path.into(), source })?;
        let meta: Self = serde_json::from_str(&text)
            .map_err(|e| ModelError::Format { path: path.into(), problem: e.to_string() })?;
        meta.validate().map_err(|e| ModelError::Format { path: path.into(), problem: e.to_string() })?;
        Ok(meta)
    }

    /// Validates ([`Self::validate`]) and writes `meta.json` atomically (a
    /// temporary file renamed over it).
    pub fn save(&self, path: &std::path::Path) -> Result<()> {
        self.validate().map_err(|e| ModelError::Format { path: path.into(), problem: e.to_string() })?;
        let text = serde_json::to_string_pretty(self)
            .map_err(|e| ModelError::Format { path: path.into(), problem: e.to_string() })?;
        crate::atomic::write_atomic(path, text.as_bytes())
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

/// A complete metadata record for an input of `rows × cols`, for the unit
/// tests of this crate.
#[cfg(test)]
pub(crate) fn test_meta(rows: usize, cols: usize) -> AlignMeta {
    AlignMeta {
        rows,
        cols,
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

#[cfg(test)]
mod tests {
    use super::*;

    fn meta() -> AlignMeta {
        test_meta(32, 16)
    }

    /// The entries of an exported file: the metadata and a checksum.
    fn props(m: &AlignMeta) -> Vec<(String, String)> {
        let mut p = m.to_props();
        p.push((crate::onnx_props::CHECKSUM_KEY.into(), "0123456789abcdef".into()));
        p
    }

    #[test]
    fn props_round_trip() -> Result<()> {
        let m = meta();
        assert_eq!(AlignMeta::from_props(&props(&m))?, m);
        Ok(())
    }

    #[test]
    fn a_zero_or_non_finite_normalisation_is_refused_by_key() {
        let cases: [(&str, &str, &str); 7] = [
            ("weldsight.input_std", "0", "expected a finite number > 0"),
            ("weldsight.input_std", "NaN", "expected a finite number > 0"),
            ("weldsight.input_std", "-0.2", "expected a finite number > 0"),
            ("weldsight.input_mean", "inf", "expected a finite number"),
            ("weldsight.row_pitch_mm", "NaN", "> 0"),
            ("weldsight.input_shape", "1,0,16", "positive sides"),
            ("weldsight.classes", "misaligned,aligned", "expected `aligned,misaligned`"),
        ];
        for (key, value, want) in cases {
            let mut p = props(&meta());
            for (k, v) in &mut p {
                if k == key {
                    *v = value.to_string();
                }
            }
            let e = AlignMeta::from_props(&p).err().map(|e| e.to_string()).unwrap_or_default();
            assert!(e.contains(key) && e.contains(want), "{key} = {value}: {e}");
        }
        let mut p = props(&meta());
        p.retain(|(k, _)| k != crate::onnx_props::CHECKSUM_KEY);
        let e = AlignMeta::from_props(&p).err().map(|e| e.to_string()).unwrap_or_default();
        assert!(e.contains("weldsight.checksum") && e.contains("missing"), "{e}");
    }

    #[test]
    fn meta_json_is_validated_on_load_and_saved_atomically() -> Result<()> {
        let nanos = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_nanos());
        let dir = std::env::temp_dir().join(format!("weldsight-meta-{}-{nanos}", std::process::id()));
        std::fs::create_dir_all(&dir).map_err(|source| ModelError::Io { path: dir.clone(), source })?;
        let path = dir.join("meta.json");
        meta().save(&path)?;
        assert_eq!(AlignMeta::load(&path)?, meta());
        // A model that cannot work is not written, and the old file stays.
        assert!(AlignMeta { input_std: 0.0, ..meta() }.save(&path).is_err());
        assert_eq!(AlignMeta::load(&path)?, meta());
        let n = std::fs::read_dir(&dir).map(|d| d.count()).unwrap_or(0);
        assert_eq!(n, 1, "no temporary file left beside meta.json");
        let text = std::fs::read_to_string(&path).map_err(|source| ModelError::Io { path: path.clone(), source })?;
        let zero = text.replace("\"input_std\": 0.2", "\"input_std\": 0.0");
        assert_ne!(zero, text);
        std::fs::write(&path, zero).map_err(|source| ModelError::Io { path: path.clone(), source })?;
        let e = AlignMeta::load(&path).err().map(|e| e.to_string()).unwrap_or_default();
        assert!(e.contains("meta.json") && e.contains("weldsight.input_std"), "{e}");
        std::fs::remove_dir_all(&dir).ok();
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
