//! Narrow-butt seam streams of the dual-light stroboscopic sensor of Zeng et
//! al. (2016, papers/narrow-butt-specular-zeng2016.txt §2, §3, §4.2): frames
//! alternate between the uniform surface light source (USLS, even sequence
//! numbers) and the cross-line laser (odd), 1600×1200 at ≈ 12.5 µm/px.
//!
//! The scene is ray cast: each pixel's calibrated ray meets the tilted plate
//! plane (±10° at shift 0, ±14° at shift 1; 30–40 mm away). In plate
//! coordinates `(t, s)` (across, along the seam) the groove is the band
//! `|t − c(s)| < w/2`, `c` straight or S-curved, `w` 0.1–0.8 mm; each pixel's
//! coverage of that band is integrated over its footprint. Under the USLS the
//! specular base metal is near saturation with roughness texture and
//! machining marks, the groove near zero; oxide stains larger than the groove
//! (the paper's Fig. 11d) and thin scratches lie on the plate. Under the
//! laser the two sheets of the cross-line laser light Gaussian stripes
//! (core plus a specular halo, laser speckle), dark over the groove. Frames
//! after the arc strikes add arc glare and spatter streaks. Then optical blur,
//! shot and read noise and 8-bit quantisation. The stage moves the plate along
//! the tool's y axis (and a little along x), which the stream's `stage.csv`
//! records as the paper's `l_x, l_y` (Eq. 23).
//!
//! Each stream also draws its plate's look ([`PlateLook`], from its own
//! random stream, so the geometry of a seed does not depend on it): the
//! stained plate above; a bright, polished plate near or past saturation
//! whose groove is a sharp dark line (less blur, a darker groove, little
//! texture); or a dull, under-lit plate. Each look comes clean (no stains or
//! scratches) or dirty, with a groove whose width opens and closes along the
//! seam (up to ±30 % over 4–15 mm, as a real gap does) or stays constant,
//! and with an exposure that changes from frame to frame (auto exposure, a
//! flickering supply) or holds.
//!
//! Shift 1 is a harder domain: another camera and calibration, stainless steel
//! (darker, rougher base metal, lower contrast), more blur and noise, more tilt,
//! more stains, scratches and spatter, and welding from the start.
//!
//! Truth is computed from the noise-free model: the groove centre column at
//! each row is the root of `t − c(s)` along the row's exact rays (bisection).

use std::path::PathBuf;

use features::camera::{Calibration, Camera, LaserPlane, RayTable, RigidTransform, Vec3};
use features::image::GrayImage;
use nalgebra::{Matrix3, Rotation3, Vector3};
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use serde_json::json;

use super::noise::{ValueNoise, gauss, gaussian_blur, speckle, uniform};
use super::{CALIBRATION_FILE, SimRequest, SimSummary, rng_for};
use crate::calib::save_calibration;
use crate::capture::{Kind, Sidecar, save_png8, save_sidecar};
use crate::{DataError, Result};

/// Image size of the paper's camera (Basler acA1600-60gm).
pub const WIDTH: u32 = 1600;
/// Image height of the paper's camera.
pub const HEIGHT: u32 = 1200;
/// The paper's resolution at the nominal stand-off, mm per pixel.
pub const MM_PER_PX: f64 = 0.0125;
/// Nominal stand-off (mm) at which the resolution is [`MM_PER_PX`].
pub const NOMINAL_STANDOFF_MM: f64 = 35.0;
/// Frame period of the strobed stream (30 fps), microseconds.
const FRAME_US: u64 = 33_333;
/// Bisection steps of the truth search along a row (resolution < 1e-4 px).
const TRUTH_BISECTION_STEPS: usize = 40;
/// Salt of the random stream that draws a stream's [`PlateLook`].
const LOOK_SALT: u64 = 0x100C_B216;
/// Narrowest groove (mm) where its width swings along the seam.
const MIN_WIDTH_MM: f64 = 0.08;
/// Name of the stage-displacement file of a stream.
pub const STAGE_FILE: &str = "stage.csv";

/// The sensor of a stream: camera, the two sheets of the cross-line laser and
/// the hand-eye transform to the torch.
#[derive(Debug, Clone)]
pub struct NarrowButtSensor {
    /// The calibrated camera.
    pub camera: Camera,
    /// The two light planes (camera frame).
    pub planes: [LaserPlane; 2],
    /// Camera → torch (Eq. 22).
    pub tool_from_camera: RigidTransform,
}

fn rotation(ax: f64, ay: f64, az: f64) -> Matrix3<f64> {
    *Rotation3::from_euler_angles(ax, ay, az).matrix()
}

