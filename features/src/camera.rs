//! Camera model: pinhole with Brown–Conrady distortion (OpenCV's `k1 k2 p1 p2
//! k3` convention), pixel → ray, ray–plane triangulation with the calibrated
//! laser planes, a per-pixel ray table for the per-frame path, and the
//! hand-eye transform to the tool frame.
//!
//! Contract: lengths in millimetres, pixels with the origin at the centre of the
//! top-left pixel, the camera frame x right, y down, z forward. Undistortion is
//! solved by Newton's method to 1e-12 in normalised coordinates; a pixel
//! whose undistortion does not converge, or a ray parallel to a plane, yields
//! `None`, never a made-up point.

use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};

use crate::{FeatureError, Result};

/// A 3-D point or direction in millimetres.
pub type Vec3 = Vector3<f64>;

/// Newton iterations allowed for undistortion.
const UNDISTORT_MAX_ITER: usize = 50;
/// Convergence tolerance of undistortion, in normalised image coordinates.
const UNDISTORT_TOL: f64 = 1e-12;
/// Tolerance of the orthonormality check of a rotation matrix.
const ROTATION_TOL: f64 = 1e-6;
/// A plane closer than this to the camera centre (mm) cannot triangulate.
const MIN_PLANE_DISTANCE_MM: f64 = 1e-3;
/// Largest image side a calibration may give, in pixels: beyond any camera a
/// weld sensor uses, and small enough that a typo (`width = 4000000000`) is
/// refused by name before anything is allocated.
pub const MAX_IMAGE_SIDE_PX: u32 = 16_384;
/// Largest pixel count (`width × height`) a calibration may give: 2²⁶ ≈ 67 M
/// px (8192²). The per-calibration [`RayTable`] holds 16 bytes a pixel, so
/// this bounds it at 1 GiB; image decoding uses the same budget.
pub const MAX_IMAGE_PIXELS: u64 = 1 << 26;

/// Pinhole intrinsics plus Brown–Conrady distortion.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Camera {
    /// Image width in pixels.
    pub width: u32,
    /// Image height in pixels.
    pub height: u32,
    /// Focal length along u, in pixels.
    pub fx: f64,
    /// Focal length along v, in pixels.
    pub fy: f64,
    /// Principal point column.
    pub cx: f64,
    /// Principal point row.
    pub cy: f64,
    /// `k1 k2 p1 p2 k3`; shorter lists are padded with zeros.
    #[serde(default)]
    pub distortion: Vec<f64>,
}

/// A light plane in the camera frame: `normal · X = d_mm`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LaserPlane {
    /// Name of the plane (`main`, or one line of a cross laser).
    #[serde(default = "default_plane_name")]
    pub name: String,
    /// Unit normal (normalised on validation).
    pub normal: [f64; 3],
    /// Distance term in millimetres.
    pub d_mm: f64,
}

fn default_plane_name() -> String {
    "main".into()
}

/// A rigid transform `X_to = R · X_from + t`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RigidTransform {
    /// Row-major 3×3 rotation.
    pub rotation: [[f64; 3]; 3],
    /// Translation in millimetres.
    pub translation_mm: [f64; 3],
}

/// A full calibration file (FORMATS.md §1).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Calibration {
    /// Optional flat scale for purely 2-D measurements.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mm_per_px: Option<f64>,
    /// The camera.
    pub camera: Camera,
    /// Light planes; empty for captures that need none.
    #[serde(default)]
    pub laser_planes: Vec<LaserPlane>,
    /// Hand-eye result, camera → tool.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tool_from_camera: Option<RigidTransform>,
}

fn finite(field: &str, x: f64) -> Result<f64> {
    if x.is_finite() { Ok(x) } else { Err(FeatureError::calib(field, format!("expected a finite number, got {x}"))) }
}

impl Camera {
    /// The five distortion coefficients, zero-padded.
    pub fn coefficients(&self) -> [f64; 5] {
        let mut k = [0.0; 5];
        for (dst, src) in k.iter_mut().zip(&self.distortion) {
            *dst = *src;
        }
        k
    }

