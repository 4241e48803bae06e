//! Weld-seam extraction from one laser profile by least-squares region
//! segmentation, after Ge et al., "A Efficient System based on Model
//! Segmentation for Weld Seam Grinding Robot", §3 (papers/grinding-profile-segmentation-ge.txt).
//!
//! An ordered cross-section of a butt weld is read as plane A, bevel C, weld E,
//! bevel D, plane B. Planes and bevels are straight lines fitted by least
//! squares (Eq. 1); a point is an outlier of a line when its distance `d_i`
//! exceeds the threshold `d_s` (Eq. 2–3), and a run of outliers starts the next
//! region. The weld start and end are where the weld meets the region before
//! it, the width is their distance (Eq. 4) and the height the largest distance
//! of the weld surface from the line through start and end (§3.3).
//!
//! Two methods ([`ProfileMethod`]):
//! - `Paper`, the procedure as written: seed a line on the first
//!   [`ProfileParams::seed_points`] points, walk on while `|d_i| < d_s`, the line
//!   being the least-squares fit of the region's accepted points (refitted on each
//!   one, our reading of Eq. 1), and end the region at the first run of
//!   [`ProfileParams::break_run`] outliers; region C is seeded on the next
//!   `seed_points` points and walked the same way, and its last point is the weld
//!   start. B and D come the same way from the other end. The height is the largest
//!   distance of a weld sample from the start–end line. C and D are always
//!   reported: the paper assumes both bevels exist, and on a side without one it
//!   takes the first part of the weld flank for the bevel.
//! - `Robust` (default), for beads with or without bevels, noise, spikes,
//!   dropouts, spatter, tilt and a curved base metal (a vessel wall):
//!   First the wall curvature: a first coarse walk (as in 1.) whose region lines
//!   gain a curvature term once they span [`CURVE_MIN_SPAN_MM`] (at most
//!   [`MAX_WALL_CURV`]); on its two plates (less [`CURVE_GUARD_MM`] next to the
//!   breaks) one line per plate plus one shared curvature term is fitted by
//!   trimmed least squares. If the curvature is significant ([`CURVE_T_MIN`]
//!   standard errors) it is subtracted from the profile, steps 1–3 run on the
//!   flattened profile, and toes, crest and lines are put back on the wall (lines
//!   as their tangents where they meet the next region).
//!
//!   1. Coarse regions: the same walk from both ends, seeded by a least-median-of-
//!      squares line on the cleanest [`ROBUST_SEED_MM`] window near the end, with a
//!      threshold of [`COARSE_SIGMA_K`] noise σ (σ from second differences; at least
//!      [`COARSE_TAU_FLOOR_MM`], at most `d_s`); an outlier run toward the sensor
//!      that returns to the line within [`BUMP_MAX_MM`] is spatter and is skipped.
//!      Smaller bumps on the walked plates are found afterwards and left out of the
//!      fits. The coarse crest is the point highest above the far-side hull of the
//!      profile between the plates.
//!   2. Each side, from its plate to the crest, gets a continuous hinge
//!      (change-point) least-squares fit: plate line, an optional bevel line, then a
//!      cubic weld flank that bends away from the sensor at the toe (a meniscus;
//!      negative curvature terms are held at zero). Knots are searched over the
//!      samples (a coarse grid of knot pairs for the bevel) and refined by golden
//!      section, so the toes lie between samples; spikes are dropped before, and
//!      outliers of the first fit ([`TRIM_K`] σ) before the knots are refined.
//!   3. A side has a bevel only if the two-knot fit is significant (F ratio of at
//!      least [`BEVEL_F_MIN`]), the bevel is at least [`MIN_BEVEL_MM`] long, and it
//!      bends the way material does: down from the plate into the chamfer and up
//!      from the chamfer into the weld, each by at least [`MIN_KINK_DEG`].
//!   4. Start and end are the last knots on the fitted model; the height is the
//!      maximum of a quadratic fitted to the weld within ±[`CREST_WINDOW_FRAC`] of
//!      the width around its highest point, in the frame of the start–end line.
//!
//!   A and B (and C, D) are reported as fitted next to the weld.
//!
//! Contract: points are `(x_mm, z_mm)` in the order of the laser line (either
//! direction of x), `z` the distance from the sensor, the weld bulging toward
//! smaller `z`; `None` and non-finite points are skipped, never filled. Results
//! are in mm in the same frame. On 300 simulated profiles per shift
//! (`data::sim::profile`, 20 % of them on a vessel wall of radius 100–200 mm)
//! `Robust` has mean absolute width / height errors of 0.019 / 0.009 mm at shift 0
//! (pitch 0.05–0.2 mm, σ ≤ 0.02 mm; the contract is ≤ 0.1 / 0.05 mm) and
//! 0.07 / 0.025 mm at shift 1 (σ 0.03 mm, spikes, dropout runs, spatter); on the
//! bead sections of `weldsight simulate bead` (vessel wall of radius 140–160 mm)
//! 0.011 / 0.002 mm at shift 0 and 0.03 / 0.006 mm at shift 1; on exact A-C-E-D-B or A-E-B profiles with a parabolic cap it
//! is exact to 1e-3 mm. A profile with too few valid points, without a weld (no
//! region break, or nothing rising between the plates) or parameters out of range
//! give an error, never a sentinel.

use crate::fit::fit_line;
use crate::fit::fit_polynomial;
use crate::{FeatureError, Result};

/// Default `d_s`, mm: the paper's best threshold (§3.2, Fig. 8).
pub const DEFAULT_DS_MM: f64 = 0.15;
/// Default seed size, points: the paper's "10 points" per region seed.
pub const DEFAULT_SEED_POINTS: usize = 10;
/// Default run of consecutive outliers that ends a region. The paper says only
/// "continuous data"; three lets one or two isolated spikes pass while a real
/// change of surface ends the region within three samples.
pub const DEFAULT_BREAK_RUN: usize = 3;
/// Largest accepted `d_s`, mm.
pub const MAX_DS_MM: f64 = 10.0;
/// Smallest accepted seed: a line needs two points, a robust seed three.
pub const MIN_SEED_POINTS: usize = 3;
/// Largest accepted seed, points.
pub const MAX_SEED_POINTS: usize = 1000;
/// Largest accepted outlier run, points.
pub const MAX_BREAK_RUN: usize = 1000;
/// Fewest weld samples between start and end.
pub const MIN_WELD_POINTS: usize = 3;

/// Robust: a region seed spans at least this length, mm (and `seed_points` points).
pub const ROBUST_SEED_MM: f64 = 2.0;
/// Robust: the seed window is searched over this length from the profile end, mm.
pub const SEED_SEARCH_MM: f64 = 2.0;
/// Robust: step of the seed window search, mm.
pub const SEED_STEP_MM: f64 = 0.5;
/// Robust: pairs tried by the least-median-of-squares seed line.
pub const LMEDS_PAIRS: usize = 400;
/// Robust: the LMedS median is taken over at most this many points, evenly spread.
pub const LMEDS_EVAL_POINTS: usize = 100;
/// Robust: seed points within this many robust σ of the LMedS line are refitted.
pub const LMEDS_INLIER_K: f64 = 2.5;
/// Robust: the walk threshold is this many noise σ (at most `d_s`).
pub const COARSE_SIGMA_K: f64 = 5.0;
/// Robust: smallest walk threshold, mm.
pub const COARSE_TAU_FLOOR_MM: f64 = 0.03;

/// Robust: the first coarse walk adds a curvature term to a region's line once
/// the region spans this length, mm (shorter, a line follows a wall of radius
/// 100 mm to within 0.01 mm).
pub const CURVE_MIN_SPAN_MM: f64 = 4.0;
/// Robust: fewest points of a region before the walk fits its curvature.
pub const CURVE_MIN_POINTS: usize = 10;
/// Robust: largest wall curvature term `|z''| / 2 = 1 / (2R)` (R ≥ 80 mm), 1/mm.
pub const MAX_WALL_CURV: f64 = 1.0 / 160.0;
/// Robust: plate length next to a coarse break left out of the wall fit, mm.
pub const CURVE_GUARD_MM: f64 = 1.0;
/// Robust: a plate enters the wall fit when it spans at least this, mm.
pub const CURVE_PLATE_MIN_MM: f64 = 2.0;
/// Robust: residuals of the wall fit beyond this many noise σ are trimmed.
pub const CURVE_TRIM_K: f64 = 4.0;
/// Robust: rounds of trimming and refitting the wall fit.
pub const CURVE_TRIM_ROUNDS: usize = 3;
/// Robust: the wall curvature is used when it is at least this many standard
/// errors from zero.
pub const CURVE_T_MIN: f64 = 4.0;

/// Robust: longest outlier run (mm along x) that may be a local bump (spatter).
pub const BUMP_MAX_MM: f64 = 1.5;
/// Robust: inliers (mm along x) that must follow an outlier run for it to be a bump.
pub const BUMP_RETURN_MM: f64 = 0.5;
/// Robust: after a bump the points must stay on the plate line (no run of
/// outliers beyond it; at most one point off a sub-threshold bump) this far, mm.
pub const BUMP_CONFIRM_MM: f64 = 1.5;
/// Robust: a bump below the walk threshold starts where points lie this many
/// noise σ toward the sensor from the plate line (at least [`BUMP_FLOOR_MM`]).
pub const BUMP_SIGMA_K: f64 = 3.0;
/// Robust: smallest bump start threshold, mm.
pub const BUMP_FLOOR_MM: f64 = 0.03;
/// Robust: a bump extends while points lie this many noise σ toward the sensor.
pub const BUMP_EDGE_SIGMA_K: f64 = 1.0;
/// Robust: fewest consecutive samples beyond the bump start threshold.
pub const BUMP_MIN_POINTS: usize = 2;
/// Robust: samples that must follow a bump back on the plate line.
pub const BUMP_RETURN_POINTS: usize = 3;
/// Robust: a sub-threshold bump must end this far before the walk does, mm
/// (nearer, it may be the rise of the weld that the walk overshot).
pub const BUMP_GUARD_MM: f64 = 2.0;
/// Robust: margin around a bump that is also left out of the fits, mm.
pub const BUMP_MARGIN_MM: f64 = 0.2;

