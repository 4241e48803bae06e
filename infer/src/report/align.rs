//! The alignment CNN's evaluation report: one self-contained HTML page with
//! inline SVG plots (no scripts, no external files): confusion matrix,
//! accuracy / precision / recall (positive class `misaligned`), accuracy by
//! misalignment bin from sidecar truth, the ROC curve with its AUC, the
//! training curves of `metrics.json`, the CNN beside the geometric joint
//! measurement on the same captures, and a gallery of misclassified captures.
//! The plots are [`crate::report::plot`]'s, so that their axes, ticks and
//! legends follow one contract.

use std::fmt::Write as _;

use features::butt_joint::MISALIGNMENT_THRESHOLD_MM;
use serde::{Deserialize, Serialize};

pub use crate::evaluate::metrics::Confusion;
use crate::report::plot::{self, Axis, COLOURS, GREY, Legend, Mark, SIZE, Series, Ticks};
use crate::report::{esc, pct};

fn pct2(x: f64) -> String {
    pct(x, 2)
}

/// One epoch of `metrics.json` (the alignment CNN's training record).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct EpochMetrics {
    /// Epoch, from 1.
    pub epoch: usize,
    /// Mean training cross-entropy (augmented batches).
    pub train_loss: f64,
    /// Training accuracy (augmented batches).
    pub train_accuracy: f64,
    /// Validation cross-entropy.
    pub val_loss: f64,
    /// Validation accuracy.
    pub val_accuracy: f64,
    /// Seconds since training started.
    pub seconds: f64,
}

/// `metrics.json`: every epoch, the best one and why training stopped.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MetricsFile {
    /// Every epoch run.
    pub epochs: Vec<EpochMetrics>,
    /// The epoch whose weights were kept (lowest validation loss).
    pub best_epoch: usize,
    /// True when early stopping ended training before `--epochs`.
    pub stopped_early: bool,
    /// Captures used for training and validation.
    pub train_samples: usize,
    /// See `train_samples`.
    pub val_samples: usize,
}

/// Width of a misalignment bin of the report (mm).
pub const BIN_MM: f64 = 0.25;
/// Largest |misalignment| binned (mm); larger values go to the last bin.
pub const BIN_MAX_MM: f64 = 2.5;
/// The band around the threshold reported on its own (mm).
pub const BAND_MM: [f64; 2] = [0.8, 1.2];
/// Most misclassified captures shown in the gallery.
pub const GALLERY_MAX: usize = 24;

/// One evaluated capture.
#[derive(Debug, Clone, Default)]
pub struct EvalItem {
    /// The capture path.
    pub capture: String,
    /// True class (0 aligned, 1 misaligned), when labelled.
    pub truth: Option<usize>,
    /// True misalignment (mm), from the sidecar.
    pub misalignment_mm: Option<f64>,
    /// The CNN's probability of `misaligned`; `None` when it failed.
    pub p_misaligned: Option<f64>,
    /// The CNN's error, when it failed.
    pub error: Option<String>,
    /// The geometric method's class (0/1), when it succeeded.
    pub geometric: Option<usize>,
    /// The geometric method's misalignment (mm).
    pub geometric_mm: Option<f64>,
    /// The capture's bytes as a data URI (only kept for the gallery).
    pub image_uri: Option<String>,
}

/// ROC points `(false positive rate, true positive rate)` from the highest
/// threshold down, starting at (0, 0) and ending at (1, 1), and the AUC
/// (trapezoids; ties in score form one step).
pub fn roc(scored: &[(f64, usize)]) -> (Vec<(f64, f64)>, f64) {
    let mut s: Vec<(f64, usize)> = scored.iter().copied().filter(|(p, _)| p.is_finite()).collect();
    s.sort_by(|a, b| b.0.total_cmp(&a.0));
    let pos = s.iter().filter(|(_, t)| *t == 1).count() as f64;
    let neg = s.len() as f64 - pos;
    let mut pts = vec![(0.0, 0.0)];
    if pos == 0.0 || neg == 0.0 {
        return (pts, f64::NAN);
    }
    let (mut tp, mut fp) = (0.0, 0.0);
    let mut i = 0;
    while i < s.len() {
        let score = s.get(i).map_or(0.0, |x| x.0);
        while let Some(&(p, t)) = s.get(i) {
            if p != score {
                break;
            }
            if t == 1 {
                tp += 1.0;
            } else {
                fp += 1.0;
            }
            i += 1;
        }
        pts.push((fp / neg, tp / pos));
    }
    let auc = pts.windows(2).map(|w| (w[1].0 - w[0].0) * 0.5 * (w[1].1 + w[0].1)).sum();
    (pts, auc)
}

