//! The weld seam's pose at a station, after Ge et al., "A Efficient System
//! based on Model Segmentation for Weld Seam Grinding Robot", §4.2 (Eq. 8–13):
//! the direction vector `r` (Eq. 8, the unit tangent `df/dt` of the seam
//! curve), the proximity (approach) vector `m` (Eq. 9, the cross product of a
//! chord along the seam and a chord across it: the weld surface's normal,
//! pointing toward the sensor) and the normal vector `n = m × r` (Eq. 10; the
//! paper writes `m × a`, `a` being the direction), so `(r, n, m)` is a
//! right-handed frame: `r` along the seam, `n` across it, `m` out of the work.
//!
//! Eq. 11–13, taken as written, are the angles of `n` to the base axes:
//! `θ` between the projection of `n` on the base `x–y` plane and `x`, `γ`
//! between its projection on the `z–y` plane and `y`, `φ` between `n` and `z`
//! (degrees, in `[0, 180]`; a projection of zero length gives `θ` or `γ` = 0).
//! They describe the seam; the tool's orientation is given unambiguously by
//! [`SeamFrame::tool_rotation`] (tool `x` along `r`, `z` into the work, `-m`)
//! and, for controllers that take Euler angles, [`kuka_abc_deg`].
//!
//! Contract: inputs are base-frame vectors in mm; a direction or chord of
//! length below [`MIN_VECTOR_MM`], or chords that are parallel, is an error.

use features::calib::Pose;
use nalgebra::{Matrix3, Rotation3, Vector3};
use serde::Serialize;

use crate::{MotionError, Result};

/// Shortest usable direction or chord, mm (or a unit vector's length).
pub const MIN_VECTOR_MM: f64 = 1e-9;
/// Largest deviation of `RᵀR` from the identity, and of `det R` from 1, for
/// a matrix to be taken as a rotation.
pub const ROTATION_TOL: f64 = 1e-6;

/// The seam's frame at a station, base frame.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct SeamFrame {
    /// The station's point on the seam (mm).
    pub origin: [f64; 3],
    /// Direction vector `r` (Eq. 8), along the seam.
    pub direction: [f64; 3],
    /// Normal vector `n = m × r` (Eq. 10), across the seam.
    pub normal: [f64; 3],
    /// Proximity vector `m` (Eq. 9), the weld surface's normal toward the sensor.
    pub approach: [f64; 3],
}

/// The paper's Euler angles of `n` (Eq. 11–13), degrees.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct SeamAngles {
    /// `θ`: projection of `n` on `x–y` to the base `x` axis (Eq. 11).
    pub theta_deg: f64,
    /// `γ`: projection of `n` on `z–y` to the base `y` axis (Eq. 12).
    pub gamma_deg: f64,
    /// `φ`: `n` to the base `z` axis (Eq. 13).
    pub phi_deg: f64,
}

fn arr(v: &Vector3<f64>) -> [f64; 3] {
    [v.x, v.y, v.z]
}

/// A base-frame vector of an array.
pub fn vec3(a: [f64; 3]) -> Vector3<f64> {
    Vector3::new(a[0], a[1], a[2])
}

fn unit(v: Vector3<f64>, what: &str) -> Result<Vector3<f64>> {
    let n = v.norm();
    if !(n > MIN_VECTOR_MM && n.is_finite()) {
        return Err(MotionError::input(what, format!("length {n:e}; expected a finite, non-zero vector")));
    }
    Ok(v / n)
}

/// The angle between two vectors, degrees; 0 when either is zero.
fn angle_deg(a: &Vector3<f64>, b: &Vector3<f64>) -> f64 {
    let d = a.norm() * b.norm();
    if d <= MIN_VECTOR_MM { 0.0 } else { (a.dot(b) / d).clamp(-1.0, 1.0).acos().to_degrees() }
}

