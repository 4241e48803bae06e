//! Binary morphology with a square structuring element: dilation, erosion and
//! closing (the closing step of Zeng et al. 2016 §2.2, step 3).
//!
//! Contract: the element is the `(2r+1)×(2r+1)` square (the L∞ ball of radius
//! `r`, imageproc's `Norm::LInf`). Dilation sets a pixel when any foreground
//! pixel lies within the square; erosion clears it when any background pixel
//! of the image does (pixels outside the image count as neither, as in
//! imageproc). Written here because imageproc's distance-transform closing
//! costs 10–17 ms at 1600×1200 (DEPENDENCIES.md): this one packs rows into
//! 64-pixel words and is separable — shifted ORs along the row, ORs of
//! `2r+1` rows down the columns — so a pass costs O(r) word operations per
//! 64 pixels, into caller-owned buffers. Checked against imageproc's
//! `close` and a plain reference in property tests.

use super::{BinaryImage, Components, label_components};

/// Scratch of the separable passes, reused across frames.
#[derive(Debug, Clone, Default)]
pub struct MorphScratch {
    a: Vec<u64>,
    b: Vec<u64>,
    row: Vec<u64>,
}

impl MorphScratch {
    /// Empty scratch.
    pub fn new() -> Self {
        Self::default()
    }
}

/// Bit 7 of every byte.
const HIGH_BITS: u64 = 0x8080_8080_8080_8080;
/// Bits 0..=6 of every byte.
const LOW_BITS: u64 = 0x7F7F_7F7F_7F7F_7F7F;
/// Gathers bit 0 of byte `k` into bit `56 + k`.
const GATHER: u64 = 0x0102_0408_1020_4080;

/// Packs a binary image into rows of 64-pixel words (bit `u % 64` of word
/// `u / 64`), `invert` complementing the in-image pixels; bits past the
/// row's end are 0.
fn pack(src: &BinaryImage, invert: bool, words: usize, out: &mut Vec<u64>) {
    let (w, h) = (src.width(), src.height());
    out.clear();
    out.resize(words * h, 0);
    if w == 0 {
        return;
    }
    for (row, dst) in src.data().chunks_exact(w).zip(out.chunks_exact_mut(words.max(1))) {
        for (chunk, word) in row.chunks(64).zip(dst.iter_mut()) {
            let mut m = 0u64;
            let mut bytes = chunk.chunks_exact(8);
            for (k, c) in bytes.by_ref().enumerate() {
                if let Ok(a) = <[u8; 8]>::try_from(c) {
                    let x = u64::from_le_bytes(a);
                    let nonzero = (((x & LOW_BITS) + LOW_BITS) | x) & HIGH_BITS;
                    m |= ((nonzero >> 7).wrapping_mul(GATHER) >> 56) << (8 * k);
                }
            }
            let base = chunk.len() - bytes.remainder().len();
            for (k, &b) in bytes.remainder().iter().enumerate() {
                m |= u64::from(b != 0) << (base + k);
            }
            let valid = if chunk.len() == 64 { u64::MAX } else { (1u64 << chunk.len()) - 1 };
            *word = if invert { !m & valid } else { m };
        }
    }
}

/// Unpacks rows of words into `out` (1 = foreground), `invert` complementing.
fn unpack(bits: &[u64], words: usize, w: usize, h: usize, invert: bool, out: &mut BinaryImage) {
    out.resize_for_overwrite(w, h);
    if w == 0 {
        return;
    }
    for (dst, src) in out.data_mut().chunks_exact_mut(w).zip(bits.chunks_exact(words.max(1))) {
        for (chunk, &word) in dst.chunks_mut(64).zip(src) {
            let word = if invert { !word } else { word };
            // Eight pixels per table look-up: byte k of the word spread to
            // eight 0/1 bytes.
            let bytes = word.to_le_bytes();
            let done = chunk.len() / 8 * 8;
            let mut parts = chunk.chunks_exact_mut(8);
            for (d, &b) in (&mut parts).zip(bytes.iter()) {
                d.copy_from_slice(&SPREAD[usize::from(b)].to_le_bytes());
            }
            let rem = parts.into_remainder();
            for (k, d) in rem.iter_mut().enumerate() {
                *d = ((word >> (done + k)) & 1) as u8;
            }
        }
    }
}

/// Byte `b` spread to eight bytes, byte `k` = bit `k` of `b`.
static SPREAD: [u64; 256] = {
    let mut t = [0u64; 256];
    let mut b = 0;
    while b < 256 {
        let mut k = 0;
        while k < 8 {
            t[b] |= (((b >> k) & 1) as u64) << (8 * k);
            k += 1;
        }
        b += 1;
    }
    t
};

