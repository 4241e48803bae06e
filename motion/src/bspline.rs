//! B-spline curves in 3-D, after Ge et al., "A Efficient System based on
//! Model Segmentation for Weld Seam Grinding Robot", §4.1 (Eq. 5–7): `C(u) =
//! Σ N_{i,k}(u) P_i`, `0 ≤ u ≤ 1`, the basis by the Cox–de Boor recursion
//! (Eq. 6–7), evaluated as Piegl & Tiller's *The NURBS Book* does
//! (FindSpan, BasisFuns: A2.1–A2.2).
//!
//! [`BSpline::interpolate`] is the global interpolation of The NURBS Book
//! §9.2.1 (A9.1): chord-length parameters, knots by averaging, a clamped
//! curve of degree `p` (cubic by default) through every point. A cubic with
//! simple interior knots is C2 everywhere: [`BSpline::continuity_jumps`]
//! measures the jumps of `C`, `C'`, `C''` across the interior knots
//! numerically (the polynomial pieces on either side evaluated at the knot),
//! the check the grinding path is held to.
//!
//! Contract: knots non-decreasing, clamped (`degree + 1` equal knots at each
//! end), `knots.len() = control.len() + degree + 1`; `u` outside the domain is
//! clamped to it. Fewer points than `degree + 1` lower the degree to
//! `points - 1`; fewer than two points, repeated points (a zero chord) or a
//! singular system are errors.

use nalgebra::{DMatrix, DVector, Vector3};

use crate::{MotionError, Result};

/// The default degree: cubic, so that the path is C2.
pub const CUBIC: usize = 3;
/// Highest supported degree.
pub const MAX_DEGREE: usize = 7;
/// Shortest chord between consecutive interpolated points, mm.
pub const MIN_CHORD_MM: f64 = 1e-9;

/// A clamped B-spline curve in 3-D.
#[derive(Debug, Clone, PartialEq)]
pub struct BSpline {
    degree: usize,
    knots: Vec<f64>,
    control: Vec<Vector3<f64>>,
}

/// An interpolating spline and the parameters of its points.
#[derive(Debug, Clone, PartialEq)]
pub struct Interpolant {
    /// The curve.
    pub curve: BSpline,
    /// `u` of each interpolated point (chord length, 0 to 1).
    pub params: Vec<f64>,
}

/// Largest jumps of `C`, `C'` and `C''` across the interior knots.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize)]
pub struct Jumps {
    /// `|C(u⁺) − C(u⁻)|`, mm.
    pub position: f64,
    /// `|C'(u⁺) − C'(u⁻)| / |C'(u)|` (relative).
    pub first: f64,
    /// `|C''(u⁺) − C''(u⁻)| / max |C''|` over the knots (relative; 0 for a straight curve).
    pub second: f64,
}

impl BSpline {
    /// A curve from its parts; the error names the part at fault.
    pub fn new(degree: usize, knots: Vec<f64>, control: Vec<Vector3<f64>>) -> Result<Self> {
        if degree > MAX_DEGREE {
            return Err(MotionError::param("degree", format!("{degree}; expected at most {MAX_DEGREE}")));
        }
        if control.len() < degree + 1 {
            return Err(MotionError::param(
                "control",
                format!("{} points; a degree-{degree} curve needs at least {}", control.len(), degree + 1),
            ));
        }
        if knots.len() != control.len() + degree + 1 {
            return Err(MotionError::param(
                "knots",
                format!("{} knots; expected control points + degree + 1 = {}", knots.len(), control.len() + degree + 1),
            ));
        }
        if knots.iter().any(|k| !k.is_finite()) || knots.windows(2).any(|w| w[1] < w[0]) {
            return Err(MotionError::param("knots", "expected finite, non-decreasing knots"));
        }
        let (first, last) = (knots[0], knots[knots.len() - 1]);
        let clamped = knots[..=degree].iter().all(|k| *k == first)
            && knots[knots.len() - 1 - degree..].iter().all(|k| *k == last);
        if !clamped || !(last > first) {
            return Err(MotionError::param(
                "knots",
                format!("expected {} equal knots at each end of a non-empty domain", degree + 1),
            ));
        }
        if control.iter().any(|p| !p.iter().all(|x| x.is_finite())) {
            return Err(MotionError::param("control", "expected finite control points"));
        }
        Ok(Self { degree, knots, control })
    }