/// The CNN's class at probability 0.5.
pub fn cnn_class(p: f64) -> usize {
    usize::from(p >= 0.5)
}

/// Accuracy of the CNN and the geometric method inside `band` of |misalignment| (both, where each succeeded).
pub fn band_accuracy(items: &[EvalItem], band: [f64; 2]) -> (Confusion, Confusion) {
    let inside = |it: &&EvalItem| it.misalignment_mm.is_some_and(|m| (band[0]..=band[1]).contains(&m.abs()));
    let cnn = Confusion::from_pairs(
        items.iter().filter(inside).filter_map(|it| Some((it.truth?, cnn_class(it.p_misaligned?)))),
    );
    let geo = Confusion::from_pairs(items.iter().filter(inside).filter_map(|it| Some((it.truth?, it.geometric?))));
    (cnn, geo)
}

/// The misalignment bin of `mm` (by |mm|, the last bin open-ended).
fn bin_of(mm: f64, bins: usize) -> usize {
    ((mm.abs() / BIN_MM).floor() as usize).min(bins.saturating_sub(1))
}

/// Accuracy of the CNN and the geometric method per misalignment bin: bars
/// from zero and a table of the figures with their counts.
fn by_bin(items: &[EvalItem]) -> String {
    let bins = (BIN_MAX_MM / BIN_MM).round() as usize;
    let mut per = vec![(Confusion::from_pairs([]), Confusion::from_pairs([])); bins];
    for it in items {
        let (Some(m), Some(t)) = (it.misalignment_mm, it.truth) else { continue };
        if let Some(slot) = per.get_mut(bin_of(m, bins)) {
            if let Some(p) = it.p_misaligned {
                slot.0.add(usize::from(t == 1), cnn_class(p));
            }
            if let Some(g) = it.geometric {
                slot.1.add(usize::from(t == 1), usize::from(g == 1));
            }
        }
    }
    let labels: Vec<String> = (0..bins).map(|b| format!("{:.2}", b as f64 * BIN_MM)).collect();
    let acc = |c: &Confusion| (c.total() > 0).then(|| c.accuracy());
    let chart = plot::bar_chart(
        "Accuracy by |misalignment| bin",
        (760, 360),
        "|misalignment| bin, lower edge (mm)",
        &labels,
        &Axis::new("accuracy", 0.0, 1.0, Ticks::Percent),
        &[
            ("CNN".into(), COLOURS[0], per.iter().map(|p| acc(&p.0)).collect()),
            ("geometric".into(), COLOURS[1], per.iter().map(|p| acc(&p.1)).collect()),
        ],
    );
    let mut t = String::from("<table><tr><th>bin (mm)</th><th>captures</th><th>CNN</th><th>geometric</th></tr>");
    for (label, (c, g)) in labels.iter().zip(&per) {
        let _ = write!(
            t,
            "<tr><td>{label}</td><td>{}</td><td>{}</td><td>{}</td></tr>",
            c.total().max(g.total()),
            pct2(c.accuracy()),
            pct2(g.accuracy())
        );
    }
    t.push_str("</table>");
    format!("<h2>Accuracy by |misalignment| (bins of {BIN_MM} mm, from sidecar truth)</h2>{chart}{t}")
}

/// The CNN's probability and the geometric measurement against the true
/// misalignment, with the class threshold marked.
fn beside(items: &[EvalItem]) -> String {
    let p: Vec<(f64, f64)> = items.iter().filter_map(|it| Some((it.misalignment_mm?, it.p_misaligned?))).collect();
    let g: Vec<(f64, f64)> = items.iter().filter_map(|it| Some((it.misalignment_mm?, it.geometric_mm?))).collect();
    let t = MISALIGNMENT_THRESHOLD_MM;
    let x = Axis::spanning("true misalignment (mm)", p.iter().chain(&g).map(|q| q.0), Ticks::Number).holding(-t, t);
    let cnn = plot::xy_chart(
        "p(misaligned) of the CNN against the true misalignment",
        SIZE,
        (&x, &Axis::new("p(misaligned)", -0.02, 1.02, Ticks::Number)),
        &[Series::new("CNN", COLOURS[0], p, Mark::Points)],
        &[(-t, "class threshold"), (t, "")],
        Legend::MiddleMiddle,
    );
    let (lo, hi) = (x.min, x.max);
    let y = Axis::spanning("measured misalignment (mm)", g.iter().map(|q| q.1), Ticks::Number).holding(lo, hi);
    let geo = plot::xy_chart(
        "Geometric measurement against the true misalignment",
        SIZE,
        (&x, &y),
        &[
            Series::new("geometric", COLOURS[1], g, Mark::Points),
            Series::new("measured = true", GREY, vec![(lo, lo), (hi, hi)], Mark::Dashed),
        ],
        &[(-t, "class threshold"), (t, "")],
        Legend::LowerRight,
    );
    format!("<h2>CNN beside the geometric measurement</h2>{cnn}{geo}")
}

