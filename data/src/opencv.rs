//! OpenCV `FileStorage` calibration files (FORMATS.md §1, "OpenCV
//! FileStorage files"): the YAML (`.yml`, `.yaml`), XML (`.xml`) and JSON
//! (`.json` with a `camera_matrix`) files OpenCV's calibration sample and
//! `cv::FileStorage` write, read into a [`Calibration`] and written from one.
//!
//! Written here rather than taken from a crate: OpenCV's YAML is not YAML
//! (`%YAML:1.0` directives, `!!opencv-matrix` tags, a bare `900.` is a
//! number) and no YAML crate reads it as OpenCV does; the XML is OpenCV's own
//! flat schema; only the few top-level nodes a calibration needs are read,
//! so a small reader of exactly that schema is simpler and stricter than a
//! general parser. The JSON flavour goes through `serde_json`.
//!
//! Mapping: `camera_matrix` (3×3) gives `fx = K[0][0]`, `fy = K[1][1]`,
//! `cx = K[0][2]`, `cy = K[1][2]` (a skew `K[0][1]` other than 0 and a last
//! row other than `0 0 1` are refused: weldsight's camera has no skew);
//! `distortion_coefficients` gives `k1 k2 p1 p2 k3` (4, 5 or more
//! coefficients; the rational and thin-prism terms beyond the fifth must be
//! zero, weldsight's model has none); `image_width` / `image_height` (or a
//! two-element `image_size`) give the size. Common aliases (`cameraMatrix`,
//! `K`, `dist_coeffs`, `distCoeffs`, `D`) are accepted. The file holds no
//! laser planes or hand-eye transform; a calibration read from one has none.

use std::collections::HashMap;
use std::fmt::Write as _;
use std::path::Path;

use features::camera::{Calibration, Camera};

use crate::{DataError, Result};

/// Names of the camera matrix node, the first the one OpenCV's sample writes.
pub const CAMERA_MATRIX_KEYS: [&str; 3] = ["camera_matrix", "cameraMatrix", "K"];
/// Names of the distortion node, the first the one OpenCV's sample writes.
pub const DISTORTION_KEYS: [&str; 4] = ["distortion_coefficients", "dist_coeffs", "distCoeffs", "D"];
/// Distortion coefficients weldsight's camera model has (`k1 k2 p1 p2 k3`).
const MODEL_COEFFICIENTS: usize = 5;

/// The syntax of an OpenCV `FileStorage` file.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum OpenCvSyntax {
    /// `%YAML:1.0` / `%YAML 1.2` with `!!opencv-matrix` nodes.
    Yaml,
    /// `<opencv_storage>` XML.
    Xml,
    /// OpenCV's JSON (`{"camera_matrix": {"type_id": "opencv-matrix", …}}`).
    Json,
}

impl OpenCvSyntax {
    /// The syntax a file extension names (`yml`, `yaml`, `xml`), if any;
    /// `.json` is decided by content ([`is_opencv_json`]).
    pub fn from_extension(ext: &str) -> Option<Self> {
        match ext.to_ascii_lowercase().as_str() {
            "yml" | "yaml" => Some(Self::Yaml),
            "xml" => Some(Self::Xml),
            _ => None,
        }
    }
}

/// Whether JSON text is an OpenCV file (a top-level camera-matrix node)
/// rather than weldsight's own calibration JSON.
pub fn is_opencv_json(text: &str) -> bool {
    serde_json::from_str::<serde_json::Value>(text)
        .ok()
        .and_then(|v| v.as_object().map(|o| CAMERA_MATRIX_KEYS.iter().any(|k| o.contains_key(*k))))
        .unwrap_or(false)
}

/// A top-level node: a number, a sequence of numbers, or a matrix.
#[derive(Debug, Clone, PartialEq)]
enum Node {
    Numbers(Vec<f64>),
    Matrix { rows: usize, cols: usize, data: Vec<f64> },
    Other,
}

