//! Closed-form inverse kinematics of a 6-axis arm with a spherical wrist,
//! the arm of `spot-weld-fsvm-2020` §3.2 (Table 1) and its class: joint 1
//! vertical with a twist of ±90° to joint 2, joints 2 and 3 parallel
//! (α₂ = 0), a twist of ±90° to joint 4, and joints 4–6 meeting in one point
//! (a₄ = a₅ = d₅ = 0, α₄ = ±90°, α₅ = ±90°). Offsets `a₁, d₁, d₂ + d₃`
//! (shoulder), `a₃` (elbow) and any `d₆, a₆, α₆` after the wrist are allowed.
//!
//! Every branch is returned: shoulder front/back (the PUMA's righty/lefty:
//! joint 1 facing the wrist centre or turned half a turn) × elbow up/down ×
//! wrist flip, up to 8, each with its joints flagged against the limits and
//! its distance to the three singularities ([`Singularity`]): the wrist
//! (`|sin q₅|`, joints 4 and 6 aligned), the shoulder (the wrist centre's
//! distance from the cylinder joint 1 cannot resolve, the axis itself when
//! there is no lateral offset) and the elbow (`|sin β|` of the elbow's
//! interior angle, stretched or folded). Near a singularity the joint
//! angles lose precision along the degenerate direction but each branch
//! still reproduces the pose; exactly on the wrist singularity joint 4 is
//! set to 0 (or π for the flipped branch) and joint 6 takes the rest.
//!
//! Numeric contract: `fk(ik(T))` equals `T` within 1e-9 mm and 1e-9 rad on
//! every branch, and away from the singular neighbourhoods one branch equals
//! the joints that gave `T` within 1e-9 rad (tests). A wrist centre out of
//! reach is [`MotionError::Unreachable`].

use features::calib::Pose;
use nalgebra::{Matrix3, Vector3};
use serde::Serialize;

use crate::dh::{Arm, Link, N_JOINTS};
use crate::error::{MotionError, Result};

/// `|sin q₅|` below which a solution is reported as in the wrist
/// singularity's neighbourhood (joints 4 and 6 within 0.06° of aligned).
pub const WRIST_SINGULAR_SIN: f64 = 1.0e-3;
/// `|sin q₅|` below which joints 4 and 6 are taken as exactly aligned
/// (joint 4 is then fixed to 0 or π).
pub const WRIST_DEGENERATE_SIN: f64 = 1.0e-12;
/// Distance (mm) of the wrist centre from joint 1's singular cylinder below
/// which a solution is reported as in the shoulder singularity's
/// neighbourhood.
pub const SHOULDER_SINGULAR_MM: f64 = 1.0;
/// `|sin β|` of the elbow's interior angle below which a solution is
/// reported as in the elbow (stretched or folded arm) neighbourhood.
pub const ELBOW_SINGULAR_SIN: f64 = 1.0e-3;
/// Relative slack on the reach tests: a wrist centre this far (times the
/// arm's size) beyond the boundary is still taken as on it (rounding).
pub const REACH_SLACK: f64 = 1.0e-12;

/// Joint 1's branch.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Shoulder {
    /// Joint 1 turned towards the wrist centre ("righty").
    Front,
    /// Joint 1 turned half a turn away, the arm reaching back over itself
    /// ("lefty").
    Back,
}

/// The elbow's branch.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Elbow {
    /// The elbow above the shoulder–wrist line (in the base's z).
    Up,
    /// The elbow below it.
    Down,
}

/// The wrist's branch.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Wrist {
    /// `sin q₅ ≥ 0` (`q₅` the D-H angle of joint 5, offset included).
    NoFlip,
    /// `sin q₅ < 0`: joints 4 and 6 half a turn on, joint 5 mirrored.
    Flip,
}

/// Which of the up-to-eight solutions.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct Branch {
    /// Joint 1.
    pub shoulder: Shoulder,
    /// Joints 2–3.
    pub elbow: Elbow,
    /// Joints 4–6.
    pub wrist: Wrist,
}

