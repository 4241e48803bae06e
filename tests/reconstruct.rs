//! `weldsight simulate seam`, `reconstruct weld` and `plan grind` end to end
//! through the built binary (issue 18): a curved seam with pose noise
//! reconstructed from `poses.csv` with its toe lines within 0.1 mm of the
//! simulator's truth and its width and height within the single-profile
//! accuracy; the grinding path C2, within 0.05 mm of the reconstructed
//! crest, U steps of at most 15 mm and V steps of the wheel's width; and bad
//! input (a rotation that is not one, one pose short, a timestamp off)
//! refused by name with a non-zero exit.

mod common;

use std::path::Path;

use common::{TempDir, TestResult, describe, weldsight};
use serde_json::Value;

/// A CSV's header and its rows of numbers.
type Table = (Vec<String>, Vec<Vec<f64>>);

fn rows(path: &Path) -> Result<Table, Box<dyn std::error::Error>> {
    let text = std::fs::read_to_string(path)?;
    let mut lines = text.lines();
    let head: Vec<String> = lines.next().ok_or("empty csv")?.split(',').map(String::from).collect();
    let body = lines.map(|l| l.split(',').map(|f| f.parse::<f64>().unwrap_or(f64::NAN)).collect()).collect();
    Ok((head, body))
}

fn col(head: &[String], name: &str) -> Result<usize, Box<dyn std::error::Error>> {
    head.iter().position(|h| h == name).ok_or_else(|| format!("no column {name}").into())
}

