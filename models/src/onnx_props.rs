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
//!
//! Integrity: `weldsight export align` appends a last entry
//! [`CHECKSUM_KEY`], the FNV-1a 64 of every other byte of the file, and
//! refuses to export non-finite weights; [`read_metadata_props`] verifies the
//! checksum when the file has one and refuses a model whose float
//! initializers (its weights) hold a NaN or an infinity, so that a damaged or
//! edited model is an error, never a verdict.

use std::ops::Range;

use crate::align_meta::Fnv1a;
use crate::{ModelError, Result};

/// Key of the model file's checksum in `metadata_props`: FNV-1a 64 (hex) of
/// the file's bytes without this entry.
pub const CHECKSUM_KEY: &str = "weldsight.checksum";
/// Field number of `GraphProto.initializer`.
const INITIALIZER_FIELD: u64 = 5;
/// Field numbers of `TensorProto`: `data_type`, `float_data`, `name`,
/// `raw_data`, `double_data`.
const TENSOR_DATA_TYPE: u64 = 2;
const TENSOR_FLOAT_DATA: u64 = 4;
const TENSOR_NAME: u64 = 8;
const TENSOR_RAW_DATA: u64 = 9;
const TENSOR_DOUBLE_DATA: u64 = 10;
/// `TensorProto.DataType` values of 32- and 64-bit floats.
const ONNX_FLOAT: u64 = 1;
const ONNX_DOUBLE: u64 = 11;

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

/// One field of a message: its number, its value (varint or fixed-width
/// number, or the payload of a length-delimited field) and its byte span.
struct Field<'a> {
    number: u64,
    value: Option<u64>,
    payload: Option<&'a [u8]>,
    span: Range<usize>,
}

fn fixed(bytes: &[u8], at: usize, n: usize) -> Option<u64> {
    let b = bytes.get(at..at.checked_add(n)?)?;
    Some(b.iter().rev().fold(0u64, |v, &x| (v << 8) | u64::from(x)))
}

/// The fields of one message, in order.
fn fields(bytes: &[u8]) -> Option<Vec<Field<'_>>> {
    let mut at = 0;
    let mut out = Vec::new();
    while at < bytes.len() {
        let start = at;
        let key = get_varint(bytes, &mut at)?;
        let (number, wire) = (key >> 3, key & 7);
        if number == 0 {
            return None;
        }
        let (value, payload) = match wire {
            0 => (Some(get_varint(bytes, &mut at)?), None),
            1 | 5 => {
                let n = if wire == 1 { 8 } else { 4 };
                let v = fixed(bytes, at, n)?;
                at += n;
                (Some(v), None)
            }
            2 => {
                let len = usize::try_from(get_varint(bytes, &mut at)?).ok()?;
                let end = at.checked_add(len).filter(|&e| e <= bytes.len())?;
                let payload = bytes.get(at..end);
                at = end;
                (None, payload)
            }
            _ => return None,
        };
        out.push(Field { number, value, payload, span: start..at });
    }
    Some(out)
}

/// FNV-1a 64 (hex) of `bytes` without the byte range `skip`.
fn checksum_without(bytes: &[u8], skip: Range<usize>) -> String {
    let mut h = Fnv1a::default();
    h.update(bytes.get(..skip.start).unwrap_or_default());
    h.update(bytes.get(skip.end..).unwrap_or_default());
    h.hex()
}

/// Appends the [`CHECKSUM_KEY`] entry: the FNV-1a 64 of the bytes so far.
pub fn append_checksum(model: &mut Vec<u8>) {
    let len = model.len();
    let sum = checksum_without(model, len..len);
    append_metadata_props(model, &[(CHECKSUM_KEY.to_string(), sum)]);
}

