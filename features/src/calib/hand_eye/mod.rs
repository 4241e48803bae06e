//! Hand-eye calibration: `tool_from_camera` (FORMATS.md §5) from robot poses
//! (`base_from_tool`) and what the sensor saw at each of them, two ways.
//!
//! - **Target poses, AX = XB** ([`target_hand_eye`]): the board's
//!   `camera_from_target` at each robot pose (PnP with the calibrated
//!   camera). Every pair of poses gives a relative motion `A X = X B`; the
//!   closed form is Park & Martin's (1994): the rotation from the
//!   log-rotations, `log R_A = R_X log R_B`, by SVD (Kabsch), then the
//!   translation by least squares on `(R_A − I) t_X = R_X t_B − t_A`. A
//!   Levenberg–Marquardt refinement over `tool_from_camera` and the board's
//!   pose in the base then minimises the 3-D distance, in the camera frame,
//!   between the board's corners where the robot chain puts them and where
//!   PnP saw them (the rotation weighted by the board's extent, not by an
//!   arbitrary mm-per-radian factor).
//! - **A sphere of known diameter** ([`sphere_hand_eye`]), the method of Ge
//!   et al. (grinding paper, §2.2): each laser profile of the sphere is a
//!   circle in the light plane; its centre plus `±sqrt(R² − r²)` along the
//!   plane's normal is the sphere's centre in the camera frame. Moves that
//!   only translate the tool give the rotation by SVD (Kabsch of the robot's
//!   displacements against the camera-frame centre displacements), moves
//!   with rotation then give the translation (and the sphere's position in
//!   the base) by linear least squares. The side of the plane the centre
//!   lies on, which one profile cannot tell, is resolved by consistency: the
//!   in-plane circle centres alone fix the rotation of translation-only moves
//!   (a linear fit), which predicts each centre's offset along the normal up
//!   to one constant shared by all. A final Levenberg–Marquardt refinement
//!   fits every profile point's distance to the sphere surface (the
//!   geometric least squares; no sign, and no loss of precision where the
//!   plane cuts the sphere near its equator).
//!
//! Both give the residual RMS and a jackknife over poses (each pose left out
//! and the refinement rerun), which sees errors a whole pose shares.
//!
//! The refinements use a small dense Levenberg–Marquardt with central
//! difference Jacobians (9 or 12 parameters, a few thousand residuals):
//! `refine.rs`'s solver is specialised to camera parameters, and the
//! `levenberg-marquardt` crate is built on another nalgebra than the
//! workspace's (see calibration.md).
//!
//! Contract: millimetres, poses `X_to = R · X_from + t`, the laser-plane
//! frame of [`PlaneFrame`]. Nothing here reads files.

use nalgebra::{DMatrix, DVector, Matrix3, Rotation3, SymmetricEigen, Vector3};

use super::{Pose, nearest_rotation};
use crate::camera::{LaserPlane, Vec3};
use crate::stats::{MAD_TO_SIGMA, median};
use crate::{FeatureError, Result};

/// Least robot poses for any hand-eye calibration.
pub const MIN_POSES: usize = 3;
/// Least translation-only poses for the sphere method's rotation: the
/// in-plane fit that resolves the sides has 4 unknowns per coordinate.
pub const MIN_TRANSLATION_ONLY: usize = 4;
/// Two robot rotations closer than this (degrees) count as the same, so the
/// move between them as translation-only (robots repeat an orientation to a
/// few thousandths of a degree).
pub const DEFAULT_SAME_ROTATION_DEG: f64 = 0.01;
/// Least angle (degrees) between the rotation axes of the relative motions:
/// with all axes parallel the translation along them is not determined.
pub const MIN_AXIS_SEPARATION_DEG: f64 = 5.0;
/// Least rotation (degrees) of the largest relative motion.
pub const MIN_MOTION_DEG: f64 = 2.0;
/// Least spread (mm, RMS along the weakest direction) of the
/// translation-only moves: they must span three directions.
pub const MIN_MOVE_SPREAD_MM: f64 = 1.0;
/// Least spread (mm, RMS) of the translation-only moves along the light
/// plane's normal: moves all parallel to the plane cannot tell on which side
/// of it the sphere's centre is.
pub const MIN_NORMAL_SPREAD_MM: f64 = 1.0;
/// Least points on a sphere profile for its circle.
pub const MIN_PROFILE_POINTS: usize = 10;
/// Circle points farther than this many robust sigmas are rejected (one round).
pub const CIRCLE_OUTLIER_K: f64 = 4.0;
/// A profile's circle may exceed the sphere's radius by this much (mm) and
/// still count as a cut near the equator (noise); beyond, the diameter is wrong.
pub const RADIUS_TOLERANCE_MM: f64 = 0.2;
/// Default Levenberg–Marquardt iterations.
pub const DEFAULT_MAX_ITERATIONS: usize = 100;
/// Relative singular value below which a least-squares system is degenerate.
const MIN_CONDITION: f64 = 1e-7;
/// Central-difference step of the numeric Jacobians (rad or mm).
const JACOBIAN_STEP: f64 = 1e-6;

/// Parameters of both methods.
#[derive(Debug, Clone, PartialEq)]
pub struct HandEyeParams {
    /// Robot rotations within this many degrees are the same (sphere method).
    pub same_rotation_deg: f64,
    /// Levenberg–Marquardt iterations at most.
    pub max_iterations: usize,
    /// Also the jackknife over poses (one refinement per pose).
    pub jackknife: bool,
}

