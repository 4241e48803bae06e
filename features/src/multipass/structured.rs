//! The structured-light branch (papers/multipass-fusion-zeng.txt §6, §7 step
//! 3): a threshold at 30 % of the image maximum, thinning to the middle of
//! the longest run in each column, the second derivative of the stripe curve
//! by a 3rd-order, 101-point Savitzky–Golay filter applied by FFT
//! convolution, and the local maxima above the curve's mean as candidates.
//!
//! Contract: rows are sub-pixel. The paper's thinning gives the middle of the
//! longest run (a whole or half row); on a set where the arc glow survives
//! Eq. 1 and outshines the stripe, that run is the glow. The robust default
//! ([`Structured::thin_ridge`]) takes the strongest narrow ridge per column
//! and its background-subtracted centroid. Columns without a run are bridged linearly for the
//! filter and excluded from candidates, as are columns whose filter window
//! leaves the stripe. The sign of the curve is chosen from the calibration
//! so that a border (a valley of the surface) is a positive peak, whatever
//! the sensor's geometry.

use crate::signal::fft::FftConvolver;
use crate::signal::peaks::{local_maxima, parabolic_vertex};

/// Robust thinning: rows between a pixel and its background samples.
pub const RIDGE_OFFSET: usize = 12;
/// Robust thinning: half-height of the centroid window (rows).
pub const RIDGE_HALF: usize = 7;

/// A candidate border on the stripe.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Candidate {
    /// Column (sub-pixel when refined).
    pub u: f64,
    /// Signed second derivative there.
    pub d2: f64,
}

/// Scratch and plans of the structured branch for one frame width.
#[derive(Debug, Clone)]
pub struct Structured {
    cur_len: Vec<u32>,
    cur_start: Vec<u32>,
    best_len: Vec<u32>,
    best_start: Vec<u32>,
    /// Stripe row per column (`NaN` where none).
    pub rows: Vec<f64>,
    bridged: Vec<f64>,
    /// Signed second derivative per column (Fig. 16).
    pub d2: Vec<f64>,
    valid: Vec<bool>,
    maxima: Vec<usize>,
    sg: FftConvolver,
    half: usize,
}

impl Structured {
    /// Scratch for frames `width` wide with the SG coefficients `sg` (odd length).
    pub fn new(width: usize, sg: &[f64]) -> crate::Result<Self> {
        // Convolution kernel h[j] = c[2m − j].
        let kernel: Vec<f64> = sg.iter().rev().copied().collect();
        Ok(Self {
            cur_len: vec![0; width],
            cur_start: vec![0; width],
            best_len: vec![0; width],
            best_start: vec![0; width],
            rows: vec![f64::NAN; width],
            bridged: vec![0.0; width],
            d2: vec![0.0; width],
            valid: vec![false; width],
            maxima: Vec::with_capacity(width / 2),
            sg: FftConvolver::new(&kernel, width)?,
            half: sg.len() / 2,
        })
    }

    /// Thins the stripe of `img` (`w × h`) at `threshold`: the longest run per column.
    pub fn thin(&mut self, img: &[u8], w: usize, h: usize, threshold: u8, centroid: bool) {
        for v in [&mut self.cur_len, &mut self.best_len, &mut self.cur_start, &mut self.best_start] {
            v.iter_mut().for_each(|x| *x = 0);
        }
        for r in 0..h {
            let Some(row) = img.get(r * w..(r + 1) * w) else {
                break;
            };
            let r32 = r as u32;
            for ((((&p, cl), cs), bl), bs) in row
                .iter()
                .zip(self.cur_len.iter_mut())
                .zip(self.cur_start.iter_mut())
                .zip(self.best_len.iter_mut())
                .zip(self.best_start.iter_mut())
            {
                if p >= threshold {
                    if *cl == 0 {
                        *cs = r32;
                    }
                    *cl += 1;
                    if *cl > *bl {
                        *bl = *cl;
                        *bs = *cs;
                    }
                } else {
                    *cl = 0;
                }
            }
        }
        for u in 0..w.min(self.rows.len()) {
            let (len, start) = (self.best_len[u], self.best_start[u]);
            self.rows[u] = if len == 0 {
                f64::NAN
            } else if centroid {
                let (mut s, mut sw) = (0.0, 0.0);
                for r in start..start + len {
                    let p = img.get(r as usize * w + u).copied().unwrap_or(0);
                    let wgt = f64::from(p.saturating_sub(threshold / 2));
                    s += wgt * f64::from(r);
                    sw += wgt;
                }
                if sw > 0.0 { s / sw } else { f64::from(start) + (f64::from(len) - 1.0) / 2.0 }
            } else {
                f64::from(start) + (f64::from(len) - 1.0) / 2.0
            };
        }
    }

