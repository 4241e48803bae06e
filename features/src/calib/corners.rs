//! Checkerboard corner detection: saddle points of the Hessian determinant
//! (`Ixy² − Ixx·Iyy` of the Gaussian-smoothed image, Lucchese & Mitra 2002's
//! saddle model), each checked by a ring test (the ring around an X-junction
//! crosses two straight edges, so it has exactly four light/dark runs and
//! opposite samples of the same colour, at any lighting), assembled into the
//! board's grid by growing from a seed cell along the board's edges, ordered
//! in the target frame of FORMATS.md §5, then refined to sub-pixel precision
//! by OpenCV's `cornerSubPix` iteration (gradients orthogonal to `q − p`,
//! window resampled symmetrically about the estimate).
//!
//! Ordering: x (the first count) and y (the second) run so that, seen in the
//! image, x × y points into the board (the image's own handedness), and the
//! square between corners (0, 0), (1, 0), (0, 1), (1, 1) is dark. A board with
//! one even and one odd count is ordered uniquely; other boards keep a 180°
//! ambiguity, resolved by the same darkness test where it can be.
//!
//! Contract: corner positions in pixels (origin at the centre of the top-left
//! pixel); every inner corner or an error ([`FeatureError::NotFound`]) that
//! says what was found. Buffers live in [`CornerScratch`], reused across frames.

use std::collections::HashMap;

use super::Checkerboard;
use crate::image::{FULL_SCALE, GrayImage};
use crate::{FeatureError, Result};

/// Samples on the ring test's circle.
const RING_SAMPLES: usize = 32;
/// Shortest light or dark run on the ring (samples).
const MIN_RUN: usize = 2;
/// Opposite ring samples of different colour allowed (blurred boundaries).
const MAX_ASYMMETRIC: usize = 4;
/// Half-size of the non-maximum suppression window (px).
const NMS_RADIUS: usize = 3;
/// Sub-pixel iterations and the step (px) below which they stop.
const SUBPIX_ITERATIONS: usize = 40;
/// Convergence of the sub-pixel iteration (px).
const SUBPIX_EPS: f64 = 1e-4;
/// Smallest and largest half-window of the sub-pixel refinement (px).
const SUBPIX_HALF_MIN: usize = 2;
/// Largest half-window of the sub-pixel refinement (px).
const SUBPIX_HALF_MAX: usize = 12;
/// Half-window as a fraction of the distance to the nearest grid neighbour.
const SUBPIX_HALF_FRACTION: f64 = 0.4;

/// Parameters of [`detect_board`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CornerParams {
    /// Gaussian σ (px) of the saddle response.
    pub blur_sigma: f64,
    /// Radius (px) of the ring test; less than half the smallest square's side.
    pub ring_radius: f64,
    /// Smallest light−dark difference on the ring, as a fraction of full scale.
    pub min_contrast: f64,
    /// Candidates weaker than this fraction of the strongest saddle are dropped.
    pub relative_threshold: f64,
    /// A grid neighbour must lie within this fraction of the local spacing of
    /// where the grid predicts it.
    pub grid_tolerance: f64,
    /// Seeds tried before giving up.
    pub max_seeds: usize,
    /// Gaussian σ (px) of the gradients used by the sub-pixel refinement.
    pub subpix_sigma: f64,
}

impl Default for CornerParams {
    fn default() -> Self {
        Self {
            blur_sigma: 1.5,
            ring_radius: 5.0,
            min_contrast: 0.04,
            relative_threshold: 0.002,
            grid_tolerance: 0.3,
            max_seeds: 40,
            subpix_sigma: 0.8,
        }
    }
}

impl CornerParams {
    /// Checks every knob's range.
    pub fn validate(&self) -> Result<()> {
        let check = |name: &'static str, x: f64, lo: f64, hi: f64| {
            if x >= lo && x <= hi {
                Ok(())
            } else {
                Err(FeatureError::param(name, format!("expected {lo} to {hi}, got {x}")))
            }
        };
        check("blur_sigma", self.blur_sigma, 0.3, 10.0)?;
        check("ring_radius", self.ring_radius, 2.0, 50.0)?;
        check("min_contrast", self.min_contrast, 0.0, 1.0)?;
        check("relative_threshold", self.relative_threshold, 0.0, 1.0)?;
        check("grid_tolerance", self.grid_tolerance, 0.05, 0.5)?;
        check("subpix_sigma", self.subpix_sigma, 0.0, 5.0)?;
        if self.max_seeds == 0 {
            return Err(FeatureError::param("max_seeds", "expected at least 1 seed"));
        }
        Ok(())
    }
}

