//! Nugget measurement (`features::nugget::measure_nugget`, robust or the
//! paper's chain by flag bit 1) on a small image made from the fuzz bytes. A
//! second pass on the warm scratch must give the first's result; a
//! measurement that is returned has finite features and ellipses.
#![no_main]

use features::nugget::{NuggetMethod, NuggetParams, NuggetScratch, measure_nugget};
use libfuzzer_sys::fuzz_target;
use weldsight_fuzz::{image_input, twice};

fuzz_target!(|bytes: &[u8]| {
    let Some(input) = image_input(bytes, 0) else { return };
    let method = if input.flags & 2 != 0 { NuggetMethod::Paper } else { NuggetMethod::Robust };
    let params = NuggetParams { method, ..NuggetParams::default() };
    let mut scratch = NuggetScratch::new();
    let first = twice(|| measure_nugget(&input.image, &params, &mut scratch));
    if let Ok(m) = first {
        let ellipses = [&m.outer, &m.inner].into_iter().flat_map(|e| [e.cx, e.cy, e.a, e.b, e.angle_deg]);
        assert!(
            m.features.iter().copied().chain(ellipses).all(f64::is_finite),
            "a non-finite nugget measurement was returned: {m:?}"
        );
    }
});
