//! Every HTML report rendered by headless Chromium: the alignment CNN's
//! (from evaluation items of known shape, without training a CNN; the
//! trained one is screenshotted by tests/align.rs), the spot-weld ensemble's
//! (`evaluate spot --report` after `train spot` on a tiny set) and the
//! measurement evaluation's (`evaluate measure --report` on a tiny bead and
//! butt-joint set). Each page must carry its plots' axis labels, be
//! self-contained, and render without console errors to a screenshot that is
//! not blank. The screenshots stay under the target dir's
//! `tmp/reports-shots/` for a person to look at.
//!
//! Needs Debian's `chromium`, which `.ci/run` installs.

use std::path::{Path, PathBuf};

use infer::report::align::{EpochMetrics, EvalItem, MetricsFile, render_report};
use serde_json::Value;

mod common;

use common::{TempDir, TestResult, describe, screenshot, weldsight};

/// Where the screenshots are kept (under the target dir, not removed).
fn shots() -> std::io::Result<PathBuf> {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("reports-shots");
    std::fs::create_dir_all(&dir)?;
    Ok(dir)
}

/// The page is self-contained and names every one of `labels`.
fn check_page(html: &str, labels: &[&str]) -> TestResult {
    assert!(!html.contains("src=\"http") && !html.contains("<script"), "the page must be self-contained");
    assert!(!html.contains("plot-error"), "a plot could not be drawn");
    for l in labels {
        assert!(html.contains(l), "the report lacks {l}");
    }
    Ok(())
}

fn s(p: &Path) -> String {
    p.display().to_string()
}

fn run_ok(args: &[&str]) -> Result<std::process::Output, Box<dyn std::error::Error>> {
    let o = weldsight().args(args).output()?;
    if !o.status.success() {
        return Err(format!("weldsight {}: {}", args.join(" "), describe(&o)).into());
    }
    Ok(o)
}

/// `weldsight simulate SCENE [extra] --count COUNT --seed SEED --out DIR`.
fn simulate(scene: &[&str], count: &str, seed: &str, dir: &Path) -> TestResult {
    let mut args = vec!["simulate"];
    args.extend_from_slice(scene);
    let out = s(dir);
    args.extend_from_slice(&["--count", count, "--seed", seed, "--out", &out]);
    run_ok(&args)?;
    Ok(())
}

/// 120 captures over ±2.4 mm: the CNN's probability a steep logistic of
/// |misalignment| − 1 mm, the geometric measurement the truth plus a small
/// deterministic wobble; ten training epochs.
#[test]
fn align_report_renders() -> TestResult {
    let items: Vec<EvalItem> = (0..120)
        .map(|i| {
            let mm = -2.4 + 4.8 * f64::from(i) / 119.0;
            let wobble = 0.15 * (f64::from(i) * 1.7).sin();
            let p = 1.0 / (1.0 + (-8.0 * (mm.abs() - 1.0 + wobble)).exp());
            EvalItem {
                capture: format!("joint_{i:05}.png"),
                truth: Some(usize::from(mm.abs() >= 1.0)),
                misalignment_mm: Some(mm),
                p_misaligned: Some(p),
                geometric: Some(usize::from((mm + wobble).abs() >= 1.0)),
                geometric_mm: Some(mm + wobble),
                ..EvalItem::default()
            }
        })
        .collect();
    let epochs: Vec<EpochMetrics> = (1..=10)
        .map(|e| {
            let f = f64::from(e);
            EpochMetrics {
                epoch: e as usize,
                train_loss: 0.7 / f,
                train_accuracy: 1.0 - 0.4 / f,
                val_loss: 0.75 / f + 0.01,
                val_accuracy: 1.0 - 0.42 / f,
                seconds: 2.0 * f,
            }
        })
        .collect();
    let metrics = MetricsFile { epochs, best_epoch: 10, stopped_early: false, train_samples: 400, val_samples: 100 };
    let html = render_report("weldsight: alignment CNN evaluation", &items, Some(&metrics), &[]);
    check_page(
        &html,
        &[
            "false positive rate",
            "true positive rate",
            "chance",
            "true misalignment (mm)",
            "p(misaligned)",
            "measured misalignment (mm)",
            "epoch",
            "validation",
            "|misalignment| bin, lower edge (mm)",
        ],
    )?;
    let tmp = TempDir::new("report-align")?;
    let page = tmp.join("align.html");
    std::fs::write(&page, html)?;
    screenshot(&page, &shots()?.join("align.png"), (1200, 4200))
}

