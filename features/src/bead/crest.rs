//! The robust method's height: a crest window, or a cap through both toes.

use super::robust::smoothed_peak;
use crate::fit::{Polynomial, fit_polynomial};
use crate::{FeatureError, Result};

/// The crest is located on the chord between this fraction and its complement.
const CREST_LOCATE_SPAN: f64 = 0.2;
/// Fewest points a crest quadratic is fitted to.
const CREST_MIN_POINTS: usize = 7;
/// Smallest half-window of the crest fit, as a fraction of the width.
const CREST_MIN_FRACTION: f64 = 0.18;
/// Largest half-window of the crest fit, as a fraction of the width.
const CREST_MAX_FRACTION: f64 = 0.3;
/// Growth of the crest window with the noise-to-height ratio.
const CREST_NOISE_GAIN: f64 = 2.0;
/// Degrees of the cap's polynomial factor tried by [`cap_height`].
const CAP_DEGREES: [usize; 3] = [2, 3, 4];
/// Points nearer a toe than this chord factor (≈ 2 % of the width) are left
/// out of [`cap_height`]'s fit: their transformed values divide by ~0.
const CAP_MIN_FACTOR: f64 = 0.02;
/// Stripe columns per independent sample in [`cap_height`]'s BIC: speckle
/// moves the centre in runs of neighbouring columns, correlated over about
/// four of them (README, what bounds the shift-1 height).
const CAP_COLUMNS_PER_SAMPLE: f64 = 4.0;
/// [`cap_height`] replaces the crest window where the base metal's noise is
/// at least this fraction of the crest's height.
const CAP_MIN_NOISE_RATIO: f64 = 0.03;
/// Fewest points for [`cap_height`].
const CAP_MIN_POINTS: usize = 12;
/// Positions along the chord at which the cap's maximum is sought.
const CAP_GRID: usize = 400;

/// Height above the toe line and the crest point: a quadratic fitted over a
/// window of the chord centred on the smoothed peak. The window is chosen by
/// position, not by height, so noise cannot select itself into the fit; it
/// widens with the noise-to-height ratio (more averaging), from
/// [`CREST_MIN_FRACTION`] to [`CREST_MAX_FRACTION`] of the width. Where the
/// noise is at least [`CAP_MIN_NOISE_RATIO`] of the height, the maximum of a
/// cap through both toes fitted over the whole chord ([`cap_height`]) is
/// taken instead, when that fit succeeds.
pub(super) fn crest_height(
    pts: &[[f64; 2]],
    tl: [f64; 2],
    tr: [f64; 2],
    noise: f64,
    buf: &mut Vec<[f64; 2]>,
    top: &mut Vec<[f64; 2]>,
    bufs: [&mut Vec<f64>; 3],
) -> Result<(f64, [f64; 2])> {
    let (dx, dy) = (tr[0] - tl[0], tr[1] - tl[1]);
    let len = (dx * dx + dy * dy).sqrt();
    if !(len > 0.1) {
        return Err(FeatureError::not_found("weld bead", "the toes coincide"));
    }
    // Distance above the chord, parametrised by the position along it.
    buf.clear();
    for q in pts {
        let along = ((q[0] - tl[0]) * dx + (q[1] - tl[1]) * dy) / len;
        if along > 0.0 && along < len {
            buf.push([along, (dx * (q[1] - tl[1]) - dy * (q[0] - tl[0])) / len]);
        }
    }
    let [dist, smooth, tmp] = bufs;
    dist.clear();
    dist.extend(buf.iter().map(|q| q[1]));
    let (ipk, peak) = smoothed_peak(buf, dist, tmp, smooth)
        .ok_or_else(|| FeatureError::not_found("weld bead", "no bead points between the toes"))?;
    let crest_at = |height: f64, along: f64| {
        [tl[0] + dx / len * along - dy / len * height, tl[1] + dy / len * along + dx / len * height]
    };
    // The cap averages the whole chord but, being one model for all of it,
    // reads a little of the bead's shape into the height: it pays only where
    // the noise is a sizeable part of the height.
    if noise / peak.max(1e-6) >= CAP_MIN_NOISE_RATIO
        && let Some((height, along)) = cap_height(buf, len, top, tmp)
    {
        return Ok((height, crest_at(height, along)));
    }
    // Where the crest is: the vertex of a quadratic over the middle of the
    // chord, which noise moves far less than it moves the highest point.
    let smoothed_peak = buf.get(ipk).map_or(len / 2.0, |q| q[0]);
    top.clear();
    top.extend(
        buf.iter().copied().filter(|q| q[0] >= CREST_LOCATE_SPAN * len && q[0] <= (1.0 - CREST_LOCATE_SPAN) * len),
    );
    let at_peak = crest_fit(top)
        .map_or(smoothed_peak, |(_, x)| x.clamp(CREST_LOCATE_SPAN * len, (1.0 - CREST_LOCATE_SPAN) * len));
    let frac =
        (CREST_MIN_FRACTION + CREST_NOISE_GAIN * noise / peak.max(1e-6)).clamp(CREST_MIN_FRACTION, CREST_MAX_FRACTION);
    let window = frac * len;
    top.clear();
    top.extend(buf.iter().copied().filter(|q| (q[0] - at_peak).abs() <= window));
    let (height, along) = crest_fit(top).map_or((peak, at_peak), |(f, x)| {
        let x = x.clamp(at_peak - window, at_peak + window);
        (f.at(x), x)
    });
    Ok((height, crest_at(height, along)))
}