/// Robust: plate length before the coarse break that the refined fit uses, mm.
pub const PLATE_WINDOW_MM: f64 = 8.0;
/// Robust: fewest plate samples before the first knot.
pub const MIN_PLATE_FIT_POINTS: usize = 5;
/// Robust: polynomial degree of the weld flank in the hinge fit.
pub const WELD_DEGREE: usize = 3;
/// Robust: points farther than this many noise σ from their running median are spikes.
pub const DESPIKE_SIGMA_K: f64 = 6.0;
/// Robust: deviations from the running median below this are never spikes, mm.
pub const DESPIKE_FLOOR_MM: f64 = 0.1;
/// Robust: residuals of the first hinge fit beyond this many noise σ are trimmed.
pub const TRIM_K: f64 = 5.0;
/// Robust: residuals of the first hinge fit below this are never trimmed, mm.
pub const TRIM_FLOOR_MM: f64 = 0.05;
/// Robust: most samples in the coarse knot-pair search (the window is subsampled).
pub const GRID_POINTS: usize = 80;
/// Robust: most knot candidates per knot in the coarse knot-pair search.
pub const GRID_KNOTS: usize = 25;
/// Robust: smallest x distance between the two knots during the search, mm.
pub const MIN_KNOT_GAP_MM: f64 = 0.1;
/// Robust: most knot candidates a scan evaluates before looking closer at the best.
pub const SCAN_CANDIDATES: usize = 60;
/// Robust: golden-section steps refining a knot or the crest.
pub const GOLDEN_ITERS: usize = 20;
/// Robust: rounds of coordinate descent refining the two knots.
pub const MAX_DESCENT_ROUNDS: usize = 4;
/// Robust: the refined knots stay within this distance of the first ones, mm.
pub const REFINE_RADIUS_MM: f64 = 1.5;

/// Robust: floor of the noise σ in significance tests, mm (exact data).
pub const SIGMA_FLOOR_MM: f64 = 1e-3;
/// Robust: a bevel must lower the residual variance by this F ratio (2 extra parameters).
pub const BEVEL_F_MIN: f64 = 20.0;
/// Robust: smallest bend at either end of a bevel, degrees.
pub const MIN_KINK_DEG: f64 = 3.0;
/// Robust: shortest bevel, mm along its surface.
pub const MIN_BEVEL_MM: f64 = 0.3;
/// Robust: fewest samples on a bevel.
pub const MIN_BEVEL_POINTS: usize = 2;

/// Robust: half-length of the running medians (crest search, spike test), samples.
pub const MEDIAN_HALF: usize = 2;
/// Robust: half-width of the crest fit window, as a fraction of the weld width.
pub const CREST_WINDOW_FRAC: f64 = 0.15;
/// Robust: smallest half-width of the crest fit window, mm.
pub const CREST_WINDOW_MIN_MM: f64 = 0.5;
/// Robust: polynomial degree of the crest fit.
pub const CREST_DEGREE: usize = 2;

/// How [`segment_profile`] segments the profile.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum ProfileMethod {
    /// The paper's threshold walk as written (§3.2), sample-precise, both bevels assumed.
    Paper,
    /// Threshold walk for the coarse regions, then hinge fits with sub-sample toes,
    /// per-side bevel detection and a polynomial crest.
    #[default]
    Robust,
}

/// Parameters of [`segment_profile`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ProfileParams {
    /// Segmentation method. Default [`ProfileMethod::Robust`].
    pub method: ProfileMethod,
    /// Outlier threshold `d_s` of Eq. 3, mm. Default [`DEFAULT_DS_MM`] (0.15).
    pub ds_mm: f64,
    /// Points of each seed line fit. Default [`DEFAULT_SEED_POINTS`] (10).
    pub seed_points: usize,
    /// Consecutive outliers that end a region. Default [`DEFAULT_BREAK_RUN`] (3).
    pub break_run: usize,
}

impl Default for ProfileParams {
    fn default() -> Self {
        Self {
            method: ProfileMethod::Robust,
            ds_mm: DEFAULT_DS_MM,
            seed_points: DEFAULT_SEED_POINTS,
            break_run: DEFAULT_BREAK_RUN,
        }
    }
}

impl ProfileParams {
    /// Checks every parameter against its range; the error names the parameter.
    pub fn validate(&self) -> Result<()> {
        if !(self.ds_mm.is_finite() && self.ds_mm > 0.0 && self.ds_mm <= MAX_DS_MM) {
            return Err(FeatureError::param(
                "ds_mm",
                format!("{} mm, expected a finite value in (0, {MAX_DS_MM}]", self.ds_mm),
            ));
        }
        if !(MIN_SEED_POINTS..=MAX_SEED_POINTS).contains(&self.seed_points) {
            return Err(FeatureError::param(
                "seed_points",
                format!("{}, expected {MIN_SEED_POINTS}..={MAX_SEED_POINTS}", self.seed_points),
            ));
        }
        if !(1..=MAX_BREAK_RUN).contains(&self.break_run) {
            return Err(FeatureError::param("break_run", format!("{}, expected 1..={MAX_BREAK_RUN}", self.break_run)));
        }
        Ok(())
    }

    /// Fewest valid points a profile needs with these parameters.
    pub fn min_points(&self) -> usize {
        2 * self.seed_points + MIN_WELD_POINTS
    }
}

/// A straight region of the profile.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RegionFit {
    /// Index of the region's first point in the input slice.
    pub first: usize,
    /// Index of the region's last point in the input slice (inclusive).
    pub last: usize,
    /// dz/dx of the region's line.
    pub slope: f64,
    /// z of the line at x = 0, mm: `z = slope · x + intercept`.
    pub intercept: f64,
}

/// The weld found in a profile, in the profile's frame (mm).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ProfileSegmentation {
    /// Weld start `(x_mm, z_mm)`: where the weld meets the region before it.
    pub start_mm: [f64; 2],
    /// Weld end `(x_mm, z_mm)`: where the weld meets the region after it.
    pub end_mm: [f64; 2],
    /// Distance from start to end (Eq. 4), mm.
    pub width_mm: f64,
    /// Largest distance of the weld surface from the start–end line, toward the sensor, mm.
    pub height_mm: f64,
    /// Plane A, at the beginning of the profile. `Robust`: the line fitted next to the weld.
    pub a: RegionFit,
    /// Bevel C between A and the weld; `None` when that side has no bevel.
    pub c: Option<RegionFit>,
    /// Bevel D between the weld and B; `None` when that side has no bevel.
    pub d: Option<RegionFit>,
    /// Plane B, at the end of the profile. `Robust`: the line fitted next to the weld.
    pub b: RegionFit,
    /// The weld point farthest from the start–end line (`Robust`: on the crest fit).
    pub crest_mm: [f64; 2],
}

/// Segments an ordered laser profile into A, C, E, D, B and measures the weld.
///
/// Errors: parameters out of range ([`FeatureError::Param`]); fewer than
/// [`ProfileParams::min_points`] valid points, a profile without a region break
/// (flat) or without a weld bulge ([`FeatureError::NotFound`]).
pub fn segment_profile(points: &[Option<[f64; 2]>], p: &ProfileParams) -> Result<ProfileSegmentation> {
    p.validate()?;
    let mut index = Vec::with_capacity(points.len());
    let mut pts = Vec::with_capacity(points.len());
    for (i, q) in points.iter().enumerate() {
        if let Some(q) = q
            && q[0].is_finite()
            && q[1].is_finite()
        {
            index.push(i);
            pts.push(*q);
        }
    }
    if pts.len() < p.min_points() {
        return Err(FeatureError::not_found(
            "laser profile",
            format!("{} valid points, need at least {}", pts.len(), p.min_points()),
        ));
    }
    // Work with x increasing along the line; undo at the end.
    let dir = match (pts.first(), pts.last()) {
        (Some(f), Some(l)) if l[0] < f[0] => -1.0,
        _ => 1.0,
    };
    for q in pts.iter_mut() {
        q[0] *= dir;
    }
    let seg = match p.method {
        ProfileMethod::Paper => paper(&pts, &index, p)?,
        ProfileMethod::Robust => robust(&pts, &index, p)?,
    };
    Ok(seg.flip(dir))
}

impl RegionFit {
    fn flip(self, dir: f64) -> Self {
        Self { slope: self.slope * dir, ..self }
    }
}

impl ProfileSegmentation {
    fn flip(self, dir: f64) -> Self {
        let f = |q: [f64; 2]| [q[0] * dir, q[1]];
        Self {
            start_mm: f(self.start_mm),
            end_mm: f(self.end_mm),
            crest_mm: f(self.crest_mm),
            a: self.a.flip(dir),
            b: self.b.flip(dir),
            c: self.c.map(|r| r.flip(dir)),
            d: self.d.map(|r| r.flip(dir)),
            ..self
        }
    }
}

/// `z = slope · x + intercept + curv · (x − xc)²`: a line, or a line plus a
/// curvature term (the coarse walk on a curved wall).
#[derive(Debug, Clone, Copy)]
struct Line {
    slope: f64,
    intercept: f64,
    curv: f64,
    xc: f64,
}

impl Line {
    fn straight(slope: f64, intercept: f64) -> Self {
        Self { slope, intercept, curv: 0.0, xc: 0.0 }
    }

    fn at(&self, x: f64) -> f64 {
        self.slope * x + self.intercept + self.curv * (x - self.xc).powi(2)
    }

    /// The same line seen with x mirrored (x' = -x).
    fn mirrored(self) -> Self {
        Self { slope: -self.slope, xc: -self.xc, ..self }
    }

    /// The straight line `self` plus the wall term `curv · (x − xc)²`, as its
    /// tangent at `x`.
    fn bent_tangent(self, curv: f64, xc: f64, x: f64) -> Self {
        let slope = self.slope + 2.0 * curv * (x - xc);
        let z = self.at(x) + curv * (x - xc).powi(2);
        Self::straight(slope, z - slope * x)
    }
}

/// Running least-squares line (optionally plus a curvature term), centred on
/// its first point for conditioning.
struct Running {
    x0: f64,
    z0: f64,
    n: f64,
    sx: f64,
    sz: f64,
    sxx: f64,
    sxz: f64,
    /// Whether a curvature term is fitted once the region is long enough.
    curved: bool,
    sx3: f64,
    sx4: f64,
    sxxz: f64,
    span: f64,
}

impl Running {
    fn new(origin: [f64; 2], curved: bool) -> Self {
        Self {
            x0: origin[0],
            z0: origin[1],
            n: 0.0,
            sx: 0.0,
            sz: 0.0,
            sxx: 0.0,
            sxz: 0.0,
            curved,
            sx3: 0.0,
            sx4: 0.0,
            sxxz: 0.0,
            span: 0.0,
        }
    }

    fn add(&mut self, q: [f64; 2]) {
        let (x, z) = (q[0] - self.x0, q[1] - self.z0);
        self.n += 1.0;
        self.sx += x;
        self.sz += z;
        self.sxx += x * x;
        self.sxz += x * z;
        if self.curved {
            self.sx3 += x * x * x;
            self.sx4 += x * x * x * x;
            self.sxxz += x * x * z;
            self.span = self.span.max(x.abs());
        }
    }

