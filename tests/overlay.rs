//! `--overlay DIR` end to end: for each command a small simulated set is run
//! with an overlay directory; there must be one PNG per measured capture (or
//! frame set), of the capture's size, equal to the capture in grey except
//! for pixels in the overlay palette, with those pixels where the
//! simulator's truth puts the detections (toes, crest, joint, groove centre,
//! borders, ellipses). A failed overlay write keeps the measurement and
//! exits 1; an overlay never overwrites its capture.

mod common;

use std::path::{Path, PathBuf};
use std::process::Output;

use data::capture::{load_capture, load_sidecar};
use data::sim::Scene;
use data::sim::nugget::NuggetCamera;
use image::{Rgb, RgbImage};
use infer::overlay::{BASE, CENTRE, EDGE, OUTER, POINT, STRIPE, grey_rgb};
use serde_json::Value;

use common::{TempDir, TestResult, describe, json_lines, sim_set, weldsight};

const PALETTE: [Rgb<u8>; 6] = [STRIPE, BASE, POINT, CENTRE, EDGE, OUTER];
/// Window (px, each way) in which a detection's colour must be found around its truth.
const NEAR_PX: i64 = 3;

type R<T> = Result<T, Box<dyn std::error::Error>>;

fn run(args: &[&str], paths: &[&Path]) -> std::io::Result<Output> {
    weldsight().args(args).args(paths).output()
}

/// The overlay of `capture` in `dir`: its size is the capture's, and it is
/// the capture in grey except for palette pixels (at least one, at most
/// `max_share` of the image). Returns the overlay and the capture's truth.
fn checked_overlay(dir: &Path, capture: &Path, max_share: f64) -> R<(RgbImage, Value)> {
    let stem = capture.file_stem().ok_or("no stem")?.to_string_lossy().to_string();
    let png = dir.join(format!("{stem}.png"));
    let overlay = image::open(&png).map_err(|e| format!("{}: {e}", png.display()))?.to_rgb8();
    let input = load_capture(capture)?;
    let grey = grey_rgb(&input.image);
    assert_eq!(overlay.dimensions(), grey.dimensions(), "{}: size", png.display());
    let mut drawn = 0usize;
    for (o, g) in overlay.pixels().zip(grey.pixels()) {
        if o != g {
            assert!(
                PALETTE.contains(o),
                "{}: pixel {o:?} is neither the capture's {g:?} nor a palette colour",
                png.display()
            );
            drawn += 1;
        }
    }
    let share = drawn as f64 / f64::from(overlay.width() * overlay.height());
    assert!(drawn > 0 && share <= max_share, "{}: {drawn} pixels drawn ({:.2} %)", png.display(), 100.0 * share);
    let truth = load_sidecar(capture)?.and_then(|s| s.truth).unwrap_or(Value::Null);
    Ok((overlay, truth))
}

/// Whether a pixel of one of `colours` lies within [`NEAR_PX`] of `p`.
fn near(img: &RgbImage, p: [f64; 2], colours: &[Rgb<u8>]) -> bool {
    let (u0, v0) = (p[0].round() as i64, p[1].round() as i64);
    (-NEAR_PX..=NEAR_PX).any(|du| {
        (-NEAR_PX..=NEAR_PX).any(|dv| {
            let (u, v) = (u0 + du, v0 + dv);
            u >= 0 && v >= 0 && img.get_pixel_checked(u as u32, v as u32).is_some_and(|px| colours.contains(px))
        })
    })
}

fn point(v: &Value) -> Option<[f64; 2]> {
    Some([v.get(0)?.as_f64()?, v.get(1)?.as_f64()?])
}

fn grey_at(img: &RgbImage, u: f64, v: f64) -> bool {
    img.get_pixel_checked(u.round() as u32, v.round() as u32).is_some_and(|p| p.0[0] == p.0[1] && p.0[1] == p.0[2])
}

/// The captures whose records are ok, from JSON Lines.
fn ok_captures(o: &Output) -> R<Vec<PathBuf>> {
    Ok(json_lines(o)?
        .iter()
        .filter(|r| r["ok"] == Value::Bool(true))
        .filter_map(|r| r["capture"].as_str().map(PathBuf::from))
        .collect())
}

fn pngs(dir: &Path) -> R<usize> {
    Ok(std::fs::read_dir(dir)?
        .filter(|e| e.as_ref().is_ok_and(|e| e.path().extension().is_some_and(|x| x == "png")))
        .count())
}