impl NarrowButtSensor {
    /// Draws a sensor: the paper's at shift 0, another camera and laser at shift 1.
    pub fn draw<R: Rng>(rng: &mut R, shift: u8) -> Self {
        let hard = shift > 0;
        let f0 = NOMINAL_STANDOFF_MM / MM_PER_PX;
        let f = if hard { f0 * uniform(rng, 0.9, 1.1) } else { f0 * uniform(rng, 0.995, 1.005) };
        let k1 = if hard { uniform(rng, -0.15, 0.05) } else { uniform(rng, -0.04, 0.02) };
        let camera = Camera {
            width: WIDTH,
            height: HEIGHT,
            fx: f * uniform(rng, 0.998, 1.002),
            fy: f * uniform(rng, 0.998, 1.002),
            cx: (f64::from(WIDTH) - 1.0) / 2.0 + uniform(rng, -10.0, 10.0),
            cy: (f64::from(HEIGHT) - 1.0) / 2.0 + uniform(rng, -10.0, 10.0),
            distortion: vec![k1, uniform(rng, -0.02, 0.02), uniform(rng, -5e-4, 5e-4), uniform(rng, -5e-4, 5e-4), 0.0],
        };
        // The laser sits beside the camera; its two sheets cross on the
        // optical axis near the nominal stand-off, one along each image axis
        // (rotated together by `psi`).
        let base = if hard { uniform(rng, 12.0, 20.0) } else { uniform(rng, 14.0, 16.0) };
        let az = uniform(rng, 0.6, 0.95);
        let source = Vec3::new(-base * az.cos(), -base * az.sin(), uniform(rng, -1.0, 1.0));
        let psi = if hard { uniform(rng, -12.0, 12.0) } else { uniform(rng, -3.0, 3.0) }.to_radians();
        let cross = Vec3::new(uniform(rng, -0.5, 0.5), uniform(rng, -0.5, 0.5), NOMINAL_STANDOFF_MM);
        let plane = |dir: Vec3, name: &str| {
            let n = dir.cross(&(cross - source)).normalize();
            let n = if n.dot(&source) < 0.0 { -n } else { n };
            LaserPlane { name: name.into(), normal: [n.x, n.y, n.z], d_mm: n.dot(&source) }
        };
        let planes = [
            plane(Vec3::new(psi.cos(), psi.sin(), 0.0), "line-u"),
            plane(Vec3::new(-psi.sin(), psi.cos(), 0.0), "line-v"),
        ];
        let r = rotation(uniform(rng, -0.03, 0.03), uniform(rng, -0.03, 0.03), uniform(rng, -0.05, 0.05));
        let tool_from_camera = RigidTransform {
            rotation: [
                [r[(0, 0)], r[(0, 1)], r[(0, 2)]],
                [r[(1, 0)], r[(1, 1)], r[(1, 2)]],
                [r[(2, 0)], r[(2, 1)], r[(2, 2)]],
            ],
            translation_mm: [uniform(rng, -2.0, 2.0), uniform(rng, 38.0, 45.0), uniform(rng, -12.0, -8.0)],
        };
        Self { camera, planes, tool_from_camera }
    }

    /// The calibration file of this sensor: two laser planes and `tool_from_camera`.
    pub fn calibration(&self) -> Calibration {
        Calibration {
            mm_per_px: Some(NOMINAL_STANDOFF_MM / self.camera.fx),
            camera: self.camera.clone(),
            laser_planes: self.planes.to_vec(),
            tool_from_camera: Some(self.tool_from_camera.clone()),
        }
    }
}

/// The base metal's appearance under the USLS.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Plate {
    /// The stained plate: base metal 0.9–1.0 of full scale (shift 1:
    /// stainless, 0.6–0.85), textured.
    Stained,
    /// A bright, polished plate: base metal 1.0–1.6 of full scale before
    /// clipping (near or past saturation), the groove a sharp dark line.
    Bright,
    /// A dull or under-lit plate: base metal 0.3–0.55 of full scale.
    Dull,
}

/// How one stream's plate looks and is exposed, drawn per seed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlateLook {
    /// The base metal.
    pub plate: Plate,
    /// No stains or scratches on the plate.
    pub clean: bool,
    /// Relative swing of the groove width along the seam (0: constant).
    pub width_swing: f64,
    /// Period of the swing along the seam (mm).
    pub width_period_mm: f64,
    /// Phase of the swing (rad).
    pub width_phase: f64,
    /// Exposure of the stream (gain factor).
    pub exposure: f64,
    /// Frame-to-frame change of the exposure (relative, uniform ±).
    pub exposure_step: f64,
    seed: u64,
}

impl PlateLook {
    /// The look of the stream simulated with `seed` at `shift`.
    pub fn of_seed(seed: u64, shift: u8) -> Self {
        let mut rng = rng_for(seed ^ LOOK_SALT, 0);
        let r: f64 = rng.random();
        let plate = if r < 0.4 {
            Plate::Stained
        } else if r < 0.8 {
            Plate::Bright
        } else {
            Plate::Dull
        };
        let clean = rng.random::<f64>() < if plate == Plate::Bright { 0.6 } else { 0.25 };
        let swings = rng.random::<f64>() < 0.6;
        let width_swing = uniform(&mut rng, 0.05, 0.3);
        let width_period_mm = uniform(&mut rng, 4.0, 15.0);
        let width_phase = uniform(&mut rng, 0.0, std::f64::consts::TAU);
        let exposure = if shift > 0 { uniform(&mut rng, 0.75, 1.3) } else { uniform(&mut rng, 0.85, 1.2) };
        let steps = rng.random::<f64>() < 0.5;
        let exposure_step = uniform(&mut rng, 0.02, 0.15);
        Self {
            plate,
            clean,
            width_swing: if swings { width_swing } else { 0.0 },
            width_period_mm,
            width_phase,
            exposure,
            exposure_step: if steps { exposure_step } else { 0.0 },
            seed: rng.random(),
        }
    }

