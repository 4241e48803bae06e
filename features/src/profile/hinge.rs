//! The robust method's per-side hinge fit: a continuous piecewise model (plate
//! line, optional bevel line, cubic weld flank bending away from the sensor)
//! fitted by weighted least squares, knots searched over the samples and
//! refined by golden section, and the bevel decision (F test, kinks, length).
//!
//! Contract: one side's points from its plate toward the crest, x increasing,
//! in mm; `None` when the window is too short or the fits are singular.

use super::robust::MEDIAN_HALF;
use super::scratch::{Pool, running_median_in};
use super::walk::Line;
use crate::fit::{minimize_scan_golden, solve_leading};
use std::cell::Cell;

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
/// Robust: most knot candidates a scan of the knot descent or the refinement
/// evaluates before looking closer at the best (they start next to a knot
/// already found, within a few grid steps or [`REFINE_RADIUS_MM`]).
pub const NEAR_SCAN_CANDIDATES: usize = 20;
/// Robust: golden-section steps refining a knot or the crest. The bracket is
/// two sample pitches, so 8 steps leave 2 % of it (about 1 µm at 0.05 mm
/// pitch), far below the stripe's noise (20 steps, and full scans near the
/// knots, gave widths within 0.007 mm of these on 1,200 simulated profiles,
/// at 40 % more hinge fits).
pub const GOLDEN_ITERS: usize = 8;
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

/// Entries of one suffix-sum row of [`Weights::suf`]: `Σw·Yʲ` (j ≤ 2·[`WELD_DEGREE`]),
/// `Σw·Yʲ·z` (j ≤ [`WELD_DEGREE`]) and the count of weighted points.
pub(super) const SUF: usize = 2 * WELD_DEGREE + 1 + WELD_DEGREE + 1 + 1;
/// Index of the first `Σw·Yʲ·z` entry in a suffix row.
const SUF_Z: usize = 2 * WELD_DEGREE + 1;
/// Index of the count in a suffix row.
const SUF_N: usize = SUF - 1;

/// Weights of a window's points and their running sums
/// `[Σw, Σwx, Σwx², Σwz, Σwxz, Σwz², n]` (scaled x, centred z) before each point,
/// and the suffix sums of the fast fit ([`Window::fit_masked`]).
struct Weights {
    w: Vec<f64>,
    cum: Vec<[f64; 7]>,
    /// Row `k`: the sums over the weighted points `k..` of the powers of
    /// `Y = X − X_last` (scaled x about the window's last point) and of `Y·z`
    /// (layout [`SUF`]); empty when the window is not sorted.
    suf: Vec<[f64; SUF]>,
    /// Scaled x of the window's last point.
    x_last: f64,
    /// Whether x never decreases (the running sums may then be used).
    sorted: bool,
    /// The last knot moments computed for the weld knot and for the bevel
    /// knot (a knot search varies one knot with the other fixed).
    memo: [Cell<Option<KnotMoments>>; 2],
}

/// Moments of the suffix from a knot `t` (by its bits), about it:
/// `Σw(X − T)ᵖ` and `Σw(X − T)ᵖz`.
type KnotMoments = (u64, [f64; SUF_Z], [f64; WELD_DEGREE + 1]);

impl Weights {
    /// Gives the buffers back to `pool`.
    fn give_back(self, pool: &mut Pool) {
        pool.f64s.put(self.w);
        pool.cum.put(self.cum);
        pool.suf.put(self.suf);
    }
}

/// Binomial coefficients `C(p, j)`, p ≤ 2·[`WELD_DEGREE`].
const BINOM: [[f64; SUF_Z]; SUF_Z] = {
    let mut t = [[0.0; SUF_Z]; SUF_Z];
    let mut p = 0;
    while p < SUF_Z {
        t[p][0] = 1.0;
        let mut j = 1;
        while j <= p {
            t[p][j] = t[p - 1][j - 1] + if j < p { t[p - 1][j] } else { 0.0 };
            j += 1;
        }
        p += 1;
    }
    t
};

