//! Arc-light and spatter removal over adjacent frames of one light
//! (papers/multipass-fusion-zeng.txt §4): Eq. 1, the pixel-wise minimum of the
//! last k frames (L3, k = 3), and Eq. 2, the maximum of the two pairwise
//! minima of the last three frames (L1, L2), which keeps the grey level where
//! bright and dark texture moved between frames.
//!
//! Contract: frames oldest first, all of one size; Eq. 2 equals
//! `max(min(a, b), min(b, c)) = min(b, max(a, c))`. The kernels run over
//! whole slices so the compiler vectorises them (16 pixels per instruction
//! with AVX2); a proptest checks them against the per-pixel reference.

/// Eq. 2 on three frames `a` (t−2), `b` (t−1), `c` (t): `out = max(min(a,b), min(b,c))`;
/// returns how many output pixels are at or above `level` (saturation).
/// Slices of unequal length are processed up to the shortest.
pub fn max_of_pairwise_minima(a: &[u16], b: &[u16], c: &[u16], out: &mut [u16], level: u16) -> usize {
    let mut count = 0usize;
    for (((o, &x), &y), &z) in out.iter_mut().zip(a).zip(b).zip(c) {
        let m = y.min(x.max(z));
        *o = m;
        count += usize::from(m >= level);
    }
    count
}

/// Eq. 1 with k = 3: `out = min(a, b, c)`; returns the maximum of `out` and
/// how many pixels are at or above `level`.
pub fn minimum_of_three(a: &[u16], b: &[u16], c: &[u16], out: &mut [u16], level: u16) -> (u16, usize) {
    let (mut peak, mut count) = (0u16, 0usize);
    for (((o, &x), &y), &z) in out.iter_mut().zip(a).zip(b).zip(c) {
        let m = x.min(y).min(z);
        *o = m;
        peak = peak.max(m);
        count += usize::from(m >= level);
    }
    (peak, count)
}

/// The plain reference of Eq. 1–2, written as in the paper.
pub fn reference(frames: &[&[u16]], pairwise: bool, out: &mut Vec<u16>) {
    out.clear();
    let n = frames.iter().map(|f| f.len()).min().unwrap_or(0);
    for i in 0..n {
        let px: Vec<u16> = frames.iter().filter_map(|f| f.get(i).copied()).collect();
        let v = if pairwise {
            px.windows(2).map(|w| w.iter().copied().min().unwrap_or(0)).max().unwrap_or(0)
        } else {
            px.iter().copied().min().unwrap_or(0)
        };
        out.push(v);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        #[test]
        fn kernels_equal_the_papers_equations(
            a in proptest::collection::vec(any::<u16>(), 0..200),
            b in proptest::collection::vec(any::<u16>(), 200),
            c in proptest::collection::vec(any::<u16>(), 200),
        ) {
            let n = a.len();
            let (b, c) = (&b[..n], &c[..n]);
            let mut fast = vec![0u16; n];
            let mut slow = Vec::new();
            let level = 40_000;
            let sat = max_of_pairwise_minima(&a, b, c, &mut fast, level);
            reference(&[&a, b, c], true, &mut slow);
            prop_assert_eq!(&fast, &slow);
            prop_assert_eq!(sat, slow.iter().filter(|&&v| v >= level).count());
            let (peak, sat) = minimum_of_three(&a, b, c, &mut fast, level);
            reference(&[&a, b, c], false, &mut slow);
            prop_assert_eq!(&fast, &slow);
            prop_assert_eq!(peak, slow.iter().copied().max().unwrap_or(0));
            prop_assert_eq!(sat, slow.iter().filter(|&&v| v >= level).count());
        }
    }
}
