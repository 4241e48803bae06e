//! `weldsight simulate tracking`: the narrow-butt seam-tracking loop of
//! `motion::tracking` run on the paper's step and on straight and S-curved
//! seams (teaching and welding), each run's time series written as CSV and
//! all of them in one HTML report with plots (`infer::report::plot`).
//!
//! Files in `--out`: `tracking-<seam>-<mode>.csv` (columns `t_s, y_mm,
//! groove_mm, stage_mm, deviation_mm, velocity_mm_s, measured_mm`),
//! `summary.json` (the runs' figures) and `report.html`.

use std::fmt::Write as _;
use std::io::Write;
use std::path::{Path, PathBuf};

use motion::tracking::{Mode, Seam, TrackingParams, TrackingRun, TrackingSummary, simulate};

use crate::error::InferError;
use crate::record::{Format, Record, write_records};
use crate::report::esc;
use crate::report::plot::{Axis, COLOURS, GREY, Legend, Mark, SIZE, Series, Ticks, xy_chart};

/// Most points of one plotted series (the CSV keeps them all).
pub const MAX_PLOT_POINTS: usize = 1500;

/// Which seam.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "cli", derive(clap::ValueEnum))]
pub enum SeamKind {
    /// The 5 mm step response (Fig. 24).
    Step,
    /// A straight groove at 0.5° to the travel.
    Straight,
    /// An S-curved groove (±2 mm over 800 mm).
    SCurve,
}

/// Which experiment.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "cli", derive(clap::ValueEnum))]
pub enum ModeKind {
    /// Path teaching at 3 m/min (§5.3).
    Teach,
    /// Welding at 270 mm/min with thermal deformation and the look-ahead FIFO (§5.4).
    Weld,
}

/// The tracking options of `weldsight simulate tracking` (flattened into `simulate`'s arguments).
#[derive(Debug, Clone, PartialEq, Default)]
#[cfg_attr(feature = "cli", derive(clap::Args))]
pub struct TrackingArgs {
    /// Tracking: the seam (step, straight, s-curve); all three when absent.
    #[cfg_attr(feature = "cli", arg(long = "seam", value_enum))]
    pub seam: Option<SeamKind>,
    /// Tracking: teach or weld; both when absent (the step runs once).
    #[cfg_attr(feature = "cli", arg(long = "mode", value_enum))]
    pub mode: Option<ModeKind>,
    /// Tracking: a TOML file of loop parameters (motion::tracking::TrackingParams fields) overriding the paper's.
    #[cfg_attr(feature = "cli", arg(long = "tracking-params"))]
    pub params: Option<PathBuf>,
}

/// A tracking simulation to run.
#[derive(Debug, Clone, PartialEq)]
pub struct TrackingRequest {
    /// Output directory (created).
    pub out: PathBuf,
    /// Seed of the detection noise.
    pub seed: u64,
    /// What to run.
    pub args: TrackingArgs,
}

/// The seams and modes a request runs.
pub fn runs_of(args: &TrackingArgs) -> Vec<(Seam, Mode)> {
    let seams: Vec<SeamKind> = match args.seam {
        Some(s) => vec![s],
        None => vec![SeamKind::Step, SeamKind::Straight, SeamKind::SCurve],
    };
    let modes: Vec<Mode> = match args.mode {
        Some(ModeKind::Teach) => vec![Mode::Teach],
        Some(ModeKind::Weld) => vec![Mode::Weld],
        None => vec![Mode::Teach, Mode::Weld],
    };
    let mut out = Vec::new();
    for s in seams {
        match s {
            SeamKind::Step => out.push((Seam::paper_step(), Mode::Teach)),
            SeamKind::Straight => out.extend(modes.iter().map(|&m| (Seam::default_straight(), m))),
            SeamKind::SCurve => out.extend(modes.iter().map(|&m| (Seam::default_s_curve(), m))),
        }
    }
    out
}

