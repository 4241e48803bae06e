//! The paper's region choice (§2.2, Fig. 10 steps 5–6): of the connected
//! regions, the largest [`super::MAX_REGIONS`] above the area threshold,
//! their perimeters (4-neighbourhood boundary pixels) and row spans, and the
//! one with the minimum area-to-perimeter ratio; the robust chain also asks
//! for a least row span. Written here rather than taken from imageproc:
//! the perimeters of the candidates only, run by run, without allocation.

use super::Region;
use crate::image::Components;

/// The first index of `label` in `row`: eight labels compared at a time
/// (vectorises), then the one found.
pub(super) fn first_of(row: &[u32], label: u32) -> Option<usize> {
    let c = row.chunks(8).position(|c| c.iter().fold(false, |a, &l| a | (l == label)))?;
    let chunk = row.get(c * 8..)?;
    chunk.iter().position(|&l| l == label).map(|k| c * 8 + k)
}

/// The last index of `label` in `row`, as [`first_of`] from the end.
pub(super) fn last_of(row: &[u32], label: u32) -> Option<usize> {
    let c = row.rchunks(8).position(|c| c.iter().fold(false, |a, &l| a | (l == label)))?;
    let end = row.len().checked_sub(c * 8)?;
    row.get(..end)?.iter().rposition(|&l| l == label)
}

/// Per-label scratch of [`pick_region`].
#[derive(Debug, Clone, Default)]
pub(super) struct StatScratch {
    slot: Vec<bool>,
    perim: Vec<usize>,
    rows: Vec<(usize, usize)>,
    /// A row of background labels (outside the image).
    zeros: Vec<u32>,
}

/// The largest `max_regions` regions of at least `min_area` px (sizes come
/// with the labelling) into `cands`, largest first, with their shape
/// figures; of those spanning `min_rows` rows (when given), the one with the
/// minimum APR.
pub(super) fn pick_region(
    comps: &Components,
    dims: (usize, usize),
    min_area: usize,
    max_regions: usize,
    min_rows: Option<usize>,
    s: &mut StatScratch,
    cands: &mut Vec<Region>,
) -> Option<Region> {
    cands.clear();
    for l in 1..=comps.count() {
        let label = u32::try_from(l).unwrap_or(u32::MAX);
        let area = comps.size(label);
        if area >= min_area {
            cands.push(Region { label, area, perimeter: 0, rows: (0, 0) });
        }
    }
    cands.sort_by(|a, b| b.area.cmp(&a.area).then(a.label.cmp(&b.label)));
    cands.truncate(max_regions);
    s.slot.clear();
    s.slot.resize(comps.count() + 1, false);
    for r in cands.iter() {
        if let Some(f) = s.slot.get_mut(r.label as usize) {
            *f = true;
        }
    }
    region_stats(comps, dims, s);
    for r in cands.iter_mut() {
        r.perimeter = s.perim.get(r.label as usize).copied().unwrap_or(0);
        r.rows = s.rows.get(r.label as usize).copied().unwrap_or((0, 0));
    }
    cands
        .iter()
        .filter(|r| min_rows.is_none_or(|m| r.rows.1 + 1 - r.rows.0 >= m))
        .min_by(|a, b| a.apr().total_cmp(&b.apr()))
        .copied()
}

