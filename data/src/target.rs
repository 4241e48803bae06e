//! Calibration-target captures (FORMATS.md §5): the target description
//! `target.toml`, the sidecars of `kind = "target"` frames (`light`, `pose`,
//! `robot_pose`, `truth.camera_from_target`), and a directory of them read as
//! one set. Every problem names the file and the key.

use std::path::{Path, PathBuf};

use features::calib::corners::{CornerParams, CornerScratch, detect_board_with};
use features::calib::{Checkerboard, View};
use features::camera::RigidTransform;
use serde::{Deserialize, Serialize};

use crate::capture::{decode_image, is_image_path, sidecar_path};
use crate::error::write_file;
use crate::{DataError, Result};

/// The target description's usual file name.
pub const TARGET_FILE: &str = "target.toml";

/// `target.toml`: the printed pattern.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TargetSpec {
    /// The pattern; only `checkerboard` is known.
    pub kind: String,
    /// Inner corners along the target's x, then its y.
    pub inner_corners: [usize; 2],
    /// Side of one square (mm).
    pub square_mm: f64,
}

impl TargetSpec {
    /// The checkerboard it describes, checked; `origin` names the file in errors.
    pub fn board(&self, origin: &Path) -> Result<Checkerboard> {
        if self.kind != "checkerboard" {
            return Err(DataError::parse(
                origin,
                format!("field `kind`: unknown target `{}`; expected `checkerboard`", self.kind),
            ));
        }
        let board = Checkerboard { inner_corners: self.inner_corners, square_mm: self.square_mm };
        board.validate().map_err(|e| match e {
            features::FeatureError::Param { name, problem } => {
                DataError::parse(origin, format!("field `{name}`: {problem}"))
            }
            other => DataError::parse(origin, other.to_string()),
        })?;
        Ok(board)
    }
}

/// Reads and checks `target.toml`.
pub fn load_target(path: &Path) -> Result<(TargetSpec, Checkerboard)> {
    let text = std::fs::read_to_string(path).map_err(|e| DataError::io(path, e))?;
    let spec: TargetSpec = toml::from_str(&text).map_err(|e| DataError::parse(path, toml_problem(&e, &text)))?;
    let board = spec.board(path)?;
    Ok((spec, board))
}

/// A TOML error as one line, with the key whose value it is about.
fn toml_problem(e: &toml::de::Error, text: &str) -> String {
    let message = e.message().trim();
    let key = e.span().and_then(|span| {
        let line_start = text.get(..span.start)?.rfind('\n').map_or(0, |i| i + 1);
        let line = text.get(line_start..)?.lines().next()?;
        let (key, _) = line.split_once('=')?;
        Some(key.trim().to_string())
    });
    match key {
        Some(k) if !k.is_empty() && !message.contains(&k) => format!("field `{k}`: {message}"),
        _ => message.to_string(),
    }
}

/// Writes `target.toml`.
pub fn save_target(spec: &TargetSpec, path: &Path) -> Result<()> {
    let text = toml::to_string(spec).map_err(|e| DataError::parse(path, e.to_string()))?;
    write_file(path, text.as_bytes())
}

/// Ground truth of a simulated target frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TargetTruth {
    /// `X_cam = R · X_target + t`.
    pub camera_from_target: RigidTransform,
}

/// The sidecar of a target frame. Unknown keys are ignored.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TargetSidecar {
    /// Always `target`.
    pub kind: String,
    /// The target description, relative to the sidecar.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub target: Option<String>,
    /// `ambient` or `laser`.
    #[serde(default = "ambient")]
    pub light: String,
    /// The placement of the target: frames of one placement share it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pose: Option<u64>,
    /// A calibrated camera, relative to the sidecar (laser and hand-eye calibration).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub calibration: Option<String>,
    /// The robot's `base_from_tool` when the frame was taken.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub robot_pose: Option<RigidTransform>,
    /// Ground truth (simulated frames).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub truth: Option<TargetTruth>,
}

fn ambient() -> String {
    "ambient".into()
}

/// Writes a target frame's sidecar beside its image.
pub fn save_target_sidecar(image: &Path, s: &TargetSidecar) -> Result<()> {
    let path = sidecar_path(image);
    let mut text = serde_json::to_string_pretty(s).map_err(|e| DataError::parse(&path, e.to_string()))?;
    text.push('\n');
    write_file(&path, text.as_bytes())
}