    /// Checks every field; errors name the field.
    pub fn validate(&self) -> Result<()> {
        if self.width == 0 {
            return Err(FeatureError::calib("camera.width", "expected a positive pixel count, got 0"));
        }
        if self.height == 0 {
            return Err(FeatureError::calib("camera.height", "expected a positive pixel count, got 0"));
        }
        for (name, side) in [("camera.width", self.width), ("camera.height", self.height)] {
            if side > MAX_IMAGE_SIDE_PX {
                return Err(FeatureError::calib(
                    name,
                    format!("expected at most {MAX_IMAGE_SIDE_PX} px (MAX_IMAGE_SIDE_PX), got {side}"),
                ));
            }
        }
        let pixels = u64::from(self.width) * u64::from(self.height);
        if pixels > MAX_IMAGE_PIXELS {
            return Err(FeatureError::calib(
                "camera.width",
                format!(
                    "{}x{} is {pixels} px; expected at most {MAX_IMAGE_PIXELS} px in all (MAX_IMAGE_PIXELS)",
                    self.width, self.height
                ),
            ));
        }
        for (name, value) in [("camera.fx", self.fx), ("camera.fy", self.fy)] {
            if !(finite(name, value)? > 0.0) {
                return Err(FeatureError::calib(name, format!("expected a focal length > 0 px, got {value}")));
            }
        }
        finite("camera.cx", self.cx)?;
        finite("camera.cy", self.cy)?;
        if self.distortion.len() > 5 {
            return Err(FeatureError::calib(
                "camera.distortion",
                format!("expected at most 5 coefficients (k1 k2 p1 p2 k3), got {}", self.distortion.len()),
            ));
        }
        for (i, &k) in self.distortion.iter().enumerate() {
            finite(&format!("camera.distortion[{i}]"), k)?;
        }
        Ok(())
    }

    /// Applies distortion to normalised coordinates.
    pub fn distort(&self, x: f64, y: f64) -> (f64, f64) {
        let [k1, k2, p1, p2, k3] = self.coefficients();
        let r2 = x * x + y * y;
        let radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3));
        (
            x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x),
            y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y,
        )
    }

    /// Inverts [`Camera::distort`] by Newton's method; `None` if it does not converge.
    pub fn undistort(&self, xd: f64, yd: f64) -> Option<(f64, f64)> {
        let [k1, k2, p1, p2, k3] = self.coefficients();
        let (mut x, mut y) = (xd, yd);
        for _ in 0..UNDISTORT_MAX_ITER {
            let r2 = x * x + y * y;
            let radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3));
            let dr = k1 + r2 * (2.0 * k2 + 3.0 * k3 * r2);
            let fx = x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x) - xd;
            let fy = y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y - yd;
            let a = radial + 2.0 * x * x * dr + 2.0 * p1 * y + 6.0 * p2 * x;
            let b = 2.0 * x * y * dr + 2.0 * p1 * x + 2.0 * p2 * y;
            let c = b;
            let d = radial + 2.0 * y * y * dr + 6.0 * p1 * y + 2.0 * p2 * x;
            let det = a * d - b * c;
            if !det.is_finite() || det.abs() < 1e-12 {
                return None;
            }
            let sx = (d * fx - b * fy) / det;
            let sy = (a * fy - c * fx) / det;
            x -= sx;
            y -= sy;
            if sx.abs() < UNDISTORT_TOL && sy.abs() < UNDISTORT_TOL {
                return (x.is_finite() && y.is_finite()).then_some((x, y));
            }
        }
        None
    }

    /// Projects a camera-frame point to a pixel; `None` behind the camera.
    pub fn project(&self, p: &Vec3) -> Option<(f64, f64)> {
        if !(p.z > 0.0) {
            return None;
        }
        let (xd, yd) = self.distort(p.x / p.z, p.y / p.z);
        Some((self.fx * xd + self.cx, self.fy * yd + self.cy))
    }

    /// Undistorted normalised coordinates `(x, y)` of a pixel (the ray is `(x, y, 1)`).
    pub fn normalized(&self, u: f64, v: f64) -> Option<(f64, f64)> {
        self.undistort((u - self.cx) / self.fx, (v - self.cy) / self.fy)
    }

    /// The viewing ray of a pixel, `(x, y, 1)` (not unit length).
    pub fn ray(&self, u: f64, v: f64) -> Option<Vec3> {
        self.normalized(u, v).map(|(x, y)| Vec3::new(x, y, 1.0))
    }
}

impl LaserPlane {
    /// The unit normal as a vector.
    pub fn normal(&self) -> Vec3 {
        Vec3::new(self.normal[0], self.normal[1], self.normal[2])
    }

