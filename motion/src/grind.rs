//! The grinding path over a reconstructed weld, after Ge et al., "A
//! Efficient System based on Model Segmentation for Weld Seam Grinding
//! Robot", §4.1–4.2: in the U direction (along the seam) a B-spline (Eq.
//! 5–7) through points spaced by the isometric method at a 15 mm step; in the
//! V direction (across it) passes spaced equidistantly by the grinding
//! wheel's width; the tool's orientation from the seam frame (Eq. 8–10).
//!
//! Steps: the seam's length `L` (first to last station) is cut into
//! `⌈L / u_step⌉` equal steps (so each is at most `u_step_mm`, 15 mm by
//! default); `⌈W / wheel⌉` passes (`W` the largest reconstructed width) sit
//! at offsets `(j − (passes − 1) / 2) · wheel` along the seam frame's `n`
//! from the crest line, at the crest's height (the first layer the wheel
//! takes off). Each pass is the cubic global interpolant
//! ([`crate::bspline`]) of its points at the U steps, so it is C2; the
//! crest itself (offset 0) is interpolated too, to measure how far the path
//! strays from the reconstructed crest between the steps.
//!
//! Waypoints: every pass is sampled at most [`GrindParams::sample_mm`] apart
//! along each U step, the U-step points marked as knots; each waypoint is a
//! robot pose `base_from_tool` of the wheel's TCP: `x` along the spline's
//! tangent (the travel), `z` into the work (`-m`, the seam frame's approach
//! interpolated between stations and made normal to `x`), `y = z × x`, with
//! KUKA's `A, B, C`. All passes run in the direction of the scan; the
//! controller links them.
//!
//! Contract: stations in scan order with increasing `s_mm`, at least two;
//! lengths in mm; a seam shorter than [`MIN_LENGTH_MM`], parameters out of
//! range or degenerate frames are errors.

use nalgebra::{Matrix3, Rotation3, Vector3};
use serde::Serialize;

use crate::bspline::{BSpline, CUBIC, Interpolant, Jumps};
use crate::reconstruct::Station;
use crate::seam_frame::{kuka_abc_deg, vec3};
use crate::{MotionError, Result};

/// The paper's U step, mm (§4.1: "set the step as 15mm").
pub const DEFAULT_U_STEP_MM: f64 = 15.0;
/// Default spacing of the written waypoints along a step, mm.
pub const DEFAULT_SAMPLE_MM: f64 = 1.0;
/// Shortest seam a path is planned for, mm.
pub const MIN_LENGTH_MM: f64 = 1e-3;
/// Most passes across the weld.
pub const MAX_PASSES: usize = 1000;
/// Most waypoints per pass.
pub const MAX_WAYPOINTS: usize = 1_000_000;
/// Samples per U step used to measure the crest deviation.
const DEVIATION_SAMPLES: usize = 64;

/// Parameters of the grinding path.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GrindParams {
    /// Largest step along the seam, mm. Default [`DEFAULT_U_STEP_MM`] (15, the paper's).
    pub u_step_mm: f64,
    /// The grinding wheel's width: the V step, mm. No default (the wheel's).
    pub wheel_width_mm: f64,
    /// Largest spacing of written waypoints, mm. Default [`DEFAULT_SAMPLE_MM`] (1).
    pub sample_mm: f64,
}

impl GrindParams {
    /// The paper's steps for a wheel of `wheel_width_mm`.
    pub fn for_wheel(wheel_width_mm: f64) -> Self {
        Self { u_step_mm: DEFAULT_U_STEP_MM, wheel_width_mm, sample_mm: DEFAULT_SAMPLE_MM }
    }

    /// Checks every parameter; the error names it.
    pub fn validate(&self) -> Result<()> {
        for (name, x) in
            [("u_step_mm", self.u_step_mm), ("wheel_width_mm", self.wheel_width_mm), ("sample_mm", self.sample_mm)]
        {
            if !(x > 0.0 && x.is_finite()) {
                return Err(MotionError::param(name, format!("{x} mm; expected a finite length > 0")));
            }
        }
        Ok(())
    }
}

/// One robot pose of the path.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Waypoint {
    /// The pass (0 = the one at the most negative offset).
    pub pass: usize,
    /// Its place in the pass.
    pub index: usize,
    /// Station along the seam, mm.
    pub s_mm: f64,
    /// Offset of the pass across the seam (along `n`), mm.
    pub offset_mm: f64,
    /// Whether it is a U-step point (interpolated exactly).
    pub knot: bool,
    /// The TCP, base frame (mm).
    pub position: [f64; 3],
    /// `base_from_tool` rotation, row-major.
    pub rotation: [[f64; 3]; 3],
    /// KUKA `A, B, C` of the rotation, degrees.
    pub abc_deg: [f64; 3],
}

