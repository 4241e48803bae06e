//! Multi-pass bead borders end to end: simulated strobed streams, the
//! tracker, and the floors (shift 0: 3-D error ≤ 0.15 mm max and
//! ≤ 0.05 mm median, recall ≥ 99 %, false borders ≤ 1 %), plus bad inputs
//! (a missing light, frames of another size, an arc saturating half the
//! image) through the command line with its exit status.

use std::error::Error;
use std::path::{Path, PathBuf};

use data::sim::{Scene, SimRequest, simulate};
use features::multipass::{MultipassMethod, MultipassParams};
use infer::evaluate::multipass::{BorderScore, MATCH_PX};
use infer::multipass::track_dir;
use serde_json::Value;

mod common;

type R = common::TestResult;

fn scratch(tag: &str) -> PathBuf {
    std::env::temp_dir().join(format!("weldsight-mp-{tag}-{}", std::process::id()))
}

fn stream(tag: &str, seed: u64, shift: u8, frames: usize) -> std::result::Result<PathBuf, Box<dyn Error>> {
    let out = scratch(tag);
    let _ = std::fs::remove_dir_all(&out);
    simulate(&SimRequest {
        scene: Scene::Multipass,
        count: frames,
        seed,
        shift,
        out: out.clone(),
        without: Default::default(),
    })?;
    Ok(out)
}

#[derive(Default, Debug)]
struct Score {
    truth: usize,
    detected: usize,
    matched: usize,
    errors: Vec<f64>,
}

fn score(dir: &Path, method: MultipassMethod, s: &mut Score) -> R {
    score_sets(dir, method, s, true)
}

/// As [`score`], counting a failed set's truth borders as missed.
fn score_lenient(dir: &Path, method: MultipassMethod, s: &mut Score) -> R {
    score_sets(dir, method, s, false)
}

fn score_sets(dir: &Path, method: MultipassMethod, s: &mut Score, strict: bool) -> R {
    let params = MultipassParams { method, ..Default::default() };
    let records = track_dir(dir, None, params)?;
    for r in &records {
        assert!(!strict || r.is_ok(), "{}: {:?}", r.capture(), r.error());
    }
    let b = BorderScore::of(&records)?;
    s.truth += b.truth;
    s.detected += b.detected;
    s.matched += b.matched;
    s.errors.extend(b.errors_mm);
    Ok(())
}

fn summary(s: &mut Score) -> (f64, f64, f64, f64) {
    s.errors.sort_by(f64::total_cmp);
    let median = s.errors.get(s.errors.len() / 2).copied().unwrap_or(f64::INFINITY);
    let max = s.errors.last().copied().unwrap_or(f64::INFINITY);
    let recall = s.matched as f64 / s.truth.max(1) as f64;
    let false_rate = (s.detected - s.matched) as f64 / s.detected.max(1) as f64;
    (median, max, recall, false_rate)
}

#[test]
fn shift0_streams_meet_the_floors() -> R {
    let mut s = Score::default();
    for seed in 0..3u64 {
        let dir = stream(&format!("acc{seed}"), 700 + seed, 0, 15)?;
        score(&dir, MultipassMethod::Robust, &mut s)?;
        let _ = std::fs::remove_dir_all(&dir);
    }
    let (median, max, recall, false_rate) = summary(&mut s);
    eprintln!(
        "shift 0 robust: {} borders, median {median:.4} mm, max {max:.4} mm, recall {recall:.4}, false {false_rate:.4}",
        s.truth
    );
    assert!(s.truth >= 30, "too few borders: {}", s.truth);
    assert!(median <= 0.05 && max <= 0.15, "median {median} max {max}");
    assert!(recall >= 0.99 && false_rate <= 0.01, "recall {recall} false {false_rate}");
    Ok(())
}

fn weldsight(args: &[&str]) -> std::io::Result<std::process::Output> {
    common::weldsight().args(args).output()
}