    /// Exposure of frame `i`.
    fn exposure_at(&self, i: usize) -> f64 {
        let mut rng = rng_for(self.seed, i as u64 + 1);
        self.exposure * (1.0 + uniform(&mut rng, -self.exposure_step, self.exposure_step))
    }
}

/// A dark region on the base metal: an oxide stain (elliptic, larger than the
/// groove) or a scratch (long and thin), in plate coordinates.
#[derive(Debug, Clone, Copy)]
struct Mark {
    t: f64,
    s: f64,
    a: f64,
    b: f64,
    angle: f64,
    level: f64,
}

impl Mark {
    /// 1 inside, 0 outside, with a soft edge of `soft` mm.
    fn weight(&self, t: f64, s: f64, soft: f64) -> f64 {
        let (dt, ds) = (t - self.t, s - self.s);
        let reach = self.a.max(self.b) + soft;
        if dt.abs() > reach || ds.abs() > reach {
            return 0.0;
        }
        let (c, si) = (self.angle.cos(), self.angle.sin());
        let x = (c * dt + si * ds) / self.a;
        let y = (-si * dt + c * ds) / self.b;
        let r = (x * x + y * y).sqrt();
        let edge = (r - 1.0) * self.b.min(self.a) / soft.max(1e-6);
        (0.5 - edge.clamp(-0.5, 0.5)).clamp(0.0, 1.0)
    }
}

/// The plate, its groove and the stage motion of one stream.
#[derive(Debug, Clone)]
pub struct Workpiece {
    /// Columns: `e_t` (across the seam), `e_s` (along it), plate normal.
    axes: Matrix3<f64>,
    /// Plate origin at frame 0 (camera frame).
    origin: Vec3,
    /// Groove centre `c(s) = t0 + s·slope + amp·sin(2π s / wavelength + phase)`.
    t0: f64,
    slope: f64,
    amp: f64,
    wavelength: f64,
    phase: f64,
    /// Mean groove width (mm); it swings by `look.width_swing` along the seam.
    width_mm: f64,
    /// Stage step along tool y per frame (mm), amplitude and period of the x motion.
    step_mm: f64,
    lx_amp: f64,
    lx_period: f64,
    /// Reflectance of the base metal under the USLS and of the groove.
    base_level: f64,
    groove_level: f64,
    roughness: f64,
    marks: Vec<Mark>,
    /// First frame with the arc on.
    arc_from: usize,
    texture_seed: u64,
    look: PlateLook,
}