/// The cap through both toes: `dist = g·q(t)` over the whole chord, with
/// `g = a(len − a)/len²` zero at the toes, `t = a/len − ½` and `q` a
/// polynomial of each degree of [`CAP_DEGREES`]; the height and where it is
/// along the chord are the fits' maxima averaged with the weights
/// exp(−ΔBIC/2) of their Bayesian information criteria (Bayesian model
/// averaging). It averages every column of the bead where the crest window
/// averages a third to a half of them, and the criterion gives flat-topped,
/// pointed or skewed caps the terms they need and no more; averaging rather
/// than picking one degree keeps a near tie from flipping the height
/// between two fits. `points` are `[a, dist]`;
/// `rows` and `w` are scratch. `None` when too few points or no fit.
pub(super) fn cap_height(
    points: &[[f64; 2]],
    len: f64,
    rows: &mut Vec<[f64; 2]>,
    w: &mut Vec<f64>,
) -> Option<(f64, f64)> {
    let factor = |a: f64| a * (len - a) / (len * len);
    // Least squares of dist − g·q is least squares of dist/g − q weighted by g².
    rows.clear();
    w.clear();
    for q in points {
        let g = factor(q[0]);
        if g > CAP_MIN_FACTOR {
            rows.push([q[0] / len - 0.5, q[1] / g]);
            w.push(g * g);
        }
    }
    if rows.len() < CAP_MIN_POINTS {
        return None;
    }
    let n = rows.len() as f64;
    let samples = n / CAP_COLUMNS_PER_SAMPLE;
    // Per degree: BIC, the cap's maximum and where it is.
    let mut fits = [(f64::INFINITY, 0.0, 0.0); CAP_DEGREES.len()];
    for (slot, degree) in fits.iter_mut().zip(CAP_DEGREES) {
        let Some(f) = fit_polynomial(rows, Some(w), degree) else { continue };
        let rss: f64 = rows.iter().zip(w.iter()).map(|(q, wi)| wi * (q[1] - f.at(q[0])).powi(2)).sum();
        let bic = samples * (rss / n).max(1e-18).ln() + (degree + 1) as f64 * samples.ln();
        let top = (1..CAP_GRID)
            .map(|k| {
                let a = len * k as f64 / CAP_GRID as f64;
                (factor(a) * f.at(a / len - 0.5), a)
            })
            .max_by(|x, y| x.0.total_cmp(&y.0));
        if let Some((h, a)) = top.filter(|t| t.0.is_finite() && bic.is_finite()) {
            *slot = (bic, h, a);
        }
    }
    // The degrees' maxima averaged with weights exp(−ΔBIC/2): near a tie
    // between two degrees the height does not jump from one to the other.
    let best = fits.iter().map(|f| f.0).fold(f64::INFINITY, f64::min);
    if !best.is_finite() {
        return None;
    }
    let (mut sw, mut sh, mut sa) = (0.0, 0.0, 0.0);
    for &(bic, h, a) in fits.iter().filter(|f| f.0.is_finite()) {
        let weight = (-(bic - best) / 2.0).exp();
        sw += weight;
        sh += weight * h;
        sa += weight * a;
    }
    let (height, along) = (sh / sw, sa / sw);
    (height > 0.0 && height.is_finite()).then_some((height, along))
}

/// A downward quadratic through at least [`CREST_MIN_POINTS`] points, and its vertex.
fn crest_fit(pts: &[[f64; 2]]) -> Option<(Polynomial, f64)> {
    if pts.len() < CREST_MIN_POINTS {
        return None;
    }
    let f = fit_polynomial(pts, None, 2)?;
    let x = f.concave_vertex()?;
    Some((f, x))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cap_height_is_the_maximum_of_a_cap_through_the_toes() {
        // A skewed cap over an 8 mm chord: g·(2.4 + 0.6·t − 0.9·t³), its
        // maximum found by brute force on a 1 µm grid.
        let len = 8.0;
        let cap = |a: f64| {
            let t = a / len - 0.5;
            a * (len - a) / (len * len) * (2.4 + 0.6 * t - 0.9 * t * t * t)
        };
        let pts: Vec<[f64; 2]> = (1..80).map(|i| i as f64 * 0.1).map(|a| [a, cap(a)]).collect();
        let (want, at) = (1..8000)
            .map(|k| (cap(k as f64 * 1e-3), k as f64 * 1e-3))
            .fold((0.0, 0.0), |b, x| if x.0 > b.0 { x } else { b });
        let got = cap_height(&pts, len, &mut Vec::new(), &mut Vec::new());
        assert!(
            got.is_some_and(|(h, a)| (h - want).abs() < 1e-5 && (a - at).abs() < 0.03),
            "{got:?} vs {want} at {at}"
        );
        // Too few points: no cap.
        assert!(cap_height(&pts[30..40], len, &mut Vec::new(), &mut Vec::new()).is_none());
    }
}
