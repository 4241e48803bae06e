//! The measurement evaluation's report (`evaluate measure DIR --report
//! FILE.html`): one self-contained HTML page (inline SVG, no scripts, no
//! external files) of [`crate::evaluate::measure::Report`]. Per section (bead,
//! butt joint, profile) the summary figures as a table, and per measured
//! quantity a histogram of the signed error `measured − truth` and the error
//! against the true value, so that a bias, a tail or an error that grows with
//! the quantity shows at a glance where the table only gives its size.

use std::fmt::Write as _;
use std::path::Path;

use crate::Result;
use crate::evaluate::measure::{QuantityPairs, Report, Section};
use crate::report::esc;
use crate::report::plot::{self, Axis, COLOURS, GREY, Legend, Mark, SIZE, Series, Ticks};

/// Fewest and most histogram bins.
pub const BINS: (usize, usize) = (4, 30);

/// Bins of a histogram of `n` values: √n, within [`BINS`].
pub fn bin_count(n: usize) -> usize {
    ((n as f64).sqrt().ceil() as usize).clamp(BINS.0, BINS.1)
}

/// A quantity's words and unit from its key: `width_mm` → (`width`, `mm`).
pub fn words_and_unit(name: &str) -> (String, &'static str) {
    match name.strip_suffix("_mm") {
        Some(stem) => (stem.replace('_', " "), "mm"),
        None => (name.replace('_', " "), ""),
    }
}

fn with_unit(what: &str, unit: &str) -> String {
    if unit.is_empty() { what.to_string() } else { format!("{what} ({unit})") }
}

/// The signed errors of `q` in [`bin_count`] bins: `(lower, upper, count)`.
pub fn error_bins(q: &QuantityPairs) -> Vec<(f64, f64, usize)> {
    let e = q.errors();
    plot::bins(&e, bin_count(e.len()))
}

/// The histogram of one quantity's errors and its error against the truth.
fn quantity_plots(section: &Section, q: &QuantityPairs) -> String {
    let (words, unit) = words_and_unit(&q.name);
    let errors = q.errors();
    let error_label = with_unit(&format!("{words} error, measured − true"), unit);
    let hist = plot::histogram(
        &format!("{}: {words} error ({} inputs)", section.what, errors.len()),
        SIZE,
        &error_label,
        &errors,
        bin_count(errors.len()),
        COLOURS[0],
    );
    let x = Axis::spanning(with_unit(&format!("true {words}"), unit), q.pairs.iter().map(|p| p.0), Ticks::Number);
    let y = Axis::spanning(error_label, errors.iter().copied(), Ticks::Number).holding(0.0, 0.0);
    let points: Vec<(f64, f64)> = q.pairs.iter().map(|&(t, m)| (t, m - t)).collect();
    let scatter = plot::xy_chart(
        &format!("{}: {words} error against the true {words}", section.what),
        SIZE,
        (&x, &y),
        // Unnamed: the axis says what the points are, and a legend would
        // hide some of them.
        &[
            Series::new("", COLOURS[1], points, Mark::Points),
            Series::new("", GREY, vec![(x.min, 0.0), (x.max, 0.0)], Mark::Dashed),
        ],
        &[],
        Legend::UpperRight,
    );
    format!("<div class=\"pair\">{hist}{scatter}</div>")
}

/// The summary table of a section (the figures `evaluate measure` prints).
fn summary_table(s: &Section) -> String {
    let mut t = String::from(
        "<table><tr><th>quantity</th><th>n</th><th>mean |e|</th><th>median |e|</th><th>max |e|</th>\
         <th>mean |e| / truth</th><th>median |e| / truth</th><th>max |e| / truth</th><th>bias</th></tr>",
    );
    for (name, q) in &s.quantities {
        let (words, unit) = words_and_unit(name);
        let _ = write!(
            t,
            "<tr><td>{}</td><td>{}</td><td>{:.4}</td><td>{:.4}</td><td>{:.4}</td><td>{}</td><td>{}</td><td>{}</td>\
             <td>{:+.4}</td></tr>",
            esc(&with_unit(&words, unit)),
            q.n,
            q.mean_abs,
            q.median_abs,
            q.max_abs,
            crate::report::pct(q.mean_rel, 2),
            crate::report::pct(q.median_rel, 2),
            crate::report::pct(q.max_rel, 2),
            q.bias
        );
    }
    t.push_str("</table>");
    t
}

