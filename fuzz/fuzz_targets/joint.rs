//! Butt-joint measurement (`features::butt_joint::measure_joint`) on a small
//! image made from the fuzz bytes, with the simulator's calibration scaled to
//! the image's size. A second pass on the warm scratch must give the first's
//! result; a measurement that is returned is finite.
#![no_main]

use std::sync::Mutex;

use features::butt_joint::{JointParams, JointScratch, measure_joint};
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
    let params = JointParams::default();
    let mut scratch = JointScratch::new();
    let first = measure_joint(img, geo, &params, &mut scratch);
    let second = measure_joint(img, geo, &params, &mut scratch);
    assert_eq!(outcome(&first), outcome(&second), "a second pass on the warm scratch gave another result");
    if let Ok(m) = first {
        assert!(
            m.misalignment_mm.is_finite() && m.gap_mm.is_finite() && m.joint_px.iter().all(|x| x.is_finite()),
            "a non-finite joint measurement was returned: {m:?}"
        );
        let _ = geo.table.triangulate(&geo.plane, m.joint_px[0], m.joint_px[1]);
    }
});
