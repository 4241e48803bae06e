//! The cross-line laser frame of Zeng et al. (2016) §3 (Fig. 14): the two
//! longest lines by a Hough transform (spatter is short and gets few votes),
//! sub-pixel stripe points, triangulation with the two calibrated light
//! planes (Eq. 3–7), the workpiece plane as the eigenvector of the points'
//! covariance with the smallest eigenvalue (Eq. 10–15), and the groove
//! centre's 3-D point on that plane (Eq. 16).
//!
//! Hough input: every [`CrossLaserParams::scan_step`]-th row and column is
//! scanned for runs of bright pixels no longer than
//! [`CrossLaserParams::max_run_px`] and dark again on both sides (a ridge,
//! not the edge of a glare field); each run's centre votes (θ in 1°
//! bins, ρ in 2 px bins). The second line must differ from the first by at
//! least [`MIN_CROSS_ANGLE_DEG`]; each line is then refitted (total least
//! squares) to the votes within 3 px of it. Stripe points: at every
//! [`CrossLaserParams::point_step`]-th column (or row) along each line, the
//! intensity centroid above the window's minimum across a window of
//! ±[`CrossLaserParams::window_px`], skipping the crossing and windows whose
//! peak is below the threshold (the groove, gaps). Each line is matched to
//! the light plane whose stripe direction (the plane's trace on a fronto-
//! parallel surface) is closest. With `robust` (default), points farther
//! than [`OUTLIER_SIGMAS`] robust sigmas from the first plane are dropped and
//! the plane refitted, which removes spatter caught in a stripe window, and
//! cross-sections narrower than [`TRUNCATED_WIDTH`] of the line's median
//! (a stripe cut lengthwise by the groove) are dropped first.
//!
//! Speed: the defaults scan every 16th row and column (every 4th row of
//! the scanned columns is copied out, in blocks, and only the stretches
//! above the threshold re-read densely) and read the stripe windows at
//! every 4th position along the two lines; the Hough accumulator is filled
//! one angle at a time into a single ρ row that stays in L1, its peak found
//! while voting and un-voting, so no (θ, ρ) array is scattered over,
//! scanned or cleared.
//!
//! Contract: planes `normal · X = d_mm` in the camera frame with `d_mm > 0`
//! and a unit normal; the fit's `rms_mm` is the RMS point-to-plane distance.
//! Fewer than two lines, or a calibration without two planes, is an error
//! that says which is missing. Buffers are reused across frames.

use nalgebra::SymmetricEigen;

use crate::camera::{LaserPlane, RayTable, Vec3};
use crate::fit::plane::centroid_scatter;
pub use crate::fit::plane::{SurfacePlane, fit_plane};
use crate::image::GrayImage;
use crate::signal::hough::{HoughScratch, angle_diff, hough_two_lines, refine_line};
use crate::{FeatureError, Result};

/// A stripe is brighter than its scan line's median by this fraction of full scale.
pub const THRESHOLD: f64 = 0.3;
/// Voting threshold ceiling (full scale): a saturated stripe still votes on a bright line.
const RIDGE_CEILING: u16 = 62_000;
/// Rows and columns scanned for Hough votes: every 16th (a stripe across the
/// frame still crosses dozens of them; the frame is not read densely).
pub const SCAN_STEP: usize = 16;
/// Stripe points are taken at every this-many columns (or rows) along a line.
pub const POINT_STEP: usize = 4;
/// Rows copied out per block by the column scan.
const GATHER_ROWS: usize = 16;
/// The column scan copies every this-many rows (1, 2 or 4: the median
/// takes every 4th pixel of a column).
const COL_ROW_STEP: usize = 4;
/// Runs longer than this (px) lie along a stripe, not across it.
pub const MAX_RUN_PX: usize = 60;
/// A voting run must be below the threshold this far (px, or its own length) on both sides.
const RIDGE_GAP_PX: usize = 8;
/// Half-window (px) across a stripe for its centroid.
pub const WINDOW_PX: usize = 16;
/// The two stripes of a cross differ by at least this angle.
pub const MIN_CROSS_ANGLE_DEG: f64 = 30.0;
/// A line needs at least this many votes (scanned crossings) to be a stripe:
/// at [`SCAN_STEP`] a stripe across the frame has ≈ 40, spatter a few.
pub const MIN_VOTES: u32 = 12;
/// Robust refit: points beyond this many robust sigmas (1.4826·MAD) are dropped.
pub const OUTLIER_SIGMAS: f64 = 4.0;
/// Robust refit: never drop points closer than this to the plane (mm).
const OUTLIER_FLOOR_MM: f64 = 0.01;
/// Points nearer the other line than this (px, beyond the window) are the crossing.
const CROSSING_MARGIN_PX: f64 = 6.0;
/// Robust: a stripe cross-section narrower than this fraction of the line's
/// median core width is truncated (by the groove or a gap) and dropped.
pub const TRUNCATED_WIDTH: f64 = 0.75;
/// Each stripe's points must cover this length of the surface (mm): two
/// short stubs do not fix a plane.
pub const MIN_STRIPE_EXTENT_MM: f64 = 2.0;
/// The points of both stripes must spread this far (mm) across their main
/// direction, or they fix no plane.
pub const MIN_SPREAD_MM: f64 = 1.0;
/// Each line needs this many stripe points.
pub const MIN_POINTS_PER_LINE: usize = 20;

