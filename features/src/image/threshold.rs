//! Bradley–Roth adaptive threshold (Bradley & Roth 2007, "Adaptive
//! Thresholding using the Integral Image"), the binarization of Cruz et al.
//! (2020) §2.1.
//!
//! Contract: pixel `(x, y)` with intensity `I` is foreground (1) iff
//! `I · count > sum · (1 − t)`, where `sum` and `count` are the pixel sum and
//! pixel count of the window `x−s/2..=x+s/2` × `y−s/2..=y+s/2` clipped to the
//! image (so an even `s` gives an `s+1` window, as in the paper's code). Both
//! sides are evaluated in `f64` from exact integers by one shared function,
//! so [`bradley_roth`] (integral image, O(N)) and [`bradley_roth_reference`]
//! (direct sums, O(N·s²)) agree bit for bit. Bright structure on a darker
//! surround comes out as 1; a uniform non-zero region is also 1 (its mean
//! equals its pixels), which is the method's known fragility on flat dark
//! backgrounds with noise.

use super::{GrayImage, IntegralImage};
use crate::{FeatureError, Result};

/// Bradley & Roth's default window: one eighth of the image width.
pub const DEFAULT_WINDOW_DIVISOR: usize = 8;

/// Bradley & Roth's default `t`: a pixel must be 15 % brighter than its window
/// mean to be foreground.
pub const DEFAULT_T: f64 = 0.15;

/// A binary image, row-major `u8`, 1 = foreground and 0 = background (any
/// non-zero byte reads as foreground).
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct BinaryImage {
    width: usize,
    height: usize,
    data: Vec<u8>,
}

impl BinaryImage {
    /// An empty 0×0 image.
    pub fn new() -> Self {
        Self::default()
    }

    /// Wraps row-major bytes (non-zero = foreground, stored as 1);
    /// `data.len()` must be `width * height`.
    pub fn from_vec(width: usize, height: usize, mut data: Vec<u8>) -> Result<Self> {
        if width.checked_mul(height) != Some(data.len()) {
            return Err(FeatureError::Image {
                width,
                height,
                problem: format!("expected {} pixels, got {}", width.saturating_mul(height), data.len()),
            });
        }
        for b in &mut data {
            *b = u8::from(*b != 0);
        }
        Ok(Self { width, height, data })
    }

    /// Sets the size to `w`×`h` and clears every pixel to 0, reusing the
    /// buffer (no allocation when it is already large enough). A size whose
    /// pixel count overflows `usize` gives a 0×0 image.
    pub fn resize(&mut self, w: usize, h: usize) {
        self.data.clear();
        self.resize_for_overwrite(w, h);
    }

    /// Sets the size without clearing: pixels that were already in the buffer
    /// keep stale values, for kernels that overwrite every pixel.
    pub(crate) fn resize_for_overwrite(&mut self, w: usize, h: usize) {
        let (w, h, n) = match w.checked_mul(h) {
            Some(n) => (w, h, n),
            None => (0, 0, 0),
        };
        self.width = w;
        self.height = h;
        self.data.resize(n, 0);
    }

    /// Width in pixels.
    pub fn width(&self) -> usize {
        self.width
    }

    /// Height in pixels.
    pub fn height(&self) -> usize {
        self.height
    }

    /// All pixels, row-major.
    pub fn data(&self) -> &[u8] {
        &self.data
    }

    /// All pixels, row-major, mutable (write 0 or 1).
    pub fn data_mut(&mut self) -> &mut [u8] {
        &mut self.data
    }

    /// Row `v`, or `None` past the bottom.
    pub fn row(&self, v: usize) -> Option<&[u8]> {
        let start = v.checked_mul(self.width)?;
        self.data.get(start..start.checked_add(self.width)?)
    }

    /// Whether pixel `(u, v)` is foreground, or `None` outside the image.
    pub fn get(&self, u: usize, v: usize) -> Option<bool> {
        if u >= self.width {
            return None;
        }
        self.data.get(v.checked_mul(self.width)?.checked_add(u)?).map(|&b| b != 0)
    }

    /// Sets pixel `(u, v)`; returns `false` (and changes nothing) outside.
    pub fn set(&mut self, u: usize, v: usize, on: bool) -> bool {
        if u >= self.width {
            return false;
        }
        let Some(i) = v.checked_mul(self.width).and_then(|r| r.checked_add(u)) else {
            return false;
        };
        match self.data.get_mut(i) {
            Some(b) => {
                *b = u8::from(on);
                true
            }
            None => false,
        }
    }

