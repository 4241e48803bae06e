//! The seam-tracking loop of `narrow-butt-specular-zeng2016` §5, simulated
//! as the paper runs it.
//!
//! - **Sampling** (§5.2): the trigger period `Ts = 1/15 s` (the 30 fps
//!   camera alternates the surface light and the laser, so the groove is
//!   seen every other frame). At `t = n·Ts` the groove centre `p_f(n)` is
//!   detected and Eq. 17 gives the normalised error
//!   `e(n) = (p_i − p_f)/M`, `M = 1200` rows, `p_i = M/2`, one pixel
//!   `r = 0.0125 mm`: a deviation of `d` mm is `e = d/(r·M) = d/15 mm`.
//! - **Controller**: Eq. 18 ([`crate::pid::Pid`]), `Kp = 100`, `Ki = 0.1`,
//!   `Kd = 0`, `vmax = 50 mm/s`.
//! - **Stage** (Eq. 19–21): the X axis is an ideal integrator of the
//!   commanded velocity, `S(z) = Ts/(1 − z⁻¹)·V(z)`; the velocity `v(n)` is
//!   held for one period, so the stage moves linearly between samples and
//!   `s` at the next sample is `s + v(n)·Ts`. Settling is read on that
//!   continuous position, not only at the samples.
//! - **Delays, our reading.** The paper's loop model (Fig. 23, Eq. 19–21)
//!   has no processing delay: the image is processed in < 10 ms (§5.3),
//!   inside the period. [`TrackingParams::processing_delay_s`] (default 0,
//!   the paper's model) holds each command back by that time through a
//!   FIFO of timed commands. The paper's FIFO buffer proper (§5.4) is the
//!   welding one: the sensor looks `lookahead_mm` ahead of the torch, so a
//!   deviation detected in the field of view is stored and applied when
//!   the torch reaches that point, `lookahead / (weld speed · Ts)` samples
//!   later ([`crate::pid::DelayFifo`]).
//! - **Runs**: the 5 mm step response (§5.2, Fig. 24); path teaching
//!   (§5.3): the workpiece moves along Y at 3 m/min while the loop keeps the
//!   groove centred, on a straight and an S-curved groove; welding (§5.4):
//!   the stage replays the taught path at 270 mm/min while thermal
//!   deformation moves the groove by up to 0.41 mm, corrected through the
//!   look-ahead FIFO.
//!
//! Not in the paper (our choices, documented defaults): the groove
//! detection noise (Gaussian, 1 px), the seams' geometry, the look-ahead
//! distance and the shape of the thermal deformation.
//!
//! Numeric contract: the step response settles within ±5 % in
//! 0.333 ± 0.02 s with the paper's gains; in teaching the deviation follows
//! the loop's velocity lag `r·M/Kp · lateral speed` (0.15 s × speed) within
//! the noise (tests).

use serde::{Deserialize, Serialize};

use crate::error::{MotionError, Result};
use crate::pid::{DelayFifo, Pid};

/// Band of the settling time, as a share of the step (the paper's ±5 %).
pub const SETTLE_BAND: f64 = 0.05;
/// Most periods one run may take (a bound on the series' size).
pub const MAX_PERIODS: usize = 1_000_000;
/// Most points of one run's series (periods × substeps): 5 million, about
/// 280 MB.
pub const MAX_SAMPLES: usize = 5_000_000;
/// Longest processing delay (s) a run may model.
pub const MAX_DELAY_S: f64 = 10.0;
/// Longest look-ahead (mm).
pub const MAX_LOOKAHEAD_MM: f64 = 10_000.0;