/// Checks that every float initializer of the graph (the weights) is finite;
/// `origin` names the file in errors.
pub fn check_finite_weights(bytes: &[u8], origin: &std::path::Path) -> Result<()> {
    let bad = |problem: String| ModelError::Format { path: origin.to_path_buf(), problem };
    let not_onnx = || bad("not an ONNX model (the graph is not a protobuf message)".into());
    let top = fields(bytes).ok_or_else(not_onnx)?;
    for graph in top.iter().filter(|f| f.number == GRAPH_FIELD).filter_map(|f| f.payload) {
        for (i, init) in fields(graph).ok_or_else(not_onnx)?.iter().enumerate() {
            let (INITIALIZER_FIELD, Some(tensor)) = (init.number, init.payload) else { continue };
            let tf = fields(tensor).ok_or_else(not_onnx)?;
            let name = tf
                .iter()
                .find(|f| f.number == TENSOR_NAME)
                .and_then(|f| f.payload)
                .map_or_else(|| format!("#{i}"), |b| String::from_utf8_lossy(b).into_owned());
            let dtype = tf.iter().find(|f| f.number == TENSOR_DATA_TYPE).and_then(|f| f.value);
            let mut values: Vec<f64> = Vec::new();
            for f in &tf {
                match (f.number, dtype, f.payload, f.value) {
                    (TENSOR_RAW_DATA, Some(ONNX_FLOAT), Some(b), _) | (TENSOR_FLOAT_DATA, _, Some(b), _) => values
                        .extend(b.chunks_exact(4).map(|c| f64::from(f32::from_le_bytes([c[0], c[1], c[2], c[3]])))),
                    (TENSOR_RAW_DATA, Some(ONNX_DOUBLE), Some(b), _) | (TENSOR_DOUBLE_DATA, _, Some(b), _) => values
                        .extend(
                            b.chunks_exact(8)
                                .map(|c| f64::from_le_bytes([c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7]])),
                        ),
                    (TENSOR_FLOAT_DATA, _, None, Some(v)) => values.push(f64::from(f32::from_bits(v as u32))),
                    (TENSOR_DOUBLE_DATA, _, None, Some(v)) => values.push(f64::from_bits(v)),
                    _ => {}
                }
                if let Some((k, x)) = values.iter().enumerate().find(|(_, x)| !x.is_finite()) {
                    return Err(bad(format!(
                        "initializer `{name}` holds {x} at index {k}; expected finite weights (the model is damaged, \
                         or its training diverged)"
                    )));
                }
                values.clear();
            }
        }
    }
    Ok(())
}

/// Reads `metadata_props` of a serialized ONNX model, in file order.
/// `origin` names the file in errors. A byte string that is not a protobuf
/// `ModelProto` with an `ir_version` and a graph is refused as "not ONNX";
/// a file whose [`CHECKSUM_KEY`] does not match its bytes, or whose weights
/// are not finite ([`check_finite_weights`]), is refused too.
pub fn read_metadata_props(bytes: &[u8], origin: &std::path::Path) -> Result<Vec<(String, String)>> {
    let not_onnx = |why: &str| ModelError::Format {
        path: origin.to_path_buf(),
        problem: format!("not an ONNX model ({why}); expected a ModelProto as written by `weldsight export align`"),
    };
    let top = fields(bytes).ok_or_else(|| not_onnx("the bytes are not a protobuf message"))?;
    if !top.iter().any(|f| f.number == IR_VERSION_FIELD)
        || !top.iter().any(|f| f.number == GRAPH_FIELD && f.payload.is_some())
    {
        return Err(not_onnx("no ir_version or no graph"));
    }
    let mut props = Vec::new();
    let mut checksum: Option<(String, Range<usize>)> = None;
    for f in &top {
        let (METADATA_PROPS_FIELD, Some(entry)) = (f.number, f.payload) else { continue };
        let inner = fields(entry).ok_or_else(|| not_onnx("a metadata entry is not a protobuf message"))?;
        let (mut key, mut value) = (String::new(), String::new());
        for g in inner {
            let text = g.payload.map(|b| String::from_utf8_lossy(b).into_owned()).unwrap_or_default();
            match g.number {
                1 => key = text,
                2 => value = text,
                _ => {}
            }
        }
        if key == CHECKSUM_KEY {
            if checksum.is_some() {
                return Err(ModelError::Metadata { key, problem: "appears twice; expected one checksum".into() });
            }
            checksum = Some((value.clone(), f.span.clone()));
        }
        props.push((key, value));
    }
    if let Some((found, span)) = checksum {
        let expected = checksum_without(bytes, span);
        if found != expected {
            return Err(ModelError::Format {
                path: origin.to_path_buf(),
                problem: format!(
                    "checksum mismatch: `{CHECKSUM_KEY}` says {found}, the file's bytes hash to {expected}; \
                     the model was damaged or changed after `weldsight export align`"
                ),
            });
        }
    }
    check_finite_weights(bytes, origin)?;
    Ok(props)
}

