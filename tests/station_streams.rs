//! The station's stream sources on simulated strobed streams, posted all at
//! once to two workers: a narrow-butt frame is answered with what `track
//! narrow-butt` gives it on the frames up to it (the station cannot wait for
//! the next laser frame), its 3-D groove point within the paper's accuracy
//! of the truth; a multipass set's borders are the ones `track multipass`
//! gives, every other frame answered as held; every capture stored once;
//! parts decided from the measured frames; a stream frame without its light
//! or sequence, or that cannot be decoded, refused with the reason, a frame
//! number given twice answered as a failure, and the stream going on.

use std::error::Error;
use std::path::{Path, PathBuf};
use std::time::Duration;

use data::sim::Scene;
use features::multipass::MultipassParams;
use infer::narrow_butt::{StreamOptions, track_stream};
use serde_json::Value;
use station::config::StationConfig;
use station::engine::{Answer, CaptureIn, Refusal, Station};

mod common;

use common::{TempDir, TestResult, sim_set};

type Res<T> = Result<T, Box<dyn Error>>;

/// A station with one stream source `s` of `kind` on `calib` and two workers.
fn station(dir: &Path, kind: &str, calib: &Path, frames_per_part: u32) -> Res<Station> {
    let text = format!(
        "[station]\nname = \"stream-cell\"\ndb = \"sqlite:station.db\"\nworkers = 2\n\n[[source]]\nname = \"s\"\nkind = \"{kind}\"\ncalibration = \"{}\"\nframes_per_part = {frames_per_part}\n",
        calib.display()
    );
    Ok(Station::start(StationConfig::parse(&text, Path::new("station.toml"), dir)?, None)?)
}

fn file_name(p: &Path) -> String {
    p.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default()
}

fn capture(path: &Path, part: Option<&str>) -> Res<CaptureIn> {
    edited(path, |m| {
        if let Some(p) = part {
            m.insert("part".into(), Value::String(p.into()));
        }
    })
}

/// The capture of `path` for source `s`, its sidecar changed by `edit`.
fn edited(path: &Path, edit: impl FnOnce(&mut serde_json::Map<String, Value>)) -> Res<CaptureIn> {
    let mut sidecar: Value = serde_json::from_slice(&std::fs::read(path.with_extension("json"))?)?;
    if let Value::Object(m) = &mut sidecar {
        edit(m);
    }
    Ok(CaptureIn {
        source: Some("s".into()),
        name: file_name(path),
        image: std::fs::read(path)?,
        sidecar: serde_json::to_vec(&sidecar)?,
    })
}

/// Submits every capture before waiting for any (the workers race for them), then waits for each.
fn post_all(st: &Station, caps: Vec<CaptureIn>) -> Res<Vec<Answer>> {
    let tickets = caps.into_iter().map(|c| st.submit(c)).collect::<Result<Vec<_>, Refusal>>()?;
    Ok(tickets.iter().map(|t| t.wait(Duration::from_secs(120))).collect::<Result<Vec<_>, Refusal>>()?)
}

fn stored(a: &Answer) -> Res<Value> {
    Ok(serde_json::from_str(&a.row.result)?)
}

/// A result without what differs between runs and callers: the capture's
/// path, the times, and the laser frames' directories.
fn comparable(mut v: Value) -> Value {
    if let Value::Object(m) = &mut v {
        for k in ["capture", "elapsed_us", "step_us"] {
            m.remove(k);
        }
        if let Some(Value::Array(frames)) = m.get_mut("laser_frames") {
            for f in frames {
                if let Some(s) = f.as_str() {
                    *f = Value::String(file_name(Path::new(s)));
                }
            }
        }
    }
    v
}

fn sidecar_key(path: &Path, key: &str) -> Res<Value> {
    let s: Value = serde_json::from_slice(&std::fs::read(path.with_extension("json"))?)?;
    s.get(key).cloned().ok_or_else(|| format!("{}: no `{key}`", path.display()).into())
}

fn sequence_of(path: &Path) -> Res<u64> {
    sidecar_key(path, "sequence")?
        .as_u64()
        .ok_or_else(|| format!("{}: sequence is not a number", path.display()).into())
}

