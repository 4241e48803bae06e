//! Line Hough transform (Duda & Hart 1972) of a sparse point set, for the two
//! stripes of a cross-line laser (Zeng et al. 2016 §3): θ in 1° bins over
//! [0, π), ρ = u·cos θ + v·sin θ in 2 px bins; the two strongest lines a
//! given angle apart, and each refitted by total least squares to the points
//! near it. Written here because the accumulator is filled one angle at a
//! time into a single ρ row that stays in L1 (its peak found while voting
//! and un-voting, so no (θ, ρ) array is scattered over, scanned or cleared),
//! which the general-purpose crates (imageproc's `detect_lines`) do not do.
//!
//! Contract: points `[u, v]` in pixels of a `w × h` image; lines `(θ, ρ,
//! votes)` with θ in radians in [0, π) and ρ in pixels from the image origin;
//! `None` for a line with fewer than `min_votes`. The fast transform equals
//! the plain per-point reference (proptest below). Buffers are reused.

/// Hough angle bins (1°).
pub const THETA_BINS: usize = 180;
/// Hough distance bin (px).
pub const RHO_STEP: f64 = 2.0;
/// Points within this distance (px) of a Hough line refine it ([`refine_line`]).
pub const REFINE_PX: f64 = 3.0;

/// Buffers of the Hough transform.
#[derive(Debug, Clone, Default)]
pub struct HoughScratch {
    /// Counts per ρ cell of one angle, all zero between angles.
    acc: Vec<u16>,
    /// cos θ, sin θ per angle bin.
    trig: Vec<[f32; 2]>,
    /// Per angle: the highest count and its lowest ρ bin.
    best_of: Vec<(u16, usize)>,
    /// The votes' coordinates.
    us: Vec<f32>,
    vs: Vec<f32>,
    /// The votes' ρ bins at one angle.
    bins: Vec<i32>,
}

/// Smallest difference of two line directions (mod π), radians.
pub fn angle_diff(a: f64, b: f64) -> f64 {
    let d = (a - b).rem_euclid(std::f64::consts::PI);
    d.min(std::f64::consts::PI - d)
}

/// The two strongest Hough lines of `pts` in a `w × h` image, at least
/// `min_angle_deg` apart, each with at least `min_votes` votes, as `(θ, ρ, votes)`.
/// The accumulator is filled one angle at a time: all votes' ρ bins for
/// that angle (a pass that vectorises), their increments into that angle's
/// row alone (a few KB that stay in L1, where voting every angle per point
/// scatters over the whole (θ, ρ) array), that angle's best cell (the
/// highest count, the lowest ρ bin among equals, as a scan of the finished
/// accumulator finds), and the row zeroed again by un-voting its cells.
pub fn hough_two_lines(
    pts: &[[f32; 2]],
    w: usize,
    h: usize,
    min_votes: u32,
    min_angle_deg: f64,
    hs: &mut HoughScratch,
) -> [Option<(f64, f64, u32)>; 2] {
    let HoughScratch { acc, trig, best_of, us, vs, bins } = hs;
    let diag = ((w * w + h * h) as f64).sqrt();
    let nrho = (2.0 * diag / RHO_STEP).ceil() as usize + 1;
    // The same bound as the per-point reference, whose cell indices of the
    // whole (θ, ρ) array are u32 (any image that fits in memory passes).
    if u32::try_from(THETA_BINS * nrho).is_err() {
        return [None, None];
    }
    if acc.len() != nrho {
        acc.clear();
        acc.resize(nrho, 0);
    }
    angle_table(trig);
    best_of.clear();
    us.clear();
    us.extend(pts.iter().map(|p| p[0]));
    vs.clear();
    vs.extend(pts.iter().map(|p| p[1]));
    bins.clear();
    bins.resize(pts.len(), 0);
    // Bins are reckoned in f32 (twice as many SIMD lanes as f64): its error
    // is below 1e-3 px for images up to 4096 px a side, against 2 px bins.
    let off = diag as f32;
    for &c_s in trig.iter() {
        best_of.push(vote_angle(us, vs, c_s, off, bins, acc));
    }
    two_lines(best_of, min_votes, min_angle_deg, diag)
}