/// One frame of a target set.
#[derive(Debug, Clone, PartialEq)]
pub struct TargetFrame {
    /// The image file.
    pub image: PathBuf,
    /// Its sidecar (a frame without one is an `ambient` frame of its own pose).
    pub sidecar: TargetSidecar,
}

impl TargetFrame {
    /// The file name, for reports.
    pub fn name(&self) -> String {
        self.image.file_name().map_or_else(|| self.image.display().to_string(), |n| n.to_string_lossy().into_owned())
    }

    /// True for a frame lit by the room (the pattern visible).
    pub fn is_ambient(&self) -> bool {
        self.sidecar.light == "ambient"
    }
}

/// Reads the sidecar of a target frame; `None` when there is none. A sidecar
/// of another kind is an error naming the file.
pub fn load_target_sidecar(image: &Path) -> Result<Option<TargetSidecar>> {
    let path = sidecar_path(image);
    let text = match std::fs::read_to_string(&path) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
        Err(e) => return Err(DataError::io(&path, e)),
    };
    let s: TargetSidecar = serde_json::from_str(&text).map_err(|e| DataError::sidecar(&path, e.to_string()))?;
    if s.kind != "target" {
        return Err(DataError::sidecar(&path, format!("`kind` is `{}`; expected `target`", s.kind)));
    }
    if s.light != "ambient" && s.light != "laser" {
        return Err(DataError::sidecar(&path, format!("`light` is `{}`; expected `ambient` or `laser`", s.light)));
    }
    Ok(Some(s))
}

/// The frames of a directory of target captures, sorted by file name.
/// Images whose sidecar is of another kind are left out.
pub fn load_target_frames(dir: &Path) -> Result<Vec<TargetFrame>> {
    let entries = std::fs::read_dir(dir).map_err(|e| DataError::io(dir, e))?;
    let mut images: Vec<PathBuf> = Vec::new();
    for entry in entries {
        let p = entry.map_err(|e| DataError::io(dir, e))?.path();
        if is_image_path(&p) {
            images.push(p);
        }
    }
    images.sort();
    let mut frames = Vec::with_capacity(images.len());
    for image in images {
        let sidecar = match load_target_sidecar(&image) {
            Ok(Some(s)) => s,
            Ok(None) => TargetSidecar {
                kind: "target".into(),
                target: None,
                light: ambient(),
                pose: None,
                calibration: None,
                robot_pose: None,
                truth: None,
            },
            Err(DataError::Sidecar { problem, .. }) if problem.contains("expected `target`") => continue,
            Err(e) => return Err(e),
        };
        frames.push(TargetFrame { image, sidecar });
    }
    if frames.is_empty() {
        return Err(DataError::dataset(dir, "no target captures (images with `kind = \"target\"` sidecars)"));
    }
    Ok(frames)
}

/// The target description of a set: `explicit` if given, else the first
/// sidecar's `target` key, else `DIR/target.toml`.
pub fn target_path(dir: &Path, frames: &[TargetFrame], explicit: Option<&Path>) -> PathBuf {
    if let Some(p) = explicit {
        return p.to_path_buf();
    }
    named_by_sidecars(frames, |s| s.target.as_deref()).unwrap_or_else(|| dir.join(TARGET_FILE))
}

/// The file the first sidecar that has `key` names (a path relative to the
/// sidecar), resolved beside its frame; `None` when no sidecar names one.
pub fn named_by_sidecars(frames: &[TargetFrame], key: impl Fn(&TargetSidecar) -> Option<&str>) -> Option<PathBuf> {
    frames.iter().find_map(|f| {
        let name = key(&f.sidecar)?;
        Some(f.image.parent().map_or_else(|| PathBuf::from(name), |d| d.join(name)))
    })
}

/// A frame left out of a calibration, and why.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Skipped {
    /// The frame's file name.
    pub frame: String,
    /// Why it was left out.
    pub why: String,
}

/// The board's corners in every ambient frame where it is found.
#[derive(Debug, Clone)]
pub struct DetectedViews {
    /// One view per frame used, named by its file.
    pub views: Vec<View>,
    /// The frames of `views`, same order.
    pub frames: Vec<TargetFrame>,
    /// Frames without a findable board (or unreadable), with the reason.
    pub skipped: Vec<Skipped>,
    /// Image size of the frames used (`width`, `height`).
    pub size: (u32, u32),
}

