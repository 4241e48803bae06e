//! Finds the first non-finite number (NaN or ±∞) anywhere in a value that
//! implements `serde::Serialize`: the check [`crate::record::Record`] applies
//! to every pipeline result before it may leave as `ok: true`.
//!
//! Why a serializer: serde_json writes NaN as `null`, so a NaN width would
//! otherwise reach a station as a verdict with a missing number. Walking the
//! result through serde covers every field of every result type, present and
//! future, without a per-pipeline list of fields to check.

use std::fmt::Display;

use serde::Serialize;
use serde::ser;

/// The path of the first non-finite number in `value` (`width_mm`,
/// `borders_mm[2][1]`, `plane.normal[0]`), or `None` when every number is
/// finite. A value that cannot be serialised at all is reported by its error.
pub fn first_non_finite<T: Serialize + ?Sized>(value: &T) -> Option<String> {
    let mut walker = Walker { path: Vec::new() };
    match value.serialize(&mut walker) {
        Ok(()) => None,
        Err(Found(path)) => Some(path),
    }
}

/// Where the walk stopped: the path of the non-finite number.
#[derive(Debug)]
struct Found(String);

impl Display for Found {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for Found {}

impl ser::Error for Found {
    fn custom<M: Display>(msg: M) -> Self {
        Found(format!("(not serialisable: {msg})"))
    }
}

enum Step {
    Key(String),
    Index(usize),
}

struct Walker {
    path: Vec<Step>,
}

impl Walker {
    fn found(&self) -> Found {
        let mut s = String::new();
        for step in &self.path {
            match step {
                Step::Key(k) if s.is_empty() => s.push_str(k),
                Step::Key(k) => {
                    s.push('.');
                    s.push_str(k);
                }
                Step::Index(i) => s.push_str(&format!("[{i}]")),
            }
        }
        if s.is_empty() {
            s.push_str("(the value)");
        }
        Found(s)
    }

    fn number(&self, x: f64) -> Result<(), Found> {
        if x.is_finite() { Ok(()) } else { Err(self.found()) }
    }

    fn at<T: Serialize + ?Sized>(&mut self, step: Step, value: &T) -> Result<(), Found> {
        self.path.push(step);
        let r = value.serialize(&mut *self);
        self.path.pop();
        r
    }
}

/// A sequence being walked: its own element counter.
struct Seq<'a> {
    walker: &'a mut Walker,
    index: usize,
}

impl Seq<'_> {
    fn element<T: Serialize + ?Sized>(&mut self, value: &T) -> Result<(), Found> {
        let i = self.index;
        self.index += 1;
        self.walker.at(Step::Index(i), value)
    }
}

/// A map being walked: the last key, as text.
struct MapWalk<'a> {
    walker: &'a mut Walker,
    key: String,
}

macro_rules! finite_ok {
    ($($name:ident: $t:ty),*) => {
        $(fn $name(self, _v: $t) -> Result<(), Found> { Ok(()) })*
    };
}

impl<'a> ser::Serializer for &'a mut Walker {
    type Ok = ();
    type Error = Found;
    type SerializeSeq = Seq<'a>;
    type SerializeTuple = Seq<'a>;
    type SerializeTupleStruct = Seq<'a>;
    type SerializeTupleVariant = Seq<'a>;
    type SerializeMap = MapWalk<'a>;
    type SerializeStruct = MapWalk<'a>;
    type SerializeStructVariant = MapWalk<'a>;

    finite_ok!(serialize_bool: bool, serialize_i8: i8, serialize_i16: i16, serialize_i32: i32, serialize_i64: i64,
        serialize_u8: u8, serialize_u16: u16, serialize_u32: u32, serialize_u64: u64, serialize_char: char,
        serialize_str: &str, serialize_bytes: &[u8]);

    fn serialize_f32(self, v: f32) -> Result<(), Found> {
        self.number(f64::from(v))
    }
    fn serialize_f64(self, v: f64) -> Result<(), Found> {
        self.number(v)
    }
    fn serialize_none(self) -> Result<(), Found> {
        Ok(())
    }
    fn serialize_some<T: Serialize + ?Sized>(self, value: &T) -> Result<(), Found> {
        value.serialize(self)
    }
    fn serialize_unit(self) -> Result<(), Found> {
        Ok(())
    }
    fn serialize_unit_struct(self, _name: &'static str) -> Result<(), Found> {
        Ok(())
    }
    fn serialize_unit_variant(self, _name: &'static str, _i: u32, _variant: &'static str) -> Result<(), Found> {
        Ok(())
    }
    fn serialize_newtype_struct<T: Serialize + ?Sized>(self, _name: &'static str, value: &T) -> Result<(), Found> {
        value.serialize(self)
    }
    fn serialize_newtype_variant<T: Serialize + ?Sized>(
        self,
        _name: &'static str,
        _i: u32,
        variant: &'static str,
        value: &T,
    ) -> Result<(), Found> {
        self.at(Step::Key(variant.to_string()), value)
    }
    fn serialize_seq(self, _len: Option<usize>) -> Result<Seq<'a>, Found> {
        Ok(Seq { walker: self, index: 0 })
    }
    fn serialize_tuple(self, len: usize) -> Result<Seq<'a>, Found> {
        self.serialize_seq(Some(len))
    }
    fn serialize_tuple_struct(self, _name: &'static str, len: usize) -> Result<Seq<'a>, Found> {
        self.serialize_seq(Some(len))
    }
    fn serialize_tuple_variant(
        self,
        _name: &'static str,
        _i: u32,
        _variant: &'static str,
        len: usize,
    ) -> Result<Seq<'a>, Found> {
        self.serialize_seq(Some(len))
    }
    fn serialize_map(self, _len: Option<usize>) -> Result<MapWalk<'a>, Found> {
        Ok(MapWalk { walker: self, key: String::new() })
    }
    fn serialize_struct(self, _name: &'static str, _len: usize) -> Result<MapWalk<'a>, Found> {
        Ok(MapWalk { walker: self, key: String::new() })
    }
    fn serialize_struct_variant(
        self,
        _name: &'static str,
        _i: u32,
        _variant: &'static str,
        _len: usize,
    ) -> Result<MapWalk<'a>, Found> {
        Ok(MapWalk { walker: self, key: String::new() })
    }
}

