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

use super::super::image::edges::{CannyParams, CannyScratch, DEFAULT_SIGMA, canny};
use super::super::image::morphology::{HoleScratch, MorphScratch, close_square, fill_holes};
use crate::image::{BinaryImage, Components, GrayImage, label_components};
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
/// Robust: a centre (or width) this far (px) from the running median is dropped.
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

/// The per-stream state: last groove position and every buffer.
#[derive(Debug, Clone, Default)]
pub struct GrooveTracker {
    params: GrooveParams,
    last_u: Option<f64>,
    /// Columns covered by the last groove (its width included), for the band.
    last_span: Option<(f64, f64)>,
    crop: Vec<u16>,
    crop_img: Option<GrayImage>,
    bin: BinaryImage,
    closed: BinaryImage,
    comps: Components,
    holes: HoleScratch,
    canny: CannyScratch,
    morph: MorphScratch,
    stats: StatScratch,
    coarse: Option<GrayImage>,
    coarse_sums: Vec<u32>,
    coarse_bin: BinaryImage,
    coarse_closed: BinaryImage,
    coarse_comps: Components,
    coarse_cands: Vec<Region>,
    hist: Vec<u32>,
    window: Vec<f64>,
    keep: Vec<bool>,
}

impl GrooveTracker {
    /// A tracker; errors if the parameters are invalid.
    pub fn new(params: GrooveParams) -> Result<Self> {
        params.validate()?;
        Ok(Self { params, ..Self::default() })
    }

    /// Forgets the last groove: the next frame is searched whole.
    pub fn reset(&mut self) {
        self.last_u = None;
        self.last_span = None;
    }

    /// The parameters.
    pub fn params(&self) -> &GrooveParams {
        &self.params
    }

    fn roi_for(&self, w: usize, h: usize) -> Roi {
        match self.last_u {
            None => Roi { u0: 0, v0: 0, w, h },
            Some(u) => {
                let rw = ((w as f64 * self.params.roi_fraction).round() as usize).clamp(1, w);
                let rh = ((h as f64 * self.params.roi_fraction).round() as usize).clamp(1, h);
                let u0 = (u.round() as isize - (rw / 2) as isize).clamp(0, (w - rw) as isize) as usize;
                let v0 = (h / 2).saturating_sub(rh / 2).min(h - rh);
                match (self.params.method, self.last_span) {
                    (GrooveMethod::Robust, Some((a, b))) => {
                        let lo = (a - BAND_MARGIN_PX as f64).floor().clamp(0.0, (w - 1) as f64) as usize;
                        let hi = ((b + BAND_MARGIN_PX as f64).ceil().max(0.0) as usize).clamp(lo + 1, w);
                        Roi { u0: lo, v0, w: hi - lo, h: rh }
                    }
                    _ => Roi { u0, v0, w: rw, h: rh },
                }
            }
        }
    }

    /// Finds the groove in `img` into `out`, updating the ROI for the next frame.
    pub fn detect(&mut self, img: &GrayImage, out: &mut Groove) -> Result<()> {
        let full = Roi { u0: 0, v0: 0, w: img.width(), h: img.height() };
        if self.params.method == GrooveMethod::Paper {
            let roi = self.roi_for(img.width(), img.height());
            let r = self.detect_in(img, roi, out).map(|_| ());
            if r.is_err() {
                self.reset();
            }
            return r;
        }
        if self.last_u.is_some() {
            let roi = self.roi_for(img.width(), img.height());
            if matches!(self.detect_in(img, roi, out), Ok(true)) {
                return Ok(());
            }
        }
        self.reset();
        if let Some(roi) = self.coarse_band(img) {
            if matches!(self.detect_in(img, roi, out), Ok(true)) {
                return Ok(());
            }
            self.reset();
        }
        let r = self.detect_in(img, full, out).map(|_| ());
        if r.is_err() {
            self.reset();
        }
        r
    }

