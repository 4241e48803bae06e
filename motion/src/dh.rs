//! The Denavit–Hartenberg model of a serial arm and its forward kinematics,
//! as `spot-weld-fsvm-2020` §3.2 sets it up (Table 1, Eq. 2–3).
//!
//! Convention: **standard (distal) D-H**, the paper's Eq. 2: the transform of
//! link `i` is `Rz(θᵢ + offsetᵢ) · Tz(dᵢ) · Tx(aᵢ) · Rx(αᵢ)`, and the arm's
//! `base_from_flange = T₁ · T₂ · … · T₆` (Eq. 3). `θᵢ` is the joint angle a
//! controller reads; `offsetᵢ` is Table 1's constant in the θ column (the
//! paper's `θ₂ − 90°` and `θ₅ − 90°`). Lengths in mm, angles in degrees in
//! the table, radians in code.
//!
//! Numeric contract: multiples of 90° in the table are exact (cos 90° is 0,
//! not 6e-17), so the structure an inverse-kinematics solver relies on is
//! exact; [`DhTable::validate`] names the bad field (`joint[2].a_mm`, the
//! index counting from 0 as in the file's `[[joint]]` array).

use features::calib::Pose;
use nalgebra::{Matrix3, Rotation3, Vector3};
use serde::{Deserialize, Serialize};

use crate::error::{MotionError, Result};

/// Joints of the arms this crate models.
pub const N_JOINTS: usize = 6;
/// Largest |length| (mm) a D-H row may hold: 100 m, far beyond any arm; it
/// catches unit slips (metres typed as micrometres).
pub const MAX_LENGTH_MM: f64 = 1.0e5;
/// Largest |angle| (deg) of a joint limit: two turns either way.
pub const MAX_LIMIT_DEG: f64 = 720.0;
/// Largest deviation of `RᵀR` from the identity (any element) for a 3×3
/// matrix to be accepted as a rotation; 1e-6 holds rotations printed with 7
/// significant digits.
pub const ORTHONORMAL_TOL: f64 = 1.0e-6;

/// The D-H convention of a table. Only the paper's (standard, distal) one is
/// modelled; a table naming another is refused rather than misread.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Convention {
    /// `Rz(θ) · Tz(d) · Tx(a) · Rx(α)` per link (`spot-weld-fsvm-2020`
    /// Eq. 2, Craig's "standard" D-H).
    #[default]
    Standard,
}

/// One row of the D-H table, with the joint's limits.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DhJoint {
    /// Link length `aᵢ` along `xᵢ` (mm).
    pub a_mm: f64,
    /// Link twist `αᵢ` about `xᵢ` (deg).
    pub alpha_deg: f64,
    /// Link offset `dᵢ` along `zᵢ₋₁` (mm).
    pub d_mm: f64,
    /// Constant added to the joint angle: the D-H angle is `θᵢ + offset`
    /// (deg); Table 1's `θ₂ − 90` is an offset of −90.
    #[serde(default)]
    pub theta_offset_deg: f64,
    /// Lower joint limit on `θᵢ` (deg).
    pub min_deg: f64,
    /// Upper joint limit on `θᵢ` (deg).
    pub max_deg: f64,
}

/// A rigid transform as the files write it: a row-major rotation and a
/// translation in mm (FORMATS.md's `robot_pose`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RigidPose {
    /// Row-major 3×3 rotation.
    pub rotation: [[f64; 3]; 3],
    /// Translation (mm).
    pub translation_mm: [f64; 3],
}

