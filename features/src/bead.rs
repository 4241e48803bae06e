//! Weld-bead width and height from a laser stripe, and the LPG paper's
//! acceptance rules (papers/lpg-vessel-cnn-cruz2020.txt §2.3).
//!
//! Two methods, both triangulated to millimetres in the weld's cross-section
//! (see [`crate::section`]); width is the distance between the toes, height
//! the largest distance of the bead above the line joining them, measured
//! perpendicular to that line (FORMATS.md):
//!
//! - [`BeadMethod::Derivative`], the paper's, faithful: the one-pixel stripe
//!   (Bradley–Roth, largest object), its second difference with step `h`
//!   (Eq. 3); the minimum is the bead centre, the maxima on either side the
//!   edges. The three feature points are triangulated.
//! - [`BeadMethod::Robust`], weldsight's default: the sub-pixel ridge stripe
//!   ([`crate::stripe::centre`]); a robust (Tukey) quadratic through the whole
//!   section finds the bead as the region standing above the wall, and first
//!   toe guesses where it falls to 30 % of its peak; the base metal is one
//!   robust wall under the bead with a step between the plates (or a robust
//!   polynomial per side where the plates meet at an angle); the guesses are
//!   walked again above each side's own base, so a step does not move them;
//!   each toe is a hinge fit — zero above the base before the toe, a
//!   quadratic flank after it, the toe position scanned at 0.01 mm and
//!   refined by a parabola through the residuals; the height is the vertex
//!   of a quadratic through the top of the bead, or where the noise is a
//!   sizeable part of the height, the maximum of a cap through both toes
//!   fitted over the whole chord (the maxima of degrees 2–4 averaged with
//!   their BIC weights), so one noisy point cannot set it.
//!
//! Contract: millimetres; `toes_px` and `crest_px` are `[u, v]` image points;
//! a section without a bead above the base metal is a `NotFound` error.

use crate::camera::{LaserPlane, Vec3};
use crate::fit::{Polynomial, fit_polynomial, fit_polynomial_robust, fit_quadratic_step_robust};
use crate::image::{BradleyRoth, GrayImage};
use crate::section::{
    SectionPoint, StrayScratch, StripeGeometry, drop_outliers, project_to_section, stripe_direction, triangulate,
};
use crate::signal::second_difference;
use crate::stripe::one_pixel::{OnePixelScratch, paper_stripe};
use crate::stripe::{RidgeParams, Stripe, StripeScratch, extract_stripe};
use crate::{FeatureError, Result};

/// The paper's lower height limit (mm): below it the vessel is rejected.
pub const MIN_HEIGHT_MM: f64 = 0.5;
/// The paper's upper height limit (mm): above it a warning.
pub const MAX_HEIGHT_MM: f64 = 1.5;
/// The paper's lower width limit (mm).
pub const MIN_WIDTH_MM: f64 = 7.0;
/// The paper's upper width limit (mm).
pub const MAX_WIDTH_MM: f64 = 9.0;
/// Default step `h` (columns) of the paper's second difference.
pub const DEFAULT_DERIVATIVE_STEP_PX: usize = 12;
/// Span of base metal (mm) fitted on each side of the bead.
pub const DEFAULT_BASE_SPAN_MM: f64 = 14.0;
/// Smallest bead height (mm) the robust method accepts as a bead.
pub const MIN_BEAD_HEIGHT_MM: f64 = 0.08;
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
const TOE_SCAN_STEP_MM: f64 = 0.01;
/// Step of the coarse toe scan (mm).
const TOE_COARSE_STEP_MM: f64 = 0.1;
/// Half-range of the toe scan around the first guess (mm).
const TOE_SCAN_RANGE_MM: f64 = 0.8;
/// Base metal kept before a toe in its hinge fit (mm).
const HINGE_BASE_MM: f64 = 1.5;
/// The flank is fitted up to this fraction of the crest's height above the
/// toe's own base.
const HINGE_FLANK_FRACTION: f64 = 0.8;
/// A stripe gap wider than this (mm) next to a toe leaves the toe unmeasured.
const MAX_TOE_GAP_MM: f64 = 1.0;
/// The toe's gap check reaches this far onto the base metal (mm)...
const TOE_GAP_BASE_MM: f64 = 0.3;
/// ...and this far up the flank (mm).
const TOE_GAP_FLANK_MM: f64 = 1.5;
/// Flank kept past the toe guess in its hinge fit (mm).
const FLANK_SPAN_MM: f64 = 3.0;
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
/// First toe guesses are where the bead falls below this fraction of its peak.
const TOE_GUESS_FRACTION: f64 = 0.3;
/// A toe guess that moves less than this on the second walk keeps its bases (mm).
const TOE_GUESS_MOVE_MM: f64 = 0.1;