    /// The robust chain on the decimated frame: the band of full-resolution
    /// columns around the region it picks, or `None` without one.
    fn coarse_band(&mut self, img: &GrayImage) -> Option<Roi> {
        let f = COARSE_FACTOR;
        let (iw, ih) = (img.width(), img.height());
        let (cw, ch) = (iw / f, ih / f);
        if cw < 2 * BAND_GUARD_PX / f || ch < 2 {
            return None;
        }
        decimate(img, f, &mut self.coarse, &mut self.coarse_sums).ok()?;
        let c = self.coarse.as_ref()?;
        let p = self.params;
        dark_mask(c, p.dark_fraction, &mut self.hist, &mut self.coarse_bin);
        close_square(&self.coarse_bin, 1, &mut self.morph, &mut self.coarse_closed);
        label_components(&self.coarse_closed, &mut self.coarse_comps);
        let min_rows = (p.min_span * ch as f64).ceil() as usize;
        let best = pick_region(
            &self.coarse_comps,
            (cw, ch),
            (p.min_area_px / (f * f)).max(1),
            p.max_regions,
            Some(min_rows),
            &mut self.stats,
            &mut self.coarse_cands,
        )?;
        let (mut lo, mut hi) = (usize::MAX, 0);
        for row in self.coarse_comps.labels().chunks_exact(cw) {
            if let Some(a) = row.iter().position(|&l| l == best.label) {
                lo = lo.min(a);
            }
            if let Some(b) = row.iter().rposition(|&l| l == best.label) {
                hi = hi.max(b);
            }
        }
        if lo > hi {
            return None;
        }
        let u0 = (lo * f).saturating_sub(COARSE_MARGIN_PX);
        let u1 = ((hi + 1) * f + COARSE_MARGIN_PX).min(iw);
        (u1 > u0).then_some(Roi { u0, v0: 0, w: u1 - u0, h: ih })
    }

    /// `Ok(clear)`: `clear` is false when the groove comes within
    /// [`BAND_GUARD_PX`] of a side of the ROI that cuts the image.
    fn detect_in(&mut self, img: &GrayImage, roi: Roi, out: &mut Groove) -> Result<bool> {
        let (iw, ih) = (img.width(), img.height());
        out.roi = roi;
        out.centres.clear();
        out.centres.resize(ih, None);
        out.widths_px.clear();
        out.widths_px.resize(ih, None);
        out.candidates.clear();
        self.crop_roi(img, roi)?;
        let Some(crop) = self.crop_img.as_ref() else {
            return Err(FeatureError::Image { width: iw, height: ih, problem: "empty ROI".into() });
        };
        let p = self.params;
        match p.method {
            GrooveMethod::Paper => {
                canny(crop, &p.canny, &mut self.canny, &mut self.bin)?;
                close_square(&self.bin, p.close_radius_px, &mut self.morph, &mut self.closed);
                fill_holes(&mut self.closed, &mut self.holes);
            }
            GrooveMethod::Robust => {
                dark_mask(crop, p.dark_fraction, &mut self.hist, &mut self.bin);
                close_square(&self.bin, p.robust_close_radius_px, &mut self.morph, &mut self.closed);
            }
        }
        label_components(&self.closed, &mut self.comps);
        let min_rows = (p.min_span * roi.h as f64).ceil() as usize;
        let span_rule = (p.method == GrooveMethod::Robust).then_some(min_rows);
        let best = pick_region(
            &self.comps,
            (roi.w, roi.h),
            p.min_area_px,
            p.max_regions,
            span_rule,
            &mut self.stats,
            &mut out.candidates,
        );
        let Some(best) = best else {
            return Err(FeatureError::not_found(
                "groove",
                format!(
                    "no dark region of at least {} px{} in the {}x{} ROI at ({}, {})",
                    p.min_area_px,
                    if p.method == GrooveMethod::Robust { format!(" spanning {min_rows} rows") } else { String::new() },
                    roi.w,
                    roi.h,
                    roi.u0,
                    roi.v0
                ),
            ));
        };
        out.region = best;
        let clear = self.centres(crop_ref(&self.crop_img)?, roi, iw, best.label, out);
        if p.method == GrooveMethod::Robust {
            drop_trace_outliers(out, roi, &mut self.window, &mut self.keep);
        }
        out.separation = separation(crop_ref(&self.crop_img)?, &self.comps, best.label);
        let mid = ih / 2;
        let found = out.centres.iter().filter(|c| c.is_some()).count();
        if found == 0 {
            return Err(FeatureError::not_found("groove", "the groove region has no row with a usable contrast"));
        }
        self.last_u = out.centre_near(mid, roi.h / 4).or_else(|| {
            let (s, n) = out.centres.iter().flatten().fold((0.0, 0usize), |(s, n), &c| (s + c, n + 1));
            (n > 0).then(|| s / n as f64)
        });
        self.last_span = out.centres.iter().zip(&out.widths_px).fold(None, |acc, (c, wd)| match (c, wd) {
            (Some(c), Some(wd)) => {
                let (a, b) = (c - wd / 2.0, c + wd / 2.0);
                Some(acc.map_or((a, b), |(x, y): (f64, f64)| (x.min(a), y.max(b))))
            }
            _ => acc,
        });
        Ok(clear)
    }