    /// Checks and normalises the plane; `index` names it in errors.
    pub fn validate(&mut self, index: usize) -> Result<()> {
        let field = format!("laser_planes[{index}]");
        for (i, &c) in self.normal.iter().enumerate() {
            finite(&format!("{field}.normal[{i}]"), c)?;
        }
        let d = finite(&format!("{field}.d_mm"), self.d_mm)?;
        let n = self.normal();
        let len = n.norm();
        if !(len > 1e-9) {
            return Err(FeatureError::calib(format!("{field}.normal"), "expected a non-zero vector"));
        }
        let n = n / len;
        self.normal = [n.x, n.y, n.z];
        self.d_mm = d / len;
        if self.d_mm.abs() < MIN_PLANE_DISTANCE_MM {
            return Err(FeatureError::calib(
                format!("{field}.d_mm"),
                format!(
                    "the plane passes through the camera centre (d = {} mm); a light plane must be offset from the camera to triangulate",
                    self.d_mm
                ),
            ));
        }
        Ok(())
    }

    /// Where the ray `t · dir` (t > 0) meets the plane; `None` if parallel or behind.
    pub fn intersect(&self, dir: &Vec3) -> Option<Vec3> {
        let denom = self.normal().dot(dir);
        if denom.abs() < 1e-12 {
            return None;
        }
        let t = self.d_mm / denom;
        (t > 0.0 && t.is_finite()).then(|| dir * t)
    }

    /// Signed distance of a point from the plane (mm).
    pub fn distance(&self, p: &Vec3) -> f64 {
        self.normal().dot(p) - self.d_mm
    }
}

impl RigidTransform {
    /// The identity.
    pub fn identity() -> Self {
        Self { rotation: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]], translation_mm: [0.0; 3] }
    }

    /// The rotation as a matrix.
    pub fn rotation(&self) -> Matrix3<f64> {
        let r = &self.rotation;
        Matrix3::new(r[0][0], r[0][1], r[0][2], r[1][0], r[1][1], r[1][2], r[2][0], r[2][1], r[2][2])
    }

    /// Checks finiteness and orthonormality; `field` names it in errors.
    pub fn validate(&self, field: &str) -> Result<()> {
        for (i, row) in self.rotation.iter().enumerate() {
            for (j, &x) in row.iter().enumerate() {
                finite(&format!("{field}.rotation[{i}][{j}]"), x)?;
            }
        }
        for (i, &x) in self.translation_mm.iter().enumerate() {
            finite(&format!("{field}.translation_mm[{i}]"), x)?;
        }
        let r = self.rotation();
        let err = (r.transpose() * r - Matrix3::identity()).abs().max();
        if err > ROTATION_TOL || (r.determinant() - 1.0).abs() > ROTATION_TOL {
            return Err(FeatureError::calib(
                format!("{field}.rotation"),
                format!("expected an orthonormal rotation with determinant +1 (RᵀR deviates by {err:.2e})"),
            ));
        }
        Ok(())
    }

    /// Applies the transform to a point.
    pub fn apply(&self, p: &Vec3) -> Vec3 {
        let t = &self.translation_mm;
        self.rotation() * p + Vec3::new(t[0], t[1], t[2])
    }
}

impl Calibration {
    /// Validates every field and normalises the plane normals.
    pub fn validate(&mut self) -> Result<()> {
        self.camera.validate()?;
        if let Some(s) = self.mm_per_px
            && !(finite("mm_per_px", s)? > 0.0)
        {
            return Err(FeatureError::calib("mm_per_px", format!("expected a scale > 0 mm/px, got {s}")));
        }
        for (i, plane) in self.laser_planes.iter_mut().enumerate() {
            plane.validate(i)?;
        }
        if let Some(t) = &self.tool_from_camera {
            t.validate("tool_from_camera")?;
        }
        Ok(())
    }

    /// The first light plane, which single-stripe sensors use.
    pub fn main_plane(&self) -> Result<&LaserPlane> {
        self.laser_planes
            .first()
            .ok_or_else(|| FeatureError::calib("laser_planes", "expected at least one laser plane for triangulation"))
    }

    /// Maps a camera-frame point to the tool frame, when a hand-eye result is known.
    pub fn to_tool(&self, p: &Vec3) -> Option<Vec3> {
        self.tool_from_camera.as_ref().map(|t| t.apply(p))
    }
}

/// Undistorted normalised coordinates of every pixel, computed once per
/// calibration so the per-frame path only interpolates.
#[derive(Debug, Clone)]
pub struct RayTable {
    width: usize,
    height: usize,
    xy: Vec<[f64; 2]>,
}

