//! Resistance spot-weld nuggets under a ring light (papers/spot-weld-fsvm-2020.txt
//! §4–5): zinc-coated sheet, the heat-affected zone (outer ellipse), the
//! electrode imprint over the fusion zone (inner ellipse), in the seven
//! failure modes of the paper's Fig. 6.
//!
//! Geometry: the fusion zone's diameter follows the sheet thickness, d = 4√t
//! mm, t drawn from the paper's Table 3; the heat-affected zone is 1.4–1.75 d
//! across. The camera sees about [`FIELD_MM`] of sheet across its height, the
//! stand-off (scale) varies by ±6 % (shift 0) or 0.75–1.3× (shift 1).
//! Intensities are 8-bit DN before quantisation. Every random choice comes
//! from the caller's stream. Shift 1 adds uneven lighting, stains, dust,
//! defocus blur and another scale, and the looks of other cameras, ring
//! lights and coatings (issue 19): a spangled sheet of polygonal zinc grains
//! with brushed texture (half the captures), a brighter sheet, a soft
//! heat-affected zone (2–8× the edge width, half), and a fusion zone darker
//! than the zone around it with the ring light's thin glint on its edge
//! (40 %). Shift 0 draws exactly as before these were added.

use std::f64::consts::PI;

use rand::Rng;
use rand_chacha::ChaCha8Rng;
use serde_json::{Value, json};

use std::path::PathBuf;

use super::noise::{ValueNoise, gauss, gaussian_blur, uniform};
use super::{CALIBRATION_FILE, SimRequest};
use crate::capture::{Kind, Sidecar, save_png8, save_sidecar};
use crate::{DataError, Result};

/// Sheet thicknesses of the paper's Table 3 (mm, each of two sheets).
pub const THICKNESS_MM: [f64; 8] = [1.0, 1.12, 1.25, 1.4, 1.5, 1.6, 1.8, 2.0];
/// Sheet seen across the image height at the nominal stand-off (mm).
pub const FIELD_MM: f64 = 18.0;

/// The seven failure modes, in the order of the paper's Table 4.
pub const MODES: [&str; 7] = ["normal", "expulsion", "blowhole", "pitting", "deformed", "crack", "skidding"];

/// Camera of a nugget capture.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NuggetCamera {
    /// The paper's MER-125-30UM, 1292×964.
    Paper,
    /// A 640×480 camera.
    Vga,
}

impl NuggetCamera {
    /// Width and height in pixels.
    pub fn size(self) -> (usize, usize) {
        match self {
            Self::Paper => (1292, 964),
            Self::Vga => (640, 480),
        }
    }

    /// Nominal scale (mm per pixel).
    pub fn mm_per_px(self) -> f64 {
        FIELD_MM / self.size().1 as f64
    }
}

/// An ellipse in pixels: centre, semi-axes (a ≥ b), angle of the major axis
/// from +u towards +v (degrees).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SimEllipse {
    /// Centre column.
    pub cx: f64,
    /// Centre row.
    pub cy: f64,
    /// Semi-major axis.
    pub a: f64,
    /// Semi-minor axis.
    pub b: f64,
    /// Major-axis angle (degrees).
    pub angle_deg: f64,
}

impl SimEllipse {
    /// Normalised radius: 1 on the ellipse, 0 at the centre.
    fn rho(&self, u: f64, v: f64) -> f64 {
        let (s, c) = self.angle_deg.to_radians().sin_cos();
        let (du, dv) = (u - self.cx, v - self.cy);
        let x = c * du + s * dv;
        let y = -s * du + c * dv;
        ((x / self.a).powi(2) + (y / self.b).powi(2)).sqrt()
    }

    /// A point at normalised radius `r` and parametric angle `t`.
    fn point(&self, r: f64, t: f64) -> (f64, f64) {
        let (s, c) = self.angle_deg.to_radians().sin_cos();
        let (x, y) = (r * self.a * t.cos(), r * self.b * t.sin());
        (self.cx + c * x - s * y, self.cy + s * x + c * y)
    }

    fn json(&self) -> Value {
        json!({ "cx": self.cx, "cy": self.cy, "a": self.a, "b": self.b, "angle_deg": self.angle_deg })
    }
}

