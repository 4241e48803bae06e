//! `weldsight evaluate align`: the exported alignment CNN (through ONNX
//! Runtime) and the geometric butt-joint measurement on the same labelled
//! captures, compared with their labels; the HTML report
//! ([`crate::report::align`]) and the summary figures.
//!
//! Labels come from a dataset's manifest or ImageFolder layout (every
//! split), else from the captures' sidecar truth (`label`). A capture with
//! no label is still classified and counted as classified, but enters no
//! accuracy. Contract of [`AlignSummary`]: accuracies, precision and recall
//! are fractions (positive class `misaligned`), NaN when nothing was
//! counted; the band is the misalignment range (mm) around the 1.0 mm
//! threshold where the classes are hardest to tell apart.

use std::path::{Path, PathBuf};

use data::capture::{collect_captures, load_sidecar};
use data::dataset::{Dataset, SplitParams};
use features::butt_joint::JointParams;
use models::align_meta::CLASS_NAMES;
use serde::Serialize;

use super::metrics::Confusion;
use crate::align::{AlignSession, classify_with};
use crate::measure::{StripeStation, StripeTask};
use crate::progress::Progress;
use crate::report::align::{BAND_MM, EvalItem, MetricsFile, band_accuracy, cnn_class, render_report};
use crate::report::base64;
use crate::{InferError, Result};

/// Captures per ONNX Runtime run in the evaluation.
pub const EVAL_BATCH: usize = 64;
/// File of the training's per-epoch metrics in a model directory.
pub const METRICS_FILE: &str = "metrics.json";

/// Class index of a label (`aligned` 0, `misaligned` 1), `None` for another.
pub fn class_index(label: &str) -> Option<usize> {
    CLASS_NAMES.iter().position(|c| *c == label)
}

/// The labelled captures of a directory: a dataset's samples (every split),
/// else every capture with its butt-joint sidecar label (`None` without one).
pub fn labelled(dir: &Path) -> Result<Vec<(PathBuf, Option<usize>)>> {
    if let Ok(ds) = Dataset::open(dir, &SplitParams { val_fraction: 0.0, ..SplitParams::default() }) {
        return Ok(ds.samples.iter().map(|s| (s.path.clone(), class_index(&s.label))).collect());
    }
    let paths = collect_captures(&[dir.to_path_buf()])?;
    Ok(paths
        .into_iter()
        .map(|p| {
            let t = load_sidecar(&p).ok().flatten().and_then(|s| s.joint_truth()).and_then(|t| class_index(&t.label));
            (p, t)
        })
        .collect())
}

/// Reads a training's `metrics.json`.
pub fn read_metrics(path: &Path) -> Result<MetricsFile> {
    let io = |source| InferError::Io { path: path.to_path_buf(), source };
    let text = std::fs::read_to_string(path).map_err(io)?;
    serde_json::from_str(&text).map_err(|e| io(std::io::Error::other(e)))
}

/// The training metrics of a model: `metrics` when given, else
/// `metrics.json` beside the model or in its `model/` directory, else none.
pub fn find_metrics(model: &Path, metrics: Option<&Path>) -> Option<PathBuf> {
    metrics.map(Path::to_path_buf).or_else(|| {
        let dir = model.parent().unwrap_or(Path::new("."));
        [dir.join(METRICS_FILE), dir.join("model").join(METRICS_FILE)].into_iter().find(|p| p.is_file())
    })
}

/// What [`evaluate_align`] evaluates.
#[derive(Debug, Clone)]
pub struct AlignEvalJob {
    /// The ONNX model file (named in the report).
    pub model: PathBuf,
    /// The labelled directory.
    pub data: PathBuf,
    /// Calibration overriding the sidecars.
    pub calib: Option<PathBuf>,
    /// The HTML report to write.
    pub report: PathBuf,
    /// The training's metrics.json (see [`find_metrics`]).
    pub metrics: Option<PathBuf>,
}