/// Boundary length and row span of the labels flagged in `s.slot` (the
/// candidates); other labels are skipped at the cost of one compare.
pub(super) fn region_stats(comps: &Components, (w, h): (usize, usize), s: &mut StatScratch) {
    let n = comps.count() + 1;
    s.perim.clear();
    s.perim.resize(n, 0);
    s.rows.clear();
    s.rows.resize(n, (usize::MAX, 0));
    if s.zeros.len() != w {
        s.zeros.clear();
        s.zeros.resize(w, 0);
    }
    let labels = comps.labels();
    for v in 0..h {
        let Some(row) = labels.get(v * w..(v + 1) * w) else { continue };
        // Outside the image counts as another label (0 never matches a
        // candidate): the first and last rows and columns are edges.
        let up = if v > 0 { labels.get((v - 1) * w..v * w) } else { None }.unwrap_or(&s.zeros);
        let down = labels.get((v + 1) * w..(v + 2) * w).unwrap_or(&s.zeros);
        // Run by run: a run's two end pixels are edges (their left or right
        // neighbour differs), an interior pixel is one when the pixel above
        // or below differs. Background is skipped eight labels at a time.
        let mut u = 0;
        while u < w {
            if row.get(u..u + 8).is_some_and(|c| c.iter().fold(0, |x, &y| x | y) == 0) {
                u += 8;
                continue;
            }
            let Some(&l) = row.get(u) else { break };
            let len = row.get(u..).map_or(0, |r| r.iter().position(|&x| x != l).unwrap_or(r.len())).max(1);
            let end = u + len;
            if l != 0 && s.slot.get(l as usize).copied().unwrap_or(false) {
                let li = l as usize;
                let mut edges = len.min(2);
                if len > 2 {
                    let (a, b) = (up.get(u + 1..end - 1).unwrap_or(&[]), down.get(u + 1..end - 1).unwrap_or(&[]));
                    edges += a.iter().zip(b).filter(|&(&x, &y)| x != l || y != l).count();
                }
                if let Some(p) = s.perim.get_mut(li) {
                    *p += edges;
                }
                if let Some(r) = s.rows.get_mut(li) {
                    r.0 = r.0.min(v);
                    r.1 = r.1.max(v);
                }
            }
            u = end;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::image::{BinaryImage, label_components};

    /// The per-pixel loop [`region_stats`] replaces.
    fn region_stats_reference(
        comps: &Components,
        (w, h): (usize, usize),
        slot: &[bool],
    ) -> (Vec<usize>, Vec<(usize, usize)>) {
        let n = comps.count() + 1;
        let (mut perim, mut rows) = (vec![0usize; n], vec![(usize::MAX, 0usize); n]);
        let labels = comps.labels();
        let at = |u: isize, v: isize| {
            if u < 0 || v < 0 || u as usize >= w || v as usize >= h { 0 } else { labels[v as usize * w + u as usize] }
        };
        for v in 0..h as isize {
            for u in 0..w as isize {
                let l = at(u, v);
                if l == 0 || !slot[l as usize] {
                    continue;
                }
                if at(u - 1, v) != l || at(u + 1, v) != l || at(u, v - 1) != l || at(u, v + 1) != l {
                    perim[l as usize] += 1;
                }
                let r = &mut rows[l as usize];
                r.0 = r.0.min(v as usize);
                r.1 = r.1.max(v as usize);
            }
        }
        (perim, rows)
    }

    proptest::proptest! {
        #[test]
        fn region_stats_match_reference(
            (w, h, px) in proptest::strategy::Strategy::prop_flat_map((1usize..40, 1usize..30), |(w, h)| {
                (proptest::prelude::Just(w), proptest::prelude::Just(h), proptest::collection::vec(proptest::bool::weighted(0.5), w * h))
            }),
            skip in 0u32..4,
        ) {
            let bin = BinaryImage::from_vec(w, h, px.iter().map(|&b| u8::from(b)).collect())
                .map_err(|e| proptest::test_runner::TestCaseError::fail(e.to_string()))?;
            let mut comps = Components::new();
            label_components(&bin, &mut comps);
            // Every label but every `skip`-th is a candidate.
            let slot = (0..=comps.count()).map(|l| l > 0 && (skip == 0 || !(l as u32).is_multiple_of(skip + 1))).collect();
            let mut s = StatScratch { slot, ..StatScratch::default() };
            region_stats(&comps, (w, h), &mut s);
            let (perim, rows) = region_stats_reference(&comps, (w, h), &s.slot);
            proptest::prop_assert_eq!(s.perim, perim);
            proptest::prop_assert_eq!(s.rows, rows);
        }
    }

    proptest::proptest! {
        #[test]
        fn first_and_last_of_match_position(
            row in proptest::collection::vec(0u32..4, 0..70),
            label in 0u32..4,
        ) {
            proptest::prop_assert_eq!(first_of(&row, label), row.iter().position(|&l| l == label));
            proptest::prop_assert_eq!(last_of(&row, label), row.iter().rposition(|&l| l == label));
        }
    }
}