    fn crop_roi(&mut self, img: &GrayImage, roi: Roi) -> Result<()> {
        let mut buf = match self.crop_img.take() {
            Some(g) if g.width() == roi.w && g.height() == roi.h => g,
            old => {
                // Keep the old buffer's allocation for the new size.
                if let Some(g) = old {
                    self.crop = g.into_data();
                }
                self.crop.clear();
                self.crop.resize(roi.w * roi.h, 0);
                GrayImage::new(roi.w, roi.h, std::mem::take(&mut self.crop))?
            }
        };
        for (r, dst) in buf.data_mut().chunks_exact_mut(roi.w.max(1)).enumerate() {
            let src = img.row(roi.v0 + r).and_then(|row| row.get(roi.u0..roi.u0 + roi.w));
            if let Some(src) = src {
                dst.copy_from_slice(src);
            }
        }
        self.crop_img = Some(buf);
        Ok(())
    }

    /// Centre and width per row of the chosen region.
    /// Returns false when the region comes within [`BAND_GUARD_PX`] of a
    /// side of the ROI that is not the image's (`iw` wide).
    fn centres(&self, crop: &GrayImage, roi: Roi, iw: usize, label: u32, out: &mut Groove) -> bool {
        let labels = self.comps.labels();
        let w = roi.w;
        let (cut_left, cut_right) = (roi.u0 > 0, roi.u0 + w < iw);
        let mut clear = true;
        for v in 0..roi.h {
            let Some(lrow) = labels.get(v * w..(v + 1) * w) else { continue };
            let (Some(lo), Some(hi)) = (first_of(lrow, label), last_of(lrow, label)) else {
                continue;
            };
            if (cut_left && lo < BAND_GUARD_PX) || (cut_right && hi + BAND_GUARD_PX >= w) {
                clear = false;
            }
            let r = match self.params.method {
                GrooveMethod::Paper => Some(((lo + hi) as f64 / 2.0, (hi + 1 - lo) as f64)),
                GrooveMethod::Robust => crop.row(v).and_then(|g| subpixel_crossings(g, lo, hi)),
            };
            if let Some((c, width)) = r {
                let iv = roi.v0 + v;
                if let Some(slot) = out.centres.get_mut(iv) {
                    *slot = Some(c + roi.u0 as f64);
                }
                if let Some(slot) = out.widths_px.get_mut(iv) {
                    *slot = Some(width);
                }
            }
        }
        clear
    }
}

/// The first index of `label` in `row`: eight labels compared at a time
/// (vectorises), then the one found.
fn first_of(row: &[u32], label: u32) -> Option<usize> {
    let c = row.chunks(8).position(|c| c.iter().fold(false, |a, &l| a | (l == label)))?;
    let chunk = row.get(c * 8..)?;
    chunk.iter().position(|&l| l == label).map(|k| c * 8 + k)
}

/// The last index of `label` in `row`, as [`first_of`] from the end.
fn last_of(row: &[u32], label: u32) -> Option<usize> {
    let c = row.rchunks(8).position(|c| c.iter().fold(false, |a, &l| a | (l == label)))?;
    let end = row.len().checked_sub(c * 8)?;
    row.get(..end)?.iter().rposition(|&l| l == label)
}

/// Per-label scratch of [`pick_region`].
#[derive(Debug, Clone, Default)]
struct StatScratch {
    slot: Vec<bool>,
    perim: Vec<usize>,
    rows: Vec<(usize, usize)>,
    /// A row of background labels (outside the image).
    zeros: Vec<u32>,
}

/// The largest `max_regions` regions of at least `min_area` px (sizes come
/// with the labelling) into `cands`, largest first, with their shape
/// figures; of those spanning `min_rows` rows (when given), the one with the
/// minimum APR.
fn pick_region(
    comps: &Components,
    dims: (usize, usize),
    min_area: usize,
    max_regions: usize,
    min_rows: Option<usize>,
    s: &mut StatScratch,
    cands: &mut Vec<Region>,
) -> Option<Region> {
    cands.clear();
    for l in 1..=comps.count() {
        let label = u32::try_from(l).unwrap_or(u32::MAX);
        let area = comps.size(label);
        if area >= min_area {
            cands.push(Region { label, area, perimeter: 0, rows: (0, 0) });
        }
    }
    cands.sort_by(|a, b| b.area.cmp(&a.area).then(a.label.cmp(&b.label)));
    cands.truncate(max_regions);
    s.slot.clear();
    s.slot.resize(comps.count() + 1, false);
    for r in cands.iter() {
        if let Some(f) = s.slot.get_mut(r.label as usize) {
            *f = true;
        }
    }
    region_stats(comps, dims, s);
    for r in cands.iter_mut() {
        r.perimeter = s.perim.get(r.label as usize).copied().unwrap_or(0);
        r.rows = s.rows.get(r.label as usize).copied().unwrap_or((0, 0));
    }
    cands
        .iter()
        .filter(|r| min_rows.is_none_or(|m| r.rows.1 + 1 - r.rows.0 >= m))
        .min_by(|a, b| a.apr().total_cmp(&b.apr()))
        .copied()
}

