//! Measurement pipelines: a capture (or a profile CSV) in, a [`Record`] out.
//!
//! A station measures many captures with a few calibrations: each calibration
//! is loaded, validated and turned into a ray table once, then reused; the
//! per-capture scratch buffers are reused too. A capture that fails yields an
//! error record and the batch goes on. `elapsed_us` times the method alone
//! (decoding and calibration loading excluded).

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

use data::calib::load_calibration;
use data::capture::{Kind, calibration_path, load_capture};
use data::profile_csv::read_profile_csv;
use features::bead::{AcceptanceLimits, BeadMeasurement, BeadParams, BeadScratch, measure_bead, verdict};
use features::butt_joint::{JointMeasurement, JointParams, JointScratch, measure_joint};
use features::profile::{ProfileParams, segment_profile};
use features::section::StripeGeometry;
use serde_json::{Map, Value, json};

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
            Self::Joint(_) => &["misalignment_mm", "gap_mm", "label", "elapsed_us"],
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
        }
    }

    /// The task.
    pub fn task(&self) -> &StripeTask {
        &self.task
    }

    /// Measures one capture; never fails, a problem becomes an error record.
    pub fn measure(&mut self, path: &Path) -> Record {
        let name = path.display().to_string();
        match self.try_measure(path) {
            Ok(fields) => Record::ok(name, fields),
            Err(e) => Record::failed(name, e),
        }
    }

    fn geometry(&mut self, calib: PathBuf) -> Result<&StripeGeometry> {
        let entry = self.geometries.entry(calib.clone()).or_insert_with(|| {
            load_calibration(&calib)
                .map_err(|e| e.to_string())
                .and_then(|c| StripeGeometry::new(&c).map_err(|e| format!("calibration {}: {e}", calib.display())))
        });
        entry.as_ref().map_err(|e| InferError::Calibration(e.clone()))
    }

    fn try_measure(&mut self, path: &Path) -> Result<Map<String, Value>> {
        let capture = load_capture(path)?;
        let expected = self.task.kind();
        if let Some(sc) = &capture.sidecar
            && sc.kind != expected
        {
            return Err(InferError::WrongKind {
                path: path.to_path_buf(),
                expected: expected.as_str(),
                found: sc.kind.as_str(),
            });
        }
        let calib = match (&self.calib, &capture.sidecar) {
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
            .get(&calib)
            .and_then(|g| g.as_ref().ok())
            .ok_or_else(|| InferError::NoCalibration { path: path.to_path_buf() })?;
        match &self.task {
            StripeTask::Bead(params, limits) => {
                let t = Instant::now();
                let m = measure_bead(&capture.image, geo, params, &mut self.bead)?;
                let (v, reasons) = verdict(m.width_mm, m.height_mm, limits);
                let elapsed = t.elapsed().as_micros() as u64;
                let mut f = bead_fields(&m, v.as_str(), &reasons, elapsed);
                let [x, y, z] = m.crest_camera_mm;
                add_point(&mut f, "crest", geo, &features::camera::Vec3::new(x, y, z));
                Ok(f)
            }
            StripeTask::Joint(params) => {
                let t = Instant::now();
                let m = measure_joint(&capture.image, geo, params, &mut self.joint)?;
                let elapsed = t.elapsed().as_micros() as u64;
                let mut f = joint_fields(&m, elapsed);
                if let Some(p) = geo.table.triangulate(&geo.plane, m.joint_px[0], m.joint_px[1]) {
                    add_point(&mut f, "joint", geo, &p);
                }
                Ok(f)
            }
        }
    }
}

/// Adds `<name>_camera_mm` and, with a hand-eye calibration, `<name>_tool_mm`.
fn add_point(f: &mut Map<String, Value>, name: &str, geo: &StripeGeometry, p: &features::camera::Vec3) {
    f.insert(format!("{name}_camera_mm"), json!([p.x, p.y, p.z]));
    if let Some(t) = &geo.tool_from_camera {
        let q = t.apply(p);
        f.insert(format!("{name}_tool_mm"), json!([q.x, q.y, q.z]));
    }
}

fn bead_fields(m: &BeadMeasurement, verdict: &str, reasons: &[String], elapsed_us: u64) -> Map<String, Value> {
    let mut f = Map::new();
    f.insert("width_mm".into(), json!(m.width_mm));
    f.insert("height_mm".into(), json!(m.height_mm));
    f.insert("toes_px".into(), json!(m.toes_px));
    f.insert("crest_px".into(), json!(m.crest_px));
    f.insert("verdict".into(), json!(verdict));
    f.insert("reasons".into(), json!(reasons));
    f.insert("stripe_gaps".into(), json!(m.gaps));
    f.insert("elapsed_us".into(), json!(elapsed_us));
    f
}

fn joint_fields(m: &JointMeasurement, elapsed_us: u64) -> Map<String, Value> {
    let mut f = Map::new();
    f.insert("misalignment_mm".into(), json!(m.misalignment_mm));
    f.insert("gap_mm".into(), json!(m.gap_mm));
    f.insert("label".into(), json!(m.label.as_str()));
    f.insert("joint_px".into(), json!(m.joint_px));
    f.insert("stripe_gaps".into(), json!(m.gaps));
    f.insert("elapsed_us".into(), json!(elapsed_us));
    f
}

/// Columns of profile records in the table.
pub const PROFILE_COLUMNS: &[&str] = &["width_mm", "height_mm", "elapsed_us"];

/// Segments one profile CSV; a problem becomes an error record.
pub fn measure_profile(path: &Path, params: &ProfileParams) -> Record {
    let name = path.display().to_string();
    let run = || -> Result<Map<String, Value>> {
        let points = read_profile_csv(path)?;
        let t = Instant::now();
        let seg = segment_profile(&points, params)?;
        let elapsed = t.elapsed().as_micros() as u64;
        let mut f = Map::new();
        f.insert("width_mm".into(), json!(seg.width_mm));
        f.insert("height_mm".into(), json!(seg.height_mm));
        f.insert("start_mm".into(), json!(seg.start_mm));
        f.insert("end_mm".into(), json!(seg.end_mm));
        f.insert("crest_mm".into(), json!(seg.crest_mm));
        f.insert("bevels".into(), json!([seg.c.is_some(), seg.d.is_some()]));
        f.insert("elapsed_us".into(), json!(elapsed));
        Ok(f)
    };
    match run() {
        Ok(f) => Record::ok(name, f),
        Err(e) => Record::failed(name, e),
    }
}