impl Default for HandEyeParams {
    fn default() -> Self {
        Self { same_rotation_deg: DEFAULT_SAME_ROTATION_DEG, max_iterations: DEFAULT_MAX_ITERATIONS, jackknife: true }
    }
}

impl HandEyeParams {
    /// Checks the tolerance (finite, >= 0) and the iterations (>= 1).
    pub fn validate(&self) -> Result<()> {
        if !(self.same_rotation_deg >= 0.0 && self.same_rotation_deg.is_finite()) {
            return Err(FeatureError::param(
                "same_rotation_deg",
                format!("expected a finite angle >= 0 degrees, got {}", self.same_rotation_deg),
            ));
        }
        if self.max_iterations == 0 {
            return Err(FeatureError::param("max_iterations", "expected at least 1 iteration"));
        }
        Ok(())
    }
}

/// A hand-eye result.
#[derive(Debug, Clone, PartialEq)]
pub struct HandEye {
    /// The refined `tool_from_camera`.
    pub tool_from_camera: Pose,
    /// The closed form's (Park–Martin, or the paper's SVD and least squares).
    pub closed_form: Pose,
    /// Poses used.
    pub poses: usize,
    /// RMS residual of the refinement (mm): corner displacement for
    /// targets, distance to the sphere surface for profiles.
    pub rms_mm: f64,
    /// Each pose's RMS residual (mm), in input order.
    pub pose_rms_mm: Vec<f64>,
    /// Jackknife standard deviation of the rotation (degrees), when asked
    /// and with at least [`MIN_POSES`] + 1 poses.
    pub rotation_std_deg: Option<f64>,
    /// Jackknife standard deviation of the translation (mm, norm of the vector's).
    pub translation_std_mm: Option<f64>,
    /// Refinement iterations.
    pub iterations: usize,
}

/// Angle of the rotation between two rotations (degrees).
/// (`atan2` of the skew and symmetric parts, exact near 0 where `acos` is not).
pub fn rotation_angle_deg(a: &Rotation3<f64>, b: &Rotation3<f64>) -> f64 {
    let m = (a.inverse() * b).into_inner();
    let skew = Vector3::new(m[(2, 1)] - m[(1, 2)], m[(0, 2)] - m[(2, 0)], m[(1, 0)] - m[(0, 1)]).norm();
    skew.atan2(m.trace() - 1.0).to_degrees()
}

/// `p` updated on the left by the rotation vector `w[0..3]` and shifted by `w[3..6]`.
fn perturb(p: &Pose, w: &[f64]) -> Pose {
    let g = |i: usize| w.get(i).copied().unwrap_or(0.0);
    Pose {
        rotation: Rotation3::new(Vector3::new(g(0), g(1), g(2))) * p.rotation,
        translation: p.translation + Vector3::new(g(3), g(4), g(5)),
    }
}

/// Sum of squares, infinite when a residual is not finite.
fn cost(r: &DVector<f64>) -> f64 {
    let c = r.norm_squared();
    if c.is_finite() { c } else { f64::INFINITY }
}

/// Minimises `|f(x)|²` from `x0` by Levenberg–Marquardt with a central
/// difference Jacobian; returns the minimiser and the iterations taken.
fn levenberg_marquardt(
    x0: DVector<f64>,
    f: &dyn Fn(&DVector<f64>) -> DVector<f64>,
    max_iter: usize,
) -> (DVector<f64>, usize) {
    let n = x0.len();
    let mut x = x0;
    let mut r = f(&x);
    let mut c = cost(&r);
    let mut lambda = -1.0;
    let mut iterations = 0;
    while iterations < max_iter && c.is_finite() && c > 0.0 {
        iterations += 1;
        let mut jac = DMatrix::zeros(r.len(), n);
        for j in 0..n {
            let (mut xp, mut xm) = (x.clone(), x.clone());
            xp[j] += JACOBIAN_STEP;
            xm[j] -= JACOBIAN_STEP;
            let d = (f(&xp) - f(&xm)) / (2.0 * JACOBIAN_STEP);
            if d.len() == r.len() {
                jac.set_column(j, &d);
            }
        }
        let jtj = jac.transpose() * &jac;
        let g = jac.transpose() * &r;
        if lambda < 0.0 {
            lambda = 1e-3 * jtj.diagonal().max().max(1e-12);
        }
        let mut improved = false;
        for _ in 0..30 {
            let mut a = jtj.clone();
            for k in 0..n {
                a[(k, k)] += lambda * jtj[(k, k)].max(1e-12);
            }
            let Some(step) = a.cholesky().map(|ch| ch.solve(&(-&g))) else {
                lambda *= 10.0;
                continue;
            };
            let xn = &x + &step;
            let rn = f(&xn);
            let cn = cost(&rn);
            if cn < c {
                let small = step.norm() < 1e-13 * (1.0 + x.norm()) || c - cn < 1e-16 * c;
                x = xn;
                r = rn;
                c = cn;
                lambda = (lambda / 3.0).max(1e-15);
                improved = !small;
                break;
            }
            lambda *= 4.0;
        }
        if !improved {
            break;
        }
    }
    (x, iterations)
}

