//! Strobed frames of a multi-layer / multi-pass weld: left and right
//! directional light (L1, L2) and a laser stripe (L3), after Zeng et al.,
//! papers/multipass-fusion-zeng.txt §2–3.
//!
//! The sensor follows the paper: 1600×1200 frames, a field of about 33 × 25 mm
//! (≈ 0.021 mm/px), two bar lights about 30 mm from the workpiece on either
//! side, a laser sheet crossing the field near its middle row, 30 fps, and the
//! workpiece moving at 240 mm/min (0.13 mm per frame) under a torch 45 mm
//! from the centre of the field.
//!
//! The workpiece is a groove with two side walls filled with 3–7 visible
//! passes in one or two layers. Each pass is a skewed parabolic cap
//! (protrusion 0.3–1.0 mm at shift 0, down to 0.2 mm at shift 1) whose centre
//! meanders along the weld, carrying chevron ripples; adjacent passes (and the
//! walls) meet where their caps cross, rounded by a log-sum-exp fillet; the
//! plates' tops clip the walls. The height field is sampled once per stream
//! on a 0.02 mm grid in workpiece coordinates; each frame casts every pixel's
//! ray against it (fixed-point iteration on the height, exact to < 1e-4 mm
//! for the slopes drawn), shades the hit point (Lambert plus Blinn–Phong
//! glints, steel albedo texture, 1/r fall-off of a line light, cast shadows of
//! the walls), or lights it by a Gaussian sheet with partially developed
//! speckle for L3. Every frame adds a time-varying arc glow entering from the
//! torch's side (dark in the short-circuit phases) and spatter streaks, then
//! vignetting, optical blur, shot and read noise and 8-bit quantisation.
//! Shift 1: another camera (stronger distortion, tilt), frame-to-frame
//! stand-off vibration, faster travel, shallower passes, dimmer and wider
//! stripe, brighter arc and more spatter.
//!
//! Truth (FORMATS.md, `multipass`): the borders are the crossings of adjacent
//! visible profiles (wall | pass | … | pass | wall) in the section the laser
//! sheet cuts, computed from the analytic surface, not the grid; `borders_u_px`
//! / `borders_v_px` are their pixels, `borders_mm` their camera-frame points,
//! `pass_layer` the layer (0 lower, 1 upper) of each pass left to right.
//!
//! Random streams: the sensor draws from ChaCha8 stream 0 of the seed, the
//! workpiece and pose from stream 1, frame `j` from stream `j + 2`.

use features::camera::{Camera, RayTable, Vec3};
use nalgebra::{Rotation3, Vector3};
use rand::Rng;
use serde_json::{Value, json};

use super::laser::{Pose, Sensor, Surface, project_world, stripe_section_y};
use super::noise::{ValueNoise, gauss, gaussian_blur, speckle, uniform};

/// Frame size of the paper's camera.
pub const WIDTH: usize = 1600;
/// Frame size of the paper's camera.
pub const HEIGHT: usize = 1200;
/// Light names in strobe order (FORMATS.md `light`).
pub const LIGHTS: [&str; 3] = ["dls-left", "dls-right", "sls"];
/// Height-grid step (mm).
const GRID_MM: f64 = 0.02;
/// Fixed-point iterations of the ray / height-field intersection.
const RAY_ITERATIONS: usize = 8;
/// Fillet (log-sum-exp temperature, mm) where passes meet.
const FILLET_MM: f64 = 0.04;
/// Full scale of the 8-bit sensor (DN).
const FULL_SCALE_DN: f64 = 255.0;
/// Frame period (µs) at 30 fps.
const FRAME_US: u64 = 33_333;

/// One weld pass: a cap `base + crown (1 − ξ²)(1 + skew ξ)` around its centre.
#[derive(Debug, Clone)]
pub struct Pass {
    /// Centre across the weld at y = 0 (mm).
    pub centre_mm: f64,
    /// Half-width of the cap (mm).
    pub half_width_mm: f64,
    /// Protrusion of the crown above its base (mm).
    pub crown_mm: f64,
    /// Skew of the crown.
    pub skew: f64,
    /// Height of its base (mm).
    pub base_mm: f64,
    /// Layer: 0 lower, 1 upper.
    pub layer: u8,
    /// Meander of the centre: amplitude (mm), wavelength (mm), phase.
    pub meander: [f64; 3],
    /// Ripple phase.
    pub ripple_phase: f64,
}

