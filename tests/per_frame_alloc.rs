//! The per-frame paths do not allocate once their scratch buffers are warm:
//! dhat's heap profiler, in testing mode, counts every allocation while
//! simulated captures are processed a second time. Bead and joint
//! measurements may make one, the vector of their stripe gaps, which the
//! caller keeps. The multi-pass frame set on two threads (`detect8`) is not
//! counted: spawning its scoped thread allocates the thread's handle; its
//! steps, each on one thread, are. One test in this file: the profiler's
//! counts are process-wide.

use std::error::Error;
use std::path::PathBuf;

use data::calib::load_calibration;
use data::capture::load_capture;
use data::sim::nugget::NuggetCamera;
use data::sim::{Scene, SimRequest, simulate};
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

type TestResult = Result<(), Box<dyn Error>>;

/// Heap blocks allocated (reallocations included) while `f` runs.
fn allocations<T>(f: impl FnOnce() -> T) -> (T, u64) {
    let before = dhat::HeapStats::get().total_blocks;
    let out = f();
    (out, dhat::HeapStats::get().total_blocks - before)
}

/// Simulated captures of `scene` and their calibration, if the scene has one.
fn captures(scene: Scene, count: usize, name: &str) -> Result<(Vec<GrayImage>, Option<Calibration>), Box<dyn Error>> {
    let out: PathBuf = std::env::temp_dir().join(format!("weldsight-alloc-{name}-{}", std::process::id()));
    let req = SimRequest { scene, count, seed: 5, shift: 0, out: out.clone(), without: Default::default() };
    let summary = simulate(&req)?;
    let mut images = Vec::new();
    for path in &summary.captures {
        images.push(load_capture(path)?.image);
    }
    let cal = load_calibration(&out.join(data::sim::CALIBRATION_FILE)).ok();
    let _ = std::fs::remove_dir_all(&out);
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

    for method in [BeadMethod::Robust, BeadMethod::Derivative] {
        let p = BeadParams { method, ..BeadParams::default() };
        let mut scratch = BeadScratch::new();
        // Warm-up: the buffers grow to the largest frame's needs.
        let first: Vec<_> = beads.iter().map(|img| measure_bead(img, &bead_geo, &p, &mut scratch)).collect();
        assert!(first.iter().filter(|m| m.is_ok()).count() >= 5, "{method:?}: too few beads measured");
        for (img, want) in beads.iter().zip(&first) {
            let (got, n) = allocations(|| measure_bead(img, &bead_geo, &p, &mut scratch));
            let (Ok(got), Ok(want)) = (&got, want) else { continue };
            assert_eq!(got, want, "{method:?}: a second pass measured differently");
            // A measurement carries its stripe gaps: one vector where there are any.
            let gaps = u64::from(!got.gaps.is_empty());
            assert_eq!(n, gaps, "bead {method:?}: {n} allocations in one frame ({got:?})");
        }
    }

    let p = JointParams::default();
    let mut scratch = JointScratch::new();
    let first: Vec<_> = joints.iter().map(|img| measure_joint(img, &joint_geo, &p, &mut scratch)).collect();
    assert!(first.iter().filter(|m| m.is_ok()).count() >= 5, "too few joints measured");
    for (img, want) in joints.iter().zip(&first) {
        let (got, n) = allocations(|| measure_joint(img, &joint_geo, &p, &mut scratch));
        let (Ok(got), Ok(want)) = (&got, want) else { continue };
        assert_eq!(got, want, "joint: a second pass measured differently");
        let gaps = u64::from(!got.gaps.is_empty());
        assert_eq!(n, gaps, "joint: {n} allocations in one frame ({got:?})");
    }

    // The narrow-butt stream alternates USLS and cross-laser frames.
    let usls: Vec<_> = narrow.iter().step_by(2).collect();
    let laser: Vec<_> = narrow.iter().skip(1).step_by(2).collect();
    for method in [GrooveMethod::Robust, GrooveMethod::Paper] {
        let mut tracker = GrooveTracker::new(GrooveParams { method, ..GrooveParams::default() })?;
        let mut groove = Groove::default();
        let warm = (0..2).flat_map(|_| &usls).filter(|img| tracker.detect(img, &mut groove).is_ok()).count();
        assert!(warm >= 5, "groove {method:?}: too few grooves found ({warm} of {})", 2 * usls.len());
        for img in &usls {
            let (r, n) = allocations(|| tracker.detect(img, &mut groove));
            if r.is_ok() {
                assert_eq!(n, 0, "groove {method:?}: {n} allocations in one frame");
            }
        }
    }
    let rays = RayTable::new(&narrow_cal.camera)?;
    let (lp, mut ls, mut lo) = (CrossLaserParams::default(), CrossLaserScratch::new(), CrossLaser::default());
    let plane = |img: &GrayImage, ls: &mut CrossLaserScratch, lo: &mut CrossLaser| {
        measure_cross_laser(img, &narrow_cal.laser_planes, &rays, &lp, None, ls, lo)
    };
    let warm = laser.iter().filter(|img| plane(img, &mut ls, &mut lo).is_ok()).count();
    assert!(warm >= 2, "cross laser: too few planes found ({warm} of {})", laser.len());
    for img in &laser {
        let (r, n) = allocations(|| plane(img, &mut ls, &mut lo));
        if r.is_ok() {
            assert_eq!(n, 0, "cross laser: {n} allocations in one frame");
        }
    }

    let np = NuggetParams::default();
    let mut ns = NuggetScratch::new();
    let warm = spots.iter().filter(|img| measure_nugget(img, &np, &mut ns).is_ok()).count();
    assert!(warm >= 5, "nugget: too few nuggets measured ({warm} of {})", spots.len());
    for img in &spots {
        let (r, n) = allocations(|| measure_nugget(img, &np, &mut ns));
        if r.is_ok() {
            assert_eq!(n, 0, "nugget: {n} allocations in one frame");
        }
    }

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