impl RigidPose {
    /// The pose, after checking that the rotation is one (finite,
    /// orthonormal within [`ORTHONORMAL_TOL`], determinant +1) and the
    /// translation is finite; `what` names the input in the error. The
    /// rotation is re-orthonormalised so that printing rounding is harmless.
    pub fn to_pose(&self, what: &str) -> Result<Pose> {
        let m = Matrix3::from_fn(|r, c| self.rotation[r][c]);
        let t = Vector3::from(self.translation_mm);
        if !m.iter().all(|v| v.is_finite()) {
            return Err(MotionError::input(what, "the rotation has a value that is not a finite number"));
        }
        if !t.iter().all(|v| v.is_finite()) {
            return Err(MotionError::input(what, "translation_mm has a value that is not a finite number"));
        }
        let off = (m.transpose() * m - Matrix3::identity()).abs().max();
        if off > ORTHONORMAL_TOL {
            return Err(MotionError::input(
                what,
                format!(
                    "the rotation is not orthonormal: RᵀR differs from the identity by {off:.3e} (most {ORTHONORMAL_TOL:e})"
                ),
            ));
        }
        if m.determinant() < 0.0 {
            return Err(MotionError::input(what, "the rotation is a reflection (determinant −1), not a rotation"));
        }
        Ok(Pose { rotation: features::calib::nearest_rotation(&m), translation: t })
    }

    /// The file form of a pose.
    pub fn from_pose(p: &Pose) -> Self {
        let m = p.rotation.matrix();
        Self {
            rotation: [
                [m[(0, 0)], m[(0, 1)], m[(0, 2)]],
                [m[(1, 0)], m[(1, 1)], m[(1, 2)]],
                [m[(2, 0)], m[(2, 1)], m[(2, 2)]],
            ],
            translation_mm: [p.translation.x, p.translation.y, p.translation.z],
        }
    }
}

/// A 6-axis arm as a D-H table (the file `robot.toml`, docs/motion.md).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DhTable {
    /// What the arm is (free text).
    #[serde(default)]
    pub name: String,
    /// The D-H convention; only `standard`.
    #[serde(default)]
    pub convention: Convention,
    /// The six rows, joint 1 (at the base) first.
    pub joint: Vec<DhJoint>,
    /// The tool (TCP) on the flange, `X_flange = R · X_tool + t`; absent is
    /// the identity (the tool frame is the flange frame).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub flange_from_tool: Option<RigidPose>,
}

impl DhTable {
    /// Checks every field: six joints, finite values, lengths within
    /// [`MAX_LENGTH_MM`], limits ordered and within ±[`MAX_LIMIT_DEG`],
    /// a rotation in `flange_from_tool` that is one. The error names the
    /// field (`joint[2].a_mm`).
    pub fn validate(&self) -> Result<()> {
        if self.joint.len() != N_JOINTS {
            return Err(MotionError::param(
                "joint",
                format!("expected {N_JOINTS} [[joint]] rows (a 6-axis arm), got {}", self.joint.len()),
            ));
        }
        for (i, j) in self.joint.iter().enumerate() {
            let name = |f: &str| format!("joint[{i}].{f}");
            for (f, v) in [("a_mm", j.a_mm), ("d_mm", j.d_mm)] {
                if !v.is_finite() || v.abs() > MAX_LENGTH_MM {
                    return Err(MotionError::param(
                        name(f),
                        format!("{v} is not a length within ±{MAX_LENGTH_MM} mm (joint {})", i + 1),
                    ));
                }
            }
            for (f, v) in [("alpha_deg", j.alpha_deg), ("theta_offset_deg", j.theta_offset_deg)] {
                if !v.is_finite() || v.abs() > 360.0 {
                    return Err(MotionError::param(
                        name(f),
                        format!("{v} is not an angle within ±360° (joint {})", i + 1),
                    ));
                }
            }
            for (f, v) in [("min_deg", j.min_deg), ("max_deg", j.max_deg)] {
                if !v.is_finite() || v.abs() > MAX_LIMIT_DEG {
                    return Err(MotionError::param(
                        name(f),
                        format!("{v} is not a joint limit within ±{MAX_LIMIT_DEG}° (joint {})", i + 1),
                    ));
                }
            }
            if !(j.min_deg < j.max_deg) {
                return Err(MotionError::param(
                    name("min_deg"),
                    format!("min_deg {} must be below max_deg {} (joint {})", j.min_deg, j.max_deg, i + 1),
                ));
            }
        }
        if let Some(t) = &self.flange_from_tool {
            t.to_pose("flange_from_tool")?;
        }
        Ok(())
    }
}

