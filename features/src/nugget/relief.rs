//! The surface relief of a nugget (the paper's §5.5 "3-D model"): under the
//! ring light, bright areas are ridges and dark areas hollows. Troughs and
//! ridges are pixels of the fusion zone darker / brighter than the zone's
//! median at the same normalised radius by more than the contrast; spatter
//! is what deviates from the local sheet level (box mean) in the band just
//! outside the heat-affected zone. Objects smaller than [`MIN_BLOB_PX`]
//! working pixels (dust, noise) are not counted. The sheet's distortion is
//! the scatter of block means of the sheet left after a quadratic
//! (uneven-lighting) surface is removed, relative to the sheet level.

use crate::fit::ellipse::Ellipse;

/// Smallest object counted (working pixels).
pub const MIN_BLOB_PX: usize = 3;
/// Fusion-zone pixels used for troughs: normalised radius below this (the rim is left out).
pub const FUSION_RHO: f64 = 0.8;
/// Spatter band around the outer contour (normalised radii).
pub const SPATTER_BAND: [f64; 2] = [1.08, 1.8];
/// Sheet blocks for the distortion: normalised radius of the outer ellipse beyond this.
pub const SHEET_RHO: f64 = 1.9;
/// Radial bins of the fusion zone's level.
const BINS: usize = 4;

/// Relief figures of one nugget (areas in working pixels²).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Relief {
    pub(crate) trough_count: usize,
    pub(crate) trough_area: f64,
    pub(crate) largest_trough: f64,
    pub(crate) largest_elongation: f64,
    pub(crate) ridge_area: f64,
    pub(crate) spatter_count: usize,
    pub(crate) spatter_area: f64,
    pub(crate) sheet_distortion: f64,
}

/// Reusable buffers.
#[derive(Debug, Clone, Default)]
pub struct ReliefScratch {
    vals: [Vec<f32>; BINS],
    all: Vec<f32>,
    mask: Vec<u8>,
    bins: Vec<u8>,
    stack: Vec<usize>,
    integral: Vec<f64>,
    rho: Vec<f64>,
    blocks: Vec<[f64; 3]>,
}

struct Blobs {
    count: usize,
    area: f64,
    largest: f64,
    elongation: f64,
}

/// Counts 4-connected objects of value 1 in a `bw`×`bh` mask (consumed).
fn blobs(mask: &mut [u8], bw: usize, bh: usize, stack: &mut Vec<usize>) -> Blobs {
    let mut out = Blobs { count: 0, area: 0.0, largest: 0.0, elongation: 1.0 };
    for start in 0..mask.len() {
        if mask.get(start) != Some(&1) {
            continue;
        }
        stack.clear();
        stack.push(start);
        mask[start] = 2;
        let (mut n, mut sx, mut sy, mut sxx, mut syy, mut sxy) = (0usize, 0.0, 0.0, 0.0, 0.0, 0.0);
        while let Some(i) = stack.pop() {
            let (u, v) = (i % bw, i / bw);
            let (x, y) = (u as f64, v as f64);
            n += 1;
            sx += x;
            sy += y;
            sxx += x * x;
            syy += y * y;
            sxy += x * y;
            let mut visit = |j: usize| {
                if mask.get(j) == Some(&1) {
                    mask[j] = 2;
                    stack.push(j);
                }
            };
            if u > 0 {
                visit(i - 1);
            }
            if u + 1 < bw {
                visit(i + 1);
            }
            if v > 0 {
                visit(i - bw);
            }
            if v + 1 < bh {
                visit(i + bw);
            }
        }
        if n < MIN_BLOB_PX {
            continue;
        }
        out.count += 1;
        out.area += n as f64;
        if n as f64 > out.largest {
            out.largest = n as f64;
            let nf = n as f64;
            let (mx, my) = (sx / nf, sy / nf);
            let (cxx, cyy, cxy) =
                (sxx / nf - mx * mx + 1.0 / 12.0, syy / nf - my * my + 1.0 / 12.0, sxy / nf - mx * my);
            let tr = 0.5 * (cxx + cyy);
            let rad = (0.25 * (cxx - cyy).powi(2) + cxy * cxy).sqrt();
            out.elongation = ((tr + rad) / (tr - rad).max(1.0 / 12.0)).sqrt();
        }
    }
    out
}

/// An ellipse's frame with its sine and cosine computed once.
#[derive(Clone, Copy)]
pub(super) struct Frame {
    cx: f64,
    cy: f64,
    c: f64,
    s: f64,
    ia: f64,
    ib: f64,
}