/// How close a solution is to each singularity, and whether it is inside
/// the reported neighbourhood.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Singularity {
    /// `|sin q₅|`: 0 when joints 4 and 6 are aligned.
    pub wrist_sin: f64,
    /// `wrist_sin` < [`WRIST_SINGULAR_SIN`].
    pub wrist: bool,
    /// Distance (mm) of the wrist centre from joint 1's singular set (its
    /// axis, widened to a cylinder of radius |d₂ + d₃| by a lateral offset).
    pub shoulder_mm: f64,
    /// `shoulder_mm` < [`SHOULDER_SINGULAR_MM`].
    pub shoulder: bool,
    /// `|sin β|` of the elbow's interior angle: 0 when stretched or folded.
    pub elbow_sin: f64,
    /// `elbow_sin` < [`ELBOW_SINGULAR_SIN`].
    pub elbow: bool,
}

impl Singularity {
    /// Any of the three.
    pub fn any(&self) -> bool {
        self.wrist || self.shoulder || self.elbow
    }
}

/// One inverse-kinematics solution.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct IkSolution {
    /// Joint angles θ (rad), each in (−π, π], or the turn within the limits
    /// when the limits span more than one.
    pub joints: [f64; N_JOINTS],
    /// Which branch.
    pub branch: Branch,
    /// Every joint within its limits.
    pub within_limits: bool,
    /// Joints outside their limits (`true` at the index).
    pub outside_limits: [bool; N_JOINTS],
    /// Distances to the singularities.
    pub singularity: Singularity,
}

/// The structure the closed form needs, extracted once per arm.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Geometry {
    /// Lateral offset `d₂ + d₃` along joint 2's axis (mm).
    lateral: f64,
    /// `a₂` (mm).
    a2: f64,
    /// Length from joint 3 to the wrist centre (mm).
    l3: f64,
    /// Angle of that segment in frame 3's x–y plane (rad).
    phi3: f64,
    /// `sin α₁`.
    s1: f64,
}

/// Checks that an arm is in the class the closed form solves and extracts
/// its geometry; the error names the field that is not.
pub fn geometry(arm: &Arm) -> Result<Geometry> {
    let l = &arm.links;
    let quarter = |i: usize| -> Result<f64> {
        if l[i].ca == 0.0 && l[i].sa.abs() == 1.0 {
            Ok(l[i].sa)
        } else {
            Err(MotionError::param(
                format!("joint[{i}].alpha_deg"),
                "must be ±90 for the closed-form inverse kinematics (a spherical-wrist elbow arm)",
            ))
        }
    };
    let s1 = quarter(0)?;
    if !(l[1].sa == 0.0 && l[1].ca == 1.0) {
        return Err(MotionError::param(
            "joint[1].alpha_deg",
            "must be 0 (joints 2 and 3 parallel) for the closed-form inverse kinematics",
        ));
    }
    let s3 = quarter(2)?;
    quarter(3)?;
    quarter(4)?;
    for (field, v) in [("joint[3].a_mm", l[3].a), ("joint[4].a_mm", l[4].a), ("joint[4].d_mm", l[4].d)] {
        if v != 0.0 {
            return Err(MotionError::param(field, "must be 0 for a spherical wrist (joints 4–6 meeting in one point)"));
        }
    }
    let (a3, d4) = (l[2].a, l[3].d);
    // The wrist centre in frame 3 before joint 4: (a3, −sin α3 · d4) in the x–y plane.
    let (wx, wy) = (a3, -s3 * d4);
    let l3 = wx.hypot(wy);
    if !(l[1].a.abs() > 0.0) {
        return Err(MotionError::param("joint[1].a_mm", "must not be 0 (the upper arm) for the inverse kinematics"));
    }
    if !(l3 > 0.0) {
        return Err(MotionError::param(
            "joint[3].d_mm",
            "the forearm (a3, d4) must not be of zero length for the inverse kinematics",
        ));
    }
    Ok(Geometry { lateral: l[1].d + l[2].d, a2: l[1].a, l3, phi3: wy.atan2(wx), s1 })
}

