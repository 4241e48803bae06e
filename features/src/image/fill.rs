//! Binary-mask kernels of the spot-weld nugget chain ([`crate::nugget`]),
//! the segmentation steps of papers/spot-weld-fsvm-2020.txt §5: dilation by
//! the paper's linear horizontal and vertical structuring elements, hole
//! filling and clearing of the objects that touch the image border, on
//! row-major `u8` masks (0 / 1).
//!
//! Contract: 4-connected fills; masks shorter than `w·h` are left as they
//! are; the fast kernels equal their per-pixel references (proptests below);
//! the stack and line buffers are the caller's (no allocation once warm).
//! Written here because no crate offers them over reusable buffers
//! (DEPENDENCIES.md).

/// Dilation of a binary row-major mask by a centred line of `len` pixels,
/// horizontal then vertical (the paper's two linear structuring elements).
/// Each pass is an OR of shifted copies (row slices horizontally, whole rows
/// vertically), so both loops are branch-free and vectorise; equal to the
/// per-pixel reference (proptest `dilation_matches_the_reference`).
pub fn dilate_lines(mask: &mut [u8], w: usize, h: usize, len: usize, tmp: &mut Vec<u8>) {
    let r = len / 2;
    tmp.clear();
    tmp.resize(w * h, 0);
    if w == 0 || h == 0 || mask.len() < w * h {
        return;
    }
    for (row, out) in mask.chunks_exact(w).zip(tmp.chunks_exact_mut(w)) {
        // out[u] = OR of row[u − r ..= u + r] (clipped): each shift d adds
        // row[u + d] to out[u] and row[u − d] to out[u].
        for (o, &m) in out.iter_mut().zip(row) {
            *o = u8::from(m != 0);
        }
        for d in 1..=r.min(w - 1) {
            for (o, &m) in out[..w - d].iter_mut().zip(&row[d..]) {
                *o |= u8::from(m != 0);
            }
            for (o, &m) in out[d..].iter_mut().zip(&row[..w - d]) {
                *o |= u8::from(m != 0);
            }
        }
    }
    for v in 0..h {
        let (a, b) = (v.saturating_sub(r), (v + r).min(h - 1));
        let out = &mut mask[v * w..(v + 1) * w];
        out.iter_mut().for_each(|x| *x = 0);
        for src in tmp[a * w..(b + 1) * w].chunks_exact(w) {
            for (o, &t) in out.iter_mut().zip(src) {
                *o |= t;
            }
        }
    }
}

/// Every border pixel's index onto a cleared `stack` (the seeds of a flood from the border).
fn push_border_seeds(stack: &mut Vec<usize>, w: usize, h: usize) {
    stack.clear();
    if w == 0 || h == 0 {
        return;
    }
    for u in 0..w {
        stack.push(u);
        stack.push((h - 1) * w + u);
    }
    for v in 0..h {
        stack.push(v * w);
        stack.push(v * w + w - 1);
    }
}

/// Flood fill from the border over pixels equal to `value`, marking them 2
/// (4-connected). Scanline fill: a seed grows into its whole run along the
/// row, and each run seeds the runs of `value` it touches in the rows above
/// and below, so a pixel is tested a few times instead of being pushed by
/// each of its four neighbours (and no division per pixel). The filled set is
/// the 4-connected component of the border seeds, whatever the order:
/// equal to [`flood_from_border_reference`] (proptest).
fn flood_from_border(mask: &mut [u8], w: usize, h: usize, value: u8, stack: &mut Vec<usize>) {
    if w == 0 || h == 0 || mask.len() < w * h {
        return;
    }
    push_border_seeds(stack, w, h);
    while let Some(i) = stack.pop() {
        if mask.get(i) != Some(&value) {
            continue;
        }
        let (v, row0) = (i / w, i - i % w);
        let Some(row) = mask.get_mut(row0..row0 + w) else { continue };
        let u = i - row0;
        // The run through u.
        let mut a = u;
        while a > 0 && row[a - 1] == value {
            a -= 1;
        }
        let mut b = u;
        while b + 1 < w && row[b + 1] == value {
            b += 1;
        }
        row[a..=b].iter_mut().for_each(|m| *m = 2);
        // One seed per run of `value` in the neighbouring rows over [a, b].
        for nv in [v.wrapping_sub(1), v + 1] {
            if nv >= h {
                continue;
            }
            let base = nv * w;
            let Some(next) = mask.get(base + a..=base + b) else { continue };
            let mut inside = false;
            for (k, &m) in next.iter().enumerate() {
                let on = m == value;
                if on && !inside {
                    stack.push(base + a + k);
                }
                inside = on;
            }
        }
    }
}

