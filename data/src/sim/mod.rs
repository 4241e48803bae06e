//! The capture simulator: physically grounded captures with ground truth,
//! written in the public formats (FORMATS.md) so that every command reads them
//! like users' files.
//!
//! Every random choice descends from the caller's seed: capture `i` draws from
//! ChaCha8 stream `i + 1` of that seed, the sensor from stream 0, so a data
//! set is identical whatever the number of threads.

pub mod laser;
pub mod multipass;
pub mod narrow_butt;
pub mod noise;
pub mod nugget;
pub mod profile;
pub mod seam;
pub mod sphere;
pub mod target;

use std::path::{Path, PathBuf};

use features::bead::{AcceptanceLimits, verdict};
use features::camera::Calibration;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde_json::json;

use crate::calib::save_calibration;
use crate::capture::{Kind, Sidecar, save_jpeg, save_png8, save_sidecar};
use crate::profile_csv::write_profile_csv;
use crate::{DataError, Result};
use laser::{BeadScene, Conditions, JointScene, Pose, Sensor, Surface, project_world, render, stripe_section_y};

/// Name of the calibration file written beside simulated captures.
pub const CALIBRATION_FILE: &str = "calib.toml";

/// What to simulate.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Scene {
    /// Laser stripe over a butt joint before welding.
    ButtJoint,
    /// Laser stripe over a finished bead (also writes the section's profile CSV).
    Bead,
    /// Laser-profiler sections of ground welds between bevelled plates (CSV only).
    Profile,
    /// A strobed narrow-butt stream: USLS and cross-laser frames alternating.
    NarrowButt,
    /// Strobed L1 / L2 / L3 frames of a multi-pass weld (one stream of `count` frames).
    Multipass,
    /// Resistance spot-weld nuggets under a ring light, seven failure modes.
    Nugget(nugget::NuggetCamera),
}

/// A simulation request.
#[derive(Debug, Clone)]
pub struct SimRequest {
    /// What to simulate.
    pub scene: Scene,
    /// How many captures.
    pub count: usize,
    /// Seed of everything.
    pub seed: u64,
    /// 0: the paper's conditions; 1: the harder domain.
    pub shift: u8,
    /// Output directory (created).
    pub out: PathBuf,
    /// Nuisances left out of the captures (none by default).
    pub without: Nuisances,
}

/// Nuisances of the laser-stripe captures (bead, butt joint) that a
/// simulation can leave out, to measure what each one costs a method.
///
/// Every random choice is still drawn, in the same order, and then
/// dropped: a set without a nuisance holds the same scenes, truth, poses and
/// the rest of the conditions as the full set of that seed, so the two can
/// be compared capture by capture.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Nuisances {
    /// Laser speckle (contrast 0).
    pub speckle: bool,
    /// Steel texture and scratches (uniform steel).
    pub texture: bool,
    /// Glare blobs.
    pub glare: bool,
    /// Spatter dots and streaks.
    pub spatter: bool,
    /// JPEG storage (PNG instead).
    pub jpeg: bool,
    /// The camera's tilt to the wall, about all three axes.
    pub tilt: bool,
    /// Only the tilt's roll, about the axis across the weld: a rotation of
    /// the wall about the stripe itself, which a single stripe cannot see.
    pub roll: bool,
}

/// The switch of one nuisance in a [`Nuisances`].
type NuisanceFlag = fn(&mut Nuisances) -> &mut bool;

/// The nuisances by name, as `--without` takes them.
const NUISANCE_NAMES: [(&str, NuisanceFlag); 7] = [
    ("speckle", |n| &mut n.speckle),
    ("texture", |n| &mut n.texture),
    ("glare", |n| &mut n.glare),
    ("spatter", |n| &mut n.spatter),
    ("jpeg", |n| &mut n.jpeg),
    ("tilt", |n| &mut n.tilt),
    ("roll", |n| &mut n.roll),
];

impl Nuisances {
    /// Parses a comma-separated list of [`NUISANCE_NAMES`] (`speckle,texture,glare,spatter,jpeg,tilt,roll`).
    pub fn parse(list: &str) -> std::result::Result<Self, String> {
        let mut n = Self::default();
        for name in list.split(',').map(str::trim).filter(|x| !x.is_empty()) {
            let Some((_, flag)) = NUISANCE_NAMES.iter().find(|(known, _)| *known == name) else {
                let names: Vec<&str> = NUISANCE_NAMES.iter().map(|(known, _)| *known).collect();
                let (last, rest) = names.split_last().unwrap_or((&"", &[]));
                return Err(format!("unknown nuisance `{name}`; expected {} or {last}", rest.join(", ")));
            };
            *flag(&mut n) = true;
        }
        Ok(n)
    }

