//! `weldsight robot fk|ik|standoff` and `weldsight simulate tracking` end to
//! end through the built binary, on the paper's arm (docs/robot.toml): FK of
//! Table 1's initial configuration, IK giving the FK joints back on one of
//! its branches, every branch reproducing the pose, a standoff over a point,
//! and bad input (a bad D-H field, a matrix that is not a rotation, a pose
//! out of reach, malformed arguments) refused by name with a non-zero exit;
//! the tracking simulation's files and its step response.

mod common;

use std::path::PathBuf;

use common::{TempDir, TestResult, describe, json_lines, weldsight};

fn robot_toml() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("docs/robot.toml")
}

fn dh() -> String {
    robot_toml().display().to_string()
}

#[test]
fn fk_of_the_initial_configuration_is_table_1s() -> TestResult {
    let o = weldsight()
        .args(["robot", "fk", "--dh", &dh(), "--joints", "0,0,0,0,0,0", "--deg", "--format", "json"])
        .output()?;
    assert!(o.status.success(), "{}", describe(&o));
    let v = json_lines(&o)?;
    let r = v.first().ok_or("no record")?;
    let t = &r["tool"]["translation_mm"];
    let at = |i: usize| t[i].as_f64().unwrap_or(f64::NAN);
    assert!((at(0) - 410.0).abs() < 1e-9 && at(1).abs() < 1e-9 && (at(2) - 85.5).abs() < 1e-9, "{}", describe(&o));
    assert_eq!(r["within_limits"], true);
    // The table form prints the same position.
    let o = weldsight().args(["robot", "fk", "--dh", &dh(), "--joints", "0,0,0,0,0,0"]).output()?;
    let text = String::from_utf8(o.stdout.clone())?;
    assert!(o.status.success() && text.contains("410.000") && text.contains("85.500"), "{}", describe(&o));
    Ok(())
}

#[test]
fn ik_returns_every_branch_and_the_fk_joints_among_them() -> TestResult {
    let joints = [10.0, -20.0, 30.0, 40.0, 50.0, -60.0];
    let list = joints.map(|j| j.to_string()).join(",");
    let o =
        weldsight().args(["robot", "fk", "--dh", &dh(), "--joints", &list, "--deg", "--format", "json"]).output()?;
    assert!(o.status.success(), "{}", describe(&o));
    let fk = json_lines(&o)?.into_iter().next().ok_or("no fk record")?;
    let pose = serde_json::json!({"rotation": fk["tool"]["rotation"], "translation_mm": fk["tool"]["translation_mm"]});
    let o =
        weldsight().args(["robot", "ik", "--dh", &dh(), "--pose", &pose.to_string(), "--format", "json"]).output()?;
    assert!(o.status.success(), "{}", describe(&o));
    let branches = json_lines(&o)?;
    assert!(!branches.is_empty() && branches.len() <= 8 && branches.len() % 4 == 0, "{}", describe(&o));
    let mut found = false;
    for b in &branches {
        let got: Vec<f64> = b["joints_deg"].as_array().ok_or("joints")?.iter().filter_map(|x| x.as_f64()).collect();
        found |= got.iter().zip(&joints).all(|(a, w)| (a - w).abs() < 1e-7);
        // Each branch's FK is the pose.
        let list = got.iter().map(|j| j.to_string()).collect::<Vec<_>>().join(",");
        let o = weldsight()
            .args(["robot", "fk", "--dh", &dh(), "--joints", &list, "--deg", "--format", "json"])
            .output()?;
        let back = json_lines(&o)?.into_iter().next().ok_or("no fk record")?;
        for i in 0..3 {
            let d = back["tool"]["translation_mm"][i].as_f64().unwrap_or(f64::NAN)
                - fk["tool"]["translation_mm"][i].as_f64().unwrap_or(f64::NAN);
            assert!(d.abs() < 1e-6, "{b} → {back}");
        }
        assert!(b["branch"].is_string() && b["wrist_sin"].is_number() && b["singular"].is_array());
    }
    assert!(found, "the FK joints are one of the branches: {}", describe(&o));
    // The x,y,z,rx,ry,rz form, within the limits only.
    let o =
        weldsight().args(["robot", "ik", "--dh", &dh(), "--pose", "450,0,100,0,180,0", "--within-limits"]).output()?;
    assert!(o.status.success(), "{}", describe(&o));
    let text = String::from_utf8(o.stdout.clone())?;
    assert!(text.contains("front/") && text.lines().count() >= 2, "{}", describe(&o));
    Ok(())
}