    /// Robust thinning: the row of the strongest ridge `2p(r) − p(r−D) − p(r+D)`
    /// per column (D = [`RIDGE_OFFSET`]), so that a smooth arc glow brighter
    /// than the stripe is not taken for it; columns whose ridge is below
    /// `fraction` of the image's strongest have no stripe. The row is the
    /// centroid of the pixels above the local background within
    /// ±[`RIDGE_HALF`] rows.
    pub fn thin_ridge(&mut self, img: &[u16], w: usize, h: usize, fraction: f64) {
        let d = RIDGE_OFFSET;
        self.best_len.iter_mut().for_each(|x| *x = 0);
        self.best_start.iter_mut().for_each(|x| *x = 0);
        for r in d..h.saturating_sub(d) {
            let (Some(up), Some(mid), Some(dn)) = (
                img.get((r - d) * w..(r - d + 1) * w),
                img.get(r * w..(r + 1) * w),
                img.get((r + d) * w..(r + d + 1) * w),
            ) else {
                break;
            };
            let r32 = r as u32;
            for ((((&a, &b), &c), best), row) in
                up.iter().zip(mid).zip(dn).zip(self.best_len.iter_mut()).zip(self.best_start.iter_mut())
            {
                let ridge = (2 * i32::from(b) - i32::from(a) - i32::from(c)).max(0) as u32;
                if ridge > *best {
                    *best = ridge;
                    *row = r32;
                }
            }
        }
        self.ridge_centroids(w, h, fraction, |r, u| f64::from(img.get(r * w + u).copied().unwrap_or(0)));
    }

    /// The rows of the ridges in `best_len` / `best_start`: NaN for a column
    /// whose ridge is below `fraction` of the strongest, else the centroid of
    /// `at(row, column)` above the local background (the mean at ±D) within
    /// ±[`RIDGE_HALF`] rows.
    fn ridge_centroids(&mut self, w: usize, h: usize, fraction: f64, at: impl Fn(usize, usize) -> f64) {
        let d = RIDGE_OFFSET;
        let top = self.best_len.iter().copied().max().unwrap_or(0);
        let min_ridge = (fraction * f64::from(top)).max(1.0);
        for u in 0..w.min(self.rows.len()) {
            let (ridge, r0) = (self.best_len[u], self.best_start[u] as usize);
            if f64::from(ridge) < min_ridge {
                self.rows[u] = f64::NAN;
                continue;
            }
            let bg = 0.5 * (at(r0.saturating_sub(d), u) + at(r0 + d, u));
            let (mut s, mut sw) = (0.0, 0.0);
            for r in r0.saturating_sub(RIDGE_HALF)..=(r0 + RIDGE_HALF).min(h.saturating_sub(1)) {
                let wgt = (at(r, u) - bg).max(0.0);
                s += wgt * r as f64;
                sw += wgt;
            }
            self.rows[u] = if sw > 0.0 { s / sw } else { r0 as f64 };
        }
    }

