//! Least-squares fits: straight lines (ordinary and total least squares) and
//! weighted polynomials, the building blocks of profile segmentation and of
//! bead and joint measurement.
//!
//! Contract: inputs in any consistent unit; a fit that is under-determined or
//! numerically singular returns `None`. Ellipses: [`ellipse`]; the LMedS line:
//! [`lmeds`]; small dense solves: [`gauss`]; 1-D minimisation: [`minimize`];
//! 3-D planes: [`plane`].

pub mod ellipse;
pub mod gauss;
pub mod lmeds;
pub mod minimize;
pub mod plane;

pub use gauss::solve_leading;
pub use lmeds::{LmedsLine, fit_line_lmeds};
pub use minimize::minimize_scan_golden;

/// A line `y = slope · x + intercept` from ordinary least squares.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LineFit {
    /// dy/dx.
    pub slope: f64,
    /// y at x = 0.
    pub intercept: f64,
    /// Root-mean-square vertical residual.
    pub rms: f64,
}

impl LineFit {
    /// y on the line at `x`.
    pub fn at(&self, x: f64) -> f64 {
        self.slope * x + self.intercept
    }

    /// Perpendicular distance of `(x, y)` from the line, signed (+ above).
    pub fn distance(&self, x: f64, y: f64) -> f64 {
        (y - self.at(x)) / (1.0 + self.slope * self.slope).sqrt()
    }
}

/// Ordinary least-squares line through `(x, y)` points; `None` for fewer than
/// two distinct x.
pub fn fit_line(points: &[[f64; 2]]) -> Option<LineFit> {
    let n = points.len() as f64;
    if points.len() < 2 {
        return None;
    }
    let (mx, my) = points.iter().fold((0.0, 0.0), |(a, b), p| (a + p[0], b + p[1]));
    let (mx, my) = (mx / n, my / n);
    let (mut sxx, mut sxy) = (0.0, 0.0);
    for p in points {
        let dx = p[0] - mx;
        sxx += dx * dx;
        sxy += dx * (p[1] - my);
    }
    if !(sxx > 1e-300) {
        return None;
    }
    let slope = sxy / sxx;
    let intercept = my - slope * mx;
    let ss: f64 = points.iter().map(|p| (p[1] - slope * p[0] - intercept).powi(2)).sum();
    let fit = LineFit { slope, intercept, rms: (ss / n).sqrt() };
    (fit.slope.is_finite() && fit.intercept.is_finite()).then_some(fit)
}

/// A line in normal form `n · p = c`, `|n| = 1`, from total least squares.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NormalLine {
    /// Unit normal.
    pub normal: [f64; 2],
    /// Offset.
    pub c: f64,
    /// Root-mean-square perpendicular residual.
    pub rms: f64,
}

impl NormalLine {
    /// Signed perpendicular distance of a point.
    pub fn distance(&self, p: [f64; 2]) -> f64 {
        self.normal[0] * p[0] + self.normal[1] * p[1] - self.c
    }
}

/// Total least-squares (orthogonal) line; `None` for fewer than two distinct points.
pub fn fit_line_total(points: &[[f64; 2]]) -> Option<NormalLine> {
    if points.len() < 2 {
        return None;
    }
    let n = points.len() as f64;
    let (mx, my) = points.iter().fold((0.0, 0.0), |(a, b), p| (a + p[0], b + p[1]));
    let (mx, my) = (mx / n, my / n);
    let (mut sxx, mut sxy, mut syy) = (0.0, 0.0, 0.0);
    for p in points {
        let (dx, dy) = (p[0] - mx, p[1] - my);
        sxx += dx * dx;
        sxy += dx * dy;
        syy += dy * dy;
    }
    if !(sxx + syy > 1e-300) {
        return None;
    }
    // Direction of the largest eigenvector of the 2x2 scatter matrix.
    let theta = 0.5 * (2.0 * sxy).atan2(sxx - syy);
    let normal = [-theta.sin(), theta.cos()];
    let c = normal[0] * mx + normal[1] * my;
    let ss: f64 = points.iter().map(|p| (normal[0] * p[0] + normal[1] * p[1] - c).powi(2)).sum();
    Some(NormalLine { normal, c, rms: (ss / n).sqrt() })
}

