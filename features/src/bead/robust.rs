//! The robust method's bead search and base metal: the bead located as what
//! stands above a robust wall through the section, the base metal of each
//! plate fitted beside it, the toe guesses walked down each side, then the
//! toes (`toe.rs`) and the height (`crest.rs`).

use super::crest::crest_height;
use super::toe::hinge_toe;
use super::{BeadMeasurement, BeadParams, BeadScratch, MIN_BEAD_HEIGHT_MM, fill_section, finish};
use crate::camera::LaserPlane;
use crate::fit::{Polynomial, fit_polynomial_robust, fit_quadratic_step_robust, fit_side_robust};
use crate::section::SectionFrame;
use crate::{FeatureError, Result};

/// The wall that locates the bead is fitted on about this many points.
const WALL_FIT_POINTS: usize = 200;
/// A bump narrower than this (mm, at the toe-guess level) is not a bead.
const MIN_BEAD_WIDTH_MM: f64 = 4.0;
/// Narrow bumps dropped before the search gives up.
const MAX_NARROW_REJECTS: usize = 3;
/// Points dropped on each side of a narrow bump.
const NARROW_MARGIN_POINTS: usize = 3;
/// Width (mm) of the smoothing that locates the bead.
const BEAD_SMOOTHING_MM: f64 = 1.0;
/// The bead must stand this many noise scales above the wall.
const BEAD_SIGNIFICANCE: f64 = 2.5;
/// Step of the fine toe scan (mm).
/// First toe guesses are where the bead falls below this fraction of its peak.
const TOE_GUESS_FRACTION: f64 = 0.3;
/// The noise-floor walk stops where the smoothed height above the base is
/// below this many of its noise scales...
const FLOOR_SIGMAS: f64 = 3.0;
/// ...or below this height (mm).
const FLOOR_MIN_MM: f64 = 0.004;
/// The noise-floor walk goes at most this far from the first guess (mm).
const FLOOR_WALK_MAX_MM: f64 = 2.5;
/// A noise-floor guess this far (mm) outside the first guess refits the bases beyond it...
const FLOOR_REFIT_MM: f64 = 0.3;
/// ...starting this far (mm) outside it.
const FLOOR_BASE_MARGIN_MM: f64 = 0.5;
/// Stripe columns per independent sample of the noise (speckle correlates about four).
const COLUMNS_PER_SAMPLE: f64 = 4.0;
/// A toe guess that moves less than this on the second walk keeps its bases (mm).
const TOE_GUESS_MOVE_MM: f64 = 0.1;