/// Parameters; `Default` gives the documented constants.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CrossLaserParams {
    /// Contrast of a stripe over its scan line's median, fraction of full scale, (0, 1);
    /// also the least peak of a stripe cross-section.
    pub threshold: f64,
    /// Scan step (px, ≥ 1).
    pub scan_step: usize,
    /// Longest run across a stripe (px, ≥ 1).
    pub max_run_px: usize,
    /// Centroid half-window (px, ≥ 1).
    pub window_px: usize,
    /// Stripe points every this-many px along a line (≥ 1).
    pub point_step: usize,
    /// Least votes of a stripe.
    pub min_votes: u32,
    /// Drop outliers and refit (weldsight's default); `false` is the paper's single fit.
    pub robust: bool,
}

impl Default for CrossLaserParams {
    fn default() -> Self {
        Self {
            threshold: THRESHOLD,
            scan_step: SCAN_STEP,
            max_run_px: MAX_RUN_PX,
            window_px: WINDOW_PX,
            point_step: POINT_STEP,
            min_votes: MIN_VOTES,
            robust: true,
        }
    }
}

impl CrossLaserParams {
    /// Checks every field; errors name it.
    pub fn validate(&self) -> Result<()> {
        if !(self.threshold > 0.0 && self.threshold < 1.0) {
            return Err(FeatureError::param("threshold", format!("expected (0, 1), got {}", self.threshold)));
        }
        for (name, v) in [
            ("scan_step", self.scan_step),
            ("max_run_px", self.max_run_px),
            ("window_px", self.window_px),
            ("point_step", self.point_step),
        ] {
            if v == 0 {
                return Err(FeatureError::param(name, "expected at least 1 px"));
            }
        }
        Ok(())
    }
}

/// One stripe: its Hough line `u cos θ + v sin θ = ρ` and its sub-pixel points.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct StripeLine {
    /// Line angle θ (radians, [0, π)).
    pub theta: f64,
    /// Line distance ρ (px).
    pub rho: f64,
    /// Hough votes.
    pub votes: u32,
    /// Index of the calibrated light plane it was matched to.
    pub plane: usize,
    /// Sub-pixel stripe points `(u, v)`.
    pub points: Vec<[f64; 2]>,
}

/// The result of one laser frame.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct CrossLaser {
    /// The two stripes (fewer when not found).
    pub lines: Vec<StripeLine>,
    /// Triangulated points of both stripes.
    pub points: Vec<Vec3>,
    /// The workpiece plane.
    pub plane: Option<SurfacePlane>,
}

impl StripeLine {
    /// The stripe's direction in the image (radians in [0, π), 0 along the
    /// rows): the normal angle θ turned a quarter.
    pub fn direction(&self) -> f64 {
        (self.theta + std::f64::consts::FRAC_PI_2).rem_euclid(std::f64::consts::PI)
    }
}

impl CrossLaser {
    /// Empties the result, its lines' point buffers kept in `s` for the
    /// next lines (no allocation per frame).
    fn clear_into(&mut self, s: &mut CrossLaserScratch) {
        s.spare_points.extend(self.lines.drain(..).map(|l| l.points));
        self.points.clear();
        self.plane = None;
    }
}

/// Buffers of [`measure_cross_laser`].
#[derive(Debug, Clone, Default)]
pub struct CrossLaserScratch {
    hough: HoughScratch,
    votes: Vec<[f32; 2]>,
    resid: Vec<f64>,
    keep: Vec<Vec3>,
    widths: Vec<f64>,
    sorted: Vec<f64>,
    line3: Vec<Vec3>,
    cols: Vec<usize>,
    bits: Vec<u64>,
    col_buf: Vec<u16>,
    window: Vec<u16>,
    /// Point buffers of the previous frame's lines, reused.
    spare_points: Vec<Vec<[f64; 2]>>,
}

impl CrossLaserScratch {
    /// Empty scratch.
    pub fn new() -> Self {
        Self::default()
    }
}

/// Drops the points of one stripe farther from their 3-D line (the light
/// plane's trace on the surface) than [`OUTLIER_SIGMAS`] robust sigmas.
fn trim_to_line(pts: &mut Vec<Vec3>, resid: &mut Vec<f64>, sorted: &mut Vec<f64>) {
    if pts.len() < 3 {
        return;
    }
    let (mean, scatter) = centroid_scatter(pts);
    let eig = SymmetricEigen::new(scatter);
    let k = eig.eigenvalues.imax();
    let dir: Vec3 = eig.eigenvectors.column(k).into_owned();
    resid.clear();
    resid.extend(pts.iter().map(|p| {
        let d = p - mean;
        (d - dir * d.dot(&dir)).norm()
    }));
    sorted.clear();
    sorted.extend_from_slice(resid);
    let mad = median_of(sorted);
    let limit = (OUTLIER_SIGMAS * crate::stats::MAD_TO_SIGMA * mad).max(LINE_FLOOR_MM);
    let mut keep = resid.iter().map(|&r| r <= limit);
    pts.retain(|_| keep.next().unwrap_or(false));
}