/// Running sums of an ordinary least-squares line `z = slope · x + a`, added
/// point by point: for fits that choose their points as they go (inliers,
/// a growing region, an iterator) without collecting them. Callers centre
/// the points first where conditioning matters, and judge from [`Self::det`]
/// whether the line is determined.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct LineSums {
    /// Points added.
    pub n: f64,
    /// Σx.
    pub sx: f64,
    /// Σz.
    pub sz: f64,
    /// Σx².
    pub sxx: f64,
    /// Σxz.
    pub sxz: f64,
}

impl LineSums {
    /// Adds the point `(x, z)`.
    #[inline]
    pub fn add(&mut self, x: f64, z: f64) {
        self.n += 1.0;
        self.sx += x;
        self.sz += z;
        self.sxx += x * x;
        self.sxz += x * z;
    }

    /// `n·Σx² − (Σx)²`, the normal equations' determinant: zero (up to
    /// rounding) when fewer than two distinct x were added.
    #[inline]
    pub fn det(&self) -> f64 {
        self.n * self.sxx - self.sx * self.sx
    }

    /// `(slope, a)` of the line: not finite where [`Self::det`] is zero.
    #[inline]
    pub fn line(&self) -> (f64, f64) {
        let slope = (self.n * self.sxz - self.sx * self.sz) / self.det();
        (slope, (self.sz - slope * self.sx) / self.n)
    }
}

/// A polynomial `y = Σ c_k (x - x0)^k`, centred at `x0` for conditioning.
/// Its coefficients live inline (at most [`MAX_DEGREE`]` + 1`), so fitting
/// one on a per-frame path allocates nothing.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Polynomial {
    /// Centre of the expansion.
    pub x0: f64,
    /// Coefficients, constant term first; zero beyond `len`.
    c: [f64; MAX_COEFFS],
    /// Number of coefficients (degree + 1).
    len: usize,
}

impl Polynomial {
    /// The polynomial with coefficients `coeffs`, constant term first; at
    /// most [`MAX_DEGREE`]` + 1` of them (checked when compiling).
    pub const fn from_array<const N: usize>(x0: f64, coeffs: [f64; N]) -> Self {
        const { assert!(N <= MAX_COEFFS, "a polynomial has at most MAX_DEGREE + 1 coefficients") };
        let mut c = [0.0; MAX_COEFFS];
        let mut k = 0;
        while k < N {
            c[k] = coeffs[k];
            k += 1;
        }
        Self { x0, c, len: N }
    }

    /// Coefficients, constant term first.
    pub fn coeffs(&self) -> &[f64] {
        self.c.get(..self.len).unwrap_or(&self.c)
    }

    /// Value at `x`.
    pub fn at(&self, x: f64) -> f64 {
        let t = x - self.x0;
        self.coeffs().iter().rev().fold(0.0, |acc, &c| acc * t + c)
    }

    /// The vertex `x` of a quadratic that opens downward (`None` for other
    /// degrees or an upward or flat parabola).
    pub fn concave_vertex(&self) -> Option<f64> {
        match self.coeffs() {
            [_, c1, c2] if *c2 < 0.0 => Some(self.x0 - c1 / (2.0 * c2)),
            _ => None,
        }
    }

    /// First derivative at `x`.
    pub fn slope(&self, x: f64) -> f64 {
        let t = x - self.x0;
        self.coeffs().iter().enumerate().skip(1).rev().fold(0.0, |acc, (k, &c)| acc * t + k as f64 * c)
    }
}

/// Highest degree [`fit_polynomial`] takes.
pub const MAX_DEGREE: usize = 6;