/// Boundary length and row span of the labels flagged in `s.slot` (the
/// candidates); other labels are skipped at the cost of one compare.
fn region_stats(comps: &Components, (w, h): (usize, usize), s: &mut StatScratch) {
    let n = comps.count() + 1;
    s.perim.clear();
    s.perim.resize(n, 0);
    s.rows.clear();
    s.rows.resize(n, (usize::MAX, 0));
    if s.zeros.len() != w {
        s.zeros.clear();
        s.zeros.resize(w, 0);
    }
    let labels = comps.labels();
    for v in 0..h {
        let Some(row) = labels.get(v * w..(v + 1) * w) else { continue };
        // Outside the image counts as another label (0 never matches a
        // candidate): the first and last rows and columns are edges.
        let up = if v > 0 { labels.get((v - 1) * w..v * w) } else { None }.unwrap_or(&s.zeros);
        let down = labels.get((v + 1) * w..(v + 2) * w).unwrap_or(&s.zeros);
        // Run by run: a run's two end pixels are edges (their left or right
        // neighbour differs), an interior pixel is one when the pixel above
        // or below differs. Background is skipped eight labels at a time.
        let mut u = 0;
        while u < w {
            if row.get(u..u + 8).is_some_and(|c| c.iter().fold(0, |x, &y| x | y) == 0) {
                u += 8;
                continue;
            }
            let Some(&l) = row.get(u) else { break };
            let len = row.get(u..).map_or(0, |r| r.iter().position(|&x| x != l).unwrap_or(r.len())).max(1);
            let end = u + len;
            if l != 0 && s.slot.get(l as usize).copied().unwrap_or(false) {
                let li = l as usize;
                let mut edges = len.min(2);
                if len > 2 {
                    let (a, b) = (up.get(u + 1..end - 1).unwrap_or(&[]), down.get(u + 1..end - 1).unwrap_or(&[]));
                    edges += a.iter().zip(b).filter(|&(&x, &y)| x != l || y != l).count();
                }
                if let Some(p) = s.perim.get_mut(li) {
                    *p += edges;
                }
                if let Some(r) = s.rows.get_mut(li) {
                    r.0 = r.0.min(v);
                    r.1 = r.1.max(v);
                }
            }
            u = end;
        }
    }
}

/// Block means of `f`×`f` pixels (the right and bottom remainders dropped)
/// into `out`, reusing its buffer; `sums` is scratch.
fn decimate(img: &GrayImage, f: usize, out: &mut Option<GrayImage>, sums: &mut Vec<u32>) -> Result<()> {
    let (cw, ch) = (img.width() / f.max(1), img.height() / f.max(1));
    let mut buf = match out.take() {
        Some(g) if g.width() == cw && g.height() == ch => g,
        Some(g) => {
            let mut d = g.into_data();
            d.clear();
            d.resize(cw * ch, 0);
            GrayImage::new(cw, ch, d)?
        }
        None => GrayImage::zeros(cw, ch)?,
    };
    let n = (f * f) as u32;
    for (cv, dst) in buf.data_mut().chunks_exact_mut(cw).enumerate() {
        sums.clear();
        sums.resize(cw, 0);
        for v in cv * f..(cv + 1) * f {
            let Some(row) = img.row(v) else { continue };
            for (s, blk) in sums.iter_mut().zip(row.chunks_exact(f)) {
                *s += blk.iter().map(|&x| u32::from(x)).sum::<u32>();
            }
        }
        for (d, &s) in dst.iter_mut().zip(sums.iter()) {
            *d = u16::try_from(s / n).unwrap_or(u16::MAX);
        }
    }
    *out = Some(buf);
    Ok(())
}

/// Rows whose centre is farther than [`TRACE_OUTLIER_PX`] from the running
/// median of the trace (±[`TRACE_WINDOW_ROWS`]), or whose width is as far
/// from the median width of the whole trace (a spatter streak along one edge
/// narrows the groove over many rows), lose their
/// centre: a scratch or spatter touching the groove moves the crossings there.
fn drop_trace_outliers(out: &mut Groove, roi: Roi, window: &mut Vec<f64>, keep: &mut Vec<bool>) {
    let rows = roi.v0..roi.v0 + roi.h;
    window.clear();
    window.extend(rows.clone().filter_map(|r| out.width_at(r)));
    let k = window.len() / 2;
    let median_width = (!window.is_empty()).then(|| *window.select_nth_unstable_by(k, f64::total_cmp).1);
    keep.clear();
    for v in rows.clone() {
        let Some(c) = out.centre_at(v) else {
            keep.push(false);
            continue;
        };
        window.clear();
        let lo = v.saturating_sub(TRACE_WINDOW_ROWS).max(roi.v0);
        let hi = (v + TRACE_WINDOW_ROWS).min(roi.v0 + roi.h - 1);
        window.extend((lo..=hi).filter_map(|r| out.centre_at(r)));
        let k = window.len() / 2;
        let med = if window.is_empty() { c } else { *window.select_nth_unstable_by(k, f64::total_cmp).1 };
        let ok_centre = (c - med).abs() <= TRACE_OUTLIER_PX;
        let ok_width = match (out.width_at(v), median_width) {
            (Some(wd), Some(m)) => (wd - m).abs() <= TRACE_OUTLIER_PX,
            _ => true,
        };
        keep.push(ok_centre && ok_width);
    }
    for (v, &k) in rows.zip(keep.iter()) {
        if !k {
            if let Some(c) = out.centres.get_mut(v) {
                *c = None;
            }
            if let Some(w) = out.widths_px.get_mut(v) {
                *w = None;
            }
        }
    }
}