/// The upper median of `v` (reordered), 0 when empty; O(n).
fn median_of(v: &mut [f64]) -> f64 {
    crate::stats::upper_median(v).unwrap_or(0.0)
}

/// Robust line trim: never drop points closer than this to the stripe's line (mm).
const LINE_FLOOR_MM: f64 = 0.003;

/// The groove centre's 3-D point (Eq. 16): the ray of pixel `(u, v)` on the plane.
pub fn groove_point(plane: &SurfacePlane, rays: &RayTable, u: f64, v: f64) -> Option<Vec3> {
    let lp = LaserPlane {
        name: "surface".into(),
        normal: [plane.normal.x, plane.normal.y, plane.normal.z],
        d_mm: plane.d_mm,
    };
    rays.triangulate(&lp, u, v)
}

/// Image direction angle (mod π) of a light plane's stripe on a surface
/// facing the camera: the plane's trace on `z = const`, direction `n × ẑ`.
fn stripe_direction(p: &LaserPlane) -> f64 {
    let n = p.normal();
    n.x.atan2(-n.y).rem_euclid(std::f64::consts::PI)
}

/// The groove of the neighbouring USLS frame, whose edges cut the stripes:
/// centre column per image row and half-width (px).
#[derive(Debug, Clone, Copy)]
pub struct GrooveBand<'a> {
    /// Centre per row (`None`: unknown there).
    pub centres: &'a [Option<f64>],
    /// Half the groove width (px).
    pub half_width_px: f64,
}

impl GrooveBand<'_> {
    /// Whether a stripe point at `(u, v)` with a core half-width `reach` touches the groove.
    fn cuts(&self, u: f64, v: f64, reach: f64) -> bool {
        let row = v.round();
        row >= 0.0
            && self
                .centres
                .get(row as usize)
                .copied()
                .flatten()
                .is_some_and(|c| (u - c).abs() < self.half_width_px + reach)
    }
}

/// The two stripes of a cross-laser frame in the image, without a
/// calibration (module doc): the two longest Hough lines, refitted, and their
/// sub-pixel points at every [`CrossLaserParams::point_step`], the crossing
/// skipped; with `robust`, truncated cross-sections dropped. This is what
/// [`measure_cross_laser`] triangulates, and what a light-plane calibration
/// (`calib::laser`) fits its two planes to. `out.lines` gets the two lines
/// in the Hough's order (their `plane` 0 and 1, not yet matched to a
/// calibration); `out.points` and `out.plane` are cleared. Fewer than two
/// lines is an error.
pub fn find_cross_stripes(
    img: &GrayImage,
    p: &CrossLaserParams,
    s: &mut CrossLaserScratch,
    out: &mut CrossLaser,
) -> Result<()> {
    p.validate()?;
    out.clear_into(s);
    let (w, h) = (img.width(), img.height());
    let thr = (p.threshold * 65535.0) as u16;
    collect_votes(img, p, s);
    let lines = hough_two_lines(&s.votes, w, h, p.min_votes, MIN_CROSS_ANGLE_DEG, &mut s.hough);
    for (k, &(theta, rho, votes)) in lines.iter().flatten().enumerate() {
        let (theta, rho) = refine_line(&s.votes, (theta, rho));
        let mut points = s.spare_points.pop().unwrap_or_default();
        points.clear();
        out.lines.push(StripeLine { theta, rho, votes, plane: k, points });
    }
    if out.lines.len() < 2 {
        return Err(FeatureError::not_found(
            "cross-laser stripes",
            format!("found {} of the 2 stripes (a line needs {} Hough votes)", out.lines.len(), p.min_votes),
        ));
    }
    let other = [(out.lines[1].theta, out.lines[1].rho), (out.lines[0].theta, out.lines[0].rho)];
    for (k, line) in out.lines.iter_mut().enumerate() {
        let mut buf = std::mem::take(&mut line.points);
        stripe_points(
            img,
            (line.theta, line.rho),
            other[k],
            thr,
            p.window_px,
            p.point_step,
            &mut s.window,
            &mut buf,
            &mut s.widths,
        );
        if p.robust {
            // A stripe cut by the groove or a gap is narrower than the rest,
            // and its centroid is pulled to the side that is left.
            s.sorted.clear();
            s.sorted.extend_from_slice(&s.widths);
            let median = median_of(&mut s.sorted);
            let mut keep = s.widths.iter().map(|&wd| wd >= TRUNCATED_WIDTH * median);
            buf.retain(|_| keep.next().unwrap_or(false));
        }
        line.points = buf;
    }
    Ok(())
}