/// `(cos, sin)` of an angle in degrees, exact at multiples of 90°.
pub fn cos_sin_deg(deg: f64) -> (f64, f64) {
    let quarter = deg / 90.0;
    if quarter == quarter.round() && quarter.abs() < 1.0e6 {
        match (quarter.round() as i64).rem_euclid(4) {
            0 => (1.0, 0.0),
            1 => (0.0, 1.0),
            2 => (-1.0, 0.0),
            _ => (0.0, -1.0),
        }
    } else {
        let r = deg.to_radians();
        (r.cos(), r.sin())
    }
}

/// One link in the solver's form (radians, the twist's cosine and sine).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Link {
    /// `aᵢ` (mm).
    pub a: f64,
    /// `dᵢ` (mm).
    pub d: f64,
    /// `cos αᵢ`.
    pub ca: f64,
    /// `sin αᵢ`.
    pub sa: f64,
    /// Joint-angle offset (rad).
    pub offset: f64,
    /// Lower limit (rad).
    pub min: f64,
    /// Upper limit (rad).
    pub max: f64,
}

impl Link {
    /// The link's transform for the D-H angle `q` (offset included): the
    /// rotation and the origin of frame `i` in frame `i−1` (Eq. 2).
    #[inline]
    pub fn transform(&self, q: f64) -> (Matrix3<f64>, Vector3<f64>) {
        let (s, c) = q.sin_cos();
        self.transform_cs(c, s)
    }

    /// [`Link::transform`] from `cos q` and `sin q`.
    #[inline]
    pub fn transform_cs(&self, c: f64, s: f64) -> (Matrix3<f64>, Vector3<f64>) {
        let r = Matrix3::new(c, -s * self.ca, s * self.sa, s, c * self.ca, -c * self.sa, 0.0, self.sa, self.ca);
        (r, Vector3::new(self.a * c, self.a * s, self.d))
    }
}

/// A validated arm: the six links, the tool on the flange.
#[derive(Debug, Clone, PartialEq)]
pub struct Arm {
    /// The links, joint 1 first.
    pub links: [Link; N_JOINTS],
    /// `flange_from_tool` (identity when the table has none).
    pub flange_from_tool: Pose,
    /// The table's name.
    pub name: String,
}

impl Arm {
    /// The arm of a table, after [`DhTable::validate`].
    pub fn new(table: &DhTable) -> Result<Self> {
        table.validate()?;
        let mut links = [Link { a: 0.0, d: 0.0, ca: 1.0, sa: 0.0, offset: 0.0, min: 0.0, max: 0.0 }; N_JOINTS];
        for (l, j) in links.iter_mut().zip(&table.joint) {
            let (ca, sa) = cos_sin_deg(j.alpha_deg);
            *l = Link {
                a: j.a_mm,
                d: j.d_mm,
                ca,
                sa,
                offset: j.theta_offset_deg.to_radians(),
                min: j.min_deg.to_radians(),
                max: j.max_deg.to_radians(),
            };
        }
        let flange_from_tool = match &table.flange_from_tool {
            Some(t) => t.to_pose("flange_from_tool")?,
            None => Pose::identity(),
        };
        Ok(Self { links, flange_from_tool, name: table.name.clone() })
    }

    /// Checks that joint angles (rad) are finite; `what` names them.
    pub fn check_joints(joints: &[f64; N_JOINTS], what: &str) -> Result<()> {
        match joints.iter().position(|v| !v.is_finite()) {
            Some(i) => Err(MotionError::input(format!("{what}[{i}]"), "the joint angle is not a finite number")),
            None => Ok(()),
        }
    }

    /// `base_from_flange` for joint angles `θ` (rad), Eq. 3, without
    /// checks (the angles must be finite).
    pub fn fk(&self, joints: &[f64; N_JOINTS]) -> Pose {
        let mut r = Matrix3::identity();
        let mut p = Vector3::zeros();
        for (l, &q) in self.links.iter().zip(joints) {
            let (ri, pi) = l.transform(q + l.offset);
            p += r * pi;
            r *= ri;
        }
        Pose { rotation: Rotation3::from_matrix_unchecked(r), translation: p }
    }

    /// `base_from_flange` for joint angles `θ` (rad), Eq. 3.
    pub fn base_from_flange(&self, joints: &[f64; N_JOINTS]) -> Result<Pose> {
        Self::check_joints(joints, "joints")?;
        Ok(self.fk(joints))
    }