/// The training curves of `metrics.json`: train solid, validation dashed,
/// both with markers, so that neither hides the other.
fn training(metrics: Option<&MetricsFile>) -> String {
    let Some(m) = metrics.filter(|m| !m.epochs.is_empty()) else {
        return "<h2>Training curves</h2><p>No metrics.json was given or found beside the model.</p>".into();
    };
    let e =
        |f: fn(&EpochMetrics) -> f64| -> Vec<(f64, f64)> { m.epochs.iter().map(|x| (x.epoch as f64, f(x))).collect() };
    let epochs = Axis::spanning("epoch", m.epochs.iter().map(|x| x.epoch as f64), Ticks::Integer);
    let curves = |title: &str, y: Axis, train: Vec<(f64, f64)>, val: Vec<(f64, f64)>, legend: Legend| {
        plot::xy_chart(
            title,
            SIZE,
            (&epochs, &y),
            &[
                Series::new("train", COLOURS[0], train, Mark::LineAndPoints),
                Series::new("validation", COLOURS[1], val, Mark::DashedAndPoints),
            ],
            &[(m.best_epoch as f64, "best epoch")],
            legend,
        )
    };
    let losses = m.epochs.iter().flat_map(|x| [x.train_loss, x.val_loss]);
    let accs = m.epochs.iter().flat_map(|x| [x.train_accuracy, x.val_accuracy]);
    format!(
        "<h2>Training curves (metrics.json; best epoch {}{})</h2>{}{}",
        m.best_epoch,
        if m.stopped_early { ", stopped early" } else { "" },
        curves(
            "Cross-entropy loss",
            Axis::spanning("loss", losses, Ticks::Number).holding(0.0, 0.0),
            e(|x| x.train_loss),
            e(|x| x.val_loss),
            Legend::UpperRight
        ),
        curves(
            "Accuracy",
            Axis::spanning("accuracy", accs, Ticks::Percent),
            e(|x| x.train_accuracy),
            e(|x| x.val_accuracy),
            Legend::LowerRight
        )
    )
}