    /// The line of `z − curv · x²` (centred x).
    fn line_with(&self, curv: f64) -> Option<Line> {
        let den = self.n * self.sxx - self.sx * self.sx;
        if self.n < 2.0 || !(den > 1e-300) {
            return None;
        }
        let (sz, sxz) = (self.sz - curv * self.sxx, self.sxz - curv * self.sx3);
        let slope = (self.n * sxz - self.sx * sz) / den;
        let a = (sz - slope * self.sx) / self.n;
        let line = Line { slope, intercept: self.z0 + a - slope * self.x0, curv, xc: self.x0 };
        (line.slope.is_finite() && line.intercept.is_finite() && curv.is_finite()).then_some(line)
    }

    fn line(&self) -> Option<Line> {
        if !(self.curved && self.span >= CURVE_MIN_SPAN_MM && self.n >= CURVE_MIN_POINTS as f64) {
            return self.line_with(0.0);
        }
        let mut a = [[0.0; MAX_BASIS]; MAX_BASIS];
        let mut b = [0.0; MAX_BASIS];
        let m = [[self.n, self.sx, self.sxx], [self.sx, self.sxx, self.sx3], [self.sxx, self.sx3, self.sx4]];
        for (row, mr) in a.iter_mut().zip(m) {
            for (v, mv) in row.iter_mut().zip(mr) {
                *v = mv;
            }
        }
        b[0] = self.sz;
        b[1] = self.sxz;
        b[2] = self.sxxz;
        let curv = solve(&mut a, &mut b, 3).map_or(0.0, |c| c[2]).clamp(-MAX_WALL_CURV, MAX_WALL_CURV);
        self.line_with(curv).or_else(|| self.line_with(0.0))
    }
}

/// Hard trimming: weight 0 for residuals beyond `thr`, 1 otherwise. Returns
/// whether any weight changed, i.e. whether the fit needs another round.
fn trim_weights(res: &[f64], thr: f64, w: &mut [f64]) -> bool {
    let mut changed = false;
    for (r, wi) in res.iter().zip(w.iter_mut()) {
        let nw = if r.abs() > thr { 0.0 } else { 1.0 };
        changed |= nw != *wi;
        *wi = nw;
    }
    changed
}

/// The robust seed: of the windows of [`ROBUST_SEED_MM`] (and at least
/// `seed_points` points) starting every [`SEED_STEP_MM`] within
/// [`SEED_SEARCH_MM`] of `start`, the one whose points lie closest (rms) to
/// their LMedS line, so that spatter at the very end of the view does not
/// tilt the plate line.
/// Returns the window's first and one-past-last index and its line.
fn robust_seed(pts: &[[f64; 2]], start: usize, seed_points: usize) -> Option<(usize, usize, Line)> {
    let x0 = pts.get(start)?[0];
    let mut best: Option<(f64, usize, usize, Line)> = None;
    let mut offset = 0.0;
    while offset <= SEED_SEARCH_MM {
        let a = start + pts.iter().skip(start).take_while(|q| q[0] < x0 + offset).count();
        let xa = pts.get(a)?[0];
        let span = pts.iter().skip(a).take_while(|q| q[0] - xa < ROBUST_SEED_MM).count();
        let b = a + span.max(seed_points);
        if let Some(win) = pts.get(a..b)
            && let Some((_, line)) = lmeds(win)
        {
            // Rank by the plain rms about the line: spatter in a window shows there.
            let score = win.iter().map(|q| (q[1] - line.at(q[0])).powi(2)).sum::<f64>() / win.len() as f64;
            if best.is_none_or(|t| score < t.0) {
                best = Some((score, a, b, line));
            }
        }
        offset += SEED_STEP_MM;
    }
    best.map(|(_, a, b, line)| (a, b, line))
}

/// Least-median-of-squares line (breakdown 50 %): of the lines through pairs of
/// points (at most [`LMEDS_PAIRS`] pairs, evenly spread), the one with the
/// smallest median squared residual (over at most [`LMEDS_EVAL_POINTS`] points),
/// then refitted by least squares on the points within [`LMEDS_INLIER_K`] robust
/// σ of it.
fn lmeds(pts: &[[f64; 2]]) -> Option<(f64, Line)> {
    let n = pts.len();
    let stride = (n * n / 2).div_ceil(LMEDS_PAIRS).max(1);
    let eval_step = n.div_ceil(LMEDS_EVAL_POINTS).max(1);
    let mut res = Vec::with_capacity(n);
    let mut best: Option<(f64, Line)> = None;
    let mut k = 0usize;
    for (i, a) in pts.iter().enumerate() {
        for b in pts.iter().skip(i + 1) {
            k += 1;
            let dx = b[0] - a[0];
            if !k.is_multiple_of(stride) || !(dx.abs() > 1e-12) {
                continue;
            }
            let slope = (b[1] - a[1]) / dx;
            let line = Line::straight(slope, a[1] - slope * a[0]);
            res.clear();
            res.extend(pts.iter().step_by(eval_step).map(|q| (q[1] - line.at(q[0])).powi(2)));
            if let Some(m) = crate::stats::median(&mut res)
                && best.is_none_or(|b| m < b.0)
            {
                best = Some((m, line));
            }
        }
    }
    let (med, line) = best?;
    let thr = LMEDS_INLIER_K * crate::stats::MAD_TO_SIGMA * med.sqrt();
    let mut run = Running::new(*pts.first()?, false);
    for q in pts {
        if (q[1] - line.at(q[0])).abs() <= thr {
            run.add(*q);
        }
    }
    Some((med, run.line().unwrap_or(line)))
}

/// Robust noise σ of z from the residual of each point against the chord of its
/// neighbours (normalised to unit variance), via the median absolute value.
fn noise_sigma(pts: &[[f64; 2]]) -> f64 {
    let mut r: Vec<f64> = pts
        .windows(3)
        .filter_map(|w| {
            let (a, b, c) = (w.first()?, w.get(1)?, w.get(2)?);
            let span = c[0] - a[0];
            if !(span.abs() > 1e-12) {
                return None;
            }
            let wc = (b[0] - a[0]) / span;
            let wa = 1.0 - wc;
            let res = b[1] - (wa * a[1] + wc * c[1]);
            Some(res.abs() / (1.0 + wa * wa + wc * wc).sqrt())
        })
        .collect();
    crate::stats::median(&mut r).map_or(0.0, |m| crate::stats::MAD_TO_SIGMA * m)
}

/// Running median of z over `2 · MEDIAN_HALF + 1` samples.
fn median_smooth(v: &[f64]) -> Vec<f64> {
    let mut buf = Vec::with_capacity(2 * MEDIAN_HALF + 1);
    (0..v.len())
        .map(|i| {
            let lo = i.saturating_sub(MEDIAN_HALF);
            let hi = (i + MEDIAN_HALF + 1).min(v.len());
            buf.clear();
            buf.extend_from_slice(v.get(lo..hi).unwrap_or(&[]));
            crate::stats::median(&mut buf).unwrap_or(0.0)
        })
        .collect()
}

/// One region grown from `start` along `pts`.
struct Walk {
    /// Last inlier.
    last: usize,
    /// First point of the run of outliers that ended the region.
    brk: Option<usize>,
    /// The region's line at its end.
    line: Line,
    /// First points of the bumps skipped (robust only), in order.
    skips: Vec<usize>,
}

/// Grows a region from `start`: seed line on `seed_points` points, then on while
/// `|d_i| < tau`, refitting on every inlier, until `break_run` outliers in a row.
/// Robust: a robust seed ([`robust_seed`]) and bumps skipped ([`bump_return`]).
/// `curved` (robust only): the region's model gains a curvature term once it spans
/// [`CURVE_MIN_SPAN_MM`] (a curved wall).
fn walk(pts: &[[f64; 2]], start: usize, p: &ProfileParams, tau: f64, robust: bool, curved: bool) -> Result<Walk> {
    let too_few = || FeatureError::not_found("weld", "too few points left for a region seed");
    if !robust {
        let seed = pts.get(start..start + p.seed_points).ok_or_else(too_few)?;
        let line = fit_line(seed)
            .map(|l| Line::straight(l.slope, l.intercept))
            .ok_or_else(|| FeatureError::not_found("weld", "seed points of a region are degenerate"))?;
        return Ok(grow(pts, (start, start + p.seed_points), line, p, tau, false, false));
    }
    let (seed_start, seed_end, line0) = robust_seed(pts, start, p.seed_points).ok_or_else(too_few)?;
    Ok(grow(pts, (seed_start, seed_end), line0, p, tau, true, curved))
}

/// One region growth: the seed `pts[seed_start..seed_end]` (robust: its inliers
/// of `line0`), then the walk from `seed_end`.
fn grow(
    pts: &[[f64; 2]],
    (seed_start, seed_end): (usize, usize),
    line0: Line,
    p: &ProfileParams,
    tau: f64,
    robust: bool,
    curved: bool,
) -> Walk {
    let seed = pts.get(seed_start..seed_end).unwrap_or(&[]);
    let mut run = Running::new(seed.first().copied().unwrap_or([0.0, 0.0]), curved);
    let mut last = seed_start;
    for (k, q) in seed.iter().enumerate() {
        if !robust || (q[1] - line0.at(q[0])).abs() < tau {
            run.add(*q);
            last = seed_start + k;
        }
    }
    let mut line = run.line().unwrap_or(line0);
    let mut skips = Vec::new();
    let (mut i, mut outliers, mut run_start) = (seed_end, 0usize, seed_end);
    while let Some(q) = pts.get(i) {
        if (q[1] - line.at(q[0])).abs() < tau {
            run.add(*q);
            line = run.line().unwrap_or(line);
            last = i;
            outliers = 0;
            i += 1;
            continue;
        }
        if outliers == 0 {
            run_start = i;
        }
        outliers += 1;
        if outliers >= p.break_run {
            if robust && let Some(j) = bump_return(pts, &line, run_start, tau, p.break_run) {
                skips.push(run_start);
                outliers = 0;
                i = j;
                continue;
            }
            return Walk { last, brk: Some(run_start), line, skips };
        }
        i += 1;
    }
    Walk { last, brk: None, line, skips }
}

/// Where the points come back to `line` after an outlier run at `from`: the
/// first of at least `need` inliers spanning [`BUMP_RETURN_MM`], found before
/// the outliers reach [`BUMP_MAX_MM`]; `None` when they do not come back or
/// when an outlier lies beyond the line (a bump is material added on top).
fn bump_return(pts: &[[f64; 2]], line: &Line, from: usize, tau: f64, need: usize) -> Option<usize> {
    let x0 = pts.get(from)?[0];
    let mut streak: Option<(usize, f64)> = None;
    let mut far_run = 0usize;
    for (k, q) in pts.iter().enumerate().skip(from) {
        let d = q[1] - line.at(q[0]);
        far_run = if d > tau { far_run + 1 } else { 0 };
        if far_run >= need.max(2) && streak.is_none() {
            // Farther than the line: a chamfer or groove, never added material.
            return None;
        }
        if d.abs() < tau {
            let (s, xs) = *streak.get_or_insert((k, q[0]));
            if k + 1 - s >= need.max(2) && q[0] - xs >= BUMP_RETURN_MM {
                // Back on the plate, not crossing the line on the way to the far side.
                let mut far = 0usize;
                for r in pts.iter().skip(s).take_while(|r| r[0] - xs <= BUMP_CONFIRM_MM) {
                    far = if r[1] - line.at(r[0]) > tau { far + 1 } else { 0 };
                    if far >= need {
                        return None;
                    }
                }
                return Some(s);
            }
        } else {
            streak = None;
            if q[0] - x0 > BUMP_MAX_MM {
                return None;
            }
        }
    }
    None
}

