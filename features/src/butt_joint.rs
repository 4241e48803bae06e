//! Butt-joint misalignment and gap from a laser stripe, the geometric
//! baseline of the LPG paper's pre-welding inspection (papers/lpg-vessel-cnn-cruz2020.txt
//! §2.2: the paper classifies alignment with a CNN at a 1.0 mm threshold).
//!
//! Method (weldsight's): the sub-pixel ridge stripe is triangulated into the
//! cross-section; the joint is the split of the section where one quadratic
//! wall plus a step leaves the least residual (found in O(n) with prefix sums
//! of moments, after the outliers of [`crate::section::drop_outliers`] are
//! gone), which lands in the stripe's gap at an open joint and at the step
//! at a closed one. When glare saturates most of that gap, the capture fails:
//! the edges are not in the image. The two plates then get one robust
//! (Tukey) wall (offset, slope, curvature) with a step between them, fitted
//! away from their rounded edges (one quadratic per plate when a side is too
//! short); each edge is located to a fraction of a column where the stripe's
//! ridge response falls to half the plate's typical response. The
//! misalignment is the step at the joint centre, along the wall's normal; the
//! gap is the distance between the edges along the stripe.
//!
//! Contract: millimetres; `misalignment_mm` positive when the plate at larger
//! `u` is higher (closer to the camera), as in FORMATS.md; `gap_mm` ≥ 0.

use crate::fit::{
    Polynomial, cholesky3, fit_quadratic_step_robust, fit_side_robust, forward3, quadratic_step_variance,
};
use crate::image::{FULL_SCALE, GrayImage};
use crate::section::{SectionPoint, StrayScratch, StripeGeometry, stripe_section};
use crate::stats::autocorrelation_time;
use crate::stripe::{RidgeParams, Stripe, StripeScratch, extract_stripe};
use crate::{FeatureError, Result};

/// The paper's misalignment threshold (mm): at or above it the joint is misaligned.
pub const MISALIGNMENT_THRESHOLD_MM: f64 = 1.0;
/// Plate surface fitted on each side of the joint (mm).
pub const DEFAULT_FIT_SPAN_MM: f64 = 20.0;
/// Points this close to a plate edge (mm) are left out of its fit (edge rounding).
pub const DEFAULT_EDGE_MARGIN_MM: f64 = 0.6;
/// Fewest stripe points on each side of a candidate joint (a plate seen over
/// less than ~4 mm cannot be fitted).
const MIN_SPLIT_POINTS: usize = 40;
/// Fewest stripe points each plate must have.
const MIN_POINTS_PER_PLATE: usize = 12;
/// Stripe columns per independent sample of the plate noise where it cannot
/// be measured from the residuals (speckle moves the stripe centre in runs
/// of neighbouring columns).
const DEFAULT_CORRELATION_COLUMNS: f64 = 6.0;
/// Longest lag (columns) of the residuals' autocorrelation.
const MAX_CORRELATION_LAG: usize = 40;
/// What the wall model, the stripe's sub-pixel centre and the step's
/// definition leave beyond the fit's noise (mm, one sigma), added in
/// quadrature to the uncertainty. Measured: on simulated joints without any
/// nuisance the errors exceed the fit's noise by about this much
/// (seed 55001, 400 joints; checked on other seeds and shift 1,
/// docs/RESULTS.md).
pub const MODEL_SD_MM: f64 = 0.012;
/// The part of that model error that grows with the step (a fraction of
/// |misalignment|, one sigma).
pub const MODEL_RELATIVE_SD: f64 = 0.003;
/// Standard deviation at the end of a separately fitted plate over that of
/// its mean (a line or quadratic extrapolated to the joint).
const SEPARATE_FIT_END_FACTOR: f64 = 2.0;
/// Reweighting iterations of the shared-wall step fit.
const SHARED_FIT_ITERATIONS: usize = 6;
/// A stripe gap this close (columns) to the least-squares split is the joint.
const SNAP_COLUMNS: f64 = 12.0;
/// Points near an edge whose median response is the plate's typical response.
const EDGE_TYPICAL_POINTS: usize = 40;
/// The edge is where the response falls to this fraction of the plate's typical response.
const EDGE_RESPONSE_FRACTION: f32 = 0.5;
/// A pixel at or above this fraction of full scale is saturated (glare).
const GLARE_LEVEL: f64 = 0.97;
/// A joint whose stripe gap is saturated along more than this fraction is
/// not measured: glare hides its edges.
const MAX_WASHED_OUT_FRACTION: f64 = 0.5;

