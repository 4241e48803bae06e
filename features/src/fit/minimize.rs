//! One-dimensional minimisation of a cost over an interval: a scan over given
//! candidates (every `stride`-th first, then all next to the best), then
//! golden-section search between the best candidate's neighbours (Kiefer 1953).
//! Written here because the cost is a closure over borrowed fit state and the
//! profile segmentation needs the candidate scan before the bracket; no
//! well-kept crate offers that combination without allocating a problem type.
//!
//! Contract: returns the best `(t, f(t))` found in `(lo, hi)`, never worse than
//! the best candidate; a `None` from `f` counts as +∞; `None` when no
//! candidate lies in `(lo, hi)` and the interval is empty, or `f` fails at all
//! candidates.

/// Minimises `f` over `(lo, hi)`: at the candidates `cands` inside it (at most
/// `max_scan` of them evenly spread first, then every candidate next to the
/// best), then by `golden_iters` golden-section steps between the neighbours of
/// the best candidate. Without a candidate inside, the search starts from the
/// whole interval.
pub fn minimize_scan_golden(
    cands: &[f64],
    lo: f64,
    hi: f64,
    max_scan: usize,
    golden_iters: usize,
    f: &dyn Fn(f64) -> Option<f64>,
) -> Option<(f64, f64)> {
    // Sorted candidates (the profile segmentation's, every profile): those
    // inside are a sub-slice and nothing is allocated; others are filtered.
    let filtered: Vec<f64>;
    let inside = if cands.windows(2).all(|w| w.first() <= w.get(1)) {
        let a = cands.partition_point(|&t| !(t > lo));
        let b = cands.partition_point(|&t| t < hi).max(a);
        cands.get(a..b).unwrap_or(&[])
    } else {
        filtered = cands.iter().copied().filter(|&t| t > lo && t < hi).collect();
        &filtered
    };
    // Every `stride`-th candidate first, then all of them next to the best.
    let stride = inside.len().div_ceil(max_scan.max(1)).max(1);
    let mut best: Option<(usize, f64, f64)> = None;
    let try_at = |k: usize, best: &mut Option<(usize, f64, f64)>| {
        if let Some(&t) = inside.get(k)
            && let Some(v) = f(t)
            && best.is_none_or(|b| v < b.2)
        {
            *best = Some((k, t, v));
        }
    };
    for k in (0..inside.len()).step_by(stride) {
        try_at(k, &mut best);
    }
    if stride > 1
        && let Some((kb, _, _)) = best
    {
        for k in kb.saturating_sub(stride - 1)..(kb + stride).min(inside.len()) {
            try_at(k, &mut best);
        }
    }
    let (mut a, mut b, t_best, v_best) = match best {
        Some((k, t, v)) => (
            if k == 0 { lo } else { inside.get(k - 1).copied().unwrap_or(lo) },
            inside.get(k + 1).copied().unwrap_or(hi),
            t,
            v,
        ),
        None if hi > lo && inside.is_empty() => (lo, hi, 0.5 * (lo + hi), f(0.5 * (lo + hi))?),
        None => return None,
    };
    let g = |t: f64| f(t).unwrap_or(f64::INFINITY);
    let phi = 0.5 * (5f64.sqrt() - 1.0);
    let (mut c, mut d) = (b - phi * (b - a), a + phi * (b - a));
    let (mut fc, mut fd) = (g(c), g(d));
    for _ in 0..golden_iters {
        if fc < fd {
            b = d;
            d = c;
            fd = fc;
            c = b - phi * (b - a);
            fc = g(c);
        } else {
            a = c;
            c = d;
            fc = fd;
            d = a + phi * (b - a);
            fd = g(d);
        }
    }
    let (t, v) = if fc < fd { (c, fc) } else { (d, fd) };
    Some(if v < v_best { (t, v) } else { (t_best, v_best) })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn finds_the_vertex_of_a_parabola_between_candidates() -> Result<(), String> {
        // (t − 0.37)² on candidates 0, 0.1, …, 1: the golden section lands between them.
        let cands: Vec<f64> = (0..=10).map(|k| k as f64 / 10.0).collect();
        let f = |t: f64| Some((t - 0.37).powi(2));
        let (t, v) = minimize_scan_golden(&cands, -0.05, 1.05, 60, 40, &f).ok_or("no minimum")?;
        assert!((t - 0.37).abs() < 1e-6 && v < 1e-12, "t {t} v {v}");
        Ok(())
    }

    #[test]
    fn strided_scan_keeps_the_best_candidate_and_empty_intervals_fail() -> Result<(), String> {
        // 1000 candidates, 10 scanned first: the neighbourhood pass still finds k = 503.
        let cands: Vec<f64> = (0..1000).map(f64::from).collect();
        let f = |t: f64| Some((t - 503.0).abs());
        let (t, v) = minimize_scan_golden(&cands, -1.0, 1000.0, 10, 0, &f).ok_or("no minimum")?;
        assert_eq!((t, v), (503.0, 0.0));
        assert!(minimize_scan_golden(&cands, 5.0, 5.0, 10, 20, &f).is_none());
        Ok(())
    }

    proptest::proptest! {
        /// The sorted path (a sub-slice) gives what filtering gives, bit for
        /// bit: the same candidates behind one more, outside `(lo, hi)` and
        /// out of order, take the filtering path.
        #[test]
        fn sorted_candidates_give_what_filtering_gives(
            mut cands in proptest::collection::vec(-2.0f64..2.0, 0..150),
            lo in -2.5f64..1.0,
            len in 0.0f64..4.0,
            centre in -2.0f64..2.0,
            max_scan in 1usize..80,
            iters in 0usize..25,
            fail_above in -1.0f64..3.0,
        ) {
            cands.sort_by(f64::total_cmp);
            let hi = lo + len;
            // A bumpy cost that fails (None) on part of the interval.
            let f = |t: f64| (t < fail_above).then(|| (t - centre).powi(2) + 0.1 * (7.0 * t).sin());
            let unsorted: Vec<f64> = std::iter::once(hi + 1.0).chain(cands.iter().copied()).collect();
            let got = minimize_scan_golden(&cands, lo, hi, max_scan, iters, &f);
            let want = minimize_scan_golden(&unsorted, lo, hi, max_scan, iters, &f);
            let bits = |r: Option<(f64, f64)>| r.map(|(t, v)| (t.to_bits(), v.to_bits()));
            proptest::prop_assert_eq!(bits(got), bits(want));
        }
    }
}