/// The corners of one board view.
#[derive(Debug, Clone, PartialEq)]
pub struct BoardCorners {
    /// Pixel of every inner corner, x fastest (FORMATS.md §5's order).
    pub points: Vec<[f64; 2]>,
    /// Median distance between grid neighbours (px).
    pub spacing_px: f64,
    /// Saddle candidates that passed the ring test.
    pub candidates: usize,
}

/// Buffers of [`detect_board_with`].
#[derive(Debug, Clone, Default)]
pub struct CornerScratch {
    src: Vec<f32>,
    tmp: Vec<f32>,
    blur: Vec<f32>,
    fine: Vec<f32>,
    response: Vec<f32>,
    gx: Vec<f32>,
    gy: Vec<f32>,
    kernel: Vec<f32>,
}

impl CornerScratch {
    /// Empty scratch.
    pub fn new() -> Self {
        Self::default()
    }
}

/// A plane of f32 values with bilinear sampling.
struct Plane<'a> {
    w: usize,
    h: usize,
    data: &'a [f32],
}

impl Plane<'_> {
    fn at(&self, u: f64, v: f64) -> Option<f64> {
        if !(u >= 0.0 && v >= 0.0) {
            return None;
        }
        let (u0, v0) = (u.floor() as usize, v.floor() as usize);
        if u0 + 1 >= self.w || v0 + 1 >= self.h {
            return None;
        }
        let (fu, fv) = (u - u0 as f64, v - v0 as f64);
        let i = v0 * self.w + u0;
        let (a, b) = (f64::from(*self.data.get(i)?), f64::from(*self.data.get(i + 1)?));
        let (c, d) = (f64::from(*self.data.get(i + self.w)?), f64::from(*self.data.get(i + self.w + 1)?));
        Some((a * (1.0 - fu) + b * fu) * (1.0 - fv) + (c * (1.0 - fu) + d * fu) * fv)
    }
}

fn gaussian(
    src: &[f32],
    w: usize,
    h: usize,
    sigma: f64,
    kernel: &mut Vec<f32>,
    tmp: &mut Vec<f32>,
    out: &mut Vec<f32>,
) {
    out.clear();
    if sigma < 0.05 {
        out.extend_from_slice(src);
        return;
    }
    let r = (3.0 * sigma).ceil() as usize;
    kernel.clear();
    kernel.extend((0..=2 * r).map(|i| {
        let x = i as f64 - r as f64;
        (-(x * x) / (2.0 * sigma * sigma)).exp() as f32
    }));
    let sum: f32 = kernel.iter().sum();
    kernel.iter_mut().for_each(|k| *k /= sum);
    tmp.clear();
    tmp.resize(w * h, 0.0);
    out.resize(w * h, 0.0);
    for (row_in, row_out) in src.chunks_exact(w).zip(tmp.chunks_exact_mut(w)) {
        for (u, o) in row_out.iter_mut().enumerate() {
            let mut acc = 0.0;
            for (k, kv) in kernel.iter().enumerate() {
                let uu = (u + k).saturating_sub(r).min(w - 1);
                acc += kv * row_in[uu];
            }
            *o = acc;
        }
    }
    for v in 0..h {
        for u in 0..w {
            let mut acc = 0.0;
            for (k, kv) in kernel.iter().enumerate() {
                let vv = (v + k).saturating_sub(r).min(h - 1);
                acc += kv * tmp[vv * w + u];
            }
            out[v * w + u] = acc;
        }
    }
}

/// A corner candidate.
#[derive(Debug, Clone, Copy)]
struct Candidate {
    p: [f64; 2],
    contrast: f64,
}