/// Which bead method runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum BeadMethod {
    /// weldsight's robust default.
    #[default]
    Robust,
    /// The paper's second-derivative method, faithful.
    Derivative,
}

/// Acceptance limits of the paper (configurable).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AcceptanceLimits {
    /// Height interval `[min, max]` (mm).
    pub height_mm: [f64; 2],
    /// Width interval `[min, max]` (mm).
    pub width_mm: [f64; 2],
}

impl Default for AcceptanceLimits {
    fn default() -> Self {
        Self { height_mm: [MIN_HEIGHT_MM, MAX_HEIGHT_MM], width_mm: [MIN_WIDTH_MM, MAX_WIDTH_MM] }
    }
}

impl AcceptanceLimits {
    /// Checks that each interval is finite and ordered.
    pub fn validate(&self) -> Result<()> {
        for (name, [lo, hi]) in [("height_mm", self.height_mm), ("width_mm", self.width_mm)] {
            if !(lo.is_finite() && hi.is_finite() && lo >= 0.0 && lo <= hi) {
                return Err(FeatureError::param(
                    if name == "height_mm" { "height_mm" } else { "width_mm" },
                    format!("expected 0 <= min <= max, got [{lo}, {hi}]"),
                ));
            }
        }
        Ok(())
    }
}

/// Outcome of the acceptance rules (serialised `accept` / `warn` / `reject`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Verdict {
    /// Within limits.
    Accept,
    /// Above an upper limit: acceptable, but the operator is warned.
    Warn,
    /// Below a lower limit: the vessel is defective.
    Reject,
}

impl Verdict {
    /// `accept`, `warn` or `reject`.
    pub fn as_str(&self) -> &'static str {
        match self {
            Self::Accept => "accept",
            Self::Warn => "warn",
            Self::Reject => "reject",
        }
    }
}

/// The paper's rules: below either lower limit rejects; otherwise above an
/// upper limit warns; otherwise accepts. Returns the reasons, one per limit crossed.
pub fn verdict(width_mm: f64, height_mm: f64, limits: &AcceptanceLimits) -> (Verdict, Vec<String>) {
    let mut reject = Vec::new();
    let mut warn = Vec::new();
    let [hl, hh] = limits.height_mm;
    let [wl, wh] = limits.width_mm;
    if height_mm < hl {
        reject.push(format!("height {height_mm:.3} mm < {hl} mm"));
    }
    if width_mm < wl {
        reject.push(format!("width {width_mm:.3} mm < {wl} mm"));
    }
    if height_mm > hh {
        warn.push(format!("height {height_mm:.3} mm > {hh} mm"));
    }
    if width_mm > wh {
        warn.push(format!("width {width_mm:.3} mm > {wh} mm"));
    }
    if !reject.is_empty() {
        reject.extend(warn);
        (Verdict::Reject, reject)
    } else if !warn.is_empty() {
        (Verdict::Warn, warn)
    } else {
        (Verdict::Accept, Vec::new())
    }
}