/// One angle `[cos θ, sin θ]` of [`hough_two_lines`]: every vote's ρ bin (`bins`,
/// a pass that vectorises), the increments into that angle's ρ row `acc`,
/// its best cell `(count, ρ bin)`, and `acc` zeroed again by un-voting.
/// Also built for AVX2 (picked at run time), where the bin pass is twice as
/// wide; both builds give the same bins.
#[multiversion::multiversion(targets("x86_64+avx2"))]
fn vote_angle(us: &[f32], vs: &[f32], [c, s]: [f32; 2], off: f32, bins: &mut [i32], acc: &mut [u16]) -> (u16, usize) {
    // `+ 0.5` and truncation: the argument is positive, and `round` is a
    // library call on baseline x86-64. The ρ bin as i32 (a saturating
    // f32 → i32 conversion vectorises).
    for ((r, &u), &v) in bins.iter_mut().zip(us).zip(vs) {
        *r = ((u * c + v * s + off) * (1.0 / RHO_STEP as f32) + 0.5) as i32;
    }
    // The highest count while voting (a branch-free max), its lowest ρ bin
    // while un-voting: the cell first read back at that count.
    let mut top = 0u16;
    for &r in bins.iter() {
        if let Some(a) = acc.get_mut(r.max(0) as usize) {
            *a = a.saturating_add(1);
            top = top.max(*a);
        }
    }
    let mut best = usize::MAX;
    for &r in bins.iter() {
        let r = r.max(0) as usize;
        if let Some(a) = acc.get_mut(r) {
            if *a == top {
                best = best.min(r);
            }
            *a = 0;
        }
    }
    (top, if top == 0 { 0 } else { best })
}

/// `(cos θ, sin θ)` of the Hough angle bins, made once.
fn angle_table(trig: &mut Vec<[f32; 2]>) {
    if trig.len() != THETA_BINS {
        trig.clear();
        trig.extend((0..THETA_BINS).map(|t| {
            let th = t as f64 * std::f64::consts::PI / THETA_BINS as f64;
            [th.cos() as f32, th.sin() as f32]
        }));
    }
}

/// The two lines of a Hough transform from each angle's best cell
/// `(votes, ρ bin)`: the angle with the most votes, then the best angle at
/// least `min_angle_deg` from it; each needs `min_votes`. Lines as
/// `(θ, ρ, votes)`, ρ in pixels from the image origin (`diag` is the ρ offset).
fn two_lines(best_of: &[(u16, usize)], min_votes: u32, min_angle_deg: f64, diag: f64) -> [Option<(f64, f64, u32)>; 2] {
    let best = |skip: Option<usize>| {
        let mut b: Option<(usize, usize, u32)> = None;
        for (t, &(top, r)) in best_of.iter().enumerate() {
            if let Some(t0) = skip {
                let d = t.abs_diff(t0).min(THETA_BINS - t.abs_diff(t0));
                if (d as f64) < min_angle_deg * THETA_BINS as f64 / 180.0 {
                    continue;
                }
            }
            let top = u32::from(top);
            if b.is_none_or(|(_, _, bv)| top > bv) {
                b = Some((t, r, top));
            }
        }
        b.filter(|&(_, _, a)| a >= min_votes)
    };
    let to_line = |(t, r, a): (usize, usize, u32)| {
        (t as f64 * std::f64::consts::PI / THETA_BINS as f64, r as f64 * RHO_STEP - diag, a)
    };
    let first = best(None);
    let second = first.and_then(|f| best(Some(f.0)));
    [first.map(to_line), second.map(to_line)]
}