/// Weighted least-squares polynomial of `degree` (at most [`MAX_DEGREE`]);
/// `weights` of the same length as `points` or `None` for all ones. `None`
/// when under-determined or singular.
///
/// The normal equations of a polynomial are a Hankel matrix of power sums,
/// so one pass accumulates `2·degree + 1` sums and a stack-allocated
/// Cholesky solves them: no allocation, the per-frame path stays cheap.
pub fn fit_polynomial(points: &[[f64; 2]], weights: Option<&[f64]>, degree: usize) -> Option<Polynomial> {
    let m = degree + 1;
    if degree > MAX_DEGREE || points.len() < m || weights.is_some_and(|w| w.len() != points.len()) {
        return None;
    }
    let (mut sw, mut swx) = (0.0, 0.0);
    for (i, p) in points.iter().enumerate() {
        let w = weights.and_then(|w| w.get(i)).copied().unwrap_or(1.0);
        if w > 0.0 {
            sw += w;
            swx += w * p[0];
        }
    }
    if !(sw > 0.0) {
        return None;
    }
    let x0 = swx / sw;
    let scale = points.iter().map(|p| (p[0] - x0).abs()).fold(0.0, f64::max).max(1e-12);
    let mut sums = [0.0f64; 2 * MAX_COEFFS - 1];
    let mut rhs = [0.0f64; MAX_COEFFS];
    // One accumulation loop per degree, so each is unrolled for its own
    // number of sums (the same operations in the same order as a loop over
    // a run-time degree).
    let acc = match m {
        1 => power_sums::<1>,
        2 => power_sums::<2>,
        3 => power_sums::<3>,
        4 => power_sums::<4>,
        5 => power_sums::<5>,
        6 => power_sums::<6>,
        _ => power_sums::<MAX_COEFFS>,
    };
    acc(points, weights, x0, scale, &mut sums, &mut rhs);
    // Cholesky of the m×m Hankel matrix A[a][b] = sums[a + b].
    let mut l = [[0.0f64; MAX_COEFFS]; MAX_COEFFS];
    for a in 0..m {
        for b in 0..=a {
            let mut v = sums[a + b];
            for k in 0..b {
                v -= l[a][k] * l[b][k];
            }
            if a == b {
                if !(v > 1e-12 * sums[0].max(1e-300)) {
                    return None;
                }
                l[a][a] = v.sqrt();
            } else {
                l[a][b] = v / l[b][b];
            }
        }
    }
    let mut y = [0.0f64; MAX_COEFFS];
    for a in 0..m {
        let mut v = rhs[a];
        for k in 0..a {
            v -= l[a][k] * y[k];
        }
        y[a] = v / l[a][a];
    }
    let mut c = [0.0f64; MAX_COEFFS];
    for a in (0..m).rev() {
        let mut v = y[a];
        for k in a + 1..m {
            v -= l[k][a] * c[k];
        }
        c[a] = v / l[a][a];
    }
    let mut p = Polynomial { x0, c: [0.0; MAX_COEFFS], len: m };
    for (k, (out, ck)) in p.c.iter_mut().zip(c).take(m).enumerate() {
        *out = ck / scale.powi(k as i32);
    }
    p.coeffs().iter().all(|c| c.is_finite()).then_some(p)
}

/// Coefficients of the largest polynomial [`fit_polynomial`] takes.
const MAX_COEFFS: usize = MAX_DEGREE + 1;

/// The weighted power sums `Σ w·tᵏ` (k < 2M − 1) and `Σ w·tᵏ·y` (k < M) of
/// [`fit_polynomial`], with `t = (x − x0) / scale`; points of weight 0 or
/// less are left out.
fn power_sums<const M: usize>(
    points: &[[f64; 2]],
    weights: Option<&[f64]>,
    x0: f64,
    scale: f64,
    sums: &mut [f64; 2 * MAX_COEFFS - 1],
    rhs: &mut [f64; MAX_COEFFS],
) {
    for (i, p) in points.iter().enumerate() {
        let w = weights.and_then(|w| w.get(i)).copied().unwrap_or(1.0);
        if !(w > 0.0) {
            continue;
        }
        let t = (p[0] - x0) / scale;
        let mut tk = w;
        for k in 0..(2 * M - 1).min(2 * MAX_COEFFS - 1) {
            sums[k] += tk;
            if k < M.min(MAX_COEFFS) {
                rhs[k] += tk * p[1];
            }
            tk *= t;
        }
    }
}

/// Tukey biweight tuning constant (95 % efficiency under Gaussian noise).
pub const TUKEY_C: f64 = 4.685;
/// Most iterations of the reweighted fit.
const IRLS_ITERATIONS: usize = 6;
/// The reweighting stops when the fit moves less than this (relative to the scale).
const IRLS_TOLERANCE: f64 = 1e-4;

/// One reweighting step of the robust fits: the residual scale
/// (1.4826 · median |residual|, at least `min_scale`) and Tukey's biweight of
/// each residual at [`TUKEY_C`] scales, written to `weights` (as long as
/// `resid`). Returns the scale.
fn tukey_reweight(resid: &[f64], weights: &mut [f64], min_scale: f64) -> f64 {
    if weights.is_empty() {
        return min_scale;
    }
    for (w, e) in weights.iter_mut().zip(resid) {
        *w = e.abs();
    }
    let mid = weights.len() / 2;
    weights.select_nth_unstable_by(mid, f64::total_cmp);
    let scale = (crate::stats::MAD_TO_SIGMA * weights.get(mid).copied().unwrap_or(0.0)).max(min_scale);
    for (w, e) in weights.iter_mut().zip(resid) {
        let t = e / (TUKEY_C * scale);
        *w = if t.abs() < 1.0 { (1.0 - t * t).powi(2) } else { 0.0 };
    }
    scale
}

