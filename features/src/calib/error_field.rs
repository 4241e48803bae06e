//! The error field of FORMATS.md §5, by which a calibration is judged: over
//! a 16 px grid of the whole image, the distance in pixels between where the
//! true camera sees a ray and where the calibrated camera puts the same ray,
//! after the one small rotation of the camera frame that best aligns the two
//! (a principal-point error and a frame rotation trade against each other).
//! The rotation is found by Gauss–Newton on the pixel distances.
//!
//! Also [`expected_error_field`]: the same field predicted from the
//! calibration's own covariance (first order), so a user sees where a
//! calibration can be trusted without knowing the truth.

use nalgebra::{Matrix3, Rotation3, Vector3};

use super::refine::{N_INTRINSICS, intrinsics_of, project_jacobian};
use crate::camera::Camera;
use crate::{FeatureError, Result};

/// Grid step of the error field (px).
pub const GRID_PX: usize = 16;
/// Gauss–Newton iterations of the aligning rotation.
const ALIGN_ITERATIONS: usize = 20;

/// Per-grid-point values over an image.
#[derive(Debug, Clone, PartialEq)]
pub struct ErrorField {
    /// Grid step (px).
    pub step: usize,
    /// Grid columns (`u = i · step`).
    pub cols: usize,
    /// Grid rows (`v = j · step`).
    pub rows: usize,
    /// Value at each grid point (px), row-major.
    pub values: Vec<f64>,
    /// Mean over the grid (px).
    pub mean: f64,
    /// Largest value (px).
    pub max: f64,
    /// Root mean square over the grid (px).
    pub rms: f64,
    /// The aligning rotation (calibrated frame from true frame), as a rotation vector (rad).
    pub rotation: [f64; 3],
}

fn grid(cam: &Camera) -> (usize, usize, Vec<[f64; 2]>) {
    let (w, h) = (cam.width as usize, cam.height as usize);
    let cols = w.saturating_sub(1) / GRID_PX + 1;
    let rows = h.saturating_sub(1) / GRID_PX + 1;
    let mut pts = Vec::with_capacity(cols * rows);
    for j in 0..rows {
        for i in 0..cols {
            pts.push([(i * GRID_PX) as f64, (j * GRID_PX) as f64]);
        }
    }
    (cols, rows, pts)
}

fn summarise(step: usize, cols: usize, rows: usize, values: Vec<f64>, rotation: [f64; 3]) -> ErrorField {
    let n = values.len().max(1) as f64;
    let mean = values.iter().sum::<f64>() / n;
    let rms = (values.iter().map(|e| e * e).sum::<f64>() / n).sqrt();
    let max = values.iter().copied().fold(0.0, f64::max);
    ErrorField { step, cols, rows, values, mean, max, rms, rotation }
}

/// The error field of `calibrated` against `truth` (same image size).
pub fn error_field(calibrated: &Camera, truth: &Camera) -> Result<ErrorField> {
    calibrated.validate()?;
    truth.validate()?;
    if calibrated.width != truth.width || calibrated.height != truth.height {
        return Err(FeatureError::param(
            "camera",
            format!(
                "the calibrated camera is {}x{}, the true one {}x{}",
                calibrated.width, calibrated.height, truth.width, truth.height
            ),
        ));
    }
    let (cols, rows, pts) = grid(truth);
    let rays: Vec<Vector3<f64>> =
        pts.iter().map(|p| truth.ray(p[0], p[1]).map(|r| r.normalize())).collect::<Option<Vec<_>>>().ok_or_else(
            || FeatureError::calib("camera.distortion", "the true camera's distortion cannot be inverted"),
        )?;
    let t = intrinsics_of(calibrated);
    let mut rot = Rotation3::identity();
    for _ in 0..ALIGN_ITERATIONS {
        let (mut n, mut g) = (Matrix3::<f64>::zeros(), Vector3::<f64>::zeros());
        for (ray, p) in rays.iter().zip(&pts) {
            let x = rot * ray;
            let Some((q, _, jx)) = project_jacobian(&t, &x) else { continue };
            // d(pixel)/d(ω) for a rotation applied on the left: −J [x]×.
            let sk = Matrix3::new(0.0, -x.z, x.y, x.z, 0.0, -x.x, -x.y, x.x, 0.0);
            let j = jx * (-sk);
            let r = nalgebra::Vector2::new(q[0] - p[0], q[1] - p[1]);
            n += j.transpose() * j;
            g += j.transpose() * r;
        }
        let Some(d) = n.try_inverse().map(|ni| -(ni * g)) else { break };
        rot = Rotation3::from_scaled_axis(d) * rot;
        if d.norm() < 1e-13 {
            break;
        }
    }
    let values: Vec<f64> = rays
        .iter()
        .zip(&pts)
        .map(|(ray, p)| {
            project_jacobian(&t, &(rot * ray)).map_or(f64::INFINITY, |(q, _, _)| (q[0] - p[0]).hypot(q[1] - p[1]))
        })
        .collect();
    let w = rot.scaled_axis();
    let field = summarise(GRID_PX, cols, rows, values, [w.x, w.y, w.z]);
    if ![field.mean, field.max, field.rms].iter().all(|v| v.is_finite()) {
        return Err(FeatureError::calib(
            "camera",
            "the error field is not finite (the calibration does not project every ray of the true camera into its image)",
        ));
    }
    Ok(field)
}

