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
    crop: Vec<u16>,
    crop_img: Option<GrayImage>,
    bin: BinaryImage,
    closed: BinaryImage,
    comps: Components,
    holes: HoleScratch,
    canny: CannyScratch,
    morph: MorphScratch,
    slot: Vec<bool>,
    perim: Vec<usize>,
    rows: Vec<(usize, usize)>,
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
                Roi { u0, v0, w: rw, h: rh }
            }
        }
    }

    /// Finds the groove in `img` into `out`, updating the ROI for the next frame.
    pub fn detect(&mut self, img: &GrayImage, out: &mut Groove) -> Result<()> {
        let roi = self.roi_for(img.width(), img.height());
        match self.detect_in(img, roi, out) {
            Ok(()) => Ok(()),
            Err(e) => {
                let full = Roi { u0: 0, v0: 0, w: img.width(), h: img.height() };
                self.last_u = None;
                if self.params.method == GrooveMethod::Robust && roi != full {
                    self.detect_in(img, full, out)
                } else {
                    Err(e)
                }
            }
        }
    }

    fn detect_in(&mut self, img: &GrayImage, roi: Roi, out: &mut Groove) -> Result<()> {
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
        // The largest regions above the area threshold (sizes come with the
        // labelling), then their shape figures, then the minimum APR.
        for l in 1..=self.comps.count() {
            let area = self.comps.size(u32::try_from(l).unwrap_or(u32::MAX));
            if area >= p.min_area_px {
                out.candidates.push(Region {
                    label: u32::try_from(l).unwrap_or(u32::MAX),
                    area,
                    perimeter: 0,
                    rows: (0, 0),
                });
            }
        }
        out.candidates.sort_by(|a, b| b.area.cmp(&a.area).then(a.label.cmp(&b.label)));
        out.candidates.truncate(p.max_regions);
        self.slot.clear();
        self.slot.resize(self.comps.count() + 1, false);
        for r in &out.candidates {
            if let Some(f) = self.slot.get_mut(r.label as usize) {
                *f = true;
            }
        }
        self.region_stats(roi);
        for r in &mut out.candidates {
            r.perimeter = self.perim.get(r.label as usize).copied().unwrap_or(0);
            r.rows = self.rows.get(r.label as usize).copied().unwrap_or((0, 0));
        }
        let min_rows = (p.min_span * roi.h as f64).ceil() as usize;
        let best = out
            .candidates
            .iter()
            .filter(|r| p.method == GrooveMethod::Paper || r.rows.1 + 1 - r.rows.0 >= min_rows)
            .min_by(|a, b| a.apr().total_cmp(&b.apr()))
            .copied();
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
        self.centres(crop_ref(&self.crop_img)?, roi, best.label, out);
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
        Ok(())
    }

    fn crop_roi(&mut self, img: &GrayImage, roi: Roi) -> Result<()> {
        let mut buf = match self.crop_img.take() {
            Some(g) if g.width() == roi.w && g.height() == roi.h => g,
            _ => {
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

    /// Boundary length and row span of the labels flagged in `self.slot`
    /// (the candidates); other labels are skipped at the cost of one compare.
    fn region_stats(&mut self, roi: Roi) {
        let n = self.comps.count() + 1;
        self.perim.clear();
        self.perim.resize(n, 0);
        self.rows.clear();
        self.rows.resize(n, (usize::MAX, 0));
        let (w, h) = (roi.w, roi.h);
        let labels = self.comps.labels();
        for v in 0..h {
            let Some(row) = labels.get(v * w..(v + 1) * w) else { continue };
            if row.iter().all(|&l| l == 0) {
                continue;
            }
            let up = if v > 0 { labels.get((v - 1) * w..v * w) } else { None };
            let down = labels.get((v + 1) * w..(v + 2) * w);
            for (u, &l) in row.iter().enumerate() {
                if l == 0 || !self.slot.get(l as usize).copied().unwrap_or(false) {
                    continue;
                }
                let li = l as usize;
                let edge = u == 0
                    || u + 1 == w
                    || row.get(u - 1) != Some(&l)
                    || row.get(u + 1) != Some(&l)
                    || up.and_then(|r| r.get(u)) != Some(&l)
                    || down.and_then(|r| r.get(u)) != Some(&l);
                if edge && let Some(p) = self.perim.get_mut(li) {
                    *p += 1;
                }
                if let Some(r) = self.rows.get_mut(li) {
                    r.0 = r.0.min(v);
                    r.1 = r.1.max(v);
                }
            }
        }
    }

    /// Centre and width per row of the chosen region.
    fn centres(&self, crop: &GrayImage, roi: Roi, label: u32, out: &mut Groove) {
        let labels = self.comps.labels();
        let w = roi.w;
        for v in 0..roi.h {
            let Some(lrow) = labels.get(v * w..(v + 1) * w) else { continue };
            let (Some(lo), Some(hi)) = (lrow.iter().position(|&l| l == label), lrow.iter().rposition(|&l| l == label))
            else {
                continue;
            };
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
    }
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
        for &x in row.iter().step_by(QUARTILE_STEP) {
            if let Some(c) = hist.get_mut(usize::from(x >> 8)) {
                *c += 1;
            }
        }
        let target = (w.div_ceil(QUARTILE_STEP) * 3 / 4) as u32;
        let mut acc = 0u32;
        let mut q = 255usize;
        for (i, &c) in hist.iter().enumerate() {
            acc += c;
            if acc > target {
                q = i;
                break;
            }
        }
        let thr = ((q as f64 + 0.5) * 256.0 * fraction) as u32;
        if let Some(dst) = data.get_mut(v * w..(v + 1) * w) {
            for (d, &x) in dst.iter_mut().zip(row) {
                *d = u8::from(u32::from(x) < thr);
            }
        }
    }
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
    // Floor: the darkest 3-pixel mean inside the span.
    let mut floor = f64::INFINITY;
    for u in lo..=hi {
        let m = (at(u.saturating_sub(1))? + at(u)? + at((u + 1).min(w - 1))?) / 3.0;
        floor = floor.min(m);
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
    // Integer sums of 8-bit values: exact, and vectorisable.
    let (mut s, mut ss, mut n) = ([0u64; 2], [0u64; 2], [0u64; 2]);
    for (px, lb) in img.data().chunks(4096).zip(comps.labels().chunks(4096)) {
        let (mut s1, mut ss1, mut n1) = (0u64, 0u64, 0u64);
        let (mut s0, mut ss0) = (0u64, 0u64);
        for (&x, &l) in px.iter().zip(lb) {
            let x = u64::from(x >> 8);
            let g = u64::from(l == label);
            s1 += x * g;
            ss1 += x * x * g;
            n1 += g;
            s0 += x;
            ss0 += x * x;
        }
        s[1] += s1;
        ss[1] += ss1;
        n[1] += n1;
        s[0] += s0 - s1;
        ss[0] += ss0 - ss1;
        n[0] += px.len() as u64 - n1;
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
            t.detect(&img, &mut g)?;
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
        assert_eq!(g.roi, Roi { u0: 0, v0: 0, w: 400, h: 300 });
        t.detect(&img, &mut g)?;
        assert_eq!(g.roi, Roi { u0: 150, v0: 75, w: 200, h: 150 });
        assert!(g.centre_at(150).is_some_and(|c| (c - 250.0).abs() < 0.2));
        let blank = GrayImage::from_u8(400, 300, &vec![240u8; 400 * 300])?;
        let e = t.detect(&blank, &mut g).err().map(|e| e.to_string()).unwrap_or_default();
        assert!(e.contains("groove not found"), "{e}");
        let saturated = GrayImage::from_u8(400, 300, &vec![255u8; 400 * 300])?;
        assert!(t.detect(&saturated, &mut g).is_err());
        Ok(())
    }
}
