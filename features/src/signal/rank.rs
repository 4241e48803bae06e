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
//! budget. Adjacent rows of an image rank alike, so it first tries the
//! previous row's N-th value (lowered by [`GUESS_MARGIN`]) as a threshold:
//! when between N and 4N values pass it, an O(k) selection among those is
//! exact; otherwise it falls back to the radix select. A proptest checks
//! both paths against [`top_n_reference`].

/// Largest value the radix select distinguishes.
pub const MAX_VALUE: u32 = (1 << 20) - 1;
const BITS_LO: u32 = 10;
const BINS: usize = 1 << BITS_LO;
/// The previous row's N-th value times this is the next row's first threshold.
pub const GUESS_MARGIN: f64 = 0.85;
/// The guessed threshold is used when at most this many times N values pass it.
const GUESS_SLACK: usize = 4;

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

/// The rows whose selection needs no ranking: a row of at most `n` values
/// selects every value (its count is raised here), `n == 0` none. `true`
/// when the row is settled.
fn settled_without_ranking(row_len: usize, n: usize, counts: &mut [u32]) -> bool {
    if row_len <= n {
        for c in counts.iter_mut().take(row_len) {
            *c += 1;
        }
        return true;
    }
    n == 0
}

/// The next row's first threshold from this row's N-th value `nth`
/// ([`GUESS_MARGIN`] below it); none for a zero N-th value (a flat row),
/// which would let every value pass.
fn next_guess(nth: u32) -> Option<u32> {
    (nth > 0).then(|| (f64::from(nth) * GUESS_MARGIN) as u32)
}

/// Scratch of the radix select (reused across rows and frames).
#[derive(Debug, Clone)]
pub struct TopN {
    hi: Vec<u32>,
    lo: Vec<u32>,
    cand: Vec<(u32, u32)>,
    guess: Option<u32>,
}

impl Default for TopN {
    fn default() -> Self {
        Self { hi: vec![0; BINS], lo: vec![0; BINS], cand: Vec::new(), guess: None }
    }
}

impl TopN {
    /// Forgets the previous row's threshold (the result never depends on it).
    pub fn reset(&mut self) {
        self.guess = None;
    }

    /// Adds 1 to `counts[i]` for each of the `n` largest values of `row`.
    pub fn accumulate(&mut self, row: &[u32], n: usize, counts: &mut [u32]) {
        if settled_without_ranking(row.len(), n, counts) {
            return;
        }
        if let Some(t) = self.guess
            && self.select_above(row, n, t, counts)
        {
            return;
        }
        let t = self.radix(row, n, counts);
        self.guess = next_guess(t);
    }

    /// Exact selection among the values ≥ `t`, when between `n` and 4`n` pass.
    fn select_above(&mut self, row: &[u32], n: usize, t: u32, counts: &mut [u32]) -> bool {
        let cap = GUESS_SLACK * n;
        self.cand.clear();
        for (i, &v) in row.iter().enumerate() {
            let v = v.min(MAX_VALUE);
            if v >= t {
                if self.cand.len() == cap {
                    return false;
                }
                self.cand.push((v, i as u32));
            }
        }
        if self.cand.len() < n {
            return false;
        }
        // (value desc, column asc) is a total order: the first n are the reference's.
        let order = |a: &(u32, u32), b: &(u32, u32)| b.0.cmp(&a.0).then(a.1.cmp(&b.1));
        if self.cand.len() > n {
            self.cand.select_nth_unstable_by(n - 1, order);
        }
        let mut nth = u32::MAX;
        for &(v, i) in self.cand.iter().take(n) {
            nth = nth.min(v);
            if let Some(c) = counts.get_mut(i as usize) {
                *c += 1;
            }
        }
        self.guess = next_guess(nth);
        true
    }

    /// The exact radix select; returns the N-th value.
    fn radix(&mut self, row: &[u32], n: usize, counts: &mut [u32]) -> u32 {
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
        threshold
    }
}

