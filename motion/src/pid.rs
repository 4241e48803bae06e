//! The positional PID with saturation of `narrow-butt-specular-zeng2016`
//! §5.2 Eq. 18, and the FIFO delay buffer of §5.4.
//!
//! Eq. 18: `v(n) = min{ max{ Kp·e(n) + Ki·Σₖ₌₀ⁿ e(k) + Kd·[e(n) − e(n−1)],
//! −vmax }, vmax }`, with `e(−1) = 0` and the sum kept as the paper writes
//! it (no anti-windup: the saturation clips the output only). The error
//! `e(n)` is the paper's normalised pixel deviation (Eq. 17), so the gains
//! are in mm/s per unit of `e`.
//!
//! The FIFO ([`DelayFifo`]) delays a sampled signal by a whole number of
//! periods: what is pushed at sample `n` comes out at sample `n + len`,
//! `fill` before that. No allocation after construction.

use crate::error::{MotionError, Result};

/// Eq. 18's controller state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pid {
    /// Proportional gain (mm/s per unit of normalised error).
    pub kp: f64,
    /// Integral gain (mm/s per unit of summed error).
    pub ki: f64,
    /// Derivative gain (mm/s per unit of error difference).
    pub kd: f64,
    /// Saturation `vmax` (mm/s).
    pub v_max: f64,
    sum: f64,
    prev: f64,
}

impl Pid {
    /// A controller at rest; the gains must be finite and non-negative,
    /// `v_max` positive.
    pub fn new(kp: f64, ki: f64, kd: f64, v_max: f64) -> Result<Self> {
        for (f, v) in [("kp", kp), ("ki", ki), ("kd", kd)] {
            if !(v >= 0.0) || !v.is_finite() {
                return Err(MotionError::param(f, format!("{v} is not a finite gain ≥ 0")));
            }
        }
        if !(v_max > 0.0) || !v_max.is_finite() {
            return Err(MotionError::param("v_max_mm_s", format!("{v_max} is not a positive speed (mm/s)")));
        }
        Ok(Self { kp, ki, kd, v_max, sum: 0.0, prev: 0.0 })
    }

    /// Eq. 18 for the next error sample.
    pub fn step(&mut self, e: f64) -> f64 {
        self.sum += e;
        let u = self.kp * e + self.ki * self.sum + self.kd * (e - self.prev);
        self.prev = e;
        u.max(-self.v_max).min(self.v_max)
    }

    /// Back to rest.
    pub fn reset(&mut self) {
        self.sum = 0.0;
        self.prev = 0.0;
    }
}

/// A first-in first-out delay of `len` samples.
#[derive(Debug, Clone, PartialEq)]
pub struct DelayFifo {
    buf: Vec<f64>,
    head: usize,
}

impl DelayFifo {
    /// A delay of `len` samples, holding `fill` until the first pushed
    /// value comes out.
    pub fn new(len: usize, fill: f64) -> Self {
        Self { buf: vec![fill; len], head: 0 }
    }

    /// The delay (samples).
    pub fn len(&self) -> usize {
        self.buf.len()
    }

    /// Whether the delay is zero.
    pub fn is_empty(&self) -> bool {
        self.buf.is_empty()
    }

    /// Pushes `x` and returns the value pushed `len` samples ago (`x`
    /// itself when `len` is 0).
    pub fn push(&mut self, x: f64) -> f64 {
        match self.buf.get_mut(self.head) {
            None => x,
            Some(slot) => {
                let out = std::mem::replace(slot, x);
                self.head = (self.head + 1) % self.buf.len();
                out
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn eq_18_by_hand() -> Result<()> {
        let mut pid = Pid::new(100.0, 0.1, 2.0, 50.0)?;
        // e = 0.2: 20 + 0.02 + 0.4 = 20.42.
        assert!((pid.step(0.2) - 20.42).abs() < 1e-12);
        // e = 0.1: 10 + 0.1·0.3 + 2·(−0.1) = 9.83.
        assert!((pid.step(0.1) - 9.83).abs() < 1e-12);
        // Saturation both ways.
        assert_eq!(pid.step(0.9), 50.0);
        pid.reset();
        assert_eq!(pid.step(-0.9), -50.0);
        assert!(Pid::new(-1.0, 0.0, 0.0, 1.0).is_err());
        assert!(matches!(Pid::new(1.0, 0.0, 0.0, 0.0), Err(MotionError::Param { field, .. }) if field == "v_max_mm_s"));
        Ok(())
    }

    #[test]
    fn the_fifo_delays_by_its_length() {
        let mut f = DelayFifo::new(3, -1.0);
        let out: Vec<f64> = (0..6).map(|i| f.push(i as f64)).collect();
        assert_eq!(out, vec![-1.0, -1.0, -1.0, 0.0, 1.0, 2.0]);
        let mut none = DelayFifo::new(0, 0.0);
        assert_eq!(none.push(4.0), 4.0);
        assert!(none.is_empty());
    }
}
