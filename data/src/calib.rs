//! Calibration files (FORMATS.md §1): TOML or JSON with the same schema,
//! chosen by extension, validated on load (plane normals normalised) so that a
//! calibration that cannot be used is rejected with the field at fault.
//! OpenCV `FileStorage` files (`.yml`, `.yaml`, `.xml`, and a `.json` with a
//! `camera_matrix`) are read and written through [`crate::opencv`].

use std::path::Path;

use features::camera::Calibration;

use crate::error::write_file;
use crate::opencv::{OpenCvSyntax, is_opencv_json, parse_opencv, to_opencv};
use crate::{DataError, Result};

/// How a calibration file is encoded, from its extension.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Syntax {
    Toml,
    Json,
    OpenCv(OpenCvSyntax),
}

fn syntax_of(path: &Path) -> Result<Syntax> {
    let ext = path.extension().and_then(|e| e.to_str()).unwrap_or_default();
    match ext.to_ascii_lowercase().as_str() {
        "toml" => Ok(Syntax::Toml),
        "json" => Ok(Syntax::Json),
        other => OpenCvSyntax::from_extension(other).map(Syntax::OpenCv).ok_or_else(|| {
            DataError::parse(
                path,
                format!(
                    "unknown calibration extension `{ext}`; expected `.toml` or `.json` (weldsight), or OpenCV's \
                     `.yml`, `.yaml`, `.xml`"
                ),
            )
        }),
    }
}

/// Reads, parses and validates a calibration file; `.toml` or `.json` by
/// extension (case-insensitive), or an OpenCV file (`.yml`, `.yaml`, `.xml`,
/// or `.json` with a `camera_matrix`).
pub fn load_calibration(path: &Path) -> Result<Calibration> {
    let syntax = syntax_of(path)?;
    let text = std::fs::read_to_string(path).map_err(|e| DataError::io(path, e))?;
    match syntax {
        Syntax::OpenCv(s) => parse_opencv(&text, s, path),
        Syntax::Json => parse_calibration(&text, true, path),
        Syntax::Toml => parse_calibration(&text, false, path),
    }
}

/// Parses and validates calibration text; `origin` names the file in errors.
/// Unknown keys are ignored; TOML's `nan`/`inf` parse and are then rejected by
/// validation with the field's name.
pub fn parse_calibration(text: &str, json: bool, origin: &Path) -> Result<Calibration> {
    if json && is_opencv_json(text) {
        return parse_opencv(text, OpenCvSyntax::Json, origin);
    }
    let mut cal: Calibration = if json {
        serde_json::from_str(text).map_err(|e| DataError::parse(origin, e.to_string()))?
    } else {
        toml::from_str(text).map_err(|e| DataError::parse(origin, toml_problem(&e, text)))?
    };
    cal.validate().map_err(|source| DataError::Calibration { path: origin.to_path_buf(), source })?;
    Ok(cal)
}

/// One line describing a TOML error: `line L, column C (field `t.k`): message`.
fn toml_problem(e: &toml::de::Error, text: &str) -> String {
    let message = e.message().trim();
    match e.span() {
        Some(span) => {
            let (line, column) = line_column(text, span.start);
            match toml_field(text, line, column) {
                Some(field) => format!("line {line}, column {column} (field `{field}`): {message}"),
                None => format!("line {line}, column {column}: {message}"),
            }
        }
        None => message.to_string(),
    }
}

/// 1-based line and column (in characters) of a byte offset.
fn line_column(text: &str, offset: usize) -> (usize, usize) {
    let before = text.get(..offset.min(text.len())).unwrap_or(text);
    let line = before.matches('\n').count() + 1;
    let column = before.rsplit('\n').next().map_or(0, |l| l.chars().count()) + 1;
    (line, column)
}

/// The dotted key whose value starts at a 1-based line and column, found from
/// the `key =` on that line and the nearest `[table]` header above it.
fn toml_field(text: &str, line: usize, column: usize) -> Option<String> {
    let lines: Vec<&str> = text.lines().collect();
    let at = lines.get(line.checked_sub(1)?)?;
    let (key, _) = at.split_once('=')?;
    if key.chars().count() >= column {
        return None;
    }
    let key = key.trim().trim_matches('"');
    let table = lines.get(..line - 1)?.iter().rev().find_map(|l| {
        let l = l.trim();
        l.starts_with('[').then(|| l.trim_matches(|c| c == '[' || c == ']').trim().to_string())
    });
    Some(match table {
        Some(t) if !t.is_empty() => format!("{t}.{key}"),
        _ => key.to_string(),
    })
}