pub(super) fn robust(
    s: &mut BeadScratch,
    frame: &SectionFrame,
    plane: &LaserPlane,
    p: &BeadParams,
    gaps: Vec<[usize; 2]>,
) -> Result<BeadMeasurement> {
    // Locate the bead; a bump narrower than any bead (a spatter streak or a
    // glare edge the stripe followed) is dropped and the search repeated.
    let mut attempt = 0;
    let (imax, sl0, sr0, hmax) = loop {
        fill_section(&s.points, &mut s.sh);
        let pts = &s.sh;
        // The wall only locates the bead: a subsample is plenty.
        let stride = (pts.len() / WALL_FIT_POINTS).max(1);
        s.side.clear();
        s.side.extend(pts.iter().step_by(stride).copied());
        let (wall, scale) = fit_polynomial_robust(&s.side, 2, &mut s.weights)
            .ok_or_else(|| FeatureError::not_found("weld bead", "the section could not be fitted"))?;
        // Height above the wall, smoothed over ~1 mm; the bead's crest is its maximum.
        s.above.clear();
        s.above.extend(pts.iter().map(|q| q[1] - wall.at(q[0])));
        let (imax, hmax) = smoothed_peak(pts, &s.above, &mut s.weights, &mut s.smooth)
            .ok_or_else(|| FeatureError::not_found("weld bead", "empty section"))?;
        let smooth = &s.smooth;
        if hmax < MIN_BEAD_HEIGHT_MM.max(BEAD_SIGNIFICANCE * scale) {
            return Err(FeatureError::not_found(
                "weld bead",
                format!("nothing stands above the base metal (peak {hmax:.3} mm, noise {scale:.3} mm)"),
            ));
        }
        let walk = |step: isize| -> usize {
            let mut i = imax as isize;
            while i + step >= 0
                && ((i + step) as usize) < smooth.len()
                && smooth.get(i as usize).is_some_and(|&x| x > TOE_GUESS_FRACTION * hmax)
            {
                i += step;
            }
            i.max(0) as usize
        };
        let (il, ir) = (walk(-1), walk(1));
        let (sl0, sr0) = (pts.get(il).map_or(0.0, |q| q[0]), pts.get(ir).map_or(0.0, |q| q[0]));
        if sr0 - sl0 >= MIN_BEAD_WIDTH_MM || attempt >= MAX_NARROW_REJECTS {
            break (imax, sl0, sr0, hmax);
        }
        let (lo, hi) = (
            il.saturating_sub(NARROW_MARGIN_POINTS),
            (ir + NARROW_MARGIN_POINTS).min(s.points.len().saturating_sub(1)),
        );
        if lo > hi {
            break (imax, sl0, sr0, hmax);
        }
        s.points.drain(lo..=hi);
        attempt += 1;
    };
    let pts = &s.sh;
    let base_ranges = |sl: f64, sr: f64| {
        let margin = 0.25 * (sr - sl).max(0.5);
        [[sl - margin - p.base_span_mm, sl - margin], [sr + margin, sr + margin + p.base_span_mm]]
    };
    // The base metal on both sides, away from the bead (see [`base_metal`]).
    let (mut base_l, mut base_r, mut noise_l, mut noise_r) =
        base_metal(pts, base_ranges(sl0, sr0), &mut s.side, &mut s.weights)?;
    // The first guesses stood on one wall for the whole section; a step
    // between the plates lifts one side above it and sinks the other, which
    // moves both guesses. Above each side's own base they are walked again,
    // and the bases refitted where a guess moved.
    let (mut sl0, mut sr0) = (sl0, sr0);
    let mut peaks = [hmax, hmax];
    if let Some(((sl1, pl), (sr1, pr))) =
        walk_both(pts, imax, [&base_l, &base_r], [&mut s.above, &mut s.weights, &mut s.smooth])
    {
        peaks = [pl, pr];
        if ((sl1 - sl0).abs() > TOE_GUESS_MOVE_MM || (sr1 - sr0).abs() > TOE_GUESS_MOVE_MM)
            && sr1 - sl1 >= MIN_BEAD_WIDTH_MM
        {
            (sl0, sr0) = (sl1, sr1);
            (base_l, base_r, noise_l, noise_r) = base_metal(pts, base_ranges(sl0, sr0), &mut s.side, &mut s.weights)?;
        }
    }
    // The toe is where the added metal's thickness reaches zero, not where
    // the bead falls to a fraction of its peak: each guess is walked on down
    // to the noise floor above its side's base. A smooth bell's skirt puts
    // that 1–2 mm outside the first guess, on metal the base fit had taken
    // for plate: the bases are refitted beyond the new guesses.
    let half = smoothing_half(pts, &mut s.weights);
    let floor = |base: &Polynomial, from: f64, sign: isize, noise: f64, above: &mut Vec<f64>, smooth: &mut Vec<f64>| {
        floor_guess(pts, from, base, sign, half, noise, above, smooth)
    };
    let mut gl = floor(&base_l, sl0, -1, noise_l, &mut s.above, &mut s.smooth);
    let mut gr = floor(&base_r, sr0, 1, noise_r, &mut s.above, &mut s.smooth);
    if sl0 - gl > FLOOR_REFIT_MM || gr - sr0 > FLOOR_REFIT_MM {
        let ranges = [
            [gl - FLOOR_BASE_MARGIN_MM - p.base_span_mm, gl - FLOOR_BASE_MARGIN_MM],
            [gr + FLOOR_BASE_MARGIN_MM, gr + FLOOR_BASE_MARGIN_MM + p.base_span_mm],
        ];
        if let Ok(b) = base_metal(pts, ranges, &mut s.side, &mut s.weights) {
            (base_l, base_r, noise_l, noise_r) = b;
            gl = floor(&base_l, sl0, -1, noise_l, &mut s.above, &mut s.smooth);
            gr = floor(&base_r, sr0, 1, noise_r, &mut s.above, &mut s.smooth);
        }
    }
    let max_u = p.max_toe_uncertainty_mm;
    let tl = hinge_toe(pts, &base_l, gl, peaks[0], 1.0, noise_l, max_u, &mut s.side)?;
    let tr = hinge_toe(pts, &base_r, gr, peaks[1], -1.0, noise_r, max_u, &mut s.side)?;
    let toe_l = [tl.at, base_l.at(tl.at)];
    let toe_r = [tr.at, base_r.at(tr.at)];
    let (height, crest) = crest_height(
        pts,
        toe_l,
        toe_r,
        noise_l.max(noise_r),
        &mut s.side,
        &mut s.top,
        [&mut s.above, &mut s.smooth, &mut s.weights],
    )?;
    let width = ((toe_r[0] - toe_l[0]).powi(2) + (toe_r[1] - toe_l[1]).powi(2)).sqrt();
    let mut m = finish(s, frame, plane, [toe_l, toe_r], crest, width, height, gaps)?;
    m.toe_gap_mm = [tl.gap_mm, tr.gap_mm];
    m.toe_uncertainty_mm = [tl.uncertainty_mm, tr.uncertainty_mm];
    Ok(m)
}