/// A dark (or bright) round mark: centre, radius, depth in DN (negative: dark).
#[derive(Debug, Clone, Copy)]
struct Spot {
    u: f64,
    v: f64,
    r: f64,
    dn: f64,
}

/// A simulated nugget: the image and its truth.
#[derive(Debug, Clone)]
pub struct Nugget {
    /// Width in pixels.
    pub width: usize,
    /// Height in pixels.
    pub height: usize,
    /// 8-bit pixels, row-major.
    pub dn: Vec<u8>,
    /// Failure mode (one of [`MODES`]).
    pub mode: &'static str,
    /// Heat-affected zone.
    pub outer: SimEllipse,
    /// Fusion zone.
    pub inner: SimEllipse,
    /// Sheet thickness (mm).
    pub thickness_mm: f64,
}

impl Nugget {
    /// The sidecar truth (FORMATS.md §2, `nugget`).
    pub fn truth(&self) -> Value {
        json!({
            "failure_mode": self.mode,
            "outer": self.outer.json(),
            "inner": self.inner.json(),
            "thickness_mm": self.thickness_mm,
        })
    }
}

fn normalise_angle(deg: f64) -> f64 {
    let d = deg.rem_euclid(180.0);
    if d > 90.0 { d - 180.0 } else { d }
}

/// Chance, at shift 1, of each appearance another camera, ring light or
/// coating gives a nugget: a spangled sheet, a soft heat-affected zone, and
/// a fusion zone darker than the zone around it with the ring light's
/// reflection on its edge.
const SPANGLE_CHANCE: f64 = 0.5;
const SOFT_HAZ_CHANCE: f64 = 0.5;
const DARK_FUSION_CHANCE: f64 = 0.4;

/// One spangle grain of a zinc coating: its seed point, its brightness offset
/// (DN) and the direction and period (px) of its brushed texture.
#[derive(Debug, Clone, Copy)]
struct Grain {
    u: f64,
    v: f64,
    dn: f64,
    dir: (f64, f64),
    period: f64,
}

/// How a capture's station renders a nugget beyond the nominal look (drawn at
/// shift 1 only, so shift 0 draws exactly as before).
#[derive(Debug, Clone, Default)]
struct Appearance {
    /// Spangle grains (nearest seed wins); empty for the value-noise sheet.
    grains: Vec<Grain>,
    /// Brushed-texture amplitude inside each grain (DN).
    brush_dn: f64,
    /// Extra sheet brightness (DN): a brighter coating.
    sheet_dn: f64,
    /// Factor on the heat-affected zone's edge width (1: nominal).
    haz_soft: f64,
    /// `Some((depth below the HAZ, reflection))` for a fusion zone darker than the HAZ
    /// with the ring light's thin bright reflection on its edge (DN).
    dark_fusion: Option<(f64, f64)>,
}

impl Appearance {
    fn draw(rng: &mut ChaCha8Rng, shift: u8, w: usize, h: usize) -> Self {
        if shift == 0 {
            return Self { haz_soft: 1.0, ..Self::default() };
        }
        let mut a = Self { haz_soft: 1.0, sheet_dn: uniform(rng, 0.0, 40.0), ..Self::default() };
        if rng.random::<f64>() < SPANGLE_CHANCE {
            let n = rng.random_range(12..=40usize);
            a.grains = (0..n)
                .map(|_| {
                    let ang = uniform(rng, 0.0, PI);
                    Grain {
                        u: uniform(rng, 0.0, w as f64),
                        v: uniform(rng, 0.0, h as f64),
                        dn: uniform(rng, -14.0, 14.0),
                        dir: (ang.cos(), ang.sin()),
                        period: uniform(rng, 2.0, 5.0),
                    }
                })
                .collect();
            a.brush_dn = uniform(rng, 2.0, 7.0);
        }
        if rng.random::<f64>() < SOFT_HAZ_CHANCE {
            a.haz_soft = uniform(rng, 2.0, 8.0);
        }
        if rng.random::<f64>() < DARK_FUSION_CHANCE {
            a.dark_fusion = Some((uniform(rng, 10.0, 35.0), uniform(rng, 25.0, 60.0)));
        }
        a
    }

