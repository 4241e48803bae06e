//! Light-plane calibration from target captures (FORMATS.md §5), as the
//! narrow-butt paper calibrates its two light planes: with the camera
//! calibrated, each placement of the target gives its pose (PnP on the
//! `ambient` frame, [`super::refine::board_pose`]) and, in the `laser` frame
//! of the same placement, the stripe on the target; the stripe's sub-pixel
//! centre ([`crate::stripe::centre`]) inside the board is back-projected onto
//! the target's plane, and the points of every placement, which lie on the
//! light plane, are fitted by a robust total-least-squares plane.
//!
//! Robustness: the fit is repeated with points beyond [`LaserCalibParams::
//! outlier_k`] robust sigmas (1.4826·MAD of the residuals) left out, so a
//! speckle outlier or a reflection on a black square does not tilt the plane.
//!
//! A cross laser ([`cross_stripe_points_on_target`], [`fit_cross_planes`]):
//! each laser frame shows two stripes, found as the narrow-butt chain finds
//! them (two Hough lines, sub-pixel points along each,
//! [`crate::narrow_butt::cross_laser::find_cross_stripes`]); each line's
//! points on the board belong to one plane, but which plane is not written
//! on them. They are grouped by 3-D, since a tilted board turns the stripes
//! in the image: lines on one plane are coplanar, lines on the two planes are
//! skew, so each placement is turned the way its lines are coplanar with a
//! reference placement's, and the image direction only names the groups
//! (the one whose lines mostly lie nearer the image's rows is `line-u`).
//! Then both planes are fitted, each placement's pair of lines is given the
//! way round whose points lie closer to the planes (median distance), and
//! the planes are refitted until no placement changes.
//!
//! Uncertainty: from the residual sigma σ of the kept points and their
//! spread, the standard deviation of the normal's direction (two in-plane
//! components, σ²/(N·λᵢ) each, λᵢ the points' variance along the plane's
//! axes) and of `d` at the camera (σ²/N plus the lever arm of the
//! centroid), as a first-order propagation: [`PlaneFit::normal_std_deg`],
//! [`PlaneFit::d_std_mm`]. The expected triangulation error over the image
//! follows from it in [`expected_triangulation_error`]. Points of one
//! placement share its pose error, so the figure a user should trust is the
//! jackknife over placements, [`jackknife_error_over_image`].
//!
//! Contract: millimetres in the camera frame, `normal · X = d_mm` with
//! `d_mm > 0` (the plane in front of the camera, its normal pointing away
//! from the camera centre). Nothing here reads files.

use nalgebra::Vector3;

use super::{Checkerboard, Pose};
use crate::camera::{Camera, LaserPlane, Vec3};
use crate::fit::plane::principal_axes;
use crate::image::GrayImage;
use crate::narrow_butt::cross_laser::{CrossLaser, CrossLaserParams, CrossLaserScratch, find_cross_stripes};
use crate::stats::{MAD_TO_SIGMA, median};
use crate::stripe::centre::{RidgeParams, Stripe, StripeScratch, extract_stripe};
use crate::{FeatureError, Result};

/// Default margin around the inner corners that still counts as the board
/// (in squares): the printed squares reach one square beyond the inner
/// corners; half of it keeps clear of the board's edge.
pub const DEFAULT_BOARD_MARGIN_SQUARES: f64 = 0.5;
/// Default outlier threshold in robust sigmas of the plane residuals.
pub const DEFAULT_OUTLIER_K: f64 = 3.5;
/// Default rounds of rejection and refit.
pub const DEFAULT_OUTLIER_ROUNDS: usize = 5;
/// Default least stripe points on the board for a placement to count.
pub const DEFAULT_MIN_POINTS_PER_POSE: usize = 20;
/// A cross laser's frames are scanned for Hough votes every this many rows
/// and columns (the narrow-butt default is 16 on a 1600×1200 frame; a
/// stripe across half a VGA board crosses few of those).
pub const CROSS_SCAN_STEP: usize = 4;
/// Half-window (px) across a cross laser's stripe for its centroid (the
/// narrow-butt default is 16 for its wider stripes; here a wide window takes
/// in the board's light and dark squares beside the stripe).
pub const CROSS_WINDOW_PX: usize = 6;
/// Rounds of regrouping a cross laser's lines by their planes, at most.
pub const CROSS_REGROUP_ROUNDS: usize = 10;
/// The names of a cross laser's planes: the stripe nearer the image's rows
/// first, as the narrow-butt sensor's calibration names them.
pub const CROSS_PLANE_NAMES: [&str; 2] = ["line-u", "line-v"];
/// Smallest ratio of the points' second to first in-plane spread (√λ) for a
/// plane: below it the points of all placements lie nearly on one line
/// (every placement at the same depth and tilt) and the plane's tilt about
/// that line is not determined.
pub const MIN_SPREAD_RATIO: f64 = 0.02;

/// Parameters of [`stripe_points_on_target`] and [`fit_laser_plane`].
#[derive(Debug, Clone, PartialEq)]
pub struct LaserCalibParams {
    /// The stripe extractor's parameters.
    pub ridge: RidgeParams,
    /// Margin around the inner corners that still counts as the board (squares).
    pub board_margin_squares: f64,
    /// Outlier threshold (robust sigmas).
    pub outlier_k: f64,
    /// Rounds of rejection and refit.
    pub outlier_rounds: usize,
    /// Least stripe points on the board for a placement to count.
    pub min_points_per_pose: usize,
    /// A cross laser's line finder (every row or column along a line: `point_step` 1).
    pub cross: CrossLaserParams,
}