/// The groove and its passes.
#[derive(Debug, Clone)]
pub struct MultipassScene {
    /// Passes left to right.
    pub passes: Vec<Pass>,
    /// Side walls: x where each meets the fill's base (mm) and its slope (tan).
    pub walls: [[f64; 2]; 2],
    /// Height of the fill's base (mm).
    pub base_mm: f64,
    /// Height of the plates' tops (mm).
    pub top_mm: f64,
    /// Ripple amplitude (mm), wavelength (mm) and chevron depth (mm).
    pub ripple: [f64; 3],
    /// Albedo of walls/plates and of the passes.
    pub albedo: [f64; 2],
    /// Seed of the albedo texture.
    pub texture_seed: u64,
}

impl Pass {
    fn centre(&self, y: f64) -> f64 {
        let [a, l, p] = self.meander;
        self.centre_mm + a * (std::f64::consts::TAU * y / l + p).sin()
    }
}

impl MultipassScene {
    /// Draws a groove with 3–7 visible passes in one or two layers.
    pub fn draw<R: Rng>(rng: &mut R, shift: u8) -> Self {
        let hard = shift > 0;
        loop {
            let s = Self::draw_once(rng, hard);
            if s.is_sane() {
                return s;
            }
        }
    }

    fn draw_once<R: Rng>(rng: &mut R, hard: bool) -> Self {
        let n = rng.random_range(3..=7usize);
        let width = uniform(rng, (n as f64 * 2.6).max(9.0), (n as f64 * 4.2).min(24.0));
        let centre = uniform(rng, -2.5, 2.5);
        let (gl, gr) = (centre - width / 2.0, centre + width / 2.0);
        // Nominal borders, each pass at least 2.2 mm (≈ 105 px) wide.
        let mut cuts: Vec<f64> = (0..=n).map(|i| gl + width * i as f64 / n as f64).collect();
        for c in cuts.iter_mut().take(n).skip(1) {
            *c += uniform(rng, -0.2, 0.2) * width / n as f64;
        }
        let two_layers = n >= 4 && rng.random::<f64>() < 0.5;
        let upper: Vec<bool> = if two_layers {
            let m = rng.random_range(1..=(n - 2).min(3));
            let left = rng.random::<bool>();
            (0..n).map(|i| if left { i < m } else { i >= n - m }).collect()
        } else {
            vec![false; n]
        };
        let layer_h = uniform(rng, 0.8, 2.0);
        let crown_lo = if hard { 0.2 } else { 0.3 };
        let base_mm = 0.0;
        let passes = (0..n)
            .map(|i| {
                let crown = uniform(rng, crown_lo, 1.0);
                let up = upper.get(i).copied().unwrap_or(false);
                let hw = (cuts[i + 1] - cuts[i]) / 2.0;
                // An upper pass spreads over its neighbours: shrink its cap so
                // that it meets them near the nominal cut.
                let hw = if up { hw / (1.0 + layer_h / crown).sqrt() * uniform(rng, 1.0, 1.1) } else { hw };
                Pass {
                    centre_mm: (cuts[i] + cuts[i + 1]) / 2.0 + uniform(rng, -0.1, 0.1),
                    half_width_mm: hw * uniform(rng, 1.0, 1.12),
                    crown_mm: crown,
                    skew: uniform(rng, -0.15, 0.15),
                    base_mm: if up { base_mm + layer_h } else { base_mm },
                    layer: u8::from(up),
                    meander: [
                        uniform(rng, 0.0, if hard { 0.35 } else { 0.2 }),
                        uniform(rng, 25.0, 80.0),
                        uniform(rng, 0.0, std::f64::consts::TAU),
                    ],
                    ripple_phase: uniform(rng, 0.0, std::f64::consts::TAU),
                }
            })
            .collect();
        Self {
            passes,
            walls: [
                [gl, uniform(rng, 35f64, 65.0).to_radians().tan()],
                [gr, uniform(rng, 35f64, 65.0).to_radians().tan()],
            ],
            base_mm,
            top_mm: base_mm + uniform(rng, 0.8, 2.5) + if two_layers { layer_h } else { 0.0 },
            ripple: [uniform(rng, 0.008, 0.03), uniform(rng, 0.7, 1.5), uniform(rng, 0.3, 1.2)],
            albedo: [uniform(rng, 0.6, 0.9), uniform(rng, 0.7, 1.0)],
            texture_seed: rng.random(),
        }
    }

    /// Every border visible and the passes at least 2 mm apart along the weld.
    fn is_sane(&self) -> bool {
        for y in [-30.0, -15.0, 0.0, 15.0, 30.0, 45.0] {
            let Some(b) = self.borders_x(y) else {
                return false;
            };
            if b.windows(2).any(|w| w[1] - w[0] < 2.0) {
                return false;
            }
            for (k, &x) in b.iter().enumerate() {
                let h = self.crossing_value(k, x, y);
                let others = self.profiles(x, y);
                if others.iter().enumerate().any(|(i, &v)| i != k && i != k + 1 && v > h - 2.0 * FILLET_MM) {
                    return false;
                }
            }
        }
        true
    }

