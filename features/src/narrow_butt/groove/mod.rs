//! The groove of a narrow butt under the uniform surface light source, after
//! Zeng et al. (2016) §2.2 (Fig. 10): ROI tracking (the whole image first,
//! then a half-size ROI centred on the last groove), segmentation, closing,
//! connected components keeping at most the five largest above an area
//! threshold, the component with the minimum area-to-perimeter ratio (APR) as
//! the groove, its centre per row, and the separation degree J (Eq. 2).
//!
//! Two methods share the chain:
//! - [`GrooveMethod::Paper`], as written: Canny edges, closing with a square
//!   of radius [`GrooveParams::close_radius_px`] to join the two groove edges
//!   into one region (holes filled, as the flood fill of step 4 does), and the centre of the region's span in each row (half a
//!   pixel resolution). A groove wider than the closing element stays two
//!   edge lines, and a long thin scratch can have a lower APR than the groove.
//! - [`GrooveMethod::Robust`] (default): the base metal is near saturation
//!   and the groove near zero, so a pixel is dark when it is below
//!   [`GrooveParams::dark_fraction`] of its row's upper quartile (arc glare
//!   raises both); a light closing heals spatter; candidates must span
//!   [`GrooveParams::min_span`] of the ROI height (the groove crosses the
//!   field; stains and scratches do not); the centre in each row is the
//!   midpoint of the two sub-pixel half-level crossings of the grey profile,
//!   each side with its own base level. If the ROI loses the groove, the
//!   full frame is searched at once.
//!
//!   Speed (robust only; the paper's chain keeps the half-size ROI): the
//!   full frame is first searched coarse to fine: the same chain on a copy
//!   decimated [`COARSE_FACTOR`]× by block means (areas scaled, closing
//!   radius 1) picks the groove region, and the full-resolution chain then
//!   runs on the band of columns it covers, ±[`COARSE_MARGIN_PX`]. Tracking
//!   keeps the paper's half-height rows but only the columns of the last
//!   groove ±[`BAND_MARGIN_PX`]. A band whose groove comes within
//!   [`BAND_GUARD_PX`] of a cut side, or that finds no groove, falls back to
//!   the whole frame at full resolution, so the band never clips the groove's
//!   base levels. J is then measured within the band.
//!
//! Contract: columns and rows in pixels of the full image (origin at the
//! centre of the top-left pixel); `centres[v]` is `None` where the groove is
//! not found in row `v` or lies outside the ROI. A frame without a groove is a
//! [`FeatureError::NotFound`]. All buffers are reused across frames.
//!
//! Files: [`tracker`] runs the chain and keeps the per-stream state,
//! [`regions`] is the area-to-perimeter search over the labelled regions,
//! [`profile`] the per-row grey-level steps (dark mask, sub-pixel crossings,
//! trace screening, decimation, separation degree).

mod profile;
mod regions;
mod tracker;

pub use tracker::GrooveTracker;

use super::super::image::edges::{CannyParams, DEFAULT_SIGMA};
use crate::{FeatureError, Result};