/// Largest value [`TopNSmall`] distinguishes (larger values are clamped):
/// the 3×3 Sobel `|Gx| + |Gy|` of 8-bit pixels is at most 2040.
pub const SMALL_MAX: u16 = 2047;
const SMALL_LO_BITS: u32 = 5;
const SMALL_HI_BINS: usize = (SMALL_MAX as usize >> SMALL_LO_BITS) + 1;
const SMALL_LO_BINS: usize = 1 << SMALL_LO_BITS;
/// Columns per block of the candidate scan (a block whose maximum is below
/// the guess is skipped with one vectorised pass).
const SMALL_BLOCK: usize = 32;

/// [`TopN`] for `u16` values up to [`SMALL_MAX`] (the gradients of 8-bit
/// frames): the same selection (ties at the N-th value from the left), with a
/// 64 × 32-bin two-level histogram. The guessed threshold (the previous row's
/// N-th value × [`GUESS_MARGIN`]) gathers the candidates block by block; the
/// N-th value is then found among those few and they are marked in column
/// order, so the result is exact without a sort. A proptest checks it
/// against [`top_n_reference`].
#[derive(Debug, Clone)]
pub struct TopNSmall {
    hi: Vec<u32>,
    lo: Vec<u32>,
    cand: Vec<(u16, u32)>,
    guess: Option<u16>,
}

impl Default for TopNSmall {
    fn default() -> Self {
        Self { hi: vec![0; SMALL_HI_BINS], lo: vec![0; SMALL_LO_BINS], cand: Vec::with_capacity(256), guess: None }
    }
}

/// The `n`-th largest of the values (at least `n` of them) and how many are strictly larger.
fn nth_largest_small<I: Iterator<Item = u16>>(
    values: impl Fn() -> I,
    n: usize,
    hi: &mut [u32],
    lo: &mut [u32],
) -> (u16, usize) {
    hi.iter_mut().for_each(|h| *h = 0);
    for v in values() {
        if let Some(h) = hi.get_mut(usize::from(v >> SMALL_LO_BITS)) {
            *h += 1;
        }
    }
    let (mut above, mut bin_hi) = (0usize, 0usize);
    for (b, &c) in hi.iter().enumerate().rev() {
        if above + c as usize >= n {
            bin_hi = b;
            break;
        }
        above += c as usize;
    }
    lo.iter_mut().for_each(|h| *h = 0);
    for v in values() {
        if usize::from(v >> SMALL_LO_BITS) == bin_hi
            && let Some(h) = lo.get_mut(usize::from(v) & (SMALL_LO_BINS - 1))
        {
            *h += 1;
        }
    }
    let mut bin_lo = 0usize;
    for (b, &c) in lo.iter().enumerate().rev() {
        if above + c as usize >= n {
            bin_lo = b;
            break;
        }
        above += c as usize;
    }
    (((bin_hi << SMALL_LO_BITS) | bin_lo) as u16, above)
}

impl TopNSmall {
    /// Forgets the previous row's threshold (the result never depends on it).
    pub fn reset(&mut self) {
        self.guess = None;
    }

    /// Adds 1 to `counts[i]` for each of the `n` largest values of `row`.
    pub fn accumulate(&mut self, row: &[u16], n: usize, counts: &mut [u32]) {
        if settled_without_ranking(row.len(), n, counts) {
            return;
        }
        if let Some(t) = self.guess
            && let Some(len) = self.gather_above(row, n, t)
        {
            let cand = self.cand.get(..len).unwrap_or(&[]);
            let (nth, above) = nth_largest_small(|| cand.iter().map(|c| c.0), n, &mut self.hi, &mut self.lo);
            let mut equal_left = n.saturating_sub(above);
            for &(v, i) in cand {
                if v > nth || (v == nth && equal_left > 0) {
                    equal_left -= usize::from(v == nth);
                    if let Some(c) = counts.get_mut(i as usize) {
                        *c += 1;
                    }
                }
            }
            self.guess = next_guess(u32::from(nth)).map(|g| g as u16);
            return;
        }
        let (nth, above) = nth_largest_small(|| row.iter().map(|&v| v.min(SMALL_MAX)), n, &mut self.hi, &mut self.lo);
        let mut equal_left = n.saturating_sub(above);
        for (c, &v) in counts.iter_mut().zip(row) {
            let v = v.min(SMALL_MAX);
            if v > nth || (v == nth && equal_left > 0) {
                equal_left -= usize::from(v == nth);
                *c += 1;
            }
        }
        self.guess = next_guess(u32::from(nth)).map(|g| g as u16);
    }

