//! Spot-weld nugget inspection, after papers/spot-weld-fsvm-2020.txt §5–6:
//! Sobel gradient and a threshold, dilation with linear horizontal and
//! vertical structuring elements, hole filling, border clearing, perimeter
//! pixels; the outer ellipse (heat-affected zone) by a direct least-squares
//! conic fit ([`crate::fit::ellipse`]); the inscribed rectangle from the foci
//! and latera recta (Eq. 10–11) in which the inner contour (fusion zone) is
//! searched in the rectangle's own, rotated frame; the surface relief (bright
//! ridges, dark hollows); and the §6 features (centre offset `e`, Eq. 12, the
//! area relations, troughs and spatter, counts and areas) plus the shape,
//! intensity and sheet-distortion features that separate the seven modes.
//!
//! Two methods: [`NuggetMethod::Paper`] is the paper's chain as written (the
//! location-based selection of pixels, one fit, the foci rectangle), kept as
//! the baseline. It breaks on spatter beside the outer contour (the selection
//! keeps the pixels nearest the image border, i.e. the spatter) and on nearly
//! circular nuggets (the foci meet, the rectangle has no width).
//! [`NuggetMethod::Robust`] (default) keeps the largest filled component,
//! trims outliers of the fit by their Sampson distance and refines each
//! contour point to sub-pixel along rays of the first fit, and searches the
//! inner contour in the largest inscribed rectangle (±a/√2, ±b/√2); it
//! removes impulse noise (salt and pepper, dust) with a 3×3 median first.
//! Where the fusion zone is darker than the heat-affected zone around it
//! (another ring light or coating; the paper's is brighter), it looks for
//! the fusion zone's edge as a step up instead of down (issue 19: on the
//! simulator's shift-1 looks the inner axis more than 10 % off on 21 of 138
//! nuggets instead of 54).
//!
//! The chain runs on the image reduced by an integer factor to at most
//! [`NuggetParams::work_height`] rows (box average); ellipses are returned in
//! the input image's pixels. Contract (simulated nuggets, shift 0): outer
//! centre within 1 px, axes within 2 %. Errors: an image too small, black or
//! saturated is an image error; no nugget is a `NotFound` error.
//!
//! The image kernels are in [`crate::image::box_filters`] and
//! [`crate::image::fill`]; all per-frame buffers live in [`NuggetScratch`].

mod relief;
pub mod seed;

use crate::fit::ellipse::{Ellipse, fit_ellipse, sampson_distance};
use crate::image::box_filters::{bilinear, median3, percentile, reduce, reduce_f32, smooth3, sobel_l1};
use crate::image::fill::{clear_border, dilate_lines, fill_holes};
use crate::image::{BinaryImage, Components, FULL_SCALE, GrayImage, label_components};
use crate::{FeatureError, Result};

/// Number of features in [`NuggetMeasurement::features`].
pub const N_FEATURES: usize = 13;

/// Names of the features, in order (stable: models store them).
pub const FEATURE_NAMES: [&str; N_FEATURES] = [
    "centre_offset_e",
    "outer_axis_ratio",
    "inner_axis_ratio",
    "fusion_to_haz_area",
    "outer_fit_rms",
    "trough_count",
    "trough_area",
    "largest_trough_area",
    "largest_trough_elongation",
    "ridge_area",
    "spatter_count",
    "spatter_area",
    "sheet_distortion",
];

/// Smallest image side accepted (px).
pub const MIN_SIDE_PX: usize = 64;
/// Share of pixels at or above [`SATURATED_LEVEL`] beyond which the image is saturated.
pub const SATURATED_SHARE: f64 = 0.3;
/// Level counted as saturated (fraction of full scale).
pub const SATURATED_LEVEL: f64 = 0.98;
/// The 99th percentile below this fraction of full scale means a black image.
pub const BLACK_LEVEL: f64 = 0.04;
/// The nugget's filled area must be at least this share of the image.
pub const MIN_NUGGET_SHARE: f64 = 0.004;

/// Rows of the segmentation image at most (the working image is reduced further to this).
pub const SEG_HEIGHT: usize = 260;

/// Plausible diameters of a spot weld's fusion zone (mm): 4√t for sheets of
/// 0.25–9 mm, the range of resistance spot welding. With a scale, a fusion
/// zone fitted outside it is refused, and the smallest is the area floor.
pub const NUGGET_DIAMETER_MM: [f64; 2] = [2.0, 12.0];