/// Robust polynomial by iteratively reweighted least squares with Tukey's
/// biweight and a MAD scale; points far from the bulk (a bead over the base
/// metal, spatter) get weight zero. Returns the fit and the robust residual
/// scale. `scratch` is reused across calls.
pub fn fit_polynomial_robust(points: &[[f64; 2]], degree: usize, scratch: &mut Vec<f64>) -> Option<(Polynomial, f64)> {
    let n = points.len();
    let mut fit = fit_polynomial(points, None, degree)?;
    let mut scale = 0.0;
    scratch.clear();
    scratch.resize(2 * n, 0.0);
    let (weights, resid) = scratch.split_at_mut(n);
    for _ in 0..IRLS_ITERATIONS {
        for (r, p) in resid.iter_mut().zip(points) {
            *r = p[1] - fit.at(p[0]);
        }
        scale = tukey_reweight(resid, weights, 1e-9);
        let next = fit_polynomial(points, Some(weights), degree)?;
        let moved =
            points.iter().step_by((n / 16).max(1)).map(|p| (next.at(p[0]) - fit.at(p[0])).abs()).fold(0.0, f64::max);
        fit = next;
        if moved < IRLS_TOLERANCE * scale {
            break;
        }
    }
    Some((fit, scale))
}

/// A plate or base-metal side, its points in order along the section:
/// [`fit_polynomial_robust`] of a line, or of a quadratic where the points
/// span more than `quadratic_span` (a curved wall needs the quadratic; a
/// short span cannot support it).
pub fn fit_side_robust(points: &[[f64; 2]], quadratic_span: f64, scratch: &mut Vec<f64>) -> Option<(Polynomial, f64)> {
    let span = points.last().map_or(0.0, |q| q[0]) - points.first().map_or(0.0, |q| q[0]);
    fit_polynomial_robust(points, if span > quadratic_span { 2 } else { 1 }, scratch)
}

/// Robust (Tukey) least squares of `h = a + b·x + c·x² + m·[i ≥ split]` over
/// `rows` `[x, h]`: one wall (offset, slope, curvature) under two plates and
/// the step `m` of the second (the rows from `split` on) over the first.
/// Returns `[a, b, c, m]` and the robust residual scale after `iterations`
/// reweighting passes; `None` when the system is singular. `scratch` holds
/// the weights and residuals. Used for the butt joint's step and for the
/// base metal under a bead.
pub fn fit_quadratic_step_robust(
    rows: &[[f64; 2]],
    split: usize,
    iterations: usize,
    scratch: &mut Vec<f64>,
) -> Option<([f64; 4], f64)> {
    let n = rows.len();
    if n < 4 || split > n {
        return None;
    }
    scratch.clear();
    scratch.resize(2 * n, 1.0);
    let (weights, resid) = scratch.split_at_mut(n);
    let mut beta = [0.0f64; 4];
    let mut scale = 0.0;
    for _ in 0..iterations {
        let mut ata = [[0.0f64; 4]; 4];
        let mut atb = [0.0f64; 4];
        for (i, (r, wi)) in rows.iter().zip(weights.iter()).enumerate() {
            let f = [1.0, r[0], r[0] * r[0], if i >= split { 1.0 } else { 0.0 }];
            // The lower triangle only: that is what `solve4` reads.
            for a in 0..4 {
                atb[a] += wi * f[a] * r[1];
                for b in 0..=a {
                    ata[a][b] += wi * f[a] * f[b];
                }
            }
        }
        beta = solve4(ata, atb)?;
        for (i, (r, e)) in rows.iter().zip(resid.iter_mut()).enumerate() {
            let step = if i >= split { beta[3] } else { 0.0 };
            *e = r[1] - (beta[0] + beta[1] * r[0] + beta[2] * r[0] * r[0] + step);
        }
        scale = tukey_reweight(resid, weights, 1e-6);
    }
    beta.iter().all(|b| b.is_finite()).then_some((beta, scale))
}