/// Angle in (−π, π].
fn wrap(a: f64) -> f64 {
    let t = std::f64::consts::TAU;
    let w = a - t * (a / t).round();
    if w <= -std::f64::consts::PI { w + t } else { w }
}

/// The joint angle θ for D-H angle `q` on link `l`: in (−π, π], or moved by
/// a turn into the limits when that brings it in.
fn joint_angle(q: f64, l: &Link) -> f64 {
    let t = wrap(q - l.offset);
    if t >= l.min && t <= l.max {
        return t;
    }
    let tau = std::f64::consts::TAU;
    for k in [1.0, -1.0, 2.0, -2.0] {
        let u = t + k * tau;
        if u >= l.min && u <= l.max {
            return u;
        }
    }
    t
}

/// Every inverse-kinematics branch of `base_from_flange` (up to 8), each
/// flagged against the joint limits and with its singularity measures. A
/// wrist centre out of reach of every shoulder branch is
/// [`MotionError::Unreachable`]; an arm outside the solvable class is a
/// [`MotionError::Param`] naming its field.
pub fn solve(arm: &Arm, base_from_flange: &Pose) -> Result<Vec<IkSolution>> {
    let g = geometry(arm)?;
    let mut out = Vec::with_capacity(8);
    solve_into(arm, &g, base_from_flange, &mut out)?;
    Ok(out)
}

/// [`solve`] for a pose of the tool (`base_from_tool`, the table's
/// `flange_from_tool` removed first).
pub fn solve_tool(arm: &Arm, base_from_tool: &Pose) -> Result<Vec<IkSolution>> {
    solve(arm, &base_from_tool.compose(&arm.flange_from_tool.inverse()))
}