impl Default for LaserCalibParams {
    fn default() -> Self {
        Self {
            ridge: RidgeParams::default(),
            board_margin_squares: DEFAULT_BOARD_MARGIN_SQUARES,
            outlier_k: DEFAULT_OUTLIER_K,
            outlier_rounds: DEFAULT_OUTLIER_ROUNDS,
            min_points_per_pose: DEFAULT_MIN_POINTS_PER_POSE,
            cross: CrossLaserParams {
                scan_step: CROSS_SCAN_STEP,
                point_step: 1,
                window_px: CROSS_WINDOW_PX,
                ..CrossLaserParams::default()
            },
        }
    }
}

impl LaserCalibParams {
    /// Checks the ranges.
    pub fn validate(&self) -> Result<()> {
        self.ridge.validate()?;
        if !(self.board_margin_squares >= 0.0 && self.board_margin_squares <= 1.0) {
            return Err(FeatureError::param(
                "board_margin_squares",
                format!("expected 0 to 1 square, got {}", self.board_margin_squares),
            ));
        }
        if !(self.outlier_k > 1.0) {
            return Err(FeatureError::param("outlier_k", format!("expected k > 1 (sigmas), got {}", self.outlier_k)));
        }
        if self.min_points_per_pose < 3 {
            return Err(FeatureError::param("min_points_per_pose", "expected at least 3 points"));
        }
        self.cross.validate()
    }
}

/// Scratch of [`stripe_points_on_target`] and [`cross_stripe_points_on_target`], reused across frames.
#[derive(Debug, Clone, Default)]
pub struct LaserScratch {
    stripe: Stripe,
    scratch: StripeScratch,
    cross: CrossLaserScratch,
    lines: CrossLaser,
    masked: Option<GrayImage>,
    outline: Vec<[f64; 2]>,
    crossings: Vec<f64>,
}

/// One stripe point: its pixel and its 3-D point on the target (camera frame).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StripePoint {
    /// Pixel `(u, v)` of the stripe's sub-pixel centre.
    pub pixel: [f64; 2],
    /// The pixel's ray met with the target's plane (mm, camera frame).
    pub point: Vec3,
}

/// The stripe's points on the board in one `laser` frame, the board at
/// `camera_from_target` (from the `ambient` frame of the same placement).
/// Columns whose stripe centre back-projects outside the board (plus the
/// margin) are left out: off the board the stripe lies on something else.
pub fn stripe_points_on_target(
    img: &GrayImage,
    camera: &Camera,
    board: &Checkerboard,
    camera_from_target: &Pose,
    params: &LaserCalibParams,
    scratch: &mut LaserScratch,
    out: &mut Vec<StripePoint>,
) -> Result<()> {
    params.validate()?;
    board.validate()?;
    out.clear();
    let on = OnBoard::new(board, camera_from_target, params);
    extract_stripe(img, &params.ridge, &mut scratch.scratch, &mut scratch.stripe)?;
    for (u, v) in scratch.stripe.centres.iter().enumerate() {
        let Some(v) = *v else { continue };
        if let Some(point) = on.point(camera, u as f64, v) {
            out.push(StripePoint { pixel: [u as f64, v], point });
        }
    }
    Ok(())
}

/// The board's plane and extent (plus the margin) at one placement.
struct OnBoard {
    normal: Vector3<f64>,
    d: f64,
    target_from_camera: Pose,
    margin: f64,
    max: [f64; 2],
}

impl OnBoard {
    fn new(board: &Checkerboard, camera_from_target: &Pose, params: &LaserCalibParams) -> Self {
        let r = camera_from_target.rotation.matrix();
        let normal: Vector3<f64> = r.column(2).into_owned();
        let margin = params.board_margin_squares * board.square_mm;
        let [nx, ny] = board.inner_corners;
        Self {
            normal,
            d: normal.dot(&camera_from_target.translation),
            target_from_camera: camera_from_target.inverse(),
            margin,
            max: [
                (nx.saturating_sub(1)) as f64 * board.square_mm + margin,
                (ny.saturating_sub(1)) as f64 * board.square_mm + margin,
            ],
        }
    }

    /// Pixel `(u, v)`'s ray met with the board's plane, when it meets it on the board.
    fn point(&self, camera: &Camera, u: f64, v: f64) -> Option<Vec3> {
        let ray = camera.ray(u, v)?;
        let denom = self.normal.dot(&ray);
        if denom.abs() < 1e-9 {
            return None;
        }
        let t = self.d / denom;
        if !(t > 0.0 && t.is_finite()) {
            return None;
        }
        let point = ray * t;
        let b = self.target_from_camera.apply(&point);
        let m = self.margin;
        (b.x >= -m && b.x <= self.max[0] && b.y >= -m && b.y <= self.max[1]).then_some(point)
    }
}