/// The ring test: `Some(contrast)` when the ring around `(u, v)` has four
/// alternating runs with opposite samples alike.
fn ring_test(b: &Plane, u: f64, v: f64, radius: f64, min_contrast: f64) -> Option<f64> {
    let mut s = [0.0; RING_SAMPLES];
    for (k, x) in s.iter_mut().enumerate() {
        let a = std::f64::consts::TAU * k as f64 / RING_SAMPLES as f64;
        *x = b.at(u + radius * a.cos(), v + radius * a.sin())?;
    }
    let (lo, hi) = s.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), &x| (l.min(x), h.max(x)));
    if !(hi - lo >= min_contrast) {
        return None;
    }
    let mid = 0.5 * (lo + hi);
    let light: [bool; RING_SAMPLES] = std::array::from_fn(|k| s[k] > mid);
    let asym = (0..RING_SAMPLES / 2).filter(|&k| light[k] != light[k + RING_SAMPLES / 2]).count();
    if asym > MAX_ASYMMETRIC {
        return None;
    }
    // Runs, counted cyclically from a transition.
    let start = (0..RING_SAMPLES).find(|&k| light[k] != light[(k + RING_SAMPLES - 1) % RING_SAMPLES])?;
    let (mut runs, mut len) = (Vec::with_capacity(8), 0usize);
    for i in 0..RING_SAMPLES {
        let k = (start + i) % RING_SAMPLES;
        if i > 0 && light[k] != light[(k + RING_SAMPLES - 1) % RING_SAMPLES] {
            runs.push(len);
            len = 0;
        }
        len += 1;
    }
    runs.push(len);
    if runs.len() != 4 || runs.iter().any(|&r| r < MIN_RUN) {
        return None;
    }
    let (mut sl, mut nl, mut sd, mut nd) = (0.0, 0, 0.0, 0);
    for (k, x) in s.iter().enumerate() {
        if light[k] {
            sl += x;
            nl += 1;
        } else {
            sd += x;
            nd += 1;
        }
    }
    Some(sl / nl.max(1) as f64 - sd / nd.max(1) as f64)
}

/// Saddle candidates that pass the ring test.
fn candidates(s: &mut CornerScratch, w: usize, h: usize, p: &CornerParams) -> Vec<Candidate> {
    let b = &s.blur;
    s.response.clear();
    s.response.resize(w * h, 0.0);
    let margin = (p.ring_radius.ceil() as usize + 2).max(NMS_RADIUS + 1);
    if w <= 2 * margin || h <= 2 * margin {
        return Vec::new();
    }
    let mut strongest = 0.0f32;
    for v in margin..h - margin {
        for u in margin..w - margin {
            let i = v * w + u;
            let c = b[i];
            let ixx = b[i + 1] - 2.0 * c + b[i - 1];
            let iyy = b[i + w] - 2.0 * c + b[i - w];
            let ixy = 0.25 * (b[i + w + 1] - b[i + w - 1] - b[i - w + 1] + b[i - w - 1]);
            let r = ixy * ixy - ixx * iyy;
            if r > 0.0 {
                s.response[i] = r;
                strongest = strongest.max(r);
            }
        }
    }
    let threshold = (p.relative_threshold as f32 * strongest).max(f32::MIN_POSITIVE);
    let plane = Plane { w, h, data: b };
    let resp = &s.response;
    let mut out = Vec::new();
    for v in margin..h - margin {
        for u in margin..w - margin {
            let r = resp[v * w + u];
            if r < threshold {
                continue;
            }
            let mut is_max = true;
            'win: for dv in 0..=2 * NMS_RADIUS {
                for du in 0..=2 * NMS_RADIUS {
                    let (uu, vv) = (u + du - NMS_RADIUS, v + dv - NMS_RADIUS);
                    let q = resp[vv * w + uu];
                    // Ties go to the first pixel in raster order.
                    if q > r || (q == r && (vv, uu) < (v, u)) {
                        is_max = false;
                        break 'win;
                    }
                }
            }
            if !is_max {
                continue;
            }
            // Quadratic peak of the response for a sub-pixel start.
            let at =
                |du: isize, dv: isize| f64::from(resp[(v as isize + dv) as usize * w + (u as isize + du) as usize]);
            let (c, l, rr, t, bt) = (at(0, 0), at(-1, 0), at(1, 0), at(0, -1), at(0, 1));
            let du = if l - 2.0 * c + rr < 0.0 { (0.5 * (l - rr) / (l - 2.0 * c + rr)).clamp(-0.5, 0.5) } else { 0.0 };
            let dv = if t - 2.0 * c + bt < 0.0 { (0.5 * (t - bt) / (t - 2.0 * c + bt)).clamp(-0.5, 0.5) } else { 0.0 };
            let (x, y) = (u as f64 + du, v as f64 + dv);
            if let Some(contrast) = ring_test(&plane, x, y, p.ring_radius, p.min_contrast) {
                out.push(Candidate { p: [x, y], contrast });
            }
        }
    }
    out
}

