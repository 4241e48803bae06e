//! Typed ground truth of captures (FORMATS.md §2, `truth`, keys by kind),
//! read strictly: a truth that is not an object, a documented key that is
//! missing or has a value of the wrong type is an error naming the key, never
//! a number read from the wrong place or a capture dropped in silence. Keys a
//! reader does not know are ignored, as everywhere in the formats.

use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};
use serde_json::Value;

use crate::capture::Kind;

/// A JSON object: the truth of one capture.
pub type TruthObject = serde_json::Map<String, Value>;

/// The two labels of a butt joint (FORMATS.md §2, `butt-joint`).
pub const JOINT_LABELS: [&str; 2] = ["aligned", "misaligned"];

/// The truth of one capture kind.
pub trait Truth: Sized {
    /// The capture kind whose sidecar carries this truth.
    const KIND: Kind;

    /// Reads the truth object; the error names the key at fault and what was
    /// expected (`truth.width_mm: invalid type: string "wide", expected f64`).
    fn from_object(t: &TruthObject) -> std::result::Result<Self, String>;

    /// Reads a truth value, which must be a JSON object.
    fn from_value(v: &Value) -> std::result::Result<Self, String> {
        match v {
            Value::Object(t) => Self::from_object(t),
            other => Err(format!("`truth` must be a JSON object with the {} keys, got {other}", Self::KIND)),
        }
    }
}

/// A key that must be present, of type `T`.
fn required<T: DeserializeOwned>(t: &TruthObject, key: &str) -> std::result::Result<T, String> {
    match t.get(key) {
        None => Err(format!("`truth.{key}` is missing")),
        Some(v) => T::deserialize(v).map_err(|e| format!("`truth.{key}`: {e}")),
    }
}

/// A key that may be absent or `null`, else of type `T`.
fn optional<T: DeserializeOwned>(t: &TruthObject, key: &str) -> std::result::Result<Option<T>, String> {
    match t.get(key) {
        None | Some(Value::Null) => Ok(None),
        Some(v) => T::deserialize(v).map(Some).map_err(|e| format!("`truth.{key}`: {e}")),
    }
}

/// A string key whose value is one of `allowed`.
fn one_of(t: &TruthObject, key: &str, allowed: &[&str]) -> std::result::Result<String, String> {
    let s: String = required(t, key)?;
    if allowed.contains(&s.as_str()) {
        Ok(s)
    } else {
        Err(format!("`truth.{key}` is `{s}`; expected one of {}", allowed.join(", ")))
    }
}

/// Ground truth of a `bead` capture; extra keys are ignored.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BeadTruth {
    /// Distance between the toes in the weld's cross-section (mm).
    pub width_mm: f64,
    /// Largest height of the bead above the line joining the toes (mm).
    pub height_mm: f64,
}

impl Truth for BeadTruth {
    const KIND: Kind = Kind::Bead;

    fn from_object(t: &TruthObject) -> std::result::Result<Self, String> {
        Ok(Self { width_mm: required(t, "width_mm")?, height_mm: required(t, "height_mm")? })
    }
}

/// Ground truth of a `butt-joint` capture; extra keys are ignored.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct JointTruth {
    /// Signed step between the plates, positive when the right plate is higher (mm).
    pub misalignment_mm: f64,
    /// Root opening between the plate faces (mm).
    pub gap_mm: f64,
    /// `aligned` or `misaligned`.
    pub label: String,
}

impl Truth for JointTruth {
    const KIND: Kind = Kind::ButtJoint;

    fn from_object(t: &TruthObject) -> std::result::Result<Self, String> {
        Ok(Self {
            misalignment_mm: required(t, "misalignment_mm")?,
            gap_mm: required(t, "gap_mm")?,
            label: one_of(t, "label", &JOINT_LABELS)?,
        })
    }
}