/// Radial spans (fractions of the current fit's radius) of the outer contour's refinement passes.
const OUTER_SPANS: [[f64; 2]; 2] = [[0.6, 1.5], [0.9, 1.1]];
/// Half-baseline (samples of 0.5 px) of the radial derivative in those
/// passes: the wide search measures steps over ±4 px, so that a thin bright
/// reflection on the fusion zone's edge (up, then down within 2 px) does
/// not outweigh the heat-affected zone's soft edge; the narrow pass ±1 px.
const OUTER_HALF: [usize; 2] = [8, 2];

/// Which chain.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum NuggetMethod {
    /// Largest component, trimmed and refined fits, largest inscribed rectangle.
    #[default]
    Robust,
    /// The paper's chain as written.
    Paper,
}

/// Parameters, with the defaults used in weldsight's tests and figures.
#[derive(Debug, Clone, PartialEq)]
pub struct NuggetParams {
    /// The chain.
    pub method: NuggetMethod,
    /// Gradient threshold as a fraction of the 99.5th percentile of the Sobel magnitude (0.3).
    pub grad_fraction: f64,
    /// Length of the linear structuring elements, in working pixels (5; at least 3 on the segmentation copy).
    pub dilate_len: usize,
    /// Rays of the sub-pixel contour refinement (120).
    pub rays: usize,
    /// Outliers: points farther than this many median Sampson distances are dropped (3.0).
    pub trim: f64,
    /// Rows of the working image at most (500): larger images are reduced by an integer factor.
    pub work_height: usize,
    /// Trough / ridge / spatter contrast, in 8-bit DN against the local level (28).
    pub relief_dn: f64,
}

impl Default for NuggetParams {
    fn default() -> Self {
        Self {
            method: NuggetMethod::Robust,
            grad_fraction: 0.3,
            dilate_len: 5,
            rays: 120,
            trim: 3.0,
            work_height: 500,
            relief_dn: 28.0,
        }
    }
}

impl NuggetParams {
    /// Checks every field.
    pub fn validate(&self) -> Result<()> {
        if !(self.grad_fraction > 0.0 && self.grad_fraction < 1.0) {
            return Err(FeatureError::param(
                "grad_fraction",
                format!("expected in (0, 1), got {}", self.grad_fraction),
            ));
        }
        if !(1..=31).contains(&self.dilate_len) {
            return Err(FeatureError::param("dilate_len", format!("expected 1..=31 px, got {}", self.dilate_len)));
        }
        if !(16..=4096).contains(&self.rays) {
            return Err(FeatureError::param("rays", format!("expected 16..=4096, got {}", self.rays)));
        }
        if !(self.trim >= 1.0 && self.trim.is_finite()) {
            return Err(FeatureError::param("trim", format!("expected ≥ 1, got {}", self.trim)));
        }
        if self.work_height < MIN_SIDE_PX {
            return Err(FeatureError::param(
                "work_height",
                format!("expected ≥ {MIN_SIDE_PX}, got {}", self.work_height),
            ));
        }
        if !(self.relief_dn > 0.0 && self.relief_dn < 255.0) {
            return Err(FeatureError::param("relief_dn", format!("expected in (0, 255) DN, got {}", self.relief_dn)));
        }
        Ok(())
    }
}

/// The result on one capture.
#[derive(Debug, Clone, PartialEq)]
pub struct NuggetMeasurement {
    /// Heat-affected zone (input pixels).
    pub outer: Ellipse,
    /// Fusion zone (input pixels).
    pub inner: Ellipse,
    /// The features, named by [`FEATURE_NAMES`].
    pub features: [f64; N_FEATURES],
    /// Contour points the outer fit used.
    pub outer_points: usize,
}

/// Reusable buffers of the chain.
#[derive(Debug, Clone, Default)]
pub struct NuggetScratch {
    w: usize,
    h: usize,
    /// Reduction factor of the working image (input pixels per working pixel).
    k: usize,
    acc: Vec<u32>,
    work: Vec<f32>,
    smooth: Vec<f32>,
    cols: Vec<f32>,
    coarse: Vec<f32>,
    grad: Vec<f32>,
    mask: BinaryImage,
    tmp: Vec<u8>,
    stack: Vec<usize>,
    comps: Components,
    points: Vec<[f64; 2]>,
    kept: Vec<[f64; 2]>,
    dist: Vec<f64>,
    profile: Vec<f32>,
    deriv: Vec<f32>,
    col_top: Vec<u32>,
    col_bottom: Vec<u32>,
    relief: relief::ReliefScratch,
    seed: seed::SeedScratch,
    /// Levels sampled for [`fusion_is_darker`].
    levels: Vec<f32>,
}