    /// Number of foreground pixels.
    pub fn count(&self) -> usize {
        self.data.iter().map(|&b| usize::from(b != 0)).sum()
    }
}

/// Parameters of the Bradley–Roth threshold; `Default` gives the paper's
/// values (window = width / 8, `t` = 0.15).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BradleyRoth {
    /// Window side `s` in pixels (the window reaches `s/2` on each side of the
    /// pixel); `None` uses `width / 8` (at least 1). Must be `>= 1` and no
    /// larger than the image's longer side.
    pub window: Option<usize>,
    /// Fraction below the window mean under which a pixel is background,
    /// in `[0, 1)`.
    pub t: f64,
    /// Polarity. `false` is Bradley & Roth's rule for dark ink on bright
    /// paper (background iff `t` below the mean); `true` is its mirror for a
    /// bright laser line on dark steel (foreground iff `t` *above* the mean),
    /// the reading that gives the LPG paper's Fig. 4(c), a white line on black.
    pub bright: bool,
}

impl Default for BradleyRoth {
    fn default() -> Self {
        Self { window: None, t: DEFAULT_T, bright: false }
    }
}

impl BradleyRoth {
    /// Checks the parameters on their own: `window >= 1` when given, `t` in
    /// `[0, 1)`. The window's upper bound depends on the image and is checked
    /// by [`bradley_roth`].
    pub fn validate(&self) -> Result<()> {
        if self.window == Some(0) {
            return Err(FeatureError::param("window", "must be at least 1 pixel"));
        }
        if !(0.0..1.0).contains(&self.t) {
            return Err(FeatureError::param("t", format!("must be in [0, 1), got {}", self.t)));
        }
        Ok(())
    }

    /// The window side used on a `width`×`height` image, after validation.
    pub fn window_for(&self, width: usize, height: usize) -> Result<usize> {
        self.validate()?;
        match self.window {
            None => Ok((width / DEFAULT_WINDOW_DIVISOR).max(1)),
            Some(s) if s > width.max(height) => {
                Err(FeatureError::param("window", format!("{s} px is larger than the {width}x{height} image")))
            }
            Some(s) => Ok(s),
        }
    }
}

/// Largest image (in pixels) the threshold accepts: window sums then stay
/// below 2^52, where [`exact_f64`] is exact.
pub const MAX_PIXELS: usize = 1 << 36;

/// `x as f64` for `x < 2^52`, by placing `x` in the mantissa of 2^52: exact,
/// and unlike `u64`/`i64` conversion it vectorizes on x86-64 without AVX-512.
#[inline(always)]
fn exact_f64(x: u64) -> f64 {
    const TWO_52: u64 = 0x4330_0000_0000_0000;
    f64::from_bits(x | TWO_52) - f64::from_bits(TWO_52)
}

/// The decision rule, shared by both implementations so they agree exactly.
#[inline(always)]
fn is_foreground(pixel: u16, count: u64, sum: u64, keep: f64) -> bool {
    f64::from(pixel) * exact_f64(count) > exact_f64(sum) * keep
}

/// Window side for `img` after checking the parameters and the image size.
fn checked_window(img: &GrayImage, p: &BradleyRoth) -> Result<usize> {
    let (w, h) = (img.width(), img.height());
    if w.saturating_mul(h) > MAX_PIXELS {
        return Err(FeatureError::Image { width: w, height: h, problem: format!("more than {MAX_PIXELS} pixels") });
    }
    p.window_for(w, h)
}

/// Bradley–Roth threshold of `img` into `out`, using `integral` as scratch
/// (both are resized and reused: no allocation once sized). Errors on invalid
/// parameters.
pub fn bradley_roth(
    img: &GrayImage,
    p: &BradleyRoth,
    integral: &mut IntegralImage,
    out: &mut BinaryImage,
) -> Result<()> {
    let w = img.width();
    let h = img.height();
    let s = checked_window(img, p)?;
    let half = s / 2;
    let keep = if p.bright { 1.0 + p.t } else { 1.0 - p.t };
    integral.compute(img);
    out.resize_for_overwrite(w, h);
    let rows = img.data().chunks_exact(w.max(1)).zip(out.data.chunks_exact_mut(w.max(1)));
    for (y, (src, dst)) in rows.enumerate() {
        let y0 = y.saturating_sub(half);
        let y1 = y.saturating_add(half).saturating_add(1).min(h);
        let (Some(top), Some(bot)) = (integral.row(y0), integral.row(y1)) else {
            return Err(FeatureError::Image { width: w, height: h, problem: "integral image is too small".into() });
        };
        threshold_row(src, dst, top, bot, half, (y1 - y0) as u64, keep);
    }
    Ok(())
}