/// Parses an OpenCV calibration file's text; `origin` names it in errors.
/// The result is validated like every calibration ([`Calibration::validate`]).
pub fn parse_opencv(text: &str, syntax: OpenCvSyntax, origin: &Path) -> Result<Calibration> {
    let bad = |problem: String| DataError::parse(origin, problem);
    let nodes = match syntax {
        OpenCvSyntax::Yaml => parse_yaml(text).map_err(bad)?,
        OpenCvSyntax::Xml => parse_xml(text).map_err(bad)?,
        OpenCvSyntax::Json => parse_json(text).map_err(bad)?,
    };
    let mut cal = calibration_from(&nodes).map_err(bad)?;
    cal.validate().map_err(|source| DataError::Calibration { path: origin.to_path_buf(), source })?;
    Ok(cal)
}

fn find<'a>(nodes: &'a HashMap<String, Node>, keys: &[&str]) -> Option<(&'a str, &'a Node)> {
    keys.iter().find_map(|k| nodes.get_key_value(*k).map(|(k, v)| (k.as_str(), v)))
}

fn matrix<'a>(
    nodes: &'a HashMap<String, Node>,
    keys: &[&str],
) -> std::result::Result<(&'a str, usize, usize, &'a [f64]), String> {
    match find(nodes, keys) {
        Some((k, Node::Matrix { rows, cols, data })) => {
            if data.len() != rows * cols {
                return Err(format!("`{k}` has rows {rows} × cols {cols} but {} data values", data.len()));
            }
            Ok((k, *rows, *cols, data))
        }
        Some((k, Node::Numbers(v))) => Ok((k, 1, v.len(), v)),
        Some((k, Node::Other)) => Err(format!("`{k}` is not a matrix of numbers; expected an opencv-matrix")),
        None => Err(format!("no `{}` node; expected an OpenCV calibration file with one", keys.join("` or `"))),
    }
}

fn scalar(nodes: &HashMap<String, Node>, key: &str) -> Option<f64> {
    match nodes.get(key) {
        Some(Node::Numbers(v)) if v.len() == 1 => v.first().copied(),
        _ => None,
    }
}

fn image_size(nodes: &HashMap<String, Node>) -> std::result::Result<(u32, u32), String> {
    let pixels = |what: &str, x: f64| -> std::result::Result<u32, String> {
        if x.fract() == 0.0 && x >= 1.0 && x <= f64::from(u32::MAX) {
            Ok(x as u32)
        } else {
            Err(format!("`{what}` is {x}; expected a whole number of pixels"))
        }
    };
    if let (Some(w), Some(h)) = (scalar(nodes, "image_width"), scalar(nodes, "image_height")) {
        return Ok((pixels("image_width", w)?, pixels("image_height", h)?));
    }
    for key in ["image_size", "imageSize"] {
        let size = match nodes.get(key) {
            Some(Node::Numbers(v)) => Some(v.as_slice()),
            Some(Node::Matrix { data, .. }) => Some(data.as_slice()),
            _ => None,
        };
        if let Some(&[w, h]) = size {
            return Ok((pixels(key, w)?, pixels(key, h)?));
        }
    }
    Err("no `image_width` and `image_height` (or `image_size`) node; expected the image size in pixels the \
         calibration is for (OpenCV's calibration sample writes them; add them by hand otherwise)"
        .into())
}

