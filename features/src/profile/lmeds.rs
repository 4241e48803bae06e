//! The least-median-of-squares line of the robust seeds and bump tests, as
//! [`crate::fit::fit_line_lmeds`] computes it (the reference: same pairs, same
//! residuals, same median, same refit, so the same line bit for bit), with two
//! changes for speed: the residual buffer is the caller's (no allocation per
//! call), and a pair's median is only computed when it can beat the best one
//! so far. Whether it can is decided by counting the squared residuals below
//! the best median: with `L` residuals and `h = L/2`, at least `h + 1` below
//! means the median is below (for even `L` the mean of two values below is
//! below), at most `h − 1` means it is not, and exactly `h` (even `L` only)
//! is settled by computing it. Counting is one vectorisable pass (the
//! function is also compiled for AVX2 by the `multiversion` crate and picked
//! at run time; no fused multiply-add, so both builds give the same values);
//! the selection it replaces is several. And the tried
//! pairs (every `stride`-th in the reference's order) are visited directly,
//! not counted through.
//!
//! Contract: as [`crate::fit::fit_line_lmeds`] on finite points; a pair whose
//! residuals contain a NaN has its median computed as there.

use crate::fit::LmedsLine;
use crate::fit::lmeds::refit_inliers;

/// Residuals counted between two checks of the early stop.
const LMEDS_BLOCK: usize = 16;
use crate::stats::median;

/// [`crate::fit::fit_line_lmeds`] with a caller-kept residual buffer and the
/// counting test (module doc).
#[multiversion::multiversion(targets("x86_64+avx2"))]
pub(super) fn lmeds_line(
    pts: &[[f64; 2]],
    max_pairs: usize,
    eval_points: usize,
    inlier_k: f64,
    res: &mut Vec<f64>,
    eval: &mut Vec<[f64; 2]>,
) -> Option<LmedsLine> {
    let n = pts.len();
    let stride = (n * n / 2).div_ceil(max_pairs.max(1)).max(1);
    let eval_step = n.div_ceil(eval_points.max(1)).max(1);
    // The evaluated points, contiguous.
    eval.clear();
    eval.extend(pts.iter().step_by(eval_step).copied());
    let len = eval.len();
    let h = len / 2;
    // Fewest residuals below the best median for the median to be below it
    // (odd `len`), or for it possibly to be (even `len`, settled by computing it).
    let need = if len % 2 == 1 { h + 1 } else { h };
    let mut best: Option<(f64, f64, f64)> = None;
    // Pairs are numbered 1, 2, … in the order (i, j > i); every `stride`-th is
    // tried. Row `i` holds the numbers `before + 1 ..= before + n − 1 − i`,
    // pair `(i, j)` being `before + j − i`: its tried pairs are visited
    // directly instead of counting (and dividing) through all n²/2 of them.
    let mut before = 0usize;
    for (i, a) in pts.iter().enumerate() {
        let start = before;
        let last = start + (n - 1 - i);
        before = last;
        let mut number = (start / stride + 1) * stride;
        while number <= last {
            let j = i + (number - start);
            number += stride;
            let Some(b) = pts.get(j) else { break };
            let dx = b[0] - a[0];
            if !(dx.abs() > 1e-12) {
                continue;
            }
            let slope = (b[1] - a[1]) / dx;
            let intercept = a[1] - slope * a[0];
            let r = |q: &[f64; 2]| (q[1] - (slope * q[0] + intercept)).powi(2);
            if let Some((bm, _, _)) = best {
                // Count in blocks, stopping once too many lie at or above the best.
                let (mut below, mut seen, mut nan) = (0usize, 0usize, false);
                for chunk in eval.chunks(LMEDS_BLOCK) {
                    for q in chunk {
                        let v = r(q);
                        below += usize::from(v < bm);
                        nan |= v.is_nan();
                    }
                    seen += chunk.len();
                    if nan || seen - below > len - need {
                        break;
                    }
                }
                if !nan && below < need {
                    continue;
                }
            }
            res.clear();
            res.extend(eval.iter().map(r));
            if let Some(m) = median(res)
                && best.is_none_or(|b| m < b.0)
            {
                best = Some((m, slope, intercept));
            }
        }
    }
    let (med, slope, intercept) = best?;
    refit_inliers(pts, med, slope, intercept, inlier_k)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fit::fit_line_lmeds;
    use proptest::prelude::*;

    proptest! {
        #[test]
        fn equals_the_reference_bit_for_bit(
            zs in proptest::collection::vec(prop_oneof![4 => -0.05f64..0.05, 1 => -3.0f64..3.0], 0..300),
            slope in -2.0f64..2.0,
            pitch in 0.01f64..0.3,
            repeat_x in proptest::bool::weighted(0.1),
            pairs in prop_oneof![Just(400usize), 1usize..50],
            eval in prop_oneof![Just(100usize), 1usize..30],
        ) {
            // Lines with noise and outliers, some with repeated x (equal
            // medians and skipped pairs), some of exactly collinear points.
            let pts: Vec<[f64; 2]> = zs
                .iter()
                .enumerate()
                .map(|(k, z)| {
                    let x = if repeat_x { (k / 3) as f64 * pitch } else { k as f64 * pitch };
                    [x, 200.0 + slope * x + if k % 5 == 0 { 0.0 } else { *z }]
                })
                .collect();
            let (mut res, mut buf) = (Vec::new(), Vec::new());
            let fast = lmeds_line(&pts, pairs, eval, 2.5, &mut res, &mut buf);
            let slow = fit_line_lmeds(&pts, pairs, eval, 2.5);
            prop_assert_eq!(fast, slow);
        }
    }
}
