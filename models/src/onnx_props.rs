//! `metadata_props` of an ONNX `ModelProto`, read and appended without an
//! ONNX protobuf crate.
//!
//! burn-onnx's exporter writes no metadata and its protobuf types are not
//! public (and `onnx-protobuf` pins a conflicting `protobuf`), so this module
//! writes the missing part itself: protobuf messages merge on concatenation,
//! so appending field 14 (`repeated StringStringEntryProto metadata_props`,
//! `key` = 1, `value` = 2, onnx.proto) to a serialized model adds entries
//! exactly as a protobuf library would. The reader walks the top-level fields
//! of the wire format (varint, 64-bit, length-delimited, 32-bit) and fails on
//! anything else, which is also how a file that is not ONNX is recognised.

use crate::{ModelError, Result};

/// Field number of `ModelProto.metadata_props`.
const METADATA_PROPS_FIELD: u64 = 14;
/// Field number of `ModelProto.graph`.
const GRAPH_FIELD: u64 = 7;
/// Field number of `ModelProto.ir_version`.
const IR_VERSION_FIELD: u64 = 1;

fn put_varint(out: &mut Vec<u8>, mut v: u64) {
    while v >= 0x80 {
        out.push((v as u8) | 0x80);
        v >>= 7;
    }
    out.push(v as u8);
}

fn put_bytes(out: &mut Vec<u8>, field: u64, bytes: &[u8]) {
    put_varint(out, (field << 3) | 2);
    put_varint(out, bytes.len() as u64);
    out.extend_from_slice(bytes);
}

/// Appends `(key, value)` entries to the serialized `ModelProto` in `model`.
pub fn append_metadata_props(model: &mut Vec<u8>, props: &[(String, String)]) {
    for (k, v) in props {
        let mut entry = Vec::with_capacity(k.len() + v.len() + 8);
        put_bytes(&mut entry, 1, k.as_bytes());
        put_bytes(&mut entry, 2, v.as_bytes());
        put_bytes(model, METADATA_PROPS_FIELD, &entry);
    }
}

fn get_varint(bytes: &[u8], at: &mut usize) -> Option<u64> {
    let mut v = 0u64;
    for shift in (0..64).step_by(7) {
        let b = *bytes.get(*at)?;
        *at += 1;
        v |= u64::from(b & 0x7f) << shift;
        if b & 0x80 == 0 {
            return Some(v);
        }
    }
    None
}

/// A field: its number and, for length-delimited fields, the payload.
type Field<'a> = (u64, Option<&'a [u8]>);

/// The fields of one message, in order.
fn fields(bytes: &[u8]) -> Option<Vec<Field<'_>>> {
    let mut at = 0;
    let mut out = Vec::new();
    while at < bytes.len() {
        let key = get_varint(bytes, &mut at)?;
        let (field, wire) = (key >> 3, key & 7);
        if field == 0 {
            return None;
        }
        match wire {
            0 => {
                get_varint(bytes, &mut at)?;
                out.push((field, None));
            }
            1 => {
                at = at.checked_add(8).filter(|&e| e <= bytes.len())?;
                out.push((field, None));
            }
            2 => {
                let len = usize::try_from(get_varint(bytes, &mut at)?).ok()?;
                let end = at.checked_add(len).filter(|&e| e <= bytes.len())?;
                out.push((field, bytes.get(at..end)));
                at = end;
            }
            5 => {
                at = at.checked_add(4).filter(|&e| e <= bytes.len())?;
                out.push((field, None));
            }
            _ => return None,
        }
    }
    Some(out)
}

/// Reads `metadata_props` of a serialized ONNX model, in file order.
/// `origin` names the file in errors. A byte string that is not a protobuf
/// `ModelProto` with an `ir_version` and a graph is refused as "not ONNX".
pub fn read_metadata_props(bytes: &[u8], origin: &std::path::Path) -> Result<Vec<(String, String)>> {
    let not_onnx = |why: &str| ModelError::Format {
        path: origin.to_path_buf(),
        problem: format!("not an ONNX model ({why}); expected a ModelProto as written by `weldsight export align`"),
    };
    let top = fields(bytes).ok_or_else(|| not_onnx("the bytes are not a protobuf message"))?;
    if !top.iter().any(|(f, _)| *f == IR_VERSION_FIELD) || !top.iter().any(|(f, p)| *f == GRAPH_FIELD && p.is_some()) {
        return Err(not_onnx("no ir_version or no graph"));
    }
    let mut props = Vec::new();
    for (f, payload) in top {
        let (METADATA_PROPS_FIELD, Some(entry)) = (f, payload) else { continue };
        let inner = fields(entry).ok_or_else(|| not_onnx("a metadata entry is not a protobuf message"))?;
        let (mut key, mut value) = (String::new(), String::new());
        for (g, p) in inner {
            let text = p.map(|b| String::from_utf8_lossy(b).into_owned()).unwrap_or_default();
            match g {
                1 => key = text,
                2 => value = text,
                _ => {}
            }
        }
        props.push((key, value));
    }
    Ok(props)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A hand-built minimal ModelProto: ir_version 8 and an empty graph.
    fn tiny_model() -> Vec<u8> {
        let mut m = Vec::new();
        put_varint(&mut m, IR_VERSION_FIELD << 3);
        put_varint(&mut m, 8);
        put_bytes(&mut m, GRAPH_FIELD, &[]);
        m
    }

    #[test]
    fn appended_props_read_back_in_order() -> Result<()> {
        let mut m = tiny_model();
        let props = vec![("a".to_string(), "1".to_string()), ("long".to_string(), "x".repeat(300))];
        append_metadata_props(&mut m, &props);
        assert_eq!(read_metadata_props(&m, std::path::Path::new("m.onnx"))?, props);
        Ok(())
    }

    #[test]
    fn hand_encoded_entry_matches_the_wire_format() {
        let mut m = Vec::new();
        append_metadata_props(&mut m, &[("k".into(), "v".into())]);
        // Field 14, wire type 2 → 0x72; entry of 6 bytes: 0x0a 1 'k' 0x12 1 'v'.
        assert_eq!(m, vec![0x72, 6, 0x0a, 1, b'k', 0x12, 1, b'v']);
    }

    #[test]
    fn text_and_truncated_files_are_not_onnx() {
        let p = std::path::Path::new("model.onnx");
        let err = read_metadata_props(b"this is a text file, not a model\n", p);
        assert!(err.is_err_and(|e| e.to_string().contains("not an ONNX model")));
        let mut m = tiny_model();
        append_metadata_props(&mut m, &[("key".into(), "value".into())]);
        m.truncate(m.len() - 2);
        assert!(read_metadata_props(&m, p).is_err());
    }
}
