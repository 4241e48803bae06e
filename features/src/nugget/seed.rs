//! The robust chain's first guess of the nugget: the heat-affected zone as
//! the dark region that stands out most from the sheet around it.
//!
//! Why not the paper's gradient mask: on a bright, spangled or brushed
//! (galvanised) sheet the texture's gradients are as strong as the zone's
//! soft edge, so a gradient threshold relative to the image's strongest
//! gradients marks the whole sheet; after dilation the nugget joins the sheet
//! mask, which touches the border and is cleared, and what is left are
//! fragments (reported captures: 68 and 109 px where 307 were needed). The
//! zone is darker than any sheet that surrounds it, though, whatever the
//! texture, and its edge is the strongest *step* at the scale of the zone.
//!
//! Method: the segmentation image is reduced (box mean) to at most
//! [`SEED_ROWS`] rows and smoothed twice (3×3 binomial), which averages the
//! texture away. At each of [`LEVELS`] (fractions between the 2nd and 98th
//! percentiles of that image), the pixels below the level are a mask; holes
//! are filled (a bright fusion zone or reflection inside joins the zone),
//! objects touching the border are cleared (dark corners of uneven light,
//! shadowed sheet), and the largest object left is a candidate. A
//! candidate's score is its boundary contrast: the mean, over its boundary
//! pixels, of the image [`PROBE_PX`] outside minus [`PROBE_PX`] inside,
//! along the ray from the object's centroid. The best-scoring candidate of at
//! least the caller's area floor and [`MIN_CONTRAST_DN`] wins. Contract: the
//! seed only has to put the outer contour's ray search (0.6–1.5 of its
//! fitted radius) around the true edge; the edge itself is refined on the
//! working image.

use crate::image::box_filters::{bilinear, percentile, reduce_f32, smooth3};
use crate::image::fill::{clear_border, fill_holes};
use crate::image::{BinaryImage, Components, label_components};

/// Rows of the seed image at most.
pub const SEED_ROWS: usize = 130;
/// Threshold levels, as fractions of the way from the 2nd to the 98th
/// percentile of the seed image.
pub const LEVELS: [f64; 13] = [0.1, 0.15, 0.2, 0.25, 0.3, 0.35, 0.4, 0.45, 0.5, 0.55, 0.6, 0.65, 0.7];
/// Distance of the contrast probes from a boundary pixel (seed pixels).
pub const PROBE_PX: f64 = 2.0;
/// A candidate whose boundary is brighter outside than inside by less than
/// this (8-bit DN, mean) is no nugget.
pub const MIN_CONTRAST_DN: f64 = 4.0;

/// Reusable buffers of the seed search.
#[derive(Debug, Clone, Default)]
pub struct SeedScratch {
    small: Vec<f32>,
    img: Vec<f32>,
    tmp: Vec<f32>,
    mask: BinaryImage,
    stack: Vec<usize>,
    comps: Components,
    /// The winning candidate (1 inside), `w × h`.
    pub(crate) best: Vec<u8>,
    pub(crate) w: usize,
    pub(crate) h: usize,
}

/// The winning candidate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Seed {
    /// Segmentation pixels per seed pixel.
    pub factor: usize,
    /// Its area (seed pixels).
    pub size: usize,
    /// Its boundary contrast (DN).
    pub contrast: f64,
    /// The level that made it (fraction, one of [`LEVELS`]).
    pub level: f64,
}

/// Searches the seed on the segmentation image `seg` (`w × h`, DN);
/// `floor` is the least area in segmentation pixels. The winner's mask is
/// left in `s.best` (`s.w × s.h`).
pub fn dark_seed(seg: &[f32], w: usize, h: usize, floor: f64, s: &mut SeedScratch) -> Option<Seed> {
    let factor = h.div_ceil(SEED_ROWS).max(1);
    let (dw, dh) = reduce_f32(seg, w, h, factor, &mut s.small);
    if dw < 8 || dh < 8 {
        return None;
    }
    smooth3(&s.small, dw, dh, &mut s.tmp);
    smooth3(&s.tmp, dw, dh, &mut s.img);
    s.w = dw;
    s.h = dh;
    s.best.clear();
    s.best.resize(dw * dh, 0);
    let lo = f64::from(percentile(&s.img, 0.02));
    let hi = f64::from(percentile(&s.img, 0.98));
    if !(hi - lo > 2.0 * MIN_CONTRAST_DN) {
        return None;
    }
    let floor = floor / (factor * factor) as f64;
    let mut winner: Option<Seed> = None;
    for level in LEVELS {
        let t = (lo + level * (hi - lo)) as f32;
        s.mask.resize(dw, dh);
        for (m, &p) in s.mask.data_mut().iter_mut().zip(&s.img) {
            *m = u8::from(p < t);
        }
        fill_holes(s.mask.data_mut(), dw, dh, &mut s.stack);
        clear_border(s.mask.data_mut(), dw, dh, &mut s.stack);
        label_components(&s.mask, &mut s.comps);
        let Some((label, size)) = s.comps.largest() else { continue };
        if (size as f64) < floor {
            continue;
        }
        let contrast = boundary_contrast(&s.img, dw, dh, s.comps.labels(), label);
        if contrast >= MIN_CONTRAST_DN && winner.is_none_or(|b| contrast > b.contrast) {
            winner = Some(Seed { factor, size, contrast, level });
            for (b, &l) in s.best.iter_mut().zip(s.comps.labels()) {
                *b = u8::from(l == label);
            }
        }
    }
    winner
}