/// An LDLᵀ factor of the kept columns `cols[..m]` of a [`Gram`]; `m = 0`:
/// none (nothing to reuse).
struct Ldl {
    cols: [usize; MAX_BASIS],
    m: usize,
    l: [[f64; MAX_BASIS]; MAX_BASIS],
    ld: [[f64; MAX_BASIS]; MAX_BASIS],
    d: [f64; MAX_BASIS],
}

impl Ldl {
    /// No factor.
    fn empty() -> Self {
        Self {
            cols: [usize::MAX; MAX_BASIS],
            m: 0,
            l: [[0.0; MAX_BASIS]; MAX_BASIS],
            ld: [[0.0; MAX_BASIS]; MAX_BASIS],
            d: [0.0; MAX_BASIS],
        }
    }
}

/// The normal equations of one knot placement over all columns (upper
/// triangle of `g`), the right side `r`, the number of columns and of
/// weighted points.
struct Gram {
    g: [[f64; MAX_BASIS]; MAX_BASIS],
    r: [f64; MAX_BASIS],
    cols: usize,
    used: usize,
}

/// Normalisation of one side's window.
struct Window<'a> {
    pts: &'a [[f64; 2]],
    deg: usize,
    xs: &'a [f64],
    xr: f64,
    zr: f64,
    scale: f64,
}