impl RayTable {
    /// Builds the table; fails if some pixel cannot be undistorted.
    pub fn new(camera: &Camera) -> Result<Self> {
        camera.validate()?;
        let (width, height) = (camera.width as usize, camera.height as usize);
        let too_large = || {
            FeatureError::calib(
                "camera.width",
                format!("a ray table for {width}x{height} px cannot be allocated on this machine"),
            )
        };
        let mut xy = Vec::new();
        xy.try_reserve_exact(width.checked_mul(height).ok_or_else(too_large)?).map_err(|_| too_large())?;
        for v in 0..height {
            for u in 0..width {
                let p = camera.normalized(u as f64, v as f64).ok_or_else(|| {
                    FeatureError::calib(
                        "camera.distortion",
                        format!("distortion cannot be inverted at pixel ({u}, {v}); check the coefficients"),
                    )
                })?;
                xy.push([p.0, p.1]);
            }
        }
        Ok(Self { width, height, xy })
    }

    /// Image width the table was built for.
    pub fn width(&self) -> usize {
        self.width
    }

    /// Image height the table was built for.
    pub fn height(&self) -> usize {
        self.height
    }

    /// The ray `(x, y, 1)` at a sub-pixel position, by bilinear interpolation;
    /// `None` outside the image.
    pub fn ray(&self, u: f64, v: f64) -> Option<Vec3> {
        if !(u >= 0.0 && v >= 0.0) {
            return None;
        }
        // Stripe centres sit on whole columns: interpolate along the column only.
        if u.fract() == 0.0 && v <= (self.height - 1) as f64 && (u as usize) < self.width {
            let (col, v0) = (u as usize, (v.floor() as usize).min(self.height.saturating_sub(2)));
            let fv = v - v0 as f64;
            let a = self.xy.get(v0 * self.width + col)?;
            let b = self.xy.get((v0 + 1).min(self.height - 1) * self.width + col)?;
            return Some(Vec3::new(a[0] + (b[0] - a[0]) * fv, a[1] + (b[1] - a[1]) * fv, 1.0));
        }
        let (w, h) = (self.width, self.height);
        let u0 = (u.floor() as usize).min(w.saturating_sub(2));
        let v0 = (v.floor() as usize).min(h.saturating_sub(2));
        if u > (w - 1) as f64 || v > (h - 1) as f64 {
            return None;
        }
        let (fu, fv) = (u - u0 as f64, v - v0 as f64);
        let at = |uu: usize, vv: usize| self.xy.get(vv * w + uu).copied();
        let (u1, v1) = ((u0 + 1).min(w - 1), (v0 + 1).min(h - 1));
        let (a, b, c, d) = (at(u0, v0)?, at(u1, v0)?, at(u0, v1)?, at(u1, v1)?);
        let lerp = |i: usize| (a[i] * (1.0 - fu) + b[i] * fu) * (1.0 - fv) + (c[i] * (1.0 - fu) + d[i] * fu) * fv;
        Some(Vec3::new(lerp(0), lerp(1), 1.0))
    }