fn calibration_from(nodes: &HashMap<String, Node>) -> std::result::Result<Calibration, String> {
    let (key, rows, cols, k) = matrix(nodes, &CAMERA_MATRIX_KEYS)?;
    let &[fx, skew, cx, k10, fy, cy, k20, k21, k22] = k else {
        return Err(format!("`{key}` is {rows}×{cols}; expected the 3×3 camera matrix"));
    };
    if (rows, cols) != (3, 3) {
        return Err(format!("`{key}` is {rows}×{cols}; expected the 3×3 camera matrix"));
    }
    if skew != 0.0 || k10 != 0.0 || [k20, k21, k22] != [0.0, 0.0, 1.0] {
        return Err(format!(
            "`{key}` is [{fx} {skew} {cx}; {k10} {fy} {cy}; {k20} {k21} {k22}]; expected [fx 0 cx; 0 fy cy; 0 0 1] \
             (weldsight's camera has no skew)"
        ));
    }
    let distortion = match matrix(nodes, &DISTORTION_KEYS) {
        Ok((key, _, _, d)) => {
            if !matches!(d.len(), 4 | 5 | 8 | 12 | 14) {
                return Err(format!("`{key}` has {} coefficients; expected 4, 5, 8, 12 or 14 (OpenCV)", d.len()));
            }
            if let Some((i, x)) = d.iter().enumerate().skip(MODEL_COEFFICIENTS).find(|(_, x)| **x != 0.0) {
                return Err(format!(
                    "`{key}`[{i}] is {x}; weldsight's camera has k1 k2 p1 p2 k3 only, so the rational and thin-prism \
                     terms must be 0 (recalibrate without CALIB_RATIONAL_MODEL / CALIB_THIN_PRISM_MODEL)"
                ));
            }
            d.iter().take(MODEL_COEFFICIENTS).copied().collect()
        }
        Err(e) if find(nodes, &DISTORTION_KEYS).is_some() => return Err(e),
        Err(_) => Vec::new(),
    };
    let (width, height) = image_size(nodes)?;
    Ok(Calibration {
        mm_per_px: None,
        camera: Camera { width, height, fx, fy, cx, cy, distortion },
        laser_planes: Vec::new(),
        tool_from_camera: None,
    })
}

fn numbers(text: &str, sep: &[char]) -> std::result::Result<Vec<f64>, String> {
    text.split(|c: char| c.is_whitespace() || sep.contains(&c))
        .filter(|t| !t.is_empty())
        .map(|t| parse_number(t).ok_or_else(|| format!("`{t}` is not a number")))
        .collect()
}

/// A number as OpenCV writes it: `900.`, `-1.2e-03`, `.Inf`, `.Nan`.
fn parse_number(t: &str) -> Option<f64> {
    match t.to_ascii_lowercase().as_str() {
        ".inf" | "+.inf" => Some(f64::INFINITY),
        "-.inf" => Some(f64::NEG_INFINITY),
        ".nan" => Some(f64::NAN),
        s => s.parse().ok(),
    }
}

