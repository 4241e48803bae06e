//! The one-pixel-wide laser line of Cruz et al. (2020) §2.1, faithful to the
//! paper: Bradley–Roth adaptive threshold, keep only the biggest object,
//! reduce the line to one pixel per column.
//!
//! Contract: the result has one entry per image column `u`: the middle row
//! `(min + max) / 2` (rounded down, integer pixels) of the foreground pixels
//! kept in that column, or `None` where the column has none. The paper's
//! earlier resize to 640×480, crop to 320×480 and greyscale conversion are the
//! caller's. Nothing here guards against the method's known fragility (a flat,
//! dark, noisy background binarizes to speckle, and the biggest speckle blob
//! can win): this is the published baseline.

use crate::image::{BinaryImage, BradleyRoth, Components, GrayImage, IntegralImage, bradley_roth, largest_component};
use crate::{FeatureError, Result};

/// Buffers reused across frames by [`paper_stripe`]: after the first frame of
/// a given size, no further allocation.
#[derive(Debug, Clone, Default)]
pub struct OnePixelScratch {
    integral: IntegralImage,
    binary: BinaryImage,
    components: Components,
    largest: BinaryImage,
}

impl OnePixelScratch {
    /// Empty buffers, sized on the first frame.
    pub fn new() -> Self {
        Self::default()
    }

    /// The Bradley–Roth binarization of the last frame.
    pub fn binary(&self) -> &BinaryImage {
        &self.binary
    }

    /// The biggest object of the last frame's binarization.
    pub fn largest(&self) -> &BinaryImage {
        &self.largest
    }

    /// The connected components of the last frame's binarization.
    pub fn components(&self) -> &Components {
        &self.components
    }
}

/// Reduces `bin` to one row per column: `out[u]` is `(min + max) / 2` of the
/// foreground rows in column `u` (rounded down), `None` where there are none.
/// `out` is resized to the width and its buffer reused.
pub fn one_pixel_line(bin: &BinaryImage, out: &mut Vec<Option<usize>>) {
    let w = bin.width();
    let h = bin.height();
    out.clear();
    out.resize(w, None);
    if w == 0 || h == 0 {
        return;
    }
    // Pass 1, top-down: first foreground row per column.
    let mut found = 0;
    for (v, row) in bin.data().chunks_exact(w).enumerate() {
        if row.iter().fold(0u8, |a, &b| a | b) == 0 {
            continue;
        }
        for (o, &b) in out.iter_mut().zip(row) {
            if b != 0 && o.is_none() {
                *o = Some(v);
                found += 1;
            }
        }
        if found == w {
            break;
        }
    }
    // Pass 2, bottom-up: the last foreground row resolves the column. A
    // resolved column stores `h + mid` (mid < h), marking it done without
    // extra buffers.
    let mut resolved = 0;
    for (v, row) in bin.data().chunks_exact(w).enumerate().rev() {
        if resolved == found {
            break;
        }
        if row.iter().fold(0u8, |a, &b| a | b) == 0 {
            continue;
        }
        for (o, &b) in out.iter_mut().zip(row) {
            if let (true, Some(min)) = (b != 0, *o)
                && min < h
            {
                *o = Some(h + (min + v) / 2);
                resolved += 1;
            }
        }
    }
    for o in out.iter_mut() {
        if let Some(m) = *o {
            *o = Some(if m >= h { m - h } else { m });
        }
    }
}