    /// Value of profile `i` (0: left wall, 1..=n: passes, n+1: right wall) at `(x, y)`.
    fn profile(&self, i: usize, x: f64, y: f64) -> f64 {
        let n = self.passes.len();
        if i == 0 {
            let [x0, t] = self.walls[0];
            return self.base_mm + (x0 - x) * t;
        }
        if i == n + 1 {
            let [x0, t] = self.walls[1];
            return self.base_mm + (x - x0) * t;
        }
        let Some(p) = self.passes.get(i - 1) else {
            return f64::NEG_INFINITY;
        };
        let xi = (x - p.centre(y)) / p.half_width_mm;
        let cap = (1.0 - xi * xi) * (1.0 + p.skew * xi);
        let [ra, rl, rc] = self.ripple;
        let inside = (1.0 - xi * xi).max(0.0);
        let ripple = ra * inside * (std::f64::consts::TAU * (y + rc * xi * xi) / rl + p.ripple_phase).sin();
        p.base_mm + p.crown_mm * cap + ripple
    }

    fn profiles(&self, x: f64, y: f64) -> Vec<f64> {
        (0..self.passes.len() + 2).map(|i| self.profile(i, x, y)).collect()
    }

    fn crossing_value(&self, k: usize, x: f64, y: f64) -> f64 {
        self.profile(k, x, y).max(self.profile(k + 1, x, y))
    }

    /// Height of the surface at workpiece `(x, y)`.
    pub fn height_at(&self, x: f64, y: f64) -> f64 {
        let (mut a, mut b) = (f64::NEG_INFINITY, f64::NEG_INFINITY);
        for i in 0..self.passes.len() + 2 {
            let v = self.profile(i, x, y);
            if v > a {
                b = a;
                a = v;
            } else if v > b {
                b = v;
            }
        }
        let fill = a + FILLET_MM * (1.0 + ((b - a) / FILLET_MM).exp()).ln();
        // Soft minimum with the plate top: a rounded plate edge.
        let t = self.top_mm;
        let (lo, hi) = if fill < t { (fill, t) } else { (t, fill) };
        lo - FILLET_MM * (1.0 + ((lo - hi) / FILLET_MM).exp()).ln()
    }

    /// The border x (left to right) at workpiece row `y`: crossings of adjacent profiles.
    pub fn borders_x(&self, y: f64) -> Option<Vec<f64>> {
        let n = self.passes.len();
        let mut out = Vec::with_capacity(n + 1);
        for k in 0..=n {
            let guess = if k == 0 {
                self.walls[0][0]
            } else if k == n {
                self.walls[1][0]
            } else {
                let (a, b) = (self.passes.get(k - 1)?, self.passes.get(k)?);
                let (ca, cb) = (a.centre(y), b.centre(y));
                ((ca + a.half_width_mm) + (cb - b.half_width_mm)) / 2.0
            };
            let g = |x: f64| self.profile(k, x, y) - self.profile(k + 1, x, y);
            let (mut lo, mut hi) = (guess - 1.8, guess + 1.8);
            if !(g(lo) > 0.0 && g(hi) < 0.0) {
                return None;
            }
            for _ in 0..60 {
                let mid = 0.5 * (lo + hi);
                if g(mid) > 0.0 {
                    lo = mid;
                } else {
                    hi = mid;
                }
            }
            out.push(0.5 * (lo + hi));
        }
        Some(out)
    }
}

/// The scene as seen at one frame: the workpiece shifted by `offset_mm` along the weld.
struct Shifted<'a> {
    scene: &'a MultipassScene,
    offset_mm: f64,
}

impl Surface for Shifted<'_> {
    fn height(&self, x: f64, y: f64) -> Option<f64> {
        Some(self.scene.height_at(x, y + self.offset_mm))
    }

    fn reflectance(&self, _x: f64, _y: f64) -> f64 {
        1.0
    }
}