    fn apply(&self, pose: &mut Pose, cond: &mut Conditions) {
        if self.speckle {
            cond.speckle_contrast = 0.0;
        }
        if self.texture {
            cond.texture = false;
        }
        if self.glare {
            cond.glare.clear();
        }
        if self.spatter {
            cond.spatter.clear();
        }
        if self.jpeg {
            cond.jpeg_quality = None;
        }
        if self.tilt {
            pose.tilt = nalgebra::Rotation3::identity();
        } else if self.roll {
            let (_, pitch, yaw) = pose.tilt.euler_angles();
            pose.tilt = nalgebra::Rotation3::from_euler_angles(0.0, pitch, yaw);
        }
    }
}

/// What a simulation wrote.
#[derive(Debug, Clone)]
pub struct SimSummary {
    /// Files of the captures (images, or CSVs for profiles), in order.
    pub captures: Vec<PathBuf>,
}

/// Mixed into the seed of the recorded robot poses' noise.
const ROBOT_POSE_SEED: u64 = 0x9E37_79B9_7F4A_7C15;

pub(crate) fn rng_for(seed: u64, stream: u64) -> ChaCha8Rng {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(stream);
    rng
}

/// Runs a simulation, writing captures, sidecars, `calib.toml` and `manifest.csv`.
pub fn simulate(req: &SimRequest) -> Result<SimSummary> {
    if req.count == 0 {
        return Err(DataError::Dataset { path: req.out.clone(), problem: "asked to simulate 0 captures".into() });
    }
    if req.shift > 1 {
        return Err(DataError::Dataset {
            path: req.out.clone(),
            problem: format!("shift {} does not exist; expected 0 or 1", req.shift),
        });
    }
    if req.without != Nuisances::default() && !matches!(req.scene, Scene::Bead | Scene::ButtJoint) {
        return Err(DataError::Dataset {
            path: req.out.clone(),
            problem: "nuisances can be left out of bead and butt-joint captures only".into(),
        });
    }
    std::fs::create_dir_all(&req.out).map_err(|source| DataError::Io { path: req.out.clone(), source })?;
    if req.scene == Scene::NarrowButt {
        return narrow_butt::simulate_stream(req);
    }
    if req.scene == Scene::Multipass {
        return multipass::simulate_stream(req);
    }
    let sensor = Sensor::draw(&mut rng_for(req.seed, 0), req.shift);
    if let Scene::Nugget(camera) = req.scene {
        save_calibration(&nugget::calibration(camera), &req.out.join(CALIBRATION_FILE))?;
    } else if req.scene != Scene::Profile {
        // Bead and joint captures record the mount's pose: the hand-eye is known.
        let calibration =
            Calibration { tool_from_camera: Some(laser::sensor_tool_from_camera()), ..sensor.calibration() };
        save_calibration(&calibration, &req.out.join(CALIBRATION_FILE))?;
    }
    let all = crate::pool::map_indexed(req.count, || (), |_, i| write_one(req, &sensor, i))
        .ok_or_else(|| DataError::Dataset { path: req.out.clone(), problem: "a simulation thread failed".into() })?;
    let mut captures = Vec::with_capacity(all.len());
    let mut manifest = String::from("path,label,split\n");
    for r in all {
        let (path, label) = r?;
        let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
        manifest.push_str(&format!("{name},{label},train\n"));
        captures.push(path);
    }
    let mpath = req.out.join("manifest.csv");
    crate::write_atomic(&mpath, manifest.as_bytes())?;
    Ok(SimSummary { captures })
}