    /// Gathers the values ≥ `t` in column order: a block of [`SMALL_BLOCK`]
    /// columns whose maximum is below `t` is skipped (one vectorised pass),
    /// another gives a bit mask of its passing columns and one step per set
    /// bit (a few candidates per block, not a write per column); their
    /// number when between `n` and 4`n` pass (more: `None` at once).
    fn gather_above(&mut self, row: &[u16], n: usize, t: u16) -> Option<usize> {
        let cap = GUESS_SLACK * n;
        if self.cand.len() < cap {
            self.cand.resize(cap, (0, 0));
        }
        // `t` ≤ SMALL_MAX, so `v ≥ t` ⇔ `min(v, SMALL_MAX) ≥ t`.
        let t = t.min(SMALL_MAX);
        let cand = self.cand.get_mut(..cap)?;
        let mut len = 0usize;
        for (k, block) in row.chunks(SMALL_BLOCK).enumerate() {
            if block.iter().fold(0u16, |m, &v| m.max(v)) < t {
                continue;
            }
            let mut mask = 0u32;
            for (j, &v) in block.iter().enumerate() {
                mask |= u32::from(v >= t) << j;
            }
            while mask != 0 {
                let j = mask.trailing_zeros() as usize;
                mask &= mask - 1;
                // More than 4n pass: the radix select is cheaper.
                let c = cand.get_mut(len)?;
                let v = block.get(j).copied().unwrap_or(0).min(SMALL_MAX);
                *c = (v, (k * SMALL_BLOCK + j) as u32);
                len += 1;
            }
        }
        (len >= n).then_some(len)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        #[test]
        fn both_paths_equal_the_sort(
            rows in proptest::collection::vec(
                proptest::collection::vec(prop_oneof![0u32..8, 0u32..3000, 0u32..2_000_000], 300),
                1..6,
            ),
            n in 0usize..80,
        ) {
            // Several rows in turn: later rows take the guessed-threshold path.
            let mut t = TopN::default();
            for row in &rows {
                let (mut fast, mut slow) = (vec![0u32; row.len()], vec![0u32; row.len()]);
                t.accumulate(row, n, &mut fast);
                top_n_reference(row, n, &mut slow);
                prop_assert_eq!(fast, slow);
            }
        }

        #[test]
        fn similar_rows_take_the_fast_path_exactly(
            base in proptest::collection::vec(0u32..5000, 200..400),
            jitter in proptest::collection::vec(0u32..200, 400),
            n in 1usize..60,
        ) {
            let mut t = TopN::default();
            for k in 0..4u32 {
                let row: Vec<u32> = base.iter().zip(&jitter).map(|(b, j)| b + (j * (k + 1)) % 200).collect();
                let (mut fast, mut slow) = (vec![0u32; row.len()], vec![0u32; row.len()]);
                t.accumulate(&row, n, &mut fast);
                top_n_reference(&row, n, &mut slow);
                prop_assert_eq!(fast, slow);
            }
        }
        #[test]
        fn small_top_n_equals_the_sort(
            base in proptest::collection::vec(prop_oneof![0u16..8, 0u16..2048], 100..400),
            jitter in proptest::collection::vec(0u16..300, 400),
            n in 0usize..80,
        ) {
            let mut t = TopNSmall::default();
            for k in 0..5u16 {
                let row: Vec<u16> = base.iter().zip(&jitter).map(|(b, j)| (b + (j * (k + 1)) % 300).min(SMALL_MAX)).collect();
                let wide: Vec<u32> = row.iter().map(|&v| u32::from(v)).collect();
                let (mut fast, mut slow) = (vec![0u32; row.len()], vec![0u32; row.len()]);
                t.accumulate(&row, n, &mut fast);
                top_n_reference(&wide, n, &mut slow);
                prop_assert_eq!(fast, slow);
            }
        }
    }
}