fn sorted_by_sequence(mut frames: Vec<PathBuf>) -> Res<Vec<PathBuf>> {
    let mut keyed = frames.drain(..).map(|p| Ok((sequence_of(&p)?, p))).collect::<Res<Vec<_>>>()?;
    keyed.sort();
    Ok(keyed.into_iter().map(|(_, p)| p).collect())
}

#[test]
fn narrow_butt_frames_are_answered_as_the_stream_up_to_them() -> TestResult {
    let dir = TempDir::new("st-nb")?;
    let frames = sorted_by_sequence(sim_set(Scene::NarrowButt, 12, 9101, 0, &dir.join("nb"))?)?;
    let lights = frames.iter().map(|p| sidecar_key(p, "light")).collect::<Res<Vec<_>>>()?;
    let usls = lights.iter().filter(|l| l.as_str() == Some("usls")).count();
    assert_eq!(usls, 6, "the simulated stream alternates USLS and laser frames");
    let st = station(dir.path(), "narrow-butt", &dir.join("nb/calib.toml"), usls as u32)?;
    let caps = frames.iter().map(|p| capture(p, Some("seam-1"))).collect::<Res<Vec<_>>>()?;
    let answers = post_all(&st, caps)?;

    let (mut worst_point_mm, mut paths): (f64, usize) = (0.0, 0);
    for (k, (path, answer)) in frames.iter().zip(&answers).enumerate() {
        // The reference: `track narrow-butt` on the frames up to this one.
        let prefix = dir.join(format!("prefix{k}"));
        std::fs::create_dir_all(&prefix)?;
        std::fs::copy(dir.join("nb/calib.toml"), prefix.join("calib.toml"))?;
        for p in &frames[..=k] {
            std::fs::copy(p, prefix.join(file_name(p)))?;
            std::fs::copy(p.with_extension("json"), prefix.join(file_name(&p.with_extension("json"))))?;
        }
        // The sidecars carry each frame's stage row (`stage_mm`), as stage.csv does for track.
        let opts = StreamOptions { stage: Some(dir.join("nb/stage.csv")), ..StreamOptions::default() };
        let (records, _) = track_stream(&prefix, &opts)?;
        let reference = records
            .iter()
            .find(|r| r.capture().ends_with(&file_name(path)))
            .ok_or_else(|| format!("frame {k}: no reference record"))?;
        let got = stored(answer)?;
        assert_eq!(comparable(got.clone()), comparable(reference.to_json()), "frame {k} ({})", file_name(path));
        assert!(!answer.duplicate);
        if got.get("tool_point_mm").is_some() {
            assert!(got.get("path_point_mm").is_some(), "frame {k}: a tool point without its path point: {got}");
            paths += 1;
        }
        // The 3-D groove point against the truth (the paper's 0.05 mm at shift 0).
        if let Some(p) = got.get("groove_point_mm").and_then(Value::as_array) {
            let s: Value = serde_json::from_slice(&std::fs::read(path.with_extension("json"))?)?;
            let t = s.pointer("/truth/groove_point_mm").and_then(Value::as_array).ok_or("no truth point")?;
            let d = p.iter().zip(t).map(|(a, b)| (a.as_f64().unwrap_or(f64::NAN) - b.as_f64().unwrap_or(0.0)).powi(2));
            worst_point_mm = worst_point_mm.max(d.sum::<f64>().sqrt());
        }
    }
    assert!(worst_point_mm <= 0.05, "groove point error {worst_point_mm:.4} mm, over 0.05 mm");
    assert_eq!(paths, usls - 1, "every USLS frame after the first laser frame is on the path");
    // The first USLS frame comes before any laser frame: found, not placed in 3-D.
    let first = stored(&answers[0])?;
    assert_eq!(first.get("ok"), Some(&Value::Bool(true)));
    assert!(first.get("missing").and_then(Value::as_str).is_some_and(|m| m.contains("no laser frame")), "{first}");
    assert!(
        stored(&answers[2])?.get("groove_point_mm").is_some(),
        "the second USLS frame has the first laser frame's plane"
    );
    // Every frame stored once; the part decided at its last USLS frame, warned by the first.
    assert_eq!(st.store().results_since(None, 100)?.map(|r| r.len()), Some(frames.len()));
    let deciding = answers.iter().position(|a| a.part_verdict.is_some()).ok_or("the part was not decided")?;
    assert_eq!(deciding, 10, "decided at the sixth USLS frame");
    let part = st.part("seam-1")?.ok_or("no part")?;
    assert_eq!(part.get("verdict").and_then(Value::as_str), Some("warn"), "{part}");
    // The page's overlay of a stream frame is drawn from its own detections.
    let last = &answers[frames.len() - 2].row.id;
    let png = st.overlay_png(last).ok_or("not among the recent captures")??;
    let drawn = image::load_from_memory(&png)?.to_rgb8();
    assert!(drawn.pixels().any(|p| p[0] != p[1] || p[1] != p[2]), "nothing drawn on the USLS frame");
    st.shutdown();
    Ok(())
}

