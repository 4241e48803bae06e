//! Camera calibration from checkerboard captures (FORMATS.md §5): corner
//! detection ([`corners`]), Zhang's closed form ([`zhang`], homographies by
//! normalised DLT in [`homography`]), Levenberg–Marquardt refinement of
//! intrinsics, Brown–Conrady distortion and board poses with outlier
//! rejection ([`refine`]), the error field by which a calibration is
//! judged against the truth ([`error_field`]), the light plane ([`laser`])
//! and the hand-eye transform ([`hand_eye`]).
//!
//! Contract: pixels with the origin at the centre of the top-left pixel,
//! millimetres in space, the target frame of FORMATS.md §5 (origin at the
//! first inner corner, x along the first count, y along the second, z into
//! the target). Nothing here reads files.

pub mod corners;
pub mod error_field;
pub mod hand_eye;
pub mod homography;
pub mod laser;
pub mod refine;
pub mod zhang;

use nalgebra::{Matrix3, Rotation3, Vector3};

use crate::camera::RigidTransform;
use crate::{FeatureError, Result};

pub use corners::{BoardCorners, CornerParams, detect_board};
pub use error_field::{ErrorField, error_field};
pub use refine::{CalibFlags, Calibrated, RefineParams, calibrate_camera};
pub use zhang::{ZhangSolution, zhang};

/// A planar checkerboard: inner corner counts and square side.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Checkerboard {
    /// Inner corners along the target's x, then its y (each at least 2).
    pub inner_corners: [usize; 2],
    /// Side of one square (mm, > 0).
    pub square_mm: f64,
}

impl Checkerboard {
    /// Checks the counts (at least 2 each) and the square side (finite, > 0).
    pub fn validate(&self) -> Result<()> {
        let [nx, ny] = self.inner_corners;
        if nx < 2 || ny < 2 {
            return Err(FeatureError::param(
                "inner_corners",
                format!("expected at least 2 inner corners along each side, got [{nx}, {ny}]"),
            ));
        }
        if !(self.square_mm > 0.0 && self.square_mm.is_finite()) {
            return Err(FeatureError::param(
                "square_mm",
                format!("expected a finite square side > 0 mm, got {}", self.square_mm),
            ));
        }
        Ok(())
    }

    /// Number of inner corners.
    pub fn len(&self) -> usize {
        self.inner_corners[0] * self.inner_corners[1]
    }

    /// True when the board has no corners (never after [`Checkerboard::validate`]).
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The corners in the target frame, x fastest: corner `k` is `(i, j)`
    /// with `k = j * nx + i`, at `(i * square, j * square, 0)`.
    pub fn object_points(&self) -> Vec<Vector3<f64>> {
        let [nx, ny] = self.inner_corners;
        let mut out = Vec::with_capacity(nx * ny);
        for j in 0..ny {
            for i in 0..nx {
                out.push(Vector3::new(i as f64 * self.square_mm, j as f64 * self.square_mm, 0.0));
            }
        }
        out
    }
}

/// A rigid pose `X_to = R · X_from + t` kept as a rotation matrix, the form
/// the solvers update (on the left, by a small rotation vector).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pose {
    /// The rotation.
    pub rotation: Rotation3<f64>,
    /// The translation (mm).
    pub translation: Vector3<f64>,
}

impl Pose {
    /// The identity pose.
    pub fn identity() -> Self {
        Self { rotation: Rotation3::identity(), translation: Vector3::zeros() }
    }

    /// Applies the pose to a point.
    pub fn apply(&self, p: &Vector3<f64>) -> Vector3<f64> {
        self.rotation * p + self.translation
    }

    /// The inverse pose.
    pub fn inverse(&self) -> Self {
        let r = self.rotation.inverse();
        Self { rotation: r, translation: -(r * self.translation) }
    }

    /// `self ∘ other`: first `other`, then `self`.
    pub fn compose(&self, other: &Pose) -> Self {
        Self {
            rotation: self.rotation * other.rotation,
            translation: self.rotation * other.translation + self.translation,
        }
    }

    /// The pose in the calibration file's form.
    pub fn to_rigid(&self) -> RigidTransform {
        let m = self.rotation.matrix();
        let t = self.translation;
        RigidTransform {
            rotation: [
                [m[(0, 0)], m[(0, 1)], m[(0, 2)]],
                [m[(1, 0)], m[(1, 1)], m[(1, 2)]],
                [m[(2, 0)], m[(2, 1)], m[(2, 2)]],
            ],
            translation_mm: [t.x, t.y, t.z],
        }
    }

    /// The pose of a calibration file's transform; its rotation is
    /// re-orthonormalised (nearest rotation), so small rounding is harmless.
    pub fn from_rigid(t: &RigidTransform) -> Self {
        let m: Matrix3<f64> = t.rotation();
        Self {
            rotation: nearest_rotation(&m),
            translation: Vector3::new(t.translation_mm[0], t.translation_mm[1], t.translation_mm[2]),
        }
    }
}

/// The rotation nearest a 3×3 matrix in the Frobenius norm (SVD, det +1).
pub fn nearest_rotation(m: &Matrix3<f64>) -> Rotation3<f64> {
    let svd = m.svd(true, true);
    match (svd.u, svd.v_t) {
        (Some(u), Some(vt)) => {
            let mut d = Matrix3::identity();
            if (u * vt).determinant() < 0.0 {
                d[(2, 2)] = -1.0;
            }
            Rotation3::from_matrix_unchecked(u * d * vt)
        }
        _ => Rotation3::identity(),
    }
}

/// The 2-D observations of one board view: image points in the order of
/// [`Checkerboard::object_points`].
#[derive(Debug, Clone, PartialEq)]
pub struct View {
    /// A name for reports (the capture's file name).
    pub name: String,
    /// Pixel `(u, v)` of each corner.
    pub points: Vec<[f64; 2]>,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn board_checks_its_fields_and_orders_x_fastest() {
        let b = Checkerboard { inner_corners: [3, 2], square_mm: 4.0 };
        assert!(b.validate().is_ok());
        let p = b.object_points();
        assert_eq!(p.len(), 6);
        assert_eq!(p[1], Vector3::new(4.0, 0.0, 0.0));
        assert_eq!(p[3], Vector3::new(0.0, 4.0, 0.0));
        let e = Checkerboard { inner_corners: [1, 5], square_mm: 4.0 }.validate().err().map(|e| e.to_string());
        assert!(e.is_some_and(|e| e.contains("inner_corners")));
        let e = Checkerboard { inner_corners: [4, 5], square_mm: f64::NAN }.validate().err().map(|e| e.to_string());
        assert!(e.is_some_and(|e| e.contains("square_mm")));
    }

    #[test]
    fn poses_compose_and_invert() {
        let a =
            Pose { rotation: Rotation3::from_euler_angles(0.1, -0.3, 0.7), translation: Vector3::new(1.0, 2.0, 30.0) };
        let p = Vector3::new(3.0, -1.0, 2.0);
        let q = a.inverse().apply(&a.apply(&p));
        assert!((p - q).norm() < 1e-12);
        let b = Pose::from_rigid(&a.to_rigid());
        assert!((b.apply(&p) - a.apply(&p)).norm() < 1e-12);
        let c = a.compose(&b.inverse());
        assert!(c.apply(&p).metric_distance(&p) < 1e-12);
    }
}