/// The paper's pipeline on one frame: Bradley–Roth with `p`, keep the biggest
/// object, one pixel per column into `out` (see [`one_pixel_line`]).
/// `Err(NotFound "laser stripe")`, with `out` all `None`, when the threshold
/// leaves no foreground; parameter errors as [`bradley_roth`].
pub fn paper_stripe(
    img: &GrayImage,
    p: &BradleyRoth,
    scratch: &mut OnePixelScratch,
    out: &mut Vec<Option<usize>>,
) -> Result<()> {
    bradley_roth(img, p, &mut scratch.integral, &mut scratch.binary)?;
    if largest_component(&scratch.binary, &mut scratch.components, &mut scratch.largest).is_none() {
        out.clear();
        out.resize(img.width(), None);
        return Err(FeatureError::not_found("laser stripe", "the Bradley–Roth threshold left no foreground pixel"));
    }
    one_pixel_line(&scratch.largest, out);
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// Reference: per column, scan all rows for min and max.
    fn reference(bin: &BinaryImage) -> Vec<Option<usize>> {
        (0..bin.width())
            .map(|u| {
                let rows: Vec<usize> = (0..bin.height()).filter(|&v| bin.get(u, v) == Some(true)).collect();
                Some((rows.first()? + rows.last()?) / 2)
            })
            .collect()
    }

    /// A dark (0) image with a bright band whose top row is `top(u)` and
    /// thickness `thick` where `top(u)` is `Some`.
    fn band(w: usize, h: usize, thick: usize, top: impl Fn(usize) -> Option<usize>) -> Result<GrayImage> {
        let mut img = GrayImage::zeros(w, h)?;
        let data = img.data_mut();
        for u in 0..w {
            if let Some(t) = top(u) {
                for v in t..(t + thick).min(h) {
                    data[v * w + u] = 60_000;
                }
            }
        }
        Ok(img)
    }

    proptest! {
        #[test]
        fn line_matches_column_scan(
            (w, h, d) in (1usize..40, 1usize..40).prop_flat_map(|(w, h)| {
                (Just(w), Just(h), prop::collection::vec(prop::bool::weighted(0.1), w * h))
            }),
        ) {
            let bin = BinaryImage::from_vec(w, h, d.into_iter().map(u8::from).collect())?;
            let mut out = vec![Some(99); 3];
            one_pixel_line(&bin, &mut out);
            prop_assert_eq!(out, reference(&bin));
        }
    }

    #[test]
    fn thick_stripe_gives_middle_row() -> std::result::Result<(), Box<dyn std::error::Error>> {
        let (w, h) = (64, 48);
        // Sloped 7-pixel band: rows top..top+6, middle top+3.
        let top = |u: usize| Some(10 + u / 4);
        let img = band(w, h, 7, top)?;
        let mut scratch = OnePixelScratch::new();
        let mut out = Vec::new();
        paper_stripe(&img, &BradleyRoth { window: Some(15), t: 0.15, bright: false }, &mut scratch, &mut out)?;
        assert_eq!(out.len(), w);
        for (u, row) in out.iter().enumerate() {
            assert_eq!(*row, Some(10 + u / 4 + 3), "column {u}");
        }
        // Even thickness rounds down: rows 20..=25 -> 22.
        let bin = BinaryImage::from_vec(3, 30, (0..90).map(|i| u8::from((20..26).contains(&(i / 3)))).collect())?;
        one_pixel_line(&bin, &mut out);
        assert_eq!(out, vec![Some(22); 3]);
        Ok(())
    }

    #[test]
    fn split_stripe_keeps_the_bigger_half() -> std::result::Result<(), Box<dyn std::error::Error>> {
        let (w, h) = (60, 40);
        // Left piece columns 0..35 (rows 10..15), gap 35..40, right piece 40..60 (rows 25..30).
        let top = |u: usize| match u {
            0..35 => Some(10),
            40.. => Some(25),
            _ => None,
        };
        let img = band(w, h, 5, top)?;
        let mut scratch = OnePixelScratch::new();
        let mut out = Vec::new();
        paper_stripe(&img, &BradleyRoth { window: Some(11), t: 0.15, bright: false }, &mut scratch, &mut out)?;
        for (u, row) in out.iter().enumerate() {
            let expected = if u < 35 { Some(12) } else { None };
            assert_eq!(*row, expected, "column {u}");
        }
        assert_eq!(scratch.components().count(), 2);
        assert_eq!(scratch.largest().count(), 35 * 5);
        assert_eq!(scratch.binary().count(), 55 * 5);
        Ok(())
    }

    #[test]
    fn black_frame_is_not_found() -> std::result::Result<(), Box<dyn std::error::Error>> {
        let img = GrayImage::zeros(32, 24)?;
        let mut out = Vec::new();
        let r = paper_stripe(&img, &BradleyRoth::default(), &mut OnePixelScratch::new(), &mut out);
        assert!(matches!(r, Err(FeatureError::NotFound { what: "laser stripe", .. })), "{r:?}");
        assert_eq!(out, vec![None; 32]);
        let r = paper_stripe(
            &img,
            &BradleyRoth { window: Some(0), t: 0.15, bright: false },
            &mut OnePixelScratch::new(),
            &mut out,
        );
        assert!(matches!(r, Err(FeatureError::Param { name: "window", .. })), "{r:?}");
        Ok(())
    }

    #[test]
    fn flat_grey_frame_is_all_foreground() -> std::result::Result<(), Box<dyn std::error::Error>> {
        // The paper's fragility, kept on purpose: a flat non-zero frame has
        // every pixel at its window mean, so all of it is "stripe".
        let img = GrayImage::new(16, 11, vec![300; 176])?;
        let mut out = Vec::new();
        paper_stripe(&img, &BradleyRoth::default(), &mut OnePixelScratch::new(), &mut out)?;
        assert_eq!(out, vec![Some(5); 16]);
        Ok(())
    }

    #[test]
    fn empty_binary_gives_no_line() {
        let mut out = vec![Some(1)];
        one_pixel_line(&BinaryImage::new(), &mut out);
        assert!(out.is_empty());
    }
}