/// Solves the least-squares system `a · x = b` by SVD; `None` when its
/// smallest singular value is below [`MIN_CONDITION`] of the largest.
fn least_squares(a: &DMatrix<f64>, b: &DVector<f64>) -> Option<DVector<f64>> {
    let svd = a.clone().svd(true, true);
    let s = &svd.singular_values;
    let (max, min) = (s.max(), s.min());
    if !(max > 0.0 && min > MIN_CONDITION * max) {
        return None;
    }
    svd.solve(b, 0.0).ok()
}

/// The jackknife spread `sqrt((n−1)/n · Σ |xᵢ − x̄|²)` of rotations (degrees,
/// about the full estimate) and translations (mm).
fn jackknife_spread(full: &Pose, leave_one_out: &[Pose]) -> Option<(f64, f64)> {
    let n = leave_one_out.len();
    if n < MIN_POSES {
        return None;
    }
    let k = (n as f64 - 1.0) / n as f64;
    let rot = leave_one_out.iter().map(|p| rotation_angle_deg(&full.rotation, &p.rotation).powi(2)).sum::<f64>();
    let mean = leave_one_out.iter().map(|p| p.translation).sum::<Vector3<f64>>() / n as f64;
    let tr = leave_one_out.iter().map(|p| (p.translation - mean).norm_squared()).sum::<f64>();
    Some(((k * rot).sqrt(), (k * tr).sqrt()))
}

/// Checks that the rotation vectors of relative motions are large enough
/// and not all parallel; `what` names the data in the error.
fn check_axes(axes: &[Vector3<f64>], what: &str) -> Result<()> {
    let largest = axes.iter().map(|a| a.norm()).fold(0.0, f64::max).to_degrees();
    if largest < MIN_MOTION_DEG {
        return Err(FeatureError::degenerate(
            "hand-eye transform",
            format!(
                "the {what} rotate by at most {largest:.3}°; expected rotations of at least {MIN_MOTION_DEG}° \
                 about two different axes"
            ),
        ));
    }
    let scatter: Matrix3<f64> = axes.iter().map(|a| a * a.transpose()).sum();
    let mut ev: Vec<f64> = SymmetricEigen::new(scatter).eigenvalues.iter().copied().collect();
    ev.sort_by(|a, b| b.total_cmp(a));
    let (l1, l2) = (ev.first().copied().unwrap_or(0.0), ev.get(1).copied().unwrap_or(0.0));
    let need = (0.5 * MIN_AXIS_SEPARATION_DEG.to_radians()).tan().powi(2);
    let ratio = if l1 > 0.0 { l2 / l1 } else { 0.0 };
    if ratio < need {
        let sep = 2.0 * ratio.max(0.0).sqrt().atan().to_degrees();
        return Err(FeatureError::degenerate(
            "hand-eye transform",
            format!(
                "the {what} rotate about parallel axes (spread about {sep:.2}°, expected at least \
                 {MIN_AXIS_SEPARATION_DEG}°): the translation along the axis is not determined; add poses \
                 rotated about another axis"
            ),
        ));
    }
    Ok(())
}

/// Park & Martin's closed form of `A_k X = X B_k`: the rotation from the
/// log-rotations by SVD, then the translation by least squares.
pub fn park_martin(a: &[Pose], b: &[Pose]) -> Result<Pose> {
    if a.len() != b.len() || a.is_empty() {
        return Err(FeatureError::param(
            "motions",
            format!("expected as many robot motions as sensor motions (> 0), got {} and {}", a.len(), b.len()),
        ));
    }
    let alpha: Vec<Vector3<f64>> = a.iter().map(|m| m.rotation.scaled_axis()).collect();
    check_axes(&alpha, "robot motions")?;
    let m: Matrix3<f64> =
        a.iter().zip(b).map(|(ma, mb)| ma.rotation.scaled_axis() * mb.rotation.scaled_axis().transpose()).sum();
    let rotation = nearest_rotation(&m);
    let mut lhs = DMatrix::zeros(3 * a.len(), 3);
    let mut rhs = DVector::zeros(3 * a.len());
    for (k, (ma, mb)) in a.iter().zip(b).enumerate() {
        let ra = ma.rotation.matrix() - Matrix3::identity();
        let v = rotation * mb.translation - ma.translation;
        for i in 0..3 {
            for j in 0..3 {
                lhs[(3 * k + i, j)] = ra[(i, j)];
            }
            rhs[3 * k + i] = v[i];
        }
    }
    let t = least_squares(&lhs, &rhs).ok_or_else(|| {
        FeatureError::degenerate("hand-eye translation", "the robot motions' rotations leave it undetermined")
    })?;
    Ok(Pose { rotation, translation: Vector3::new(t[0], t[1], t[2]) })
}

/// The rigid mean of poses: the rotation nearest the mean matrix, the mean translation.
fn mean_pose(poses: &[Pose]) -> Pose {
    let n = poses.len().max(1) as f64;
    let m: Matrix3<f64> = poses.iter().map(|p| *p.rotation.matrix()).sum();
    Pose {
        rotation: nearest_rotation(&(m / n)),
        translation: poses.iter().map(|p| p.translation).sum::<Vector3<f64>>() / n,
    }
}

