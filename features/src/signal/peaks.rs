//! Peaks of sampled curves: local maxima, the greedy non-maximum suppression
//! and the half-height confidence interval of papers/multipass-fusion-zeng.txt
//! §5 and §7 (step 2: the interval where the curve stays at or above 50 % of
//! the peak; step 5: NMS at 50 px).
//!
//! Contract: positions are sample indices (or sub-sample positions for NMS);
//! a plateau counts once, at its left end; the end samples are never peaks.

/// Indices `i` (not the ends) with `x[i−1] < x[i] ≥ x[i+1]`.
pub fn local_maxima(x: &[f64], out: &mut Vec<usize>) {
    out.clear();
    for i in 1..x.len().saturating_sub(1) {
        let (a, b, c) = (x[i - 1], x[i], x[i + 1]);
        if b > a && b >= c {
            out.push(i);
        }
    }
}

/// Greedy non-maximum suppression: keeps the highest-scoring items, dropping
/// any within `min_dist` of one already kept; `items` are `(position, score)`
/// and come back kept only, sorted by position.
pub fn non_maximum_suppression(items: &mut Vec<(f64, f64)>, min_dist: f64) {
    // In place and with unstable sorts, whose total orders make them
    // deterministic: no allocation on the per-frame path.
    items.sort_unstable_by(|a, b| b.1.total_cmp(&a.1).then(a.0.total_cmp(&b.0)));
    // The kept items are compacted into `items[..kept]`, strongest first.
    let mut kept = 0;
    for i in 0..items.len() {
        let Some(&it) = items.get(i) else { break };
        if items.get(..kept).unwrap_or(&[]).iter().all(|k| (k.0 - it.0).abs() >= min_dist) {
            items.swap(kept, i);
            kept += 1;
        }
    }
    items.truncate(kept);
    items.sort_unstable_by(|a, b| a.0.total_cmp(&b.0).then(b.1.total_cmp(&a.1)));
}

/// The interval `[i − l, i + r]` around the peak `i` where `x` stays at or
/// above `fraction · x[i]`; `None` when `i` is outside `x`.
pub fn interval_above(x: &[f64], i: usize, fraction: f64) -> Option<(usize, usize)> {
    let level = fraction * *x.get(i)?;
    let mut lo = i;
    while lo > 0 && x.get(lo - 1).is_some_and(|&v| v >= level) {
        lo -= 1;
    }
    let mut hi = i;
    while x.get(hi + 1).is_some_and(|&v| v >= level) {
        hi += 1;
    }
    Some((lo, hi))
}

/// Vertex of the parabola through `(i−1, i, i+1)`, for sub-sample peaks;
/// `i` itself when the neighbours are missing or flat.
pub fn parabolic_vertex(x: &[f64], i: usize) -> f64 {
    let (Some(&a), Some(&b), Some(&c)) = (i.checked_sub(1).and_then(|j| x.get(j)), x.get(i), x.get(i + 1)) else {
        return i as f64;
    };
    let den = a - 2.0 * b + c;
    if den < 0.0 { i as f64 + (0.5 * (a - c) / den).clamp(-0.5, 0.5) } else { i as f64 }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn maxima_nms_and_intervals_by_hand() {
        let x = [0.0, 1.0, 3.0, 2.0, 2.0, 5.0, 5.0, 1.0, 0.5, 4.0, 0.0];
        let mut m = Vec::new();
        local_maxima(&x, &mut m);
        assert_eq!(m, vec![2, 5, 9]);
        assert_eq!(interval_above(&x, 5, 0.5), Some((5, 6)));
        assert_eq!(interval_above(&x, 5, 0.3), Some((2, 6)));
        assert_eq!(interval_above(&x, 11, 0.5), None);
        let mut items = vec![(2.0, 3.0), (5.0, 5.0), (9.0, 4.0), (10.0, 4.5)];
        non_maximum_suppression(&mut items, 3.5);
        assert_eq!(items, vec![(5.0, 5.0), (10.0, 4.5)]);
        let p = [0.0, 8.0, 9.0, 4.0];
        // Parabola through (1, 8), (2, 9), (3, 4): 9 − 2t − 3t², vertex at t = −1/3.
        assert!((parabolic_vertex(&p, 2) - (2.0 - 1.0 / 3.0)).abs() < 1e-12);
    }
}