/// Zero weights for bumps (spatter) on a walked plate `pts[..=last]`: short runs
/// toward the sensor from `line` that come back to it (module doc).
fn mark_bumps(pts: &[[f64; 2]], walk_line: &Line, last: usize, sigma: f64, w: &mut [f64]) {
    // The walk's line leans toward the weld it overshot: refit robustly on the
    // plate short of the walk's end.
    let x_end = pts.get(last).map_or(0.0, |q| q[0]) - BUMP_GUARD_MM;
    let k_end = pts.iter().take(last + 1).take_while(|q| q[0] <= x_end).count();
    let robust = pts.get(..k_end).filter(|p| p.len() >= MIN_PLATE_FIT_POINTS).and_then(lmeds).map(|r| r.1);
    let line = &robust.unwrap_or(*walk_line);
    let hi_thr = (BUMP_SIGMA_K * sigma).max(BUMP_FLOOR_MM);
    let lo_thr = BUMP_EDGE_SIGMA_K * sigma;
    let d: Vec<f64> = pts.iter().take(last + 1).map(|q| line.at(q[0]) - q[1]).collect();
    let x = |k: usize| pts.get(k).map_or(0.0, |q| q[0]);
    let mut k = 0;
    while k < d.len() {
        if d.get(k).is_none_or(|&v| v <= hi_thr) {
            k += 1;
            continue;
        }
        let core_end = k + d.iter().skip(k).take_while(|&&v| v > hi_thr).count();
        let mut a = k;
        while a > 0 && d.get(a - 1).is_some_and(|&v| v > lo_thr) {
            a -= 1;
        }
        let mut b = core_end;
        while d.get(b).is_some_and(|&v| v > lo_thr) {
            b += 1;
        }
        let xb = x(b);
        let back: Vec<f64> = d
            .iter()
            .enumerate()
            .skip(b)
            .take_while(|(j, _)| *j < b + BUMP_RETURN_POINTS || x(*j) - xb <= BUMP_CONFIRM_MM)
            .map(|(_, v)| *v)
            .collect();
        let returns = if back.iter().filter(|v| v.abs() > hi_thr).count() <= 1 { back.len() } else { 0 };
        let core = d.get(a..b).map_or(0, |r| r.iter().filter(|&&v| v > hi_thr).count());
        let clear = x(last) - x(b.saturating_sub(1)) >= BUMP_GUARD_MM;
        if core >= BUMP_MIN_POINTS
            && clear
            && returns >= BUMP_RETURN_POINTS
            && x(b.saturating_sub(1)) - x(a) <= BUMP_MAX_MM
        {
            let (xa, xb) = (x(a) - BUMP_MARGIN_MM, x(b.saturating_sub(1)) + BUMP_MARGIN_MM);
            for (q, wi) in pts.iter().zip(w.iter_mut()) {
                if q[0] >= xa && q[0] <= xb {
                    *wi = 0.0;
                }
            }
        }
        k = b.max(k + 1);
    }
}

fn no_weld(why: impl Into<String>) -> FeatureError {
    FeatureError::not_found("weld", why)
}

/// Unit direction of the chord `p1 → p2` and its normal toward the sensor (−z).
fn chord_frame(p1: [f64; 2], p2: [f64; 2]) -> Option<([f64; 2], [f64; 2], f64)> {
    let (dx, dz) = (p2[0] - p1[0], p2[1] - p1[1]);
    let w = (dx * dx + dz * dz).sqrt();
    if !(w > 1e-12) {
        return None;
    }
    let u = [dx / w, dz / w];
    let n = if u[0] >= 0.0 { [u[1], -u[0]] } else { [-u[1], u[0]] };
    Some((u, n, w))
}

fn dot(a: [f64; 2], b: [f64; 2]) -> f64 {
    a[0] * b[0] + a[1] * b[1]
}

fn sub(a: [f64; 2], b: [f64; 2]) -> [f64; 2] {
    [a[0] - b[0], a[1] - b[1]]
}

fn region(index: &[usize], first: usize, last: usize, line: Line) -> RegionFit {
    let at = |k: usize| index.get(k).copied().unwrap_or(0);
    RegionFit { first: at(first), last: at(last), slope: line.slope, intercept: line.intercept }
}

/// The paper's procedure (§3.2–3.3).
fn paper(pts: &[[f64; 2]], index: &[usize], p: &ProfileParams) -> Result<ProfileSegmentation> {
    let n = pts.len();
    let rev: Vec<[f64; 2]> = pts.iter().rev().copied().collect();
    let flat = || no_weld("plane A/B covers the whole profile (no region break)");
    let a = walk(pts, 0, p, p.ds_mm, false, false)?;
    let c = walk(pts, a.brk.ok_or_else(flat)?, p, p.ds_mm, false, false)?;
    let b = walk(&rev, 0, p, p.ds_mm, false, false)?;
    let d = walk(&rev, b.brk.ok_or_else(flat)?, p, p.ds_mm, false, false)?;
    if c.brk.is_none() || d.brk.is_none() {
        return Err(no_weld("bevel C/D covers the rest of the profile (no weld break)"));
    }
    let s = c.last;
    let e = n - 1 - d.last;
    if e < s + MIN_WELD_POINTS - 1 {
        return Err(no_weld("the regions grown from both ends overlap"));
    }
    let weld = pts.get(s..=e).ok_or_else(|| no_weld("empty weld"))?;
    let (p1, p2) =
        (*weld.first().ok_or_else(|| no_weld("empty weld"))?, *weld.last().ok_or_else(|| no_weld("empty weld"))?);
    let (_, nrm, width) = chord_frame(p1, p2).ok_or_else(|| no_weld("weld start and end coincide"))?;
    let (height, crest) = weld
        .iter()
        .map(|q| (dot(sub(*q, p1), nrm), *q))
        .fold((f64::NEG_INFINITY, p1), |acc, v| if v.0 > acc.0 { v } else { acc });
    if !(height > 0.0) {
        return Err(no_weld("no weld point lies above the start–end line"));
    }
    let ri = |k: usize| n - 1 - k;
    Ok(ProfileSegmentation {
        start_mm: p1,
        end_mm: p2,
        width_mm: width,
        height_mm: height,
        a: region(index, 0, a.last, a.line),
        c: Some(region(index, a.brk.unwrap_or(0), c.last, c.line)),
        d: Some(region(index, ri(d.last), ri(b.brk.unwrap_or(0)), d.line)),
        b: region(index, ri(b.last), n - 1, b.line),
        crest_mm: crest,
    })
}

/// Number of columns of the hinge basis at most: 1, x, bevel hinge, weld powers.
const MAX_BASIS: usize = 3 + WELD_DEGREE;

/// Continuous piecewise model on one side: plate line, optional bevel line from
/// `t1`, weld polynomial from `t2`, in scaled coordinates.
#[derive(Debug, Clone, Copy)]
struct Hinge {
    coef: [f64; MAX_BASIS],
    sse: f64,
    t1: Option<f64>,
    t2: f64,
}

/// Weights of a window's points and their running sums
/// `[Σw, Σwx, Σwx², Σwz, Σwxz, Σwz², n]` (scaled x, centred z) before each point.
struct Weights {
    w: Vec<f64>,
    cum: Vec<[f64; 7]>,
    /// Whether x never decreases (the running sums may then be used).
    sorted: bool,
}

/// Normalisation of one side's window.
struct Window<'a> {
    pts: &'a [[f64; 2]],
    deg: usize,
    xs: Vec<f64>,
    xr: f64,
    zr: f64,
    scale: f64,
}