    /// The spangle at `(x, y)`: the nearest grain's offset and brushed texture.
    fn spangle(&self, x: f64, y: f64) -> f64 {
        let nearest = self.grains.iter().min_by(|a, b| {
            let da = (a.u - x).powi(2) + (a.v - y).powi(2);
            let db = (b.u - x).powi(2) + (b.v - y).powi(2);
            da.total_cmp(&db)
        });
        nearest.map_or(0.0, |g| {
            let s = (g.dir.0 * x + g.dir.1 * y) / g.period;
            g.dn + self.brush_dn * (2.0 * PI * s).sin()
        })
    }
}

/// Draws and renders capture number `index` (its mode cycles through [`MODES`]).
pub fn simulate_nugget(rng: &mut ChaCha8Rng, camera: NuggetCamera, shift: u8, index: usize) -> Nugget {
    let mode = MODES[index % MODES.len()];
    let (w, h) = camera.size();
    let scale = if shift > 0 { uniform(rng, 0.75, 1.3) } else { uniform(rng, 0.94, 1.06) };
    let px_per_mm = scale / camera.mm_per_px();
    let t = THICKNESS_MM[rng.random_range(0..THICKNESS_MM.len())];
    let d_mm = 4.0 * t.sqrt() * uniform(rng, 0.93, 1.07);
    let outer_a = 0.5 * d_mm * uniform(rng, 1.4, 1.75) * px_per_mm;
    let mut outer = SimEllipse {
        cx: w as f64 * (0.5 + uniform(rng, -0.08, 0.08)),
        cy: h as f64 * (0.5 + uniform(rng, -0.08, 0.08)),
        a: outer_a,
        b: outer_a * uniform(rng, 0.86, 1.0),
        angle_deg: uniform(rng, -90.0, 90.0),
    };
    let inner_a = 0.5 * d_mm * px_per_mm * uniform(rng, 0.97, 1.03);
    let off = uniform(rng, 0.0, 0.03) * outer.a;
    let dir = uniform(rng, 0.0, 2.0 * PI);
    let mut inner = SimEllipse {
        cx: outer.cx + off * dir.cos(),
        cy: outer.cy + off * dir.sin(),
        a: inner_a,
        b: inner_a * uniform(rng, 0.86, 1.0),
        angle_deg: uniform(rng, -90.0, 90.0),
    };
    // Per-mode geometry.
    let mut smear = (0.0, 0.0);
    let mut wrinkle = 0.0;
    match mode {
        "deformed" => {
            let off = uniform(rng, 0.13, 0.25) * outer.a;
            let dir = uniform(rng, 0.0, 2.0 * PI);
            inner.cx = outer.cx + off * dir.cos();
            inner.cy = outer.cy + off * dir.sin();
            outer.b = outer.a * uniform(rng, 0.72, 0.86);
            wrinkle = uniform(rng, 14.0, 26.0);
        }
        "skidding" => {
            let dir = uniform(rng, -90.0, 90.0);
            inner.angle_deg = dir;
            inner.b = inner.a * uniform(rng, 0.5, 0.68);
            inner.a *= uniform(rng, 1.05, 1.2);
            outer.angle_deg = dir + uniform(rng, -8.0, 8.0);
            outer.b = outer.a * uniform(rng, 0.72, 0.86);
            let shift_px = uniform(rng, 0.06, 0.14) * outer.a * if rng.random::<bool>() { 1.0 } else { -1.0 };
            let (s, c) = dir.to_radians().sin_cos();
            inner.cx = outer.cx + shift_px * c;
            inner.cy = outer.cy + shift_px * s;
            let len = uniform(rng, 0.12, 0.25) * inner.a;
            smear = (len * c, len * s);
        }
        _ => {}
    }
    inner.a = inner.a.min(0.85 * outer.b);
    inner.b = inner.b.min(inner.a);
    outer.angle_deg = normalise_angle(outer.angle_deg);
    inner.angle_deg = normalise_angle(inner.angle_deg);

    // Marks in the fusion zone (troughs) and outside the outer contour (spatter).
    let mut troughs: Vec<Spot> = Vec::new();
    let mut spatter: Vec<Spot> = Vec::new();
    let mut crack: Vec<(f64, f64)> = Vec::new();
    let mut crack_w = 0.0;
    let inside = |rng: &mut ChaCha8Rng, rmax: f64| {
        let r = rmax * rng.random::<f64>().sqrt();
        inner.point(r, uniform(rng, 0.0, 2.0 * PI))
    };
    match mode {
        "blowhole" => {
            for _ in 0..rng.random_range(1..=3) {
                let (u, v) = inside(rng, 0.55);
                troughs.push(Spot { u, v, r: uniform(rng, 0.1, 0.2) * inner.b, dn: -uniform(rng, 85.0, 120.0) });
            }
        }
        "pitting" => {
            for _ in 0..rng.random_range(8..=24) {
                let (u, v) = inside(rng, 0.85);
                troughs.push(Spot { u, v, r: uniform(rng, 0.025, 0.055) * inner.b, dn: -uniform(rng, 70.0, 110.0) });
            }
        }
        "expulsion" => {
            for _ in 0..rng.random_range(6..=22) {
                let r = uniform(rng, 1.08, 1.7);
                let (u, v) = outer.point(r, uniform(rng, 0.0, 2.0 * PI));
                let big = rng.random::<f64>() < 0.3;
                let rad = if big { uniform(rng, 0.04, 0.07) } else { uniform(rng, 0.015, 0.035) } * outer.a;
                let dn = if rng.random::<f64>() < 0.6 { uniform(rng, 60.0, 100.0) } else { -uniform(rng, 50.0, 80.0) };
                spatter.push(Spot { u, v, r: rad, dn });
            }
        }
        "crack" => {
            let (mut u, mut v) = inside(rng, 0.35);
            let mut heading = uniform(rng, 0.0, 2.0 * PI);
            let len = uniform(rng, 0.9, 1.6) * inner.b;
            let steps = 40;
            for _ in 0..=steps {
                crack.push((u, v));
                heading += uniform(rng, -0.35, 0.35);
                u += len / steps as f64 * heading.cos();
                v += len / steps as f64 * heading.sin();
                if inner.rho(u, v) > 0.92 {
                    heading += PI * 0.5;
                }
            }
            crack_w = (0.006 * inner.a).max(1.0) * uniform(rng, 1.0, 1.6);
        }
        _ => {}
    }
    // Nuisances of both domains: dust specks; shift 1 adds stains and more dust.
    let mut dust: Vec<Spot> = Vec::new();
    let n_dust = if shift > 0 { rng.random_range(10..=40) } else { rng.random_range(0..=6) };
    for _ in 0..n_dust {
        let r = uniform(rng, 0.5, 1.3) * (w as f64 / 1292.0).max(0.5);
        let dn = if rng.random::<bool>() { uniform(rng, 20.0, 45.0) } else { -uniform(rng, 20.0, 45.0) };
        dust.push(Spot { u: uniform(rng, 0.0, w as f64), v: uniform(rng, 0.0, h as f64), r, dn });
    }
    let mut stains: Vec<Spot> = Vec::new();
    if shift > 0 {
        for _ in 0..rng.random_range(1..=3) {
            stains.push(Spot {
                u: uniform(rng, 0.0, w as f64),
                v: uniform(rng, 0.0, h as f64),
                r: uniform(rng, 0.05, 0.15) * h as f64,
                dn: -uniform(rng, 8.0, 20.0),
            });
        }
    }
    let light_tilt = if shift > 0 { (uniform(rng, -40.0, 40.0), uniform(rng, -40.0, 40.0)) } else { (0.0, 0.0) };
    let vignette = if shift > 0 { uniform(rng, 0.1, 0.3) } else { uniform(rng, 0.0, 0.06) };
    let wrinkle_dir = uniform(rng, 0.0, PI);
    let wrinkle_period = uniform(rng, 0.15, 0.3) * h as f64;
    let base = uniform(rng, 112.0, 130.0);
    let haz_dn = base - uniform(rng, 38.0, 50.0);
    let fusion_dn = base + uniform(rng, 35.0, 55.0);
    let tex = ValueNoise::new(rng.random());
    let tex_cell = 0.03 * h as f64;
    let grain_sigma = 4.0;
    let edge_px = (0.006 * outer.a).max(0.8);
    let (sw, sc) = wrinkle_dir.sin_cos();
    let look = Appearance::draw(rng, shift, w, h);
    let haz_edge_px = edge_px * look.haz_soft;
    let fusion_dn = match look.dark_fusion {
        Some((depth, _)) => haz_dn - depth,
        None => fusion_dn,
    };

    let mut img = vec![0.0f32; w * h];
    for v in 0..h {
        for u in 0..w {
            let (x, y) = (u as f64, v as f64);
            // Sheet: spangled zinc coating.
            let mut val = base + look.sheet_dn + 22.0 * (tex.fractal(x / tex_cell, y / tex_cell, 3) - 0.5);
            if !look.grains.is_empty() {
                val += look.spangle(x, y);
            }
            if wrinkle > 0.0 {
                let s = (sc * x + sw * y) / wrinkle_period;
                val += wrinkle * (2.0 * PI * s).sin() * (1.0 + 0.5 * (PI * s * 0.37).cos());
            }
            // Heat-affected zone, with its temper rings.
            let ro = outer.rho(x, y);
            let haz = 1.0 / (1.0 + ((ro - 1.0) * outer.a / haz_edge_px).exp());
            let haz_val = haz_dn
                + 8.0 * (2.0 * PI * 2.5 * ro).cos()
                + 10.0 * (tex.at(x / tex_cell * 2.0, y / tex_cell * 2.0) - 0.5);
            val = val * (1.0 - haz) + haz_val * haz;
            // Electrode imprint over the fusion zone (smeared when skidding).
            let mut imprint = 0.0;
            let taps = if smear.0 != 0.0 || smear.1 != 0.0 { 5 } else { 1 };
            let mut ri_min = f64::INFINITY;
            for k in 0..taps {
                let f = if taps > 1 { k as f64 / (taps - 1) as f64 } else { 0.0 };
                let ri = inner.rho(x - f * smear.0, y - f * smear.1);
                ri_min = ri_min.min(ri);
                imprint += 1.0 / (1.0 + ((ri - 1.0) * inner.a / edge_px).exp());
            }
            imprint /= taps as f64;
            let rim = match look.dark_fusion {
                // The ring light's reflection: a thin bright ring on the fusion zone's edge.
                Some((_, glint)) => glint * (-((ri_min - 0.985) / 0.012).powi(2)).exp(),
                None => 28.0 * (-((ri_min - 0.9) / 0.06).powi(2)).exp(),
            };
            let fz = fusion_dn + rim - 18.0 * ri_min * ri_min + 5.0 * (2.0 * PI * 4.0 * ri_min).cos();
            val = val * (1.0 - imprint) + fz * imprint;
            img[v * w + u] = val as f32;
        }
    }
    let stamp = |img: &mut [f32], s: &Spot, rim: f64| {
        let reach = s.r * 1.6 + 2.0;
        let (u0, u1) = (((s.u - reach).floor().max(0.0)) as usize, ((s.u + reach).ceil().min(w as f64 - 1.0)) as usize);
        let (v0, v1) = (((s.v - reach).floor().max(0.0)) as usize, ((s.v + reach).ceil().min(h as f64 - 1.0)) as usize);
        for v in v0..=v1 {
            for u in u0..=u1 {
                let d = ((u as f64 - s.u).powi(2) + (v as f64 - s.v).powi(2)).sqrt();
                let core = 1.0 / (1.0 + ((d - s.r) / 0.7).exp());
                let ring = rim * (-((d - 1.25 * s.r) / (0.2 * s.r + 0.7)).powi(2)).exp();
                if let Some(p) = img.get_mut(v * w + u) {
                    *p += (s.dn * core + ring) as f32;
                }
            }
        }
    };
    for s in &troughs {
        let rim = if mode == "blowhole" { 35.0 } else { 0.0 };
        stamp(&mut img, s, rim);
    }
    for s in &spatter {
        stamp(&mut img, s, if s.dn > 0.0 { -25.0 } else { 0.0 });
    }
    for s in &dust {
        stamp(&mut img, s, 0.0);
    }
    for pair in crack.windows(2) {
        if let [(u0, v0), (u1, v1)] = pair {
            let n = ((u1 - u0).hypot(v1 - v0) * 2.0).ceil().max(1.0) as usize;
            for k in 0..n {
                let f = k as f64 / n as f64;
                let s = Spot { u: u0 + f * (u1 - u0), v: v0 + f * (v1 - v0), r: crack_w * 0.5, dn: 0.0 };
                let reach = crack_w + 2.0;
                let (ua, ub) = ((s.u - reach).max(0.0) as usize, ((s.u + reach).min(w as f64 - 1.0)) as usize);
                let (va, vb) = ((s.v - reach).max(0.0) as usize, ((s.v + reach).min(h as f64 - 1.0)) as usize);
                for v in va..=vb {
                    for u in ua..=ub {
                        let d = ((u as f64 - s.u).powi(2) + (v as f64 - s.v).powi(2)).sqrt();
                        let core = 1.0 / (1.0 + ((d - s.r) / 0.5).exp());
                        if let Some(p) = img.get_mut(v * w + u) {
                            // Darken towards a floor, so overlapping taps do not add up.
                            let target = 25.0f32;
                            *p = *p + (target - *p) * core as f32;
                        }
                    }
                }
            }
        }
    }
    for s in &stains {
        let reach = 2.5 * s.r;
        for v in ((s.v - reach).max(0.0) as usize)..((s.v + reach).min(h as f64) as usize) {
            for u in ((s.u - reach).max(0.0) as usize)..((s.u + reach).min(w as f64) as usize) {
                let d2 = ((u as f64 - s.u).powi(2) + (v as f64 - s.v).powi(2)) / (s.r * s.r);
                if let Some(p) = img.get_mut(v * w + u) {
                    *p += (s.dn * (-d2).exp()) as f32;
                }
            }
        }
    }
    // Optics: ring-light falloff, uneven lighting (shift 1), defocus.
    let (cu, cv) = (w as f64 / 2.0, h as f64 / 2.0);
    let diag2 = cu * cu + cv * cv;
    for v in 0..h {
        for u in 0..w {
            let (du, dv) = (u as f64 - cu, v as f64 - cv);
            let gain = 1.0 - vignette * (du * du + dv * dv) / diag2;
            let tilt = light_tilt.0 * du / cu + light_tilt.1 * dv / cv;
            if let Some(p) = img.get_mut(v * w + u) {
                *p = (*p as f64 * gain + tilt) as f32;
            }
        }
    }
    let blur = if shift > 0 { uniform(rng, 0.8, 2.2) } else { uniform(rng, 0.4, 0.9) } * (w as f64 / 1292.0).max(0.5);
    gaussian_blur(&mut img, w, h, blur);
    let read_noise = if shift > 0 { 4.0 } else { 2.0 };
    let dn = img
        .iter()
        .map(|&p| {
            let shot = (f64::from(p).max(0.0) * 0.05).sqrt() * gauss(rng);
            (f64::from(p) + grain_sigma * 0.5 * gauss(rng) + shot + read_noise * gauss(rng)).round().clamp(0.0, 255.0)
                as u8
        })
        .collect();
    Nugget { width: w, height: h, dn, mode, outer, inner, thickness_mm: t }
}