/// The expected error field of a calibration from the covariance of its nine
/// parameters (`fx fy cx cy k1 k2 p1 p2 k3`), to first order: at each grid
/// point, `sqrt(trace(M Σ Mᵀ))` where `M` maps a parameter error to the
/// pixel error left after the best aligning rotation, as [`error_field`]
/// measures it.
pub fn expected_error_field(camera: &Camera, covariance: &[[f64; N_INTRINSICS]; N_INTRINSICS]) -> Result<ErrorField> {
    camera.validate()?;
    let (cols, rows, pts) = grid(camera);
    let t = intrinsics_of(camera);
    let mut d_rows = Vec::with_capacity(pts.len());
    let mut e_rows = Vec::with_capacity(pts.len());
    let mut ete = Matrix3::<f64>::zeros();
    let mut etd = nalgebra::SMatrix::<f64, 3, N_INTRINSICS>::zeros();
    for p in &pts {
        let ray = camera
            .ray(p[0], p[1])
            .ok_or_else(|| FeatureError::calib("camera.distortion", "the distortion cannot be inverted"))?;
        let (_, ji, jx) = project_jacobian(&t, &ray)
            .ok_or_else(|| FeatureError::calib("camera", "a ray of the image is behind the camera"))?;
        let d = nalgebra::SMatrix::<f64, 2, N_INTRINSICS>::from_fn(|r, c| ji[r][c]);
        let sk = Matrix3::new(0.0, -ray.z, ray.y, ray.z, 0.0, -ray.x, -ray.y, ray.x, 0.0);
        let e = jx * (-sk);
        ete += e.transpose() * e;
        etd += e.transpose() * d;
        d_rows.push(d);
        e_rows.push(e);
    }
    let a = -(ete.try_inverse().ok_or_else(|| FeatureError::calib("camera", "no rotation aligns the grid"))? * etd);
    let sigma = nalgebra::SMatrix::<f64, N_INTRINSICS, N_INTRINSICS>::from_fn(|r, c| covariance[r][c]);
    let values: Vec<f64> = d_rows
        .iter()
        .zip(&e_rows)
        .map(|(d, e)| {
            let m = d + e * a;
            (m * sigma * m.transpose()).trace().max(0.0).sqrt()
        })
        .collect();
    Ok(summarise(GRID_PX, cols, rows, values, [0.0; 3]))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cam() -> Camera {
        Camera { width: 640, height: 480, fx: 700.0, fy: 700.0, cx: 319.5, cy: 239.5, distortion: vec![-0.2, 0.05] }
    }

    #[test]
    fn the_same_camera_has_no_error_and_a_focal_error_shows_at_the_border() -> Result<()> {
        let f = error_field(&cam(), &cam())?;
        assert!(f.max < 1e-9 && f.cols == 40 && f.rows == 30, "{} {} {}", f.max, f.cols, f.rows);
        // 1 % focal error: 0 at the principal point, ≈ 1 % of the radius at the border.
        let wider = Camera { fx: 707.0, fy: 707.0, ..cam() };
        let f = error_field(&wider, &cam())?;
        assert!(f.max > 2.5 && f.max < 5.0 && f.mean > 0.5, "max {} mean {}", f.max, f.mean);
        Ok(())
    }

    #[test]
    fn a_principal_point_shift_is_taken_up_by_the_rotation() -> Result<()> {
        // A shifted principal point is a rotated frame up to perspective: the
        // aligned field stays far below the 5 px shift.
        let shifted = Camera { cx: 324.5, distortion: vec![], ..cam() };
        let plain = Camera { distortion: vec![], ..cam() };
        let f = error_field(&shifted, &plain)?;
        assert!(f.mean < 1.0 && f.rotation[1].abs() > 1e-3, "max {} rotation {:?}", f.max, f.rotation);
        let e = error_field(&Camera { width: 320, ..cam() }, &cam()).err().map(|e| e.to_string());
        assert!(e.is_some_and(|e| e.contains("320x480")));
        Ok(())
    }

    #[test]
    fn the_expected_field_scales_with_the_covariance() -> Result<()> {
        let mut cov = [[0.0; N_INTRINSICS]; N_INTRINSICS];
        cov[0][0] = 1.0;
        cov[1][1] = 1.0;
        let a = expected_error_field(&cam(), &cov)?;
        cov[0][0] = 4.0;
        cov[1][1] = 4.0;
        let b = expected_error_field(&cam(), &cov)?;
        assert!((b.mean / a.mean - 2.0).abs() < 1e-9 && a.mean > 0.0);
        // Matches the measured field of a camera whose focal lengths are both
        // off by one σ (their pixel errors are orthogonal, so the trace adds up).
        let off = Camera { fx: 701.0, fy: 701.0, ..cam() };
        let m = error_field(&off, &cam())?;
        assert!((m.mean / a.mean - 1.0).abs() < 0.1, "{} vs {}", m.mean, a.mean);
        Ok(())
    }

    #[test]
    fn a_calibration_that_throws_rays_to_infinity_has_no_error_field() {
        // k1 = 1e300 is finite, so it validates, but it projects every ray off
        // the camera's corners to infinity: an error naming the cause, not a
        // field of infinities (JSON would print them as null).
        let wild = Camera { distortion: vec![1e300, 0.0, 0.0, 0.0, 0.0], ..cam() };
        let e = error_field(&wild, &cam()).err().map(|e| e.to_string());
        assert!(e.as_deref().is_some_and(|e| e.contains("not finite")), "{e:?}");
    }
}
