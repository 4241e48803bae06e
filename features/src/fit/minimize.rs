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
    let inside: Vec<f64> = cands.iter().copied().filter(|&t| t > lo && t < hi).collect();
    minimize_scan_golden_inside(&inside, lo, hi, max_scan, golden_iters, f)
}

/// [`minimize_scan_golden`] once the candidates inside `(lo, hi)` are
/// `inside` (in the caller's order): for callers that have them as a slice
/// already and must not allocate.
pub fn minimize_scan_golden_inside(
    inside: &[f64],
    lo: f64,
    hi: f64,
    max_scan: usize,
    golden_iters: usize,
    f: &dyn Fn(f64) -> Option<f64>,
) -> Option<(f64, f64)> {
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
}