impl NuggetScratch {
    /// Empty buffers; they grow on the first frame.
    pub fn new() -> Self {
        Self::default()
    }

    /// The fusion zone's edge points the last measurement fitted its inner
    /// ellipse to, in input pixels `[u, v]`, appended to `out`; what an
    /// overlay draws as the segmented contour.
    pub fn fusion_edge_points(&self, out: &mut Vec<[f64; 2]>) {
        let k = self.k.max(1) as f64;
        out.extend(self.points.iter().map(|p| [(p[0] + 0.5) * k - 0.5, (p[1] + 0.5) * k - 0.5]));
    }
}

fn check_exposure(img: &GrayImage) -> Result<()> {
    let (w, h) = (img.width(), img.height());
    if w < MIN_SIDE_PX || h < MIN_SIDE_PX {
        return Err(FeatureError::Image {
            width: w,
            height: h,
            problem: format!("too small; expected at least {MIN_SIDE_PX}x{MIN_SIDE_PX} pixels"),
        });
    }
    // Four interleaved histograms, summed after: runs of equal pixels do
    // not chain each increment on the one before (store forwarding).
    let mut hists = [[0usize; 256]; 4];
    // Every 7th pixel, as four per chunk of 28.
    let chunks = img.data().chunks_exact(28);
    let rest = chunks.remainder();
    let [h0, h1, h2, h3] = &mut hists;
    for c in chunks {
        h0[usize::from(c[0] >> 8)] += 1;
        h1[usize::from(c[7] >> 8)] += 1;
        h2[usize::from(c[14] >> 8)] += 1;
        h3[usize::from(c[21] >> 8)] += 1;
    }
    for &p in rest.iter().step_by(7) {
        h0[usize::from(p >> 8)] += 1;
    }
    let mut hist = [0usize; 256];
    for (i, bin) in hist.iter_mut().enumerate() {
        *bin = hists.iter().map(|h| h[i]).sum();
    }
    let n: usize = hist.iter().sum();
    let sat_bin = (SATURATED_LEVEL * 255.0) as usize;
    let sat: usize = hist.iter().skip(sat_bin).sum();
    if sat as f64 > SATURATED_SHARE * n as f64 {
        return Err(FeatureError::Image {
            width: w,
            height: h,
            problem: format!(
                "saturated: {:.0} % of pixels at full scale; expected a lit, unsaturated nugget",
                100.0 * sat as f64 / n.max(1) as f64
            ),
        });
    }
    let mut acc = 0;
    let mut p99 = 255;
    for (i, &c) in hist.iter().enumerate() {
        acc += c;
        if acc as f64 >= 0.99 * n as f64 {
            p99 = i;
            break;
        }
    }
    if (p99 as f64) < BLACK_LEVEL * 255.0 {
        return Err(FeatureError::Image {
            width: w,
            height: h,
            problem: format!("black: 99 % of pixels below {p99} DN; expected a lit nugget"),
        });
    }
    Ok(())
}

/// Fits, drops points beyond `trim` median Sampson distances, refits (twice).
fn trimmed_fit(
    points: &[[f64; 2]],
    trim: f64,
    kept: &mut Vec<[f64; 2]>,
    dist: &mut Vec<f64>,
) -> Option<(Ellipse, f64)> {
    let mut el = fit_ellipse(points)?;
    kept.clear();
    kept.extend_from_slice(points);
    for _ in 0..3 {
        dist.clear();
        dist.extend(kept.iter().map(|p| sampson_distance(&el, *p)));
        // The median by selection in a copy kept in the same buffer (no allocation).
        let n = dist.len();
        dist.extend_from_within(..n);
        let med = match dist.get_mut(n..) {
            Some(copy) if !copy.is_empty() => *copy.select_nth_unstable_by(n / 2, f64::total_cmp).1,
            _ => return None,
        };
        let limit = (trim * med).max(0.75);
        let before = kept.len();
        let mut i = 0;
        kept.retain(|_| {
            let keep = dist.get(i).is_some_and(|&d| d <= limit);
            i += 1;
            keep
        });
        if kept.len() < 8 {
            return None;
        }
        el = fit_ellipse(kept)?;
        if kept.len() == before {
            break;
        }
    }
    let rms = (kept.iter().map(|p| sampson_distance(&el, *p).powi(2)).sum::<f64>() / kept.len() as f64).sqrt();
    Some((el, rms))
}

/// Rays with a limit stop at this normalised radius of the limiting ellipse.
const LIMIT_RHO: f64 = 0.97;