/// A cross laser's two stripes on the board in one `laser` frame (see
/// [`stripe_points_on_target`]): `out[k]` gets line `k`'s points, and the
/// lines' image directions are returned (radians in [0, π): 0 along the
/// image's rows). Which plane each line belongs to is for
/// [`fit_cross_planes`] to find. Errors: fewer than two stripes found.
pub fn cross_stripe_points_on_target(
    img: &GrayImage,
    camera: &Camera,
    board: &Checkerboard,
    camera_from_target: &Pose,
    params: &LaserCalibParams,
    scratch: &mut LaserScratch,
    out: &mut [Vec<StripePoint>; 2],
) -> Result<[f64; 2]> {
    params.validate()?;
    board.validate()?;
    for o in out.iter_mut() {
        o.clear();
    }
    let on = OnBoard::new(board, camera_from_target, params);
    // Only the board votes: off it the stripes lie on the table behind, in
    // segments that may be longer than the board's.
    let masked = mask_to_board(img, camera, camera_from_target, &on, scratch)?;
    let votes_on = if masked { scratch.masked.as_ref().unwrap_or(img) } else { img };
    find_cross_stripes(votes_on, &params.cross, &mut scratch.cross, &mut scratch.lines)?;
    let mut dirs = [0.0; 2];
    for ((line, o), dir) in scratch.lines.lines.iter().zip(out.iter_mut()).zip(dirs.iter_mut()) {
        *dir = line.direction();
        o.extend(
            line.points
                .iter()
                .filter_map(|&[u, v]| on.point(camera, u, v).map(|point| StripePoint { pixel: [u, v], point })),
        );
    }
    Ok(dirs)
}

/// Points sampled along each side of the board's outline for [`mask_to_board`].
const OUTLINE_SAMPLES: usize = 64;

/// `img` with every pixel outside the board (plus the margin) set to 0, in
/// `scratch`: the outline is projected (sampled along its sides, so that the
/// distortion bends it as it bends the board) and filled row by row (even-odd
/// rule at the pixel centres). `false` when part of the outline does not
/// project (behind the camera): then nothing is masked.
fn mask_to_board(
    img: &GrayImage,
    camera: &Camera,
    camera_from_target: &Pose,
    on: &OnBoard,
    scratch: &mut LaserScratch,
) -> Result<bool> {
    let (w, h) = (img.width(), img.height());
    let m = on.margin;
    let corners = [[-m, -m], [on.max[0], -m], [on.max[0], on.max[1]], [-m, on.max[1]]];
    scratch.outline.clear();
    for (k, a) in corners.iter().enumerate() {
        let b = corners.get((k + 1) % corners.len()).copied().unwrap_or(*a);
        for i in 0..OUTLINE_SAMPLES {
            let t = i as f64 / OUTLINE_SAMPLES as f64;
            let p = Vector3::new(a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1]), 0.0);
            let Some((u, v)) = camera.project(&camera_from_target.apply(&p)) else { return Ok(false) };
            scratch.outline.push([u, v]);
        }
    }
    let masked = match &mut scratch.masked {
        Some(m) if m.width() == w && m.height() == h => m,
        slot => slot.insert(GrayImage::zeros(w, h)?),
    };
    let n = scratch.outline.len();
    let (src, dst) = (img.data(), masked.data_mut());
    for (v, (row_in, row_out)) in src.chunks_exact(w.max(1)).zip(dst.chunks_exact_mut(w.max(1))).enumerate() {
        let y = v as f64;
        scratch.crossings.clear();
        for k in 0..n {
            let (Some(a), Some(b)) = (scratch.outline.get(k), scratch.outline.get((k + 1) % n)) else { continue };
            if (a[1] <= y) != (b[1] <= y) {
                scratch.crossings.push(a[0] + (y - a[1]) / (b[1] - a[1]) * (b[0] - a[0]));
            }
        }
        scratch.crossings.sort_by(f64::total_cmp);
        row_out.fill(0);
        for pair in scratch.crossings.chunks_exact(2) {
            let (x0, x1) = (pair[0].ceil().max(0.0), pair[1].floor().min(w as f64 - 1.0));
            if x1 >= x0 {
                let (a, b) = (x0 as usize, x1 as usize);
                if let (Some(o), Some(i)) = (row_out.get_mut(a..=b), row_in.get(a..=b)) {
                    o.copy_from_slice(i);
                }
            }
        }
    }
    Ok(true)
}

/// One light plane of a cross laser with the points it was fitted to.
#[derive(Debug, Clone, PartialEq)]
pub struct CrossPlane {
    /// The fit (its plane named by [`CROSS_PLANE_NAMES`]); `kept` is over `points`.
    pub fit: PlaneFit,
    /// The points of the lines grouped to this plane, placement after placement.
    pub points: Vec<Vec3>,
    /// Per placement (its index in the input), the range of `points` from its line.
    pub spans: Vec<PlacementSpan>,
}

/// A placement's index in the input and the range of a plane's points from its line.
pub type PlacementSpan = (usize, std::ops::Range<usize>);