/// Field numbers of `GraphProto`: `node`, `input`, `output`, `value_info`.
const GRAPH_NODE: u64 = 1;
const GRAPH_INPUT: u64 = 11;
const GRAPH_OUTPUT: u64 = 12;
const GRAPH_VALUE_INFO: u64 = 13;
/// Field numbers of `NodeProto`: `input`, `output` (repeated strings).
const NODE_INPUT: u64 = 1;
const NODE_OUTPUT: u64 = 2;
/// Field number of `ValueInfoProto.name`.
const VALUE_INFO_NAME: u64 = 1;

/// The names of the graph's inputs and outputs (`GraphProto.input` and
/// `.output`), in file order; inputs that are initializers (weights listed
/// as inputs by older exporters) are left out. `None` when `model` is not a
/// `ModelProto` with a graph.
pub fn graph_io_names(model: &[u8]) -> Option<(Vec<String>, Vec<String>)> {
    let graph = fields(model)?.into_iter().find(|f| f.number == GRAPH_FIELD)?.payload?;
    let graph_fields = fields(graph)?;
    let mut initializers = Vec::new();
    for f in graph_fields.iter().filter(|f| f.number == INITIALIZER_FIELD) {
        let name = fields(f.payload?)?.into_iter().find(|g| g.number == TENSOR_NAME).and_then(|g| g.payload);
        initializers.extend(name.map(|b| String::from_utf8_lossy(b).into_owned()));
    }
    let (mut inputs, mut outputs) = (Vec::new(), Vec::new());
    for f in &graph_fields {
        if f.number != GRAPH_INPUT && f.number != GRAPH_OUTPUT {
            continue;
        }
        let name = fields(f.payload?)?.into_iter().find(|g| g.number == VALUE_INFO_NAME).and_then(|g| g.payload)?;
        let name = String::from_utf8_lossy(name).into_owned();
        match f.number {
            GRAPH_INPUT if !initializers.contains(&name) => inputs.push(name),
            GRAPH_OUTPUT => outputs.push(name),
            _ => {}
        }
    }
    Some((inputs, outputs))
}

/// Every value name of the graph: node inputs and outputs, initializers.
fn graph_value_names(model: &[u8]) -> Option<Vec<String>> {
    let graph = fields(model)?.into_iter().find(|f| f.number == GRAPH_FIELD)?.payload?;
    let mut names = Vec::new();
    for f in fields(graph)? {
        let wanted: &[u64] = match f.number {
            GRAPH_NODE => &[NODE_INPUT, NODE_OUTPUT],
            INITIALIZER_FIELD => &[TENSOR_NAME],
            _ => continue,
        };
        for g in fields(f.payload?)?.into_iter().filter(|g| wanted.contains(&g.number)) {
            names.extend(g.payload.map(|b| String::from_utf8_lossy(b).into_owned()));
        }
    }
    Some(names)
}

/// Re-encodes the length-delimited fields of `message` whose number is in
/// `strings` through `rename`, and every other field as it was.
fn rewrite_strings(message: &[u8], strings: &[u64], rename: &dyn Fn(&[u8]) -> Option<Vec<u8>>) -> Option<Vec<u8>> {
    let mut out = Vec::with_capacity(message.len() + 16);
    for f in fields(message)? {
        match f.payload.filter(|_| strings.contains(&f.number)).and_then(rename) {
            Some(new) => put_bytes(&mut out, f.number, &new),
            None => out.extend_from_slice(message.get(f.span)?),
        }
    }
    Some(out)
}