impl Workpiece {
    fn draw<R: Rng>(rng: &mut R, shift: u8, frames: usize, look: PlateLook) -> Self {
        let hard = shift > 0;
        let tilt = if hard { 14.0f64 } else { 10.0 }.to_radians();
        let r = rotation(uniform(rng, -tilt, tilt), uniform(rng, -tilt, tilt), uniform(rng, -0.15, 0.15));
        let standoff = uniform(rng, 30.0, 40.0);
        let origin = Vec3::new(uniform(rng, -1.0, 1.0), uniform(rng, -1.0, 1.0), standoff);
        let curved = rng.random::<f64>() < 0.5;
        let width_mm = uniform(rng, 0.1, 0.8);
        let widest = width_mm * (1.0 + look.width_swing);
        let step_mm = if hard { uniform(rng, 0.3, 1.2) } else { uniform(rng, 0.1, 0.6) };
        // Stains larger than the groove (Fig. 11d), and scratches, placed
        // along the path the stage will bring into view.
        let path_len = step_mm * frames as f64 + 20.0;
        let n_stains = ((path_len / if hard { 6.0 } else { 10.0 }).ceil() as usize).max(1);
        let n_scratches = ((path_len / if hard { 1.5 } else { 4.0 }).ceil() as usize).max(1);
        let mut marks = Vec::with_capacity(n_stains + n_scratches);
        for _ in 0..n_stains {
            let a = uniform(rng, 1.0, 2.2);
            let side = if rng.random::<f64>() < 0.5 { -1.0 } else { 1.0 };
            marks.push(Mark {
                t: side * uniform(rng, widest / 2.0 + a + 1.0, 8.5),
                s: uniform(rng, -12.0, path_len - 8.0),
                a,
                b: a * uniform(rng, 0.6, 1.0),
                angle: uniform(rng, 0.0, std::f64::consts::PI),
                level: if hard { uniform(rng, 0.05, 0.35) } else { uniform(rng, 0.1, 0.4) },
            });
        }
        for _ in 0..n_scratches {
            let side = if rng.random::<f64>() < 0.5 { -1.0 } else { 1.0 };
            marks.push(Mark {
                t: side * uniform(rng, widest / 2.0 + 1.0, 9.5),
                s: uniform(rng, -12.0, path_len - 8.0),
                a: if hard { uniform(rng, 0.5, 3.0) } else { uniform(rng, 0.3, 1.2) },
                b: uniform(rng, 0.012, 0.03),
                angle: uniform(rng, 0.0, std::f64::consts::PI),
                level: uniform(rng, 0.1, 0.5),
            });
        }
        if look.clean {
            marks.clear();
        }
        // In the order the fields were always drawn: a seed keeps its plate.
        let t0 = uniform(rng, -2.5, 2.5);
        let slope = if curved { 0.0 } else { uniform(rng, -0.12, 0.12) };
        let amp = if curved { uniform(rng, 0.5, 1.5) } else { 0.0 };
        let wavelength = uniform(rng, 25.0, 45.0);
        let phase = uniform(rng, 0.0, std::f64::consts::TAU);
        let lx_amp = uniform(rng, 0.0, 1.0);
        let lx_period = uniform(rng, 30.0, 80.0);
        let (mut base_level, mut groove_level, mut roughness) = (
            if hard { uniform(rng, 0.6, 0.85) } else { uniform(rng, 0.9, 1.0) },
            if hard { uniform(rng, 0.06, 0.15) } else { uniform(rng, 0.01, 0.05) },
            if hard { uniform(rng, 0.12, 0.25) } else { uniform(rng, 0.04, 0.1) },
        );
        let arc_from = if hard { 0 } else { rng.random_range(frames / 3..=frames) };
        let texture_seed = rng.random();
        // The look's own draws come last, from its own stream: the plate's
        // geometry, marks and arc are those of the seed whatever the look.
        let mut lr = rng_for(look.seed, 0);
        match look.plate {
            Plate::Stained => {}
            Plate::Bright => {
                base_level = uniform(&mut lr, 1.0, 1.6);
                groove_level = uniform(&mut lr, 0.0, 0.03);
                roughness = uniform(&mut lr, 0.01, 0.05);
            }
            Plate::Dull => {
                base_level = uniform(&mut lr, 0.3, 0.55);
                groove_level = base_level * uniform(&mut lr, 0.03, 0.12);
            }
        }
        Self {
            axes: r,
            origin,
            t0,
            slope,
            amp,
            wavelength,
            phase,
            width_mm,
            step_mm,
            lx_amp,
            lx_period,
            base_level,
            groove_level,
            roughness,
            marks,
            arc_from,
            texture_seed,
            look,
        }
    }

    fn centre(&self, s: f64) -> f64 {
        self.t0 + s * self.slope + self.amp * (std::f64::consts::TAU * s / self.wavelength + self.phase).sin()
    }

    /// Half the groove width at `s` along the seam (mm).
    fn half_width(&self, s: f64) -> f64 {
        let l = &self.look;
        let swing = l.width_swing * (std::f64::consts::TAU * s / l.width_period_mm + l.width_phase).sin();
        (self.width_mm * (1.0 + swing)).max(MIN_WIDTH_MM) / 2.0
    }

    fn centre_slope(&self, s: f64) -> f64 {
        let k = std::f64::consts::TAU / self.wavelength;
        self.slope + self.amp * k * (k * s + self.phase).cos()
    }

    /// Stage displacement `(l_x, l_y)` of frame `i` in the tool frame (mm).
    pub fn stage(&self, i: usize) -> (f64, f64) {
        let x = i as f64;
        (self.lx_amp * (std::f64::consts::TAU * x / self.lx_period).sin(), self.step_mm * x)
    }

    fn normal(&self) -> Vec3 {
        self.axes.column(2).into_owned()
    }
}

/// The plate at one frame: origin moved by the stage.
struct FramePose<'a> {
    wp: &'a Workpiece,
    origin: Vec3,
    normal: Vec3,
    d: f64,
    e_t: Vec3,
    e_s: Vec3,
}

impl<'a> FramePose<'a> {
    fn new(wp: &'a Workpiece, sensor: &NarrowButtSensor, i: usize) -> Self {
        let (lx, ly) = wp.stage(i);
        let r = sensor.tool_from_camera.rotation();
        let origin = wp.origin + r.transpose() * Vector3::new(lx, ly, 0.0);
        let n = wp.normal();
        let n = if n.dot(&origin) < 0.0 { -n } else { n };
        Self {
            wp,
            origin,
            normal: n,
            d: n.dot(&origin),
            e_t: wp.axes.column(0).into_owned(),
            e_s: wp.axes.column(1).into_owned(),
        }
    }

    fn hit(&self, ray: &Vec3) -> Option<Vec3> {
        let den = self.normal.dot(ray);
        (den.abs() > 1e-12).then(|| ray * (self.d / den))
    }

    /// Plate coordinates `(t, s)` of a camera-frame point.
    fn plate(&self, p: &Vec3) -> (f64, f64) {
        let q = p - self.origin;
        (q.dot(&self.e_t), q.dot(&self.e_s))
    }

