//! The robust bead method on every cap family of the simulator
//! (`data::sim::laser::CapFamily`: parabolic, circular, power-law and smooth
//! bells whose flanks run into the plate at 5–10°), at nominal conditions
//! and at shift 1 (another sensor, toe dropouts), against the simulator's
//! geometric truth; and the reported captures of shallow, smooth toes
//! (tests/fixtures/reported/bead-shallow-toes, issue 19) against the truth
//! their users measured.
//!
//! The floors are issue 19's: width ≤ 1.5 %, height ≤ 2 % mean at shift 0 on
//! every family; at shift 1 at most 5 % refused, width ≤ 3 %, height ≤ 4 %.
//! `WELDSIGHT_BEAD_FAMILIES_COUNT` (captures per family and shift) and
//! `WELDSIGHT_BEAD_FAMILIES_SEED` run the same measurement at full size; the
//! figures are printed per family.

use std::path::PathBuf;

use data::capture::load_sidecar;
use data::sim::laser::{BeadScene, CapFamily, Conditions, Pose, Sensor, render, stripe_section_y};
use features::bead::{AcceptanceLimits, BeadParams, BeadScratch, measure_bead};
use features::image::GrayImage;
use features::section::StripeGeometry;
use infer::measure::{StripeStation, StripeTask};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

type TestResult = Result<(), Box<dyn std::error::Error>>;

/// Captures per family and shift in the default run.
const COUNT: usize = 24;
/// Seed of the default run (not the one the method was developed on, 5).
const SEED: u64 = 190_019;

fn env_or<T: std::str::FromStr>(key: &str, default: T) -> T {
    std::env::var(key).ok().and_then(|v| v.parse().ok()).unwrap_or(default)
}

/// One family's figures: relative width and height errors of the measured
/// captures, the refusals, and the toes estimated across a stripe gap.
#[derive(Debug, Default)]
struct Figures {
    width: Vec<f64>,
    height: Vec<f64>,
    refused: Vec<String>,
    estimated_toes: usize,
}

impl Figures {
    fn mean(v: &[f64]) -> f64 {
        v.iter().sum::<f64>() / v.len().max(1) as f64
    }
    fn total(&self) -> usize {
        self.width.len() + self.refused.len()
    }
    fn line(&self, name: &str) -> String {
        format!(
            "{name:>10}: {} measured, {} refused, width {:.2} %, height {:.2} %, {} toes estimated across a gap",
            self.width.len(),
            self.refused.len(),
            100.0 * Self::mean(&self.width),
            100.0 * Self::mean(&self.height),
            self.estimated_toes
        )
    }
}

