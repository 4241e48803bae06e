//! Simulated laser-profiler cross-sections of butt welds, with ground truth:
//! the scene of the grinding paper (Ge et al., §3.1, Fig. 3), two plates of
//! equal or unequal thickness, each optionally chamfered (bevel), joined by a
//! weld cap, seen by a profiler at about 200 mm.
//!
//! The model is built in a work frame (`u` along the plates, `h` up, toward the
//! sensor): plate A at `h = 0`, plate B at `h = t_B` (equal in 30 % of scenes,
//! else within ±3 mm); on each side, with probability ½, a straight bevel of
//! 10–45° and 1–6 mm going down from the plate edge toward the joint (a chamfer
//! removes material); and a cap 6–16 mm wide (toe to toe) and 0.5–3 mm high: a
//! concave bump on the chord between the toes (a meniscus) with its apex at
//! 35–65 % of the width and flank exponents 1.5–4 (parabolic, flatter, more
//! peaked, asymmetric), small ripples that fade toward the toes, and a contact
//! angle with the surface it meets in [`MIN_CONTACT_DEG`, `MAX_CONTACT_DEG`].
//! Visible plates are 4–12 mm; 30 % of workpieces are bent (radius 0.3–3 m, either
//! way) and 20 % are the outer wall of a vessel seen across a longitudinal seam
//! (radius 100–200 mm, the base metal a convex arc across the profile). The
//! scene is tilted, placed at 185–215 mm and sampled by [`profiler_scan`]
//! (z = distance from the sensor, larger is farther) every 0.05–0.2 mm.
//!
//! Truth, exact from the noise-free model: start/end where the cap meets the
//! bevel or plate, width their distance (Eq. 4), height the largest perpendicular
//! distance of the true cap surface (ripples included) from the start–end line,
//! searched every [`TRUTH_STEP_MM`]. Randomness only from the caller's rng.

use rand::Rng;
use rand_distr::{Distribution, Normal};

/// Smallest contact angle of the cap with the surface at a toe, degrees.
pub const MIN_CONTACT_DEG: f64 = 10.0;
/// Largest contact angle of the cap with the surface at a toe, degrees.
pub const MAX_CONTACT_DEG: f64 = 65.0;
/// Steepest cap surface in the work frame, degrees (the profiler must see it).
pub const MAX_SURFACE_DEG: f64 = 70.0;
/// Step of the dense truth search along the cap, mm.
pub const TRUTH_STEP_MM: f64 = 0.001;
/// Most samples [`profiler_scan`] produces.
pub const MAX_SCAN_POINTS: usize = 1_000_000;
/// Shift 1: probability that a point is an outlier spike (0.2–2 mm off).
pub const SPIKE_RATE: f64 = 0.005;
/// Shift 1: shortest dropout run, mm.
pub const DROPOUT_RUN_MIN_MM: f64 = 0.2;
/// Shift 1: longest dropout run, mm.
pub const DROPOUT_RUN_MAX_MM: f64 = 1.2;
/// Fraction of workpieces that are bent plates (radius [`BENT_RADIUS_MM`]).
pub const BENT_FRACTION: f64 = 0.3;
/// Radius range of bent plates, mm.
pub const BENT_RADIUS_MM: (f64, f64) = (300.0, 3000.0);
/// Fraction of workpieces that are a vessel wall seen across a longitudinal seam
/// (radius [`VESSEL_RADIUS_MM`], the wall curving across the profile).
pub const VESSEL_FRACTION: f64 = 0.2;
/// Radius range of the vessel walls, mm.
pub const VESSEL_RADIUS_MM: (f64, f64) = (100.0, 200.0);
/// Tries at drawing a cap that meets the contact-angle limits before the last draw is kept.
const MAX_SHAPE_TRIES: usize = 1000;