    /// Signed distance across the seam from the groove centre line.
    fn offset(&self, p: &Vec3) -> f64 {
        let (t, s) = self.plate(p);
        t - self.wp.centre(s)
    }
}

/// Per-frame conditions of the optics and sensor.
struct Optics {
    blur_px: f64,
    read_noise: f64,
    gain: f64,
}

impl Optics {
    /// The optics of a frame; a bright plate's groove is a sharp line (a
    /// third less blur), `exposure` scales the gain.
    fn draw<R: Rng>(rng: &mut R, shift: u8, look: &PlateLook, exposure: f64) -> Self {
        let mut o = if shift > 0 {
            Self { blur_px: uniform(rng, 0.9, 1.6), read_noise: uniform(rng, 2.0, 4.0), gain: uniform(rng, 0.8, 1.1) }
        } else {
            Self { blur_px: uniform(rng, 0.6, 1.0), read_noise: uniform(rng, 0.8, 2.0), gain: uniform(rng, 0.95, 1.05) }
        };
        if look.plate == Plate::Bright {
            o.blur_px *= 2.0 / 3.0;
        }
        o.gain *= exposure;
        o
    }
}

/// Arc glare (a smooth additive field rising toward the torch, below the
/// image) and spatter streaks, in full-scale units.
fn add_arc<R: Rng>(rng: &mut R, img: &mut [f32], w: usize, h: usize, shift: u8, streak_level: f64) {
    let strength = if shift > 0 { uniform(rng, 0.1, 0.35) } else { uniform(rng, 0.05, 0.2) };
    let reach = uniform(rng, 0.3, 0.7) * h as f64;
    let cx = uniform(rng, 0.2, 0.8) * w as f64;
    for v in 0..h {
        for u in 0..w {
            let du = (u as f64 - cx) / (1.5 * w as f64);
            let dv = (h as f64 - v as f64) / reach;
            if let Some(p) = img.get_mut(v * w + u) {
                *p += (strength * (-(dv + du * du)).exp()) as f32;
            }
        }
    }
    let n = if shift > 0 { rng.random_range(10..40) } else { rng.random_range(3..15) };
    for _ in 0..n {
        let (u0, v0) = (uniform(rng, 0.0, w as f64), uniform(rng, 0.0, h as f64));
        let len = uniform(rng, 10.0, 120.0);
        let ang = uniform(rng, 0.0, std::f64::consts::PI);
        let half = uniform(rng, 0.8, 2.5);
        let steps = len.ceil() as usize;
        for k in 0..=steps {
            let f = k as f64 / steps.max(1) as f64;
            let (uc, vc) = (u0 + f * len * ang.cos(), v0 + f * len * ang.sin());
            let r = half.ceil() as isize + 1;
            for dv in -r..=r {
                for du in -r..=r {
                    let (uu, vv) = (uc as isize + du, vc as isize + dv);
                    if uu < 0 || vv < 0 || uu >= w as isize || vv >= h as isize {
                        continue;
                    }
                    let d2 = ((uu as f64 - uc).powi(2) + (vv as f64 - vc).powi(2)) / (half * half);
                    if let Some(p) = img.get_mut(vv as usize * w + uu as usize) {
                        *p = p.max((streak_level * (-d2).exp()) as f32);
                    }
                }
            }
        }
    }
}

/// Blur, noise, 8-bit quantisation.
fn expose<R: Rng>(rng: &mut R, mut img: Vec<f32>, w: usize, h: usize, o: &Optics) -> Result<GrayImage> {
    gaussian_blur(&mut img, w, h, o.blur_px);
    let mut dn = Vec::with_capacity(w * h);
    for &x in &img {
        let e = f64::from(x) * o.gain * 255.0;
        // Shot noise for a full well of ≈ 10 000 e-: σ ≈ √(DN · 255 / 10 000)·…
        let shot = (e.max(0.0) * 0.04).sqrt();
        let y = e + gauss(rng) * (shot + o.read_noise);
        dn.push(y.round().clamp(0.0, 255.0) as u8);
    }
    GrayImage::from_u8(w, h, &dn).map_err(|e| DataError::Encode { path: PathBuf::new(), problem: e.to_string() })
}

/// The groove coverage of every pixel: the fraction of its footprint inside
/// `|t − c(s)| < w(s)/2`, from the offset at the pixel and its neighbours
/// (offsets in half-widths, so the band is `|o| < 1`; the width changes
/// over millimetres, the footprint over 12.5 µm).
fn coverage(offsets: &[f32], w: usize, h: usize, out: &mut [f32]) {
    let half_width = 1.0;
    for v in 0..h {
        for u in 0..w {
            let at = |uu: usize, vv: usize| offsets.get(vv * w + uu).copied().map(f64::from);
            let Some(o) = at(u, v) else { continue };
            if !o.is_finite() {
                continue;
            }
            let du = at((u + 1).min(w - 1), v).zip(at(u.saturating_sub(1), v)).map_or(0.0, |(a, b)| (a - b) / 2.0);
            let dv = at(u, (v + 1).min(h - 1)).zip(at(u, v.saturating_sub(1))).map_or(0.0, |(a, b)| (a - b) / 2.0);
            let fp = (du.abs() + dv.abs()).max(1e-6) / 2.0;
            let (lo, hi) = (o - fp, o + fp);
            let overlap = (hi.min(half_width) - lo.max(-half_width)).max(0.0);
            if let Some(c) = out.get_mut(v * w + u) {
                *c = (overlap / (2.0 * fp)).clamp(0.0, 1.0) as f32;
            }
        }
    }
}