impl<'a> Window<'a> {
    fn new(pts: &'a [[f64; 2]], deg: usize) -> Option<Self> {
        let n = pts.len() as f64;
        if pts.is_empty() {
            return None;
        }
        let xr = pts.iter().map(|q| q[0]).sum::<f64>() / n;
        let zr = pts.iter().map(|q| q[1]).sum::<f64>() / n;
        let (lo, hi) = pts.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), q| (a.min(q[0]), b.max(q[0])));
        let scale = hi - lo;
        (scale > 1e-9).then(|| Self {
            pts,
            deg: deg.clamp(1, WELD_DEGREE),
            xs: pts.iter().map(|q| q[0]).collect(),
            xr,
            zr,
            scale,
        })
    }

    fn basis(&self, x: f64, t1: Option<f64>, t2: f64, out: &mut [f64; MAX_BASIS]) -> usize {
        let mut k = 0;
        let mut put = |v: f64| {
            if let Some(o) = out.get_mut(k) {
                *o = v;
                k += 1;
            }
        };
        put(1.0);
        put((x - self.xr) / self.scale);
        if let Some(t) = t1 {
            put(((x - t) / self.scale).max(0.0));
        }
        let h = ((x - t2) / self.scale).max(0.0);
        let mut hp = h;
        for _ in 0..self.deg {
            put(hp);
            hp *= h;
        }
        k
    }

    /// Knots must leave enough samples on the plate and on the weld.
    fn knot_range(&self) -> Option<(f64, f64)> {
        let m = self.pts.len();
        if m < MIN_PLATE_FIT_POINTS + self.deg + 3 {
            return None;
        }
        Some((*self.xs.get(MIN_PLATE_FIT_POINTS - 1)?, *self.xs.get(m - self.deg - 2)?))
    }

    fn eval(&self, h: &Hinge, x: f64) -> f64 {
        let mut b = [0.0; MAX_BASIS];
        let m = self.basis(x, h.t1, h.t2, &mut b);
        self.zr + b.iter().zip(h.coef.iter()).take(m).map(|(a, c)| a * c).sum::<f64>()
    }

    /// Weighted least squares of the hinge model with knots `t1`, `t2`, with
    /// the weld bending away from the sensor at the toe (a meniscus, z'' ≥ 0):
    /// a negative quadratic (then cubic) weld coefficient is fixed at zero.
    fn fit(&self, w: &Weights, t1: Option<f64>, t2: f64) -> Option<Hinge> {
        let quad = if t1.is_some() { 4 } else { 3 };
        let mut keep = [true; MAX_BASIS];
        let mut h = self.fit_masked(w, t1, t2, &keep)?;
        for k in quad..(quad + self.deg - 1).min(MAX_BASIS) {
            if h.coef.get(k).is_some_and(|&c| c < 0.0) {
                if let Some(v) = keep.get_mut(k) {
                    *v = false;
                }
                h = self.fit_masked(w, t1, t2, &keep)?;
            } else {
                break;
            }
        }
        Some(h)
    }

    /// Weights for this window's points, with running sums for [`Window::fit`].
    fn weights(&self, w: Vec<f64>) -> Weights {
        let mut cum = Vec::with_capacity(self.pts.len() + 1);
        let mut acc = [0.0; 7];
        cum.push(acc);
        for (q, &wi) in self.pts.iter().zip(&w) {
            if wi > 0.0 {
                let (x, z) = ((q[0] - self.xr) / self.scale, q[1] - self.zr);
                for (a, v) in acc.iter_mut().zip([wi, wi * x, wi * x * x, wi * z, wi * x * z, wi * z * z, 1.0]) {
                    *a += v;
                }
            }
            cum.push(acc);
        }
        let sorted = self.xs.windows(2).all(|p| p.first() <= p.get(1));
        Weights { w, cum, sorted }
    }

    /// Weighted least squares with the basis columns flagged in `keep`. The
    /// points before the first knot only see the plate line: their sums come
    /// from the running sums, the rest are accumulated one by one.
    fn fit_masked(&self, wt: &Weights, t1: Option<f64>, t2: f64, keep: &[bool; MAX_BASIS]) -> Option<Hinge> {
        let first = t1.map_or(t2, |t| t.min(t2));
        let k0 = if wt.sorted { self.xs.partition_point(|&x| x < first) } else { 0 };
        let c = wt.cum.get(k0).copied().unwrap_or([0.0; 7]);
        let mut ata = [[0.0; MAX_BASIS]; MAX_BASIS];
        let mut atb = [0.0; MAX_BASIS];
        ata[0][0] = c[0];
        ata[0][1] = c[1];
        ata[1][0] = c[1];
        ata[1][1] = c[2];
        atb[0] = c[3];
        atb[1] = c[4];
        let mut used = c[6] as usize;
        let mut full = [0.0; MAX_BASIS];
        let mut b = [0.0; MAX_BASIS];
        let mut cols = [0usize; MAX_BASIS];
        let mut m = 2;
        let rest = self.pts.iter().zip(&wt.w).skip(k0);
        for (q, &wi) in rest {
            if !(wi > 0.0) {
                continue;
            }
            used += 1;
            let mf = self.basis(q[0], t1, t2, &mut full);
            m = 0;
            for (k, v) in full.iter().enumerate().take(mf) {
                if keep.get(k).copied().unwrap_or(false)
                    && let (Some(bm), Some(cm)) = (b.get_mut(m), cols.get_mut(m))
                {
                    *bm = *v;
                    *cm = k;
                    m += 1;
                }
            }
            let z = q[1] - self.zr;
            for (r, row) in ata.iter_mut().enumerate().take(m) {
                let br = b.get(r).copied().unwrap_or(0.0) * wi;
                if let Some(v) = atb.get_mut(r) {
                    *v += br * z;
                }
                for (cc, v) in row.iter_mut().enumerate().take(m) {
                    *v += br * b.get(cc).copied().unwrap_or(0.0);
                }
            }
        }
        if m <= 2 || used < m + 1 {
            return None;
        }
        let atb0 = atb;
        let sol = solve(&mut ata, &mut atb, m)?;
        let mut coef = [0.0; MAX_BASIS];
        for (v, &k) in sol.iter().zip(cols.iter()).take(m) {
            if let Some(cf) = coef.get_mut(k) {
                *cf = *v;
            }
        }
        // The residual sum of squares of the least-squares solution: Σwz² − solᵀ·Aᵀz.
        let zz = wt.cum.last().map_or(0.0, |t| t[5]);
        let fitted: f64 = sol.iter().zip(atb0.iter()).take(m).map(|(a, b)| a * b).sum();
        let h = Hinge { coef, sse: (zz - fitted).max(0.0), t1, t2 };
        h.sse.is_finite().then_some(h)
    }

    /// Slope dz/dx of the plate line and the slope changes at t1 (if any) and t2.
    fn slopes(&self, h: &Hinge) -> (f64, Option<f64>, f64) {
        let c = |k: usize| h.coef.get(k).copied().unwrap_or(0.0) / self.scale;
        match h.t1 {
            Some(_) => (c(1), Some(c(2)), c(3)),
            None => (c(1), None, c(2)),
        }
    }
}

/// Gaussian elimination with partial pivoting on the leading `m × m` block.
fn solve(a: &mut [[f64; MAX_BASIS]; MAX_BASIS], b: &mut [f64; MAX_BASIS], m: usize) -> Option<[f64; MAX_BASIS]> {
    let m = m.min(MAX_BASIS);
    let big = (0..m).map(|i| a[i][i].abs()).fold(0.0, f64::max);
    if !(big > 0.0) {
        return None;
    }
    for col in 0..m {
        let piv = (col..m).max_by(|&i, &j| a[i][col].abs().total_cmp(&a[j][col].abs()))?;
        if !(a[piv][col].abs() > big * 1e-13) {
            return None;
        }
        a.swap(col, piv);
        b.swap(col, piv);
        for r in col + 1..m {
            let f = a[r][col] / a[col][col];
            for cc in col..m {
                a[r][cc] -= f * a[col][cc];
            }
            b[r] -= f * b[col];
        }
    }
    let mut x = [0.0; MAX_BASIS];
    for r in (0..m).rev() {
        let s: f64 = (r + 1..m).map(|cc| a[r][cc] * x[cc]).sum();
        x[r] = (b[r] - s) / a[r][r];
    }
    x.iter().all(|v| v.is_finite()).then_some(x)
}

/// Minimises `f` over `(lo, hi)`: at every candidate, then by golden section
/// between the neighbours of the best candidate.
fn minimize(cands: &[f64], lo: f64, hi: f64, f: &dyn Fn(f64) -> Option<f64>) -> Option<(f64, f64)> {
    let inside: Vec<f64> = cands.iter().copied().filter(|&t| t > lo && t < hi).collect();
    // Every `stride`-th candidate first, then all of them next to the best.
    let stride = inside.len().div_ceil(SCAN_CANDIDATES).max(1);
    let mut best: Option<(usize, f64, f64)> = None;
    let try_at = |k: usize, best: &mut Option<(usize, f64, f64)>| {
        if let Some(&t) = inside.get(k)
            && let Some(v) = f(t)
            && best.is_none_or(|b| v < b.2)
        {
            *best = Some((k, t, v));
        }
    };
    for k in (0..inside.len()).step_by(stride) {
        try_at(k, &mut best);
    }
    if stride > 1
        && let Some((kb, _, _)) = best
    {
        for k in kb.saturating_sub(stride - 1)..(kb + stride).min(inside.len()) {
            try_at(k, &mut best);
        }
    }
    let (mut a, mut b, t_best, v_best) = match best {
        Some((k, t, v)) => (
            if k == 0 { lo } else { inside.get(k - 1).copied().unwrap_or(lo) },
            inside.get(k + 1).copied().unwrap_or(hi),
            t,
            v,
        ),
        None if hi > lo && inside.is_empty() => (lo, hi, 0.5 * (lo + hi), f(0.5 * (lo + hi))?),
        None => return None,
    };
    let g = |t: f64| f(t).unwrap_or(f64::INFINITY);
    let phi = 0.5 * (5f64.sqrt() - 1.0);
    let (mut c, mut d) = (b - phi * (b - a), a + phi * (b - a));
    let (mut fc, mut fd) = (g(c), g(d));
    for _ in 0..GOLDEN_ITERS {
        if fc < fd {
            b = d;
            d = c;
            fd = fc;
            c = b - phi * (b - a);
            fc = g(c);
        } else {
            a = c;
            c = d;
            fc = fd;
            d = a + phi * (b - a);
            fd = g(d);
        }
    }
    let (t, v) = if fc < fd { (c, fc) } else { (d, fd) };
    Some(if v < v_best { (t, v) } else { (t_best, v_best) })
}

/// The refined fit of one side.
struct Side {
    /// Weld toe (the last knot) on the model.
    toe: [f64; 2],
    /// Plate line next to the weld.
    plate: Line,
    /// Bevel: its start knot x and its line.
    bevel: Option<(f64, Line)>,
}

/// The model chosen for one side: single knot, or bevel with two knots.
struct Chosen {
    h: Hinge,
    bevel: bool,
}

/// One hinge fit of a side window with weights `w`: the best single knot, the
/// best pair of knots (coarse grid on a subsample, then coordinate descent),
/// and the bevel decision between them.
fn fit_window(win: &Window, w: &Weights) -> Option<Chosen> {
    let m = win.pts.len();
    let (lo, hi) = win.knot_range()?;
    let f0 = |t: f64| win.fit(w, None, t).map(|h| h.sse);
    let (t0, _) = minimize(&win.xs, lo, hi, &f0)?;
    let h0 = win.fit(w, None, t0)?;
    let single = Chosen { h: h0, bevel: false };
    // Coarse grid of knot pairs on a subsample.
    let step = m.div_ceil(GRID_POINTS).max(1);
    let sub_pts: Vec<[f64; 2]> = win.pts.iter().step_by(step).copied().collect();
    let Some(sub) = Window::new(&sub_pts, win.deg) else { return Some(single) };
    let sub_w = sub.weights(w.w.iter().step_by(step).copied().collect());
    let kstep = m.div_ceil(GRID_KNOTS).max(1);
    let knots: Vec<f64> = win.xs.iter().copied().filter(|&t| t > lo && t < hi).step_by(kstep).collect();
    let mut best: Option<(usize, usize, f64)> = None;
    for (i, &t1) in knots.iter().enumerate() {
        for (j, &t2) in knots.iter().enumerate().skip(i + 1) {
            if t2 - t1 < MIN_KNOT_GAP_MM {
                continue;
            }
            if let Some(h) = sub.fit(&sub_w, Some(t1), t2)
                && best.is_none_or(|b| h.sse < b.2)
            {
                best = Some((i, j, h.sse));
            }
        }
    }
    let Some((i, j, _)) = best else { return Some(single) };
    let near = |k: usize, off: isize| knots.get(k.saturating_add_signed(off)).copied();
    let (mut t1, mut t2) = (knots.get(i).copied()?, knots.get(j).copied()?);
    let (b1, b2) = (
        (near(i, -2).unwrap_or(lo).max(lo), near(i, 2).unwrap_or(hi)),
        (near(j, -2).unwrap_or(lo), near(j, 2).unwrap_or(hi).min(hi)),
    );
    let mut cur = win.fit(w, Some(t1), t2).map_or(f64::INFINITY, |h| h.sse);
    for _ in 0..MAX_DESCENT_ROUNDS {
        let before = cur;
        let f1 = |t: f64| win.fit(w, Some(t), t2).map(|h| h.sse);
        if let Some((t, v)) = minimize(&win.xs, b1.0.max(lo), b1.1.min(t2 - MIN_KNOT_GAP_MM), &f1)
            && v < cur
        {
            (t1, cur) = (t, v);
        }
        let f2 = |t: f64| win.fit(w, Some(t1), t).map(|h| h.sse);
        if let Some((t, v)) = minimize(&win.xs, b2.0.max(t1 + MIN_KNOT_GAP_MM), b2.1.min(hi), &f2)
            && v < cur
        {
            (t2, cur) = (t, v);
        }
        if !(cur < before * (1.0 - 1e-9)) {
            break;
        }
    }
    let Some(h1) = win.fit(w, Some(t1), t2) else { return Some(single) };
    let used = w.w.iter().filter(|v| **v > 0.0).count() as f64;
    let (sa, dc, de) = win.slopes(&h1);
    let sc = sa + dc.unwrap_or(0.0);
    let se = sc + de;
    let kink = |s0: f64, s1: f64| (s1.atan() - s0.atan()).to_degrees();
    let dof = (used - MAX_BASIS as f64).max(1.0);
    let var1 = (h1.sse / dof).max(SIGMA_FLOOR_MM * SIGMA_FLOOR_MM);
    let f_ratio = (h0.sse - h1.sse) / 2.0 / var1;
    let (zc1, zc2) = (win.eval(&h1, t1), win.eval(&h1, t2));
    let len = ((t2 - t1).powi(2) + (zc2 - zc1).powi(2)).sqrt();
    let on_bevel = win.xs.iter().zip(&w.w).filter(|(x, wi)| **x > t1 && **x < t2 && **wi > 0.0).count();
    // Height h = -z: the chamfer bends down (+dz/dx), the weld bends up (−dz/dx).
    let is_bevel = f_ratio >= BEVEL_F_MIN
        && kink(sa, sc) >= MIN_KINK_DEG
        && kink(sc, se) <= -MIN_KINK_DEG
        && len >= MIN_BEVEL_MM
        && on_bevel >= MIN_BEVEL_POINTS;
    Some(if is_bevel { Chosen { h: h1, bevel: true } } else { single })
}