/// The step's variance factor of a [`fit_quadratic_step_robust`] fit: the
/// `[m, m]` element of `(AᵀWA)⁻¹` for its rows and final `weights`, so that
/// `scale²·factor` is the step's variance when the residuals are
/// independent (the weights held fixed, as for any M-estimate's asymptotic
/// covariance). `None` when the system is singular or the lengths differ.
pub fn quadratic_step_variance(rows: &[[f64; 2]], split: usize, weights: &[f64]) -> Option<f64> {
    if weights.len() < rows.len() || split > rows.len() {
        return None;
    }
    let mut ata = [[0.0f64; 4]; 4];
    for (i, (r, wi)) in rows.iter().zip(weights).enumerate() {
        let f = [1.0, r[0], r[0] * r[0], if i >= split { 1.0 } else { 0.0 }];
        for a in 0..4 {
            for b in 0..=a {
                ata[a][b] += wi * f[a] * f[b];
            }
        }
    }
    let x = solve4(ata, [0.0, 0.0, 0.0, 1.0])?;
    (x[3].is_finite() && x[3] > 0.0).then_some(x[3])
}

/// Lower Cholesky factor `L` (`A = L·Lᵀ`) of a symmetric positive-definite
/// N×N matrix, from its lower triangle; `None` when a pivot is not above 1e-12.
fn cholesky<const N: usize>(a: &[[f64; N]; N]) -> Option<[[f64; N]; N]> {
    let mut l = [[0.0f64; N]; N];
    for i in 0..N {
        for j in 0..=i {
            let mut v = a[i][j];
            for k in 0..j {
                v -= l[i][k] * l[j][k];
            }
            if i == j {
                if !(v > 1e-12) {
                    return None;
                }
                l[i][i] = v.sqrt();
            } else {
                l[i][j] = v / l[j][j];
            }
        }
    }
    Some(l)
}

/// [`cholesky`] of a 3×3 matrix with the reciprocals of its diagonal in
/// place of the diagonal, for [`forward3`].
pub(crate) fn cholesky3(a: [[f64; 3]; 3]) -> Option<[[f64; 3]; 3]> {
    let mut l = cholesky(&a)?;
    for (i, row) in l.iter_mut().enumerate() {
        row[i] = 1.0 / row[i];
    }
    Some(l)
}

/// Solves `L·z = b` for a factor from [`cholesky3`].
pub(crate) fn forward3(l: &[[f64; 3]; 3], b: [f64; 3]) -> [f64; 3] {
    let z0 = b[0] * l[0][0];
    let z1 = (b[1] - l[1][0] * z0) * l[1][1];
    let z2 = (b[2] - l[2][0] * z0 - l[2][1] * z1) * l[2][2];
    [z0, z1, z2]
}

