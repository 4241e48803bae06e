//! End-to-end tests of the alignment CNN: a small model trained on simulated
//! butt joints (once per test binary), its ONNX export checked by
//! `onnx.checker` and run by ONNX Runtime from Rust and from Python against
//! Burn, the vessel decision against the per-frame classes, the bad-input
//! errors, and the HTML report rendered by headless Chromium.
//!
//! Needs the `onnxruntime==1.31.1` and `onnx` Python packages and Debian's
//! `chromium`, which `.ci/run` installs.

use std::error::Error;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::OnceLock;

use burn::tensor::{Device, Tensor, TensorData};
use data::align::AlignPreprocessor;
use infer::align::{AlignSession, find_ort_library};
use serde_json::Value;

mod common;

use common::{TestResult, describe, weldsight};

/// Largest difference in probability allowed between Burn, ort and onnxruntime for Python.
const PARITY_TOL: f64 = 1e-5;
/// Captures of the parity check.
const PARITY_CAPTURES: usize = 100;
/// Accuracy the small CI model must reach on a held-out seed (chance is ≈ 60 %).
const SMALL_MODEL_FLOOR: f64 = 0.85;

fn run(args: &[&str]) -> Result<Output, Box<dyn Error>> {
    Ok(weldsight().args(args).output()?)
}

fn ok(args: &[&str]) -> Result<Output, Box<dyn Error>> {
    let o = run(args)?;
    if !o.status.success() {
        return Err(format!("weldsight {}: {}", args.join(" "), describe(&o)).into());
    }
    Ok(o)
}

fn s(p: &Path) -> String {
    p.display().to_string()
}

/// A directory under the target dir, shared by the tests of this binary.
fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("align-tests")
}

struct Fixture {
    model_dir: PathBuf,
    onnx: PathBuf,
    test_dir: PathBuf,
}

fn build_fixture() -> Result<Fixture, String> {
    let go = || -> Result<Fixture, Box<dyn Error>> {
        let dir = root();
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir)?;
        let train = dir.join("train");
        let test_dir = dir.join("test");
        ok(&["simulate", "butt-joint", "--count", "400", "--seed", "7001", "--out", &s(&train)])?;
        ok(&["simulate", "butt-joint", "--count", "120", "--seed", "7002", "--out", &s(&test_dir)])?;
        let model_dir = dir.join("model");
        ok(&["train", "align", "--data", &s(&train), "--out", &s(&model_dir), "--epochs", "12", "--seed", "3"])?;
        let onnx = dir.join("align.onnx");
        ok(&["export", "align", &s(&model_dir), "--out", &s(&onnx)])?;
        Ok(Fixture { model_dir, onnx, test_dir })
    };
    go().map_err(|e| e.to_string())
}

fn fixture() -> Result<&'static Fixture, Box<dyn Error>> {
    static F: OnceLock<Result<Fixture, String>> = OnceLock::new();
    F.get_or_init(build_fixture).as_ref().map_err(|e| e.clone().into())
}

fn json_lines(o: &Output) -> Result<Vec<Value>, Box<dyn Error>> {
    String::from_utf8_lossy(&o.stdout).lines().map(|l| Ok(serde_json::from_str(l)?)).collect()
}

#[test]
fn small_model_beats_chance_on_a_held_out_seed() -> TestResult {
    let f = fixture()?;
    let metrics: Value = serde_json::from_str(&std::fs::read_to_string(f.model_dir.join("metrics.json"))?)?;
    assert!(metrics["epochs"].as_array().is_some_and(|e| !e.is_empty()));
    let o = ok(&["infer", "align", "--model", &s(&f.onnx), "--format", "json", &s(&f.test_dir)])?;
    let lines = json_lines(&o)?;
    assert_eq!(lines.len(), 120);
    let mut right = 0;
    for l in &lines {
        let cap = l["capture"].as_str().ok_or("capture")?;
        let sc: Value = serde_json::from_str(&std::fs::read_to_string(Path::new(cap).with_extension("json"))?)?;
        let truth = sc["truth"]["label"].as_str().ok_or("truth label")?;
        assert!(l["ok"].as_bool() == Some(true), "{l}");
        assert!(l["elapsed_us"].as_u64().is_some(), "{l}");
        right += usize::from(l["class"].as_str() == Some(truth));
    }
    let acc = right as f64 / lines.len() as f64;
    assert!(acc >= SMALL_MODEL_FLOOR, "accuracy {acc}");
    Ok(())
}