/// The paper's ROI: half the image width and height.
pub const ROI_FRACTION: f64 = 0.5;
/// The paper keeps at most five connected domains.
pub const MAX_REGIONS: usize = 5;
/// Regions smaller than this (pixels) are isolated noise (the paper's area threshold).
pub const MIN_AREA_PX: usize = 600;
/// Closing radius of the paper's chain (the paper does not state it): joins
/// groove edges up to 2r px apart, 0.5 mm at 12.5 µm/px. Wider grooves stay
/// two edge lines; a radius for 0.8 mm (34 px) merges the groove with the
/// stains and scratches around it on the simulated plates.
pub const CLOSE_RADIUS_PX: usize = 20;
/// Closing radius of the robust chain (heals spatter and noise breaks).
pub const ROBUST_CLOSE_RADIUS_PX: usize = 2;
/// Robust: a pixel is dark below this fraction of its row's upper quartile.
pub const DARK_FRACTION: f64 = 0.5;
/// Robust: a groove candidate spans at least this fraction of the ROI height.
pub const MIN_SPAN: f64 = 0.6;
/// Canny thresholds of the paper's chain (8-bit gradient units).
pub const CANNY_LOW: f32 = 40.0;
/// High Canny threshold.
pub const CANNY_HIGH: f32 = 100.0;
/// Robust: the row quartile is taken over every this-many pixels.
const QUARTILE_STEP: usize = 4;
/// Robust: the full frame is first searched on a copy decimated by this
/// factor (block means); the narrowest groove (8 px) still covers a block.
pub const COARSE_FACTOR: usize = 4;
/// Robust: columns (px) kept on each side of the last groove (its width
/// included) when tracking: the groove may move this far less
/// [`BAND_GUARD_PX`] between USLS frames (≈ 25 px on the simulated streams)
/// before the frame falls back to the full search.
pub const BAND_MARGIN_PX: usize = 64;
/// Robust: columns (px) kept on each side of the coarse groove region: the
/// block means place its sides within a block and the coarse closing
/// another, [`BAND_GUARD_PX`] more is needed, the rest is spare.
pub const COARSE_MARGIN_PX: usize = 48;
/// Robust: a groove region nearer than this (px) to a cut side of its band is
/// searched again on the whole frame (the crossings need their base pixels).
pub const BAND_GUARD_PX: usize = EDGE_MARGIN_PX + BASE_PX + 1;
/// Search margin (px) beyond the region's span in a row for the grey crossings.
const EDGE_MARGIN_PX: usize = 6;
/// Pixels on each side beyond the margin that give a side's base level.
const BASE_PX: usize = 8;
/// Robust: half-window (rows) of the running median that screens the trace.
pub const TRACE_WINDOW_ROWS: usize = 15;
/// Robust: half-window (rows) of the running median of the widths. The
/// gap between the plates opens and closes over millimetres of seam
/// (hundreds of rows: the paper's Fig. 30 goes from 0.2 to 0.8 mm over the
/// weld), which the median follows to within 0.6 px even where the width
/// swings ±10 px over 300 rows; a spatter streak narrows it along one edge
/// for tens of rows, well under half the window.
pub const TRACE_WIDTH_WINDOW_ROWS: usize = 64;
/// Robust: a row whose width is off the trace's median width by more than
/// this fraction of it is dropped: a stain merged with the groove widens it
/// by half or more over a hundred rows and more, which a running median
/// follows; the gap's own width stays within ±30 % of its median over one
/// frame's 15 mm of seam (the reported bright plate: ±17 %).
pub const TRACE_WIDTH_SWING: f64 = 0.4;
/// Robust: a centre (or width) this far (px) from its running median is dropped.
pub const TRACE_OUTLIER_PX: f64 = 1.5;
/// [`Groove::centre_near`] needs this many rows with a centre on each side.
pub const MIN_NEAR_ROWS: usize = 8;
/// A row whose base-to-floor contrast is below this (fraction of full scale) has no centre.
pub const MIN_CONTRAST: f64 = 0.12;

/// Which chain finds the groove.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum GrooveMethod {
    /// Dark threshold, span rule, sub-pixel grey crossings (default).
    #[default]
    Robust,
    /// The paper's Canny, closing, minimum APR and region centre.
    Paper,
}

/// Parameters; `Default` gives the paper's values where it states them.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GrooveParams {
    /// Which chain.
    pub method: GrooveMethod,
    /// ROI size after the first frame, as a fraction of the image (0, 1].
    pub roi_fraction: f64,
    /// Canny of the paper's chain.
    pub canny: CannyParams,
    /// Closing radius of the paper's chain (px).
    pub close_radius_px: usize,
    /// Closing radius of the robust chain (px).
    pub robust_close_radius_px: usize,
    /// Robust dark threshold (fraction of the row's upper quartile), (0, 1).
    pub dark_fraction: f64,
    /// Smallest region kept (px).
    pub min_area_px: usize,
    /// How many of the largest regions compete on APR (≥ 1).
    pub max_regions: usize,
    /// Robust: least vertical span of a candidate, fraction of the ROI height, [0, 1].
    pub min_span: f64,
}

impl Default for GrooveParams {
    fn default() -> Self {
        Self {
            method: GrooveMethod::Robust,
            roi_fraction: ROI_FRACTION,
            canny: CannyParams { sigma: DEFAULT_SIGMA, low: CANNY_LOW, high: CANNY_HIGH },
            close_radius_px: CLOSE_RADIUS_PX,
            robust_close_radius_px: ROBUST_CLOSE_RADIUS_PX,
            dark_fraction: DARK_FRACTION,
            min_area_px: MIN_AREA_PX,
            max_regions: MAX_REGIONS,
            min_span: MIN_SPAN,
        }
    }
}