/// Horizontal dilation by `r` of packed rows, in place (uses `tmp`).
fn dilate_rows_bits(bits: &mut [u64], words: usize, r: usize, tmp: &mut Vec<u64>) {
    if r == 0 || words == 0 {
        return;
    }
    for row in bits.chunks_exact_mut(words) {
        tmp.clear();
        tmp.extend_from_slice(row);
        // One-sided shifts by 1..=r in each direction, across word borders.
        for k in 1..=r.min(63) {
            for i in 0..words {
                let x = tmp.get(i).copied().unwrap_or(0);
                let prev = if i > 0 { tmp.get(i - 1).copied().unwrap_or(0) } else { 0 };
                let next = tmp.get(i + 1).copied().unwrap_or(0);
                let right = (x << k) | (prev >> (64 - k));
                let left = (x >> k) | (next << (64 - k));
                if let Some(o) = row.get_mut(i) {
                    *o |= right | left;
                }
            }
        }
        if r > 63 {
            // Wider than a word: fall back to repeated radius-63 steps.
            let rest = r - 63;
            let mut once = row.to_vec();
            dilate_rows_bits(&mut once, words, rest, tmp);
            row.copy_from_slice(&once);
        }
    }
}

/// Vertical dilation by `r` of packed rows into `out`.
fn dilate_cols_bits(bits: &[u64], words: usize, h: usize, r: usize, out: &mut Vec<u64>) {
    out.clear();
    out.resize(words * h, 0);
    for v in 0..h {
        let (lo, hi) = (v.saturating_sub(r), (v + r).min(h.saturating_sub(1)));
        let Some(dst) = out.get_mut(v * words..(v + 1) * words) else { continue };
        for vv in lo..=hi {
            if let Some(src) = bits.get(vv * words..(vv + 1) * words) {
                for (d, &s) in dst.iter_mut().zip(src) {
                    *d |= s;
                }
            }
        }
    }
}

/// Square dilation of `src` (complemented first when `invert`) into `out`
/// (complemented back when `invert`): erosion is the complement of the
/// dilation of the complement, pixels outside the image counting as neither.
fn square_pass(src: &BinaryImage, r: usize, invert: bool, s: &mut MorphScratch, out: &mut BinaryImage) {
    let (w, h) = (src.width(), src.height());
    let words = w.div_ceil(64);
    pack(src, invert, words, &mut s.a);
    dilate_rows_bits(&mut s.a, words, r, &mut s.row);
    dilate_cols_bits(&s.a, words, h, r, &mut s.b);
    unpack(&s.b, words, w, h, invert, out);
}

/// Dilation by the `(2r+1)²` square into `out`.
pub fn dilate_square(src: &BinaryImage, r: usize, s: &mut MorphScratch, out: &mut BinaryImage) {
    square_pass(src, r, false, s, out);
}

/// Erosion by the `(2r+1)²` square into `out`.
pub fn erode_square(src: &BinaryImage, r: usize, s: &mut MorphScratch, out: &mut BinaryImage) {
    square_pass(src, r, true, s, out);
}

/// Closing (dilation, then erosion) by the `(2r+1)²` square into `out`;
/// the image stays packed between the two.
pub fn close_square(src: &BinaryImage, r: usize, s: &mut MorphScratch, out: &mut BinaryImage) {
    let (w, h) = (src.width(), src.height());
    let words = w.div_ceil(64);
    pack(src, false, words, &mut s.a);
    dilate_rows_bits(&mut s.a, words, r, &mut s.row);
    dilate_cols_bits(&s.a, words, h, r, &mut s.b);
    // Erosion: dilate the in-image complement, complement back on unpacking.
    let tail = w % 64;
    for row in s.b.chunks_exact_mut(words.max(1)) {
        for (i, x) in row.iter_mut().enumerate() {
            let valid = if i + 1 == words && tail != 0 { (1u64 << tail) - 1 } else { u64::MAX };
            *x = !*x & valid;
        }
    }
    dilate_rows_bits(&mut s.b, words, r, &mut s.row);
    dilate_cols_bits(&s.b, words, h, r, &mut s.a);
    unpack(&s.a, words, w, h, true, out);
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
            wide in proptest::bool::weighted(0.2),
        ) {
            // Also rows longer than a word and radii beyond a word's reach.
            let (w, h, bits, r) = if wide {
                let w2 = w + 130;
                let mut b2 = vec![false; w2 * h];
                for v in 0..h { for u in 0..w { b2[v * w2 + u + 65] = bits[v * w + u]; } }
                (w2, h, b2, r * 14)
            } else { (w, h, bits, r) };
            let src = binary(w, h, &bits)?;
            let mut s = MorphScratch::new();
            let mut out = BinaryImage::new();
            close_square(&src, r, &mut s, &mut out);
            let reference = close_square_reference(&src, r);
            prop_assert_eq!(out.data(), reference.data());
            // imageproc caps distances at w + h: below that its closing is exact.
            if w + h <= r || r > 255 {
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