/// The two planes of a cross laser (module doc) from each placement's two
/// lines on the board, `lines[i]`, with their image directions `dirs[i]`
/// (as [`cross_stripe_points_on_target`] gives them). Returns the plane of
/// the stripes nearer the image's rows first (`line-u`), then `line-v`.
/// Errors: fewer than 2 placements, or as [`fit_laser_plane`] for either plane.
pub fn fit_cross_planes(
    lines: &[[Vec<Vec3>; 2]],
    dirs: &[[f64; 2]],
    params: &LaserCalibParams,
) -> Result<[CrossPlane; 2]> {
    params.validate()?;
    if dirs.len() != lines.len() {
        return Err(FeatureError::param(
            "dirs",
            format!("expected one pair of line directions per placement ({}), got {}", lines.len(), dirs.len()),
        ));
    }
    if lines.len() < 2 {
        return Err(FeatureError::not_found(
            "cross-laser placements",
            format!("{} placements with both stripes on the board; two planes need at least 2", lines.len()),
        ));
    }
    let mut swapped = orient_by_coplanarity(lines, dirs);
    let mut planes = group_and_fit(lines, &swapped, params)?;
    for _ in 0..CROSS_REGROUP_ROUNDS {
        let mut changed = false;
        for (pair, s) in lines.iter().zip(swapped.iter_mut()) {
            let cost = |a: &[Vec3], b: &[Vec3]| {
                median_distance(a, &planes[0].fit.plane) + median_distance(b, &planes[1].fit.plane)
            };
            let keep = cost(&pair[0], &pair[1]);
            let swap = cost(&pair[1], &pair[0]);
            let now = swap < keep;
            changed |= now != *s;
            *s = now;
        }
        if !changed {
            break;
        }
        planes = group_and_fit(lines, &swapped, params)?;
    }
    Ok(planes)
}

/// Each placement's way round (`true`: its line 0 goes to plane 1), before
/// any plane is fitted. Two lines on one plane are coplanar; lines on the two
/// planes are skew unless they happen to meet on the planes' intersection.
/// So every placement is turned the way its lines are coplanar with those
/// of a reference placement (the one whose shorter line has the most
/// points): the smaller sum of the two unions' out-of-plane variances.
/// Then the whole assignment is turned so that most placements give
/// `line-u` the line nearer the image's rows (smaller |sin| of its
/// direction): the image direction names the planes, the 3-D geometry
/// groups them, since a tilted board can turn a stripe in the image.
fn orient_by_coplanarity(lines: &[[Vec<Vec3>; 2]], dirs: &[[f64; 2]]) -> Vec<bool> {
    let off_plane = |a: &[Vec3], b: &[Vec3]| {
        principal_axes(a.iter().chain(b.iter())).map_or(f64::INFINITY, |(_, vals, _)| vals[0].max(0.0))
    };
    let reference = lines.iter().enumerate().max_by_key(|(_, l)| l[0].len().min(l[1].len())).map(|(i, _)| i);
    let mut swapped: Vec<bool> = match reference.and_then(|r| lines.get(r)) {
        Some([r0, r1]) => lines
            .iter()
            .map(|[a, b]| off_plane(r0, b) + off_plane(r1, a) < off_plane(r0, a) + off_plane(r1, b))
            .collect(),
        None => vec![false; lines.len()],
    };
    // Nearer the rows: |sin| of the direction smaller.
    let by_image = dirs.iter().map(|d| d[0].sin().abs() > d[1].sin().abs());
    let agree = swapped.iter().zip(by_image).filter(|(s, i)| **s == *i).count();
    if 2 * agree < swapped.len() {
        for s in &mut swapped {
            *s = !*s;
        }
    }
    swapped
}

/// Median distance of `points` to `plane` (infinite when there are none).
fn median_distance(points: &[Vec3], plane: &LaserPlane) -> f64 {
    let n = plane.normal();
    let mut d: Vec<f64> = points.iter().map(|p| (n.dot(p) - plane.d_mm).abs()).collect();
    median(&mut d).unwrap_or(f64::INFINITY)
}

/// The two planes fitted to the lines grouped by `swapped` (placement `i`'s
/// line 0 to plane 1 where `swapped[i]`).
fn group_and_fit(lines: &[[Vec<Vec3>; 2]], swapped: &[bool], params: &LaserCalibParams) -> Result<[CrossPlane; 2]> {
    let mut groups: [(Vec<Vec3>, Vec<PlacementSpan>); 2] = Default::default();
    for (i, (pair, &s)) in lines.iter().zip(swapped).enumerate() {
        for (k, line) in pair.iter().enumerate() {
            let g = &mut groups[usize::from((k == 1) != s)];
            let from = g.0.len();
            g.0.extend_from_slice(line);
            g.1.push((i, from..g.0.len()));
        }
    }
    let [(p0, s0), (p1, s1)] = groups;
    let fit = |points: Vec<Vec3>, spans, name: &str| -> Result<CrossPlane> {
        let mut fit = fit_laser_plane(&points, params)
            .map_err(|e| FeatureError::degenerate("cross-laser plane", format!("{name}: {e}")))?;
        fit.plane.name = name.into();
        Ok(CrossPlane { fit, points, spans })
    };
    Ok([fit(p0, s0, CROSS_PLANE_NAMES[0])?, fit(p1, s1, CROSS_PLANE_NAMES[1])?])
}

