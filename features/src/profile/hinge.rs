//! The robust method's per-side hinge fit: a continuous piecewise model (plate
//! line, optional bevel line, cubic weld flank bending away from the sensor)
//! fitted by weighted least squares, knots searched over the samples and
//! refined by golden section, and the bevel decision (F test, kinks, length).
//!
//! Contract: one side's points from its plate toward the crest, x increasing,
//! in mm; `None` when the window is too short or the fits are singular.

use super::robust::MEDIAN_HALF;
use super::walk::Line;
use crate::fit::{minimize_scan_golden, solve_leading};
use crate::signal::noise::running_median;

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

/// Number of columns of the hinge basis at most: 1, x, bevel hinge, weld powers.
pub(super) const MAX_BASIS: usize = 3 + WELD_DEGREE;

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
        let sol = solve_leading(&mut ata, &mut atb, m)?;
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

/// [`minimize_scan_golden`] with the hinge search's [`SCAN_CANDIDATES`] and
/// [`GOLDEN_ITERS`].
pub(super) fn minimize(cands: &[f64], lo: f64, hi: f64, f: &dyn Fn(f64) -> Option<f64>) -> Option<(f64, f64)> {
    minimize_scan_golden(cands, lo, hi, SCAN_CANDIDATES, GOLDEN_ITERS, f)
}

/// The refined fit of one side.
pub(super) struct Side {
    /// Weld toe (the last knot) on the model.
    pub(super) toe: [f64; 2],
    /// Plate line next to the weld.
    pub(super) plate: Line,
    /// Bevel: its start knot x and its line.
    pub(super) bevel: Option<(f64, Line)>,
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
    let zm = running_median(&zs, MEDIAN_HALF);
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
pub(super) fn fit_side(pts: &[[f64; 2]], bumps: &[f64], sigma: f64) -> Option<Side> {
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
