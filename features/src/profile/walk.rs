//! The region walk of Ge et al. §3.2 (Eq. 1–3), shared by both methods: a seed
//! line, then on while `|d_i| < τ` with the line refitted by least squares on
//! every inlier, until a run of outliers. The robust method seeds it with an
//! LMedS line on the cleanest window near the end, skips spatter bumps, and in
//! its first coarse walk lets the line gain a curvature term (a curved wall).
//!
//! Contract: points `(x_mm, z_mm)` with x increasing; a [`Walk`] names the last
//! inlier and the first point of the outlier run that ended the region
//! (`None` when the region runs to the end of the profile).

use super::ProfileParams;
use super::lmeds::lmeds_line;
use super::scratch::Pool;
use crate::fit::{LineSums, fit_line, solve_leading};
use crate::{FeatureError, Result};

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

/// Robust: the first coarse walk adds a curvature term to a region's line once
/// the region spans this length, mm (shorter, a line follows a wall of radius
/// 100 mm to within 0.01 mm).
pub const CURVE_MIN_SPAN_MM: f64 = 4.0;
/// Robust: fewest points of a region before the walk fits its curvature.
pub const CURVE_MIN_POINTS: usize = 10;
/// Robust: largest wall curvature term `|z''| / 2 = 1 / (2R)` (R ≥ 80 mm), 1/mm.
pub const MAX_WALL_CURV: f64 = 1.0 / 160.0;

/// Robust: longest outlier run (mm along x) that may be a local bump (spatter).
pub const BUMP_MAX_MM: f64 = 1.5;
/// Robust: inliers (mm along x) that must follow an outlier run for it to be a bump.
pub const BUMP_RETURN_MM: f64 = 0.5;
/// Robust: after a bump the points must stay on the plate line (no run of
/// outliers beyond it; at most one point off a sub-threshold bump) this far, mm.
pub const BUMP_CONFIRM_MM: f64 = 1.5;

/// `z = slope · x + intercept + curv · (x − xc)²`: a line, or a line plus a
/// curvature term (the coarse walk on a curved wall).
#[derive(Debug, Clone, Copy)]
pub(super) struct Line {
    pub(super) slope: f64,
    pub(super) intercept: f64,
    curv: f64,
    xc: f64,
}

impl Line {
    pub(super) fn straight(slope: f64, intercept: f64) -> Self {
        Self { slope, intercept, curv: 0.0, xc: 0.0 }
    }

    pub(super) fn at(&self, x: f64) -> f64 {
        self.slope * x + self.intercept + self.curv * (x - self.xc).powi(2)
    }

    /// The same line seen with x mirrored (x' = -x).
    pub(super) fn mirrored(self) -> Self {
        Self { slope: -self.slope, xc: -self.xc, ..self }
    }

    /// The straight line `self` plus the wall term `curv · (x − xc)²`, as its
    /// tangent at `x`.
    pub(super) fn bent_tangent(self, curv: f64, xc: f64, x: f64) -> Self {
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
    /// The line's sums (centred points).
    sums: LineSums,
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
            sums: LineSums::default(),
            curved,
            sx3: 0.0,
            sx4: 0.0,
            sxxz: 0.0,
            span: 0.0,
        }
    }

    fn add(&mut self, q: [f64; 2]) {
        let (x, z) = (q[0] - self.x0, q[1] - self.z0);
        self.sums.add(x, z);
        if self.curved {
            self.sx3 += x * x * x;
            self.sx4 += x * x * x * x;
            self.sxxz += x * x * z;
            self.span = self.span.max(x.abs());
        }
    }

    /// The line of `z − curv · x²` (centred x).
    fn line_with(&self, curv: f64) -> Option<Line> {
        let s = &self.sums;
        if s.n < 2.0 || !(s.det() > 1e-300) {
            return None;
        }
        let (slope, a) = LineSums { sz: s.sz - curv * s.sxx, sxz: s.sxz - curv * self.sx3, ..*s }.line();
        let line = Line { slope, intercept: self.z0 + a - slope * self.x0, curv, xc: self.x0 };
        (line.slope.is_finite() && line.intercept.is_finite() && curv.is_finite()).then_some(line)
    }

    fn line(&self) -> Option<Line> {
        let s = &self.sums;
        if !(self.curved && self.span >= CURVE_MIN_SPAN_MM && s.n >= CURVE_MIN_POINTS as f64) {
            return self.line_with(0.0);
        }
        let mut a = [[s.n, s.sx, s.sxx], [s.sx, s.sxx, self.sx3], [s.sxx, self.sx3, self.sx4]];
        let mut b = [s.sz, s.sxz, self.sxxz];
        let curv = solve_leading(&mut a, &mut b, 3).map_or(0.0, |c| c[2]).clamp(-MAX_WALL_CURV, MAX_WALL_CURV);
        self.line_with(curv).or_else(|| self.line_with(0.0))
    }
}