/// An ellipse of a nugget's truth, in pixels and degrees (`a ≥ b`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct EllipseTruth {
    /// Centre column (px).
    pub cx: f64,
    /// Centre row (px).
    pub cy: f64,
    /// Semi-major axis (px).
    pub a: f64,
    /// Semi-minor axis (px).
    pub b: f64,
    /// Angle of the major axis (degrees).
    pub angle_deg: f64,
}

/// Ground truth of a `nugget` capture; extra keys are ignored.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct NuggetTruth {
    /// One of the seven failure modes ([`crate::sim::nugget::MODES`]).
    pub failure_mode: String,
    /// The imprint's outer contour, when known.
    pub outer: Option<EllipseTruth>,
    /// The fusion zone's contour, when known.
    pub inner: Option<EllipseTruth>,
}

impl Truth for NuggetTruth {
    const KIND: Kind = Kind::Nugget;

    fn from_object(t: &TruthObject) -> std::result::Result<Self, String> {
        Ok(Self {
            failure_mode: one_of(t, "failure_mode", &crate::sim::nugget::MODES)?,
            outer: optional(t, "outer")?,
            inner: optional(t, "inner")?,
        })
    }
}

/// Ground truth of a `narrow-butt` frame; extra keys are ignored. The groove
/// keys are absent (or `null`) on frames that show no groove (laser frames).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct NarrowButtTruth {
    /// Workpiece plane normal, camera frame.
    pub surface_normal: [f64; 3],
    /// Workpiece plane distance term (mm).
    pub surface_d_mm: f64,
    /// Groove centre column at each row, `None` where no groove.
    pub groove_u_px: Option<Vec<Option<f64>>>,
    /// Groove width (mm).
    pub groove_width_mm: Option<f64>,
    /// Groove centre at the image's middle row, camera frame (mm).
    pub groove_point_mm: Option<[f64; 3]>,
}

impl Truth for NarrowButtTruth {
    const KIND: Kind = Kind::NarrowButt;

    fn from_object(t: &TruthObject) -> std::result::Result<Self, String> {
        Ok(Self {
            surface_normal: required(t, "surface_normal")?,
            surface_d_mm: required(t, "surface_d_mm")?,
            groove_u_px: optional(t, "groove_u_px")?,
            groove_width_mm: optional(t, "groove_width_mm")?,
            groove_point_mm: optional(t, "groove_point_mm")?,
        })
    }
}

/// Ground truth of a `multipass` frame; extra keys are ignored.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MultipassTruth {
    /// Bead border columns at the middle row, left to right; `None` where a
    /// border is outside the image.
    pub borders_u_px: Vec<Option<f64>>,
    /// The borders' 3-D points, camera frame (mm).
    pub borders_mm: Vec<[f64; 3]>,
}

impl Truth for MultipassTruth {
    const KIND: Kind = Kind::Multipass;

    fn from_object(t: &TruthObject) -> std::result::Result<Self, String> {
        let borders_u_px: Vec<Option<f64>> = required(t, "borders_u_px")?;
        let borders_mm: Vec<[f64; 3]> = required(t, "borders_mm")?;
        if borders_u_px.len() != borders_mm.len() {
            return Err(format!(
                "`truth.borders_u_px` has {} entries and `truth.borders_mm` {}; expected one point per border",
                borders_u_px.len(),
                borders_mm.len()
            ));
        }
        Ok(Self { borders_u_px, borders_mm })
    }
}

