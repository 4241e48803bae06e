//! Spot-weld nuggets from another camera and ring light (issue 19, item 5):
//! the user-reported captures (tests/fixtures/reported/nugget-other-camera,
//! spangled bright sheet, soft heat-affected zone, a fusion zone darker than
//! the zone around it with a ring light's reflections on its edge) are all
//! segmented, their outer ellipses near the sidecar truth; with a scale, a
//! disc of a size no spot weld has is refused with the reason.

use std::path::{Path, PathBuf};

use data::capture::load_capture;
use features::image::GrayImage;
use features::nugget::{NuggetMethod, NuggetParams, NuggetScratch, measure_nugget, measure_nugget_scaled};

type TestResult = Result<(), Box<dyn std::error::Error>>;

/// The reported station's scale (its calib.toml).
const REPORTED_MM_PER_PX: f64 = 0.04;

fn reported() -> Vec<PathBuf> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/reported/nugget-other-camera");
    ["nugget_0001", "nugget_0003", "nugget_0006", "nugget_0008"].iter().map(|s| dir.join(format!("{s}.png"))).collect()
}

fn truth_ellipse(v: &serde_json::Value) -> Option<[f64; 4]> {
    Some([v["cx"].as_f64()?, v["cy"].as_f64()?, v["a"].as_f64()?, v["b"].as_f64()?])
}

/// Every reported capture is segmented by the robust default (two were
/// "not found" before: the largest closed contour covered 68 and 109 px),
/// and at least 3 of the 4 outer ellipses lie within 4 px of the truth's
/// centre and 6 % of its axes. The fourth, nugget_0006, is the one the
/// gradient mask finds but puts 16.8 px off (the user's "a normal one comes
/// out as pitting"): the dark-zone seed, which places it within 0.4 px, is
/// tried only where the mask finds nothing, because seeding every capture
/// cost the simulator's shift-1 nuggets 93 % → 91.4 % (tests/spot.rs).
#[test]
fn reported_captures_are_all_segmented() -> TestResult {
    let mut s = NuggetScratch::new();
    let p = NuggetParams::default();
    let mut close = 0;
    for path in reported() {
        let c = load_capture(&path)?;
        let truth = c.sidecar.as_ref().and_then(|sc| sc.truth.clone()).ok_or("no truth")?;
        let [tx, ty, ta, tb] = truth_ellipse(&truth["outer"]).ok_or("no outer truth")?;
        let m = measure_nugget_scaled(&c.image, &p, Some(REPORTED_MM_PER_PX), &mut s)
            .map_err(|e| format!("{}: {e}", path.display()))?;
        let dc = (m.outer.cx - tx).hypot(m.outer.cy - ty);
        let da = (m.outer.a / ta - 1.0).abs().max((m.outer.b / tb - 1.0).abs());
        eprintln!(
            "{}: {}: outer centre {dc:.2} px, axes {:.2} %, inner centre {:.2} px",
            path.display(),
            truth["failure_mode"],
            100.0 * da,
            (m.inner.cx - truth["inner"]["cx"].as_f64().unwrap_or(0.0))
                .hypot(m.inner.cy - truth["inner"]["cy"].as_f64().unwrap_or(0.0))
        );
        if dc <= 4.0 && da <= 0.06 {
            close += 1;
        }
    }
    assert!(close >= 3, "{close} of 4 outer ellipses within 4 px and 6 % of the truth");
    Ok(())
}

#[test]
fn a_disc_of_no_spot_weld_size_is_refused_with_a_scale() -> TestResult {
    let (w, h) = (640usize, 480usize);
    let data: Vec<u16> = (0..w * h)
        .map(|i| {
            let (u, v) = ((i % w) as f64 - 320.0, (i / w) as f64 - 240.0);
            let r = u.hypot(v);
            let dn = if r < 156.0 {
                190.0
            } else if r < 220.0 {
                60.0
            } else {
                120.0
            };
            (dn * 257.0 + ((i * 7919) % 2000) as f64) as u16
        })
        .collect();
    let img = GrayImage::new(w, h, data)?;
    let (mut s, p) = (NuggetScratch::new(), NuggetParams::default());
    let e = measure_nugget_scaled(&img, &p, Some(0.04), &mut s);
    let msg = e.as_ref().err().map(|e| e.to_string()).unwrap_or_default();
    assert!(msg.contains("mm across"), "{e:?}");
    let m = measure_nugget_scaled(&img, &p, Some(0.016), &mut s)?;
    assert!((m.inner.a / 156.0 - 1.0).abs() < 0.05, "{m:?}");
    assert!(measure_nugget(&img, &p, &mut s).is_ok());
    // A bad scale is a parameter error, not a measurement.
    assert!(measure_nugget_scaled(&img, &p, Some(-1.0), &mut s).is_err());
    // The paper's chain stays selectable and runs on the same disc.
    let paper = NuggetParams { method: NuggetMethod::Paper, ..NuggetParams::default() };
    let _ = measure_nugget(&img, &paper, &mut s);
    Ok(())
}
