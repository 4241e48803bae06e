//! The camera's standoff pose over a surface point, `spot-weld-fsvm-2020`
//! §3.1 Eq. 1: the camera `C` sits at the best distance `s` from the weld
//! nugget's centre `G`, back along the nugget frame's approach axis,
//! `C = G − s · a` with `a` the third column of the nugget's RPY rotation
//! (Eq. 4), and takes the nugget frame's orientation, so that its optical
//! axis (camera `z`) is `a` and points at `G`.
//!
//! Given a surface point and its outward normal `n` instead of a full
//! frame, `a = −n`: the camera is at `G + s · n̂` looking down `−n̂`. The
//! roll about the optical axis is free in the paper; here the camera's `x`
//! is the base `x` projected onto the image plane (the base `y` when the
//! normal is within [`PARALLEL_SIN`] of the base `x`), then turned by
//! `roll_deg` about the optical axis.
//!
//! The flange pose for it: `base_from_flange = base_from_camera ·
//! camera_from_tool · tool_from_flange`, with `tool_from_camera` the
//! hand-eye result (FORMATS.md §5) and the arm's `flange_from_tool`.
//! Numeric contract: the camera's position is Eq. 1 to rounding (tests
//! compare it with the paper's component formulas).

use features::calib::Pose;
use nalgebra::{Matrix3, Rotation3, Vector3};
use serde::{Deserialize, Serialize};

use crate::dh::Arm;
use crate::error::{MotionError, Result};

/// `|sin|` of the angle between the normal and the base `x` below which
/// the base `y` is projected for the camera's `x` instead.
pub const PARALLEL_SIN: f64 = 1.0e-6;
/// Shortest normal accepted (its length before normalising).
pub const MIN_NORMAL: f64 = 1.0e-9;

/// A standoff request: where the camera looks and from how far.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Standoff {
    /// The surface point `G` in the base frame (mm).
    pub point_mm: [f64; 3],
    /// The outward surface normal at `G` (any length above [`MIN_NORMAL`]).
    pub normal: [f64; 3],
    /// The standoff `s`, `G` to the camera's centre (mm), > 0.
    pub standoff_mm: f64,
    /// Turn of the camera about its optical axis (deg), from the default
    /// orientation described in the module doc.
    pub roll_deg: f64,
}

impl Standoff {
    /// Checks the fields: finite, a normal that is not zero, a positive
    /// standoff.
    pub fn validate(&self) -> Result<()> {
        if !self.point_mm.iter().all(|v| v.is_finite()) {
            return Err(MotionError::param("point", "has a value that is not a finite number"));
        }
        let n = Vector3::from(self.normal);
        if !n.iter().all(|v| v.is_finite()) || !(n.norm() > MIN_NORMAL) {
            return Err(MotionError::param("normal", "must be a finite, non-zero vector"));
        }
        if !(self.standoff_mm > 0.0) || !self.standoff_mm.is_finite() {
            return Err(MotionError::param(
                "standoff",
                format!("{} is not a positive distance (mm)", self.standoff_mm),
            ));
        }
        if !self.roll_deg.is_finite() {
            return Err(MotionError::param("roll", "is not a finite angle"));
        }
        Ok(())
    }

    /// `base_from_camera`: at `G + s · n̂`, optical axis `−n̂`.
    pub fn base_from_camera(&self) -> Result<Pose> {
        self.validate()?;
        let n = Vector3::from(self.normal).normalize();
        let z = -n;
        let reference = if n.cross(&Vector3::x()).norm() > PARALLEL_SIN { Vector3::x() } else { Vector3::y() };
        let x0 = (reference - z * z.dot(&reference)).normalize();
        let y0 = z.cross(&x0);
        let (s, c) = self.roll_deg.to_radians().sin_cos();
        let x = x0 * c + y0 * s;
        let y = z.cross(&x);
        let r = Matrix3::from_columns(&[x, y, z]);
        let g = Vector3::from(self.point_mm);
        Ok(Pose { rotation: Rotation3::from_matrix_unchecked(r), translation: g + n * self.standoff_mm })
    }
}

/// Eq. 1 as the paper writes it: the camera pose for a nugget frame `G`
/// (position, and RPY `[φx, θy, ψz]` in deg, `R = Rz(ψ) Ry(θ) Rx(φ)`) at
/// standoff `s` (mm): the orientation of `G`, the position `G − s · a`.
pub fn camera_over_nugget(g_mm: [f64; 3], rpy_deg: [f64; 3], s_mm: f64) -> Result<Pose> {
    if !g_mm.iter().chain(&rpy_deg).all(|v| v.is_finite()) {
        return Err(MotionError::param("nugget", "has a value that is not a finite number"));
    }
    if !(s_mm > 0.0) || !s_mm.is_finite() {
        return Err(MotionError::param("standoff", format!("{s_mm} is not a positive distance (mm)")));
    }
    let r = Rotation3::from_euler_angles(rpy_deg[0].to_radians(), rpy_deg[1].to_radians(), rpy_deg[2].to_radians());
    let a = r * Vector3::z();
    Ok(Pose { rotation: r, translation: Vector3::from(g_mm) - a * s_mm })
}