fn sub(a: [f64; 2], b: [f64; 2]) -> [f64; 2] {
    [a[0] - b[0], a[1] - b[1]]
}

fn dist(a: [f64; 2], b: [f64; 2]) -> f64 {
    (a[0] - b[0]).hypot(a[1] - b[1])
}

/// True when the segment `a → b` runs along a board edge: the two sides of
/// its midpoint differ in colour (a diagonal's midpoint lies inside one square).
fn along_edge(b: &Plane, a: [f64; 2], c: [f64; 2], contrast: f64) -> bool {
    let d = sub(c, a);
    let (mx, my) = (0.5 * (a[0] + c[0]), 0.5 * (a[1] + c[1]));
    let (px, py) = (-d[1] * 0.2, d[0] * 0.2);
    match (b.at(mx + px, my + py), b.at(mx - px, my - py)) {
        (Some(x), Some(y)) => (x - y).abs() > 0.4 * contrast,
        _ => false,
    }
}

/// A grid grown from a seed: cell → candidate index.
type Grid = HashMap<(i32, i32), usize>;

fn grow(cands: &[Candidate], b: &Plane, seed: usize, limit: usize, tol: f64) -> Option<Grid> {
    let s = cands.get(seed)?;
    let mut near: Vec<(f64, usize)> =
        cands.iter().enumerate().filter(|(i, _)| *i != seed).map(|(i, c)| (dist(c.p, s.p), i)).collect();
    near.sort_by(|a, b| a.0.total_cmp(&b.0));
    near.truncate(8);
    let edges: Vec<(f64, usize)> = near
        .iter()
        .copied()
        .filter(|(_, i)| cands.get(*i).is_some_and(|c| along_edge(b, s.p, c.p, s.contrast)))
        .collect();
    let &(da, ia) = edges.first()?;
    let a = sub(cands.get(ia)?.p, s.p);
    let &(_, ib) = edges.iter().skip(1).find(|(d, i)| {
        let Some(c) = cands.get(*i) else { return false };
        let v = sub(c.p, s.p);
        let sin = (a[0] * v[1] - a[1] * v[0]) / (da * d);
        sin.abs() > 0.5 && *d < 3.0 * da
    })?;
    let mut grid: Grid = HashMap::new();
    let mut used = vec![false; cands.len()];
    for (cell, i) in [((0, 0), seed), ((1, 0), ia), ((0, 1), ib)] {
        grid.insert(cell, i);
        *used.get_mut(i)? = true;
    }
    let lim = limit as i32;
    let pos = |g: &Grid, c: (i32, i32)| g.get(&c).and_then(|&i| cands.get(i)).map(|c| c.p);
    loop {
        let mut added = false;
        let cells: Vec<(i32, i32)> = grid.keys().copied().collect();
        let (mut i0, mut i1, mut j0, mut j1) = (0, 0, 0, 0);
        for &(i, j) in &cells {
            (i0, i1, j0, j1) = (i0.min(i), i1.max(i), j0.min(j), j1.max(j));
        }
        for c in cells {
            for d in [(1, 0), (-1, 0), (0, 1), (0, -1)] {
                let q = (c.0 + d.0, c.1 + d.1);
                if grid.contains_key(&q) {
                    continue;
                }
                if q.0.max(i1) - q.0.min(i0) >= lim || q.1.max(j1) - q.1.min(j0) >= lim {
                    continue;
                }
                let Some(pc) = pos(&grid, c) else { continue };
                let back = pos(&grid, (c.0 - d.0, c.1 - d.1));
                let back2 = pos(&grid, (c.0 - 2 * d.0, c.1 - 2 * d.1));
                let (pred, spacing) = match (back, back2) {
                    (Some(p1), Some(p2)) => (
                        [3.0 * pc[0] - 3.0 * p1[0] + p2[0], 3.0 * pc[1] - 3.0 * p1[1] + p2[1]],
                        dist(pc, p1) * (dist(pc, p1) / dist(p1, p2).max(1e-9)),
                    ),
                    (Some(p1), None) => ([2.0 * pc[0] - p1[0], 2.0 * pc[1] - p1[1]], dist(pc, p1)),
                    _ => {
                        // Across: from the neighbour beside q along the perpendicular.
                        let e = (d.1, d.0);
                        let mut found = None;
                        for sgn in [1, -1] {
                            let (ce, qe) = ((c.0 + sgn * e.0, c.1 + sgn * e.1), (q.0 + sgn * e.0, q.1 + sgn * e.1));
                            if let (Some(pe), Some(pq)) = (pos(&grid, ce), pos(&grid, qe)) {
                                found = Some(([pc[0] + pq[0] - pe[0], pc[1] + pq[1] - pe[1]], dist(pe, pq)));
                                break;
                            }
                        }
                        let Some(f) = found else { continue };
                        f
                    }
                };
                let best = cands
                    .iter()
                    .enumerate()
                    .filter(|(i, _)| !used.get(*i).copied().unwrap_or(true))
                    .map(|(i, k)| (dist(k.p, pred), i))
                    .min_by(|a, b| a.0.total_cmp(&b.0));
                if let Some((e, i)) = best
                    && e < tol * spacing
                {
                    grid.insert(q, i);
                    if let Some(u) = used.get_mut(i) {
                        *u = true;
                    }
                    (i0, i1, j0, j1) = (i0.min(q.0), i1.max(q.0), j0.min(q.1), j1.max(q.1));
                    added = true;
                }
            }
        }
        if !added {
            break;
        }
    }
    Some(grid)
}

