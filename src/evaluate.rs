//! `weldsight evaluate measure`: measures every capture and profile of a
//! directory that carries truth, and summarises the errors.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::{Result, bail};
use data::capture::{Kind, is_image_path, load_sidecar};
use features::bead::{AcceptanceLimits, BeadMethod, BeadParams, verdict};
use features::butt_joint::JointParams;
use features::profile::{ProfileMethod, ProfileParams};
use infer::measure::{StripeStation, StripeTask, measure_profile};
use infer::record::Record;
use serde::Serialize;
use train::metrics::{Agreement, ErrorStats};

/// Which family of methods is evaluated.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum EvalMethod {
    /// weldsight's defaults.
    Robust,
    /// The papers' methods as written (second derivative; least-squares walk).
    Paper,
}

/// Errors of one family of results.
#[derive(Debug, Clone, Serialize)]
pub struct Section {
    /// What was measured (`bead`, `butt-joint`, `profile`).
    pub what: String,
    /// The method's name.
    pub method: String,
    /// Inputs measured.
    pub inputs: usize,
    /// Inputs that failed.
    pub failed: usize,
    /// Error statistics per quantity.
    pub quantities: Vec<(String, ErrorStats)>,
    /// Label agreement, when the result has a label.
    pub labels: Option<(String, Agreement)>,
    /// Median time of the method per input (µs).
    pub median_elapsed_us: Option<f64>,
    /// The first failures, `(input, error)`.
    pub failures: Vec<(String, String)>,
}

/// The summary of a directory.
#[derive(Debug, Clone, Serialize)]
pub struct Report {
    /// The directory.
    pub dir: PathBuf,
    /// Sections: stripe captures, then profiles.
    pub sections: Vec<Section>,
}

/// Failures listed in a section.
const LISTED_FAILURES: usize = 5;

impl Report {
    /// Inputs that failed, all sections.
    pub fn failed(&self) -> usize {
        self.sections.iter().map(|s| s.failed).sum()
    }

    /// The human-readable table.
    pub fn table(&self) -> String {
        let mut t = String::new();
        for s in &self.sections {
            let _ = writeln!(
                t,
                "{} [{}] in {}: {} inputs, {} failed{}",
                s.what,
                s.method,
                self.dir.display(),
                s.inputs,
                s.failed,
                s.median_elapsed_us.map_or(String::new(), |us| format!(", median {us:.0} µs each"))
            );
            let _ = writeln!(
                t,
                "  {:<16} {:>5} {:>9} {:>9} {:>9} {:>8} {:>8} {:>8} {:>9}",
                "quantity", "n", "mean|e|", "med|e|", "max|e|", "mean%", "med%", "max%", "bias"
            );
            for (name, q) in &s.quantities {
                let _ = writeln!(
                    t,
                    "  {:<16} {:>5} {:>9.4} {:>9.4} {:>9.4} {:>8.2} {:>8.2} {:>8.2} {:>+9.4}",
                    name,
                    q.n,
                    q.mean_abs,
                    q.median_abs,
                    q.max_abs,
                    100.0 * q.mean_rel,
                    100.0 * q.median_rel,
                    100.0 * q.max_rel,
                    q.bias
                );
            }
            if let Some((name, a)) = &s.labels {
                let _ = writeln!(t, "  {name}: {}/{} = {:.2} %", a.equal, a.n, 100.0 * a.fraction());
            }
            for (input, e) in &s.failures {
                let _ = writeln!(t, "  failed: {input}: {e}");
            }
        }
        t
    }
}

fn files(dir: &Path) -> Result<Vec<PathBuf>> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(dir)
        .map_err(|e| anyhow::anyhow!("cannot read {}: {e}", dir.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.is_file())
        .collect();
    v.sort();
    Ok(v)
}

fn median(mut v: Vec<f64>) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    v.get(v.len() / 2).copied()
}

fn section(
    what: &str,
    method: &str,
    records: &[Record],
    quantities: Vec<(String, ErrorStats)>,
    labels: Option<(String, Agreement)>,
) -> Section {
    let failures: Vec<(String, String)> =
        records.iter().filter_map(|r| r.error.as_ref().map(|e| (r.capture.clone(), e.clone()))).collect();
    Section {
        what: what.into(),
        method: method.into(),
        inputs: records.len(),
        failed: failures.len(),
        quantities,
        labels,
        median_elapsed_us: median(records.iter().filter_map(|r| r.number("elapsed_us")).collect()),
        failures: failures.into_iter().take(LISTED_FAILURES).collect(),
    }
}

fn stats(name: &str, pairs: &[(f64, f64)]) -> Option<(String, ErrorStats)> {
    ErrorStats::from_pairs(pairs).map(|s| (name.to_string(), s))
}