#[test]
fn bad_inputs_give_error_records_and_status_1() -> R {
    let dir = stream("bad", 11, 0, 15)?;
    let calib = dir.join("calib.toml");
    let (d, c) = (dir.to_string_lossy().into_owned(), calib.to_string_lossy().into_owned());
    let good = weldsight(&["track", "multipass", "--calib", &c, &d, "--format", "json"])?;
    assert_eq!(good.status.code(), Some(0), "{}", String::from_utf8_lossy(&good.stderr));
    assert_eq!(String::from_utf8(good.stdout)?.lines().count(), 3);
    // Sets close at frames 8, 11 and 14. Frame 9 (dls-left, in the sets
    // closing at 11 and 14) of another size; frame 13 (dls-right, only in the
    // set closing at 14) missing.
    let small = image::GrayImage::new(800, 600);
    small.save(dir.join("mp_00009.png"))?;
    std::fs::remove_file(dir.join("mp_00013.png"))?;
    let out = weldsight(&["track", "multipass", "--calib", &c, &d, "--format", "json"])?;
    assert_eq!(out.status.code(), Some(1));
    let text = String::from_utf8(out.stdout)?;
    let lines: Vec<Value> = text.lines().map(serde_json::from_str).collect::<std::result::Result<_, _>>()?;
    assert_eq!(lines.len(), 3, "{text}");
    assert_eq!(lines[0]["ok"], true);
    let e1 = lines[1]["error"].as_str().ok_or("error 1")?;
    assert!(e1.contains("800x600") && e1.contains("1600x1200"), "{e1}");
    let e2 = lines[2]["error"].as_str().ok_or("error 2")?;
    assert!(e2.contains("missing dls-right"), "{e2}");
    let _ = std::fs::remove_dir_all(&dir);
    Ok(())
}

#[test]
fn an_arc_saturating_half_the_image_is_refused() -> R {
    let dir = stream("arc", 12, 0, 9)?;
    // The arc floods the left half of every frame of the last set's history.
    for j in 0..9 {
        let p = dir.join(format!("mp_{j:05}.png"));
        let mut img = image::open(&p)?.to_luma8();
        let w = img.width();
        for (x, _, px) in img.enumerate_pixels_mut() {
            if x < w / 2 + 20 {
                px.0[0] = 255;
            }
        }
        img.save(&p)?;
    }
    let records = track_dir(&dir, Some(&dir.join("calib.toml")), MultipassParams::default())?;
    assert_eq!(records.len(), 1);
    let e = records[0].error().ok_or("expected an error")?;
    assert!(e.contains("saturated"), "{e}");
    let _ = std::fs::remove_dir_all(&dir);
    Ok(())
}

/// Not a floor: prints the README's figures (shift 0 and 1, both methods).
#[test]
#[ignore = "report figures: cargo test --profile fasttest --test multipass -- --ignored --nocapture"]
fn report_figures() -> R {
    for (shift, seeds) in [(0u8, 700..704u64), (1, 800..802)] {
        let dirs: Vec<PathBuf> = seeds
            .map(|seed| stream(&format!("rep{shift}-{seed}"), seed, shift, 15))
            .collect::<std::result::Result<_, _>>()?;
        for (method, name) in [(MultipassMethod::Robust, "robust"), (MultipassMethod::Paper, "paper")] {
            let mut s = Score::default();
            for dir in &dirs {
                score_lenient(dir, method, &mut s)?;
            }
            let (median, max, recall, false_rate) = summary(&mut s);
            eprintln!(
                "shift {shift} {name}: {} borders, median {median:.4} mm, max {max:.4} mm, recall {recall:.4}, false {false_rate:.4}",
                s.truth
            );
        }
        for dir in &dirs {
            let _ = std::fs::remove_dir_all(dir);
        }
    }
    Ok(())
}

