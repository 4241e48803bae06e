//! The C-SVM dual with a box per sample, `0 ≤ α_i ≤ C_i` (C_i = s_i·C, Lin &
//! Wang, "Fuzzy support vector machines", IEEE TNN 13(2), 2002), solved by
//! SMO with the second-order working-set selection of Fan, Chen & Lin
//! ("Working set selection using second order information", JMLR 6, 2005),
//! the algorithm of LIBSVM: the same selection, the same two-variable update
//! with clipping, the same stopping rule `m(α) − M(α) < ε` and the same bias
//! (mean of `y_i ∇_i` over free variables, else the middle of the bounds).
//! Kernel rows are kept in an LRU cache of a set size. No shrinking.

use std::rc::Rc;

use super::kernel::Kernel;

/// τ of LIBSVM: floor of a non-positive curvature.
const TAU: f64 = 1e-12;

/// Kernel rows on demand, the most recently used kept.
pub(crate) struct KernelCache<'a> {
    x: &'a [Vec<f64>],
    kernel: Kernel,
    rows: Vec<Option<Rc<Vec<f64>>>>,
    stamp: Vec<u64>,
    clock: u64,
    held: usize,
    capacity: usize,
    diag: Vec<f64>,
}

impl<'a> KernelCache<'a> {
    pub(crate) fn new(x: &'a [Vec<f64>], kernel: Kernel, cache_mb: usize) -> Self {
        let n = x.len();
        let capacity = ((cache_mb << 20) / (8 * n.max(1))).clamp(2, n.max(2));
        let diag = x.iter().map(|a| kernel.eval(a, a)).collect();
        Self { x, kernel, rows: vec![None; n], stamp: vec![0; n], clock: 0, held: 0, capacity, diag }
    }

    pub(crate) fn diag(&self, i: usize) -> f64 {
        self.diag.get(i).copied().unwrap_or(0.0)
    }

    pub(crate) fn row(&mut self, i: usize) -> Rc<Vec<f64>> {
        self.clock += 1;
        if let Some(s) = self.stamp.get_mut(i) {
            *s = self.clock;
        }
        if let Some(Some(r)) = self.rows.get(i) {
            return Rc::clone(r);
        }
        if self.held >= self.capacity {
            // Evict the least recently used row.
            let victim = (0..self.rows.len())
                .filter(|&k| self.rows.get(k).is_some_and(Option::is_some) && k != i)
                .min_by_key(|&k| self.stamp.get(k).copied().unwrap_or(0));
            if let Some(v) = victim
                && let Some(slot) = self.rows.get_mut(v)
            {
                *slot = None;
                self.held -= 1;
            }
        }
        let xi = self.x.get(i).map(Vec::as_slice).unwrap_or(&[]);
        let row: Rc<Vec<f64>> = Rc::new(self.x.iter().map(|xt| self.kernel.eval(xi, xt)).collect());
        if let Some(slot) = self.rows.get_mut(i) {
            *slot = Some(Rc::clone(&row));
            self.held += 1;
        }
        row
    }
}

/// The solution of the dual.
#[derive(Debug, Clone)]
pub(crate) struct Solution {
    pub(crate) alpha: Vec<f64>,
    pub(crate) rho: f64,
    pub(crate) iterations: usize,
}

/// LIBSVM's box clip of a pair with equal labels, whose sum `a + b = sum`
/// the step keeps: `a` above its bound `c_a` is set to it (and `b` to the
/// rest); otherwise a negative `b` is set to 0 (and `a` to the sum).
fn clip_equal_labels(a: &mut f64, b: &mut f64, sum: f64, c_a: f64) {
    if sum > c_a {
        if *a > c_a {
            *a = c_a;
            *b = sum - c_a;
        }
    } else if *b < 0.0 {
        *b = 0.0;
        *a = sum;
    }
}