    /// [`Self::thin_ridge`] from the ridges of row bands of 8-bit frames
    /// ([`super::fused::RidgeBand`], each over rows added in increasing
    /// order: an equal ridge keeps the upper row, as one scan over all rows
    /// does), with the centroid on Eq1 of the three frames `l3`.
    pub fn ridge_from_bands(
        &mut self,
        bands: [&super::fused::RidgeBand; 2],
        l3: [&[u8]; 3],
        w: usize,
        h: usize,
        fraction: f64,
    ) {
        for u in 0..w.min(self.rows.len()) {
            let (mut ridge, mut row) = (0i16, 0u16);
            for b in bands {
                if let (Some(&r), Some(&v)) = (b.best.get(u), b.best_row.get(u))
                    && (r > ridge || (r == ridge && v < row))
                {
                    (ridge, row) = (r, v);
                }
            }
            self.best_len[u] = ridge.max(0) as u32;
            self.best_start[u] = u32::from(row);
        }
        let [a, b, c] = l3;
        self.ridge_centroids(w, h, fraction, |r, u| {
            let i = r * w + u;
            match (a.get(i), b.get(i), c.get(i)) {
                (Some(&x), Some(&y), Some(&z)) => f64::from(x.min(y).min(z)),
                _ => 0.0,
            }
        });
    }

    /// The second derivative (times `sign`) and the candidates above its mean.
    /// `max_gap` bounds the missing columns a filter window may hold.
    pub fn candidates(
        &mut self,
        sign: f64,
        max_gap: usize,
        refine: bool,
        out: &mut Vec<Candidate>,
    ) -> crate::Result<()> {
        out.clear();
        let w = self.rows.len();
        let first = self.rows.iter().position(|r| r.is_finite());
        let last = self.rows.iter().rposition(|r| r.is_finite());
        let (Some(first), Some(last)) = (first, last) else {
            self.valid.iter_mut().for_each(|v| *v = false);
            return Ok(());
        };
        // Bridge gaps linearly, hold the ends.
        let mut prev: Option<usize> = None;
        for u in 0..w {
            if self.rows[u].is_finite() {
                if let Some(p) = prev
                    && u > p + 1
                {
                    let (a, b) = (self.rows[p], self.rows[u]);
                    for k in p + 1..u {
                        self.bridged[k] = a + (b - a) * (k - p) as f64 / (u - p) as f64;
                    }
                }
                self.bridged[u] = self.rows[u];
                prev = Some(u);
            }
        }
        for u in 0..first {
            self.bridged[u] = self.rows[first];
        }
        for u in last + 1..w {
            self.bridged[u] = self.rows[last];
        }
        self.sg.convolve(&self.bridged, &mut self.d2)?;
        self.d2.iter_mut().for_each(|d| *d *= sign);
        // Valid: the whole window on the stripe, with few bridged columns.
        let m = self.half;
        let mut missing = 0usize;
        let is_missing = |rows: &[f64], i: usize| usize::from(!rows.get(i).is_some_and(|r| r.is_finite()));
        for i in 0..(2 * m + 1).min(w) {
            missing += is_missing(&self.rows, i);
        }
        for u in 0..w {
            // Window [u − m, u + m]; `missing` counts it once u ≥ m.
            if u > m && u + m < w {
                missing += is_missing(&self.rows, u + m);
                missing -= is_missing(&self.rows, u - m - 1);
            }
            self.valid[u] = u >= first + m && u + m <= last && missing <= max_gap;
        }
        let (mut sum, mut n) = (0.0, 0usize);
        for (d, &ok) in self.d2.iter().zip(&self.valid) {
            if ok {
                sum += d;
                n += 1;
            }
        }
        if n == 0 {
            return Ok(());
        }
        let mean = sum / n as f64;
        local_maxima(&self.d2, &mut self.maxima);
        for &i in &self.maxima {
            let d = self.d2[i];
            if self.valid[i] && d > mean {
                let u = if refine { parabolic_vertex(&self.d2, i) } else { i as f64 };
                out.push(Candidate { u, d2: d });
            }
        }
        Ok(())
    }

    /// The stripe row at a sub-pixel column (linear between columns); `None` off the stripe.
    pub fn row_at(&self, u: f64) -> Option<f64> {
        if !(u >= 0.0) {
            return None;
        }
        let i = u.floor() as usize;
        let t = u - i as f64;
        let a = *self.rows.get(i)?;
        let b = self.rows.get(i + 1).copied().unwrap_or(a);
        let r = if t == 0.0 || !b.is_finite() { a } else { a + (b - a) * t };
        r.is_finite().then_some(r)
    }
}