/// Parameters of [`measure_bead`].
#[derive(Debug, Clone, PartialEq)]
pub struct BeadParams {
    /// Which method.
    pub method: BeadMethod,
    /// Stripe extraction of the robust method.
    pub ridge: RidgeParams,
    /// Threshold of the derivative method.
    pub bradley_roth: BradleyRoth,
    /// Step `h` of the derivative method (columns).
    pub derivative_step_px: usize,
    /// Span of base metal fitted on each side (mm).
    pub base_span_mm: f64,
}

impl Default for BeadParams {
    fn default() -> Self {
        Self {
            method: BeadMethod::Robust,
            ridge: RidgeParams::default(),
            bradley_roth: BradleyRoth { bright: true, ..BradleyRoth::default() },
            derivative_step_px: DEFAULT_DERIVATIVE_STEP_PX,
            base_span_mm: DEFAULT_BASE_SPAN_MM,
        }
    }
}

impl BeadParams {
    /// Checks every knob.
    pub fn validate(&self) -> Result<()> {
        self.ridge.validate()?;
        self.bradley_roth.validate()?;
        if !(1..=200).contains(&self.derivative_step_px) {
            return Err(FeatureError::param(
                "derivative_step_px",
                format!("expected 1..=200, got {}", self.derivative_step_px),
            ));
        }
        if !(self.base_span_mm > 1.0 && self.base_span_mm < 100.0) {
            return Err(FeatureError::param(
                "base_span_mm",
                format!("expected (1, 100) mm, got {}", self.base_span_mm),
            ));
        }
        Ok(())
    }
}

/// A measured bead.
#[derive(Debug, Clone, PartialEq)]
pub struct BeadMeasurement {
    /// Toe-to-toe distance in the cross-section (mm).
    pub width_mm: f64,
    /// Height above the toe line, perpendicular to it (mm).
    pub height_mm: f64,
    /// Left and right toe in the image `[u, v]`.
    pub toes_px: [[f64; 2]; 2],
    /// Crest in the image `[u, v]`.
    pub crest_px: [f64; 2],
    /// Left and right toe in the cross-section `[s, z]` (mm).
    pub toes_mm: [[f64; 2]; 2],
    /// Crest in the camera frame (mm).
    pub crest_camera_mm: [f64; 3],
    /// Columns of the stripe used.
    pub stripe_points: usize,
    /// Gaps in the stripe, `[first, last]` column.
    pub gaps: Vec<[usize; 2]>,
}

/// Buffers reused across frames.
#[derive(Debug, Clone, Default)]
pub struct BeadScratch {
    stray: StrayScratch,
    stripe: Stripe,
    stripe_scratch: StripeScratch,
    one_pixel: OnePixelScratch,
    rows: Vec<Option<usize>>,
    centres: Vec<Option<f64>>,
    d2: Vec<Option<f64>>,
    points: Vec<SectionPoint>,
    xy: Vec<[f64; 2]>,
    sh: Vec<[f64; 2]>,
    side: Vec<[f64; 2]>,
    weights: Vec<f64>,
    above: Vec<f64>,
    smooth: Vec<f64>,
    top: Vec<[f64; 2]>,
}

impl BeadScratch {
    /// Empty buffers.
    pub fn new() -> Self {
        Self::default()
    }
}

/// Measures the bead in one capture.
pub fn measure_bead(
    img: &GrayImage,
    geo: &StripeGeometry,
    p: &BeadParams,
    s: &mut BeadScratch,
) -> Result<BeadMeasurement> {
    p.validate()?;
    geo.check_size(img.width(), img.height())?;
    match p.method {
        BeadMethod::Robust => {
            extract_stripe(img, &p.ridge, &mut s.stripe_scratch, &mut s.stripe)?;
            triangulate(&s.stripe.centres, geo, &mut s.points);
            let gaps = s.stripe.gaps.clone();
            let dir = section_axis(s)?;
            robust(s, &dir, &geo.plane, p, gaps)
        }
        BeadMethod::Derivative => derivative(img, geo, p, s),
    }
}

