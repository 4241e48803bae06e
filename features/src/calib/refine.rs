//! Levenberg–Marquardt refinement of a camera calibration (Zhang 2000 §3.2,
//! as OpenCV's `calibrateCamera`): the reprojection error of every corner is
//! minimised over the intrinsics `fx fy cx cy`, the distortion `k1 k2 p1 p2
//! k3` (any of them fixed by [`CalibFlags`], as OpenCV's `CALIB_FIX_*`) and
//! each board's pose, started from Zhang's closed form. Corners whose
//! residual exceeds [`RefineParams::outlier_k`] times the fit's σ are
//! rejected and the fit is redone, as mrcal does, and counted.
//!
//! Our own solver rather than the `levenberg-marquardt` crate: its 0.15
//! release builds on nalgebra 0.34 (the workspace has 0.35) and works on a
//! dense Jacobian through MINPACK's QR, while this problem's normal matrix
//! is assembled from 2×15 blocks per corner and solved by Cholesky, whose
//! inverse is also the covariance the uncertainty needs.
//!
//! Contract: the poses are `camera_from_target`; residuals in pixels; the
//! returned covariance is that of the nine intrinsics (zero rows for fixed
//! ones), scaled by the residual variance.

use nalgebra::{DMatrix, DVector, Matrix2x3, Matrix3, Rotation3, Vector3};

use super::homography::fit_homography;
use super::zhang::{focal_with_principal_point, k_matrix, pose_from_homography, zhang};
use super::{Checkerboard, Pose, View};
use crate::camera::Camera;
use crate::{FeatureError, Result};

/// Views needed to calibrate a camera.
pub const MIN_VIEWS: usize = 3;
/// Number of camera parameters: `fx fy cx cy k1 k2 p1 p2 k3`.
pub const N_INTRINSICS: usize = 9;
/// Relative decrease of the cost below which the iteration stops.
const COST_TOL: f64 = 1e-15;
/// Damping limits.
const LAMBDA_MIN: f64 = 1e-12;
/// Above this damping the step is taken as zero and the fit has converged.
const LAMBDA_MAX: f64 = 1e12;
/// Residuals below this (px) are never outliers, whatever σ (exact data).
const OUTLIER_FLOOR_PX: f64 = 1e-3;
/// A Zhang principal point outside this central fraction of the image (per
/// side) is not trusted as a start; the image centre is taken instead.
const PRINCIPAL_POINT_MARGIN: f64 = 0.2;

/// Parameters held fixed, as OpenCV's `calibrateCamera` flags.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct CalibFlags {
    /// `CALIB_FIX_FOCAL_LENGTH`: keep the starting `fx fy`.
    pub fix_focal_length: bool,
    /// `CALIB_FIX_PRINCIPAL_POINT`: keep `cx cy` (the image centre unless given).
    pub fix_principal_point: bool,
    /// `CALIB_FIX_K1`: keep `k1` (0 unless given).
    pub fix_k1: bool,
    /// `CALIB_FIX_K2`.
    pub fix_k2: bool,
    /// `CALIB_FIX_K3`.
    pub fix_k3: bool,
    /// `CALIB_ZERO_TANGENT_DIST`: `p1 = p2 = 0`.
    pub zero_tangent_dist: bool,
}

impl CalibFlags {
    /// Which of the nine parameters are free.
    pub fn free(&self) -> [bool; N_INTRINSICS] {
        let f = !self.fix_focal_length;
        let c = !self.fix_principal_point;
        let t = !self.zero_tangent_dist;
        [f, f, c, c, !self.fix_k1, !self.fix_k2, t, t, !self.fix_k3]
    }
}