impl<'a> Window<'a> {
    /// The window of `pts`, their x copied into `xs`.
    fn new(pts: &'a [[f64; 2]], deg: usize, xs: &'a mut Vec<f64>) -> Option<Self> {
        xs.clear();
        xs.extend(pts.iter().map(|q| q[0]));
        let xs: &'a [f64] = xs;
        let n = pts.len() as f64;
        if pts.is_empty() {
            return None;
        }
        let xr = pts.iter().map(|q| q[0]).sum::<f64>() / n;
        let zr = pts.iter().map(|q| q[1]).sum::<f64>() / n;
        let (lo, hi) = pts.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), q| (a.min(q[0]), b.max(q[0])));
        let scale = hi - lo;
        (scale > 1e-9).then(|| Self { pts, deg: deg.clamp(1, WELD_DEGREE), xs, xr, zr, scale })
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
        // The fast path builds the normal equations once for all the masks.
        let gram = if self.fast(w, t1, t2) { Some(self.gram(w, t1, t2)?) } else { None };
        let mut ldl = Ldl::empty();
        let mut fit_masked = |keep: &[bool; MAX_BASIS]| match &gram {
            Some(g) => self.solve_gram(w, g, (t1, t2), keep, &mut ldl),
            None => self.fit_masked_plain(w, t1, t2, keep),
        };
        let quad = if t1.is_some() { 4 } else { 3 };
        let mut keep = [true; MAX_BASIS];
        let mut h = fit_masked(&keep)?;
        for k in quad..(quad + self.deg - 1).min(MAX_BASIS) {
            if h.coef.get(k).is_some_and(|&c| c < 0.0) {
                if let Some(v) = keep.get_mut(k) {
                    *v = false;
                }
                h = fit_masked(&keep)?;
            } else {
                break;
            }
        }
        Some(h)
    }

    /// Whether [`Window::gram`] applies: a sorted window and `t1 < t2`.
    fn fast(&self, wt: &Weights, t1: Option<f64>, t2: f64) -> bool {
        wt.sorted && t1.is_none_or(|t| t < t2) && !wt.suf.is_empty()
    }

    /// Weights for this window's points, with running sums for [`Window::fit`]
    /// (in buffers of `pool`, given back by [`Weights::give_back`]).
    fn weights(&self, w: Vec<f64>, pool: &mut Pool) -> Weights {
        let mut cum = pool.cum.take();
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
        let x_last = self.xs.last().map_or(0.0, |&x| (x - self.xr) / self.scale);
        let mut suf = pool.suf.take();
        if sorted {
            suf.resize(self.pts.len() + 1, [0.0; SUF]);
            let mut acc = [0.0; SUF];
            for (k, (q, &wi)) in self.pts.iter().zip(&w).enumerate().rev() {
                if wi > 0.0 {
                    let (y, z) = ((q[0] - self.xr) / self.scale - x_last, q[1] - self.zr);
                    let mut yp = wi;
                    for j in 0..SUF_Z {
                        if j <= WELD_DEGREE
                            && let Some(a) = acc.get_mut(SUF_Z + j)
                        {
                            *a += yp * z;
                        }
                        if let Some(a) = acc.get_mut(j) {
                            *a += yp;
                        }
                        yp *= y;
                    }
                    acc[SUF_N] += 1.0;
                }
                if let Some(row) = suf.get_mut(k) {
                    *row = acc;
                }
            }
        }
        Weights { w, cum, suf, x_last, sorted, memo: [Cell::new(None), Cell::new(None)] }
    }

    /// Weighted least squares with the basis columns flagged in `keep`: the
    /// fast fit ([`Window::fit_sums`]) on a sorted window with `t1 < t2`, else
    /// the plain one ([`Window::fit_masked_plain`]).
    #[cfg(test)]
    fn fit_masked(&self, wt: &Weights, t1: Option<f64>, t2: f64, keep: &[bool; MAX_BASIS]) -> Option<Hinge> {
        if self.fast(wt, t1, t2) {
            self.solve_gram(wt, &self.gram(wt, t1, t2)?, (t1, t2), keep, &mut Ldl::empty())
        } else {
            self.fit_masked_plain(wt, t1, t2, keep)
        }
    }

    /// The normal equations of the hinge model in O(1) from the suffix sums
    /// (the same solution as [`Window::fit_masked_plain`] up to rounding).
    ///
    /// With `X` the scaled x, the hinge columns `(X − T)ᵖ` are zero before their
    /// knot, so every entry is a sum over the suffix of points at or after a
    /// knot of a polynomial in `X − T`: the moments `Σw(X − T)ᵖ` and
    /// `Σw(X − T)ᵖz` follow from the suffix sums of `Y = X − X_last` by the
    /// binomial shift `(X − T)ᵖ = Σⱼ C(p, j) Yʲ (X_last − T)ᵖ⁻ʲ`. The suffix ends
    /// at the last point, so `|Y| ≤ X_last − T` on it: the shift adds terms no
    /// larger than `2ᵖ` times the moment itself (no cancellation to speak of).
    ///
    /// Returns the full normal equations (upper triangle), or `None` when no
    /// weighted point lies at or after the first knot (no hinge column).
    fn gram(&self, wt: &Weights, t1: Option<f64>, t2: f64) -> Option<Gram> {
        let first = t1.map_or(t2, |t| t.min(t2));
        let k0 = self.xs.partition_point(|&x| x < first);
        let tot = wt.cum.last().copied().unwrap_or([0.0; 7]);
        if wt.suf.get(k0).is_none_or(|r| !(r[SUF_N] > 0.0)) {
            return None;
        }
        let deg = self.deg.min(WELD_DEGREE);
        // Moments of the suffix from the knot `t`, about it: Σw(X − T)ᵖ (p ≤ np)
        // and Σw(X − T)ᵖz (p ≤ nz).
        let moments = |t: f64, np: usize, nz: usize| -> ([f64; SUF_Z], [f64; WELD_DEGREE + 1]) {
            let k = self.xs.partition_point(|&x| x < t);
            let row = wt.suf.get(k).copied().unwrap_or([0.0; SUF]);
            let u = wt.x_last - (t - self.xr) / self.scale;
            // (X − T)ᵖ = (Y + u)ᵖ = Σⱼ C(p, j) Yʲ uᵖ⁻ʲ.
            let mut up = [1.0; SUF_Z];
            for j in 1..SUF_Z {
                up[j] = up[j - 1] * u;
            }
            let (mut m, mut mz) = ([0.0; SUF_Z], [0.0; WELD_DEGREE + 1]);
            for p in 0..=np.min(SUF_Z - 1) {
                let c = &BINOM[p];
                m[p] = (0..=p).map(|j| c[j] * row[j] * up[p - j]).sum();
            }
            for p in 0..=nz.min(WELD_DEGREE) {
                let c = &BINOM[p];
                mz[p] = (0..=p).map(|j| c[j] * row[SUF_Z + j] * up[p - j]).sum();
            }
            (m, mz)
        };
        // Memoised per knot role: the same inputs give the same moments.
        let memo = |slot: usize, t: f64, np: usize, nz: usize| {
            let cell = wt.memo.get(slot)?;
            if let Some((bits, m, mz)) = cell.get()
                && bits == t.to_bits()
            {
                return Some((m, mz));
            }
            let (m, mz) = moments(t, np, nz);
            cell.set(Some((t.to_bits(), m, mz)));
            Some((m, mz))
        };
        let t2s = (t2 - self.xr) / self.scale;
        let (m2, n2) = memo(0, t2, 2 * deg, deg)?;
        // Full Gram matrix and right side over the columns 1, X, [(X − T1)], (X − T2)ᵖ.
        let mut g = [[0.0; MAX_BASIS]; MAX_BASIS];
        let mut r = [0.0; MAX_BASIS];
        g[0][0] = tot[0];
        g[0][1] = tot[1];
        g[1][1] = tot[2];
        r[0] = tot[3];
        r[1] = tot[4];
        let mut c = 2;
        if let Some(t1) = t1 {
            let t1s = (t1 - self.xr) / self.scale;
            let (m1, n1) = memo(1, t1, 2, 1)?;
            g[0][2] = m1[1];
            g[1][2] = m1[2] + t1s * m1[1];
            g[2][2] = m1[2];
            r[2] = n1[1];
            // Σw(X − T1)(X − T2)ᵖ = M₂(p+1) + (T2 − T1)·M₂(p) over the points after t2.
            for p in 1..=deg {
                g[2][2 + p] = m2[p + 1] + (t2s - t1s) * m2[p];
            }
            c = 3;
        }
        for p in 1..=deg {
            let i = c + p - 1;
            g[0][i] = m2[p];
            g[1][i] = m2[p + 1] + t2s * m2[p];
            for q in p..=deg {
                g[i][c + q - 1] = m2[p + q];
            }
            r[i] = n2[p];
        }
        Some(Gram { g, r, cols: c + deg, used: tot[6] as usize })
    }

    /// The fit of the columns of `gram` flagged in `keep`, solved by an LDLᵀ
    /// factorisation (the matrix is symmetric positive definite unless
    /// singular; a pivot not above `1e-13` times the largest diagonal entry is
    /// singular, as in [`solve_leading`]). The rows of `f`'s factor whose
    /// columns are the same are reused (a row only depends on the rows above),
    /// and the factor is left there for the next mask (none after a failure).
    /// In place: the factor is the size of many fits' arithmetic, and copying
    /// it in and out of an `Option` per solve cost a tenth of the profile's time.
    fn solve_gram(
        &self,
        wt: &Weights,
        gram: &Gram,
        (t1, t2): (Option<f64>, f64),
        keep: &[bool; MAX_BASIS],
        f: &mut Ldl,
    ) -> Option<Hinge> {
        let mut cols = [0usize; MAX_BASIS];
        let mut m = 0;
        for k in 0..gram.cols.min(MAX_BASIS) {
            if keep[k] {
                cols[m] = k;
                m += 1;
            }
        }
        let same = (0..m.min(f.m)).take_while(|&i| f.cols[i] == cols[i]).count();
        // From here on a failure leaves no factor to reuse.
        f.m = 0;
        if m <= 2 || gram.used < m + 1 {
            return None;
        }
        let a = |i: usize, j: usize| gram.g[cols[j]][cols[i]];
        let big = (0..m).map(|i| a(i, i).abs()).fold(0.0, f64::max);
        if !(big > 0.0) {
            return None;
        }
        // LDLᵀ by rows: `l` unit lower triangular, `ld[i][k] = l[i][k]·d[k]`.
        let (l, ld, d) = (&mut f.l, &mut f.ld, &mut f.d);
        for i in same..m {
            for j in 0..i {
                let mut v = a(i, j);
                for k in 0..j {
                    v -= ld[i][k] * l[j][k];
                }
                ld[i][j] = v;
                l[i][j] = v / d[j];
            }
            let mut di = a(i, i);
            for k in 0..i {
                di -= l[i][k] * ld[i][k];
            }
            d[i] = di;
            if !(di > big * 1e-13) {
                return None;
            }
        }
        if !(0..same).all(|i| d[i] > big * 1e-13) {
            return None;
        }
        let (l, d) = (&f.l, &f.d);
        let mut atb = [0.0; MAX_BASIS];
        let mut y = [0.0; MAX_BASIS];
        for i in 0..m {
            atb[i] = gram.r[cols[i]];
            let mut v = atb[i];
            for k in 0..i {
                v -= l[i][k] * y[k];
            }
            y[i] = v;
        }
        let mut x = [0.0; MAX_BASIS];
        for i in (0..m).rev() {
            let mut v = y[i] / d[i];
            for k in i + 1..m {
                v -= l[k][i] * x[k];
            }
            x[i] = v;
        }
        if !x.iter().all(|v| v.is_finite()) {
            return None;
        }
        f.cols = cols;
        f.m = m;
        let mut coef = [0.0; MAX_BASIS];
        for (v, &k) in x.iter().zip(cols.iter()).take(m) {
            if let Some(cf) = coef.get_mut(k) {
                *cf = *v;
            }
        }
        let zz = wt.cum.last().map_or(0.0, |t| t[5]);
        let fitted: f64 = x.iter().zip(atb.iter()).take(m).map(|(a, b)| a * b).sum();
        let h = Hinge { coef, sse: (zz - fitted).max(0.0), t1, t2 };
        h.sse.is_finite().then_some(h)
    }

    /// The hinge of the normal equations `ata · x = atb` on the columns `cols`.
    #[allow(clippy::too_many_arguments)]
    fn solved(
        &self,
        wt: &Weights,
        mut ata: [[f64; MAX_BASIS]; MAX_BASIS],
        mut atb: [f64; MAX_BASIS],
        m: usize,
        cols: &[usize; MAX_BASIS],
        t1: Option<f64>,
        t2: f64,
    ) -> Option<Hinge> {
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

    /// The plain weighted least squares with the basis columns flagged in
    /// `keep`, the reference of [`Window::fit_sums`]. The points before the
    /// first knot only see the plate line: their sums come from the running
    /// sums, the rest are accumulated one by one.
    fn fit_masked_plain(&self, wt: &Weights, t1: Option<f64>, t2: f64, keep: &[bool; MAX_BASIS]) -> Option<Hinge> {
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
        self.solved(wt, ata, atb, m, &cols, t1, t2)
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

/// [`crate::fit::minimize_scan_golden`] (without its allocation) with the hinge search's [`SCAN_CANDIDATES`] and
/// [`GOLDEN_ITERS`].
pub(super) fn minimize(cands: &[f64], lo: f64, hi: f64, f: &dyn Fn(f64) -> Option<f64>) -> Option<(f64, f64)> {
    minimize_scan_golden(cands, lo, hi, SCAN_CANDIDATES, GOLDEN_ITERS, f)
}

/// [`minimize`] with [`NEAR_SCAN_CANDIDATES`]: a scan near a knot already found.
fn minimize_near(cands: &[f64], lo: f64, hi: f64, f: &dyn Fn(f64) -> Option<f64>) -> Option<(f64, f64)> {
    minimize_scan_golden(cands, lo, hi, NEAR_SCAN_CANDIDATES, GOLDEN_ITERS, f)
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
fn fit_window(win: &Window, w: &Weights, pool: &mut Pool) -> Option<Chosen> {
    let (mut sub_pts, mut sub_xs, mut knots) = (pool.pts.take(), pool.f64s.take(), pool.f64s.take());
    let r = fit_window_in(win, w, (&mut sub_pts, &mut sub_xs, &mut knots), pool);
    pool.pts.put(sub_pts);
    pool.f64s.put(sub_xs);
    pool.f64s.put(knots);
    r
}

/// [`fit_window`] with its buffers: the subsample's points and x, the knot grid.
fn fit_window_in(
    win: &Window,
    w: &Weights,
    (sub_pts, sub_xs, knots): (&mut Vec<[f64; 2]>, &mut Vec<f64>, &mut Vec<f64>),
    pool: &mut Pool,
) -> Option<Chosen> {
    let m = win.pts.len();
    let (lo, hi) = win.knot_range()?;
    let f0 = |t: f64| win.fit(w, None, t).map(|h| h.sse);
    let (t0, _) = minimize(win.xs, lo, hi, &f0)?;
    let h0 = win.fit(w, None, t0)?;
    let single = Chosen { h: h0, bevel: false };
    // Coarse grid of knot pairs on a subsample.
    let step = m.div_ceil(GRID_POINTS).max(1);
    sub_pts.extend(win.pts.iter().step_by(step).copied());
    let Some(sub) = Window::new(sub_pts, win.deg, sub_xs) else { return Some(single) };
    let mut sub_w = pool.f64s.take();
    sub_w.extend(w.w.iter().step_by(step).copied());
    let sub_w = sub.weights(sub_w, pool);
    let kstep = m.div_ceil(GRID_KNOTS).max(1);
    knots.extend(win.xs.iter().copied().filter(|&t| t > lo && t < hi).step_by(kstep));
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
    sub_w.give_back(pool);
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
        if let Some((t, v)) = minimize_near(win.xs, b1.0.max(lo), b1.1.min(t2 - MIN_KNOT_GAP_MM), &f1)
            && v < cur
        {
            (t1, cur) = (t, v);
        }
        let f2 = |t: f64| win.fit(w, Some(t1), t).map(|h| h.sse);
        let mut moved = false;
        if let Some((t, v)) = minimize_near(win.xs, b2.0.max(t1 + MIN_KNOT_GAP_MM), b2.1.min(hi), &f2)
            && v < cur
        {
            (t2, cur, moved) = (t, v, true);
        }
        // With the weld knot where it was, the next round would scan the
        // bevel knot exactly as this one did and change nothing.
        if !moved || !(cur < before * (1.0 - 1e-9)) {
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
fn despike(pts: &[[f64; 2]], thr: f64, pool: &mut Pool) -> Vec<f64> {
    let (mut zs, mut zm, mut w) = (pool.f64s.take(), pool.f64s.take(), pool.f64s.take());
    zs.extend(pts.iter().map(|q| q[1]));
    running_median_in(&zs, MEDIAN_HALF, &mut zm);
    w.extend(zs.iter().zip(&zm).map(|(z, m)| if (z - m).abs() > thr { 0.0 } else { 1.0 }));
    pool.f64s.put(zs);
    pool.f64s.put(zm);
    w
}

/// Refines the knots of a model near `t1`/`t2`, each within `r`.
fn refine(win: &Window, w: &Weights, t1: Option<f64>, t2: f64, r: f64) -> Option<Hinge> {
    let (lo, hi) = win.knot_range()?;
    let Some(mut t1) = t1 else {
        let f = |t: f64| win.fit(w, None, t).map(|h| h.sse);
        let (t, _) = minimize_near(win.xs, (t2 - r).max(lo), (t2 + r).min(hi), &f)?;
        return win.fit(w, None, t);
    };
    let mut t2 = t2;
    let (c1, c2) = (t1, t2);
    let mut cur = win.fit(w, Some(t1), t2).map_or(f64::INFINITY, |h| h.sse);
    for _ in 0..MAX_DESCENT_ROUNDS {
        let before = cur;
        let f1 = |t: f64| win.fit(w, Some(t), t2).map(|h| h.sse);
        if let Some((t, v)) = minimize_near(win.xs, (c1 - r).max(lo), (c1 + r).min(t2 - MIN_KNOT_GAP_MM), &f1)
            && v < cur
        {
            (t1, cur) = (t, v);
        }
        let f2 = |t: f64| win.fit(w, Some(t1), t).map(|h| h.sse);
        let mut moved = false;
        if let Some((t, v)) = minimize_near(win.xs, (c2 - r).max(t1 + MIN_KNOT_GAP_MM), (c2 + r).min(hi), &f2)
            && v < cur
        {
            (t2, cur, moved) = (t, v, true);
        }
        // As in fit_window_in: an unmoved weld knot ends the descent.
        if !moved || !(cur < before * (1.0 - 1e-9)) {
            break;
        }
    }
    win.fit(w, Some(t1), t2)
}

/// Hinge fit of one side: `pts` ordered from the plate toward the crest (the
/// last point), x increasing; `bumps` zero-weights spatter. Pass 1 decides
/// whether there is a bevel and locates the knots; pass 2 trims the outliers of
/// that model and refines the knots near the first ones.
pub(super) fn fit_side(pts: &[[f64; 2]], bumps: &[f64], sigma: f64, pool: &mut Pool) -> Option<Side> {
    let mut xs = pool.f64s.take();
    let r = fit_side_in(pts, bumps, sigma, &mut xs, pool);
    pool.f64s.put(xs);
    r
}

/// [`fit_side`] with the buffer of the window's x.
fn fit_side_in(pts: &[[f64; 2]], bumps: &[f64], sigma: f64, xs: &mut Vec<f64>, pool: &mut Pool) -> Option<Side> {
    let win = Window::new(pts, WELD_DEGREE, xs)?;
    let mut w = despike(pts, (DESPIKE_SIGMA_K * sigma).max(DESPIKE_FLOOR_MM), pool);
    for (wi, b) in w.iter_mut().zip(bumps) {
        *wi *= b;
    }
    let w = win.weights(w, pool);
    let Some(pass1) = fit_window(&win, &w, pool) else {
        w.give_back(pool);
        return None;
    };
    let toe1 = pass1.h.t2;
    let thr = (TRIM_K * sigma).max(TRIM_FLOOR_MM);
    let mut w2 = pool.f64s.take();
    w2.extend(
        pts.iter().zip(&w.w).map(|(q, wi)| if (q[1] - win.eval(&pass1.h, q[0])).abs() > thr { 0.0 } else { *wi }),
    );
    w.give_back(pool);
    let t1 = if pass1.bevel { pass1.h.t1 } else { None };
    let w2 = win.weights(w2, pool);
    let refined = refine(&win, &w2, t1, toe1, REFINE_RADIUS_MM).map(|h| side_of(&win, &h));
    w2.give_back(pool);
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

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// A sorted window: `n` points with pitches in [0.5, 1.5]·`pitch`, a
    /// plate line, a cubic flank after `toe` (as a fraction of the span) and
    /// noise from the `jitter` values; weights 0 where `drop` says so.
    fn window(n: usize, pitch: f64, toe: f64, jitter: &[f64], drop: &[bool]) -> (Vec<[f64; 2]>, Vec<f64>) {
        let mut x = 3.0;
        let mut pts = Vec::with_capacity(n);
        for k in 0..n {
            let j = jitter.get(k % jitter.len().max(1)).copied().unwrap_or(0.0);
            x += pitch * (1.0 + j);
            pts.push([x, 0.0]);
        }
        let (x0, x1) = (pts.first().map_or(0.0, |q| q[0]), pts.last().map_or(1.0, |q| q[0]));
        let xt = x0 + toe * (x1 - x0);
        for (k, q) in pts.iter_mut().enumerate() {
            let j = jitter.get((k * 7 + 3) % jitter.len().max(1)).copied().unwrap_or(0.0);
            let h = (q[0] - xt).max(0.0);
            q[1] = 200.0 + 0.05 * q[0] - 0.4 * h + 0.08 * h * h - 0.01 * h * h * h + 0.01 * j;
        }
        let w =
            (0..n).map(|k| if drop.get(k % drop.len().max(1)).copied().unwrap_or(false) { 0.0 } else { 1.0 }).collect();
        (pts, w)
    }

    proptest! {
        #[test]
        fn suffix_sum_fit_equals_the_plain_fit(
            n in 20usize..400,
            pitch in 0.02f64..0.3,
            toe in 0.2f64..0.7,
            jitter in proptest::collection::vec(-0.5f64..0.5, 1..50),
            drop in proptest::collection::vec(proptest::bool::weighted(0.1), 1..30),
            f1 in 0.0f64..1.0,
            f2 in 0.0f64..1.0,
            bevel in proptest::bool::ANY,
            mask in 0usize..4,
        ) {
            let (pts, w) = window(n, pitch, toe, &jitter, &drop);
            let mut xs = Vec::new();
            let mut pool = Pool::default();
            let win = Window::new(&pts, WELD_DEGREE, &mut xs).ok_or_else(|| TestCaseError::fail("window"))?;
            let wt = win.weights(w, &mut pool);
            let (lo, hi) = win.knot_range().ok_or_else(|| TestCaseError::fail("range"))?;
            let t2 = lo + (hi - lo) * (0.05 + 0.9 * f2);
            let t1 = bevel.then_some(lo + (t2 - lo) * f1 * 0.95);
            let mut keep = [true; MAX_BASIS];
            let quad = if t1.is_some() { 4 } else { 3 };
            if mask & 1 == 1 { keep[quad] = false; }
            if mask & 2 == 2 { keep[quad + 1] = false; }
            let fast = win.fit_masked(&wt, t1, t2, &keep);
            let plain = win.fit_masked_plain(&wt, t1, t2, &keep);
            match (fast, plain) {
                (Some(a), Some(b)) => {
                    let zz = wt.cum.last().map_or(1.0, |t| t[5]);
                    prop_assert!((a.sse - b.sse).abs() <= 1e-9 * (1.0 + zz) + 1e-9 * b.sse, "sse {} vs {}", a.sse, b.sse);
                    for q in &pts {
                        let (za, zb) = (win.eval(&a, q[0]), win.eval(&b, q[0]));
                        prop_assert!((za - zb).abs() < 1e-7, "z {za} vs {zb} at {}", q[0]);
                    }
                    // And the constrained fit (negative curvature terms dropped) agrees.
                    let (ca, cb) = (win.fit(&wt, t1, t2), plain_fit(&win, &wt, t1, t2));
                    prop_assert_eq!(ca.is_some(), cb.is_some());
                    if let (Some(ca), Some(cb)) = (ca, cb) {
                        prop_assert!((ca.sse - cb.sse).abs() <= 1e-9 * (1.0 + zz) + 1e-9 * cb.sse);
                    }
                }
                (None, None) => {}
                (a, b) => prop_assert!(false, "fast {:?} plain {:?}", a.map(|h| h.sse), b.map(|h| h.sse)),
            }
        }
    }

    /// [`Window::fit`] on the plain fit.
    fn plain_fit(win: &Window, w: &Weights, t1: Option<f64>, t2: f64) -> Option<Hinge> {
        let quad = if t1.is_some() { 4 } else { 3 };
        let mut keep = [true; MAX_BASIS];
        let mut h = win.fit_masked_plain(w, t1, t2, &keep)?;
        for k in quad..(quad + win.deg - 1).min(MAX_BASIS) {
            if h.coef.get(k).is_some_and(|&c| c < 0.0) {
                keep[k] = false;
                h = win.fit_masked_plain(w, t1, t2, &keep)?;
            } else {
                break;
            }
        }
        Some(h)
    }
}
