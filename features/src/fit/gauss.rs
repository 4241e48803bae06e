//! Gaussian elimination with partial pivoting for the small dense normal
//! equations of the hinge and wall fits (at most a few columns), written here
//! because the systems live in fixed-size stack arrays of which only the
//! leading `m × m` block is used, and a per-call nalgebra matrix would allocate.
//!
//! Contract: solves `A·x = b` on the leading `m × m` block (`m ≤ N`); `None`
//! when the block is singular (a pivot not above `1e-13` times the largest
//! diagonal entry) or the solution is not finite. Entries of `x` beyond `m` are 0.

/// Solves the leading `m × m` block of `a · x = b` in place (`a` and `b` are
/// overwritten by the elimination).
pub fn solve_leading<const N: usize>(a: &mut [[f64; N]; N], b: &mut [f64; N], m: usize) -> Option<[f64; N]> {
    let m = m.min(N);
    let big = (0..m).map(|i| a[i][i].abs()).fold(0.0, f64::max);
    if !(big > 0.0) {
        return None;
    }
    for col in 0..m {
        let piv = (col..m).max_by(|&i, &j| a[i][col].abs().total_cmp(&a[j][col].abs()))?;
        if !(a[piv][col].abs() > big * 1e-13) {
            return None;
        }
        a.swap(col, piv);
        b.swap(col, piv);
        for r in col + 1..m {
            let f = a[r][col] / a[col][col];
            for cc in col..m {
                a[r][cc] -= f * a[col][cc];
            }
            b[r] -= f * b[col];
        }
    }
    let mut x = [0.0; N];
    for r in (0..m).rev() {
        let s: f64 = (r + 1..m).map(|cc| a[r][cc] * x[cc]).sum();
        x[r] = (b[r] - s) / a[r][r];
    }
    x.iter().all(|v| v.is_finite()).then_some(x)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn solves_a_hand_computed_system_in_the_leading_block() -> Result<(), String> {
        // 2x + y = 5, x + 3y = 10 → x = 1, y = 3; the third row and column are ignored.
        let mut a = [[0.0, 1.0, 0.0], [1.0, 3.0, 0.0], [9.0, 9.0, 9.0]];
        a[0][0] = 2.0;
        let mut b = [5.0, 10.0, 7.0];
        let x = solve_leading(&mut a, &mut b, 2).ok_or("singular")?;
        assert!((x[0] - 1.0).abs() < 1e-12 && (x[1] - 3.0).abs() < 1e-12 && x[2] == 0.0, "{x:?}");
        Ok(())
    }

    #[test]
    fn needs_the_pivot_swap_and_rejects_a_singular_block() -> Result<(), String> {
        // The larger first-column entry is in the second row: the rows swap.
        // x + 2y = 5, 3x + 4y = 11 → x = 1, y = 2.
        let mut a = [[1.0, 2.0], [3.0, 4.0]];
        let mut b = [5.0, 11.0];
        let x = solve_leading(&mut a, &mut b, 2).ok_or("singular")?;
        assert!((x[0] - 1.0).abs() < 1e-12 && (x[1] - 2.0).abs() < 1e-12, "{x:?}");
        assert_eq!(a[0], [3.0, 4.0], "the pivot row moved up");
        // A zero diagonal gives no scale to judge pivots by: rejected.
        assert!(solve_leading(&mut [[0.0, 1.0], [1.0, 0.0]], &mut [2.0, 4.0], 2).is_none());
        let mut s = [[1.0, 2.0], [2.0, 4.0]];
        let mut sb = [1.0, 2.0];
        assert!(solve_leading(&mut s, &mut sb, 2).is_none());
        Ok(())
    }
}