/// The robust seed: of the windows of [`ROBUST_SEED_MM`] (and at least
/// `seed_points` points) starting every [`SEED_STEP_MM`] within
/// [`SEED_SEARCH_MM`] of `start`, the one whose points lie closest (rms) to
/// their LMedS line, so that spatter at the very end of the view does not
/// tilt the plate line.
/// Returns the window's first and one-past-last index and its line.
pub(super) fn robust_seed(pts: &[[f64; 2]], start: usize, seed_points: usize, pool: &mut Pool) -> Option<Seed> {
    let (mut res, mut eval) = (pool.f64s.take(), pool.pts.take());
    let r = robust_seed_in(pts, start, seed_points, &mut res, &mut eval);
    pool.f64s.put(res);
    pool.pts.put(eval);
    r
}

/// A region seed: its first and one-past-last index and its line.
pub(super) type Seed = (usize, usize, Line);

/// [`robust_seed`] with the LMedS buffers ([`lmeds`]).
fn robust_seed_in(
    pts: &[[f64; 2]],
    start: usize,
    seed_points: usize,
    res: &mut Vec<f64>,
    eval: &mut Vec<[f64; 2]>,
) -> Option<Seed> {
    let x0 = pts.get(start)?[0];
    let mut best: Option<(f64, usize, usize, Line)> = None;
    let mut offset = 0.0;
    while offset <= SEED_SEARCH_MM {
        let a = start + pts.iter().skip(start).take_while(|q| q[0] < x0 + offset).count();
        let xa = pts.get(a)?[0];
        let span = pts.iter().skip(a).take_while(|q| q[0] - xa < ROBUST_SEED_MM).count();
        let b = a + span.max(seed_points);
        if let Some(win) = pts.get(a..b)
            && let Some((_, line)) = lmeds(win, res, eval)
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

/// Least-median-of-squares line of `pts` with the robust seed's constants
/// ([`LMEDS_PAIRS`], [`LMEDS_EVAL_POINTS`], [`LMEDS_INLIER_K`]): the median
/// squared residual and the line. `res` and `eval` are buffers.
pub(super) fn lmeds(pts: &[[f64; 2]], res: &mut Vec<f64>, eval: &mut Vec<[f64; 2]>) -> Option<(f64, Line)> {
    lmeds_line(pts, LMEDS_PAIRS, LMEDS_EVAL_POINTS, LMEDS_INLIER_K, res, eval)
        .map(|l| (l.median_sq, Line::straight(l.slope, l.intercept)))
}

/// One region grown from `start` along `pts`.
pub(super) struct Walk {
    /// Last inlier.
    pub(super) last: usize,
    /// First point of the run of outliers that ended the region.
    pub(super) brk: Option<usize>,
    /// The region's line at its end.
    pub(super) line: Line,
    /// First points of the bumps skipped (robust only), in order: a buffer of
    /// the pool the caller gives back ([`Walk::give_back`]).
    pub(super) skips: Vec<usize>,
}

impl Walk {
    /// Gives the walk's buffer back to `pool`.
    pub(super) fn give_back(self, pool: &mut Pool) {
        pool.idx.put(self.skips);
    }
}

/// Grows a region from `start`: seed line on `seed_points` points, then on while
/// `|d_i| < tau`, refitting on every inlier, until `break_run` outliers in a row.
/// Robust: a robust seed ([`robust_seed`]) and bumps skipped ([`bump_return`]).
/// `curved` (robust only): the region's model gains a curvature term once it spans
/// [`CURVE_MIN_SPAN_MM`] (a curved wall).
pub(super) fn walk(
    pts: &[[f64; 2]],
    start: usize,
    p: &ProfileParams,
    tau: f64,
    robust: bool,
    curved: bool,
    pool: &mut Pool,
) -> Result<Walk> {
    if !robust {
        let seed = pts.get(start..start + p.seed_points).ok_or_else(too_few)?;
        let line = fit_line(seed)
            .map(|l| Line::straight(l.slope, l.intercept))
            .ok_or_else(|| FeatureError::not_found("weld", "seed points of a region are degenerate"))?;
        return Ok(grow(pts, (start, start + p.seed_points), line, p, tau, false, false, Vec::new()));
    }
    let seed = robust_seed(pts, start, p.seed_points, pool);
    seeded_walk(pts, seed, p, tau, curved, pool)
}

fn too_few() -> FeatureError {
    FeatureError::not_found("weld", "too few points left for a region seed")
}

/// The robust walk from a seed found before ([`robust_seed`]; `None`: none found).
pub(super) fn seeded_walk(
    pts: &[[f64; 2]],
    seed: Option<Seed>,
    p: &ProfileParams,
    tau: f64,
    curved: bool,
    pool: &mut Pool,
) -> Result<Walk> {
    let (seed_start, seed_end, line0) = seed.ok_or_else(too_few)?;
    Ok(grow(pts, (seed_start, seed_end), line0, p, tau, true, curved, pool.idx.take()))
}

/// One region growth: the seed `pts[seed_start..seed_end]` (robust: its inliers
/// of `line0`), then the walk from `seed_end`; `skips` is the (empty) buffer
/// of the skipped bumps.
#[allow(clippy::too_many_arguments)]
fn grow(
    pts: &[[f64; 2]],
    (seed_start, seed_end): (usize, usize),
    line0: Line,
    p: &ProfileParams,
    tau: f64,
    robust: bool,
    curved: bool,
    mut skips: Vec<usize>,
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