    /// The global interpolant of `points` (module doc) of degree `degree`
    /// (lowered to `points - 1` when there are fewer points).
    pub fn interpolate(points: &[Vector3<f64>], degree: usize) -> Result<Interpolant> {
        if points.len() < 2 {
            return Err(MotionError::input("spline points", format!("{} points; expected at least 2", points.len())));
        }
        if degree == 0 || degree > MAX_DEGREE {
            return Err(MotionError::param("degree", format!("{degree}; expected 1..={MAX_DEGREE}")));
        }
        let p = degree.min(points.len() - 1);
        let chords: Vec<f64> = points.windows(2).map(|w| (w[1] - w[0]).norm()).collect();
        if let Some(k) = chords.iter().position(|c| !(*c > MIN_CHORD_MM)) {
            return Err(MotionError::input(
                format!("spline points {k} and {}", k + 1),
                "coincide (or are not finite); expected distinct points",
            ));
        }
        let total: f64 = chords.iter().sum();
        let mut params = Vec::with_capacity(points.len());
        let mut acc = 0.0;
        params.push(0.0);
        for c in &chords {
            acc += c;
            params.push(acc / total);
        }
        if let Some(last) = params.last_mut() {
            *last = 1.0;
        }
        let n = points.len() - 1;
        let mut knots = vec![0.0; p + 1];
        for j in 1..=n.saturating_sub(p) {
            knots.push(params[j..j + p].iter().sum::<f64>() / p as f64);
        }
        knots.extend(std::iter::repeat_n(1.0, p + 1));
        let probe = Self { degree: p, knots, control: points.to_vec() };
        let mut a = DMatrix::<f64>::zeros(n + 1, n + 1);
        let mut basis = vec![0.0; p + 1];
        for (k, &u) in params.iter().enumerate() {
            let span = probe.find_span(u);
            probe.basis(span, u, &mut basis);
            for (j, b) in basis.iter().enumerate() {
                a[(k, span - p + j)] = *b;
            }
        }
        let lu = a.lu();
        let mut control = vec![Vector3::zeros(); n + 1];
        for axis in 0..3 {
            let rhs = DVector::from_iterator(n + 1, points.iter().map(|q| q[axis]));
            let sol = lu
                .solve(&rhs)
                .ok_or_else(|| MotionError::input("spline points", "the interpolation system is singular"))?;
            for (c, x) in control.iter_mut().zip(sol.iter()) {
                c[axis] = *x;
            }
        }
        Ok(Interpolant { curve: Self::new(p, probe.knots, control)?, params })
    }

    /// The degree.
    pub fn degree(&self) -> usize {
        self.degree
    }

    /// The knot vector.
    pub fn knots(&self) -> &[f64] {
        &self.knots
    }

    /// The control points.
    pub fn control(&self) -> &[Vector3<f64>] {
        &self.control
    }

    /// The parameter domain `[u_p, u_{m-p}]`.
    pub fn domain(&self) -> (f64, f64) {
        (self.knots[self.degree], self.knots[self.control.len()])
    }

    /// The distinct interior knots.
    pub fn interior_knots(&self) -> Vec<f64> {
        let (lo, hi) = self.domain();
        let mut out: Vec<f64> = Vec::new();
        for &k in &self.knots {
            if k > lo && k < hi && out.last() != Some(&k) {
                out.push(k);
            }
        }
        out
    }

    /// The knot span of `u` (A2.1): `u_span ≤ u < u_{span+1}`, the last span at the end.
    pub fn find_span(&self, u: f64) -> usize {
        let n = self.control.len() - 1;
        let (lo, hi) = self.domain();
        let u = u.clamp(lo, hi);
        if u >= self.knots[n + 1] {
            return n;
        }
        // The last knot index `i` in [p, n] with knots[i] <= u.
        let slice = &self.knots[self.degree..=n + 1];
        let i = slice.partition_point(|k| *k <= u);
        (self.degree + i.saturating_sub(1)).min(n)
    }

    /// The `degree + 1` non-zero basis functions at `u` in `span` (A2.2,
    /// Eq. 6–7), written into `out` (which must hold `degree + 1` values).
    pub fn basis(&self, span: usize, u: f64, out: &mut [f64]) {
        let p = self.degree;
        let mut left = [0.0; MAX_DEGREE + 1];
        let mut right = [0.0; MAX_DEGREE + 1];
        if let Some(first) = out.first_mut() {
            *first = 1.0;
        }
        for j in 1..=p.min(out.len().saturating_sub(1)) {
            left[j] = u - self.knots[span + 1 - j];
            right[j] = self.knots[span + j] - u;
            let mut saved = 0.0;
            for r in 0..j {
                let den = right[r + 1] + left[j - r];
                let temp = if den != 0.0 { out[r] / den } else { 0.0 };
                out[r] = saved + right[r + 1] * temp;
                saved = left[j - r] * temp;
            }
            out[j] = saved;
        }
    }

