//! The per-frame measuring paths do not allocate once their scratch buffers
//! are warm (the one allocation a result may make is the vector of its
//! stripe gaps, which the caller keeps): dhat's heap profiler, in testing mode, counts every allocation
//! while simulated captures are measured a second time. One test in this
//! file: the profiler's counts are process-wide.

use std::path::PathBuf;

use data::calib::load_calibration;
use data::capture::load_capture;
use data::sim::{Scene, SimRequest, simulate};
use features::bead::{BeadMethod, BeadParams, BeadScratch, measure_bead};
use features::butt_joint::{JointParams, JointScratch, measure_joint};
use features::image::GrayImage;
use features::section::StripeGeometry;

#[global_allocator]
static ALLOCATOR: dhat::Alloc = dhat::Alloc;

type TestResult = Result<(), Box<dyn std::error::Error>>;

/// Heap blocks allocated (reallocations included) while `f` runs.
fn allocations<T>(f: impl FnOnce() -> T) -> (T, u64) {
    let before = dhat::HeapStats::get().total_blocks;
    let out = f();
    (out, dhat::HeapStats::get().total_blocks - before)
}

/// Simulated captures of `scene` and their stripe geometry.
fn captures(
    scene: Scene,
    count: usize,
    name: &str,
) -> Result<(Vec<GrayImage>, StripeGeometry), Box<dyn std::error::Error>> {
    let out: PathBuf = std::env::temp_dir().join(format!("weldsight-alloc-{name}-{}", std::process::id()));
    let req = SimRequest { scene, count, seed: 5, shift: 0, out: out.clone(), without: Default::default() };
    let summary = simulate(&req)?;
    let mut images = Vec::new();
    for path in &summary.captures {
        images.push(load_capture(path)?.image);
    }
    let cal = load_calibration(&out.join(data::sim::CALIBRATION_FILE))?;
    let _ = std::fs::remove_dir_all(&out);
    Ok((images, StripeGeometry::new(&cal)?))
}

#[test]
fn bead_and_joint_measurement_do_not_allocate_per_frame() -> TestResult {
    // Made before the profiler starts: only the measuring is counted.
    let (beads, bead_geo) = captures(Scene::Bead, 6, "bead")?;
    let (joints, joint_geo) = captures(Scene::ButtJoint, 6, "joint")?;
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
            assert_eq!(n, gaps, "{method:?}: {n} allocations in one frame ({got:?})");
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
    Ok(())
}