/// Which way the intensity steps at an edge, going outwards.
#[derive(Clone, Copy, PartialEq)]
enum Step {
    /// Dark inside, bright outside (the heat-affected zone against the sheet).
    Brighter,
    /// Bright inside, dark outside (the imprint against the heat-affected zone).
    Darker,
}

/// Along rays from `centre` at radii `[r0, r1]·R(θ)` of `guide`, the sub-pixel
/// edge of the wanted step; `outermost` takes the outermost strong edge.
#[allow(clippy::too_many_arguments)]
fn ray_edges(
    img: &[f32],
    w: usize,
    h: usize,
    centre: [f64; 2],
    guide: &Ellipse,
    span: [f64; 2],
    rays: usize,
    step: Step,
    outermost: bool,
    half: usize,
    limit: Option<&Ellipse>,
    profile: &mut Vec<f32>,
    deriv: &mut Vec<f32>,
    out: &mut Vec<[f64; 2]>,
) {
    out.clear();
    // The limit's frame once (its rotation's sine and cosine), then ρ² per sample.
    let lim = limit.map(|l| {
        let (ls, lc) = l.angle_deg.to_radians().sin_cos();
        (l.cx, l.cy, lc, ls, 1.0 / l.a, 1.0 / l.b)
    });
    let beyond = |x: f64, y: f64| {
        lim.is_some_and(|(lx, ly, lc, ls, ia, ib)| {
            let (du, dv) = (x - lx, y - ly);
            let (p, q) = ((lc * du + ls * dv) * ia, (-ls * du + lc * dv) * ib);
            p * p + q * q > LIMIT_RHO * LIMIT_RHO
        })
    };
    for k in 0..rays {
        let theta = k as f64 * std::f64::consts::TAU / rays as f64;
        let (s, c) = theta.sin_cos();
        let r = guide.radius_along(theta);
        let (ra, rb) = (span[0] * r, span[1] * r);
        let ds = 0.5;
        let n = ((rb - ra) / ds) as usize;
        profile.clear();
        for i in 0..=n {
            let t = ra + i as f64 * ds;
            let (x, y) = (centre[0] + t * c, centre[1] + t * s);
            if beyond(x, y) {
                break;
            }
            match bilinear(img, w, h, x, y) {
                Some(p) => profile.push(p),
                None => break,
            }
        }
        if profile.len() < 2 * half + 1 {
            continue;
        }
        // Derivative by the central difference over ±half samples (half
        // px), once per sample into `deriv` (0 where a neighbour is missing).
        let sign = if step == Step::Brighter { 1.0 } else { -1.0 };
        deriv.clear();
        deriv.resize(profile.len(), 0.0);
        if let (Some(ahead), Some(behind), Some(dst)) = (
            profile.get(2 * half..),
            profile.get(..profile.len() - 2 * half),
            deriv.get_mut(half..profile.len() - half),
        ) {
            for ((o, &a), &b) in dst.iter_mut().zip(ahead).zip(behind) {
                *o = sign * (a - b);
            }
        }
        let d = |i: usize| -> f32 { deriv.get(i).copied().unwrap_or(0.0) };
        let m = profile.len() - half;
        let best = deriv.get(half..m).unwrap_or(&[]).iter().copied().fold(0.0f32, f32::max);
        if !(best > 2.0) {
            continue;
        }
        let pick = if outermost {
            (half..m).rev().find(|&i| {
                let di = d(i);
                di >= 0.6 * best && di >= d(i - 1) && di >= d(i + 1).max(0.0)
            })
        } else {
            (half..m).find(|&i| d(i) == best)
        };
        let Some(i) = pick else { continue };
        // Parabola through the three derivatives around the peak.
        let (y0, y1, y2) = (f64::from(d(i - 1)), f64::from(d(i)), f64::from(d(i + 1)));
        let den = y0 - 2.0 * y1 + y2;
        let off = if den.abs() > 1e-9 { (0.5 * (y0 - y2) / den).clamp(-1.0, 1.0) } else { 0.0 };
        let t = ra + (i as f64 + off) * ds;
        out.push([centre[0] + t * c, centre[1] + t * s]);
    }
}

/// The corners of the rectangle inscribed in `el` in which the inner contour
/// is searched, in the ellipse's own frame (half-width, half-height): the
/// paper's foci and latera recta `(√(a²−b²), b²/a)`, or the largest inscribed
/// rectangle `(a/√2, b/√2)`.
pub fn inscribed_rectangle(el: &Ellipse, method: NuggetMethod) -> [f64; 2] {
    match method {
        NuggetMethod::Paper => [el.focal_distance(), el.b * el.b / el.a],
        NuggetMethod::Robust => [el.a / std::f64::consts::SQRT_2, el.b / std::f64::consts::SQRT_2],
    }
}