/// Renders frame `i`.
fn render_frame<R: Rng>(
    rng: &mut R,
    sensor: &NarrowButtSensor,
    rays: &RayTable,
    wp: &Workpiece,
    i: usize,
    shift: u8,
) -> Result<GrayImage> {
    let (w, h) = (rays.width(), rays.height());
    let pose = FramePose::new(wp, sensor, i);
    let tex = ValueNoise::new(wp.texture_seed);
    let mut offsets = vec![f32::NAN; w * h];
    let mut points: Vec<[f32; 2]> = vec![[f32::NAN; 2]; w * h];
    let mut hits: Vec<Vec3> = vec![Vec3::zeros(); w * h];
    for v in 0..h {
        for u in 0..w {
            let Some(ray) = rays.ray(u as f64, v as f64) else { continue };
            let Some(p) = pose.hit(&ray) else { continue };
            let (t, s) = pose.plate(&p);
            let idx = v * w + u;
            if let (Some(o), Some(q), Some(hp)) = (offsets.get_mut(idx), points.get_mut(idx), hits.get_mut(idx)) {
                *o = ((t - wp.centre(s)) / wp.half_width(s)) as f32;
                *q = [t as f32, s as f32];
                *hp = p;
            }
        }
    }
    let mut cov = vec![0.0f32; w * h];
    coverage(&offsets, w, h, &mut cov);
    let usls = i.is_multiple_of(2);
    let welding = i >= wp.arc_from;
    let mut img = vec![0.0f32; w * h];
    let grain = uniform(rng, 1.0, 1.8);
    let laser_speckle = if usls { Vec::new() } else { speckle(rng, w, h, grain) };
    let (core, halo, halo_gain, peak) = (
        uniform(rng, 0.035, 0.06),
        uniform(rng, 0.12, 0.2),
        uniform(rng, 0.1, 0.25),
        if shift > 0 { uniform(rng, 0.9, 1.6) } else { uniform(rng, 1.2, 2.0) },
    );
    let ambient = if shift > 0 { uniform(rng, 0.05, 0.12) } else { uniform(rng, 0.02, 0.06) };
    let soft = MM_PER_PX;
    for idx in 0..w * h {
        let ([t, s], c) = match (points.get(idx), cov.get(idx)) {
            (Some(p), Some(&c)) if p[0].is_finite() => (*p, f64::from(c)),
            _ => continue,
        };
        let (t, s) = (f64::from(t), f64::from(s));
        // Roughness: isotropic texture plus machining marks across the seam.
        let rough = tex.fractal(t / 0.25, s / 0.25, 3) - 0.5;
        let marks_t = (std::f64::consts::TAU * (s / 0.06 + 0.3 * tex.at(t / 2.0, s / 2.0))).sin();
        let mut refl = wp.base_level * (1.0 + wp.roughness * (rough + 0.25 * marks_t));
        for m in &wp.marks {
            let k = m.weight(t, s, soft);
            if k > 0.0 {
                refl = refl * (1.0 - k) + m.level * refl * k;
            }
        }
        let groove = wp.groove_level * (1.0 + 0.5 * rough);
        let value = if usls {
            refl * (1.0 - c) + groove * c
        } else {
            let Some(p) = hits.get(idx) else { continue };
            let mut light = 0.0;
            for plane in &sensor.planes {
                let d = plane.distance(p);
                light += (-(d * d) / (2.0 * core * core)).exp() + halo_gain * (-(d * d) / (2.0 * halo * halo)).exp();
            }
            let sp = laser_speckle.get(idx).copied().map_or(1.0, f64::from);
            let spec = (refl / wp.base_level.max(1e-6)).max(0.0);
            ambient * refl + peak * light * spec * (0.6 + 0.4 * sp) * (1.0 - c)
        };
        if let Some(px) = img.get_mut(idx) {
            *px = value as f32;
        }
    }
    if welding {
        add_arc(rng, &mut img, w, h, shift, if usls { 1.2 } else { 1.5 });
    }
    let optics = Optics::draw(rng, shift, &wp.look, wp.look.exposure_at(i));
    expose(rng, img, w, h, &optics)
}