    /// Triangulates a sub-pixel image point on a light plane.
    pub fn triangulate(&self, plane: &LaserPlane, u: f64, v: f64) -> Option<Vec3> {
        plane.intersect(&self.ray(u, v)?)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn camera(k: [f64; 5]) -> Camera {
        Camera { width: 640, height: 480, fx: 709.0, fy: 711.0, cx: 321.3, cy: 238.2, distortion: k.to_vec() }
    }

    fn rotation(ax: f64, ay: f64, az: f64) -> Matrix3<f64> {
        *nalgebra::Rotation3::from_euler_angles(ax, ay, az).matrix()
    }

    proptest! {
        // Project a point on the plane, back-project the pixel onto the same
        // plane: the same point within 1e-6 mm.
        #[test]
        fn triangulation_round_trips(
            k1 in -0.3f64..0.3, k2 in -0.1f64..0.1, p1 in -0.005f64..0.005, p2 in -0.005f64..0.005, k3 in -0.05f64..0.05,
            ax in -0.6f64..0.6, ay in -0.6f64..0.6, az in -3.0f64..3.0,
            d in 20.0f64..200.0, x in -0.4f64..0.4, y in -0.3f64..0.3,
        ) {
            let cam = camera([k1, k2, p1, p2, k3]);
            let n = rotation(ax, ay, az) * Vec3::new(0.0, -0.5, 0.866_025_4);
            let mut plane = LaserPlane { name: "main".into(), normal: [n.x, n.y, n.z], d_mm: d };
            plane.validate(0).map_err(|e| TestCaseError::fail(e.to_string()))?;
            let Some(p) = plane.intersect(&Vec3::new(x, y, 1.0)) else { return Ok(()) };
            let (u, v) = cam.project(&p).ok_or_else(|| TestCaseError::fail("behind camera"))?;
            let ray = cam.ray(u, v).ok_or_else(|| TestCaseError::fail("undistortion failed"))?;
            let q = plane.intersect(&ray).ok_or_else(|| TestCaseError::fail("no intersection"))?;
            prop_assert!((p - q).norm() < 1e-6, "p = {p}, q = {q}");
        }

        #[test]
        fn undistort_inverts_distort(k1 in -0.3f64..0.3, k2 in -0.1f64..0.1, p1 in -0.005f64..0.005,
                                     p2 in -0.005f64..0.005, x in -0.45f64..0.45, y in -0.35f64..0.35) {
            let cam = camera([k1, k2, p1, p2, 0.0]);
            let (xd, yd) = cam.distort(x, y);
            let (xu, yu) = cam.undistort(xd, yd).ok_or_else(|| TestCaseError::fail("no convergence"))?;
            prop_assert!((xu - x).abs() < 1e-10 && (yu - y).abs() < 1e-10);
        }
    }

    #[test]
    fn ray_table_matches_exact_rays() -> Result<()> {
        let cam = camera([-0.12, 0.03, 0.001, -0.0005, 0.0]);
        let table = RayTable::new(&cam)?;
        for &(u, v) in &[(0.0, 0.0), (100.25, 37.5), (320.0, 240.0), (639.0, 479.0), (500.7, 400.1)] {
            let exact = cam.ray(u, v).ok_or_else(|| FeatureError::param("u", "no ray"))?;
            let fast = table.ray(u, v).ok_or_else(|| FeatureError::param("u", "no ray"))?;
            // Bilinear interpolation between pixel centres: well below the
            // 1e-4 px a stripe centre is ever known to.
            assert!((exact - fast).norm() < 2e-7, "({u},{v}): {exact} vs {fast}");
        }
        assert!(table.ray(640.5, 10.0).is_none());
        Ok(())
    }

    #[test]
    fn oversized_images_are_refused_before_allocating() {
        // Before the limits, 4e9 × 480 asked for a 30 TB table and 100000²
        // for 160 GB (each an abort); with a larger height `width * height`
        // overflowed (a capacity-overflow panic).
        for (width, height, field) in
            [(4_000_000_000, 480, "camera.width"), (100_000, 100_000, "camera.width"), (640, 16_385, "camera.height")]
        {
            let cam = Camera { width, height, ..camera([0.0; 5]) };
            let e = RayTable::new(&cam).err().map(|e| e.to_string()).unwrap_or_default();
            assert!(e.contains(field) && e.contains("MAX_IMAGE_SIDE_PX") && e.contains("16384"), "{e}");
        }
        // Each side allowed, the whole too many pixels.
        let cam = Camera { width: 16_384, height: 8_192, ..camera([0.0; 5]) };
        let e = cam.validate().err().map(|e| e.to_string()).unwrap_or_default();
        assert!(e.contains("MAX_IMAGE_PIXELS") && e.contains("134217728 px"), "{e}");
        let cam = Camera { width: 8_192, height: 8_192, ..camera([0.0; 5]) };
        assert!(cam.validate().is_ok());
    }

    #[test]
    fn validation_names_the_field() {
        let mut c = Calibration {
            mm_per_px: None,
            camera: Camera { fx: 0.0, ..camera([0.0; 5]) },
            laser_planes: vec![],
            tool_from_camera: None,
        };
        let e = c.validate().map(|_| ()).err().map(|e| e.to_string()).unwrap_or_default();
        assert!(e.contains("camera.fx"), "{e}");

        c.camera.fx = f64::NAN;
        let e = c.validate().err().map(|e| e.to_string()).unwrap_or_default();
        assert!(e.contains("camera.fx") && e.contains("finite"), "{e}");

        c.camera.fx = 700.0;
        c.laser_planes.push(LaserPlane { name: "main".into(), normal: [0.0, -0.5, 0.8], d_mm: 0.0 });
        let e = c.validate().err().map(|e| e.to_string()).unwrap_or_default();
        assert!(e.contains("laser_planes[0].d_mm") && e.contains("camera centre"), "{e}");

        c.laser_planes[0].d_mm = 40.0;
        c.tool_from_camera = Some(RigidTransform {
            rotation: [[1.0, 0.1, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
            translation_mm: [0.0; 3],
        });
        let e = c.validate().err().map(|e| e.to_string()).unwrap_or_default();
        assert!(e.contains("tool_from_camera.rotation"), "{e}");

        c.tool_from_camera = Some(RigidTransform::identity());
        assert!(c.validate().is_ok());
        let n = c.laser_planes[0].normal();
        assert!((n.norm() - 1.0).abs() < 1e-12);
    }
}