impl SeamFrame {
    /// The frame at `origin` from the seam's tangent `df/dt` (Eq. 8), a chord
    /// across the weld (toe to toe), and the side the sensor is on: `m` is
    /// `r × across` (Eq. 9 with the chord along the seam taken as `r`),
    /// flipped to point toward `toward_sensor`.
    pub fn new(
        origin: Vector3<f64>,
        tangent: Vector3<f64>,
        across: Vector3<f64>,
        toward_sensor: Vector3<f64>,
    ) -> Result<Self> {
        let r = unit(tangent, "seam direction (Eq. 8)")?;
        let mut m = unit(r.cross(&across), "seam proximity vector (Eq. 9): the chord across is along the seam")?;
        if m.dot(&toward_sensor) < 0.0 {
            m = -m;
        }
        let n = m.cross(&r);
        Ok(Self { origin: arr(&origin), direction: arr(&r), normal: arr(&n), approach: arr(&m) })
    }

    /// The frame `[r n m]` as a rotation (columns).
    pub fn rotation(&self) -> Rotation3<f64> {
        Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[
            vec3(self.direction),
            vec3(self.normal),
            vec3(self.approach),
        ]))
    }

    /// Eq. 11–13 (module doc).
    pub fn angles(&self) -> SeamAngles {
        let n = vec3(self.normal);
        SeamAngles {
            theta_deg: angle_deg(&Vector3::new(n.x, n.y, 0.0), &Vector3::x()),
            gamma_deg: angle_deg(&Vector3::new(0.0, n.y, n.z), &Vector3::y()),
            phi_deg: angle_deg(&n, &Vector3::z()),
        }
    }

    /// The grinding tool's orientation (`base_from_tool` rotation): `x` along
    /// the seam, `z` into the work (`-m`), `y = z × x` (`= n`).
    pub fn tool_rotation(&self) -> Rotation3<f64> {
        let x = vec3(self.direction);
        let z = -vec3(self.approach);
        Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[x, z.cross(&x), z]))
    }
}

/// KUKA's `A, B, C` of a rotation (degrees): `R = Rz(A) · Ry(B) · Rx(C)`.
pub fn kuka_abc_deg(r: &Rotation3<f64>) -> [f64; 3] {
    let (c, b, a) = r.euler_angles();
    [a.to_degrees(), b.to_degrees(), c.to_degrees()]
}

/// A pose from a row-major rotation and a translation, refused (naming
/// `what`) when a number is not finite or the matrix is not a rotation
/// within [`ROTATION_TOL`]; the accepted matrix is re-orthonormalised.
pub fn checked_pose(rotation: [[f64; 3]; 3], translation: [f64; 3], what: &str) -> Result<Pose> {
    if rotation.iter().flatten().chain(translation.iter()).any(|x| !x.is_finite()) {
        return Err(MotionError::input(what, "a rotation or translation entry is not a finite number"));
    }
    let r = rotation;
    let m = Matrix3::new(r[0][0], r[0][1], r[0][2], r[1][0], r[1][1], r[1][2], r[2][0], r[2][1], r[2][2]);
    let dev = (m.transpose() * m - Matrix3::identity()).abs().max();
    let det = m.determinant();
    if dev > ROTATION_TOL || (det - 1.0).abs() > ROTATION_TOL {
        return Err(MotionError::input(
            what,
            format!(
                "the rotation is not a rotation (RᵀR deviates from I by {dev:.2e}, det {det:.6}); expected an \
                 orthonormal matrix with determinant +1 within {ROTATION_TOL:e}"
            ),
        ));
    }
    Ok(Pose {
        rotation: features::calib::nearest_rotation(&m),
        translation: Vector3::new(translation[0], translation[1], translation[2]),
    })
}

/// Checks a pose built elsewhere (its rotation may have been made unchecked).
pub fn check_pose(p: &Pose, what: &str) -> Result<()> {
    check_pose_with(p, || what.to_string())
}

/// [`check_pose`] naming the pose only when it is refused (no allocation
/// on the good path, for per-profile use).
pub fn check_pose_with(p: &Pose, what: impl FnOnce() -> String) -> Result<()> {
    let m = p.rotation.matrix();
    let finite = m.iter().chain(p.translation.iter()).all(|x| x.is_finite());
    let dev = (m.transpose() * m - Matrix3::identity()).abs().max();
    if finite && dev <= ROTATION_TOL && (m.determinant() - 1.0).abs() <= ROTATION_TOL {
        return Ok(());
    }
    let rows =
        [[m[(0, 0)], m[(0, 1)], m[(0, 2)]], [m[(1, 0)], m[(1, 1)], m[(1, 2)]], [m[(2, 0)], m[(2, 1)], m[(2, 2)]]];
    checked_pose(rows, [p.translation.x, p.translation.y, p.translation.z], &what()).map(|_| ())
}