/// Mean over the boundary pixels of `label` (in it, with a 4-neighbour
/// outside it) of `img` [`PROBE_PX`] outside minus [`PROBE_PX`] inside, along
/// the ray from the object's centroid.
fn boundary_contrast(img: &[f32], w: usize, h: usize, labels: &[u32], label: u32) -> f64 {
    let (mut su, mut sv, mut n) = (0.0, 0.0, 0usize);
    for (v, row) in labels.chunks_exact(w).take(h).enumerate() {
        for (u, &l) in row.iter().enumerate() {
            if l == label {
                su += u as f64;
                sv += v as f64;
                n += 1;
            }
        }
    }
    if n == 0 {
        return 0.0;
    }
    let (cu, cv) = (su / n as f64, sv / n as f64);
    let at = |u: usize, v: usize| labels.get(v * w + u).copied() == Some(label);
    let (mut sum, mut count) = (0.0, 0usize);
    for v in 1..h.saturating_sub(1) {
        for u in 1..w.saturating_sub(1) {
            if !at(u, v) || (at(u - 1, v) && at(u + 1, v) && at(u, v - 1) && at(u, v + 1)) {
                continue;
            }
            let (du, dv) = (u as f64 - cu, v as f64 - cv);
            let r = du.hypot(dv);
            if r < 1.0 {
                continue;
            }
            let (ou, ov) = (PROBE_PX * du / r, PROBE_PX * dv / r);
            let (x, y) = (u as f64, v as f64);
            if let (Some(out), Some(inn)) = (bilinear(img, w, h, x + ou, y + ov), bilinear(img, w, h, x - ou, y - ov)) {
                sum += f64::from(out - inn);
                count += 1;
            }
        }
    }
    if count == 0 { 0.0 } else { sum / count as f64 }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A dark disc (radius 20) on a sheet of bright and dim facets whose
    /// boundaries are steeper than the disc's soft edge: the seed is the
    /// disc, its area within 15 % of π·20².
    #[test]
    fn the_dark_zone_wins_over_facet_texture() {
        let (w, h) = (120, 100);
        let mut img = vec![0.0f32; w * h];
        for v in 0..h {
            for u in 0..w {
                let facet = if (u / 15 + v / 12) % 2 == 0 { 170.0 } else { 130.0 };
                let r = ((u as f64 - 60.0).powi(2) + (v as f64 - 50.0).powi(2)).sqrt();
                let dark = 1.0 / (1.0 + ((r - 20.0) / 2.5).exp());
                img[v * w + u] = (facet * (1.0 - dark) + 60.0 * dark) as f32;
            }
        }
        let mut s = SeedScratch::default();
        let seed = dark_seed(&img, w, h, 100.0, &mut s);
        assert!(seed.is_some(), "no seed");
        let Some(seed) = seed else { return };
        let area = std::f64::consts::PI * 400.0;
        assert!((seed.size as f64 / area - 1.0).abs() < 0.15, "{seed:?}");
        assert!(seed.contrast > 20.0, "{seed:?}");
        assert_eq!(s.best.get(50 * w + 60), Some(&1));
        assert_eq!(s.best.get(5 * w + 5), Some(&0));
    }

    /// A flat sheet has no seed.
    #[test]
    fn a_flat_sheet_has_none() {
        let img: Vec<f32> = (0..80 * 60).map(|i| 120.0 + (i % 7) as f32 * 0.1).collect();
        assert!(dark_seed(&img, 80, 60, 50.0, &mut SeedScratch::default()).is_none());
    }
}
