//! Direct least-squares ellipse fit: Halir & Flusser, "Numerically stable
//! direct least squares fitting of ellipses" (WSCG 1998), the stable form of
//! Fitzgibbon, Pilu & Fisher (PAMI 1999). It fits the conic
//! `A x² + B xy + C y² + D x + E y + F = 0` of the spot-weld paper's Eq. 5
//! under the ellipse constraint `4AC − B² = 1`, and converts it to centre,
//! semi-axes and angle (the paper's Eq. 6–9, written for any angle).
//!
//! Contract: points in pixels; at least [`MIN_POINTS`] points; the points are
//! centred and scaled before the fit, so the result does not depend on where
//! the ellipse lies in the image. On exact conic points the parameters are
//! recovered to 1e-6 relative. `None` when the points do not determine an
//! ellipse (collinear, fewer than five, a hyperbola fits better).

use serde::{Deserialize, Serialize};

/// Fewest points that determine a conic.
pub const MIN_POINTS: usize = 5;

/// An ellipse: centre, semi-axes `a ≥ b`, angle of the major axis from +u
/// towards +v, in degrees within (−90, 90] (OpenCV's image axes).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Ellipse {
    /// Centre column (px).
    pub cx: f64,
    /// Centre row (px).
    pub cy: f64,
    /// Semi-major axis (px).
    pub a: f64,
    /// Semi-minor axis (px).
    pub b: f64,
    /// Major-axis angle (degrees).
    pub angle_deg: f64,
}

impl Ellipse {
    /// The conic coefficients `[A, B, C, D, E, F]` (scaled so that `F = −1`
    /// for an ellipse centred on the origin of a unit circle; any scale is the
    /// same conic).
    pub fn conic(&self) -> [f64; 6] {
        let (s, c) = self.angle_deg.to_radians().sin_cos();
        let (ia, ib) = (1.0 / (self.a * self.a), 1.0 / (self.b * self.b));
        let a = c * c * ia + s * s * ib;
        let b = 2.0 * c * s * (ia - ib);
        let cc = s * s * ia + c * c * ib;
        let d = -2.0 * a * self.cx - b * self.cy;
        let e = -b * self.cx - 2.0 * cc * self.cy;
        let f = a * self.cx * self.cx + b * self.cx * self.cy + cc * self.cy * self.cy - 1.0;
        [a, b, cc, d, e, f]
    }

    /// Point at parametric angle `t` (radians).
    pub fn point(&self, t: f64) -> [f64; 2] {
        let (s, c) = self.angle_deg.to_radians().sin_cos();
        let (x, y) = (self.a * t.cos(), self.b * t.sin());
        [self.cx + c * x - s * y, self.cy + s * x + c * y]
    }

    /// Coordinates in the ellipse's own frame (major axis along x).
    pub fn to_local(&self, u: f64, v: f64) -> [f64; 2] {
        let (s, c) = self.angle_deg.to_radians().sin_cos();
        let (du, dv) = (u - self.cx, v - self.cy);
        [c * du + s * dv, -s * du + c * dv]
    }

    /// Image coordinates of a point of the ellipse's own frame.
    pub fn to_image(&self, x: f64, y: f64) -> [f64; 2] {
        let (s, c) = self.angle_deg.to_radians().sin_cos();
        [self.cx + c * x - s * y, self.cy + s * x + c * y]
    }

    /// Normalised radius: 0 at the centre, 1 on the ellipse.
    pub fn rho(&self, u: f64, v: f64) -> f64 {
        let [x, y] = self.to_local(u, v);
        ((x / self.a).powi(2) + (y / self.b).powi(2)).sqrt()
    }

    /// Radius of the ellipse along the image direction `theta` (radians) from its centre.
    pub fn radius_along(&self, theta: f64) -> f64 {
        let phi = theta - self.angle_deg.to_radians();
        let (s, c) = phi.sin_cos();
        1.0 / ((c / self.a).powi(2) + (s / self.b).powi(2)).sqrt()
    }

    /// Area (px²).
    pub fn area(&self) -> f64 {
        std::f64::consts::PI * self.a * self.b
    }

    /// Eccentricity `√(1 − b²/a²)`.
    pub fn eccentricity(&self) -> f64 {
        (1.0 - (self.b / self.a).powi(2)).max(0.0).sqrt()
    }

    /// Distance of the foci from the centre, the paper's Eq. 10: `√(a² − b²)`.
    pub fn focal_distance(&self) -> f64 {
        (self.a * self.a - self.b * self.b).max(0.0).sqrt()
    }