/// Parameters of [`calibrate_camera`].
#[derive(Debug, Clone, PartialEq)]
pub struct RefineParams {
    /// Fixed parameters.
    pub flags: CalibFlags,
    /// Starting camera for fixed parameters (`None`: Zhang's start, image
    /// centre, zero distortion).
    pub initial: Option<Camera>,
    /// Iterations of each Levenberg–Marquardt run.
    pub max_iterations: usize,
    /// Corners farther than `outlier_k · σ` from their reprojection are
    /// rejected (σ: per-coordinate residual std of the fit); `f64::INFINITY`
    /// keeps every corner.
    pub outlier_k: f64,
    /// Rounds of rejection and refit.
    pub max_outlier_rounds: usize,
    /// Relative standard deviation of `fx` above which the views are
    /// declared too similar to fix the focal length.
    pub max_focal_rel_std: f64,
}

impl Default for RefineParams {
    fn default() -> Self {
        Self {
            flags: CalibFlags::default(),
            initial: None,
            max_iterations: 100,
            // |e|/σ of a 2-D Gaussian residual is Rayleigh: P(> 4) = e^-8,
            // about one good corner in 3000 is lost.
            outlier_k: 4.0,
            max_outlier_rounds: 5,
            max_focal_rel_std: 0.01,
        }
    }
}

impl RefineParams {
    /// Checks the numeric knobs.
    pub fn validate(&self) -> Result<()> {
        if self.max_iterations == 0 {
            return Err(FeatureError::param("max_iterations", "expected at least 1 iteration"));
        }
        if !(self.outlier_k > 1.0) {
            return Err(FeatureError::param("outlier_k", format!("expected k > 1 (σ units), got {}", self.outlier_k)));
        }
        if !(self.max_focal_rel_std > 0.0) {
            return Err(FeatureError::param(
                "max_focal_rel_std",
                format!("expected a relative std > 0, got {}", self.max_focal_rel_std),
            ));
        }
        Ok(())
    }
}

/// A refined calibration.
#[derive(Debug, Clone, PartialEq)]
pub struct Calibrated {
    /// The camera (`width`, `height` as given).
    pub camera: Camera,
    /// `camera_from_target` of each view, in the input's order.
    pub poses: Vec<Pose>,
    /// Residual `observed − projected` of each corner (px), per view.
    pub residuals: Vec<Vec<[f64; 2]>>,
    /// Whether each corner was kept (false: rejected as an outlier).
    pub inliers: Vec<Vec<bool>>,
    /// RMS reprojection error of each view's kept corners (px).
    pub view_rms: Vec<f64>,
    /// RMS reprojection error over all kept corners (px).
    pub rms: f64,
    /// Corners rejected as outliers.
    pub outliers: usize,
    /// Per-coordinate residual standard deviation σ (px), corrected for the
    /// parameters fitted.
    pub sigma: f64,
    /// Covariance of `fx fy cx cy k1 k2 p1 p2 k3` (zero for fixed ones).
    pub covariance: [[f64; N_INTRINSICS]; N_INTRINSICS],
    /// Levenberg–Marquardt iterations of the last run.
    pub iterations: usize,
}

/// Camera parameters as an array.
pub fn intrinsics_of(c: &Camera) -> [f64; N_INTRINSICS] {
    let k = c.coefficients();
    [c.fx, c.fy, c.cx, c.cy, k[0], k[1], k[2], k[3], k[4]]
}

/// A camera of the given size from a parameter array.
pub fn camera_of(t: &[f64; N_INTRINSICS], width: u32, height: u32) -> Camera {
    Camera { width, height, fx: t[0], fy: t[1], cx: t[2], cy: t[3], distortion: t[4..9].to_vec() }
}

