//! The robust method's toes: a hinge fit per toe, measured where the stripe
//! covers it and estimated across a stripe dropout.
//!
//! A toe is where the added metal's thickness reaches zero: the point where
//! the flank leaves the base metal. Each toe is the hinge `t` of the model
//! `e = 0` on the base side, `e = b1·x + b2·x²` past it (`e` the
//! height above this side's base fit, `x = d − t` the distance past the
//! hinge toward the bead), fitted by least squares: `t` is scanned at
//! [`TOE_COARSE_STEP_MM`] over the search range, then at
//! [`TOE_SCAN_STEP_MM`] around the best and refined by a parabola through
//! the residuals. The quadratic may be concave (parabolic, circular,
//! power-law caps) or convex (a smooth bell's skirt that runs into the plate
//! at 5–10°); the flank forced concave, as before, cut such skirts off and
//! put the toe 0.5–1 mm inside the bead.
//!
//! Where the stripe has a gap wider than [`MEASURED_GAP_MM`] at the toe (a
//! dropout), the hinge is scanned across the gap: the toe is estimated
//! where the base (zero) and the flank fitted past the gap meet, with an
//! uncertainty from the fit's residual profile: the half-width of the range
//! of `t` whose sum of squares is within `noise²` of the best (a one-sigma
//! interval for independent points; speckle correlates neighbouring
//! columns, so it is optimistic by up to about 2×). A toe is refused only
//! when that uncertainty is over the caller's limit or the gap is wider
//! than [`MAX_ESTIMATED_GAP_MM`]. The uncertainty of a toe the stripe covers
//! is the same interval with `COLUMNS_PER_SAMPLE · noise²`.
//!
//! Contract: millimetres along the section; [`Toe::gap_mm`] is 0 when the
//! stripe covers the toe.

use crate::fit::Polynomial;
use crate::{FeatureError, Result};

/// Step of the fine toe scan (mm).
const TOE_SCAN_STEP_MM: f64 = 0.01;
/// Step of the coarse toe scan (mm).
const TOE_COARSE_STEP_MM: f64 = 0.1;
/// Half-range of the toe scan around the guess (mm).
const TOE_SCAN_RANGE_MM: f64 = 0.8;
/// Base metal kept before a toe in its hinge fit (mm).
const HINGE_BASE_MM: f64 = 1.5;
/// The flank is fitted up to this fraction of the crest's height above the
/// toe's own base.
const HINGE_FLANK_FRACTION: f64 = 0.8;
/// A stripe gap wider than this (mm) at a toe makes the toe an estimate
/// across the gap rather than a measurement.
pub(super) const MEASURED_GAP_MM: f64 = 1.0;
/// A gap wider than this (mm) at a toe leaves too little of the flank's
/// foot to estimate the toe from: refused.
pub(super) const MAX_ESTIMATED_GAP_MM: f64 = 4.0;
/// The toe's gap check reaches this far onto the base metal (mm)...
const TOE_GAP_BASE_MM: f64 = 0.3;
/// ...and this far up the flank (mm).
const TOE_GAP_FLANK_MM: f64 = 1.5;
/// Flank kept past the toe guess in its hinge fit (mm).
const FLANK_SPAN_MM: f64 = 3.0;
/// Stripe columns per independent sample (speckle correlates about four).
const COLUMNS_PER_SAMPLE: f64 = 4.0;
/// Fewest points of a hinge fit.
const HINGE_MIN_POINTS: usize = 8;
/// Scan positions of the hinge across a gap (its step grows with the gap).
const GAP_SCAN_POSITIONS: usize = 64;

/// One toe: where it is, the stripe gap it was estimated across, and its uncertainty.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Toe {
    /// Position along the section (mm).
    pub at: f64,
    /// Width of the stripe gap at the toe (mm); 0 when the stripe covers it.
    pub gap_mm: f64,
    /// One-sigma uncertainty of the position (mm).
    pub uncertainty_mm: f64,
}