/// The paper's sensor: 1600×1200, ≈ 0.021 mm/px, the sheet near the middle row.
pub fn draw_sensor<R: Rng>(rng: &mut R, shift: u8) -> Sensor {
    let hard = shift > 0;
    let standoff_mm = uniform(rng, 95.0, 110.0);
    let field_mm = if hard { uniform(rng, 31.0, 36.0) } else { uniform(rng, 33.0, 34.0) };
    let f = WIDTH as f64 * standoff_mm / field_mm;
    let k1 = if hard { uniform(rng, -0.2, 0.05) } else { uniform(rng, -0.06, 0.02) };
    let camera = Camera {
        width: WIDTH as u32,
        height: HEIGHT as u32,
        fx: f * uniform(rng, 0.997, 1.003),
        fy: f * uniform(rng, 0.997, 1.003),
        cx: (WIDTH as f64 - 1.0) / 2.0 + uniform(rng, -8.0, 8.0),
        cy: (HEIGHT as f64 - 1.0) / 2.0 + uniform(rng, -8.0, 8.0),
        distortion: vec![k1, uniform(rng, -0.03, 0.03), uniform(rng, -5e-4, 5e-4), uniform(rng, -5e-4, 5e-4), 0.0],
    };
    let incidence = if hard { uniform(rng, 28.0, 42.0) } else { uniform(rng, 33.0, 37.0) }.to_radians();
    let roll = if hard { uniform(rng, -2.0, 2.0) } else { uniform(rng, -0.3, 0.3) }.to_radians();
    let through = Vec3::new(0.0, uniform(rng, -0.8, 0.8), standoff_mm);
    let plane = super::laser::sheet(incidence, roll, &through);
    Sensor { camera, plane, standoff_mm }
}

/// Per-stream lighting and motion.
#[derive(Debug, Clone)]
struct Rig {
    /// Light positions across the weld and height (mm), left and right.
    lights: [[f64; 2]; 2],
    /// Irradiance of each light at 30 mm on a facing surface (DN).
    power_dn: [f64; 2],
    /// Diffuse weight and specular weight, Phong exponent.
    brdf: [f64; 3],
    /// Travel per frame (mm).
    step_mm: f64,
    /// Stand-off vibration σ (mm) per frame.
    vibration_mm: f64,
    /// Stripe: sheet σ (mm), peak (DN), speckle contrast.
    stripe: [f64; 3],
    /// Arc: peak (DN), decay length (px), probability of a dark phase.
    arc: [f64; 3],
    /// Mean number of spatter streaks per frame.
    spatter_rate: f64,
    /// Blur σ (px), vignetting, shot gain, read noise σ.
    optics: [f64; 4],
}

impl Rig {
    fn draw<R: Rng>(rng: &mut R, shift: u8) -> Self {
        let hard = shift > 0;
        let elev = uniform(rng, 30.0f64, 50.0).to_radians();
        let dist = uniform(rng, 28.0, 34.0);
        let place = |s: f64| [s * dist * elev.cos(), dist * elev.sin()];
        Self {
            lights: [place(-1.0), place(1.0)],
            power_dn: [uniform(rng, 150.0, 210.0), uniform(rng, 150.0, 210.0)],
            brdf: [uniform(rng, 0.7, 0.9), uniform(rng, 0.1, 0.4), uniform(rng, 8.0, 30.0)],
            step_mm: if hard { uniform(rng, 0.13, 0.3) } else { 4.0 / 30.0 * uniform(rng, 0.95, 1.05) },
            vibration_mm: if hard { 0.02 } else { 0.003 },
            stripe: if hard {
                [uniform(rng, 0.09, 0.16), uniform(rng, 110.0, 190.0), uniform(rng, 0.35, 0.6)]
            } else {
                [uniform(rng, 0.06, 0.1), uniform(rng, 170.0, 240.0), uniform(rng, 0.2, 0.4)]
            },
            arc: if hard {
                [uniform(rng, 120.0, 400.0), uniform(rng, 250.0, 600.0), 0.35]
            } else {
                [uniform(rng, 60.0, 220.0), uniform(rng, 200.0, 450.0), 0.45]
            },
            spatter_rate: if hard { 30.0 } else { 10.0 },
            optics: if hard {
                [uniform(rng, 0.7, 1.3), uniform(rng, 0.05, 0.3), uniform(rng, 0.1, 0.3), uniform(rng, 1.0, 2.5)]
            } else {
                [uniform(rng, 0.5, 0.9), uniform(rng, 0.05, 0.2), uniform(rng, 0.05, 0.15), uniform(rng, 0.5, 1.2)]
            },
        }
    }
}

/// The height field, albedo and cast shadows sampled on a grid in workpiece coordinates.
struct Grid {
    x0: f64,
    y0: f64,
    nx: usize,
    ny: usize,
    h: Vec<f32>,
    albedo: Vec<f32>,
    /// Lit fraction under L1 and L2.
    lit: [Vec<f32>; 2],
}