/// The pixel of camera-frame point `x` under parameters `t`, its derivative
/// by the nine parameters and by `x`; `None` behind the camera.
#[allow(clippy::type_complexity)]
pub fn project_jacobian(
    t: &[f64; N_INTRINSICS],
    p: &Vector3<f64>,
) -> Option<([f64; 2], [[f64; 9]; 2], Matrix2x3<f64>)> {
    if !(p.z > 0.0) {
        return None;
    }
    let [fx, fy, cx, cy, k1, k2, p1, p2, k3] = *t;
    let iz = 1.0 / p.z;
    let (x, y) = (p.x * iz, p.y * iz);
    let r2 = x * x + y * y;
    let radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3));
    let xd = x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x);
    let yd = y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y;
    let pix = [fx * xd + cx, fy * yd + cy];
    let r4 = r2 * r2;
    let ju = [xd, 0.0, 1.0, 0.0, fx * x * r2, fx * x * r4, fx * 2.0 * x * y, fx * (r2 + 2.0 * x * x), fx * x * r4 * r2];
    let jv = [0.0, yd, 0.0, 1.0, fy * y * r2, fy * y * r4, fy * (r2 + 2.0 * y * y), fy * 2.0 * x * y, fy * y * r4 * r2];
    let dr = k1 + r2 * (2.0 * k2 + 3.0 * k3 * r2);
    let dxd_dx = radial + 2.0 * x * x * dr + 2.0 * p1 * y + 6.0 * p2 * x;
    let dxd_dy = 2.0 * x * y * dr + 2.0 * p1 * x + 2.0 * p2 * y;
    let dyd_dx = 2.0 * x * y * dr + 2.0 * p1 * x + 2.0 * p2 * y;
    let dyd_dy = radial + 2.0 * y * y * dr + 6.0 * p1 * y + 2.0 * p2 * x;
    // d(x, y)/d(X, Y, Z)
    let (dx_dz, dy_dz) = (-x * iz, -y * iz);
    let jx = Matrix2x3::new(
        fx * dxd_dx * iz,
        fx * dxd_dy * iz,
        fx * (dxd_dx * dx_dz + dxd_dy * dy_dz),
        fy * dyd_dx * iz,
        fy * dyd_dy * iz,
        fy * (dyd_dx * dx_dz + dyd_dy * dy_dz),
    );
    Some((pix, [ju, jv], jx))
}

fn skew(a: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -a.z, a.y, a.z, 0.0, -a.x, -a.y, a.x, 0.0)
}

/// The problem being refined: fixed data and which parameters move.
struct Problem<'a> {
    object: Vec<Vector3<f64>>,
    views: &'a [View],
    free: [bool; N_INTRINSICS],
    n_free: usize,
}

/// The current estimate.
#[derive(Clone)]
struct State {
    t: [f64; N_INTRINSICS],
    poses: Vec<Pose>,
}