/// The paper's segmentation mask on the segmentation image (`s.coarse`,
/// `cw × ch`, `m` working pixels each): Sobel magnitude above a fraction of
/// its 99.5th percentile, dilated by the linear elements, holes filled,
/// border objects cleared, labelled into `s.comps`.
fn gradient_mask(params: &NuggetParams, cw: usize, ch: usize, m: usize, s: &mut NuggetScratch) {
    sobel_l1(&s.coarse, cw, ch, &mut s.grad);
    let t = params.grad_fraction as f32 * percentile(&s.grad, 0.995);
    s.mask.resize(cw, ch);
    for (m, &g) in s.mask.data_mut().iter_mut().zip(&s.grad) {
        *m = u8::from(g > t);
    }
    dilate_lines(s.mask.data_mut(), cw, ch, params.dilate_len.div_ceil(m).max(3), &mut s.tmp);
    fill_holes(s.mask.data_mut(), cw, ch, &mut s.stack);
    clear_border(s.mask.data_mut(), cw, ch, &mut s.stack);
    label_components(&s.mask, &mut s.comps);
}

/// The robust chain's contour points of a mask (1 inside, `w × h`): the
/// object's outermost pixels per row and per column, appended to `points`.
fn outline_points(
    mask: &[u8],
    w: usize,
    h: usize,
    col_top: &mut Vec<u32>,
    col_bottom: &mut Vec<u32>,
    points: &mut Vec<[f64; 2]>,
) {
    for (v, row) in mask.chunks_exact(w.max(1)).take(h).enumerate() {
        if let (Some(a), Some(b)) = (row.iter().position(|&l| l == 1), row.iter().rposition(|&l| l == 1)) {
            points.push([a as f64, v as f64]);
            points.push([b as f64, v as f64]);
        }
    }
    // Per column, the first and last rows holding it: one pass over the
    // rows (contiguous, branch-free) instead of a strided search per column.
    const NONE: u32 = u32::MAX;
    col_top.clear();
    col_top.resize(w, NONE);
    col_bottom.clear();
    col_bottom.resize(w, 0);
    for (v, row) in mask.chunks_exact(w.max(1)).take(h).enumerate() {
        let v = u32::try_from(v).unwrap_or(NONE);
        for ((t, b), &l) in col_top.iter_mut().zip(col_bottom.iter_mut()).zip(row) {
            let hit = l == 1;
            *t = (*t).min(if hit { v } else { NONE });
            *b = if hit { v } else { *b };
        }
    }
    for (u, (&a, &b)) in col_top.iter().zip(col_bottom.iter()).enumerate() {
        if a != NONE {
            points.push([u as f64, f64::from(a)]);
            points.push([u as f64, f64::from(b)]);
        }
    }
}

/// The paper's location-based selection: in each half row, the perimeter
/// pixel of any object nearest the image border.
fn paper_points(labels: &[u32], cw: usize, ch: usize, points: &mut Vec<[f64; 2]>) {
    let lab = |u: usize, v: usize| labels.get(v * cw + u).copied().unwrap_or(0);
    let per = |u: usize, v: usize| {
        lab(u, v) != 0
            && (u == 0
                || v == 0
                || u + 1 == cw
                || v + 1 == ch
                || lab(u - 1, v) == 0
                || lab(u + 1, v) == 0
                || lab(u, v - 1) == 0
                || lab(u, v + 1) == 0)
    };
    for v in 0..ch {
        if let Some(a) = (0..cw / 2).find(|&u| per(u, v)) {
            points.push([a as f64, v as f64]);
        }
        if let Some(b) = (cw / 2..cw).rev().find(|&u| per(u, v)) {
            points.push([b as f64, v as f64]);
        }
    }
}

/// Normalised radii (of the outer ellipse) of the fusion zone's core and of
/// the heat-affected zone's band whose levels [`fusion_is_darker`] compares:
/// the fusion zone's edge lies at 0.57–0.71 of the outer one (the zone is
/// 1.4–1.75 times wider), so neither band reaches an edge.
const CORE_RHO: f64 = 0.35;
const HAZ_BAND_RHO: [f64; 2] = [0.78, 0.92];