#[test]
fn burn_ort_and_onnxruntime_python_agree() -> TestResult {
    let f = fixture()?;
    let dir = root().join("parity");
    let _ = std::fs::remove_dir_all(&dir);
    ok(&["simulate", "butt-joint", "--count", &PARITY_CAPTURES.to_string(), "--seed", "7003", "--out", &s(&dir)])?;
    let lib = find_ort_library(None)?;
    let mut session = AlignSession::open(&f.onnx, &lib, 1)?;
    let mut pre = AlignPreprocessor::new(session.input_params()?, None)?;
    let n = session.input_len();
    let mut x = Vec::new();
    let mut one = vec![0.0f32; n];
    for p in data::capture::collect_captures(std::slice::from_ref(&dir))? {
        if pre.load(&p, &mut one).is_ok() {
            session.normalise(&mut one);
            x.extend_from_slice(&one);
        }
    }
    let batch = x.len() / n;
    assert!(batch >= PARITY_CAPTURES * 9 / 10, "only {batch} captures preprocessed");
    // ort from Rust.
    let mut p_ort = Vec::new();
    session.run(&x, &mut p_ort)?;
    // Burn.
    let device = Device::flex();
    let (config, model, _) = models::align_cnn::load_bundle(&f.model_dir, &device)?;
    let t = Tensor::<4>::from_data(TensorData::new(x.clone(), [batch, 1, config.rows, config.cols]), &device);
    let pb = model.probabilities(t).into_data();
    let p_burn: Vec<f32> = pb.as_slice::<f32>().map_err(|e| format!("{e:?}"))?.chunks(2).map(|c| c[1]).collect();
    // onnxruntime for Python, after onnx.checker's full check.
    let raw = dir.join("inputs.f32");
    std::fs::write(&raw, x.iter().flat_map(|v| v.to_le_bytes()).collect::<Vec<u8>>())?;
    let script = "import sys, json, numpy as np, onnx, onnxruntime as ort\n\
        m = onnx.load(sys.argv[1]); onnx.checker.check_model(m, full_check=True)\n\
        s = ort.InferenceSession(sys.argv[1], providers=['CPUExecutionProvider'])\n\
        i = s.get_inputs()[0]\n\
        x = np.fromfile(sys.argv[2], dtype='<f4').reshape(int(sys.argv[3]), 1, int(sys.argv[4]), int(sys.argv[5]))\n\
        p = s.run(None, {i.name: x})[0]\n\
        print(json.dumps({'p': [float(v) for v in p[:, 1]], 'meta': {e.key: e.value for e in m.metadata_props}, 'shape': [d.dim_param or d.dim_value for d in m.graph.input[0].type.tensor_type.shape.dim]}))\n";
    let o = Command::new("python3")
        .args(["-c", script, &s(&f.onnx), &s(&raw), &batch.to_string()])
        .args([config.rows.to_string(), config.cols.to_string()])
        .output()?;
    assert!(o.status.success(), "python onnxruntime: {}", describe(&o));
    let py: Value = serde_json::from_slice(&o.stdout)?;
    let p_py: Vec<f64> = py["p"].as_array().ok_or("p")?.iter().filter_map(Value::as_f64).collect();
    assert_eq!(p_py.len(), batch);
    assert_eq!(py["meta"]["weldsight.input_shape"], "1,32,16", "{py}");
    assert!(py["shape"][0].is_string(), "batch axis should be symbolic: {py}");
    let mut worst = 0.0f64;
    for ((&a, &b), &c) in p_burn.iter().zip(&p_ort).zip(&p_py) {
        let (a, b) = (f64::from(a), f64::from(b));
        worst = worst.max((a - b).abs()).max((a - c).abs()).max((b - c).abs());
    }
    assert_eq!(p_burn.len(), p_ort.len());
    assert!(worst <= PARITY_TOL, "largest |Δp| {worst:e}");
    Ok(())
}

