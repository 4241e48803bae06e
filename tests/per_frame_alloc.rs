//! The per-frame paths do not allocate once their scratch buffers are warm:
//! dhat's heap profiler, in testing mode, counts every allocation while
//! simulated captures are processed a second time. Bead and joint
//! measurements may make one, the vector of their stripe gaps, which the
//! caller keeps. The multi-pass frame set on two threads (`detect8`) is not
//! counted: spawning its scoped thread allocates the thread's handle; its
//! steps, each on one thread, are. One test in this file: the profiler's
//! counts are process-wide.

use std::error::Error;

use data::calib::load_calibration;
use data::capture::load_capture;
use data::sim::Scene;
use data::sim::nugget::NuggetCamera;
use features::bead::{BeadMethod, BeadParams, BeadScratch, measure_bead};
use features::butt_joint::{JointParams, JointScratch, measure_joint};
use features::camera::{Calibration, RayTable};
use features::image::GrayImage;
use features::multipass::{Borders, Frame8, FrameSet8, MultipassDetector, MultipassMethod, MultipassParams};
use features::narrow_butt::{
    CrossLaser, CrossLaserParams, CrossLaserScratch, Groove, GrooveMethod, GrooveParams, GrooveTracker,
    measure_cross_laser,
};
use features::nugget::{NuggetParams, NuggetScratch, measure_nugget};
use features::section::StripeGeometry;

#[global_allocator]
static ALLOCATOR: dhat::Alloc = dhat::Alloc;

mod common;

use common::TestResult;

/// Heap blocks allocated (reallocations included) while `f` runs.
fn allocations<T>(f: impl FnOnce() -> T) -> (T, u64) {
    let before = dhat::HeapStats::get().total_blocks;
    let out = f();
    (out, dhat::HeapStats::get().total_blocks - before)
}

/// Runs `f` over `frames` `warm_passes` times to grow its buffers (at least
/// `min_ok` successes in all), then once more counting allocations: each
/// frame that succeeds again must give the last warm-up's result and make
/// exactly `allowed(result)` allocations.
fn assert_warm_frames_allocate<T: PartialEq + std::fmt::Debug, E>(
    what: &str,
    frames: &[&GrayImage],
    (warm_passes, min_ok): (usize, usize),
    mut f: impl FnMut(&GrayImage) -> Result<T, E>,
    allowed: impl Fn(&T) -> u64,
) {
    let (mut last, mut ok) = (Vec::new(), 0);
    for _ in 0..warm_passes {
        last = frames.iter().map(|img| f(img)).collect();
        ok += last.iter().filter(|r| r.is_ok()).count();
    }
    assert!(ok >= min_ok, "{what}: too few frames processed ({ok} of {})", warm_passes * frames.len());
    for (img, want) in frames.iter().zip(&last) {
        let (got, n) = allocations(|| f(img));
        let (Ok(got), Ok(want)) = (&got, want) else { continue };
        assert_eq!(got, want, "{what}: a second pass gave another result");
        assert_eq!(n, allowed(got), "{what}: {n} allocations in one frame ({got:?})");
    }
}

/// Simulated captures of `scene` and their calibration, if the scene has one.
fn captures(scene: Scene, count: usize, name: &str) -> Result<(Vec<GrayImage>, Option<Calibration>), Box<dyn Error>> {
    let out = common::TempDir::new(&format!("alloc-{name}"))?;
    let mut images = Vec::new();
    for path in &common::sim_set(scene, count, 5, 0, out.path())? {
        images.push(load_capture(path)?.image);
    }
    let cal = load_calibration(&out.join(data::sim::CALIBRATION_FILE)).ok();
    Ok((images, cal))
}