/// Ground truth of a simulated profile, in the profile's frame (mm).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ProfileTruth {
    /// Distance from start to end (Eq. 4), mm.
    pub width_mm: f64,
    /// Largest perpendicular distance of the cap from the start–end line, mm.
    pub height_mm: f64,
    /// Where the cap meets the bevel or plate at the beginning, `(x_mm, z_mm)`.
    pub start_mm: [f64; 2],
    /// Where the cap meets the bevel or plate at the end, `(x_mm, z_mm)`.
    pub end_mm: [f64; 2],
}

/// A simulated profile and its truth.
#[derive(Debug, Clone, PartialEq)]
pub struct SimProfile {
    /// Samples `(x_mm, z_mm)` in scan order; `None` where the profiler lost the point.
    pub points: Vec<Option<[f64; 2]>>,
    /// Ground truth of the weld.
    pub truth: ProfileTruth,
}

/// Samples `z = surface(x)` every `step_mm` from `x0` to `x1` like a laser
/// profiler: Gaussian noise of σ `noise_mm` on z, each point lost (`None`) with
/// probability `dropout`, non-finite surface values lost too. Empty for a
/// non-positive step or an empty range; at most [`MAX_SCAN_POINTS`] points.
pub fn profiler_scan<R: Rng>(
    surface: &dyn Fn(f64) -> f64,
    x0: f64,
    x1: f64,
    step_mm: f64,
    noise_mm: f64,
    dropout: f64,
    rng: &mut R,
) -> Vec<Option<[f64; 2]>> {
    if !(step_mm > 0.0 && step_mm.is_finite() && x0.is_finite() && x1.is_finite() && x1 >= x0) {
        return Vec::new();
    }
    let count = (((x1 - x0) / step_mm + 1e-9).floor() + 1.0).min(MAX_SCAN_POINTS as f64) as usize;
    let noise = Normal::new(0.0, if noise_mm.is_finite() { noise_mm.max(0.0) } else { 0.0 }).ok();
    (0..count)
        .map(|k| {
            let x = x0 + k as f64 * step_mm;
            let lost = rng.random::<f64>() < dropout;
            let e = noise.map_or(0.0, |n| n.sample(rng));
            let z = surface(x) + e;
            (!lost && z.is_finite()).then_some([x, z])
        })
        .collect()
}

/// A straight chamfer: angle below the plate, degrees, and length along its surface, mm.
#[derive(Debug, Clone, Copy)]
struct Bevel {
    angle_deg: f64,
    len: f64,
}

impl Bevel {
    fn du(&self) -> f64 {
        self.len * self.angle_deg.to_radians().cos()
    }

    fn dh(&self) -> f64 {
        self.len * self.angle_deg.to_radians().sin()
    }

    fn slope(&self) -> f64 {
        self.angle_deg.to_radians().tan()
    }
}

/// The noise-free scene in the work frame.
#[derive(Debug, Clone)]
struct Scene {
    /// Plate B top relative to plate A, mm.
    t_b: f64,
    bevel_a: Option<Bevel>,
    bevel_b: Option<Bevel>,
    /// Toes before bending: start at u = 0, h = `s_h`; end at `e_u`, `e_h`.
    s_h: f64,
    e_u: f64,
    e_h: f64,
    /// Cap bump: vertical amplitude, apex position (fraction of the width),
    /// exponents of the start and end flanks.
    amp: f64,
    apex: f64,
    expo_s: f64,
    expo_e: f64,
    /// Ripples: amplitude, wavelength, phase.
    rip_amp: f64,
    rip_len: f64,
    rip_phase: f64,
    /// Bend (bent plates or vessel wall): h += kappa · (u - bend_u)².
    kappa: f64,
    bend_u: f64,
    /// Spatter bump: centre, height, σ.
    spatter: Option<(f64, f64, f64)>,
    /// Visible plate lengths beyond the bevels, mm.
    len_a: f64,
    len_b: f64,
}

