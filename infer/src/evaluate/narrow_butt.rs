//! Narrow-butt stream accuracy against the sidecars' truth: the groove centre
//! at every row of every USLS frame, the 3-D groove point, the groove width
//! and the laser frames' plane normals.

use std::path::Path;

use data::capture::{decode_image, load_truth};
use data::truth::NarrowButtTruth;
use features::camera::Vec3;
use features::narrow_butt::{CrossLaserParams, Groove, GrooveMethod, GrooveParams, GrooveTracker};
use serde::Serialize;

use crate::Result;
use crate::narrow_butt::{FrameResult, StreamOptions, track_stream};
use crate::record::Record;
use features::stats::median_max;

/// Accuracy of a simulated stream against its sidecars' truth.
#[derive(Debug, Clone, Default, Serialize)]
pub struct StreamAccuracy {
    /// USLS frames compared.
    pub usls_frames: usize,
    /// Laser frames compared.
    pub laser_frames: usize,
    /// Frames whose record failed.
    pub failed: usize,
    /// Median and largest groove-centre error over all rows of all USLS frames (px).
    pub centre_err_px: Option<[f64; 2]>,
    /// Rows compared.
    pub rows: usize,
    /// Median and largest 3-D groove-point error (mm).
    pub point_err_mm: Option<[f64; 2]>,
    /// Median and largest plane-normal error of the laser frames (degrees).
    pub normal_err_deg: Option<[f64; 2]>,
    /// Median and largest groove-width error (mm).
    pub width_err_mm: Option<[f64; 2]>,
    /// Overlays that could not be written (one sentence each; not in the JSON summary).
    #[serde(skip)]
    pub overlay_errors: Vec<String>,
}

fn truth_of(capture: &str) -> Result<Option<NarrowButtTruth>> {
    Ok(load_truth::<NarrowButtTruth>(Path::new(capture))?)
}

fn angle_deg(a: [f64; 3], b: [f64; 3]) -> f64 {
    let (a, b) = (Vec3::new(a[0], a[1], a[2]), Vec3::new(b[0], b[1], b[2]));
    let c = (a.dot(&b) / (a.norm() * b.norm())).abs().min(1.0);
    c.acos().to_degrees()
}

fn distance(a: [f64; 3], b: [f64; 3]) -> f64 {
    a.iter().zip(&b).map(|(x, y)| (x - y) * (x - y)).sum::<f64>().sqrt()
}

/// The options of a stream run by one of the two chains: weldsight's
/// robust one (`robust`: dark threshold, span rule, sub-pixel groove edges,
/// robust plane refit) or the paper's (Canny, closing, minimum APR, region
/// centre, single plane fit), with the calibration from the sidecars.
pub fn stream_options(robust: bool) -> StreamOptions {
    let method = if robust { GrooveMethod::Robust } else { GrooveMethod::Paper };
    StreamOptions {
        groove: GrooveParams { method, ..GrooveParams::default() },
        laser: CrossLaserParams { robust, ..CrossLaserParams::default() },
        calib: None,
        stage: None,
        overlay: None,
    }
}

/// Tracks a stream and compares its records with the truth of its sidecars.
/// The per-row centre errors are recomputed with a fresh tracker, as the
/// stream ran.
pub fn stream_accuracy(dir: &Path, opts: &StreamOptions) -> Result<(Vec<Record<FrameResult>>, StreamAccuracy)> {
    let (records, overlay_errors) = track_stream(dir, opts)?;
    let mut acc = StreamAccuracy { overlay_errors, ..StreamAccuracy::default() };
    let (mut centre, mut point, mut normal, mut width) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    let mut tracker = GrooveTracker::new(opts.groove)?;
    let mut groove = Groove::default();
    for r in &records {
        let Some(result) = r.value() else {
            acc.failed += 1;
            continue;
        };
        let Some(truth) = truth_of(r.capture())? else { continue };
        match result {
            FrameResult::Laser(l) => {
                normal.push(angle_deg(l.plane.normal, truth.surface_normal));
                acc.laser_frames += 1;
            }
            FrameResult::Usls(u) => {
                acc.usls_frames += 1;
                if let (Some(t), Some(m)) = (truth.groove_point_mm, u.groove_point_mm) {
                    point.push(distance(t, m));
                }
                if let (Some(t), Some(m)) = (truth.groove_width_mm, u.groove_width_mm) {
                    width.push((t - m).abs());
                }
                let img = decode_image(Path::new(r.capture()))?;
                if tracker.detect(&img, &mut groove).is_ok() {
                    for (v, t) in truth.groove_u_px.iter().flatten().enumerate() {
                        if let (Some(t), Some(m)) = (t, groove.centre_at(v)) {
                            centre.push((t - m).abs());
                        }
                    }
                }
            }
        }
    }
    acc.rows = centre.len();
    acc.centre_err_px = median_max(&mut centre);
    acc.point_err_mm = median_max(&mut point);
    acc.normal_err_deg = median_max(&mut normal);
    acc.width_err_mm = median_max(&mut width);
    Ok((records, acc))
}

impl StreamAccuracy {
    /// A table for people; a quantity no frame gave reads "none measured".
    pub fn table(&self) -> String {
        let stat = |x: Option<[f64; 2]>, digits: usize| match x {
            None => "none measured".to_string(),
            Some([med, max]) => format!("median {med:.digits$}, max {max:.digits$}"),
        };
        format!(
            "frames: {} USLS, {} laser, {} failed\n\
             groove centre error (px, {} rows): {}\n\
             groove point 3-D error (mm): {}\n\
             plane normal error (deg): {}\n\
             groove width error (mm): {}\n",
            self.usls_frames,
            self.laser_frames,
            self.failed,
            self.rows,
            stat(self.centre_err_px, 3),
            stat(self.point_err_mm, 4),
            stat(self.normal_err_deg, 3),
            stat(self.width_err_mm, 4),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_quantity_no_frame_gave_reads_none_measured() {
        let acc = StreamAccuracy {
            laser_frames: 3,
            failed: 3,
            normal_err_deg: median_max(&mut [0.031, 0.041, 0.02]),
            ..StreamAccuracy::default()
        };
        let t = acc.table();
        assert!(!t.contains("NaN"), "{t}");
        assert!(t.contains("groove centre error (px, 0 rows): none measured"), "{t}");
        assert!(t.contains("plane normal error (deg): median 0.031, max 0.041"), "{t}");
    }

    #[test]
    fn angles_and_distances_by_hand() {
        assert!((angle_deg([0.0, 0.0, 1.0], [0.0, 1.0, 1.0]) - 45.0).abs() < 1e-12);
        // A normal's sign does not matter: the plane is the same.
        assert!(angle_deg([0.0, 0.0, 1.0], [0.0, 0.0, -2.0]).abs() < 1e-6);
        assert!((distance([1.0, 2.0, 3.0], [4.0, 6.0, 3.0]) - 5.0).abs() < 1e-12);
    }
}
