//! Laser-stripe captures of butt joints and weld beads, rendered by ray
//! casting a calibrated camera against a height field lit by a laser sheet.
//!
//! The sensor follows the LPG-vessel paper (papers/lpg-vessel-cnn-cruz2020.txt
//! §2): a camera about 72 mm from the wall, a field about 65 mm wide at
//! 640×480, the laser sheet at about 30° incidence, orthogonal to the joint.
//! The workpiece is a vessel wall of radius ≈ 150 mm (circumferential or
//! longitudinal seam). Each pixel's ray is intersected with the height field
//! (bisection), the hit point is lit by a Gaussian sheet of light, modulated
//! by reflectance and laser speckle, then the optics (vignetting, blur) and
//! the sensor (shot and read noise, 8-bit quantisation, saturation) are
//! applied. Shift 1 is a harder domain: another camera and calibration, camera
//! tilt, a wider and dimmer stripe, glare, spatter, stripe dropouts and JPEG.
//!
//! Beads are drawn from four cap families ([`CapFamily`]: parabolic,
//! circular, power-law, and smooth bells whose flanks run into the plate at
//! 5–10°), each zero exactly at its toes, so the truth's width is the
//! distance between the points where the added metal's thickness reaches
//! zero. At shift 1 the stripe also drops out over 1–3 mm at one or both
//! toes in about a third of the bead captures (a dull or shadowed toe).
//!
//! World frame: X across the weld (the stripe direction), Y along the weld,
//! heights h toward the camera; the nominal camera centre is at h = D above
//! the origin. Truth is computed from the noise-free model in the weld's
//! cross-section (the plane Y = const through the stripe at the crest).

use features::calib::Pose as RigidPose;
use features::camera::{Calibration, Camera, LaserPlane, RigidTransform, Vec3};
use nalgebra::{Rotation3, Vector3};
use rand::Rng;

use super::noise::{ValueNoise, gauss, gaussian_blur, speckle, uniform};

/// Bisection steps of the ray / height-field intersection (resolution ≈ 1e-7 mm).
const BISECTION_STEPS: usize = 28;
/// Half-height (mm) of the search bracket around the laser plane along each ray.
const BRACKET_MM: f64 = 6.0;
/// Rays whose sheet point is farther than this (mm, in height) from the surface
/// below it cannot be lit: the surface hit is then far outside the sheet.
const BAND_MM: f64 = 4.0;
/// Sheet intensity below this fraction of the peak is not rendered.
const SHEET_CUTOFF_SIGMAS: f64 = 5.0;
/// Full scale of the 8-bit sensor in digital numbers.
const FULL_SCALE_DN: f64 = 255.0;

/// The sensor of one simulated data set: camera, laser sheet and stand-off.
#[derive(Debug, Clone)]
pub struct Sensor {
    /// Calibrated camera (the truth the calibration file states).
    pub camera: Camera,
    /// Laser sheet in the camera frame.
    pub plane: LaserPlane,
    /// Nominal stand-off from the camera centre to the wall (mm).
    pub standoff_mm: f64,
}

impl Sensor {
    /// Draws a sensor: the paper's at shift 0, another camera and calibration at shift 1.
    pub fn draw<R: Rng>(rng: &mut R, shift: u8) -> Self {
        let hard = shift > 0;
        let (width, height) = if hard {
            match rng.random_range(0..3) {
                0 => (640u32, 480u32),
                1 => (752, 480),
                _ => (800, 600),
            }
        } else {
            (640, 480)
        };
        let standoff_mm = if hard { uniform(rng, 64.0, 82.0) } else { uniform(rng, 70.0, 74.0) };
        let field_mm = if hard { uniform(rng, 55.0, 75.0) } else { uniform(rng, 63.0, 67.0) };
        let f = f64::from(width) * standoff_mm / field_mm;
        let k1 = if hard { uniform(rng, -0.25, 0.05) } else { uniform(rng, -0.12, 0.02) };
        let camera = Camera {
            width,
            height,
            fx: f * uniform(rng, 0.995, 1.005),
            fy: f * uniform(rng, 0.995, 1.005),
            cx: (f64::from(width) - 1.0) / 2.0 + uniform(rng, -6.0, 6.0),
            cy: (f64::from(height) - 1.0) / 2.0 + uniform(rng, -6.0, 6.0),
            distortion: vec![k1, uniform(rng, -0.05, 0.05), uniform(rng, -1e-3, 1e-3), uniform(rng, -1e-3, 1e-3), 0.0],
        };
        let incidence = if hard { uniform(rng, 24.0, 38.0) } else { uniform(rng, 29.0, 31.0) }.to_radians();
        let roll = if hard { uniform(rng, -3.0, 3.0) } else { uniform(rng, -0.5, 0.5) }.to_radians();
        // The sheet crosses the optical axis near the wall, a little off-centre.
        let through = Vec3::new(0.0, uniform(rng, -2.0, 2.0), standoff_mm);
        let plane = sheet(incidence, roll, &through);
        Self { camera, plane, standoff_mm }
    }

    /// The calibration file of this sensor.
    pub fn calibration(&self) -> Calibration {
        Calibration {
            mm_per_px: Some(self.standoff_mm / self.camera.fx),
            camera: self.camera.clone(),
            laser_planes: vec![self.plane.clone()],
            tool_from_camera: None,
        }
    }
}