/// The toe guess on the noise floor: from the first guess at `from`, walked
/// away from the bead (`sign` −1: toward smaller `s`, the left toe; +1 the
/// right) while the height above `base`, smoothed over `half` points each
/// way, stands above [`FLOOR_SIGMAS`] of the smoothed noise (at least
/// [`FLOOR_MIN_MM`]); at most [`FLOOR_WALK_MAX_MM`] from `from`.
#[allow(clippy::too_many_arguments)]
pub(super) fn floor_guess(
    pts: &[[f64; 2]],
    from: f64,
    base: &Polynomial,
    sign: isize,
    half: usize,
    noise: f64,
    above: &mut Vec<f64>,
    smooth: &mut Vec<f64>,
) -> f64 {
    above.clear();
    above.extend(pts.iter().map(|q| q[1] - base.at(q[0])));
    moving_average(above, half, smooth);
    let level = (FLOOR_SIGMAS * noise * (COLUMNS_PER_SAMPLE / (2 * half + 1) as f64).sqrt()).max(FLOOR_MIN_MM);
    let start = pts.partition_point(|q| q[0] < from).min(pts.len().saturating_sub(1));
    let mut i = start;
    let mut at = from;
    while let Some(q) = pts.get(i) {
        if (q[0] - from).abs() > FLOOR_WALK_MAX_MM {
            break;
        }
        at = q[0];
        if smooth.get(i).is_none_or(|&x| x <= level) {
            break;
        }
        if sign < 0 {
            let Some(j) = i.checked_sub(1) else { break };
            i = j;
        } else {
            i += 1;
        }
    }
    at
}

pub(super) fn median_spacing(pts: &[[f64; 2]], d: &mut Vec<f64>) -> f64 {
    d.clear();
    d.extend(pts.windows(2).map(|w| (w[1][0] - w[0][0]).abs()));
    if d.is_empty() {
        return 0.1;
    }
    let mid = d.len() / 2;
    d.select_nth_unstable_by(mid, f64::total_cmp);
    d.get(mid).copied().unwrap_or(0.1).max(1e-3)
}

/// Half-width, in points, of the moving average over [`BEAD_SMOOTHING_MM`].
pub(super) fn smoothing_half(pts: &[[f64; 2]], spacing: &mut Vec<f64>) -> usize {
    ((BEAD_SMOOTHING_MM / 2.0 / median_spacing(pts, spacing)).round() as usize).clamp(2, 30)
}