/// The HTML page of a measurement evaluation.
pub fn render(report: &Report) -> String {
    let dir = report.dir.display().to_string();
    let mut h = format!(
        "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><title>weldsight: measurements against truth in {}</title>\
         <style>body{{font-family:sans-serif;max-width:1320px;margin:2em auto;color:#222}}table{{border-collapse:collapse}}\
         td,th{{border:1px solid #bbb;padding:3px 8px;text-align:right}}th{{background:#eee}}\
         .pair svg{{display:inline-block;vertical-align:top;margin:4px}}</style></head><body>\n\
         <h1>Measurements against truth</h1><p>Directory <code>{}</code>; errors are measured − true.</p>",
        esc(&dir),
        esc(&dir)
    );
    for s in &report.sections {
        let _ = write!(
            h,
            "<h2>{} [{}]</h2><p>{} inputs, {} failed{}.</p>{}",
            esc(&s.what),
            esc(&s.method),
            s.inputs,
            s.failed,
            s.median_elapsed_us.map_or(String::new(), |us| format!(", median {us:.0} µs each")),
            summary_table(s)
        );
        if let Some((name, a)) = &s.labels {
            let _ =
                write!(h, "<p>{}: {} of {} = {}.</p>", esc(name), a.equal, a.n, crate::report::pct(a.fraction(), 2));
        }
        if !s.failures.is_empty() {
            h.push_str("<p>First failures:</p><ul>");
            for (input, e) in &s.failures {
                let _ = write!(h, "<li><code>{}</code>: {}</li>", esc(input), esc(e));
            }
            h.push_str("</ul>");
        }
        for q in &s.pairs {
            if q.pairs.is_empty() {
                let _ = write!(h, "<p>No input of this section has a {} and its truth.</p>", esc(&q.name));
            } else {
                h.push_str(&quantity_plots(s, q));
            }
        }
    }
    h.push_str("</body></html>\n");
    h
}

/// Writes [`render`]'s page to `path` atomically.
pub fn write(report: &Report, path: &Path) -> Result<()> {
    data::write_atomic(path, render(report).as_bytes())?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::evaluate::measure::{EvalMethod, evaluate_dir};

    type TestResult = std::result::Result<(), Box<dyn std::error::Error>>;

    fn temp(tag: &str) -> std::path::PathBuf {
        let nanos = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_nanos());
        std::env::temp_dir().join(format!("weldsight-measure-report-{tag}-{}-{nanos}", std::process::id()))
    }

    /// A simulated bead set: every measured capture is one pair per
    /// quantity, and the histogram holds each once.
    #[test]
    fn histograms_hold_every_measured_capture_once() -> TestResult {
        let dir = temp("bead");
        let req = data::sim::SimRequest {
            scene: data::sim::Scene::Bead,
            count: 8,
            seed: 41,
            shift: 0,
            out: dir.clone(),
            without: Default::default(),
        };
        data::sim::simulate(&req)?;
        let report = evaluate_dir(&dir, EvalMethod::Robust);
        std::fs::remove_dir_all(&dir).ok();
        let report = report?;
        // A bead set holds the stripe captures and their profile CSVs.
        let what: Vec<&str> = report.sections.iter().map(|s| s.what.as_str()).collect();
        assert_eq!(what, ["bead", "profile"]);
        for s in &report.sections {
            let measured = s.inputs - s.failed;
            assert!(measured >= 6, "{}: {measured} of {} measured", s.what, s.inputs);
            assert_eq!(s.pairs.len(), 2);
            for (q, (name, stats)) in s.pairs.iter().zip(&s.quantities) {
                assert_eq!(&q.name, name);
                assert_eq!(q.pairs.len(), measured, "{name}");
                assert_eq!(stats.n, measured, "{name}");
                let counts: usize = error_bins(q).iter().map(|b| b.2).sum();
                assert_eq!(counts, measured, "{name}");
                // The pairs are the statistics' source: the same bias.
                let bias = q.errors().iter().sum::<f64>() / measured as f64;
                assert!((bias - stats.bias).abs() < 1e-12, "{name}: {bias} vs {}", stats.bias);
            }
        }
        let html = render(&report);
        assert_eq!(html.matches("<svg").count(), 8, "a histogram and a scatter per quantity and section");
        assert!(html.contains("profile: height error") && html.contains("bead: width error against the true width"));
        for label in ["width error, measured − true (mm)", "true height (mm)", "captures"] {
            assert!(html.contains(label), "{label} missing");
        }
        assert!(!html.contains("<script") && !html.contains("plot-error"));
        Ok(())
    }

    #[test]
    fn bins_and_units_from_names() {
        assert_eq!(bin_count(0), 4);
        assert_eq!(bin_count(100), 10);
        assert_eq!(bin_count(10_000), 30);
        assert_eq!(words_and_unit("misalignment_mm"), ("misalignment".to_string(), "mm"));
        assert_eq!(words_and_unit("score"), ("score".to_string(), ""));
        let q = QuantityPairs { name: "gap_mm".into(), pairs: vec![(1.0, 1.1), (2.0, 1.9), (3.0, 3.0)] };
        let e = q.errors();
        assert!((e[0] - 0.1).abs() < 1e-12 && (e[1] + 0.1).abs() < 1e-12 && e[2].abs() < 1e-12);
        assert_eq!(error_bins(&q).iter().map(|b| b.2).sum::<usize>(), 3);
    }
}
