//! Integral image (summed-area table, Crow 1984), the constant-time window sum
//! behind Bradley & Roth's (2007) adaptive threshold.
//!
//! Contract: for a `w`×`h` image the table is `(w+1)`×`(h+1)` `u64`, row-major,
//! and entry `(x, y)` holds the exact sum of all pixels with column `< x` and
//! row `< y` (row 0 and column 0 are zero). `u64` is exact for any image below
//! 2^48 pixels at full 16-bit scale. The table is built in one pass with a
//! running sum per row, and its buffer is reused between frames.

use super::GrayImage;

/// Summed-area table of a [`GrayImage`], `(w+1)`×`(h+1)` `u64`, reusable across
/// frames: [`IntegralImage::compute`] allocates only when the size grows.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct IntegralImage {
    width: usize,
    height: usize,
    table: Vec<u64>,
}

impl IntegralImage {
    /// An empty table (0×0 image); fill it with [`IntegralImage::compute`].
    pub fn new() -> Self {
        Self::default()
    }

    /// Rebuilds the table for `img`, reusing the buffer: no allocation when
    /// the image size is unchanged (or smaller).
    pub fn compute(&mut self, img: &GrayImage) {
        let w = img.width();
        let h = img.height();
        let stride = w + 1;
        self.width = w;
        self.height = h;
        self.table.resize(stride.saturating_mul(h + 1), 0);
        let mut rows = self.table.chunks_exact_mut(stride);
        let Some(mut prev) = rows.next() else {
            return;
        };
        prev.fill(0);
        for (src, cur) in img.data().chunks_exact(w.max(1)).zip(rows) {
            let Some((first, rest)) = cur.split_first_mut() else {
                return;
            };
            *first = 0;
            let mut run = 0u64;
            for ((c, &p), &above) in rest.iter_mut().zip(src).zip(prev.iter().skip(1)) {
                run += u64::from(p);
                *c = above + run;
            }
            prev = cur;
        }
    }

    /// Width of the image the table was computed for.
    pub fn width(&self) -> usize {
        self.width
    }

    /// Height of the image the table was computed for.
    pub fn height(&self) -> usize {
        self.height
    }

    /// Row `y` of the table (`0..=height`), `width + 1` entries: entry `x` is
    /// the sum of pixels with column `< x` and row `< y`. `None` past the end.
    pub fn row(&self, y: usize) -> Option<&[u64]> {
        let stride = self.width + 1;
        let start = y.checked_mul(stride)?;
        self.table.get(start..start.checked_add(stride)?)
    }

    /// The whole table, row-major, `(width+1)`×`(height+1)` entries.
    pub fn table(&self) -> &[u64] {
        &self.table
    }

    /// Sum of the pixels in columns `x0..x1` and rows `y0..y1` (exclusive
    /// ends). Ends are clamped to the image and starts to the ends, so an
    /// empty or reversed rectangle sums to 0.
    pub fn sum(&self, x0: usize, y0: usize, x1: usize, y1: usize) -> u64 {
        let x1 = x1.min(self.width);
        let y1 = y1.min(self.height);
        let x0 = x0.min(x1);
        let y0 = y0.min(y1);
        let at = |x: usize, y: usize| -> u64 {
            y.checked_mul(self.width + 1)
                .and_then(|r| r.checked_add(x))
                .and_then(|i| self.table.get(i).copied())
                .unwrap_or(0)
        };
        // Exact in modular arithmetic whenever the true sum fits, which it does.
        at(x1, y1).wrapping_add(at(x0, y0)).wrapping_sub(at(x1, y0)).wrapping_sub(at(x0, y1))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn brute(img: &GrayImage, x0: usize, y0: usize, x1: usize, y1: usize) -> u64 {
        let mut s = 0u64;
        for y in y0..y1.min(img.height()) {
            for x in x0..x1.min(img.width()) {
                s += u64::from(img.get(x, y).unwrap_or(0));
            }
        }
        s
    }

    fn image() -> impl Strategy<Value = GrayImage> {
        (1usize..40, 1usize..40).prop_flat_map(|(w, h)| {
            prop::collection::vec(any::<u16>(), w * h)
                .prop_filter_map("valid image", move |d| GrayImage::new(w, h, d).ok())
        })
    }

    proptest! {
        #[test]
        fn sums_match_brute_force(
            img in image(),
            a in 0usize..45, b in 0usize..45, c in 0usize..45, d in 0usize..45,
        ) {
            let mut ii = IntegralImage::new();
            ii.compute(&img);
            prop_assert_eq!(ii.width(), img.width());
            prop_assert_eq!(ii.height(), img.height());
            prop_assert_eq!(ii.sum(a, b, c, d), brute(&img, a, b, c, d));
            prop_assert_eq!(ii.sum(0, 0, usize::MAX, usize::MAX), brute(&img, 0, 0, 45, 45));
        }

        #[test]
        fn buffer_reuse_across_sizes(first in image(), second in image()) {
            let mut ii = IntegralImage::new();
            ii.compute(&first);
            ii.compute(&second);
            let mut fresh = IntegralImage::new();
            fresh.compute(&second);
            prop_assert_eq!(ii.table(), fresh.table());
            prop_assert_eq!(ii.table().len(), (second.width() + 1) * (second.height() + 1));
        }
    }

    #[test]
    fn full_scale_sum_is_exact() -> std::result::Result<(), Box<dyn std::error::Error>> {
        let img = GrayImage::new(3, 2, vec![u16::MAX; 6])?;
        let mut ii = IntegralImage::new();
        ii.compute(&img);
        assert_eq!(ii.sum(0, 0, 3, 2), 6 * u64::from(u16::MAX));
        assert_eq!(ii.sum(1, 1, 3, 2), 2 * u64::from(u16::MAX));
        assert_eq!(ii.sum(2, 1, 1, 0), 0);
        assert_eq!(ii.row(0), Some(&[0u64; 4][..]));
        assert_eq!(ii.row(3), None);
        Ok(())
    }

    #[test]
    fn empty_table_sums_to_zero() {
        let ii = IntegralImage::new();
        assert_eq!(ii.sum(0, 0, 10, 10), 0);
        assert_eq!(ii.width(), 0);
    }

    #[test]
    fn same_size_does_not_reallocate() -> std::result::Result<(), Box<dyn std::error::Error>> {
        let img = GrayImage::new(64, 48, (0..64 * 48).map(|i| (i % 65536) as u16).collect())?;
        let mut ii = IntegralImage::new();
        ii.compute(&img);
        let ptr = ii.table().as_ptr();
        ii.compute(&img);
        assert_eq!(ptr, ii.table().as_ptr());
        Ok(())
    }
}