impl Grid {
    fn build(scene: &MultipassScene, rig: &Rig, x_range: [f64; 2], y_range: [f64; 2]) -> Self {
        let nx = ((x_range[1] - x_range[0]) / GRID_MM).ceil() as usize + 2;
        let ny = ((y_range[1] - y_range[0]) / GRID_MM).ceil() as usize + 2;
        let (x0, y0) = (x_range[0], y_range[0]);
        let mut h = vec![0.0f32; nx * ny];
        let mut albedo = vec![0.0f32; nx * ny];
        let tex = ValueNoise::new(scene.texture_seed);
        let grain = ValueNoise::new(scene.texture_seed ^ 0x5EED);
        let threads = std::thread::available_parallelism().map_or(1, |n| n.get()).clamp(1, 8);
        let rows_per = ny.div_ceil(threads).max(1);
        std::thread::scope(|s| {
            for (t, (hc, ac)) in h.chunks_mut(rows_per * nx).zip(albedo.chunks_mut(rows_per * nx)).enumerate() {
                let tex = &tex;
                let grain = &grain;
                s.spawn(move || {
                    for (r, (hr, ar)) in hc.chunks_mut(nx).zip(ac.chunks_mut(nx)).enumerate() {
                        let y = y0 + (t * rows_per + r) as f64 * GRID_MM;
                        for (i, (hv, av)) in hr.iter_mut().zip(ar.iter_mut()).enumerate() {
                            let x = x0 + i as f64 * GRID_MM;
                            let z = scene.height_at(x, y);
                            *hv = z as f32;
                            let on_fill = z < scene.top_mm - 0.05
                                && scene.passes.iter().any(|p| (x - p.centre(y)).abs() < p.half_width_mm * 1.3);
                            let a = if on_fill { scene.albedo[1] } else { scene.albedo[0] };
                            let t = 0.75
                                + 0.35 * tex.fractal(x * 1.5, y * 1.5, 3)
                                + 0.2 * (grain.at(x * 12.0, y * 12.0) - 0.5);
                            *av = (a * t) as f32;
                        }
                    }
                });
            }
        });
        // Cast shadows of a line light along y: a horizon sweep along each row,
        // away from the light, with the local elevation of the light.
        let mut lit = [vec![1.0f32; nx * ny], vec![1.0f32; nx * ny]];
        for (side, l) in lit.iter_mut().enumerate() {
            let [lx, lh] = rig.lights[side];
            for r in 0..ny {
                let row = &h[r * nx..(r + 1) * nx];
                let out = &mut l[r * nx..(r + 1) * nx];
                let mut horizon = f64::NEG_INFINITY;
                let order: Box<dyn Iterator<Item = usize>> =
                    if side == 0 { Box::new(0..nx) } else { Box::new((0..nx).rev()) };
                for i in order {
                    let x = x0 + i as f64 * GRID_MM;
                    let z = f64::from(row[i]);
                    let tan_e = (lh - z) / (lx - x).abs().max(1.0);
                    horizon -= GRID_MM * tan_e;
                    if z >= horizon {
                        horizon = z;
                    } else {
                        // Soft penumbra over 0.05 mm of depth.
                        out[i] = (1.0 - ((horizon - z) / 0.05).min(1.0)) as f32;
                    }
                }
            }
        }
        Self { x0, y0, nx, ny, h, albedo, lit }
    }

    /// Bilinear sample of `buf` at `(x, y)`; cells clamp at the edges.
    fn sample(&self, buf: &[f32], x: f64, y: f64) -> f64 {
        let fx = ((x - self.x0) / GRID_MM).clamp(0.0, (self.nx - 2) as f64);
        let fy = ((y - self.y0) / GRID_MM).clamp(0.0, (self.ny - 2) as f64);
        let (i, j) = (fx as usize, fy as usize);
        let (tx, ty) = ((fx - i as f64) as f32, (fy - j as f64) as f32);
        let at = |ii: usize, jj: usize| buf.get(jj * self.nx + ii).copied().unwrap_or(0.0);
        let a = at(i, j) + (at(i + 1, j) - at(i, j)) * tx;
        let b = at(i, j + 1) + (at(i + 1, j + 1) - at(i, j + 1)) * tx;
        f64::from(a + (b - a) * ty)
    }
}

/// A stream: the scene, the rig and the pose, with the grid and the rays.
pub struct Stream {
    /// The sensor.
    pub sensor: Sensor,
    /// The workpiece.
    pub scene: MultipassScene,
    pose: Pose,
    rig: Rig,
    grid: Grid,
    rays: RayTable,
    frames: usize,
}