/// The four sequence-like serde traits, each walking its elements in order.
macro_rules! walk_elements {
    ($($trait:ident :: $method:ident),*) => {$(
        impl ser::$trait for Seq<'_> {
            type Ok = ();
            type Error = Found;
            fn $method<T: Serialize + ?Sized>(&mut self, value: &T) -> Result<(), Found> {
                self.element(value)
            }
            fn end(self) -> Result<(), Found> {
                Ok(())
            }
        }
    )*};
}

walk_elements!(
    SerializeSeq::serialize_element,
    SerializeTuple::serialize_element,
    SerializeTupleStruct::serialize_field,
    SerializeTupleVariant::serialize_field
);

impl ser::SerializeMap for MapWalk<'_> {
    type Ok = ();
    type Error = Found;
    /// A key is walked for its text only (a key is never a measurement):
    /// a string as it is, anything else as JSON.
    fn serialize_key<T: Serialize + ?Sized>(&mut self, key: &T) -> Result<(), Found> {
        self.key = match serde_json::to_value(key) {
            Ok(serde_json::Value::String(k)) => k,
            Ok(other) => other.to_string(),
            Err(e) => return Err(Found(format!("(a map key that is not serialisable: {e})"))),
        };
        Ok(())
    }
    fn serialize_value<T: Serialize + ?Sized>(&mut self, value: &T) -> Result<(), Found> {
        let key = std::mem::take(&mut self.key);
        self.walker.at(Step::Key(key), value)
    }
    fn end(self) -> Result<(), Found> {
        Ok(())
    }
}

/// The two struct serde traits, each walking its fields by name.
macro_rules! walk_fields {
    ($($trait:ident),*) => {$(
        impl ser::$trait for MapWalk<'_> {
            type Ok = ();
            type Error = Found;
            fn serialize_field<T: Serialize + ?Sized>(&mut self, key: &'static str, value: &T) -> Result<(), Found> {
                self.walker.at(Step::Key(key.to_string()), value)
            }
            fn end(self) -> Result<(), Found> {
                Ok(())
            }
        }
    )*};
}

walk_fields!(SerializeStruct, SerializeStructVariant);

#[cfg(test)]
mod tests {
    use std::collections::BTreeMap;

    use super::*;

    #[derive(Serialize)]
    struct Inner {
        normal: [f64; 3],
        d_mm: f32,
    }

    #[derive(Serialize)]
    struct Outer {
        width_mm: f64,
        label: &'static str,
        points: Vec<Option<[f64; 3]>>,
        plane: Option<Inner>,
        votes: BTreeMap<String, f64>,
    }

    fn outer() -> Outer {
        Outer {
            width_mm: 8.0,
            label: "accept",
            points: vec![Some([1.0, 2.0, 3.0]), None, Some([4.0, 5.0, 6.0])],
            plane: Some(Inner { normal: [0.0, 0.0, 1.0], d_mm: 60.0 }),
            votes: BTreeMap::from([("crack".to_string(), 0.25), ("normal".to_string(), 0.75)]),
        }
    }

    #[test]
    fn finite_values_pass_and_each_non_finite_one_is_named_by_its_path() {
        assert_eq!(first_non_finite(&outer()), None);
        let mut o = outer();
        o.width_mm = f64::NAN;
        assert_eq!(first_non_finite(&o).as_deref(), Some("width_mm"));
        let mut o = outer();
        o.points[2] = Some([4.0, f64::INFINITY, 6.0]);
        assert_eq!(first_non_finite(&o).as_deref(), Some("points[2][1]"));
        let mut o = outer();
        o.plane = Some(Inner { normal: [0.0, 0.0, 1.0], d_mm: f32::NEG_INFINITY });
        assert_eq!(first_non_finite(&o).as_deref(), Some("plane.d_mm"));
        let mut o = outer();
        o.votes.insert("normal".into(), f64::NAN);
        assert_eq!(first_non_finite(&o).as_deref(), Some("votes.normal"));
        assert_eq!(first_non_finite(&f64::NAN).as_deref(), Some("(the value)"));
        assert_eq!(first_non_finite(&vec![1.0f32, 2.0]), None);
    }
}