/// Measures a cross-laser frame into `out`: lines, points, plane. With
/// `groove` (the neighbouring USLS frame's groove), stripe points whose
/// window reaches the groove are left out: the groove cuts the stripe there
/// and the centroid moves to the side that is left.
pub fn measure_cross_laser(
    img: &GrayImage,
    planes: &[LaserPlane],
    rays: &RayTable,
    p: &CrossLaserParams,
    groove: Option<GrooveBand<'_>>,
    s: &mut CrossLaserScratch,
    out: &mut CrossLaser,
) -> Result<()> {
    p.validate()?;
    out.clear_into(s);
    if planes.len() < 2 {
        return Err(FeatureError::calib(
            "laser_planes",
            format!("the cross-line laser needs 2 light planes, the calibration has {}", planes.len()),
        ));
    }
    let (w, h) = (img.width(), img.height());
    if rays.width() != w || rays.height() != h {
        return Err(FeatureError::Image {
            width: w,
            height: h,
            problem: format!("the calibration's camera is {}x{}", rays.width(), rays.height()),
        });
    }
    find_cross_stripes(img, p, s, out)?;
    // Match lines to planes by direction.
    let (d0, d1) = (stripe_direction(&planes[0]), stripe_direction(&planes[1]));
    let (a, b) = (out.lines[0].direction(), out.lines[1].direction());
    if angle_diff(a, d0) + angle_diff(b, d1) <= angle_diff(a, d1) + angle_diff(b, d0) {
        out.lines[0].plane = 0;
        out.lines[1].plane = 1;
    } else {
        out.lines[0].plane = 1;
        out.lines[1].plane = 0;
    }
    for (k, line) in out.lines.iter_mut().enumerate() {
        if let Some(g) = groove {
            line.points.retain(|&[u, v]| !g.cuts(u, v, p.window_px as f64));
        }
        if line.points.len() < MIN_POINTS_PER_LINE {
            return Err(FeatureError::not_found(
                "cross-laser stripe points",
                format!(
                    "stripe {} has {} points clear of the crossing{}, expected at least {MIN_POINTS_PER_LINE}",
                    k + 1,
                    line.points.len(),
                    if groove.is_some() { " and the groove" } else { "" }
                ),
            ));
        }
        let plane = planes.get(line.plane).ok_or_else(|| FeatureError::calib("laser_planes", "missing plane"))?;
        s.line3.clear();
        for &[u, v] in &line.points {
            if let Some(x) = rays.triangulate(plane, u, v) {
                s.line3.push(x);
            }
        }
        if p.robust {
            for _ in 0..2 {
                trim_to_line(&mut s.line3, &mut s.resid, &mut s.sorted);
            }
        }
        if s.line3.len() < MIN_POINTS_PER_LINE {
            return Err(FeatureError::not_found(
                "cross-laser stripe points",
                format!(
                    "stripe {} keeps {} triangulated points, expected at least {MIN_POINTS_PER_LINE}",
                    k + 1,
                    s.line3.len()
                ),
            ));
        }
        let (a, b) = (s.line3.first().copied(), s.line3.last().copied());
        let extent = a.zip(b).map_or(0.0, |(a, b)| (a - b).norm());
        if extent < MIN_STRIPE_EXTENT_MM {
            return Err(FeatureError::not_found(
                "cross-laser stripe points",
                format!(
                    "stripe {} covers {extent:.2} mm of the surface, expected at least {MIN_STRIPE_EXTENT_MM} mm",
                    k + 1
                ),
            ));
        }
        out.points.extend_from_slice(&s.line3);
    }
    let mut plane = fit_plane(&out.points)
        .ok_or_else(|| FeatureError::not_found("workpiece plane", "the stripe points are collinear"))?;
    if p.robust {
        s.resid.clear();
        s.resid.extend(out.points.iter().map(|x| (plane.normal.dot(x) - plane.d_mm).abs()));
        s.sorted.clear();
        s.sorted.extend_from_slice(&s.resid);
        let mad = median_of(&mut s.sorted);
        let limit = (OUTLIER_SIGMAS * crate::stats::MAD_TO_SIGMA * mad).max(OUTLIER_FLOOR_MM);
        s.keep.clear();
        s.keep.extend(out.points.iter().zip(&s.resid).filter(|(_, r)| **r <= limit).map(|(x, _)| *x));
        if s.keep.len() < out.points.len()
            && let Some(refit) = fit_plane(&s.keep)
        {
            plane = refit;
        }
    }
    if plane.spread_mm < MIN_SPREAD_MM {
        return Err(FeatureError::not_found(
            "workpiece plane",
            format!(
                "the stripe points spread {:.2} mm across their line, expected at least {MIN_SPREAD_MM} mm (one stripe is mostly hidden)",
                plane.spread_mm
            ),
        ));
    }
    out.plane = Some(plane);
    Ok(())
}

/// Median (high byte) of every 4th value of a scan line, at full scale.
fn line_median(line: &[u16], hist: &mut [u32; 256]) -> u32 {
    line_median_step(line, 4, hist)
}