    /// The point at `u` (clamped to the domain).
    pub fn eval(&self, u: f64) -> Vector3<f64> {
        let (lo, hi) = self.domain();
        let u = u.clamp(lo, hi);
        self.eval_piece(self.find_span(u), u)
    }

    /// The derivative curve `C'(u)`, of degree `degree - 1` (a constant zero
    /// curve for degree 0).
    pub fn derivative(&self) -> BSpline {
        let p = self.degree;
        if p == 0 {
            return Self {
                degree: 0,
                knots: vec![self.knots[0], self.knots[self.knots.len() - 1]],
                control: vec![Vector3::zeros()],
            };
        }
        let control = (0..self.control.len() - 1)
            .map(|i| {
                let den = self.knots[i + p + 1] - self.knots[i + 1];
                if den > 0.0 { (self.control[i + 1] - self.control[i]) * (p as f64 / den) } else { Vector3::zeros() }
            })
            .collect();
        Self { degree: p - 1, knots: self.knots[1..self.knots.len() - 1].to_vec(), control }
    }

    /// The polynomial piece of knot span `span` evaluated at `u` (also
    /// outside the span: a one-sided limit at its ends).
    pub fn eval_piece(&self, span: usize, u: f64) -> Vector3<f64> {
        let p = self.degree;
        let span = span.clamp(p, self.control.len() - 1);
        let mut basis = [0.0; MAX_DEGREE + 1];
        self.basis(span, u, &mut basis[..=p]);
        let mut c = Vector3::zeros();
        for (j, b) in basis[..=p].iter().enumerate() {
            c += self.control[span - p + j] * *b;
        }
        c
    }

    /// The spans left and right of an interior knot value `k`.
    fn sides(&self, k: f64) -> (usize, usize) {
        let right = self.find_span(k);
        let left = self.knots.iter().rposition(|x| *x < k).unwrap_or(self.degree);
        (left, right)
    }