impl Problem<'_> {
    fn n_params(&self) -> usize {
        self.n_free + 6 * self.views.len()
    }

    fn cost(&self, s: &State, inliers: &[Vec<bool>]) -> f64 {
        let mut cost = 0.0;
        for ((view, pose), keep) in self.views.iter().zip(&s.poses).zip(inliers) {
            for ((obj, obs), k) in self.object.iter().zip(&view.points).zip(keep) {
                if !*k {
                    continue;
                }
                match project_jacobian(&s.t, &pose.apply(obj)) {
                    Some((p, _, _)) => cost += (obs[0] - p[0]).powi(2) + (obs[1] - p[1]).powi(2),
                    None => return f64::INFINITY,
                }
            }
        }
        cost
    }

    /// Normal matrix `JᵀJ` and gradient `Jᵀr` (r = projected − observed).
    fn normal(&self, s: &State, inliers: &[Vec<bool>]) -> Option<(DMatrix<f64>, DVector<f64>)> {
        let np = self.n_params();
        let nf = self.n_free;
        let mut n = DMatrix::<f64>::zeros(np, np);
        let mut g = DVector::<f64>::zeros(np);
        let cols: Vec<usize> = (0..N_INTRINSICS).filter(|&i| self.free[i]).collect();
        let mut row = vec![0.0; nf + 6];
        for (v, ((view, pose), keep)) in self.views.iter().zip(&s.poses).zip(inliers).enumerate() {
            let base = nf + 6 * v;
            for ((obj, obs), k) in self.object.iter().zip(&view.points).zip(keep) {
                if !*k {
                    continue;
                }
                let rp = pose.rotation * obj;
                let (p, ji, jx) = project_jacobian(&s.t, &(rp + pose.translation))?;
                let jw = jx * (-skew(&rp));
                for c in 0..2 {
                    let r = p[c] - obs[c];
                    for (dst, &src) in row.iter_mut().zip(&cols) {
                        *dst = ji[c][src];
                    }
                    for a in 0..3 {
                        row[nf + a] = jw[(c, a)];
                        row[nf + 3 + a] = jx[(c, a)];
                    }
                    // Intrinsic columns 0..nf, then this view's six.
                    let index = |i: usize| if i < nf { i } else { base + i - nf };
                    for i in 0..nf + 6 {
                        let (ri, ii) = (row[i], index(i));
                        g[ii] += ri * r;
                        for j in 0..=i {
                            n[(ii, index(j))] += ri * row[j];
                        }
                    }
                }
            }
        }
        // Mirror the lower triangle (index() keeps intrinsics before poses, so
        // every entry written above is on or below the diagonal).
        for i in 0..np {
            for j in 0..i {
                n[(j, i)] = n[(i, j)];
            }
        }
        Some((n, g))
    }

    fn step(&self, s: &State, d: &DVector<f64>) -> State {
        let mut t = s.t;
        let mut k = 0;
        for (i, free) in self.free.iter().enumerate() {
            if *free {
                t[i] -= d[k];
                k += 1;
            }
        }
        let poses = s
            .poses
            .iter()
            .enumerate()
            .map(|(v, p)| {
                let b = self.n_free + 6 * v;
                let w = Vector3::new(-d[b], -d[b + 1], -d[b + 2]);
                let dt = Vector3::new(-d[b + 3], -d[b + 4], -d[b + 5]);
                Pose { rotation: Rotation3::from_scaled_axis(w) * p.rotation, translation: p.translation + dt }
            })
            .collect();
        State { t, poses }
    }

    /// Levenberg–Marquardt with Marquardt's diagonal scaling; returns the
    /// state, its cost, the undamped normal matrix there and the iterations.
    fn solve(&self, mut s: State, inliers: &[Vec<bool>], max_iter: usize) -> Result<(State, f64, DMatrix<f64>, usize)> {
        let mut cost = self.cost(&s, inliers);
        if !cost.is_finite() {
            return Err(FeatureError::degenerate("camera", "a corner is behind the camera at the start"));
        }
        let mut lambda = 1e-3;
        let mut iterations = 0;
        for _ in 0..max_iter {
            iterations += 1;
            let (n, g) = self.normal(&s, inliers).ok_or_else(|| {
                FeatureError::degenerate("camera", "a corner fell behind the camera during refinement")
            })?;
            let mut improved = false;
            while lambda < LAMBDA_MAX {
                let mut a = n.clone();
                for i in 0..a.nrows() {
                    a[(i, i)] += lambda * n[(i, i)].max(1e-12);
                }
                let Some(ch) = a.cholesky() else {
                    lambda *= 10.0;
                    continue;
                };
                let d = ch.solve(&g);
                let cand = self.step(&s, &d);
                let c = self.cost(&cand, inliers);
                if c < cost {
                    let rel = (cost - c) / cost.max(1e-300);
                    s = cand;
                    cost = c;
                    lambda = (lambda / 10.0).max(LAMBDA_MIN);
                    improved = rel > COST_TOL;
                    break;
                }
                lambda *= 10.0;
            }
            if !improved {
                break;
            }
        }
        let (n, _) = self
            .normal(&s, inliers)
            .ok_or_else(|| FeatureError::degenerate("camera", "a corner is behind the camera after refinement"))?;
        Ok((s, cost, n, iterations))
    }
}

