//! The calibration loader (`data::calib::parse_calibration`, TOML or JSON by
//! the first byte) on arbitrary text, then what a station builds from an
//! accepted calibration: the stripe geometry (ray table) and the multi-pass
//! detector. A calibration that validates must give a geometry or an error,
//! never a panic or a huge allocation; and it must write back (TOML and JSON)
//! to text that loads again.
#![no_main]

use std::path::Path;

use features::multipass::{MultipassDetector, MultipassParams};
use features::section::StripeGeometry;
use libfuzzer_sys::fuzz_target;

/// Largest image (pixels) whose ray table the target builds: each pixel costs
/// an undistortion, so bigger sizes would only slow the fuzzer. Sizes beyond
/// [`HUGE_PIXELS`] are built too: they must be refused before allocating.
const BUILD_PIXELS: u64 = 1 << 16;
/// Sizes no sensor has (more than 2^28 pixels): the library must refuse them.
const HUGE_PIXELS: u64 = 1 << 28;

fuzz_target!(|bytes: &[u8]| {
    let Some((&syntax, text)) = bytes.split_first() else { return };
    let Ok(text) = std::str::from_utf8(text) else { return };
    let json = syntax & 1 == 1;
    let origin = Path::new(if json { "fuzz.json" } else { "fuzz.toml" });
    let Ok(cal) = data::calib::parse_calibration(text, json, origin) else { return };

    // Written back, the calibration loads again in either syntax.
    let toml_text = toml::to_string(&cal).unwrap_or_else(|e| panic!("a valid calibration does not write as TOML: {e}"));
    if let Err(e) = data::calib::parse_calibration(&toml_text, false, Path::new("back.toml")) {
        panic!("the written TOML does not load back: {e}\n{toml_text}");
    }
    let json_text =
        serde_json::to_string(&cal).unwrap_or_else(|e| panic!("a valid calibration does not write as JSON: {e}"));
    if let Err(e) = data::calib::parse_calibration(&json_text, true, Path::new("back.json")) {
        panic!("the written JSON does not load back: {e}\n{json_text}");
    }

    let pixels = u64::from(cal.camera.width) * u64::from(cal.camera.height);
    if pixels <= BUILD_PIXELS || pixels > HUGE_PIXELS {
        if let Ok(geo) = StripeGeometry::new(&cal) {
            assert_eq!(
                (geo.table.width(), geo.table.height()),
                (cal.camera.width as usize, cal.camera.height as usize),
                "the ray table's size differs from the camera's"
            );
            let (w, h) = (geo.table.width() as f64, geo.table.height() as f64);
            for (u, v) in [(0.0, 0.0), (w - 1.0, h - 1.0), (w / 2.0, h / 2.0), (-1.0, 0.5), (w, h)] {
                let _ = geo.table.ray(u, v);
                let _ = geo.table.triangulate(&geo.plane, u, v);
            }
        }
        if syntax & 2 == 2 {
            let _ = MultipassDetector::new(&cal, MultipassParams::default());
        }
    }
});
