//! `weldsight train spot`, `infer spot`, `evaluate spot` and the spot-weld
//! part of the demo: argument handling around [`train::spot`] and
//! [`infer::spot`].

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

use anyhow::{Context, Result, bail};
use data::sim::nugget::NuggetCamera;
use data::sim::{Scene, SimRequest, simulate};
use features::nugget::NuggetParams;
use infer::record::Format;
use infer::spot::{SPOT_COLUMNS, SpotStation, load_model};
use train::spot::{Confusion, default_params, extract_dir, label_noise_curve, salt_pepper_curve, train_rows, usable};
use train::spot_report::SpotReport;

/// Label-noise levels of the evaluation.
pub const LABEL_NOISE: [f64; 4] = [0.0, 0.05, 0.1, 0.2];
/// Salt-and-pepper densities of the evaluation.
pub const SALT_PEPPER: [f64; 4] = [0.0, 0.01, 0.02, 0.05];

/// Trains the ensemble on a directory and writes the model file.
pub fn train_spot(data: &Path, out: &Path, quiet: bool) -> Result<ExitCode> {
    let t = Instant::now();
    let samples = extract_dir(data, &NuggetParams::default(), None)?;
    let failed: Vec<_> =
        samples.iter().filter_map(|s| s.features.as_ref().err().map(|e| (s.path.clone(), e.clone()))).collect();
    let (x, y) = usable(&samples);
    if x.is_empty() {
        bail!("{}: no capture gave features; expected nugget captures", data.display());
    }
    let t_train = Instant::now();
    let model = train_rows(&x, &y, &default_params())?;
    let train_s = t_train.elapsed().as_secs_f64();
    let text = model.to_json()?;
    data::write_atomic(out, text.as_bytes()).with_context(|| format!("cannot write the model {}", out.display()))?;
    let mut o = std::io::stdout().lock();
    for (p, e) in &failed {
        writeln!(o, "skipped {}: {e}", p.display())?;
    }
    if !quiet {
        writeln!(
            o,
            "trained on {} captures ({} skipped) in {:.2} s (SMO {:.2} s); model {} (data hash {})",
            x.len(),
            failed.len(),
            t.elapsed().as_secs_f64(),
            train_s,
            out.display(),
            model.data_hash
        )?;
    }
    Ok(ExitCode::SUCCESS)
}

/// Classifies captures (files or directories).
pub fn infer_spot(model: &Path, inputs: &[PathBuf], format: Format) -> Result<ExitCode> {
    let m = load_model(model)?;
    let mut station = SpotStation::new(m, NuggetParams::default())?;
    crate::cli::emit(crate::cli::expand_inputs(inputs), format, SPOT_COLUMNS, |p| station.classify(p))
}

/// Evaluates a model on a directory; with a training directory, also the
/// plain SVM and the noise curves. Writes the HTML report when asked.
pub fn evaluate_spot(
    model: &Path,
    data: &Path,
    train_dir: Option<&Path>,
    report: Option<&Path>,
    seed: u64,
) -> Result<SpotReport> {
    let m = load_model(model)?;
    let nugget = NuggetParams::default();
    let samples = extract_dir(data, &nugget, None)?;
    let failed = samples.iter().filter(|s| s.features.is_err()).count();
    let (x, y) = usable(&samples);
    let confusion = Confusion::of(&m, &x, &y)?;
    let mut r = SpotReport {
        data: data.display().to_string(),
        model: model.display().to_string(),
        captures: (samples.len(), failed),
        confusion,
        plain: None,
        label_noise: Vec::new(),
        salt_pepper: Vec::new(),
    };
    if let Some(td) = train_dir {
        let (xt, yt) = usable(&extract_dir(td, &nugget, None)?);
        let params = m.params;
        let plain = models::fsvm::FsvmParams { membership: models::fsvm::Membership::None, ..params };
        r.plain = Some(Confusion::of(&train_rows(&xt, &yt, &plain)?, &x, &y)?);
        r.label_noise = label_noise_curve((&xt, &yt), (&x, &y), &LABEL_NOISE, &params, seed)?;
        r.salt_pepper = salt_pepper_curve(td, data, &SALT_PEPPER, &nugget, &params, seed)?;
    }
    if let Some(p) = report {
        data::write_atomic(p, r.html().as_bytes())
            .with_context(|| format!("cannot write the report {}", p.display()))?;
    }
    Ok(r)
}

/// The summary lines of an evaluation.
pub fn summary(r: &SpotReport) -> String {
    let mut s = format!(
        "spot welds in {}: {} captures, {} without features, accuracy {:.2} %\n",
        r.data,
        r.captures.0,
        r.captures.1,
        100.0 * r.confusion.accuracy()
    );
    if let Some(p) = &r.plain {
        s.push_str(&format!("  plain SVM on the same data: {:.2} %\n", 100.0 * p.accuracy()));
    }
    for (name, pts) in [("label noise", &r.label_noise), ("salt-and-pepper", &r.salt_pepper)] {
        for p in pts.iter() {
            s.push_str(&format!(
                "  {name} {:>4.0} %: FSVM {:.2} %, plain SVM {:.2} %\n",
                100.0 * p.level,
                100.0 * p.fsvm,
                100.0 * p.svm
            ));
        }
    }
    s
}

/// The demo's spot-weld part: simulate a training set (4 × `count`, at least
/// 28) and test sets at shift 0 and 1 (2 × `count`, at least 14), train,
/// evaluate with the report.
pub fn demo_spot(out_dir: &Path, count: usize, seed: u64, out: &mut dyn Write) -> Result<()> {
    let n_train = (4 * count).max(28);
    let n_test = (2 * count).max(14);
    let sets = [
        ("nugget-train", n_train, 0u8, seed),
        ("nugget-test-shift0", n_test, 0, seed + 1),
        ("nugget-test-shift1", n_test, 1, seed + 2),
    ];
    for (name, n, shift, s) in sets {
        let dir = out_dir.join(name);
        let req = SimRequest {
            scene: Scene::Nugget(NuggetCamera::Vga),
            count: n,
            seed: s,
            shift,
            out: dir.clone(),
            without: Default::default(),
        };
        simulate(&req).with_context(|| format!("simulating {}", dir.display()))?;
        writeln!(out, "== {name}: {n} simulated nugget captures in {}", dir.display())?;
    }
    let model = out_dir.join("spot-model.json");
    train_spot(&out_dir.join("nugget-train"), &model, true)?;
    writeln!(out, "trained the spot-weld ensemble: {}", model.display())?;
    let report = out_dir.join("spot-report.html");
    let r = evaluate_spot(
        &model,
        &out_dir.join("nugget-test-shift0"),
        Some(&out_dir.join("nugget-train")),
        Some(&report),
        seed,
    )?;
    write!(out, "{}", summary(&r))?;
    let r1 = evaluate_spot(&model, &out_dir.join("nugget-test-shift1"), None, None, seed)?;
    write!(out, "{}", summary(&r1))?;
    writeln!(out, "report: {}", report.display())?;
    Ok(())
}