/// Median (high byte) of every `step`-th value of `line`, at full scale.
fn line_median_step(line: &[u16], step: usize, hist: &mut [u32; 256]) -> u32 {
    hist.iter_mut().for_each(|h| *h = 0);
    let mut n = 0u32;
    for &x in line.iter().step_by(step.max(1)) {
        if let Some(h) = hist.get_mut(usize::from(x >> 8)) {
            *h += 1;
        }
        n += 1;
    }
    let mut acc = 0u32;
    for (b, &h) in hist.iter().enumerate() {
        acc += h;
        if 2 * acc > n {
            return (b as u32) << 8;
        }
    }
    0
}

/// Centres of the runs of `line` at or above `thr`, no longer than
/// `max_run`, and below `thr` again [`RIDGE_GAP_PX`] (or the run's length)
/// beyond both ends: a stripe is a ridge; the edge of a glare field or a
/// bright region is a step and does not vote.
/// `bits` is scratch: the line thresholded into one bit per pixel, whose
/// runs are then found a word at a time.
fn ridge_runs(line: &[u16], thr: u32, max_run: usize, bits: &mut Vec<u64>, mut place: impl FnMut(f64)) {
    let len = line.len();
    bits.clear();
    // Most of a line is below the threshold: a chunk is tested first with
    // one OR of saturating differences (vectorises), and only chunks with a
    // pixel at or above it are packed bit by bit.
    let below = u16::try_from(thr.saturating_sub(1)).unwrap_or(u16::MAX);
    bits.extend(line.chunks(64).map(|c| {
        if thr > 0 && c.iter().fold(0u16, |a, &x| a | x.saturating_sub(below)) == 0 {
            return 0;
        }
        let mut m = 0u64;
        for (k, &x) in c.iter().enumerate() {
            m |= u64::from(u32::from(x) >= thr) << k;
        }
        m
    }));
    let dark = |j: Option<usize>| j.is_some_and(|j| line.get(j).is_some_and(|&x| u32::from(x) < thr));
    let mut i = 0;
    while i < len {
        // The next pixel at or above the threshold, then the next below it.
        let Some(s0) = next_bit(bits, i, true, len) else { break };
        let end = next_bit(bits, s0, false, len).unwrap_or(len);
        let gap = (end - s0).max(RIDGE_GAP_PX);
        if end - s0 <= max_run && dark(s0.checked_sub(gap)) && dark(Some(end - 1 + gap)) {
            place((s0 + end - 1) as f64 / 2.0);
        }
        i = end + 1;
    }
}

/// The first index `>= from` and `< len` whose bit is `set` (1) or clear (0).
fn next_bit(bits: &[u64], from: usize, set: bool, len: usize) -> Option<usize> {
    let mut wi = from / 64;
    let word = |w: u64| if set { w } else { !w };
    let mut m = word(*bits.get(wi)?) & (u64::MAX << (from % 64));
    loop {
        if m != 0 {
            let i = wi * 64 + m.trailing_zeros() as usize;
            return (i < len).then_some(i);
        }
        wi += 1;
        m = word(*bits.get(wi)?);
    }
}

/// Centres of short bright runs along every `scan_step`-th row and column:
/// brighter than the scan line's median by `threshold` (full scale), no
/// longer than `max_run_px`, and dark again on both sides.
fn collect_votes(img: &GrayImage, p: &CrossLaserParams, s: &mut CrossLaserScratch) {
    let out = &mut s.votes;
    out.clear();
    let (w, h) = (img.width(), img.height());
    let contrast = (p.threshold * 65535.0) as u32;
    let mut hist = [0u32; 256];
    for v in (0..h).step_by(p.scan_step) {
        let Some(row) = img.row(v) else { continue };
        let thr = (line_median(row, &mut hist) + contrast).min(u32::from(RIDGE_CEILING));
        ridge_runs(row, thr, p.max_run_px, &mut s.bits, |u| out.push([u as f32, v as f32]));
    }
    // Columns: scanned row by row for all of them at once (a column walk
    // would touch a new cache line per pixel), then each run checked.
    s.cols.clear();
    s.cols.extend((0..w).step_by(p.scan_step));
    s_cols(img, p, contrast, s);
}

