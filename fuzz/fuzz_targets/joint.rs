//! Butt-joint measurement (`features::butt_joint::measure_joint`) on a small
//! image made from the fuzz bytes, with the simulator's calibration scaled to
//! the image's size. A second pass on the warm scratch must give the first's
//! result; a measurement that is returned is finite.
#![no_main]

use features::butt_joint::{JointParams, JointScratch, measure_joint};
use libfuzzer_sys::fuzz_target;
use weldsight_fuzz::{image_input, stripe_geometry, twice};

fuzz_target!(|bytes: &[u8]| {
    let Some(input) = image_input(bytes, 0) else { return };
    let img = &input.image;
    let Some(geo) = stripe_geometry(img.width(), img.height()) else { return };
    let params = JointParams::default();
    let mut scratch = JointScratch::new();
    let first = twice(|| measure_joint(img, &geo, &params, &mut scratch));
    if let Ok(m) = first {
        assert!(
            m.misalignment_mm.is_finite() && m.gap_mm.is_finite() && m.joint_px.iter().all(|x| x.is_finite()),
            "a non-finite joint measurement was returned: {m:?}"
        );
        let _ = geo.table.triangulate(&geo.plane, m.joint_px[0], m.joint_px[1]);
    }
});