/// The paper's two classes (serialised `aligned` / `misaligned`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum JointLabel {
    /// |misalignment| below the threshold.
    Aligned,
    /// |misalignment| at or above the threshold.
    Misaligned,
}

impl JointLabel {
    /// The class for a misalignment and threshold.
    pub fn from_misalignment(m: f64, threshold_mm: f64) -> Self {
        if m.abs() < threshold_mm { Self::Aligned } else { Self::Misaligned }
    }

    /// `aligned` or `misaligned`.
    pub fn as_str(&self) -> &'static str {
        match self {
            Self::Aligned => "aligned",
            Self::Misaligned => "misaligned",
        }
    }
}

/// Parameters of [`measure_joint`].
#[derive(Debug, Clone, PartialEq)]
pub struct JointParams {
    /// Stripe extraction.
    pub ridge: RidgeParams,
    /// Label threshold (mm).
    pub threshold_mm: f64,
    /// Plate span fitted on each side (mm).
    pub fit_span_mm: f64,
    /// Edge zone left out of the plate fits (mm).
    pub edge_margin_mm: f64,
}

impl Default for JointParams {
    fn default() -> Self {
        Self {
            ridge: RidgeParams::default(),
            threshold_mm: MISALIGNMENT_THRESHOLD_MM,
            fit_span_mm: DEFAULT_FIT_SPAN_MM,
            edge_margin_mm: DEFAULT_EDGE_MARGIN_MM,
        }
    }
}

impl JointParams {
    /// Checks every knob.
    pub fn validate(&self) -> Result<()> {
        self.ridge.validate()?;
        if !(self.threshold_mm > 0.0 && self.threshold_mm < 50.0) {
            return Err(FeatureError::param("threshold_mm", format!("expected (0, 50) mm, got {}", self.threshold_mm)));
        }
        if !(self.fit_span_mm > 1.0 && self.fit_span_mm < 200.0) {
            return Err(FeatureError::param("fit_span_mm", format!("expected (1, 200) mm, got {}", self.fit_span_mm)));
        }
        if !(self.edge_margin_mm >= 0.0 && self.edge_margin_mm < 10.0) {
            return Err(FeatureError::param(
                "edge_margin_mm",
                format!("expected [0, 10) mm, got {}", self.edge_margin_mm),
            ));
        }
        Ok(())
    }
}

/// A measured joint.
#[derive(Debug, Clone, PartialEq)]
pub struct JointMeasurement {
    /// Signed step between the plates (mm), + when the right plate is higher.
    pub misalignment_mm: f64,
    /// Standard uncertainty of `misalignment_mm` (mm, one sigma): the step's
    /// standard error from the plate fit's residuals (their correlation
    /// along the stripe measured in each capture) and [`MODEL_SD_MM`],
    /// [`MODEL_RELATIVE_SD`] for what the wall model leaves, in quadrature. A joint within about two of them of the
    /// threshold deserves a second look.
    pub misalignment_uncertainty_mm: f64,
    /// Root opening (mm).
    pub gap_mm: f64,
    /// The class at the threshold.
    pub label: JointLabel,
    /// Joint centre in the image `[u, v]`.
    pub joint_px: [f64; 2],
    /// Left and right plate edge in the cross-section `[s, z]` (mm).
    pub edges_mm: [[f64; 2]; 2],
    /// Robust residual scale of each plate fit (mm).
    pub plate_noise_mm: [f64; 2],
    /// Stripe points used.
    pub stripe_points: usize,
    /// Gaps in the stripe, `[first, last]` column.
    pub gaps: Vec<[usize; 2]>,
}

/// Buffers reused across frames.
#[derive(Debug, Clone, Default)]
pub struct JointScratch {
    stripe: Stripe,
    stripe_scratch: StripeScratch,
    points: Vec<SectionPoint>,
    xy: Vec<[f64; 2]>,
    side: Vec<[f64; 2]>,
    weights: Vec<f64>,
    moments: Vec<[f64; 9]>,
    stray: StrayScratch,
}

impl JointScratch {
    /// Empty buffers.
    pub fn new() -> Self {
        Self::default()
    }