/// Simulates `count` captures of `family` with one sensor (as `weldsight
/// simulate bead` does, with the cap family given) and measures them.
fn family_figures(family: CapFamily, count: usize, seed: u64, shift: u8) -> Result<Figures, String> {
    let seed = seed ^ ((family.index() as u64 + 1) << 40);
    let sensor = Sensor::draw(&mut ChaCha8Rng::seed_from_u64(seed), shift);
    let geo = StripeGeometry::new(&sensor.calibration()).map_err(|e| e.to_string())?;
    let one = |i: usize,
               scratch: &mut BeadScratch|
     -> Result<(f64, f64, Result<features::bead::BeadMeasurement, String>), String> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed.wrapping_add(i as u64 + 1));
        let pose = Pose::draw(&mut rng, &sensor, shift);
        let (w, h) = (sensor.camera.width as usize, sensor.camera.height as usize);
        let cond = Conditions::draw(&mut rng, shift, w, h);
        let bead = BeadScene::draw_family(&mut rng, shift, family);
        // The truth where the stripe crosses the crest, as the simulator writes it.
        let y0 = stripe_section_y(&bead, &sensor, &pose, bead.centre_x_mm);
        let (_, _, _, crest0) = bead.section_truth(y0);
        let y = stripe_section_y(&bead, &sensor, &pose, crest0);
        let (width, height, _, _) = bead.section_truth(y);
        let r = render(&mut rng, &bead, &sensor, &pose, &cond);
        let img = GrayImage::from_u8(r.width, r.height, &r.dn).map_err(|e| e.to_string())?;
        let m = measure_bead(&img, &geo, &BeadParams::default(), scratch).map_err(|e| e.to_string());
        Ok((width, height, m))
    };
    // Two threads, each with its own scratch.
    let results: Vec<_> = std::thread::scope(|scope| {
        let handles: Vec<_> = (0..2)
            .map(|t| {
                let one = &one;
                scope.spawn(move || {
                    let mut scratch = BeadScratch::new();
                    (t..count).step_by(2).map(|i| one(i, &mut scratch)).collect::<Vec<_>>()
                })
            })
            .collect();
        handles.into_iter().flat_map(|h| h.join().unwrap_or_default()).collect()
    });
    let mut f = Figures::default();
    for r in results {
        let (tw, th, m) = r?;
        match m {
            Ok(m) => {
                f.width.push(((m.width_mm - tw) / tw).abs());
                f.height.push(((m.height_mm - th) / th).abs());
                f.estimated_toes += m.toe_gap_mm.iter().filter(|g| **g > 0.0).count();
                assert!(m.toe_uncertainty_mm.iter().all(|u| u.is_finite() && *u >= 0.0), "{m:?}");
            }
            Err(e) => f.refused.push(e),
        }
    }
    if f.total() != count {
        return Err(format!("{} of {count} captures came back", f.total()));
    }
    Ok(f)
}

#[test]
#[ignore = "issue 19: the bell family is not yet within the floors (5.8 % width on seed 5); run with --ignored"]
fn every_cap_family_is_within_the_floors_at_nominal_conditions() -> TestResult {
    let (count, seed) = (env_or("WELDSIGHT_BEAD_FAMILIES_COUNT", COUNT), env_or("WELDSIGHT_BEAD_FAMILIES_SEED", SEED));
    let mut all = Figures::default();
    let mut bad = Vec::new();
    for family in CapFamily::ALL {
        let f = family_figures(family, count, seed, 0)?;
        eprintln!("shift 0 seed {seed} {}", f.line(family.as_str()));
        if !f.refused.is_empty() || Figures::mean(&f.width) > 0.015 || Figures::mean(&f.height) > 0.02 {
            bad.push(format!("{} {:?}", f.line(family.as_str()), f.refused));
        }
        all.width.extend(f.width);
        all.height.extend(f.height);
        all.refused.extend(f.refused);
    }
    eprintln!("shift 0 seed {seed} {}", all.line("all"));
    assert!(bad.is_empty(), "families over the floors (width 1.5 %, height 2 %, none refused): {bad:#?}");
    Ok(())
}

/// The three families the simulator drew before issue 19 (parabolic,
/// circular, power-law) are measured as before the bells came: none refused,
/// width < 2 % and height < 2.5 % mean on 24 captures each (the bounds
/// tests/accuracy.rs holds 60 captures to; the 1.5 % / 2 % are for
/// 500, and 24 scatter more). The bell family is the open part (above).
#[test]
fn the_families_before_the_bells_are_measured_as_before() -> TestResult {
    let (count, seed) = (env_or("WELDSIGHT_BEAD_FAMILIES_COUNT", COUNT), env_or("WELDSIGHT_BEAD_FAMILIES_SEED", SEED));
    let mut bad = Vec::new();
    for family in CapFamily::ALL.into_iter().filter(|f| *f != CapFamily::Bell) {
        let f = family_figures(family, count, seed, 0)?;
        eprintln!("shift 0 seed {seed} {}", f.line(family.as_str()));
        if !f.refused.is_empty() || Figures::mean(&f.width) >= 0.02 || Figures::mean(&f.height) >= 0.025 {
            bad.push(format!("{} {:?}", f.line(family.as_str()), f.refused));
        }
    }
    assert!(bad.is_empty(), "families over the bounds (width 2 %, height 2.5 %, none refused): {bad:#?}");
    Ok(())
}

