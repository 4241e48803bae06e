//! `weldsight evaluate measure`: measures every capture and profile of a
//! directory that carries truth (beads, butt joints, profiles), and
//! summarises the errors per quantity, the label or verdict agreement and
//! the method's median time.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use data::capture::{Kind, is_image_path, load_sidecar, load_truth};
use data::truth::{BeadTruth, JointTruth, Truth};
use features::bead::{AcceptanceLimits, BeadMethod, BeadParams, verdict};
use features::butt_joint::JointParams;
use features::profile::{ProfileMethod, ProfileParams};
use serde::Serialize;

use super::metrics::{Agreement, ErrorStats};
use crate::measure::{StripeStation, StripeTask, measure_profile};
use crate::progress::{NoProgress, Progress, Ticker};
use crate::record::Record;
use crate::{InferError, Result};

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
    /// Per quantity, each input's `(truth, measured)`, in input order: what
    /// the statistics were computed from, for the report's plots (not in
    /// the JSON summary).
    #[serde(skip)]
    pub pairs: Vec<QuantityPairs>,
    /// Label agreement, when the result has a label.
    pub labels: Option<(String, Agreement)>,
    /// Median time of the method per input (µs).
    pub median_elapsed_us: Option<f64>,
    /// The first failures, `(input, error)`.
    pub failures: Vec<(String, String)>,
}

/// One quantity's values per input that has both a measurement and truth
/// (finite ones: the pairs [`ErrorStats`] counts).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct QuantityPairs {
    /// The quantity, as in [`Section::quantities`] (`width_mm`).
    pub name: String,
    /// `(truth, measured)` per input.
    pub pairs: Vec<(f64, f64)>,
}

impl QuantityPairs {
    /// The signed errors `measured − truth`, in input order.
    pub fn errors(&self) -> Vec<f64> {
        self.pairs.iter().map(|(t, m)| m - t).collect()
    }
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
        .map_err(|source| InferError::Data(data::DataError::Io { path: dir.to_path_buf(), source }))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.is_file())
        .collect();
    v.sort();
    Ok(v)
}

fn section<T: Serialize>(
    what: &str,
    method: &str,
    records: &[Record<T>],
    elapsed_us: impl Fn(&T) -> u64,
    measured: &[(&str, &[(f64, f64)])],
    labels: Option<(String, Agreement)>,
) -> Section {
    let quantities =
        measured.iter().filter_map(|(name, mt)| ErrorStats::from_pairs(mt).map(|s| (name.to_string(), s))).collect();
    let pairs = measured
        .iter()
        .map(|(name, mt)| QuantityPairs {
            name: name.to_string(),
            pairs: mt.iter().filter(|(m, t)| m.is_finite() && t.is_finite()).map(|&(m, t)| (t, m)).collect(),
        })
        .collect();
    let failures: Vec<(String, String)> =
        records.iter().filter_map(|r| r.error().map(|e| (r.capture().to_string(), e.to_string()))).collect();
    let mut times: Vec<f64> = records.iter().filter_map(|r| r.value().map(|v| elapsed_us(v) as f64)).collect();
    Section {
        what: what.into(),
        method: method.into(),
        inputs: records.len(),
        failed: failures.len(),
        quantities,
        pairs,
        labels,
        median_elapsed_us: features::stats::upper_median(&mut times),
        failures: failures.into_iter().take(LISTED_FAILURES).collect(),
    }
}

/// A record and its capture's truth; a truth that cannot be read (a key
/// missing or of the wrong type) fails the record, naming the key, so that
/// no capture is dropped from the figures in silence.
fn with_truth<T: Serialize, U: Truth>(r: Record<T>, path: &Path) -> (Record<T>, Option<U>) {
    match load_truth::<U>(path) {
        Ok(t) => (r, t),
        Err(e) => (Record::failed(r.capture().to_string(), e), None),
    }
}

/// Measures and evaluates a directory with truth.
pub fn evaluate_dir(dir: &Path, method: EvalMethod) -> Result<Report> {
    evaluate_dir_with(dir, method, &NoProgress)
}

/// [`evaluate_dir`], reporting one step per capture or profile measured.
pub fn evaluate_dir_with(dir: &Path, method: EvalMethod, progress: &dyn Progress) -> Result<Report> {
    evaluate_dir_across(dir, method, None, progress)
}