fn crop_ref(c: &Option<GrayImage>) -> Result<&GrayImage> {
    c.as_ref().ok_or_else(|| FeatureError::Image { width: 0, height: 0, problem: "empty ROI".into() })
}

/// Dark pixels: below `fraction` of the row's upper quartile.
fn dark_mask(img: &GrayImage, fraction: f64, hist: &mut Vec<u32>, out: &mut BinaryImage) {
    let (w, h) = (img.width(), img.height());
    out.resize(w, h);
    hist.clear();
    hist.resize(256, 0);
    let data = out.data_mut();
    for v in 0..h {
        let Some(row) = img.row(v) else { continue };
        hist.iter_mut().for_each(|c| *c = 0);
        // Every 4th pixel is plenty for a quartile.
        let mut total = 0u32;
        for &x in row.iter().step_by(QUARTILE_STEP) {
            if let Some(c) = hist.get_mut(usize::from(x >> 8)) {
                *c += 1;
            }
            total += 1;
        }
        let target = (w.div_ceil(QUARTILE_STEP) * 3 / 4) as u32;
        // The smallest bin whose cumulative count exceeds `target` (255 if
        // none), found from the bright end: the base metal is bright, so
        // only the top few bins are visited. Below bin i the cumulative
        // count is `total - above - hist[i]`.
        let q = quantile_bin(hist, total, target);
        let thr = ((q as f64 + 0.5) * 256.0 * fraction) as u32;
        if let Some(dst) = data.get_mut(v * w..(v + 1) * w) {
            for (d, &x) in dst.iter_mut().zip(row) {
                *d = u8::from(u32::from(x) < thr);
            }
        }
    }
}

/// The smallest bin of `hist` (`total` counts) whose cumulative count
/// exceeds `target`, 255 if none; searched from the bright end: the base
/// metal is bright, so only the top few bins are visited. Below bin i the
/// cumulative count is `total - above - hist[i]`.
fn quantile_bin(hist: &[u32], total: u32, target: u32) -> usize {
    if total <= target {
        return 255;
    }
    let mut above = 0u32;
    for (i, &c) in hist.iter().enumerate().rev() {
        if total.saturating_sub(above).saturating_sub(c) <= target {
            return i;
        }
        above = above.saturating_add(c);
    }
    255
}

/// Sub-pixel half-level crossings around the span `lo..=hi` of a row:
/// `(centre, width)` in ROI columns, or `None` without contrast.
fn subpixel_crossings(row: &[u16], lo: usize, hi: usize) -> Option<(f64, f64)> {
    let w = row.len();
    let at = |u: usize| row.get(u).map(|&x| f64::from(x) / 65535.0);
    let a = lo.saturating_sub(EDGE_MARGIN_PX);
    let b = (hi + EDGE_MARGIN_PX).min(w - 1);
    let side_mean = |from: usize, to: usize| {
        let (s, n) = (from..to).filter_map(at).fold((0.0, 0usize), |(s, n), x| (s + x, n + 1));
        (n > 0).then(|| s / n as f64)
    };
    let left = side_mean(a.saturating_sub(BASE_PX), a);
    let right = side_mean(b + 1, (b + 1 + BASE_PX).min(w));
    let (bl, br) = match (left, right) {
        (Some(l), Some(r)) => (l, r),
        (Some(l), None) => (l, l),
        (None, Some(r)) => (r, r),
        (None, None) => return None,
    };
    // Floor: the darkest 3-pixel mean inside the span. The integer sums
    // find the darkest positions (no division per pixel); the mean is then
    // taken in floating point there, as it always was, so the floor is the
    // same to the bit.
    if hi >= w {
        return None;
    }
    let sum3 = |u: usize| {
        let q = |k: usize| u32::from(row.get(k).copied().unwrap_or(0));
        q(u.saturating_sub(1)) + q(u) + q((u + 1).min(w - 1))
    };
    // One pass: a position is evaluated in floating point when its sum is
    // within 2 of the least so far; every position within 2 of the final
    // least is among them, and the others evaluated are larger.
    let (mut least, mut floor) = (u32::MAX, f64::INFINITY);
    for u in lo..=hi {
        let s3 = sum3(u);
        if s3 <= least.saturating_add(2) {
            least = least.min(s3);
            let m = (at(u.saturating_sub(1))? + at(u)? + at((u + 1).min(w - 1))?) / 3.0;
            floor = floor.min(m);
        }
    }
    if !(bl - floor >= MIN_CONTRAST && br - floor >= MIN_CONTRAST) {
        return None;
    }
    let (hl, hr) = ((bl + floor) / 2.0, (br + floor) / 2.0);
    let mut xl = None;
    for u in a + 1..=b {
        let (p, q) = (at(u - 1)?, at(u)?);
        if p >= hl && q < hl {
            xl = Some((u - 1) as f64 + (p - hl) / (p - q));
            break;
        }
    }
    let mut xr = None;
    for u in (a..b).rev() {
        let (p, q) = (at(u)?, at(u + 1)?);
        if q >= hr && p < hr {
            xr = Some(u as f64 + (hr - p) / (q - p));
            break;
        }
    }
    let (xl, xr) = (xl?, xr?);
    (xr > xl).then_some((0.5 * (xl + xr), xr - xl))
}