/// The maximum of `ys` smoothed over [`BEAD_SMOOTHING_MM`] along the points'
/// first coordinate: its index and value; the smoothed values end in `smooth`.
pub(super) fn smoothed_peak(
    pts: &[[f64; 2]],
    ys: &[f64],
    spacing: &mut Vec<f64>,
    smooth: &mut Vec<f64>,
) -> Option<(usize, f64)> {
    moving_average(ys, smoothing_half(pts, spacing), smooth);
    smooth.iter().copied().enumerate().max_by(|a, b| a.1.total_cmp(&b.1))
}

/// Both toes' guesses and crest heights of [`walk_above`].
pub(super) fn walk_both(
    pts: &[[f64; 2]],
    imax: usize,
    bases: [&Polynomial; 2],
    bufs: [&mut Vec<f64>; 3],
) -> Option<((f64, f64), (f64, f64))> {
    let [above, spacing, smooth] = bufs;
    let half = smoothing_half(pts, spacing);
    let l = walk_above(pts, imax, bases[0], -1, half, above, smooth)?;
    let r = walk_above(pts, imax, bases[1], 1, half, above, smooth)?;
    Some((l, r))
}

/// One toe's guess, walked from the crest at `imax` (toward smaller `s` for
/// `sign` −1, larger for +1) down to [`TOE_GUESS_FRACTION`] of the crest's
/// height above this side's base, smoothed over `half` points each way, and
/// that height.
pub(super) fn walk_above(
    pts: &[[f64; 2]],
    imax: usize,
    base: &Polynomial,
    sign: isize,
    half: usize,
    above: &mut Vec<f64>,
    smooth: &mut Vec<f64>,
) -> Option<(f64, f64)> {
    above.clear();
    above.extend(pts.iter().map(|q| q[1] - base.at(q[0])));
    moving_average(above, half, smooth);
    let peak = *smooth.get(imax)?;
    if !(peak > 0.0) {
        return None;
    }
    let level = TOE_GUESS_FRACTION * peak;
    // The last point above the level (the first walk in `robust` stops one
    // point further, on the first at or below it).
    let i = if sign < 0 {
        smooth.get(..imax)?.iter().rposition(|&x| x <= level).map_or(0, |i| i + 1)
    } else {
        smooth
            .get(imax..)?
            .iter()
            .position(|&x| x <= level)
            .map_or(smooth.len(), |i| imax + i)
            .saturating_sub(1)
            .max(imax)
    };
    Some((pts.get(i)?[0], peak))
}

pub(super) fn moving_average(x: &[f64], half: usize, out: &mut Vec<f64>) {
    out.clear();
    out.extend((0..x.len()).map(|i| {
        let lo = i.saturating_sub(half);
        let hi = (i + half + 1).min(x.len());
        let slice = x.get(lo..hi).unwrap_or(&[]);
        slice.iter().sum::<f64>() / slice.len().max(1) as f64
    }));
}

/// The shared wall is rejected for separate fits when its residual scale
/// exceeds the separate fits' by this factor (plates at an angle: angular
/// distortion).
const SHARED_BASE_MAX_SCALE_RATIO: f64 = 1.3;

/// Left and right base metal as polynomials in `s`, and each side's noise:
/// one wall under the bead (offset, slope, curvature) with a step between
/// the plates ([`shared_base`]), so neither side's slope and curvature are
/// extrapolated to its toe from one side's points alone. Each side gets its
/// own fit ([`side_base`]) when a side is too short for the shared one, or
/// when the plates meet at an angle: the shared wall then fits markedly
/// worse than the two sides do ([`SHARED_BASE_MAX_SCALE_RATIO`]).
pub(super) fn base_metal(
    pts: &[[f64; 2]],
    ranges: [[f64; 2]; 2],
    rows: &mut Vec<[f64; 2]>,
    w: &mut Vec<f64>,
) -> Result<(Polynomial, Polynomial, f64, f64)> {
    let (bl, nl) = side_base(pts, ranges[0][0], ranges[0][1], rows, w)?;
    let (br, nr) = side_base(pts, ranges[1][0], ranges[1][1], rows, w)?;
    match shared_base(pts, ranges, rows, w) {
        Some((l, r, noise)) if noise <= SHARED_BASE_MAX_SCALE_RATIO * nl.max(nr) => Ok((l, r, noise, noise)),
        _ => Ok((bl, br, nl, nr)),
    }
}