/// Detects the board in each ambient frame, two frames at a time per core;
/// a frame whose board is not found, that cannot be decoded or whose size
/// differs from the first frame's is skipped with its reason.
pub fn detect_views(frames: &[TargetFrame], board: &Checkerboard, params: &CornerParams) -> DetectedViews {
    let ambient: Vec<&TargetFrame> = frames.iter().filter(|f| f.is_ambient()).collect();
    let detect = |scratch: &mut CornerScratch, i: usize| {
        let frame = ambient.get(i).ok_or_else(|| "no such frame".to_string())?;
        decode_image(&frame.image).map_err(|e| e.to_string()).and_then(|img| {
            let size = (img.width() as u32, img.height() as u32);
            detect_board_with(&img, board, params, scratch).map(|c| (c.points, size)).map_err(|e| e.to_string())
        })
    };
    let results = crate::pool::map_indexed(ambient.len(), CornerScratch::new, detect)
        .unwrap_or_else(|| ambient.iter().map(|_| Err("detection did not run".to_string())).collect());
    let mut out = DetectedViews { views: Vec::new(), frames: Vec::new(), skipped: Vec::new(), size: (0, 0) };
    for (frame, found) in ambient.iter().zip(results) {
        match found {
            Ok((points, size)) => {
                if out.views.is_empty() {
                    out.size = size;
                } else if size != out.size {
                    out.skipped.push(Skipped {
                        frame: frame.name(),
                        why: format!("image is {}x{}, the first frame {}x{}", size.0, size.1, out.size.0, out.size.1),
                    });
                    continue;
                }
                out.views.push(View { name: frame.name(), points });
                out.frames.push((*frame).clone());
            }
            Err(why) => out.skipped.push(Skipped { frame: frame.name(), why }),
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    type TestResult = std::result::Result<(), Box<dyn std::error::Error>>;

    fn temp_dir(tag: &str) -> std::io::Result<PathBuf> {
        crate::test_util::temp_dir(&format!("target-{tag}"))
    }

    #[test]
    fn target_files_round_trip_and_bad_fields_are_named() -> TestResult {
        let dir = temp_dir("spec")?;
        let path = dir.join(TARGET_FILE);
        let spec = TargetSpec { kind: "checkerboard".into(), inner_corners: [9, 6], square_mm: 4.0 };
        save_target(&spec, &path)?;
        let (back, board) = load_target(&path)?;
        assert_eq!(back, spec);
        assert_eq!(board.inner_corners, [9, 6]);
        for (text, field) in [
            ("kind = \"checkerboard\"\ninner_corners = [9, 1]\nsquare_mm = 4.0\n", "inner_corners"),
            ("kind = \"checkerboard\"\ninner_corners = [9, 6]\nsquare_mm = -4.0\n", "square_mm"),
            ("kind = \"circles\"\ninner_corners = [9, 6]\nsquare_mm = 4.0\n", "kind"),
            ("kind = \"checkerboard\"\ninner_corners = [9, 6]\n", "square_mm"),
            ("kind = \"checkerboard\"\ninner_corners = \"9x6\"\nsquare_mm = 4.0\n", "inner_corners"),
        ] {
            std::fs::write(&path, text)?;
            let e = load_target(&path).err().map(|e| e.to_string()).unwrap_or_default();
            assert!(e.contains("target.toml") && e.contains(field), "{field}: {e}");
        }
        std::fs::remove_dir_all(&dir).ok();
        Ok(())
    }

    #[test]
    fn sidecars_of_other_kinds_are_left_out_and_bad_lights_named() -> TestResult {
        let dir = temp_dir("frames")?;
        for name in ["a.png", "b.png", "c.png"] {
            std::fs::write(dir.join(name), b"not read here")?;
        }
        std::fs::write(dir.join("a.json"), r#"{"kind": "target", "pose": 3, "light": "laser", "extra": 1}"#)?;
        std::fs::write(dir.join("b.json"), r#"{"kind": "bead"}"#)?;
        let frames = load_target_frames(&dir)?;
        assert_eq!(frames.len(), 2);
        assert_eq!(frames[0].sidecar.pose, Some(3));
        assert!(!frames[0].is_ambient() && frames[1].is_ambient());
        std::fs::write(dir.join("a.json"), r#"{"kind": "target", "light": "uv"}"#)?;
        let e = load_target_frames(&dir).err().map(|e| e.to_string()).unwrap_or_default();
        assert!(e.contains("a.json") && e.contains("`light`"), "{e}");
        std::fs::remove_dir_all(&dir).ok();
        Ok(())
    }
}
