//! Plane-to-image homographies by the normalised direct linear transform
//! (Hartley 1997): both point sets are moved to their centroid and scaled to
//! a mean distance of √2, `A h = 0` is solved by SVD, and the result is
//! un-normalised. Exact on exact correspondences; `None` when fewer than four
//! points or a degenerate (collinear) configuration leaves it undetermined.

use nalgebra::{DMatrix, Matrix3, Vector3};

/// Smallest ratio of the second-smallest to the largest singular value of
/// the DLT matrix: below it, the points do not fix a homography.
const MIN_CONDITION: f64 = 1e-10;

/// Similarity that moves points to their centroid at mean distance √2.
fn normaliser(points: &[[f64; 2]]) -> Option<Matrix3<f64>> {
    let n = points.len() as f64;
    let (mx, my) = points.iter().fold((0.0, 0.0), |(a, b), p| (a + p[0], b + p[1]));
    let (mx, my) = (mx / n, my / n);
    let mean = points.iter().map(|p| (p[0] - mx).hypot(p[1] - my)).sum::<f64>() / n;
    if !(mean > 1e-12) || !mean.is_finite() {
        return None;
    }
    let s = std::f64::consts::SQRT_2 / mean;
    Some(Matrix3::new(s, 0.0, -s * mx, 0.0, s, -s * my, 0.0, 0.0, 1.0))
}

fn apply(m: &Matrix3<f64>, p: [f64; 2]) -> [f64; 2] {
    let q = m * Vector3::new(p[0], p[1], 1.0);
    [q.x / q.z, q.y / q.z]
}

/// The homography `H` with `image ~ H · (x, y, 1)` for plane points `plane`
/// and their images `image` (same order), scaled to `H[2][2] = 1` where that
/// is not zero.
pub fn fit_homography(plane: &[[f64; 2]], image: &[[f64; 2]]) -> Option<Matrix3<f64>> {
    if plane.len() < 4 || plane.len() != image.len() {
        return None;
    }
    let (tp, ti) = (normaliser(plane)?, normaliser(image)?);
    let n = plane.len();
    let mut a = DMatrix::<f64>::zeros(2 * n, 9);
    for (k, (p, q)) in plane.iter().zip(image).enumerate() {
        let [x, y] = apply(&tp, *p);
        let [u, v] = apply(&ti, *q);
        let r = 2 * k;
        let row0 = [-x, -y, -1.0, 0.0, 0.0, 0.0, u * x, u * y, u];
        let row1 = [0.0, 0.0, 0.0, -x, -y, -1.0, v * x, v * y, v];
        for c in 0..9 {
            a[(r, c)] = row0[c];
            a[(r + 1, c)] = row1[c];
        }
    }
    // The right singular vector of the smallest singular value, from the
    // 9×9 normal matrix's eigen-decomposition would square the condition
    // number: use the SVD of A itself.
    let svd = a.svd(false, true);
    let vt = svd.v_t?;
    let sv = &svd.singular_values;
    let (imin, _) = sv.iter().enumerate().min_by(|a, b| a.1.total_cmp(b.1))?;
    let mut sorted: Vec<f64> = sv.iter().copied().collect();
    sorted.sort_by(|a, b| b.total_cmp(a));
    let (largest, second_smallest) = (sorted.first().copied()?, sorted.get(7).copied()?);
    if !(second_smallest > MIN_CONDITION * largest) {
        return None;
    }
    let h = vt.row(imin);
    let hn = Matrix3::new(h[0], h[1], h[2], h[3], h[4], h[5], h[6], h[7], h[8]);
    let hm = ti.try_inverse()? * hn * tp;
    let scale = if hm[(2, 2)].abs() > 1e-300 { hm[(2, 2)] } else { hm.norm() };
    let hm = hm / scale;
    hm.iter().all(|x| x.is_finite()).then_some(hm)
}

/// Maps a plane point through a homography.
pub fn map(h: &Matrix3<f64>, p: [f64; 2]) -> [f64; 2] {
    apply(h, p)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exact_correspondences_give_the_homography() {
        let h = Matrix3::new(812.0, 35.0, 300.0, -20.0, 790.0, 210.0, 0.0004, -0.0007, 1.0);
        let plane: Vec<[f64; 2]> = (0..6).flat_map(|j| (0..9).map(move |i| [i as f64 * 4.0, j as f64 * 4.0])).collect();
        let image: Vec<[f64; 2]> = plane.iter().map(|p| map(&h, *p)).collect();
        let fit = fit_homography(&plane, &image);
        assert!(fit.is_some());
        let fit = fit.unwrap_or_else(Matrix3::zeros);
        assert!((fit - h).norm() / h.norm() < 1e-9, "{fit} vs {h}");
    }

    #[test]
    fn collinear_points_have_no_homography() {
        let plane: Vec<[f64; 2]> = (0..8).map(|i| [i as f64, 2.0 * i as f64]).collect();
        let image = plane.clone();
        assert!(fit_homography(&plane, &image).is_none());
        assert!(fit_homography(&plane[..3], &image[..3]).is_none());
    }
}
