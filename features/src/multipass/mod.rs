//! Bead borders of multi-layer / multi-pass welds by fusing directional and
//! structured light (Zeng et al., papers/multipass-fusion-zeng.txt): arc and
//! spatter removal over adjacent frames ([`denoise`], Eq. 1–2), the
//! directional-light branch ([`directional`], §5), the structured-light
//! branch ([`structured`], §6), their fusion ([`fusion`], §7 steps 4–5) and
//! the 3-D borders by light-plane triangulation through a per-pixel ray table
//! (§7, Eq. 3–6). Frames are processed as 8 bits (the captures' depth); the
//! denoising is fused into the two branches' row passes ([`fused`]), which
//! run on two cores that share out blocks of rows from one counter.
//!
//! Numeric contract (the floors, checked on simulated streams in
//! `tests/multipass.rs`): at shift 0 the 3-D border error is at most 0.15 mm
//! and its median at most 0.05 mm, recall ≥ 99 %, false borders ≤ 1 %.
//! Frames of another size than the calibration, or a set where more than
//! [`MAX_SATURATED_FRACTION`] of a denoised image is saturated, are refused
//! with an error that names them.
//!
//! [`MultipassMethod::Paper`] is the paper as written. The default
//! [`MultipassMethod::Robust`] differs where the paper's steps lose accuracy
//! on harder frames: the stripe row is the run's intensity centroid instead
//! of its middle, the border column is the parabolic vertex of the second
//! derivative instead of its whole-column maximum, refined by a short
//! second derivative that also drops side-lobe candidates ([`refine`]), and filter windows that
//! bridge more than [`MAX_BRIDGED_COLUMNS`] missing stripe columns give no
//! candidates.

pub mod denoise;
pub mod directional;
pub mod fused;
pub mod fusion;
pub mod refine;
pub mod structured;

use std::sync::Arc;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

use crate::camera::{Calibration, LaserPlane, RayTable};
use crate::image::GrayImage;
use crate::signal::fir::lowpass_hamming;
use crate::signal::savgol::savgol_coefficients;
use crate::{FeatureError, Result};
use directional::{Directional, DirectionalPeak};
use fused::{DlsBand, DlsFrame, RidgeBand};
pub use fused::{Frame8, FrameSet8};
use structured::{Candidate, RIDGE_OFFSET, Structured};

/// The paper's N: gradient points kept per row (§5).
pub const TOP_N: usize = 50;
/// The paper's FIR length (§5).
pub const FIR_TAPS: usize = 101;
/// The paper's FIR cut-off, relative to Nyquist (§5).
pub const FIR_CUTOFF: f64 = 0.01;
/// Peaks below this fraction of the highest are dropped (§5).
pub const PEAK_FRACTION: f64 = 0.10;
/// NMS distance of peaks and of the fused borders (px, §5, §7).
pub const NMS_PX: f64 = 50.0;
/// Confidence intervals: where the curve stays at or above this fraction of the peak (§7).
pub const INTERVAL_FRACTION: f64 = 0.5;
/// Stripe threshold as a fraction of the image maximum (§6).
pub const STRIPE_THRESHOLD: f64 = 0.30;
/// Savitzky–Golay window and order (§6).
pub const SAVGOL_WINDOW: usize = 101;
/// Savitzky–Golay polynomial order (§6).
pub const SAVGOL_ORDER: usize = 3;
/// A denoised image with more saturated pixels than this fraction is refused.
pub const MAX_SATURATED_FRACTION: f64 = 0.25;
/// Robust method: most bridged (stripe-less) columns a filter window may hold.
pub const MAX_BRIDGED_COLUMNS: usize = 20;
/// Grey value counted as saturated (full scale of 8-bit frames at 16 bits).
pub const SATURATED: u16 = 65_000;
/// [`SATURATED`] for 8-bit frames: the smallest `p` with 257 `p` ≥ [`SATURATED`].
pub const SATURATED_U8: u8 = (SATURATED as u32).div_ceil(257) as u8;
/// Robust method: columns fitted on each side of a border by the hinge refinement.
pub const HINGE_HALF_PX: usize = 16;
/// Robust method: how far the hinge refinement may move a border (px).
pub const HINGE_SEARCH_PX: f64 = 14.0;
/// Robust method: window of the short Savitzky–Golay filter that refines a border.
pub const FINE_WINDOW: usize = 31;
/// A pass whose mean height is this much above the lowest pass is an upper-layer pass (mm).
pub const LAYER_STEP_MM: f64 = 0.6;

