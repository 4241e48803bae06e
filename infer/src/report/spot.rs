//! The spot-weld evaluation report: one self-contained HTML page with inline
//! SVG (no scripts, no external files): the 7×7 confusion matrix, precision
//! and recall per mode, the FSVM beside the plain SVM, and accuracy against
//! label noise and salt-and-pepper noise. The plots are
//! [`crate::report::plot`]'s. [`SpotReport`] is also the JSON summary of
//! `evaluate spot --format json`.

use std::fmt::Write as _;

use serde::Serialize;

pub use crate::evaluate::metrics::Confusion;
use crate::report::esc;
use crate::report::plot::{self, Axis, COLOURS, Legend, Mark, SIZE, Series, Ticks};

fn pct(x: f64) -> String {
    crate::report::pct(x, 2)
}

/// One point of a robustness curve.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct NoisePoint {
    /// Noise level (share of labels or of pixels).
    pub level: f64,
    /// Accuracy of the FSVM.
    pub fsvm: f64,
    /// Accuracy of the plain SVM.
    pub svm: f64,
}

/// Everything the report shows.
#[derive(Debug, Clone, Serialize)]
pub struct SpotReport {
    /// The evaluated directory.
    pub data: String,
    /// The model file.
    pub model: String,
    /// Captures evaluated, and captures whose features failed.
    pub captures: (usize, usize),
    /// The model's confusion matrix.
    pub confusion: Confusion,
    /// The plain SVM trained on the same data, when a training set was given.
    pub plain: Option<Confusion>,
    /// Accuracy against label noise.
    pub label_noise: Vec<NoisePoint>,
    /// Accuracy against salt-and-pepper noise.
    pub salt_pepper: Vec<NoisePoint>,
}

/// Accuracy of the FSVM (solid) and the plain SVM (dashed), both with
/// markers, against a noise level.
fn curve_svg(title: &str, points: &[NoisePoint], xlabel: &str) -> String {
    let x = Axis::spanning(xlabel, points.iter().map(|p| p.level), Ticks::Percent);
    let y = Axis::spanning("accuracy", points.iter().flat_map(|p| [p.fsvm, p.svm]), Ticks::Percent);
    let of = |f: fn(&NoisePoint) -> f64| points.iter().map(|p| (p.level, f(p))).collect::<Vec<_>>();
    plot::xy_chart(
        title,
        SIZE,
        (&x, &y),
        &[
            Series::new("FSVM", COLOURS[0], of(|p| p.fsvm), Mark::LineAndPoints),
            Series::new("plain SVM", COLOURS[1], of(|p| p.svm), Mark::DashedAndPoints),
        ],
        &[],
        Legend::LowerLeft,
    )
}

/// Precision and recall per class, as bars from zero.
fn precision_recall_svg(c: &Confusion) -> String {
    let pr = c.precision_recall();
    plot::bar_chart(
        "Precision and recall per failure mode",
        (760, 360),
        "failure mode",
        &pr.iter().map(|(m, _, _)| m.clone()).collect::<Vec<_>>(),
        &Axis::new("share", 0.0, 1.0, Ticks::Percent),
        &[
            ("precision".into(), COLOURS[0], pr.iter().map(|(_, p, _)| Some(*p)).collect()),
            ("recall".into(), COLOURS[2], pr.iter().map(|(_, _, r)| Some(*r)).collect()),
        ],
    )
}

fn curve_table(points: &[NoisePoint]) -> String {
    let mut t = String::from("<table><tr><th>level</th><th>FSVM</th><th>plain SVM</th></tr>");
    for p in points {
        let _ = write!(t, "<tr><td>{:.0} %</td><td>{}</td><td>{}</td></tr>", 100.0 * p.level, pct(p.fsvm), pct(p.svm));
    }
    t.push_str("</table>");
    t
}

impl SpotReport {
    /// The HTML page.
    pub fn html(&self) -> String {
        let mut h = String::from(
            "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><title>weldsight: spot-weld failure modes</title>\
             <style>body{font-family:sans-serif;max-width:960px;margin:2em auto}table{border-collapse:collapse}\
             td,th{border:1px solid #bbb;padding:3px 8px;text-align:right}</style></head><body>\n",
        );
        let _ = write!(
            h,
            "<h1>Spot-weld failure modes</h1><p>Model <code>{}</code> on <code>{}</code>: {} captures, {} without features.</p>",
            esc(&self.model),
            esc(&self.data),
            self.captures.0,
            self.captures.1
        );
        let _ = write!(
            h,
            "<h2>Confusion matrix (accuracy {})</h2>{}",
            pct(self.confusion.accuracy()),
            plot::matrix("Confusion matrix (FSVM ensemble)", &self.confusion.classes, &self.confusion.counts)
        );
        h.push_str("<h2>Precision and recall</h2><table><tr><th>mode</th><th>precision</th><th>recall</th></tr>");
        for (m, p, r) in self.confusion.precision_recall() {
            let _ = write!(h, "<tr><td>{}</td><td>{}</td><td>{}</td></tr>", esc(&m), pct(p), pct(r));
        }
        h.push_str("</table>");
        h.push_str(&precision_recall_svg(&self.confusion));
        if let Some(plain) = &self.plain {
            let _ = write!(
                h,
                "<h2>FSVM and plain SVM</h2><p>Same data, same kernel and C; the plain SVM gives every sample membership 1.</p>\
                 <table><tr><th>model</th><th>accuracy</th></tr><tr><td>FSVM</td><td>{}</td></tr><tr><td>plain SVM</td><td>{}</td></tr></table>{}",
                pct(self.confusion.accuracy()),
                pct(plain.accuracy()),
                plot::matrix("Confusion matrix (plain SVM)", &plain.classes, &plain.counts)
            );
        }
        if !self.label_noise.is_empty() {
            let _ = write!(
                h,
                "<h2>Accuracy against label noise</h2>{}{}",
                curve_svg("Accuracy against label noise", &self.label_noise, "training labels replaced"),
                curve_table(&self.label_noise)
            );
        }
        if !self.salt_pepper.is_empty() {
            let _ = write!(
                h,
                "<h2>Accuracy against salt-and-pepper noise</h2>{}{}",
                curve_svg("Accuracy against salt-and-pepper noise", &self.salt_pepper, "pixels set black or white"),
                curve_table(&self.salt_pepper)
            );
        }
        h.push_str("</body></html>\n");
        h
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_page_has_every_section() {
        let modes: Vec<String> = ["normal", "a", "b", "c", "d", "e", "f"].iter().map(|s| s.to_string()).collect();
        let counts: Vec<Vec<usize>> =
            (0..7).map(|i| (0..7).map(|j| if i == j { 9 } else { usize::from(j == (i + 1) % 7) }).collect()).collect();
        let c = Confusion { classes: modes, counts };
        let pts =
            vec![NoisePoint { level: 0.0, fsvm: 0.99, svm: 0.98 }, NoisePoint { level: 0.1, fsvm: 0.95, svm: 0.9 }];
        let r = SpotReport {
            data: "d".into(),
            model: "m<".into(),
            captures: (70, 0),
            confusion: c.clone(),
            plain: Some(c),
            label_noise: pts.clone(),
            salt_pepper: pts,
        };
        let html = r.html();
        assert!(html.contains("90.00 %"), "accuracy 63/70");
        // Two matrices, the precision/recall bars, two noise curves.
        assert_eq!(html.matches("<svg").count(), 5);
        assert!(html.contains("plain SVM") && html.contains("pixels set black or white"));
        assert!(html.contains("m&lt;") && !html.contains("<script"));
    }
}