/// The starting intrinsics and poses: Zhang's closed form, or, when its
/// principal point is implausible (strong distortion throws it off), the
/// image centre with the focal lengths fitted for it.
fn initial_state(
    board: &Checkerboard,
    views: &[View],
    width: u32,
    height: u32,
    params: &RefineParams,
) -> Result<State> {
    let (w, h) = (f64::from(width), f64::from(height));
    let mut t = [0.0; N_INTRINSICS];
    let z = zhang(board, views, w, h)?;
    let plausible = z.intrinsics[2] > PRINCIPAL_POINT_MARGIN * w
        && z.intrinsics[2] < (1.0 - PRINCIPAL_POINT_MARGIN) * w
        && z.intrinsics[3] > PRINCIPAL_POINT_MARGIN * h
        && z.intrinsics[3] < (1.0 - PRINCIPAL_POINT_MARGIN) * h;
    let hs = super::zhang::homographies(board, views)?;
    let mut start = z.intrinsics;
    if let Some(init) = &params.initial {
        let it = intrinsics_of(init);
        t[4..].copy_from_slice(&it[4..]);
        if params.flags.fix_principal_point {
            start[2..4].copy_from_slice(&it[2..4]);
        }
        if params.flags.fix_focal_length {
            start[..2].copy_from_slice(&it[..2]);
        }
    } else if params.flags.fix_principal_point {
        start[2] = (w - 1.0) / 2.0;
        start[3] = (h - 1.0) / 2.0;
    }
    if (!plausible || params.flags.fix_principal_point) && !params.flags.fix_focal_length {
        let (cx, cy) =
            if params.flags.fix_principal_point { (start[2], start[3]) } else { ((w - 1.0) / 2.0, (h - 1.0) / 2.0) };
        let f = focal_with_principal_point(&hs, cx, cy).ok_or_else(|| {
            FeatureError::degenerate("focal length", "no focal length fits the views (all boards parallel?)")
        })?;
        start = [f[0], f[1], cx, cy];
    }
    t[..4].copy_from_slice(&start);
    let k = k_matrix(&start);
    let poses = hs
        .iter()
        .zip(views)
        .map(|(hm, v)| {
            pose_from_homography(&k, hm).ok_or_else(|| {
                FeatureError::degenerate("pose", format!("view `{}`: no pose from its homography", v.name))
            })
        })
        .collect::<Result<Vec<_>>>()?;
    Ok(State { t, poses })
}