/// Rows above and below the principal point where the laser plane is
/// triangulated to tell which way the stripe moves with depth.
const SIGN_PROBE_ROWS: usize = 20;
/// Fewest rows a calibration may give: both sign probes inside the image
/// (fewer once underflowed `height - 21` or made `clamp` panic).
pub const MIN_HEIGHT: usize = 2 * SIGN_PROBE_ROWS + 1;

/// Borders nearer than this (px) after the robust refinement are one border.
const MIN_BORDER_GAP_PX: f64 = 1.0;

/// Blocks of rows of the directional pass that the two cores share out (`detect8`).
const DLS_BLOCKS: usize = 24;
/// Blocks of rows of the structured (ridge) pass that the two cores share out.
const RIDGE_BLOCKS: usize = 6;

/// Which variant of the method.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum MultipassMethod {
    /// weldsight's default: sub-pixel stripe and borders, gap-aware candidates.
    #[default]
    Robust,
    /// The paper's steps as written.
    Paper,
}

/// Parameters; the defaults are the paper's values.
#[derive(Debug, Clone, PartialEq)]
pub struct MultipassParams {
    /// Variant.
    pub method: MultipassMethod,
    /// Gradient points per row (50).
    pub top_n: usize,
    /// FIR taps (101, odd).
    pub fir_taps: usize,
    /// FIR cut-off relative to Nyquist (0.01).
    pub fir_cutoff: f64,
    /// Peak threshold as a fraction of the highest peak (0.10).
    pub peak_fraction: f64,
    /// NMS distance (50 px).
    pub nms_px: f64,
    /// Confidence-interval level (0.5).
    pub interval_fraction: f64,
    /// Stripe threshold as a fraction of the maximum (0.30).
    pub stripe_threshold: f64,
    /// Savitzky–Golay window (101, odd).
    pub savgol_window: usize,
    /// Savitzky–Golay order (3).
    pub savgol_order: usize,
}

impl Default for MultipassParams {
    fn default() -> Self {
        Self {
            method: MultipassMethod::default(),
            top_n: TOP_N,
            fir_taps: FIR_TAPS,
            fir_cutoff: FIR_CUTOFF,
            peak_fraction: PEAK_FRACTION,
            nms_px: NMS_PX,
            interval_fraction: INTERVAL_FRACTION,
            stripe_threshold: STRIPE_THRESHOLD,
            savgol_window: SAVGOL_WINDOW,
            savgol_order: SAVGOL_ORDER,
        }
    }
}

impl MultipassParams {
    /// Checks every value; the error names the parameter and the valid range.
    pub fn validate(&self) -> Result<()> {
        if self.top_n == 0 {
            return Err(FeatureError::param("top_n", "must be at least 1"));
        }
        for (name, v) in [
            ("peak_fraction", self.peak_fraction),
            ("interval_fraction", self.interval_fraction),
            ("stripe_threshold", self.stripe_threshold),
        ] {
            if !(v > 0.0 && v < 1.0) {
                return Err(FeatureError::param(name, format!("{v}; expected 0 < value < 1")));
            }
        }
        if !(self.nms_px >= 1.0) {
            return Err(FeatureError::param("nms_px", format!("{}; expected at least 1 px", self.nms_px)));
        }
        lowpass_hamming(self.fir_taps, self.fir_cutoff)?;
        if self.savgol_order < 2 {
            return Err(FeatureError::param("savgol_order", "a second derivative needs order >= 2"));
        }
        savgol_coefficients(self.savgol_window, self.savgol_order, 2)?;
        Ok(())
    }
}