    /// The stripe points of the last measured section, in stripe order
    /// (image `u`, `v` and section `s`, `z`); what an overlay draws.
    pub fn section_points(&self) -> &[SectionPoint] {
        &self.points
    }
}

/// Measures the joint in one capture.
pub fn measure_joint(
    img: &GrayImage,
    geo: &StripeGeometry,
    p: &JointParams,
    s: &mut JointScratch,
) -> Result<JointMeasurement> {
    p.validate()?;
    geo.check_size(img.width(), img.height())?;
    extract_stripe(img, &p.ridge, &mut s.stripe_scratch, &mut s.stripe)?;
    stripe_section(&s.stripe.centres, geo, 2 * MIN_POINTS_PER_PLATE, &mut s.points, &mut s.xy, &mut s.stray)?;
    let split = snap_to_gap(&s.points, best_split(&s.points, &mut s.moments)?);
    let (left, right) = s.points.split_at(split + 1);
    let (Some(last_l), Some(first_r)) = (left.last(), right.first()) else {
        return Err(FeatureError::not_found("butt joint", "the stripe does not split into two plates"));
    };
    // Edges to a fraction of a column from the ridge response.
    let open = first_r.u - last_l.u > 1.5;
    // A stripe gap at the joint that glare washes out hides the plate edges:
    // its width is the glare's, not the root opening's.
    let washed = washed_out_fraction(img, last_l, first_r);
    if washed > MAX_WASHED_OUT_FRACTION {
        return Err(FeatureError::not_found(
            "butt joint",
            format!(
                "glare hides the joint: the image is saturated along {:.0} % of the stripe gap at columns {:.0}-{:.0}, \
                 so the plate edges and the gap cannot be seen",
                100.0 * washed,
                last_l.u,
                first_r.u
            ),
        ));
    }
    let (edge_l, edge_r) = if open {
        (edge(left, &s.stripe, -1.0), edge(right, &s.stripe, 1.0))
    } else {
        let mid = 0.5 * (last_l.s + first_r.s);
        (mid, mid)
    };
    let joint_s = 0.5 * (edge_l + edge_r);
    let margin = p.edge_margin_mm;
    // The step: one robust fit of both plates with a shared wall (offset,
    // slope, curvature) and a step term, so neither plate's curvature is
    // extrapolated on its own across the joint. Two separate plate fits are
    // the fallback when one side is too short for it.
    let (step, slope, heights, noise, step_sd) = match shared_wall_step(
        left,
        right,
        [edge_l, edge_r],
        joint_s,
        [margin, p.fit_span_mm],
        &mut s.side,
        &mut s.weights,
    ) {
        Some((beta, scale, split)) => {
            let wall = |x: f64| beta[0] + beta[1] * x + beta[2] * x * x;
            let (xl, xr) = (edge_l - joint_s, edge_r - joint_s);
            let n = s.side.len();
            let var = quadratic_step_variance(&s.side, split, &s.weights).unwrap_or(f64::INFINITY);
            let tau = residual_correlation(s.weights.get(n..2 * n).unwrap_or(&[]), split);
            (beta[3], beta[1], [wall(xl), wall(xr) + beta[3]], [scale, scale], scale * (tau * var).sqrt())
        }
        None => {
            let (fl, nl) = plate(left, edge_l - p.fit_span_mm, edge_l - margin, &mut s.side, &mut s.weights)?;
            let nl_points = s.side.len();
            let (fr, nr) = plate(right, edge_r + margin, edge_r + p.fit_span_mm, &mut s.side, &mut s.weights)?;
            let nr_points = s.side.len();
            let step = fr.at(joint_s) - fl.at(joint_s);
            // Each plate's own fit extrapolated to the joint: the end of a
            // fitted span has about [`SEPARATE_FIT_END_FACTOR`]² times the
            // variance of its mean.
            let var = nl * nl / nl_points.max(1) as f64 + nr * nr / nr_points.max(1) as f64;
            let sd = SEPARATE_FIT_END_FACTOR * (DEFAULT_CORRELATION_COLUMNS * var).sqrt();
            (step, 0.5 * (fl.slope(joint_s) + fr.slope(joint_s)), [fl.at(edge_l), fr.at(edge_r)], [nl, nr], sd)
        }
    };
    let misalignment = step / (1.0 + slope * slope).sqrt();
    let model_sd = MODEL_SD_MM.hypot(MODEL_RELATIVE_SD * misalignment);
    let uncertainty = (step_sd * step_sd / (1.0 + slope * slope) + model_sd * model_sd).sqrt();
    let gap = ((edge_r - edge_l) * (1.0 + slope * slope).sqrt()).max(0.0);
    if !(misalignment.is_finite() && gap.is_finite() && uncertainty.is_finite()) {
        return Err(FeatureError::not_found("butt joint", "the plate fits did not converge"));
    }
    let joint_px = [0.5 * (last_l.u + first_r.u), 0.5 * (last_l.v + first_r.v)];
    Ok(JointMeasurement {
        misalignment_mm: misalignment,
        misalignment_uncertainty_mm: uncertainty,
        gap_mm: gap,
        label: JointLabel::from_misalignment(misalignment, p.threshold_mm),
        joint_px,
        edges_mm: [[edge_l, -heights[0]], [edge_r, -heights[1]]],
        plate_noise_mm: noise,
        stripe_points: s.points.len(),
        gaps: s.stripe.gaps.clone(),
    })
}