/// The column half of [`collect_votes`], into `s.votes`: every
/// [`COL_ROW_STEP`]-th row of the scanned columns is copied out into
/// contiguous lines (the rows in between are not read, which quarters the
/// frame's cache lines touched), each line's median is taken from every 4th
/// pixel of the column (all of them copied), and each stretch of copied
/// pixels at or above the threshold is re-read at full resolution down the
/// column, where its runs are found and checked exactly as a row's. A run
/// that misses every copied row (up to 3 px, far narrower than a stripe
/// crossing a column) is the only one not seen.
fn s_cols(img: &GrayImage, p: &CrossLaserParams, contrast: u32, s: &mut CrossLaserScratch) {
    let (w, h) = (img.width(), img.height());
    let n = s.cols.len();
    let hs = h.div_ceil(COL_ROW_STEP);
    let buf = &mut s.col_buf;
    // Every element is written below; only a new size clears.
    if buf.len() != n * hs {
        buf.clear();
        buf.resize(n * hs, 0);
    }
    // In blocks of copied rows, down each column within the block: the
    // writes are contiguous, and the cache lines of a block's rows (two
    // scanned columns share one) stay in L1 across the columns.
    let data = img.data();
    let at = |u: usize, v: usize| data.get(v * w + u).copied().unwrap_or(0);
    for k0 in (0..hs).step_by(GATHER_ROWS) {
        let k1 = (k0 + GATHER_ROWS).min(hs);
        let rows = data.get(k0 * COL_ROW_STEP * w..(k1 * COL_ROW_STEP).min(h) * w).unwrap_or(&[]);
        for (j, &u) in s.cols.iter().enumerate() {
            let Some(col) = buf.get_mut(j * hs + k0..j * hs + k1) else { continue };
            for (d, row) in col.iter_mut().zip(rows.chunks(w.max(1)).step_by(COL_ROW_STEP)) {
                *d = row.get(u).copied().unwrap_or(0);
            }
        }
    }
    let mut hist = [0u32; 256];
    let below = |x: u16, thr: u32| u32::from(x) < thr;
    for (col, &u) in buf.chunks_exact(hs.max(1)).zip(s.cols.iter()) {
        let thr = (line_median_step(col, 4 / COL_ROW_STEP, &mut hist) + contrast).min(u32::from(RIDGE_CEILING));
        let dark = |v: Option<usize>| v.is_some_and(|v| v < h && below(at(u, v), thr));
        // Chunks of 64 copied pixels below the threshold are skipped with
        // one OR of saturating differences (vectorises); `done` is where
        // the last stretch ended.
        let floor = u16::try_from(thr.saturating_sub(1)).unwrap_or(u16::MAX);
        let mut done = 0;
        for (c0, c) in (0..).step_by(64).zip(col.chunks(64)) {
            if thr > 0 && c.iter().fold(0u16, |a, &x| a | x.saturating_sub(floor)) == 0 {
                continue;
            }
            for k in done.max(c0)..c0 + c.len() {
                if k < done || col.get(k).is_none_or(|&x| below(x, thr)) {
                    continue;
                }
                // A stretch of copied pixels at or above it: k..ke.
                let mut ke = k + 1;
                while col.get(ke).is_some_and(|&x| !below(x, thr)) {
                    ke += 1;
                }
                done = ke;
                // Its runs at full resolution lie within the rows between the
                // copied ones below the threshold on either side.
                let lo = (k * COL_ROW_STEP).saturating_sub(COL_ROW_STEP - 1);
                let hi = (ke * COL_ROW_STEP).min(h);
                let mut v = lo;
                while v < hi {
                    if below(at(u, v), thr) {
                        v += 1;
                        continue;
                    }
                    let s0 = v;
                    while v < h && !below(at(u, v), thr) {
                        v += 1;
                    }
                    let gap = (v - s0).max(RIDGE_GAP_PX);
                    // Only runs through a copied row count, wherever the
                    // re-read happens to find them.
                    let copied = (v - 1) / COL_ROW_STEP * COL_ROW_STEP >= s0;
                    if copied && v - s0 <= p.max_run_px && dark(s0.checked_sub(gap)) && dark(Some(v - 1 + gap)) {
                        s.votes.push([u as f32, (s0 + v - 1) as f32 / 2.0]);
                    }
                }
            }
        }
    }
}