#[test]
fn multipass_sets_are_the_trackers_and_other_frames_are_held() -> TestResult {
    let dir = TempDir::new("st-mp")?;
    let frames = sorted_by_sequence(sim_set(Scene::Multipass, 24, 9202, 0, &dir.join("mp"))?)?;
    let reference = infer::multipass::track_dir(&dir.join("mp"), None, MultipassParams::default())?;
    assert!(reference.len() >= 4, "{} sets", reference.len());
    let st = station(dir.path(), "multipass", &dir.join("mp/calib.toml"), 60)?;
    let caps = frames.iter().map(|p| capture(p, None)).collect::<Res<Vec<_>>>()?;
    let answers = post_all(&st, caps)?;
    let mut sets = 0;
    for (path, answer) in frames.iter().zip(&answers) {
        let got = stored(answer)?;
        match reference.iter().find(|r| r.capture().ends_with(&file_name(path))) {
            Some(r) => {
                assert_eq!(comparable(got), comparable(r.to_json()), "{}", file_name(path));
                sets += 1;
            }
            None => {
                assert_eq!(got.get("ok"), Some(&Value::Bool(true)), "{got}");
                assert!(got.get("waiting_for").and_then(Value::as_str).is_some(), "{got}");
            }
        }
    }
    assert_eq!(sets, reference.len(), "every set the tracker gives, the station gives");
    assert_eq!(st.store().results_since(None, 100)?.map(|r| r.len()), Some(frames.len()));
    st.shutdown();
    Ok(())
}

#[test]
fn a_stream_frame_without_its_light_or_a_repeated_number_is_answered_and_the_stream_goes_on() -> TestResult {
    let dir = TempDir::new("st-bad")?;
    let frames = sorted_by_sequence(sim_set(Scene::NarrowButt, 4, 9303, 0, &dir.join("nb"))?)?;
    let st = station(dir.path(), "narrow-butt", &dir.join("nb/calib.toml"), 60)?;
    let no_light = edited(&frames[0], |m| {
        m.remove("light");
    })?;
    match st.process(no_light) {
        Err(Refusal::BadSidecar(m)) => assert!(m.contains("`light`") && m.contains("usls or laser"), "{m}"),
        other => return Err(format!("a frame without its light was not refused: {other:?}").into()),
    }
    // An image that cannot be decoded is refused, and its turn passes on to the next frame.
    let mut corrupt = capture(&frames[1], None)?;
    corrupt.image = b"not a png".to_vec();
    match st.process(corrupt) {
        Err(Refusal::Corrupt(m)) => assert!(m.contains(&file_name(&frames[1])), "{m}"),
        other => return Err(format!("a corrupt stream frame was not refused: {other:?}").into()),
    }
    let first = st.process(capture(&frames[0], None)?)?;
    assert_eq!(stored(&first)?.get("ok"), Some(&Value::Bool(true)));
    // Another image claiming frame 0's number.
    let first_number = sequence_of(&frames[0])?;
    let again = edited(&frames[2], |m| {
        m.insert("sequence".into(), Value::from(first_number));
    })?;
    let a = stored(&st.process(again)?)?;
    assert_eq!(a.get("ok"), Some(&Value::Bool(false)));
    assert!(a.get("error").and_then(Value::as_str).is_some_and(|e| e.contains("already taken")), "{a}");
    for p in &frames[1..] {
        let r = stored(&st.process(capture(p, None)?)?)?;
        assert_eq!(r.get("ok"), Some(&Value::Bool(true)), "{r}");
    }
    assert!(st.metrics_text().contains("bad-sidecar"), "the refusal is counted");
    st.shutdown();
    Ok(())
}