/// Hinge fit of one toe near `guess`: see the module doc. `sign` is +1 for
/// the left toe (bead at larger s), −1 for the right; `hmax` the crest's
/// height above this base, `noise` the base's noise scale (mm), and
/// `max_uncertainty` the largest uncertainty (mm) a toe is reported with.
#[allow(clippy::too_many_arguments)]
pub(super) fn hinge_toe(
    pts: &[[f64; 2]],
    base: &Polynomial,
    guess: f64,
    hmax: f64,
    sign: f64,
    noise: f64,
    max_uncertainty: f64,
    buf: &mut Vec<[f64; 2]>,
) -> Result<Toe> {
    collect(pts, base, guess, hmax, sign, -(HINGE_BASE_MM + TOE_SCAN_RANGE_MM), TOE_SCAN_RANGE_MM + FLANK_SPAN_MM, buf);
    if buf.len() < HINGE_MIN_POINTS {
        return Err(FeatureError::not_found("weld toe", "too few stripe points near the toe"));
    }
    // Coarse scan over the whole range, then a fine one around the best.
    let mut best = (f64::INFINITY, 0.0);
    let steps = (2.0 * TOE_SCAN_RANGE_MM / TOE_COARSE_STEP_MM).round() as usize;
    let mut coarse = [f64::INFINITY; 32];
    for k in 0..=steps.min(coarse.len() - 1) {
        let t = -TOE_SCAN_RANGE_MM + k as f64 * TOE_COARSE_STEP_MM;
        let e = hinge_sse(buf, t);
        coarse[k] = e;
        if e < best.0 {
            best = (e, t);
        }
    }
    let fine_steps = (2.0 * TOE_COARSE_STEP_MM / TOE_SCAN_STEP_MM).round() as usize;
    let t0 = best.1 - TOE_COARSE_STEP_MM;
    let mut sse = [f64::INFINITY; 64];
    let last = fine_steps.min(sse.len() - 1);
    let mut kbest = 0;
    for k in 0..=last {
        sse[k] = hinge_sse(buf, t0 + k as f64 * TOE_SCAN_STEP_MM);
        if sse[k] < sse[kbest] {
            kbest = k;
        }
    }
    let mut t = t0 + kbest as f64 * TOE_SCAN_STEP_MM;
    if kbest > 0 && kbest < last {
        let (a, b, c) = (sse[kbest - 1], sse[kbest], sse[kbest + 1]);
        let denom = a - 2.0 * b + c;
        if denom > 0.0 {
            t += TOE_SCAN_STEP_MM * (0.5 * (a - c) / denom).clamp(-0.5, 0.5);
        }
    }
    let delta = COLUMNS_PER_SAMPLE * noise * noise;
    let fine_sigma = interval_half_width(sse.get(..=last).unwrap_or(&[]), TOE_SCAN_STEP_MM, delta);
    let uncertainty = match fine_sigma {
        // The interval reaches the fine window's edges: the coarse profile says how far.
        Some(w) if w < TOE_COARSE_STEP_MM * 0.95 => w,
        _ => interval_half_width(coarse.get(..=steps.min(31)).unwrap_or(&[]), TOE_COARSE_STEP_MM, delta)
            .unwrap_or(TOE_SCAN_RANGE_MM),
    };
    let toe = guess + sign * t;
    // A gap of the stripe at the toe (a dropout, glare): the kink is not in
    // the data; the toe is estimated across the gap. The stretch checked
    // runs from a little on the base side to well up the flank.
    let (lo, hi) = if sign > 0.0 {
        (toe - TOE_GAP_BASE_MM, toe + TOE_GAP_FLANK_MM)
    } else {
        (toe - TOE_GAP_FLANK_MM, toe + TOE_GAP_BASE_MM)
    };
    let first = pts.partition_point(|q| q[0] < lo).saturating_sub(1);
    let widest = pts
        .iter()
        .skip(first)
        .take_while(|q| q[0] <= hi)
        .zip(pts.iter().skip(first + 1))
        .map(|(a, b)| (b[0] - a[0], a[0], b[0]))
        .max_by(|x, y| x.0.total_cmp(&y.0));
    match widest {
        Some((gap, a, b)) if gap > MEASURED_GAP_MM => {
            across_gap(pts, base, guess, hmax, sign, [a, b], noise, max_uncertainty, buf)
        }
        _ => Ok(Toe { at: toe, gap_mm: 0.0, uncertainty_mm: uncertainty }),
    }
}

/// The `(d, e)` points of one toe's fit into `buf`, `d` measured toward the
/// bead from `guess` within `[d_lo, d_hi]`, below [`HINGE_FLANK_FRACTION`]
/// of the crest.
#[allow(clippy::too_many_arguments)]
fn collect(
    pts: &[[f64; 2]],
    base: &Polynomial,
    guess: f64,
    hmax: f64,
    sign: f64,
    d_lo: f64,
    d_hi: f64,
    buf: &mut Vec<[f64; 2]>,
) {
    buf.clear();
    for q in pts {
        let d = sign * (q[0] - guess);
        let e = q[1] - base.at(q[0]);
        if (d_lo..=d_hi).contains(&d) && e < HINGE_FLANK_FRACTION * hmax {
            buf.push([d, e]);
        }
    }
}