/// Weights that drop isolated spikes: points farther than `thr` from the
/// running median of their neighbours.
fn despike(pts: &[[f64; 2]], thr: f64) -> Vec<f64> {
    let zs: Vec<f64> = pts.iter().map(|q| q[1]).collect();
    let zm = median_smooth(&zs);
    zs.iter().zip(&zm).map(|(z, m)| if (z - m).abs() > thr { 0.0 } else { 1.0 }).collect()
}

/// Refines the knots of a model near `t1`/`t2`, each within `r`.
fn refine(win: &Window, w: &Weights, t1: Option<f64>, t2: f64, r: f64) -> Option<Hinge> {
    let (lo, hi) = win.knot_range()?;
    let Some(mut t1) = t1 else {
        let f = |t: f64| win.fit(w, None, t).map(|h| h.sse);
        let (t, _) = minimize(&win.xs, (t2 - r).max(lo), (t2 + r).min(hi), &f)?;
        return win.fit(w, None, t);
    };
    let mut t2 = t2;
    let (c1, c2) = (t1, t2);
    let mut cur = win.fit(w, Some(t1), t2).map_or(f64::INFINITY, |h| h.sse);
    for _ in 0..MAX_DESCENT_ROUNDS {
        let before = cur;
        let f1 = |t: f64| win.fit(w, Some(t), t2).map(|h| h.sse);
        if let Some((t, v)) = minimize(&win.xs, (c1 - r).max(lo), (c1 + r).min(t2 - MIN_KNOT_GAP_MM), &f1)
            && v < cur
        {
            (t1, cur) = (t, v);
        }
        let f2 = |t: f64| win.fit(w, Some(t1), t).map(|h| h.sse);
        if let Some((t, v)) = minimize(&win.xs, (c2 - r).max(t1 + MIN_KNOT_GAP_MM), (c2 + r).min(hi), &f2)
            && v < cur
        {
            (t2, cur) = (t, v);
        }
        if !(cur < before * (1.0 - 1e-9)) {
            break;
        }
    }
    win.fit(w, Some(t1), t2)
}

/// Hinge fit of one side: `pts` ordered from the plate toward the crest (the
/// last point), x increasing; `bumps` zero-weights spatter. Pass 1 decides
/// whether there is a bevel and locates the knots; pass 2 trims the outliers of
/// that model and refines the knots near the first ones.
fn fit_side(pts: &[[f64; 2]], bumps: &[f64], sigma: f64) -> Option<Side> {
    let win = Window::new(pts, WELD_DEGREE)?;
    let mut w = despike(pts, (DESPIKE_SIGMA_K * sigma).max(DESPIKE_FLOOR_MM));
    for (wi, b) in w.iter_mut().zip(bumps) {
        *wi *= b;
    }
    let w = win.weights(w);
    let pass1 = fit_window(&win, &w)?;
    let toe1 = pass1.h.t2;
    let thr = (TRIM_K * sigma).max(TRIM_FLOOR_MM);
    let w2: Vec<f64> = pts
        .iter()
        .zip(&w.w)
        .map(|(q, wi)| if (q[1] - win.eval(&pass1.h, q[0])).abs() > thr { 0.0 } else { *wi })
        .collect();
    let t1 = if pass1.bevel { pass1.h.t1 } else { None };
    let refined = refine(&win, &win.weights(w2), t1, toe1, REFINE_RADIUS_MM).map(|h| side_of(&win, &h));
    refined.or_else(|| Some(side_of(&win, &pass1.h)))
}

/// The side's toe, plate line and bevel from a fitted hinge.
fn side_of(win: &Window, h: &Hinge) -> Side {
    let slope = win.slopes(h).0;
    let z0 = win.eval(h, win.xr);
    let plate = Line::straight(slope, z0 - slope * win.xr);
    let toe = [h.t2, win.eval(h, h.t2)];
    let bevel = h.t1.map(|t1| {
        let z1 = win.eval(h, t1);
        let sc = (toe[1] - z1) / (toe[0] - t1);
        (t1, Line::straight(sc, z1 - sc * t1))
    });
    Side { toe, plate, bevel }
}

/// Start of the refined window: [`PLATE_WINDOW_MM`] before the coarse break, or
/// before a bump skipped just ahead of it.
fn window_start(pts: &[[f64; 2]], walk: &Walk, brk: usize) -> usize {
    let xb = |k: usize| pts.get(k).map_or(0.0, |q| q[0]);
    let mut anchor = xb(brk);
    for &s in walk.skips.iter().rev() {
        if anchor - xb(s) <= PLATE_WINDOW_MM + BUMP_MAX_MM {
            anchor = anchor.min(xb(s));
        } else {
            break;
        }
    }
    pts.iter().position(|q| q[0] >= anchor - PLATE_WINDOW_MM).unwrap_or(0)
}

/// The weld height as the maximum of a local polynomial around the crest, in the
/// frame of the start–end line; returns the height and the crest point.
fn crest_fit(pts: &[[f64; 2]], p1: [f64; 2], p2: [f64; 2]) -> Option<(f64, [f64; 2])> {
    let (u, nrm, width) = chord_frame(p1, p2)?;
    let sv: Vec<[f64; 2]> = pts
        .iter()
        .filter(|q| q[0] > p1[0] && q[0] < p2[0])
        .map(|q| {
            let r = sub(*q, p1);
            [dot(r, u), dot(r, nrm)]
        })
        .collect();
    let vs: Vec<f64> = sv.iter().map(|q| q[1]).collect();
    let smooth = median_smooth(&vs);
    let (k, v_med) = smooth.iter().copied().enumerate().max_by(|a, b| a.1.total_cmp(&b.1))?;
    let mut sc = sv.get(k)?[0];
    let mut best = (v_med, sc);
    let hw = (CREST_WINDOW_FRAC * width).max(CREST_WINDOW_MIN_MM);
    for _ in 0..2 {
        let local: Vec<[f64; 2]> = sv.iter().copied().filter(|q| (q[0] - sc).abs() <= hw).collect();
        if local.len() < CREST_DEGREE + 3 {
            break;
        }
        let mut w = vec![1.0; local.len()];
        let mut poly = fit_polynomial(&local, None, CREST_DEGREE)?;
        for _ in 0..2 {
            let res: Vec<f64> = local.iter().map(|q| q[1] - poly.at(q[0])).collect();
            let mut abs: Vec<f64> = res.iter().map(|r| r.abs()).collect();
            let thr = (TRIM_K * crate::stats::MAD_TO_SIGMA * crate::stats::median(&mut abs).unwrap_or(0.0))
                .max(TRIM_FLOOR_MM);
            if !trim_weights(&res, thr, &mut w) {
                break;
            }
            poly = fit_polynomial(&local, Some(&w), CREST_DEGREE)?;
        }
        let (a, b) = local.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), q| (a.min(q[0]), b.max(q[0])));
        let steps = 64;
        let (mut s_best, mut v_best) = (a, poly.at(a));
        for i in 1..=steps {
            let s = a + (b - a) * i as f64 / steps as f64;
            let v = poly.at(s);
            if v > v_best {
                (s_best, v_best) = (s, v);
            }
        }
        let f = |s: f64| Some(-poly.at(s));
        let step = (b - a) / steps as f64;
        if let Some((s, nv)) = minimize(&[s_best], (s_best - step).max(a), (s_best + step).min(b), &f)
            && -nv >= v_best
        {
            (s_best, v_best) = (s, -nv);
        }
        best = (v_best, s_best);
        sc = s_best;
    }
    let (v, s) = best;
    Some((v, [p1[0] + s * u[0] + v * nrm[0], p1[1] + s * u[1] + v * nrm[1]]))
}

/// The hull of `pts` (sorted by x) on the far side from the sensor (largest z):
/// the surface below the weld cap, in order of x.
fn far_hull(pts: &[[f64; 2]]) -> Vec<[f64; 2]> {
    let mut hull: Vec<[f64; 2]> = Vec::with_capacity(pts.len());
    for &q in pts {
        while let [.., o, a] = hull[..] {
            let cross = (a[0] - o[0]) * (q[1] - o[1]) - (a[1] - o[1]) * (q[0] - o[0]);
            if cross >= 0.0 {
                hull.pop();
            } else {
                break;
            }
        }
        hull.push(q);
    }
    hull
}

/// z of the hull polyline at `x`; `None` outside it.
fn hull_at(hull: &[[f64; 2]], x: f64) -> Option<f64> {
    hull.windows(2).find_map(|w| {
        let (a, b) = (w.first()?, w.get(1)?);
        if x < a[0] || x > b[0] {
            return None;
        }
        let span = b[0] - a[0];
        Some(if span > 1e-12 { a[1] + (b[1] - a[1]) * (x - a[0]) / span } else { a[1].max(b[1]) })
    })
}