/// Fewest points on each side for [`shared_base`].
const SHARED_BASE_MIN_POINTS: usize = 12;
/// Reweighting passes of [`shared_base`].
const SHARED_BASE_ITERATIONS: usize = 6;

/// Robust (Tukey) least squares of `h = a + b·x + c·x² + m·[right]` over the
/// points within `ranges` (left, right), `x` from the middle between them:
/// the left and right base as polynomials in `s`, and the residual scale.
/// `None` when a side has fewer than [`SHARED_BASE_MIN_POINTS`] or the
/// system is singular.
pub(super) fn shared_base(
    pts: &[[f64; 2]],
    ranges: [[f64; 2]; 2],
    rows: &mut Vec<[f64; 2]>,
    w: &mut Vec<f64>,
) -> Option<(Polynomial, Polynomial, f64)> {
    let x0 = 0.5 * (ranges[0][1] + ranges[1][0]);
    let inside = |q: &&[f64; 2], r: [f64; 2]| q[0] >= r[0] && q[0] <= r[1];
    rows.clear();
    rows.extend(pts.iter().filter(|q| inside(q, ranges[0])).map(|q| [q[0] - x0, q[1]]));
    let split = rows.len();
    rows.extend(pts.iter().filter(|q| inside(q, ranges[1])).map(|q| [q[0] - x0, q[1]]));
    if split < SHARED_BASE_MIN_POINTS || rows.len() - split < SHARED_BASE_MIN_POINTS {
        return None;
    }
    let (beta, scale) = fit_quadratic_step_robust(rows, split, SHARED_BASE_ITERATIONS, w)?;
    let left = Polynomial::from_array(x0, [beta[0], beta[1], beta[2]]);
    let right = Polynomial::from_array(x0, [beta[0] + beta[3], beta[1], beta[2]]);
    Some((left, right, scale))
}