/// A fitted light plane with its robust statistics and uncertainty.
#[derive(Debug, Clone, PartialEq)]
pub struct PlaneFit {
    /// The plane (`normal · X = d_mm`, `d_mm > 0`).
    pub plane: LaserPlane,
    /// RMS distance of the kept points to the plane (mm).
    pub rms_mm: f64,
    /// Points kept.
    pub inliers: usize,
    /// Points rejected as outliers.
    pub outliers: usize,
    /// Robust residual sigma of the last round (mm).
    pub sigma_mm: f64,
    /// Standard deviation of the normal's direction (degrees).
    pub normal_std_deg: f64,
    /// Standard deviation of `d_mm` (mm).
    pub d_std_mm: f64,
    /// Covariance of the normal's two in-plane tilts (rad²) and `d` (mm²),
    /// about the plane's axes `axes[0]`, `axes[1]`.
    pub covariance: [[f64; 3]; 3],
    /// The plane's in-plane axes (unit, camera frame), the first the points'
    /// widest spread.
    pub axes: [[f64; 3]; 2],
    /// Which input points were kept.
    pub kept: Vec<bool>,
}

/// Total-least-squares plane through the `kept` points
/// ([`principal_axes`]): centroid, eigenvalues ascending (clamped at 0),
/// eigenvectors.
fn tls(points: &[Vec3], kept: &[bool]) -> Option<(Vec3, [f64; 3], [Vec3; 3])> {
    let inliers = points.iter().zip(kept).filter(|(_, k)| **k).map(|(p, _)| p);
    principal_axes(inliers).map(|(c, vals, vecs)| (c, vals.map(|v| v.max(0.0)), vecs))
}

/// Fits the light plane to the stripe points of every placement, robustly
/// (see the module doc). Errors: fewer than 3 points; all points on one line
/// (every placement at the same depth and tilt).
pub fn fit_laser_plane(points: &[Vec3], params: &LaserCalibParams) -> Result<PlaneFit> {
    params.validate()?;
    if points.len() < 3 {
        return Err(FeatureError::not_found(
            "laser points",
            format!("{} stripe points on the target; expected at least 3 (is the stripe on the board?)", points.len()),
        ));
    }
    let mut kept = vec![true; points.len()];
    let mut residuals: Vec<f64> = Vec::with_capacity(points.len());
    let mut sigma = 0.0;
    let mut fit = None;
    for _ in 0..=params.outlier_rounds {
        let Some((c, vals, vecs)) = tls(points, &kept) else { break };
        let normal = vecs[0];
        residuals.clear();
        residuals.extend(points.iter().zip(&kept).filter(|(_, k)| **k).map(|(p, _)| (p - c).dot(&normal).abs()));
        sigma = MAD_TO_SIGMA * median(&mut residuals).unwrap_or(0.0);
        fit = Some((c, vals, vecs));
        if sigma <= 0.0 {
            break;
        }
        let limit = params.outlier_k * sigma;
        let mut changed = false;
        for (p, k) in points.iter().zip(kept.iter_mut()) {
            let keep = (p - c).dot(&normal).abs() <= limit;
            changed |= keep != *k;
            *k = keep;
        }
        if !changed {
            break;
        }
    }
    let Some((c, vals, vecs)) = tls(points, &kept).or(fit) else {
        return Err(FeatureError::degenerate("laser plane", "fewer than 3 points left after outlier rejection"));
    };
    if !(vals[1].sqrt() >= MIN_SPREAD_RATIO * vals[2].sqrt()) {
        return Err(FeatureError::degenerate(
            "laser plane",
            "the stripe points of all placements lie on one line; place the target at different depths or tilts \
             (at least 2 placements that are not parallel)",
        ));
    }
    let mut normal = vecs[0];
    let mut d = normal.dot(&c);
    if d < 0.0 {
        normal = -normal;
        d = -d;
    }
    let n = kept.iter().filter(|k| **k).count();
    let rms = (points.iter().zip(&kept).filter(|(_, k)| **k).map(|(p, _)| (p.dot(&normal) - d).powi(2)).sum::<f64>()
        / n as f64)
        .sqrt();
    // First-order covariance of (tilt about axes, d): σ²/(N λᵢ) per tilt; d at
    // the camera = n·c moves with each tilt by the centroid's lever arm.
    let s2 = rms * rms;
    let nf = n as f64;
    let (e1, e2) = (vecs[2], vecs[1]);
    let var_t1 = s2 / (nf * vals[2].max(f64::MIN_POSITIVE));
    let var_t2 = s2 / (nf * vals[1].max(f64::MIN_POSITIVE));
    let (l1, l2) = (c.dot(&e1), c.dot(&e2));
    let var_d = s2 / nf + l1 * l1 * var_t1 + l2 * l2 * var_t2;
    let covariance = [[var_t1, 0.0, l1 * var_t1], [0.0, var_t2, l2 * var_t2], [l1 * var_t1, l2 * var_t2, var_d]];
    Ok(PlaneFit {
        plane: LaserPlane { name: "main".into(), normal: [normal.x, normal.y, normal.z], d_mm: d },
        rms_mm: rms,
        inliers: n,
        outliers: points.len() - n,
        sigma_mm: sigma,
        normal_std_deg: (var_t1 + var_t2).sqrt().to_degrees(),
        d_std_mm: var_d.sqrt(),
        covariance,
        axes: [[e1.x, e1.y, e1.z], [e2.x, e2.y, e2.z]],
        kept,
    })
}