/// Measures and evaluates a directory with truth.
pub fn evaluate_dir(dir: &Path, method: EvalMethod) -> Result<Report> {
    let all = files(dir)?;
    let images: Vec<&PathBuf> = all.iter().filter(|p| is_image_path(p)).collect();
    let profiles: Vec<&PathBuf> = all
        .iter()
        .filter(|p| {
            p.extension().is_some_and(|e| e.eq_ignore_ascii_case("csv"))
                && p.file_stem().is_some_and(|s| s != "manifest")
        })
        .collect();
    let mut sections = Vec::new();
    // The kind of the stripe captures, from the first sidecar.
    let kind = images.iter().find_map(|p| load_sidecar(p).ok().flatten().map(|s| s.kind));
    match kind {
        Some(Kind::Bead) => sections.push(eval_beads(&images, method)),
        Some(Kind::ButtJoint) => sections.push(eval_joints(&images)),
        Some(other) => bail!("{}: captures of kind `{other}` have no measurement to evaluate yet", dir.display()),
        None if !images.is_empty() => bail!("{}: the captures have no sidecars with truth", dir.display()),
        None => {}
    }
    if !profiles.is_empty() {
        sections.push(eval_profiles(&profiles, method));
    }
    if sections.is_empty() {
        bail!("{}: no captures or profiles with truth", dir.display());
    }
    Ok(Report { dir: dir.to_path_buf(), sections })
}

fn eval_beads(images: &[&PathBuf], method: EvalMethod) -> Section {
    let (m, name) = match method {
        EvalMethod::Robust => (BeadMethod::Robust, "robust"),
        EvalMethod::Paper => (BeadMethod::Derivative, "derivative (paper)"),
    };
    let limits = AcceptanceLimits::default();
    let mut station =
        StripeStation::new(StripeTask::Bead(BeadParams { method: m, ..BeadParams::default() }, limits), None);
    let (mut w, mut h, mut v) = (Vec::new(), Vec::new(), Vec::new());
    let mut records = Vec::with_capacity(images.len());
    for p in images {
        let r = station.measure(p);
        if let (Some(t), Some(mw), Some(mh)) =
            (load_sidecar(p).ok().flatten().and_then(|s| s.bead_truth()), r.number("width_mm"), r.number("height_mm"))
        {
            w.push((mw, t.width_mm));
            h.push((mh, t.height_mm));
            v.push((verdict(mw, mh, &limits).0, verdict(t.width_mm, t.height_mm, &limits).0));
        }
        records.push(r);
    }
    let q = [stats("width_mm", &w), stats("height_mm", &h)].into_iter().flatten().collect();
    section("bead", name, &records, q, Some(("verdict agreement".into(), Agreement::from_pairs(&v))))
}

fn eval_joints(images: &[&PathBuf]) -> Section {
    let mut station = StripeStation::new(StripeTask::Joint(JointParams::default()), None);
    let (mut m, mut g, mut l) = (Vec::new(), Vec::new(), Vec::new());
    let mut records = Vec::with_capacity(images.len());
    for p in images {
        let r = station.measure(p);
        if let (Some(t), Some(mm), Some(mg), Some(label)) = (
            load_sidecar(p).ok().flatten().and_then(|s| s.joint_truth()),
            r.number("misalignment_mm"),
            r.number("gap_mm"),
            r.text("label"),
        ) {
            m.push((mm, t.misalignment_mm));
            g.push((mg, t.gap_mm));
            l.push((label.to_string(), t.label.clone()));
        }
        records.push(r);
    }
    let q = [stats("misalignment_mm", &m), stats("gap_mm", &g)].into_iter().flatten().collect();
    section("butt-joint", "geometric", &records, q, Some(("label accuracy".into(), Agreement::from_pairs(&l))))
}

fn eval_profiles(profiles: &[&PathBuf], method: EvalMethod) -> Section {
    let (m, name) = match method {
        EvalMethod::Robust => (ProfileMethod::Robust, "robust"),
        EvalMethod::Paper => (ProfileMethod::Paper, "least squares (paper)"),
    };
    let params = ProfileParams { method: m, ..ProfileParams::default() };
    let (mut w, mut h) = (Vec::new(), Vec::new());
    let mut records = Vec::with_capacity(profiles.len());
    for p in profiles {
        let r = measure_profile(p, &params);
        if let (Some(t), Some(mw), Some(mh)) =
            (load_sidecar(p).ok().flatten().and_then(|s| s.bead_truth()), r.number("width_mm"), r.number("height_mm"))
        {
            w.push((mw, t.width_mm));
            h.push((mh, t.height_mm));
        }
        records.push(r);
    }
    let q = [stats("width_mm", &w), stats("height_mm", &h)].into_iter().flatten().collect();
    section("profile", name, &records, q, None)
}