/// Hand-eye from target poses (AX = XB, see the module doc).
/// `base_from_tool[i]` and `camera_from_target[i]` were taken together;
/// `anchors` are target-frame points (the board's corners) whose 3-D
/// displacement the refinement minimises. At least [`MIN_POSES`] poses whose
/// relative rotations are about non-parallel axes.
pub fn target_hand_eye(
    base_from_tool: &[Pose],
    camera_from_target: &[Pose],
    anchors: &[Vec3],
    params: &HandEyeParams,
) -> Result<HandEye> {
    params.validate()?;
    let n = base_from_tool.len();
    if n != camera_from_target.len() {
        return Err(FeatureError::param(
            "camera_from_target",
            format!("expected one target pose per robot pose ({n}), got {}", camera_from_target.len()),
        ));
    }
    if n < MIN_POSES {
        return Err(FeatureError::degenerate(
            "hand-eye transform",
            format!("{n} robot pose(s) with a target pose; expected at least {MIN_POSES}"),
        ));
    }
    if anchors.is_empty() {
        return Err(FeatureError::param("anchors", "expected at least one target point"));
    }
    let (mut a, mut b) = (Vec::new(), Vec::new());
    for i in 0..n {
        for j in i + 1..n {
            let (Some(ti), Some(tj), Some(ci), Some(cj)) =
                (base_from_tool.get(i), base_from_tool.get(j), camera_from_target.get(i), camera_from_target.get(j))
            else {
                continue;
            };
            a.push(tj.inverse().compose(ti));
            b.push(cj.compose(&ci.inverse()));
        }
    }
    let closed_form = park_martin(&a, &b)?;
    let solve = |keep: &dyn Fn(usize) -> bool, start: &Pose| -> (Pose, Pose, usize) {
        let idx: Vec<usize> = (0..n).filter(|&i| keep(i)).collect();
        let chain: Vec<Pose> = idx
            .iter()
            .filter_map(|&i| Some(base_from_tool.get(i)?.compose(start).compose(camera_from_target.get(i)?)))
            .collect();
        let w0 = mean_pose(&chain);
        let f = |x: &DVector<f64>| -> DVector<f64> {
            let xs = x.as_slice();
            let (xx, ww) = (perturb(start, xs.get(0..6).unwrap_or(&[])), perturb(&w0, xs.get(6..12).unwrap_or(&[])));
            let xinv = xx.inverse();
            let mut out = Vec::with_capacity(idx.len() * anchors.len() * 3);
            for &i in &idx {
                let (Some(t), Some(c)) = (base_from_tool.get(i), camera_from_target.get(i)) else { continue };
                let predicted = xinv.compose(&t.inverse()).compose(&ww);
                for p in anchors {
                    out.extend((predicted.apply(p) - c.apply(p)).iter());
                }
            }
            DVector::from_vec(out)
        };
        let (x, it) = levenberg_marquardt(DVector::zeros(12), &f, params.max_iterations);
        let xs = x.as_slice();
        (perturb(start, xs.get(0..6).unwrap_or(&[])), perturb(&w0, xs.get(6..12).unwrap_or(&[])), it)
    };
    let (tool_from_camera, base_from_target, iterations) = solve(&|_| true, &closed_form);
    let xinv = tool_from_camera.inverse();
    let mut pose_rms_mm = Vec::with_capacity(n);
    let mut total = 0.0;
    for (t, c) in base_from_tool.iter().zip(camera_from_target) {
        let predicted = xinv.compose(&t.inverse()).compose(&base_from_target);
        let ss: f64 = anchors.iter().map(|p| (predicted.apply(p) - c.apply(p)).norm_squared()).sum();
        total += ss;
        pose_rms_mm.push((ss / anchors.len() as f64).sqrt());
    }
    let rms_mm = (total / (n * anchors.len()) as f64).sqrt();
    let spread = if params.jackknife && n > MIN_POSES {
        let loo: Vec<Pose> = (0..n).map(|k| solve(&|i| i != k, &tool_from_camera).0).collect();
        jackknife_spread(&tool_from_camera, &loo)
    } else {
        None
    };
    Ok(HandEye {
        tool_from_camera,
        closed_form,
        poses: n,
        rms_mm,
        pose_rms_mm,
        rotation_std_deg: spread.map(|s| s.0),
        translation_std_mm: spread.map(|s| s.1),
        iterations,
    })
}

/// The 2-D frame of a light plane in which laser profiles are given
/// (FORMATS.md §5, sphere profiles): the origin is the foot of the camera
/// centre's perpendicular on the plane, `z` runs in the plane away from the
/// camera (the profiler's range), `x` is the camera's x axis (its y axis
/// when the plane is nearly perpendicular to x) projected on the plane, and
/// `x`, `z`, the normal form a right-handed frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlaneFrame {
    /// The origin, camera frame (mm).
    pub origin: Vec3,
    /// The profile's x axis, camera frame.
    pub x_axis: Vec3,
    /// The profile's z axis, camera frame.
    pub z_axis: Vec3,
    /// The plane's unit normal (`x × z`), camera frame.
    pub normal: Vec3,
}

impl PlaneFrame {
    /// The frame of a (validated) light plane.
    pub fn of(plane: &LaserPlane) -> Result<Self> {
        let n = plane.normal();
        let len = n.norm();
        if !(len > 1e-9 && plane.d_mm.is_finite()) {
            return Err(FeatureError::calib("laser_planes[0]", "expected a plane with a non-zero normal"));
        }
        let n = n / len;
        let d = plane.d_mm / len;
        let reference = if n.x.abs() < 0.9 { Vector3::x() } else { Vector3::y() };
        let mut x = (reference - n * n.dot(&reference)).normalize();
        if n.cross(&x).z < 0.0 {
            x = -x;
        }
        Ok(Self { origin: n * d, x_axis: x, z_axis: n.cross(&x), normal: n })
    }