fn write_one(req: &SimRequest, sensor: &Sensor, i: usize) -> Result<(PathBuf, String)> {
    let mut rng = rng_for(req.seed, i as u64 + 1);
    let shift = req.shift;
    let prefix = match req.scene {
        Scene::ButtJoint => "joint",
        Scene::Bead => "bead",
        Scene::Profile => "profile",
        Scene::NarrowButt => "nb",
        Scene::Multipass => "multipass",
        Scene::Nugget(_) => "nugget",
    };
    let stem = format!("{prefix}_{i:05}");
    if let Scene::Nugget(camera) = req.scene {
        return nugget::write_nugget(req, camera, &mut rng, i, &stem);
    }
    if req.scene == Scene::Profile {
        let p = profile::simulate_profile(&mut rng, shift);
        let path = req.out.join(format!("{stem}.csv"));
        write_profile_csv(&path, &p.points)?;
        let t = &p.truth;
        let label = verdict(t.width_mm, t.height_mm, &AcceptanceLimits::default()).0.as_str().to_string();
        let sidecar = Sidecar {
            kind: Kind::Bead,
            calibration: None,
            light: None,
            sequence: Some(i as u64),
            timestamp_us: None,
            robot_pose: None,
            stage_mm: None,
            truth: Some(json!({
                "width_mm": t.width_mm, "height_mm": t.height_mm,
                "start_mm": t.start_mm, "end_mm": t.end_mm,
            })),
        };
        save_sidecar(&path, &sidecar)?;
        return Ok((path, label));
    }
    let mut pose = Pose::draw(&mut rng, sensor, shift);
    let (w, h) = (sensor.camera.width as usize, sensor.camera.height as usize);
    let mut cond = Conditions::draw(&mut rng, shift, w, h);
    req.without.apply(&mut pose, &mut cond);
    let (surface, truth, label, kind): (Box<dyn Surface>, serde_json::Value, String, Kind) = match req.scene {
        Scene::ButtJoint => {
            let joint = JointScene::draw(&mut rng, shift);
            let y = stripe_section_y(&joint, sensor, &pose, joint.joint_x_mm);
            let hj = joint.wall.height_at(joint.joint_x_mm, y);
            let joint_px = project_world(sensor, &pose, joint.joint_x_mm, y, hj);
            let truth = json!({
                "misalignment_mm": joint.misalignment_mm,
                "gap_mm": joint.gap_mm,
                "label": joint.label(),
                "joint_px": joint_px,
            });
            let label = joint.label().to_string();
            (Box::new(joint), truth, label, Kind::ButtJoint)
        }
        Scene::Bead | Scene::Profile | Scene::NarrowButt | Scene::Nugget(_) => {
            let bead = BeadScene::draw(&mut rng, shift);
            let y0 = stripe_section_y(&bead, sensor, &pose, bead.centre_x_mm);
            let (_, _, _, crest0) = bead.section_truth(y0);
            let y = stripe_section_y(&bead, sensor, &pose, crest0);
            let (width, height, toes, crest) = bead.section_truth(y);
            let hc = bead.height(crest, y).unwrap_or(0.0);
            let px = |x: f64, hh: f64| project_world(sensor, &pose, x, stripe_section_y(&bead, sensor, &pose, x), hh);
            let toes_px = [px(toes[0][0], toes[0][1]), px(toes[1][0], toes[1][1])];
            let d = pose.standoff_mm;
            let (v, _) = verdict(width, height, &AcceptanceLimits::default());
            let truth = json!({
                "width_mm": width,
                "height_mm": height,
                "toes_px": toes_px,
                "crest_px": px(crest, hc),
                "start_mm": [toes[0][0], d - toes[0][1]],
                "end_mm": [toes[1][0], d - toes[1][1]],
                "verdict": v.as_str(),
            });
            // The same section as a laser profiler exports it.
            let step = if shift > 0 { 0.1 } else { 0.05 };
            let noise = if shift > 0 { 0.02 } else { 0.008 };
            let scan = profile::profiler_scan(
                &|x| d - bead.height(x, y).unwrap_or(0.0),
                -25.0,
                25.0,
                step,
                noise,
                0.01,
                &mut rng,
            );
            write_profile_csv(&req.out.join(format!("{stem}.csv")), &scan)?;
            (Box::new(bead), truth, v.as_str().to_string(), Kind::Bead)
        }
        Scene::Multipass => {
            return Err(DataError::Dataset {
                path: req.out.clone(),
                problem: "multipass frames are written as one stream".into(),
            });
        }
    };
    let image = render(&mut rng, surface.as_ref(), sensor, &pose, &cond);
    let gray = features::image::GrayImage::from_u8(image.width, image.height, &image.dn)
        .map_err(|e| DataError::Encode { path: req.out.join(&stem), problem: e.to_string() })?;
    let path = match cond.jpeg_quality {
        Some(q) => {
            let p = req.out.join(format!("{stem}.jpg"));
            save_jpeg(&gray, &p, q)?;
            p
        }
        None => {
            let p = req.out.join(format!("{stem}.png"));
            save_png8(&gray, &p)?;
            p
        }
    };
    // A stream of its own, so that the images are the same with and without it.
    let robot_pose = pose.recorded_robot_pose(&mut rng_for(req.seed ^ ROBOT_POSE_SEED, i as u64 + 1));
    let sidecar = Sidecar {
        kind,
        calibration: Some(CALIBRATION_FILE.into()),
        light: Some("laser".into()),
        sequence: Some(i as u64),
        timestamp_us: None,
        robot_pose: Some(robot_pose),
        stage_mm: None,
        truth: Some(truth),
    };
    save_sidecar(&path, &sidecar)?;
    Ok((path, label))
}

