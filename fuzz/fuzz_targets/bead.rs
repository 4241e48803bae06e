//! Bead measurement (`features::bead::measure_bead`, robust or derivative
//! method by flag bit 1) on a small image made from the fuzz bytes
//! (`weldsight_fuzz::image_input`), with the simulator's calibration scaled to
//! the image's size. A second pass on the warm scratch must give the first's
//! result; a measurement that is returned is finite.
#![no_main]

use features::bead::{AcceptanceLimits, BeadMethod, BeadParams, BeadScratch, measure_bead, verdict};
use libfuzzer_sys::fuzz_target;
use weldsight_fuzz::{image_input, stripe_geometry, twice};

fuzz_target!(|bytes: &[u8]| {
    let Some(input) = image_input(bytes, 0) else { return };
    let img = &input.image;
    let Some(geo) = stripe_geometry(img.width(), img.height()) else { return };
    let method = if input.flags & 2 != 0 { BeadMethod::Derivative } else { BeadMethod::Robust };
    let params = BeadParams { method, ..BeadParams::default() };
    let mut scratch = BeadScratch::new();
    let first = twice(|| measure_bead(img, &geo, &params, &mut scratch));
    if let Ok(m) = first {
        assert!(
            m.width_mm.is_finite() && m.height_mm.is_finite() && m.crest_camera_mm.iter().all(|x| x.is_finite()),
            "a non-finite bead measurement was returned: {m:?}"
        );
        let _ = verdict(m.width_mm, m.height_mm, &AcceptanceLimits::default());
    }
});
