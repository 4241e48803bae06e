//! The input image of the alignment CNN (Cruz et al. 2020, §2.1–2.2): the
//! laser stripe of a butt joint reduced to a one-pixel line and drawn into a
//! small image that the CNN classifies as aligned or misaligned.
//!
//! The paper binarizes (Bradley–Roth), keeps the biggest object, thins the
//! line to one pixel per column and feeds the 320×480 binary image to the
//! CNN. Two things of that chain lose the answer: at an open joint the stripe
//! splits in two and "biggest object" drops one plate with its step, and a
//! one-pixel line shrunk to a small input loses the sub-pixel position that
//! carries a 1 mm step (a few pixels at 640 wide). Here, instead:
//!
//! 1. the stripe centre per column: weldsight's sub-pixel ridge centre
//!    ([`crate::stripe::centre`], default) or the paper's one-pixel line
//!    ([`crate::stripe::one_pixel`], [`StripeSource::Paper`]); both plates
//!    are kept, never only the largest object;
//! 2. the centres are triangulated into the cross-section (mm, from the
//!    calibration: the input means the same millimetres on every sensor);
//! 3. the joint is the split of the section where one wall plus a step fits
//!    best (as [`crate::butt_joint`]), and the window is centred on it;
//! 4. the wall (offset, slope, curvature; fitted jointly with a step term, so
//!    that the step does not tilt it) is subtracted, and the level is centred
//!    between the two plates: the plates lie flat, each at its own height.
//!    The fit is the geometric measurement's own (`butt_joint`'s robust
//!    shared wall over [`WALL_SPAN_MM`] of each plate, wider than the drawn
//!    window), so the step the CNN sees is the best the section gives;
//! 5. the points are drawn as a one-pixel line in a [`INPUT_ROWS`]×[`INPUT_COLS`]
//!    image, each point a Gaussian of [`LINE_SIGMA_ROWS`] rows in its column:
//!    the line's row is sub-pixel, read from the intensity profile of the
//!    column, so the step survives the small input. Columns without stripe
//!    (the root opening, dropouts) stay black.
//!
//! Contract: the image is row-major, `rows × cols` values in `[0, 1]`; row
//! pitch [`ROW_PITCH_MM`] (up = higher, toward the camera), column pitch
//! [`COL_PITCH_MM`], centred on the joint. A 1 mm step is 8 rows. Errors:
//! `NotFound` when the stripe has too few points or does not split into two
//! plates, `Param` for bad parameters. All buffers are reused across frames.

use crate::butt_joint::{best_split, shared_wall_step, snap_to_gap};
use crate::image::{BradleyRoth, GrayImage};
use crate::section::{SectionPoint, StrayScratch, StripeGeometry, stripe_section};
use crate::stripe::one_pixel::{OnePixelScratch, paper_stripe};
use crate::stripe::{RidgeParams, Stripe, StripeScratch, extract_stripe};
use crate::{FeatureError, Result};

/// Rows of the input image (32 × 0.125 mm: ±2 mm around the level between the plates).
pub const INPUT_ROWS: usize = 32;
/// Columns of the input image (16 × 1.5 mm: ±12 mm around the joint). The
/// plates are flat once the wall is removed, so columns can be wide; rows
/// carry the step and are fine.
pub const INPUT_COLS: usize = 16;
/// Height of one row (mm): a 1 mm step is 8 rows.
pub const ROW_PITCH_MM: f64 = 0.125;
/// Width of one column across the joint (mm).
pub const COL_PITCH_MM: f64 = 1.5;
/// Standard deviation of the drawn line (rows): wide enough that its row is
/// read to a small fraction of a row from the column's intensity profile.
pub const LINE_SIGMA_ROWS: f64 = 1.0;
/// Points this close (mm) to a plate edge are left out of the wall fit (edge
/// rounding), as in the geometric joint measurement.
pub const EDGE_MARGIN_MM: f64 = crate::butt_joint::DEFAULT_EDGE_MARGIN_MM;
/// Fewest triangulated stripe points.
const MIN_POINTS: usize = 80;
/// Plate span (mm) from each edge that the wall is fitted on, as the
/// geometric joint measurement's default ([`crate::butt_joint::DEFAULT_FIT_SPAN_MM`]):
/// wider than the drawn window, so the step is the measurement's.
pub const WALL_SPAN_MM: f64 = crate::butt_joint::DEFAULT_FIT_SPAN_MM;