    /// A profile point `(x, z)` in the camera frame.
    pub fn to_camera(&self, p: [f64; 2]) -> Vec3 {
        self.origin + self.x_axis * p[0] + self.z_axis * p[1]
    }

    /// A camera-frame point's profile coordinates `(x, z)` (its distance
    /// from the plane dropped).
    pub fn to_plane(&self, p: &Vec3) -> [f64; 2] {
        let q = p - self.origin;
        [q.dot(&self.x_axis), q.dot(&self.z_axis)]
    }
}

/// A circle fitted to a profile.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Circle {
    /// Centre `(x, z)` (mm).
    pub centre: [f64; 2],
    /// Radius (mm).
    pub radius: f64,
    /// RMS geometric residual of the kept points (mm).
    pub rms: f64,
}

fn circle_gauss_newton(points: &[[f64; 2]], start: [f64; 3]) -> [f64; 3] {
    let [mut a, mut b, mut r] = start;
    for _ in 0..50 {
        let (mut jtj, mut jtr) = (Matrix3::<f64>::zeros(), Vector3::<f64>::zeros());
        for p in points {
            let (dx, dz) = (p[0] - a, p[1] - b);
            let d = dx.hypot(dz);
            if d < 1e-12 {
                continue;
            }
            let j = Vector3::new(-dx / d, -dz / d, -1.0);
            jtj += j * j.transpose();
            jtr += j * (d - r);
        }
        let Some(step) = jtj.cholesky().map(|c| c.solve(&(-jtr))) else { break };
        a += step.x;
        b += step.y;
        r += step.z;
        if step.norm() < 1e-13 * (1.0 + r.abs()) {
            break;
        }
    }
    [a, b, r]
}

/// Fits a circle to profile points: Kåsa's algebraic fit, then geometric
/// Gauss–Newton, refitted once without points beyond [`CIRCLE_OUTLIER_K`]
/// robust sigmas. Returns the circle and which points were kept; `None`
/// with fewer than 3 points or collinear ones.
pub fn fit_circle(points: &[[f64; 2]]) -> Option<(Circle, Vec<bool>)> {
    if points.len() < 3 {
        return None;
    }
    let n = points.len() as f64;
    let (mx, mz) = (points.iter().map(|p| p[0]).sum::<f64>() / n, points.iter().map(|p| p[1]).sum::<f64>() / n);
    // Kåsa: x² + z² = 2a x + 2b z + c, centred for conditioning.
    let (mut m, mut v) = (Matrix3::<f64>::zeros(), Vector3::<f64>::zeros());
    for p in points {
        let (x, z) = (p[0] - mx, p[1] - mz);
        let row = Vector3::new(2.0 * x, 2.0 * z, 1.0);
        m += row * row.transpose();
        v += row * (x * x + z * z);
    }
    let s = m.lu().solve(&v)?;
    let r0 = (s.z + s.x * s.x + s.y * s.y).sqrt();
    if !r0.is_finite() {
        return None;
    }
    let mut c = circle_gauss_newton(points, [s.x + mx, s.y + mz, r0]);
    let residual = |c: &[f64; 3], p: &[f64; 2]| ((p[0] - c[0]).hypot(p[1] - c[1]) - c[2]).abs();
    let res: Vec<f64> = points.iter().map(|p| residual(&c, p)).collect();
    let sigma = MAD_TO_SIGMA * median(&mut res.clone()).unwrap_or(0.0);
    let mut kept: Vec<bool> = res.iter().map(|&r| sigma <= 0.0 || r <= CIRCLE_OUTLIER_K * sigma).collect();
    if kept.iter().any(|k| !k) {
        let inliers: Vec<[f64; 2]> = points.iter().zip(&kept).filter(|(_, k)| **k).map(|(p, _)| *p).collect();
        if inliers.len() >= 3 {
            c = circle_gauss_newton(&inliers, c);
        } else {
            kept = vec![true; points.len()];
        }
    }
    let (mut ss, mut count) = (0.0, 0usize);
    for (p, _) in points.iter().zip(&kept).filter(|(_, k)| **k) {
        ss += residual(&c, p).powi(2);
        count += 1;
    }
    let circle = Circle { centre: [c[0], c[1]], radius: c[2].abs(), rms: (ss / count.max(1) as f64).sqrt() };
    (circle.radius.is_finite() && circle.centre.iter().all(|x| x.is_finite())).then_some((circle, kept))
}

/// One laser profile of the sphere and the robot's pose when it was taken.
#[derive(Debug, Clone, PartialEq)]
pub struct SphereProfile {
    /// A name for errors and reports (the profile's file name).
    pub name: String,
    /// Points `(x, z)` in the [`PlaneFrame`] (mm).
    pub points: Vec<[f64; 2]>,
    /// The robot's `base_from_tool`.
    pub base_from_tool: Pose,
}

