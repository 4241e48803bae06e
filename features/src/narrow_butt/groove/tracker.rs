//! The groove tracker: the chain of [`super`] frame by frame, with the ROI
//! (paper) or column band (robust) that follows the last groove, and every
//! buffer it reuses.

use super::super::super::image::edges::{CannyScratch, canny};
use super::super::super::image::morphology::{HoleScratch, MorphScratch, close_square, fill_holes};
use super::profile::{dark_mask, decimate, drop_trace_outliers, separation, subpixel_crossings};
use super::regions::{StatScratch, first_of, last_of, pick_region};
use super::{
    BAND_GUARD_PX, BAND_MARGIN_PX, COARSE_FACTOR, COARSE_MARGIN_PX, Groove, GrooveMethod, GrooveParams, Region, Roi,
};
use crate::image::{BinaryImage, Components, GrayImage, label_components};
use crate::{FeatureError, Result};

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

fn crop_ref(c: &Option<GrayImage>) -> Result<&GrayImage> {
    c.as_ref().ok_or_else(|| FeatureError::Image { width: 0, height: 0, problem: "empty ROI".into() })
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