/// Reads loop parameters (TOML); the paper's when `path` is `None`.
pub fn read_params(path: Option<&Path>) -> Result<TrackingParams, InferError> {
    let Some(path) = path else { return Ok(TrackingParams::default()) };
    let text = std::fs::read_to_string(path).map_err(|source| InferError::Io { path: path.into(), source })?;
    let p: TrackingParams =
        toml::from_str(&text).map_err(|e| InferError::Evaluate(format!("{}: {}", path.display(), e.message())))?;
    p.validate().map_err(|e| InferError::Evaluate(format!("{}: {e}", path.display())))?;
    Ok(p)
}

fn mode_name(m: Mode) -> &'static str {
    match m {
        Mode::Teach => "teach",
        Mode::Weld => "weld",
    }
}

/// Writes one run's series as CSV.
pub fn write_csv(path: &Path, run: &TrackingRun) -> Result<(), InferError> {
    let mut s = String::with_capacity(run.samples.len() * 64 + 80);
    s.push_str("t_s,y_mm,groove_mm,stage_mm,deviation_mm,velocity_mm_s,measured_mm\n");
    for p in &run.samples {
        let _ = writeln!(
            s,
            "{:.6},{:.4},{:.6},{:.6},{:.6},{:.5},{:.6}",
            p.t_s, p.y_mm, p.groove_mm, p.stage_mm, p.deviation_mm, p.velocity_mm_s, p.measured_mm
        );
    }
    std::fs::write(path, s).map_err(|source| InferError::Io { path: path.into(), source })
}

/// Every `k`-th point so that at most [`MAX_PLOT_POINTS`] are drawn.
fn thin(points: Vec<(f64, f64)>) -> Vec<(f64, f64)> {
    let k = points.len().div_ceil(MAX_PLOT_POINTS).max(1);
    points.into_iter().step_by(k).collect()
}

fn plots(run: &TrackingRun) -> String {
    let s = &run.summary;
    let title = format!("{} seam, {}", s.seam, mode_name(s.mode));
    let t: Vec<f64> = run.samples.iter().map(|p| p.t_s).collect();
    let mut html = String::new();
    if s.seam == "step" {
        let pos = thin(run.samples.iter().map(|p| (p.t_s, p.stage_mm)).collect());
        let target = run.samples.first().map_or(0.0, |p| p.groove_mm);
        let x = Axis::spanning("time (s)", t.iter().copied(), Ticks::Number);
        let y = Axis::spanning("stage X (mm)", pos.iter().map(|p| p.1), Ticks::Number).holding(0.0, 1.06 * target);
        let (x0, x1) = (x.min, x.max);
        let band = |f: f64| Series::new("", GREY, vec![(x0, f * target), (x1, f * target)], Mark::Dashed);
        let settle = s.settling_time_s.unwrap_or(f64::NAN);
        html.push_str(&xy_chart(
            &format!("Step response, {target} mm (settling {settle:.3} s within ±5 %)"),
            SIZE,
            (&x, &y),
            &[Series::new("stage X", COLOURS[0], pos, Mark::Line), band(0.95), band(1.05)],
            &[(settle, "settled")],
            Legend::LowerRight,
        ));
        return html;
    }
    let groove = thin(run.samples.iter().map(|p| (p.y_mm, p.groove_mm)).collect());
    let stage = thin(run.samples.iter().map(|p| (p.y_mm, p.stage_mm)).collect());
    let dev = thin(run.samples.iter().map(|p| (p.y_mm, p.deviation_mm)).collect());
    let x = Axis::spanning("position along the seam Y (mm)", groove.iter().map(|p| p.0), Ticks::Number);
    let y = Axis::spanning("X (mm)", groove.iter().chain(&stage).map(|p| p.1), Ticks::Number);
    html.push_str(&xy_chart(
        &format!("Groove and motion path, {title}"),
        SIZE,
        (&x, &y),
        &[
            Series::new("groove", COLOURS[0], groove, Mark::Line),
            Series::new("stage (motion path)", COLOURS[1], stage, Mark::Dashed),
        ],
        &[],
        Legend::UpperLeft,
    ));
    let yd = Axis::spanning("deviation groove − stage (mm)", dev.iter().map(|p| p.1), Ticks::Number);
    html.push_str(&xy_chart(
        &format!("Path deviation, {title} (max {:.3} mm)", s.max_deviation_mm),
        SIZE,
        (&x, &yd),
        &[Series::new("deviation", COLOURS[2], dev, Mark::Line)],
        &[],
        Legend::UpperLeft,
    ));
    html
}

