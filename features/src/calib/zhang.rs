//! Zhang's closed-form calibration (Zhang 2000, "A flexible new technique for
//! camera calibration", §3.1): one homography per view, the image of the
//! absolute conic `B = K⁻ᵀK⁻¹` from the two constraints each homography puts
//! on it, the intrinsics from `B`, then each view's rotation and translation
//! from `K⁻¹H`, the rotation made orthonormal by SVD.
//!
//! Contract: zero skew is imposed (`B12 = 0`, as OpenCV's cameras have none),
//! so two views fix the four intrinsics; pixel coordinates are scaled to
//! about unit size first for conditioning. Distortion is ignored here; the
//! refinement ([`super::refine`]) estimates it. Boards that are all parallel
//! leave `B` undetermined and give [`FeatureError::Degenerate`].

use nalgebra::{DMatrix, Matrix3, Vector3};

use super::homography::fit_homography;
use super::{Checkerboard, Pose, View, nearest_rotation};
use crate::{FeatureError, Result};

/// Below this ratio of the second-smallest to the largest singular value of
/// Zhang's system the views do not fix the intrinsics (parallel boards).
const MIN_SYSTEM_CONDITION: f64 = 1e-7;

/// Intrinsics and poses from the closed form.
#[derive(Debug, Clone, PartialEq)]
pub struct ZhangSolution {
    /// `[fx, fy, cx, cy]` in pixels.
    pub intrinsics: [f64; 4],
    /// `camera_from_target` of each view, in the input's order.
    pub poses: Vec<Pose>,
    /// Second-smallest over largest singular value of the (scaled) system:
    /// near 0 when the views hardly fix the intrinsics.
    pub condition: f64,
}

fn v_ij(h: &Matrix3<f64>, i: usize, j: usize) -> [f64; 5] {
    // b = (B11, B22, B13, B23, B33) with B12 = 0.
    let (hi, hj) = (h.column(i), h.column(j));
    [hi[0] * hj[0], hi[1] * hj[1], hi[2] * hj[0] + hi[0] * hj[2], hi[2] * hj[1] + hi[1] * hj[2], hi[2] * hj[2]]
}

/// The pose of a board whose homography is `h`, for intrinsics `k`.
pub fn pose_from_homography(k: &Matrix3<f64>, h: &Matrix3<f64>) -> Option<Pose> {
    let kinv = k.try_inverse()?;
    let m = kinv * h;
    let (c1, c2, c3) = (m.column(0).into_owned(), m.column(1).into_owned(), m.column(2).into_owned());
    let mut lambda = 2.0 / (c1.norm() + c2.norm());
    if !lambda.is_finite() {
        return None;
    }
    if c3.z * lambda < 0.0 {
        lambda = -lambda;
    }
    let (r1, r2) = (c1 * lambda, c2 * lambda);
    let r3 = r1.cross(&r2);
    let r = Matrix3::from_columns(&[r1, r2, r3]);
    Some(Pose { rotation: nearest_rotation(&r), translation: c3 * lambda })
}

/// Scales pixels to about unit size around the image centre.
fn pixel_normaliser(width: f64, height: f64) -> Matrix3<f64> {
    let s = 2.0 / (width + height);
    Matrix3::new(s, 0.0, -s * width / 2.0, 0.0, s, -s * height / 2.0, 0.0, 0.0, 1.0)
}

/// One homography per view, target plane to image.
pub fn homographies(board: &Checkerboard, views: &[View]) -> Result<Vec<Matrix3<f64>>> {
    let plane: Vec<[f64; 2]> = board.object_points().iter().map(|p| [p.x, p.y]).collect();
    views
        .iter()
        .map(|v| {
            if v.points.len() != plane.len() {
                return Err(FeatureError::param(
                    "views",
                    format!("view `{}` has {} corners, the board {}", v.name, v.points.len(), plane.len()),
                ));
            }
            fit_homography(&plane, &v.points).ok_or_else(|| {
                FeatureError::degenerate("homography", format!("view `{}`: corners are degenerate", v.name))
            })
        })
        .collect()
}