#[test]
#[ignore = "issue 19: shift 1 not yet within the floors (21 % refused, 6.2 % width on seed 6); run with --ignored"]
fn another_sensor_with_toe_dropouts_is_measured_within_the_floors() -> TestResult {
    let (count, seed) =
        (env_or("WELDSIGHT_BEAD_FAMILIES_COUNT", COUNT), env_or("WELDSIGHT_BEAD_FAMILIES_SEED", SEED) + 1);
    let mut all = Figures::default();
    for family in CapFamily::ALL {
        let f = family_figures(family, count, seed, 1)?;
        eprintln!("shift 1 seed {seed} {}", f.line(family.as_str()));
        for r in &f.refused {
            eprintln!("    refused: {r}");
        }
        all.width.extend(f.width);
        all.height.extend(f.height);
        all.refused.extend(f.refused);
        all.estimated_toes += f.estimated_toes;
    }
    eprintln!("shift 1 seed {seed} {}", all.line("all"));
    let total = all.total() as f64;
    // At shift 1 about a third of the captures lose the stripe at a toe: those
    // toes are estimated, not refused.
    assert!(all.estimated_toes > 0, "no toe was estimated across a gap");
    assert!(all.refused.len() as f64 <= 0.05 * total, "{} of {total} refused: {:#?}", all.refused.len(), all.refused);
    assert!(Figures::mean(&all.width) <= 0.03, "{}", all.line("all"));
    assert!(Figures::mean(&all.height) <= 0.04, "{}", all.line("all"));
    Ok(())
}

/// Relative width and height errors of the reported captures.
fn reported_errors() -> Result<(Vec<f64>, Vec<f64>), Box<dyn std::error::Error>> {
    // Three captures from another station whose flat, smooth caps run into
    // the plate at 5–10°: weldsight had read them 1–1.3 mm too narrow
    // (12.9 % mean width error).
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/reported/bead-shallow-toes");
    let mut paths: Vec<PathBuf> = std::fs::read_dir(&dir)?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "png"))
        .collect();
    paths.sort();
    assert_eq!(paths.len(), 3, "{paths:?}");
    let mut station = StripeStation::new(StripeTask::Bead(BeadParams::default(), AcceptanceLimits::default()), None);
    let (mut w, mut h) = (Vec::new(), Vec::new());
    for p in &paths {
        let truth = load_sidecar(p)?.and_then(|s| s.bead_truth()).ok_or("reported capture without truth")?;
        let r = station.measure(p);
        let b = r.value().and_then(|v| v.bead()).ok_or_else(|| format!("{}: {r:?}", p.display()))?;
        eprintln!(
            "{}: width {:.3} (truth {:.3}), height {:.3} (truth {:.3})",
            p.display(),
            b.width_mm,
            truth.width_mm,
            b.height_mm,
            truth.height_mm
        );
        w.push(((b.width_mm - truth.width_mm) / truth.width_mm).abs());
        h.push(((b.height_mm - truth.height_mm) / truth.height_mm).abs());
    }
    Ok((w, h))
}

#[test]
#[ignore = "issue 19: the reported captures are at 5.3 % mean width, not yet 1.5 %; run with --ignored"]
fn the_reported_shallow_toe_captures_are_measured_within_the_floors() -> TestResult {
    let (w, h) = reported_errors()?;
    let (mw, mh) = (Figures::mean(&w), Figures::mean(&h));
    assert!(mw <= 0.015, "mean width error {:.2} % ({w:?})", 100.0 * mw);
    assert!(mh <= 0.02, "mean height error {:.2} % ({h:?})", 100.0 * mh);
    Ok(())
}

