//! The N largest values of a row, counted per column: step 1 of the
//! directional-light branch (papers/multipass-fusion-zeng.txt §5: the 50
//! largest gradient points of each row, then the number of such points in
//! each column).
//!
//! Contract: the selection is the N largest values, ties at the N-th value
//! taken from the left; a row of at most N values selects every value.
//! [`TopN::accumulate`] is an exact two-level radix select over 20-bit values
//! (larger values are clamped to 2²⁰ − 1): no sort, a cleared 2 × 1024-bin
//! histogram per row. It is written here because sorting or `select_nth`
//! per row costs ~15 µs at 1600 columns, which alone would exceed the frame
//! budget; a proptest checks it against [`top_n_reference`].

/// Largest value the radix select distinguishes.
pub const MAX_VALUE: u32 = (1 << 20) - 1;
const BITS_LO: u32 = 10;
const BINS: usize = 1 << BITS_LO;

/// The plain reference: sorts the columns by (value desc, column asc) and
/// adds 1 to the count of the first `n`.
pub fn top_n_reference(row: &[u32], n: usize, counts: &mut [u32]) {
    let mut idx: Vec<usize> = (0..row.len()).collect();
    idx.sort_by(|&a, &b| row[b].min(MAX_VALUE).cmp(&row[a].min(MAX_VALUE)).then(a.cmp(&b)));
    for &i in idx.iter().take(n) {
        if let Some(c) = counts.get_mut(i) {
            *c += 1;
        }
    }
}

/// Scratch of the radix select (reused across rows and frames).
#[derive(Debug, Clone)]
pub struct TopN {
    hi: Vec<u32>,
    lo: Vec<u32>,
}

impl Default for TopN {
    fn default() -> Self {
        Self { hi: vec![0; BINS], lo: vec![0; BINS] }
    }
}

impl TopN {
    /// Adds 1 to `counts[i]` for each of the `n` largest values of `row`.
    pub fn accumulate(&mut self, row: &[u32], n: usize, counts: &mut [u32]) {
        if row.len() <= n {
            for (c, _) in counts.iter_mut().zip(row) {
                *c += 1;
            }
            return;
        }
        if n == 0 {
            return;
        }
        self.hi.iter_mut().for_each(|h| *h = 0);
        for &v in row {
            let v = v.min(MAX_VALUE);
            if let Some(h) = self.hi.get_mut((v >> BITS_LO) as usize) {
                *h += 1;
            }
        }
        let (mut above, mut bin_hi) = (0usize, 0usize);
        for b in (0..BINS).rev() {
            let c = self.hi[b] as usize;
            if above + c >= n {
                bin_hi = b;
                break;
            }
            above += c;
        }
        self.lo.iter_mut().for_each(|h| *h = 0);
        for &v in row {
            let v = v.min(MAX_VALUE);
            if (v >> BITS_LO) as usize == bin_hi
                && let Some(h) = self.lo.get_mut((v & (BINS as u32 - 1)) as usize)
            {
                *h += 1;
            }
        }
        let mut bin_lo = 0usize;
        for b in (0..BINS).rev() {
            let c = self.lo[b] as usize;
            if above + c >= n {
                bin_lo = b;
                break;
            }
            above += c;
        }
        let threshold = ((bin_hi as u32) << BITS_LO) | bin_lo as u32;
        // `above` now counts the values strictly greater than the threshold.
        let mut equal_left = n - above;
        for (c, &v) in counts.iter_mut().zip(row) {
            let v = v.min(MAX_VALUE);
            if v > threshold {
                *c += 1;
            } else if v == threshold && equal_left > 0 {
                *c += 1;
                equal_left -= 1;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        #[test]
        fn radix_select_equals_the_sort(
            row in proptest::collection::vec(prop_oneof![0u32..8, 0u32..3000, 0u32..2_000_000], 0..400),
            n in 0usize..80,
        ) {
            let (mut fast, mut slow) = (vec![0u32; row.len()], vec![0u32; row.len()]);
            let mut t = TopN::default();
            t.accumulate(&row, n, &mut fast);
            top_n_reference(&row, n, &mut slow);
            prop_assert_eq!(fast, slow);
        }
    }
}