impl Stream {
    /// Draws a stream of `frames` frames. `rng_scene` draws the workpiece, the rig and the pose.
    pub fn new<R: Rng>(sensor: Sensor, rng_scene: &mut R, shift: u8, frames: usize) -> crate::Result<Self> {
        let scene = MultipassScene::draw(rng_scene, shift);
        let rig = Rig::draw(rng_scene, shift);
        let (ax, ay, az) = if shift > 0 { (2.0, 3.0, 3.0) } else { (0.3, 0.3, 1.0) };
        let tilt = Rotation3::from_euler_angles(
            uniform(rng_scene, -ax, ax).to_radians(),
            uniform(rng_scene, -ay, ay).to_radians(),
            uniform(rng_scene, -az, az).to_radians(),
        );
        let pose = Pose { tilt, standoff_mm: sensor.standoff_mm + uniform(rng_scene, -0.5, 0.5) };
        let rays = RayTable::new(&sensor.camera)
            .map_err(|e| crate::DataError::Calibration { path: "simulated multipass sensor".into(), source: e })?;
        let half_w = 0.5 * WIDTH as f64 * sensor.standoff_mm / sensor.camera.fx + 3.0;
        let half_h = 0.5 * HEIGHT as f64 * sensor.standoff_mm / sensor.camera.fy + 3.0;
        let travel = rig.step_mm * frames as f64 + 1.0;
        let grid = Grid::build(&scene, &rig, [-half_w, half_w], [-half_h, half_h + travel]);
        Ok(Self { sensor, scene, pose, rig, grid, rays, frames })
    }

    fn offset(&self, j: usize) -> f64 {
        self.rig.step_mm * j as f64
    }

    /// Truth of frame `j` (FORMATS.md `multipass` keys plus `borders_v_px`, `pass_layer`).
    pub fn truth(&self, j: usize) -> Value {
        let offset = self.offset(j);
        let surface = Shifted { scene: &self.scene, offset_mm: offset };
        let n = self.scene.passes.len();
        let (mut us, mut vs, mut mm) = (Vec::new(), Vec::new(), Vec::new());
        for k in 0..=n {
            // The border crossing the sheet: alternate the crossing at the
            // section's y and the section's y at the crossing.
            let mut x = self.scene.borders_x(offset).and_then(|b| b.get(k).copied()).unwrap_or(0.0);
            let mut y = 0.0;
            for _ in 0..6 {
                y = stripe_section_y(&surface, &self.sensor, &self.pose, x);
                x = self.scene.borders_x(y + offset).and_then(|b| b.get(k).copied()).unwrap_or(x);
            }
            let hgt = self.scene.height_at(x, y + offset);
            let p = self.pose.to_camera(x, y, hgt);
            let px = project_world(&self.sensor, &self.pose, x, y, hgt);
            us.push(px.map(|p| p[0]));
            vs.push(px.map(|p| p[1]));
            mm.push([p.x, p.y, p.z]);
        }
        let layers: Vec<u8> = self.scene.passes.iter().map(|p| p.layer).collect();
        json!({ "borders_u_px": us, "borders_v_px": vs, "borders_mm": mm, "pass_layer": layers })
    }