    /// OpenCV's `RotatedRect` of `fitEllipse`: centre, full axes `(2b, 2a)`
    /// and the angle of the first axis, in degrees within [0, 180).
    pub fn opencv_rotated_rect(&self) -> ([f64; 2], [f64; 2], f64) {
        ([self.cx, self.cy], [2.0 * self.b, 2.0 * self.a], (self.angle_deg + 90.0).rem_euclid(180.0))
    }

    /// Whether every number is finite and the axes positive.
    pub fn is_valid(&self) -> bool {
        [self.cx, self.cy, self.a, self.b, self.angle_deg].iter().all(|x| x.is_finite()) && self.b > 0.0
    }
}

/// Converts conic coefficients to an ellipse; `None` if the conic is not a real ellipse.
pub fn conic_to_ellipse(k: &[f64; 6]) -> Option<Ellipse> {
    let [a, b, c, d, e, f] = *k;
    let det = 4.0 * a * c - b * b;
    if !(det > 0.0) {
        return None;
    }
    // Centre: the gradient of the conic vanishes.
    let cx = (b * e - 2.0 * c * d) / det;
    let cy = (b * d - 2.0 * a * e) / det;
    let f0 = a * cx * cx + b * cx * cy + c * cy * cy + d * cx + e * cy + f;
    // Eigen-decomposition of [[a, b/2], [b/2, c]].
    let h = 0.5 * b;
    let mean = 0.5 * (a + c);
    let rad = (0.25 * (a - c) * (a - c) + h * h).sqrt();
    let (l_small, l_big) = (mean - rad, mean + rad);
    if !(l_small * f0 < 0.0) || !(l_big * f0 < 0.0) {
        return None;
    }
    let major = (-f0 / l_small).sqrt();
    let minor = (-f0 / l_big).sqrt();
    // Eigenvector of the small eigenvalue: direction of the major axis.
    let (v1, v2) = ((h, l_small - a), (l_small - c, h));
    let (vx, vy) = if v1.0.hypot(v1.1) >= v2.0.hypot(v2.1) { v1 } else { v2 };
    let mut angle = if vx.hypot(vy) < 1e-300 { 0.0 } else { vy.atan2(vx).to_degrees() };
    angle = angle.rem_euclid(180.0);
    if angle > 90.0 {
        angle -= 180.0;
    }
    let el = Ellipse { cx, cy, a: major, b: minor, angle_deg: angle };
    el.is_valid().then_some(el)
}

/// Real roots of `x³ + p x² + q x + r`: one or three, in a fixed array (no
/// allocation on the per-frame path) with how many of it are roots.
fn cubic_roots(p: f64, q: f64, r: f64) -> ([f64; 3], usize) {
    // Depressed cubic t³ + a t + b with x = t − p/3.
    let a = q - p * p / 3.0;
    let b = 2.0 * p * p * p / 27.0 - p * q / 3.0 + r;
    let shift = -p / 3.0;
    let disc = b * b / 4.0 + a * a * a / 27.0;
    if disc > 0.0 {
        let s = disc.sqrt();
        ([(-b / 2.0 + s).cbrt() + (-b / 2.0 - s).cbrt() + shift, 0.0, 0.0], 1)
    } else {
        let m = 2.0 * (-a / 3.0).max(0.0).sqrt();
        let arg = if m.abs() < 1e-300 { 0.0 } else { (3.0 * b / (a * m)).clamp(-1.0, 1.0) };
        let theta = arg.acos() / 3.0;
        (std::array::from_fn(|k| m * (theta - 2.0 * std::f64::consts::PI * k as f64 / 3.0).cos() + shift), 3)
    }
}

fn inv3(m: &[[f64; 3]; 3]) -> Option<[[f64; 3]; 3]> {
    let det = m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1]) - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
        + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0]);
    if !(det.abs() > 1e-300) || !det.is_finite() {
        return None;
    }
    let mut o = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            let (r0, r1) = ((j + 1) % 3, (j + 2) % 3);
            let (c0, c1) = ((i + 1) % 3, (i + 2) % 3);
            o[i][j] = (m[r0][c0] * m[r1][c1] - m[r0][c1] * m[r1][c0]) / det;
        }
    }
    Some(o)
}

