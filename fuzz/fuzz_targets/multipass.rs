//! The multi-pass detector (`features::multipass::MultipassDetector`) on a
//! frame set made from the fuzz bytes: nine 8-bit frames of the header's
//! size, frame `3 t + light` at `(3 t + light) · w · h` in the bytes cycled
//! (a short input repeats each light's frame over time). Flag bit 1 picks the
//! paper's method, bit 2 the default filters (which need 101 columns) instead
//! of ones scaled to these small images, bit 3 `detect8` on two threads
//! instead of the steps on this one. Borders that are returned are finite.
#![no_main]

use std::sync::Mutex;

use features::multipass::{Borders, Frame8, FrameSet8, MultipassDetector, MultipassMethod, MultipassParams};
use libfuzzer_sys::fuzz_target;
use weldsight_fuzz::{IMAGE_HEADER, MULTIPASS_CALIBRATION, SizeCache, cycle8, height_of, reference, scaled, width_of};

/// Filters of the paper scaled by 1/10, as the seeds are reduced from 1600×1200.
fn small_params(method: MultipassMethod) -> MultipassParams {
    MultipassParams { method, top_n: 5, fir_taps: 11, savgol_window: 11, nms_px: 5.0, ..MultipassParams::default() }
}

static DETECTORS: Mutex<SizeCache<(usize, usize, u8), Result<MultipassDetector, String>>> =
    Mutex::new(SizeCache::new(16));

fuzz_target!(|bytes: &[u8]| {
    let Some((head, pixels)) = bytes.split_at_checked(IMAGE_HEADER) else { return };
    let (w, h, flags) = (width_of(head[0]), height_of(head[1]), head[2]);
    let method = if flags & 2 != 0 { MultipassMethod::Paper } else { MultipassMethod::Robust };
    let mut cache = DETECTORS.lock().unwrap_or_else(|e| e.into_inner());
    let det = cache.get_or((w, h, flags & 6), || {
        let params = if flags & 4 != 0 {
            MultipassParams { method, ..MultipassParams::default() }
        } else {
            small_params(method)
        };
        MultipassDetector::new(&scaled(&reference(MULTIPASS_CALIBRATION), w, h), params).map_err(|e| e.to_string())
    });
    let Ok(det) = det else { return };
    let all = cycle8(pixels, 9 * w * h);
    let frame = |t: usize, light: usize| {
        let at = (3 * t + light) * w * h;
        Frame8 { width: w, height: h, data: &all[at..at + w * h] }
    };
    let set = FrameSet8 {
        l1: [frame(0, 0), frame(1, 0), frame(2, 0)],
        l2: [frame(0, 1), frame(1, 1), frame(2, 1)],
        l3: [frame(0, 2), frame(1, 2), frame(2, 2)],
    };
    let mut out = Borders::default();
    let r = if flags & 8 != 0 {
        det.detect8(&set, &mut out)
    } else {
        let mut denoised: [Vec<u8>; 3] = Default::default();
        det.step_denoise(&set, &mut denoised)
            .and_then(|()| det.step_directional(&set))
            .and_then(|()| det.step_structured(&set))
            .and_then(|()| det.step_fusion(&mut out))
    };
    if r.is_ok() {
        assert!(
            out.u_px.iter().chain(&out.v_px).chain(&out.pass_height_mm).all(|x| x.is_finite())
                && out.mm.iter().flatten().flatten().all(|x| x.is_finite()),
            "non-finite borders were returned: {out:?}"
        );
        assert_eq!(out.u_px.len(), out.v_px.len(), "border columns and rows differ in number");
        assert!(out.u_px.windows(2).all(|p| p[0] <= p[1]), "borders are not left to right: {:?}", out.u_px);
    }
});