/// The loop's parameters; the defaults are the paper's (§5.2–5.4) where it
/// gives them.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TrackingParams {
    /// Trigger (control) period `Ts` (s): 1/15.
    pub ts_s: f64,
    /// Proportional gain `Kp` (mm/s per unit of Eq. 17's error): 100.
    pub kp: f64,
    /// Integral gain `Ki`: 0.1.
    pub ki: f64,
    /// Derivative gain `Kd`: 0.
    pub kd: f64,
    /// X-axis speed limit `vmax` (mm/s): 50.
    pub v_max_mm_s: f64,
    /// Image resolution `r` (mm/px): 0.0125.
    pub mm_per_px: f64,
    /// Image rows `M` across the groove: 1200.
    pub rows: u32,
    /// Image-processing delay before a command takes effect (s): 0, the
    /// paper's loop model (its processing takes < 0.010 s).
    pub processing_delay_s: f64,
    /// Standard deviation of the detected groove centre (px): 1 (not in the
    /// paper).
    pub noise_px: f64,
    /// Output points per period (the stage is exact between them): 20.
    pub substeps: usize,
    /// Y speed while teaching (mm/s): 50 (3 m/min, §5.3).
    pub teach_speed_mm_s: f64,
    /// Welding speed (mm/s): 4.5 (270 mm/min, §5.4).
    pub weld_speed_mm_s: f64,
    /// Distance of the field of view ahead of the torch (mm): 30 (not in
    /// the paper).
    pub lookahead_mm: f64,
    /// Largest thermal deformation of the groove while welding (mm): 0.41
    /// (§5.4, Fig. 31).
    pub thermal_max_mm: f64,
}

impl Default for TrackingParams {
    fn default() -> Self {
        Self {
            ts_s: 1.0 / 15.0,
            kp: 100.0,
            ki: 0.1,
            kd: 0.0,
            v_max_mm_s: 50.0,
            mm_per_px: 0.0125,
            rows: 1200,
            processing_delay_s: 0.0,
            noise_px: 1.0,
            substeps: 20,
            teach_speed_mm_s: 50.0,
            weld_speed_mm_s: 4.5,
            lookahead_mm: 30.0,
            thermal_max_mm: 0.41,
        }
    }
}

fn positive(field: &str, v: f64) -> Result<()> {
    if v > 0.0 && v.is_finite() {
        Ok(())
    } else {
        Err(MotionError::param(field, format!("{v} must be a positive number")))
    }
}

fn non_negative(field: &str, v: f64) -> Result<()> {
    if v >= 0.0 && v.is_finite() {
        Ok(())
    } else {
        Err(MotionError::param(field, format!("{v} must be a number ≥ 0")))
    }
}

impl TrackingParams {
    /// Checks every field; the error names it.
    pub fn validate(&self) -> Result<()> {
        positive("ts_s", self.ts_s)?;
        for (f, v) in [("kp", self.kp), ("ki", self.ki), ("kd", self.kd)] {
            non_negative(f, v)?;
        }
        positive("v_max_mm_s", self.v_max_mm_s)?;
        positive("mm_per_px", self.mm_per_px)?;
        if self.rows < 2 {
            return Err(MotionError::param("rows", format!("{} must be at least 2", self.rows)));
        }
        non_negative("processing_delay_s", self.processing_delay_s)?;
        if self.processing_delay_s > MAX_DELAY_S {
            return Err(MotionError::param(
                "processing_delay_s",
                format!("{} s is more than the {MAX_DELAY_S} s a run models", self.processing_delay_s),
            ));
        }
        non_negative("noise_px", self.noise_px)?;
        if !(1..=1000).contains(&self.substeps) {
            return Err(MotionError::param("substeps", format!("{} must be within 1–1000", self.substeps)));
        }
        positive("teach_speed_mm_s", self.teach_speed_mm_s)?;
        positive("weld_speed_mm_s", self.weld_speed_mm_s)?;
        non_negative("lookahead_mm", self.lookahead_mm)?;
        if self.lookahead_mm > MAX_LOOKAHEAD_MM {
            return Err(MotionError::param(
                "lookahead_mm",
                format!("{} mm is more than {MAX_LOOKAHEAD_MM} mm", self.lookahead_mm),
            ));
        }
        if !self.thermal_max_mm.is_finite() {
            return Err(MotionError::param("thermal_max_mm", "must be a finite number"));
        }
        Ok(())
    }

    /// mm of deviation per unit of Eq. 17's error: `r · M`.
    pub fn mm_per_error(&self) -> f64 {
        self.mm_per_px * f64::from(self.rows)
    }

    /// The loop's velocity lag (s): the steady deviation per mm/s of
    /// lateral speed, `r·M/Kp` (the integral term neglected).
    pub fn lag_s(&self) -> f64 {
        self.mm_per_error() / self.kp
    }
}