/// The top-level nodes of OpenCV YAML. Matrices are `key: !!opencv-matrix`
/// followed by indented `rows`, `cols`, `dt`, `data: [ … ]` (the list may
/// span lines); scalars are `key: value`; sequences `key: [ … ]`.
fn parse_yaml(text: &str) -> std::result::Result<HashMap<String, Node>, String> {
    let mut lines = text.lines().enumerate().peekable();
    match lines.peek() {
        Some((_, l)) if l.starts_with("%YAML") => {}
        _ => return Err("the first line is not `%YAML:1.0` or `%YAML 1.2`; expected an OpenCV YAML file".into()),
    }
    let mut nodes = HashMap::new();
    // The pending value text of a key whose `[` list is not closed yet.
    let mut open: Option<(String, String, bool)> = None; // (key, text, inside a matrix)
    let mut current_matrix: Option<(String, HashMap<String, String>)> = None;
    let finish_matrix = |nodes: &mut HashMap<String, Node>, m: Option<(String, HashMap<String, String>)>| {
        let Some((key, fields)) = m else { return Ok::<(), String>(()) };
        let count = |f: &str| -> std::result::Result<usize, String> {
            fields
                .get(f)
                .and_then(|v| v.trim().parse().ok())
                .ok_or_else(|| format!("`{key}.{f}` is missing or not a whole number"))
        };
        let data = fields.get("data").ok_or_else(|| format!("`{key}.data` is missing"))?;
        let data = numbers(data.trim().trim_start_matches('[').trim_end_matches(']'), &[','])
            .map_err(|e| format!("`{key}.data`: {e}"))?;
        let (rows, cols) = (count("rows")?, count("cols")?);
        nodes.insert(key, Node::Matrix { rows, cols, data });
        Ok(())
    };
    for (n, line) in lines {
        let line = line.split_once(" #").map_or(line, |(a, _)| a).trim_end();
        if let Some((key, mut text, in_matrix)) = open.take() {
            text.push(' ');
            text.push_str(line.trim());
            if !line.contains(']') {
                open = Some((key, text, in_matrix));
                continue;
            }
            if in_matrix {
                if let Some((_, fields)) = current_matrix.as_mut() {
                    fields.insert(key, text);
                }
            } else {
                let inner = text.trim().trim_start_matches('[').trim_end_matches(']');
                nodes.insert(key.clone(), Node::Numbers(numbers(inner, &[',']).map_err(|e| format!("`{key}`: {e}"))?));
            }
            continue;
        }
        if line.trim().is_empty() || line.starts_with("---") || line.starts_with('%') || line.starts_with("...") {
            continue;
        }
        let indented = line.starts_with(' ') || line.starts_with('\t');
        let Some((key, value)) = line.trim().split_once(':') else {
            return Err(format!("line {}: `{}` is not `key: value`", n + 1, line.trim()));
        };
        let (key, value) = (key.trim().trim_matches('"').to_string(), value.trim());
        if indented && current_matrix.is_some() {
            if value.starts_with('[') && !value.contains(']') {
                open = Some((key, value.to_string(), true));
            } else if let Some((_, fields)) = current_matrix.as_mut() {
                fields.insert(key, value.to_string());
            }
            continue;
        }
        if indented {
            continue; // a field of a nested map this reader does not need
        }
        finish_matrix(&mut nodes, current_matrix.take())?;
        if value.starts_with("!!opencv-matrix") || value.starts_with("!<tag:yaml.org,2002:opencv-matrix>") {
            current_matrix = Some((key, HashMap::new()));
        } else if value.starts_with('[') {
            if value.contains(']') {
                let inner = value.trim_start_matches('[').trim_end_matches(']');
                let node = numbers(inner, &[',']).map(Node::Numbers).unwrap_or(Node::Other);
                nodes.insert(key, node);
            } else {
                open = Some((key, value.to_string(), false));
            }
        } else {
            let node = parse_number(value).map_or(Node::Other, |x| Node::Numbers(vec![x]));
            nodes.insert(key, node);
        }
    }
    if let Some((key, _, _)) = open {
        return Err(format!("`{key}`: the list `[` is not closed before the end of the file"));
    }
    finish_matrix(&mut nodes, current_matrix)?;
    Ok(nodes)
}

/// The text between `<tag …>` and `</tag>` at or after `from`, and the end.
fn element<'a>(text: &'a str, tag: &str, from: usize) -> Option<(&'a str, usize)> {
    let rest = text.get(from..)?;
    let open = format!("<{tag}");
    let mut at = 0;
    loop {
        let start = rest.get(at..)?.find(&open)? + at;
        let after = rest.get(start + open.len()..)?;
        if after.starts_with('>') || after.starts_with(' ') || after.starts_with('\n') {
            let body = start + open.len() + after.find('>')? + 1;
            let close = format!("</{tag}>");
            let end = rest.get(body..)?.find(&close)? + body;
            return Some((rest.get(body..end)?, from + end + close.len()));
        }
        at = start + open.len();
    }
}

/// The top-level nodes of `<opencv_storage>` XML.
fn parse_xml(text: &str) -> std::result::Result<HashMap<String, Node>, String> {
    let (body, _) =
        element(text, "opencv_storage", 0).ok_or("no `<opencv_storage>` element; expected an OpenCV XML file")?;
    let mut nodes = HashMap::new();
    let mut at = 0;
    while let Some(start) = body.get(at..).and_then(|r| r.find('<')).map(|s| s + at) {
        let name_end = body
            .get(start + 1..)
            .and_then(|r| r.find(['>', ' ', '/', '\n']))
            .map(|e| e + start + 1)
            .ok_or("an element is not closed")?;
        let name = body.get(start + 1..name_end).unwrap_or_default();
        if name.starts_with('!') || name.starts_with('?') {
            at = body.get(start..).and_then(|r| r.find('>')).map_or(body.len(), |e| start + e + 1);
            continue;
        }
        let Some((inner, end)) = element(body, name, start) else {
            return Err(format!("`<{name}>` has no `</{name}>`"));
        };
        let node = if inner.contains("<data>") {
            let field = |f: &str| element(inner, f, 0).map(|(t, _)| t.trim());
            let count = |f: &str| -> std::result::Result<usize, String> {
                field(f)
                    .and_then(|t| t.parse().ok())
                    .ok_or_else(|| format!("`{name}.{f}` is missing or not a whole number"))
            };
            let data = numbers(field("data").unwrap_or_default(), &[]).map_err(|e| format!("`{name}.data`: {e}"))?;
            Node::Matrix { rows: count("rows")?, cols: count("cols")?, data }
        } else {
            numbers(inner, &[]).map(Node::Numbers).unwrap_or(Node::Other)
        };
        nodes.insert(name.to_string(), node);
        at = end;
    }
    Ok(nodes)
}