/// The calibration of nugget captures: a flat scale, no laser planes.
pub(super) fn calibration(camera: NuggetCamera) -> features::camera::Calibration {
    let (w, h) = camera.size();
    let f = 2.0 * h as f64;
    features::camera::Calibration {
        mm_per_px: Some(camera.mm_per_px()),
        camera: features::camera::Camera {
            width: w as u32,
            height: h as u32,
            fx: f,
            fy: f,
            cx: (w as f64 - 1.0) / 2.0,
            cy: (h as f64 - 1.0) / 2.0,
            distortion: vec![0.0; 5],
        },
        laser_planes: Vec::new(),
        tool_from_camera: None,
    }
}

pub(super) fn write_nugget(
    req: &SimRequest,
    camera: NuggetCamera,
    rng: &mut ChaCha8Rng,
    i: usize,
    stem: &str,
) -> Result<(PathBuf, String)> {
    let n = simulate_nugget(rng, camera, req.shift, i);
    let gray = features::image::GrayImage::from_u8(n.width, n.height, &n.dn)
        .map_err(|e| DataError::Encode { path: req.out.join(stem), problem: e.to_string() })?;
    let path = req.out.join(format!("{stem}.png"));
    save_png8(&gray, &path)?;
    let sidecar = Sidecar {
        kind: Kind::Nugget,
        calibration: Some(CALIBRATION_FILE.into()),
        light: Some("ring".into()),
        sequence: Some(i as u64),
        timestamp_us: None,
        robot_pose: None,
        stage_mm: None,
        truth: Some(n.truth()),
    };
    save_sidecar(&path, &sidecar)?;
    Ok((path, n.mode.to_string()))
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn modes_cycle_and_geometry_follows_thickness() {
        for i in 0..7 {
            let mut rng = ChaCha8Rng::seed_from_u64(i as u64);
            let n = simulate_nugget(&mut rng, NuggetCamera::Vga, 0, i);
            assert_eq!(n.mode, MODES[i]);
            assert_eq!(n.dn.len(), 640 * 480);
            assert!(n.outer.a >= n.outer.b && n.inner.a >= n.inner.b);
            // d = 4√t within the drawn spread, at the nominal scale ±6 %.
            let d_px = 4.0 * n.thickness_mm.sqrt() / NuggetCamera::Vga.mm_per_px();
            if n.mode != "skidding" {
                assert!((2.0 * n.inner.a / d_px - 1.0).abs() < 0.17, "inner {} vs {d_px}", 2.0 * n.inner.a);
            }
            // The fusion zone is brighter than the heat-affected zone around it.
            let at = |u: f64, v: f64| n.dn[v.round() as usize * 640 + u.round() as usize];
            let (hu, hv) = n.outer.point(0.97, 0.3);
            assert!(at(n.inner.cx, n.inner.cy) > at(hu, hv) || n.mode != "normal");
        }
    }

    #[test]
    fn same_stream_same_image() {
        let a = simulate_nugget(&mut ChaCha8Rng::seed_from_u64(5), NuggetCamera::Vga, 1, 3);
        let b = simulate_nugget(&mut ChaCha8Rng::seed_from_u64(5), NuggetCamera::Vga, 1, 3);
        assert_eq!(a.dn, b.dn);
    }
}