#[test]
fn bead_overlays_mark_the_true_toes_and_crest() -> TestResult {
    let tmp = TempDir::new("overlay-bead")?;
    let (data, out) = (tmp.join("beads"), tmp.join("out"));
    let captures = sim_set(Scene::Bead, 4, 31, 0, &data)?;
    let o = run(&["measure", "bead", "--format", "json", "--overlay"], &[&out, &data])?;
    assert!(o.status.success(), "{}", describe(&o));
    let ok = ok_captures(&o)?;
    assert_eq!(ok.len(), captures.len(), "{}", describe(&o));
    assert_eq!(pngs(&out)?, captures.len());
    for c in &captures {
        let (img, truth) = checked_overlay(&out, c, 0.05)?;
        for t in truth["toes_px"].as_array().ok_or("toes_px")? {
            let t = point(t).ok_or("toe")?;
            assert!(near(&img, t, &[POINT]), "{}: no toe mark near the true toe {t:?}", c.display());
        }
        let crest = point(&truth["crest_px"]).ok_or("crest_px")?;
        assert!(near(&img, crest, &[CENTRE]), "{}: no crest mark near {crest:?}", c.display());
        // Between the toes, under the bead: the base lines.
        assert!(img.pixels().any(|p| *p == BASE), "{}: no base line", c.display());
        // Far above the stripe: the capture as it was.
        assert!(grey_at(&img, crest[0], (crest[1] - 80.0).max(0.0)), "{}", c.display());
    }
    Ok(())
}

#[test]
fn joint_overlays_mark_the_true_joint() -> TestResult {
    let tmp = TempDir::new("overlay-joint")?;
    let (data, out) = (tmp.join("joints"), tmp.join("out"));
    sim_set(Scene::ButtJoint, 4, 32, 0, &data)?;
    let o = run(&["measure", "butt-joint", "--format", "json", "--overlay"], &[&out, &data])?;
    let ok = ok_captures(&o)?;
    assert!(ok.len() >= 3, "{}", describe(&o));
    assert_eq!(pngs(&out)?, ok.len(), "one overlay per measured capture");
    for c in &ok {
        let (img, truth) = checked_overlay(&out, c, 0.05)?;
        let joint = point(&truth["joint_px"]).ok_or("joint_px")?;
        assert!(near(&img, joint, &[CENTRE, POINT]), "{}: nothing drawn at the true joint {joint:?}", c.display());
        for colour in [STRIPE, BASE, POINT] {
            assert!(img.pixels().any(|p| *p == colour), "{}: no {colour:?}", c.display());
        }
        assert!(grey_at(&img, joint[0], (joint[1] - 80.0).max(0.0)), "{}", c.display());
    }
    Ok(())
}

#[test]
fn narrow_butt_overlays_follow_the_true_groove() -> TestResult {
    let tmp = TempDir::new("overlay-nb")?;
    let (data, out) = (tmp.join("nb"), tmp.join("out"));
    let frames = sim_set(Scene::NarrowButt, 4, 101, 0, &data)?;
    let o = run(&["track", "narrow-butt", "--format", "json", "--overlay"], &[&out, &data])?;
    let ok = ok_captures(&o)?;
    assert_eq!(ok.len(), frames.len(), "{}", describe(&o));
    assert_eq!(pngs(&out)?, frames.len());
    let mut usls = 0;
    for c in &ok {
        let (img, truth) = checked_overlay(&out, c, 0.05)?;
        match truth.get("groove_u_px").and_then(Value::as_array) {
            Some(us) => {
                usls += 1;
                // Every 50th row with a true centre where the tracker drew one
                // (its ROI): the centre line is near the truth.
                let drawn = |v: usize| (0..img.width()).any(|u| img.get_pixel(u, v as u32) == &CENTRE);
                let rows: Vec<(usize, f64)> = us
                    .iter()
                    .enumerate()
                    .filter_map(|(v, u)| Some((v, u.as_f64()?)))
                    .step_by(50)
                    .filter(|&(v, _)| drawn(v))
                    .collect();
                assert!(rows.len() >= 6, "{}: centre drawn on {} sampled rows", c.display(), rows.len());
                let hits = rows.iter().filter(|&&(v, u)| near(&img, [u, v as f64], &[CENTRE])).count();
                assert!(
                    hits * 10 >= rows.len() * 9,
                    "{}: centre near the truth on {hits} of {} rows",
                    c.display(),
                    rows.len()
                );
                assert!(img.pixels().any(|p| *p == EDGE), "{}: no groove edges", c.display());
            }
            None => {
                for colour in [BASE, STRIPE] {
                    assert!(img.pixels().any(|p| *p == colour), "{}: laser frame without {colour:?}", c.display());
                }
            }
        }
    }
    assert_eq!(usls, 2, "two USLS frames of four");
    Ok(())
}