    /// `base_from_tool = base_from_flange · flange_from_tool`.
    pub fn base_from_tool(&self, joints: &[f64; N_JOINTS]) -> Result<Pose> {
        Ok(self.base_from_flange(joints)?.compose(&self.flange_from_tool))
    }

    /// `base_from_camera = base_from_tool · tool_from_camera` (the hand-eye
    /// result of the calibration file).
    pub fn base_from_camera(&self, joints: &[f64; N_JOINTS], tool_from_camera: &Pose) -> Result<Pose> {
        Ok(self.base_from_tool(joints)?.compose(tool_from_camera))
    }

    /// Every joint outside its limits (`true` at its index).
    pub fn outside_limits(&self, joints: &[f64; N_JOINTS]) -> [bool; N_JOINTS] {
        let mut out = [false; N_JOINTS];
        for ((o, l), &q) in out.iter_mut().zip(&self.links).zip(joints) {
            *o = !(q >= l.min && q <= l.max);
        }
        out
    }
}

/// The distance between two poses: of the translations (mm) and the angle
/// of the rotation between them (rad), `2·asin(‖Ra − Rb‖_F / 2√2)`, which
/// keeps full precision near zero (the trace's `acos` loses half the
/// digits there).
pub fn pose_distance(a: &Pose, b: &Pose) -> (f64, f64) {
    let f = (a.rotation.matrix() - b.rotation.matrix()).norm();
    ((a.translation - b.translation).norm(), 2.0 * (f / (2.0 * std::f64::consts::SQRT_2)).min(1.0).asin())
}

/// The pose of `x, y, z` (mm) and roll–pitch–yaw `rx, ry, rz` (deg) as the
/// paper's Eq. 4 composes them: `R = Rz(rz) · Ry(ry) · Rx(rx)`.
pub fn pose_from_xyz_rpy(v: [f64; 6], what: &str) -> Result<Pose> {
    if let Some(i) = v.iter().position(|x| !x.is_finite()) {
        return Err(MotionError::input(format!("{what}[{i}]"), "not a finite number"));
    }
    Ok(Pose {
        rotation: Rotation3::from_euler_angles(v[3].to_radians(), v[4].to_radians(), v[5].to_radians()),
        translation: Vector3::new(v[0], v[1], v[2]),
    })
}

