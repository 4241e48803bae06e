//! Bead measurement (`features::bead::measure_bead`, robust or derivative
//! method by flag bit 1) on a small image made from the fuzz bytes
//! (`weldsight_fuzz::image_input`), with the simulator's calibration scaled to
//! the image's size. A second pass on the warm scratch must give the first's
//! result; a measurement that is returned is finite.
#![no_main]

use std::sync::Mutex;

use features::bead::{AcceptanceLimits, BeadMethod, BeadParams, BeadScratch, measure_bead, verdict};
use features::section::StripeGeometry;
use libfuzzer_sys::fuzz_target;
use weldsight_fuzz::{STRIPE_CALIBRATION, SizeCache, image_input, outcome, reference, scaled};

static GEOMETRY: Mutex<SizeCache<(usize, usize), Result<StripeGeometry, String>>> = Mutex::new(SizeCache::new(64));

fuzz_target!(|bytes: &[u8]| {
    let Some(input) = image_input(bytes, 0) else { return };
    let img = &input.image;
    let mut cache = GEOMETRY.lock().unwrap_or_else(|e| e.into_inner());
    let geo = cache.get_or((img.width(), img.height()), || {
        StripeGeometry::new(&scaled(&reference(STRIPE_CALIBRATION), img.width(), img.height()))
            .map_err(|e| e.to_string())
    });
    let Ok(geo) = geo else { return };
    let method = if input.flags & 2 != 0 { BeadMethod::Derivative } else { BeadMethod::Robust };
    let params = BeadParams { method, ..BeadParams::default() };
    let mut scratch = BeadScratch::new();
    let first = measure_bead(img, geo, &params, &mut scratch);
    let second = measure_bead(img, geo, &params, &mut scratch);
    assert_eq!(outcome(&first), outcome(&second), "a second pass on the warm scratch gave another result");
    if let Ok(m) = first {
        assert!(
            m.width_mm.is_finite() && m.height_mm.is_finite() && m.crest_camera_mm.iter().all(|x| x.is_finite()),
            "a non-finite bead measurement was returned: {m:?}"
        );
        let _ = verdict(m.width_mm, m.height_mm, &AcceptanceLimits::default());
    }
});