/// Checks a truth value against the typed truth of `kind`.
pub(crate) fn check(kind: Kind, v: &Value) -> std::result::Result<(), String> {
    match kind {
        Kind::Bead => BeadTruth::from_value(v).map(drop),
        Kind::ButtJoint => JointTruth::from_value(v).map(drop),
        Kind::Nugget => NuggetTruth::from_value(v).map(drop),
        Kind::NarrowButt => NarrowButtTruth::from_value(v).map(drop),
        Kind::Multipass => MultipassTruth::from_value(v).map(drop),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    fn err<T: Truth + std::fmt::Debug>(v: Value) -> String {
        T::from_value(&v).err().unwrap_or_default()
    }

    #[test]
    fn wrong_types_are_named_by_key() {
        let e = err::<BeadTruth>(json!([1, 2]));
        assert!(e.contains("`truth` must be a JSON object") && e.contains("bead"), "{e}");
        let e = err::<BeadTruth>(json!({"width_mm": [1, 2], "height_mm": 1.0}));
        assert!(e.starts_with("`truth.width_mm`: invalid type: sequence"), "{e}");
        let e = err::<BeadTruth>(json!({"width_mm": 8.0, "height_mm": "1.0"}));
        assert!(e.starts_with("`truth.height_mm`: invalid type: string"), "{e}");
        let e = err::<BeadTruth>(json!({"width_mm": 8.0}));
        assert_eq!(e, "`truth.height_mm` is missing");
        let e = err::<JointTruth>(json!({"misalignment_mm": 1, "gap_mm": 0, "label": "skewed"}));
        assert!(e.contains("`truth.label` is `skewed`; expected one of aligned, misaligned"), "{e}");
        let e = err::<NuggetTruth>(json!({"failure_mode": "melted"}));
        assert!(e.contains("`truth.failure_mode` is `melted`") && e.contains("skidding"), "{e}");
        let e = err::<NuggetTruth>(json!({"failure_mode": "crack", "outer": {"cx": 1, "cy": 2, "a": 3, "b": 2}}));
        assert!(e.contains("`truth.outer`") && e.contains("angle_deg"), "{e}");
        let e = err::<NarrowButtTruth>(json!({"surface_normal": [0, 0], "surface_d_mm": 5}));
        assert!(e.contains("`truth.surface_normal`"), "{e}");
        let e = err::<MultipassTruth>(json!({"borders_u_px": [1.0, null], "borders_mm": [[0, 0, 1]]}));
        assert!(e.contains("2 entries") && e.contains("`truth.borders_mm` 1"), "{e}");
    }

    #[test]
    fn documented_truths_read_and_unknown_keys_are_ignored() -> std::result::Result<(), String> {
        let b = BeadTruth::from_value(&json!({"width_mm": 8, "height_mm": 0.97, "toes_px": [[1, 2], [3, 4]]}))?;
        assert_eq!(b, BeadTruth { width_mm: 8.0, height_mm: 0.97 });
        let j = JointTruth::from_value(&json!({"misalignment_mm": -1.5, "gap_mm": 0.4, "label": "misaligned"}))?;
        assert_eq!((j.misalignment_mm, j.label.as_str()), (-1.5, "misaligned"));
        let ell = json!({"cx": 10.0, "cy": 20.0, "a": 5.0, "b": 4.0, "angle_deg": 30.0});
        let n = NuggetTruth::from_value(&json!({"failure_mode": "crack", "outer": ell, "thickness_mm": 1.2}))?;
        assert_eq!(n.outer.map(|e| e.angle_deg), Some(30.0));
        assert_eq!(n.inner, None);
        let g = NarrowButtTruth::from_value(&json!({
            "surface_normal": [0, 0, 1], "surface_d_mm": 80, "groove_u_px": [null, 301.5],
            "groove_width_mm": null, "groove_point_mm": [1, 2, 80]
        }))?;
        assert_eq!(g.groove_u_px, Some(vec![None, Some(301.5)]));
        assert_eq!((g.groove_width_mm, g.groove_point_mm), (None, Some([1.0, 2.0, 80.0])));
        let m = MultipassTruth::from_value(&json!({"borders_u_px": [null, 4], "borders_mm": [[0, 0, 1], [1, 0, 1]]}))?;
        assert_eq!(m.borders_u_px, vec![None, Some(4.0)]);
        Ok(())
    }
}
