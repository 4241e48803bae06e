//! Measurement pipelines: a capture (or a profile CSV) in, a [`Record`] with
//! its typed result ([`BeadResult`], [`JointResult`], [`ProfileResult`]) out.
//!
//! A station measures many captures with a few calibrations: each calibration
//! is loaded, validated and turned into a ray table once, then reused; the
//! per-capture scratch buffers are reused too. A capture that fails yields an
//! error record and the batch goes on. `elapsed_us` times the method alone
//! (decoding and calibration loading excluded). With an overlay directory
//! ([`StripeStation::with_overlay`]) each measured capture is also drawn
//! there ([`crate::overlay`]); a failed write keeps the record and is kept
//! for [`StripeStation::take_overlay_errors`].

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

use data::calib::load_calibration;
use data::capture::{Kind, Sidecar, calibration_path, load_capture};
use data::profile_csv::read_profile_csv;
use features::bead::{AcceptanceLimits, BeadParams, BeadScratch, Verdict, measure_bead, verdict};
use features::butt_joint::{JointLabel, JointParams, JointScratch, measure_joint};
use features::calib::Pose;
use features::camera::{RigidTransform, Vec3};
use features::image::GrayImage;
use features::profile::{ProfileParams, segment_profile};
use features::section::StripeGeometry;
use image::RgbImage;
use serde::Serialize;

use crate::overlay::{BeadOverlay, JointOverlay, OverlaySink, draw_bead, draw_joint};
use crate::record::Record;
use crate::{InferError, Result};

/// What a stripe station measures.
#[derive(Debug, Clone)]
pub enum StripeTask {
    /// Weld beads, with the acceptance limits.
    Bead(BeadParams, AcceptanceLimits),
    /// Butt joints before welding.
    Joint(JointParams),
}

impl StripeTask {
    fn kind(&self) -> Kind {
        match self {
            Self::Bead(..) => Kind::Bead,
            Self::Joint(_) => Kind::ButtJoint,
        }
    }

    /// The table columns of this task's records.
    pub fn columns(&self) -> &'static [&'static str] {
        match self {
            Self::Bead(..) => &["width_mm", "height_mm", "verdict", "elapsed_us"],
            Self::Joint(_) => {
                &["misalignment_mm", "misalignment_uncertainty_mm", "gap_mm", "label", "second_look", "elapsed_us"]
            }
        }
    }
}

/// A laser-stripe station: calibrations cached, buffers reused.
#[derive(Debug)]
pub struct StripeStation {
    task: StripeTask,
    calib: Option<PathBuf>,
    geometries: HashMap<PathBuf, std::result::Result<StripeGeometry, String>>,
    bead: BeadScratch,
    joint: JointScratch,
    overlay: OverlaySink,
    seam_axis: Option<Vec3>,
}

impl StripeStation {
    /// A station for `task`; `calib` overrides the captures' sidecars.
    pub fn new(task: StripeTask, calib: Option<&Path>) -> Self {
        Self {
            task,
            calib: calib.map(Path::to_path_buf),
            geometries: HashMap::new(),
            bead: BeadScratch::new(),
            joint: JointScratch::new(),
            overlay: OverlaySink::default(),
            seam_axis: None,
        }
    }

    /// The weld's direction in the robot's base frame (the station's
    /// configuration, or a reconstruction's seam frame). A capture whose
    /// sidecar has a `robot_pose`, measured with a calibration that has
    /// `tool_from_camera`, is then measured in the weld's true cross-section
    /// (the plane perpendicular to this axis), which one stripe cannot see
    /// when the camera rolls about it; other captures as before. `None`, or
    /// a zero or non-finite vector: no axis.
    pub fn with_seam_axis(mut self, axis: Option<[f64; 3]>) -> Self {
        self.seam_axis = axis
            .map(|[x, y, z]| Vec3::new(x, y, z))
            .filter(|a| a.iter().all(|v| v.is_finite()))
            .and_then(|a| a.try_normalize(1e-12));
        self
    }

    /// Draws each measured capture into `dir` (`<stem>.png`, [`crate::overlay`]);
    /// `None` draws nothing and allocates nothing for it.
    pub fn with_overlay(mut self, dir: Option<&Path>) -> Self {
        self.overlay = OverlaySink::new(dir);
        self
    }

    /// The overlays that could not be written since the last call, one
    /// sentence each (their measurements are in the records as usual).
    pub fn take_overlay_errors(&mut self) -> Vec<String> {
        self.overlay.take_errors()
    }