impl Frame {
    pub(super) fn new(e: &Ellipse) -> Self {
        let (s, c) = e.angle_deg.to_radians().sin_cos();
        Self { cx: e.cx, cy: e.cy, c, s, ia: 1.0 / e.a, ib: 1.0 / e.b }
    }

    /// The squared normalised radius (no square root, for band tests).
    pub(super) fn rho2(&self, u: f64, v: f64) -> f64 {
        let (du, dv) = (u - self.cx, v - self.cy);
        let (x, y) = ((self.c * du + self.s * dv) * self.ia, (-self.s * du + self.c * dv) * self.ib);
        x * x + y * y
    }
}

pub(super) fn median(v: &mut [f32]) -> f32 {
    if v.is_empty() {
        return 0.0;
    }
    let mid = v.len() / 2;
    let (_, m, _) = v.select_nth_unstable_by(mid, f32::total_cmp);
    *m
}

fn bbox(el: &Ellipse, rho: f64, w: usize, h: usize) -> (usize, usize, usize, usize) {
    let r = rho * el.a;
    let clamp = |x: f64, n: usize| x.clamp(0.0, (n - 1) as f64) as usize;
    (clamp(el.cx - r, w), clamp(el.cx + r, w), clamp(el.cy - r, h), clamp(el.cy + r, h))
}