/// Truth of frame `i`: groove centre per row (USLS frames), the plane, the
/// groove point at the middle row and its torch-frame and path coordinates.
fn truth_of(sensor: &NarrowButtSensor, wp: &Workpiece, i: usize) -> serde_json::Value {
    let pose = FramePose::new(wp, sensor, i);
    let cam = &sensor.camera;
    let n = pose.normal;
    let plane = json!({ "surface_normal": [n.x, n.y, n.z], "surface_d_mm": pose.d });
    if !i.is_multiple_of(2) {
        return plane;
    }
    let offset_at = |u: f64, v: f64| cam.ray(u, v).and_then(|r| pose.hit(&r)).map(|p| pose.offset(&p));
    let (w, h) = (f64::from(cam.width), f64::from(cam.height));
    let mut us: Vec<Option<f64>> = Vec::with_capacity(cam.height as usize);
    for v in 0..cam.height {
        let v = f64::from(v);
        let (mut lo, mut hi) = (0.0, w - 1.0);
        let root = match (offset_at(lo, v), offset_at(hi, v)) {
            (Some(a), Some(b)) if a * b < 0.0 => {
                let sign_lo = a.signum();
                for _ in 0..TRUTH_BISECTION_STEPS {
                    let mid = 0.5 * (lo + hi);
                    match offset_at(mid, v) {
                        Some(m) if m.signum() == sign_lo => lo = mid,
                        Some(_) => hi = mid,
                        None => break,
                    }
                }
                Some(0.5 * (lo + hi))
            }
            _ => None,
        };
        us.push(root);
    }
    let mid = (h / 2.0).floor();
    let mid_u = us.get(mid as usize).copied().flatten();
    let point = mid_u.and_then(|u| cam.ray(u, mid)).and_then(|r| pose.hit(&r));
    let tool = point.map(|p| sensor.tool_from_camera.apply(&p));
    let (lx, ly) = wp.stage(i);
    let path = tool.map(|t| [t.x - lx, t.y - ly, t.z]);
    // The width across the seam: the band is |t − c(s)| < w/2 along e_t, so
    // its perpendicular width shrinks by cos(atan c').
    let width = point.map(|p| {
        let (_, s) = pose.plate(&p);
        2.0 * wp.half_width(s) / (1.0 + wp.centre_slope(s).powi(2)).sqrt()
    });
    json!({
        "groove_u_px": us,
        "groove_width_mm": width,
        "groove_point_mm": point.map(|p| [p.x, p.y, p.z]),
        "tool_point_mm": tool.map(|p| [p.x, p.y, p.z]),
        "path_point_mm": path,
        "surface_normal": [n.x, n.y, n.z],
        "surface_d_mm": pose.d,
    })
}

/// Writes a narrow-butt stream of `req.count` frames (even: USLS, odd:
/// laser), its calibration, `stage.csv` and `manifest.csv`.
pub fn simulate_stream(req: &SimRequest) -> Result<SimSummary> {
    let sensor = NarrowButtSensor::draw(&mut rng_for(req.seed, 0), req.shift);
    let look = PlateLook::of_seed(req.seed, req.shift);
    let wp = Workpiece::draw(&mut rng_for(req.seed ^ 0x5EED, 0), req.shift, req.count, look);
    save_calibration(&sensor.calibration(), &req.out.join(CALIBRATION_FILE))?;
    let rays = RayTable::new(&sensor.camera)
        .map_err(|source| DataError::Calibration { path: req.out.join(CALIBRATION_FILE), source })?;
    let all = crate::pool::map_indexed(req.count, || (), |_, i| write_frame(req, &sensor, &rays, &wp, i))
        .ok_or_else(|| DataError::Dataset { path: req.out.clone(), problem: "a simulation thread failed".into() })?;
    let mut captures = Vec::with_capacity(all.len());
    let mut manifest = String::from("path,label,split\n");
    let mut stage = String::from("sequence,lx_mm,ly_mm\n");
    for (i, r) in all.into_iter().enumerate() {
        let path = r?;
        let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
        manifest.push_str(&format!("{name},{},train\n", light_of(i)));
        let [lx, ly] = stage_row(&wp, i);
        stage.push_str(&format!("{i},{lx:.6},{ly:.6}\n"));
        captures.push(path);
    }
    for (name, text) in [("manifest.csv", manifest), (STAGE_FILE, stage)] {
        let p = req.out.join(name);
        crate::write_atomic(&p, text.as_bytes())?;
    }
    Ok(SimSummary { captures })
}

/// Frame `i`'s stage displacement as `stage.csv` holds it (6 decimals), so
/// that a frame's sidecar `stage_mm` and its stage row are the same numbers.
fn stage_row(wp: &Workpiece, i: usize) -> [f64; 2] {
    let (lx, ly) = wp.stage(i);
    let six = |v: f64| format!("{v:.6}").parse().unwrap_or(v);
    [six(lx), six(ly)]
}

fn light_of(i: usize) -> &'static str {
    if i.is_multiple_of(2) { "usls" } else { "laser" }
}