/// The groove to follow.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case")]
pub enum Seam {
    /// The groove `step_mm` off the field of view's centre at `t = 0` (the
    /// step response, Fig. 24).
    Step {
        /// The step (mm): 5.
        step_mm: f64,
        /// How long to run (s).
        duration_s: f64,
    },
    /// A straight groove at `angle_deg` to the Y axis (a workpiece placed
    /// not quite square).
    Straight {
        /// Angle to Y (deg).
        angle_deg: f64,
        /// Length along Y (mm).
        length_mm: f64,
    },
    /// An S-curved groove `x = A·sin(2π·y/λ)`.
    SCurve {
        /// Amplitude `A` (mm).
        amplitude_mm: f64,
        /// Wavelength `λ` (mm).
        wavelength_mm: f64,
        /// Length along Y (mm).
        length_mm: f64,
    },
}

impl Seam {
    /// The 5 mm step of Fig. 24, run for 1 s.
    pub fn paper_step() -> Self {
        Seam::Step { step_mm: 5.0, duration_s: 1.0 }
    }

    /// Our straight seam: 300 mm at 0.5° to Y (2.6 mm of drift).
    pub fn default_straight() -> Self {
        Seam::Straight { angle_deg: 0.5, length_mm: 300.0 }
    }

    /// Our S-curve: ±2 mm over an 800 mm wavelength, one wavelength long
    /// (largest slope 0.9°, 0.79 mm/s lateral at 3 m/min; docs/motion.md
    /// says why so gentle: the paper's 0.17 mm with its gains implies a
    /// lateral speed of at most about 1 mm/s).
    pub fn default_s_curve() -> Self {
        Seam::SCurve { amplitude_mm: 2.0, wavelength_mm: 800.0, length_mm: 800.0 }
    }

    /// Checks the fields.
    pub fn validate(&self) -> Result<()> {
        match *self {
            Seam::Step { step_mm, duration_s } => {
                if !step_mm.is_finite() || step_mm == 0.0 {
                    return Err(MotionError::param("step_mm", format!("{step_mm} must be a non-zero number")));
                }
                positive("duration_s", duration_s)
            }
            Seam::Straight { angle_deg, length_mm } => {
                if !(angle_deg.abs() < 89.0) {
                    return Err(MotionError::param("angle_deg", format!("{angle_deg} must be within ±89°")));
                }
                positive("length_mm", length_mm)
            }
            Seam::SCurve { amplitude_mm, wavelength_mm, length_mm } => {
                if !amplitude_mm.is_finite() {
                    return Err(MotionError::param("amplitude_mm", "must be a finite number"));
                }
                positive("wavelength_mm", wavelength_mm)?;
                positive("length_mm", length_mm)
            }
        }
    }

    /// The groove's X at `y` (mm); the step's constant.
    pub fn x_at(&self, y: f64) -> f64 {
        match *self {
            Seam::Step { step_mm, .. } => step_mm,
            Seam::Straight { angle_deg, .. } => y * angle_deg.to_radians().tan(),
            Seam::SCurve { amplitude_mm, wavelength_mm, .. } => {
                amplitude_mm * (std::f64::consts::TAU * y / wavelength_mm).sin()
            }
        }
    }

    /// The largest |dx/dy|.
    pub fn max_slope(&self) -> f64 {
        match *self {
            Seam::Step { .. } => 0.0,
            Seam::Straight { angle_deg, .. } => angle_deg.to_radians().tan().abs(),
            Seam::SCurve { amplitude_mm, wavelength_mm, .. } => {
                (std::f64::consts::TAU * amplitude_mm / wavelength_mm).abs()
            }
        }
    }

    /// Its name in the report.
    pub fn name(&self) -> &'static str {
        match self {
            Seam::Step { .. } => "step",
            Seam::Straight { .. } => "straight",
            Seam::SCurve { .. } => "s-curve",
        }
    }

    fn length(&self) -> f64 {
        match *self {
            Seam::Step { .. } => 0.0,
            Seam::Straight { length_mm, .. } | Seam::SCurve { length_mm, .. } => length_mm,
        }
    }
}

/// Which experiment of the paper.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Mode {
    /// §5.3: the loop keeps the groove in the field of view while the
    /// workpiece moves along Y (the step response runs this way too).
    Teach,
    /// §5.4: the taught path replayed, thermal deformation corrected
    /// through the look-ahead FIFO.
    Weld,
}