/// Classifies the labelled captures with the session, measures them
/// geometrically, writes the report (misclassified captures inline in its
/// gallery) and returns one item per capture.
pub fn evaluate_align(
    session: &mut AlignSession,
    job: &AlignEvalJob,
    progress: &dyn Progress,
) -> Result<Vec<EvalItem>> {
    let items = labelled(&job.data)?;
    let paths: Vec<PathBuf> = items.iter().map(|(p, _)| p.clone()).collect();
    let records = classify_with(session, &paths, job.calib.as_deref(), EVAL_BATCH, progress)?;
    let mut station = StripeStation::new(StripeTask::Joint(JointParams::default()), job.calib.as_deref());
    let mut out = Vec::with_capacity(items.len());
    for ((path, truth), rec) in items.iter().zip(&records) {
        let geo = station.measure(path);
        let geo = geo.value().and_then(|g| g.joint());
        let truth_mm = load_sidecar(path).ok().flatten().and_then(|s| s.joint_truth()).map(|t| t.misalignment_mm);
        let p = rec.value().map(|r| r.p_misaligned);
        let mut it = EvalItem {
            capture: path.display().to_string(),
            truth: *truth,
            misalignment_mm: truth_mm,
            p_misaligned: p,
            error: rec.error().map(str::to_string),
            geometric: geo.and_then(|g| class_index(g.label.as_str())),
            geometric_mm: geo.map(|g| g.misalignment_mm),
            image_uri: None,
        };
        if wrong(it.truth, p)
            && let Ok(bytes) = std::fs::read(path)
        {
            let mime = if path.extension().is_some_and(|e| e.eq_ignore_ascii_case("png")) { "png" } else { "jpeg" };
            it.image_uri = Some(format!("data:image/{mime};base64,{}", base64(&bytes)));
        }
        out.push(it);
    }
    let metrics = match find_metrics(&job.model, job.metrics.as_deref()) {
        Some(p) => Some(read_metrics(&p)?),
        None => None,
    };
    let meta = session.meta();
    let notes = vec![
        format!(
            "Model {} (weldsight {}, training data {}, input {}×{}, stripe {}). Data {}.",
            job.model.display(),
            meta.weldsight_version,
            meta.data_hash,
            meta.rows,
            meta.cols,
            meta.stripe_source,
            job.data.display()
        ),
        "Positive class: misaligned (|misalignment| ≥ 1.0 mm). The geometric column is `measure butt-joint` on the same captures.".into(),
    ];
    let html = render_report("weldsight: alignment CNN evaluation", &out, metrics.as_ref(), &notes);
    data::write_atomic(&job.report, html.as_bytes())?;
    Ok(out)
}

/// A capture the gallery shows: the CNN's class is not the label, or the
/// CNN gave none.
fn wrong(truth: Option<usize>, p: Option<f64>) -> bool {
    match (truth, p) {
        (Some(t), Some(p)) => t != cnn_class(p),
        _ => p.is_none(),
    }
}

/// The figures of an alignment evaluation (`--format json`; see the module doc).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct AlignSummary {
    /// Captures evaluated.
    pub captures: usize,
    /// Captures the CNN gave no probability for.
    pub cnn_failed: usize,
    /// The CNN's accuracy on the labelled captures.
    pub cnn_accuracy: f64,
    /// The CNN's precision (misaligned).
    pub cnn_precision: f64,
    /// The CNN's recall (misaligned).
    pub cnn_recall: f64,
    /// The band around the threshold (mm).
    pub band_mm: [f64; 2],
    /// Labelled captures in the band.
    pub band_captures: usize,
    /// The CNN's accuracy in the band.
    pub cnn_band_accuracy: f64,
    /// The geometric measurement's accuracy.
    pub geometric_accuracy: f64,
    /// The geometric measurement's accuracy in the band.
    pub geometric_band_accuracy: f64,
}