/// The toe estimated across the stripe gap `[a, b]` (section positions):
/// the hinge scanned over the gap, with the base before it and the flank
/// past it; refused when the gap or the uncertainty is over its limit.
#[allow(clippy::too_many_arguments)]
fn across_gap(
    pts: &[[f64; 2]],
    base: &Polynomial,
    guess: f64,
    hmax: f64,
    sign: f64,
    [a, b]: [f64; 2],
    noise: f64,
    max_uncertainty: f64,
    buf: &mut Vec<[f64; 2]>,
) -> Result<Toe> {
    let gap = b - a;
    // Only an error names where (no allocation on the way through).
    let where_ = || format!("{a:.1} to {b:.1} mm along the stripe");
    if gap > MAX_ESTIMATED_GAP_MM {
        return Err(FeatureError::not_found(
            "weld toe",
            format!(
                "the stripe has a {gap:.1} mm gap at the toe ({}), more than the {MAX_ESTIMATED_GAP_MM} mm \
                 a toe can be estimated across",
                where_()
            ),
        ));
    }
    // The gap's ends in d (toward the bead from the guess), base side first.
    let (ga, gb) = {
        let (x, y) = (sign * (a - guess), sign * (b - guess));
        (x.min(y), x.max(y))
    };
    collect(pts, base, guess, hmax, sign, ga - HINGE_BASE_MM, gb + FLANK_SPAN_MM, buf);
    if buf.len() < HINGE_MIN_POINTS {
        return Err(FeatureError::not_found(
            "weld toe",
            format!("too few stripe points around the {gap:.1} mm gap at the toe ({})", where_()),
        ));
    }
    let mut sse = [f64::INFINITY; GAP_SCAN_POSITIONS];
    let step = (gb - ga) / (GAP_SCAN_POSITIONS - 1) as f64;
    let (mut best, mut kbest) = (f64::INFINITY, 0);
    for (k, slot) in sse.iter_mut().enumerate() {
        *slot = hinge_sse(buf, ga + k as f64 * step);
        if *slot < best {
            (best, kbest) = (*slot, k);
        }
    }
    let t = ga + kbest as f64 * step;
    // One sigma of the hinge's position: the sum of squares within noise²
    // of the best (independent points; the interval cannot leave the gap).
    let uncertainty = interval_half_width(&sse, step, noise * noise).unwrap_or(0.5 * gap).max(step);
    if !(uncertainty <= max_uncertainty) {
        return Err(FeatureError::not_found(
            "weld toe",
            format!(
                "the stripe has a {gap:.1} mm gap at the toe ({}): the toe estimated across it is uncertain \
                 by {uncertainty:.2} mm, more than the {max_uncertainty} mm the acceptance limits tolerate \
                 (max_toe_uncertainty_mm)",
                where_()
            ),
        ));
    }
    Ok(Toe { at: guess + sign * t, gap_mm: gap, uncertainty_mm: uncertainty })
}

/// Half the width of the run of scan positions (spacing `step`) whose sum of
/// squares is within `delta` of the smallest, around it; `None` on an empty
/// or non-finite profile.
fn interval_half_width(sse: &[f64], step: f64, delta: f64) -> Option<f64> {
    let (kbest, best) = sse.iter().copied().enumerate().min_by(|x, y| x.1.total_cmp(&y.1))?;
    if !best.is_finite() {
        return None;
    }
    let within = |k: &usize| sse.get(*k).is_some_and(|&e| e <= best + delta);
    let lo = (0..kbest).rev().take_while(|k| within(k)).count();
    let hi = (kbest + 1..sse.len()).take_while(|k| within(k)).count();
    Some(0.5 * (lo + hi) as f64 * step)
}

