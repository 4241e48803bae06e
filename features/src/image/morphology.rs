//! Binary morphology with a square structuring element: dilation, erosion and
//! closing (the closing step of Zeng et al. 2016 §2.2, step 3).
//!
//! Contract: the element is the `(2r+1)×(2r+1)` square (the L∞ ball of radius
//! `r`, imageproc's `Norm::LInf`). Dilation sets a pixel when any foreground
//! pixel lies within the square; erosion clears it when any background pixel
//! of the image does (pixels outside the image count as neither, as in
//! imageproc). Written here because imageproc's distance-transform closing
//! costs 10–17 ms at 1600×1200 (DEPENDENCIES.md): this one is separable, each
//! pass a sliding count along rows then down columns, O(1) per pixel
//! whatever `r`, into caller-owned buffers. Checked against imageproc's
//! `close` and a plain reference in property tests.

use super::{BinaryImage, Components, label_components};

/// Scratch of the separable passes, reused across frames.
#[derive(Debug, Clone, Default)]
pub struct MorphScratch {
    tmp: BinaryImage,
    mid: BinaryImage,
    counts: Vec<u32>,
}

impl MorphScratch {
    /// Empty scratch.
    pub fn new() -> Self {
        Self::default()
    }
}

/// One separable pass: `out[v][u]` is set iff the count of `want` pixels in
/// the window (rows or columns `±r`) is non-zero (`any`) or, for `any ==
/// false`, iff it is zero — i.e. dilation of `want = 1` or erosion by
/// looking for `want = 0`.
fn pass_rows(src: &BinaryImage, r: usize, dilate: bool, out: &mut BinaryImage) {
    let (w, h) = (src.width(), src.height());
    out.resize_for_overwrite(w, h);
    if w == 0 {
        return;
    }
    for (srow, drow) in src.data().chunks_exact(w).zip(out.data_mut().chunks_exact_mut(w)) {
        let hit = |b: u8| if dilate { b != 0 } else { b == 0 };
        let mut c: usize = srow.iter().take(r + 1).filter(|&&b| hit(b)).count();
        for u in 0..w {
            if let Some(d) = drow.get_mut(u) {
                *d = u8::from(if dilate { c > 0 } else { c == 0 });
            }
            if let Some(&b) = srow.get(u + r + 1)
                && hit(b)
            {
                c += 1;
            }
            if u >= r
                && let Some(&b) = srow.get(u - r)
                && hit(b)
            {
                c -= 1;
            }
        }
    }
}

fn pass_cols(src: &BinaryImage, r: usize, dilate: bool, counts: &mut Vec<u32>, out: &mut BinaryImage) {
    let (w, h) = (src.width(), src.height());
    out.resize_for_overwrite(w, h);
    if w == 0 {
        return;
    }
    counts.clear();
    counts.resize(w, 0);
    let flag = |b: u8| u32::from(if dilate { b != 0 } else { b == 0 });
    for v in 0..=r.min(h.saturating_sub(1)) {
        if let Some(row) = src.row(v) {
            for (c, &b) in counts.iter_mut().zip(row) {
                *c += flag(b);
            }
        }
    }
    for v in 0..h {
        if let Some(drow) = out.data_mut().get_mut(v * w..(v + 1) * w) {
            for (d, &c) in drow.iter_mut().zip(counts.iter()) {
                *d = u8::from(if dilate { c > 0 } else { c == 0 });
            }
        }
        if let Some(row) = src.row(v + r + 1) {
            for (c, &b) in counts.iter_mut().zip(row) {
                *c += flag(b);
            }
        }
        if v >= r
            && let Some(row) = src.row(v - r)
        {
            for (c, &b) in counts.iter_mut().zip(row) {
                *c -= flag(b);
            }
        }
    }
}

/// Dilation by the `(2r+1)²` square into `out`.
pub fn dilate_square(src: &BinaryImage, r: usize, s: &mut MorphScratch, out: &mut BinaryImage) {
    pass_rows(src, r, true, &mut s.tmp);
    pass_cols(&s.tmp, r, true, &mut s.counts, out);
}

/// Erosion by the `(2r+1)²` square into `out`.
pub fn erode_square(src: &BinaryImage, r: usize, s: &mut MorphScratch, out: &mut BinaryImage) {
    pass_rows(src, r, false, &mut s.tmp);
    pass_cols(&s.tmp, r, false, &mut s.counts, out);
}

/// Closing (dilation, then erosion) by the `(2r+1)²` square into `out`.
pub fn close_square(src: &BinaryImage, r: usize, s: &mut MorphScratch, out: &mut BinaryImage) {
    let mut mid = std::mem::take(&mut s.mid);
    dilate_square(src, r, s, &mut mid);
    erode_square(&mid, r, s, out);
    s.mid = mid;
}

/// Scratch of [`fill_holes`].
#[derive(Debug, Clone, Default)]
pub struct HoleScratch {
    thick: BinaryImage,
    inv: BinaryImage,
    holes: BinaryImage,
    comps: Components,
    touches: Vec<bool>,
    morph: MorphScratch,
}

