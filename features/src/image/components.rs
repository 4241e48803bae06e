//! Connected components with 8-connectivity, run-based two-pass labelling
//! (runs of foreground per row, union–find over runs; cf. He, Chao & Suzuki
//! 2008), and the "keep the biggest object" step of Cruz et al. (2020) §2.1.
//!
//! Contract: labels are `u32`, 0 = background, objects numbered `1..=count`
//! in raster order of their first pixel (top-to-bottom, left-to-right). Two
//! foreground pixels share a label iff an 8-connected path of foreground joins
//! them. Any non-zero byte of the [`BinaryImage`] is foreground. All buffers
//! (labels, runs, union–find) are reused across frames. Rows are packed to
//! bit masks so that run extraction costs per run, not per pixel; widths and
//! label counts are limited to `u32` (saturating, never panicking, beyond).

use super::BinaryImage;

/// One horizontal run of foreground pixels, columns `start..end`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Run {
    start: u32,
    end: u32,
    label: u32,
}

impl Run {
    fn span(&self) -> std::ops::Range<usize> {
        self.start as usize..self.end as usize
    }
}

/// Result of [`label_components`]: a label per pixel and the size of each
/// label. Reusable: labelling the next frame reuses every buffer.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Components {
    width: usize,
    height: usize,
    labels: Vec<u32>,
    /// Pixel count per label; index 0 is the background.
    sizes: Vec<usize>,
    runs: Vec<Run>,
    /// Index into `runs` of each row's first run, plus one final entry.
    row_start: Vec<usize>,
    /// Union–find parents over provisional labels, then the final labels.
    parent: Vec<u32>,
    /// One row packed to bits, 64 pixels a word.
    bits: Vec<u64>,
}

impl Components {
    /// Empty result (0×0 image, no objects).
    pub fn new() -> Self {
        Self::default()
    }

    /// Number of objects (labels `1..=count`).
    pub fn count(&self) -> usize {
        self.sizes.len().saturating_sub(1)
    }

    /// Label of every pixel, row-major; 0 = background.
    pub fn labels(&self) -> &[u32] {
        &self.labels
    }

    /// Label of pixel `(u, v)`, or `None` outside the image.
    pub fn label_at(&self, u: usize, v: usize) -> Option<u32> {
        if u >= self.width {
            return None;
        }
        self.labels.get(v.checked_mul(self.width)?.checked_add(u)?).copied()
    }

    /// Pixel count of `label` (label 0: the background); 0 for a label that
    /// does not exist.
    pub fn size(&self, label: u32) -> usize {
        usize::try_from(label).ok().and_then(|l| self.sizes.get(l)).copied().unwrap_or(0)
    }

    /// The biggest object and its size; ties go to the lowest label (first in
    /// raster order). `None` when there is no foreground.
    pub fn largest(&self) -> Option<(u32, usize)> {
        let mut best: Option<(u32, usize)> = None;
        for (l, &n) in self.sizes.iter().enumerate().skip(1) {
            if best.is_none_or(|(_, b)| n > b) {
                best = Some((u32::try_from(l).unwrap_or(u32::MAX), n));
            }
        }
        best
    }

    /// Width of the labelled image.
    pub fn width(&self) -> usize {
        self.width
    }

    /// Height of the labelled image.
    pub fn height(&self) -> usize {
        self.height
    }
}

/// Root of `x` with path halving; out-of-range labels are their own root.
#[inline(always)]
fn find(parent: &mut [u32], mut x: u32) -> u32 {
    loop {
        let Some(&p) = parent.get(x as usize) else {
            return x;
        };
        if p == x {
            return x;
        }
        let gp = parent.get(p as usize).copied().unwrap_or(p);
        if let Some(slot) = parent.get_mut(x as usize) {
            *slot = gp;
        }
        x = gp;
    }
}

/// Joins the sets of `a` and `b`, the smaller root becoming the parent so
/// that roots stay the first label of their object in raster order.
#[inline(always)]
fn union(parent: &mut [u32], a: u32, b: u32) -> u32 {
    let ra = find(parent, a);
    let rb = find(parent, b);
    let (root, child) = if ra <= rb { (ra, rb) } else { (rb, ra) };
    if let Some(slot) = parent.get_mut(child as usize) {
        *slot = root;
    }
    root
}