/// Distances between what the calibrated pair (`camera`, `fitted`) and the
/// true pair (`true_camera`, `truth`) triangulate from the same pixel, over a
/// 16 px grid of the image (FORMATS.md §5), for the pixels whose true point
/// lies between `z_range[0]` and `z_range[1]` mm from the camera (the
/// working range): `(mean, max)` in mm and the number of grid pixels
/// counted. `None` when no grid pixel qualifies.
pub fn triangulation_error(
    camera: &Camera,
    fitted: &LaserPlane,
    true_camera: &Camera,
    truth: &LaserPlane,
    z_range: [f64; 2],
) -> Option<(f64, f64, usize)> {
    let mut sum = 0.0;
    let mut max: f64 = 0.0;
    let mut n = 0usize;
    for v in (0..true_camera.height).step_by(16) {
        for u in (0..true_camera.width).step_by(16) {
            let (u, v) = (f64::from(u), f64::from(v));
            let (Some(ray_true), Some(ray)) = (true_camera.ray(u, v), camera.ray(u, v)) else { continue };
            let (Some(p), Some(q)) = (truth.intersect(&ray_true), fitted.intersect(&ray)) else { continue };
            if p.z < z_range[0] || p.z > z_range[1] {
                continue;
            }
            let e = (p - q).norm();
            sum += e;
            max = max.max(e);
            n += 1;
        }
    }
    (n > 0).then(|| (sum / n as f64, max, n))
}

/// The expected triangulation error (one standard deviation, mm) of a point
/// at `point` on the fitted plane, from the fit's covariance: the plane moves
/// along its normal by `dd + t1·(e1·p) + t2·(e2·p)`, and the ray's point by
/// that over the cosine of the ray's angle to the normal.
pub fn expected_triangulation_error(fit: &PlaneFit, point: &Vec3) -> f64 {
    let n = Vector3::from(fit.plane.normal);
    let e1 = Vector3::from(fit.axes[0]);
    let e2 = Vector3::from(fit.axes[1]);
    // Derivative of the signed distance at `point` w.r.t. (t1, t2, d).
    let g = [-point.dot(&e1), -point.dot(&e2), 1.0];
    let mut var = 0.0;
    for i in 0..3 {
        for j in 0..3 {
            var += g[i] * fit.covariance[i][j] * g[j];
        }
    }
    let cos = (point.normalize().dot(&n)).abs().max(1e-3);
    var.max(0.0).sqrt() / cos
}

/// The expected triangulation error ([`expected_triangulation_error`]) over
/// a 16 px grid of the image, for the pixels whose point on the fitted plane
/// lies between `z_range[0]` and `z_range[1]` mm: `(mean, max)` in mm.
/// `None` when no grid pixel qualifies.
pub fn expected_error_over_image(camera: &Camera, fit: &PlaneFit, z_range: [f64; 2]) -> Option<(f64, f64)> {
    let (mut sum, mut max, mut n) = (0.0, 0.0f64, 0usize);
    for v in (0..camera.height).step_by(16) {
        for u in (0..camera.width).step_by(16) {
            let Some(p) = camera.ray(f64::from(u), f64::from(v)).and_then(|r| fit.plane.intersect(&r)) else {
                continue;
            };
            if p.z < z_range[0] || p.z > z_range[1] {
                continue;
            }
            let e = expected_triangulation_error(fit, &p);
            sum += e;
            max = max.max(e);
            n += 1;
        }
    }
    (n > 0).then(|| (sum / n as f64, max))
}

/// Least placements for [`jackknife_error_over_image`].
pub const MIN_JACKKNIFE_GROUPS: usize = 3;