/// Calibrates a camera of `width × height` from board views (each with every
/// corner, in [`Checkerboard::object_points`] order).
pub fn calibrate_camera(
    board: &Checkerboard,
    views: &[View],
    width: u32,
    height: u32,
    params: &RefineParams,
) -> Result<Calibrated> {
    board.validate()?;
    params.validate()?;
    if views.len() < MIN_VIEWS {
        return Err(FeatureError::param(
            "views",
            format!("expected at least {MIN_VIEWS} usable frames to calibrate a camera, got {}", views.len()),
        ));
    }
    let free = params.flags.free();
    let problem = Problem { object: board.object_points(), views, free, n_free: free.iter().filter(|f| **f).count() };
    let mut inliers: Vec<Vec<bool>> = views.iter().map(|v| vec![true; v.points.len()]).collect();
    let mut state = initial_state(board, views, width, height, params)?;
    let mut outliers = 0;
    let mut round = 0;
    let (state, cost, normal, iterations) = loop {
        let (s, cost, n, it) = problem.solve(state, &inliers, params.max_iterations)?;
        let kept: usize = inliers.iter().map(|v| v.iter().filter(|k| **k).count()).sum();
        let dof = (2 * kept).saturating_sub(problem.n_params()).max(1);
        let sigma = (cost / dof as f64).sqrt();
        let mut rejected = 0;
        if round < params.max_outlier_rounds && params.outlier_k.is_finite() {
            for ((view, pose), keep) in views.iter().zip(&s.poses).zip(inliers.iter_mut()) {
                for ((obj, obs), k) in problem.object.iter().zip(&view.points).zip(keep.iter_mut()) {
                    if !*k {
                        continue;
                    }
                    if let Some((p, _, _)) = project_jacobian(&s.t, &pose.apply(obj)) {
                        let e = (obs[0] - p[0]).hypot(obs[1] - p[1]);
                        if e > (params.outlier_k * sigma).max(OUTLIER_FLOOR_PX) {
                            *k = false;
                            rejected += 1;
                        }
                    }
                }
            }
        }
        round += 1;
        if rejected == 0 {
            break (s, cost, n, it);
        }
        outliers += rejected;
        // A view left with too few corners to fix its pose is an error, not a silent drop.
        for (view, keep) in views.iter().zip(&inliers) {
            if keep.iter().filter(|k| **k).count() < 6 {
                return Err(FeatureError::degenerate(
                    "board pose",
                    format!("view `{}`: fewer than 6 corners fit the calibration", view.name),
                ));
            }
        }
        state = s;
    };
    let kept: usize = inliers.iter().map(|v| v.iter().filter(|k| **k).count()).sum();
    let dof = (2 * kept).saturating_sub(problem.n_params()).max(1);
    let sigma = (cost / dof as f64).sqrt();
    let cov_full = normal.clone().cholesky().map(|c| c.inverse()).ok_or_else(|| {
        FeatureError::degenerate(
            "focal length",
            "the refinement's normal matrix is singular: the board poses are too similar (all boards parallel?); tilt the board differently between views",
        )
    })?;
    let mut covariance = [[0.0; N_INTRINSICS]; N_INTRINSICS];
    let idx: Vec<usize> = (0..N_INTRINSICS).filter(|&i| free[i]).collect();
    for (a, &i) in idx.iter().enumerate() {
        for (b, &j) in idx.iter().enumerate() {
            covariance[i][j] = cov_full[(a, b)] * sigma * sigma;
        }
    }
    if free[0] {
        let rel = covariance[0][0].max(0.0).sqrt() / state.t[0].abs();
        if !(rel < params.max_focal_rel_std) {
            return Err(FeatureError::degenerate(
                "focal length",
                format!(
                    "the board poses are too similar to fix the focal length (all boards parallel?): its relative uncertainty is {rel:.1e}; tilt the board differently between views"
                ),
            ));
        }
    }
    let camera = camera_of(&state.t, width, height);
    camera.validate()?;
    let mut residuals = Vec::with_capacity(views.len());
    let mut view_rms = Vec::with_capacity(views.len());
    let (mut total, mut count) = (0.0, 0usize);
    for ((view, pose), keep) in views.iter().zip(&state.poses).zip(&inliers) {
        let mut res = Vec::with_capacity(view.points.len());
        let (mut ss, mut n) = (0.0, 0usize);
        for ((obj, obs), k) in problem.object.iter().zip(&view.points).zip(keep) {
            let p = project_jacobian(&state.t, &pose.apply(obj)).map_or([f64::NAN; 2], |(p, _, _)| p);
            let r = [obs[0] - p[0], obs[1] - p[1]];
            if *k {
                ss += r[0] * r[0] + r[1] * r[1];
                n += 1;
            }
            res.push(r);
        }
        total += ss;
        count += n;
        view_rms.push((ss / n.max(1) as f64).sqrt());
        residuals.push(res);
    }
    Ok(Calibrated {
        camera,
        poses: state.poses,
        residuals,
        inliers,
        view_rms,
        rms: (total / count.max(1) as f64).sqrt(),
        outliers,
        sigma,
        covariance,
        iterations,
    })
}