impl Scene {
    /// Bump on the chord, 0 at the toes and 1 at the apex; concave (a meniscus).
    fn cap_shape(&self, xi: f64) -> f64 {
        if xi < self.apex {
            1.0 - ((self.apex - xi) / self.apex).powf(self.expo_s)
        } else {
            1.0 - ((xi - self.apex) / (1.0 - self.apex)).powf(self.expo_e)
        }
    }

    /// Height of the unbent, spatter-free surface.
    fn base(&self, u: f64) -> f64 {
        let a_edge = -self.bevel_a.map_or(0.0, |b| b.du());
        let b_edge = self.e_u + self.bevel_b.map_or(0.0, |b| b.du());
        if u <= a_edge {
            0.0
        } else if u < 0.0 {
            -self.bevel_a.map_or(0.0, |b| b.slope()) * (u - a_edge)
        } else if u <= self.e_u {
            let xi = u / self.e_u;
            let chord = self.s_h + xi * (self.e_h - self.s_h);
            let g = self.cap_shape(xi);
            let ripple = self.rip_amp * g * (std::f64::consts::TAU * u / self.rip_len + self.rip_phase).sin();
            chord + self.amp * g + ripple
        } else if u < b_edge {
            self.t_b - self.bevel_b.map_or(0.0, |b| b.slope()) * (b_edge - u)
        } else {
            self.t_b
        }
    }

    fn bend(&self, u: f64) -> f64 {
        self.kappa * (u - self.bend_u).powi(2)
    }

    /// Height of the final surface in the work frame.
    fn h(&self, u: f64) -> f64 {
        let s = self.spatter.map_or(0.0, |(c, a, sg)| a * (-(u - c).powi(2) / (2.0 * sg * sg)).exp());
        self.base(u) + self.bend(u) + s
    }

    fn u_range(&self) -> (f64, f64) {
        let lo = -self.bevel_a.map_or(0.0, |b| b.du()) - self.len_a;
        let hi = self.e_u + self.bevel_b.map_or(0.0, |b| b.du()) + self.len_b;
        (lo, hi)
    }

    /// Contact angles at start and end (degrees) and the steepest cap angle.
    fn contact(&self) -> (f64, f64, f64) {
        let wu = self.e_u;
        let chord = (self.e_h - self.s_h) / wu;
        let s_cap = chord + self.amp * self.expo_s / self.apex / wu;
        let e_cap = chord - self.amp * self.expo_e / (1.0 - self.apex) / wu;
        let s_adj = -self.bevel_a.map_or(0.0, |b| b.slope());
        let e_adj = self.bevel_b.map_or(0.0, |b| b.slope());
        let ca = (s_cap.atan() - s_adj.atan()).to_degrees();
        let cb = (e_adj.atan() - e_cap.atan()).to_degrees();
        (ca, cb, s_cap.atan().abs().max(e_cap.atan().abs()).to_degrees())
    }
}