/// Zhang's closed form over at least two views of an image `width × height`.
pub fn zhang(board: &Checkerboard, views: &[View], width: f64, height: f64) -> Result<ZhangSolution> {
    board.validate()?;
    if views.len() < 2 {
        return Err(FeatureError::param(
            "views",
            format!("Zhang's method needs at least 2 views, got {}", views.len()),
        ));
    }
    let hs = homographies(board, views)?;
    let n = pixel_normaliser(width, height);
    let scaled: Vec<Matrix3<f64>> = hs.iter().map(|h| n * h).collect();
    let mut v = DMatrix::<f64>::zeros(2 * scaled.len(), 5);
    for (k, h) in scaled.iter().enumerate() {
        let h = h / h.column(0).norm().max(h.column(1).norm());
        let (v12, v11, v22) = (v_ij(&h, 0, 1), v_ij(&h, 0, 0), v_ij(&h, 1, 1));
        for c in 0..5 {
            v[(2 * k, c)] = v12[c];
            v[(2 * k + 1, c)] = v11[c] - v22[c];
        }
    }
    let svd = v.svd(false, true);
    let vt = svd.v_t.ok_or_else(|| FeatureError::degenerate("Zhang's system", "the SVD did not converge"))?;
    let mut order: Vec<usize> = (0..svd.singular_values.len()).collect();
    order.sort_by(|&a, &b| svd.singular_values[b].total_cmp(&svd.singular_values[a]));
    let (Some(&largest), Some(&second_smallest), Some(&smallest)) = (order.first(), order.get(3), order.get(4)) else {
        return Err(FeatureError::degenerate("Zhang's system", "too few constraints"));
    };
    let condition = svd.singular_values[second_smallest] / svd.singular_values[largest];
    if !(condition > MIN_SYSTEM_CONDITION) {
        return Err(FeatureError::degenerate(
            "focal length",
            format!(
                "the board poses are too similar to fix the focal length (all boards parallel?): Zhang's system has condition {condition:.1e}; tilt the board differently between views"
            ),
        ));
    }
    let b = vt.row(smallest);
    let (mut b11, mut b22, mut b13, mut b23, mut b33) = (b[0], b[1], b[2], b[3], b[4]);
    if b11 < 0.0 {
        (b11, b22, b13, b23, b33) = (-b11, -b22, -b13, -b23, -b33);
    }
    let v0 = -b23 / b22;
    let lambda = b33 - (b13 * b13 + v0 * (-b11 * b23)) / b11;
    let alpha2 = lambda / b11;
    let beta2 = lambda / b22;
    if !(alpha2 > 0.0 && beta2 > 0.0 && alpha2.is_finite() && beta2.is_finite()) {
        return Err(FeatureError::degenerate(
            "intrinsics",
            "the image of the absolute conic is not positive definite (too few or too similar views)",
        ));
    }
    let (alpha, beta) = (alpha2.sqrt(), beta2.sqrt());
    let u0 = -b13 * alpha2 / lambda;
    let kn = Matrix3::new(alpha, 0.0, u0, 0.0, beta, v0, 0.0, 0.0, 1.0);
    let ninv = n.try_inverse().ok_or_else(|| FeatureError::param("width", "image has no size"))?;
    let k = ninv * kn;
    let k = k / k[(2, 2)];
    let poses = hs
        .iter()
        .zip(views)
        .map(|(h, view)| {
            pose_from_homography(&k, h).ok_or_else(|| {
                FeatureError::degenerate("pose", format!("view `{}`: no pose from its homography", view.name))
            })
        })
        .collect::<Result<Vec<_>>>()?;
    Ok(ZhangSolution { intrinsics: [k[(0, 0)], k[(1, 1)], k[(0, 2)], k[(1, 2)]], poses, condition })
}

/// The focal lengths when the principal point is taken at `(cx, cy)`, from
/// the same two constraints per view (OpenCV's `initCameraMatrix2D`): the
/// fallback start when the full closed form is thrown off by distortion.
pub fn focal_with_principal_point(hs: &[Matrix3<f64>], cx: f64, cy: f64) -> Option<[f64; 2]> {
    let t = Matrix3::new(1.0, 0.0, -cx, 0.0, 1.0, -cy, 0.0, 0.0, 1.0);
    let (mut ata, mut atb) = (nalgebra::Matrix2::<f64>::zeros(), nalgebra::Vector2::<f64>::zeros());
    for h in hs {
        let h = t * h;
        let h = h / h.column(0).norm().max(h.column(1).norm());
        let (a, b) = (h.column(0), h.column(1));
        // Unknowns 1/fx², 1/fy²: a·B·b = 0 and a·B·a = b·B·b with B = diag(1/fx², 1/fy², 1).
        let rows = [
            ([a[0] * b[0], a[1] * b[1]], -a[2] * b[2]),
            ([a[0] * a[0] - b[0] * b[0], a[1] * a[1] - b[1] * b[1]], -(a[2] * a[2] - b[2] * b[2])),
        ];
        for (r, rhs) in rows {
            let r = nalgebra::Vector2::new(r[0], r[1]);
            ata += r * r.transpose();
            atb += r * rhs;
        }
    }
    let x = ata.try_inverse()? * atb;
    (x[0] > 0.0 && x[1] > 0.0).then(|| [1.0 / x[0].sqrt(), 1.0 / x[1].sqrt()])
}

