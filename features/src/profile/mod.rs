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
//!
//! Speed (issue 18: a profiler delivers 500–2,000 profiles per second). The
//! searches are those described above, evaluated faster with the same results
//! (widths and heights within 1e-5 mm of the direct evaluation on 600
//! simulated profiles, every bevel decision the same):
//! - A hinge fit is O(1) instead of O(m) over the m points of a side window:
//!   every entry of its normal equations is a sum over the points at or after
//!   a knot of a polynomial in `X − T` (scaled x), taken from suffix sums of
//!   the powers of `Y = X − X_last` (about the window's last point, so the
//!   binomial shift to the knot adds no cancellation: `|Y| ≤ X_last − T` on
//!   the suffix). The knot's moments are memoised (a scan moves one knot with
//!   the other fixed); the normal equations are built once per knot placement
//!   and each curvature mask is solved by an LDLᵀ that reuses the rows of the
//!   columns the masks share. A side costs O(m) for the sums plus O(1) per
//!   evaluated knot placement (a few hundred to a few thousand), instead of
//!   O(m) per placement.
//! - The LMedS line of the robust seeds and bump tests counts, for each pair
//!   line, the squared residuals below the best median so far (in blocks,
//!   stopping once the pair cannot win) and only selects the median of a pair
//!   that may beat it: O(L) per pair without a selection, the same line bit
//!   for bit. The seeds of the profile's two ends are found once for the wall
//!   curvature's walks and the segmentation's when the wall is flat.
//! - [`ProfileSegmenter`] keeps every buffer between profiles (the one-shot
//!   [`segment_profile`] makes a fresh one): warm, it does not allocate.
//!
//! The plain evaluations stay as the references the proptests compare with:
//! `Window::fit_masked_plain` (and an unsorted window still uses it),
//! `fit::fit_line_lmeds`, `fit::minimize_scan_golden`,
//! `signal::noise::{noise_sigma, running_median}`. Per profile, criterion
//! medians (`cargo bench --profile fasttest --bench profile`, a shared 2-core
//! machine, two runs each): on the simulator's largest profiles (16 of 770–800
//! points) `Robust` 17–23 ms before, 1.2–1.7 ms after; on its ordinary mix
//! (16 of 220–280 points on average) 2.9–6.1 ms before, 0.54–0.93 ms after;
//! `Paper` 0.007–0.03 ms before and after (its walk was already O(n)).
//!
//! Layout: `walk` holds the region walk both methods share (Eq. 1–3, with the
//! robust seed and bump skipping), `paper` the paper's method, `robust` the
//! robust method's coarse stage, wall curvature and crest, `hinge` its per-side
//! hinge fits, `lmeds` the seeds' LMedS line, `scratch` the buffers
//! ([`ProfileSegmenter`]) and the allocation-free noise σ, running median and
//! knot scan. The generic numerics live in `fit` (Gaussian elimination, LMedS
//! line, golden section) and `signal` (noise σ, running median).

mod hinge;
mod lmeds;
mod paper;
mod robust;
mod scratch;
mod walk;

pub use hinge::*;
pub use robust::*;
pub use scratch::ProfileSegmenter;
pub use walk::*;

use crate::{FeatureError, Result};
use scratch::Pool;
use walk::Line;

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
///
/// Allocates its scratch buffers on each call; a stream of profiles keeps a
/// [`ProfileSegmenter`] instead (the same results, no allocation once warm).
pub fn segment_profile(points: &[Option<[f64; 2]>], p: &ProfileParams) -> Result<ProfileSegmentation> {
    ProfileSegmenter::new().segment(points, p)
}

/// [`segment_profile`] with the buffers of `pool`.
fn segment_with(points: &[Option<[f64; 2]>], p: &ProfileParams, pool: &mut Pool) -> Result<ProfileSegmentation> {
    p.validate()?;
    let (mut index, mut pts) = (pool.idx.take(), pool.pts.take());
    let r = segment_valid(points, p, pool, &mut index, &mut pts);
    pool.idx.put(index);
    pool.pts.put(pts);
    r
}

fn segment_valid(
    points: &[Option<[f64; 2]>],
    p: &ProfileParams,
    pool: &mut Pool,
    index: &mut Vec<usize>,
    pts: &mut Vec<[f64; 2]>,
) -> Result<ProfileSegmentation> {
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
        ProfileMethod::Paper => paper::paper(pts, index, p, pool)?,
        ProfileMethod::Robust => robust::robust(pts, index, p, pool)?,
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