/// Simulates one profile of the grinding paper's scene (module doc) with truth.
///
/// `shift` 0: pitch 0.05–0.2 mm, noise σ 0.005–0.02 mm, tilt within ±3°, rare
/// single dropouts. `shift` ≥ 1: noise σ 0.03 mm, tilt within ±8°, outlier spikes,
/// dropout runs and a spatter bump on one plate.
pub fn simulate_profile<R: Rng>(rng: &mut R, shift: u8) -> SimProfile {
    let hard = shift >= 1;
    let mut scene = draw_scene(rng, hard);
    let max_tilt_deg: f64 = if hard { 8.0 } else { 3.0 };
    let tilt = rng.random_range(-1.0..1.0) * max_tilt_deg.to_radians();
    let z0 = rng.random_range(185.0..215.0);
    let x_off = rng.random_range(-5.0..5.0);
    let pitch = rng.random_range(0.05..0.2);
    let noise = if hard { 0.03 } else { rng.random_range(0.005..0.02) };
    let dropout = if hard { 0.01 } else { rng.random_range(0.0..0.005) };
    if hard {
        // Spatter on one plate, clear of its edge and of the end of the view.
        let on_a = rng.random::<bool>();
        let (lo, hi) = scene.u_range();
        let (edge_a, edge_b) =
            (-scene.bevel_a.map_or(0.0, |b| b.du()), scene.e_u + scene.bevel_b.map_or(0.0, |b| b.du()));
        let (a, b) = if on_a { (lo + 1.0, edge_a - 1.5) } else { (edge_b + 1.5, hi - 1.0) };
        if b > a {
            scene.spatter = Some((rng.random_range(a..b), rng.random_range(0.1..0.4), rng.random_range(0.1..0.35)));
        }
    }
    let (c, s) = (tilt.cos(), tilt.sin());
    let to_sensor = |u: f64, h: f64| [u * c - h * s + x_off, z0 - (u * s + h * c)];
    let sc = scene.clone();
    let surface = move |x: f64| -> f64 {
        // Solve u·cos − h(u)·sin = x − x_off by bisection (monotone: surface slopes stay below 90° − tilt).
        let target = x - x_off;
        let (mut lo, mut hi) = (target / c - 60.0, target / c + 60.0);
        for _ in 0..100 {
            let mid = 0.5 * (lo + hi);
            if mid * c - sc.h(mid) * s < target {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        let u = 0.5 * (lo + hi);
        z0 - (u * s + sc.h(u) * c)
    };
    let (u_lo, u_hi) = scene.u_range();
    let x0 = to_sensor(u_lo, scene.h(u_lo))[0];
    let x1 = to_sensor(u_hi, scene.h(u_hi))[0];
    let mut points = profiler_scan(&surface, x0, x1, pitch, noise, dropout, rng);
    if hard {
        corrupt(&mut points, pitch, rng);
    }
    let start_h = scene.h(0.0);
    let end_h = scene.h(scene.e_u);
    let start_mm = to_sensor(0.0, start_h);
    let end_mm = to_sensor(scene.e_u, end_h);
    let width_mm = ((scene.e_u).powi(2) + (end_h - start_h).powi(2)).sqrt();
    // Perpendicular distance above the chord in the work frame (rotation keeps distances).
    let (cu, ch) = (scene.e_u / width_mm, (end_h - start_h) / width_mm);
    let steps = (scene.e_u / TRUTH_STEP_MM).ceil().max(1.0) as usize;
    let height_mm = (0..=steps)
        .map(|k| {
            let u = scene.e_u * k as f64 / steps as f64;
            cu * (scene.h(u) - start_h) - ch * u
        })
        .fold(0.0, f64::max);
    SimProfile { points, truth: ProfileTruth { width_mm, height_mm, start_mm, end_mm } }
}

/// Draws the work-frame scene.
fn draw_scene<R: Rng>(rng: &mut R, hard: bool) -> Scene {
    let mut last: Option<Scene> = None;
    for _ in 0..MAX_SHAPE_TRIES {
        let t_b = if rng.random::<f64>() < 0.3 { 0.0 } else { rng.random_range(-3.0..3.0) };
        let bevel = |rng: &mut R| {
            (rng.random::<f64>() < 0.5)
                .then(|| Bevel { angle_deg: rng.random_range(10.0..45.0), len: rng.random_range(1.0..6.0) })
        };
        let bevel_a = bevel(rng);
        let bevel_b = bevel(rng);
        let width: f64 = rng.random_range(6.0..16.0);
        let height: f64 = rng.random_range(0.5..3.0);
        let s_h = -bevel_a.map_or(0.0, |b| b.dh());
        let e_h = t_b - bevel_b.map_or(0.0, |b| b.dh());
        let dh = e_h - s_h;
        let e_u2 = width * width - dh * dh;
        let chord_cos = if e_u2 > 0.0 { e_u2.sqrt() / width } else { 0.0 };
        let rip_amp = if hard { rng.random_range(0.01..0.04) } else { rng.random_range(0.003..0.02) };
        // One draw decides bent plates, a vessel wall or neither, so that the
        // scenes that are neither are drawn as before the vessel walls were added.
        let wall_draw = rng.random::<f64>();
        let bent = wall_draw < BENT_FRACTION;
        let vessel = wall_draw >= 1.0 - VESSEL_FRACTION;
        let radius = rng.random_range(BENT_RADIUS_MM.0..BENT_RADIUS_MM.1);
        let kappa = if bent {
            rng.random_range(-1.0f64..1.0).signum() / (2.0 * radius)
        } else if vessel {
            // The same draw mapped onto the vessel radii; the outer wall bulges toward the sensor.
            let t = (radius - BENT_RADIUS_MM.0) / (BENT_RADIUS_MM.1 - BENT_RADIUS_MM.0);
            -1.0 / (2.0 * (VESSEL_RADIUS_MM.0 + t * (VESSEL_RADIUS_MM.1 - VESSEL_RADIUS_MM.0)))
        } else {
            0.0
        };
        let scene = Scene {
            t_b,
            bevel_a,
            bevel_b,
            s_h,
            e_u: e_u2.max(0.0).sqrt(),
            e_h,
            amp: height / chord_cos.max(0.1),
            apex: rng.random_range(0.35..0.65),
            expo_s: rng.random_range(1.5..4.0),
            expo_e: rng.random_range(1.5..4.0),
            rip_amp,
            rip_len: rng.random_range(0.6..2.0),
            rip_phase: rng.random_range(0.0..std::f64::consts::TAU),
            kappa,
            bend_u: rng.random_range(-10.0..10.0),
            spatter: None,
            len_a: rng.random_range(4.0..12.0),
            len_b: rng.random_range(4.0..12.0),
        };
        // A chord steeper than 30° is not a butt weld cap.
        if chord_cos > 0.866 {
            let (ca, cb, steep) = scene.contact();
            let ok = |a: f64| (MIN_CONTACT_DEG..=MAX_CONTACT_DEG).contains(&a);
            if ok(ca) && ok(cb) && steep <= MAX_SURFACE_DEG {
                return scene;
            }
        }
        if scene.e_u > 1.0 {
            last = Some(scene);
        }
    }
    last.unwrap_or(Scene {
        t_b: 0.0,
        bevel_a: None,
        bevel_b: None,
        s_h: 0.0,
        e_u: 10.0,
        e_h: 0.0,
        amp: 1.5,
        apex: 0.5,
        expo_s: 2.0,
        expo_e: 2.0,
        rip_amp: 0.0,
        rip_len: 1.0,
        rip_phase: 0.0,
        kappa: 0.0,
        bend_u: 0.0,
        spatter: None,
        len_a: 8.0,
        len_b: 8.0,
    })
}

/// Shift-1 corruption: outlier spikes and dropout runs of
/// [`DROPOUT_RUN_MIN_MM`]–[`DROPOUT_RUN_MAX_MM`].
fn corrupt<R: Rng>(points: &mut [Option<[f64; 2]>], pitch: f64, rng: &mut R) {
    for q in points.iter_mut().flatten() {
        if rng.random::<f64>() < SPIKE_RATE {
            let sign = if rng.random::<bool>() { 1.0 } else { -1.0 };
            q[1] += sign * rng.random_range(0.2..2.0);
        }
    }
    let runs = rng.random_range(1..=3);
    for _ in 0..runs {
        if points.is_empty() {
            break;
        }
        let len = (rng.random_range(DROPOUT_RUN_MIN_MM..DROPOUT_RUN_MAX_MM) / pitch).ceil() as usize;
        let at = rng.random_range(0..points.len());
        for q in points.iter_mut().skip(at).take(len) {
            *q = None;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use features::profile::{ProfileMethod, ProfileParams, segment_profile};
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn profiler_scan_samples_with_noise_and_dropouts() {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let pts = profiler_scan(&|x| 200.0 + 0.1 * x, 0.0, 10.0, 0.01, 0.02, 0.1, &mut rng);
        assert_eq!(pts.len(), 1001);
        let got: Vec<[f64; 2]> = pts.iter().flatten().copied().collect();
        let lost = 1.0 - got.len() as f64 / pts.len() as f64;
        assert!((lost - 0.1).abs() < 0.03, "dropout {lost}");
        let res: Vec<f64> = got.iter().map(|q| q[1] - 200.0 - 0.1 * q[0]).collect();
        let sd = (res.iter().map(|r| r * r).sum::<f64>() / res.len() as f64).sqrt();
        assert!((sd - 0.02).abs() < 0.003, "noise {sd}");
        assert!(pts.iter().enumerate().all(|(k, q)| q.is_none_or(|q| (q[0] - k as f64 * 0.01).abs() < 1e-9)));
        assert!(profiler_scan(&|_| 1.0, 0.0, 1.0, 0.0, 0.0, 0.0, &mut rng).is_empty());
        assert!(profiler_scan(&|_| 1.0, 1.0, 0.0, 0.1, 0.0, 0.0, &mut rng).is_empty());
        assert!(profiler_scan(&|_| f64::NAN, 0.0, 1.0, 0.1, 0.0, 0.0, &mut rng).iter().all(Option::is_none));
    }

    #[test]
    fn simulated_profiles_are_seeded_and_physically_plausible() {
        for shift in [0u8, 1] {
            for seed in 0..50 {
                let a = simulate_profile(&mut ChaCha8Rng::seed_from_u64(seed), shift);
                let b = simulate_profile(&mut ChaCha8Rng::seed_from_u64(seed), shift);
                assert_eq!(a, b);
                let t = a.truth;
                let d = ((t.end_mm[0] - t.start_mm[0]).powi(2) + (t.end_mm[1] - t.start_mm[1]).powi(2)).sqrt();
                assert!((d - t.width_mm).abs() < 1e-9);
                assert!((5.5..16.5).contains(&t.width_mm), "width {}", t.width_mm);
                assert!((0.3..3.5).contains(&t.height_mm), "height {}", t.height_mm);
                let pts: Vec<[f64; 2]> = a.points.iter().flatten().copied().collect();
                assert!(pts.len() > 100);
                assert!(pts.iter().all(|q| (175.0..225.0).contains(&q[1])));
                assert!(pts.windows(2).all(|w| w.first().map(|q| q[0]) < w.get(1).map(|q| q[0])));
                let (x0, x1) = (pts.first().map_or(0.0, |q| q[0]), pts.last().map_or(0.0, |q| q[0]));
                assert!(x0 + 3.0 < t.start_mm[0] && t.end_mm[0] + 3.0 < x1);
            }
        }
    }

    /// Mean, median and maximum of absolute errors.
    fn stats(mut v: Vec<f64>) -> [f64; 3] {
        v.sort_by(f64::total_cmp);
        let mean = v.iter().sum::<f64>() / v.len().max(1) as f64;
        [mean, v.get(v.len() / 2).copied().unwrap_or(f64::NAN), v.last().copied().unwrap_or(f64::NAN)]
    }

    /// One segmented profile: width and height errors and how many sides'
    /// bevel decisions were wrong.
    struct Outcome {
        width: f64,
        height: f64,
        bevel_wrong: usize,
    }

    /// Outcomes of one method over `n` profiles of one shift: whether the scene
    /// has both bevels, and the outcome (`None`: not segmented).
    fn evaluate(shift: u8, n: u64, method: ProfileMethod) -> Vec<(bool, bool, Option<Outcome>)> {
        let p = ProfileParams { method, ..Default::default() };
        (0..n)
            .map(|i| {
                let mut rng = ChaCha8Rng::seed_from_u64(10_000 * u64::from(shift) + i);
                let scene = draw_scene(&mut rng.clone(), shift >= 1);
                let sim = simulate_profile(&mut rng, shift);
                let both = scene.bevel_a.is_some() && scene.bevel_b.is_some();
                let vessel = scene.kappa <= -1.0 / (2.0 * VESSEL_RADIUS_MM.1) + 1e-12;
                let outcome = segment_profile(&sim.points, &p).ok().map(|s| Outcome {
                    width: (s.width_mm - sim.truth.width_mm).abs(),
                    height: (s.height_mm - sim.truth.height_mm).abs(),
                    bevel_wrong: usize::from(s.c.is_some() != scene.bevel_a.is_some())
                        + usize::from(s.d.is_some() != scene.bevel_b.is_some()),
                });
                (both, vessel, outcome)
            })
            .collect()
    }

    fn report(label: &str, outcomes: &[&Outcome], n: usize) -> ([f64; 3], [f64; 3]) {
        let w = stats(outcomes.iter().map(|o| o.width).collect());
        let h = stats(outcomes.iter().map(|o| o.height).collect());
        println!(
            "{label}: {}/{n} segmented, width |err| mean {:.4} median {:.4} max {:.3} mm, \
             height |err| mean {:.4} median {:.4} max {:.3} mm",
            outcomes.len(),
            w[0],
            w[1],
            w[2],
            h[0],
            h[1],
            h[2]
        );
        (w, h)
    }

    #[test]
    fn robust_segmentation_meets_the_accuracy_contract() {
        const N: u64 = 300;
        for shift in [0u8, 1] {
            for method in [ProfileMethod::Robust, ProfileMethod::Paper] {
                let all = evaluate(shift, N, method);
                let ok: Vec<&Outcome> = all.iter().filter_map(|(_, _, o)| o.as_ref()).collect();
                let (w, h) = report(&format!("shift {shift} {method:?}"), &ok, all.len());
                let bevelled: Vec<&Outcome> =
                    all.iter().filter(|(b, _, _)| *b).filter_map(|(_, _, o)| o.as_ref()).collect();
                let n_bevelled = all.iter().filter(|(b, _, _)| *b).count();
                report(&format!("shift {shift} {method:?}, both sides bevelled"), &bevelled, n_bevelled);
                let vessel: Vec<&Outcome> =
                    all.iter().filter(|(_, v, _)| *v).filter_map(|(_, _, o)| o.as_ref()).collect();
                let n_vessel = all.iter().filter(|(_, v, _)| *v).count();
                let (vw, vh) = report(&format!("shift {shift} {method:?}, vessel wall"), &vessel, n_vessel);
                if method == ProfileMethod::Robust {
                    let wrong: usize = ok.iter().map(|o| o.bevel_wrong).sum();
                    println!(
                        "shift {shift} Robust: bevel present/absent decided wrongly on {wrong}/{} sides",
                        2 * ok.len()
                    );
                    assert!(ok.len() == all.len(), "shift {shift}: {} profiles not segmented", all.len() - ok.len());
                    // The same contract on all scenes and on the vessel walls alone.
                    assert!(n_vessel > 0, "shift {shift}: no vessel wall drawn");
                    if shift == 0 {
                        assert!(w[0] <= 0.1 && h[0] <= 0.05, "shift 0: width {w:?} height {h:?}");
                        assert!(vw[0] <= 0.1 && vh[0] <= 0.05, "shift 0 vessel: width {vw:?} height {vh:?}");
                    } else {
                        assert!(w[0] <= 0.2 && h[0] <= 0.1, "shift 1: width {w:?} height {h:?}");
                        assert!(vw[0] <= 0.2 && vh[0] <= 0.1, "shift 1 vessel: width {vw:?} height {vh:?}");
                    }
                }
            }
        }
    }
}