/// Fits an ellipse to points `[u, v]` (Halir–Flusser); `None` if none fits.
pub fn fit_ellipse(points: &[[f64; 2]]) -> Option<Ellipse> {
    if points.len() < MIN_POINTS {
        return None;
    }
    let n = points.len() as f64;
    let (mx, my) = points.iter().fold((0.0, 0.0), |(a, b), p| (a + p[0], b + p[1]));
    let (mx, my) = (mx / n, my / n);
    let scale = (points.iter().map(|p| (p[0] - mx).powi(2) + (p[1] - my).powi(2)).sum::<f64>() / n).sqrt();
    if !(scale > 0.0) || !scale.is_finite() {
        return None;
    }
    // Scatter matrices of D1 = [x², xy, y²] and D2 = [x, y, 1].
    let (mut s1, mut s2, mut s3) = ([[0.0; 3]; 3], [[0.0; 3]; 3], [[0.0; 3]; 3]);
    for p in points {
        let (x, y) = ((p[0] - mx) / scale, (p[1] - my) / scale);
        let d1 = [x * x, x * y, y * y];
        let d2 = [x, y, 1.0];
        for i in 0..3 {
            for j in 0..3 {
                s1[i][j] += d1[i] * d1[j];
                s2[i][j] += d1[i] * d2[j];
                s3[i][j] += d2[i] * d2[j];
            }
        }
    }
    let s3i = inv3(&s3)?;
    // T = −S3⁻¹ S2ᵀ.
    let mut t = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            t[i][j] = -(0..3).map(|k| s3i[i][k] * s2[j][k]).sum::<f64>();
        }
    }
    // M = S1 + S2 T, then premultiplied by C1⁻¹.
    let mut m = s1;
    for i in 0..3 {
        for j in 0..3 {
            m[i][j] += (0..3).map(|k| s2[i][k] * t[k][j]).sum::<f64>();
        }
    }
    let m = [
        [m[2][0] / 2.0, m[2][1] / 2.0, m[2][2] / 2.0],
        [-m[1][0], -m[1][1], -m[1][2]],
        [m[0][0] / 2.0, m[0][1] / 2.0, m[0][2] / 2.0],
    ];
    // Characteristic polynomial λ³ − tr λ² + c2 λ − det.
    let tr = m[0][0] + m[1][1] + m[2][2];
    let c2 = m[0][0] * m[1][1] - m[0][1] * m[1][0] + m[0][0] * m[2][2] - m[0][2] * m[2][0] + m[1][1] * m[2][2]
        - m[1][2] * m[2][1];
    let det = m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1]) - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
        + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0]);
    let mut best: Option<([f64; 3], f64)> = None;
    let (roots, count) = cubic_roots(-tr, c2, -det);
    for &lambda in roots.iter().take(count) {
        let r = [
            [m[0][0] - lambda, m[0][1], m[0][2]],
            [m[1][0], m[1][1] - lambda, m[1][2]],
            [m[2][0], m[2][1], m[2][2] - lambda],
        ];
        let cross = |a: [f64; 3], b: [f64; 3]| {
            [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
        };
        let cands = [cross(r[0], r[1]), cross(r[0], r[2]), cross(r[1], r[2])];
        let v = cands
            .iter()
            .copied()
            .max_by(|a, b| {
                let na = a.iter().map(|x| x * x).sum::<f64>();
                let nb = b.iter().map(|x| x * x).sum::<f64>();
                na.total_cmp(&nb)
            })
            .unwrap_or([0.0; 3]);
        let cond = 4.0 * v[0] * v[2] - v[1] * v[1];
        let norm = v.iter().map(|x| x * x).sum::<f64>();
        if norm > 0.0 && cond > 0.0 {
            let c = cond / norm;
            if best.is_none_or(|(_, bc)| c > bc) {
                best = Some((v, c));
            }
        }
    }
    let (a1, _) = best?;
    let [d, e, f]: [f64; 3] = std::array::from_fn(|i| (0..3).map(|k| t[i][k] * a1[k]).sum());
    let (a, b, c) = (a1[0], a1[1], a1[2]);
    // Undo the normalisation x' = (x − mx)/s.
    let s2 = scale * scale;
    let (aa, bb, cc) = (a / s2, b / s2, c / s2);
    let (dd, ee) = (d / scale, e / scale);
    let k = [
        aa,
        bb,
        cc,
        dd - 2.0 * aa * mx - bb * my,
        ee - 2.0 * cc * my - bb * mx,
        f + aa * mx * mx + bb * mx * my + cc * my * my - dd * mx - ee * my,
    ];
    conic_to_ellipse(&k)
}