/// Whether the fusion zone is darker than the heat-affected zone around it
/// (another ring light or coating; the paper's nuggets have it brighter):
/// the median of the core against the median of the HAZ band, sampled every
/// second pixel of the working image `img` (`w`×`h`).
fn fusion_is_darker(img: &[f32], w: usize, h: usize, outer: &Ellipse, levels: &mut Vec<f32>) -> bool {
    let reach = outer.a.max(outer.b);
    let (u0, u1) =
        ((outer.cx - reach).max(0.0) as usize, ((outer.cx + reach).max(0.0) as usize).min(w.saturating_sub(1)));
    let (v0, v1) =
        ((outer.cy - reach).max(0.0) as usize, ((outer.cy + reach).max(0.0) as usize).min(h.saturating_sub(1)));
    let frame = relief::Frame::new(outer);
    let mut median_where = |keep: &dyn Fn(f64) -> bool| {
        levels.clear();
        for v in (v0..=v1).step_by(2) {
            for u in (u0..=u1).step_by(2) {
                if keep(frame.rho2(u as f64, v as f64))
                    && let Some(&p) = img.get(v * w + u)
                {
                    levels.push(p);
                }
            }
        }
        (!levels.is_empty()).then(|| relief::median(levels))
    };
    let core = median_where(&|r2| r2 < CORE_RHO * CORE_RHO);
    let band = median_where(&|r2| r2 > HAZ_BAND_RHO[0] * HAZ_BAND_RHO[0] && r2 < HAZ_BAND_RHO[1] * HAZ_BAND_RHO[1]);
    matches!((core, band), (Some(c), Some(b)) if c < b)
}

/// Measures one nugget capture without a scale (see [`measure_nugget_scaled`]).
pub fn measure_nugget(img: &GrayImage, params: &NuggetParams, s: &mut NuggetScratch) -> Result<NuggetMeasurement> {
    measure_nugget_scaled(img, params, None, s)
}