/// The grid's bounding box `(i0, j0, width, height)`.
fn extent(grid: &Grid) -> (i32, i32, usize, usize) {
    let (mut i0, mut i1, mut j0, mut j1) = (i32::MAX, i32::MIN, i32::MAX, i32::MIN);
    for &(i, j) in grid.keys() {
        (i0, i1, j0, j1) = (i0.min(i), i1.max(i), j0.min(j), j1.max(j));
    }
    if grid.is_empty() {
        return (0, 0, 0, 0);
    }
    (i0, j0, (i1 - i0 + 1) as usize, (j1 - j0 + 1) as usize)
}

/// The one fully filled `nx × ny` (or `ny × nx`) window of a grid that a few
/// stray points beyond the board have made larger; `None` if there is no
/// such window or more than one.
fn board_window(grid: &Grid, nx: usize, ny: usize) -> Option<Grid> {
    let (i0, j0, gw, gh) = extent(grid);
    let mut found: Option<Grid> = None;
    for (w, h) in [(nx, ny), (ny, nx)] {
        if w > gw || h > gh || (w == ny && h == nx && nx == ny) {
            continue;
        }
        for oj in 0..=(gh - h) {
            for oi in 0..=(gw - w) {
                let mut sub = Grid::new();
                for j in 0..h {
                    for i in 0..w {
                        let c = (i0 + (oi + i) as i32, j0 + (oj + j) as i32);
                        if let Some(&k) = grid.get(&c) {
                            sub.insert(c, k);
                        }
                    }
                }
                if sub.len() == w * h {
                    if found.is_some() {
                        return None;
                    }
                    found = Some(sub);
                }
            }
        }
    }
    found
}