/// Computes the relief figures on the working image (8-bit DN floats).
pub(crate) fn relief(
    img: &[f32],
    w: usize,
    h: usize,
    outer: &Ellipse,
    inner: &Ellipse,
    t: f32,
    s: &mut ReliefScratch,
) -> Relief {
    let mut r = Relief::default();
    let (fi, fo) = (Frame::new(inner), Frame::new(outer));
    let px = |u: usize, v: usize| img.get(v * w + u).copied().unwrap_or(0.0);
    // Levels of the fusion zone per radial bin.
    for b in &mut s.vals {
        b.clear();
    }
    let (u0, u1, v0, v1) = bbox(inner, 1.0, w, h);
    let (bw, bh) = (u1 - u0 + 1, v1 - v0 + 1);
    // Each box pixel's radial bin (OUTSIDE beyond FUSION_RHO), found once.
    const OUTSIDE: u8 = u8::MAX;
    let fusion2 = FUSION_RHO * FUSION_RHO;
    s.bins.clear();
    s.bins.resize(bw * bh, OUTSIDE);
    for v in v0..=v1 {
        for u in u0..=u1 {
            let rho2 = fi.rho2(u as f64, v as f64);
            if rho2 < fusion2 {
                let bin = ((rho2.sqrt() / FUSION_RHO) * BINS as f64) as usize;
                let bin = bin.min(BINS - 1);
                if let Some(b) = s.vals.get_mut(bin) {
                    b.push(px(u, v));
                }
                if let Some(c) = s.bins.get_mut((v - v0) * bw + (u - u0)) {
                    *c = bin as u8;
                }
            }
        }
    }
    let mut level = [0.0f32; BINS];
    for (l, b) in level.iter_mut().zip(s.vals.iter_mut()) {
        *l = median(b);
    }
    // Troughs, then ridges, over the same box.
    for pass in 0..2 {
        s.mask.clear();
        s.mask.resize(bw * bh, 0);
        // Row by row (no division per pixel).
        for (r, (mrow, brow)) in s.mask.chunks_exact_mut(bw).zip(s.bins.chunks_exact(bw)).enumerate() {
            let start = (v0 + r) * w + u0;
            let src = img.get(start..start + bw).unwrap_or(&[]);
            for ((m, &bin), &p) in mrow.iter_mut().zip(brow).zip(src) {
                let Some(&lv) = level.get(usize::from(bin)) else { continue };
                let d = p - lv;
                let on = if pass == 0 { d < -t } else { d > t };
                *m = u8::from(on);
            }
        }
        let b = blobs(&mut s.mask, bw, bh, &mut s.stack);
        if pass == 0 {
            r.trough_count = b.count;
            r.trough_area = b.area;
            r.largest_trough = b.largest;
            r.largest_elongation = b.elongation;
        } else {
            r.ridge_area = b.area;
        }
    }
    s.all.clear();
    let (su0, su1, sv0, sv1) = bbox(outer, SPATTER_BAND[1], w, h);
    let band2 = [SPATTER_BAND[0] * SPATTER_BAND[0], SPATTER_BAND[1] * SPATTER_BAND[1]];
    for v in (sv0..=sv1).step_by(2) {
        for u in (su0..=su1).step_by(2) {
            let ro = fo.rho2(u as f64, v as f64);
            if ro > band2[0] && ro < band2[1] {
                s.all.push(px(u, v));
            }
        }
    }
    let sheet = median(&mut s.all).max(1.0);
    // Spatter: deviation from the local box mean in the band outside the contour.
    let (bw2, bh2) = (su1 - su0 + 1, sv1 - sv0 + 1);
    let iw = bw2 + 1;
    // Row 0 and column 0 are zero; every other cell is written below (no
    // clearing of the whole table per frame).
    s.integral.resize(iw * (bh2 + 1), 0.0);
    s.integral.iter_mut().take(iw).for_each(|x| *x = 0.0);
    s.integral.iter_mut().step_by(iw).for_each(|x| *x = 0.0);
    // Two rows per pass: each row's running sum is a chain of dependent
    // additions, two chains side by side keep the adder busy (the same
    // additions in the same order as one row at a time).
    let src_row = |v: usize| {
        let start = (sv0 + v) * w + su0;
        img.get(start..start + bw2).unwrap_or(&[])
    };
    let mut v = 0;
    while v + 1 < bh2 {
        let (src0, src1) = (src_row(v), src_row(v + 1));
        let (prev, cur) = s.integral.split_at_mut((v + 1) * iw);
        let above = prev.get(v * iw + 1..(v + 1) * iw).unwrap_or(&[]);
        let (c0, c1) = cur.split_at_mut(iw.min(cur.len()));
        let here0 = c0.get_mut(1..iw).unwrap_or(&mut []);
        let here1 = c1.get_mut(1..iw).unwrap_or(&mut []);
        let (mut r0, mut r1) = (0.0, 0.0);
        for ((((x0, x1), &a), &p0), &p1) in here0.iter_mut().zip(here1.iter_mut()).zip(above).zip(src0).zip(src1) {
            r0 += f64::from(p0);
            *x0 = a + r0;
            r1 += f64::from(p1);
            *x1 = *x0 + r1;
        }
        v += 2;
    }
    if v < bh2 {
        let src = src_row(v);
        let (prev, cur) = s.integral.split_at_mut((v + 1) * iw);
        let above = prev.get(v * iw + 1..(v + 1) * iw).unwrap_or(&[]);
        let here = cur.get_mut(1..iw).unwrap_or(&mut []);
        let mut row = 0.0;
        for ((c, &a), &p) in here.iter_mut().zip(above).zip(src) {
            row += f64::from(p);
            *c = a + row;
        }
    }
    let half = (0.12 * outer.a).max(3.0) as usize;
    s.mask.clear();
    s.mask.resize(bw2 * bh2, 0);
    s.rho.clear();
    s.rho.resize(bw2, 0.0);
    let at = |row: &[f64], uu: usize| row.get(uu).copied().unwrap_or(0.0);
    for (v, mrow) in s.mask.chunks_exact_mut(bw2).enumerate() {
        let y = (sv0 + v) as f64;
        // The row's normalised radii first (the same expression as
        // Frame::rho2, in a loop that vectorises), then the band's pixels.
        for (u, r) in s.rho.iter_mut().enumerate() {
            *r = fo.rho2((su0 + u) as f64, y);
        }
        let (b0, b1) = (v.saturating_sub(half), (v + half + 1).min(bh2));
        let top = s.integral.get(b0 * iw..(b0 + 1) * iw).unwrap_or(&[]);
        let bottom = s.integral.get(b1 * iw..(b1 + 1) * iw).unwrap_or(&[]);
        let start = (sv0 + v) * w + su0;
        let src = img.get(start..start + bw2).unwrap_or(&[]);
        let tf = f64::from(t);
        let spatter = |ro: f64, p: f32, sum: f64, count: usize| {
            let in_band = ro > band2[0] && ro < band2[1];
            in_band & ((f64::from(p) - sum / count as f64).abs() > tf)
        };
        // Near the box's left and right sides the window is cut (scalar);
        // in between it is 2·half+1 wide, its corners are shifted slices of
        // the table's rows, and the loop is branch-free (it vectorises).
        let mid = half.min(bw2)..bw2.saturating_sub(half).max(half.min(bw2));
        for u in (0..mid.start).chain(mid.end..bw2) {
            let (a0, a1) = (u.saturating_sub(half), (u + half + 1).min(bw2));
            let sum = at(bottom, a1) - at(bottom, a0) - at(top, a1) + at(top, a0);
            if let (Some(m), Some(&ro), Some(&p)) = (mrow.get_mut(u), s.rho.get(u), src.get(u)) {
                *m = u8::from(spatter(ro, p, sum, (a1 - a0) * (b1 - b0)));
            }
        }
        let n = mid.len();
        let count = (2 * half + 1) * (b1 - b0);
        let lo = mid.start - half;
        let hi = mid.start + half + 1;
        if let (Some(m), Some(rho), Some(src), Some(bh), Some(bl), Some(th), Some(tl)) = (
            mrow.get_mut(mid.clone()),
            s.rho.get(mid.clone()),
            src.get(mid.clone()),
            bottom.get(hi..hi + n),
            bottom.get(lo..lo + n),
            top.get(hi..hi + n),
            top.get(lo..lo + n),
        ) {
            for i in 0..n.min(m.len()).min(rho.len()).min(src.len()) {
                let sum = bh[i] - bl[i] - th[i] + tl[i];
                m[i] = u8::from(spatter(rho[i], src[i], sum, count));
            }
        }
    }
    let b = blobs(&mut s.mask, bw2, bh2, &mut s.stack);
    r.spatter_count = b.count;
    r.spatter_area = b.area;
    // Sheet distortion: block means beyond the spatter band, less a quadratic surface.
    let bs = (h / 30).max(8);
    s.blocks.clear();
    for by in 0..h / bs {
        for bx in 0..w / bs {
            let (cx, cy) = ((bx * bs + bs / 2) as f64, (by * bs + bs / 2) as f64);
            if fo.rho2(cx, cy) < SHEET_RHO * SHEET_RHO {
                continue;
            }
            let mut sum = 0.0;
            for v in by * bs..(by + 1) * bs {
                let start = v * w + bx * bs;
                let row = img.get(start..start + bs).unwrap_or(&[]);
                for &p in row.iter().step_by(2) {
                    sum += f64::from(p);
                }
            }
            s.blocks.push([cx / w as f64 - 0.5, cy / h as f64 - 0.5, sum / (bs * bs.div_ceil(2)) as f64]);
        }
    }
    r.sheet_distortion = quadratic_residual(&s.blocks) / f64::from(sheet);
    r
}