/// One row: `top`/`bot` are the integral rows at the window's first and
/// one-past-last image rows, `dy` the window height.
fn threshold_row(src: &[u16], dst: &mut [u8], top: &[u64], bot: &[u64], half: usize, dy: u64, keep: f64) {
    let w = src.len();
    let span = 2 * half + 1;
    // Columns whose window fits horizontally: x0 = x - half, x1 = x + half + 1.
    let lo = half.min(w);
    let hi = if w >= span { w - half } else { lo };
    border(src, dst, top, bot, half, dy, keep, 0..lo);
    if let (Some(s), Some(d), Some(t1), Some(b1)) =
        (src.get(lo..hi), dst.get_mut(lo..hi), top.get(span..), bot.get(span..))
    {
        let count = span as u64 * dy;
        for (((((&px, o), &t0), &t1), &b0), &b1) in s.iter().zip(d).zip(top).zip(t1).zip(bot).zip(b1) {
            let sum = b1.wrapping_sub(b0).wrapping_sub(t1).wrapping_add(t0);
            *o = u8::from(is_foreground(px, count, sum, keep));
        }
    }
    border(src, dst, top, bot, half, dy, keep, hi..w);
}

/// Columns `xs` of a row, with the window clipped at the left/right edge.
#[allow(clippy::too_many_arguments)]
fn border(
    src: &[u16],
    dst: &mut [u8],
    top: &[u64],
    bot: &[u64],
    half: usize,
    dy: u64,
    keep: f64,
    xs: std::ops::Range<usize>,
) {
    let w = src.len();
    for x in xs {
        let x0 = x.saturating_sub(half);
        let x1 = x.saturating_add(half).saturating_add(1).min(w);
        let (Some(&px), Some(&t0), Some(&t1), Some(&b0), Some(&b1)) =
            (src.get(x), top.get(x0), top.get(x1), bot.get(x0), bot.get(x1))
        else {
            continue;
        };
        let sum = b1.wrapping_sub(b0).wrapping_sub(t1).wrapping_add(t0);
        if let Some(o) = dst.get_mut(x) {
            *o = u8::from(is_foreground(px, (x1 - x0) as u64 * dy, sum, keep));
        }
    }
}