/// Writes a calibration, TOML or JSON by extension (or an OpenCV file for
/// `.yml`, `.yaml`, `.xml`, refused when it would drop laser planes or a
/// hand-eye transform), creating missing parent directories. TOML puts the top-level keys (`mm_per_px`) before the tables.
pub fn save_calibration(cal: &Calibration, path: &Path) -> Result<()> {
    let text = match syntax_of(path)? {
        Syntax::Toml => toml::to_string(cal).map_err(|e| DataError::parse(path, e.to_string()))?,
        Syntax::Json => {
            let mut s = serde_json::to_string_pretty(cal).map_err(|e| DataError::parse(path, e.to_string()))?;
            s.push('\n');
            s
        }
        Syntax::OpenCv(syntax) => {
            if !cal.laser_planes.is_empty() || cal.tool_from_camera.is_some() || cal.mm_per_px.is_some() {
                return Err(DataError::parse(
                    path,
                    "an OpenCV file holds the camera only; this calibration has laser planes, a hand-eye \
                     transform or `mm_per_px`, which would be lost: write it as `.toml` or `.json`",
                ));
            }
            to_opencv(cal, syntax)
        }
    };
    write_file(path, text.as_bytes())
}

#[cfg(test)]
mod tests {
    use super::*;
    use features::camera::{Camera, LaserPlane, RigidTransform};
    use std::path::PathBuf;

    type TestResult = std::result::Result<(), Box<dyn std::error::Error>>;

    fn temp_dir(tag: &str) -> std::io::Result<PathBuf> {
        crate::test_util::temp_dir(&format!("calib-{tag}"))
    }

    fn sample() -> Calibration {
        Calibration {
            mm_per_px: Some(0.1),
            camera: Camera {
                width: 640,
                height: 480,
                fx: 900.0,
                fy: 905.5,
                cx: 319.5,
                cy: 239.5,
                distortion: vec![-0.1, 0.01, 0.001, -0.002, 0.0],
            },
            laser_planes: vec![
                LaserPlane { name: "main".into(), normal: [0.0, -0.6, 0.8], d_mm: 60.0 },
                LaserPlane { name: "cross".into(), normal: [0.28, 0.0, 0.96], d_mm: 70.0 },
            ],
            tool_from_camera: Some(RigidTransform {
                rotation: [[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]],
                translation_mm: [1.5, -2.0, 100.0],
            }),
        }
    }

