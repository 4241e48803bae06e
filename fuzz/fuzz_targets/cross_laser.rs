//! The narrow-butt cross-laser frame (`features::narrow_butt::measure_cross_laser`)
//! on a small image made from the fuzz bytes, with the simulator's two-plane
//! calibration scaled to the image's size; flag bit 1 passes a groove band
//! (its column and half width from the two extra bytes), bit 2 the paper's
//! single fit, bit 3 the default scan instead of one scaled to these small
//! images. A second pass on the warm scratch must give the first's
//! result; a plane that is returned is finite with a unit normal.
#![no_main]

use std::sync::Mutex;

use features::camera::{Calibration, RayTable};
use features::narrow_butt::{CrossLaser, CrossLaserParams, CrossLaserScratch, GrooveBand, measure_cross_laser};
use libfuzzer_sys::fuzz_target;
use weldsight_fuzz::{CROSS_CALIBRATION, SizeCache, image_input, reference, scaled};

/// The scan of the defaults (made for 1600×1200 frames) scaled to these
/// small images, as the seeds are reduced by 10: 16 scan lines would not
/// give a line its 12 votes.
fn small_params(robust: bool) -> CrossLaserParams {
    CrossLaserParams { scan_step: 2, point_step: 1, max_run_px: 6, window_px: 2, robust, ..CrossLaserParams::default() }
}

type Geometry = Result<(Calibration, RayTable), String>;
static GEOMETRY: Mutex<SizeCache<(usize, usize), Geometry>> = Mutex::new(SizeCache::new(64));

fuzz_target!(|bytes: &[u8]| {
    let Some(input) = image_input(bytes, 2) else { return };
    let img = &input.image;
    let (w, h) = (img.width(), img.height());
    let mut cache = GEOMETRY.lock().unwrap_or_else(|e| e.into_inner());
    let geo = cache.get_or((w, h), || {
        let cal = scaled(&reference(CROSS_CALIBRATION), w, h);
        let rays = RayTable::new(&cal.camera).map_err(|e| e.to_string())?;
        Ok((cal, rays))
    });
    let Ok((cal, rays)) = geo else { return };
    let robust = input.flags & 4 == 0;
    let params = if input.flags & 8 != 0 {
        CrossLaserParams { robust, ..CrossLaserParams::default() }
    } else {
        small_params(robust)
    };
    let centre = f64::from(input.extra[0]) / 255.0 * w as f64;
    let centres: Vec<Option<f64>> = (0..h).map(|v| (v % 7 != 3).then_some(centre + v as f64 * 0.1)).collect();
    let band = || {
        (input.flags & 2 != 0).then(|| GrooveBand { centres: &centres, half_width_px: f64::from(input.extra[1]) / 8.0 })
    };
    let mut scratch = CrossLaserScratch::new();
    let mut first = CrossLaser::default();
    let r1 = measure_cross_laser(img, &cal.laser_planes, rays, &params, band(), &mut scratch, &mut first);
    let mut second = CrossLaser::default();
    let r2 = measure_cross_laser(img, &cal.laser_planes, rays, &params, band(), &mut scratch, &mut second);
    assert_eq!(
        (format!("{r1:?}"), format!("{:?}", first.plane)),
        (format!("{r2:?}"), format!("{:?}", second.plane)),
        "a second pass on the warm scratch gave another result"
    );
    if let (Ok(()), Some(p)) = (r1, first.plane) {
        assert!(
            p.normal.iter().chain([&p.d_mm, &p.rms_mm]).all(|x| x.is_finite()) && (p.normal.norm() - 1.0).abs() < 1e-9,
            "a bad plane was returned: {p:?}"
        );
    }
});