/// [`evaluate_dir_with`], the stripe captures measured across the weld's
/// axis `seam_axis` (robot base frame) where they carry a `robot_pose`
/// ([`StripeStation::with_seam_axis`]).
pub fn evaluate_dir_across(
    dir: &Path,
    method: EvalMethod,
    seam_axis: Option<[f64; 3]>,
    progress: &dyn Progress,
) -> Result<Report> {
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
    let tick = Ticker::new(progress, "evaluate", images.len() + profiles.len());
    // The kind of the stripe captures, from the first sidecar.
    let kind = images.iter().find_map(|p| load_sidecar(p).ok().flatten().map(|s| s.kind));
    match kind {
        Some(Kind::Bead) => sections.push(eval_beads(&images, method, seam_axis, &tick)),
        Some(Kind::ButtJoint) => sections.push(eval_joints(&images, seam_axis, &tick)),
        Some(other) => {
            return Err(InferError::Evaluate(format!(
                "{}: captures of kind `{other}` are evaluated by another command (evaluate {other})",
                dir.display()
            )));
        }
        None if !images.is_empty() => {
            return Err(InferError::Evaluate(format!("{}: the captures have no sidecars with truth", dir.display())));
        }
        None => {}
    }
    if !profiles.is_empty() {
        sections.push(eval_profiles(&profiles, method, &tick));
    }
    if sections.is_empty() {
        return Err(InferError::Evaluate(format!("{}: no captures or profiles with truth", dir.display())));
    }
    Ok(Report { dir: dir.to_path_buf(), sections })
}

fn eval_beads(images: &[&PathBuf], method: EvalMethod, seam_axis: Option<[f64; 3]>, tick: &Ticker) -> Section {
    let (m, name) = match method {
        EvalMethod::Robust => (BeadMethod::Robust, "robust"),
        EvalMethod::Paper => (BeadMethod::Derivative, "derivative (paper)"),
    };
    let limits = AcceptanceLimits::default();
    let mut station =
        StripeStation::new(StripeTask::Bead(BeadParams { method: m, ..BeadParams::default() }, limits), None)
            .with_seam_axis(seam_axis);
    let (mut w, mut h, mut v) = (Vec::new(), Vec::new(), Vec::new());
    let mut records = Vec::with_capacity(images.len());
    for p in images {
        let (r, t) = with_truth::<_, BeadTruth>(station.measure(p), p);
        if let (Some(t), Some(m)) = (t, r.value().and_then(|v| v.bead())) {
            w.push((m.width_mm, t.width_mm));
            h.push((m.height_mm, t.height_mm));
            v.push((m.verdict, verdict(t.width_mm, t.height_mm, &limits).0));
        }
        records.push(r);
        tick.tick();
    }
    let labels = Some(("verdict agreement".into(), Agreement::from_pairs(&v)));
    section("bead", name, &records, |r| r.elapsed_us(), &[("width_mm", &w), ("height_mm", &h)], labels)
}

fn eval_joints(images: &[&PathBuf], seam_axis: Option<[f64; 3]>, tick: &Ticker) -> Section {
    let mut station = StripeStation::new(StripeTask::Joint(JointParams::default()), None).with_seam_axis(seam_axis);
    let (mut m, mut g, mut l) = (Vec::new(), Vec::new(), Vec::new());
    let mut records = Vec::with_capacity(images.len());
    for p in images {
        let (r, t) = with_truth::<_, JointTruth>(station.measure(p), p);
        if let (Some(t), Some(j)) = (t, r.value().and_then(|v| v.joint())) {
            m.push((j.misalignment_mm, t.misalignment_mm));
            g.push((j.gap_mm, t.gap_mm));
            l.push((j.label.as_str().to_string(), t.label.clone()));
        }
        records.push(r);
        tick.tick();
    }
    let labels = Some(("label accuracy".into(), Agreement::from_pairs(&l)));
    let q: [(&str, &[(f64, f64)]); 2] = [("misalignment_mm", &m), ("gap_mm", &g)];
    section("butt-joint", "geometric", &records, |r| r.elapsed_us(), &q, labels)
}

fn eval_profiles(profiles: &[&PathBuf], method: EvalMethod, tick: &Ticker) -> Section {
    let (m, name) = match method {
        EvalMethod::Robust => (ProfileMethod::Robust, "robust"),
        EvalMethod::Paper => (ProfileMethod::Paper, "least squares (paper)"),
    };
    let params = ProfileParams { method: m, ..ProfileParams::default() };
    let (mut w, mut h) = (Vec::new(), Vec::new());
    let mut records = Vec::with_capacity(profiles.len());
    for p in profiles {
        let (r, t) = with_truth::<_, BeadTruth>(measure_profile(p, &params), p);
        if let (Some(t), Some(m)) = (t, r.value()) {
            w.push((m.width_mm, t.width_mm));
            h.push((m.height_mm, t.height_mm));
        }
        records.push(r);
        tick.tick();
    }
    section("profile", name, &records, |r| r.elapsed_us, &[("width_mm", &w), ("height_mm", &h)], None)
}