/// Not a floor: how well the texture maps of §1 separate the borders,
/// against the fusion method's directional curve (README's table).
#[test]
#[ignore = "report figures: cargo test --profile fasttest --test multipass texture -- --ignored --nocapture"]
fn texture_comparison() -> R {
    use features::multipass::{Borders, FrameSet, MultipassDetector};
    use features::texture::{glcm_maps, hu_first_map, separation};
    const STEP: usize = 8;
    let mut sums = [0.0f64; 5];
    let mut n = 0usize;
    for seed in 700..704u64 {
        let dir = stream(&format!("tex{seed}"), seed, 0, 9)?;
        let f: Vec<_> = (0..9)
            .map(|j| data::capture::load_capture(&dir.join(format!("mp_{j:05}.png"))).map(|c| c.image))
            .collect::<std::result::Result<_, _>>()?;
        let cal = data::calib::load_calibration(&dir.join("calib.toml"))?;
        let mut det = MultipassDetector::new(&cal, MultipassParams::default())?;
        let set = FrameSet { l1: [&f[0], &f[3], &f[6]], l2: [&f[1], &f[4], &f[7]], l3: [&f[2], &f[5], &f[8]] };
        let mut out = Borders::default();
        det.detect(&set, &mut out)?;
        let side: Value = serde_json::from_str(&std::fs::read_to_string(dir.join("mp_00008.json"))?)?;
        let tu: Vec<f64> =
            side["truth"]["borders_u_px"].as_array().ok_or("truth")?.iter().filter_map(Value::as_f64).collect();
        let (lo, hi) = (tu.first().copied().unwrap_or(0.0) - 80.0, tu.last().copied().unwrap_or(0.0) + 80.0);
        let (w, h) = det.size();
        let f8: Vec<Vec<u8>> = f.iter().map(|g| g.to_u8()).collect();
        let fr = |i: usize| features::multipass::Frame8 { width: w, height: h, data: &f8[i] };
        let set8 = features::multipass::FrameSet8 {
            l1: [fr(0), fr(3), fr(6)],
            l2: [fr(1), fr(4), fr(7)],
            l3: [fr(2), fr(5), fr(8)],
        };
        let mut den: [Vec<u8>; 3] = Default::default();
        det.step_denoise(&set8, &mut den)?;
        let l1: Vec<u16> = den[0].iter().map(|&p| u16::from(p) * 257).collect();
        let [energy, entropy] = glcm_maps(&l1, w, h, 31, STEP, 8)?;
        let hu = hu_first_map(&l1, w, h, 31, STEP)?;
        let grid: Vec<f64> = tu.iter().map(|u| u / STEP as f64).collect();
        let range = ((lo / STEP as f64).max(0.0) as usize, (hi / STEP as f64) as usize);
        let (curve, _) = det.curves();
        let seps = [
            separation(&energy.column_profile(), &grid, 1.0, range),
            separation(&entropy.column_profile(), &grid, 1.0, range),
            separation(&hu.column_profile(), &grid, 1.0, range),
            separation(curve, &tu, 8.0, (lo.max(0.0) as usize, hi as usize)),
        ];
        let found = tu.iter().filter(|u| out.u_px.iter().any(|d| (d - *u).abs() < MATCH_PX)).count();
        for (s, v) in sums.iter_mut().zip(seps) {
            *s += v;
        }
        sums[4] += found as f64 / tu.len().max(1) as f64;
        n += 1;
        let _ = std::fs::remove_dir_all(&dir);
    }
    let m = |i: usize| sums[i] / n as f64;
    eprintln!(
        "separation at the borders (mean of {n} sets): energy {:.2}, entropy {:.2}, Hu phi1 {:.2}, directional curve {:.2}; fusion recall {:.3}",
        m(0),
        m(1),
        m(2),
        m(3),
        m(4)
    );
    Ok(())
}

/// Sets `sequence` of one frame's sidecar to `seq`.
fn set_sequence(sidecar: &Path, seq: u64) -> R {
    let mut v: Value = serde_json::from_str(&std::fs::read_to_string(sidecar)?)?;
    v["sequence"] = Value::from(seq);
    std::fs::write(sidecar, serde_json::to_string_pretty(&v)?)?;
    Ok(())
}

#[test]
fn two_frames_with_one_sequence_number_are_an_error_not_a_silent_order() -> R {
    let dir = stream("dupseq", 9, 0, 12)?;
    // Frame 4 claims frame 3's number.
    set_sequence(&dir.join("mp_00004.json"), 3)?;
    let records = track_dir(&dir, None, MultipassParams::default())?;
    let dup: Vec<_> = records.iter().filter(|r| r.error().is_some_and(|e| e.contains("sequence 3 is also"))).collect();
    assert_eq!(dup.len(), 1, "{:?}", records.iter().map(|r| (r.capture(), r.error())).collect::<Vec<_>>());
    let e = dup[0].error().unwrap_or_default();
    assert!(dup[0].capture().ends_with("mp_00004.png") && e.contains("mp_00003.png"), "{}: {e}", dup[0].capture());
    let _ = std::fs::remove_dir_all(&dir);
    Ok(())
}