/// The top-level nodes of OpenCV JSON.
fn parse_json(text: &str) -> std::result::Result<HashMap<String, Node>, String> {
    let value: serde_json::Value = serde_json::from_str(text).map_err(|e| e.to_string())?;
    let object = value.as_object().ok_or("the top level is not an object; expected an OpenCV JSON file")?;
    let nums = |v: &serde_json::Value| -> Option<Vec<f64>> {
        match v {
            serde_json::Value::Number(x) => Some(vec![x.as_f64()?]),
            serde_json::Value::Array(a) => a.iter().map(serde_json::Value::as_f64).collect(),
            _ => None,
        }
    };
    let mut nodes = HashMap::new();
    for (key, v) in object {
        let node = match v {
            serde_json::Value::Object(m) if m.contains_key("data") => {
                let count = |f: &str| -> std::result::Result<usize, String> {
                    m.get(f)
                        .and_then(serde_json::Value::as_u64)
                        .and_then(|x| usize::try_from(x).ok())
                        .ok_or_else(|| format!("`{key}.{f}` is missing or not a whole number"))
                };
                let data =
                    m.get("data").and_then(nums).ok_or_else(|| format!("`{key}.data` is not a list of numbers"))?;
                Node::Matrix { rows: count("rows")?, cols: count("cols")?, data }
            }
            other => nums(other).map_or(Node::Other, Node::Numbers),
        };
        nodes.insert(key.clone(), node);
    }
    Ok(nodes)
}

/// A number as OpenCV reads it back exactly (Rust's shortest round-trip
/// form, always with a `.` or an exponent so it reads as a float).
fn num(x: f64) -> String {
    let s = format!("{x:?}");
    if s.contains(['.', 'e', 'E']) || !x.is_finite() { s } else { format!("{s}.") }
}