#[cfg(test)]
mod fit_tests {
    use super::*;
    use features::image::GrayImage;
    use features::nugget::{NuggetParams, NuggetScratch, measure_nugget};
    use rand::SeedableRng;

    /// The outer ellipse on simulated nuggets (shift 0): centre within 1 px,
    /// axes within 2 %, at both camera sizes.
    #[test]
    fn outer_ellipse_is_found_on_simulated_nuggets() -> std::result::Result<(), Box<dyn std::error::Error>> {
        let mut s = NuggetScratch::new();
        let p = NuggetParams::default();
        let (mut worst_c, mut worst_ax) = (0.0f64, 0.0f64);
        for (camera, n) in [(NuggetCamera::Vga, 28), (NuggetCamera::Paper, 7)] {
            for i in 0..n {
                let mut rng = ChaCha8Rng::seed_from_u64(1000 + i as u64);
                let nug = simulate_nugget(&mut rng, camera, 0, i);
                let img = GrayImage::from_u8(nug.width, nug.height, &nug.dn)?;
                let m = measure_nugget(&img, &p, &mut s)?;
                let c = (m.outer.cx - nug.outer.cx).hypot(m.outer.cy - nug.outer.cy);
                let ax = ((m.outer.a / nug.outer.a) - 1.0).abs().max(((m.outer.b / nug.outer.b) - 1.0).abs());
                eprintln!(
                    "{camera:?} {i} {}: centre {c:.2} px, axes {:.2} %, inner c {:.2}",
                    nug.mode,
                    100.0 * ax,
                    (m.inner.cx - nug.inner.cx).hypot(m.inner.cy - nug.inner.cy)
                );
                worst_c = worst_c.max(c);
                worst_ax = worst_ax.max(ax);
            }
        }
        eprintln!("worst centre error {worst_c:.3} px, worst axis error {:.3} %", 100.0 * worst_ax);
        assert!(worst_c <= 1.0, "centre error {worst_c} px");
        assert!(worst_ax <= 0.02, "axis error {worst_ax}");
        Ok(())
    }
}