/// The planned path and its checks.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct GrindPath {
    /// Passes across the weld.
    pub passes: usize,
    /// The U step used (`L / ⌈L / u_step⌉`), mm.
    pub u_step_mm: f64,
    /// U-step points per pass.
    pub steps_per_pass: usize,
    /// The V step (the wheel's width), mm.
    pub v_step_mm: f64,
    /// Offsets of the passes across the seam, mm.
    pub offsets_mm: Vec<f64>,
    /// Largest jumps of `C`, `C'`, `C''` at the interior knots, over all passes.
    pub jumps: Jumps,
    /// Largest distance of the crest spline from the reconstructed crest line, mm.
    pub crest_deviation_mm: f64,
    /// The robot poses, pass by pass.
    pub waypoints: Vec<Waypoint>,
}

/// Crest, across vector `n`, approach `m` and width at `s`, linearly
/// interpolated between stations (sorted by `s_mm`).
fn at_s(stations: &[Station], s: f64) -> (Vector3<f64>, Vector3<f64>, Vector3<f64>, f64) {
    let k = stations.partition_point(|st| st.s_mm < s).clamp(1, stations.len().saturating_sub(1).max(1));
    let (Some(a), Some(b)) = (stations.get(k - 1), stations.get(k).or(stations.get(k - 1))) else {
        return (Vector3::zeros(), Vector3::y(), Vector3::z(), 0.0);
    };
    let span = b.s_mm - a.s_mm;
    let f = if span > 0.0 { ((s - a.s_mm) / span).clamp(0.0, 1.0) } else { 0.0 };
    let lerp = |x: [f64; 3], y: [f64; 3]| vec3(x) * (1.0 - f) + vec3(y) * f;
    let n = lerp(a.frame.normal, b.frame.normal);
    let m = lerp(a.frame.approach, b.frame.approach);
    (
        lerp(a.crest, b.crest),
        n / n.norm().max(f64::MIN_POSITIVE),
        m / m.norm().max(f64::MIN_POSITIVE),
        a.width_mm * (1.0 - f) + b.width_mm * f,
    )
}

/// Distance from `p` to the polyline through `pts`.
fn polyline_distance(p: &Vector3<f64>, pts: &[Vector3<f64>]) -> f64 {
    let mut best = f64::INFINITY;
    for w in pts.windows(2) {
        let (a, b) = (w[0], w[1]);
        let ab = b - a;
        let len2 = ab.norm_squared();
        let t = if len2 > 0.0 { ((p - a).dot(&ab) / len2).clamp(0.0, 1.0) } else { 0.0 };
        best = best.min((a + ab * t - p).norm());
    }
    if pts.len() == 1 {
        best = pts.first().map_or(best, |a| (a - p).norm());
    }
    best
}

/// The tool rotation at a waypoint: `x` along the travel, `z = -m` made normal to it.
fn tool_rotation(tangent: &Vector3<f64>, m: &Vector3<f64>, what: &str) -> Result<Rotation3<f64>> {
    let x = tangent
        .try_normalize(1e-12)
        .ok_or_else(|| MotionError::input(what, "the path's tangent is zero (repeated stations)"))?;
    let z = (-(m - x * m.dot(&x)))
        .try_normalize(1e-9)
        .ok_or_else(|| MotionError::input(what, "the seam's approach vector is along the travel"))?;
    Ok(Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[x, z.cross(&x), z])))
}

