//! The narrow-butt groove tracker (`features::narrow_butt::GrooveTracker`,
//! robust or the paper's chain by flag bit 1) on a small USLS image made from
//! the fuzz bytes: the first frame searches the whole image, the second (the
//! same image, or it shifted by the extra byte's columns) the ROI the first
//! left. What it reports about rows must hold for every row.
#![no_main]

use features::image::GrayImage;
use features::narrow_butt::{Groove, GrooveMethod, GrooveParams, GrooveTracker};
use libfuzzer_sys::fuzz_target;
use weldsight_fuzz::image_input;

fuzz_target!(|bytes: &[u8]| {
    let Some(input) = image_input(bytes, 1) else { return };
    let img = &input.image;
    let method = if input.flags & 2 != 0 { GrooveMethod::Paper } else { GrooveMethod::Robust };
    let Ok(mut tracker) = GrooveTracker::new(GrooveParams { method, ..GrooveParams::default() }) else {
        panic!("the default groove parameters are refused")
    };
    let mut groove = Groove::default();
    let _ = tracker.detect(img, &mut groove);
    let shift = usize::from(input.extra[0] % 16);
    let (w, h) = (img.width(), img.height());
    let moved: Vec<u16> = (0..w * h).map(|i| img.data()[(i / w) * w + (i % w + shift) % w]).collect();
    let Ok(next) = GrayImage::new(w, h, moved) else { panic!("the harness made a bad image") };
    if tracker.detect(&next, &mut groove).is_ok() {
        for v in 0..h + 2 {
            for c in [groove.centre_at(v), groove.width_at(v), groove.centre_near(v, 150), groove.width_near(v, 150)] {
                assert!(c.is_none_or(f64::is_finite), "row {v}: a non-finite groove value {c:?}");
            }
        }
        let _ = groove.region.apr();
    }
});