/// The grid's points in target order, or `None` if the grid is not the board.
fn order(grid: &Grid, cands: &[Candidate], b: &Plane, nx: usize, ny: usize) -> Option<Vec<[f64; 2]>> {
    let window;
    let grid = if grid.len() == nx * ny {
        grid
    } else {
        window = board_window(grid, nx, ny)?;
        &window
    };
    let (i0, j0, gw, gh) = extent(grid);
    if grid.len() != nx * ny || gw * gh != nx * ny {
        return None;
    }
    let at = |i: usize, j: usize| grid.get(&(i0 + i as i32, j0 + j as i32)).and_then(|&k| cands.get(k)).map(|c| c.p);
    // Each candidate ordering maps target (tx, ty) to grid (i, j).
    let mut best: Option<(f64, Vec<[f64; 2]>)> = None;
    for transpose in [false, true] {
        let (w, h) = if transpose { (gh, gw) } else { (gw, gh) };
        if (w, h) != (nx, ny) {
            continue;
        }
        for (flip_x, flip_y) in [(false, false), (true, false), (false, true), (true, true)] {
            let mut pts = Vec::with_capacity(nx * ny);
            for ty in 0..ny {
                for tx in 0..nx {
                    let (a, c) = (if flip_x { nx - 1 - tx } else { tx }, if flip_y { ny - 1 - ty } else { ty });
                    let (i, j) = if transpose { (c, a) } else { (a, c) };
                    pts.push(at(i, j)?);
                }
            }
            let p = |tx: usize, ty: usize| pts.get(ty * nx + tx).copied();
            let (o, ex, ey) = (p(0, 0)?, p(1, 0)?, p(0, 1)?);
            let (vx, vy) = (sub(ex, o), sub(ey, o));
            if vx[0] * vy[1] - vx[1] * vy[0] <= 0.0 {
                continue;
            }
            let centre = |tx: usize, ty: usize| -> Option<f64> {
                let (a, bb, c, d) = (p(tx, ty)?, p(tx + 1, ty)?, p(tx, ty + 1)?, p(tx + 1, ty + 1)?);
                b.at(0.25 * (a[0] + bb[0] + c[0] + d[0]), 0.25 * (a[1] + bb[1] + c[1] + d[1]))
            };
            let origin = centre(0, 0)?;
            let next = if nx > 2 { centre(1, 0)? } else { centre(0, 1)? };
            let score = origin - next;
            if best.as_ref().is_none_or(|(s, _)| score < *s) {
                best = Some((score, pts));
            }
        }
    }
    best.map(|(_, pts)| pts)
}

/// OpenCV's `cornerSubPix` on one corner: window of half-size `half`,
/// Gaussian weights, the gradient resampled about the current estimate.
fn subpix(gx: &Plane, gy: &Plane, start: [f64; 2], half: usize) -> Option<[f64; 2]> {
    let mut p = start;
    let sigma = half as f64 / 1.5;
    let weights: Vec<f64> = (0..=2 * half)
        .map(|k| {
            let d = k as f64 - half as f64;
            (-(d * d) / (2.0 * sigma * sigma)).exp()
        })
        .collect();
    for _ in 0..SUBPIX_ITERATIONS {
        let (mut a, mut b, mut c, mut bx, mut by) = (0.0, 0.0, 0.0, 0.0, 0.0);
        for (j, wj) in weights.iter().enumerate() {
            let dy = j as f64 - half as f64;
            for (i, wi) in weights.iter().enumerate() {
                let dx = i as f64 - half as f64;
                let (u, v) = (p[0] + dx, p[1] + dy);
                let (Some(x), Some(y)) = (gx.at(u, v), gy.at(u, v)) else { return None };
                let w = wi * wj;
                let (gxx, gxy, gyy) = (w * x * x, w * x * y, w * y * y);
                a += gxx;
                b += gxy;
                c += gyy;
                bx += gxx * dx + gxy * dy;
                by += gxy * dx + gyy * dy;
            }
        }
        let det = a * c - b * b;
        if !(det.abs() > 1e-30) {
            return None;
        }
        let sx = (c * bx - b * by) / det;
        let sy = (a * by - b * bx) / det;
        p = [p[0] + sx, p[1] + sy];
        if dist(p, start) > half as f64 {
            return None;
        }
        if sx.hypot(sy) < SUBPIX_EPS {
            break;
        }
    }
    Some(p)
}

/// Finds a checkerboard of `board.inner_corners` in `img` and returns every
/// corner at sub-pixel precision, in target order.
pub fn detect_board(img: &GrayImage, board: &Checkerboard, params: &CornerParams) -> Result<BoardCorners> {
    detect_board_with(img, board, params, &mut CornerScratch::new())
}