/// Separation degree J = |μ₁ − μ₂| / √(σ₁² + σ₂²) of the base metal (every
/// pixel of the ROI outside the groove region) and the groove region.
fn separation(img: &GrayImage, comps: &Components, label: u32) -> f64 {
    // Integer sums of 8-bit values: exact, and vectorisable. Within a chunk
    // of 4096 pixels the sums fit u32 (4096 · 255² < 2³²), four lanes wide.
    let (mut s, mut ss, mut n) = ([0u64; 2], [0u64; 2], [0u64; 2]);
    for (px, lb) in img.data().chunks(4096).zip(comps.labels().chunks(4096)) {
        let (mut s1, mut ss1, mut n1) = (0u32, 0u32, 0u32);
        let (mut s0, mut ss0) = (0u32, 0u32);
        for (&x, &l) in px.iter().zip(lb) {
            let x = u32::from(x >> 8);
            let g = u32::from(l == label);
            let xg = x * g;
            s1 += xg;
            ss1 += xg * x;
            n1 += g;
            s0 += x;
            ss0 += x * x;
        }
        s[1] += u64::from(s1);
        ss[1] += u64::from(ss1);
        n[1] += u64::from(n1);
        s[0] += u64::from(s0 - s1);
        ss[0] += u64::from(ss0 - ss1);
        n[0] += px.len() as u64 - u64::from(n1);
    }
    let stats = |k: usize| {
        let nn = n[k].max(1) as f64;
        let m = s[k] as f64 / nn;
        (m, (ss[k] as f64 / nn - m * m).max(0.0))
    };
    let ((m1, v1), (m2, v2)) = (stats(0), stats(1));
    let den = (v1 + v2).sqrt();
    if den > 0.0 { (m1 - m2).abs() / den } else { f64::INFINITY }
}

#[cfg(test)]
mod tests {
    use super::*;

    type TestResult = std::result::Result<(), Box<dyn std::error::Error>>;

    /// A bright plate (240) with a dark vertical groove of `width` px centred
    /// on `centre + slope·v`, edges blurred linearly over 2 px, plus a dark
    /// disc of radius `r_blob` at `(bu, bv)`.
    fn scene(
        w: usize,
        h: usize,
        centre: f64,
        slope: f64,
        width: f64,
        blob: Option<(f64, f64, f64)>,
    ) -> Result<GrayImage> {
        let mut px = Vec::with_capacity(w * h);
        for v in 0..h {
            let c = centre + slope * v as f64;
            for u in 0..w {
                let d = (u as f64 - c).abs() - width / 2.0;
                let t = (0.5 - d / 2.0).clamp(0.0, 1.0);
                let mut x = 240.0 * (1.0 - t) + 10.0 * t;
                if let Some((bu, bv, r)) = blob {
                    let dd = ((u as f64 - bu).powi(2) + (v as f64 - bv).powi(2)).sqrt() - r;
                    let k = (0.5 - dd / 2.0).clamp(0.0, 1.0);
                    x = x * (1.0 - k) + 40.0 * k;
                }
                // A little deterministic texture.
                x += ((u * 7 + v * 13) % 5) as f64 - 2.0;
                px.push(x.round().clamp(0.0, 255.0) as u8);
            }
        }
        GrayImage::from_u8(w, h, &px)
    }