/// The wall under the weld, `z += curv · (x − xc)²`: from the plates of a first
/// coarse walk whose regions may curve, a least-squares fit of one line per plate
/// plus a curvature term shared by both (trimmed of outliers); `None` when the
/// walk fails or the curvature is not significant ([`CURVE_T_MIN`]).
fn wall_curvature(pts: &[[f64; 2]], p: &ProfileParams, tau: f64, sigma: f64) -> Option<(f64, f64)> {
    let n = pts.len();
    let mir: Vec<[f64; 2]> = pts.iter().rev().map(|q| [-q[0], q[1]]).collect();
    let wa = walk(pts, 0, p, tau, true, true).ok()?;
    let wb = walk(&mir, 0, p, tau, true, true).ok()?;
    let (la, lb) = (wa.last, n.checked_sub(1 + wb.last)?);
    if lb <= la + 1 {
        return None;
    }
    let (x_first, x_last) = (pts.first()?[0], pts.last()?[0]);
    let (xa, xb) = (pts.get(la)?[0] - CURVE_GUARD_MM, pts.get(lb)?[0] + CURVE_GUARD_MM);
    let use_a = xa - x_first >= CURVE_PLATE_MIN_MM;
    let use_b = x_last - xb >= CURVE_PLATE_MIN_MM;
    if !((use_a && xa - x_first >= CURVE_MIN_SPAN_MM) || (use_b && x_last - xb >= CURVE_MIN_SPAN_MM)) {
        return None;
    }
    let xc = 0.5 * (x_first + x_last);
    let scale = (0.5 * (x_last - x_first)).max(1e-6);
    // Columns: [A, A·x, B, B·x, x²], the unused plate's left out.
    let rows: Vec<([f64; 5], f64)> = pts
        .iter()
        .filter_map(|q| {
            let x = (q[0] - xc) / scale;
            let side = if use_a && q[0] <= xa && q[0] >= x_first {
                0
            } else if use_b && q[0] >= xb {
                1
            } else {
                return None;
            };
            let mut r = [0.0; 5];
            let (c0, c1) = if side == 0 { (0, 1) } else { (2, 3) };
            if let Some(v) = r.get_mut(c0) {
                *v = 1.0;
            }
            if let Some(v) = r.get_mut(c1) {
                *v = x;
            }
            r[4] = x * x;
            Some((r, q[1] - pts.get(la).map_or(0.0, |a| a[1])))
        })
        .collect();
    let cols: Vec<usize> = [(0, use_a), (1, use_a), (2, use_b), (3, use_b), (4, true)]
        .iter()
        .filter_map(|&(c, u)| u.then_some(c))
        .collect();
    let m = cols.len();
    let mut w = vec![1.0; rows.len()];
    let thr = CURVE_TRIM_K * sigma.max(SIGMA_FLOOR_MM);
    let mut result = None;
    for _ in 0..=CURVE_TRIM_ROUNDS {
        let mut ata = [[0.0; MAX_BASIS]; MAX_BASIS];
        let mut atb = [0.0; MAX_BASIS];
        let mut used = 0usize;
        for ((r, z), &wi) in rows.iter().zip(&w) {
            if !(wi > 0.0) {
                continue;
            }
            used += 1;
            for (i, &ci) in cols.iter().enumerate() {
                let ri = r.get(ci).copied().unwrap_or(0.0);
                if let Some(v) = atb.get_mut(i) {
                    *v += ri * z;
                }
                for (j, &cj) in cols.iter().enumerate() {
                    if let Some(v) = ata.get_mut(i).and_then(|row| row.get_mut(j)) {
                        *v += ri * r.get(cj).copied().unwrap_or(0.0);
                    }
                }
            }
        }
        if used < m + CURVE_MIN_POINTS {
            return None;
        }
        let mut unit = [0.0; MAX_BASIS];
        if let Some(u) = unit.get_mut(m - 1) {
            *u = 1.0;
        }
        let mut ata2 = ata;
        let sol = solve(&mut ata, &mut atb, m)?;
        let inv = solve(&mut ata2, &mut unit, m)?;
        let at = |r: &[f64; 5]| {
            cols.iter()
                .enumerate()
                .map(|(i, &c)| sol.get(i).copied().unwrap_or(0.0) * r.get(c).copied().unwrap_or(0.0))
                .sum::<f64>()
        };
        let res: Vec<f64> = rows.iter().map(|(r, z)| z - at(r)).collect();
        let sse: f64 = res.iter().zip(&w).map(|(e, wi)| wi * e * e).sum();
        let var = (sse / (used - m) as f64).max(SIGMA_FLOOR_MM * SIGMA_FLOOR_MM);
        let c = sol.get(m - 1).copied().unwrap_or(0.0);
        let se = (var * inv.get(m - 1).copied().unwrap_or(0.0).max(0.0)).sqrt();
        result = Some((c / (scale * scale), c.abs() >= CURVE_T_MIN * se));
        if !trim_weights(&res, thr, &mut w) {
            break;
        }
    }
    let (curv, significant) = result?;
    (significant && curv.is_finite()).then_some((curv.clamp(-MAX_WALL_CURV, MAX_WALL_CURV), xc))
}

/// The robust method (module doc): the wall curvature, if any, is taken out of
/// the profile before the segmentation and put back into the results.
fn robust(pts: &[[f64; 2]], index: &[usize], p: &ProfileParams) -> Result<ProfileSegmentation> {
    let sigma = noise_sigma(pts);
    let tau = (COARSE_SIGMA_K * sigma).max(COARSE_TAU_FLOOR_MM).min(p.ds_mm);
    match wall_curvature(pts, p, tau, sigma) {
        Some((curv, xc)) => {
            let flat: Vec<[f64; 2]> = pts.iter().map(|q| [q[0], q[1] - curv * (q[0] - xc).powi(2)]).collect();
            robust_flat(pts, &flat, index, p, sigma, tau, (curv, xc))
        }
        None => robust_flat(pts, pts, index, p, sigma, tau, (0.0, 0.0)),
    }
}

