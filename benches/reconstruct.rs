//! Weld reconstruction speed on a simulated seam (`data::sim::seam`, seed 1,
//! 400 profiles of about 480 points, curved, pose noise): the whole
//! reconstruction of the buffer as `reconstruct weld` runs it after reading
//! the files, with each profile's segmentation (`features::profile`,
//! robust) and without it (the segmentations computed beforehand: the
//! mapping into the base frame and the robust smoothing along the seam),
//! and with the buffer segmented on every core (`segment_buffer`, as
//! `reconstruct weld` runs it).
//! Throughput is per profile: divide a median by 400 for the time per
//! profile.

use std::hint::black_box;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use data::sim::seam::{SEAM_CALIB_FILE, SeamRequest, simulate_seam};
use features::calib::Pose;
use features::profile::segment_profile;
use infer::motion::reconstruct::{load_profile, profile_csvs};
use motion::reconstruct::{Mount, ReconstructParams, Reconstructor, segment_buffer};

/// Profiles along the benchmarked seam.
const PROFILES: usize = 400;

fn bench(c: &mut Criterion) {
    let dir = std::env::temp_dir().join(format!("weldsight-bench-reconstruct-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let req = SeamRequest { count: PROFILES, seed: 1, shift: 0, curved: true, pose_noise: true, out: dir.clone() };
    if let Err(e) = simulate_seam(&req) {
        eprintln!("reconstruct bench: simulating: {e}");
        return;
    }
    let Ok(cal) = data::calib::load_calibration(&dir.join(SEAM_CALIB_FILE)) else { return };
    let (Some(he), Ok(plane)) = (cal.tool_from_camera.as_ref(), cal.main_plane()) else { return };
    let Ok(mount) = Mount::new(&Pose::from_rigid(he), plane) else { return };
    let Ok(csvs) = profile_csvs(&dir) else { return };
    let files: Vec<_> = csvs.iter().filter_map(|p| load_profile(p).ok()).collect();
    let inputs: Vec<(Vec<Option<[f64; 2]>>, Pose)> =
        files.iter().filter_map(|f| f.robot_pose.map(|p| (f.points.clone(), p))).collect();
    let params = ReconstructParams::default();
    let segs: Vec<_> = inputs
        .iter()
        .filter_map(|(pts, pose)| segment_profile(pts, &params.segmentation).ok().map(|s| (s, *pose)))
        .collect();
    let mut g = c.benchmark_group("reconstruct");
    g.throughput(Throughput::Elements(inputs.len() as u64));
    g.bench_function("400 profiles, with segmentation", |b| {
        b.iter(|| {
            let Ok(mut rec) = Reconstructor::new(params, mount) else { return };
            for (pts, pose) in &inputs {
                let _ = rec.push(black_box(pts), pose);
            }
            black_box(rec.finish().ok());
        });
    });
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
    let buffer: Vec<&[Option<[f64; 2]>]> = inputs.iter().map(|(p, _)| p.as_slice()).collect();
    g.bench_function(format!("400 profiles, with segmentation on {threads} threads"), |b| {
        b.iter(|| {
            let Ok(mut rec) = Reconstructor::new(params, mount) else { return };
            let out = segment_buffer(black_box(&buffer), &params.segmentation, threads);
            for (seg, (_, pose)) in out.iter().zip(&inputs) {
                let _ = rec.push_segmented(seg.as_ref(), pose);
            }
            black_box(rec.finish().ok());
        });
    });
    g.throughput(Throughput::Elements(segs.len() as u64));
    g.bench_function("400 profiles, segmentation excluded", |b| {
        b.iter(|| {
            let Ok(mut rec) = Reconstructor::new(params, mount) else { return };
            for (seg, pose) in &segs {
                let _ = rec.push_segmentation(black_box(seg), pose);
            }
            black_box(rec.finish().ok());
        });
    });
    g.finish();
    let _ = std::fs::remove_dir_all(&dir);
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(10);
    targets = bench
}
criterion_main!(benches);