/// The roll–pitch–yaw angles (deg) of a rotation, the inverse of
/// [`pose_from_xyz_rpy`]: `[x, y, z, rx, ry, rz]`.
pub fn xyz_rpy_of(p: &Pose) -> [f64; 6] {
    let (r, pi, y) = p.rotation.euler_angles();
    [p.translation.x, p.translation.y, p.translation.z, r.to_degrees(), pi.to_degrees(), y.to_degrees()]
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// `spot-weld-fsvm-2020` Table 1, with the limits of docs/robot.toml.
    pub(crate) fn paper_table() -> DhTable {
        let row = |a_mm, alpha_deg, d_mm, theta_offset_deg, lim: f64| DhJoint {
            a_mm,
            alpha_deg,
            d_mm,
            theta_offset_deg,
            min_deg: -lim,
            max_deg: lim,
        };
        DhTable {
            name: "spot-weld-fsvm-2020 Table 1".into(),
            convention: Convention::Standard,
            joint: vec![
                row(100.0, -90.0, 0.0, 0.0, 170.0),
                row(290.0, 0.0, 0.0, -90.0, 120.0),
                row(121.0, -90.0, 0.0, 0.0, 150.0),
                row(0.0, 90.0, 310.0, 0.0, 180.0),
                row(0.0, 90.0, 0.0, -90.0, 120.0),
                row(0.0, 0.0, 325.5, 0.0, 360.0),
            ],
            flange_from_tool: None,
        }
    }

    #[test]
    fn the_initial_configuration_is_table_1s_end_effector_position() -> Result<()> {
        let arm = Arm::new(&paper_table())?;
        let p = arm.base_from_flange(&[0.0; 6])?;
        // Table 1: X = a1 + d4 = 410 mm, Y = 0, Z = a2 + a3 − d6 = 85.5 mm.
        assert!((p.translation - Vector3::new(410.0, 0.0, 85.5)).norm() < 1e-12, "{:?}", p.translation);
        // The tool axis points down; x6 = −x0, y6 = y0 (hand-computed from Table 2).
        let m = p.rotation.matrix();
        let expected = Matrix3::new(-1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, -1.0);
        assert!((m - expected).abs().max() < 1e-12, "{m}");
        Ok(())
    }

    #[test]
    fn fk_is_the_product_of_table_2s_matrices() -> Result<()> {
        let arm = Arm::new(&paper_table())?;
        let q = [0.3, -0.4, 0.7, 1.1, -0.9, 2.0];
        let (c, s): (Vec<f64>, Vec<f64>) = q.iter().map(|x: &f64| (x.cos(), x.sin())).unzip();
        let (a1, a2, a3, d4, d6) = (100.0, 290.0, 121.0, 310.0, 325.5);
        #[rustfmt::skip]
        let t = [
            nalgebra::Matrix4::new(c[0], 0.0, -s[0], a1 * c[0], s[0], 0.0, c[0], a1 * s[0], 0.0, -1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0),
            nalgebra::Matrix4::new(s[1], c[1], 0.0, a2 * s[1], -c[1], s[1], 0.0, -a2 * c[1], 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0),
            nalgebra::Matrix4::new(c[2], 0.0, -s[2], a3 * c[2], s[2], 0.0, c[2], a3 * s[2], 0.0, -1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0),
            nalgebra::Matrix4::new(c[3], 0.0, s[3], 0.0, s[3], 0.0, -c[3], 0.0, 0.0, 1.0, 0.0, d4, 0.0, 0.0, 0.0, 1.0),
            nalgebra::Matrix4::new(s[4], 0.0, -c[4], 0.0, -c[4], 0.0, -s[4], 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0),
            nalgebra::Matrix4::new(c[5], -s[5], 0.0, 0.0, s[5], c[5], 0.0, 0.0, 0.0, 0.0, 1.0, d6, 0.0, 0.0, 0.0, 1.0),
        ];
        let total = t.iter().fold(nalgebra::Matrix4::identity(), |acc, m| acc * m);
        let p = arm.fk(&q);
        let r = p.rotation.matrix();
        for i in 0..3 {
            assert!((total[(i, 3)] - p.translation[i]).abs() < 1e-10);
            for j in 0..3 {
                assert!((total[(i, j)] - r[(i, j)]).abs() < 1e-13);
            }
        }
        Ok(())
    }

    proptest::proptest! {
        /// FK against the plain product of Eq. 2's 4×4 matrices, any table
        /// and joints.
        #[test]
        fn fk_is_the_product_of_eq_2(
            a in proptest::array::uniform6(-500.0f64..500.0),
            d in proptest::array::uniform6(-500.0f64..500.0),
            alpha in proptest::array::uniform6(-180.0f64..180.0),
            offset in proptest::array::uniform6(-180.0f64..180.0),
            q in proptest::array::uniform6(-6.0f64..6.0),
        ) {
            let joint = (0..6)
                .map(|i| DhJoint {
                    a_mm: a[i],
                    alpha_deg: alpha[i],
                    d_mm: d[i],
                    theta_offset_deg: offset[i],
                    min_deg: -360.0,
                    max_deg: 360.0,
                })
                .collect();
            let table = DhTable { name: String::new(), convention: Convention::Standard, joint, flange_from_tool: None };
            let arm = Arm::new(&table).map_err(|e| proptest::test_runner::TestCaseError::fail(e.to_string()))?;
            let mut total: nalgebra::Matrix4<f64> = nalgebra::Matrix4::identity();
            for i in 0..6 {
                let th = q[i] + offset[i].to_radians();
                let al = alpha[i].to_radians();
                let (ct, st, ca, sa) = (th.cos(), th.sin(), al.cos(), al.sin());
                #[rustfmt::skip]
                let t = nalgebra::Matrix4::new(
                    ct, -st * ca, st * sa, a[i] * ct,
                    st, ct * ca, -ct * sa, a[i] * st,
                    0.0, sa, ca, d[i],
                    0.0, 0.0, 0.0, 1.0,
                );
                total *= t;
            }
            let p = arm.fk(&q);
            let r = p.rotation.matrix();
            for i in 0..3 {
                proptest::prop_assert!((total[(i, 3)] - p.translation[i]).abs() < 1e-9);
                for j in 0..3 {
                    proptest::prop_assert!((total[(i, j)] - r[(i, j)]).abs() < 1e-12);
                }
            }
        }
    }

    #[test]
    fn a_bad_field_is_named() {
        let mut t = paper_table();
        t.joint[2].a_mm = f64::NAN;
        assert!(matches!(Arm::new(&t), Err(MotionError::Param { field, .. }) if field == "joint[2].a_mm"));
        let mut t = paper_table();
        t.joint[4].min_deg = 10.0;
        t.joint[4].max_deg = -10.0;
        assert!(matches!(t.validate(), Err(MotionError::Param { field, .. }) if field == "joint[4].min_deg"));
        let mut t = paper_table();
        t.joint[0].alpha_deg = 1e9;
        assert!(matches!(t.validate(), Err(MotionError::Param { field, .. }) if field == "joint[0].alpha_deg"));
        let mut t = paper_table();
        t.joint.pop();
        assert!(matches!(t.validate(), Err(MotionError::Param { field, .. }) if field == "joint"));
        let mut t = paper_table();
        t.joint[5].max_deg = 1000.0;
        assert!(matches!(t.validate(), Err(MotionError::Param { field, .. }) if field == "joint[5].max_deg"));
    }

    #[test]
    fn a_matrix_that_is_not_a_rotation_is_an_error() {
        let scaled =
            RigidPose { rotation: [[1.1, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]], translation_mm: [0.0; 3] };
        assert!(matches!(scaled.to_pose("pose"), Err(MotionError::Input { what, .. }) if what == "pose"));
        let mirror =
            RigidPose { rotation: [[-1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]], translation_mm: [0.0; 3] };
        assert!(mirror.to_pose("pose").is_err());
        let nan = RigidPose {
            rotation: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
            translation_mm: [f64::NAN, 0.0, 0.0],
        };
        assert!(nan.to_pose("pose").is_err());
        let mut t = paper_table();
        t.flange_from_tool = Some(scaled);
        assert!(matches!(t.validate(), Err(MotionError::Input { what, .. }) if what == "flange_from_tool"));
    }

    #[test]
    fn rpy_round_trips_and_follows_eq_4() -> Result<()> {
        let v = [10.0, -20.0, 30.0, 15.0, -40.0, 100.0];
        let p = pose_from_xyz_rpy(v, "pose")?;
        let back = xyz_rpy_of(&p);
        for (a, b) in v.iter().zip(&back) {
            assert!((a - b).abs() < 1e-9, "{v:?} {back:?}");
        }
        // Eq. 4's first column: (cθ cψ, cθ sψ, −sθ) with θ = ry, ψ = rz.
        let (th, ps) = (v[4].to_radians(), v[5].to_radians());
        let m = p.rotation.matrix();
        assert!((m[(0, 0)] - th.cos() * ps.cos()).abs() < 1e-12);
        assert!((m[(1, 0)] - th.cos() * ps.sin()).abs() < 1e-12);
        assert!((m[(2, 0)] + th.sin()).abs() < 1e-12);
        assert!(pose_from_xyz_rpy([0.0, f64::INFINITY, 0.0, 0.0, 0.0, 0.0], "pose").is_err());
        Ok(())
    }

    #[test]
    fn exact_quarter_turns() {
        assert_eq!(cos_sin_deg(-90.0), (0.0, -1.0));
        assert_eq!(cos_sin_deg(90.0), (0.0, 1.0));
        assert_eq!(cos_sin_deg(180.0), (-1.0, 0.0));
        assert_eq!(cos_sin_deg(0.0), (1.0, 0.0));
        let (c, s) = cos_sin_deg(30.0);
        assert!((c - 3f64.sqrt() / 2.0).abs() < 1e-15 && (s - 0.5).abs() < 1e-15);
    }
}