    /// The per-pixel loop [`region_stats`] replaces.
    fn region_stats_reference(
        comps: &Components,
        (w, h): (usize, usize),
        slot: &[bool],
    ) -> (Vec<usize>, Vec<(usize, usize)>) {
        let n = comps.count() + 1;
        let (mut perim, mut rows) = (vec![0usize; n], vec![(usize::MAX, 0usize); n]);
        let labels = comps.labels();
        let at = |u: isize, v: isize| {
            if u < 0 || v < 0 || u as usize >= w || v as usize >= h { 0 } else { labels[v as usize * w + u as usize] }
        };
        for v in 0..h as isize {
            for u in 0..w as isize {
                let l = at(u, v);
                if l == 0 || !slot[l as usize] {
                    continue;
                }
                if at(u - 1, v) != l || at(u + 1, v) != l || at(u, v - 1) != l || at(u, v + 1) != l {
                    perim[l as usize] += 1;
                }
                let r = &mut rows[l as usize];
                r.0 = r.0.min(v as usize);
                r.1 = r.1.max(v as usize);
            }
        }
        (perim, rows)
    }

    proptest::proptest! {
        #[test]
        fn region_stats_match_reference(
            (w, h, px) in proptest::strategy::Strategy::prop_flat_map((1usize..40, 1usize..30), |(w, h)| {
                (proptest::prelude::Just(w), proptest::prelude::Just(h), proptest::collection::vec(proptest::bool::weighted(0.5), w * h))
            }),
            skip in 0u32..4,
        ) {
            let bin = BinaryImage::from_vec(w, h, px.iter().map(|&b| u8::from(b)).collect())
                .map_err(|e| proptest::test_runner::TestCaseError::fail(e.to_string()))?;
            let mut comps = Components::new();
            label_components(&bin, &mut comps);
            // Every label but every `skip`-th is a candidate.
            let slot = (0..=comps.count()).map(|l| l > 0 && (skip == 0 || !(l as u32).is_multiple_of(skip + 1))).collect();
            let mut s = StatScratch { slot, ..StatScratch::default() };
            region_stats(&comps, (w, h), &mut s);
            let (perim, rows) = region_stats_reference(&comps, (w, h), &s.slot);
            proptest::prop_assert_eq!(s.perim, perim);
            proptest::prop_assert_eq!(s.rows, rows);
        }
    }

    /// The plain upward scan [`quantile_bin`] replaces.
    fn quantile_bin_reference(hist: &[u32], target: u32) -> usize {
        let mut acc = 0u32;
        for (i, &c) in hist.iter().enumerate() {
            acc += c;
            if acc > target {
                return i;
            }
        }
        255
    }

    proptest::proptest! {
        #[test]
        fn first_and_last_of_match_position(
            row in proptest::collection::vec(0u32..4, 0..70),
            label in 0u32..4,
        ) {
            proptest::prop_assert_eq!(first_of(&row, label), row.iter().position(|&l| l == label));
            proptest::prop_assert_eq!(last_of(&row, label), row.iter().rposition(|&l| l == label));
        }
    }

    proptest::proptest! {
        #[test]
        fn quantile_bin_matches_reference(
            hist in proptest::collection::vec(proptest::prop_oneof![proptest::prelude::Just(0u32), 0u32..20], 256),
            frac in 0.0f64..1.2,
        ) {
            let total: u32 = hist.iter().sum();
            let target = (f64::from(total) * frac) as u32;
            proptest::prop_assert_eq!(quantile_bin(&hist, total, target), quantile_bin_reference(&hist, target));
        }
    }

    proptest::proptest! {
        #[test]
        fn decimate_matches_block_means(w in 1usize..40, h in 1usize..40, f in 1usize..6, seed in 0u64..1000) {
            let px: Vec<u16> = (0..w * h).map(|i| ((i as u64 * 2654435761 + seed * 40503) % 65536) as u16).collect();
            let img = GrayImage::new(w, h, px).map_err(|e| proptest::test_runner::TestCaseError::fail(e.to_string()))?;
            let (cw, ch) = (w / f, h / f);
            let mut out = None;
            let mut sums = Vec::new();
            let r = decimate(&img, f, &mut out, &mut sums);
            if cw == 0 || ch == 0 {
                proptest::prop_assert!(r.is_err());
            } else {
                proptest::prop_assert!(r.is_ok());
                let d = out.ok_or_else(|| proptest::test_runner::TestCaseError::fail("no output"))?;
                for cv in 0..ch {
                    for cu in 0..cw {
                        let mut s = 0u32;
                        for v in cv * f..cv * f + f {
                            for u in cu * f..cu * f + f {
                                s += u32::from(img.get(u, v).unwrap_or(0));
                            }
                        }
                        proptest::prop_assert_eq!(d.get(cu, cv), Some((s / (f * f) as u32) as u16));
                    }
                }
            }
        }
    }