impl AlignSummary {
    /// The figures of `items`.
    pub fn of(items: &[EvalItem]) -> Self {
        let cnn = Confusion::from_pairs(items.iter().filter_map(|it| Some((it.truth?, cnn_class(it.p_misaligned?)))));
        let geo = Confusion::from_pairs(items.iter().filter_map(|it| Some((it.truth?, it.geometric?))));
        let (bc, bg) = band_accuracy(items, BAND_MM);
        Self {
            captures: items.len(),
            cnn_failed: items.iter().filter(|i| i.p_misaligned.is_none()).count(),
            cnn_accuracy: cnn.accuracy(),
            cnn_precision: cnn.precision(),
            cnn_recall: cnn.recall(),
            band_mm: BAND_MM,
            band_captures: bc.total(),
            cnn_band_accuracy: bc.accuracy(),
            geometric_accuracy: geo.accuracy(),
            geometric_band_accuracy: bg.accuracy(),
        }
    }

    /// The summary line of the table output.
    pub fn line(&self) -> String {
        format!(
            "captures {} (CNN failed {}): CNN accuracy {:.2} % (precision {:.2} %, recall {:.2} %), \
             in {}–{} mm {:.2} % of {}; geometric accuracy {:.2} %, in band {:.2} %",
            self.captures,
            self.cnn_failed,
            100.0 * self.cnn_accuracy,
            100.0 * self.cnn_precision,
            100.0 * self.cnn_recall,
            self.band_mm[0],
            self.band_mm[1],
            100.0 * self.cnn_band_accuracy,
            self.band_captures,
            100.0 * self.geometric_accuracy,
            100.0 * self.geometric_band_accuracy
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn item(truth: usize, p: Option<f64>, geometric: usize, mm: f64) -> EvalItem {
        EvalItem {
            capture: "c.png".into(),
            truth: Some(truth),
            misalignment_mm: Some(mm),
            p_misaligned: p,
            error: p.is_none().then(|| "no stripe".to_string()),
            geometric: Some(geometric),
            geometric_mm: Some(mm),
            image_uri: None,
        }
    }

    /// Four labelled captures, counted by hand: the CNN right on 2 of 3
    /// (one failed), the geometry right on 3 of 4; one capture in the band.
    #[test]
    fn summary_of_a_hand_counted_case() {
        let items = [
            item(1, Some(0.9), 1, 1.5), // CNN tp, geo right
            item(0, Some(0.7), 0, 0.2), // CNN fp, geo right
            item(0, Some(0.1), 1, 1.0), // CNN tn, geo wrong; in the band
            item(1, None, 1, 2.0),      // CNN failed, geo right
        ];
        let s = AlignSummary::of(&items);
        assert_eq!((s.captures, s.cnn_failed, s.band_captures), (4, 1, 1));
        assert!((s.cnn_accuracy - 2.0 / 3.0).abs() < 1e-12, "{s:?}");
        assert!((s.cnn_precision - 0.5).abs() < 1e-12 && (s.cnn_recall - 1.0).abs() < 1e-12, "{s:?}");
        assert!((s.geometric_accuracy - 0.75).abs() < 1e-12, "{s:?}");
        assert!((s.cnn_band_accuracy - 1.0).abs() < 1e-12 && s.geometric_band_accuracy.abs() < 1e-12, "{s:?}");
        assert!(s.line().starts_with("captures 4 (CNN failed 1): CNN accuracy 66.67 %"), "{}", s.line());
        // The gallery takes the wrong and the failed, not the right.
        assert!(wrong(Some(0), Some(0.7)) && wrong(Some(1), None) && !wrong(Some(1), Some(0.9)));
    }

    #[test]
    fn labels_are_the_two_classes_only() {
        assert_eq!((class_index("aligned"), class_index("misaligned"), class_index("skew")), (Some(0), Some(1), None));
    }
}
