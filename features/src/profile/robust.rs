//! The robust method (`ProfileMethod::Robust`, module doc of `profile`): noise
//! σ and the walk threshold, the wall curvature taken out and put back, the
//! coarse regions and crest, spatter bumps, the two side fits ([`super::hinge`])
//! and the crest polynomial.
//!
//! Contract: as `segment_profile`; results in the frame of the input points.

use super::hinge::{MAX_BASIS, MIN_PLATE_FIT_POINTS, SIGMA_FLOOR_MM, TRIM_FLOOR_MM, TRIM_K, fit_side, minimize};
use super::scratch::{Pool, noise_sigma_in, running_median_in};
use super::walk::{
    BUMP_CONFIRM_MM, BUMP_MAX_MM, CURVE_MIN_POINTS, CURVE_MIN_SPAN_MM, Line, MAX_WALL_CURV, Seed, Walk, lmeds,
    robust_seed, seeded_walk,
};
use super::{MIN_WELD_POINTS, ProfileParams, ProfileSegmentation, chord_frame, dot, no_weld, region, sub};
use crate::Result;
use crate::fit::{fit_polynomial, solve_leading};

/// Robust: the walk threshold is this many noise σ (at most `d_s`).
pub const COARSE_SIGMA_K: f64 = 5.0;
/// Robust: smallest walk threshold, mm.
pub const COARSE_TAU_FLOOR_MM: f64 = 0.03;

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

/// Robust: half-length of the running medians (crest search, spike test), samples.
pub const MEDIAN_HALF: usize = 2;
/// Robust: half-width of the crest fit window, as a fraction of the weld width.
pub const CREST_WINDOW_FRAC: f64 = 0.15;
/// Robust: smallest half-width of the crest fit window, mm.
pub const CREST_WINDOW_MIN_MM: f64 = 0.5;
/// Robust: polynomial degree of the crest fit.
pub const CREST_DEGREE: usize = 2;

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

/// Zero weights for bumps (spatter) on a walked plate `pts[..=last]`: short runs
/// toward the sensor from `line` that come back to it (module doc).
fn mark_bumps(pts: &[[f64; 2]], walk_line: &Line, last: usize, sigma: f64, w: &mut [f64], pool: &mut Pool) {
    let (mut d, mut eval) = (pool.f64s.take(), pool.pts.take());
    mark_bumps_in(pts, walk_line, last, sigma, w, (&mut d, &mut eval));
    pool.f64s.put(d);
    pool.pts.put(eval);
}