    /// Loads and checks the calibration given to [`StripeStation::new`]
    /// (when one was), so that a bad file is reported once, before any
    /// capture; captures whose sidecars name calibrations are checked as they come.
    pub fn check_calibration(&mut self) -> Result<()> {
        match self.calib.clone() {
            Some(c) => self.geometry(c).map(|_| ()),
            None => Ok(()),
        }
    }

    /// The task.
    pub fn task(&self) -> &StripeTask {
        &self.task
    }

    /// Measures one capture; never fails, a problem becomes an error record.
    pub fn measure(&mut self, path: &Path) -> Record<StripeResult> {
        Record::new(path.display().to_string(), self.try_measure(path))
    }

    fn geometry(&mut self, calib: PathBuf) -> Result<&StripeGeometry> {
        let entry = self.geometries.entry(calib.clone()).or_insert_with(|| {
            load_calibration(&calib)
                .map_err(|e| e.to_string())
                .and_then(|c| StripeGeometry::new(&c).map_err(|e| format!("calibration {}: {e}", calib.display())))
        });
        entry.as_ref().map_err(|e| InferError::Calibration(e.clone()))
    }

    fn try_measure(&mut self, path: &Path) -> Result<StripeResult> {
        let capture = load_capture(path)?;
        self.measure_decoded(path, &capture.image, capture.sidecar.as_ref(), Draw::Sink).map(|(r, _)| r)
    }

    /// Measures a capture already in memory (decoded, with its parsed
    /// sidecar): no file is read or written. `name` names it in the record
    /// and errors; a calibration its sidecar names is relative to `name`'s
    /// directory (the station's own calibration, when given to
    /// [`StripeStation::new`], overrides it). Never fails: a problem becomes
    /// an error record.
    pub fn measure_image(&mut self, name: &str, image: &GrayImage, sidecar: Option<&Sidecar>) -> Record<StripeResult> {
        let r = self.measure_decoded(Path::new(name), image, sidecar, Draw::Nothing).map(|(r, _)| r);
        Record::new(name, r)
    }

    /// [`StripeStation::measure_image`], and the detections drawn over the
    /// capture ([`crate::overlay`]) when it was measured.
    pub fn measure_image_drawn(
        &mut self,
        name: &str,
        image: &GrayImage,
        sidecar: Option<&Sidecar>,
    ) -> (Record<StripeResult>, Option<RgbImage>) {
        match self.measure_decoded(Path::new(name), image, sidecar, Draw::Return) {
            Ok((r, drawn)) => (Record::new(name, Ok::<_, InferError>(r)), drawn),
            Err(e) => (Record::failed(name, e), None),
        }
    }