/// Renders the report.
pub fn render_report(title: &str, items: &[EvalItem], metrics: Option<&MetricsFile>, notes: &[String]) -> String {
    let cnn = Confusion::from_pairs(items.iter().filter_map(|it| Some((it.truth?, cnn_class(it.p_misaligned?)))));
    let geo = Confusion::from_pairs(items.iter().filter_map(|it| Some((it.truth?, it.geometric?))));
    let failed = items.iter().filter(|it| it.p_misaligned.is_none()).count();
    let geo_failed = items.iter().filter(|it| it.geometric.is_none()).count();
    let (band_cnn, band_geo) = band_accuracy(items, BAND_MM);
    let scored: Vec<(f64, usize)> = items.iter().filter_map(|it| Some((it.p_misaligned?, it.truth?))).collect();
    let (roc_pts, auc) = roc(&scored);
    let mut h = String::new();
    let _ = write!(
        h,
        "<!DOCTYPE html><html lang=\"en\"><head><meta charset=\"utf-8\"><title>{}</title>\
         <style>body{{font-family:sans-serif;margin:24px;max-width:1100px;color:#222}}table{{border-collapse:collapse}}\
         td,th{{border:1px solid #bbb;padding:4px 10px;text-align:right}}th{{background:#eee}}\
         .g{{display:inline-block;margin:6px;font-size:11px;width:330px;vertical-align:top}}.g img{{width:320px}}</style></head><body>\
         <h1>{}</h1>",
        esc(title),
        esc(title)
    );
    for n in notes {
        let _ = write!(h, "<p>{}</p>", esc(n));
    }
    let _ = write!(
        h,
        "<h2>Summary</h2><table><tr><th></th><th>CNN</th><th>geometric joint measurement</th></tr>\
         <tr><td>captures</td><td>{}</td><td>{}</td></tr>\
         <tr><td>failed</td><td>{failed}</td><td>{geo_failed}</td></tr>\
         <tr><td>accuracy</td><td>{}</td><td>{}</td></tr>\
         <tr><td>precision (misaligned)</td><td>{}</td><td>{}</td></tr>\
         <tr><td>recall (misaligned)</td><td>{}</td><td>{}</td></tr>\
         <tr><td>accuracy, |misalignment| in {}–{} mm ({} / {} captures)</td><td>{}</td><td>{}</td></tr>\
         <tr><td>ROC AUC</td><td>{}</td><td>–</td></tr></table>",
        items.len(),
        items.len(),
        pct2(cnn.accuracy()),
        pct2(geo.accuracy()),
        pct2(cnn.precision()),
        pct2(geo.precision()),
        pct2(cnn.recall()),
        pct2(geo.recall()),
        BAND_MM[0],
        BAND_MM[1],
        band_cnn.total(),
        band_geo.total(),
        pct2(band_cnn.accuracy()),
        pct2(band_geo.accuracy()),
        if auc.is_finite() { format!("{auc:.5}") } else { "–".into() }
    );
    let classes = ["aligned".to_string(), "misaligned".to_string()];
    let _ =
        write!(h, "<h2>Confusion matrix (CNN)</h2>{}", plot::matrix("Confusion matrix (CNN)", &classes, &cnn.counts));
    h.push_str(&by_bin(items));
    let auc_text = if auc.is_finite() { format!("{auc:.4}") } else { "–".into() };
    let _ = write!(
        h,
        "<h2>ROC curve (CNN)</h2>{}",
        plot::xy_chart(
            &format!("ROC of the CNN, AUC {auc_text}"),
            (480, 440),
            (
                &Axis::new("false positive rate", 0.0, 1.0, Ticks::Number),
                &Axis::new("true positive rate", 0.0, 1.0, Ticks::Number)
            ),
            &[
                Series::new("CNN", COLOURS[0], roc_pts, Mark::LineAndPoints),
                Series::new("chance", GREY, vec![(0.0, 0.0), (1.0, 1.0)], Mark::Dashed),
            ],
            &[],
            Legend::LowerRight,
        )
    );
    h.push_str(&beside(items));
    h.push_str(&training(metrics));
    h.push_str("<h2>Misclassified captures</h2>");
    let wrong: Vec<&EvalItem> = items
        .iter()
        .filter(|it| match (it.truth, it.p_misaligned) {
            (Some(t), Some(p)) => t != cnn_class(p),
            (_, None) => true,
            _ => false,
        })
        .collect();
    if wrong.is_empty() {
        h.push_str("<p>None.</p>");
    }
    for it in wrong.iter().take(GALLERY_MAX) {
        let _ = write!(h, "<div class=\"g\">");
        if let Some(uri) = &it.image_uri {
            let _ = write!(h, "<img alt=\"{}\" src=\"{uri}\">", esc(&it.capture));
        }
        let _ = write!(
            h,
            "<br>{}<br>truth {} (misalignment {}), CNN {}, geometric {}</div>",
            esc(&it.capture),
            it.truth.map_or("–", |t| if t == 1 { "misaligned" } else { "aligned" }),
            it.misalignment_mm.map_or("–".into(), |m| format!("{m:+.3} mm")),
            match (&it.p_misaligned, &it.error) {
                (Some(p), _) => format!("p = {p:.4}"),
                (None, Some(e)) => format!("failed: {}", esc(e)),
                _ => "–".into(),
            },
            it.geometric_mm.map_or("failed".into(), |m| format!("{m:+.3} mm"))
        );
    }
    if wrong.len() > GALLERY_MAX {
        let _ = write!(h, "<p>… and {} more.</p>", wrong.len() - GALLERY_MAX);
    }
    h.push_str("</body></html>\n");
    h
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn roc_auc_of_hand_computed_cases() {
        // Perfect ranking: AUC 1; one swapped pair of 2×2: AUC 0.75.
        let (_, a) = roc(&[(0.9, 1), (0.8, 1), (0.2, 0), (0.1, 0)]);
        assert!((a - 1.0).abs() < 1e-12);
        let (_, b) = roc(&[(0.9, 1), (0.8, 0), (0.2, 1), (0.1, 0)]);
        assert!((b - 0.75).abs() < 1e-12);
        // All tied: the diagonal, AUC 0.5.
        let (_, c) = roc(&[(0.5, 1), (0.5, 0)]);
        assert!((c - 0.5).abs() < 1e-12);
    }
}