/// Solves `min ½ αᵀQα − eᵀα`, `yᵀα = 0`, `0 ≤ α_i ≤ c_i`, `Q_ij = y_i y_j K_ij`.
/// `y` holds ±1. Returns `None` when the iteration limit is reached.
pub(crate) fn solve(cache: &mut KernelCache<'_>, y: &[f64], c: &[f64], eps: f64, max_iter: usize) -> Option<Solution> {
    let n = y.len();
    let mut alpha = vec![0.0; n];
    let mut g = vec![-1.0; n];
    let upper = |a: &[f64], t: usize| a.get(t).copied().unwrap_or(0.0) >= c.get(t).copied().unwrap_or(0.0);
    let lower = |a: &[f64], t: usize| a.get(t).copied().unwrap_or(0.0) <= 0.0;
    let mut iterations = 0;
    loop {
        // Select i: the most violating in I_up.
        let (mut gmax, mut imax) = (f64::NEG_INFINITY, None);
        for t in 0..n {
            let v = if y[t] > 0.0 { (!upper(&alpha, t)).then(|| -g[t]) } else { (!lower(&alpha, t)).then_some(g[t]) };
            if let Some(v) = v
                && v >= gmax
            {
                gmax = v;
                imax = Some(t);
            }
        }
        let Some(i) = imax else { break };
        let qi = cache.row(i);
        let kii = cache.diag(i);
        // Select j by the second-order gain; the curvature K_ii + K_tt − 2K_it
        // is the same for both labels.
        let (mut gmax2, mut jmin, mut obj_min) = (f64::NEG_INFINITY, None, f64::INFINITY);
        for t in 0..n {
            let kit = qi.get(t).copied().unwrap_or(0.0);
            let (grad_diff, quad) = if y[t] > 0.0 {
                if lower(&alpha, t) {
                    continue;
                }
                gmax2 = gmax2.max(g[t]);
                (gmax + g[t], kii + cache.diag(t) - 2.0 * kit)
            } else {
                if upper(&alpha, t) {
                    continue;
                }
                gmax2 = gmax2.max(-g[t]);
                (gmax - g[t], kii + cache.diag(t) - 2.0 * kit)
            };
            if grad_diff > 0.0 {
                let obj = -(grad_diff * grad_diff) / if quad > 0.0 { quad } else { TAU };
                if obj <= obj_min {
                    obj_min = obj;
                    jmin = Some(t);
                }
            }
        }
        let Some(j) = jmin else { break };
        if gmax + gmax2 < eps {
            break;
        }
        iterations += 1;
        if iterations > max_iter {
            return None;
        }
        let qj = cache.row(j);
        let (ci, cj) = (c[i], c[j]);
        let (ai_old, aj_old) = (alpha[i], alpha[j]);
        let kij = qi.get(j).copied().unwrap_or(0.0);
        let (mut ai, mut aj) = (ai_old, aj_old);
        if y[i] != y[j] {
            let q = kii + cache.diag(j) + 2.0 * kij * y[i] * y[j];
            let quad = if q > 0.0 { q } else { TAU };
            let delta = (-g[i] - g[j]) / quad;
            let diff = ai - aj;
            ai += delta;
            aj += delta;
            if diff > 0.0 {
                if aj < 0.0 {
                    aj = 0.0;
                    ai = diff;
                }
            } else if ai < 0.0 {
                ai = 0.0;
                aj = -diff;
            }
            if diff > ci - cj {
                if ai > ci {
                    ai = ci;
                    aj = ci - diff;
                }
            } else if aj > cj {
                aj = cj;
                ai = cj + diff;
            }
        } else {
            let q = kii + cache.diag(j) - 2.0 * kij * y[i] * y[j];
            let quad = if q > 0.0 { q } else { TAU };
            let delta = (g[i] - g[j]) / quad;
            let sum = ai + aj;
            ai -= delta;
            aj += delta;
            clip_equal_labels(&mut ai, &mut aj, sum, ci);
            clip_equal_labels(&mut aj, &mut ai, sum, cj);
        }
        alpha[i] = ai;
        alpha[j] = aj;
        let (dai, daj) = (ai - ai_old, aj - aj_old);
        for t in 0..n {
            let (kti, ktj) = (qi.get(t).copied().unwrap_or(0.0), qj.get(t).copied().unwrap_or(0.0));
            g[t] += y[t] * (y[i] * kti * dai + y[j] * ktj * daj);
        }
    }
    // Bias.
    let (mut ub, mut lb, mut sum, mut free) = (f64::INFINITY, f64::NEG_INFINITY, 0.0, 0usize);
    for t in 0..n {
        let yg = y[t] * g[t];
        if upper(&alpha, t) {
            if y[t] < 0.0 { ub = ub.min(yg) } else { lb = lb.max(yg) }
        } else if lower(&alpha, t) {
            if y[t] > 0.0 { ub = ub.min(yg) } else { lb = lb.max(yg) }
        } else {
            free += 1;
            sum += yg;
        }
    }
    let rho = if free > 0 { sum / free as f64 } else { 0.5 * (ub + lb) };
    Some(Solution { alpha, rho, iterations })
}