    fn measure_decoded(
        &mut self,
        path: &Path,
        image: &GrayImage,
        sidecar: Option<&Sidecar>,
        draw: Draw,
    ) -> Result<(StripeResult, Option<RgbImage>)> {
        let expected = self.task.kind();
        if let Some(sc) = sidecar
            && sc.kind != expected
        {
            return Err(InferError::WrongKind {
                path: path.to_path_buf(),
                expected: expected.as_str(),
                found: sc.kind.as_str(),
            });
        }
        let calib = match (&self.calib, sidecar) {
            (Some(c), _) => c.clone(),
            (None, Some(sc)) => {
                calibration_path(path, sc).ok_or_else(|| InferError::NoCalibration { path: path.to_path_buf() })?
            }
            (None, None) => return Err(InferError::NoCalibration { path: path.to_path_buf() }),
        };
        // Split borrows: the geometry lives in the cache, the scratch beside it.
        self.geometry(calib.clone())?;
        let geo = self
            .geometries
            .get_mut(&calib)
            .and_then(|g| g.as_mut().ok())
            .ok_or_else(|| InferError::NoCalibration { path: path.to_path_buf() })?;
        let base_from_tool = sidecar.and_then(|s| s.robot_pose.as_ref()).map(Pose::from_rigid);
        let frame = Frames::new(geo.tool_from_camera.as_ref(), base_from_tool, self.seam_axis.as_ref());
        geo.set_weld_axis(frame.weld_axis_camera);
        let geo = &*geo;
        let mut drawn = None;
        match &self.task {
            StripeTask::Bead(params, limits) => {
                let t = Instant::now();
                let m = measure_bead(image, geo, params, &mut self.bead)?;
                let (verdict, reasons) = verdict(m.width_mm, m.height_mm, limits);
                let elapsed_us = t.elapsed().as_micros() as u64;
                let [x, y, z] = m.crest_camera_mm;
                let [crest_camera_mm, crest_tool_mm, crest_base_mm] = frame.point(&Vec3::new(x, y, z));
                let render = || {
                    let toes_s = [m.toes_mm[0][0], m.toes_mm[1][0]];
                    let pts = self.bead.section_points();
                    draw_bead(
                        image,
                        &BeadOverlay::from_section(pts, toes_s, m.toes_px, m.crest_px, params.base_span_mm),
                    )
                };
                match draw {
                    Draw::Sink => self.overlay.draw(path, render),
                    Draw::Return => drawn = Some(render()),
                    Draw::Nothing => {}
                }
                Ok((
                    StripeResult::Bead(BeadResult {
                        width_mm: m.width_mm,
                        height_mm: m.height_mm,
                        toes_px: m.toes_px,
                        crest_px: m.crest_px,
                        verdict,
                        reasons,
                        stripe_gaps: m.gaps,
                        toe_gap_mm: m.toe_gap_mm,
                        toe_uncertainty_mm: m.toe_uncertainty_mm,
                        crest_camera_mm: crest_camera_mm.unwrap_or([x, y, z]),
                        crest_tool_mm,
                        crest_base_mm,
                        weld_axis_camera: frame.weld_axis_array(),
                        elapsed_us,
                    }),
                    drawn,
                ))
            }
            StripeTask::Joint(params) => {
                let t = Instant::now();
                let m = measure_joint(image, geo, params, &mut self.joint)?;
                let elapsed_us = t.elapsed().as_micros() as u64;
                let render = || {
                    let edges_s = [m.edges_mm[0][0], m.edges_mm[1][0]];
                    let (margin, span) = (params.edge_margin_mm, params.fit_span_mm);
                    let o = JointOverlay::from_section(self.joint.section_points(), edges_s, m.joint_px, margin, span);
                    draw_joint(image, &o)
                };
                match draw {
                    Draw::Sink => self.overlay.draw(path, render),
                    Draw::Return => drawn = Some(render()),
                    Draw::Nothing => {}
                }
                let p = geo.table.triangulate(&geo.plane, m.joint_px[0], m.joint_px[1]);
                let [joint_camera_mm, joint_tool_mm, joint_base_mm] = match p {
                    Some(p) => frame.point(&p),
                    None => [None; 3],
                };
                Ok((
                    StripeResult::Joint(JointResult {
                        misalignment_mm: m.misalignment_mm,
                        misalignment_uncertainty_mm: m.misalignment_uncertainty_mm,
                        second_look: (m.misalignment_mm.abs() - params.threshold_mm).abs()
                            < SECOND_LOOK_SIGMAS * m.misalignment_uncertainty_mm,
                        gap_mm: m.gap_mm,
                        label: m.label,
                        joint_px: m.joint_px,
                        stripe_gaps: m.gaps,
                        joint_camera_mm,
                        joint_tool_mm,
                        joint_base_mm,
                        weld_axis_camera: frame.weld_axis_array(),
                        elapsed_us,
                    }),
                    drawn,
                ))
            }
        }
    }
}

/// Where [`StripeStation::measure_decoded`]'s overlay goes.
#[derive(Debug, Clone, Copy)]
enum Draw {
    /// To the station's overlay directory, when it has one.
    Sink,
    /// Rendered and returned (in-memory callers).
    Return,
    /// Not drawn.
    Nothing,
}

/// A point in the camera frame and, with a hand-eye calibration, in the tool frame.
/// The frames a capture's points are reported in: the camera's always, the
/// tool's with the calibration's `tool_from_camera`, the robot base's with the
/// capture's `robot_pose` too; and the weld's axis in the camera frame when a
/// seam axis is configured as well.
struct Frames {
    tool_from_camera: Option<Pose>,
    base_from_camera: Option<Pose>,
    weld_axis_camera: Option<Vec3>,
}

impl Frames {
    fn new(tool_from_camera: Option<&RigidTransform>, base_from_tool: Option<Pose>, seam_axis: Option<&Vec3>) -> Self {
        let tool_from_camera = tool_from_camera.map(Pose::from_rigid);
        let base_from_camera = tool_from_camera.zip(base_from_tool).map(|(tc, bt)| bt.compose(&tc));
        let weld_axis_camera = base_from_camera.zip(seam_axis).map(|(bc, a)| bc.rotation.inverse() * a);
        Self { tool_from_camera, base_from_camera, weld_axis_camera }
    }