fn section_axis(s: &mut BeadScratch) -> Result<Vec3> {
    if s.points.len() < 20 {
        return Err(FeatureError::not_found(
            "laser stripe",
            format!("only {} stripe points triangulated", s.points.len()),
        ));
    }
    let dir = stripe_direction(&s.points, &mut s.xy)
        .ok_or_else(|| FeatureError::not_found("laser stripe", "the stripe points are degenerate"))?;
    project_to_section(&mut s.points, &dir);
    Ok(dir)
}

/// Height-up section `(s, −z)` of the points.
fn fill_section(points: &[SectionPoint], out: &mut Vec<[f64; 2]>) {
    out.clear();
    out.extend(points.iter().map(|q| [q.s, -q.z]));
}

fn robust(
    s: &mut BeadScratch,
    dir: &Vec3,
    plane: &LaserPlane,
    p: &BeadParams,
    gaps: Vec<[usize; 2]>,
) -> Result<BeadMeasurement> {
    drop_outliers(&mut s.points, &mut s.stray);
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
    let tl = hinge_toe(pts, &base_l, sl0, peaks[0], 1.0, &mut s.side)?;
    let tr = hinge_toe(pts, &base_r, sr0, peaks[1], -1.0, &mut s.side)?;
    let toe_l = [tl, base_l.at(tl)];
    let toe_r = [tr, base_r.at(tr)];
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
    finish(s, dir, plane, [toe_l, toe_r], crest, width, height, gaps)
}

#[allow(clippy::too_many_arguments)]
fn finish(
    s: &BeadScratch,
    dir: &Vec3,
    plane: &LaserPlane,
    toes: [[f64; 2]; 2],
    crest: [f64; 2],
    width: f64,
    height: f64,
    gaps: Vec<[usize; 2]>,
) -> Result<BeadMeasurement> {
    // Image positions: interpolate the columns of the section points.
    let px = |sv: f64| -> [f64; 2] {
        let pts = &s.points;
        let i = pts.partition_point(|q| q.s < sv).clamp(1, pts.len().saturating_sub(1).max(1));
        match (pts.get(i - 1), pts.get(i)) {
            (Some(a), Some(b)) if (b.s - a.s).abs() > 1e-12 => {
                let t = ((sv - a.s) / (b.s - a.s)).clamp(0.0, 1.0);
                [a.u + t * (b.u - a.u), a.v + t * (b.v - a.v)]
            }
            (Some(a), _) => [a.u, a.v],
            _ => [0.0, 0.0],
        }
    };
    let crest_cam = section_to_camera_point(crest, dir, plane);
    if !(width.is_finite() && height.is_finite()) {
        return Err(FeatureError::not_found("weld bead", "the fit did not converge"));
    }
    Ok(BeadMeasurement {
        width_mm: width,
        height_mm: height,
        toes_px: [px(toes[0][0]), px(toes[1][0])],
        crest_px: px(crest[0]),
        toes_mm: [[toes[0][0], -toes[0][1]], [toes[1][0], -toes[1][1]]],
        crest_camera_mm: [crest_cam.x, crest_cam.y, crest_cam.z],
        stripe_points: s.points.len(),
        gaps,
    })
}

fn section_to_camera_point(q: [f64; 2], dir: &Vec3, plane: &LaserPlane) -> Vec3 {
    crate::section::section_to_camera(q[0], -q[1], dir, plane).unwrap_or_else(|| Vec3::new(q[0], 0.0, -q[1]))
}