impl GrooveParams {
    /// Checks every field; errors name it.
    pub fn validate(&self) -> Result<()> {
        if !(self.roi_fraction > 0.0 && self.roi_fraction <= 1.0) {
            return Err(FeatureError::param("roi_fraction", format!("expected (0, 1], got {}", self.roi_fraction)));
        }
        self.canny.validate()?;
        if !(self.dark_fraction > 0.0 && self.dark_fraction < 1.0) {
            return Err(FeatureError::param("dark_fraction", format!("expected (0, 1), got {}", self.dark_fraction)));
        }
        if self.max_regions == 0 {
            return Err(FeatureError::param("max_regions", "expected at least 1"));
        }
        if !(0.0..=1.0).contains(&self.min_span) {
            return Err(FeatureError::param("min_span", format!("expected [0, 1], got {}", self.min_span)));
        }
        Ok(())
    }
}

/// A rectangle of the image: columns `u0..u0+w`, rows `v0..v0+h`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Roi {
    /// First column.
    pub u0: usize,
    /// First row.
    pub v0: usize,
    /// Width.
    pub w: usize,
    /// Height.
    pub h: usize,
}

/// One connected region and its shape figures.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Region {
    /// Label in the ROI's labelling.
    pub label: u32,
    /// Pixels.
    pub area: usize,
    /// Boundary pixels (4-neighbourhood; the ROI border counts as boundary).
    pub perimeter: usize,
    /// First and last ROI row.
    pub rows: (usize, usize),
}

impl Region {
    /// Area-to-perimeter ratio (px): about half the width for a long band,
    /// a quarter of the diameter for a disc.
    pub fn apr(&self) -> f64 {
        self.area as f64 / self.perimeter.max(1) as f64
    }
}

/// The groove found in one frame.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Groove {
    /// The ROI searched.
    pub roi: Roi,
    /// Centre column per image row.
    pub centres: Vec<Option<f64>>,
    /// Width (px, along the row) per image row.
    pub widths_px: Vec<Option<f64>>,
    /// The chosen region.
    pub region: Region,
    /// The candidates that competed on APR, largest first.
    pub candidates: Vec<Region>,
    /// Separation degree J of base metal and groove (Eq. 2).
    pub separation: f64,
}

impl Groove {
    /// Centre at row `v`, if found.
    pub fn centre_at(&self, v: usize) -> Option<f64> {
        self.centres.get(v).copied().flatten()
    }

    /// Width at row `v` (px), if found.
    pub fn width_at(&self, v: usize) -> Option<f64> {
        self.widths_px.get(v).copied().flatten()
    }

    /// Centre at row `v`, or, where that row has none (spatter, a dropped
    /// outlier), the least-squares quadratic through the centres within
    /// `±half_window` rows evaluated at `v`, when at least
    /// [`MIN_NEAR_ROWS`] rows on each side have one.
    pub fn centre_near(&self, v: usize, half_window: usize) -> Option<f64> {
        self.centre_at(v).or_else(|| self.near_fit(v, half_window, &self.centres))
    }

    /// Width at row `v`, or the local fit of the widths as [`Groove::centre_near`].
    pub fn width_near(&self, v: usize, half_window: usize) -> Option<f64> {
        self.width_at(v).or_else(|| self.near_fit(v, half_window, &self.widths_px))
    }

    fn near_fit(&self, v: usize, half_window: usize, values: &[Option<f64>]) -> Option<f64> {
        let lo = v.saturating_sub(half_window);
        let pts: Vec<[f64; 2]> =
            (lo..=v + half_window).filter_map(|r| values.get(r).copied().flatten().map(|c| [r as f64, c])).collect();
        let below = pts.iter().filter(|p| p[0] < v as f64).count();
        if below < MIN_NEAR_ROWS || pts.len() - below < MIN_NEAR_ROWS {
            return None;
        }
        // Rows relative to v keep the normal equations well conditioned.
        let rel: Vec<[f64; 2]> = pts.iter().map(|p| [p[0] - v as f64, p[1]]).collect();
        crate::fit::fit_polynomial(&rel, None, 2).map(|q| q.at(0.0))
    }
}