/// Intrinsic matrix of `[fx, fy, cx, cy]`.
pub fn k_matrix(i: &[f64; 4]) -> Matrix3<f64> {
    Matrix3::new(i[0], 0.0, i[2], 0.0, i[1], i[3], 0.0, 0.0, 1.0)
}

/// A point's pixel under a pinhole without distortion.
pub fn project_pinhole(i: &[f64; 4], p: &Vector3<f64>) -> [f64; 2] {
    [i[0] * p.x / p.z + i[2], i[1] * p.y / p.z + i[3]]
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use nalgebra::Rotation3;

    /// Twelve varied poses looking at a 9×6 board of 4 mm squares from about 80 mm.
    pub(crate) fn poses() -> Vec<Pose> {
        (0..12)
            .map(|k| {
                let a = k as f64;
                let rotation = Rotation3::from_euler_angles(
                    0.5 * (a * 1.3).sin(),
                    0.45 * (a * 0.7 + 1.0).cos(),
                    0.3 * (a * 2.1).sin(),
                );
                let centre = Vector3::new(16.0, 10.0, 0.0);
                let want = Vector3::new(6.0 * (a * 0.9).sin(), 5.0 * (a * 1.7).cos(), 75.0 + 10.0 * (a * 0.5).sin());
                Pose { rotation, translation: want - rotation * centre }
            })
            .collect()
    }

    #[test]
    fn exact_correspondences_recover_k_and_poses() -> Result<()> {
        let board = Checkerboard { inner_corners: [9, 6], square_mm: 4.0 };
        let truth = [712.3, 708.9, 318.4, 242.7];
        let poses = poses();
        let views: Vec<View> = poses
            .iter()
            .enumerate()
            .map(|(k, pose)| View {
                name: format!("v{k}"),
                points: board.object_points().iter().map(|p| project_pinhole(&truth, &pose.apply(p))).collect(),
            })
            .collect();
        let z = zhang(&board, &views, 640.0, 480.0)?;
        for (got, want) in z.intrinsics.iter().zip(truth) {
            assert!((got - want).abs() < 1e-6, "{:?} vs {truth:?}", z.intrinsics);
        }
        for (got, want) in z.poses.iter().zip(&poses) {
            assert!((got.rotation.matrix() - want.rotation.matrix()).norm() < 1e-9);
            assert!((got.translation - want.translation).norm() < 1e-7);
        }
        let hs = homographies(&board, &views)?;
        let f = focal_with_principal_point(&hs, truth[2], truth[3]).unwrap_or_default();
        assert!((f[0] - truth[0]).abs() < 1e-6 && (f[1] - truth[1]).abs() < 1e-6, "{f:?}");
        Ok(())
    }

    #[test]
    fn parallel_boards_are_degenerate() {
        let board = Checkerboard { inner_corners: [9, 6], square_mm: 4.0 };
        let truth = [712.3, 708.9, 318.4, 242.7];
        let rotation = Rotation3::from_euler_angles(0.0, 0.0, 0.2);
        let views: Vec<View> = (0..5)
            .map(|k| {
                let pose = Pose { rotation, translation: Vector3::new(-16.0 + k as f64, -10.0, 70.0 + 5.0 * k as f64) };
                View {
                    name: format!("v{k}"),
                    points: board.object_points().iter().map(|p| project_pinhole(&truth, &pose.apply(p))).collect(),
                }
            })
            .collect();
        let e = zhang(&board, &views, 640.0, 480.0).err().map(|e| e.to_string()).unwrap_or_default();
        assert!(e.contains("focal length") && e.contains("parallel"), "{e}");
    }
}