/// The robust segmentation of `pts` = `orig` less the wall term
/// `wall.0 · (x − wall.1)²`; results in the frame of `orig`.
fn robust_flat(
    orig: &[[f64; 2]],
    pts: &[[f64; 2]],
    index: &[usize],
    p: &ProfileParams,
    sigma: f64,
    tau: f64,
    wall: (f64, f64),
) -> Result<ProfileSegmentation> {
    let n = pts.len();
    let (curv, xc) = wall;
    let bend = |q: [f64; 2]| [q[0], q[1] + curv * (q[0] - xc).powi(2)];
    // Right side in its own frame: reversed order, x mirrored, so x grows toward the weld.
    let mir: Vec<[f64; 2]> = pts.iter().rev().map(|q| [-q[0], q[1]]).collect();
    let flat = || no_weld("plane A/B covers the whole profile (no region break)");
    let wa = walk(pts, 0, p, tau, true, false)?;
    let wb = walk(&mir, 0, p, tau, true, false)?;
    let (ba, bb) = (wa.brk.ok_or_else(flat)?, wb.brk.ok_or_else(flat)?);
    let (la, lb) = (wa.last, n - 1 - wb.last);
    if lb <= la + 1 {
        return Err(no_weld("the plates grown from both ends meet"));
    }
    // Coarse crest: the (median-smoothed) point highest above the far-side hull of
    // the points between the plates (the hull runs along the bevels and under the cap).
    let zs: Vec<f64> = pts.iter().map(|q| q[1]).collect();
    let zm = median_smooth(&zs);
    let between: Vec<[f64; 2]> = (la..=lb).filter_map(|k| Some([pts.get(k)?[0], *zm.get(k)?])).collect();
    let hull = far_hull(&between);
    let crest = between
        .iter()
        .enumerate()
        .filter_map(|(k, q)| Some((la + k, hull_at(&hull, q[0])? - q[1])))
        .max_by(|a, b| a.1.total_cmp(&b.1))
        .filter(|c| c.1 > 0.0)
        .ok_or_else(|| no_weld("nothing between the plates rises above them"))?
        .0;
    if crest <= la || crest >= lb {
        return Err(no_weld("no bulge between the plates"));
    }
    let mut wf = vec![1.0; n];
    let mut wm = vec![1.0; n];
    mark_bumps(pts, &wa.line, wa.last, sigma, &mut wf);
    mark_bumps(&mir, &wb.line, wb.last, sigma, &mut wm);
    let sa = window_start(pts, &wa, ba);
    let sb = window_start(&mir, &wb, bb);
    let left = pts
        .get(sa..=crest)
        .and_then(|w| fit_side(w, wf.get(sa..=crest)?, sigma))
        .ok_or_else(|| no_weld("the hinge fit of the start side failed"))?;
    let right = mir
        .get(sb..=n - 1 - crest)
        .and_then(|w| fit_side(w, wm.get(sb..=n - 1 - crest)?, sigma))
        .ok_or_else(|| no_weld("the hinge fit of the end side failed"))?;
    let start = bend(left.toe);
    let end = bend([-right.toe[0], right.toe[1]]);
    if !(end[0] > start[0]) {
        return Err(no_weld("the weld toes found from both ends cross"));
    }
    let inside = pts.iter().filter(|q| q[0] > start[0] && q[0] < end[0]).count();
    if inside < MIN_WELD_POINTS {
        return Err(no_weld(format!("{inside} points between the toes, need {MIN_WELD_POINTS}")));
    }
    let (height, crest_mm) = crest_fit(orig, start, end).ok_or_else(|| no_weld("the crest fit failed"))?;
    if !(height > 0.0) {
        return Err(no_weld("the weld does not rise above the start–end line"));
    }
    let width = ((end[0] - start[0]).powi(2) + (end[1] - start[1]).powi(2)).sqrt();
    let first_after = |x: f64| pts.iter().position(|q| q[0] > x);
    let last_before = |x: f64| pts.iter().rposition(|q| q[0] < x);
    // Lines on a curved wall: their tangents where they meet the next region.
    let a_end = left.bevel.map_or(start[0], |b| b.0);
    let a = region(index, 0, last_before(a_end).unwrap_or(0), left.plate.bent_tangent(curv, xc, a_end));
    let c = left.bevel.and_then(|(t1, line)| {
        Some(region(
            index,
            first_after(t1)?,
            last_before(start[0])?,
            line.bent_tangent(curv, xc, 0.5 * (t1 + start[0])),
        ))
    });
    let right_bevel = right.bevel.map(|(t, line)| (-t, line.mirrored()));
    let b_start = right_bevel.map_or(end[0], |b| b.0);
    let b_line = right.plate.mirrored().bent_tangent(curv, xc, b_start);
    let b = region(index, first_after(b_start).unwrap_or(n - 1), n - 1, b_line);
    let d = right_bevel.and_then(|(t1, line)| {
        Some(region(index, first_after(end[0])?, last_before(t1)?, line.bent_tangent(curv, xc, 0.5 * (t1 + end[0]))))
    });
    Ok(ProfileSegmentation { start_mm: start, end_mm: end, width_mm: width, height_mm: height, a, c, d, b, crest_mm })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Samples `h(x)` (height toward the sensor) as a profile at 200 mm with
    /// `z = 200 − h + tilt·x`, every `pitch` from `x0` to `x1`.
    fn scan(h: &dyn Fn(f64) -> f64, x0: f64, x1: f64, pitch: f64, tilt: f64) -> Vec<Option<[f64; 2]>> {
        let n = ((x1 - x0) / pitch).round() as usize;
        (0..=n)
            .map(|k| {
                let x = x0 + k as f64 * pitch;
                Some([x, 200.0 - h(x) + tilt * x])
            })
            .collect()
    }

    /// Deterministic N(0, σ²) noise (LCG + Box–Muller), no rand dependency.
    struct Noise(u64);

    impl Noise {
        fn uniform(&mut self) -> f64 {
            self.0 = self.0.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1_442_695_040_888_963_407);
            ((self.0 >> 11) as f64 + 0.5) / (1u64 << 53) as f64
        }

        fn gauss(&mut self, sigma: f64) -> f64 {
            let (u, v) = (self.uniform(), self.uniform());
            sigma * (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()
        }
    }

    /// A-C-E-D-B: plate A at h = 0 to x = −3, bevel C down (slope −0.4) to the
    /// toe (−1.5, −0.6), a parabolic cap to the toe (2.5, −0.4), bevel D up
    /// (slope 0.4) to plate B at h = 0.2 from x = 4.
    fn acedb(x: f64) -> f64 {
        let (xs, hs, xe, he) = (-1.5, -0.6, 2.5, -0.4);
        if x <= -3.0 {
            0.0
        } else if x < xs {
            -0.4 * (x + 3.0)
        } else if x <= xe {
            hs + (he - hs) * (x - xs) / (xe - xs) + 0.15 * (x - xs) * (xe - x)
        } else if x < 4.0 {
            0.2 - 0.4 * (4.0 - x)
        } else {
            0.2
        }
    }

    /// A-E-B on equal plates: a parabolic cap 1.2 high from x = −3 to 3.
    fn aeb(x: f64) -> f64 {
        if x.abs() < 3.0 { 1.2 * (1.0 - (x / 3.0).powi(2)) } else { 0.0 }
    }

    #[test]
    fn exact_acedb_profile_matches_hand_computed_width_and_height() -> Result<()> {
        let pts = scan(&acedb, -10.0, 10.0, 0.1, 0.0);
        let seg = segment_profile(&pts, &ProfileParams::default())?;
        // Toes (−1.5, 200.6) and (2.5, 200.4): width √(4² + 0.2²); the cap rises
        // 0.15·2·2 = 0.6 above the chord at mid-span, 0.6·cos(chord) perpendicular.
        let width = (16.0f64 + 0.04).sqrt();
        let height = 0.6 * 4.0 / width;
        assert!((seg.width_mm - width).abs() < 1e-3, "width {} vs {width}", seg.width_mm);
        assert!((seg.height_mm - height).abs() < 1e-3, "height {} vs {height}", seg.height_mm);
        assert!((seg.start_mm[0] + 1.5).abs() < 1e-3 && (seg.start_mm[1] - 200.6).abs() < 1e-3);
        assert!((seg.end_mm[0] - 2.5).abs() < 1e-3 && (seg.end_mm[1] - 200.4).abs() < 1e-3);
        assert!((seg.crest_mm[0] - 0.5).abs() < 0.05);
        let (c, d) = (seg.c.ok_or_else(|| no_weld("bevel C missed"))?, seg.d.ok_or_else(|| no_weld("bevel D missed"))?);
        assert!((c.slope - 0.4).abs() < 1e-3 && (d.slope + 0.4).abs() < 1e-3, "{c:?} {d:?}");
        assert!(seg.a.slope.abs() < 1e-6 && seg.b.slope.abs() < 1e-6);
        assert!(seg.a.last < c.first && c.last < d.first && d.last < seg.b.first);
        // The paper's walk is sample-precise and ends each region once the
        // next one has left the line by d_s.
        let paper = segment_profile(&pts, &ProfileParams { method: ProfileMethod::Paper, ..Default::default() })?;
        assert!((paper.width_mm - width).abs() < 0.5, "paper width {}", paper.width_mm);
        assert!(paper.c.is_some() && paper.d.is_some());
        Ok(())
    }

    #[test]
    fn profile_without_bevels_is_segmented() -> Result<()> {
        // Tilted (z = 200 − h + 0.05 x): toes (−3, 199.85) and (3, 200.15).
        let width = (36.0f64 + 0.09).sqrt();
        let height = 1.2 / (1.0f64 + 0.0025).sqrt();
        let exact = segment_profile(&scan(&aeb, -9.0, 9.0, 0.12, 0.05), &ProfileParams::default())?;
        assert!((exact.width_mm - width).abs() < 1e-3, "width {}", exact.width_mm);
        assert!((exact.height_mm - height).abs() < 1e-3, "height {}", exact.height_mm);
        assert!(exact.c.is_none() && exact.d.is_none(), "{exact:?}");
        // With noise σ 0.02 mm, two spikes and a dropout run.
        let mut noise = Noise(7);
        let mut pts = scan(&aeb, -9.0, 9.0, 0.12, 0.05);
        for q in pts.iter_mut().flatten() {
            q[1] += noise.gauss(0.02);
        }
        for (k, q) in pts.iter_mut().enumerate() {
            if let Some(q) = q.as_mut()
                && (k == 30 || k == 100)
            {
                q[1] -= 0.8;
            }
            if (60..66).contains(&k) {
                *q = None;
            }
        }
        let noisy = segment_profile(&pts, &ProfileParams::default())?;
        assert!((noisy.width_mm - width).abs() < 0.06, "width {}", noisy.width_mm);
        assert!((noisy.height_mm - height).abs() < 0.03, "height {}", noisy.height_mm);
        assert!(noisy.c.is_none() && noisy.d.is_none(), "{noisy:?}");
        Ok(())
    }

    #[test]
    fn weld_on_a_curved_wall_is_segmented() -> Result<()> {
        // The A-E-B cap on a wall of radius 150 mm (crown at x = 5) over ±25 mm:
        // toes at x = ±3 on the arc.
        let wall = |x: f64| -(150.0 - (150.0f64 * 150.0 - (x - 5.0).powi(2)).sqrt());
        let h = |x: f64| aeb(x) + wall(x);
        let (zs, ze) = (200.0 - wall(-3.0), 200.0 - wall(3.0));
        let width = (36.0 + (ze - zs).powi(2)).sqrt();
        // The cap plus the sag of the arc under it, perpendicular to the chord.
        let height = (0..=6000)
            .map(|k| {
                let x = -3.0 + k as f64 * 0.001;
                (6.0 * (h(x) - h(-3.0)) - (zs - ze) * (x + 3.0)) / width
            })
            .fold(0.0, f64::max);
        let mut noise = Noise(11);
        let mut pts = scan(&h, -25.0, 25.0, 0.05, 0.0);
        for q in pts.iter_mut().flatten() {
            q[1] += noise.gauss(0.008);
        }
        let seg = segment_profile(&pts, &ProfileParams::default())?;
        assert!((seg.width_mm - width).abs() < 0.05, "width {} vs {width}", seg.width_mm);
        assert!((seg.height_mm - height).abs() < 0.02, "height {} vs {height}", seg.height_mm);
        assert!(seg.c.is_none() && seg.d.is_none(), "{seg:?}");
        Ok(())
    }

    #[test]
    fn reversed_scan_direction_gives_the_same_weld() -> Result<()> {
        let pts = scan(&acedb, -10.0, 10.0, 0.1, 0.0);
        let rev: Vec<Option<[f64; 2]>> = pts.iter().rev().copied().collect();
        let (f, r) =
            (segment_profile(&pts, &ProfileParams::default())?, segment_profile(&rev, &ProfileParams::default())?);
        assert!((f.width_mm - r.width_mm).abs() < 1e-6 && (f.height_mm - r.height_mm).abs() < 1e-6);
        assert!((f.start_mm[0] - r.end_mm[0]).abs() < 1e-6 && (f.end_mm[0] - r.start_mm[0]).abs() < 1e-6);
        assert!(r.a.last < r.b.first && (r.a.slope - f.b.slope).abs() < 1e-9);
        Ok(())
    }

    #[test]
    fn flat_profile_is_not_found() {
        let mut noise = Noise(3);
        let pts: Vec<Option<[f64; 2]>> =
            (0..400).map(|k| Some([k as f64 * 0.05, 201.0 + 0.02 * k as f64 * 0.05 + noise.gauss(0.01)])).collect();
        for method in [ProfileMethod::Robust, ProfileMethod::Paper] {
            let r = segment_profile(&pts, &ProfileParams { method, ..Default::default() });
            assert!(matches!(r, Err(FeatureError::NotFound { .. })), "{method:?}: {r:?}");
        }
    }

    #[test]
    fn missing_points_give_errors() {
        let none = vec![None; 500];
        assert!(matches!(segment_profile(&none, &ProfileParams::default()), Err(FeatureError::NotFound { .. })));
        assert!(segment_profile(&[], &ProfileParams::default()).is_err());
        let nan: Vec<Option<[f64; 2]>> = (0..500).map(|k| Some([k as f64, f64::NAN])).collect();
        assert!(segment_profile(&nan, &ProfileParams::default()).is_err());
        let few = scan(&aeb, -3.5, 3.5, 0.5, 0.0);
        assert!(segment_profile(&few, &ProfileParams::default()).is_err());
    }

    #[test]
    fn params_out_of_range_are_rejected() {
        let d = ProfileParams::default();
        assert!(d.validate().is_ok());
        assert_eq!((d.method, d.ds_mm, d.seed_points, d.break_run), (ProfileMethod::Robust, 0.15, 10, 3));
        let bad = [
            ProfileParams { ds_mm: 0.0, ..d },
            ProfileParams { ds_mm: -0.1, ..d },
            ProfileParams { ds_mm: f64::NAN, ..d },
            ProfileParams { ds_mm: MAX_DS_MM * 2.0, ..d },
            ProfileParams { seed_points: 0, ..d },
            ProfileParams { seed_points: MIN_SEED_POINTS - 1, ..d },
            ProfileParams { seed_points: MAX_SEED_POINTS + 1, ..d },
            ProfileParams { break_run: 0, ..d },
            ProfileParams { break_run: MAX_BREAK_RUN + 1, ..d },
        ];
        let pts = scan(&acedb, -10.0, 10.0, 0.1, 0.0);
        for p in bad {
            assert!(matches!(p.validate(), Err(FeatureError::Param { .. })), "{p:?}");
            assert!(matches!(segment_profile(&pts, &p), Err(FeatureError::Param { .. })), "{p:?}");
        }
    }
}