/// One point of a run's time series.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Sample {
    /// Time (s).
    pub t_s: f64,
    /// Position along the seam (Y) of the torch / field-of-view centre (mm).
    pub y_mm: f64,
    /// The groove's X there (mm): taught path plus deformation in welding.
    pub groove_mm: f64,
    /// The stage's X (mm).
    pub stage_mm: f64,
    /// `groove − stage` (mm): the path deviation the paper reports.
    pub deviation_mm: f64,
    /// The X velocity in effect (mm/s).
    pub velocity_mm_s: f64,
    /// The last detected deviation (mm, noise included).
    pub measured_mm: f64,
}

/// What a run measured.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TrackingSummary {
    /// `step`, `straight` or `s-curve`.
    pub seam: String,
    /// `teach` or `weld`.
    pub mode: Mode,
    /// The noise seed.
    pub seed: u64,
    /// Control periods run.
    pub periods: usize,
    /// Largest |deviation| (mm) over the run: for the step after its
    /// settling, in welding from the first point the sensor saw (one
    /// look-ahead into the seam).
    pub max_deviation_mm: f64,
    /// RMS deviation (mm).
    pub rms_deviation_mm: f64,
    /// Welding: the largest thermal deviation the torch would have met
    /// without correction (mm).
    pub uncorrected_max_mm: Option<f64>,
    /// Teaching: the loop's predicted steady lag, `r·M/Kp` × the largest
    /// lateral speed (mm).
    pub predicted_lag_mm: Option<f64>,
    /// Step: the time after which the stage stays within ±5 % (s).
    pub settling_time_s: Option<f64>,
    /// Step: the overshoot beyond the step (share of it).
    pub overshoot: Option<f64>,
    /// Periods whose command hit ±vmax.
    pub saturated_periods: usize,
}

/// A run: its summary and its time series.
#[derive(Debug, Clone, PartialEq)]
pub struct TrackingRun {
    /// The figures.
    pub summary: TrackingSummary,
    /// The series, one point per substep.
    pub samples: Vec<Sample>,
}

/// SplitMix64 and Box–Muller: the seeded detection noise without a
/// dependency.
struct Noise {
    state: u64,
    spare: Option<f64>,
}

impl Noise {
    fn new(seed: u64) -> Self {
        Self { state: seed ^ 0x9E37_79B9_7F4A_7C15, spare: None }
    }

    fn uniform(&mut self) -> f64 {
        self.state = self.state.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.state;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        ((z >> 11) as f64 + 0.5) / (1u64 << 53) as f64
    }

    fn gaussian(&mut self) -> f64 {
        if let Some(s) = self.spare.take() {
            return s;
        }
        let (u, v) = (self.uniform(), self.uniform());
        let r = (-2.0 * u.ln()).sqrt();
        let a = std::f64::consts::TAU * v;
        self.spare = Some(r * a.sin());
        r * a.cos()
    }
}

/// The stage: X position, the velocity in effect and the commands waiting
/// for their release time.
struct Stage {
    x: f64,
    v: f64,
    pending: std::collections::VecDeque<(f64, f64)>,
    t: f64,
    /// Settling: the target and band, and the last time outside it.
    settle: Option<(f64, f64)>,
    last_out: f64,
    peak: f64,
}

impl Stage {
    /// Moves linearly to `t_end`, releasing the commands due on the way.
    fn advance(&mut self, t_end: f64) {
        while let Some(&(t_rel, v)) = self.pending.front() {
            if t_rel > t_end {
                break;
            }
            self.move_to(t_rel);
            self.v = v;
            self.pending.pop_front();
        }
        self.move_to(t_end);
    }

    fn move_to(&mut self, t: f64) {
        let dt = t - self.t;
        if dt <= 0.0 {
            return;
        }
        let (x0, x1) = (self.x, self.x + self.v * dt);
        if let Some((target, band)) = self.settle {
            let (o0, o1) = ((x0 - target).abs() > band, (x1 - target).abs() > band);
            if o1 {
                self.last_out = t;
            } else if o0 {
                // Entering the band on this straight piece: where.
                let edge = if x0 > target { target + band } else { target - band };
                self.last_out = self.t + dt * ((edge - x0) / (x1 - x0)).clamp(0.0, 1.0);
            }
            self.peak = self.peak.max((x1 - target) * target.signum());
        }
        self.x = x1;
        self.t = t;
    }
}