/// The paper's figure for a run, for the report's comparison.
fn paper_figure(s: &TrackingSummary) -> &'static str {
    match (s.seam.as_str(), s.mode) {
        ("step", _) => "settling ≈ 0.333 s within ±5 % (Fig. 24)",
        ("straight", Mode::Teach) => "max deviation < 0.11 mm (Fig. 26a)",
        ("s-curve", Mode::Teach) => "max deviation < 0.17 mm (Fig. 26b)",
        (_, Mode::Weld) => "0.41 mm deformation corrected to ≈ 0.33 mm (Fig. 31)",
        _ => "",
    }
}

/// The HTML report of the runs.
pub fn report_html(params: &TrackingParams, runs: &[TrackingRun]) -> String {
    let mut h = String::from(
        "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><title>weldsight: seam-tracking simulation</title>\
         <style>body{font-family:sans-serif;max-width:1320px;margin:2em auto;color:#222}table{border-collapse:collapse}\
         td,th{border:1px solid #bbb;padding:3px 8px;text-align:right}th{background:#eee;text-align:left}\
         svg{display:inline-block;vertical-align:top;margin:4px}</style></head><body>\n\
         <h1>Seam-tracking simulation (narrow-butt-specular-zeng2016 §5)</h1>\n",
    );
    let _ = write!(
        h,
        "<p>Ts = {:.4} s, Kp = {}, Ki = {}, Kd = {}, vmax = {} mm/s, r = {} mm/px, M = {} rows, processing delay {} s, \
         detection noise {} px (1σ), teaching {} mm/s, welding {} mm/s, look-ahead {} mm, thermal deformation up to {} mm. \
         Velocity lag r·M/Kp = {:.3} s.</p>\n<table><tr><th>run</th><th>periods</th><th>max deviation (mm)</th>\
         <th>RMS (mm)</th><th>predicted lag (mm)</th><th>uncorrected (mm)</th><th>settling (s)</th><th>saturated periods</th>\
         <th>the paper</th></tr>\n",
        params.ts_s,
        params.kp,
        params.ki,
        params.kd,
        params.v_max_mm_s,
        params.mm_per_px,
        params.rows,
        params.processing_delay_s,
        params.noise_px,
        params.teach_speed_mm_s,
        params.weld_speed_mm_s,
        params.lookahead_mm,
        params.thermal_max_mm,
        params.lag_s()
    );
    let opt = |v: Option<f64>, d: usize| v.map_or_else(|| "–".to_string(), |x| format!("{x:.d$}"));
    for r in runs {
        let s = &r.summary;
        let _ = writeln!(
            h,
            "<tr><th>{} {}</th><td>{}</td><td>{:.4}</td><td>{:.4}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td></tr>",
            esc(&s.seam),
            mode_name(s.mode),
            s.periods,
            s.max_deviation_mm,
            s.rms_deviation_mm,
            opt(s.predicted_lag_mm, 4),
            opt(s.uncorrected_max_mm, 3),
            opt(s.settling_time_s, 4),
            s.saturated_periods,
            esc(paper_figure(s))
        );
    }
    h.push_str("</table>\n");
    for r in runs {
        let _ = writeln!(
            h,
            "<h2>{} seam, {}</h2>\n<div>{}</div>",
            esc(&r.summary.seam),
            mode_name(r.summary.mode),
            plots(r)
        );
    }
    h.push_str("</body></html>\n");
    h
}

