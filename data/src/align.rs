//! From a butt-joint capture on disk to the alignment CNN's input image
//! ([`features::align_input`]), shared by training, evaluation and the
//! runtime so that all three see exactly the same input.
//!
//! The calibration comes from `--calib` or from the capture's sidecar; each
//! calibration is loaded and turned into a ray table once.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use features::align_input::{AlignFrame, AlignInputParams, AlignScratch, align_input};
use features::image::GrayImage;
use features::section::StripeGeometry;

use crate::calib::load_calibration;
use crate::capture::{Kind, calibration_path, decode_image_bytes, load_sidecar};
use crate::{DataError, Result};

/// Loads captures and draws their CNN inputs; buffers and calibrations are reused.
#[derive(Debug)]
pub struct AlignPreprocessor {
    params: AlignInputParams,
    calib: Option<PathBuf>,
    geometries: HashMap<PathBuf, std::result::Result<StripeGeometry, String>>,
    scratch: AlignScratch,
}

impl AlignPreprocessor {
    /// A preprocessor; `calib` overrides the captures' sidecars.
    pub fn new(params: AlignInputParams, calib: Option<&Path>) -> Result<Self> {
        params
            .validate()
            .map_err(|source| DataError::Features { path: PathBuf::from("(alignment input parameters)"), source })?;
        Ok(Self {
            params,
            calib: calib.map(Path::to_path_buf),
            geometries: HashMap::new(),
            scratch: AlignScratch::new(),
        })
    }

    /// The input parameters.
    pub fn params(&self) -> &AlignInputParams {
        &self.params
    }

    /// Reads and decodes `path`, then draws its input into `out`.
    pub fn load(&mut self, path: &Path, out: &mut [f32]) -> Result<AlignFrame> {
        let bytes = std::fs::read(path).map_err(|e| DataError::io(path, e))?;
        self.from_bytes(&bytes, path, out)
    }

    /// Decodes the image `bytes` of `path` (the sidecar is read from disk).
    pub fn from_bytes(&mut self, bytes: &[u8], path: &Path, out: &mut [f32]) -> Result<AlignFrame> {
        let image = decode_image_bytes(bytes, path)?;
        self.from_image(&image, path, out)
    }

    /// Draws the input of a decoded capture.
    pub fn from_image(&mut self, image: &GrayImage, path: &Path, out: &mut [f32]) -> Result<AlignFrame> {
        let calib = self.calibration_for(path)?;
        let entry = self.geometries.entry(calib.clone()).or_insert_with(|| {
            load_calibration(&calib)
                .map_err(|e| e.to_string())
                .and_then(|c| StripeGeometry::new(&c).map_err(|e| format!("calibration {}: {e}", calib.display())))
        });
        let geo = entry.as_ref().map_err(|e| DataError::Dataset { path: calib.clone(), problem: e.clone() })?;
        align_input(image, geo, &self.params, &mut self.scratch, out)
            .map_err(|source| DataError::Features { path: path.to_path_buf(), source })
    }

    fn calibration_for(&self, path: &Path) -> Result<PathBuf> {
        if let Some(c) = &self.calib {
            return Ok(c.clone());
        }
        let sc = load_sidecar(path)?.ok_or_else(|| DataError::Sidecar {
            path: path.to_path_buf(),
            problem: "no sidecar naming a calibration; pass --calib FILE".into(),
        })?;
        if sc.kind != Kind::ButtJoint {
            return Err(DataError::Sidecar {
                path: path.to_path_buf(),
                problem: format!("kind `{}`; expected `butt-joint`", sc.kind.as_str()),
            });
        }
        calibration_path(path, &sc).ok_or_else(|| DataError::Sidecar {
            path: path.to_path_buf(),
            problem: "`calibration` missing; pass --calib FILE".into(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::{Scene, SimRequest, simulate};

    type TestResult = std::result::Result<(), Box<dyn std::error::Error>>;

    /// The drawn step between the plates (mm), from the intensity-weighted
    /// mean row of the columns left and right of the joint.
    fn drawn_step(x: &[f32], p: &AlignInputParams) -> f64 {
        let mean_row = |cols: std::ops::Range<usize>| {
            let (mut w, mut wr) = (0.0, 0.0);
            for c in cols {
                for r in 0..p.rows {
                    let v = f64::from(x.get(r * p.cols + c).copied().unwrap_or(0.0));
                    w += v;
                    wr += v * r as f64;
                }
            }
            wr / w
        };
        // Rows grow downward; the right plate higher means a smaller row.
        (mean_row(2..p.cols / 2 - 1) - mean_row(p.cols / 2 + 1..p.cols - 2)) * p.row_pitch_mm
    }

    /// `count` shift-0 butt-joint captures from `seed` into `out`.
    fn butt_joints(out: &std::path::Path, count: usize, seed: u64) -> SimRequest {
        SimRequest {
            scene: Scene::ButtJoint,
            count,
            seed,
            shift: 0,
            out: out.to_path_buf(),
            without: Default::default(),
        }
    }

    #[test]
    fn the_drawn_step_is_the_true_misalignment() -> TestResult {
        let out = crate::test_util::temp_dir("align-input")?;
        let sim = simulate(&butt_joints(&out, 24, 91))?;
        let p = AlignInputParams::default();
        let mut pre = AlignPreprocessor::new(p.clone(), None)?;
        let mut x = vec![0.0f32; p.len()];
        let mut checked = 0;
        for path in &sim.captures {
            let truth = load_sidecar(path)?.and_then(|s| s.joint_truth()).ok_or("truth")?;
            if truth.misalignment_mm.abs() > 1.8 {
                continue; // beyond ±2 mm of the image the line is clamped to the border rows
            }
            pre.load(path, &mut x)?;
            assert!(x.iter().all(|v| (0.0..=1.0 + 1e-6).contains(v)));
            let step = drawn_step(&x, &p);
            assert!(
                (step - truth.misalignment_mm).abs() < 0.1,
                "{}: drawn {step}, truth {}",
                path.display(),
                truth.misalignment_mm
            );
            checked += 1;
        }
        let _ = std::fs::remove_dir_all(&out);
        assert!(checked >= 12, "only {checked} captures checked");
        Ok(())
    }

    #[test]
    fn a_dark_frame_is_a_clear_error() -> TestResult {
        let out = crate::test_util::temp_dir("align-dark")?;
        let sim = simulate(&butt_joints(&out, 1, 92))?;
        let path = sim.captures.first().ok_or("capture")?;
        let mut pre = AlignPreprocessor::new(AlignInputParams::default(), None)?;
        let dark = GrayImage::zeros(640, 480)?;
        let mut x = vec![0.0f32; AlignInputParams::default().len()];
        let e = pre.from_image(&dark, path, &mut x);
        let _ = std::fs::remove_dir_all(&out);
        assert!(e.is_err_and(|e| e.to_string().contains("not found")));
        Ok(())
    }
}