#[cfg(test)]
mod tests {
    use super::*;

    type TestResult = std::result::Result<(), Box<dyn std::error::Error>>;

    /// A seam along base x on a horizontal plate: r = x, m = z, n = m × r = y;
    /// n lies in x–y along y (θ = 90°), its z–y projection is y (γ = 0°), φ = 90°.
    #[test]
    fn a_level_seam_along_x_has_the_hand_computed_frame() -> TestResult {
        let f =
            SeamFrame::new(Vector3::zeros(), Vector3::new(2.0, 0.0, 0.0), Vector3::new(0.1, -8.0, 0.0), Vector3::z())?;
        let close = |a: [f64; 3], b: [f64; 3]| (vec3(a) - vec3(b)).norm() < 1e-12;
        assert!(close(f.direction, [1.0, 0.0, 0.0]) && close(f.approach, [0.0, 0.0, 1.0]));
        assert!(close(f.normal, [0.0, 1.0, 0.0]));
        let a = f.angles();
        assert!((a.theta_deg - 90.0).abs() < 1e-9 && a.gamma_deg.abs() < 1e-9 && (a.phi_deg - 90.0).abs() < 1e-9);
        let t = f.tool_rotation();
        assert!((t * Vector3::z() - Vector3::new(0.0, 0.0, -1.0)).norm() < 1e-12);
        assert!((t.matrix().determinant() - 1.0).abs() < 1e-12);
        // Tool x = base x, tool z = -z: a rotation of 180° about x, C = ±180°.
        let abc = kuka_abc_deg(&t);
        assert!(abc[0].abs() < 1e-9 && abc[1].abs() < 1e-9 && (abc[2].abs() - 180.0).abs() < 1e-9, "{abc:?}");
        Ok(())
    }

    /// A seam climbing at 30° in x–z: n is still across (y), m tilts back.
    #[test]
    fn a_climbing_seam_tilts_the_approach() -> TestResult {
        let (c, s) = (30f64.to_radians().cos(), 30f64.to_radians().sin());
        let f = SeamFrame::new(Vector3::zeros(), Vector3::new(c, 0.0, s), Vector3::y() * 10.0, Vector3::z())?;
        assert!((vec3(f.approach) - Vector3::new(-s, 0.0, c)).norm() < 1e-12);
        let r = Rotation3::from_euler_angles(0.3, -0.2, 1.1);
        let abc = kuka_abc_deg(&r);
        let back = Rotation3::from_euler_angles(abc[2].to_radians(), abc[1].to_radians(), abc[0].to_radians());
        assert!(back.angle_to(&r) < 1e-12);
        Ok(())
    }

    #[test]
    fn degenerate_chords_and_non_rotations_are_errors() {
        let e = SeamFrame::new(Vector3::zeros(), Vector3::x(), Vector3::x() * 3.0, Vector3::z());
        assert!(e.is_err_and(|e| e.to_string().contains("Eq. 9")));
        assert!(SeamFrame::new(Vector3::zeros(), Vector3::zeros(), Vector3::y(), Vector3::z()).is_err());
        let e = checked_pose([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.2]], [0.0; 3], "poses.csv row 3");
        assert!(
            e.is_err_and(|e| e.to_string().contains("poses.csv row 3") && e.to_string().contains("not a rotation"))
        );
        let mirror = checked_pose([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, -1.0]], [0.0; 3], "m");
        assert!(mirror.is_err_and(|e| e.to_string().contains("det -1")));
        assert!(checked_pose([[f64::NAN, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]], [0.0; 3], "n").is_err());
        assert!(checked_pose([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]], [1.0, 2.0, 3.0], "ok").is_ok());
    }
}