/// The plain flood fill, pixel by pixel (the reference of [`flood_from_border`]'s proptest).
#[cfg(test)]
fn flood_from_border_reference(mask: &mut [u8], w: usize, h: usize, value: u8, stack: &mut Vec<usize>) {
    push_border_seeds(stack, w, h);
    while let Some(i) = stack.pop() {
        if mask.get(i) != Some(&value) {
            continue;
        }
        mask[i] = 2;
        let (u, v) = (i % w, i / w);
        if u > 0 {
            stack.push(i - 1);
        }
        if u + 1 < w {
            stack.push(i + 1);
        }
        if v > 0 {
            stack.push(i - w);
        }
        if v + 1 < h {
            stack.push(i + w);
        }
    }
}

/// Fills holes (background not reached from the border becomes foreground).
pub fn fill_holes(mask: &mut [u8], w: usize, h: usize, stack: &mut Vec<usize>) {
    flood_from_border(mask, w, h, 0, stack);
    for m in mask.iter_mut() {
        *m = u8::from(*m != 2);
    }
}

/// Removes the objects connected to the image border.
pub fn clear_border(mask: &mut [u8], w: usize, h: usize, stack: &mut Vec<usize>) {
    flood_from_border(mask, w, h, 1, stack);
    for m in mask.iter_mut() {
        *m = u8::from(*m == 1);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn dilate_reference(mask: &[u8], w: usize, h: usize, len: usize) -> Vec<u8> {
        let r = len as isize / 2;
        let mut horiz = vec![0u8; w * h];
        for v in 0..h as isize {
            for u in 0..w as isize {
                horiz[(v * w as isize + u) as usize] = u8::from((-r..=r).any(|d| {
                    let x = u + d;
                    x >= 0 && x < w as isize && mask[(v * w as isize + x) as usize] != 0
                }));
            }
        }
        let mut out = vec![0u8; w * h];
        for v in 0..h as isize {
            for u in 0..w as isize {
                out[(v * w as isize + u) as usize] = u8::from((-r..=r).any(|d| {
                    let y = v + d;
                    y >= 0 && y < h as isize && horiz[(y * w as isize + u) as usize] != 0
                }));
            }
        }
        out
    }

    proptest! {
        #[test]
        fn dilation_matches_the_reference(bits in proptest::collection::vec(0u8..2, 12 * 9), len in 1usize..8) {
            let mut m = bits.clone();
            let mut tmp = Vec::new();
            dilate_lines(&mut m, 12, 9, len, &mut tmp);
            prop_assert_eq!(m, dilate_reference(&bits, 12, 9, len));
        }
    }

    proptest! {
        #[test]
        fn scanline_flood_matches_the_reference(
            (w, h, bits) in (1usize..14, 1usize..11).prop_flat_map(|(w, h)| {
                (Just(w), Just(h), proptest::collection::vec(0u8..2, w * h))
            }),
            value in 0u8..2,
        ) {
            let (mut a, mut b) = (bits.clone(), bits);
            let (mut s1, mut s2) = (Vec::new(), Vec::new());
            flood_from_border(&mut a, w, h, value, &mut s1);
            flood_from_border_reference(&mut b, w, h, value, &mut s2);
            prop_assert_eq!(a, b);
        }
    }

    #[test]
    fn holes_fill_and_border_objects_clear() {
        let (w, h) = (8, 6);
        #[rustfmt::skip]
        let mut m: Vec<u8> = vec![
            1,0,0,0,0,0,0,0,
            1,0,1,1,1,1,0,0,
            0,0,1,0,0,1,0,0,
            0,0,1,0,0,1,0,0,
            0,0,1,1,1,1,0,0,
            0,0,0,0,0,0,0,0,
        ];
        let mut stack = Vec::new();
        fill_holes(&mut m, w, h, &mut stack);
        assert_eq!(m.iter().filter(|&&x| x == 1).count(), 16 + 2);
        clear_border(&mut m, w, h, &mut stack);
        assert_eq!(m.iter().filter(|&&x| x == 1).count(), 16);
        assert_eq!(m[0], 0);
    }
}