/// Measures one nugget capture; with the capture's scale (`mm_per_px` of its
/// calibration) the least nugget area follows [`NUGGET_DIAMETER_MM`] and a
/// fusion zone whose fitted diameter lies outside it is refused (a
/// `NotFound` error naming the diameter), so that a disc of the wrong size
/// is not classified as a nugget.
pub fn measure_nugget_scaled(
    img: &GrayImage,
    params: &NuggetParams,
    mm_per_px: Option<f64>,
    s: &mut NuggetScratch,
) -> Result<NuggetMeasurement> {
    params.validate()?;
    if let Some(mm) = mm_per_px
        && !(mm > 0.0 && mm.is_finite())
    {
        return Err(FeatureError::param("mm_per_px", format!("expected a positive scale, got {mm}")));
    }
    check_exposure(img)?;
    let k = img.height().div_ceil(params.work_height).max(1);
    let (w, h) = reduce(img, k, &mut s.acc, &mut s.work);
    s.w = w;
    s.k = k;
    s.h = h;
    if w < MIN_SIDE_PX / 2 || h < MIN_SIDE_PX / 2 {
        return Err(FeatureError::Image {
            width: img.width(),
            height: img.height(),
            problem: "too small after reduction".into(),
        });
    }
    if params.method == NuggetMethod::Robust {
        median3(&s.work, w, h, &mut s.cols, &mut s.smooth);
        std::mem::swap(&mut s.work, &mut s.smooth);
    }
    smooth3(&s.work, w, h, &mut s.smooth);
    // Segmentation on a coarser copy (at most SEG_HEIGHT rows); the contour
    // is then refined on the working image.
    let m = h.div_ceil(SEG_HEIGHT).max(1);
    let (cw, ch) = reduce_f32(&s.smooth, w, h, m, &mut s.coarse);
    if cw < 8 || ch < 8 {
        return Err(FeatureError::Image {
            width: img.width(),
            height: img.height(),
            problem: "too small after reduction".into(),
        });
    }
    let not_found = |why: String| FeatureError::not_found("spot-weld nugget", why);
    // The least area of a nugget (segmentation pixels): a share of the
    // image, or with a scale the heat-affected zone of the smallest nugget.
    let floor = match mm_per_px {
        Some(mm) => {
            let r = 0.5 * NUGGET_DIAMETER_MM[0] / (mm * (k * m) as f64);
            std::f64::consts::PI * r * r
        }
        None => MIN_NUGGET_SHARE * (cw * ch) as f64,
    };
    s.points.clear();
    // The gradient mask's largest closed contour first (the paper's chain, and
    // the robust chain wherever it segments: its figures on the captures it
    // found stay as they were); where it finds none large enough, the robust
    // chain's dark-zone seed, in seed pixels of `f` segmentation pixels each.
    gradient_mask(params, cw, ch, m, s);
    let largest = s.comps.largest();
    let mut via_seed = false;
    let m = match largest {
        Some((label, size)) if (size as f64) >= floor => {
            let labels = s.comps.labels();
            match params.method {
                NuggetMethod::Robust => {
                    s.tmp.clear();
                    s.tmp.extend(labels.iter().map(|&l| u8::from(l == label)));
                    outline_points(&s.tmp, cw, ch, &mut s.col_top, &mut s.col_bottom, &mut s.points);
                }
                NuggetMethod::Paper => paper_points(labels, cw, ch, &mut s.points),
            }
            m
        }
        _ => {
            let seeded = match params.method {
                NuggetMethod::Robust => seed::dark_seed(&s.coarse, cw, ch, floor, &mut s.seed),
                NuggetMethod::Paper => None,
            };
            let Some(sd) = seeded else {
                return Err(match largest {
                    None => not_found("no closed contour inside the image".into()),
                    Some((_, size)) => {
                        not_found(format!("the largest closed contour covers {size} px, expected at least {floor:.0}"))
                    }
                });
            };
            via_seed = true;
            outline_points(&s.seed.best, s.seed.w, s.seed.h, &mut s.col_top, &mut s.col_bottom, &mut s.points);
            m * sd.factor
        }
    };
    let to_fine = |x: f64| (x + 0.5) * m as f64 - 0.5;
    for p in &mut s.points {
        *p = [to_fine(p[0]), to_fine(p[1])];
    }
    let (mut outer, mut outer_rms) = match params.method {
        NuggetMethod::Robust => trimmed_fit(&s.points, params.trim, &mut s.kept, &mut s.dist),
        NuggetMethod::Paper => fit_ellipse(&s.points).map(|e| {
            let rms =
                (s.points.iter().map(|p| sampson_distance(&e, *p).powi(2)).sum::<f64>() / s.points.len() as f64).sqrt();
            (e, rms)
        }),
    }
    .ok_or_else(|| not_found("the contour points fit no ellipse".into()))?;
    let mut outer_points = s.points.len();
    if params.method == NuggetMethod::Robust {
        let mut pts = std::mem::take(&mut s.points);
        // A wide search first (the component may hold only part of the
        // zone), then a narrow one around its fit.
        // The seed's contour may sit on a ring light's reflection: there the
        // wide pass measures steps over ±4 px (OUTER_HALF); after the gradient
        // mask both passes measure ±1 px, as the chain always did.
        let halves = if via_seed { OUTER_HALF } else { [OUTER_HALF[1]; 2] };
        for (span, half) in OUTER_SPANS.into_iter().zip(halves) {
            ray_edges(
                &s.smooth,
                w,
                h,
                [outer.cx, outer.cy],
                &outer,
                span,
                params.rays,
                Step::Brighter,
                false,
                half,
                None,
                &mut s.profile,
                &mut s.deriv,
                &mut pts,
            );
            if let Some((e, rms)) = trimmed_fit(&pts, params.trim, &mut s.kept, &mut s.dist) {
                outer = e;
                outer_rms = rms;
                outer_points = s.kept.len();
            }
        }
        s.points = pts;
    }
    let sane = |e: &Ellipse| {
        e.is_valid() && e.b > 4.0 && e.b / e.a > 0.3 && e.cx > 0.0 && e.cy > 0.0 && e.cx < w as f64 && e.cy < h as f64
    };
    if !sane(&outer) {
        return Err(not_found(format!(
            "the outer contour fits an implausible ellipse ({:.1} x {:.1} px at {:.1}, {:.1})",
            outer.a, outer.b, outer.cx, outer.cy
        )));
    }
    // Inner contour: rays in the rectangle's frame, from the outer centre.
    // The fusion zone's edge steps down into the heat-affected zone, or up
    // where the zone is darker than its surround (robust method).
    let fusion_step =
        if params.method == NuggetMethod::Robust && fusion_is_darker(&s.smooth, w, h, &outer, &mut s.levels) {
            Step::Brighter
        } else {
            Step::Darker
        };
    let rect = inscribed_rectangle(&outer, params.method);
    let rect_limit = |p: &[f64; 2]| {
        let [x, y] = outer.to_local(p[0], p[1]);
        x.abs() <= rect[0] && y.abs() <= rect[1]
    };
    let mut pts = std::mem::take(&mut s.points);
    ray_edges(
        &s.smooth,
        w,
        h,
        [outer.cx, outer.cy],
        &outer,
        [0.12, 0.97],
        params.rays,
        fusion_step,
        true,
        2,
        Some(&outer),
        &mut s.profile,
        &mut s.deriv,
        &mut pts,
    );
    pts.retain(rect_limit);
    let first = match params.method {
        NuggetMethod::Robust => trimmed_fit(&pts, params.trim, &mut s.kept, &mut s.dist).map(|x| x.0),
        NuggetMethod::Paper => fit_ellipse(&pts),
    };
    let mut inner = first.ok_or_else(|| {
        not_found(format!(
            "the fusion zone's contour ({} edge points in the inscribed rectangle) fits no ellipse",
            pts.len()
        ))
    })?;
    if params.method == NuggetMethod::Robust {
        ray_edges(
            &s.smooth,
            w,
            h,
            [inner.cx, inner.cy],
            &inner,
            [0.7, 1.3],
            params.rays,
            fusion_step,
            false,
            2,
            Some(&outer),
            &mut s.profile,
            &mut s.deriv,
            &mut pts,
        );
        if let Some((e, _)) = trimmed_fit(&pts, params.trim, &mut s.kept, &mut s.dist) {
            inner = e;
        }
    }
    s.points = pts;
    if !(inner.is_valid() && inner.b > 2.0) {
        return Err(not_found("the fusion zone's contour fits an implausible ellipse".into()));
    }
    let r = relief::relief(&s.smooth, w, h, &outer, &inner, params.relief_dn as f32, &mut s.relief);
    let e = (outer.cx - inner.cx).hypot(outer.cy - inner.cy);
    let features = [
        e / outer.a,
        outer.b / outer.a,
        inner.b / inner.a,
        inner.area() / outer.area(),
        outer_rms / outer.b,
        (r.trough_count as f64).ln_1p(),
        r.trough_area / inner.area(),
        r.largest_trough / inner.area(),
        r.largest_elongation,
        r.ridge_area / inner.area(),
        (r.spatter_count as f64).ln_1p(),
        r.spatter_area / outer.area(),
        r.sheet_distortion,
    ];
    let scale = |e: Ellipse| Ellipse {
        cx: (e.cx + 0.5) * k as f64 - 0.5,
        cy: (e.cy + 0.5) * k as f64 - 0.5,
        a: e.a * k as f64,
        b: e.b * k as f64,
        angle_deg: e.angle_deg,
    };
    if features.iter().any(|x| !x.is_finite()) {
        return Err(not_found("a feature of the nugget is not finite".into()));
    }
    let _ = FULL_SCALE;
    let (outer, inner) = (scale(outer), scale(inner));
    if let Some(mm) = mm_per_px {
        let d = (inner.a + inner.b) * mm;
        if !(NUGGET_DIAMETER_MM[0]..=NUGGET_DIAMETER_MM[1]).contains(&d) {
            return Err(not_found(format!(
                "the fusion zone fits {d:.2} mm across at {mm} mm/px; a spot weld's is {}–{} mm",
                NUGGET_DIAMETER_MM[0], NUGGET_DIAMETER_MM[1]
            )));
        }
    }
    Ok(NuggetMeasurement { outer, inner, features, outer_points })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rectangles_follow_the_paper_and_the_largest_inscribed() {
        let e = Ellipse { cx: 0.0, cy: 0.0, a: 5.0, b: 4.0, angle_deg: 10.0 };
        let p = inscribed_rectangle(&e, NuggetMethod::Paper);
        assert!((p[0] - 3.0).abs() < 1e-12 && (p[1] - 3.2).abs() < 1e-12);
        let r = inscribed_rectangle(&e, NuggetMethod::Robust);
        // Its corner lies on the ellipse.
        assert!(((r[0] / 5.0).powi(2) + (r[1] / 4.0).powi(2) - 1.0).abs() < 1e-12);
    }

    #[test]
    fn bad_images_are_errors() -> std::result::Result<(), FeatureError> {
        let mut s = NuggetScratch::new();
        let p = NuggetParams::default();
        let black = GrayImage::zeros(200, 150)?;
        assert!(matches!(measure_nugget(&black, &p, &mut s), Err(FeatureError::Image { .. })));
        let white = GrayImage::new(200, 150, vec![u16::MAX; 200 * 150])?;
        let e = measure_nugget(&white, &p, &mut s);
        assert!(matches!(&e, Err(FeatureError::Image { problem, .. }) if problem.contains("saturated")));
        // A flat grey sheet with texture but no nugget.
        let sheet: Vec<u16> = (0..200 * 150).map(|i| 30000 + ((i * 7919) % 1000) as u16).collect();
        let e = measure_nugget(&GrayImage::new(200, 150, sheet)?, &p, &mut s);
        assert!(matches!(e, Err(FeatureError::NotFound { .. })), "{e:?}");
        assert!(measure_nugget(&GrayImage::zeros(20, 20)?, &p, &mut s).is_err());
        Ok(())
    }
}