/// Bit 7 of every byte.
const HIGH_BITS: u64 = 0x8080_8080_8080_8080;
/// Bits 0..=6 of every byte.
const LOW_BITS: u64 = 0x7F7F_7F7F_7F7F_7F7F;
/// Gathers bit 0 of byte `k` into bit `56 + k` (the eight products never
/// overlap, so nothing carries).
const GATHER: u64 = 0x0102_0408_1020_4080;

/// Eight bytes (little-endian in `x`) to an 8-bit mask, bit `k` set iff
/// byte `k` is non-zero.
#[inline(always)]
fn byte_mask(x: u64) -> u64 {
    let nonzero = (((x & LOW_BITS) + LOW_BITS) | x) & HIGH_BITS;
    (nonzero >> 7).wrapping_mul(GATHER) >> 56
}

/// Packs `row` into `bits` (bit `x % 64` of word `x / 64` = pixel `x`),
/// zero past the end of the row.
fn pack_row(row: &[u8], bits: &mut Vec<u64>) {
    bits.clear();
    for chunk in row.chunks(64) {
        let mut m = 0u64;
        let mut bytes = chunk.chunks_exact(8);
        for (k, c) in bytes.by_ref().enumerate() {
            if let Ok(a) = <[u8; 8]>::try_from(c) {
                m |= byte_mask(u64::from_le_bytes(a)) << (8 * k);
            }
        }
        let base = chunk.len() - bytes.remainder().len();
        for (k, &b) in bytes.remainder().iter().enumerate() {
            m |= u64::from(b != 0) << (base + k);
        }
        bits.push(m);
    }
}

/// Appends the foreground runs of one packed row of width `w`: each bit
/// where the row changes value is a run start or end, alternately.
fn push_runs(bits: &[u64], w: usize, runs: &mut Vec<Run>) {
    let mut carry = 0u64;
    let mut start = None;
    for (wi, &word) in bits.iter().enumerate() {
        let mut edges = word ^ ((word << 1) | carry);
        carry = word >> 63;
        while edges != 0 {
            let pos = u32::try_from(wi * 64).unwrap_or(u32::MAX).saturating_add(edges.trailing_zeros());
            edges &= edges - 1;
            match start.take() {
                None => start = Some(pos),
                Some(s) => runs.push(Run { start: s, end: pos, label: 0 }),
            }
        }
    }
    if let Some(s) = start {
        runs.push(Run { start: s, end: u32::try_from(w).unwrap_or(u32::MAX), label: 0 });
    }
}

/// Spans at least this long are filled exactly, in one go.
const LONG_SPAN: usize = 32;

/// Writes `val` to `dst[from..to]` in strokes of 8, which may also write up
/// to 7 entries past `to` (never past the end of `dst`).
#[inline(always)]
fn stroke<T: Copy>(dst: &mut [T], from: usize, to: usize, val: T) {
    if to.saturating_sub(from) >= LONG_SPAN
        && let Some(span) = dst.get_mut(from..to)
    {
        span.fill(val);
        return;
    }
    let mut i = from;
    while i < to {
        match dst.get_mut(i..i + 8) {
            Some(chunk) => chunk.fill(val),
            None => {
                for d in dst.iter_mut().take(to).skip(i) {
                    *d = val;
                }
                return;
            }
        }
        i += 8;
    }
}