/// What the sphere method found in one profile.
#[derive(Debug, Clone, PartialEq)]
pub struct ProfileFit {
    /// The profile's name.
    pub name: String,
    /// Points kept by the circle fit.
    pub points: usize,
    /// The circle's radius (mm).
    pub circle_radius_mm: f64,
    /// The RMS of the circle fit (mm).
    pub circle_rms_mm: f64,
    /// The sphere centre's signed distance from the light plane (mm, along
    /// its normal), as resolved.
    pub offset_mm: f64,
    /// True when the pose belongs to the translation-only moves.
    pub translation_only: bool,
}

/// The sphere method's result.
#[derive(Debug, Clone, PartialEq)]
pub struct SphereHandEye {
    /// The transform and its statistics.
    pub hand_eye: HandEye,
    /// The sphere's centre in the robot base (mm).
    pub centre_base_mm: Vec3,
    /// Each profile.
    pub profiles: Vec<ProfileFit>,
}

/// The poses whose rotation is within `tol_deg` of the pose with the most
/// such neighbours.
fn translation_only_group(poses: &[Pose], tol_deg: f64) -> Vec<usize> {
    let mut best: Vec<usize> = Vec::new();
    for a in poses {
        let group: Vec<usize> = (0..poses.len())
            .filter(|&j| poses.get(j).is_some_and(|b| rotation_angle_deg(&a.rotation, &b.rotation) <= tol_deg))
            .collect();
        if group.len() > best.len() {
            best = group;
        }
    }
    best
}

fn get3(v: &DVector<f64>, at: usize) -> Vector3<f64> {
    Vector3::new(
        v.get(at).copied().unwrap_or(0.0),
        v.get(at + 1).copied().unwrap_or(0.0),
        v.get(at + 2).copied().unwrap_or(0.0),
    )
}