/// [`mark_bumps`] with the buffers `d` (LMedS residuals, then distances from
/// the line) and `eval` (the LMedS points).
fn mark_bumps_in(
    pts: &[[f64; 2]],
    walk_line: &Line,
    last: usize,
    sigma: f64,
    w: &mut [f64],
    (d, eval): (&mut Vec<f64>, &mut Vec<[f64; 2]>),
) {
    // The walk's line leans toward the weld it overshot: refit robustly on the
    // plate short of the walk's end.
    let x_end = pts.get(last).map_or(0.0, |q| q[0]) - BUMP_GUARD_MM;
    let k_end = pts.iter().take(last + 1).take_while(|q| q[0] <= x_end).count();
    let robust =
        pts.get(..k_end).filter(|p| p.len() >= MIN_PLATE_FIT_POINTS).and_then(|p| lmeds(p, d, eval)).map(|r| r.1);
    let line = &robust.unwrap_or(*walk_line);
    let hi_thr = (BUMP_SIGMA_K * sigma).max(BUMP_FLOOR_MM);
    let lo_thr = BUMP_EDGE_SIGMA_K * sigma;
    d.clear();
    d.extend(pts.iter().take(last + 1).map(|q| line.at(q[0]) - q[1]));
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
        let (back, off) = d
            .iter()
            .enumerate()
            .skip(b)
            .take_while(|(j, _)| *j < b + BUMP_RETURN_POINTS || x(*j) - xb <= BUMP_CONFIRM_MM)
            .fold((0usize, 0usize), |(n, off), (_, v)| (n + 1, off + usize::from(v.abs() > hi_thr)));
        let returns = if off <= 1 { back } else { 0 };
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
fn crest_fit(pts: &[[f64; 2]], p1: [f64; 2], p2: [f64; 2], pool: &mut Pool) -> Option<(f64, [f64; 2])> {
    let (mut sv, mut local) = (pool.pts.take(), pool.pts.take());
    let (mut vs, mut smooth, mut w, mut res) = (pool.f64s.take(), pool.f64s.take(), pool.f64s.take(), pool.f64s.take());
    let r = crest_fit_in(pts, p1, p2, (&mut sv, &mut local), (&mut vs, &mut smooth, &mut w, &mut res));
    pool.pts.put(sv);
    pool.pts.put(local);
    for v in [vs, smooth, w, res] {
        pool.f64s.put(v);
    }
    r
}

/// Point buffers of [`crest_fit_in`].
type PtsBufs<'a> = (&'a mut Vec<[f64; 2]>, &'a mut Vec<[f64; 2]>);
/// Value buffers of [`crest_fit_in`].
type F64Bufs<'a> = (&'a mut Vec<f64>, &'a mut Vec<f64>, &'a mut Vec<f64>, &'a mut Vec<f64>);

/// [`crest_fit`] with its buffers.
fn crest_fit_in(
    pts: &[[f64; 2]],
    p1: [f64; 2],
    p2: [f64; 2],
    (sv, local): PtsBufs,
    (vs, smooth, w, res): F64Bufs,
) -> Option<(f64, [f64; 2])> {
    let (u, nrm, width) = chord_frame(p1, p2)?;
    sv.extend(pts.iter().filter(|q| q[0] > p1[0] && q[0] < p2[0]).map(|q| {
        let r = sub(*q, p1);
        [dot(r, u), dot(r, nrm)]
    }));
    vs.extend(sv.iter().map(|q| q[1]));
    running_median_in(vs, MEDIAN_HALF, smooth);
    let (k, v_med) = smooth.iter().copied().enumerate().max_by(|a, b| a.1.total_cmp(&b.1))?;
    let mut sc = sv.get(k)?[0];
    let mut best = (v_med, sc);
    let hw = (CREST_WINDOW_FRAC * width).max(CREST_WINDOW_MIN_MM);
    for _ in 0..2 {
        local.clear();
        local.extend(sv.iter().copied().filter(|q| (q[0] - sc).abs() <= hw));
        if local.len() < CREST_DEGREE + 3 {
            break;
        }
        w.clear();
        w.resize(local.len(), 1.0);
        let mut poly = fit_polynomial(local, None, CREST_DEGREE)?;
        for _ in 0..2 {
            res.clear();
            res.extend(local.iter().map(|q| q[1] - poly.at(q[0])));
            // `vs` is free again: the absolute residuals for their median.
            vs.clear();
            vs.extend(res.iter().map(|r| r.abs()));
            let thr =
                (TRIM_K * crate::stats::MAD_TO_SIGMA * crate::stats::median(vs).unwrap_or(0.0)).max(TRIM_FLOOR_MM);
            if !trim_weights(res, thr, w) {
                break;
            }
            poly = fit_polynomial(local, Some(w), CREST_DEGREE)?;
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
fn far_hull(pts: &[[f64; 2]], hull: &mut Vec<[f64; 2]>) {
    hull.clear();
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
/// `mir` is `pts` mirrored (reversed, x negated), `seeds` the robust seeds of
/// both.
fn wall_curvature(
    (pts, mir): (&[[f64; 2]], &[[f64; 2]]),
    seeds: (Option<Seed>, Option<Seed>),
    p: &ProfileParams,
    (tau, sigma): (f64, f64),
    pool: &mut Pool,
) -> Option<(f64, f64)> {
    let n = pts.len();
    let wa = seeded_walk(pts, seeds.0, p, tau, true, pool).ok()?;
    let la = wa.last;
    wa.give_back(pool);
    let wb = seeded_walk(mir, seeds.1, p, tau, true, pool).ok()?;
    let lb = n.checked_sub(1 + wb.last);
    wb.give_back(pool);
    let lb = lb?;
    let (mut rows, mut side, mut w, mut res) = (pool.pts.take(), pool.f64s.take(), pool.f64s.take(), pool.f64s.take());
    let r = wall_fit(pts, (la, lb), sigma, (&mut rows, &mut side), (&mut w, &mut res));
    pool.pts.put(rows);
    for v in [side, w, res] {
        pool.f64s.put(v);
    }
    r
}

/// The trimmed wall fit of [`wall_curvature`] on the plates outside the
/// walked breaks `la`, `lb`, with its buffers (rows as scaled x and z, the
/// plate of each row, weights, residuals).
fn wall_fit(
    pts: &[[f64; 2]],
    (la, lb): (usize, usize),
    sigma: f64,
    (rows, sides): (&mut Vec<[f64; 2]>, &mut Vec<f64>),
    (w, res): (&mut Vec<f64>, &mut Vec<f64>),
) -> Option<(f64, f64)> {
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
    // Columns: [A, A·x, B, B·x, x²], the unused plate's left out; a row is
    // its scaled x, its z and its plate (0 or 1).
    let z_ref = pts.get(la).map_or(0.0, |a| a[1]);
    for q in pts {
        let side = if use_a && q[0] <= xa && q[0] >= x_first {
            0.0
        } else if use_b && q[0] >= xb {
            1.0
        } else {
            continue;
        };
        rows.push([(q[0] - xc) / scale, q[1] - z_ref]);
        sides.push(side);
    }
    let row = |k: usize| -> ([f64; 5], f64) {
        let (Some(&[x, z]), Some(&side)) = (rows.get(k), sides.get(k)) else { return ([0.0; 5], 0.0) };
        let mut r = [0.0; 5];
        let (c0, c1) = if side == 0.0 { (0, 1) } else { (2, 3) };
        if let Some(v) = r.get_mut(c0) {
            *v = 1.0;
        }
        if let Some(v) = r.get_mut(c1) {
            *v = x;
        }
        r[4] = x * x;
        (r, z)
    };
    let mut cols = [0usize; 5];
    let mut m = 0;
    for (c, u) in [(0, use_a), (1, use_a), (2, use_b), (3, use_b), (4, true)] {
        if u && let Some(v) = cols.get_mut(m) {
            *v = c;
            m += 1;
        }
    }
    let cols = cols.get(..m).unwrap_or(&[]);
    w.clear();
    w.resize(rows.len(), 1.0);
    let thr = CURVE_TRIM_K * sigma.max(SIGMA_FLOOR_MM);
    let mut result = None;
    for _ in 0..=CURVE_TRIM_ROUNDS {
        let mut ata = [[0.0; MAX_BASIS]; MAX_BASIS];
        let mut atb = [0.0; MAX_BASIS];
        let mut used = 0usize;
        for (k, &wi) in w.iter().enumerate() {
            if !(wi > 0.0) {
                continue;
            }
            let (r, z) = &row(k);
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
        let sol = solve_leading(&mut ata, &mut atb, m)?;
        let inv = solve_leading(&mut ata2, &mut unit, m)?;
        let at = |r: &[f64; 5]| {
            cols.iter()
                .enumerate()
                .map(|(i, &c)| sol.get(i).copied().unwrap_or(0.0) * r.get(c).copied().unwrap_or(0.0))
                .sum::<f64>()
        };
        res.clear();
        res.extend((0..rows.len()).map(|k| {
            let (r, z) = row(k);
            z - at(&r)
        }));
        let sse: f64 = res.iter().zip(w.iter()).map(|(e, wi)| wi * e * e).sum();
        let var = (sse / (used - m) as f64).max(SIGMA_FLOOR_MM * SIGMA_FLOOR_MM);
        let c = sol.get(m - 1).copied().unwrap_or(0.0);
        let se = (var * inv.get(m - 1).copied().unwrap_or(0.0).max(0.0)).sqrt();
        result = Some((c / (scale * scale), c.abs() >= CURVE_T_MIN * se));
        if !trim_weights(res, thr, w) {
            break;
        }
    }
    let (curv, significant) = result?;
    (significant && curv.is_finite()).then_some((curv.clamp(-MAX_WALL_CURV, MAX_WALL_CURV), xc))
}

/// The robust method (module doc): the wall curvature, if any, is taken out of
/// the profile before the segmentation and put back into the results.
///
/// The robust seeds of the profile's two ends serve both the wall's walks
/// and, when the wall is flat, the segmentation's: they are found once.
pub(super) fn robust(
    pts: &[[f64; 2]],
    index: &[usize],
    p: &ProfileParams,
    pool: &mut Pool,
) -> Result<ProfileSegmentation> {
    let mut buf = pool.f64s.take();
    let sigma = noise_sigma_in(pts, &mut buf);
    pool.f64s.put(buf);
    let tau = (COARSE_SIGMA_K * sigma).max(COARSE_TAU_FLOOR_MM).min(p.ds_mm);
    // Each end in its own frame: reversed order, x mirrored, so x grows toward the weld.
    let mut mir = pool.pts.take();
    mir.extend(pts.iter().rev().map(|q| [-q[0], q[1]]));
    let seeds = (robust_seed(pts, 0, p.seed_points, pool), robust_seed(&mir, 0, p.seed_points, pool));
    let r = match wall_curvature((pts, &mir), seeds, p, (tau, sigma), pool) {
        Some((curv, xc)) => {
            let (mut flat, mut flat_mir) = (pool.pts.take(), pool.pts.take());
            flat.extend(pts.iter().map(|q| [q[0], q[1] - curv * (q[0] - xc).powi(2)]));
            flat_mir.extend(flat.iter().rev().map(|q| [-q[0], q[1]]));
            let seeds = (robust_seed(&flat, 0, p.seed_points, pool), robust_seed(&flat_mir, 0, p.seed_points, pool));
            let r = robust_flat(pts, (&flat, &flat_mir), seeds, index, p, (sigma, tau), (curv, xc), pool);
            pool.pts.put(flat);
            pool.pts.put(flat_mir);
            r
        }
        None => robust_flat(pts, (pts, &mir), seeds, index, p, (sigma, tau), (0.0, 0.0), pool),
    };
    pool.pts.put(mir);
    r
}

/// The robust segmentation of `pts` = `orig` less the wall term
/// `wall.0 · (x − wall.1)²`, `mir` mirrored, `seeds` their robust seeds;
/// results in the frame of `orig`.
#[allow(clippy::too_many_arguments)]
fn robust_flat(
    orig: &[[f64; 2]],
    (pts, mir): (&[[f64; 2]], &[[f64; 2]]),
    seeds: (Option<Seed>, Option<Seed>),
    index: &[usize],
    p: &ProfileParams,
    (sigma, tau): (f64, f64),
    wall: (f64, f64),
    pool: &mut Pool,
) -> Result<ProfileSegmentation> {
    let wa = seeded_walk(pts, seeds.0, p, tau, false, pool)?;
    let wb = match seeded_walk(mir, seeds.1, p, tau, false, pool) {
        Ok(wb) => wb,
        Err(e) => {
            wa.give_back(pool);
            return Err(e);
        }
    };
    let (mut zs, mut zm, mut wf, mut wm) = (pool.f64s.take(), pool.f64s.take(), pool.f64s.take(), pool.f64s.take());
    let (mut between, mut hull) = (pool.pts.take(), pool.pts.take());
    let r = robust_walked(
        orig,
        (pts, mir),
        (&wa, &wb),
        index,
        (sigma, wall),
        (&mut zs, &mut zm, &mut wf, &mut wm),
        (&mut between, &mut hull),
        pool,
    );
    wa.give_back(pool);
    wb.give_back(pool);
    for v in [zs, zm, wf, wm] {
        pool.f64s.put(v);
    }
    pool.pts.put(between);
    pool.pts.put(hull);
    r
}

/// [`robust_flat`] once the plates are walked, with its buffers: z and its
/// running median, the bump weights of both sides, the points between the
/// plates and their hull.
#[allow(clippy::too_many_arguments)]
fn robust_walked(
    orig: &[[f64; 2]],
    (pts, mir): (&[[f64; 2]], &[[f64; 2]]),
    (wa, wb): (&Walk, &Walk),
    index: &[usize],
    (sigma, wall): (f64, (f64, f64)),
    (zs, zm, wf, wm): F64Bufs,
    (between, hull): PtsBufs,
    pool: &mut Pool,
) -> Result<ProfileSegmentation> {
    let n = pts.len();
    let (curv, xc) = wall;
    let bend = |q: [f64; 2]| [q[0], q[1] + curv * (q[0] - xc).powi(2)];
    let flat = || no_weld("plane A/B covers the whole profile (no region break)");
    let (ba, bb) = (wa.brk.ok_or_else(flat)?, wb.brk.ok_or_else(flat)?);
    let (la, lb) = (wa.last, n - 1 - wb.last);
    if lb <= la + 1 {
        return Err(no_weld("the plates grown from both ends meet"));
    }
    // Coarse crest: the (median-smoothed) point highest above the far-side hull of
    // the points between the plates (the hull runs along the bevels and under the cap).
    zs.extend(pts.iter().map(|q| q[1]));
    running_median_in(zs, MEDIAN_HALF, zm);
    between.extend((la..=lb).filter_map(|k| Some([pts.get(k)?[0], *zm.get(k)?])));
    far_hull(between, hull);
    let crest = between
        .iter()
        .enumerate()
        .filter_map(|(k, q)| Some((la + k, hull_at(hull, q[0])? - q[1])))
        .max_by(|a, b| a.1.total_cmp(&b.1))
        .filter(|c| c.1 > 0.0)
        .ok_or_else(|| no_weld("nothing between the plates rises above them"))?
        .0;
    if crest <= la || crest >= lb {
        return Err(no_weld("no bulge between the plates"));
    }
    wf.resize(n, 1.0);
    wm.resize(n, 1.0);
    mark_bumps(pts, &wa.line, wa.last, sigma, wf, pool);
    mark_bumps(mir, &wb.line, wb.last, sigma, wm, pool);
    let sa = window_start(pts, wa, ba);
    let sb = window_start(mir, wb, bb);
    let left = pts
        .get(sa..=crest)
        .and_then(|w| fit_side(w, wf.get(sa..=crest)?, sigma, pool))
        .ok_or_else(|| no_weld("the hinge fit of the start side failed"))?;
    let right = mir
        .get(sb..=n - 1 - crest)
        .and_then(|w| fit_side(w, wm.get(sb..=n - 1 - crest)?, sigma, pool))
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
    let (height, crest_mm) = crest_fit(orig, start, end, pool).ok_or_else(|| no_weld("the crest fit failed"))?;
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