#[test]
fn vessel_is_rejected_at_its_first_misaligned_frame() -> TestResult {
    let f = fixture()?;
    let o = ok(&["infer", "align", "--model", &s(&f.onnx), "--format", "json", &s(&f.test_dir)])?;
    let lines = json_lines(&o)?;
    // Frames of one vessel: the test set in sequence order (the names sort so).
    let first_mis = lines.iter().find(|l| l["class"] == "misaligned").and_then(|l| l["capture"].as_str());
    let v = run(&["infer", "vessel", "--model", &s(&f.onnx), "--format", "json", &s(&f.test_dir)])?;
    let rec = json_lines(&v)?.into_iter().next().ok_or("no vessel record")?;
    match first_mis {
        Some(frame) => {
            assert_eq!(rec["verdict"], "reject", "{rec}");
            assert_eq!(rec["deciding_frame"].as_str(), Some(frame), "{rec}");
            let idx = lines.iter().position(|l| l["capture"].as_str() == Some(frame)).ok_or("frame")?;
            assert_eq!(rec["frames_inspected"].as_u64(), Some(idx as u64 + 1), "inspection must stop there");
        }
        None => assert_eq!(rec["verdict"], "accept", "{rec}"),
    }
    // An all-aligned vessel from a manifest with a `vessel` column: accepted.
    let aligned: Vec<&str> =
        lines.iter().filter(|l| l["class"] == "aligned").filter_map(|l| l["capture"].as_str()).take(5).collect();
    let mdir = root().join("vessels");
    std::fs::create_dir_all(&mdir)?;
    let mut manifest = String::from("path,vessel\n");
    for a in &aligned {
        manifest.push_str(&format!("{a},V1\n"));
    }
    if let Some(m) = first_mis {
        manifest.push_str(&format!("{},V2\n{m},V2\n", aligned.first().ok_or("aligned")?));
    }
    std::fs::write(mdir.join("manifest.csv"), manifest)?;
    let v = ok(&["infer", "vessel", "--model", &s(&f.onnx), "--format", "json", &s(&mdir.join("manifest.csv"))])?;
    let recs = json_lines(&v)?;
    assert_eq!(recs[0]["capture"], "V1");
    assert_eq!(recs[0]["verdict"], "accept", "{recs:?}");
    assert_eq!(recs[0]["frames_inspected"].as_u64(), Some(aligned.len() as u64));
    if first_mis.is_some() {
        assert_eq!(recs[1]["verdict"], "reject", "{recs:?}");
        assert_eq!(recs[1]["frames_inspected"].as_u64(), Some(2));
    }
    Ok(())
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

#[test]
fn bad_models_and_libraries_give_clear_errors() -> TestResult {
    let f = fixture()?;
    let dir = root().join("bad-models");
    std::fs::create_dir_all(&dir)?;
    let capture =
        data::capture::collect_captures(std::slice::from_ref(&f.test_dir))?.into_iter().next().ok_or("capture")?;
    // Not ONNX.
    let text = dir.join("notes.onnx");
    std::fs::write(&text, "this is not a model\n")?;
    let o = run(&["infer", "align", "--model", &s(&text), &s(&capture)])?;
    assert_eq!(o.status.code(), Some(1), "{}", describe(&o));
    assert!(stderr(&o).contains("not an ONNX model") && stderr(&o).contains("notes.onnx"), "{}", describe(&o));
    // Another input shape: a model exported with 8 rows but metadata saying 16.
    // Another input shape: a graph with 8 input rows under the metadata of the 32-row model.
    let device = Device::flex();
    let (_, _, meta) = models::align_cnn::load_bundle(&f.model_dir, &device)?;
    let cfg = models::align_cnn::AlignCnnConfig::new().with_rows(8);
    let bytes = models::align_cnn::export_onnx(&cfg, &cfg.init(&device), &meta)?;
    let shaped = dir.join("shape.onnx");
    std::fs::write(&shaped, &bytes)?;
    let o = run(&["infer", "align", "--model", &s(&shaped), &s(&capture)])?;
    assert_eq!(o.status.code(), Some(1), "{}", describe(&o));
    assert!(stderr(&o).contains("expected [batch, 1, 32, 16]"), "{}", describe(&o));
    // Missing library, and a file that is not a library.
    let o =
        run(&["infer", "align", "--model", &s(&f.onnx), "--ort-lib", "/nonexistent/libonnxruntime.so", &s(&capture)])?;
    assert_eq!(o.status.code(), Some(1), "{}", describe(&o));
    assert!(stderr(&o).contains("ONNX Runtime library") && stderr(&o).contains("/nonexistent"), "{}", describe(&o));
    let o = run(&["infer", "align", "--model", &s(&f.onnx), "--ort-lib", &s(&text), &s(&capture)])?;
    assert!(stderr(&o).contains("not a shared library"), "{}", describe(&o));
    let o = weldsight()
        .args(["infer", "align", "--model", &s(&f.onnx), &s(&capture)])
        .env("ORT_DYLIB_PATH", "/nonexistent/lib.so")
        .output()?;
    assert!(stderr(&o).contains("ORT_DYLIB_PATH"), "{}", describe(&o));
    Ok(())
}

#[test]
fn bad_datasets_give_clear_errors_and_unreadable_images_are_listed() -> TestResult {
    let f = fixture()?;
    let dir = root().join("bad-data");
    let _ = std::fs::remove_dir_all(&dir);
    // Empty.
    let empty = dir.join("empty");
    std::fs::create_dir_all(&empty)?;
    let o = run(&["train", "align", "--data", &s(&empty), "--out", &s(&dir.join("m0")), "--epochs", "1"])?;
    assert_eq!(o.status.code(), Some(1), "{}", describe(&o));
    assert!(stderr(&o).contains("no samples"), "{}", describe(&o));
    // Single class: only the aligned rows of the test set's manifest.
    let single = dir.join("single");
    std::fs::create_dir_all(&single)?;
    let mut manifest = String::from("path,label,split\n");
    for (i, p) in data::capture::collect_captures(std::slice::from_ref(&f.test_dir))?.iter().enumerate() {
        let sc: Value = serde_json::from_str(&std::fs::read_to_string(p.with_extension("json"))?)?;
        if sc["truth"]["label"] == "aligned" && i < 60 {
            let name = p.file_name().ok_or("name")?.to_string_lossy().into_owned();
            std::fs::copy(p, single.join(&name))?;
            std::fs::copy(p.with_extension("json"), single.join(&name).with_extension("json"))?;
            manifest.push_str(&format!("{name},aligned,train\n"));
        }
    }
    std::fs::copy(f.test_dir.join("calib.toml"), single.join("calib.toml"))?;
    std::fs::write(single.join("manifest.csv"), &manifest)?;
    let o = run(&["train", "align", "--data", &s(&single), "--out", &s(&dir.join("m1")), "--epochs", "1"])?;
    assert_eq!(o.status.code(), Some(1), "{}", describe(&o));
    assert!(stderr(&o).contains("single-class"), "{}", describe(&o));
    // Unreadable images: listed, and the readable rest trains.
    let mixed = dir.join("mixed");
    std::fs::create_dir_all(&mixed)?;
    let mut manifest = String::from("path,label,split\n");
    for p in data::capture::collect_captures(std::slice::from_ref(&f.test_dir))?.iter().take(80) {
        let sc: Value = serde_json::from_str(&std::fs::read_to_string(p.with_extension("json"))?)?;
        let name = p.file_name().ok_or("name")?.to_string_lossy().into_owned();
        std::fs::copy(p, mixed.join(&name))?;
        std::fs::copy(p.with_extension("json"), mixed.join(&name).with_extension("json"))?;
        manifest.push_str(&format!("{name},{},train\n", sc["truth"]["label"].as_str().ok_or("label")?));
    }
    for bad in ["broken_1.png", "broken_2.png"] {
        std::fs::write(mixed.join(bad), b"\x89PNG\r\n\x1a\nnot really")?;
        manifest.push_str(&format!("{bad},aligned,train\n"));
    }
    std::fs::copy(f.test_dir.join("calib.toml"), mixed.join("calib.toml"))?;
    std::fs::write(mixed.join("manifest.csv"), &manifest)?;
    let o = run(&["train", "align", "--data", &s(&mixed), "--out", &s(&dir.join("m2")), "--epochs", "1"])?;
    assert_eq!(o.status.code(), Some(1), "{}", describe(&o));
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(
        out.contains("skipped") && out.contains("broken_1.png") && out.contains("broken_2.png"),
        "{}",
        describe(&o)
    );
    assert!(dir.join("m2").join("model.bpk").is_file(), "the readable captures should still train: {}", describe(&o));
    Ok(())
}

#[test]
fn report_renders_in_headless_chromium() -> TestResult {
    let f = fixture()?;
    let dir = root().join("report");
    std::fs::create_dir_all(&dir)?;
    let report = dir.join("report.html");
    let metrics = f.model_dir.join("metrics.json");
    ok(&[
        "evaluate",
        "align",
        "--model",
        &s(&f.onnx),
        &s(&f.test_dir),
        "--report",
        &s(&report),
        "--metrics",
        &s(&metrics),
    ])?;
    let o = ok(&[
        "evaluate",
        "align",
        "--model",
        &s(&f.onnx),
        &s(&f.test_dir),
        "--report",
        &s(&report),
        "--format",
        "json",
    ])?;
    let [summary] =
        json_lines(&o)?.try_into().map_err(|v: Vec<Value>| format!("one JSON object expected, got {}", v.len()))?;
    let captures = std::fs::read_dir(&f.test_dir)?
        .filter_map(|e| e.ok())
        .filter(|e| e.path().extension().is_some_and(|x| x == "png" || x == "jpg"))
        .count();
    assert_eq!(summary["captures"].as_u64(), Some(captures as u64), "{summary}");
    let acc = summary["cnn_accuracy"].as_f64().unwrap_or(0.0);
    assert!(acc >= SMALL_MODEL_FLOOR, "CNN accuracy {acc} in {summary}");
    let html = std::fs::read_to_string(&report)?;
    for part in ["Confusion matrix", "ROC", "Training curves", "geometric", "Misclassified", "<svg"] {
        assert!(html.contains(part), "report lacks {part}");
    }
    assert!(!html.contains("src=\"http") && !html.contains("<script"), "the page must be self-contained");
    common::screenshot(&report, &dir.join("shot.png"), (1200, 2000))?;
    Ok(())
}

/// A station's CNN butt-joint source (`method = "cnn"`) labels each posted
/// joint as `weldsight infer align` labels the same file, stores the label
/// as the verdict, and rejects a part (a vessel) at its first misaligned
/// frame, as the LPG paper's rule and `infer vessel` do.
#[test]
fn station_cnn_source_labels_as_infer_align() -> TestResult {
    use station::config::StationConfig;
    use station::engine::{CaptureIn, Station};
    let f = fixture()?;
    let o = ok(&["infer", "align", "--model", &s(&f.onnx), "--format", "json", &s(&f.test_dir)])?;
    let want = json_lines(&o)?;
    let lib = find_ort_library(None)?;
    let dir = root().join("station");
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir)?;
    let text = format!(
        "[station]\nname = \"cnn-cell\"\ndb = \"sqlite:station.db\"\nworkers = 2\nort_lib = \"{}\"\n\n\
         [[source]]\nname = \"joint-cnn\"\nkind = \"butt-joint\"\nmethod = \"cnn\"\nmodel = \"{}\"\n\
         calibration = \"{}\"\nframes_per_part = {}\n",
        s(&lib),
        s(&f.onnx),
        s(&f.test_dir.join("calib.toml")),
        want.len()
    );
    let st = Station::start(StationConfig::parse(&text, Path::new("station.toml"), &dir)?, None)?;
    let mut first_misaligned = None;
    let mut last = None;
    for w in &want {
        let cap = Path::new(w["capture"].as_str().ok_or("capture")?);
        let mut sidecar: Value = serde_json::from_slice(&std::fs::read(cap.with_extension("json"))?)?;
        if let Value::Object(m) = &mut sidecar {
            m.insert("part".into(), Value::String("vessel-1".into()));
        }
        let name = cap.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
        let a = st.process(CaptureIn {
            source: Some("joint-cnn".into()),
            name,
            image: std::fs::read(cap)?,
            sidecar: serde_json::to_vec(&sidecar)?,
        })?;
        let got: Value = serde_json::from_str(&a.row.result)?;
        assert!(a.row.ok, "{}: {}", cap.display(), a.row.result);
        assert_eq!(got["class"], w["class"], "{}", cap.display());
        assert_eq!(a.row.verdict.as_deref(), w["class"].as_str(), "{}", cap.display());
        let (p, q) = (got["p_misaligned"].as_f64().ok_or("p")?, w["p_misaligned"].as_f64().ok_or("p")?);
        assert!((p - q).abs() <= 1e-5, "{}: p {p} against infer align's {q}", cap.display());
        if first_misaligned.is_none() && w["class"] == "misaligned" {
            first_misaligned = Some(a.row.id.clone());
        }
        last = Some(a.row.id);
    }
    let part = st.store().part("vessel-1")?.ok_or("part not stored")?;
    match &first_misaligned {
        Some(id) => {
            assert_eq!(part.verdict, "reject");
            assert_eq!(part.deciding.as_ref(), Some(id), "rejected at its first misaligned frame");
        }
        None => assert_eq!((part.verdict.as_str(), part.inspected), ("accept", want.len() as i64), "{last:?}"),
    }
    assert!(first_misaligned.is_some(), "the held-out set has misaligned joints");
    st.shutdown();
    Ok(())
}