/// Sub-pixel points along one line, every `step`-th column (or row) along
/// it: centroids across it, skipping the crossing. `win_buf` is scratch.
#[allow(clippy::too_many_arguments)]
fn stripe_points(
    img: &GrayImage,
    line: (f64, f64),
    other: (f64, f64),
    thr: u16,
    win: usize,
    step: usize,
    win_buf: &mut Vec<u16>,
    buf: &mut Vec<[f64; 2]>,
    widths: &mut Vec<f64>,
) {
    buf.clear();
    widths.clear();
    let (w, h) = (img.width(), img.height());
    let (c, s) = (line.0.cos(), line.0.sin());
    let rho = line.1;
    let (oc, os) = (other.0.cos(), other.0.sin());
    let data = img.data();
    let horizontal = s.abs() >= c.abs();
    let n = if horizontal { w } else { h };
    let m = if horizontal { h } else { w };
    for i in (0..n).step_by(step.max(1)) {
        let x = i as f64;
        // Position across the stripe at this column (horizontal) or row.
        let y0 = if horizontal { (rho - x * c) / s } else { (rho - x * s) / c };
        let (u_at, v_at) = if horizontal { (x, y0) } else { (y0, x) };
        if (u_at * oc + v_at * os - other.1).abs() < win as f64 + CROSSING_MARGIN_PX {
            continue;
        }
        // Centroid of the core (above half the window's range), re-centred
        // once so that a Hough line a few pixels off does not truncate the
        // stripe on one side.
        let mut centre = y0;
        let mut found = None;
        let mut last_window = None;
        for _ in 0..2 {
            // `+ 0.5` and truncation: `round` is a library call on baseline
            // x86-64; the two differ only below 0, where the window leaves
            // the image either way.
            let mid = (centre + 0.5) as isize;
            if last_window == Some(mid) {
                // The same window again gives the same centroid.
                break;
            }
            last_window = Some(mid);
            let lo = mid - win as isize;
            let hi = mid + win as isize;
            if lo < 0 || hi >= m as isize {
                found = None;
                break;
            }
            let (lo, hi) = (lo as usize, hi as usize);
            win_buf.clear();
            if horizontal {
                win_buf.extend((lo..=hi).map(|j| data.get(j * w + i).copied().unwrap_or(0)));
            } else {
                win_buf.extend_from_slice(data.get(i * w + lo..=i * w + hi).unwrap_or(&[]));
            }
            let (mut mn, mut mx) = (u16::MAX, 0u16);
            for &q in win_buf.iter() {
                mn = mn.min(q);
                mx = mx.max(q);
            }
            if win_buf.len() != hi + 1 - lo || mx < thr {
                found = None;
                break;
            }
            // Weights doubled, 2q − (min + max) above half the range, and
            // positions from the window's start: exact integer sums (a
            // window of up to 2^13 px fits i64).
            let half2 = i64::from(mn) + i64::from(mx);
            let (mut sw, mut swy, mut above) = (0i64, 0i64, 0usize);
            for (j, &q) in (0i64..).zip(win_buf.iter()) {
                let wgt = (2 * i64::from(q) - half2).max(0);
                sw += wgt;
                swy += wgt * j;
                above += usize::from(wgt > 0);
            }
            if sw <= 0 {
                found = None;
                break;
            }
            centre = lo as f64 + swy as f64 / sw as f64;
            found = Some((centre, above as f64));
        }
        if let Some((y, width)) = found {
            buf.push(if horizontal { [x, y] } else { [y, x] });
            widths.push(width);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::Camera;
    use proptest::prelude::Just;

    type TestResult = std::result::Result<(), Box<dyn std::error::Error>>;

    /// The plain state machine [`ridge_runs`] replaces.
    fn ridge_runs_reference(line: &[u16], thr: u32, max_run: usize) -> Vec<f64> {
        let len = line.len();
        let at = |i: usize| u32::from(line.get(i).copied().unwrap_or(0));
        let mut out = Vec::new();
        let mut start: Option<usize> = None;
        for i in 0..=len {
            let on = i < len && at(i) >= thr;
            match (on, start) {
                (true, None) => start = Some(i),
                (false, Some(s0)) => {
                    let gap = (i - s0).max(RIDGE_GAP_PX);
                    let dark = |j: Option<usize>| j.is_some_and(|j| j < len && at(j) < thr);
                    if i - s0 <= max_run && dark(s0.checked_sub(gap)) && dark(Some(i - 1 + gap)) {
                        out.push((s0 + i - 1) as f64 / 2.0);
                    }
                    start = None;
                }
                _ => {}
            }
        }
        out
    }

    fn s_cols_reference(img: &GrayImage, p: &CrossLaserParams, contrast: u32, s: &mut CrossLaserScratch) {
        let (w, h) = (img.width(), img.height());
        let data = img.data();
        let cols = &s.cols;
        let out = &mut s.votes;
        let n = cols.len();
        // Per-column medians from every 4th row.
        let hist = &mut Vec::new();
        hist.resize(n * 256, 0u32);
        let mut count = 0u32;
        for v in (0..h).step_by(4) {
            let Some(row) = img.row(v) else { continue };
            for (j, &u) in cols.iter().enumerate() {
                let b = usize::from(row.get(u).copied().unwrap_or(0) >> 8);
                if let Some(c) = hist.get_mut(j * 256 + b) {
                    *c += 1;
                }
            }
            count += 1;
        }
        let thr = &mut Vec::new();
        thr.extend((0..n).map(|j| {
            let mut acc = 0u32;
            let mut m = 0u32;
            for (b, &c) in hist.get(j * 256..(j + 1) * 256).unwrap_or(&[]).iter().enumerate() {
                acc += c;
                if 2 * acc > count {
                    m = (b as u32) << 8;
                    break;
                }
            }
            (m + contrast).min(u32::from(RIDGE_CEILING))
        }));
        let start = &mut vec![None; n];
        let at = |u: usize, v: usize| u32::from(data.get(v * w + u).copied().unwrap_or(0));
        for v in 0..=h {
            let row = img.row(v);
            for (j, &u) in cols.iter().enumerate() {
                let t = thr.get(j).copied().unwrap_or(u32::MAX);
                let on = row.and_then(|r| r.get(u)).is_some_and(|&x| u32::from(x) >= t);
                let Some(st) = start.get_mut(j) else { continue };
                match (on, *st) {
                    (true, None) => *st = Some(v),
                    (false, Some(s0)) => {
                        let gap = (v - s0).max(RIDGE_GAP_PX);
                        let dark = |k: Option<usize>| k.is_some_and(|k| k < h && at(u, k) < t);
                        // The sampled scan does not see a run that misses every row it copies.
                        let unseen = (v - 1) / COL_ROW_STEP * COL_ROW_STEP < s0;
                        if !unseen && v - s0 <= p.max_run_px && dark(s0.checked_sub(gap)) && dark(Some(v - 1 + gap)) {
                            out.push([u as f32, (s0 + v - 1) as f32 / 2.0]);
                        }
                        *st = None;
                    }
                    _ => {}
                }
            }
        }
    }

    proptest::proptest! {
        #[test]
        fn column_votes_match_reference(
            w in 1usize..90, h in 1usize..90, seed in 0u64..10_000, step in 1usize..6,
        ) {
            // Sparse bright pixels and short bright bars on a dark field.
            let px: Vec<u16> = (0..w * h)
                .map(|i| {
                    let r = (i as u64).wrapping_mul(6364136223846793005).wrapping_add(seed.wrapping_mul(1442695040888963407)) >> 33;
                    if r % 7 == 0 { 50_000 } else { (r % 9000) as u16 }
                })
                .collect();
            let img = GrayImage::new(w, h, px).map_err(|e| proptest::test_runner::TestCaseError::fail(e.to_string()))?;
            let p = CrossLaserParams { scan_step: step, max_run_px: 5, ..CrossLaserParams::default() };
            let contrast = (p.threshold * 65535.0) as u32;
            let mut a = CrossLaserScratch::new();
            a.cols.extend((0..w).step_by(step));
            let mut b = a.clone();
            s_cols(&img, &p, contrast, &mut a);
            s_cols_reference(&img, &p, contrast, &mut b);
            // The reference emits votes in the order their runs end.
            let key = |x: &[f32; 2]| (x[0].to_bits(), x[1].to_bits());
            a.votes.sort_by_key(key);
            b.votes.sort_by_key(key);
            proptest::prop_assert_eq!(a.votes, b.votes);
        }
    }

    proptest::proptest! {
        #[test]
        fn ridge_runs_match_reference(
            line in proptest::collection::vec(proptest::prop_oneof![Just(0u16), Just(40_000u16), 0u16..=65535], 0..300),
            thr in 1u32..65535,
            max_run in 1usize..40,
        ) {
            let mut got = Vec::new();
            ridge_runs(&line, thr, max_run, &mut Vec::new(), |c| got.push(c));
            proptest::prop_assert_eq!(got, ridge_runs_reference(&line, thr, max_run));
        }
    }

    /// A synthetic cross: the camera looks at the plane z = 35 mm; each light
    /// plane's stripe is rendered at the pixels whose 3-D point lies on it.
    #[test]
    fn a_rendered_cross_gives_the_plane_and_one_stripe_is_an_error() -> TestResult {
        let cam = Camera { width: 400, height: 300, fx: 700.0, fy: 700.0, cx: 199.5, cy: 149.5, distortion: vec![] };
        let rays = RayTable::new(&cam)?;
        let surface = Vec3::new(0.05, -0.08, 1.0).normalize();
        let sd = 35.0;
        let mk = |n: Vec3, name: &str| {
            let n = n.normalize();
            let src = Vec3::new(-10.0, -10.0, 0.0);
            LaserPlane { name: name.into(), normal: [n.x, n.y, n.z], d_mm: n.dot(&src) }
        };
        let through = Vec3::new(0.0, 0.0, 35.0);
        let src = Vec3::new(-10.0, -10.0, 0.0);
        let planes = vec![mk(Vec3::x().cross(&(through - src)), "a"), mk(Vec3::y().cross(&(through - src)), "b")];
        let render = |which: &[usize]| -> Result<GrayImage> {
            let mut px = Vec::with_capacity(400 * 300);
            for v in 0..300 {
                for u in 0..400 {
                    let ray = rays.ray(u as f64, v as f64).unwrap_or_else(Vec3::z);
                    let x = ray * (sd / surface.dot(&ray));
                    let mut val = 0.03;
                    for &k in which {
                        let d = planes[k].distance(&x) / 0.05;
                        val += (-0.5 * d * d).exp();
                    }
                    px.push((val.min(1.0) * 65535.0) as u16);
                }
            }
            GrayImage::new(400, 300, px)
        };
        let img = render(&[0, 1])?;
        let mut out = CrossLaser::default();
        measure_cross_laser(
            &img,
            &planes,
            &rays,
            &CrossLaserParams::default(),
            None,
            &mut CrossLaserScratch::new(),
            &mut out,
        )?;
        let p = out.plane.ok_or("no plane")?;
        assert!(p.angle_deg(&surface) < 0.05, "normal off by {}°", p.angle_deg(&surface));
        assert!((p.d_mm - sd).abs() < 0.01, "d {}", p.d_mm);
        let mut error_of = |img: &GrayImage, planes: &[LaserPlane]| {
            let p = CrossLaserParams::default();
            measure_cross_laser(img, planes, &rays, &p, None, &mut CrossLaserScratch::new(), &mut out)
                .err()
                .map(|e| e.to_string())
                .unwrap_or_default()
        };
        let e = error_of(&render(&[0])?, &planes);
        assert!(e.contains("found 1 of the 2 stripes"), "{e}");
        let e = error_of(&img, &planes[..1]);
        assert!(e.contains("needs 2 light planes"), "{e}");
        Ok(())
    }
}
