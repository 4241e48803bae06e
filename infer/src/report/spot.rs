//! The spot-weld evaluation report: one self-contained HTML page with inline
//! SVG (no scripts, no external files): the 7×7 confusion matrix, precision
//! and recall per mode, the FSVM beside the plain SVM, and accuracy against
//! label noise and salt-and-pepper noise.

use std::fmt::Write as _;

use serde::Serialize;

pub use crate::evaluate::metrics::Confusion;
use crate::report::esc;

fn pct(x: f64) -> String {
    crate::report::pct(x, 1)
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

fn matrix_svg(c: &Confusion) -> String {
    let n = c.classes.len();
    let (cell, left, top) = (56.0, 90.0, 90.0);
    let size = left + cell * n as f64 + 10.0;
    let mut s = format!(
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{size}" height="{size}" font-family="sans-serif" font-size="11">"#
    );
    for (i, row) in c.counts.iter().enumerate() {
        let total: usize = row.iter().sum::<usize>().max(1);
        for (j, &k) in row.iter().enumerate() {
            let share = k as f64 / total as f64;
            let (x, y) = (left + cell * j as f64, top + cell * i as f64);
            let shade = (255.0 * (1.0 - share)) as u8;
            let color = if i == j {
                format!("rgb({shade},{},{shade})", 200u8.max(shade))
            } else {
                format!("rgb(255,{shade},{shade})")
            };
            let _ =
                write!(s, r##"<rect x="{x}" y="{y}" width="{cell}" height="{cell}" fill="{color}" stroke="#999"/>"##);
            let _ = write!(
                s,
                r#"<text x="{}" y="{}" text-anchor="middle">{k}</text>"#,
                x + cell / 2.0,
                y + cell / 2.0 + 4.0
            );
        }
    }
    for (i, m) in c.classes.iter().enumerate() {
        let y = top + cell * i as f64 + cell / 2.0 + 4.0;
        let _ = write!(s, r#"<text x="{}" y="{y}" text-anchor="end">{}</text>"#, left - 6.0, esc(m));
        let x = left + cell * i as f64 + cell / 2.0;
        let _ = write!(
            s,
            r#"<text x="{x}" y="{}" text-anchor="start" transform="rotate(-45 {x} {})">{}</text>"#,
            top - 8.0,
            top - 8.0,
            esc(m)
        );
    }
    let _ = write!(s, r#"<text x="{}" y="12" text-anchor="middle">predicted</text>"#, left + cell * n as f64 / 2.0);
    let _ = write!(
        s,
        r#"<text x="12" y="{}" transform="rotate(-90 12 {})" text-anchor="middle">truth</text>"#,
        top + cell * n as f64 / 2.0,
        top + cell * n as f64 / 2.0
    );
    s.push_str("</svg>");
    s
}

fn curve_svg(points: &[NoisePoint], xlabel: &str) -> String {
    let (w, h, l, b) = (420.0, 260.0, 50.0, 40.0);
    let xmax = points.iter().map(|p| p.level).fold(0.0, f64::max).max(1e-9);
    let lo = points.iter().flat_map(|p| [p.fsvm, p.svm]).filter(|v| v.is_finite()).fold(1.0, f64::min).min(0.9);
    let ymin = (lo * 10.0).floor() / 10.0;
    let px = |x: f64| l + (w - l - 20.0) * x / xmax;
    let py = |y: f64| (h - b) - (h - b - 20.0) * (y - ymin) / (1.0 - ymin).max(1e-9);
    let mut s = format!(
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{h}" font-family="sans-serif" font-size="11">"#
    );
    let _ = write!(
        s,
        r##"<line x1="{l}" y1="{}" x2="{}" y2="{}" stroke="#000"/><line x1="{l}" y1="20" x2="{l}" y2="{}" stroke="#000"/>"##,
        h - b,
        w - 20.0,
        h - b,
        h - b
    );
    for k in 0..=4 {
        let y = ymin + (1.0 - ymin) * k as f64 / 4.0;
        let _ = write!(s, r#"<text x="{}" y="{}" text-anchor="end">{:.0} %</text>"#, l - 4.0, py(y) + 4.0, 100.0 * y);
    }
    for p in points {
        let _ = write!(
            s,
            r#"<text x="{}" y="{}" text-anchor="middle">{:.0} %</text>"#,
            px(p.level),
            h - b + 14.0,
            100.0 * p.level
        );
    }
    let _ = write!(s, r#"<text x="{}" y="{}" text-anchor="middle">{}</text>"#, (l + w) / 2.0, h - 6.0, esc(xlabel));
    for (name, color, get) in [
        ("FSVM", "#1f77b4", (|p: &NoisePoint| p.fsvm) as fn(&NoisePoint) -> f64),
        ("plain SVM", "#d62728", |p: &NoisePoint| p.svm),
    ] {
        let pts: Vec<String> = points
            .iter()
            .filter(|p| get(p).is_finite())
            .map(|p| format!("{:.1},{:.1}", px(p.level), py(get(p))))
            .collect();
        let _ = write!(s, r#"<polyline fill="none" stroke="{color}" stroke-width="2" points="{}"/>"#, pts.join(" "));
        for p in points.iter().filter(|p| get(p).is_finite()) {
            let _ = write!(s, r#"<circle cx="{:.1}" cy="{:.1}" r="3" fill="{color}"/>"#, px(p.level), py(get(p)));
        }
        let ly = if name == "FSVM" { 30.0 } else { 46.0 };
        let _ = write!(
            s,
            r#"<rect x="{}" y="{}" width="12" height="3" fill="{color}"/><text x="{}" y="{}">{name}</text>"#,
            w - 120.0,
            ly - 4.0,
            w - 104.0,
            ly
        );
    }
    s.push_str("</svg>");
    s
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
            matrix_svg(&self.confusion)
        );
        h.push_str("<h2>Precision and recall</h2><table><tr><th>mode</th><th>precision</th><th>recall</th></tr>");
        for (m, p, r) in self.confusion.precision_recall() {
            let _ = write!(h, "<tr><td>{}</td><td>{}</td><td>{}</td></tr>", esc(&m), pct(p), pct(r));
        }
        h.push_str("</table>");
        if let Some(plain) = &self.plain {
            let _ = write!(
                h,
                "<h2>FSVM and plain SVM</h2><p>Same data, same kernel and C; the plain SVM gives every sample membership 1.</p>\
                 <table><tr><th>model</th><th>accuracy</th></tr><tr><td>FSVM</td><td>{}</td></tr><tr><td>plain SVM</td><td>{}</td></tr></table>{}",
                pct(self.confusion.accuracy()),
                pct(plain.accuracy()),
                matrix_svg(plain)
            );
        }
        if !self.label_noise.is_empty() {
            let _ = write!(
                h,
                "<h2>Accuracy against label noise</h2>{}{}",
                curve_svg(&self.label_noise, "training labels replaced"),
                curve_table(&self.label_noise)
            );
        }
        if !self.salt_pepper.is_empty() {
            let _ = write!(
                h,
                "<h2>Accuracy against salt-and-pepper noise</h2>{}{}",
                curve_svg(&self.salt_pepper, "pixels set black or white"),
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
        assert!(html.contains("90.0 %"), "accuracy 63/70");
        assert_eq!(html.matches("<svg").count(), 4);
        assert!(html.contains("m&lt;") && !html.contains("<script"));
    }
}