/// Labels the 8-connected objects of `bin` into `out`, reusing its buffers.
pub fn label_components(bin: &BinaryImage, out: &mut Components) {
    let w = bin.width();
    let h = bin.height();
    out.width = w;
    out.height = h;
    out.runs.clear();
    out.row_start.clear();
    out.parent.clear();
    out.parent.push(0);
    out.sizes.clear();
    out.sizes.push(w * h);
    out.labels.resize(w * h, 0);
    if w == 0 || h == 0 {
        return;
    }

    // Pass 1: runs, each joined to the 8-adjacent runs of the row above.
    let mut prev = 0..0;
    for row in bin.data().chunks_exact(w) {
        let cur_start = out.runs.len();
        out.row_start.push(cur_start);
        pack_row(row, &mut out.bits);
        push_runs(&out.bits, w, &mut out.runs);
        let (before, cur) = out.runs.split_at_mut(cur_start);
        let above = before.get(prev.clone()).unwrap_or(&[]);
        let mut j = 0;
        for run in cur.iter_mut() {
            // Run [ps, pe) above touches [s, e) iff ps <= e and s <= pe. One
            // that reaches past `e` may touch the next run too, so it stays.
            let mut label = 0;
            while let Some(a) = above.get(j) {
                if a.end < run.start {
                    j += 1;
                    continue;
                }
                if a.start > run.end {
                    break;
                }
                label =
                    if label == 0 { find(&mut out.parent, a.label) } else { union(&mut out.parent, label, a.label) };
                if a.end > run.end {
                    break;
                }
                j += 1;
            }
            if label == 0 {
                label = u32::try_from(out.parent.len()).unwrap_or(u32::MAX);
                out.parent.push(label);
            }
            run.label = label;
        }
        prev = cur_start..out.runs.len();
    }
    out.row_start.push(out.runs.len());

    // Flatten: provisional label -> final label, in place (parents precede
    // children, so a child's parent already holds its final label).
    let mut next = 0u32;
    for i in 1..out.parent.len() {
        let p = out.parent.get(i).copied().unwrap_or(0);
        let fin = if p as usize == i {
            next = next.saturating_add(1);
            next
        } else {
            out.parent.get(p as usize).copied().unwrap_or(0)
        };
        if let Some(slot) = out.parent.get_mut(i) {
            *slot = fin;
        }
    }
    out.sizes.resize(next as usize + 1, 0);

    // Pass 2: write labels row by row and count sizes. The leading gap, each
    // run and the gap after it are written left to right in 8-wide strokes;
    // a stroke's overshoot is overwritten by the next one.
    let mut foreground = 0;
    for (v, dst) in out.labels.chunks_exact_mut(w).enumerate() {
        let (Some(&a), Some(&b)) = (out.row_start.get(v), out.row_start.get(v + 1)) else {
            break;
        };
        let runs = out.runs.get_mut(a..b).unwrap_or(&mut []);
        stroke(dst, 0, runs.first().map_or(w, |r| r.start as usize), 0);
        for k in 0..runs.len() {
            let Some(run) = runs.get_mut(k) else {
                break;
            };
            let fin = out.parent.get(run.label as usize).copied().unwrap_or(0);
            run.label = fin;
            let (s, e) = (run.start as usize, run.end as usize);
            stroke(dst, s, e, fin);
            if let Some(n) = out.sizes.get_mut(fin as usize) {
                *n += e - s;
            }
            foreground += e - s;
            let next = runs.get(k + 1).map_or(w, |r| r.start as usize);
            stroke(dst, e, next, 0);
        }
    }
    if let Some(bg) = out.sizes.first_mut() {
        *bg = (w * h).saturating_sub(foreground);
    }
}

/// Above one run per this many pixels, [`largest_component`] builds its
/// output from the label image instead of from the runs.
const DENSE_RUN_RATIO: usize = 32;