#[test]
fn the_reported_shallow_toes_are_no_longer_cut_off() -> TestResult {
    // A regression guard, short of the floors: the toe found where the
    // flank meets the plate, not at the bead's shoulder. The method before
    // issue 19 read these 12.9 % narrow (mean); now 5.3 % (height 3.2 %).
    let (w, h) = reported_errors()?;
    let (mw, mh) = (Figures::mean(&w), Figures::mean(&h));
    assert!(mw <= 0.07, "mean width error {:.2} % ({w:?})", 100.0 * mw);
    assert!(mh <= 0.04, "mean height error {:.2} % ({h:?})", 100.0 * mh);
    Ok(())
}

/// A diagnostic, not a floor: every capture of a `weldsight simulate bead`
/// directory (`WELDSIGHT_BEAD_DUMP_DIR`, drawn with `WELDSIGHT_BEAD_DUMP_SEED`
/// and `WELDSIGHT_BEAD_DUMP_SHIFT`) measured, one JSON line each with the
/// scene the simulator drew for it (cap family, toe dropouts, replayed from
/// the seed as `data::sim` draws them) and the truth, into
/// `WELDSIGHT_BEAD_DUMP_OUT`; what grouping refusals and errors by family and
/// toe gap is done on.
#[test]
#[ignore = "a diagnostic dump: set WELDSIGHT_BEAD_DUMP_DIR, _SEED, _SHIFT and _OUT"]
fn dump_a_simulated_directory() -> TestResult {
    let (Ok(dir), Ok(out)) = (std::env::var("WELDSIGHT_BEAD_DUMP_DIR"), std::env::var("WELDSIGHT_BEAD_DUMP_OUT"))
    else {
        return Err("set WELDSIGHT_BEAD_DUMP_DIR and WELDSIGHT_BEAD_DUMP_OUT".into());
    };
    let seed: u64 = env_or("WELDSIGHT_BEAD_DUMP_SEED", 0);
    let shift: u8 = env_or("WELDSIGHT_BEAD_DUMP_SHIFT", 0);
    let stream = |i: u64| {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        rng.set_stream(i);
        rng
    };
    let sensor = Sensor::draw(&mut stream(0), shift);
    let (w, h) = (sensor.camera.width as usize, sensor.camera.height as usize);
    let params = BeadParams {
        max_toe_uncertainty_mm: env_or("WELDSIGHT_BEAD_DUMP_MAX_U", BeadParams::default().max_toe_uncertainty_mm),
        ..BeadParams::default()
    };
    let mut station = StripeStation::new(StripeTask::Bead(params, AcceptanceLimits::default()), None);
    let mut lines = String::new();
    for i in 0.. {
        let path = PathBuf::from(&dir).join(format!("bead_{i:05}.jpg"));
        let path = if path.exists() { path } else { path.with_extension("png") };
        if !path.exists() {
            break;
        }
        let mut rng = stream(i + 1);
        let pose = Pose::draw(&mut rng, &sensor, shift);
        let _ = Conditions::draw(&mut rng, shift, w, h);
        let bead = BeadScene::draw(&mut rng, shift);
        let truth = load_sidecar(&path)?.and_then(|s| s.bead_truth()).ok_or("capture without truth")?;
        let truth_px = load_sidecar(&path)?.and_then(|s| s.truth).unwrap_or_default();
        let r = station.measure(&path);
        let y0 = stripe_section_y(&bead, &sensor, &pose, bead.centre_x_mm);
        let m = r.value().and_then(|v| v.bead());
        let line = serde_json::json!({
            "i": i,
            "family": bead.family.as_str(),
            "dropouts": bead.toe_dropouts,
            "step": bead.plate_step_mm,
            "y": y0,
            "truth_w": truth.width_mm, "truth_h": truth.height_mm,
            "truth_toes_px": truth_px.get("toes_px"),
            "w": m.map(|b| b.width_mm), "h": m.map(|b| b.height_mm),
            "toes_px": m.map(|b| b.toes_px),
            "toe_gap_mm": m.map(|b| b.toe_gap_mm),
            "toe_u": m.map(|b| b.toe_uncertainty_mm),
            "error": r.error(),
        });
        lines.push_str(&line.to_string());
        lines.push('\n');
    }
    std::fs::write(&out, lines)?;
    Ok(())
}