/// One frame set: the last three frames of each light, oldest first.
#[derive(Debug, Clone, Copy)]
pub struct FrameSet<'a> {
    /// Left directional light, t−2, t−1, t.
    pub l1: [&'a GrayImage; 3],
    /// Right directional light.
    pub l2: [&'a GrayImage; 3],
    /// Laser.
    pub l3: [&'a GrayImage; 3],
}

/// Time of each step (µs), as the paper reports them (§8).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct StepTimes {
    /// Stand-alone denoising: the paper method's Eq. 1 on L3; 0 where it is
    /// fused into the branch passes (L1, L2 always, L3 in the robust method).
    pub denoise_us: f64,
    /// Directional branch with its fused denoising (both cores' work added).
    pub directional_us: f64,
    /// Structured branch with its fused denoising (both cores' work added).
    pub structured_us: f64,
    /// Fusion, NMS and triangulation.
    pub fusion_us: f64,
}

/// The borders of one frame set.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Borders {
    /// Border columns, left to right.
    pub u_px: Vec<f64>,
    /// Stripe rows at the borders.
    pub v_px: Vec<f64>,
    /// 3-D points in the camera frame (mm); `None` where the ray misses the plane.
    pub mm: Vec<Option<[f64; 3]>>,
    /// Per pass between consecutive borders: 1 when it sits higher (upper layer), else 0.
    pub layer_hint: Vec<u8>,
    /// Per pass: mean height above the lowest pass (mm).
    pub pass_height_mm: Vec<f64>,
    /// Step times.
    pub times: StepTimes,
}

/// The directional-light branch's buffers: one [`DlsBand`] per core (its blocks of rows).
#[derive(Debug, Clone)]
struct DlsBranch {
    bands: [DlsBand; 2],
    saturated: [usize; 2],
    dir: Directional,
    peaks: Vec<DirectionalPeak>,
}

/// The structured-light branch's buffers: one [`RidgeBand`] per core
/// (robust), the denoised L3 image (paper's longest run).
#[derive(Debug, Clone)]
struct SlsBranch {
    l3: Vec<u8>,
    ridge: [RidgeBand; 2],
    peak: u8,
    saturated: usize,
    st: Structured,
    cands: Vec<Candidate>,
}

fn check_saturation(name: &str, saturated: usize, w: usize, h: usize) -> Result<()> {
    let sat = saturated as f64 / (w * h).max(1) as f64;
    if sat > MAX_SATURATED_FRACTION {
        return Err(FeatureError::Image {
            width: w,
            height: h,
            problem: format!(
                "{:.0} % of the denoised {name} image is saturated (arc light?); expected at most {:.0} %",
                100.0 * sat,
                100.0 * MAX_SATURATED_FRACTION
            ),
        });
    }
    Ok(())
}

fn micros(t: Instant) -> f64 {
    t.elapsed().as_secs_f64() * 1e6
}