/// The expected triangulation error over a 16 px grid of the image (as
/// [`expected_error_over_image`]) by the jackknife over placements: the
/// plane refitted without each placement's points (`groups`, ranges into
/// `points`; `kept` from the full fit), and at each grid pixel
/// `sqrt((P − 1)/P · Σ |Xᵢ − X|²)`. Unlike the first-order propagation,
/// which treats every point as independent, this sees the errors a whole
/// placement shares (its pose from the ambient frame), which dominate.
/// `(mean, max)` in mm; `None` with fewer than [`MIN_JACKKNIFE_GROUPS`]
/// placements or no grid pixel in the range.
pub fn jackknife_error_over_image(
    camera: &Camera,
    points: &[Vec3],
    kept: &[bool],
    groups: &[std::ops::Range<usize>],
    full: &LaserPlane,
    z_range: [f64; 2],
) -> Option<(f64, f64)> {
    if groups.len() < MIN_JACKKNIFE_GROUPS || kept.len() != points.len() {
        return None;
    }
    let mut planes = Vec::with_capacity(groups.len());
    let mut mask = kept.to_vec();
    for g in groups {
        mask.copy_from_slice(kept);
        for m in mask.get_mut(g.clone())? {
            *m = false;
        }
        let (c, _, vecs) = tls(points, &mask)?;
        let mut n = vecs[0];
        if n.dot(&Vector3::from(full.normal)) < 0.0 {
            n = -n;
        }
        planes.push(LaserPlane { name: full.name.clone(), normal: [n.x, n.y, n.z], d_mm: n.dot(&c) });
    }
    let scale = (groups.len() - 1) as f64 / groups.len() as f64;
    let (mut sum, mut max, mut count) = (0.0, 0.0f64, 0usize);
    for v in (0..camera.height).step_by(16) {
        for u in (0..camera.width).step_by(16) {
            let Some(ray) = camera.ray(f64::from(u), f64::from(v)) else { continue };
            let Some(x) = full.intersect(&ray) else { continue };
            if x.z < z_range[0] || x.z > z_range[1] {
                continue;
            }
            let ss: f64 = planes.iter().filter_map(|p| p.intersect(&ray)).map(|xi| (xi - x).norm_squared()).sum();
            let e = (scale * ss).sqrt();
            sum += e;
            max = max.max(e);
            count += 1;
        }
    }
    (count > 0).then(|| (sum / count as f64, max))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::calib::nearest_rotation;
    use nalgebra::Rotation3;

    /// A deterministic standard normal sequence (sum of 12 uniforms from an
    /// LCG), so the test needs no random crate.
    struct Normal(u64);
    impl Normal {
        fn next(&mut self) -> f64 {
            (0..12)
                .map(|_| {
                    self.0 = self.0.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1_442_695_040_888_963_407);
                    (self.0 >> 11) as f64 / (1u64 << 53) as f64
                })
                .sum::<f64>()
                - 6.0
        }
    }

    fn plane() -> LaserPlane {
        let n = Vector3::new(0.0, -0.5, 0.866_025_403_784_438_6);
        LaserPlane { name: "main".into(), normal: [n.x, n.y, n.z], d_mm: 150.0 }
    }

    /// Points on `plane()` seen from three placements (three lines across the
    /// plane), with Gaussian noise `sigma` along the normal and a few gross
    /// outliers.
    fn noisy_points(sigma: f64, outliers: usize, seed: u64) -> Vec<Vec3> {
        let mut rng = Normal(seed.wrapping_mul(0x9e37_79b9_7f4a_7c15) | 1);
        let p = plane();
        let n = Vector3::from(p.normal);
        let e1 = Vector3::x();
        let e2 = n.cross(&e1).normalize();
        let origin = n * p.d_mm;
        let mut pts = Vec::new();
        for line in [-30.0, 0.0, 25.0] {
            for i in 0..100 {
                let s = -40.0 + 0.8 * i as f64;
                let g = rng.next();
                pts.push(origin + e1 * s + e2 * line + n * (sigma * g));
            }
        }
        for i in 0..outliers {
            let k = i * 7 % pts.len();
            pts[k] += n * 3.0;
        }
        pts
    }

    #[test]
    fn a_noisy_plane_with_outliers_is_recovered_within_its_predicted_uncertainty() -> Result<()> {
        let truth = plane();
        let mut within = 0;
        let trials = 40;
        for seed in 0..trials {
            let fit = fit_laser_plane(&noisy_points(0.02, 6, seed), &LaserCalibParams::default())?;
            assert!(fit.outliers >= 6, "seed {seed}: {} outliers", fit.outliers);
            let n = Vector3::from(fit.plane.normal);
            let angle = n.angle(&Vector3::from(truth.normal)).to_degrees();
            assert!(angle < 0.05, "seed {seed}: normal off by {angle}°");
            assert!((fit.plane.d_mm - truth.d_mm).abs() < 0.05, "seed {seed}: d {}", fit.plane.d_mm);
            assert!((fit.rms_mm - 0.02).abs() < 0.005, "rms {}", fit.rms_mm);
            // The predicted d std covers the error about as a Gaussian would.
            if (fit.plane.d_mm - truth.d_mm).abs() <= 2.0 * fit.d_std_mm {
                within += 1;
            }
        }
        assert!(within >= trials * 85 / 100, "{within} of {trials} within 2 sigma");
        Ok(())
    }

    /// Two known planes, nine placements each with one line on either; the
    /// image directions of three placements are given the wrong way round
    /// (as a tilted board turns the stripes): the 3-D regrouping puts every
    /// line on its own plane and the planes come out exact and named.
    #[test]
    fn cross_lines_given_the_wrong_way_round_are_regrouped_by_their_planes() -> Result<()> {
        let planes = [
            LaserPlane { name: "a".into(), normal: [0.0, -0.866_025_403_784_438_6, 0.5], d_mm: 50.0 },
            LaserPlane { name: "b".into(), normal: [0.866_025_403_784_438_6, 0.0, 0.5], d_mm: 55.0 },
        ];
        let line = |p: &LaserPlane, off: f64| -> Vec<Vec3> {
            let n = p.normal();
            let e1 = n.cross(&Vector3::z()).normalize();
            let e2 = n.cross(&e1).normalize();
            (0..40).map(|i| n * p.d_mm + e2 * off + e1 * (-20.0 + i as f64)).collect()
        };
        let (mut lines, mut dirs) = (Vec::new(), Vec::new());
        for i in 0..9 {
            let off = -16.0 + 4.0 * i as f64;
            lines.push([line(&planes[0], off), line(&planes[1], -off)]);
            let wrong = i % 3 == 0;
            dirs.push(if wrong { [1.5, 0.1] } else { [0.1, 1.5] });
        }
        let fitted = fit_cross_planes(&lines, &dirs, &LaserCalibParams::default())?;
        for (f, t) in fitted.iter().zip(&planes) {
            let angle = f.fit.plane.normal().angle(&t.normal()).to_degrees();
            assert!(angle < 1e-6 && (f.fit.plane.d_mm - t.d_mm).abs() < 1e-6, "{:?} against {t:?}", f.fit.plane);
            assert_eq!(f.spans.len(), 9);
        }
        let names: Vec<&str> = fitted.iter().map(|f| f.fit.plane.name.as_str()).collect();
        assert_eq!(names, CROSS_PLANE_NAMES);
        // Bad input is named.
        let p = LaserCalibParams::default();
        let e = fit_cross_planes(&lines[..1], &dirs[..1], &p).err().map(|e| e.to_string()).unwrap_or_default();
        assert!(e.contains("at least 2"), "{e}");
        let e = fit_cross_planes(&lines, &dirs[..3], &p).err().map(|e| e.to_string()).unwrap_or_default();
        assert!(e.contains("dirs") && e.contains("per placement"), "{e}");
        Ok(())
    }

    #[test]
    fn degenerate_and_empty_point_sets_are_named() {
        let p = LaserCalibParams::default();
        let e = fit_laser_plane(&[Vec3::zeros(); 2], &p).err().map(|e| e.to_string()).unwrap_or_default();
        assert!(e.contains("at least 3"), "{e}");
        let line: Vec<Vec3> = (0..50).map(|i| Vec3::new(i as f64, 2.0 * i as f64, 100.0)).collect();
        let e = fit_laser_plane(&line, &p).err().map(|e| e.to_string()).unwrap_or_default();
        assert!(e.contains("one line"), "{e}");
        let bad = LaserCalibParams { outlier_k: 0.5, ..LaserCalibParams::default() };
        assert!(fit_laser_plane(&noisy_points(0.0, 0, 1), &bad).is_err());
    }

    #[test]
    fn stripe_pixels_back_project_onto_the_board_plane() -> Result<()> {
        // A 640×480 camera, a board 200 mm away tilted 20°, and a synthetic
        // stripe drawn where the true light plane meets the board.
        let camera = Camera { width: 640, height: 480, fx: 800.0, fy: 800.0, cx: 319.5, cy: 239.5, distortion: vec![] };
        let board = Checkerboard { inner_corners: [9, 6], square_mm: 10.0 };
        let rotation = nearest_rotation(Rotation3::from_euler_angles(0.35, 0.1, 0.02).matrix());
        let pose = Pose { rotation, translation: Vector3::new(-40.0, -25.0, 200.0) };
        let n_board: Vector3<f64> = pose.rotation.matrix().column(2).into_owned();
        let d_board = n_board.dot(&pose.translation);
        // The light plane through the board's middle.
        let centre = pose.apply(&Vector3::new(40.0, 25.0, 0.0));
        let n_light = Vector3::new(0.0, -0.5, 0.866_025_403_784_438_6);
        let truth =
            LaserPlane { name: "main".into(), normal: [n_light.x, n_light.y, n_light.z], d_mm: n_light.dot(&centre) };
        // The two planes meet on the line `centre + s·dir`; its image, per
        // column, is where the stripe is drawn.
        let dir = n_light.cross(&n_board).normalize();
        let mut rows = vec![None; 640];
        for k in -4000..4000 {
            let p = centre + dir * (k as f64 * 0.05);
            if let Some((u, v)) = camera.project(&p) {
                let col = u.round();
                if (0.0..640.0).contains(&col) && (u - col).abs() < 0.05 {
                    rows[col as usize] = Some(v);
                }
            }
        }
        let mut img = vec![10u8; 640 * 480];
        for (u, row) in rows.iter().enumerate() {
            let Some(row) = row else { continue };
            for v in 0..480usize {
                let dv = v as f64 - row;
                let value = 10.0 + 200.0 * (-dv * dv / (2.0 * 1.5 * 1.5)).exp();
                img[v * 640 + u] = value.round() as u8;
            }
        }
        let img = GrayImage::from_u8(640, 480, &img)?;
        let mut out = Vec::new();
        let params = LaserCalibParams::default();
        stripe_points_on_target(&img, &camera, &board, &pose, &params, &mut LaserScratch::default(), &mut out)?;
        assert!(out.len() > 100, "{} points on the board", out.len());
        for p in &out {
            // On the board's plane by construction, and on the light plane to
            // the stripe centre's precision.
            assert!((n_board.dot(&p.point) - d_board).abs() < 1e-6);
            let off = (Vector3::from(truth.normal).dot(&p.point) - truth.d_mm).abs();
            assert!(off < 0.05, "{off} mm off the light plane at {:?}", p.pixel);
        }
        Ok(())
    }

    #[test]
    fn the_triangulation_error_of_the_true_plane_is_zero() {
        let camera = Camera { width: 640, height: 480, fx: 800.0, fy: 800.0, cx: 319.5, cy: 239.5, distortion: vec![] };
        let truth = plane();
        let (mean, max, n) =
            triangulation_error(&camera, &truth, &camera, &truth, [50.0, 400.0]).unwrap_or((1.0, 1.0, 0));
        assert!(n > 100 && mean < 1e-9 && max < 1e-9, "{mean} {max} {n}");
        let shifted = LaserPlane { d_mm: truth.d_mm + 0.1, ..truth.clone() };
        let (mean, _, _) =
            triangulation_error(&camera, &shifted, &camera, &truth, [50.0, 400.0]).unwrap_or((0.0, 0.0, 0));
        assert!(mean > 0.1, "{mean}");
    }
}
