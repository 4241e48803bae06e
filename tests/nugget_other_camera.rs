//! Spot-weld nuggets from another camera and ring light (issue 19, item 5):
//! the user-reported captures (tests/fixtures/reported/nugget-other-camera,
//! spangled bright sheet, soft heat-affected zone, a fusion zone darker than
//! the zone around it with a ring light's reflections on its edge) are all
//! segmented, their outer ellipses near the sidecar truth; fresh seeds of
//! the simulator's other stations (shift 1, and a station outside its
//! range) are segmented but for at most 1 %; with a scale, a disc of a size
//! no spot weld has is refused with the reason.

use std::path::{Path, PathBuf};

use data::capture::load_capture;
use data::sim::nugget::{NuggetCamera, StationRange, simulate_nugget, simulate_nugget_at};
use features::image::GrayImage;
use features::nugget::{NuggetMethod, NuggetParams, NuggetScratch, measure_nugget, measure_nugget_scaled};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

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
/// the outer ellipse within 4 px of the truth's centre and 6 % of its axes.
#[test]
fn reported_captures_are_all_segmented() -> TestResult {
    let mut s = NuggetScratch::new();
    let p = NuggetParams::default();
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
        assert!(dc <= 4.0, "{}: outer centre off by {dc} px", path.display());
        assert!(da <= 0.06, "{}: outer axes off by {da}", path.display());
    }
    Ok(())
}

/// Segmentation failures, outer centres further than 5 px from the truth,
/// and the worst outer-centre error (px) of the robust chain over a
/// simulated set.
fn unsegmented(images: &[(GrayImage, [f64; 2])]) -> (usize, usize, f64) {
    let (mut s, p) = (NuggetScratch::new(), NuggetParams::default());
    let (mut failed, mut off, mut worst) = (0, 0, 0.0f64);
    for (img, [cx, cy]) in images {
        match measure_nugget(img, &p, &mut s) {
            Ok(m) => {
                let d = (m.outer.cx - cx).hypot(m.outer.cy - cy);
                off += usize::from(d > 5.0);
                worst = worst.max(d);
            }
            Err(e) => {
                eprintln!("unsegmented: {e}");
                failed += 1;
            }
        }
    }
    (failed, off, worst)
}

/// Fresh seeds (not developed on) of the simulator's other stations: 140
/// VGA and 14 paper-size captures at shift 1, 70 at a station outside the
/// training range; at most 1 % unsegmented in each.
#[test]
fn simulated_other_stations_are_segmented() -> TestResult {
    let draw = |camera: NuggetCamera, n: usize, seed: u64, range: Option<&StationRange>| {
        (0..n)
            .map(|i| {
                let mut rng = ChaCha8Rng::seed_from_u64(seed + i as u64);
                let nug = match range {
                    Some(r) => simulate_nugget_at(&mut rng, camera, r, i),
                    None => simulate_nugget(&mut rng, camera, 1, i),
                };
                GrayImage::from_u8(nug.width, nug.height, &nug.dn).map(|g| (g, [nug.outer.cx, nug.outer.cy]))
            })
            .collect::<Result<Vec<_>, _>>()
    };
    for (name, set) in [
        ("shift 1 vga", draw(NuggetCamera::Vga, 140, 19_710_000, None)?),
        ("shift 1 paper", draw(NuggetCamera::Paper, 14, 19_720_000, None)?),
        ("other station vga", draw(NuggetCamera::Vga, 70, 19_730_000, Some(&StationRange::OTHER_STATION))?),
    ] {
        let (failed, off, worst) = unsegmented(&set);
        eprintln!(
            "{name}: {failed} of {} unsegmented, {off} outer centres beyond 5 px, worst {worst:.2} px",
            set.len()
        );
        assert!(failed as f64 <= 0.01 * set.len() as f64, "{name}: {failed} of {} unsegmented", set.len());
    }
    Ok(())
}

/// A synthetic bright disc in a dark ring on grey, `r` px across its fusion
/// zone: at 0.04 mm/px a 12.5 mm wide disc (r = 156) is no spot weld and is
/// refused naming its size, the same disc at 0.016 mm/px (5 mm) is
/// measured; without a scale it is measured (nothing says it is too big).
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