#[test]
fn spot_report_renders() -> TestResult {
    let tmp = TempDir::new("report-spot")?;
    let (train, test) = (tmp.join("train"), tmp.join("test"));
    simulate(&["nugget", "--camera", "vga"], "14", "31", &train)?;
    simulate(&["nugget", "--camera", "vga"], "7", "32", &test)?;
    let model = tmp.join("spot.json");
    run_ok(&["train", "spot", "--data", &s(&train), "--out", &s(&model)])?;
    let page = tmp.join("spot.html");
    let o = run_ok(&[
        "evaluate",
        "spot",
        "--model",
        &s(&model),
        &s(&test),
        "--train",
        &s(&train),
        "--report",
        &s(&page),
        "--format",
        "json",
    ])?;
    // The summary's confusion matrix names its classes `classes`, as every
    // confusion matrix of the project does.
    let summary: Value = serde_json::from_slice(&o.stdout)?;
    let classes = summary["confusion"]["classes"].as_array().ok_or_else(|| format!("no classes in {summary}"))?;
    assert_eq!(classes.len(), 7, "{summary}");
    assert!(summary["confusion"].get("modes").is_none(), "{summary}");
    let counted: u64 = summary["confusion"]["counts"]
        .as_array()
        .ok_or("counts")?
        .iter()
        .flat_map(|r| r.as_array().into_iter().flatten())
        .filter_map(Value::as_u64)
        .sum();
    let captures = summary["captures"][0].as_u64().unwrap_or(0) - summary["captures"][1].as_u64().unwrap_or(0);
    assert_eq!(counted, captures, "{summary}");
    let html = std::fs::read_to_string(&page)?;
    check_page(
        &html,
        &["predicted", "truth", "training labels replaced", "pixels set black or white", "accuracy", "plain SVM"],
    )?;
    screenshot(&page, &shots()?.join("spot.png"), (1200, 3600))
}

/// `evaluate measure DIR --report` on a simulated set of `scene`; the
/// report's page.
fn measure_report(scene: &str, count: &str, seed: &str, tmp: &Path) -> Result<String, Box<dyn std::error::Error>> {
    let dir = tmp.join(scene);
    simulate(&[scene], count, seed, &dir)?;
    let page = tmp.join(format!("measure-{scene}.html"));
    let o = weldsight().args(["evaluate", "measure", "--format", "json", "--report"]).arg(&page).arg(&dir).output()?;
    // Exit 1 says a capture failed; the report is written all the same.
    assert!(matches!(o.status.code(), Some(0 | 1)), "{}", describe(&o));
    let summary: Value = serde_json::from_slice(&o.stdout)?;
    let section = &summary["sections"][0];
    let measured = section["inputs"].as_u64().unwrap_or(0) - section["failed"].as_u64().unwrap_or(0);
    assert!(measured * 4 >= 3 * count.parse::<u64>()?, "{summary}");
    screenshot(&page, &shots()?.join(format!("measure-{scene}.png")), (1340, 2400))?;
    Ok(std::fs::read_to_string(&page)?)
}

#[test]
fn measure_reports_render_for_beads_and_joints() -> TestResult {
    let tmp = TempDir::new("report-measure")?;
    let bead = measure_report("bead", "8", "51", tmp.path())?;
    check_page(
        &bead,
        &[
            "width error, measured − true (mm)",
            "height error, measured − true (mm)",
            "true width (mm)",
            "true height (mm)",
            "captures",
            "verdict agreement",
        ],
    )?;
    // The bead set's captures and their profile CSVs: two sections.
    assert_eq!(bead.matches("<svg").count(), 8, "a histogram and a scatter per quantity and section");
    let joint = measure_report("butt-joint", "8", "52", tmp.path())?;
    check_page(
        &joint,
        &[
            "misalignment error, measured − true (mm)",
            "gap error, measured − true (mm)",
            "true misalignment (mm)",
            "true gap (mm)",
            "label accuracy",
        ],
    )?;
    assert_eq!(joint.matches("<svg").count(), 4, "a histogram and a scatter per quantity");
    Ok(())
}
