//! The paper's method (`ProfileMethod::Paper`, Ge et al. §3.2–3.3): the walk
//! from both ends gives A, C and B, D; the weld runs from the last point of C
//! to the first of D, its height is the largest distance of a weld sample from
//! the start–end line. Sample-precise; both bevels are assumed.

use super::scratch::Pool;
use super::walk::walk;
use super::{MIN_WELD_POINTS, ProfileParams, ProfileSegmentation, chord_frame, dot, no_weld, region, sub};
use crate::Result;

/// The paper's procedure (§3.2–3.3).
pub(super) fn paper(
    pts: &[[f64; 2]],
    index: &[usize],
    p: &ProfileParams,
    pool: &mut Pool,
) -> Result<ProfileSegmentation> {
    let mut rev = pool.pts.take();
    rev.extend(pts.iter().rev().copied());
    let r = paper_on(pts, &rev, index, p, pool);
    pool.pts.put(rev);
    r
}

/// [`paper`] with the reversed profile `rev`.
fn paper_on(
    pts: &[[f64; 2]],
    rev: &[[f64; 2]],
    index: &[usize],
    p: &ProfileParams,
    pool: &mut Pool,
) -> Result<ProfileSegmentation> {
    let n = pts.len();
    let flat = || no_weld("plane A/B covers the whole profile (no region break)");
    let a = walk(pts, 0, p, p.ds_mm, false, false, pool)?;
    let c = walk(pts, a.brk.ok_or_else(flat)?, p, p.ds_mm, false, false, pool)?;
    let b = walk(rev, 0, p, p.ds_mm, false, false, pool)?;
    let d = walk(rev, b.brk.ok_or_else(flat)?, p, p.ds_mm, false, false, pool)?;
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