    /// A camera-frame point in the camera, tool and base frames.
    fn point(&self, p: &Vec3) -> [Option<[f64; 3]>; 3] {
        let arr = |q: Vec3| [q.x, q.y, q.z];
        [Some(arr(*p)), self.tool_from_camera.map(|t| arr(t.apply(p))), self.base_from_camera.map(|t| arr(t.apply(p)))]
    }

    fn weld_axis_array(&self) -> Option<[f64; 3]> {
        self.weld_axis_camera.map(|a| [a.x, a.y, a.z])
    }
}

/// A bead's measurement and the acceptance rules' verdict.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct BeadResult {
    /// Toe-to-toe width in the cross-section (mm).
    pub width_mm: f64,
    /// Height above the toe line (mm).
    pub height_mm: f64,
    /// Left and right toe in the image `[u, v]` (px).
    pub toes_px: [[f64; 2]; 2],
    /// Crest in the image `[u, v]` (px).
    pub crest_px: [f64; 2],
    /// Accept, warn or reject under the limits.
    pub verdict: Verdict,
    /// The limits that decided a warn or reject, in words.
    pub reasons: Vec<String>,
    /// Gaps in the stripe, `[first, last]` column.
    pub stripe_gaps: Vec<[usize; 2]>,
    /// Width of the stripe gap each toe (left, right) was estimated across
    /// (mm); 0 where the stripe reaches the toe.
    pub toe_gap_mm: [f64; 2],
    /// Uncertainty of each toe's position along the section (mm, about one
    /// sigma); larger where the toe was estimated across a gap.
    pub toe_uncertainty_mm: [f64; 2],
    /// Crest in the camera frame (mm).
    pub crest_camera_mm: [f64; 3],
    /// Crest in the tool frame (mm), with a hand-eye calibration.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub crest_tool_mm: Option<[f64; 3]>,
    /// The crest in the robot's base frame (with `robot_pose` and `tool_from_camera`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub crest_base_mm: Option<[f64; 3]>,
    /// The weld's axis in the camera frame the section was taken across
    /// (with a seam axis, `robot_pose` and `tool_from_camera`); absent: the
    /// section of a sensor looking along the workpiece normal.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub weld_axis_camera: Option<[f64; 3]>,
    /// Time of the method alone (µs).
    pub elapsed_us: u64,
}

/// A butt joint's measurement before welding.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct JointResult {
    /// Signed step between the plates along the plate normal (mm).
    pub misalignment_mm: f64,
    /// Its standard uncertainty (mm, one sigma; `features::butt_joint`).
    pub misalignment_uncertainty_mm: f64,
    /// The threshold lies within [`SECOND_LOOK_SIGMAS`] uncertainties of
    /// |misalignment|: the label could be either; send the joint to a second look.
    pub second_look: bool,
    /// Root opening (mm).
    pub gap_mm: f64,
    /// Aligned or misaligned at the threshold.
    pub label: JointLabel,
    /// The joint in the image `[u, v]` (px).
    pub joint_px: [f64; 2],
    /// Gaps in the stripe, `[first, last]` column.
    pub stripe_gaps: Vec<[usize; 2]>,
    /// The joint in the camera frame (mm), where its ray meets the laser plane.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub joint_camera_mm: Option<[f64; 3]>,
    /// The joint in the tool frame (mm), with a hand-eye calibration.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub joint_tool_mm: Option<[f64; 3]>,
    /// The joint centre in the robot's base frame (with `robot_pose` and `tool_from_camera`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub joint_base_mm: Option<[f64; 3]>,
    /// As [`BeadResult::weld_axis_camera`].
    #[serde(skip_serializing_if = "Option::is_none")]
    pub weld_axis_camera: Option<[f64; 3]>,
    /// Time of the method alone (µs).
    pub elapsed_us: u64,
}

/// A joint whose |misalignment| is within this many uncertainties of the
/// threshold is flagged `second_look` (1.96: the label is 95 % sure outside).
pub const SECOND_LOOK_SIGMAS: f64 = 1.96;

/// What a stripe station gives: a bead or a joint.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(untagged)]
pub enum StripeResult {
    /// A bead's measurement.
    Bead(BeadResult),
    /// A joint's measurement.
    Joint(JointResult),
}

impl StripeResult {
    /// The bead's result, when this is one.
    pub fn bead(&self) -> Option<&BeadResult> {
        match self {
            Self::Bead(b) => Some(b),
            Self::Joint(_) => None,
        }
    }