/// The calibration's camera as an OpenCV `FileStorage` file in `syntax`:
/// `image_width`, `image_height`, `camera_matrix`, `distortion_coefficients`
/// (the five of weldsight's model). Laser planes and the hand-eye transform
/// have no OpenCV node and are not written.
pub fn to_opencv(cal: &Calibration, syntax: OpenCvSyntax) -> String {
    let c = &cal.camera;
    let k = [c.fx, 0.0, c.cx, 0.0, c.fy, c.cy, 0.0, 0.0, 1.0];
    let d = c.coefficients();
    let list = |v: &[f64], sep: &str| v.iter().map(|x| num(*x)).collect::<Vec<_>>().join(sep);
    let mut out = String::new();
    match syntax {
        OpenCvSyntax::Yaml => {
            let _ = writeln!(out, "%YAML:1.0\n---\nimage_width: {}\nimage_height: {}", c.width, c.height);
            for (name, rows, cols, v) in [("camera_matrix", 3, 3, &k[..]), ("distortion_coefficients", 1, 5, &d[..])] {
                let _ = writeln!(
                    out,
                    "{name}: !!opencv-matrix\n   rows: {rows}\n   cols: {cols}\n   dt: d\n   data: [ {} ]",
                    list(v, ", ")
                );
            }
        }
        OpenCvSyntax::Xml => {
            let _ = writeln!(out, "<?xml version=\"1.0\"?>\n<opencv_storage>");
            let _ = writeln!(out, "<image_width>{}</image_width>\n<image_height>{}</image_height>", c.width, c.height);
            for (name, rows, cols, v) in [("camera_matrix", 3, 3, &k[..]), ("distortion_coefficients", 1, 5, &d[..])] {
                let _ = writeln!(
                    out,
                    "<{name} type_id=\"opencv-matrix\">\n  <rows>{rows}</rows>\n  <cols>{cols}</cols>\n  <dt>d</dt>\n  \
                     <data>\n    {}</data></{name}>",
                    list(v, " ")
                );
            }
            out.push_str("</opencv_storage>\n");
        }
        OpenCvSyntax::Json => {
            let matrix = |rows: usize, cols: usize, v: &[f64]| {
                format!(
                    "{{\n        \"type_id\": \"opencv-matrix\",\n        \"rows\": {rows},\n        \"cols\": {cols},\n        \
                     \"dt\": \"d\",\n        \"data\": [ {} ]\n    }}",
                    list(v, ", ")
                )
            };
            let _ = writeln!(
                out,
                "{{\n    \"image_width\": {},\n    \"image_height\": {},\n    \"camera_matrix\": {},\n    \
                 \"distortion_coefficients\": {}\n}}",
                c.width,
                c.height,
                matrix(3, 3, &k),
                matrix(1, 5, &d)
            );
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// What OpenCV 5.1's `cv2.FileStorage` wrote for K = [900 0 319.5; 0
    /// 905.25 239.5; 0 0 1], d = (−0.12, 0.034, 0.001, −0.0005, 0.002),
    /// 640×480 (copied from its output).
    const YAML: &str = "%YAML 1.2\n---\nimage_width: 640\nimage_height: 480\ncamera_matrix: !!opencv-matrix\n   rows: 3\n   \
        cols: 3\n   dt: d\n   data: [ 900., 0., 319.5, 0., 905.25, 239.5, 0., 0., 1. ]\ndistortion_coefficients: \
        !!opencv-matrix\n   rows: 1\n   cols: 5\n   dt: d\n   data: [ -0.12, 0.034000000000000002, 0.001, \
        -0.00050000000000000001,\n       0.002 ]\navg_reprojection_error: 0.20999999999999999\n";
    const XML: &str = "<?xml version=\"1.0\"?>\n<opencv_storage>\n<image_width>640</image_width>\n<image_height>480\
        </image_height>\n<camera_matrix type_id=\"opencv-matrix\">\n  <rows>3</rows>\n  <cols>3</cols>\n  <dt>d</dt>\n  \
        <data>\n    900. 0. 319.5 0. 905.25 239.5 0. 0. 1.</data></camera_matrix>\n<distortion_coefficients \
        type_id=\"opencv-matrix\">\n  <rows>1</rows>\n  <cols>5</cols>\n  <dt>d</dt>\n  <data>\n    -0.12 \
        0.034000000000000002 0.001 -0.00050000000000000001 0.002</data></distortion_coefficients>\n\
        <avg_reprojection_error>0.20999999999999999</avg_reprojection_error>\n</opencv_storage>\n";
    const JSON: &str = "{\n    \"image_width\": 640,\n    \"image_height\": 480,\n    \"camera_matrix\": {\n        \
        \"type_id\": \"opencv-matrix\",\n        \"rows\": 3,\n        \"cols\": 3,\n        \"dt\": \"d\",\n        \
        \"data\": [ 900.0, 0.0, 319.5, 0.0, 905.25, 239.5, 0.0, 0.0, 1.0 ]\n    },\n    \"distortion_coefficients\": \
        {\n        \"type_id\": \"opencv-matrix\",\n        \"rows\": 1,\n        \"cols\": 5,\n        \"dt\": \"d\",\n  \
        \"data\": [ -0.12, 0.034000000000000002, 0.001,\n            -0.00050000000000000001, 0.002 ]\n    },\n    \
        \"avg_reprojection_error\": 0.20999999999999999\n}\n";

    fn expected() -> Camera {
        Camera {
            width: 640,
            height: 480,
            fx: 900.0,
            fy: 905.25,
            cx: 319.5,
            cy: 239.5,
            distortion: vec![-0.12, 0.034, 0.001, -0.0005, 0.002],
        }
    }

    #[test]
    fn opencv_files_in_all_three_syntaxes_read_as_the_same_camera() -> Result<()> {
        let p = Path::new("cam.yml");
        for (text, syntax) in [(YAML, OpenCvSyntax::Yaml), (XML, OpenCvSyntax::Xml), (JSON, OpenCvSyntax::Json)] {
            let cal = parse_opencv(text, syntax, p)?;
            assert_eq!(cal.camera, expected(), "{syntax:?}");
            assert!(cal.laser_planes.is_empty() && cal.tool_from_camera.is_none());
        }
        assert!(is_opencv_json(JSON) && !is_opencv_json("{\"camera\": {}}") && !is_opencv_json("not json"));
        // OpenCV 4's directive, a 4-coefficient model, aliases, image_size.
        let old = "%YAML:1.0\n---\nimageSize: [ 640, 480 ]\nK: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n   \
                   data: [ 900., 0., 319.5, 0., 905.25, 239.5, 0., 0., 1. ]\nD: !!opencv-matrix\n   rows: 4\n   \
                   cols: 1\n   dt: d\n   data: [ -0.1, 0.01, 0., 0. ]\n";
        let cal = parse_opencv(old, OpenCvSyntax::Yaml, p)?;
        assert_eq!(cal.camera.distortion, vec![-0.1, 0.01, 0.0, 0.0]);
        assert_eq!((cal.camera.width, cal.camera.height), (640, 480));
        Ok(())
    }

    #[test]
    fn written_files_read_back_exactly_in_every_syntax() -> Result<()> {
        let cal = Calibration {
            mm_per_px: None,
            camera: Camera { distortion: vec![-0.123456789012345, 1e-7, 0.0, -3.5e-4, 0.25], ..expected() },
            laser_planes: Vec::new(),
            tool_from_camera: None,
        };
        for syntax in [OpenCvSyntax::Yaml, OpenCvSyntax::Xml, OpenCvSyntax::Json] {
            let text = to_opencv(&cal, syntax);
            assert_eq!(parse_opencv(&text, syntax, Path::new("out"))?.camera, cal.camera, "{syntax:?}\n{text}");
        }
        Ok(())
    }

    #[test]
    fn files_weldsight_cannot_use_are_refused_by_name() {
        let p = Path::new("cam.yml");
        let err = |text: &str, syntax| parse_opencv(text, syntax, p).err().map(|e| e.to_string()).unwrap_or_default();
        let no_size = YAML.replace("image_width: 640\nimage_height: 480\n", "");
        assert!(err(&no_size, OpenCvSyntax::Yaml).contains("image_width"), "{}", err(&no_size, OpenCvSyntax::Yaml));
        let skew = YAML.replace("900., 0., 319.5", "900., 2., 319.5");
        assert!(err(&skew, OpenCvSyntax::Yaml).contains("no skew"));
        let rational = JSON.replace("\"cols\": 5", "\"cols\": 8").replace("0.002 ]", "0.002, 0.1, 0.0, 0.0 ]");
        let e = err(&rational, OpenCvSyntax::Json);
        assert!(e.contains("distortion_coefficients`[5] is 0.1") && e.contains("RATIONAL"), "{e}");
        let short = XML.replace("0. 0. 1.</data>", "0. 0.</data>");
        assert!(
            err(&short, OpenCvSyntax::Xml).contains("9 data values")
                || err(&short, OpenCvSyntax::Xml).contains("8 data")
        );
        let nan = YAML.replace("905.25", ".Nan");
        let e = err(&nan, OpenCvSyntax::Yaml);
        assert!(e.contains("fy") && e.contains("cam.yml"), "{e}");
        assert!(err("image_width: 640\n", OpenCvSyntax::Yaml).contains("%YAML"));
        assert!(err("<html></html>", OpenCvSyntax::Xml).contains("opencv_storage"));
        let no_k = YAML.replace("camera_matrix", "something_else");
        assert!(err(&no_k, OpenCvSyntax::Yaml).contains("camera_matrix"));
        let unclosed = YAML.replace("0.002 ]", "0.002");
        assert!(err(&unclosed, OpenCvSyntax::Yaml).contains("not closed"));
    }
}