/// Runs the loop on `seam` in `mode` with noise seed `seed`.
pub fn simulate(params: &TrackingParams, seam: &Seam, mode: Mode, seed: u64) -> Result<TrackingRun> {
    run(params, seam, mode, seed, None)
}

/// A welding run whose FIFO holds `fifo_len` samples instead of the
/// look-ahead's (`Some(0)`: corrections applied when seen), to show what
/// the buffer does.
pub fn simulate_with_fifo(
    params: &TrackingParams,
    seam: &Seam,
    seed: u64,
    fifo_len: Option<usize>,
) -> Result<TrackingRun> {
    run(params, seam, Mode::Weld, seed, fifo_len)
}

fn run(
    params: &TrackingParams,
    seam: &Seam,
    mode: Mode,
    seed: u64,
    fifo_override: Option<usize>,
) -> Result<TrackingRun> {
    params.validate()?;
    seam.validate()?;
    let ts = params.ts_s;
    let mut pid = Pid::new(params.kp, params.ki, params.kd, params.v_max_mm_s)?;
    let mut noise = Noise::new(seed);
    let sigma_mm = params.noise_px * params.mm_per_px;
    let per_error = params.mm_per_error();
    let (is_step, weld) = (matches!(seam, Seam::Step { .. }), mode == Mode::Weld && !matches!(seam, Seam::Step { .. }));
    let speed = if weld { params.weld_speed_mm_s } else { params.teach_speed_mm_s };
    let duration = match *seam {
        Seam::Step { duration_s, .. } => duration_s,
        _ => seam.length() / speed,
    };
    let periods = (duration / ts).ceil() as usize;
    if periods > MAX_PERIODS {
        return Err(MotionError::param(
            "seam",
            format!("{periods} periods is more than the {MAX_PERIODS} a run may take"),
        ));
    }
    if periods.saturating_mul(params.substeps) > MAX_SAMPLES {
        return Err(MotionError::param(
            "substeps",
            format!(
                "{periods} periods × {} substeps is more than the {MAX_SAMPLES} points a run may write",
                params.substeps
            ),
        ));
    }
    let length = seam.length();
    // Welding: the groove moved by thermal deformation, growing smoothly
    // along the seam to thermal_max_mm.
    let thermal = |y: f64| {
        if weld && length > 0.0 {
            params.thermal_max_mm * 0.5 * (1.0 - (std::f64::consts::PI * (y / length).clamp(0.0, 1.0)).cos())
        } else {
            0.0
        }
    };
    let fifo_len = if weld { (params.lookahead_mm / (speed * ts)).round() as usize } else { 0 };
    if fifo_len > MAX_PERIODS {
        return Err(MotionError::param(
            "lookahead_mm",
            format!("a FIFO of {fifo_len} periods is more than {MAX_PERIODS}"),
        ));
    }
    let lookahead = if weld { fifo_len as f64 * speed * ts } else { 0.0 };
    let mut fifo = DelayFifo::new(fifo_override.unwrap_or(fifo_len), 0.0);
    let step_mm = match *seam {
        Seam::Step { step_mm, .. } => step_mm,
        _ => 0.0,
    };
    let delay_periods = (params.processing_delay_s / ts).ceil() as usize + 2;
    let mut stage = Stage {
        x: 0.0,
        v: 0.0,
        pending: std::collections::VecDeque::with_capacity(delay_periods),
        t: 0.0,
        settle: is_step.then_some((step_mm, SETTLE_BAND * step_mm.abs())),
        last_out: 0.0,
        peak: f64::NEG_INFINITY,
    };
    // In welding the stage's X is the taught path (the seam's x) plus the
    // correction `stage.x`; in teaching and the step it is `stage.x`.
    let path = |y: f64| if weld { seam.x_at(y) } else { 0.0 };
    let groove = |y: f64| if is_step { step_mm } else { seam.x_at(y) + thermal(y) };
    let mut samples = Vec::with_capacity(periods * params.substeps + 1);
    let (mut sum2, mut max_dev, mut uncorrected, mut saturated) = (0.0, 0.0f64, 0.0f64, 0usize);
    let mut measured;
    let dt = ts / params.substeps as f64;
    let record = |t: f64, stage: &Stage, measured: f64, samples: &mut Vec<Sample>| {
        let y = if is_step { 0.0 } else { speed * t };
        let g = groove(y);
        let s = path(y) + stage.x;
        samples.push(Sample {
            t_s: t,
            y_mm: y,
            groove_mm: g,
            stage_mm: s,
            deviation_mm: g - s,
            velocity_mm_s: stage.v,
            measured_mm: measured,
        });
    };
    record(0.0, &stage, 0.0, &mut samples);
    for n in 0..periods {
        let t = n as f64 * ts;
        let y = if is_step { 0.0 } else { speed * t };
        // Detection at t = n·Ts (Eq. 17), noise included.
        let seen_y = y + lookahead;
        let offset = groove(seen_y) - (path(y) + stage.x) + sigma_mm * noise.gaussian();
        measured = offset;
        let error_mm = if weld {
            // Store the deviation from the taught path where it was seen
            // (the offset plus the correction then in place); it comes out
            // when the torch is there and is compared with the correction now.
            let here = offset + stage.x + path(y) - path(seen_y);
            fifo.push(here) - stage.x
        } else {
            offset
        };
        let v = pid.step(error_mm / per_error);
        saturated += usize::from(v.abs() >= params.v_max_mm_s);
        stage.pending.push_back((t + params.processing_delay_s, v));
        for k in 1..=params.substeps {
            let tk = t + k as f64 * dt;
            stage.advance(tk);
            record(tk, &stage, measured, &mut samples);
        }
    }
    let settle_from = if is_step { stage.last_out } else { 0.0 };
    let mut counted = 0usize;
    for s in &samples {
        // Welding: the first look-ahead of the seam is never seen (the
        // sensor starts there), so the figures count from it.
        if s.t_s >= settle_from && s.y_mm >= lookahead {
            max_dev = max_dev.max(s.deviation_mm.abs());
            sum2 += s.deviation_mm * s.deviation_mm;
            counted += 1;
        }
        uncorrected = uncorrected.max(thermal(s.y_mm).abs());
    }
    let summary = TrackingSummary {
        seam: seam.name().into(),
        mode: if weld { Mode::Weld } else { Mode::Teach },
        seed,
        periods,
        max_deviation_mm: max_dev,
        rms_deviation_mm: (sum2 / counted.max(1) as f64).sqrt(),
        uncorrected_max_mm: weld.then_some(uncorrected),
        predicted_lag_mm: (!is_step && !weld).then(|| params.lag_s() * seam.max_slope() * speed),
        settling_time_s: is_step.then_some(stage.last_out),
        overshoot: is_step.then(|| (stage.peak / step_mm.abs()).max(0.0)),
        saturated_periods: saturated,
    };
    Ok(TrackingRun { summary, samples })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn quiet() -> TrackingParams {
        TrackingParams { noise_px: 0.0, ..TrackingParams::default() }
    }

    #[test]
    fn the_step_response_settles_as_fig_24() -> Result<()> {
        let run = simulate(&quiet(), &Seam::paper_step(), Mode::Teach, 1)?;
        let ts = run.summary.settling_time_s.unwrap_or(f64::NAN);
        assert!((ts - 0.333).abs() <= 0.02, "settling {ts} s");
        // Hand-computed: the error shrinks by 1 − Kp·Ts/(r·M) = 5/9 a period
        // (Ki adds 0.3 %); 5·(5/9)^5 = 0.265 mm is still outside ±0.25 mm at
        // 5 Ts = 0.333 s, 5·(5/9)^6 = 0.147 mm inside, so the band is
        // entered during the sixth period.
        assert!(ts > 5.0 / 15.0 && ts < 6.0 / 15.0, "{ts}");
        let at = |t: f64| run.samples.iter().min_by(|a, b| (a.t_s - t).abs().total_cmp(&(b.t_s - t).abs()));
        let s5 = at(5.0 / 15.0).map(|s| s.stage_mm).unwrap_or(f64::NAN);
        assert!((5.0 - s5 - 5.0 * (5.0f64 / 9.0).powi(5)).abs() < 0.01, "{s5}");
        // The integral term overshoots by a hair (0.2 %), no more.
        let over = run.summary.overshoot.unwrap_or(f64::NAN);
        assert!((0.0..0.01).contains(&over), "{over}");
        assert_eq!(run.summary.saturated_periods, 0, "33 mm/s < vmax");
        // Noise does not move it much.
        let noisy = simulate(&TrackingParams::default(), &Seam::paper_step(), Mode::Teach, 3)?;
        let tn = noisy.summary.settling_time_s.unwrap_or(f64::NAN);
        eprintln!("step 5 mm: settling {ts:.4} s without noise, {tn:.4} s with 1 px noise (seed 3)");
        assert!((tn - 0.333).abs() <= 0.02, "noisy settling {tn} s");
        Ok(())
    }

    #[test]
    fn a_large_step_saturates_at_vmax() -> Result<()> {
        let run = simulate(&quiet(), &Seam::Step { step_mm: 7.0, duration_s: 1.0 }, Mode::Teach, 1)?;
        assert!(run.summary.saturated_periods == 0, "7 mm is 46.7 mm/s, below vmax");
        let p = TrackingParams { v_max_mm_s: 20.0, ..quiet() };
        let run = simulate(&p, &Seam::Step { step_mm: 5.0, duration_s: 1.0 }, Mode::Teach, 1)?;
        assert!(run.summary.saturated_periods >= 1);
        assert!(run.samples.iter().all(|s| s.velocity_mm_s.abs() <= 20.0 + 1e-12));
        let first = run.samples.get(1).map(|s| s.stage_mm).unwrap_or(f64::NAN);
        assert!((first - 20.0 * run.samples[1].t_s).abs() < 1e-9, "clipped at 20 mm/s from the start");
        Ok(())
    }

    #[test]
    fn a_processing_delay_changes_the_step_as_the_fifo_says() -> Result<()> {
        let p = TrackingParams { processing_delay_s: 1.0 / 15.0, ..quiet() };
        let run = simulate(&p, &Seam::paper_step(), Mode::Teach, 1)?;
        // One whole period of delay: e(n+1) = e(n) − K·e(n−1), K = 4/9: roots
        // of z² − z + 4/9 are 1/3 and 2/3; slower than without.
        let ts = run.summary.settling_time_s.unwrap_or(f64::NAN);
        assert!(ts > 0.4, "{ts}");
        // Nothing moves in the first period.
        assert!(run.samples.iter().filter(|s| s.t_s <= 1.0 / 15.0 + 1e-12).all(|s| s.stage_mm == 0.0));
        Ok(())
    }

    #[test]
    fn teaching_deviation_is_the_loops_velocity_lag_and_within_the_papers() -> Result<()> {
        let p = TrackingParams::default();
        for (seam, paper_mm) in [(Seam::default_straight(), 0.11), (Seam::default_s_curve(), 0.17)] {
            let mut worst = 0.0f64;
            for seed in 1..=5 {
                let run = simulate(&p, &seam, Mode::Teach, seed)?;
                let s = &run.summary;
                let lag = s.predicted_lag_mm.unwrap_or(f64::NAN);
                // The lag bound plus the noise the loop passes (≤ 3σ·√(K/(2−K)) ≈ 0.02 mm).
                assert!(s.max_deviation_mm <= lag + 0.03, "{}: {} vs lag {lag}", s.seam, s.max_deviation_mm);
                assert!(s.max_deviation_mm >= 0.8 * lag, "{}: {} vs lag {lag}", s.seam, s.max_deviation_mm);
                worst = worst.max(s.max_deviation_mm);
            }
            eprintln!("teach {}: max deviation over seeds 1-5 {worst:.4} mm (paper {paper_mm} mm)", seam.name());
            assert!(worst <= paper_mm, "{}: {worst} mm > the paper's {paper_mm} mm", seam.name());
        }
        // A steep S-curve lags by 0.15 s × its lateral speed, far beyond.
        let steep = Seam::SCurve { amplitude_mm: 5.0, wavelength_mm: 300.0, length_mm: 300.0 };
        let run = simulate(&quiet(), &steep, Mode::Teach, 1)?;
        let lag = run.summary.predicted_lag_mm.unwrap_or(f64::NAN);
        assert!((run.summary.max_deviation_mm - lag).abs() < 0.05 * lag, "{} vs {lag}", run.summary.max_deviation_mm);
        Ok(())
    }

    #[test]
    fn welding_corrects_the_thermal_deformation_through_the_fifo() -> Result<()> {
        let p = TrackingParams::default();
        for seam in [Seam::default_straight(), Seam::default_s_curve()] {
            let run = simulate(&p, &seam, Mode::Weld, 2)?;
            let s = &run.summary;
            assert!((s.uncorrected_max_mm.unwrap_or(0.0) - 0.41).abs() < 1e-3);
            assert!(s.max_deviation_mm < 0.33, "{}: {} mm", s.seam, s.max_deviation_mm);
            assert!(s.max_deviation_mm < 0.5 * 0.41, "the correction removes most of it: {}", s.max_deviation_mm);
            eprintln!("weld {}: max deviation {:.4} mm (uncorrected 0.41, paper 0.33)", s.seam, s.max_deviation_mm);
        }
        // Without noise the residual is the loop's lag on the deformation's
        // slow growth (0.15 s × < 0.01 mm/s): the FIFO puts each correction
        // where it was seen.
        let quiet_weld = TrackingParams { noise_px: 0.0, ..p };
        let b = simulate(&quiet_weld, &Seam::default_straight(), Mode::Weld, 1)?;
        // At y = 30 mm the first correction meets δ(30) = 0.010 mm at once …
        assert!(b.summary.max_deviation_mm < 0.011, "{}", b.summary.max_deviation_mm);
        // … and 10 mm on the loop has caught up.
        let later = b.samples.iter().filter(|s| s.y_mm > 40.0).map(|s| s.deviation_mm.abs()).fold(0.0, f64::max);
        assert!(later < 0.003, "{later}");
        // Applying what is seen 30 mm ahead at once (no FIFO: a zero-length
        // delay with the same look-ahead) leaves the deformation's change over
        // the look-ahead, up to 0.41·(π/2)·30/300 = 0.064 mm.
        let early = simulate_with_fifo(&quiet_weld, &Seam::default_straight(), 1, Some(0))?;
        let m = early.summary.max_deviation_mm;
        assert!(m > 0.04 && m < 0.07, "{m}");
        Ok(())
    }

    #[test]
    fn bad_parameters_are_named() {
        let bad = |p: TrackingParams| match p.validate() {
            Err(MotionError::Param { field, .. }) => field,
            _ => String::new(),
        };
        let d = TrackingParams::default();
        assert_eq!(bad(TrackingParams { ts_s: 0.0, ..d }), "ts_s");
        assert_eq!(bad(TrackingParams { kp: f64::NAN, ..d }), "kp");
        assert_eq!(bad(TrackingParams { v_max_mm_s: -1.0, ..d }), "v_max_mm_s");
        assert_eq!(bad(TrackingParams { rows: 1, ..d }), "rows");
        assert_eq!(bad(TrackingParams { substeps: 0, ..d }), "substeps");
        assert!(d.validate().is_ok());
        assert!(Seam::Straight { angle_deg: 95.0, length_mm: 10.0 }.validate().is_err());
        assert!(simulate(&d, &Seam::Step { step_mm: 5.0, duration_s: 1e9 }, Mode::Teach, 1).is_err());
        // Sizes that would exhaust memory are refused by name.
        assert_eq!(bad(TrackingParams { processing_delay_s: 1e300, ..d }), "processing_delay_s");
        assert_eq!(bad(TrackingParams { lookahead_mm: 1e300, ..d }), "lookahead_mm");
        let big = TrackingParams { substeps: 1000, ..d };
        let e = simulate(&big, &Seam::Step { step_mm: 5.0, duration_s: 60_000.0 }, Mode::Teach, 1);
        assert!(matches!(e, Err(MotionError::Param { field, .. }) if field == "substeps"));
        let slow = TrackingParams { weld_speed_mm_s: 1e-9, ..d };
        assert!(simulate(&slow, &Seam::default_straight(), Mode::Weld, 1).is_err());
    }

    #[test]
    fn noise_is_seeded() -> Result<()> {
        let p = TrackingParams::default();
        let a = simulate(&p, &Seam::default_straight(), Mode::Teach, 9)?;
        let b = simulate(&p, &Seam::default_straight(), Mode::Teach, 9)?;
        let c = simulate(&p, &Seam::default_straight(), Mode::Teach, 10)?;
        assert_eq!(a.samples, b.samples);
        assert_ne!(a.samples, c.samples);
        Ok(())
    }
}