fn data3(f: [Frame8<'_>; 3]) -> [&[u8]; 3] {
    f.map(|x| x.data)
}

impl DlsBranch {
    /// Adds the bands' counts and saturation, then filters and finds the peaks.
    fn finish(&mut self, p: &MultipassParams, w: usize, h: usize) -> Result<()> {
        let [a, b] = &self.bands;
        self.saturated = [a.saturated[0] + b.saturated[0], a.saturated[1] + b.saturated[1]];
        check_saturation("L1", self.saturated[0], w, h)?;
        check_saturation("L2", self.saturated[1], w, h)?;
        for ((c, x), y) in self.dir.counts.iter_mut().zip(&a.counts).zip(&b.counts) {
            *c = x + y;
        }
        self.dir.peaks(p.peak_fraction, p.nms_px, p.interval_fraction, &mut self.peaks)
    }
}

impl SlsBranch {
    /// Robust: combines the bands' ridges into the stripe rows and finds the candidates.
    fn finish_ridge(&mut self, p: &MultipassParams, l3: [&[u8]; 3], sign: f64, w: usize, h: usize) -> Result<()> {
        let [a, b] = &self.ridge;
        (self.peak, self.saturated) = (a.peak.max(b.peak), a.saturated + b.saturated);
        check_saturation("L3", self.saturated, w, h)?;
        if self.peak == 0 {
            return Err(FeatureError::not_found("laser stripe", "the denoised L3 image is black"));
        }
        self.st.ridge_from_bands([a, b], l3, w, h, p.stripe_threshold);
        self.st.candidates(sign, MAX_BRIDGED_COLUMNS, true, &mut self.cands)
    }

    /// Paper: Eq. 1 into the L3 image, the threshold at 30 % of its maximum, the longest run.
    fn run_paper(&mut self, p: &MultipassParams, l3: [&[u8]; 3], sign: f64, w: usize, h: usize) -> Result<f64> {
        let t0 = Instant::now();
        self.l3.resize(w * h, 0);
        let [a, b, c] = l3;
        (self.peak, self.saturated) = fused::minimum_row([a, b, c], &mut self.l3, SATURATED_U8);
        let den = micros(t0);
        check_saturation("L3", self.saturated, w, h)?;
        if self.peak == 0 {
            return Err(FeatureError::not_found("laser stripe", "the denoised L3 image is black"));
        }
        // The 16-bit threshold ⌈0.3 · 257 · peak⌉ on 257 · p, in 8-bit values.
        let thr16 = (p.stripe_threshold * 257.0 * f64::from(self.peak)).ceil().max(1.0);
        let thr = ((thr16 + 256.0) / 257.0).floor().min(255.0) as u8;
        self.st.thin(&self.l3, w, h, thr, false);
        self.st.candidates(sign, usize::MAX, false, &mut self.cands)?;
        Ok(den)
    }
}

/// The detector of one calibration: plans, ray table and every buffer (a
/// clone shares the ray table).
#[derive(Debug, Clone)]
pub struct MultipassDetector {
    params: MultipassParams,
    width: usize,
    height: usize,
    rays: Arc<RayTable>,
    plane: LaserPlane,
    sign: f64,
    dls: DlsBranch,
    sls: SlsBranch,
    fused: Vec<(f64, f64)>,
    fine: Vec<f64>,
    fine_d2: Vec<f64>,
    scratch: Vec<f64>,
    frames8: [Vec<u8>; 9],
}

impl MultipassDetector {
    /// Builds the detector for `calib` (its camera size and main laser plane).
    pub fn new(calib: &Calibration, params: MultipassParams) -> Result<Self> {
        params.validate()?;
        let rays = RayTable::new(&calib.camera)?;
        let plane = calib.main_plane()?.clone();
        let (width, height) = (rays.width(), rays.height());
        if height > fused::MAX_HEIGHT {
            return Err(FeatureError::Image {
                width,
                height,
                problem: format!("taller than the {} rows the ridge pass holds", fused::MAX_HEIGHT),
            });
        }
        if width < params.savgol_window.max(params.fir_taps) {
            return Err(FeatureError::Image {
                width,
                height,
                problem: format!("too small for {}-point filters", params.savgol_window.max(params.fir_taps)),
            });
        }
        if height < MIN_HEIGHT {
            return Err(FeatureError::Image {
                width,
                height,
                problem: format!("fewer than {MIN_HEIGHT} rows, which the stripe's direction of motion is read over"),
            });
        }
        // Sign: a border is a valley of the surface, i.e. a local maximum of
        // depth; the stripe's row moves with depth by dv/dz.
        let probe = SIGN_PROBE_ROWS as f64;
        let (cu, cv) = (
            calib.camera.cx.clamp(0.0, (width - 1) as f64),
            calib.camera.cy.clamp(probe, (height - 1 - SIGN_PROBE_ROWS) as f64),
        );
        let za = rays.triangulate(&plane, cu.round(), cv - probe).map(|p| p.z);
        let zb = rays.triangulate(&plane, cu.round(), cv + probe).map(|p| p.z);
        let (Some(za), Some(zb)) = (za, zb) else {
            return Err(FeatureError::calib("laser_planes[0]", "the laser plane does not cross the image centre"));
        };
        // z'' < 0 at a border; v'' = (dv/dz) z''; positive peaks need sign = −sign(dv/dz).
        let sign = if zb > za { -1.0 } else { 1.0 };
        let fir = lowpass_hamming(params.fir_taps, params.fir_cutoff)?;
        let sg = savgol_coefficients(params.savgol_window, params.savgol_order, 2)?;
        let n = width * height;
        Ok(Self {
            dls: DlsBranch {
                bands: [DlsBand::new(width), DlsBand::new(width)],
                saturated: [0; 2],
                dir: Directional::new(width, &fir)?,
                peaks: Vec::with_capacity(64),
            },
            sls: SlsBranch {
                l3: vec![0; n],
                ridge: [RidgeBand::new(width), RidgeBand::new(width)],
                peak: 0,
                saturated: 0,
                st: Structured::new(width, &sg)?,
                cands: Vec::with_capacity(256),
            },
            params,
            width,
            height,
            rays: Arc::new(rays),
            plane,
            sign,
            fused: Vec::with_capacity(64),
            fine: savgol_coefficients(FINE_WINDOW, SAVGOL_ORDER, 2)?,
            fine_d2: Vec::with_capacity(width),
            scratch: Vec::with_capacity(width),
            frames8: Default::default(),
        })
    }

    /// Frame size the detector expects.
    pub fn size(&self) -> (usize, usize) {
        (self.width, self.height)
    }

    /// The filtered column counts (Fig. 13) and the signed second derivative (Fig. 16) of the last set.
    pub fn curves(&self) -> (&[f64], &[f64]) {
        (&self.dls.dir.filtered, &self.sls.st.d2)
    }

    fn check_sizes(&self, set: &FrameSet<'_>) -> Result<()> {
        let (w, h) = (self.width, self.height);
        for (name, frames) in [("L1", &set.l1), ("L2", &set.l2), ("L3", &set.l3)] {
            for (i, f) in frames.iter().enumerate() {
                if f.width() != w || f.height() != h {
                    return Err(FeatureError::Image {
                        width: f.width(),
                        height: f.height(),
                        problem: format!("{name} frame t-{} differs from the calibration's {w}x{h}", 2 - i),
                    });
                }
            }
        }
        Ok(())
    }

    fn check_sizes8(&self, set: &FrameSet8<'_>) -> Result<()> {
        let (w, h) = (self.width, self.height);
        for (name, frames) in [("L1", &set.l1), ("L2", &set.l2), ("L3", &set.l3)] {
            for (i, f) in frames.iter().enumerate() {
                if f.width != w || f.height != h {
                    return Err(FeatureError::Image {
                        width: f.width,
                        height: f.height,
                        problem: format!("{name} frame t-{} differs from the calibration's {w}x{h}", 2 - i),
                    });
                }
                if f.data.len() != w * h {
                    return Err(FeatureError::Image {
                        width: f.width,
                        height: f.height,
                        problem: format!("{name} frame t-{} has {} pixels, expected {}", 2 - i, f.data.len(), w * h),
                    });
                }
            }
        }
        Ok(())
    }

    /// Step 1 alone (for benches and texture maps): Eq. 2 on L1 and L2, Eq. 1
    /// on L3, into full images `out` (`detect` fuses it into the passes).
    pub fn step_denoise(&self, set: &FrameSet8<'_>, out: &mut [Vec<u8>; 3]) -> Result<()> {
        self.check_sizes8(set)?;
        fused::denoise_images(data3(set.l1), data3(set.l2), data3(set.l3), out);
        Ok(())
    }

    /// Step 2 alone on this thread, its denoising included (for benches).
    pub fn step_directional(&mut self, set: &FrameSet8<'_>) -> Result<()> {
        self.check_sizes8(set)?;
        let (w, h) = (self.width, self.height);
        let [a, b] = &mut self.dls.bands;
        let fr = DlsFrame { l1: data3(set.l1), l2: data3(set.l2), w, h, top_n: self.params.top_n, level: SATURATED_U8 };
        a.run(&fr, 0..h);
        b.run(&fr, 0..0);
        self.dls.finish(&self.params, w, h)
    }

    /// Step 3 alone on this thread, its denoising included (for benches).
    pub fn step_structured(&mut self, set: &FrameSet8<'_>) -> Result<()> {
        self.check_sizes8(set)?;
        let (w, h, sign) = (self.width, self.height, self.sign);
        let l3 = data3(set.l3);
        if self.params.method == MultipassMethod::Paper {
            return self.sls.run_paper(&self.params, l3, sign, w, h).map(|_| ());
        }
        let [a, b] = &mut self.sls.ridge;
        a.run(l3, w, h, 0..h, RIDGE_OFFSET, SATURATED_U8);
        b.run(l3, w, h, 0..0, RIDGE_OFFSET, SATURATED_U8);
        self.sls.finish_ridge(&self.params, l3, sign, w, h)
    }

    /// Steps 4–5 and the triangulation on the last branches' results.
    pub fn step_fusion(&mut self, out: &mut Borders) -> Result<()> {
        let p = &self.params;
        let robust = p.method == MultipassMethod::Robust;
        fusion::fuse(&self.dls.peaks, &self.sls.cands, p.nms_px, &mut self.fused);
        let sigma = if robust {
            refine::short_derivative(&self.sls.st.rows, &self.fine, self.sign, &mut self.fine_d2);
            refine::robust_sigma(&self.fine_d2, &mut self.scratch)
        } else {
            0.0
        };
        out.u_px.clear();
        out.v_px.clear();
        out.mm.clear();
        for &(u, _) in &self.fused {
            let u = if robust {
                match refine::fine_peak(&self.fine_d2, u, refine::SEARCH_PX) {
                    Some((_, d)) if d < refine::MIN_SNR * sigma => continue,
                    Some((uf, _)) => uf,
                    None => u,
                }
            } else {
                u
            };
            // Candidates nearer than twice the refinement's reach (nms_px
            // under 2 SEARCH_PX) can refine onto one peak: it is one border,
            // kept once, and the borders stay left to right.
            if out.u_px.last().is_some_and(|&prev| u < prev + MIN_BORDER_GAP_PX) {
                continue;
            }
            let Some(v) = self.sls.st.row_at(u) else {
                continue;
            };
            out.u_px.push(u);
            out.v_px.push(v);
            out.mm.push(self.rays.triangulate(&self.plane, u, v).map(|q| [q.x, q.y, q.z]));
        }
        self.layers(out);
        if out.u_px.is_empty() {
            return Err(FeatureError::not_found(
                "bead border",
                format!(
                    "{} directional peaks, {} stripe candidates, none agree",
                    self.dls.peaks.len(),
                    self.sls.cands.len()
                ),
            ));
        }
        Ok(())
    }

    /// Detects the borders of one frame set of 16-bit images into `out`: they
    /// are narrowed to 8 bits (exact for 8-bit captures) into the detector's
    /// buffers, then [`Self::detect8`].
    pub fn detect(&mut self, set: &FrameSet<'_>, out: &mut Borders) -> Result<()> {
        self.check_sizes(set)?;
        let mut bufs = std::mem::take(&mut self.frames8);
        let imgs = [set.l1[0], set.l2[0], set.l3[0], set.l1[1], set.l2[1], set.l3[1], set.l1[2], set.l2[2], set.l3[2]];
        for (b, img) in bufs.iter_mut().zip(imgs) {
            b.clear();
            b.extend(img.data().iter().map(|&p| ((u32::from(p) + 128) / 257) as u8));
        }
        let (w, h) = (self.width, self.height);
        let f = |i: usize| Frame8 { width: w, height: h, data: bufs.get(i).map_or(&[][..], |b| &b[..]) };
        let set8 = FrameSet8 { l1: [f(0), f(3), f(6)], l2: [f(1), f(4), f(7)], l3: [f(2), f(5), f(8)] };
        let r = self.detect8(&set8, out);
        self.frames8 = bufs;
        r
    }

    /// Detects the borders of one frame set of 8-bit frames into `out`: two
    /// cores run the fused structured and directional passes ([`fused`]) over
    /// blocks of rows that each takes in turn from one counter (a core that
    /// starts late takes fewer), then the filters, the fusion and the
    /// triangulation run on this thread.
    pub fn detect8(&mut self, set: &FrameSet8<'_>, out: &mut Borders) -> Result<()> {
        self.check_sizes8(set)?;
        let (w, h, sign) = (self.width, self.height, self.sign);
        let (l1, l2, l3) = (data3(set.l1), data3(set.l2), data3(set.l3));
        let robust = self.params.method == MultipassMethod::Robust;
        let frame = DlsFrame { l1, l2, w, h, top_n: self.params.top_n, level: SATURATED_U8 };
        // Blocks of rows taken in turn by both cores from one counter: a
        // core that starts late (a thread is scheduled after the others
        // runnable on its core) takes fewer, so the set never waits for a
        // fixed half. Ridge blocks (their ring costs 2D rows each) first.
        let ridge_blocks = if robust { RIDGE_BLOCKS } else { 0 };
        let next = AtomicUsize::new(0);
        let work = |dls: &mut DlsBand, ridge: &mut RidgeBand| {
            dls.reset(w);
            ridge.reset(w);
            let (mut t_dls, mut t_ridge) = (0.0, 0.0);
            loop {
                let k = next.fetch_add(1, Ordering::Relaxed);
                let t0 = Instant::now();
                if k < ridge_blocks {
                    ridge.add_rows(
                        l3,
                        w,
                        h,
                        k * h / ridge_blocks..(k + 1) * h / ridge_blocks,
                        RIDGE_OFFSET,
                        SATURATED_U8,
                    );
                    t_ridge += micros(t0);
                } else if k < ridge_blocks + DLS_BLOCKS {
                    let k = k - ridge_blocks;
                    dls.add_rows(&frame, k * h / DLS_BLOCKS..(k + 1) * h / DLS_BLOCKS);
                    t_dls += micros(t0);
                } else {
                    return (t_dls, t_ridge);
                }
            }
        };
        let [da, db] = &mut self.dls.bands;
        let [ra, rb] = &mut self.sls.ridge;
        let ((ta, sa), other) = std::thread::scope(|s| {
            let lower = s.spawn(|| work(db, rb));
            (work(da, ra), lower.join())
        });
        let (tb, sb) = other.map_err(|_| FeatureError::Image {
            width: w,
            height: h,
            problem: "the second band's thread failed".into(),
        })?;
        let t0 = Instant::now();
        self.dls.finish(&self.params, w, h)?;
        let dir_us = ta + tb + micros(t0);
        let t0 = Instant::now();
        let mut denoise_us = 0.0;
        if robust {
            self.sls.finish_ridge(&self.params, l3, sign, w, h)?;
        } else {
            denoise_us = self.sls.run_paper(&self.params, l3, sign, w, h)?;
        }
        let st_us = sa + sb + micros(t0) - denoise_us;
        let t0 = Instant::now();
        let r = self.step_fusion(out);
        out.times = StepTimes { denoise_us, directional_us: dir_us, structured_us: st_us, fusion_us: micros(t0) };
        r
    }

    /// Layer hint: each pass's mean height along the stripe relative to the lowest pass.
    fn layers(&self, out: &mut Borders) {
        out.layer_hint.clear();
        out.pass_height_mm.clear();
        // Height toward the camera: minus the depth along the optical axis.
        // Each pass's mean first, then, in place, its height above the lowest.
        for pair in out.u_px.windows(2) {
            let (a, b) = (pair[0].ceil() as usize, pair[1].floor() as usize);
            let (mut s, mut c) = (0.0, 0usize);
            for u in (a..=b).step_by(4) {
                if let Some(q) =
                    self.sls.st.row_at(u as f64).and_then(|v| self.rays.triangulate(&self.plane, u as f64, v))
                {
                    s -= q.z;
                    c += 1;
                }
            }
            out.pass_height_mm.push(if c > 0 { s / c as f64 } else { f64::NAN });
        }
        let low = out.pass_height_mm.iter().copied().filter(|m| m.is_finite()).fold(f64::INFINITY, f64::min);
        for m in out.pass_height_mm.iter_mut() {
            let d = if m.is_finite() && low.is_finite() { *m - low } else { 0.0 };
            *m = d;
            out.layer_hint.push(u8::from(d > LAYER_STEP_MM));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::Camera;

    /// A pinhole camera of `width × height` over a plane 100 mm away, tilted 30°.
    fn calibration(width: u32, height: u32) -> Calibration {
        let n = [0.0, -(30f64.to_radians().cos()), 30f64.to_radians().sin()];
        Calibration {
            mm_per_px: None,
            camera: Camera {
                width,
                height,
                fx: 300.0,
                fy: 300.0,
                cx: (f64::from(width) - 1.0) / 2.0,
                cy: (f64::from(height) - 1.0) / 2.0,
                distortion: Vec::new(),
            },
            laser_planes: vec![LaserPlane { name: "main".into(), normal: n, d_mm: n[2] * 100.0 }],
            tool_from_camera: None,
        }
    }

    #[test]
    fn too_few_rows_are_refused_by_name() {
        // 3..=20 rows underflowed `height - 21`; 21..=40 made `clamp` panic (min > max).
        for height in [3, 10, 20, 21, 30, 40] {
            let r = MultipassDetector::new(&calibration(200, height), MultipassParams::default());
            let e = r.err().map(|e| e.to_string()).unwrap_or_default();
            assert!(e.contains("fewer than 41 rows"), "{height} rows: {e:?}");
        }
        assert!(MultipassDetector::new(&calibration(200, 41), MultipassParams::default()).is_ok());
    }

    #[test]
    fn candidates_refined_onto_one_peak_give_one_border() -> Result<()> {
        // With NMS at 5 px two fused candidates 15 px apart both refine onto
        // the stripe's kink at column 103: it once came out as two borders
        // 1e-14 px apart, the second left of the first.
        let params = MultipassParams { nms_px: 5.0, ..MultipassParams::default() };
        let mut det = MultipassDetector::new(&calibration(200, 60), params)?;
        det.sign = 1.0;
        det.sls.st.rows = (0..200)
            .map(|u| {
                let t = u as f64 - 103.0;
                if t < 0.0 { 30.0 - 0.30 * t - 0.004 * t * t } else { 30.0 + 0.05 * t - 0.004 * t * t }
            })
            .collect();
        det.dls.peaks = vec![
            DirectionalPeak { u: 95, value: 1.0, lo: 90, hi: 100 },
            DirectionalPeak { u: 110, value: 1.0, lo: 105, hi: 115 },
        ];
        det.sls.cands = vec![Candidate { u: 95.0, d2: 1.0 }, Candidate { u: 110.0, d2: 1.0 }];
        let mut out = Borders::default();
        det.step_fusion(&mut out)?;
        assert_eq!(out.u_px.len(), 1, "{:?}", out.u_px);
        assert!((out.u_px[0] - 103.0).abs() < 1.0, "{:?}", out.u_px);
        assert_eq!((out.v_px.len(), out.mm.len(), out.layer_hint.len()), (1, 1, 0));
        Ok(())
    }
}