/// Runs the request: the simulations, their CSVs, `summary.json` and
/// `report.html` in `out`; the summaries printed to `out_stream` (a table or
/// JSON Lines). Returns the runs' summaries.
pub fn run(
    req: &TrackingRequest,
    format: Format,
    out_stream: &mut dyn Write,
) -> Result<Vec<TrackingSummary>, InferError> {
    let params = read_params(req.args.params.as_deref())?;
    std::fs::create_dir_all(&req.out).map_err(|source| InferError::Io { path: req.out.clone(), source })?;
    let mut runs = Vec::new();
    for (seam, mode) in runs_of(&req.args) {
        let r = simulate(&params, &seam, mode, req.seed)?;
        write_csv(&req.out.join(format!("tracking-{}-{}.csv", r.summary.seam, mode_name(r.summary.mode))), &r)?;
        runs.push(r);
    }
    let summaries: Vec<TrackingSummary> = runs.iter().map(|r| r.summary.clone()).collect();
    let json = serde_json::to_string_pretty(&summaries).map_err(|e| InferError::Evaluate(e.to_string()))?;
    let path = req.out.join("summary.json");
    std::fs::write(&path, json + "\n").map_err(|source| InferError::Io { path, source })?;
    let path = req.out.join("report.html");
    std::fs::write(&path, report_html(&params, &runs)).map_err(|source| InferError::Io { path, source })?;
    let records: Vec<Record<&TrackingSummary>> =
        summaries.iter().map(|s| Record::ok(format!("{} {}", s.seam, mode_name(s.mode)), s)).collect();
    let columns = [
        "max_deviation_mm",
        "rms_deviation_mm",
        "predicted_lag_mm",
        "uncorrected_max_mm",
        "settling_time_s",
        "saturated_periods",
    ];
    write_records(out_stream, &mut std::io::sink(), &records, format, &columns)
        .map_err(|source| InferError::Io { path: "<standard output>".into(), source })?;
    Ok(summaries)
}

#[cfg(test)]
mod tests {
    use super::*;

    type R = std::result::Result<(), Box<dyn std::error::Error>>;

    #[test]
    fn every_run_writes_its_csv_and_the_report_holds_the_plots() -> R {
        let dir = tempfile::tempdir()?;
        let req = TrackingRequest { out: dir.path().join("t"), seed: 4, args: TrackingArgs::default() };
        let mut out = Vec::new();
        let sums = run(&req, Format::Json, &mut out)?;
        assert_eq!(sums.len(), 5, "step, straight ×2, s-curve ×2");
        for s in &sums {
            let csv = std::fs::read_to_string(req.out.join(format!("tracking-{}-{}.csv", s.seam, mode_name(s.mode))))?;
            let rows = csv.lines().count();
            assert!(rows > s.periods, "{rows} rows for {} periods", s.periods);
            // The CSV's deviation column gives the summary's maximum (step: after settling).
            if s.seam != "step" && s.mode == Mode::Teach {
                let max = csv
                    .lines()
                    .skip(1)
                    .filter_map(|l| l.split(',').nth(4)?.parse::<f64>().ok())
                    .fold(0.0f64, |a, v| a.max(v.abs()));
                assert!((max - s.max_deviation_mm).abs() < 1e-5, "{max} vs {}", s.max_deviation_mm);
            }
        }
        let step = sums.iter().find(|s| s.seam == "step").ok_or("no step")?;
        assert!((step.settling_time_s.unwrap_or(0.0) - 0.333).abs() < 0.02);
        let html = std::fs::read_to_string(req.out.join("report.html"))?;
        assert_eq!(html.matches("<svg").count(), 1 + 2 * 4, "one step plot, two per seam run");
        assert!(!html.contains("could not be drawn"));
        let text = String::from_utf8(out)?;
        eprintln!("{text}");
        assert_eq!(text.lines().count(), 5);
        Ok(())
    }

    #[test]
    fn bad_params_files_are_named() -> R {
        let dir = tempfile::tempdir()?;
        let p = dir.path().join("p.toml");
        std::fs::write(&p, "kp = -3.0\n")?;
        let e = read_params(Some(&p)).err().map(|e| e.to_string()).unwrap_or_default();
        assert!(e.contains("p.toml") && e.contains("kp"), "{e}");
        std::fs::write(&p, "kpp = 3.0\n")?;
        let e = read_params(Some(&p)).err().map(|e| e.to_string()).unwrap_or_default();
        assert!(e.contains("kpp"), "{e}");
        std::fs::write(&p, "ki = 0.0\nnoise_px = 0.0\n")?;
        let q = read_params(Some(&p))?;
        assert_eq!((q.ki, q.kp), (0.0, 100.0));
        Ok(())
    }
}