/// Sampson distance of a point to an ellipse's conic: a first-order
/// approximation of the geometric distance (px).
pub fn sampson_distance(el: &Ellipse, p: [f64; 2]) -> f64 {
    let [a, b, c, d, e, f] = el.conic();
    let (x, y) = (p[0], p[1]);
    let q = a * x * x + b * x * y + c * y * y + d * x + e * y + f;
    let gx = 2.0 * a * x + b * y + d;
    let gy = b * x + 2.0 * c * y + e;
    let g = gx.hypot(gy);
    if g > 0.0 { q.abs() / g } else { f64::INFINITY }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn close(a: f64, b: f64, tol: f64) -> bool {
        (a - b).abs() <= tol * b.abs().max(1.0)
    }

    #[test]
    fn exact_conic_points_recover_the_parameters() -> Result<(), String> {
        for (i, truth) in [
            Ellipse { cx: 645.5, cy: 481.25, a: 210.0, b: 180.0, angle_deg: 33.0 },
            Ellipse { cx: 12.0, cy: -7.0, a: 3.0, b: 1.0, angle_deg: -71.5 },
            Ellipse { cx: 320.0, cy: 240.0, a: 100.0, b: 99.0, angle_deg: 0.0 },
        ]
        .iter()
        .enumerate()
        {
            // A partial arc, unevenly spaced.
            let pts: Vec<[f64; 2]> =
                (0..40).map(|k| truth.point(0.3 + 0.11 * k as f64 + 0.01 * (k * k) as f64 % 0.05)).collect();
            let got = fit_ellipse(&pts).ok_or(format!("case {i}: no fit"))?;
            for (g, t) in [(got.cx, truth.cx), (got.cy, truth.cy), (got.a, truth.a), (got.b, truth.b)] {
                assert!(close(g, t, 1e-6), "case {i}: {got:?} vs {truth:?}");
            }
            assert!((got.angle_deg - truth.angle_deg).abs() < 1e-6, "case {i}: angle {got:?}");
            // Every point lies on the fitted conic.
            assert!(pts.iter().all(|p| sampson_distance(&got, *p) < 1e-6));
        }
        Ok(())
    }

    #[test]
    fn opencv_conventions() {
        // OpenCV's fitEllipse on a horizontal 200x100 ellipse at (50, 60) gives
        // RotatedRect((50, 60), (100, 200), 90).
        let e = Ellipse { cx: 50.0, cy: 60.0, a: 100.0, b: 50.0, angle_deg: 0.0 };
        let pts: Vec<[f64; 2]> = (0..30).map(|k| e.point(k as f64 * 0.2)).collect();
        let fit = fit_ellipse(&pts);
        assert!(fit.is_some());
        if let Some(f) = fit {
            let (c, size, angle) = f.opencv_rotated_rect();
            assert!(close(c[0], 50.0, 1e-9) && close(c[1], 60.0, 1e-9));
            assert!(close(size[0], 100.0, 1e-9) && close(size[1], 200.0, 1e-9));
            assert!((angle - 90.0).abs() < 1e-6);
        }
    }

    #[test]
    fn degenerate_inputs_give_none() {
        assert!(fit_ellipse(&[[0.0, 0.0]; 4]).is_none());
        let line: Vec<[f64; 2]> = (0..20).map(|k| [k as f64, 2.0 * k as f64]).collect();
        assert!(fit_ellipse(&line).is_none());
        assert!(fit_ellipse(&[[f64::NAN, 1.0]; 10]).is_none());
    }

    proptest! {
        #[test]
        fn noisy_points_fit_near_the_truth(cx in -500.0f64..500.0, cy in -500.0f64..500.0, a in 20.0f64..300.0,
                                          ratio in 0.3f64..1.0, angle in -89.0f64..89.0, seed in 0u64..1000) {
            let truth = Ellipse { cx, cy, a, b: a * ratio, angle_deg: angle };
            let mut s = seed.wrapping_mul(6364136223846793005).wrapping_add(1);
            let pts: Vec<[f64; 2]> = (0..120).map(|k| {
                s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
                let n = ((s >> 33) as f64 / (1u64 << 31) as f64 - 0.5) * 0.2;
                let p = truth.point(k as f64 * std::f64::consts::TAU / 120.0);
                [p[0] + n, p[1] - n]
            }).collect();
            let got = fit_ellipse(&pts);
            prop_assert!(got.is_some());
            if let Some(g) = got {
                prop_assert!((g.cx - cx).abs() < 0.1 && (g.cy - cy).abs() < 0.1);
                prop_assert!((g.a - truth.a).abs() < 0.2 && (g.b - truth.b).abs() < 0.2);
            }
        }
    }
}