/// How many neighbouring stripe columns count as one independent sample of
/// the plate noise: the autocorrelation time of the fit's residuals (in
/// stripe order, left plate then right), each plate's series on its own,
/// averaged by length. Speckle of another sensor or optics correlates over
/// another number of columns; this reads it off each capture.
fn residual_correlation(resid: &[f64], split: usize) -> f64 {
    let (l, r) = resid.split_at(split.min(resid.len()));
    let n = (l.len() + r.len()).max(1) as f64;
    let tau = (autocorrelation_time(l, MAX_CORRELATION_LAG) * l.len() as f64
        + autocorrelation_time(r, MAX_CORRELATION_LAG) * r.len() as f64)
        / n;
    tau.max(1.0)
}

/// Index of the last point of the left plate: the split where one quadratic
/// wall plus a step leaves the least squared residual.
pub(crate) fn best_split(points: &[SectionPoint], m: &mut Vec<[f64; 9]>) -> Result<usize> {
    let n = points.len();
    let s0 = points.iter().map(|q| q.s).sum::<f64>() / n as f64;
    // Prefix sums of 1, x, x², x³, x⁴, y, xy, x²y, y² (x centred, y = height up).
    m.clear();
    m.push([0.0; 9]);
    let mut acc = [0.0; 9];
    for q in points {
        let (x, y) = (q.s - s0, -q.z);
        let x2 = x * x;
        let terms = [1.0, x, x2, x2 * x, x2 * x2, y, x * y, x2 * y, y * y];
        for (a, t) in acc.iter_mut().zip(terms) {
            *a += t;
        }
        m.push(acc);
    }
    let t = acc;
    let too_few = || FeatureError::not_found("butt joint", "too few stripe points on one side");
    // Cost of one wall (quadratic) plus a step after point i. Its 4×4 normal
    // equations [[G, r], [rᵀ, r₀]] share the wall block G (the totals of 1,
    // x, …, x⁴) at every split; only r, the right part's sums of 1, x, x²,
    // and its sum of y change. With G = L·Lᵀ factored once, z = L⁻¹·r and
    // y = L⁻¹·(Σy, Σxy, Σx²y), the residual is
    //   Σy² − y·y − (r_y − z·y)² / (r₀ − z·z),
    // the last pivot of the 4×4 Cholesky, without factoring it per split.
    let l = cholesky3([[t[0], t[1], t[2]], [t[1], t[2], t[3]], [t[2], t[3], t[4]]]).ok_or_else(too_few)?;
    let y = forward3(&l, [t[5], t[6], t[7]]);
    let wall_cost = t[8] - (y[0] * y[0] + y[1] * y[1] + y[2] * y[2]);
    let mut best = (f64::INFINITY, None);
    for i in MIN_SPLIT_POINTS - 1..n.saturating_sub(MIN_SPLIT_POINTS) {
        let Some(left) = m.get(i + 1) else { continue };
        let r = |k: usize| t[k] - left[k];
        let z = forward3(&l, [r(0), r(1), r(2)]);
        let pivot = r(0) - (z[0] * z[0] + z[1] * z[1] + z[2] * z[2]);
        if !(pivot > 1e-12) {
            continue;
        }
        let e = r(5) - (z[0] * y[0] + z[1] * y[1] + z[2] * y[2]);
        let cost = wall_cost - e * e / pivot;
        if cost < best.0 {
            best = (cost, Some(i));
        }
    }
    best.1.ok_or_else(too_few)
}