/// [`solve`] into a caller's buffer (cleared first), with the geometry of
/// [`geometry`] precomputed: no allocation once `out` holds 8.
pub fn solve_into(arm: &Arm, g: &Geometry, target: &Pose, out: &mut Vec<IkSolution>) -> Result<()> {
    out.clear();
    let r06 = target.rotation.matrix();
    let p06 = target.translation;
    if !(r06.iter().all(|v| v.is_finite()) && p06.iter().all(|v| v.is_finite())) {
        return Err(MotionError::input("pose", "has a value that is not a finite number"));
    }
    let l = &arm.links;
    // Remove the constant part of link 6 after Rz(q6): W = Tz(d6) Tx(a6) Rx(α6).
    let l6 = &l[5];
    let rx6 = Matrix3::new(1.0, 0.0, 0.0, 0.0, l6.ca, -l6.sa, 0.0, l6.sa, l6.ca);
    let r05 = r06 * rx6.transpose();
    let wc = p06 - r05 * Vector3::new(l6.a, 0.0, l6.d);

    let scale = 1.0 + g.a2.abs() + g.l3 + l[0].a.abs() + l[0].d.abs() + g.lateral.abs();
    let slack = REACH_SLACK * scale;
    // Shoulder: the wrist centre's component along joint 2's axis z1 is the
    // lateral offset. z1 = −sin α1 · (−sin q1, cos q1, 0), so
    // wc_y cos q1 − wc_x sin q1 = −sin α1 · lateral =: k.
    let k = -g.s1 * g.lateral;
    let r = wc.x.hypot(wc.y);
    if r + slack < k.abs() {
        return Err(MotionError::Unreachable {
            reason: format!(
                "the wrist centre is {r:.3} mm from joint 1's axis, inside the {:.3} mm lateral offset",
                k.abs()
            ),
        });
    }
    let shoulder_mm = (r * r - k * k).max(0.0).sqrt();
    let phi = wc.y.atan2(wc.x);
    let asn = (k / r.max(f64::MIN_POSITIVE)).clamp(-1.0, 1.0).asin();
    let asn = if r == 0.0 { 0.0 } else { asn };
    let mut unreached_rho = f64::NAN;
    for (shoulder, q1) in [(Shoulder::Front, phi - asn), (Shoulder::Back, phi - std::f64::consts::PI + asn)] {
        let (r1, o1) = l[0].transform(q1);
        let p1 = r1.transpose() * (wc - o1);
        // Planar two-link in frame 1: |p| from a2 and l3 at the elbow angle β.
        let rho2 = p1.x * p1.x + p1.y * p1.y;
        let c = (rho2 - g.a2 * g.a2 - g.l3 * g.l3) / (2.0 * g.a2 * g.l3);
        if c.abs() > 1.0 + REACH_SLACK * 4.0 {
            unreached_rho = rho2.sqrt();
            continue;
        }
        let beta0 = c.clamp(-1.0, 1.0).acos();
        for beta in [beta0, -beta0] {
            let q3 = beta - g.phi3;
            let q2 = p1.y.atan2(p1.x) - (g.l3 * beta.sin()).atan2(g.a2 + g.l3 * beta.cos());
            let (r2, o2) = l[1].transform(q2);
            let (r3, _) = l[2].transform(q3);
            // Elbow up or down: the elbow (frame 2's origin) against the
            // shoulder–wrist line, in the base's vertical.
            let r01 = r1;
            let elbow_pt = o1 + r01 * o2;
            let n = r01.column(2).into_owned();
            let sw = wc - o1;
            let mut perp = n.cross(&sw);
            if perp.z < 0.0 {
                perp = -perp;
            }
            let elbow = if (elbow_pt - o1).dot(&perp) >= 0.0 { Elbow::Up } else { Elbow::Down };
            let r03 = r01 * r2 * r3;
            let m = r03.transpose() * r05;
            for wrist in [Wrist::NoFlip, Wrist::Flip] {
                let sol = wrist_solution(l, m, [q1, q2, q3], wrist);
                let joints: [f64; N_JOINTS] = std::array::from_fn(|i| joint_angle(sol.q[i], &l[i]));
                let outside = arm.outside_limits(&joints);
                let wrist_sin = sol.s5.abs();
                let elbow_sin = beta.sin().abs();
                out.push(IkSolution {
                    joints,
                    branch: Branch { shoulder, elbow, wrist },
                    within_limits: !outside.iter().any(|&o| o),
                    outside_limits: outside,
                    singularity: Singularity {
                        wrist_sin,
                        wrist: wrist_sin < WRIST_SINGULAR_SIN,
                        shoulder_mm,
                        shoulder: shoulder_mm < SHOULDER_SINGULAR_MM,
                        elbow_sin,
                        elbow: elbow_sin < ELBOW_SINGULAR_SIN,
                    },
                });
            }
        }
    }
    if out.is_empty() {
        return Err(MotionError::Unreachable {
            reason: format!(
                "the wrist centre is {unreached_rho:.3} mm from joint 2, outside the arm's {:.3}–{:.3} mm",
                (g.a2.abs() - g.l3).abs(),
                g.a2.abs() + g.l3
            ),
        });
    }
    Ok(())
}

/// The wrist's D-H angles and `sin q5` of one branch.
struct WristSol {
    q: [f64; N_JOINTS],
    s5: f64,
}