/// The directory a simulated capture's calibration lives in.
pub fn calibration_of(dir: &Path) -> PathBuf {
    dir.join(CALIBRATION_FILE)
}

/// Refuses an output directory that exists and holds anything: captures
/// written beside old ones would be missing from the new manifest, and a
/// set would silently mix two seeds. A missing directory is fine (the
/// simulation creates it).
pub fn ensure_empty(dir: &Path) -> Result<()> {
    let has_entries = std::fs::read_dir(dir).is_ok_and(|mut entries| entries.next().is_some());
    if has_entries {
        return Err(DataError::dataset(
            dir,
            "is not empty; simulate into a new or empty directory, so that its manifest lists every capture in it",
        ));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::capture::load_sidecar;

    type TestResult = std::result::Result<(), Box<dyn std::error::Error>>;

    #[test]
    fn an_output_directory_with_anything_in_it_is_refused() -> TestResult {
        let dir = tempfile::tempdir()?;
        ensure_empty(&dir.path().join("new"))?;
        ensure_empty(dir.path())?;
        std::fs::write(dir.path().join("old.png"), b"x")?;
        let e = ensure_empty(dir.path()).err().map(|e| e.to_string()).unwrap_or_default();
        assert!(e.contains("not empty") && e.contains(&dir.path().display().to_string()), "{e}");
        Ok(())
    }

    fn set(name: &str, scene: Scene, without: Nuisances) -> Result<(PathBuf, SimSummary)> {
        let out = std::env::temp_dir().join(format!("weldsight-nuisance-{name}-{}", std::process::id()));
        let req = SimRequest { scene, count: 3, seed: 5, shift: 1, out: out.clone(), without };
        let sim = simulate(&req)?;
        Ok((out, sim))
    }

    #[test]
    fn a_set_without_nuisances_holds_the_same_scenes() -> TestResult {
        let image_only =
            Nuisances { speckle: true, texture: true, glare: true, spatter: true, jpeg: true, ..Nuisances::default() };
        let (full_dir, full) = set("full", Scene::ButtJoint, Nuisances::default())?;
        let (clean_dir, clean) = set("clean", Scene::ButtJoint, image_only)?;
        let (roll_dir, roll) = set("roll", Scene::ButtJoint, Nuisances { roll: true, ..Nuisances::default() })?;
        for ((a, b), c) in full.captures.iter().zip(&clean.captures).zip(&roll.captures) {
            // JPEG at shift 1, PNG without it.
            assert_eq!(a.extension().and_then(|e| e.to_str()), Some("jpg"));
            assert_eq!(b.extension().and_then(|e| e.to_str()), Some("png"));
            let (ta, tb, tc) = (load_sidecar(a)?, load_sidecar(b)?, load_sidecar(c)?);
            let (ta, tb, tc) = (ta.ok_or("sidecar")?.truth, tb.ok_or("sidecar")?.truth, tc.ok_or("sidecar")?.truth);
            // Only the image changes: the scene, the pose and so the truth are the same.
            assert_eq!(ta, tb, "{}", a.display());
            // Without the roll the scene is the same, seen from another pose.
            let (ta, tc) = (ta.ok_or("truth")?, tc.ok_or("truth")?);
            assert_eq!(ta["misalignment_mm"], tc["misalignment_mm"]);
            assert_eq!(ta["gap_mm"], tc["gap_mm"]);
            assert_ne!(ta["joint_px"], tc["joint_px"], "{}: the roll was not removed", c.display());
        }
        for d in [full_dir, clean_dir, roll_dir] {
            let _ = std::fs::remove_dir_all(d);
        }
        Ok(())
    }

    #[test]
    fn nuisance_lists_are_checked() {
        assert_eq!(
            Nuisances::parse("speckle, roll"),
            Ok(Nuisances { speckle: true, roll: true, ..Nuisances::default() })
        );
        assert_eq!(Nuisances::parse(""), Ok(Nuisances::default()));
        assert_eq!(
            Nuisances::parse("speckle,fog"),
            Err("unknown nuisance `fog`; expected speckle, texture, glare, spatter, jpeg, tilt or roll".into())
        );
        for (name, _) in NUISANCE_NAMES {
            assert_ne!(Nuisances::parse(name), Ok(Nuisances::default()), "{name}");
        }
        let e = set("profile", Scene::Profile, Nuisances { glare: true, ..Nuisances::default() });
        assert!(e.is_err_and(|e| e.to_string().contains("bead and butt-joint captures only")));
    }
}