/// Sum of squares of the hinge at `t`: zero before it, the least-squares
/// quadratic `b1·x + b2·x²` past it, concave or convex, with `b1 ≥ 0` (a
/// flank rises from its toe; a falling start is the base's noise, fitted as
/// `b2·x²` with `b2 ≥ 0`).
fn hinge_sse(buf: &[[f64; 2]], t: f64) -> f64 {
    let (mut s11, mut s12, mut s22, mut r1, mut r2, mut base, mut ee) = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0);
    for &[d, e] in buf {
        let x = d - t;
        if x <= 0.0 {
            base += e * e;
            continue;
        }
        let x2 = x * x;
        s11 += x2;
        s12 += x2 * x;
        s22 += x2 * x2;
        r1 += x * e;
        r2 += x2 * e;
        ee += e * e;
    }
    let det = s11 * s22 - s12 * s12;
    if det.abs() < 1e-18 {
        return base + ee;
    }
    let b1 = (r1 * s22 - r2 * s12) / det;
    let b2 = (s11 * r2 - s12 * r1) / det;
    if b1 < 0.0 {
        let b2 = (r2 / s22).max(0.0);
        return base + (ee - b2 * r2).max(0.0);
    }
    // Residual sum of squares of the flank: Σe² − b·(Aᵀe).
    base + (ee - b1 * r1 - b2 * r2).max(0.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A toe at 3.37 mm: base 0 before it, `flank(d)` after it, sampled at 0.1 mm.
    fn kinked(flank: impl Fn(f64) -> f64, skip: std::ops::Range<f64>) -> Vec<[f64; 2]> {
        (0..120)
            .map(|i| i as f64 * 0.1)
            .filter(|x| !skip.contains(x))
            .map(|x| {
                let d = x - 3.37;
                [x, if d > 0.0 { flank(d) } else { 0.0 }]
            })
            .collect()
    }

    const FLAT: Polynomial = Polynomial::from_array(0.0, [0.0, 0.0]);

    #[test]
    fn hinge_finds_a_kink_between_samples() {
        // A concave flank 0.6·d − 0.05·d².
        let pts = kinked(|d| 0.6 * d - 0.05 * d * d, 0.0..0.0);
        let t = hinge_toe(&pts, &FLAT, 3.0, 2.0, 1.0, 0.01, 0.5, &mut Vec::new());
        assert!(t.as_ref().is_ok_and(|t| (t.at - 3.37).abs() < 2e-3 && t.gap_mm == 0.0), "{t:?}");
    }

    #[test]
    fn a_shallow_convex_skirt_is_followed_to_its_toe() {
        // A bell's skirt: 5° at the toe (0.0875), then curving up
        // (0.0875·d + 0.04·d²), the first guess 0.7 mm inside. A hinge whose
        // flank must be concave put this toe about 0.4 mm inside.
        let flank = |d: f64| 0.0875 * d + 0.04 * d * d;
        let pts = kinked(flank, 0.0..0.0);
        let t = hinge_toe(&pts, &FLAT, 4.07, 1.0, 1.0, 0.005, 0.5, &mut Vec::new());
        assert!(t.as_ref().is_ok_and(|t| (t.at - 3.37).abs() < 0.02), "{t:?}");
    }

    #[test]
    fn a_toe_inside_a_stripe_gap_is_estimated_where_base_and_flank_meet() -> std::result::Result<(), String> {
        // The stripe is missing from 2.8 to 4.6 mm, over the toe: estimated
        // across the gap from the flank past it, with the gap and an
        // uncertainty below the gap's half-width.
        let pts = kinked(|d| 0.6 * d - 0.05 * d * d, 2.8..4.6);
        let t = hinge_toe(&pts, &FLAT, 3.0, 2.0, 1.0, 0.01, 0.5, &mut Vec::new());
        let t = t.map_err(|e| e.to_string())?;
        assert!((t.at - 3.37).abs() < 0.05, "{t:?}");
        assert!((t.gap_mm - 1.9).abs() < 0.11, "{t:?}");
        assert!(t.uncertainty_mm > 0.0 && t.uncertainty_mm < 0.9, "{t:?}");
        Ok(())
    }

    #[test]
    fn a_toe_estimate_worse_than_the_limit_is_refused_and_says_why() {
        // A noisy flank across the gap with a 0.01 mm limit: refused, naming the limit.
        let pts: Vec<[f64; 2]> = kinked(|d| 0.6 * d - 0.05 * d * d, 2.8..4.6)
            .into_iter()
            .enumerate()
            .map(|(i, [x, e])| [x, e + if i % 2 == 0 { 0.03 } else { -0.03 }])
            .collect();
        let t = hinge_toe(&pts, &FLAT, 3.0, 2.0, 1.0, 0.03, 0.01, &mut Vec::new());
        assert!(
            matches!(&t, Err(FeatureError::NotFound { what: "weld toe", why }) if why.contains("max_toe_uncertainty_mm")),
            "{t:?}"
        );
        // A gap wider than any toe can be estimated across: refused.
        let pts = kinked(|d| 0.6 * d - 0.05 * d * d, 1.0..5.5);
        let t = hinge_toe(&pts, &FLAT, 3.0, 2.0, 1.0, 0.01, 0.5, &mut Vec::new());
        assert!(matches!(&t, Err(FeatureError::NotFound { what: "weld toe", .. })), "{t:?}");
    }
}