/// The pose of one board view for a known camera (PnP): homography of the
/// undistorted corners, then Levenberg–Marquardt on the reprojection error.
pub fn board_pose(board: &Checkerboard, camera: &Camera, view: &View) -> Result<Pose> {
    board.validate()?;
    let object = board.object_points();
    if view.points.len() != object.len() {
        return Err(FeatureError::param(
            "view",
            format!("view `{}` has {} corners, the board {}", view.name, view.points.len(), object.len()),
        ));
    }
    let plane: Vec<[f64; 2]> = object.iter().map(|p| [p.x, p.y]).collect();
    let norm: Vec<[f64; 2]> = view
        .points
        .iter()
        .map(|p| camera.normalized(p[0], p[1]).map(|(x, y)| [x, y]))
        .collect::<Option<Vec<_>>>()
        .ok_or_else(|| FeatureError::calib("camera.distortion", "a corner cannot be undistorted"))?;
    let hm = fit_homography(&plane, &norm).ok_or_else(|| {
        FeatureError::degenerate("board pose", format!("view `{}`: corners are degenerate", view.name))
    })?;
    let pose = pose_from_homography(&Matrix3::identity(), &hm)
        .ok_or_else(|| FeatureError::degenerate("board pose", format!("view `{}`: no pose", view.name)))?;
    let flags = CalibFlags {
        fix_focal_length: true,
        fix_principal_point: true,
        fix_k1: true,
        fix_k2: true,
        fix_k3: true,
        zero_tangent_dist: true,
    };
    let problem = Problem { object, views: std::slice::from_ref(view), free: flags.free(), n_free: 0 };
    let inliers = vec![vec![true; view.points.len()]];
    let state = State { t: intrinsics_of(camera), poses: vec![pose] };
    let (s, _, _, _) = problem.solve(state, &inliers, 50)?;
    s.poses.into_iter().next().ok_or_else(|| FeatureError::degenerate("board pose", "no pose"))
}

#[cfg(test)]
mod tests {
    use super::super::zhang::tests::poses;
    use super::*;

    fn truth() -> Camera {
        Camera {
            width: 640,
            height: 480,
            fx: 705.2,
            fy: 702.9,
            cx: 322.8,
            cy: 236.1,
            distortion: vec![-0.21, 0.09, 0.0012, -0.0008, -0.02],
        }
    }

    fn gauss(state: &mut u64) -> f64 {
        // Box–Muller on a splitmix sequence: a deterministic test noise.
        let mut next = || {
            *state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
            let mut z = *state;
            z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
        };
        let (a, b) = (next().max(1e-300), next());
        (-2.0 * a.ln()).sqrt() * (std::f64::consts::TAU * b).cos()
    }

    fn views(cam: &Camera, noise: f64, seed: u64) -> Vec<View> {
        let board = Checkerboard { inner_corners: [9, 6], square_mm: 4.0 };
        let mut s = seed;
        poses()
            .iter()
            .enumerate()
            .map(|(k, pose)| View {
                name: format!("v{k}"),
                points: board
                    .object_points()
                    .iter()
                    .map(|p| {
                        let (u, v) = cam.project(&pose.apply(p)).unwrap_or((f64::NAN, f64::NAN));
                        [u + noise * gauss(&mut s), v + noise * gauss(&mut s)]
                    })
                    .collect(),
            })
            .collect()
    }

    #[test]
    fn jacobian_matches_finite_differences_and_the_camera() {
        let cam = truth();
        let t = intrinsics_of(&cam);
        let p = Vector3::new(12.0, -7.0, 60.0);
        let (pix, ji, jx) = project_jacobian(&t, &p).unwrap_or_default();
        let (u, v) = cam.project(&p).unwrap_or_default();
        assert!((pix[0] - u).abs() < 1e-10 && (pix[1] - v).abs() < 1e-10);
        for i in 0..N_INTRINSICS {
            let mut tp = t;
            let h = 1e-6 * t[i].abs().max(1e-3);
            tp[i] += h;
            let (q, _, _) = project_jacobian(&tp, &p).unwrap_or_default();
            for c in 0..2 {
                let fd = (q[c] - pix[c]) / h;
                assert!((fd - ji[c][i]).abs() < 1e-4 * fd.abs().max(1.0), "param {i} coord {c}: {fd} vs {}", ji[c][i]);
            }
        }
        for a in 0..3 {
            let mut pp = p;
            pp[a] += 1e-6;
            let (q, _, _) = project_jacobian(&t, &pp).unwrap_or_default();
            for c in 0..2 {
                let fd = (q[c] - pix[c]) / 1e-6;
                assert!((fd - jx[(c, a)]).abs() < 1e-4 * fd.abs().max(1.0));
            }
        }
    }