    /// The joint's result, when this is one.
    pub fn joint(&self) -> Option<&JointResult> {
        match self {
            Self::Joint(j) => Some(j),
            Self::Bead(_) => None,
        }
    }

    /// Time of the method alone (µs).
    pub fn elapsed_us(&self) -> u64 {
        match self {
            Self::Bead(b) => b.elapsed_us,
            Self::Joint(j) => j.elapsed_us,
        }
    }
}

/// Columns of profile records in the table.
pub const PROFILE_COLUMNS: &[&str] = &["width_mm", "height_mm", "elapsed_us"];

/// A laser profile's segmentation.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ProfileResult {
    /// Weld width, start to end (mm).
    pub width_mm: f64,
    /// Weld height above the plates' line (mm).
    pub height_mm: f64,
    /// Weld start `[x, z]` (mm).
    pub start_mm: [f64; 2],
    /// Weld end `[x, z]` (mm).
    pub end_mm: [f64; 2],
    /// Crest `[x, z]` (mm).
    pub crest_mm: [f64; 2],
    /// Whether the left and right bevels were found.
    pub bevels: [bool; 2],
    /// Time of the method alone (µs).
    pub elapsed_us: u64,
}

/// Segments one profile CSV; a problem becomes an error record.
pub fn measure_profile(path: &Path, params: &ProfileParams) -> Record<ProfileResult> {
    let run = || -> Result<ProfileResult> {
        let points = read_profile_csv(path)?;
        let t = Instant::now();
        let seg = segment_profile(&points, params)?;
        let elapsed_us = t.elapsed().as_micros() as u64;
        Ok(ProfileResult {
            width_mm: seg.width_mm,
            height_mm: seg.height_mm,
            start_mm: seg.start_mm,
            end_mm: seg.end_mm,
            crest_mm: seg.crest_mm,
            bevels: [seg.c.is_some(), seg.d.is_some()],
            elapsed_us,
        })
    };
    Record::new(path.display().to_string(), run())
}

#[cfg(test)]
mod tests {
    use super::*;
    use data::capture::{decode_image_bytes, load_sidecar};
    use data::sim::{Scene, SimRequest, simulate};

    type TestResult = std::result::Result<(), Box<dyn std::error::Error>>;

    /// In memory and from the file: the same record (timings aside), and an
    /// overlay of the capture's size when asked for.
    #[test]
    fn in_memory_measurement_matches_the_file_path() -> TestResult {
        let dir = tempfile::tempdir()?;
        for (scene, sub, task) in [
            (Scene::Bead, "bead", StripeTask::Bead(BeadParams::default(), AcceptanceLimits::default())),
            (Scene::ButtJoint, "joint", StripeTask::Joint(JointParams::default())),
        ] {
            let out = dir.path().join(sub);
            let sim =
                simulate(&SimRequest { scene, count: 2, seed: 4401, shift: 0, out, without: Default::default() })?;
            for path in &sim.captures {
                let calib = calibration_path(path, &load_sidecar(path)?.ok_or("no sidecar")?).ok_or("no calib")?;
                let mut from_file = StripeStation::new(task.clone(), Some(&calib));
                let mut in_memory = StripeStation::new(task.clone(), Some(&calib));
                let image = decode_image_bytes(&std::fs::read(path)?, path)?;
                let sidecar = load_sidecar(path)?;
                let name = path.display().to_string();
                let mut a = from_file.measure(path).to_json();
                let mut b = in_memory.measure_image(&name, &image, sidecar.as_ref()).to_json();
                let (drawn_rec, drawn) = in_memory.measure_image_drawn(&name, &image, sidecar.as_ref());
                let mut c = drawn_rec.to_json();
                for v in [&mut a, &mut b, &mut c] {
                    if let Some(m) = v.as_object_mut() {
                        m.remove("elapsed_us");
                    }
                }
                assert_eq!(a, b, "{name}");
                assert_eq!(a, c, "{name}");
                assert_eq!(a["ok"], true, "{name}: {a}");
                let drawn = drawn.ok_or("no overlay")?;
                assert_eq!((drawn.width() as usize, drawn.height() as usize), (image.width(), image.height()));
                // A sidecar of the other kind is refused, as from a file.
                let mut wrong = sidecar.clone().ok_or("no sidecar")?;
                wrong.kind = if scene == Scene::Bead { Kind::ButtJoint } else { Kind::Bead };
                assert!(in_memory.measure_image(&name, &image, Some(&wrong)).value().is_none());
            }
        }
        Ok(())
    }
}
