//! Weld-bead width and height from a laser stripe, and the LPG paper's
//! acceptance rules (papers/lpg-vessel-cnn-cruz2020.txt §2.3).
//!
//! Two methods, both triangulated to millimetres in the weld's cross-section
//! (see [`crate::section`]); width is the distance between the toes, height
//! the largest distance of the bead above the line joining them, measured
//! perpendicular to that line (FORMATS.md):
//!
//! - [`BeadMethod::Derivative`], the paper's, faithful (`bead/derivative.rs`): the
//!   one-pixel stripe (Bradley–Roth, largest object), its second difference
//!   with step `h` (Eq. 3); the minimum is the bead centre, the maxima on
//!   either side the edges. The three feature points are triangulated.
//! - [`BeadMethod::Robust`], weldsight's default (`bead/robust.rs`, `toe.rs`,
//!   `crest.rs`): the sub-pixel ridge stripe ([`crate::stripe::centre`]) into
//!   the section ([`crate::section::stripe_section`]); a robust (Tukey)
//!   quadratic through the whole section finds the bead as the region
//!   standing above the wall, and first toe guesses where it falls to 30 %
//!   of its peak; the base metal is one robust wall under the bead with a
//!   step between the plates (or a robust polynomial per side where the
//!   plates meet at an angle); the guesses are walked again above each
//!   side's own base, then on down to the noise floor (a toe is where the
//!   added metal's thickness reaches zero, not where the bead falls to a
//!   fraction of its peak), the bases refitted beyond them where they moved;
//!   each toe is a hinge fit — zero above the base before the toe, a cubic
//!   flank after it (concave flanks and a smooth bell's convex skirt alike),
//!   the toe position scanned at 0.01 mm and refined by a parabola through
//!   the residuals; where the stripe drops out at the toe the toe is
//!   estimated across the gap, where the base and the flank fit meet, and
//!   reported with the gap and an uncertainty ([`BeadMeasurement::toe_gap_mm`],
//!   [`BeadMeasurement::toe_uncertainty_mm`]), refused only when that
//!   uncertainty is over [`BeadParams::max_toe_uncertainty_mm`]; the height
//!   is the vertex of a quadratic through the top of the bead, or where the
//!   noise is a sizeable part of the height, the maximum of a cap through
//!   both toes fitted over the whole chord (the maxima of degrees 2–4
//!   averaged with their BIC weights), so one noisy point cannot set it.
//!
//! Contract: millimetres; `toes_px` and `crest_px` are `[u, v]` image points;
//! a section without a bead above the base metal is a `NotFound` error.

mod crest;
mod derivative;
mod robust;
mod toe;

use crate::camera::{LaserPlane, Vec3};
use crate::image::{BradleyRoth, GrayImage};
use crate::section::{SectionFrame, SectionPoint, StrayScratch, StripeGeometry, stripe_section};
use crate::stripe::one_pixel::OnePixelScratch;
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
/// Largest one-sigma uncertainty (mm) of a toe estimated across a stripe
/// gap: a quarter of the paper's 2 mm width band (7–9 mm), so that with both
/// toes estimated the width is still known to about a third of the band.
pub const DEFAULT_MAX_TOE_UNCERTAINTY_MM: f64 = 0.5;
/// Fewest triangulated stripe points a bead is measured on.
const MIN_STRIPE_POINTS: usize = 20;
/// Smallest bead height (mm) the robust method accepts as a bead.
pub const MIN_BEAD_HEIGHT_MM: f64 = 0.08;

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
    /// A toe estimated across a stripe gap with a larger one-sigma
    /// uncertainty (mm) than this is refused (robust method).
    pub max_toe_uncertainty_mm: f64,
}

impl Default for BeadParams {
    fn default() -> Self {
        Self {
            method: BeadMethod::Robust,
            ridge: RidgeParams::default(),
            bradley_roth: BradleyRoth { bright: true, ..BradleyRoth::default() },
            derivative_step_px: DEFAULT_DERIVATIVE_STEP_PX,
            base_span_mm: DEFAULT_BASE_SPAN_MM,
            max_toe_uncertainty_mm: DEFAULT_MAX_TOE_UNCERTAINTY_MM,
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
        if !(self.max_toe_uncertainty_mm > 0.0 && self.max_toe_uncertainty_mm <= 5.0) {
            return Err(FeatureError::param(
                "max_toe_uncertainty_mm",
                format!("expected (0, 5] mm, got {}", self.max_toe_uncertainty_mm),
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
    /// Width (mm) of the stripe gap each toe (left, right) was estimated
    /// across; 0 where the stripe covers the toe (robust method; the
    /// derivative method reports 0).
    pub toe_gap_mm: [f64; 2],
    /// One-sigma uncertainty (mm) of each toe's position along the section
    /// (robust method, from its hinge fit; 0 for the derivative method).
    pub toe_uncertainty_mm: [f64; 2],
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

    /// The stripe points of the last measured section, in stripe order
    /// (image `u`, `v` and section `s`, `z`); what an overlay draws.
    pub fn section_points(&self) -> &[SectionPoint] {
        &self.points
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
            let frame =
                stripe_section(&s.stripe.centres, geo, MIN_STRIPE_POINTS, &mut s.points, &mut s.xy, &mut s.stray)?;
            let gaps = s.stripe.gaps.clone();
            robust::robust(s, &frame, &geo.plane, p, gaps)
        }
        BeadMethod::Derivative => derivative::derivative(img, geo, p, s),
    }
}

/// Height-up section `(s, −z)` of the points.
pub(super) fn fill_section(points: &[SectionPoint], out: &mut Vec<[f64; 2]>) {
    out.clear();
    out.extend(points.iter().map(|q| [q.s, -q.z]));
}

#[allow(clippy::too_many_arguments)]
pub(super) fn finish(
    s: &BeadScratch,
    frame: &SectionFrame,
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
    let crest_cam = section_to_camera_point(crest, frame, plane);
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
        toe_gap_mm: [0.0; 2],
        toe_uncertainty_mm: [0.0; 2],
    })
}

fn section_to_camera_point(q: [f64; 2], frame: &SectionFrame, plane: &LaserPlane) -> Vec3 {
    frame.to_camera(q[0], -q[1], plane).unwrap_or_else(|| frame.along * q[0] - frame.depth * q[1])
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
}
