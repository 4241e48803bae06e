//! Writes the fuzz targets' seed corpus (fuzz/corpus/<target>/seed-*) and
//! the harness's reference calibrations (fuzz/calib/*.toml) from a small
//! simulation (seed 1, shift 0): `cargo run --manifest-path fuzz/Cargo.toml
//! --example make_seeds` from the repository root. Images are reduced by an
//! integer factor to the harness's small sizes.

use std::error::Error;
use std::io::Cursor;
use std::path::{Path, PathBuf};

use data::calib::load_calibration;
use data::capture::{load_capture, save_jpeg, save_png8, save_png16};
use data::sim::nugget::NuggetCamera;
use data::sim::{CALIBRATION_FILE, Scene, SimRequest, simulate};
use features::image::GrayImage;
use weldsight_fuzz::{encode_image, encode_profile, reduce, reduce_by, scaled};

type Res<T> = Result<T, Box<dyn Error>>;

fn sim(scene: Scene, count: usize, name: &str, tmp: &Path) -> Res<(Vec<PathBuf>, PathBuf)> {
    let out = tmp.join(name);
    let req = SimRequest { scene, count, seed: 1, shift: 0, out: out.clone(), without: Default::default() };
    Ok((simulate(&req)?.captures, out))
}

fn write(target: &str, name: &str, bytes: &[u8]) -> Res<()> {
    let dir = Path::new("fuzz/corpus").join(target);
    std::fs::create_dir_all(&dir)?;
    std::fs::write(dir.join(format!("seed-{name}")), bytes)?;
    Ok(())
}

fn light(path: &Path) -> Res<String> {
    Ok(load_capture(path)?.sidecar.and_then(|s| s.light).unwrap_or_default())
}

fn main() -> Res<()> {
    let tmp = std::env::temp_dir().join(format!("weldsight-fuzz-seeds-{}", std::process::id()));
    let (beads, bead_dir) = sim(Scene::Bead, 2, "bead", &tmp)?;
    let (joints, _) = sim(Scene::ButtJoint, 2, "joint", &tmp)?;
    let (profiles, _) = sim(Scene::Profile, 2, "profile", &tmp)?;
    let (spots, _) = sim(Scene::Nugget(NuggetCamera::Vga), 2, "nugget", &tmp)?;
    let (narrow, narrow_dir) = sim(Scene::NarrowButt, 4, "narrow", &tmp)?;
    let (passes, pass_dir) = sim(Scene::Multipass, 9, "multipass", &tmp)?;

    // Reference calibrations of the harness.
    for (dir, name) in [(&bead_dir, "stripe"), (&narrow_dir, "narrow_butt"), (&pass_dir, "multipass")] {
        std::fs::copy(dir.join(CALIBRATION_FILE), Path::new("fuzz/calib").join(format!("{name}.toml")))?;
    }

    // Decoder: one small image in every format weldsight reads.
    let small = reduce(&load_capture(&beads[0])?.image, 20);
    for (ext, save) in [
        ("png", save_png8 as fn(&GrayImage, &Path) -> data::Result<()>),
        ("png16", save_png16),
        ("jpg", |i: &GrayImage, p: &Path| save_jpeg(i, p, 90)),
    ] {
        let path = tmp.join(format!("small.{}", if ext == "png16" { "png" } else { ext }));
        save(&small, &path)?;
        write("decode_image", ext, &std::fs::read(&path)?)?;
    }
    let buf = image::GrayImage::from_raw(small.width() as u32, small.height() as u32, small.to_u8())
        .ok_or("bad seed image")?;
    for (ext, format) in [("tiff", image::ImageFormat::Tiff), ("bmp", image::ImageFormat::Bmp)] {
        let mut bytes = Cursor::new(Vec::new());
        buf.write_to(&mut bytes, format)?;
        write("decode_image", ext, bytes.get_ref())?;
    }

    // Sidecars of every kind.
    for (i, p) in [&beads[0], &joints[0], &spots[0], &narrow[0], &passes[0]].into_iter().enumerate() {
        write("sidecar", &i.to_string(), &std::fs::read(p.with_extension("json"))?)?;
    }

    // Calibrations: TOML and JSON as simulated, and one small enough that the target builds its ray table.
    let stripe = load_calibration(&bead_dir.join(CALIBRATION_FILE))?;
    let narrow_cal = load_calibration(&narrow_dir.join(CALIBRATION_FILE))?;
    let mut seed = vec![0u8];
    seed.extend(std::fs::read(bead_dir.join(CALIBRATION_FILE))?);
    write("calibration", "stripe-toml", &seed)?;
    let mut seed = vec![1u8];
    seed.extend(serde_json::to_string_pretty(&narrow_cal)?.into_bytes());
    write("calibration", "narrow-json", &seed)?;
    let mut seed = vec![2u8];
    seed.extend(toml::to_string(&scaled(&stripe, 128, 96))?.into_bytes());
    write("calibration", "small-toml", &seed)?;

    // Beads reduced by 4 (160x120: at 128x96 the robust method finds too few
    // points near the toes); the first seed uses the derivative method.
    for (i, p) in beads.iter().enumerate() {
        write("bead", &i.to_string(), &encode_image(&reduce(&load_capture(p)?.image, 4), 2 - (i as u8) * 2, &[]))?;
    }
    // Joints reduced by 5 (128x96).
    for (i, p) in joints.iter().enumerate() {
        write("joint", &i.to_string(), &encode_image(&reduce(&load_capture(p)?.image, 5), 0, &[]))?;
    }
    for (i, p) in profiles.iter().enumerate() {
        let mut seed = vec![i as u8];
        seed.extend(encode_profile(&data::profile_csv::read_profile_csv(p)?));
        write("profile", &i.to_string(), &seed)?;
    }
    // Nuggets reduced by 4 (160x120); the second seed uses the paper's chain.
    for (i, p) in spots.iter().enumerate() {
        write("nugget", &i.to_string(), &encode_image(&reduce(&load_capture(p)?.image, 4), (i as u8) * 2, &[]))?;
    }
    // Narrow-butt frames reduced by 10 (160x120), the laser frames by their
    // blocks' brightest pixels (a mean fades the thin lines below the threshold).
    let (mut usls, mut laser) = (0, 0);
    for p in &narrow {
        let is_laser = light(p)? == "laser";
        let img = reduce_by(&load_capture(p)?.image, 10, is_laser);
        if is_laser {
            write("cross_laser", &laser.to_string(), &encode_image(&img, (laser as u8) * 2, &[128, 16]))?;
            laser += 1;
        } else {
            write("groove", &usls.to_string(), &encode_image(&img, (usls as u8) * 2, &[3]))?;
            usls += 1;
        }
    }
    // Multi-pass: the last frame of each light, reduced by 10 (160x120), as one frame set repeated in time.
    let mut frames: [Option<GrayImage>; 3] = Default::default();
    for p in &passes {
        let i = match light(p)?.as_str() {
            "dls-left" => 0,
            "dls-right" => 1,
            _ => 2,
        };
        frames[i] = Some(reduce(&load_capture(p)?.image, 10));
    }
    let mut seed = Vec::new();
    for (i, f) in frames.iter().enumerate() {
        let f = f.as_ref().ok_or("a light is missing from the multi-pass stream")?;
        let bytes = encode_image(f, 0, &[]);
        if i == 0 {
            seed.extend(&bytes);
        } else {
            seed.extend(&bytes[weldsight_fuzz::IMAGE_HEADER..]);
        }
    }
    write("multipass", "0", &seed)?;
    std::fs::remove_dir_all(&tmp)?;
    Ok(())
}