fn write_frame(
    req: &SimRequest,
    sensor: &NarrowButtSensor,
    rays: &RayTable,
    wp: &Workpiece,
    i: usize,
) -> Result<PathBuf> {
    let mut rng: ChaCha8Rng = rng_for(req.seed, i as u64 + 1);
    let img = render_frame(&mut rng, sensor, rays, wp, i, req.shift)?;
    let path = req.out.join(format!("nb_{i:05}.png"));
    save_png8(&img, &path)?;
    let sidecar = Sidecar {
        kind: Kind::NarrowButt,
        calibration: Some(CALIBRATION_FILE.into()),
        light: Some(light_of(i).into()),
        sequence: Some(i as u64),
        timestamp_us: Some(i as u64 * FRAME_US),
        robot_pose: None,
        stage_mm: Some(stage_row(wp, i)),
        truth: Some(truth_of(sensor, wp, i)),
    };
    save_sidecar(&path, &sidecar)?;
    Ok(path)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    type TestResult = std::result::Result<(), Box<dyn std::error::Error>>;

    #[test]
    fn sensor_planes_triangulate_and_cross_near_the_standoff() -> TestResult {
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let s = NarrowButtSensor::draw(&mut rng, 0);
        let mut cal = s.calibration();
        cal.validate()?;
        assert_eq!(cal.laser_planes.len(), 2);
        assert!(cal.tool_from_camera.is_some());
        // The optical axis meets both sheets 30–40 mm out.
        for p in &cal.laser_planes {
            let x = p.intersect(&Vec3::new(0.0, 0.0, 1.0)).ok_or("axis parallel to a sheet")?;
            assert!((30.0..40.0).contains(&x.z), "{}: {}", p.name, x.z);
        }
        Ok(())
    }

    #[test]
    fn truth_centre_lies_on_the_groove_line() -> TestResult {
        let sensor = NarrowButtSensor::draw(&mut ChaCha8Rng::seed_from_u64(1), 0);
        let wp = Workpiece::draw(&mut ChaCha8Rng::seed_from_u64(2), 0, 10, PlateLook::of_seed(2, 0));
        let t = truth_of(&sensor, &wp, 2);
        let us = t["groove_u_px"].as_array().ok_or("no groove_u_px")?;
        assert_eq!(us.len(), HEIGHT as usize);
        let pose = FramePose::new(&wp, &sensor, 2);
        for v in [0usize, 600, 1199] {
            let u = us[v].as_f64().ok_or("no centre")?;
            let p = sensor.camera.ray(u, v as f64).and_then(|r| pose.hit(&r)).ok_or("no hit")?;
            assert!(pose.offset(&p).abs() < 1e-6);
        }
        let w = t["groove_width_mm"].as_f64().ok_or("no width")?;
        let p = pose.plate(
            &sensor
                .camera
                .ray(us[600].as_f64().ok_or("no centre")?, 600.0)
                .and_then(|r| pose.hit(&r))
                .ok_or("no hit")?,
        );
        let across = 2.0 * wp.half_width(p.1) / (1.0 + wp.centre_slope(p.1).powi(2)).sqrt();
        assert!((w - across).abs() < 1e-9 && (MIN_WIDTH_MM * 0.9..0.8 * 1.3).contains(&w), "{w} vs {across}");
        Ok(())
    }

    #[test]
    fn looks_span_the_plates_and_are_reproducible() {
        let looks: Vec<PlateLook> = (0..300).map(|s| PlateLook::of_seed(s, 0)).collect();
        for plate in [Plate::Stained, Plate::Bright, Plate::Dull] {
            for clean in [false, true] {
                assert!(looks.iter().any(|l| l.plate == plate && l.clean == clean), "{plate:?} clean {clean}");
            }
        }
        assert!(looks.iter().any(|l| l.width_swing == 0.0) && looks.iter().any(|l| l.width_swing >= 0.2));
        assert!(looks.iter().any(|l| l.exposure_step == 0.0) && looks.iter().any(|l| l.exposure_step >= 0.1));
        assert!(looks.iter().all(|l| (0.85..1.2).contains(&l.exposure)));
        assert_eq!(PlateLook::of_seed(17, 1), PlateLook::of_seed(17, 1));
        // Frame exposures move within the step and repeat.
        let l = looks.iter().find(|l| l.exposure_step > 0.0).copied().unwrap_or(looks[0]);
        let e: Vec<f64> = (0..6).map(|i| l.exposure_at(i)).collect();
        assert!(e.iter().all(|x| (x / l.exposure - 1.0).abs() <= l.exposure_step));
        assert!(e.windows(2).any(|w| w[0] != w[1]));
        assert_eq!(e, (0..6).map(|i| l.exposure_at(i)).collect::<Vec<_>>());
    }

    #[test]
    fn the_groove_width_swings_along_the_seam_within_its_bounds() {
        let look = PlateLook { width_swing: 0.3, width_period_mm: 5.0, ..PlateLook::of_seed(3, 0) };
        let wp = Workpiece::draw(&mut ChaCha8Rng::seed_from_u64(4), 0, 10, look);
        let widths: Vec<f64> = (0..500).map(|k| 2.0 * wp.half_width(k as f64 * 0.01)).collect();
        let (lo, hi) = widths.iter().fold((f64::INFINITY, 0.0f64), |(a, b), &w| (a.min(w), b.max(w)));
        let expect_lo = (wp.width_mm * 0.7).max(MIN_WIDTH_MM);
        assert!((lo - expect_lo).abs() < 1e-3 * wp.width_mm && (hi - wp.width_mm * 1.3).abs() < 1e-3, "{lo} {hi}");
    }
}