    /// Renders frame `j` (lit by `LIGHTS[j % 3]`) as 8-bit pixels.
    pub fn render<R: Rng>(&self, rng: &mut R, j: usize) -> Vec<u8> {
        let light = j % 3;
        let offset = self.offset(j);
        let standoff = self.pose.standoff_mm + gauss(rng) * self.rig.vibration_mm;
        let inv = self.pose.tilt.inverse();
        let rig = &self.rig;
        // Arc glow from the torch above the top edge, dark in short-circuit phases.
        let arc_peak =
            if rng.random::<f64>() < rig.arc[2] { uniform(rng, 0.0, 8.0) } else { rig.arc[0] * uniform(rng, 0.3, 1.0) };
        let torch = [uniform(rng, 0.35, 0.65) * WIDTH as f64, -uniform(rng, 150.0, 400.0)];
        let arc_len = rig.arc[1] * uniform(rng, 0.8, 1.2);
        let speck = if light == 2 { speckle(rng, WIDTH, HEIGHT, 0.9) } else { Vec::new() };
        let [sheet_sigma, stripe_peak, contrast] = rig.stripe;
        let plane = &self.sensor.plane;
        let mut img = vec![0.0f32; WIDTH * HEIGHT];
        let cam = &self.sensor.camera;
        let diag2 = ((WIDTH * WIDTH + HEIGHT * HEIGHT) as f64) / 4.0;
        for v in 0..HEIGHT {
            for u in 0..WIDTH {
                let Some(ray) = self.rays.ray(u as f64, v as f64) else {
                    continue;
                };
                let q = inv * ray;
                let qz = q.z.max(1e-6);
                let mut s = standoff / qz;
                let (mut x, mut y) = (0.0, 0.0);
                for _ in 0..RAY_ITERATIONS {
                    x = s * q.x;
                    y = -s * q.y;
                    let hs = self.grid.sample(&self.grid.h, x, y + offset);
                    s = (standoff - hs) / qz;
                }
                let yw = y + offset;
                let hgt = standoff - s * qz;
                let mut value = 0.0;
                if light < 2 {
                    let d = GRID_MM;
                    let gx = (self.grid.sample(&self.grid.h, x + d, yw) - self.grid.sample(&self.grid.h, x - d, yw))
                        / (2.0 * d);
                    let gy = (self.grid.sample(&self.grid.h, x, yw + d) - self.grid.sample(&self.grid.h, x, yw - d))
                        / (2.0 * d);
                    let nrm = Vector3::new(-gx, -gy, 1.0).normalize();
                    let [lx, lh] = rig.lights[light];
                    let to_l = Vector3::new(lx - x, 0.0, lh - hgt);
                    let r = to_l.norm().max(1.0);
                    let l = to_l / r;
                    let view = Vector3::new(-q.x, q.y, q.z).normalize();
                    let half = (l + view).normalize();
                    let ndl = nrm.dot(&l).max(0.0);
                    let spec = nrm.dot(&half).max(0.0).powf(rig.brdf[2]);
                    let lit = self.grid.sample(&self.grid.lit[light], x, yw);
                    let alb = self.grid.sample(&self.grid.albedo, x, yw);
                    value = rig.power_dn[light] * (30.0 / r) * lit * (alb * rig.brdf[0] * ndl + rig.brdf[1] * spec);
                } else {
                    let p = ray * s;
                    let dist = plane.distance(&p);
                    if dist.abs() < 5.0 * sheet_sigma {
                        let sp = f64::from(speck.get(v * WIDTH + u).copied().unwrap_or(1.0));
                        let alb = self.grid.sample(&self.grid.albedo, x, yw);
                        value = stripe_peak
                            * alb
                            * (-dist * dist / (2.0 * sheet_sigma * sheet_sigma)).exp()
                            * (1.0 - contrast + contrast * sp);
                    }
                }
                let dd = ((u as f64 - torch[0]).powi(2) + (v as f64 - torch[1]).powi(2)).sqrt();
                value += arc_peak * (-(dd - torch[1].abs()).max(0.0) / arc_len).exp();
                let (du, dv) = (u as f64 - cam.cx, v as f64 - cam.cy);
                let vig = 1.0 - rig.optics[1] * (du * du + dv * dv) / diag2;
                if let Some(px) = img.get_mut(v * WIDTH + u) {
                    *px = (value * vig) as f32;
                }
            }
        }
        self.add_spatter(rng, &mut img, torch);
        gaussian_blur(&mut img, WIDTH, HEIGHT, rig.optics[0]);
        let [_, _, gain, read] = rig.optics;
        img.iter()
            .map(|&x| {
                let x = f64::from(x).max(0.0);
                (x + gauss(rng) * (gain * x + read * read).sqrt()).round().clamp(0.0, FULL_SCALE_DN) as u8
            })
            .collect()
    }

    /// Spatter: bright streaks flying away from the torch.
    fn add_spatter<R: Rng>(&self, rng: &mut R, img: &mut [f32], torch: [f64; 2]) {
        let count = (self.rig.spatter_rate * uniform(rng, 0.3, 1.7)) as usize;
        for _ in 0..count {
            let (u0, v0) = (uniform(rng, 0.0, WIDTH as f64), uniform(rng, 0.0, HEIGHT as f64 * 0.9));
            let dir = (v0 - torch[1]).atan2(u0 - torch[0]) + uniform(rng, -0.3, 0.3);
            let len = uniform(rng, 20.0, 160.0);
            let (u1, v1) = (u0 + len * dir.cos(), v0 + len * dir.sin());
            let radius = uniform(rng, 0.8, 2.5);
            let peak = uniform(rng, 150.0, 450.0);
            let steps = len.ceil() as usize;
            for i in 0..=steps {
                let t = i as f64 / steps as f64;
                let (cu, cv) = (u0 + (u1 - u0) * t, v0 + (v1 - v0) * t);
                let r = radius.ceil() as isize + 1;
                for v in (cv as isize - r).max(0)..(cv as isize + r + 1).min(HEIGHT as isize) {
                    for u in (cu as isize - r).max(0)..(cu as isize + r + 1).min(WIDTH as isize) {
                        let d2 = (u as f64 - cu).powi(2) + (v as f64 - cv).powi(2);
                        if let Some(p) = img.get_mut(v as usize * WIDTH + u as usize) {
                            *p = p.max((peak * (-d2 / (radius * radius)).exp()) as f32);
                        }
                    }
                }
            }
        }
    }

    /// Number of frames the stream was built for.
    pub fn frames(&self) -> usize {
        self.frames
    }
}