/// Solves a symmetric positive-definite 4×4 system by Cholesky; reads only
/// the lower triangle of `a`.
pub(crate) fn solve4(a: [[f64; 4]; 4], b: [f64; 4]) -> Option<[f64; 4]> {
    let l = cholesky(&a)?;
    let mut y = [0.0f64; 4];
    for i in 0..4 {
        let mut v = b[i];
        for k in 0..i {
            v -= l[i][k] * y[k];
        }
        y[i] = v / l[i][i];
    }
    let mut x = [0.0f64; 4];
    for i in (0..4).rev() {
        let mut v = y[i];
        for k in i + 1..4 {
            v -= l[k][i] * x[k];
        }
        x[i] = v / l[i][i];
    }
    Some(x)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_step_variance_of_two_flat_plates_is_the_two_means_variance() -> Result<(), String> {
        // A flat wall (a, b, c) plus a step: with x spread symmetric on each
        // side the step's variance tends to 1/n1 + 1/n2 times the extra
        // variance of extrapolating the shared wall; with unit weights and
        // the wall terms free it is at least 1/n1 + 1/n2.
        let rows: Vec<[f64; 2]> = (0..40)
            .map(|i| [-10.0 + 0.2 * i as f64, 0.0])
            .chain((0..40).map(|i| [2.2 + 0.2 * i as f64, 1.0]))
            .collect();
        let w = vec![1.0; rows.len()];
        let v = quadratic_step_variance(&rows, 40, &w).ok_or("singular")?;
        assert!(v >= 1.0 / 40.0 + 1.0 / 40.0 - 1e-12, "{v}");
        // Halving the weights doubles the variance factor.
        let half = vec![0.5; rows.len()];
        let v2 = quadratic_step_variance(&rows, 40, &half).ok_or("singular")?;
        assert!((v2 - 2.0 * v).abs() < 1e-9 * v, "{v2} vs {v}");
        // Monte Carlo: the spread of the fitted step over noisy draws matches.
        let mut state = 12345u64;
        let mut gauss = || {
            let mut u = || {
                state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
                ((state >> 11) as f64 + 0.5) / (1u64 << 53) as f64
            };
            let (a, b) = (u(), u());
            (-2.0 * a.ln()).sqrt() * (std::f64::consts::TAU * b).cos()
        };
        let sigma = 0.05;
        let mut steps = Vec::new();
        let mut scratch = Vec::new();
        for _ in 0..400 {
            let noisy: Vec<[f64; 2]> = rows.iter().map(|r| [r[0], r[1] + sigma * gauss()]).collect();
            let (beta, _) = fit_quadratic_step_robust(&noisy, 40, 1, &mut scratch).ok_or("fit")?;
            steps.push(beta[3]);
        }
        let mean = steps.iter().sum::<f64>() / steps.len() as f64;
        let sd = (steps.iter().map(|m| (m - mean).powi(2)).sum::<f64>() / (steps.len() - 1) as f64).sqrt();
        let predicted = sigma * v.sqrt();
        assert!((sd / predicted - 1.0).abs() < 0.15, "measured {sd}, predicted {predicted}");
        assert!(quadratic_step_variance(&rows, 40, &w[..10]).is_none());
        Ok(())
    }

    #[test]
    fn line_fits_recover_exact_lines() {
        let pts: Vec<[f64; 2]> = (0..20).map(|i| [i as f64 * 0.5, 0.3 * i as f64 * 0.5 - 2.0]).collect();
        let l = fit_line(&pts).unwrap_or(LineFit { slope: 0.0, intercept: 0.0, rms: 1.0 });
        assert!((l.slope - 0.3).abs() < 1e-12 && (l.intercept + 2.0).abs() < 1e-12 && l.rms < 1e-12);
        let t = fit_line_total(&pts).unwrap_or(NormalLine { normal: [0.0, 0.0], c: 0.0, rms: 1.0 });
        assert!(pts.iter().all(|p| t.distance(*p).abs() < 1e-12));
        assert!(fit_line(&[[1.0, 1.0], [1.0, 2.0]]).is_none());
    }

    #[test]
    fn polynomial_fit_recovers_a_cubic() {
        let f = |x: f64| 0.5 - 0.2 * x + 0.03 * x * x - 0.004 * x * x * x;
        let pts: Vec<[f64; 2]> = (0..40).map(|i| [10.0 + i as f64 * 0.25, f(10.0 + i as f64 * 0.25)]).collect();
        let p = fit_polynomial(&pts, None, 3);
        assert!(p.is_some());
        if let Some(p) = p {
            for x in [10.0, 12.3, 19.0] {
                assert!((p.at(x) - f(x)).abs() < 1e-9, "{x}");
                let d = -0.2 + 0.06 * x - 0.012 * x * x;
                assert!((p.slope(x) - d).abs() < 1e-8);
            }
        }
        assert!(fit_polynomial(&pts[..3], None, 3).is_none());
    }

    #[test]
    fn concave_vertex_of_a_downward_parabola() {
        let p = Polynomial::from_array(1.0, [2.0, 0.6, -0.3]);
        assert!(p.concave_vertex().is_some_and(|x| (x - 2.0).abs() < 1e-12));
        assert!(Polynomial::from_array(0.0, [0.0, 1.0, 0.2]).concave_vertex().is_none());
        assert!(Polynomial::from_array(0.0, [0.0, 1.0]).concave_vertex().is_none());
    }

    #[test]
    fn robust_fit_ignores_a_bump() {
        let mut pts: Vec<[f64; 2]> = (0..200).map(|i| [i as f64 * 0.1, 0.01 * (i as f64 * 0.1) + 3.0]).collect();
        for p in pts.iter_mut().skip(90).take(30) {
            p[1] += 1.0;
        }
        let fit = fit_polynomial_robust(&pts, 1, &mut Vec::new());
        assert!(fit.is_some_and(|(f, _)| (f.at(5.0) - 3.05).abs() < 1e-6 && (f.slope(5.0) - 0.01).abs() < 1e-6));
    }
}