#[test]
fn per_frame_paths_do_not_allocate() -> TestResult {
    // Made before the profiler starts: only the processing is counted.
    let (beads, bead_cal) = captures(Scene::Bead, 6, "bead")?;
    let (joints, joint_cal) = captures(Scene::ButtJoint, 6, "joint")?;
    let (narrow, narrow_cal) = captures(Scene::NarrowButt, 6, "narrow")?;
    let (spots, _) = captures(Scene::Nugget(NuggetCamera::Vga), 6, "spot")?;
    let (passes, pass_cal) = captures(Scene::Multipass, 9, "multipass")?;
    let bead_geo = StripeGeometry::new(bead_cal.as_ref().ok_or("the bead set has no calibration")?)?;
    let joint_geo = StripeGeometry::new(joint_cal.as_ref().ok_or("the joint set has no calibration")?)?;
    let narrow_cal = narrow_cal.ok_or("the narrow-butt set has no calibration")?;
    let pass_cal = pass_cal.ok_or("the multi-pass set has no calibration")?;
    let _profiler = dhat::Profiler::builder().testing().build();
    // The counter counts: a vector of four is one block.
    let (v, n) = allocations(|| vec![1u8; 4]);
    assert_eq!((v.len(), n), (4, 1), "the allocation counter does not count");

    // A bead or joint result carries its stripe gaps: one vector where there are any.
    let beads: Vec<_> = beads.iter().collect();
    for method in [BeadMethod::Robust, BeadMethod::Derivative] {
        let p = BeadParams { method, ..BeadParams::default() };
        let mut scratch = BeadScratch::new();
        assert_warm_frames_allocate(
            &format!("bead {method:?}"),
            &beads,
            (1, 5),
            |img| measure_bead(img, &bead_geo, &p, &mut scratch),
            |m| u64::from(!m.gaps.is_empty()),
        );
    }
    let p = JointParams::default();
    let mut scratch = JointScratch::new();
    assert_warm_frames_allocate(
        "joint",
        &joints.iter().collect::<Vec<_>>(),
        (1, 5),
        |img| measure_joint(img, &joint_geo, &p, &mut scratch),
        |m| u64::from(!m.gaps.is_empty()),
    );

    // The narrow-butt stream alternates USLS and cross-laser frames; the
    // groove tracker warms up over two passes (full frame, then its ROI).
    let usls: Vec<_> = narrow.iter().step_by(2).collect();
    let laser: Vec<_> = narrow.iter().skip(1).step_by(2).collect();
    for method in [GrooveMethod::Robust, GrooveMethod::Paper] {
        let mut tracker = GrooveTracker::new(GrooveParams { method, ..GrooveParams::default() })?;
        let mut groove = Groove::default();
        assert_warm_frames_allocate(
            &format!("groove {method:?}"),
            &usls,
            (2, 5),
            |img| tracker.detect(img, &mut groove),
            |_| 0,
        );
    }
    let rays = RayTable::new(&narrow_cal.camera)?;
    let (lp, mut ls, mut lo) = (CrossLaserParams::default(), CrossLaserScratch::new(), CrossLaser::default());
    assert_warm_frames_allocate(
        "cross laser",
        &laser,
        (1, 2),
        |img| measure_cross_laser(img, &narrow_cal.laser_planes, &rays, &lp, None, &mut ls, &mut lo),
        |_| 0,
    );

    let np = NuggetParams::default();
    let mut ns = NuggetScratch::new();
    assert_warm_frames_allocate(
        "nugget",
        &spots.iter().collect::<Vec<_>>(),
        (1, 5),
        |img| measure_nugget(img, &np, &mut ns),
        |_| 0,
    );

    let bytes: Vec<Vec<u8>> = passes.iter().map(|g| g.to_u8()).collect();
    let (w, h) = passes.first().map(|g| (g.width(), g.height())).ok_or("no multi-pass frames")?;
    let frame = |i: usize| bytes.get(i).map(|data| Frame8 { width: w, height: h, data });
    let set = (|| {
        Some(FrameSet8 {
            l1: [frame(0)?, frame(3)?, frame(6)?],
            l2: [frame(1)?, frame(4)?, frame(7)?],
            l3: [frame(2)?, frame(5)?, frame(8)?],
        })
    })()
    .ok_or("fewer than 9 multi-pass frames")?;
    for method in [MultipassMethod::Robust, MultipassMethod::Paper] {
        let mut det = MultipassDetector::new(&pass_cal, MultipassParams { method, ..Default::default() })?;
        let mut out = Borders::default();
        det.detect8(&set, &mut out)?;
        for (step, n) in [
            ("directional", allocations(|| det.step_directional(&set)).1),
            ("structured", allocations(|| det.step_structured(&set)).1),
            ("fusion", allocations(|| det.step_fusion(&mut out)).1),
        ] {
            assert_eq!(n, 0, "multi-pass {method:?} {step}: {n} allocations in one frame set");
        }
        assert!(!out.u_px.is_empty(), "multi-pass {method:?}: no borders");
    }
    Ok(())
}