/// Fills the holes of `bin` in place: background regions that do not touch
/// the image border become foreground. The labelling is 8-connected, under
/// which background leaks through the diagonal steps of a one-pixel ring, so
/// holes are found in the foreground dilated by one pixel and then grown
/// back by one pixel (never past the dilated ring).
pub fn fill_holes(bin: &mut BinaryImage, s: &mut HoleScratch) {
    let (w, h) = (bin.width(), bin.height());
    dilate_square(bin, 1, &mut s.morph, &mut s.thick);
    s.inv.resize(w, h);
    for (d, &x) in s.inv.data_mut().iter_mut().zip(s.thick.data()) {
        *d = u8::from(x == 0);
    }
    label_components(&s.inv, &mut s.comps);
    s.touches.clear();
    s.touches.resize(s.comps.count() + 1, false);
    let labels = s.comps.labels();
    let touches = &mut s.touches;
    let mut mark = |i: usize| {
        if let Some(&l) = labels.get(i)
            && let Some(t) = touches.get_mut(l as usize)
        {
            *t = true;
        }
    };
    for u in 0..w {
        mark(u);
        mark(h.saturating_sub(1) * w + u);
    }
    for v in 0..h {
        mark(v * w);
        mark(v * w + w.saturating_sub(1));
    }
    s.holes.resize(w, h);
    for (d, &l) in s.holes.data_mut().iter_mut().zip(labels) {
        *d = u8::from(l != 0 && s.touches.get(l as usize) == Some(&false));
    }
    dilate_square(&s.holes, 1, &mut s.morph, &mut s.thick);
    for (d, &x) in bin.data_mut().iter_mut().zip(s.thick.data()) {
        *d |= x;
    }
}

/// Plain closing by direct neighbourhood tests, O(N·r²): the reference.
pub fn close_square_reference(src: &BinaryImage, r: usize) -> BinaryImage {
    let (w, h) = (src.width(), src.height());
    let near = |img: &BinaryImage, u: usize, v: usize, want: bool| {
        let (u0, u1, v0, v1) = (u.saturating_sub(r), (u + r).min(w - 1), v.saturating_sub(r), (v + r).min(h - 1));
        (v0..=v1).any(|vv| (u0..=u1).any(|uu| img.get(uu, vv) == Some(want)))
    };
    let mut dil = BinaryImage::new();
    dil.resize(w, h);
    for v in 0..h {
        for u in 0..w {
            dil.set(u, v, near(src, u, v, true));
        }
    }
    let mut out = BinaryImage::new();
    out.resize(w, h);
    for v in 0..h {
        for u in 0..w {
            out.set(u, v, !near(&dil, u, v, false));
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn binary(w: usize, h: usize, bits: &[bool]) -> Result<BinaryImage, TestCaseError> {
        BinaryImage::from_vec(w, h, bits.iter().map(|&b| u8::from(b)).collect())
            .map_err(|e| TestCaseError::fail(e.to_string()))
    }

    #[test]
    fn holes_are_filled_but_open_bays_are_not() -> Result<(), TestCaseError> {
        // A ring (hole inside) and a U open to the bottom border.
        let (w, h) = (20, 10);
        let mut bits = vec![false; w * h];
        for v in 1..6 {
            for u in 1..6 {
                bits[v * w + u] = v == 1 || v == 5 || u == 1 || u == 5;
            }
            for u in 10..16 {
                bits[v * w + u] = u == 10 || u == 15 || v == 1;
            }
        }
        for v in 6..10 {
            bits[v * w + 10] = true;
            bits[v * w + 15] = true;
        }
        let mut b = binary(w, h, &bits)?;
        fill_holes(&mut b, &mut HoleScratch::default());
        prop_assert_eq!(b.get(3, 3), Some(true));
        prop_assert_eq!(b.get(2, 2), Some(true));
        prop_assert_eq!(b.get(7, 3), Some(false));
        prop_assert_eq!(b.get(12, 4), Some(false));
        Ok(())
    }

    proptest! {
        #[test]
        fn closing_matches_reference_and_imageproc(
            (w, h, bits) in (1usize..40, 1usize..30).prop_flat_map(|(w, h)| {
                (Just(w), Just(h), proptest::collection::vec(proptest::bool::weighted(0.3), w * h))
            }),
            r in 0usize..6,
        ) {
            let src = binary(w, h, &bits)?;
            let mut s = MorphScratch::new();
            let mut out = BinaryImage::new();
            close_square(&src, r, &mut s, &mut out);
            let reference = close_square_reference(&src, r);
            prop_assert_eq!(out.data(), reference.data());
            // imageproc caps distances at w + h: below that its closing is exact.
            if w + h <= r {
                return Ok(());
            }
            let img = image::GrayImage::from_raw(w as u32, h as u32, bits.iter().map(|&b| if b { 255 } else { 0 }).collect())
                .ok_or_else(|| TestCaseError::fail("size"))?;
            let theirs = imageproc::morphology::close(&img, imageproc::distance_transform::Norm::LInf, r as u8);
            let theirs: Vec<u8> = theirs.as_raw().iter().map(|&p| u8::from(p != 0)).collect();
            prop_assert_eq!(out.data(), &theirs[..]);
        }
    }
}