    const VALID_TOML: &str = r#"
mm_per_px = 0.1
future_key = "ignored"

[camera]
width = 640
height = 480
fx = 900.0
fy = 900.0
cx = 319.5
cy = 239.5

[[laser_planes]]
name = "main"
normal = [0.0, -1.0, 2.0]
d_mm = 60.0

[tool_from_camera]
rotation = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]
translation_mm = [0.0, 0.0, 0.0]
"#;

    fn err_of(text: &str, json: bool) -> String {
        parse_calibration(text, json, Path::new("cal.toml")).err().map(|e| e.to_string()).unwrap_or_default()
    }

    #[test]
    fn calib_round_trips_toml_and_json() -> TestResult {
        let dir = temp_dir("round-trip")?;
        let cal = sample();
        for name in ["c.toml", "c.json", "C.TOML"] {
            let path = dir.join("sub").join(name);
            save_calibration(&cal, &path)?;
            let back = load_calibration(&path)?;
            assert_eq!(back, cal, "{name}");
        }
        let text = std::fs::read_to_string(dir.join("sub/c.toml"))?;
        let key = text.find("mm_per_px").unwrap_or(usize::MAX);
        let table = text.find('[').unwrap_or(0);
        assert!(key < table, "top-level key after a table:\n{text}");
        std::fs::remove_dir_all(&dir).ok();
        Ok(())
    }

    #[test]
    fn calib_without_planes_or_options_round_trips() -> TestResult {
        let dir = temp_dir("minimal")?;
        let cal = Calibration { mm_per_px: None, laser_planes: vec![], tool_from_camera: None, ..sample() };
        for name in ["m.toml", "m.json"] {
            let path = dir.join(name);
            save_calibration(&cal, &path)?;
            assert_eq!(load_calibration(&path)?, cal, "{name}");
        }
        std::fs::remove_dir_all(&dir).ok();
        Ok(())
    }

    #[test]
    fn calib_parses_the_documented_file_and_normalises() -> TestResult {
        let cal = parse_calibration(VALID_TOML, false, Path::new("cal.toml"))?;
        assert_eq!(cal.mm_per_px, Some(0.1));
        assert_eq!(cal.camera.distortion, Vec::<f64>::new());
        let plane = cal.main_plane()?;
        let n = plane.normal();
        assert!((n.norm() - 1.0).abs() < 1e-12);
        assert!((plane.d_mm - 60.0 / 5f64.sqrt()).abs() < 1e-9);

        let json = r#"{"camera": {"width": 10, "height": 10, "fx": 5, "fy": 5, "cx": 4.5,
                        "cy": 4.5, "new": 1}, "other": [1, 2]}"#;
        let cal = parse_calibration(json, true, Path::new("cal.json"))?;
        assert!(cal.laser_planes.is_empty() && cal.tool_from_camera.is_none());
        Ok(())
    }

    #[test]
    fn calib_errors_name_the_field() {
        let e = err_of(&VALID_TOML.replace("fx = 900.0", "fx = 0.0"), false);
        assert!(e.contains("cal.toml") && e.contains("camera.fx"), "{e}");

        let e = err_of(&VALID_TOML.replace("fx = 900.0", "fx = nan"), false);
        assert!(e.starts_with("calibration cal.toml") && e.contains("camera.fx"), "{e}");
        assert!(e.contains("finite"), "{e}");

        let e = err_of(&VALID_TOML.replace("d_mm = 60.0", "d_mm = 0.0"), false);
        assert!(e.contains("laser_planes[0].d_mm"), "{e}");

        let e = err_of(&VALID_TOML.replace("[[1.0, 0.0, 0.0], [0.0, 1.0", "[[1.0, 0.2, 0.0], [0.0, 1.0"), false);
        assert!(e.contains("tool_from_camera.rotation"), "{e}");

        let no_camera = "mm_per_px = 0.1\n[[laser_planes]]\nnormal = [0, 0, 1]\nd_mm = 5.0\n";
        let e = err_of(no_camera, false);
        assert!(e.starts_with("cannot parse cal.toml") && e.contains("camera"), "{e}");
        assert!(!e.contains('\n'), "one line: {e}");

        let e = err_of(r#"{"mm_per_px": 0.1}"#, true);
        assert!(e.contains("missing field `camera`"), "{e}");

        for (from, to) in [("width = 640", "width = 4000000000"), ("height = 480", "height = 100000")] {
            let e = err_of(&VALID_TOML.replace(from, to), false);
            assert!(e.starts_with("calibration cal.toml") && e.contains("MAX_IMAGE_SIDE_PX"), "{e}");
        }

        let e = err_of(&VALID_TOML.replace("fy = 900.0", "fy = \"wide\""), false);
        assert!(e.contains("line 9") && e.contains("camera.fy"), "{e}");
    }

    #[test]
    fn calib_rejects_unknown_extension_and_missing_file() -> TestResult {
        let dir = temp_dir("ext")?;
        let ini = dir.join("cal.ini");
        std::fs::write(&ini, VALID_TOML)?;
        let e = load_calibration(&ini).err().map(|e| e.to_string()).unwrap_or_default();
        assert!(e.contains("cal.ini") && e.contains("`ini`") && e.contains(".yml"), "{e}");
        assert!(matches!(save_calibration(&sample(), &ini), Err(DataError::Parse { .. })));
        // A `.yaml` is read as OpenCV's: TOML text in it is named as not OpenCV YAML.
        let yaml = dir.join("cal.yaml");
        std::fs::write(&yaml, VALID_TOML)?;
        let e = load_calibration(&yaml).err().map(|e| e.to_string()).unwrap_or_default();
        assert!(e.contains("cal.yaml") && e.contains("%YAML"), "{e}");
        let missing = dir.join("none.toml");
        assert!(matches!(load_calibration(&missing), Err(DataError::Io { .. })));
        std::fs::remove_dir_all(&dir).ok();
        Ok(())
    }

    #[test]
    fn opencv_files_are_read_and_written_wherever_a_calibration_is() -> TestResult {
        let dir = temp_dir("opencv")?;
        let camera_only = Calibration { laser_planes: vec![], tool_from_camera: None, mm_per_px: None, ..sample() };
        for name in ["cam.yml", "cam.yaml", "cam.xml"] {
            let path = dir.join(name);
            save_calibration(&camera_only, &path)?;
            assert_eq!(load_calibration(&path)?.camera, camera_only.camera, "{name}");
        }
        // OpenCV's JSON flavour is told from weldsight's by its camera_matrix.
        let cv_json = dir.join("cv.json");
        std::fs::write(&cv_json, crate::opencv::to_opencv(&camera_only, OpenCvSyntax::Json))?;
        assert_eq!(load_calibration(&cv_json)?.camera, camera_only.camera);
        let own_json = dir.join("own.json");
        save_calibration(&sample(), &own_json)?;
        assert_eq!(load_calibration(&own_json)?.laser_planes.len(), sample().laser_planes.len());
        // Planes or a hand-eye transform would be lost in an OpenCV file: refused, nothing written.
        let lossy = dir.join("lossy.yml");
        let e = save_calibration(&sample(), &lossy).err().map(|e| e.to_string()).unwrap_or_default();
        assert!(e.contains("camera only") && !lossy.exists(), "{e}");
        std::fs::remove_dir_all(&dir).ok();
        Ok(())
    }
}