#[test]
fn standoff_over_a_point_gives_the_camera_and_joints() -> TestResult {
    let o = weldsight()
        .args([
            "robot",
            "standoff",
            "--dh",
            &dh(),
            "--point",
            "450,0,-200",
            "--normal",
            "0,0,1",
            "--standoff",
            "150",
            "--tool-from-camera",
            "0,0,50,0,0,0",
            "--format",
            "json",
        ])
        .output()?;
    assert!(o.status.success(), "{}", describe(&o));
    let v = json_lines(&o)?;
    let first = v.first().ok_or("no record")?;
    let cz = first["camera"]["translation_mm"][2].as_f64().unwrap_or(f64::NAN);
    assert!((cz + 50.0).abs() < 1e-9, "the camera 150 mm above z = −200: {}", describe(&o));
    let n = first["branches"].as_u64().unwrap_or(0) as usize;
    assert_eq!(v.len(), 1 + n, "{}", describe(&o));
    Ok(())
}

#[test]
fn bad_input_is_refused_by_name() -> TestResult {
    let dir = TempDir::new("robot")?;
    let bad = dir.join("bad.toml");
    std::fs::write(&bad, std::fs::read_to_string(robot_toml())?.replacen("d_mm = 310.0", "d_mm = -1e9", 1))?;
    let cases: Vec<(Vec<String>, &str)> = vec![
        (
            vec!["fk".into(), "--dh".into(), bad.display().to_string(), "--joints".into(), "0,0,0,0,0,0".into()],
            "joint[3].d_mm",
        ),
        (vec!["fk".into(), "--dh".into(), dh(), "--joints".into(), "0,0,0,0,x,0".into()], "--joints"),
        (vec!["fk".into(), "--dh".into(), dh(), "--joints".into(), "0,0,0".into()], "--joints"),
        (
            vec![
                "ik".into(),
                "--dh".into(),
                dh(),
                "--pose".into(),
                r#"{"rotation":[[1,0,0],[0,1,0],[0,0.5,1]],"translation_mm":[450,0,100]}"#.into(),
            ],
            "not orthonormal",
        ),
        (vec!["ik".into(), "--dh".into(), dh(), "--pose".into(), "2000,0,0,0,0,0".into()], "out of reach"),
        (
            vec![
                "standoff".into(),
                "--dh".into(),
                dh(),
                "--point".into(),
                "450,0,0".into(),
                "--normal".into(),
                "0,0,0".into(),
                "--standoff".into(),
                "100".into(),
            ],
            "normal",
        ),
        (
            vec![
                "fk".into(),
                "--dh".into(),
                dir.join("none.toml").display().to_string(),
                "--joints".into(),
                "0,0,0,0,0,0".into(),
            ],
            "none.toml",
        ),
    ];
    for (args, needle) in cases {
        let o = weldsight().arg("robot").args(&args).output()?;
        assert!(!o.status.success(), "{args:?} should fail: {}", describe(&o));
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(err.contains(needle), "{args:?}: the error names `{needle}`: {}", describe(&o));
        assert!(!err.contains("panicked"), "{}", describe(&o));
    }
    Ok(())
}

#[test]
fn simulate_tracking_writes_the_series_and_the_report() -> TestResult {
    let dir = TempDir::new("tracking")?;
    let out = dir.join("t");
    let o = weldsight()
        .args(["simulate", "tracking", "--out", &out.display().to_string(), "--seam", "step", "--seed", "1"])
        .output()?;
    assert!(o.status.success(), "{}", describe(&o));
    let summary: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("summary.json"))?)?;
    let ts = summary[0]["settling_time_s"].as_f64().unwrap_or(f64::NAN);
    assert!((ts - 0.333).abs() <= 0.02, "settling {ts}: {}", describe(&o));
    assert!(out.join("tracking-step-teach.csv").is_file() && out.join("report.html").is_file());
    let o = weldsight()
        .args([
            "simulate",
            "tracking",
            "--out",
            &dir.join("s").display().to_string(),
            "--seam",
            "s-curve",
            "--mode",
            "teach",
        ])
        .output()?;
    assert!(o.status.success(), "{}", describe(&o));
    let s: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(dir.join("s/summary.json"))?)?;
    let dev = s[0]["max_deviation_mm"].as_f64().unwrap_or(f64::NAN);
    assert!(dev > 0.05 && dev <= 0.17, "S-curve teaching deviation {dev} mm (the paper: < 0.17 mm)");
    Ok(())
}