#[test]
fn multipass_overlays_mark_the_true_borders() -> TestResult {
    let tmp = TempDir::new("overlay-mp")?;
    let (data, out) = (tmp.join("mp"), tmp.join("out"));
    sim_set(Scene::Multipass, 15, 7, 0, &data)?;
    let o = run(&["track", "multipass", "--format", "json", "--overlay"], &[&out, &data])?;
    assert!(o.status.success(), "{}", describe(&o));
    let ok = ok_captures(&o)?;
    assert!(ok.len() >= 2, "{}", describe(&o));
    assert_eq!(pngs(&out)?, ok.len(), "one overlay per frame set");
    let (mut truth_borders, mut hits) = (0, 0);
    for c in &ok {
        let (img, truth) = checked_overlay(&out, c, 0.05)?;
        let (us, vs) = (truth["borders_u_px"].as_array().ok_or("u")?, truth["borders_v_px"].as_array().ok_or("v")?);
        for (u, v) in us.iter().zip(vs) {
            let (Some(u), Some(v)) = (u.as_f64(), v.as_f64()) else { continue };
            truth_borders += 1;
            hits += usize::from(near(&img, [u, v], &[EDGE, POINT]));
        }
        assert!(grey_at(&img, 2.0, 2.0), "{}: the corner is drawn on", c.display());
    }
    assert!(truth_borders > 0 && hits * 10 >= truth_borders * 9, "{hits} of {truth_borders} true borders marked");
    Ok(())
}

#[test]
fn nugget_overlays_lie_on_the_true_ellipses() -> TestResult {
    let tmp = TempDir::new("overlay-spot")?;
    let (train, test, out) = (tmp.join("train"), tmp.join("test"), tmp.join("out"));
    sim_set(Scene::Nugget(NuggetCamera::Vga), 42, 1, 0, &train)?;
    let captures = sim_set(Scene::Nugget(NuggetCamera::Vga), 4, 2, 0, &test)?;
    let model = tmp.join("m.json");
    let o = run(&["train", "spot", "--data"], &[&train, Path::new("--out"), &model])?;
    assert!(o.status.success(), "{}", describe(&o));
    let mut args: Vec<&Path> = vec![Path::new("--model"), &model, Path::new("--overlay"), &out];
    args.extend(captures.iter().map(PathBuf::as_path));
    let o = run(&["infer", "spot", "--format", "json"], &args)?;
    let ok = ok_captures(&o)?;
    assert!(ok.len() >= 3, "{}", describe(&o));
    assert_eq!(pngs(&out)?, ok.len());
    for c in &ok {
        let (img, truth) = checked_overlay(&out, c, 0.08)?;
        for (key, colour) in [("outer", OUTER), ("inner", POINT)] {
            let e = &truth[key];
            let f = |k: &str| e[k].as_f64().ok_or(format!("truth.{key}.{k}"));
            let (cx, cy, a, b, angle) = (f("cx")?, f("cy")?, f("a")?, f("b")?, f("angle_deg")?.to_radians());
            let on = (0..16)
                .filter(|i| {
                    let t = std::f64::consts::TAU * f64::from(*i) / 16.0;
                    let (x, y) = (a * t.cos(), b * t.sin());
                    near(
                        &img,
                        [cx + angle.cos() * x - angle.sin() * y, cy + angle.sin() * x + angle.cos() * y],
                        &[colour],
                    )
                })
                .count();
            assert!(on >= 14, "{}: {key} ellipse drawn near {on} of 16 true points", c.display());
        }
        assert!(grey_at(&img, 2.0, 2.0), "{}", c.display());
    }
    Ok(())
}

/// The overlay directory is a file: every overlay fails, every measurement
/// is still printed, each failure is a warning, and the exit status is 1.
/// An overlay directory that is the captures' own is refused the same way
/// and the captures are untouched.
#[test]
fn a_failed_overlay_keeps_the_measurement() -> TestResult {
    let tmp = TempDir::new("overlay-fail")?;
    let data = tmp.join("beads");
    let captures = sim_set(Scene::Bead, 2, 33, 0, &data)?;
    let blocker = tmp.join("not-a-dir");
    std::fs::write(&blocker, b"a file")?;
    let o = run(&["measure", "bead", "--format", "json", "--overlay"], &[&blocker, &data])?;
    assert_eq!(o.status.code(), Some(1), "{}", describe(&o));
    assert_eq!(ok_captures(&o)?.len(), captures.len(), "{}", describe(&o));
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(stderr.matches("overlay not written").count(), captures.len(), "{stderr}");
    let before: Vec<Vec<u8>> = captures.iter().map(std::fs::read).collect::<Result<_, _>>()?;
    let o = run(&["measure", "bead", "--format", "json", "--overlay"], &[&data, &data])?;
    assert_eq!(o.status.code(), Some(1), "{}", describe(&o));
    assert_eq!(ok_captures(&o)?.len(), captures.len());
    assert!(String::from_utf8_lossy(&o.stderr).contains("is the capture itself"), "{}", describe(&o));
    let after: Vec<Vec<u8>> = captures.iter().map(std::fs::read).collect::<Result<_, _>>()?;
    assert!(before == after, "a capture was overwritten");
    Ok(())
}