    #[test]
    fn robust_centre_is_subpixel() -> TestResult {
        let img = scene(400, 300, 180.3, 0.05, 14.0, None)?;
        let mut t = GrooveTracker::new(GrooveParams::default())?;
        let mut g = Groove::default();
        t.detect(&img, &mut g)?;
        let mut worst: f64 = 0.0;
        for v in 10..290 {
            let c = g.centre_at(v).ok_or("row without centre")?;
            worst = worst.max((c - (180.3 + 0.05 * v as f64)).abs());
        }
        assert!(worst < 0.15, "worst centre error {worst} px");
        assert!(g.separation > 5.0, "J = {}", g.separation);
        Ok(())
    }

    // The paper's Fig. 11d: a noise region larger than the groove survives the
    // area threshold; the minimum APR still picks the groove, in both chains.
    #[test]
    fn minimum_apr_rejects_the_larger_noise_region() -> TestResult {
        let img = scene(400, 300, 120.0, 0.0, 12.0, Some((300.0, 80.0, 45.0)))?;
        for method in [GrooveMethod::Paper, GrooveMethod::Robust] {
            let mut t = GrooveTracker::new(GrooveParams { method, ..GrooveParams::default() })?;
            let mut g = Groove::default();
            if method == GrooveMethod::Robust {
                // The coarse stage makes the same choice on the decimated frame.
                t.detect(&img, &mut g)?;
                let largest = t.coarse_cands.first().ok_or("no coarse candidate")?;
                let chosen =
                    t.coarse_cands.iter().min_by(|a, b| a.apr().total_cmp(&b.apr())).ok_or("no coarse candidate")?;
                assert!(largest.area > chosen.area && largest.apr() > chosen.apr(), "{:?}", t.coarse_cands);
                assert!(g.roi.w < 400, "the band leaves the noise region out: {:?}", g.roi);
                // And the full-resolution chain on the whole frame.
                t.detect_in(&img, Roi { u0: 0, v0: 0, w: 400, h: 300 }, &mut g)?;
            } else {
                t.detect(&img, &mut g)?;
            }
            assert!(g.candidates.len() >= 2, "{method:?}: {:?}", g.candidates);
            let noise = g.candidates.iter().find(|r| r.label != g.region.label).ok_or("no noise region")?;
            assert!(noise.area > g.region.area, "{method:?}: noise {} vs groove {}", noise.area, g.region.area);
            assert!(noise.apr() > g.region.apr());
            let c = g.centre_at(150).ok_or("no centre")?;
            assert!((c - 120.0).abs() < 1.0, "{method:?}: centre {c}");
        }
        Ok(())
    }

    #[test]
    fn roi_follows_the_groove_and_no_groove_is_an_error() -> TestResult {
        let img = scene(400, 300, 250.0, 0.0, 10.0, None)?;
        let mut t = GrooveTracker::new(GrooveParams::default())?;
        let mut g = Groove::default();
        t.detect(&img, &mut g)?;
        // The first frame: every row, the band of columns the coarse search found.
        assert_eq!((g.roi.v0, g.roi.h), (0, 300));
        assert!(g.roi.u0 + BAND_GUARD_PX < 245 && g.roi.u0 + g.roi.w > 255 + BAND_GUARD_PX, "{:?}", g.roi);
        t.detect(&img, &mut g)?;
        // Robust: the paper's half-height rows, the band of columns around the groove.
        assert_eq!((g.roi.v0, g.roi.h), (75, 150));
        assert!(g.roi.u0 + BAND_GUARD_PX < 245 && g.roi.u0 + g.roi.w > 255 + BAND_GUARD_PX, "{:?}", g.roi);
        assert!(g.roi.w <= 10 + 2 * BAND_MARGIN_PX + 2, "{:?}", g.roi);
        assert!(g.centre_at(150).is_some_and(|c| (c - 250.0).abs() < 0.2));
        let mut paper = GrooveTracker::new(GrooveParams { method: GrooveMethod::Paper, ..GrooveParams::default() })?;
        paper.detect(&img, &mut g)?;
        paper.detect(&img, &mut g)?;
        assert_eq!(g.roi, Roi { u0: 150, v0: 75, w: 200, h: 150 });
        let blank = GrayImage::from_u8(400, 300, &vec![240u8; 400 * 300])?;
        let e = t.detect(&blank, &mut g).err().map(|e| e.to_string()).unwrap_or_default();
        assert!(e.contains("groove not found"), "{e}");
        let saturated = GrayImage::from_u8(400, 300, &vec![255u8; 400 * 300])?;
        assert!(t.detect(&saturated, &mut g).is_err());
        Ok(())
    }
}
