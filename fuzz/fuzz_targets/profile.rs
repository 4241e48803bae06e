//! Profile segmentation (`features::profile::segment_profile`, robust or the
//! paper's method by the first byte) on points made from the fuzz bytes
//! (`weldsight_fuzz::profile_points`: missing points, raw `f64` bits with NaN
//! and ∞, or hundredths of a mm). A segmentation that is returned is finite.
#![no_main]

use features::profile::{ProfileMethod, ProfileParams, segment_profile};
use libfuzzer_sys::fuzz_target;
use weldsight_fuzz::profile_points;

fuzz_target!(|bytes: &[u8]| {
    let Some((&sel, rest)) = bytes.split_first() else { return };
    let method = if sel & 1 == 1 { ProfileMethod::Paper } else { ProfileMethod::Robust };
    let params = ProfileParams { method, ..ProfileParams::default() };
    let points = profile_points(rest);
    if let Ok(s) = segment_profile(&points, &params) {
        let numbers = [
            s.width_mm,
            s.height_mm,
            s.start_mm[0],
            s.start_mm[1],
            s.end_mm[0],
            s.end_mm[1],
            s.crest_mm[0],
            s.crest_mm[1],
        ];
        assert!(numbers.iter().all(|x| x.is_finite()), "a non-finite segmentation was returned: {s:?}");
    }
});