/// [`detect_board`] with caller-provided buffers.
pub fn detect_board_with(
    img: &GrayImage,
    board: &Checkerboard,
    params: &CornerParams,
    s: &mut CornerScratch,
) -> Result<BoardCorners> {
    board.validate()?;
    params.validate()?;
    let (w, h) = (img.width(), img.height());
    let [nx, ny] = board.inner_corners;
    let scale = 1.0 / f32::from(FULL_SCALE);
    s.src.clear();
    s.src.extend(img.data().iter().map(|&p| f32::from(p) * scale));
    gaussian(&s.src, w, h, params.blur_sigma, &mut s.kernel, &mut s.tmp, &mut s.blur);
    let cands = candidates(s, w, h, params);
    if cands.len() < nx * ny {
        return Err(FeatureError::not_found(
            "checkerboard",
            format!("{} corner candidates, the {nx}x{ny} board needs {}", cands.len(), nx * ny),
        ));
    }
    let plane = Plane { w, h, data: &s.blur };
    let mut order_seeds: Vec<usize> = (0..cands.len()).collect();
    // Seeds near the candidates' centroid first, where the board most likely is.
    let (cx, cy) = cands.iter().fold((0.0, 0.0), |(a, b), c| (a + c.p[0], b + c.p[1]));
    let centre = [cx / cands.len() as f64, cy / cands.len() as f64];
    order_seeds.sort_by(|&a, &b| {
        let (da, db) = (dist(cands[a].p, centre), dist(cands[b].p, centre));
        da.total_cmp(&db)
    });
    let mut best_size = (0, 0);
    let mut found = None;
    for &seed in order_seeds.iter().take(params.max_seeds) {
        let Some(grid) = grow(&cands, &plane, seed, nx.max(ny) + 1, params.grid_tolerance) else { continue };
        let (_, _, gw, gh) = extent(&grid);
        if grid.len() > best_size.0 * best_size.1 {
            best_size = (gw, gh);
        }
        if let Some(pts) = order(&grid, &cands, &plane, nx, ny) {
            found = Some(pts);
            break;
        }
    }
    let Some(coarse) = found else {
        return Err(FeatureError::not_found(
            "checkerboard",
            format!(
                "{} corner candidates; the largest grid found is {}x{}, the board is {nx}x{ny}",
                cands.len(),
                best_size.0,
                best_size.1
            ),
        ));
    };
    // Sub-pixel refinement on lightly smoothed gradients.
    gaussian(&s.src, w, h, params.subpix_sigma, &mut s.kernel, &mut s.tmp, &mut s.fine);
    s.gx.clear();
    s.gx.resize(w * h, 0.0);
    s.gy.clear();
    s.gy.resize(w * h, 0.0);
    for v in 1..h - 1 {
        for u in 1..w - 1 {
            let i = v * w + u;
            s.gx[i] = 0.5 * (s.fine[i + 1] - s.fine[i - 1]);
            s.gy[i] = 0.5 * (s.fine[i + w] - s.fine[i - w]);
        }
    }
    let (gx, gy) = (Plane { w, h, data: &s.gx }, Plane { w, h, data: &s.gy });
    let mut spacings = Vec::with_capacity(2 * nx * ny);
    let mut points = Vec::with_capacity(nx * ny);
    for ty in 0..ny {
        for tx in 0..nx {
            let p = coarse[ty * nx + tx];
            let mut nearest = f64::INFINITY;
            for (ox, oy) in [(1i64, 0i64), (-1, 0), (0, 1), (0, -1)] {
                let (qx, qy) = (tx as i64 + ox, ty as i64 + oy);
                if qx >= 0 && qy >= 0 && (qx as usize) < nx && (qy as usize) < ny {
                    let d = dist(p, coarse[qy as usize * nx + qx as usize]);
                    nearest = nearest.min(d);
                    if ox > 0 || oy > 0 {
                        spacings.push(d);
                    }
                }
            }
            let half = ((SUBPIX_HALF_FRACTION * nearest).floor() as usize).clamp(SUBPIX_HALF_MIN, SUBPIX_HALF_MAX);
            let refined = subpix(&gx, &gy, p, half).ok_or_else(|| {
                FeatureError::not_found(
                    "checkerboard",
                    format!(
                        "corner ({tx}, {ty}) near ({:.1}, {:.1}) px does not refine (too close to the border?)",
                        p[0], p[1]
                    ),
                )
            })?;
            points.push(refined);
        }
    }
    spacings.sort_by(f64::total_cmp);
    let spacing_px = spacings.get(spacings.len() / 2).copied().unwrap_or(0.0);
    Ok(BoardCorners { points, spacing_px, candidates: cands.len() })
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use nalgebra::{Matrix3, Vector3};

    /// Renders a board through a homography (target mm → pixel), box-filtered
    /// over each pixel by 8×8 supersampling, with dark squares where
    /// `floor(x/s) + floor(y/s)` is even, on a white margin of one square, on grey.
    pub(crate) fn render(
        board: &Checkerboard,
        h: &Matrix3<f64>,
        w: usize,
        hh: usize,
        light: f64,
        dark: f64,
    ) -> Result<GrayImage> {
        let inv = h.try_inverse().unwrap_or_else(Matrix3::identity);
        let [nx, ny] = board.inner_corners;
        let s = board.square_mm;
        let mut data = vec![0u16; w * hh];
        const SS: usize = 8;
        for v in 0..hh {
            for u in 0..w {
                let mut acc = 0.0;
                for sj in 0..SS {
                    for si in 0..SS {
                        let pu = u as f64 - 0.5 + (si as f64 + 0.5) / SS as f64;
                        let pv = v as f64 - 0.5 + (sj as f64 + 0.5) / SS as f64;
                        let q = inv * Vector3::new(pu, pv, 1.0);
                        let (x, y) = (q.x / q.z, q.y / q.z);
                        let (a, b) = ((x / s).floor(), (y / s).floor());
                        let inside = a >= -1.0 && a <= nx as f64 - 1.0 && b >= -1.0 && b <= ny as f64 - 1.0;
                        let margin = a >= -2.0 && a <= nx as f64 && b >= -2.0 && b <= ny as f64;
                        acc += if inside {
                            if (a + b) as i64 % 2 == 0 { dark } else { light }
                        } else if margin {
                            light
                        } else {
                            0.35
                        };
                    }
                }
                data[v * w + u] = ((acc / (SS * SS) as f64).clamp(0.0, 1.0) * 65535.0).round() as u16;
            }
        }
        GrayImage::new(w, hh, data)
    }

    fn homography(tilt: f64, spin: f64, shift: [f64; 2]) -> Matrix3<f64> {
        // K [r1 r2 t] for a board 80 mm away, tilted about its x axis.
        let k = Matrix3::new(700.0, 0.0, 320.0, 0.0, 700.0, 240.0, 0.0, 0.0, 1.0);
        let r = nalgebra::Rotation3::from_euler_angles(tilt, 0.2 * tilt, spin);
        let c = Vector3::new(16.0, 10.0, 0.0);
        let t = Vector3::new(shift[0], shift[1], 80.0) - r * c;
        let m = r.matrix();
        k * Matrix3::from_columns(&[m.column(0).into_owned(), m.column(1).into_owned(), t])
    }

    #[test]
    fn corners_are_found_in_order_to_three_hundredths_of_a_pixel() -> Result<()> {
        let board = Checkerboard { inner_corners: [9, 6], square_mm: 4.0 };
        for (k, (tilt, spin, shift)) in
            [(0.0, 0.1, [0.0, 0.0]), (0.75, -0.4, [5.0, -3.0]), (-0.85, 2.6, [-4.0, 4.0]), (0.5, 1.7, [0.0, 2.0])]
                .into_iter()
                .enumerate()
        {
            let h = homography(tilt, spin, shift);
            let img = render(&board, &h, 640, 480, 0.85, 0.1)?;
            let found = detect_board(&img, &board, &CornerParams::default())?;
            let (mut worst, mut sum) = (0.0f64, 0.0);
            for (p, o) in found.points.iter().zip(board.object_points()) {
                let q = h * Vector3::new(o.x, o.y, 1.0);
                let e = dist(*p, [q.x / q.z, q.y / q.z]);
                worst = worst.max(e);
                sum += e;
            }
            let mean = sum / board.len() as f64;
            assert!(mean < 0.03 && worst < 0.06, "pose {k}: corner error mean {mean:.4}, worst {worst:.4} px");
        }
        Ok(())
    }

    #[test]
    fn a_missing_or_wrong_board_is_named() -> Result<()> {
        let board = Checkerboard { inner_corners: [9, 6], square_mm: 4.0 };
        let blank = GrayImage::zeros(320, 240)?;
        let e = detect_board(&blank, &board, &CornerParams::default()).err().map(|e| e.to_string()).unwrap_or_default();
        assert!(e.contains("checkerboard not found") && e.contains("candidates"), "{e}");
        // A 10x7 board where 9x6 is asked for.
        let big = Checkerboard { inner_corners: [10, 7], square_mm: 3.5 };
        let img = render(&big, &homography(0.3, 0.1, [0.0, 0.0]), 640, 480, 0.85, 0.1)?;
        let e = detect_board(&img, &board, &CornerParams::default()).err().map(|e| e.to_string()).unwrap_or_default();
        assert!(e.contains("checkerboard not found") && e.contains("largest grid"), "{e}");
        Ok(())
    }
}