/// The total-least-squares line `(θ, ρ)` through the votes within
/// [`REFINE_PX`] of the Hough line `(θ, ρ)`; the Hough line itself with
/// fewer than 3 such votes or when the fit turns more than a bin. The
/// sparse scan leaves each stripe a few dozen votes, too few for the Hough
/// bins (1°, 2 px) alone to place the line to a pixel at the image's ends.
pub fn refine_line(pts: &[[f32; 2]], (theta, rho): (f64, f64)) -> (f64, f64) {
    let (c, s) = (theta.cos(), theta.sin());
    let near = |&&[u, v]: &&[f32; 2]| (f64::from(u) * c + f64::from(v) * s - rho).abs() <= REFINE_PX;
    let (mut n, mut su, mut sv) = (0.0, 0.0, 0.0);
    for &[u, v] in pts.iter().filter(near) {
        n += 1.0;
        su += f64::from(u);
        sv += f64::from(v);
    }
    if n < 3.0 {
        return (theta, rho);
    }
    let (mu, mv) = (su / n, sv / n);
    let (mut suu, mut svv, mut suv) = (0.0, 0.0, 0.0);
    for &[u, v] in pts.iter().filter(near) {
        let (du, dv) = (f64::from(u) - mu, f64::from(v) - mv);
        suu += du * du;
        svv += dv * dv;
        suv += du * dv;
    }
    // The normal is the direction of least spread: the angle of the
    // covariance's major axis plus 90°.
    let major = 0.5 * (2.0 * suv).atan2(suu - svv);
    let t = (major + std::f64::consts::FRAC_PI_2).rem_euclid(std::f64::consts::PI);
    // θ in [0, π): near 0 the refined line may have ρ of the other sign.
    if angle_diff(t, theta) > std::f64::consts::PI / THETA_BINS as f64 {
        return (theta, rho);
    }
    (t, mu * t.cos() + mv * t.sin())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The cross-laser's angle between its two stripes, degrees.
    const MIN_ANGLE: f64 = 30.0;

    /// The one-point-at-a-time Hough [`hough_two_lines`] replaces: the two strongest Hough lines at least `MIN_ANGLE` apart.
    /// `acc` is all zero on entry and on return: each angle's best cell is kept
    /// while voting (the highest count, the lowest ρ bin among equals, as a scan
    /// of the finished accumulator finds), and the cells voted (`touched`) are
    /// zeroed again afterwards, which touches far fewer cells than clearing and
    /// scanning the whole accumulator.
    fn hough_two_reference(pts: &[[f32; 2]], w: usize, h: usize, min_votes: u32) -> [Option<(f64, f64, u32)>; 2] {
        let (mut acc, mut trig, mut best_of, mut touched) =
            (Vec::<u16>::new(), Vec::<[f32; 2]>::new(), Vec::<(u16, usize)>::new(), Vec::<u32>::new());
        let (acc, trig, best_of, touched) = (&mut acc, &mut trig, &mut best_of, &mut touched);
        let diag = ((w * w + h * h) as f64).sqrt();
        let nrho = (2.0 * diag / RHO_STEP).ceil() as usize + 1;
        // Cell indices are kept as u32 (any image that fits in memory).
        if u32::try_from(THETA_BINS * nrho).is_err() {
            return [None, None];
        }
        if acc.len() != THETA_BINS * nrho {
            acc.clear();
            acc.resize(THETA_BINS * nrho, 0);
        }
        angle_table(trig);
        best_of.clear();
        best_of.resize(THETA_BINS, (0, 0));
        // Each vote's cell index per angle, in a pass that vectorises, then the
        // scattered increments. `+ 0.5` and truncation: the argument is
        // positive, and `round` is a library call on baseline x86-64.
        // The ρ bin as i32, from f32 as in [`vote_angle`].
        let mut bins = [0i32; THETA_BINS];
        touched.clear();
        let off = diag as f32;
        for &[u, v] in pts {
            for (r, &[c, s]) in bins.iter_mut().zip(trig.iter()) {
                *r = ((u * c + v * s + off) * (1.0 / RHO_STEP as f32) + 0.5) as i32;
            }
            for (t, (&r, b)) in bins.iter().zip(best_of.iter_mut()).enumerate() {
                let r = r.max(0) as usize;
                let i = t * nrho + r;
                if r < nrho
                    && let Some(a) = acc.get_mut(i)
                {
                    *a = a.saturating_add(1);
                    touched.push(u32::try_from(i).unwrap_or(u32::MAX));
                    if *a > b.0 || (*a == b.0 && r < b.1) {
                        *b = (*a, r);
                    }
                }
            }
        }
        for &i in touched.iter() {
            if let Some(a) = acc.get_mut(i as usize) {
                *a = 0;
            }
        }
        two_lines(best_of, min_votes, MIN_ANGLE, diag)
    }

    proptest::proptest! {
        #[test]
        fn hough_matches_reference(
            w in 1usize..400, h in 1usize..400, seed in 0u64..10_000, n in 0usize..300, min_votes in 0u32..20,
        ) {
            // Points on two random lines plus scattered ones.
            let mut r = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            let mut next = move || {
                r = r.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
                ((r >> 33) as f64) / f64::from(1u32 << 31)
            };
            let (a0, a1, b0, b1) = (next(), next(), next(), next());
            let pts: Vec<[f32; 2]> = (0..n)
                .map(|i| {
                    let t = next();
                    let (u, v) = match i % 3 {
                        0 => (t * w as f64, (a0 + (a1 - 0.5) * t) * h as f64),
                        1 => ((b0 + (b1 - 0.5) * t) * w as f64, t * h as f64),
                        _ => (next() * w as f64, t * h as f64),
                    };
                    [(u.round() / 2.0) as f32 * 2.0, (v * 2.0).round() as f32 / 2.0]
                })
                .collect();
            let mut hs = HoughScratch::default();
            let got = hough_two_lines(&pts, w, h, min_votes, MIN_ANGLE, &mut hs);
            proptest::prop_assert_eq!(got, hough_two_reference(&pts, w, h, min_votes));
            // Reused scratch gives the same again.
            proptest::prop_assert_eq!(hough_two_lines(&pts, w, h, min_votes, MIN_ANGLE, &mut hs), got);
        }
    }
}