    #[test]
    fn exact_corners_recover_the_camera() -> Result<()> {
        let cam = truth();
        let board = Checkerboard { inner_corners: [9, 6], square_mm: 4.0 };
        let vs = views(&cam, 0.0, 1);
        let c = calibrate_camera(&board, &vs, 640, 480, &RefineParams::default())?;
        let (got, want) = (intrinsics_of(&c.camera), intrinsics_of(&cam));
        for i in 0..N_INTRINSICS {
            assert!((got[i] - want[i]).abs() < 1e-6 * want[i].abs().max(1.0), "{got:?}\n{want:?}");
        }
        assert!(c.rms < 1e-6 && c.outliers == 0, "rms {}", c.rms);
        Ok(())
    }

    #[test]
    fn noisy_corners_give_the_camera_within_its_uncertainty_and_reject_outliers() -> Result<()> {
        let cam = truth();
        let board = Checkerboard { inner_corners: [9, 6], square_mm: 4.0 };
        let mut vs = views(&cam, 0.1, 7);
        // Three gross errors.
        vs[2].points[5][0] += 3.0;
        vs[7].points[40][1] -= 2.0;
        vs[10].points[0][0] += 1.5;
        let c = calibrate_camera(&board, &vs, 640, 480, &RefineParams::default())?;
        assert!(!c.inliers[2][5] && !c.inliers[7][40] && !c.inliers[10][0]);
        assert!(c.outliers >= 3 && c.outliers <= 6, "{} outliers", c.outliers);
        assert!((c.sigma - 0.1).abs() < 0.015, "sigma {}", c.sigma);
        let (got, want) = (intrinsics_of(&c.camera), intrinsics_of(&cam));
        for i in 0..4 {
            let sd = c.covariance[i][i].sqrt();
            assert!((got[i] - want[i]).abs() < 4.0 * sd, "param {i}: {} vs {} (sd {sd})", got[i], want[i]);
        }
        let zero = calibrate_camera(
            &board,
            &vs,
            640,
            480,
            &RefineParams { outlier_k: f64::INFINITY, ..RefineParams::default() },
        )?;
        assert_eq!(zero.outliers, 0);
        assert!(zero.rms > c.rms);
        Ok(())
    }

    #[test]
    fn flags_hold_parameters_and_bad_input_is_an_error() -> Result<()> {
        let mut cam = truth();
        cam.distortion[4] = 0.0;
        let board = Checkerboard { inner_corners: [9, 6], square_mm: 4.0 };
        let vs = views(&cam, 0.0, 1);
        let params = RefineParams {
            flags: CalibFlags { fix_k3: true, zero_tangent_dist: true, ..CalibFlags::default() },
            ..RefineParams::default()
        };
        let c = calibrate_camera(&board, &vs, 640, 480, &params)?;
        let k = c.camera.coefficients();
        assert_eq!((k[2], k[3], k[4]), (0.0, 0.0, 0.0));
        assert!(c.rms > 0.01, "tangential distortion held at zero must leave residuals");

        let e = calibrate_camera(&board, &vs[..2], 640, 480, &RefineParams::default()).err().map(|e| e.to_string());
        assert!(e.is_some_and(|e| e.contains("at least 3 usable frames")));
        Ok(())
    }

    #[test]
    fn a_known_camera_gives_each_board_pose() -> Result<()> {
        let cam = truth();
        let board = Checkerboard { inner_corners: [9, 6], square_mm: 4.0 };
        let vs = views(&cam, 0.0, 1);
        for (v, want) in vs.iter().zip(poses()) {
            let got = board_pose(&board, &cam, v)?;
            assert!((got.rotation.matrix() - want.rotation.matrix()).norm() < 1e-9);
            assert!((got.translation - want.translation).norm() < 1e-7);
        }
        Ok(())
    }
}