/// Hand-eye from laser profiles of a sphere of radius `radius_mm` (see the
/// module doc): at least [`MIN_TRANSLATION_ONLY`] profiles at one robot
/// rotation, the moves between them spanning three directions, and
/// profiles at robot rotations about two different axes.
pub fn sphere_hand_eye(
    profiles: &[SphereProfile],
    frame: &PlaneFrame,
    radius_mm: f64,
    params: &HandEyeParams,
) -> Result<SphereHandEye> {
    params.validate()?;
    if !(radius_mm > 0.0 && radius_mm.is_finite()) {
        return Err(FeatureError::param("sphere radius", format!("expected a finite radius > 0 mm, got {radius_mm}")));
    }
    let n = profiles.len();
    if n < MIN_TRANSLATION_ONLY + 2 {
        return Err(FeatureError::degenerate(
            "hand-eye transform",
            format!(
                "{n} sphere profile(s); expected at least {MIN_TRANSLATION_ONLY} translation-only moves and 2 \
                 poses rotated about different axes"
            ),
        ));
    }
    // 1. Each profile's circle, its centre in the camera frame and |offset|.
    let mut circles = Vec::with_capacity(n);
    let mut cloud: Vec<Vec<Vec3>> = Vec::with_capacity(n);
    for p in profiles {
        if p.points.len() < MIN_PROFILE_POINTS {
            return Err(FeatureError::not_found(
                "sphere profile",
                format!("{}: {} points, expected at least {MIN_PROFILE_POINTS}", p.name, p.points.len()),
            ));
        }
        let (circle, kept) = fit_circle(&p.points).ok_or_else(|| {
            FeatureError::not_found("sphere profile", format!("{}: no circle fits the points (collinear?)", p.name))
        })?;
        if circle.radius > radius_mm + RADIUS_TOLERANCE_MM {
            return Err(FeatureError::param(
                "sphere diameter",
                format!(
                    "{}: the profile is a circle of radius {:.3} mm, larger than the sphere's {:.3} mm; is the \
                     diameter right?",
                    p.name, circle.radius, radius_mm
                ),
            ));
        }
        let h = (radius_mm * radius_mm - circle.radius * circle.radius).max(0.0).sqrt();
        cloud.push(p.points.iter().zip(&kept).filter(|(_, k)| **k).map(|(q, _)| frame.to_camera(*q)).collect());
        circles.push((circle, h, kept.iter().filter(|k| **k).count()));
    }
    let robot: Vec<Pose> = profiles.iter().map(|p| p.base_from_tool).collect();
    let group = translation_only_group(&robot, params.same_rotation_deg);
    if group.len() < MIN_TRANSLATION_ONLY {
        return Err(FeatureError::degenerate(
            "hand-eye rotation",
            format!(
                "{} profile(s) share one robot rotation (within {}°); the sphere method needs at least \
                 {MIN_TRANSLATION_ONLY} translation-only moves",
                group.len(),
                params.same_rotation_deg
            ),
        ));
    }
    let r0 = robot.get(group.first().copied().unwrap_or(0)).map_or_else(Rotation3::identity, |p| p.rotation);
    // 2. Rotation of the translation-only moves from the in-plane centres:
    //    c_i = g + B t_i with the rows of B = −(e_k^T Q), Q = (R0 R_X)^T.
    let gt: Vec<(Vector3<f64>, [f64; 2], f64)> = group
        .iter()
        .filter_map(|&i| Some((robot.get(i)?.translation, circles.get(i)?.0.centre, circles.get(i)?.1)))
        .collect();
    let m = gt.len() as f64;
    let t_mean = gt.iter().map(|g| g.0).sum::<Vector3<f64>>() / m;
    let c_mean = [gt.iter().map(|g| g.1[0]).sum::<f64>() / m, gt.iter().map(|g| g.1[1]).sum::<f64>() / m];
    let scatter: Matrix3<f64> = gt.iter().map(|g| (g.0 - t_mean) * (g.0 - t_mean).transpose()).sum();
    let weakest = SymmetricEigen::new(scatter).eigenvalues.min().max(0.0);
    if (weakest / m).sqrt() < MIN_MOVE_SPREAD_MM {
        return Err(FeatureError::degenerate(
            "hand-eye rotation",
            format!(
                "the {} translation-only moves span {:.3} mm RMS along their weakest direction; expected \
                 at least {MIN_MOVE_SPREAD_MM} mm in each of three directions",
                gt.len(),
                (weakest / m).sqrt()
            ),
        ));
    }
    let inv = scatter
        .try_inverse()
        .ok_or_else(|| FeatureError::degenerate("hand-eye rotation", "translation-only moves coplanar"))?;
    let row = |k: usize| -> Vector3<f64> {
        let rhs: Vector3<f64> = gt.iter().map(|g| (g.0 - t_mean) * (g.1[k] - c_mean[k])).sum();
        -(inv * rhs)
    };
    let (u1, u2) = (row(0), row(1));
    let u = Matrix3::from_rows(&[u1.transpose(), u2.transpose(), u1.cross(&u2).transpose()]);
    let e = Matrix3::from_columns(&[frame.x_axis, frame.z_axis, frame.normal]);
    let q = e * nearest_rotation(&u).matrix();
    let u3 = frame.normal.transpose() * q;
    // 3. The sides: σ_i h_i + u3·t_i is one constant over the group.
    let along: Vec<f64> = gt.iter().map(|g| (u3 * g.0)[0]).collect();
    let along_mean = along.iter().sum::<f64>() / m;
    let along_spread = (along.iter().map(|a| (a - along_mean).powi(2)).sum::<f64>() / m).sqrt();
    if along_spread < MIN_NORMAL_SPREAD_MM {
        return Err(FeatureError::degenerate(
            "sphere centre's side of the light plane",
            format!(
                "the translation-only moves vary by {along_spread:.3} mm RMS along the plane's normal; expected \
                 at least {MIN_NORMAL_SPREAD_MM} mm (move the sensor toward and away from the sphere too)"
            ),
        ));
    }
    let candidates: Vec<f64> = gt.iter().zip(&along).flat_map(|(g, a)| [a + g.2, a - g.2]).collect();
    let fit_alpha = |alpha: f64| -> f64 {
        gt.iter().zip(&along).map(|(g, a)| ((a + g.2 - alpha).abs()).min((a - g.2 - alpha).abs())).sum::<f64>()
    };
    let alpha = candidates.iter().copied().min_by(|a, b| fit_alpha(*a).total_cmp(&fit_alpha(*b))).unwrap_or(0.0);
    let mut sign = vec![1.0f64; n];
    for (&i, (g, a)) in group.iter().zip(gt.iter().zip(&along)) {
        if let Some(s) = sign.get_mut(i) {
            *s = if (a + g.2 - alpha).abs() <= (a - g.2 - alpha).abs() { 1.0 } else { -1.0 };
        }
    }
    let centre = |i: usize, s: f64| -> Vec3 {
        circles.get(i).map_or_else(Vec3::zeros, |(c, h, _)| frame.to_camera(c.centre) + frame.normal * (s * h))
    };
    // 4. The paper's SVD: robot displacements against camera-frame centre displacements.
    let s_group: Vec<Vec3> = group.iter().map(|&i| centre(i, sign.get(i).copied().unwrap_or(1.0))).collect();
    let s_mean = s_group.iter().sum::<Vec3>() / m;
    let h_rob: Matrix3<f64> = gt.iter().zip(&s_group).map(|(g, s)| -(g.0 - t_mean) * (s - s_mean).transpose()).sum();
    let rotation = r0.inverse() * nearest_rotation(&h_rob);
    // 5. Translation and the sphere in the base: the translation-only poses
    //    in 3-D (their sides are known) and the others in the plane only
    //    (no side needed), which gives the others' sides; then all in 3-D.
    //    Rows: R_i t_X − S_b = −(R_i R_X s_i + t_i) in 3-D; in the plane
    //    e_kᵀ R_Xᵀ (R_iᵀ (S_b − t_i) − t_X) = c_ik + e_kᵀ o.
    let rx_t = rotation.inverse();
    let rows_3d = |i: usize, side: f64, p: &Pose, a: &mut Vec<[f64; 6]>, b: &mut Vec<f64>| {
        let s = centre(i, side);
        let ri = p.rotation.matrix();
        let v = -(p.rotation * (rotation * s) + p.translation);
        for r in 0..3 {
            let mut row = [0.0; 6];
            for (j, x) in row.iter_mut().enumerate() {
                *x = if j < 3 { if r == j { -1.0 } else { 0.0 } } else { ri[(r, j - 3)] };
            }
            a.push(row);
            b.push(v[r]);
        }
    };
    let to_system = |a: Vec<[f64; 6]>, b: Vec<f64>| {
        (DMatrix::from_row_iterator(a.len(), 6, a.into_iter().flatten()), DVector::from_vec(b))
    };
    let (mut a2, mut b2) = (Vec::new(), Vec::new());
    for (i, p) in robot.iter().enumerate() {
        if group.contains(&i) {
            rows_3d(i, sign.get(i).copied().unwrap_or(1.0), p, &mut a2, &mut b2);
            continue;
        }
        let Some((c, _, _)) = circles.get(i) else { continue };
        let ri_t = p.rotation.inverse();
        for (k, ek) in [frame.x_axis, frame.z_axis].iter().enumerate() {
            let row_s = (rx_t * ri_t).matrix().transpose() * ek;
            let row_t = -(rx_t.matrix().transpose() * ek);
            a2.push([row_s.x, row_s.y, row_s.z, row_t.x, row_t.y, row_t.z]);
            b2.push(c.centre.get(k).copied().unwrap_or(0.0) + ek.dot(&frame.origin) + row_s.dot(&p.translation));
        }
    }
    let (a2, b2) = to_system(a2, b2);
    let undetermined = || {
        FeatureError::degenerate(
            "hand-eye translation",
            "the profiles' robot rotations leave it undetermined: add poses rotated about two different axes",
        )
    };
    let sol = least_squares(&a2, &b2).ok_or_else(undetermined)?;
    let (sb0, tx0) = (get3(&sol, 0), get3(&sol, 3));
    for (i, p) in robot.iter().enumerate() {
        if group.contains(&i) {
            continue;
        }
        let predicted = rx_t * (p.rotation.inverse() * (sb0 - p.translation) - tx0);
        if let Some(s) = sign.get_mut(i) {
            *s = if frame.normal.dot(&(predicted - frame.origin)) >= 0.0 { 1.0 } else { -1.0 };
        }
    }
    let (mut a3, mut b3) = (Vec::new(), Vec::new());
    for (i, p) in robot.iter().enumerate() {
        rows_3d(i, sign.get(i).copied().unwrap_or(1.0), p, &mut a3, &mut b3);
    }
    let (a3, b3) = to_system(a3, b3);
    let sol = least_squares(&a3, &b3).ok_or_else(undetermined)?;
    let sb1 = get3(&sol, 0);
    let closed_form = Pose { rotation, translation: get3(&sol, 3) };
    // The motions must rotate about two axes (checked on the data, not only the matrix's rank).
    let axes: Vec<Vector3<f64>> = robot.iter().map(|p| (r0.inverse() * p.rotation).scaled_axis()).collect();
    check_axes(&axes, "profiles' robot poses")?;
    // 6. Geometric refinement: every point's distance to the sphere surface.
    let solve = |keep: &dyn Fn(usize) -> bool, x0: &Pose, sb: Vec3| -> (Pose, Vec3, usize) {
        let idx: Vec<usize> = (0..n).filter(|&i| keep(i)).collect();
        let f = |x: &DVector<f64>| -> DVector<f64> {
            let xx = perturb(x0, x.as_slice().get(0..6).unwrap_or(&[]));
            let centre_b = sb + get3(x, 6);
            let to_camera = xx.inverse();
            let mut out = Vec::new();
            for &i in &idx {
                let (Some(t), Some(pts)) = (robot.get(i), cloud.get(i)) else { continue };
                let s = to_camera.apply(&t.inverse().apply(&centre_b));
                out.extend(pts.iter().map(|p| (p - s).norm() - radius_mm));
            }
            DVector::from_vec(out)
        };
        let (x, it) = levenberg_marquardt(DVector::zeros(9), &f, params.max_iterations);
        (perturb(x0, x.as_slice().get(0..6).unwrap_or(&[])), sb + get3(&x, 6), it)
    };
    let (tool_from_camera, centre_base_mm, iterations) = solve(&|_| true, &closed_form, sb1);
    let to_camera = tool_from_camera.inverse();
    let mut pose_rms_mm = Vec::with_capacity(n);
    let (mut total, mut count) = (0.0, 0usize);
    let mut fits = Vec::with_capacity(n);
    for (i, (p, pts)) in profiles.iter().zip(&cloud).enumerate() {
        let s = to_camera.apply(&p.base_from_tool.inverse().apply(&centre_base_mm));
        let ss: f64 = pts.iter().map(|q| ((q - s).norm() - radius_mm).powi(2)).sum();
        total += ss;
        count += pts.len();
        pose_rms_mm.push((ss / pts.len().max(1) as f64).sqrt());
        let (c, _, kept) =
            circles.get(i).copied().unwrap_or((Circle { centre: [0.0; 2], radius: 0.0, rms: 0.0 }, 0.0, 0));
        fits.push(ProfileFit {
            name: p.name.clone(),
            points: kept,
            circle_radius_mm: c.radius,
            circle_rms_mm: c.rms,
            offset_mm: frame.normal.dot(&(s - frame.origin)),
            translation_only: group.contains(&i),
        });
    }
    let spread = if params.jackknife {
        let loo: Vec<Pose> = (0..n).map(|k| solve(&|i| i != k, &tool_from_camera, centre_base_mm).0).collect();
        jackknife_spread(&tool_from_camera, &loo)
    } else {
        None
    };
    Ok(SphereHandEye {
        hand_eye: HandEye {
            tool_from_camera,
            closed_form,
            poses: n,
            rms_mm: (total / count.max(1) as f64).sqrt(),
            pose_rms_mm,
            rotation_std_deg: spread.map(|s| s.0),
            translation_std_mm: spread.map(|s| s.1),
            iterations,
        },
        centre_base_mm,
        profiles: fits,
    })
}

#[cfg(test)]
mod tests;