/// Writes a stream of `req.count` frames (`mp_NNNNN.png` + sidecars), the
/// calibration and a manifest whose label is the frame's light.
pub fn simulate_stream(req: &super::SimRequest) -> crate::Result<super::SimSummary> {
    use crate::capture::{Kind, Sidecar, save_png8, save_sidecar};
    let sensor = draw_sensor(&mut super::rng_for(req.seed, 0), req.shift);
    crate::calib::save_calibration(&sensor.calibration(), &req.out.join(super::CALIBRATION_FILE))?;
    let stream = Stream::new(sensor, &mut super::rng_for(req.seed, 1), req.shift, req.count)?;
    let write = |_: &mut (), j: usize| -> crate::Result<std::path::PathBuf> {
        let mut rng = super::rng_for(req.seed, j as u64 + 2);
        let dn = stream.render(&mut rng, j);
        let path = req.out.join(format!("mp_{j:05}.png"));
        let gray = features::image::GrayImage::from_u8(WIDTH, HEIGHT, &dn)
            .map_err(|e| crate::DataError::Encode { path: path.clone(), problem: e.to_string() })?;
        save_png8(&gray, &path)?;
        let sidecar = Sidecar {
            kind: Kind::Multipass,
            calibration: Some(super::CALIBRATION_FILE.into()),
            light: LIGHTS.get(j % 3).map(|l| l.to_string()),
            sequence: Some(j as u64),
            timestamp_us: Some(j as u64 * FRAME_US),
            robot_pose: None,
            stage_mm: None,
            truth: Some(stream.truth(j)),
        };
        save_sidecar(&path, &sidecar)?;
        Ok(path)
    };
    let all = crate::pool::map_indexed(req.count, || (), write).ok_or_else(|| crate::DataError::Dataset {
        path: req.out.clone(),
        problem: "a simulation thread failed".into(),
    })?;
    let mut captures = Vec::with_capacity(all.len());
    let mut manifest = String::from("path,label,split\n");
    for (j, r) in all.into_iter().enumerate() {
        let path = r?;
        let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
        manifest.push_str(&format!("{name},{},train\n", LIGHTS.get(j % 3).copied().unwrap_or("sls")));
        captures.push(path);
    }
    let mpath = req.out.join("manifest.csv");
    crate::write_atomic(&mpath, manifest.as_bytes())?;
    Ok(super::SimSummary { captures })
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    type R = std::result::Result<(), Box<dyn std::error::Error>>;

    #[test]
    fn borders_are_crossings_of_adjacent_profiles() -> R {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(4);
        for shift in [0u8, 1] {
            let s = MultipassScene::draw(&mut rng, shift);
            let b = s.borders_x(3.0).ok_or("no borders")?;
            assert_eq!(b.len(), s.passes.len() + 1);
            for (k, &x) in b.iter().enumerate() {
                // Adjacent profiles agree at the border; the surface there is within the fillet.
                let (l, r) = (s.profile(k, x, 3.0), s.profile(k + 1, x, 3.0));
                assert!((l - r).abs() < 1e-9, "{l} {r}");
                let h = s.height_at(x, 3.0);
                assert!(h >= l - 1e-9 && h < l + FILLET_MM, "{h} {l}");
            }
            assert!(b.windows(2).all(|w| w[1] - w[0] >= 2.0));
        }
        Ok(())
    }

    #[test]
    fn a_flat_pass_by_hand() {
        let p = Pass {
            centre_mm: 1.0,
            half_width_mm: 2.0,
            crown_mm: 0.5,
            skew: 0.0,
            base_mm: 0.0,
            layer: 0,
            meander: [0.0, 30.0, 0.0],
            ripple_phase: 0.0,
        };
        let q = Pass { centre_mm: 5.0, ..p.clone() };
        let s = MultipassScene {
            passes: vec![p, q],
            walls: [[-1.0, 1.0], [7.0, 1.0]],
            base_mm: 0.0,
            top_mm: 3.0,
            ripple: [0.0, 1.0, 0.0],
            albedo: [1.0, 1.0],
            texture_seed: 0,
        };
        let b = s.borders_x(0.0).unwrap_or_default();
        // Two equal parabolas centred at 1 and 5 meet at 3; walls meet the caps
        // where 0.5 (1 − ξ²) = (−1 − x): ξ = (x − 1)/2.
        assert_eq!(b.len(), 3);
        assert!((b[1] - 3.0).abs() < 1e-9);
        let x = b[0];
        assert!((0.5 * (1.0 - ((x - 1.0) / 2.0).powi(2)) - (-1.0 - x)).abs() < 1e-9);
    }
}