/// Which stripe extractor feeds the input.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum StripeSource {
    /// weldsight's sub-pixel ridge centre (default).
    #[default]
    Robust,
    /// The paper's chain: Bradley–Roth, biggest object, one pixel per column.
    Paper,
}

impl StripeSource {
    /// `robust` or `paper`.
    pub fn as_str(&self) -> &'static str {
        match self {
            Self::Robust => "robust",
            Self::Paper => "paper",
        }
    }

    /// Parses [`Self::as_str`].
    pub fn parse(s: &str) -> Option<Self> {
        match s {
            "robust" => Some(Self::Robust),
            "paper" => Some(Self::Paper),
            _ => None,
        }
    }
}

/// Parameters of [`align_input`]; defaults are the constants above.
#[derive(Debug, Clone, PartialEq)]
pub struct AlignInputParams {
    /// Rows of the image.
    pub rows: usize,
    /// Columns of the image.
    pub cols: usize,
    /// Row pitch (mm).
    pub row_pitch_mm: f64,
    /// Column pitch (mm).
    pub col_pitch_mm: f64,
    /// Line width, standard deviation in rows.
    pub line_sigma_rows: f64,
    /// Stripe extractor.
    pub source: StripeSource,
    /// Ridge parameters of the robust extractor.
    pub ridge: RidgeParams,
    /// Threshold of the paper's extractor.
    pub bradley_roth: BradleyRoth,
}

impl Default for AlignInputParams {
    fn default() -> Self {
        Self {
            rows: INPUT_ROWS,
            cols: INPUT_COLS,
            row_pitch_mm: ROW_PITCH_MM,
            col_pitch_mm: COL_PITCH_MM,
            line_sigma_rows: LINE_SIGMA_ROWS,
            source: StripeSource::Robust,
            ridge: RidgeParams::default(),
            bradley_roth: BradleyRoth { bright: true, ..BradleyRoth::default() },
        }
    }
}

impl AlignInputParams {
    /// Checks the ranges.
    pub fn validate(&self) -> Result<()> {
        if !(4..=512).contains(&self.rows) || !(4..=512).contains(&self.cols) {
            return Err(FeatureError::param(
                "rows/cols",
                format!("expected 4..=512 each, got {}x{}", self.rows, self.cols),
            ));
        }
        for (name, v) in [("row_pitch_mm", self.row_pitch_mm), ("col_pitch_mm", self.col_pitch_mm)] {
            if !(v > 0.0 && v <= 10.0) {
                return Err(FeatureError::param(name, format!("expected (0, 10] mm, got {v}")));
            }
        }
        if !(0.25..=4.0).contains(&self.line_sigma_rows) {
            return Err(FeatureError::param(
                "line_sigma_rows",
                format!("expected [0.25, 4] rows, got {}", self.line_sigma_rows),
            ));
        }
        self.ridge.validate()
    }

    /// Values in one image.
    pub fn len(&self) -> usize {
        self.rows * self.cols
    }

    /// True for a zero-sized image (never, once validated).
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// What [`align_input`] found besides the image.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AlignFrame {
    /// Joint column in the image (px).
    pub joint_u: f64,
    /// Stripe points drawn into the input.
    pub points: usize,
}

/// Buffers reused across frames.
#[derive(Debug, Clone, Default)]
pub struct AlignScratch {
    stripe: Stripe,
    stripe_scratch: StripeScratch,
    one_pixel: OnePixelScratch,
    rows: Vec<Option<usize>>,
    centres: Vec<Option<f64>>,
    points: Vec<SectionPoint>,
    xy: Vec<[f64; 2]>,
    moments: Vec<[f64; 9]>,
    weights: Vec<f64>,
    rows_fit: Vec<[f64; 2]>,
    count: Vec<f32>,
    stray: StrayScratch,
}

impl AlignScratch {
    /// Empty buffers.
    pub fn new() -> Self {
        Self::default()
    }
}