/// How the vessel wall curves under the sensor.
#[derive(Debug, Clone, Copy)]
pub struct Wall {
    /// Radius (mm).
    pub radius_mm: f64,
    /// True: circumferential seam (the wall curves along the weld, Y); false:
    /// longitudinal seam (the wall curves across it, along X).
    pub curves_along_weld: bool,
    /// Position of the crown of the curve across the weld (mm).
    pub crown_x_mm: f64,
}

impl Wall {
    fn draw<R: Rng>(rng: &mut R) -> Self {
        Self {
            radius_mm: uniform(rng, 140.0, 160.0),
            curves_along_weld: rng.random::<f64>() < 0.7,
            crown_x_mm: uniform(rng, -8.0, 8.0),
        }
    }

    /// Height of the bare wall at `(x, y)`.
    pub fn height_at(&self, x: f64, y: f64) -> f64 {
        self.height(x, y)
    }

    fn height(&self, x: f64, y: f64) -> f64 {
        let t = if self.curves_along_weld { y } else { x - self.crown_x_mm };
        let r = self.radius_mm;
        -(r - (r * r - t * t).max(0.0).sqrt())
    }
}

/// A butt joint before welding: two plates with a signed step and a gap.
#[derive(Debug, Clone)]
pub struct JointScene {
    /// The wall.
    pub wall: Wall,
    /// Joint centre across the weld (mm).
    pub joint_x_mm: f64,
    /// Root opening between the plate faces (mm).
    pub gap_mm: f64,
    /// Right plate minus left plate height (mm); positive: right is higher.
    pub misalignment_mm: f64,
    /// Edge rounding radii of the left and right plate (mm).
    pub edge_radius_mm: [f64; 2],
    /// Laser reflectance of the two plates.
    pub reflectance: [f64; 2],
}

/// The shape family of a bead's cap: the thickness of the added metal
/// across the bead, `h · shape(ξ)` with `ξ` −1 at the left toe, 0 at the
/// centre, +1 at the right toe. Every family is zero at `|ξ| = 1` and only
/// there: the toes are where the cap's thickness reaches zero.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CapFamily {
    /// `1 − ξ²`.
    Parabolic,
    /// A circular arc through both toes with sagitta `h` (per side, with that
    /// side's half-width).
    Circular,
    /// `1 − |ξ|^p`, `p` = [`BeadScene::exponent`] (1.6–3.2).
    PowerLaw,
    /// A smooth bell (a Gaussian of width [`BeadScene::bell_sigma`] in `ξ`,
    /// truncated and rescaled to run from 1 at the centre to 0 at the toes),
    /// whose flanks run into the plate at a shallow angle (5–10°, drawn), with
    /// long convex skirts; its toes are far outside where it falls to a third
    /// of its height.
    Bell,
}

impl CapFamily {
    /// The four families, in the order [`CapFamily::index`] numbers them.
    pub const ALL: [CapFamily; 4] = [Self::Parabolic, Self::Circular, Self::PowerLaw, Self::Bell];

    /// `parabolic`, `circular`, `power-law` or `bell`.
    pub fn as_str(&self) -> &'static str {
        match self {
            Self::Parabolic => "parabolic",
            Self::Circular => "circular",
            Self::PowerLaw => "power-law",
            Self::Bell => "bell",
        }
    }

    /// Position in [`CapFamily::ALL`].
    pub fn index(&self) -> usize {
        match self {
            Self::Parabolic => 0,
            Self::Circular => 1,
            Self::PowerLaw => 2,
            Self::Bell => 3,
        }
    }
}

/// Toe angles (degrees) of the bell family's flanks where they meet the plate.
const BELL_TOE_ANGLE_DEG: [f64; 2] = [5.0, 10.0];
/// Range of the bell's Gaussian width in `ξ` (narrower is a peakier bell with longer skirts).
const BELL_SIGMA_RANGE: [f64; 2] = [0.25, 0.9];
/// Chance, at shift 1, that the stripe drops out at a toe (one or both).
const TOE_DROPOUT_CHANCE: f64 = 0.35;
/// Widths (mm) of a stripe dropout at a toe, across the weld.
const TOE_DROPOUT_MM: [f64; 2] = [1.0, 3.0];
/// Laser reflectance factor inside a toe dropout (the stripe is gone).
const TOE_DROPOUT_FACTOR: [f64; 2] = [0.0, 0.08];

/// Slope `−shape'(1)` of the truncated Gaussian bell of width `sigma` at its toe.
fn bell_toe_slope(sigma: f64) -> f64 {
    let e = (-0.5 / (sigma * sigma)).exp();
    e / (sigma * sigma * (1.0 - e))
}