/// Moves the split into the widest stripe gap within [`SNAP_COLUMNS`] of it:
/// the least-squares split can land a few columns off an open joint, where
/// the rounded plate edges bend the stripe.
pub(crate) fn snap_to_gap(points: &[SectionPoint], split: usize) -> usize {
    let split_u = points.get(split).map_or(0.0, |q| q.u);
    let mut best = (1.5, split);
    for (i, pair) in points.windows(2).enumerate() {
        let (a, b) = (pair[0].u, pair[1].u);
        let missing = b - a;
        let near = (a - split_u).abs().min((b - split_u).abs()) <= SNAP_COLUMNS;
        if near && missing > best.0 {
            best = (missing, i);
        }
    }
    best.1
}

/// Fraction of the columns strictly between two stripe points where the
/// image is saturated ([`GLARE_LEVEL`]) on the line joining them: 0 when
/// they are adjacent columns.
fn washed_out_fraction(img: &GrayImage, a: &SectionPoint, b: &SectionPoint) -> f64 {
    let (u0, u1) = (a.u.floor() as i64 + 1, b.u.ceil() as i64 - 1);
    if u1 < u0 || b.u - a.u < 1e-9 {
        return 0.0;
    }
    let level = (GLARE_LEVEL * f64::from(FULL_SCALE)) as u16;
    let (mut total, mut washed) = (0usize, 0usize);
    for u in u0..=u1 {
        let v = a.v + (b.v - a.v) * (u as f64 - a.u) / (b.u - a.u);
        if u < 0 || !(v >= 0.0) {
            continue;
        }
        if let Some(px) = img.get(u as usize, v.round() as usize) {
            total += 1;
            washed += usize::from(px >= level);
        }
    }
    if total == 0 { 0.0 } else { washed as f64 / total as f64 }
}

/// Edge of a plate along `s`: `dir` −1 for the left plate (edge at its end),
/// +1 for the right (edge at its start).
fn edge(plate: &[SectionPoint], stripe: &Stripe, dir: f64) -> f64 {
    let resp = |u: f64| stripe.response.get(u.round() as usize).copied().unwrap_or(0.0);
    // Points from the edge inward.
    let n = plate.len();
    let at = |k: usize| if dir < 0.0 { n.checked_sub(k + 1).and_then(|i| plate.get(i)) } else { plate.get(k) };
    // Typical response of the plate near its edge: the median of 40 points.
    let mut near = [0.0f32; EDGE_TYPICAL_POINTS];
    let mut m = 0;
    for (k, slot) in near.iter_mut().enumerate() {
        if let Some(q) = at(k) {
            *slot = resp(q.u);
            m += 1;
        }
    }
    let near = &mut near[..m];
    near.sort_by(f32::total_cmp);
    let typical = near.get(m / 2).copied().unwrap_or(0.0);
    let half = EDGE_RESPONSE_FRACTION * typical;
    // Walk inward from the edge to the first point at or above half response.
    let Some(k) = (0..n).find(|&k| at(k).is_some_and(|q| resp(q.u) >= half)) else {
        return at(0).map_or(0.0, |q| q.s);
    };
    let (Some(inner), outer) = (at(k), k.checked_sub(1).and_then(at)) else {
        return 0.0;
    };
    let r_in = resp(inner.u);
    // The next column outward: the previous point walked, or the gap (zero response).
    let (r_out, s_out) = match outer {
        Some(o) => (resp(o.u), o.s),
        None => {
            let ds = at(k + 1).map_or(0.1, |q2| inner.s - q2.s);
            (0.0, inner.s + ds)
        }
    };
    let f = if r_in > r_out { f64::from((r_in - half) / (r_in - r_out)).clamp(0.0, 1.0) } else { 0.0 };
    inner.s + (s_out - inner.s) * f
}