fn median_spacing(pts: &[[f64; 2]], d: &mut Vec<f64>) -> f64 {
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
fn smoothing_half(pts: &[[f64; 2]], spacing: &mut Vec<f64>) -> usize {
    ((BEAD_SMOOTHING_MM / 2.0 / median_spacing(pts, spacing)).round() as usize).clamp(2, 30)
}

/// The maximum of `ys` smoothed over [`BEAD_SMOOTHING_MM`] along the points'
/// first coordinate: its index and value; the smoothed values end in `smooth`.
fn smoothed_peak(pts: &[[f64; 2]], ys: &[f64], spacing: &mut Vec<f64>, smooth: &mut Vec<f64>) -> Option<(usize, f64)> {
    moving_average(ys, smoothing_half(pts, spacing), smooth);
    smooth.iter().copied().enumerate().max_by(|a, b| a.1.total_cmp(&b.1))
}

/// Both toes' guesses and crest heights of [`walk_above`].
fn walk_both(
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
fn walk_above(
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

/// A downward quadratic through at least [`CREST_MIN_POINTS`] points, and its vertex.
fn crest_fit(pts: &[[f64; 2]]) -> Option<(Polynomial, f64)> {
    if pts.len() < CREST_MIN_POINTS {
        return None;
    }
    let f = fit_polynomial(pts, None, 2)?;
    let x = f.concave_vertex()?;
    Some((f, x))
}

fn moving_average(x: &[f64], half: usize, out: &mut Vec<f64>) {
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
fn base_metal(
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
fn shared_base(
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

fn side_base(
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
    let span = side.last().map_or(0.0, |q| q[0]) - side.first().map_or(0.0, |q| q[0]);
    // A curved wall needs the quadratic; a short span cannot support it.
    let degree = if span > 6.0 { 2 } else { 1 };
    fit_polynomial_robust(side, degree, w)
        .ok_or_else(|| FeatureError::not_found("base metal", "the base metal could not be fitted"))
}

/// Hinge fit of one toe: `e = 0` on the base side of `t`, `e = b1·d + b2·d²`
/// on the bead side (`d` the distance past `t`). `sign` is +1 for the left
/// toe (bead at larger s), −1 for the right.
fn hinge_toe(
    pts: &[[f64; 2]],
    base: &Polynomial,
    guess: f64,
    hmax: f64,
    sign: f64,
    buf: &mut Vec<[f64; 2]>,
) -> Result<f64> {
    // (d, e) with d measured toward the bead from the guess.
    buf.clear();
    for q in pts {
        let d = sign * (q[0] - guess);
        let e = q[1] - base.at(q[0]);
        if (-(HINGE_BASE_MM + TOE_SCAN_RANGE_MM)..=TOE_SCAN_RANGE_MM + FLANK_SPAN_MM).contains(&d)
            && e < HINGE_FLANK_FRACTION * hmax
        {
            buf.push([d, e]);
        }
    }
    if buf.len() < 8 {
        return Err(FeatureError::not_found("weld toe", "too few stripe points near the toe"));
    }
    // Coarse scan over the whole range, then a fine one around the best.
    let coarse = |t: f64| hinge_sse(buf, t);
    let mut best = (f64::INFINITY, 0.0);
    let steps = (2.0 * TOE_SCAN_RANGE_MM / TOE_COARSE_STEP_MM).round() as usize;
    for k in 0..=steps {
        let t = -TOE_SCAN_RANGE_MM + k as f64 * TOE_COARSE_STEP_MM;
        let e = coarse(t);
        if e < best.0 {
            best = (e, t);
        }
    }
    let fine_steps = (2.0 * TOE_COARSE_STEP_MM / TOE_SCAN_STEP_MM).round() as usize;
    let t0 = best.1 - TOE_COARSE_STEP_MM;
    let mut sse = [f64::INFINITY; 64];
    let mut kbest = 0;
    for k in 0..=fine_steps.min(sse.len() - 1) {
        sse[k] = hinge_sse(buf, t0 + k as f64 * TOE_SCAN_STEP_MM);
        if sse[k] < sse[kbest] {
            kbest = k;
        }
    }
    let mut t = t0 + kbest as f64 * TOE_SCAN_STEP_MM;
    if kbest > 0 && kbest < fine_steps.min(sse.len() - 1) {
        let (a, b, c) = (sse[kbest - 1], sse[kbest], sse[kbest + 1]);
        let denom = a - 2.0 * b + c;
        if denom > 0.0 {
            t += TOE_SCAN_STEP_MM * (0.5 * (a - c) / denom).clamp(-0.5, 0.5);
        }
    }
    let toe = guess + sign * t;
    // A toe next to a gap of the stripe (a dropout, glare) is not measured:
    // the kink is not in the data, and a guess is not a measurement. The
    // stretch checked runs from a little on the base side to well up the flank.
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
    if let Some((gap, a, b)) = widest
        && gap > MAX_TOE_GAP_MM
    {
        return Err(FeatureError::not_found(
            "weld toe",
            format!("the stripe has a {gap:.1} mm gap at the toe ({a:.1} to {b:.1} mm along the stripe)"),
        ));
    }
    Ok(toe)
}

fn hinge_sse(buf: &[[f64; 2]], t: f64) -> f64 {
    // Linear least squares for b1, b2 on points past t; zero model before it.
    let (mut s11, mut s12, mut s22, mut r1, mut r2, mut base) = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0);
    let mut ee = 0.0;
    for &[d, e] in buf {
        let x = d - t;
        if x <= 0.0 {
            base += e * e;
        } else {
            let x2 = x * x;
            s11 += x2;
            s12 += x2 * x;
            s22 += x2 * x2;
            r1 += x * e;
            r2 += x2 * e;
            ee += e * e;
        }
    }
    let det = s11 * s22 - s12 * s12;
    if det.abs() < 1e-18 {
        return base + ee;
    }
    let b1 = (r1 * s22 - r2 * s12) / det;
    let b2 = (s11 * r2 - s12 * r1) / det;
    // A weld flank leaves the toe concave (b2 ≤ 0) and rising (b1 ≥ 0); a
    // convex start is noise or blur before the real toe, so it gets the
    // straight flank instead.
    if b2 > 0.0 {
        let b1 = (r1 / s11).max(0.0);
        return base + (ee - b1 * r1).max(0.0);
    }
    // Residual sum of squares of the flank: Σe² − b·(Aᵀe).
    base + (ee - b1 * r1 - b2 * r2).max(0.0)
}

/// Height above the toe line and the crest point: a quadratic fitted over a
/// window of the chord centred on the smoothed peak. The window is chosen by
/// position, not by height, so noise cannot select itself into the fit; it
/// widens with the noise-to-height ratio (more averaging), from
/// [`CREST_MIN_FRACTION`] to [`CREST_MAX_FRACTION`] of the width. Where the
/// noise is at least [`CAP_MIN_NOISE_RATIO`] of the height, the maximum of a
/// cap through both toes fitted over the whole chord ([`cap_height`]) is
/// taken instead, when that fit succeeds.
fn crest_height(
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
fn cap_height(points: &[[f64; 2]], len: f64, rows: &mut Vec<[f64; 2]>, w: &mut Vec<f64>) -> Option<(f64, f64)> {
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

fn derivative(img: &GrayImage, geo: &StripeGeometry, p: &BeadParams, s: &mut BeadScratch) -> Result<BeadMeasurement> {
    paper_stripe(img, &p.bradley_roth, &mut s.one_pixel, &mut s.rows)?;
    // Height-like profile in pixels: up is positive.
    s.centres.clear();
    s.centres.extend(s.rows.iter().map(|r| r.map(|v| -(v as f64))));
    let h = p.derivative_step_px;
    second_difference(&s.centres, h, &mut s.d2);
    let (ic, _) =
        s.d2.iter().enumerate().filter_map(|(i, d)| d.map(|d| (i, d))).min_by(|a, b| a.1.total_cmp(&b.1)).ok_or_else(
            || FeatureError::not_found("weld bead", "the one-pixel stripe is shorter than the derivative stencil"),
        )?;
    let argmax = |range: std::ops::Range<usize>| {
        s.d2.get(range.clone())
            .unwrap_or(&[])
            .iter()
            .enumerate()
            .filter_map(|(i, d)| d.map(|d| (i + range.start, d)))
            .max_by(|a, b| a.1.total_cmp(&b.1))
            .map(|(i, _)| i)
    };
    let il = argmax(0..ic).ok_or_else(|| FeatureError::not_found("weld bead edge", "no left edge"))?;
    let ir = argmax(ic + 1..s.d2.len()).ok_or_else(|| FeatureError::not_found("weld bead edge", "no right edge"))?;
    s.centres.clear();
    s.centres.extend(s.rows.iter().map(|r| r.map(|v| v as f64)));
    triangulate(&s.centres, geo, &mut s.points);
    let dir = section_axis(s)?;
    let at = |u: usize| -> Result<[f64; 2]> {
        let v = s
            .rows
            .get(u)
            .copied()
            .flatten()
            .ok_or_else(|| FeatureError::not_found("weld bead", "feature column has no stripe"))?;
        let pnt = geo
            .table
            .triangulate(&geo.plane, u as f64, v as f64)
            .ok_or_else(|| FeatureError::not_found("weld bead", "feature point does not triangulate"))?;
        Ok([pnt.dot(&dir), -pnt.z])
    };
    let (tl, c, tr) = (at(il)?, at(ic)?, at(ir)?);
    let (dx, dy) = (tr[0] - tl[0], tr[1] - tl[1]);
    let width = (dx * dx + dy * dy).sqrt();
    let height = if width > 0.0 { (dx * (c[1] - tl[1]) - dy * (c[0] - tl[0])) / width } else { 0.0 };
    let mut m = finish(s, &dir, &geo.plane, [tl, tr], c, width, height, Vec::new())?;
    let row = |u: usize| s.rows.get(u).copied().flatten().map_or(0.0, |v| v as f64);
    m.toes_px = [[il as f64, row(il)], [ir as f64, row(ir)]];
    m.crest_px = [ic as f64, row(ic)];
    Ok(m)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn acceptance_rules_follow_the_paper() {
        let l = AcceptanceLimits::default();
        assert_eq!(verdict(8.0, 1.0, &l).0, Verdict::Accept);
        assert_eq!(verdict(8.0, 1.6, &l).0, Verdict::Warn);
        assert_eq!(verdict(9.5, 1.0, &l).0, Verdict::Warn);
        assert_eq!(verdict(6.9, 1.0, &l).0, Verdict::Reject);
        assert_eq!(verdict(8.0, 0.4, &l).0, Verdict::Reject);
        // Below one limit and above another: rejected, both reasons given.
        let (v, reasons) = verdict(9.5, 0.4, &l);
        assert_eq!(v, Verdict::Reject);
        assert_eq!(reasons.len(), 2);
        assert!(AcceptanceLimits { height_mm: [1.0, 0.5], ..l }.validate().is_err());
    }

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

    #[test]
    fn a_toe_inside_a_stripe_gap_is_not_measured() {
        // The same kink, but the stripe is missing from 2.8 to 4.6 mm.
        let pts: Vec<[f64; 2]> = (0..120)
            .map(|i| i as f64 * 0.1)
            .filter(|x| !(2.8..4.6).contains(x))
            .map(|x| {
                let d = x - 3.37;
                [x, if d > 0.0 { 0.6 * d - 0.05 * d * d } else { 0.0 }]
            })
            .collect();
        let base = Polynomial::from_array(0.0, [0.0, 0.0]);
        let t = hinge_toe(&pts, &base, 3.0, 2.0, 1.0, &mut Vec::new());
        assert!(matches!(&t, Err(FeatureError::NotFound { what: "weld toe", .. })), "{t:?}");
    }

    #[test]
    fn hinge_finds_a_kink_between_samples() {
        // Base at 0 up to 3.37, then a concave flank 0.6·d − 0.05·d².
        let pts: Vec<[f64; 2]> = (0..120)
            .map(|i| {
                let x = i as f64 * 0.1;
                let d = x - 3.37;
                [x, if d > 0.0 { 0.6 * d - 0.05 * d * d } else { 0.0 }]
            })
            .collect();
        let base = Polynomial::from_array(0.0, [0.0, 0.0]);
        let t = hinge_toe(&pts, &base, 3.0, 2.0, 1.0, &mut Vec::new());
        assert!(t.is_ok_and(|t| (t - 3.37).abs() < 2e-3));
    }
}