pub(super) fn side_base(
    pts: &[[f64; 2]],
    lo: f64,
    hi: f64,
    side: &mut Vec<[f64; 2]>,
    w: &mut Vec<f64>,
) -> Result<(Polynomial, f64)> {
    side.clear();
    side.extend(pts.iter().copied().filter(|q| q[0] >= lo && q[0] <= hi));
    if side.len() < 8 {
        return Err(FeatureError::not_found(
            "base metal",
            format!("fewer than 8 stripe points between {lo:.1} and {hi:.1} mm"),
        ));
    }
    fit_side_robust(side, 6.0, w)
        .ok_or_else(|| FeatureError::not_found("base metal", "the base metal could not be fitted"))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A wall `h = 0.2 + 0.01·s − 0.002·s²` on both sides of a bead between
    /// 20 and 28 mm, the right plate 0.3 mm higher; 0.01 mm of alternating
    /// noise and one 2 mm spike (a glare point) on the left.
    fn stepped_wall(kink: f64) -> Vec<[f64; 2]> {
        (0..480)
            .map(|i| i as f64 * 0.1)
            .filter(|x| !(20.0..28.0).contains(x))
            .enumerate()
            .map(|(i, x)| {
                let wall = 0.2 + 0.01 * x - 0.002 * x * x;
                let right = if x > 24.0 { 0.3 + kink * (x - 24.0) } else { 0.0 };
                let noise = if i % 2 == 0 { 0.01 } else { -0.01 };
                let spike = if i == 50 { 2.0 } else { 0.0 };
                [x, wall + right + noise + spike]
            })
            .collect()
    }

    #[test]
    fn the_shared_base_recovers_wall_and_step() -> std::result::Result<(), Box<dyn std::error::Error>> {
        let pts = stepped_wall(0.0);
        let ranges = [[5.0, 19.0], [29.0, 43.0]];
        let (l, r, noise) = shared_base(&pts, ranges, &mut Vec::new(), &mut Vec::new()).ok_or("no fit")?;
        for x in [19.5, 20.0, 24.0, 27.5] {
            let wall = 0.2 + 0.01 * x - 0.002 * x * x;
            assert!((l.at(x) - wall).abs() < 2e-3, "left at {x}: {} vs {wall}", l.at(x));
            assert!((r.at(x) - wall - 0.3).abs() < 2e-3, "right at {x}: {} vs {}", r.at(x), wall + 0.3);
        }
        assert!(noise < 0.02, "{noise}");
        // Too few points on a side: no shared fit.
        assert!(shared_base(&pts, [[5.0, 19.0], [29.0, 29.5]], &mut Vec::new(), &mut Vec::new()).is_none());
        Ok(())
    }

    #[test]
    fn plates_at_an_angle_get_their_own_base() -> std::result::Result<(), Box<dyn std::error::Error>> {
        // The right plate turns up by 3° from the joint: one wall cannot
        // follow both, so each side is fitted on its own.
        let pts = stepped_wall(0.05);
        let ranges = [[5.0, 19.0], [29.0, 43.0]];
        let (_, r, nl, nr) = base_metal(&pts, ranges, &mut Vec::new(), &mut Vec::new())?;
        assert!(nl < 0.02 && nr < 0.02, "{nl} {nr}");
        let x = 28.5;
        let want = 0.2 + 0.01 * x - 0.002 * x * x + 0.3 + 0.05 * (x - 24.0);
        assert!((r.at(x) - want).abs() < 0.01, "right base at {x}: {} vs {want}", r.at(x));
        // Without the angle the shared wall is kept.
        let (l, _, nl, nr) = base_metal(&stepped_wall(0.0), ranges, &mut Vec::new(), &mut Vec::new())?;
        assert_eq!(nl, nr);
        assert_eq!(l.coeffs().len(), 3);
        Ok(())
    }

    #[test]
    fn toe_guesses_stand_on_each_sides_base() {
        // A 0.5 mm bead from 20 to 28 mm (a parabolic cap), the right plate
        // 0.4 mm higher with the step ramped under the bead; crest at 24 mm.
        let level = |x: f64| 0.4 * ((x - 20.0) / 8.0).clamp(0.0, 1.0);
        let pts: Vec<[f64; 2]> = (0..480)
            .map(|i| {
                let x = i as f64 * 0.1;
                let xi = (x - 24.0) / 4.0;
                [x, level(x) + 0.5 * (1.0 - xi * xi).max(0.0)]
            })
            .collect();
        let imax = 240;
        let line = |c: f64| Polynomial::from_array(0.0, [c, 0.0]);
        let mut bufs = (Vec::new(), Vec::new(), Vec::new());
        let half = smoothing_half(&pts, &mut bufs.1);
        let mut walk =
            |base: &Polynomial, sign: isize| walk_above(&pts, imax, base, sign, half, &mut bufs.0, &mut bufs.2);
        // Above each plate's own level both guesses fall just inside the
        // bead, near its toes ...
        let (l, pl) = walk(&line(0.0), -1).unwrap_or_default();
        let (r, pr) = walk(&line(0.4), 1).unwrap_or_default();
        assert!(l > 20.0 && l < 21.0, "left guess {l}");
        assert!(r < 28.0 && r > 27.0, "right guess {r}");
        assert!((pl - 0.7).abs() < 0.02 && (pr - 0.3).abs() < 0.02, "crest heights {pl} {pr}");
        // ... while one wall through both plates (0.2 mm) sends the right
        // walk onto the higher plate and the left one up the flank.
        let (lw, _) = walk(&line(0.2), -1).unwrap_or_default();
        let (rw, _) = walk(&line(0.2), 1).unwrap_or_default();
        assert!(rw > 40.0, "right guess on one wall {rw}");
        assert!(lw > l + 0.3, "left guess on one wall {lw}, on its base {l}");
    }
}