/// Robust least squares of `h = a + b·x + c·x² + m·[right plate]` (x from
/// the joint) over each plate's points between `margin` and `span` (mm) from
/// its edge; returns `[a, b, c, m]`, the robust residual scale and the
/// index of the first right-plate row in `rows` (the weights of the fit stay
/// in `w`). The
/// alignment CNN's input levels the section with the same fit
/// ([`crate::align_input`]), so the step it is drawn with is this one.
#[allow(clippy::too_many_arguments)]
pub(crate) fn shared_wall_step(
    left: &[SectionPoint],
    right: &[SectionPoint],
    edges: [f64; 2],
    joint_s: f64,
    [margin, span]: [f64; 2],
    rows: &mut Vec<[f64; 2]>,
    w: &mut Vec<f64>,
) -> Option<([f64; 4], f64, usize)> {
    // Left-plate rows first, then the right plate's from index `split`.
    rows.clear();
    let in_left = |q: &&SectionPoint| q.s >= edges[0] - span && q.s <= edges[0] - margin;
    let in_right = |q: &&SectionPoint| q.s >= edges[1] + margin && q.s <= edges[1] + span;
    rows.extend(left.iter().filter(in_left).map(|q| [q.s - joint_s, -q.z]));
    let split = rows.len();
    rows.extend(right.iter().filter(in_right).map(|q| [q.s - joint_s, -q.z]));
    if split < MIN_POINTS_PER_PLATE || rows.len() - split < MIN_POINTS_PER_PLATE {
        return None;
    }
    fit_quadratic_step_robust(rows, split, SHARED_FIT_ITERATIONS, w).map(|(beta, scale)| (beta, scale, split))
}

fn plate(
    points: &[SectionPoint],
    lo: f64,
    hi: f64,
    side: &mut Vec<[f64; 2]>,
    w: &mut Vec<f64>,
) -> Result<(Polynomial, f64)> {
    side.clear();
    side.extend(points.iter().filter(|q| q.s >= lo && q.s <= hi).map(|q| [q.s, -q.z]));
    if side.len() < MIN_POINTS_PER_PLATE {
        return Err(FeatureError::not_found(
            "plate",
            format!(
                "only {} stripe points between {lo:.1} and {hi:.1} mm; the joint is too close to the image border",
                side.len()
            ),
        ));
    }
    fit_side_robust(side, 8.0, w).ok_or_else(|| FeatureError::not_found("plate", "the plate could not be fitted"))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::Vec3;
    use nalgebra::{DMatrix, DVector};

    /// Residual sum of squares of one quadratic wall plus a step after point
    /// `split`, by an SVD least-squares solve of the design matrix: the
    /// reference for `best_split`'s shared-factor shortcut.
    fn reference_cost(points: &[SectionPoint], split: usize) -> f64 {
        let n = points.len();
        let s0 = points.iter().map(|q| q.s).sum::<f64>() / n as f64;
        let a = DMatrix::from_fn(n, 4, |i, j| {
            let x = points[i].s - s0;
            [1.0, x, x * x, if i > split { 1.0 } else { 0.0 }][j]
        });
        let b = DVector::from_fn(n, |i, _| -points[i].z);
        let beta = a.clone().svd(true, true).solve(&b, 1e-12).unwrap_or_else(|_| DVector::zeros(4));
        (b - a * beta).norm_squared()
    }

    #[test]
    fn best_split_is_the_least_squares_split() -> Result<()> {
        // A curved wall, a step after point `at` and a deterministic ripple
        // of up to 20 µm as noise; the least-squares split of the reference
        // must be found, and for clear steps it is the true one.
        for (at, step) in [(116usize, 0.4), (60, -0.25), (150, 0.05), (100, 0.0)] {
            let points: Vec<SectionPoint> = (0..200)
                .map(|i| {
                    let s = i as f64 * 0.1 - 10.0;
                    let noise = 0.02 * ((i as f64 * 12.9898).sin() * 43_758.545).fract();
                    let z = 70.0 - (0.002 * s * s + 0.01 * s) - if i > at { step } else { 0.0 } + noise;
                    SectionPoint { u: i as f64, v: 0.0, p: Vec3::zeros(), s, z }
                })
                .collect();
            let split = best_split(&points, &mut Vec::new())?;
            let reference = (MIN_SPLIT_POINTS - 1..points.len() - MIN_SPLIT_POINTS)
                .min_by(|&a, &b| reference_cost(&points, a).total_cmp(&reference_cost(&points, b)));
            assert_eq!(Some(split), reference, "step {step} after {at}");
            if step != 0.0 {
                assert_eq!(split, at, "step {step}");
            }
        }
        Ok(())
    }
}
