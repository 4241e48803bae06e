//! Prints what each pipeline target's call makes of its seeds (`ok` with the
//! main figures, or the error), to see how deep the seeds reach:
//! `cargo run --release --manifest-path fuzz/Cargo.toml --example seed_outcomes`
//! from the repository root.

use std::error::Error;
use std::path::Path;

use features::bead::{BeadMethod, BeadParams, BeadScratch, measure_bead};
use features::butt_joint::{JointParams, JointScratch, measure_joint};
use features::camera::RayTable;
use features::multipass::{Borders, Frame8, FrameSet8, MultipassDetector, MultipassMethod, MultipassParams};
use features::narrow_butt::measure_cross_laser;
use features::narrow_butt::{CrossLaser, CrossLaserParams, CrossLaserScratch, Groove, GrooveParams, GrooveTracker};
use features::nugget::{NuggetMethod, NuggetParams, NuggetScratch, measure_nugget};
use features::profile::{ProfileMethod, ProfileParams, segment_profile};
use features::section::StripeGeometry;
use weldsight_fuzz::*;

fn seeds(target: &str) -> Result<Vec<(String, Vec<u8>)>, Box<dyn Error>> {
    let mut out = Vec::new();
    for e in std::fs::read_dir(Path::new("fuzz/corpus").join(target))? {
        let p = e?.path();
        out.push((p.display().to_string(), std::fs::read(&p)?));
    }
    out.sort();
    Ok(out)
}

fn main() -> Result<(), Box<dyn Error>> {
    for (name, b) in seeds("bead")? {
        let Some(i) = image_input(&b, 0) else { continue };
        let geo = StripeGeometry::new(&scaled(&reference(STRIPE_CALIBRATION), i.image.width(), i.image.height()))?;
        for method in [BeadMethod::Robust, BeadMethod::Derivative] {
            let r = measure_bead(&i.image, &geo, &BeadParams { method, ..Default::default() }, &mut BeadScratch::new());
            println!(
                "bead {name} {method:?}: {}",
                r.map(|m| format!("ok w {} h {}", m.width_mm, m.height_mm)).unwrap_or_else(|e| e.to_string())
            );
        }
    }
    for (name, b) in seeds("joint")? {
        let Some(i) = image_input(&b, 0) else { continue };
        let geo = StripeGeometry::new(&scaled(&reference(STRIPE_CALIBRATION), i.image.width(), i.image.height()))?;
        let r = measure_joint(&i.image, &geo, &JointParams::default(), &mut JointScratch::new());
        println!(
            "joint {name}: {}",
            r.map(|m| format!("ok mis {} gap {}", m.misalignment_mm, m.gap_mm)).unwrap_or_else(|e| e.to_string())
        );
    }
    for (name, b) in seeds("profile")? {
        for method in [ProfileMethod::Robust, ProfileMethod::Paper] {
            let r = segment_profile(&profile_points(&b[1..]), &ProfileParams { method, ..Default::default() });
            println!(
                "profile {name} {method:?}: {}",
                r.map(|m| format!("ok w {} h {}", m.width_mm, m.height_mm)).unwrap_or_else(|e| e.to_string())
            );
        }
    }
    for (name, b) in seeds("nugget")? {
        let Some(i) = image_input(&b, 0) else { continue };
        for method in [NuggetMethod::Robust, NuggetMethod::Paper] {
            let r = measure_nugget(&i.image, &NuggetParams { method, ..Default::default() }, &mut NuggetScratch::new());
            println!(
                "nugget {name} {method:?}: {}",
                r.map(|m| format!("ok outer a {}", m.outer.a)).unwrap_or_else(|e| e.to_string())
            );
        }
    }
    for (name, b) in seeds("groove")? {
        let Some(i) = image_input(&b, 1) else { continue };
        let mut t = GrooveTracker::new(GrooveParams::default())?;
        let mut g = Groove::default();
        let r = t.detect(&i.image, &mut g);
        println!("groove {name}: {:?} centre {:?}", r.map_err(|e| e.to_string()), g.centre_near(60, 150));
    }
    for (name, b) in seeds("cross_laser")? {
        let Some(i) = image_input(&b, 2) else { continue };
        let cal = scaled(&reference(CROSS_CALIBRATION), i.image.width(), i.image.height());
        let rays = RayTable::new(&cal.camera)?;
        let mut out = CrossLaser::default();
        let r = measure_cross_laser(
            &i.image,
            &cal.laser_planes,
            &rays,
            &CrossLaserParams {
                scan_step: 2,
                point_step: 1,
                max_run_px: 6,
                window_px: 2,
                ..CrossLaserParams::default()
            },
            None,
            &mut CrossLaserScratch::new(),
            &mut out,
        );
        println!("cross {name}: {:?} plane {:?}", r.map_err(|e| e.to_string()), out.plane.map(|p| p.normal));
    }
    for (name, b) in seeds("multipass")? {
        let (w, h) = (width_of(b[0]), height_of(b[1]));
        let all = cycle8(&b[3..], 9 * w * h);
        let f = |t: usize, l: usize| Frame8 {
            width: w,
            height: h,
            data: &all[(3 * t + l) * w * h..(3 * t + l + 1) * w * h],
        };
        let set = FrameSet8 {
            l1: [f(0, 0), f(1, 0), f(2, 0)],
            l2: [f(0, 1), f(1, 1), f(2, 1)],
            l3: [f(0, 2), f(1, 2), f(2, 2)],
        };
        for method in [MultipassMethod::Robust, MultipassMethod::Paper] {
            let p = MultipassParams {
                method,
                top_n: 5,
                fir_taps: 11,
                savgol_window: 11,
                nms_px: 5.0,
                ..Default::default()
            };
            let mut det = MultipassDetector::new(&scaled(&reference(MULTIPASS_CALIBRATION), w, h), p)?;
            let mut out = Borders::default();
            let r = det.detect8(&set, &mut out);
            println!("multipass {name} {method:?}: {:?} borders {:?}", r.map_err(|e| e.to_string()), out.u_px);
        }
    }
    Ok(())
}