/// The flange pose that puts the camera at `base_from_camera`.
pub fn flange_for_camera(arm: &Arm, base_from_camera: &Pose, tool_from_camera: &Pose) -> Pose {
    base_from_camera.compose(&tool_from_camera.inverse()).compose(&arm.flange_from_tool.inverse())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dh::tests::paper_table;
    use crate::ik;

    type R = std::result::Result<(), Box<dyn std::error::Error>>;

    #[test]
    fn eq_1_component_by_component() -> R {
        let (g, rpy, s) = ([500.0, 40.0, -30.0], [20.0f64, -35.0f64, 70.0f64], 150.0);
        let c = camera_over_nugget(g, rpy, s)?;
        let (phi, th, psi) = (rpy[0].to_radians(), rpy[1].to_radians(), rpy[2].to_radians());
        let (cf, sf, ct, st, cp, sp) = (phi.cos(), phi.sin(), th.cos(), th.sin(), psi.cos(), psi.sin());
        // Eq. 1 as printed.
        let x = g[0] - s * cf * st * cp - s * sf * sp;
        let y = g[1] - s * cf * st * sp + s * sf * cp;
        let z = g[2] - s * cf * ct;
        assert!((c.translation - Vector3::new(x, y, z)).norm() < 1e-12, "{:?}", c.translation);
        Ok(())
    }

    #[test]
    fn the_camera_looks_down_the_normal_from_the_standoff() -> R {
        for normal in [[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.3, -0.4, 0.8], [0.0, 0.0, -2.0]] {
            let req = Standoff { point_mm: [450.0, 50.0, 20.0], normal, standoff_mm: 120.0, roll_deg: 30.0 };
            let cam = req.base_from_camera()?;
            let n = Vector3::from(normal).normalize();
            let r = cam.rotation.matrix();
            assert!((r.transpose() * r - Matrix3::identity()).abs().max() < 1e-12);
            assert!((r.determinant() - 1.0).abs() < 1e-12);
            assert!((r.column(2) + n).norm() < 1e-12, "optical axis along −n");
            // The point is on the optical axis, 120 mm ahead.
            let g_cam = cam.inverse().apply(&Vector3::from(req.point_mm));
            assert!((g_cam - Vector3::new(0.0, 0.0, 120.0)).norm() < 1e-10, "{g_cam:?}");
        }
        // The paper's form and the normal's agree up to the roll.
        let nugget = camera_over_nugget([450.0, 50.0, 20.0], [0.0, 180.0, 0.0], 120.0)?;
        let ours =
            Standoff { point_mm: [450.0, 50.0, 20.0], normal: [0.0, 0.0, 1.0], standoff_mm: 120.0, roll_deg: 0.0 }
                .base_from_camera()?;
        assert!((nugget.translation - ours.translation).norm() < 1e-12);
        assert!((nugget.rotation * Vector3::z() - ours.rotation * Vector3::z()).norm() < 1e-12);
        Ok(())
    }

    #[test]
    fn the_flange_pose_puts_the_camera_there_and_ik_reaches_it() -> R {
        let arm = Arm::new(&paper_table())?;
        let tool_from_camera =
            Pose { rotation: Rotation3::from_euler_angles(0.0, 0.0, 0.5), translation: Vector3::new(30.0, 0.0, 60.0) };
        let req =
            Standoff { point_mm: [450.0, 80.0, -150.0], normal: [0.1, 0.0, 1.0], standoff_mm: 100.0, roll_deg: 0.0 };
        let cam = req.base_from_camera()?;
        let flange = flange_for_camera(&arm, &cam, &tool_from_camera);
        let sols = ik::solve(&arm, &flange)?;
        assert!(!sols.is_empty());
        for s in &sols {
            let back = arm.base_from_camera(&s.joints, &tool_from_camera)?;
            let (mm, rad) = crate::dh::pose_distance(&back, &cam);
            assert!(mm < 1e-9 && rad < 1e-9, "{mm:e} {rad:e}");
        }
        Ok(())
    }

    #[test]
    fn bad_requests_name_the_field() {
        let ok = Standoff { point_mm: [0.0; 3], normal: [0.0, 0.0, 1.0], standoff_mm: 100.0, roll_deg: 0.0 };
        let field = |s: Standoff| match s.base_from_camera() {
            Err(MotionError::Param { field, .. }) => field,
            _ => String::new(),
        };
        assert_eq!(field(Standoff { normal: [0.0; 3], ..ok }), "normal");
        assert_eq!(field(Standoff { standoff_mm: -1.0, ..ok }), "standoff");
        assert_eq!(field(Standoff { point_mm: [f64::NAN, 0.0, 0.0], ..ok }), "point");
        assert_eq!(field(Standoff { roll_deg: f64::INFINITY, ..ok }), "roll");
        assert!(camera_over_nugget([0.0; 3], [0.0; 3], 0.0).is_err());
    }
}