/// RMS residual of block means after a least-squares quadratic surface; 0 with too few blocks.
fn quadratic_residual(blocks: &[[f64; 3]]) -> f64 {
    if blocks.len() < 12 {
        return 0.0;
    }
    let basis = |x: f64, y: f64| [1.0, x, y, x * x, x * y, y * y];
    let mut ata = nalgebra::SMatrix::<f64, 6, 6>::zeros();
    let mut atb = nalgebra::SVector::<f64, 6>::zeros();
    for &[x, y, z] in blocks {
        let b = nalgebra::SVector::<f64, 6>::from(basis(x, y));
        ata += b * b.transpose();
        atb += b * z;
    }
    let Some(coef) = ata.cholesky().map(|c| c.solve(&atb)) else { return 0.0 };
    let ss: f64 = blocks
        .iter()
        .map(|&[x, y, z]| {
            let b = nalgebra::SVector::<f64, 6>::from(basis(x, y));
            (z - coef.dot(&b)).powi(2)
        })
        .sum();
    (ss / blocks.len() as f64).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn blobs_count_area_and_elongation() {
        let (w, h) = (10, 6);
        let mut m = vec![0u8; w * h];
        for u in 1..9 {
            m[2 * w + u] = 1; // an 8x1 line
        }
        m[5 * w] = 1; // one pixel: too small
        for (u, v) in [(8, 4), (9, 4), (8, 5), (9, 5)] {
            m[v * w + u] = 1; // a 2x2 square
        }
        let b = blobs(&mut m, w, h, &mut Vec::new());
        assert_eq!(b.count, 2);
        assert_eq!(b.area, 12.0);
        assert_eq!(b.largest, 8.0);
        // Variance of 8 pixels in a row: (64 − 1)/12 + 1/12 along, 1/12 across.
        assert!((b.elongation - (64.0f64).sqrt()).abs() < 1e-9, "{}", b.elongation);
    }

    #[test]
    fn a_tilted_plane_has_no_distortion_but_waves_do() {
        let mut blocks = Vec::new();
        for i in 0..8 {
            for j in 0..8 {
                let (x, y) = (i as f64 / 8.0 - 0.5, j as f64 / 8.0 - 0.5);
                blocks.push([x, y, 100.0 + 20.0 * x - 7.0 * y + 3.0 * x * x]);
            }
        }
        assert!(quadratic_residual(&blocks) < 1e-9);
        for b in &mut blocks {
            b[2] += 10.0 * (b[0] * 20.0).sin();
        }
        assert!(quadratic_residual(&blocks) > 3.0);
    }
}