/// Renames the graph's single input and single output of the serialized
/// `ModelProto` in `model` to `input` and `output`: the `GraphProto.input` /
/// `.output` / `.value_info` entries and every node input and output that
/// names them. burn-onnx names them after its trace (`tensor_6`,
/// `tensor_23`); a user's tools show these names. Call before appending the
/// checksum. `origin` names the model in errors; a graph with another number
/// of inputs or outputs, or a new name already used in the graph, is refused.
pub fn rename_graph_io(model: &[u8], input: &str, output: &str, origin: &std::path::Path) -> Result<Vec<u8>> {
    let bad = |problem: String| ModelError::Format { path: origin.to_path_buf(), problem };
    let (inputs, outputs) =
        graph_io_names(model).ok_or_else(|| bad("not an ONNX model (no readable graph to rename)".into()))?;
    let ([old_in], [old_out]) = (inputs.as_slice(), outputs.as_slice()) else {
        return Err(bad(format!(
            "the graph has {} inputs and {} outputs; expected 1 and 1 to name `{input}` and `{output}`",
            inputs.len(),
            outputs.len()
        )));
    };
    if (old_in.as_str(), old_out.as_str()) == (input, output) {
        return Ok(model.to_vec());
    }
    let map = [
        (old_in.as_bytes().to_vec(), input.as_bytes().to_vec()),
        (old_out.as_bytes().to_vec(), output.as_bytes().to_vec()),
    ];
    let used = graph_value_names(model).ok_or_else(|| bad("not an ONNX model (no readable graph)".into()))?;
    let taken = |n: &str| n != old_in && n != old_out && used.iter().any(|u| u == n);
    if taken(input) || taken(output) || input == output {
        return Err(bad(format!(
            "the graph already uses the name `{input}` or `{output}`; cannot rename to it (or the two new names are the same)"
        )));
    }
    let rename = |b: &[u8]| map.iter().find(|(old, _)| old.as_slice() == b).map(|(_, new)| new.clone());
    let value_info = |b: &[u8]| rewrite_strings(b, &[VALUE_INFO_NAME], &rename);
    let node = |b: &[u8]| rewrite_strings(b, &[NODE_INPUT, NODE_OUTPUT], &rename);
    let graph_part = |b: &[u8], number: u64| -> Option<Vec<u8>> {
        match number {
            GRAPH_NODE => node(b),
            GRAPH_INPUT | GRAPH_OUTPUT | GRAPH_VALUE_INFO => value_info(b),
            _ => None,
        }
    };
    let rewrite_graph = |g: &[u8]| -> Option<Vec<u8>> {
        let mut out = Vec::with_capacity(g.len() + 32);
        for f in fields(g)? {
            match f.payload.and_then(|p| graph_part(p, f.number)) {
                Some(new) => put_bytes(&mut out, f.number, &new),
                None => out.extend_from_slice(g.get(f.span)?),
            }
        }
        Some(out)
    };
    let mut out = Vec::with_capacity(model.len() + 32);
    for f in fields(model).ok_or_else(|| bad("not an ONNX model".into()))? {
        match (f.number, f.payload) {
            (GRAPH_FIELD, Some(g)) => {
                let g = rewrite_graph(g).ok_or_else(|| bad("the graph is not a protobuf message".into()))?;
                put_bytes(&mut out, GRAPH_FIELD, &g);
            }
            _ => out.extend_from_slice(model.get(f.span).ok_or_else(|| bad("truncated".into()))?),
        }
    }
    Ok(out)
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

    /// A ModelProto whose graph has one float initializer `w` with `values`
    /// in `raw_data`.
    fn model_with_weights(values: &[f32]) -> Vec<u8> {
        let mut tensor = Vec::new();
        put_varint(&mut tensor, TENSOR_DATA_TYPE << 3);
        put_varint(&mut tensor, ONNX_FLOAT);
        put_bytes(&mut tensor, TENSOR_NAME, b"w");
        let raw: Vec<u8> = values.iter().flat_map(|v| v.to_le_bytes()).collect();
        put_bytes(&mut tensor, TENSOR_RAW_DATA, &raw);
        let mut graph = Vec::new();
        put_bytes(&mut graph, INITIALIZER_FIELD, &tensor);
        let mut m = Vec::new();
        put_varint(&mut m, IR_VERSION_FIELD << 3);
        put_varint(&mut m, 8);
        put_bytes(&mut m, GRAPH_FIELD, &graph);
        m
    }

    #[test]
    fn checksum_is_verified_and_names_the_file() -> Result<()> {
        let p = std::path::Path::new("m.onnx");
        let mut m = model_with_weights(&[0.5, -1.25, 3.0]);
        append_metadata_props(&mut m, &[("weldsight.input_std".into(), "0.2".into())]);
        append_checksum(&mut m);
        let props = read_metadata_props(&m, p)?;
        assert_eq!(props.last().map(|(k, _)| k.as_str()), Some(CHECKSUM_KEY));
        // Entries appended after the checksum are covered by it too.
        let mut later = m.clone();
        append_metadata_props(&mut later, &[("x".into(), "y".into())]);
        assert!(read_metadata_props(&later, p).is_err());
        // One weight changed (0.5 → 0.75): same length, another hash.
        let at = m
            .windows(4)
            .position(|w| w == 0.5f32.to_le_bytes())
            .ok_or(ModelError::Backend { what: "test", problem: "weight not found".into() })?;
        m.splice(at..at + 4, 0.75f32.to_le_bytes());
        let e = read_metadata_props(&m, p).err().map(|e| e.to_string()).unwrap_or_default();
        assert!(e.starts_with("m.onnx: checksum mismatch") && e.contains(CHECKSUM_KEY), "{e}");
        Ok(())
    }

    #[test]
    fn non_finite_weights_are_refused_with_checksum_or_without() {
        let p = std::path::Path::new("nan.onnx");
        for bad in [f32::NAN, f32::INFINITY, f32::NEG_INFINITY] {
            let mut m = model_with_weights(&[1.0, bad]);
            append_checksum(&mut m);
            let e = read_metadata_props(&m, p).err().map(|e| e.to_string()).unwrap_or_default();
            assert!(e.starts_with("nan.onnx: initializer `w`") && e.contains("index 1"), "{e}");
        }
        assert!(read_metadata_props(&model_with_weights(&[1.0, 2.0]), p).is_ok());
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

    /// A graph `x → Relu → y` with a weight `w` listed as an input too (as
    /// older exporters do), hand-encoded.
    fn relu_model() -> Vec<u8> {
        let value_info = |name: &[u8]| {
            let mut v = Vec::new();
            put_bytes(&mut v, VALUE_INFO_NAME, name);
            v
        };
        let mut node = Vec::new();
        put_bytes(&mut node, NODE_INPUT, b"tensor_6");
        put_bytes(&mut node, NODE_OUTPUT, b"tensor_23");
        put_bytes(&mut node, 4, b"Relu");
        let mut w = Vec::new();
        put_bytes(&mut w, TENSOR_NAME, b"w");
        let mut graph = Vec::new();
        put_bytes(&mut graph, GRAPH_NODE, &node);
        put_bytes(&mut graph, INITIALIZER_FIELD, &w);
        put_bytes(&mut graph, GRAPH_INPUT, &value_info(b"tensor_6"));
        put_bytes(&mut graph, GRAPH_INPUT, &value_info(b"w"));
        put_bytes(&mut graph, GRAPH_OUTPUT, &value_info(b"tensor_23"));
        let mut m = Vec::new();
        put_varint(&mut m, IR_VERSION_FIELD << 3);
        put_varint(&mut m, 8);
        put_bytes(&mut m, GRAPH_FIELD, &graph);
        m
    }

    #[test]
    fn graph_input_and_output_are_renamed_everywhere_they_are_used() -> Result<()> {
        let p = std::path::Path::new("m.onnx");
        let m = relu_model();
        assert_eq!(graph_io_names(&m), Some((vec!["tensor_6".into()], vec!["tensor_23".into()])));
        let renamed = rename_graph_io(&m, "stripe_image", "class_probabilities", p)?;
        assert_eq!(graph_io_names(&renamed), Some((vec!["stripe_image".into()], vec!["class_probabilities".into()])));
        // The node reads and writes the new names; nothing of the old ones is left.
        let text = String::from_utf8_lossy(&renamed);
        assert!(!text.contains("tensor_6") && !text.contains("tensor_23"), "{text}");
        assert_eq!(text.matches("stripe_image").count(), 2);
        assert_eq!(text.matches("class_probabilities").count(), 2);
        // The initializer, the op type and the ir_version are untouched.
        assert!(text.contains("Relu") && text.contains('w'));
        assert_eq!(renamed.get(..2), m.get(..2));
        // Renaming again to the same names is a no-op; the metadata still reads.
        assert_eq!(rename_graph_io(&renamed, "stripe_image", "class_probabilities", p)?, renamed);
        let mut with_props = renamed;
        append_checksum(&mut with_props);
        assert!(read_metadata_props(&with_props, p).is_ok());
        Ok(())
    }

    #[test]
    fn renaming_refuses_a_graph_it_cannot_name() {
        let p = std::path::Path::new("m.onnx");
        let e = rename_graph_io(&tiny_model(), "a", "b", p).err().map(|e| e.to_string()).unwrap_or_default();
        assert!(e.contains("0 inputs and 0 outputs") && e.contains("m.onnx"), "{e}");
        assert!(rename_graph_io(b"not a model", "a", "b", p).is_err());
        // A new name that the graph already uses (the weight `w`) is refused.
        let e = rename_graph_io(&relu_model(), "w", "out", p).err().map(|e| e.to_string()).unwrap_or_default();
        assert!(e.contains("already uses the name"), "{e}");
    }
}
