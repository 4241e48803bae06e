//! The alignment CNN's evaluation report: one self-contained HTML page with
//! inline SVG plots (no scripts, no external files): confusion matrix,
//! accuracy / precision / recall (positive class `misaligned`), accuracy by
//! misalignment bin from sidecar truth, the ROC curve with its AUC, the
//! training curves of `metrics.json`, the CNN beside the geometric joint
//! measurement on the same captures, and a gallery of misclassified captures.

use std::fmt::Write as _;

use serde::{Deserialize, Serialize};

pub use crate::evaluate::metrics::Confusion;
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

/// A named, coloured series of `(x, y)` points.
type Series<'a> = (&'a str, &'a str, Vec<(f64, f64)>);
/// A named, coloured series of bar heights (`None`: no bar).
type Bars<'a> = (&'a str, &'a str, Vec<Option<f64>>);

/// A line chart: series of `(x, y)` with names and colours, y in `[0, y_max]`.
fn line_chart(title: &str, x_label: &str, series: &[Series<'_>], y_max: f64) -> String {
    let (w, h, m) = (520.0, 300.0, 44.0);
    let x_max = series.iter().flat_map(|s| s.2.iter().map(|p| p.0)).fold(1.0f64, f64::max);
    let sx = |x: f64| m + x / x_max * (w - 2.0 * m);
    let sy = |y: f64| h - m - (y / y_max).clamp(0.0, 1.0) * (h - 2.0 * m);
    let mut s = format!(
        "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{w}\" height=\"{h}\" role=\"img\"><title>{}</title>\
         <rect x=\"0\" y=\"0\" width=\"{w}\" height=\"{h}\" fill=\"#fff\"/>",
        esc(title)
    );
    let _ = write!(
        s,
        "<line x1=\"{m}\" y1=\"{}\" x2=\"{}\" y2=\"{}\" stroke=\"#333\"/><line x1=\"{m}\" y1=\"{m}\" x2=\"{m}\" y2=\"{}\" stroke=\"#333\"/>",
        h - m,
        w - m,
        h - m,
        h - m
    );
    for k in 0..=4 {
        let y = y_max * f64::from(k) / 4.0;
        let _ = write!(s, "<text x=\"4\" y=\"{:.1}\" font-size=\"11\">{y:.2}</text>", sy(y) + 4.0);
    }
    let _ =
        write!(s, "<text x=\"{:.1}\" y=\"{:.1}\" font-size=\"12\">{}</text>", w / 2.0 - 30.0, h - 8.0, esc(x_label));
    let _ = write!(s, "<text x=\"{m}\" y=\"16\" font-size=\"13\" font-weight=\"bold\">{}</text>", esc(title));
    for (i, (name, colour, pts)) in series.iter().enumerate() {
        let path: Vec<String> = pts.iter().map(|&(x, y)| format!("{:.1},{:.1}", sx(x), sy(y))).collect();
        let _ =
            write!(s, "<polyline fill=\"none\" stroke=\"{colour}\" stroke-width=\"2\" points=\"{}\"/>", path.join(" "));
        let _ = write!(
            s,
            "<text x=\"{:.1}\" y=\"{:.1}\" font-size=\"12\" fill=\"{colour}\">{}</text>",
            w - m - 150.0,
            m + 16.0 * i as f64,
            esc(name)
        );
    }
    s.push_str("</svg>");
    s
}

fn bar_chart(title: &str, labels: &[String], series: &[Bars<'_>], y_min: f64) -> String {
    let (w, h, m) = (720.0, 300.0, 44.0);
    let groups = labels.len().max(1) as f64;
    let gw = (w - 2.0 * m) / groups;
    let bw = gw / (series.len() as f64 + 1.0);
    let sy = |y: f64| h - m - ((y - y_min) / (1.0 - y_min)).clamp(0.0, 1.0) * (h - 2.0 * m);
    let mut s = format!(
        "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{w}\" height=\"{h}\" role=\"img\"><title>{}</title>\
         <rect x=\"0\" y=\"0\" width=\"{w}\" height=\"{h}\" fill=\"#fff\"/>\
         <text x=\"{m}\" y=\"16\" font-size=\"13\" font-weight=\"bold\">{}</text>",
        esc(title),
        esc(title)
    );
    for k in 0..=4 {
        let y = y_min + (1.0 - y_min) * f64::from(k) / 4.0;
        let _ = write!(
            s,
            "<text x=\"2\" y=\"{:.1}\" font-size=\"11\">{:.0} %</text><line x1=\"{m}\" x2=\"{}\" y1=\"{:.1}\" y2=\"{:.1}\" stroke=\"#ddd\"/>",
            sy(y) + 4.0,
            100.0 * y,
            w - m,
            sy(y),
            sy(y)
        );
    }
    for (g, label) in labels.iter().enumerate() {
        let x0 = m + gw * g as f64;
        let _ =
            write!(s, "<text x=\"{:.1}\" y=\"{:.1}\" font-size=\"10\">{}</text>", x0 + 2.0, h - m + 14.0, esc(label));
        for (k, (_, colour, vals)) in series.iter().enumerate() {
            if let Some(Some(v)) = vals.get(g) {
                let x = x0 + bw * (k as f64 + 0.5);
                let _ = write!(
                    s,
                    "<rect x=\"{x:.1}\" y=\"{:.1}\" width=\"{:.1}\" height=\"{:.1}\" fill=\"{colour}\"/>",
                    sy(*v),
                    bw * 0.9,
                    (h - m - sy(*v)).max(0.0)
                );
            }
        }
    }
    for (k, (name, colour, _)) in series.iter().enumerate() {
        let _ = write!(
            s,
            "<text x=\"{:.1}\" y=\"16\" font-size=\"12\" fill=\"{colour}\">{}</text>",
            w - m - 260.0 + 130.0 * k as f64,
            esc(name)
        );
    }
    s.push_str("</svg>");
    s
}

fn confusion_svg(c: &Confusion) -> String {
    let cells = [[c.count(0, 0), c.count(0, 1)], [c.count(1, 0), c.count(1, 1)]];
    let max = cells.iter().flatten().copied().max().unwrap_or(1).max(1) as f64;
    let mut s = String::from(
        "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"340\" height=\"260\" role=\"img\"><title>Confusion matrix</title>\
         <rect width=\"340\" height=\"260\" fill=\"#fff\"/>\
         <text x=\"150\" y=\"16\" font-size=\"12\">predicted</text>\
         <text x=\"110\" y=\"36\" font-size=\"12\">aligned</text><text x=\"220\" y=\"36\" font-size=\"12\">misaligned</text>\
         <text x=\"4\" y=\"100\" font-size=\"12\">aligned</text><text x=\"4\" y=\"200\" font-size=\"12\">misaligned</text>",
    );
    for (r, row) in cells.iter().enumerate() {
        for (k, &v) in row.iter().enumerate() {
            let shade = 255.0 - 180.0 * v as f64 / max;
            let (x, y) = (90.0 + 110.0 * k as f64, 45.0 + 100.0 * r as f64);
            let _ = write!(
                s,
                "<rect x=\"{x}\" y=\"{y}\" width=\"108\" height=\"98\" fill=\"rgb({shade:.0},{shade:.0},255)\" stroke=\"#333\"/>\
                 <text x=\"{tx:.0}\" y=\"{ty:.0}\" font-size=\"20\" text-anchor=\"middle\">{v}</text>",
                tx = x + 54.0,
                ty = y + 56.0
            );
        }
    }
    s.push_str("</svg>");
    s
}

fn scatter_svg(items: &[EvalItem]) -> String {
    let (w, h, m) = (520.0, 300.0, 44.0);
    let sx = |x: f64| m + (x.clamp(-2.5, 2.5) + 2.5) / 5.0 * (w - 2.0 * m);
    let sy = |y: f64| h - m - y.clamp(0.0, 1.0) * (h - 2.0 * m);
    let mut s = format!(
        "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{w}\" height=\"{h}\" role=\"img\"><title>p(misaligned) against the true misalignment</title>\
         <rect width=\"{w}\" height=\"{h}\" fill=\"#fff\"/>\
         <text x=\"{m}\" y=\"16\" font-size=\"13\" font-weight=\"bold\">p(misaligned) against the true misalignment (mm)</text>"
    );
    for t in [-1.0, 1.0] {
        let _ = write!(
            s,
            "<line x1=\"{0:.1}\" x2=\"{0:.1}\" y1=\"{m}\" y2=\"{1:.1}\" stroke=\"#c00\" stroke-dasharray=\"4\"/>",
            sx(t),
            h - m
        );
    }
    for k in -2..=2 {
        let _ = write!(
            s,
            "<text x=\"{:.1}\" y=\"{:.1}\" font-size=\"11\">{k}</text>",
            sx(f64::from(k)) - 3.0,
            h - m + 14.0
        );
    }
    for it in items {
        if let (Some(x), Some(p)) = (it.misalignment_mm, it.p_misaligned) {
            let _ = write!(
                s,
                "<circle cx=\"{:.1}\" cy=\"{:.1}\" r=\"2\" fill=\"#1565c0\" fill-opacity=\"0.6\"/>",
                sx(x),
                sy(p)
            );
        }
    }
    s.push_str("</svg>");
    s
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
    let _ = write!(h, "<h2>Confusion matrix (CNN)</h2>{}", confusion_svg(&cnn));
    // Accuracy by bin.
    let bins = (BIN_MAX_MM / BIN_MM).round() as usize;
    let bin_of = |m: f64| ((m.abs() / BIN_MM).floor() as usize).min(bins - 1);
    let mut per = vec![(Confusion::from_pairs([]), Confusion::from_pairs([])); bins];
    for it in items {
        let (Some(m), Some(t)) = (it.misalignment_mm, it.truth) else { continue };
        if let Some(slot) = per.get_mut(bin_of(m)) {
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
    let _ = write!(
        h,
        "<h2>Accuracy by |misalignment| (bins of {BIN_MM} mm, from sidecar truth)</h2>{}",
        bar_chart(
            "Accuracy by |misalignment| bin (mm, lower edge)",
            &labels,
            &[
                ("CNN", "#1565c0", per.iter().map(|p| acc(&p.0)).collect()),
                ("geometric", "#ef6c00", per.iter().map(|p| acc(&p.1)).collect()),
            ],
            0.5
        )
    );
    let _ = write!(
        h,
        "<h2>ROC curve (CNN)</h2>{}",
        line_chart(
            &format!("ROC, AUC {}", if auc.is_finite() { format!("{auc:.4}") } else { "–".into() }),
            "false positive rate",
            &[("CNN", "#1565c0", roc_pts), ("chance", "#999", vec![(0.0, 0.0), (1.0, 1.0)])],
            1.0
        )
    );
    let _ = write!(h, "<h2>CNN beside the geometric measurement</h2>{}", scatter_svg(items));
    match metrics {
        Some(m) if !m.epochs.is_empty() => {
            let e = |f: fn(&EpochMetrics) -> f64| -> Vec<(f64, f64)> {
                m.epochs.iter().map(|x| (x.epoch as f64, f(x))).collect()
            };
            let max_loss = m.epochs.iter().flat_map(|x| [x.train_loss, x.val_loss]).fold(0.1f64, f64::max);
            let _ = write!(
                h,
                "<h2>Training curves (metrics.json; best epoch {}{})</h2>{}{}",
                m.best_epoch,
                if m.stopped_early { ", stopped early" } else { "" },
                line_chart(
                    "Loss",
                    "epoch",
                    &[("train", "#1565c0", e(|x| x.train_loss)), ("validation", "#ef6c00", e(|x| x.val_loss))],
                    max_loss
                ),
                line_chart(
                    "Accuracy",
                    "epoch",
                    &[("train", "#1565c0", e(|x| x.train_accuracy)), ("validation", "#ef6c00", e(|x| x.val_accuracy))],
                    1.0
                )
            );
        }
        _ => h.push_str("<h2>Training curves</h2><p>No metrics.json was given or found beside the model.</p>"),
    }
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