/// Draws the CNN input of one capture into `out` (`rows × cols`, row-major).
pub fn align_input(
    img: &GrayImage,
    geo: &StripeGeometry,
    p: &AlignInputParams,
    s: &mut AlignScratch,
    out: &mut [f32],
) -> Result<AlignFrame> {
    p.validate()?;
    if out.len() != p.len() {
        return Err(FeatureError::param("out", format!("expected {} values, got {}", p.len(), out.len())));
    }
    geo.check_size(img.width(), img.height())?;
    let centres = match p.source {
        StripeSource::Robust => {
            extract_stripe(img, &p.ridge, &mut s.stripe_scratch, &mut s.stripe)?;
            &s.stripe.centres
        }
        StripeSource::Paper => {
            paper_stripe(img, &p.bradley_roth, &mut s.one_pixel, &mut s.rows)?;
            s.centres.clear();
            s.centres.extend(s.rows.iter().map(|r| r.map(|v| v as f64)));
            &s.centres
        }
    };
    stripe_section(centres, geo, MIN_POINTS, &mut s.points, &mut s.xy, &mut s.stray)?;
    let split = snap_to_gap(&s.points, best_split(&s.points, &mut s.moments)?);
    let (Some(last_l), Some(first_r)) = (s.points.get(split), s.points.get(split + 1)) else {
        return Err(FeatureError::not_found("butt joint", "the stripe does not split into two plates"));
    };
    let (edge_l, edge_r) = (last_l.s, first_r.s);
    let joint_s = 0.5 * (edge_l + edge_r);
    let joint_u = 0.5 * (last_l.u + first_r.u);
    let half = 0.5 * p.cols as f64 * p.col_pitch_mm;
    let (left, right) = s.points.split_at(split + 1);
    let (beta, _, _) = shared_wall_step(
        left,
        right,
        [edge_l, edge_r],
        joint_s,
        [EDGE_MARGIN_MM, WALL_SPAN_MM],
        &mut s.rows_fit,
        &mut s.weights,
    )
    .ok_or_else(|| {
        FeatureError::not_found(
            "butt joint",
            format!("a plate has too few stripe points within {WALL_SPAN_MM} mm of the joint"),
        )
    })?;
    let (wall, step) = ([beta[0], beta[1], beta[2]], beta[3]);
    // Draw: left plate at −step/2, right at +step/2 after the wall is removed.
    out.fill(0.0);
    s.count.clear();
    s.count.resize(p.cols, 0.0);
    let centre_row = 0.5 * p.rows as f64 - 0.5;
    let inv2s2 = 1.0 / (2.0 * p.line_sigma_rows * p.line_sigma_rows);
    let reach = (3.0 * p.line_sigma_rows).ceil() as isize;
    let mut drawn = 0;
    for q in &s.points {
        let x = q.s - joint_s;
        let c = ((x + half) / p.col_pitch_mm).floor();
        if !(0.0..p.cols as f64).contains(&c) {
            continue;
        }
        let c = c as usize;
        // Levelled height: the wall removed, the level halfway between the plates.
        let y = -q.z - (wall[0] + wall[1] * x + wall[2] * x * x) - 0.5 * step;
        let r0 = (centre_row - y / p.row_pitch_mm).clamp(0.0, p.rows as f64 - 1.0);
        let base = r0.round() as isize;
        for dr in -reach..=reach {
            let r = base + dr;
            if !(0..p.rows as isize).contains(&r) {
                continue;
            }
            let d = r as f64 - r0;
            if let Some(v) = out.get_mut(r as usize * p.cols + c) {
                *v += (-(d * d) * inv2s2).exp() as f32;
            }
        }
        if let Some(n) = s.count.get_mut(c) {
            *n += 1.0;
        }
        drawn += 1;
    }
    for row in out.chunks_exact_mut(p.cols) {
        for (v, n) in row.iter_mut().zip(&s.count) {
            if *n > 0.0 {
                *v /= n;
            }
        }
    }
    Ok(AlignFrame { joint_u, points: drawn })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rejects_a_wrong_output_length() {
        let p = AlignInputParams::default();
        assert!(p.validate().is_ok());
        assert_eq!(p.len(), INPUT_ROWS * INPUT_COLS);
        let bad = AlignInputParams { line_sigma_rows: 0.0, ..AlignInputParams::default() };
        assert!(bad.validate().is_err());
    }
}