/// Keeps only the biggest 8-connected object of `bin` in `out` (same size as
/// `bin`), labelling into `comps`. Returns its pixel count, or `None` (and an
/// all-background `out`) when `bin` has no foreground. Ties go to the object
/// first in raster order.
pub fn largest_component(bin: &BinaryImage, comps: &mut Components, out: &mut BinaryImage) -> Option<usize> {
    label_components(bin, comps);
    let w = comps.width;
    let Some((best, size)) = comps.largest().filter(|_| w > 0) else {
        out.resize(bin.width(), bin.height());
        return None;
    };
    if comps.runs.len().saturating_mul(DENSE_RUN_RATIO) > comps.labels.len() {
        // Many short runs: a branch-free pass over the labels is cheaper.
        out.resize_for_overwrite(w, comps.height);
        for (o, &l) in out.data_mut().iter_mut().zip(&comps.labels) {
            *o = u8::from(l == best);
        }
    } else {
        out.resize(w, comps.height);
        for (dst, pair) in out.data_mut().chunks_exact_mut(w).zip(comps.row_start.windows(2)) {
            let runs = match pair {
                [a, b] => comps.runs.get(*a..*b).unwrap_or(&[]),
                _ => &[],
            };
            for run in runs.iter().filter(|r| r.label == best) {
                if let Some(span) = dst.get_mut(run.span()) {
                    span.fill(1);
                }
            }
        }
    }
    Some(size)
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// Flood-fill reference: labels in raster order of first pixel.
    fn flood_fill(bin: &BinaryImage) -> (Vec<u32>, usize) {
        let (w, h) = (bin.width(), bin.height());
        let mut labels = vec![0u32; w * h];
        let mut next = 0;
        let mut stack = Vec::new();
        for v in 0..h {
            for u in 0..w {
                if bin.get(u, v) != Some(true) || labels[v * w + u] != 0 {
                    continue;
                }
                next += 1;
                labels[v * w + u] = next;
                stack.push((u, v));
                while let Some((x, y)) = stack.pop() {
                    for dy in -1i64..=1 {
                        for dx in -1i64..=1 {
                            let (nx, ny) = (x as i64 + dx, y as i64 + dy);
                            if nx < 0 || ny < 0 || nx >= w as i64 || ny >= h as i64 {
                                continue;
                            }
                            let (nx, ny) = (nx as usize, ny as usize);
                            if bin.get(nx, ny) == Some(true) && labels[ny * w + nx] == 0 {
                                labels[ny * w + nx] = next;
                                stack.push((nx, ny));
                            }
                        }
                    }
                }
            }
        }
        (labels, next as usize)
    }

    fn binary() -> impl Strategy<Value = BinaryImage> {
        (1usize..40, 1usize..40, 0.05f64..0.95).prop_flat_map(|(w, h, density)| {
            prop::collection::vec(prop::bool::weighted(density), w * h).prop_filter_map("valid image", move |d| {
                BinaryImage::from_vec(w, h, d.into_iter().map(u8::from).collect()).ok()
            })
        })
    }

    /// Long runs of 16..64 pixels, so that `largest_component` takes its
    /// sparse path.
    fn blocky() -> impl Strategy<Value = BinaryImage> {
        (1usize..120, 1usize..30, prop::collection::vec((any::<bool>(), 16usize..64), 1..200)).prop_filter_map(
            "valid image",
            |(w, h, segments)| {
                let data: Vec<u8> = segments
                    .iter()
                    .flat_map(|&(on, n)| std::iter::repeat_n(u8::from(on), n))
                    .cycle()
                    .take(w * h)
                    .collect();
                BinaryImage::from_vec(w, h, data).ok()
            },
        )
    }

    fn check_largest(bin: &BinaryImage) -> std::result::Result<(), TestCaseError> {
        let mut comps = Components::new();
        let mut out = BinaryImage::from_vec(2, 1, vec![1, 1]).map_err(|e| TestCaseError::fail(e.to_string()))?;
        let size = largest_component(bin, &mut comps, &mut out);
        let (reference, n) = flood_fill(bin);
        let sizes: Vec<usize> = (1..=n as u32).map(|l| reference.iter().filter(|&&r| r == l).count()).collect();
        let biggest = sizes.iter().copied().max();
        prop_assert_eq!(size, biggest);
        prop_assert_eq!((out.width(), out.height()), (bin.width(), bin.height()));
        // The first label of maximal size, in raster order, is kept.
        let keep = sizes.iter().position(|&s| Some(s) == biggest).map(|i| i as u32 + 1);
        for (o, r) in out.data().iter().zip(&reference) {
            prop_assert_eq!(*o == 1, Some(*r) == keep);
        }
        Ok(())
    }

    proptest! {
        #[test]
        fn largest_matches_reference_dense(bin in binary()) {
            check_largest(&bin)?;
        }

        #[test]
        fn largest_matches_reference_sparse(bin in blocky()) {
            check_largest(&bin)?;
        }

        #[test]
        fn blocky_matches_flood_fill(bin in blocky()) {
            let mut comps = Components::new();
            label_components(&bin, &mut comps);
            let (reference, n) = flood_fill(&bin);
            prop_assert_eq!(comps.count(), n);
            prop_assert_eq!(comps.labels(), &reference[..]);
        }

        #[test]
        fn matches_flood_fill(bin in binary()) {
            let mut comps = Components::new();
            label_components(&bin, &mut comps);
            let (reference, n) = flood_fill(&bin);
            prop_assert_eq!(comps.count(), n);
            // Both number objects in raster order of their first pixel, so
            // the same partition means identical labels.
            prop_assert_eq!(comps.labels(), &reference[..]);
            let mut total = comps.size(0);
            for l in 1..=n as u32 {
                let expected = reference.iter().filter(|&&r| r == l).count();
                prop_assert_eq!(comps.size(l), expected);
                total += expected;
            }
            prop_assert_eq!(total, bin.width() * bin.height());
        }

        #[test]
        fn reuse_matches_fresh(a in binary(), b in binary()) {
            let mut comps = Components::new();
            label_components(&a, &mut comps);
            label_components(&b, &mut comps);
            let mut fresh = Components::new();
            label_components(&b, &mut fresh);
            prop_assert_eq!(comps.labels(), fresh.labels());
            prop_assert_eq!(comps.count(), fresh.count());
        }

        #[test]
        fn largest_keeps_one_biggest_object(bin in binary()) {
            let mut comps = Components::new();
            let mut out = BinaryImage::new();
            let size = largest_component(&bin, &mut comps, &mut out);
            let (reference, n) = flood_fill(&bin);
            let sizes: Vec<usize> = (1..=n as u32).map(|l| reference.iter().filter(|&&r| r == l).count()).collect();
            prop_assert_eq!(size, sizes.iter().copied().max());
            prop_assert_eq!(out.count(), size.unwrap_or(0));
            let mut kept = Components::new();
            label_components(&out, &mut kept);
            prop_assert_eq!(kept.count(), usize::from(n > 0));
            for (o, i) in out.data().iter().zip(bin.data()) {
                prop_assert!(*o <= *i, "kept a pixel that was background");
            }
        }
    }

    #[test]
    fn diagonal_touch_is_connected() -> std::result::Result<(), Box<dyn std::error::Error>> {
        #[rustfmt::skip]
        let bin = BinaryImage::from_vec(4, 3, vec![
            1, 0, 0, 1,
            0, 1, 1, 0,
            0, 0, 0, 0,
        ])?;
        let mut comps = Components::new();
        label_components(&bin, &mut comps);
        assert_eq!(comps.count(), 1);
        assert_eq!(comps.size(1), 4);
        assert_eq!(comps.size(0), 8);
        assert_eq!(comps.size(7), 0);
        assert_eq!(comps.label_at(3, 0), Some(1));
        assert_eq!(comps.label_at(4, 0), None);
        Ok(())
    }

    #[test]
    fn u_shape_merges_late() -> std::result::Result<(), Box<dyn std::error::Error>> {
        #[rustfmt::skip]
        let bin = BinaryImage::from_vec(5, 3, vec![
            1, 0, 1, 0, 1,
            1, 0, 1, 0, 1,
            1, 1, 1, 1, 1,
        ])?;
        let mut comps = Components::new();
        label_components(&bin, &mut comps);
        assert_eq!(comps.count(), 1);
        assert!(comps.labels().iter().zip(bin.data()).all(|(&l, &b)| (l == 1) == (b == 1)));
        Ok(())
    }

    #[test]
    fn empty_and_ties() -> std::result::Result<(), Box<dyn std::error::Error>> {
        let mut comps = Components::new();
        let mut out = BinaryImage::new();
        let empty = BinaryImage::from_vec(20, 3, vec![0; 60])?;
        assert_eq!(largest_component(&empty, &mut comps, &mut out), None);
        assert_eq!((out.width(), out.height(), out.count()), (20, 3, 0));
        assert_eq!(comps.count(), 0);
        assert_eq!(comps.largest(), None);
        let zero = BinaryImage::new();
        assert_eq!(largest_component(&zero, &mut comps, &mut out), None);
        // Two objects of equal size: the first in raster order wins.
        let tie = BinaryImage::from_vec(5, 1, vec![1, 1, 0, 1, 1])?;
        assert_eq!(largest_component(&tie, &mut comps, &mut out), Some(2));
        assert_eq!(out.data(), &[1, 1, 0, 0, 0]);
        Ok(())
    }

    #[test]
    fn long_runs_across_words() -> std::result::Result<(), Box<dyn std::error::Error>> {
        let w = 37;
        let mut data = vec![0u8; w * 2];
        data[3..30].fill(1);
        data[w + 29..w + 37].fill(1);
        let bin = BinaryImage::from_vec(w, 2, data)?;
        let mut comps = Components::new();
        label_components(&bin, &mut comps);
        assert_eq!(comps.count(), 1);
        assert_eq!(comps.size(1), 27 + 8);
        Ok(())
    }
}