/// Joints 4–6 from `M = R₀₃ᵀ R₀₅' = Rz(q4) Rx(α4) Rz(q5) Rx(α5) Rz(q6)`.
fn wrist_solution(l: &[Link; N_JOINTS], m: Matrix3<f64>, q123: [f64; 3], wrist: Wrist) -> WristSol {
    let (sa4, sa5) = (l[3].sa, l[4].sa);
    // Third column: (sa5 s5 c4, sa5 s5 s4, −sa4 sa5 c5).
    let c5 = -m[(2, 2)] * sa4 * sa5;
    let sign = if wrist == Wrist::NoFlip { 1.0 } else { -1.0 };
    let s5 = sign * m[(0, 2)].hypot(m[(1, 2)]);
    let q5 = s5.atan2(c5);
    let q4 = if s5.abs() < WRIST_DEGENERATE_SIN {
        if wrist == Wrist::NoFlip { 0.0 } else { std::f64::consts::PI }
    } else {
        let kk = sa5 * s5;
        (m[(1, 2)] * kk).atan2(m[(0, 2)] * kk)
    };
    // Joint 6 from what is left: Rz(q6) = (Rz(q4) Rx(α4) Rz(q5) Rx(α5))ᵀ M.
    let (r4, _) = l[3].transform(q4);
    let (r5, _) = l[4].transform(q5);
    let x = (r4 * r5).transpose() * m;
    let q6 = x[(1, 0)].atan2(x[(0, 0)]);
    WristSol { q: [q123[0], q123[1], q123[2], q4, q5, q6], s5 }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dh::tests::paper_table;
    use nalgebra::Rotation3;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    type R = std::result::Result<(), Box<dyn std::error::Error>>;

    fn pose_error(a: &Pose, b: &Pose) -> (f64, f64) {
        crate::dh::pose_distance(a, b)
    }

    /// The branches a pose of the paper's arm has, counted from the
    /// geometry alone: 4 per shoulder whose wrist centre is within the
    /// annulus |a2 − l3| ≤ ρ ≤ a2 + l3 around joint 2.
    fn expected_branches(target: &Pose) -> usize {
        let wc = target.translation - target.rotation * Vector3::new(0.0, 0.0, 325.5);
        let (h, l3) = (wc.x.hypot(wc.y), 121f64.hypot(310.0));
        let ok = |rho: f64| rho >= (290.0 - l3).abs() && rho <= 290.0 + l3;
        4 * usize::from(ok((h - 100.0).hypot(wc.z))) + 4 * usize::from(ok((h + 100.0).hypot(wc.z)))
    }

    fn joint_distance(a: &[f64; 6], b: &[f64; 6]) -> f64 {
        a.iter().zip(b).map(|(x, y)| wrap(x - y).abs()).fold(0.0, f64::max)
    }

    /// (max mm, max rad, joint distance of the branch nearest `q`, whether
    /// that one is singular, branches).
    type Check = (f64, f64, f64, bool, usize);

    /// Checks every branch of `q`'s pose.
    fn check(arm: &Arm, q: &[f64; 6]) -> std::result::Result<Check, Box<dyn std::error::Error>> {
        let target = arm.fk(q);
        let sols = solve(arm, &target)?;
        let (mut mm, mut rad) = (0.0f64, 0.0f64);
        let mut best = (f64::INFINITY, false);
        for s in &sols {
            let (e_mm, e_rad) = pose_error(&arm.fk(&s.joints), &target);
            mm = mm.max(e_mm);
            rad = rad.max(e_rad);
            let d = joint_distance(&s.joints, q);
            if d < best.0 {
                best = (d, s.singularity.any());
            }
            let inside = s.joints.iter().zip(&arm.links).all(|(q, l)| *q >= l.min && *q <= l.max);
            assert_eq!(s.within_limits, inside, "{s:?}");
        }
        assert_eq!(sols.len(), expected_branches(&target), "{q:?}");
        Ok((mm, rad, best.0, best.1, sols.len()))
    }

    #[test]
    fn fk_ik_round_trip_over_10000_random_poses() -> R {
        let arm = Arm::new(&paper_table())?;
        let mut rng = ChaCha8Rng::seed_from_u64(18);
        let (mut mm, mut rad, mut joint) = (0.0f64, 0.0f64, 0.0f64);
        let (mut singular, mut eight) = (0, 0);
        for _ in 0..10_000 {
            let q: [f64; 6] = std::array::from_fn(|i| rng.random_range(arm.links[i].min..=arm.links[i].max));
            let (e_mm, e_rad, e_joint, sing, n) = check(&arm, &q)?;
            eight += usize::from(n == 8);
            mm = mm.max(e_mm);
            rad = rad.max(e_rad);
            if sing {
                singular += 1;
            } else {
                joint = joint.max(e_joint);
            }
        }
        eprintln!(
            "10000 poses: round trip max {mm:.2e} mm, {rad:.2e} rad; original joints within {joint:.2e} rad \
             ({singular} in a singular neighbourhood); {eight} with all 8 branches"
        );
        assert!(mm < 1e-9, "position round trip {mm:e} mm");
        assert!(rad < 1e-9, "rotation round trip {rad:e} rad");
        assert!(joint < 1e-9, "the original joints are one of the branches, within {joint:e} rad");
        assert!(singular < 300, "{singular} singular poses of 10000 random ones");
        assert!(eight > 500, "only {eight} poses with both shoulders in reach");
        Ok(())
    }

    #[test]
    fn all_eight_branches_are_distinct_and_reproduce_the_pose() -> R {
        let arm = Arm::new(&paper_table())?;
        // The forearm folded up over the base: the wrist centre 100 mm from
        // joint 1's axis, in reach of both shoulders.
        let q = [0.4, -0.5, 1.2, 0.5, 0.8, -0.6];
        let target = arm.fk(&q);
        let sols = solve(&arm, &target)?;
        assert_eq!(expected_branches(&target), 8);
        assert_eq!(sols.len(), 8);
        for (i, a) in sols.iter().enumerate() {
            let (e_mm, e_rad) = pose_error(&arm.fk(&a.joints), &target);
            assert!(e_mm < 1e-9 && e_rad < 1e-9, "{:?}: {e_mm:e} mm {e_rad:e} rad", a.branch);
            for b in &sols[i + 1..] {
                assert_ne!(a.branch, b.branch);
                assert!(joint_distance(&a.joints, &b.joints) > 1e-3, "{:?} {:?}", a.branch, b.branch);
            }
        }
        let shoulders = sols.iter().filter(|s| s.branch.shoulder == Shoulder::Front).count();
        let ups = sols.iter().filter(|s| s.branch.elbow == Elbow::Up).count();
        let flips = sols.iter().filter(|s| s.branch.wrist == Wrist::Flip).count();
        assert_eq!((shoulders, ups, flips), (4, 4, 4));
        Ok(())
    }

    #[test]
    fn the_initial_configuration_is_the_front_elbow_up_branch_within_limits() -> R {
        let arm = Arm::new(&paper_table())?;
        let sols = solve(&arm, &arm.fk(&[0.0; 6]))?;
        let zero = sols.iter().find(|s| joint_distance(&s.joints, &[0.0; 6]) < 1e-12).ok_or("no zero branch")?;
        assert_eq!(zero.branch.shoulder, Shoulder::Front);
        assert_eq!(zero.branch.elbow, Elbow::Up, "the elbow (a2 up) is above the shoulder–wrist line");
        assert!(zero.within_limits && !zero.singularity.any(), "{zero:?}");
        // The back shoulder cannot reach 410 mm + a1 away.
        assert_eq!(sols.len(), 4);
        Ok(())
    }

    #[test]
    fn each_branch_is_flagged_against_the_limits() -> R {
        let mut t = paper_table();
        t.joint[3].min_deg = -10.0;
        t.joint[3].max_deg = 10.0;
        let arm = Arm::new(&t)?;
        let q = [0.1, 0.2, 0.3, 5f64.to_radians(), 0.6, 0.2];
        let sols = solve(&arm, &arm.fk(&q))?;
        let own = sols.iter().find(|s| joint_distance(&s.joints, &q) < 1e-9).ok_or("q is not a branch")?;
        assert!(own.within_limits, "{own:?}");
        let sibling = sols
            .iter()
            .find(|s| {
                s.branch.shoulder == own.branch.shoulder && s.branch.elbow == own.branch.elbow && s.branch != own.branch
            })
            .ok_or("no flipped sibling")?;
        // The flipped wrist turns joint 4 by half a turn: 5° − 180°, outside ±10°.
        assert!((sibling.joints[3] - (5f64 - 180.0).to_radians()).abs() < 1e-9, "{sibling:?}");
        assert!(sibling.outside_limits[3] && !sibling.within_limits, "{sibling:?}");
        assert!(sols.iter().any(|s| s.within_limits));
        Ok(())
    }

    #[test]
    fn near_the_wrist_singularity_poses_round_trip_and_are_reported() -> R {
        let arm = Arm::new(&paper_table())?;
        // θ5 = 90° puts q5 = θ5 − 90° at 0: joints 4 and 6 aligned.
        for eps in [0.0, 1e-14, 1e-10, 1e-7, 1e-5, 5e-4, 2e-3] {
            let q = [0.3, 0.1, 0.2, 0.7, std::f64::consts::FRAC_PI_2 + eps, -0.4];
            let target = arm.fk(&q);
            let sols = solve(&arm, &target)?;
            assert_eq!(sols.len(), expected_branches(&target));
            for s in &sols {
                let (e_mm, e_rad) = pose_error(&arm.fk(&s.joints), &target);
                assert!(e_mm < 1e-9 && e_rad < 1e-9, "eps {eps:e}: {e_mm:e} mm {e_rad:e} rad");
            }
            // q's own arm branch (both wrists) carries the measure |sin q5| = |sin eps|.
            let own = sols.iter().find(|s| (s.joints[0] - q[0]).abs() < 1e-9 && (s.joints[2] - q[2]).abs() < 1e-9);
            let own = own.ok_or("q's arm branch is missing")?;
            for s in
                sols.iter().filter(|s| s.branch.shoulder == own.branch.shoulder && s.branch.elbow == own.branch.elbow)
            {
                assert!((s.singularity.wrist_sin - eps.abs().sin()).abs() < 1e-9, "{s:?}");
                assert_eq!(s.singularity.wrist, eps.abs() < WRIST_SINGULAR_SIN);
            }
            if eps >= 1e-5 {
                // Joint precision along the degenerate direction is ~1e-16 / |sin q5|.
                let (.., d, _, _) = check(&arm, &q)?;
                assert!(d < 1e-9, "eps {eps:e}: joints {d:e}");
            }
        }
        Ok(())
    }

    #[test]
    fn near_the_shoulder_singularity_poses_round_trip_and_are_reported() -> R {
        let arm = Arm::new(&paper_table())?;
        // The wrist centre over joint 1's axis: a1 + a2 sin q2' + ... = 0. Find q2 with the
        // wrist centre at the axis for q3 = 0.3 by bisection on its x in frame 0 (q1 = 0).
        let wc_x = |q2: f64| {
            let q = [0.0, q2, 0.3, 0.0, 0.5, 0.0];
            let p = arm.fk(&q);
            let r = p.rotation.matrix();
            (p.translation - r * Vector3::new(0.0, 0.0, 325.5)).x
        };
        let (mut lo, mut hi) = (-2.0, 0.0);
        if wc_x(lo).signum() == wc_x(hi).signum() {
            return Err("no sign change".into());
        }
        for _ in 0..200 {
            let mid = 0.5 * (lo + hi);
            if wc_x(mid).signum() == wc_x(lo).signum() { lo = mid } else { hi = mid }
        }
        for eps in [0.0, 1e-9, 1e-6, 1e-3, 0.01] {
            let q = [0.2, lo + eps, 0.3, 0.4, 0.5, -0.3];
            let target = arm.fk(&q);
            let sols = solve(&arm, &target)?;
            assert_eq!(sols.len(), 8);
            for s in &sols {
                let (e_mm, e_rad) = pose_error(&arm.fk(&s.joints), &target);
                assert!(e_mm < 1e-9 && e_rad < 1e-9, "eps {eps:e}: {e_mm:e} mm {e_rad:e} rad");
                let expected_mm = wc_x(lo + eps).abs();
                assert!((s.singularity.shoulder_mm - expected_mm).abs() < 1e-6, "{s:?} vs {expected_mm}");
                assert_eq!(s.singularity.shoulder, expected_mm < SHOULDER_SINGULAR_MM);
            }
            if eps >= 1e-3 {
                let (.., d, sing, _) = check(&arm, &q)?;
                assert!(d < 1e-9 || sing, "eps {eps:e}: joints {d:e}");
            }
        }
        Ok(())
    }

    #[test]
    fn a_stretched_arm_is_reported_at_the_elbow_and_beyond_is_unreachable() -> R {
        let arm = Arm::new(&paper_table())?;
        let g = geometry(&arm)?;
        // β = 0: q3 = −φ3, the forearm in line with the upper arm.
        let q = [0.1, 0.2, -g.phi3, 0.3, 0.9, 0.1];
        let target = arm.fk(&q);
        let sols = solve(&arm, &target)?;
        assert!(sols.iter().filter(|s| s.branch.shoulder == Shoulder::Front).all(|s| s.singularity.elbow));
        for s in &sols {
            let (e_mm, e_rad) = pose_error(&arm.fk(&s.joints), &target);
            assert!(e_mm < 1e-6 && e_rad < 1e-9, "{e_mm:e} mm {e_rad:e} rad (acos at the boundary)");
        }
        // A pose 2 m away.
        let far = Pose { rotation: Rotation3::identity(), translation: Vector3::new(2000.0, 0.0, 0.0) };
        assert!(matches!(solve(&arm, &far), Err(MotionError::Unreachable { .. })));
        // Just beyond the stretched arm along the same direction.
        let mut beyond = target;
        let wc = beyond.translation - beyond.rotation * Vector3::new(0.0, 0.0, 325.5);
        let dir = (wc - Vector3::new(100.0 * 0.1f64.cos(), 100.0 * 0.1f64.sin(), 0.0)).normalize();
        beyond.translation += dir * 0.01;
        let front = solve(&arm, &beyond).map(|v| v.iter().filter(|s| s.branch.shoulder == Shoulder::Front).count());
        assert_eq!(front.unwrap_or(0), 0, "the front shoulder cannot reach 0.01 mm beyond the stretched arm");
        Ok(())
    }

    #[test]
    fn bad_poses_and_arms_outside_the_class_are_errors() -> R {
        let arm = Arm::new(&paper_table())?;
        let mut p = arm.fk(&[0.0; 6]);
        p.translation.x = f64::NAN;
        assert!(matches!(solve(&arm, &p), Err(MotionError::Input { .. })));
        let mut t = paper_table();
        t.joint[3].a_mm = 5.0;
        let bent = Arm::new(&t)?;
        assert!(matches!(solve(&bent, &p), Err(MotionError::Param { field, .. }) if field == "joint[3].a_mm"));
        let mut t = paper_table();
        t.joint[1].alpha_deg = 10.0;
        assert!(
            matches!(geometry(&Arm::new(&t)?), Err(MotionError::Param { field, .. }) if field == "joint[1].alpha_deg")
        );
        Ok(())
    }

    #[test]
    fn a_tool_and_a_lateral_offset_are_solved_too() -> R {
        let mut t = paper_table();
        t.joint[1].d_mm = 40.0; // a shoulder offset
        t.joint[5].a_mm = 12.0;
        t.joint[5].alpha_deg = 30.0;
        t.flange_from_tool = Some(crate::dh::RigidPose {
            rotation: [[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]],
            translation_mm: [5.0, 0.0, 150.0],
        });
        let arm = Arm::new(&t)?;
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        for _ in 0..500 {
            let q: [f64; 6] = std::array::from_fn(|i| rng.random_range(arm.links[i].min..=arm.links[i].max));
            let tool = arm.base_from_tool(&q)?;
            let sols = solve_tool(&arm, &tool)?;
            assert!(!sols.is_empty());
            let mut nearest = f64::INFINITY;
            for s in &sols {
                let (e_mm, e_rad) = pose_error(&arm.base_from_tool(&s.joints)?, &tool);
                assert!(e_mm < 1e-9 && e_rad < 1e-9, "{e_mm:e} {e_rad:e}");
                if !s.singularity.any() {
                    nearest = nearest.min(joint_distance(&s.joints, &q));
                }
            }
            assert!(nearest < 1e-9 || sols.iter().any(|s| s.singularity.any()), "{nearest:e}");
        }
        Ok(())
    }
}