/// Plain Bradley–Roth with direct window sums, O(N·s²): the reference that
/// [`bradley_roth`] is tested against.
pub fn bradley_roth_reference(img: &GrayImage, p: &BradleyRoth) -> Result<BinaryImage> {
    let w = img.width();
    let h = img.height();
    let half = checked_window(img, p)? / 2;
    let keep = if p.bright { 1.0 + p.t } else { 1.0 - p.t };
    let mut out = BinaryImage::new();
    out.resize(w, h);
    for y in 0..h {
        let (y0, y1) = (y.saturating_sub(half), (y + half + 1).min(h));
        for x in 0..w {
            let (x0, x1) = (x.saturating_sub(half), (x + half + 1).min(w));
            let mut sum = 0u64;
            for yy in y0..y1 {
                for xx in x0..x1 {
                    sum += u64::from(img.get(xx, yy).unwrap_or(0));
                }
            }
            let count = ((x1 - x0) * (y1 - y0)) as u64;
            out.set(x, y, is_foreground(img.get(x, y).unwrap_or(0), count, sum, keep));
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// Random image of 1..40 × 1..40, with pixels either arbitrary or from a
    /// few levels (to provoke ties in the comparison).
    fn image() -> impl Strategy<Value = GrayImage> {
        (1usize..40, 1usize..40, any::<bool>()).prop_flat_map(|(w, h, levels)| {
            let px = if levels {
                prop::sample::select(vec![0u16, 1, 1000, 30000, u16::MAX]).boxed()
            } else {
                any::<u16>().boxed()
            };
            prop::collection::vec(px, w * h).prop_filter_map("valid image", move |d| GrayImage::new(w, h, d).ok())
        })
    }

    proptest! {
        #[test]
        fn fast_equals_reference(
            img in image(),
            window in prop::option::of(1usize..40),
            t in prop_oneof![Just(0.0), Just(0.15), Just(0.5), 0.0f64..1.0],
            bright in any::<bool>(),
        ) {
            let window = window.map(|s| s.min(img.width().max(img.height())));
            let p = BradleyRoth { window, t, bright };
            let mut ii = IntegralImage::new();
            let mut out = BinaryImage::new();
            bradley_roth(&img, &p, &mut ii, &mut out)?;
            let reference = bradley_roth_reference(&img, &p)?;
            prop_assert_eq!(out.width(), img.width());
            prop_assert_eq!(out.height(), img.height());
            prop_assert_eq!(out.data(), reference.data());
        }

        #[test]
        fn reused_buffers_give_the_same_result(a in image(), b in image()) {
            let p = BradleyRoth { window: None, t: 0.1, bright: false };
            let mut ii = IntegralImage::new();
            let mut out = BinaryImage::new();
            bradley_roth(&a, &p, &mut ii, &mut out)?;
            bradley_roth(&b, &p, &mut ii, &mut out)?;
            prop_assert_eq!(out, bradley_roth_reference(&b, &p)?);
        }
    }

    #[test]
    fn bright_line_on_dark_is_foreground() -> std::result::Result<(), Box<dyn std::error::Error>> {
        let (w, h) = (32, 16);
        let data = (0..w * h).map(|i| if (7..=8).contains(&(i / w)) { 50_000 } else { 2_000 }).collect();
        let img = GrayImage::new(w, h, data)?;
        let mut out = BinaryImage::new();
        let p = BradleyRoth { window: Some(9), t: DEFAULT_T, bright: false };
        bradley_roth(&img, &p, &mut IntegralImage::new(), &mut out)?;
        for u in 0..w {
            assert_eq!(out.get(u, 7), Some(true));
            assert_eq!(out.get(u, 8), Some(true));
            assert_eq!(out.get(u, 3), Some(false), "rows near the line are darker than their mean");
        }
        Ok(())
    }

    #[test]
    fn uniform_nonzero_image_is_all_foreground() -> std::result::Result<(), Box<dyn std::error::Error>> {
        let img = GrayImage::new(10, 10, vec![500; 100])?;
        let mut out = BinaryImage::new();
        bradley_roth(&img, &BradleyRoth::default(), &mut IntegralImage::new(), &mut out)?;
        assert_eq!(out.count(), 100);
        let black = GrayImage::zeros(10, 10)?;
        bradley_roth(&black, &BradleyRoth::default(), &mut IntegralImage::new(), &mut out)?;
        assert_eq!(out.count(), 0);
        Ok(())
    }

    #[test]
    fn parameters_are_checked() -> std::result::Result<(), Box<dyn std::error::Error>> {
        let img = GrayImage::zeros(8, 4)?;
        let mut ii = IntegralImage::new();
        let mut out = BinaryImage::new();
        for p in [
            BradleyRoth { window: Some(0), t: 0.15, bright: false },
            BradleyRoth { window: Some(9), t: 0.15, bright: false },
            BradleyRoth { window: None, t: 1.0, bright: false },
            BradleyRoth { window: None, t: -0.1, bright: false },
            BradleyRoth { window: None, t: f64::NAN, bright: false },
        ] {
            let r = bradley_roth(&img, &p, &mut ii, &mut out);
            assert!(matches!(r, Err(FeatureError::Param { .. })), "{p:?} gave {r:?}");
            assert!(bradley_roth_reference(&img, &p).is_err());
        }
        assert!(BradleyRoth::default().validate().is_ok());
        assert_eq!(BradleyRoth::default().window_for(640, 480)?, 80);
        assert_eq!(BradleyRoth::default().window_for(5, 480)?, 1);
        Ok(())
    }

    #[test]
    fn binary_image_accessors() -> std::result::Result<(), Box<dyn std::error::Error>> {
        let mut b = BinaryImage::from_vec(3, 2, vec![0, 7, 0, 1, 0, 0])?;
        assert_eq!(b.data(), &[0, 1, 0, 1, 0, 0]);
        assert_eq!(b.count(), 2);
        assert_eq!(b.get(1, 0), Some(true));
        assert_eq!(b.get(3, 0), None);
        assert_eq!(b.get(0, 2), None);
        assert!(b.set(2, 1, true));
        assert!(!b.set(2, 2, true));
        assert_eq!(b.row(1), Some(&[1u8, 0, 1][..]));
        b.resize(2, 2);
        assert_eq!(b.count(), 0);
        assert_eq!((b.width(), b.height()), (2, 2));
        assert!(BinaryImage::from_vec(3, 3, vec![0; 4]).is_err());
        b.resize(usize::MAX, 2);
        assert_eq!((b.width(), b.height(), b.data().len()), (0, 0, 0));
        Ok(())
    }
}
