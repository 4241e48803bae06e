//! Least-squares plane of 3-D points (Zeng et al. 2016, Eq. 10–15): the
//! normal is the eigenvector of the points' covariance with the smallest
//! eigenvalue (nalgebra's symmetric eigen-decomposition), `d = n · centroid`.
//!
//! Contract: `normal · X = d_mm` with a unit normal and `d_mm ≥ 0` (the normal
//! points away from the origin, the camera centre); `rms_mm` is the RMS
//! point-to-plane distance, `spread_mm` the points' spread across their main
//! direction. `None` for fewer than 3 points or (nearly) collinear ones.

use nalgebra::{Matrix3, SymmetricEigen};

use crate::camera::Vec3;

/// The workpiece plane `normal · X = d_mm`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SurfacePlane {
    /// Unit normal, camera frame, pointing away from the camera.
    pub normal: Vec3,
    /// Distance from the camera centre (mm, > 0).
    pub d_mm: f64,
    /// RMS distance of the points used (mm).
    pub rms_mm: f64,
    /// Points used.
    pub points: usize,
    /// Spread of the points across their main direction (mm, √ of the
    /// middle eigenvalue): small when they nearly lie on one line.
    pub spread_mm: f64,
}

impl SurfacePlane {
    /// Angle between two planes' normals (degrees, sign-insensitive).
    pub fn angle_deg(&self, other: &Vec3) -> f64 {
        let c = (self.normal.dot(other) / other.norm().max(1e-300)).abs().min(1.0);
        c.acos().to_degrees()
    }
}

/// The centroid of `points` and their scatter matrix `Σ (p − c)(p − c)ᵀ`
/// (not divided by the count); the zero matrix and `NaN` centroid when empty.
pub fn centroid_scatter(points: &[Vec3]) -> (Vec3, Matrix3<f64>) {
    let n = points.len() as f64;
    let mean = points.iter().fold(Vec3::zeros(), |a, p| a + p) / n;
    let mut cov = Matrix3::zeros();
    for p in points {
        let d = p - mean;
        cov += d * d.transpose();
    }
    (mean, cov)
}

/// Least-squares plane of `points` (Eq. 10–15): the normal is the
/// eigenvector of the covariance with the smallest eigenvalue, `d = n·Ḡ`,
/// oriented so that `d > 0`. `None` for fewer than 3 points or collinear ones.
pub fn fit_plane(points: &[Vec3]) -> Option<SurfacePlane> {
    let (mean, vals, vecs) = principal_axes(points.iter())?;
    let (lo, mid) = (vals[0], vals[1]);
    if !(mid > 1e-12) {
        return None;
    }
    let mut normal: Vec3 = vecs[0];
    normal /= normal.norm();
    let mut d = normal.dot(&mean);
    if d < 0.0 {
        normal = -normal;
        d = -d;
    }
    Some(SurfacePlane { normal, d_mm: d, rms_mm: lo.max(0.0).sqrt(), points: points.len(), spread_mm: mid.sqrt() })
}

/// The principal axes of 3-D points: their centroid, the eigenvalues of
/// their covariance (divided by the count) in ascending order, and the unit
/// eigenvectors in the same order; the first is the total-least-squares
/// plane's normal. `None` for fewer than 3 points. Takes an iterator so that
/// a caller can fit a subset (the inliers) without copying it.
pub fn principal_axes<'a>(points: impl Iterator<Item = &'a Vec3> + Clone) -> Option<(Vec3, [f64; 3], [Vec3; 3])> {
    let n = points.clone().count();
    if n < 3 {
        return None;
    }
    let mean = points.clone().fold(Vec3::zeros(), |a, p| a + p) / n as f64;
    let mut cov = Matrix3::zeros();
    for p in points {
        let d = p - mean;
        cov += d * d.transpose();
    }
    cov /= n as f64;
    let eig = SymmetricEigen::new(cov);
    let mut order = [0usize, 1, 2];
    order.sort_by(|&a, &b| eig.eigenvalues[a].total_cmp(&eig.eigenvalues[b]));
    Some((mean, order.map(|i| eig.eigenvalues[i]), order.map(|i| eig.eigenvectors.column(i).into_owned())))
}

#[cfg(test)]
mod tests {
    use super::*;

    type TestResult = std::result::Result<(), Box<dyn std::error::Error>>;

    #[test]
    fn plane_fit_recovers_a_known_plane() -> TestResult {
        let n = Vec3::new(0.1, -0.2, 0.97).normalize();
        let d = 35.0;
        let (e1, e2) = (n.cross(&Vec3::x()).normalize(), n.cross(&n.cross(&Vec3::x())).normalize());
        let pts: Vec<Vec3> = (0..50)
            .map(|i| {
                let (a, b) = ((i % 7) as f64 - 3.0, (i / 7) as f64 - 3.0);
                n * d + e1 * a + e2 * b + n * (if i % 2 == 0 { 1e-4 } else { -1e-4 })
            })
            .collect();
        let p = fit_plane(&pts).ok_or("no fit")?;
        assert!(p.angle_deg(&n) < 1e-3 && (p.d_mm - d).abs() < 1e-6, "{p:?}");
        assert!((p.rms_mm - 1e-4).abs() < 1e-6);
        let line: Vec<Vec3> = (0..10).map(|i| Vec3::new(i as f64, 0.0, 30.0)).collect();
        assert!(fit_plane(&line).is_none());
        Ok(())
    }
}