    /// The jumps of `C`, `C'`, `C''` across the interior knots: each side's
    /// polynomial piece evaluated at the knot itself (the one-sided limits),
    /// compared numerically (module doc).
    pub fn continuity_jumps(&self) -> Jumps {
        let d1 = self.derivative();
        let d2 = d1.derivative();
        let knots = self.interior_knots();
        let limits = |c: &BSpline, k: f64| {
            let (l, r) = c.sides(k);
            (c.eval_piece(l, k), c.eval_piece(r, k))
        };
        let scale2 = knots
            .iter()
            .map(|&k| {
                let (a, b) = limits(&d2, k);
                a.norm().max(b.norm())
            })
            .fold(0.0, f64::max);
        let mut j = Jumps::default();
        for &k in &knots {
            let (a, b) = limits(self, k);
            j.position = j.position.max((b - a).norm());
            let (a, b) = limits(&d1, k);
            j.first = j.first.max((b - a).norm() / a.norm().max(b.norm()).max(MIN_CHORD_MM));
            if scale2 > MIN_CHORD_MM {
                let (a, b) = limits(&d2, k);
                j.second = j.second.max((b - a).norm() / scale2);
            }
        }
        j
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    type TestResult = std::result::Result<(), Box<dyn std::error::Error>>;

    /// The Cox–de Boor recursion of Eq. 6–7 as written, the reference for A2.2.
    fn cox_de_boor(i: usize, k: usize, u: f64, knots: &[f64]) -> f64 {
        if k == 0 {
            let last = knots.iter().rposition(|x| *x < knots[knots.len() - 1]).unwrap_or(0);
            let inside = knots[i] <= u && u < knots[i + 1];
            // The end of the domain belongs to the last non-empty span.
            return if inside || (i == last && u == knots[knots.len() - 1]) { 1.0 } else { 0.0 };
        }
        let a = if knots[i + k] > knots[i] { (u - knots[i]) / (knots[i + k] - knots[i]) } else { 0.0 };
        let b = if knots[i + k + 1] > knots[i + 1] {
            (knots[i + k + 1] - u) / (knots[i + k + 1] - knots[i + 1])
        } else {
            0.0
        };
        a * cox_de_boor(i, k - 1, u, knots) + b * cox_de_boor(i + 1, k - 1, u, knots)
    }

    fn circle_points(n: usize, r: f64) -> Vec<Vector3<f64>> {
        (0..n)
            .map(|k| {
                let t = 1.2 * k as f64 / (n - 1) as f64;
                Vector3::new(r * t.cos(), r * t.sin(), 3.0 * t)
            })
            .collect()
    }

    #[test]
    fn interpolation_passes_through_the_points_and_is_c2() -> TestResult {
        let pts = circle_points(9, 200.0);
        let it = BSpline::interpolate(&pts, CUBIC)?;
        assert_eq!(it.curve.degree(), 3);
        for (q, u) in pts.iter().zip(&it.params) {
            assert!((it.curve.eval(*u) - q).norm() < 1e-9);
        }
        let j = it.curve.continuity_jumps();
        assert!(j.position < 1e-9 && j.first < 1e-9 && j.second < 1e-9, "{j:?}");
        // A quadratic has C'' jumps at its knots: the check can fail.
        let q = BSpline::interpolate(&pts, 2)?;
        assert!(q.curve.continuity_jumps().second > 1e-3);
        // Points on a circle of 200 mm, 30 mm apart: the interpolant stays within 5 µm of it.
        let worst = (0..=400)
            .map(|k| {
                let c = it.curve.eval(k as f64 / 400.0);
                ((c.x * c.x + c.y * c.y).sqrt() - 200.0).abs()
            })
            .fold(0.0, f64::max);
        assert!(worst < 5e-3, "{worst}");
        Ok(())
    }

    #[test]
    fn the_derivative_matches_finite_differences() -> TestResult {
        let it = BSpline::interpolate(&circle_points(7, 50.0), CUBIC)?;
        let d = it.curve.derivative();
        for k in 1..20 {
            let u = k as f64 / 20.0;
            let h = 1e-6;
            let fd = (it.curve.eval(u + h) - it.curve.eval(u - h)) / (2.0 * h);
            assert!((fd - d.eval(u)).norm() < 1e-4 * fd.norm().max(1.0));
        }
        Ok(())
    }

    #[test]
    fn few_or_repeated_points_and_bad_parts() -> TestResult {
        let two = BSpline::interpolate(&[Vector3::zeros(), Vector3::x()], CUBIC)?;
        assert_eq!(two.curve.degree(), 1);
        assert!((two.curve.eval(0.25) - Vector3::x() * 0.25).norm() < 1e-12);
        assert!(BSpline::interpolate(&[Vector3::zeros()], CUBIC).is_err());
        let e = BSpline::interpolate(&[Vector3::zeros(), Vector3::x(), Vector3::x()], CUBIC);
        assert!(e.is_err_and(|e| e.to_string().contains("coincide")));
        assert!(BSpline::new(3, vec![0.0, 0.0, 0.0, 0.0, 1.0, 1.0, 1.0], vec![Vector3::zeros(); 4]).is_err());
        assert!(BSpline::new(1, vec![0.0, 1.0, 0.5, 1.0], vec![Vector3::zeros(); 2]).is_err());
        Ok(())
    }

    proptest! {
        /// A2.2 equals the recursion of Eq. 6–7 on random clamped knot vectors.
        #[test]
        fn basis_matches_the_recursion(inner in proptest::collection::vec(0.01f64..0.99, 0..6), p in 1usize..4, u in 0.0f64..=1.0) {
            let mut inner = inner;
            inner.sort_by(f64::total_cmp);
            let mut knots = vec![0.0; p + 1];
            knots.extend(&inner);
            knots.extend(std::iter::repeat_n(1.0, p + 1));
            let n = knots.len() - p - 1;
            let s = BSpline { degree: p, knots: knots.clone(), control: vec![Vector3::zeros(); n] };
            let span = s.find_span(u);
            let mut b = vec![0.0; p + 1];
            s.basis(span, u, &mut b);
            for i in 0..n {
                let want = cox_de_boor(i, p, u, &knots);
                let got = if i + p >= span && i <= span { b[i + p - span] } else { 0.0 };
                prop_assert!((want - got).abs() < 1e-9, "i {i} want {want} got {got}");
            }
        }
    }
}