/// Plans the grinding path over the stations of a reconstructed weld (module doc).
pub fn plan_grind(stations: &[Station], p: &GrindParams) -> Result<GrindPath> {
    p.validate()?;
    if stations.len() < 2 {
        return Err(MotionError::input("weld", format!("{} stations; a path needs at least 2", stations.len())));
    }
    if let Some(k) = stations.windows(2).position(|w| !(w[1].s_mm > w[0].s_mm)) {
        return Err(MotionError::input(
            format!("station {}", k + 1),
            "its s_mm does not increase; expected stations in scan order",
        ));
    }
    let (Some(first), Some(last)) = (stations.first(), stations.last()) else {
        return Err(MotionError::input("weld", "no stations"));
    };
    let length = last.s_mm - first.s_mm;
    if !(length >= MIN_LENGTH_MM) {
        return Err(MotionError::input("weld", format!("{length} mm long; expected at least {MIN_LENGTH_MM} mm")));
    }
    let steps = ((length / p.u_step_mm) - 1e-9).ceil().max(1.0) as usize;
    let u_step = length / steps as f64;
    let width = stations.iter().map(|st| st.width_mm).fold(0.0, f64::max);
    let passes = ((width / p.wheel_width_mm) - 1e-9).ceil().max(1.0) as usize;
    if passes > MAX_PASSES {
        return Err(MotionError::param(
            "wheel_width_mm",
            format!("{} mm gives {passes} passes over a {width:.2} mm weld; at most {MAX_PASSES}", p.wheel_width_mm),
        ));
    }
    let offsets: Vec<f64> = (0..passes).map(|j| (j as f64 - 0.5 * (passes as f64 - 1.0)) * p.wheel_width_mm).collect();
    let knots_s: Vec<f64> = (0..=steps).map(|k| first.s_mm + k as f64 * u_step).collect();
    let frames: Vec<_> = knots_s.iter().map(|&s| at_s(stations, s)).collect();
    // The crest spline and its deviation from the reconstructed crest.
    let crest_pts: Vec<Vector3<f64>> = frames.iter().map(|f| f.0).collect();
    let crest = BSpline::interpolate(&crest_pts, CUBIC)?;
    let line: Vec<Vector3<f64>> = stations.iter().map(|st| vec3(st.crest)).collect();
    let mut deviation = 0.0f64;
    for w in crest.params.windows(2) {
        for q in 0..DEVIATION_SAMPLES {
            let u = w[0] + (w[1] - w[0]) * q as f64 / DEVIATION_SAMPLES as f64;
            deviation = deviation.max(polyline_distance(&crest.curve.eval(u), &line));
        }
    }
    let mut jumps = Jumps::default();
    let mut waypoints = Vec::new();
    for (j, &off) in offsets.iter().enumerate() {
        let pts: Vec<Vector3<f64>> = frames.iter().map(|(c, n, _, _)| c + n * off).collect();
        let Interpolant { curve, params } = BSpline::interpolate(&pts, CUBIC)?;
        let jj = curve.continuity_jumps();
        jumps.position = jumps.position.max(jj.position);
        jumps.first = jumps.first.max(jj.first);
        jumps.second = jumps.second.max(jj.second);
        let d1 = curve.derivative();
        let mut index = 0;
        for (k, w) in params.windows(2).enumerate() {
            let (Some(a), Some(b)) = (pts.get(k), pts.get(k + 1)) else { continue };
            let sub = ((b - a).norm() / p.sample_mm).ceil().max(1.0) as usize;
            let last_step = k + 2 == params.len();
            for q in 0..=sub {
                if q == sub && !last_step {
                    break;
                }
                if waypoints.len() >= MAX_WAYPOINTS * passes {
                    return Err(MotionError::param(
                        "sample_mm",
                        format!("{} mm gives too many waypoints", p.sample_mm),
                    ));
                }
                let f = q as f64 / sub as f64;
                let u = w[0] + (w[1] - w[0]) * f;
                let s = knots_s.get(k).copied().unwrap_or(0.0) + u_step * f;
                let (_, _, m, _) = at_s(stations, s);
                let what = format!("pass {j} at s = {s:.3} mm");
                let r = tool_rotation(&d1.eval(u), &m, &what)?;
                let pos = if q == 0 {
                    *a
                } else if q == sub {
                    *b
                } else {
                    curve.eval(u)
                };
                let mm = r.matrix();
                waypoints.push(Waypoint {
                    pass: j,
                    index,
                    s_mm: s,
                    offset_mm: off,
                    knot: q == 0 || q == sub,
                    position: [pos.x, pos.y, pos.z],
                    rotation: [
                        [mm[(0, 0)], mm[(0, 1)], mm[(0, 2)]],
                        [mm[(1, 0)], mm[(1, 1)], mm[(1, 2)]],
                        [mm[(2, 0)], mm[(2, 1)], mm[(2, 2)]],
                    ],
                    abc_deg: kuka_abc_deg(&r),
                });
                index += 1;
            }
        }
    }
    Ok(GrindPath {
        passes,
        u_step_mm: u_step,
        steps_per_pass: steps + 1,
        v_step_mm: p.wheel_width_mm,
        offsets_mm: offsets,
        jumps,
        crest_deviation_mm: deviation,
        waypoints,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::seam_frame::SeamFrame;

    type TestResult = std::result::Result<(), Box<dyn std::error::Error>>;

    /// Stations every 0.5 mm along a circle of radius `r` in the x–z plane
    /// (a circumferential weld over a cylinder of axis y), crest 2 mm up.
    pub(crate) fn arc_stations(r: f64, n: usize, width: f64) -> Result<Vec<Station>> {
        (0..n)
            .map(|k| {
                let s = 0.5 * k as f64;
                let phi = std::f64::consts::FRAC_PI_2 - s / r;
                let radial = Vector3::new(phi.cos(), 0.0, phi.sin());
                let t = Vector3::new(phi.sin(), 0.0, -phi.cos());
                let c = radial * r;
                let frame = SeamFrame::new(c, t, Vector3::y(), radial)?;
                let crest = radial * (r + 2.0);
                let arr = |v: Vector3<f64>| [v.x, v.y, v.z];
                Ok(Station {
                    index: k,
                    s_mm: s,
                    frame,
                    angles: frame.angles(),
                    first_toe: arr(c - Vector3::y() * (0.5 * width)),
                    second_toe: arr(c + Vector3::y() * (0.5 * width)),
                    crest: arr(crest),
                    width_mm: width,
                    height_mm: 2.0,
                    width_raw_mm: width,
                    height_raw_mm: 2.0,
                })
            })
            .collect()
    }

    #[test]
    fn a_path_over_an_arc_follows_the_papers_steps_and_is_c2() -> TestResult {
        let st = arc_stations(300.0, 301, 11.0)?;
        let path = plan_grind(&st, &GrindParams::for_wheel(4.0))?;
        // 150 mm in 10 steps of 15 mm; 11 mm wide with a 4 mm wheel: 3 passes 4 mm apart.
        assert_eq!((path.passes, path.steps_per_pass), (3, 11));
        assert!((path.u_step_mm - 15.0).abs() < 1e-9);
        assert_eq!(path.offsets_mm, vec![-4.0, 0.0, 4.0]);
        assert!(path.jumps.position < 1e-9 && path.jumps.first < 1e-9 && path.jumps.second < 1e-9, "{:?}", path.jumps);
        assert!(path.crest_deviation_mm < 0.05, "{}", path.crest_deviation_mm);
        let knots: Vec<&Waypoint> = path.waypoints.iter().filter(|w| w.pass == 1 && w.knot).collect();
        assert_eq!(knots.len(), 11);
        for w in knots.windows(2) {
            // Chords of 15 mm of arc on a 302 mm radius.
            let d = (vec3(w[1].position) - vec3(w[0].position)).norm();
            assert!((d - 2.0 * 302.0 * (7.5 / 300.0f64).sin()).abs() < 1e-6, "{d}");
        }
        for w in &path.waypoints {
            let r = Rotation3::from_matrix_unchecked(Matrix3::from_row_slice(&w.rotation.concat()));
            // z into the work: along -radial, exactly normal to the cylinder.
            let p = vec3(w.position);
            let radial = Vector3::new(p.x, 0.0, p.z).normalize();
            assert!((r * Vector3::z() + radial).norm() < 1e-3, "{w:?}");
            assert!((r.matrix().determinant() - 1.0).abs() < 1e-9);
            assert!((p.y - w.offset_mm).abs() < 1e-6);
            assert!(((p.x * p.x + p.z * p.z).sqrt() - 302.0).abs() < 1e-3);
        }
        let mut gaps = path
            .waypoints
            .windows(2)
            .filter(|w| w[0].pass == w[1].pass)
            .map(|w| (vec3(w[1].position) - vec3(w[0].position)).norm());
        assert!(gaps.all(|g| g <= 1.0 + 1e-6));
        Ok(())
    }

    #[test]
    fn short_or_unordered_welds_and_bad_wheels_are_errors() -> TestResult {
        let st = arc_stations(300.0, 40, 10.0)?;
        assert!(plan_grind(&st, &GrindParams::for_wheel(0.0)).is_err_and(|e| e.to_string().contains("wheel_width_mm")));
        assert!(
            plan_grind(&st[..1], &GrindParams::for_wheel(5.0)).is_err_and(|e| e.to_string().contains("at least 2"))
        );
        let mut rev = st.clone();
        rev.swap(3, 4);
        assert!(plan_grind(&rev, &GrindParams::for_wheel(5.0)).is_err_and(|e| e.to_string().contains("station 4")));
        // 19.5 mm: two steps of 9.75 mm; the path still interpolates.
        let path = plan_grind(&st, &GrindParams::for_wheel(5.0))?;
        assert_eq!((path.steps_per_pass, path.passes), (3, 2));
        assert!((path.u_step_mm - 9.75).abs() < 1e-9);
        Ok(())
    }
}