/// The bell's width whose toe slope (in `ξ`) is `slope`, by bisection
/// (the slope grows with the width, toward 2, the parabola's), clamped to
/// [`BELL_SIGMA_RANGE`].
fn bell_sigma_for_slope(slope: f64) -> f64 {
    let [mut lo, mut hi] = BELL_SIGMA_RANGE;
    if bell_toe_slope(hi) <= slope {
        return hi;
    }
    if bell_toe_slope(lo) >= slope {
        return lo;
    }
    for _ in 0..60 {
        let mid = 0.5 * (lo + hi);
        if bell_toe_slope(mid) < slope {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    0.5 * (lo + hi)
}

/// A finished weld bead: a cap between two toes on the (possibly stepped) wall.
#[derive(Debug, Clone)]
pub struct BeadScene {
    /// Shape family of the cap.
    pub family: CapFamily,
    /// Width σ (in `ξ`) of the [`CapFamily::Bell`] cap's Gaussian.
    pub bell_sigma: f64,
    /// Stripe dropouts at the toes, `(start, end, factor)` in mm across the
    /// weld relative to the left (index 0) or right toe, and the laser
    /// reflectance factor inside: the stripe is missing over 1–3 mm there
    /// (a dull or shadowed toe, as another sensor sees it).
    pub toe_dropouts: [Option<[f64; 3]>; 2],
    /// The wall.
    pub wall: Wall,
    /// Bead centre across the weld at Y = 0 (mm).
    pub centre_x_mm: f64,
    /// Half-widths left and right of the centre (mm).
    pub half_width_mm: [f64; 2],
    /// Nominal cap height (mm).
    pub height_mm: f64,
    /// Shape exponent p of the cap 1 − |ξ|^p (2 is a parabola).
    pub exponent: f64,
    /// Skew of the crown, `1 + skew · ξ`.
    pub skew: f64,
    /// Ripple amplitude (relative), wavelength (mm) and phase.
    pub ripple: [f64; 3],
    /// Meander of the bead centre along the weld: amplitude (mm), wavelength (mm), phase.
    pub meander: [f64; 3],
    /// Right plate minus left plate height under the bead (mm).
    pub plate_step_mm: f64,
    /// Laser reflectance of plate and bead.
    pub reflectance: [f64; 2],
}

/// A height field lit by the laser.
pub trait Surface: Sync {
    /// Height (mm, toward the camera) at `(x, y)`, or `None` over a hole.
    fn height(&self, x: f64, y: f64) -> Option<f64>;
    /// Laser reflectance at `(x, y)` (about 1).
    fn reflectance(&self, x: f64, y: f64) -> f64;
}

impl JointScene {
    /// Draws a joint; |misalignment| up to 2.5 mm either way.
    pub fn draw<R: Rng>(rng: &mut R, shift: u8) -> Self {
        let gap_mm = if rng.random::<f64>() < 0.15 { 0.0 } else { uniform(rng, 0.1, 2.0) };
        Self {
            wall: Wall::draw(rng),
            joint_x_mm: uniform(rng, -10.0, 10.0),
            gap_mm,
            misalignment_mm: uniform(rng, -2.5, 2.5),
            edge_radius_mm: [uniform(rng, 0.05, 0.3), uniform(rng, 0.05, 0.3)],
            reflectance: if shift > 0 {
                [uniform(rng, 0.5, 1.2), uniform(rng, 0.5, 1.2)]
            } else {
                [uniform(rng, 0.8, 1.1), uniform(rng, 0.8, 1.1)]
            },
        }
    }

    /// The paper's label for a misalignment: aligned below 1.0 mm.
    pub fn label(&self) -> &'static str {
        if self.misalignment_mm.abs() < 1.0 { "aligned" } else { "misaligned" }
    }
}

fn edge_drop(dist: f64, r: f64) -> f64 {
    if dist >= r {
        0.0
    } else {
        let t = r - dist;
        r - (r * r - t * t).max(0.0).sqrt()
    }
}

impl Surface for JointScene {
    fn height(&self, x: f64, y: f64) -> Option<f64> {
        let base = self.wall.height(x, y);
        let half = self.gap_mm / 2.0;
        let (left_edge, right_edge) = (self.joint_x_mm - half, self.joint_x_mm + half);
        if x <= left_edge {
            Some(base - self.misalignment_mm / 2.0 - edge_drop(left_edge - x, self.edge_radius_mm[0]))
        } else if x >= right_edge && (self.gap_mm > 0.0 || x > left_edge) {
            Some(base + self.misalignment_mm / 2.0 - edge_drop(x - right_edge, self.edge_radius_mm[1]))
        } else {
            None
        }
    }

    fn reflectance(&self, x: f64, _y: f64) -> f64 {
        if x < self.joint_x_mm { self.reflectance[0] } else { self.reflectance[1] }
    }
}

impl BeadScene {
    /// Draws a bead: widths 6–10 mm, heights 0.4–1.9 mm, so that the paper's
    /// accept / warn / reject limits are all exercised.
    /// The cap family is drawn uniformly from [`CapFamily::ALL`]; at shift 1
    /// the stripe drops out at one or both toes in [`TOE_DROPOUT_CHANCE`] of
    /// the captures.
    pub fn draw<R: Rng>(rng: &mut R, shift: u8) -> Self {
        let family = CapFamily::ALL.get(rng.random_range(0..CapFamily::ALL.len())).copied();
        Self::draw_family(rng, shift, family.unwrap_or(CapFamily::PowerLaw))
    }

    /// [`BeadScene::draw`] with the cap family given.
    pub fn draw_family<R: Rng>(rng: &mut R, shift: u8, family: CapFamily) -> Self {
        let width = uniform(rng, 6.0, 10.0);
        let asym = uniform(rng, -0.12, 0.12);
        let plate_step = if shift > 0 { uniform(rng, -0.4, 0.4) } else { uniform(rng, -0.2, 0.2) };
        let height_mm = uniform(rng, 0.4, 1.9);
        let drawn_exponent = uniform(rng, 1.6, 3.2);
        let exponent = if family == CapFamily::Parabolic { 2.0 } else { drawn_exponent };
        // The bell's width that gives its flanks the drawn toe angle.
        let toe_angle = uniform(rng, BELL_TOE_ANGLE_DEG[0], BELL_TOE_ANGLE_DEG[1]).to_radians();
        let bell_sigma = bell_sigma_for_slope(toe_angle.tan() * width / 2.0 / height_mm);
        let mut toe_dropouts = [None, None];
        if shift > 0 && rng.random::<f64>() < TOE_DROPOUT_CHANCE {
            let which = rng.random_range(0..3usize);
            for (k, slot) in toe_dropouts.iter_mut().enumerate() {
                let len = uniform(rng, TOE_DROPOUT_MM[0], TOE_DROPOUT_MM[1]);
                // The part of the gap on the plate's side of the toe.
                let outside = len * uniform(rng, 0.2, 0.8);
                let factor = uniform(rng, TOE_DROPOUT_FACTOR[0], TOE_DROPOUT_FACTOR[1]);
                if which == 2 || which == k {
                    // Left toe: the plate is at smaller x; right toe: larger.
                    *slot =
                        Some(if k == 0 { [-outside, len - outside, factor] } else { [outside - len, outside, factor] });
                }
            }
        }
        Self {
            family,
            bell_sigma,
            toe_dropouts,
            wall: Wall::draw(rng),
            centre_x_mm: uniform(rng, -8.0, 8.0),
            half_width_mm: [width / 2.0 * (1.0 + asym), width / 2.0 * (1.0 - asym)],
            height_mm,
            exponent,
            skew: uniform(rng, -0.15, 0.15),
            ripple: [uniform(rng, 0.0, 0.03), uniform(rng, 3.0, 6.0), uniform(rng, 0.0, std::f64::consts::TAU)],
            meander: [uniform(rng, 0.0, 0.3), uniform(rng, 15.0, 40.0), uniform(rng, 0.0, std::f64::consts::TAU)],
            plate_step_mm: plate_step,
            reflectance: [uniform(rng, 0.8, 1.1), uniform(rng, 0.6, 1.3)],
        }
    }

    fn centre(&self, y: f64) -> f64 {
        let [a, l, p] = self.meander;
        self.centre_x_mm + a * (std::f64::consts::TAU * y / l + p).sin()
    }

    /// The toes (x) of the section at `y`.
    pub fn toes(&self, y: f64) -> [f64; 2] {
        let c = self.centre(y);
        [c - self.half_width_mm[0], c + self.half_width_mm[1]]
    }

    fn cap(&self, x: f64, y: f64) -> f64 {
        let c = self.centre(y);
        let xi = if x < c { (x - c) / self.half_width_mm[0] } else { (x - c) / self.half_width_mm[1] };
        if xi.abs() >= 1.0 {
            return 0.0;
        }
        let [a, l, p] = self.ripple;
        let h = self.height_mm * (1.0 + a * (std::f64::consts::TAU * y / l + p).sin());
        h * self.shape(xi, if x < c { self.half_width_mm[0] } else { self.half_width_mm[1] }, h)
            * (1.0 + self.skew * xi)
    }

    /// The cap's thickness over its height at `ξ` (|ξ| < 1), on a side of
    /// half-width `half` (mm) and height `h` (mm).
    fn shape(&self, xi: f64, half: f64, h: f64) -> f64 {
        let a = xi.abs();
        match self.family {
            CapFamily::Parabolic | CapFamily::PowerLaw => 1.0 - a.powf(self.exponent),
            CapFamily::Circular => {
                // Radius of the arc through the toe with sagitta h.
                let r = (half * half + h * h) / (2.0 * h.max(1e-9));
                let x = a * half;
                (((r * r - x * x).max(0.0)).sqrt() - (r - h)) / h.max(1e-9)
            }
            CapFamily::Bell => {
                let s2 = self.bell_sigma * self.bell_sigma;
                let e1 = (-0.5 / s2).exp();
                ((-0.5 * a * a / s2).exp() - e1) / (1.0 - e1)
            }
        }
    }

    fn plate_level(&self, x: f64, y: f64) -> f64 {
        let [l, r] = self.toes(y);
        if x <= l {
            0.0
        } else if x >= r {
            self.plate_step_mm
        } else {
            self.plate_step_mm * (x - l) / (r - l)
        }
    }

    /// Width and height of the section at `y`, by FORMATS.md's definition,
    /// and the crest x: returns `(width, height, toes [(x, h); 2], crest_x)`.
    pub fn section_truth(&self, y: f64) -> (f64, f64, [[f64; 2]; 2], f64) {
        let [xl, xr] = self.toes(y);
        let hl = self.height(xl, y).unwrap_or(0.0);
        let hr = self.height(xr, y).unwrap_or(0.0);
        let (dx, dh) = (xr - xl, hr - hl);
        let len = (dx * dx + dh * dh).sqrt();
        let steps = ((xr - xl) / 0.001).ceil().max(1.0) as usize;
        let (mut best, mut crest) = (0.0, (xl + xr) / 2.0);
        for i in 0..=steps {
            let x = xl + (xr - xl) * i as f64 / steps as f64;
            let h = self.height(x, y).unwrap_or(0.0);
            // Perpendicular distance above the chord.
            let dist = (dx * (h - hl) - dh * (x - xl)) / len;
            if dist > best {
                best = dist;
                crest = x;
            }
        }
        (len, best, [[xl, hl], [xr, hr]], crest)
    }
}

impl Surface for BeadScene {
    fn height(&self, x: f64, y: f64) -> Option<f64> {
        Some(self.wall.height(x, y) + self.plate_level(x, y) + self.cap(x, y))
    }

    fn reflectance(&self, x: f64, y: f64) -> f64 {
        let [l, r] = self.toes(y);
        let base = if x > l && x < r { self.reflectance[1] } else { self.reflectance[0] };
        let dropout = self
            .toe_dropouts
            .iter()
            .zip([l, r])
            .find_map(|(d, toe)| d.filter(|[a, b, _]| x - toe >= *a && x - toe <= *b).map(|[_, _, f]| f));
        base * dropout.unwrap_or(1.0)
    }
}

/// The laser sheet `main` of a simulated sensor: its normal tilted from the
/// camera's −y axis toward +z by `incidence` (radians), rolled about the
/// optical axis by `roll` (radians), through the point `through` (camera frame, mm).
pub(crate) fn sheet(incidence: f64, roll: f64, through: &Vec3) -> LaserPlane {
    let n0 = Vector3::new(0.0, -incidence.cos(), incidence.sin());
    let n = Rotation3::from_axis_angle(&Vector3::z_axis(), roll) * n0;
    LaserPlane { name: "main".into(), normal: [n.x, n.y, n.z], d_mm: n.dot(through) }
}

/// Noise of a recorded robot pose: σ of the rotation about each axis (degrees).
pub const ROBOT_POSE_NOISE_DEG: f64 = 0.05;
/// Noise of a recorded robot pose: σ of the translation along each axis (mm).
pub const ROBOT_POSE_NOISE_MM: f64 = 0.05;

/// The hand-eye transform of the simulated stripe sensors, written as the
/// calibration's `tool_from_camera`: the camera 180 mm below the flange and
/// 40 mm off its axis, turned a quarter about it (a plausible mount; any
/// rigid transform would do).
pub fn sensor_tool_from_camera() -> RigidTransform {
    RigidTransform {
        rotation: [[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]],
        translation_mm: [0.0, 40.0, 180.0],
    }
}

/// Per-capture pose of the camera relative to the wall.
#[derive(Debug, Clone)]
pub struct Pose {
    /// World → nominal camera rotation, applied after the nominal axes swap.
    pub tilt: Rotation3<f64>,
    /// Height of the camera centre above the wall origin (mm).
    pub standoff_mm: f64,
}

impl Pose {
    /// Draws a pose: nearly square to the wall at shift 0, tilted at shift 1.
    pub fn draw<R: Rng>(rng: &mut R, sensor: &Sensor, shift: u8) -> Self {
        let (ax, ay, az) = if shift > 0 { (3.0, 8.0, 4.0) } else { (0.5, 1.0, 1.0) };
        let tilt = Rotation3::from_euler_angles(
            uniform(rng, -ax, ax).to_radians(),
            uniform(rng, -ay, ay).to_radians(),
            uniform(rng, -az, az).to_radians(),
        );
        let standoff_mm =
            sensor.standoff_mm + if shift > 0 { uniform(rng, -2.0, 2.0) } else { uniform(rng, -0.5, 0.5) };
        Self { tilt, standoff_mm }
    }

    /// Camera-frame point of a world point `(x, y, h)`.
    pub fn to_camera(&self, x: f64, y: f64, h: f64) -> Vec3 {
        self.tilt * Vec3::new(x, -y, self.standoff_mm - h)
    }

    /// The camera in the wall's frame (`x` across the weld, `y` along it, `h`
    /// up): `X_wall = R · X_cam + t`, the inverse of [`Pose::to_camera`].
    pub fn wall_from_camera(&self) -> RigidPose {
        let flip = Rotation3::from_matrix_unchecked(nalgebra::Matrix3::from_diagonal(&Vector3::new(1.0, -1.0, -1.0)));
        RigidPose { rotation: flip * self.tilt.inverse(), translation: Vector3::new(0.0, 0.0, self.standoff_mm) }
    }

    /// The `robot_pose` a capture records: the mount's `base_from_tool`, the
    /// base being the wall's frame (the weld along +y) and the camera on the
    /// tool by [`SENSOR_TOOL_FROM_CAMERA`], as the robot reports it: the true
    /// pose turned by a random rotation of [`ROBOT_POSE_NOISE_DEG`] (σ, about
    /// each axis) and moved by [`ROBOT_POSE_NOISE_MM`] (σ, each axis).
    pub fn recorded_robot_pose<R: Rng>(&self, rng: &mut R) -> RigidTransform {
        let camera_from_tool = RigidPose::from_rigid(&sensor_tool_from_camera()).inverse();
        let truth = self.wall_from_camera().compose(&camera_from_tool);
        let sd = ROBOT_POSE_NOISE_DEG.to_radians();
        let turn = Rotation3::from_scaled_axis(Vector3::new(gauss(rng), gauss(rng), gauss(rng)) * sd);
        let shift = Vector3::new(gauss(rng), gauss(rng), gauss(rng)) * ROBOT_POSE_NOISE_MM;
        RigidPose { rotation: turn * truth.rotation, translation: truth.translation + shift }.to_rigid()
    }

    /// World `(x, y, h)` of the camera-frame point `s · ray`.
    fn to_world(&self, p: &Vec3) -> [f64; 3] {
        let n = self.tilt.inverse() * p;
        [n.x, -n.y, self.standoff_mm - n.z]
    }
}

/// Imaging conditions of one capture.
#[derive(Debug, Clone)]
pub struct Conditions {
    /// Laser sheet thickness σ (mm).
    pub sheet_sigma_mm: f64,
    /// Stripe peak on a reflectance-1 surface (DN).
    pub stripe_peak_dn: f64,
    /// Ambient level of the steel (DN).
    pub ambient_dn: f64,
    /// Speckle contrast (0: none, 1: fully developed).
    pub speckle_contrast: f64,
    /// Speckle grain (px).
    pub speckle_grain_px: f64,
    /// Optical blur σ (px).
    pub blur_px: f64,
    /// Vignetting strength at the corners.
    pub vignetting: f64,
    /// Shot-noise gain (variance per DN) and read noise σ (DN).
    pub noise: [f64; 2],
    /// Glare blobs `(u, v, sigma_px, peak_dn)`.
    pub glare: Vec<[f64; 4]>,
    /// Spatter dots and streaks `(u0, v0, u1, v1, radius_px, peak_dn)`.
    pub spatter: Vec<[f64; 6]>,
    /// Stripe dropouts along X: `(x0, x1, reflectance factor)`.
    pub dropouts: Vec<[f64; 3]>,
    /// JPEG quality when the capture is stored as JPEG.
    pub jpeg_quality: Option<u8>,
    /// Seed of the texture fields.
    pub texture_seed: u64,
    /// Steel texture and scratches in the ambient image (false: uniform steel).
    pub texture: bool,
}

impl Conditions {
    /// Draws conditions for an image of `width × height`.
    pub fn draw<R: Rng>(rng: &mut R, shift: u8, width: usize, height: usize) -> Self {
        let hard = shift > 0;
        let (w, h) = (width as f64, height as f64);
        let mut glare = Vec::new();
        let mut spatter = Vec::new();
        let mut dropouts = Vec::new();
        if hard {
            for _ in 0..rng.random_range(0..=3) {
                glare.push([
                    uniform(rng, 0.0, w),
                    uniform(rng, 0.2 * h, 0.8 * h),
                    uniform(rng, 8.0, 60.0),
                    uniform(rng, 40.0, 300.0),
                ]);
            }
            for _ in 0..rng.random_range(3..30) {
                let (u, v) = (uniform(rng, 0.0, w), uniform(rng, 0.0, h));
                let streak = rng.random::<f64>() < 0.3;
                let (du, dv) = if streak { (uniform(rng, -25.0, 25.0), uniform(rng, -25.0, 25.0)) } else { (0.0, 0.0) };
                spatter.push([u, v, u + du, v + dv, uniform(rng, 0.6, 2.5), uniform(rng, 80.0, 255.0)]);
            }
            for _ in 0..rng.random_range(0..=3) {
                let x0 = uniform(rng, -30.0, 30.0);
                dropouts.push([x0, x0 + uniform(rng, 0.4, 2.5), uniform(rng, 0.03, 0.3)]);
            }
        }
        Self {
            sheet_sigma_mm: if hard { uniform(rng, 0.16, 0.3) } else { uniform(rng, 0.09, 0.14) },
            stripe_peak_dn: if hard { uniform(rng, 70.0, 170.0) } else { uniform(rng, 160.0, 260.0) },
            ambient_dn: if hard { uniform(rng, 10.0, 45.0) } else { uniform(rng, 8.0, 30.0) },
            speckle_contrast: if hard { uniform(rng, 0.4, 0.85) } else { uniform(rng, 0.25, 0.55) },
            speckle_grain_px: uniform(rng, 0.6, 1.2),
            blur_px: if hard { uniform(rng, 0.7, 1.7) } else { uniform(rng, 0.5, 1.0) },
            vignetting: uniform(rng, 0.05, 0.35),
            noise: if hard {
                [uniform(rng, 0.1, 0.4), uniform(rng, 1.0, 3.0)]
            } else {
                [uniform(rng, 0.05, 0.2), uniform(rng, 0.5, 1.5)]
            },
            glare,
            spatter,
            dropouts,
            jpeg_quality: hard.then(|| rng.random_range(55..=85)),
            texture_seed: rng.random(),
            texture: true,
        }
    }
}

/// A rendered capture: 8-bit pixels (full scale 255) in a f32 buffer.
#[derive(Debug, Clone)]
pub struct Render {
    /// Width in pixels.
    pub width: usize,
    /// Height in pixels.
    pub height: usize,
    /// Row-major DN values, already quantised to integers in 0..=255.
    pub dn: Vec<u8>,
}

/// Ambient factor of the steel when its texture is switched off (about the textured mean).
const UNIFORM_STEEL: f64 = 0.9;

/// Renders one capture of `surface` seen by `sensor` at `pose`.
pub fn render<R: Rng>(rng: &mut R, surface: &dyn Surface, sensor: &Sensor, pose: &Pose, cond: &Conditions) -> Render {
    let cam = &sensor.camera;
    let (w, h) = (cam.width as usize, cam.height as usize);
    let plane = &sensor.plane;
    let n = plane.normal();
    let texture = ValueNoise::new(cond.texture_seed);
    let scratches = ValueNoise::new(cond.texture_seed ^ 0xABCD);
    let speck = speckle(rng, w, h, cond.speckle_grain_px);
    let mut img = vec![0.0f32; w * h];
    let diag2 = ((w * w + h * h) as f64) / 4.0;
    for v in 0..h {
        for u in 0..w {
            let Some(ray) = cam.ray(u as f64, v as f64) else {
                continue;
            };
            // Ambient: the steel seen where the ray meets the nominal wall.
            let nominal = ray * (pose.standoff_mm / (pose.tilt.inverse() * ray).z.max(1e-6));
            let [x0, y0, _] = pose.to_world(&nominal);
            let hole = surface.height(x0, y0).is_none();
            let tex = if cond.texture {
                0.6 + 0.5 * texture.fractal(x0 * 0.6, y0 * 0.6, 3) + 0.25 * scratches.at(x0 * 0.2, y0 * 8.0)
            } else {
                UNIFORM_STEEL
            };
            let mut value =
                if hole { 0.1 * cond.ambient_dn } else { cond.ambient_dn * tex * surface.reflectance(x0, y0).min(1.2) };
            // Laser: intersect the ray with the height field near the sheet.
            let denom = n.dot(&ray);
            if denom.abs() > 1e-9 {
                let sq = plane.d_mm / denom;
                let [xq, yq, hq] = pose.to_world(&(ray * sq));
                let near = surface.height(xq, yq).is_none_or(|hs| (hq - hs).abs() < BAND_MM);
                if sq > 0.0
                    && near
                    && let Some(p) = hit(surface, pose, &ray, sq)
                {
                    let dist = plane.distance(&p);
                    let sigma = cond.sheet_sigma_mm;
                    if dist.abs() < SHEET_CUTOFF_SIGMAS * sigma {
                        let [xw, yw, _] = pose.to_world(&p);
                        let mut refl = surface.reflectance(xw, yw);
                        for d in &cond.dropouts {
                            if xw >= d[0] && xw <= d[1] {
                                refl *= d[2];
                            }
                        }
                        let s = f64::from(speck[v * w + u]);
                        let speckled = 1.0 - cond.speckle_contrast + cond.speckle_contrast * s;
                        let sheet = (-dist * dist / (2.0 * sigma * sigma)).exp();
                        value += cond.stripe_peak_dn * refl * sheet * speckled;
                    }
                }
            }
            let (du, dv) = (u as f64 - cam.cx, v as f64 - cam.cy);
            let vig = 1.0 - cond.vignetting * (du * du + dv * dv) / diag2;
            img[v * w + u] = (value * vig) as f32;
        }
    }
    add_glare_and_spatter(&mut img, w, h, cond);
    gaussian_blur(&mut img, w, h, cond.blur_px);
    let dn = img
        .iter()
        .map(|&x| {
            let x = f64::from(x).max(0.0);
            let noisy = x + gauss(rng) * (cond.noise[0] * x + cond.noise[1] * cond.noise[1]).sqrt();
            noisy.round().clamp(0.0, FULL_SCALE_DN) as u8
        })
        .collect();
    Render { width: w, height: h, dn }
}

/// The first crossing of the ray `s · ray` with the surface within the bracket
/// around `s_sheet`, in camera coordinates.
fn hit(surface: &dyn Surface, pose: &Pose, ray: &Vec3, s_sheet: f64) -> Option<Vec3> {
    let above = |s: f64| {
        let [x, y, hr] = pose.to_world(&(ray * s));
        surface.height(x, y).is_none_or(|hs| hr > hs)
    };
    let dz = (pose.tilt.inverse() * ray).z.max(1e-6);
    let (mut lo, mut hi) = ((s_sheet - BRACKET_MM / dz).max(1e-3), s_sheet + BRACKET_MM / dz);
    if !above(lo) || above(hi) {
        return None;
    }
    for _ in 0..BISECTION_STEPS {
        let mid = 0.5 * (lo + hi);
        if above(mid) {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    Some(ray * (0.5 * (lo + hi)))
}

fn add_glare_and_spatter(img: &mut [f32], w: usize, h: usize, cond: &Conditions) {
    for &[gu, gv, s, peak] in &cond.glare {
        let r = (3.0 * s).ceil() as isize;
        for v in (gv as isize - r).max(0)..(gv as isize + r).min(h as isize) {
            for u in (gu as isize - r).max(0)..(gu as isize + r).min(w as isize) {
                let d2 = (u as f64 - gu).powi(2) + (v as f64 - gv).powi(2);
                if let Some(p) = img.get_mut(v as usize * w + u as usize) {
                    *p += (peak * (-d2 / (2.0 * s * s)).exp()) as f32;
                }
            }
        }
    }
    for &[u0, v0, u1, v1, radius, peak] in &cond.spatter {
        let steps = ((u1 - u0).hypot(v1 - v0).ceil() as usize).max(1);
        for i in 0..=steps {
            let t = i as f64 / steps as f64;
            let (cu, cv) = (u0 + (u1 - u0) * t, v0 + (v1 - v0) * t);
            let r = radius.ceil() as isize + 1;
            for v in (cv as isize - r).max(0)..(cv as isize + r + 1).min(h as isize) {
                for u in (cu as isize - r).max(0)..(cu as isize + r + 1).min(w as isize) {
                    let d2 = (u as f64 - cu).powi(2) + (v as f64 - cv).powi(2);
                    if let Some(p) = img.get_mut(v as usize * w + u as usize) {
                        let add = (peak * (-d2 / (2.0 * radius * radius * 0.5)).exp()) as f32;
                        *p = p.max(add);
                    }
                }
            }
        }
    }
}

/// The Y of the cross-section the stripe cuts at `x` (where the sheet meets
/// the surface there), by fixed-point iteration on the surface height.
pub fn stripe_section_y(surface: &dyn Surface, sensor: &Sensor, pose: &Pose, x: f64) -> f64 {
    // Sheet in world terms: m · (x, -y, D - h) = d with m = tiltᵀ n.
    let m = pose.tilt.inverse() * sensor.plane.normal();
    let mut y = 0.0;
    for _ in 0..20 {
        let hs = surface.height(x, y).unwrap_or(0.0);
        if m.y.abs() < 1e-9 {
            break;
        }
        y = (m.x * x + m.z * (pose.standoff_mm - hs) - sensor.plane.d_mm) / m.y;
    }
    y
}

/// Pixel of a world point, if it is in front of the camera.
pub fn project_world(sensor: &Sensor, pose: &Pose, x: f64, y: f64, h: f64) -> Option<[f64; 2]> {
    sensor.camera.project(&pose.to_camera(x, y, h)).map(|(u, v)| [u, v])
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn bead_truth_matches_a_hand_computed_parabola() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        let mut bead = BeadScene::draw(&mut rng, 0);
        bead.wall.curves_along_weld = true;
        bead.wall.radius_mm = 1e9;
        bead.half_width_mm = [4.0, 4.0];
        bead.height_mm = 1.2;
        bead.exponent = 2.0;
        bead.skew = 0.0;
        bead.ripple[0] = 0.0;
        bead.meander[0] = 0.0;
        bead.plate_step_mm = 0.0;
        let (w, h, toes, crest) = bead.section_truth(0.0);
        assert!((w - 8.0).abs() < 1e-9 && (h - 1.2).abs() < 1e-6, "{w} {h}");
        assert!((crest - bead.centre_x_mm).abs() < 2e-3 && (toes[0][0] + 4.0 - bead.centre_x_mm).abs() < 1e-9);
    }

    #[test]
    fn every_cap_family_is_zero_at_its_toes_only_and_bells_meet_the_plate_at_the_drawn_angle() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        for family in CapFamily::ALL {
            for _ in 0..20 {
                let mut bead = BeadScene::draw_family(&mut rng, 0, family);
                bead.ripple[0] = 0.0;
                bead.meander[0] = 0.0;
                let [l, r] = bead.toes(0.0);
                let c = bead.centre(0.0);
                // Zero at the toes, to rounding of ξ = ±1.
                assert!(bead.cap(l, 0.0).abs() < 1e-12 && bead.cap(r, 0.0).abs() < 1e-12, "{family:?}");
                for k in 1..200 {
                    let x = l + (r - l) * k as f64 / 200.0;
                    assert!(bead.cap(x, 0.0) > 0.0, "{family:?} at {x} ({l}..{r})");
                }
                // At the centre the cap has its nominal height.
                assert!((bead.cap(c, 0.0) - bead.height_mm).abs() < 1e-9, "{family:?}");
                if family == CapFamily::Bell {
                    // The flank's angle 1 µm inside the right toe, without the skew,
                    // is the slope the bell's width was chosen for: 5–10° unless clamped.
                    let d = 1e-6;
                    let slope = (bead.cap(r - d, 0.0) / (1.0 + bead.skew)) / d;
                    let want = bead.height_mm / bead.half_width_mm[1] * bell_toe_slope(bead.bell_sigma);
                    assert!((slope - want).abs() < 1e-3 * want.max(1e-3), "{slope} vs {want}");
                    let clamped =
                        bead.bell_sigma <= BELL_SIGMA_RANGE[0] + 1e-9 || bead.bell_sigma >= BELL_SIGMA_RANGE[1] - 1e-9;
                    let mean_half = 0.5 * (bead.half_width_mm[0] + bead.half_width_mm[1]);
                    let angle = (bead.height_mm / mean_half * bell_toe_slope(bead.bell_sigma)).atan().to_degrees();
                    assert!(clamped || (4.99..=10.01).contains(&angle), "bell toe angle {angle}");
                }
            }
        }
    }

    #[test]
    fn the_stripe_lands_where_the_sheet_meets_the_wall() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        let sensor = Sensor::draw(&mut rng, 0);
        let pose = Pose { tilt: Rotation3::identity(), standoff_mm: sensor.standoff_mm };
        let mut joint = JointScene::draw(&mut rng, 0);
        joint.joint_x_mm = 30.0;
        joint.misalignment_mm = 0.0;
        joint.wall.radius_mm = 1e9;
        let mut cond = Conditions::draw(&mut rng, 0, 640, 480);
        cond.noise = [0.0, 0.0];
        cond.speckle_contrast = 0.0;
        let r = render(&mut rng, &joint, &sensor, &pose, &cond);
        // Column at the image centre: the brightest row is where the sheet meets h = -m/2.
        let u = 320usize;
        let col: Vec<u8> = (0..r.height).map(|v| r.dn.get(v * r.width + u).copied().unwrap_or(0)).collect();
        let vmax = col.iter().enumerate().max_by_key(|(_, p)| **p).map(|(v, _)| v).unwrap_or(0);
        let y = stripe_section_y(
            &joint,
            &sensor,
            &pose,
            (u as f64 - sensor.camera.cx) / sensor.camera.fx * sensor.standoff_mm,
        );
        let expect = project_world(&sensor, &pose, 0.0, y, 0.0).map(|p| p[1]).unwrap_or(0.0);
        assert!((vmax as f64 - expect).abs() < 2.5, "{vmax} vs {expect}");
    }
}