/// Distance from `p` to the polyline through `pts`, end segments extended.
fn to_line(p: [f64; 3], pts: &[[f64; 3]]) -> f64 {
    let sub = |a: [f64; 3], b: [f64; 3]| [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
    let dot = |a: [f64; 3], b: [f64; 3]| a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
    let last = pts.len().saturating_sub(2);
    pts.windows(2)
        .enumerate()
        .map(|(k, w)| {
            let ab = sub(w[1], w[0]);
            let t = dot(sub(p, w[0]), ab) / dot(ab, ab);
            let t = t.clamp(if k == 0 { f64::NEG_INFINITY } else { 0.0 }, if k == last { f64::INFINITY } else { 1.0 });
            let q = [w[0][0] + ab[0] * t, w[0][1] + ab[1] * t, w[0][2] + ab[2] * t];
            dot(sub(q, p), sub(q, p)).sqrt()
        })
        .fold(f64::INFINITY, f64::min)
}

#[test]
fn a_simulated_seam_is_reconstructed_and_ground_within_the_contract() -> TestResult {
    let dir = TempDir::new("reconstruct")?;
    let sim = dir.join("sim");
    let o = weldsight()
        .args(["simulate", "seam", "--count", "400", "--seed", "4", "--curved", "--pose-noise", "--out"])
        .arg(&sim)
        .output()?;
    assert!(o.status.success(), "{}", describe(&o));
    let weld = dir.join("weld");
    let o = weldsight()
        .args(["reconstruct", "weld", "--profiles"])
        .arg(&sim)
        .arg("--poses")
        .arg(sim.join("poses.csv"))
        .arg("--calib")
        .arg(sim.join("calib.toml"))
        .arg("--out")
        .arg(&weld)
        .output()?;
    assert!(o.status.success(), "{}", describe(&o));
    let summary: Value = serde_json::from_str(&std::fs::read_to_string(weld.join("weld.json"))?)?;
    assert_eq!(summary["profiles"], 400);
    let (th, truth) = rows(&sim.join("seam-truth.csv"))?;
    let (sh, st) = rows(&weld.join("stations.csv"))?;
    let p3 = |h: &[String], r: &[f64], name: &str| -> Result<[f64; 3], Box<dyn std::error::Error>> {
        let c = col(h, &format!("{name}_x_mm"))?;
        Ok([r[c], r[c + 1], r[c + 2]])
    };
    let mut left = Vec::new();
    let mut right = Vec::new();
    for r in &truth {
        left.push(p3(&th, r, "left_toe")?);
        right.push(p3(&th, r, "right_toe")?);
    }
    let (wt, ht) = (col(&th, "width_mm")?, col(&th, "height_mm")?);
    let (ws, hs, is) = (col(&sh, "width_mm")?, col(&sh, "height_mm")?, col(&sh, "index")?);
    let (mut toe, mut werr, mut herr) = (0.0f64, 0.0, 0.0);
    for r in &st {
        for name in ["first_toe", "second_toe"] {
            let p = p3(&sh, r, name)?;
            toe = toe.max(to_line(p, &left).min(to_line(p, &right)));
        }
        let t = truth.get(r[is] as usize).ok_or("station without truth")?;
        werr += (r[ws] - t[wt]).abs();
        herr += (r[hs] - t[ht]).abs();
    }
    let n = st.len() as f64;
    println!("toe lines within {toe:.4} mm, width |err| mean {:.4} mm, height {:.4} mm", werr / n, herr / n);
    assert!(st.len() > 380 && toe < 0.1 && werr / n < 0.1 && herr / n < 0.05);
    // The grinding path.
    let path = dir.join("path.csv");
    let o = weldsight()
        .args(["plan", "grind", "--weld"])
        .arg(&weld)
        .args(["--wheel-width", "4", "--u-step", "15", "--out"])
        .arg(&path)
        .output()?;
    assert!(o.status.success(), "{}", describe(&o));
    let text = String::from_utf8(o.stdout.clone())?;
    println!("{text}");
    let dev: f64 =
        text.split(" mm from the crest").next().and_then(|s| s.rsplit(' ').next()).ok_or("no deviation")?.parse()?;
    assert!(dev < 0.05, "{text}");
    let (ph, pr) = rows(&path)?;
    let (pass, knot, s, off) = (col(&ph, "pass")?, col(&ph, "knot")?, col(&ph, "s_mm")?, col(&ph, "offset_mm")?);
    let knots: Vec<f64> = pr.iter().filter(|r| r[pass] == 0.0 && r[knot] == 1.0).map(|r| r[s]).collect();
    assert!(knots.len() >= 14);
    for w in knots.windows(2) {
        assert!(w[1] - w[0] <= 15.0 + 1e-6 && (w[1] - w[0] - (knots[1] - knots[0])).abs() < 1e-5, "{knots:?}");
    }
    let mut offsets: Vec<f64> = pr.iter().map(|r| r[off]).collect();
    offsets.dedup();
    for w in offsets.windows(2) {
        assert!((w[1] - w[0] - 4.0).abs() < 1e-6, "{offsets:?}");
    }
    Ok(())
}

#[test]
fn mismatched_or_bad_poses_are_refused_by_name() -> TestResult {
    let dir = TempDir::new("reconstruct-bad")?;
    let sim = dir.join("sim");
    let o = weldsight().args(["simulate", "seam", "--count", "30", "--seed", "2", "--out"]).arg(&sim).output()?;
    assert!(o.status.success(), "{}", describe(&o));
    let poses = std::fs::read_to_string(sim.join("poses.csv"))?;
    let lines: Vec<&str> = poses.lines().collect();
    let edit = |k: usize, field: usize, f: &dyn Fn(f64) -> f64| -> String {
        let mut out: Vec<String> = lines.iter().map(|l| l.to_string()).collect();
        if let Some(line) = out.get_mut(k) {
            let mut cells: Vec<String> = line.split(',').map(String::from).collect();
            if let Some(c) = cells.get_mut(field) {
                *c = f(c.parse().unwrap_or(0.0)).to_string();
            }
            *line = cells.join(",");
        }
        out.join("\n")
    };
    let cases = [
        (lines[..lines.len() - 1].join("\n"), "30 profiles but 29 poses"),
        (edit(6, 1, &|t| t + 4000.0), "seam_00005.csv"),
        (edit(3, 9, &|r| r * 3.0 + 0.3), "not a rotation"),
    ];
    for (k, (text, want)) in cases.iter().enumerate() {
        let p = dir.join(format!("poses-{k}.csv"));
        std::fs::write(&p, text)?;
        let o = weldsight()
            .args(["reconstruct", "weld", "--profiles"])
            .arg(&sim)
            .arg("--poses")
            .arg(&p)
            .arg("--calib")
            .arg(sim.join("calib.toml"))
            .arg("--out")
            .arg(dir.join("out"))
            .output()?;
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success() && err.contains(want), "case {k}: {}", describe(&o));
        assert!(!err.contains("panicked"), "{}", describe(&o));
    }
    Ok(())
}
