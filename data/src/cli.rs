//! `weldsight simulate`'s arguments (clap derives, the `cli` feature) beside
//! the requests they fill: [`SimArgs::job`] turns a command line into the
//! simulator request of its kind, so that the binary only parses and runs.
//! The `tracking` kind is the loop of `infer::motion::tracking`, which this
//! crate does not link: its job is [`SimJob::Tracking`], for the caller.

use std::path::PathBuf;

use clap::{Args, ValueEnum};

use crate::sim::nugget::NuggetCamera;
use crate::sim::seam::SeamRequest;
use crate::sim::sphere::SphereRequest;
use crate::sim::target::TargetRequest;
use crate::sim::{Nuisances, Scene, SimRequest};

/// Frames of a multi-pass stream when `--frames` is not given.
pub const MULTIPASS_FRAMES: usize = 30;

/// A count of one or more (`--count`, `--frames`, `--batch`).
pub fn at_least_one(s: &str) -> Result<usize, String> {
    match s.parse::<usize>() {
        Ok(n) if n >= 1 => Ok(n),
        _ => Err(format!("`{s}` is not a whole number of at least 1")),
    }
}

/// What `weldsight simulate` makes.
#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum SimKind {
    /// Laser stripe over a butt joint before welding.
    ButtJoint,
    /// Laser stripe over a finished bead (plus its profile CSV).
    Bead,
    /// Laser-profiler sections of welds between bevelled plates.
    Profile,
    /// A strobed narrow-butt stream (USLS and cross-laser frames alternating, 1600x1200).
    NarrowButt,
    /// Strobed L1 / L2 / L3 frames of a multi-pass weld (one stream; see --frames).
    Multipass,
    /// Resistance spot-weld nuggets in seven failure modes.
    Nugget,
    /// Checkerboard calibration-target captures with truth (truth-calib.toml).
    Target,
    /// Laser profiles of a 25.4 mm sphere at robot poses, for `calibrate hand-eye`.
    Sphere,
    /// Laser profiles along a weld seam (plate or cylinder) with robot poses and truth, for `reconstruct weld`.
    Seam,
    /// The narrow-butt seam-tracking loop (step response, straight and S-curved seams; CSVs and report.html).
    Tracking,
}

/// The camera of simulated nuggets (`--camera`).
#[derive(Debug, Clone, Copy, ValueEnum, Default, PartialEq, Eq)]
pub enum NuggetCameraArg {
    /// The paper's camera, 1292x964.
    #[default]
    Paper,
    /// 640x480.
    Vga,
}

impl From<NuggetCameraArg> for NuggetCamera {
    fn from(c: NuggetCameraArg) -> Self {
        match c {
            NuggetCameraArg::Paper => NuggetCamera::Paper,
            NuggetCameraArg::Vga => NuggetCamera::Vga,
        }
    }
}

/// `weldsight simulate`'s arguments, but for the tracking loop's own.
#[derive(Debug, Args)]
pub struct SimArgs {
    /// What to simulate.
    pub kind: SimKind,
    /// Number of captures (at least 1).
    #[arg(long, default_value_t = 100, value_parser = at_least_one)]
    pub count: usize,
    /// Seed of every random choice.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Output directory.
    #[arg(long)]
    pub out: PathBuf,
    /// Domain: 0 the paper's conditions, 1 harder (tilt, another camera, glare, spatter, JPEG).
    #[arg(long, default_value_t = 0, value_parser = clap::value_parser!(u8).range(0..=1))]
    pub shift: u8,
    /// Frames of a stream (narrow-butt, multipass); overrides --count.
    #[arg(long, value_parser = at_least_one)]
    pub frames: Option<usize>,
    /// Camera of nugget captures.
    #[arg(long, value_enum, default_value_t)]
    pub camera: NuggetCameraArg,
    /// Nuisances to leave out of bead and butt-joint captures, comma-separated
    /// (speckle, texture, glare, spatter, jpeg, tilt, roll); the rest of each
    /// capture is the same as with every nuisance, so the two sets compare.
    #[arg(long, value_parser = Nuisances::parse, default_value = "")]
    pub without: Nuisances,
    /// Target sets: a laser frame per pose (the room dimmed, the stripe on the board).
    #[arg(long)]
    pub laser: bool,
    /// Target sets with `--laser`: a cross-line laser, two sheets in each laser frame (two planes in the truth).
    #[arg(long, requires = "laser")]
    pub cross: bool,
    /// Target sets: the robot's pose (`robot_pose`) in each sidecar, for hand-eye calibration.
    #[arg(long)]
    pub hand_eye: bool,
    /// Seam sets: a circumferential weld on a cylinder instead of a straight weld on a plate.
    #[arg(long)]
    pub curved: bool,
    /// Seam sets: record the robot poses with noise (0.05 mm and 0.05° per axis, 1 σ; FORMATS.md §5 "Seam profiles").
    #[arg(long)]
    pub pose_noise: bool,
}

/// The simulator request a [`SimArgs`] asks for.
#[derive(Debug, Clone)]
pub enum SimJob {
    /// Captures (or profiles) with sidecars and a manifest: [`crate::sim::simulate`].
    Captures(SimRequest),
    /// Checkerboard targets: [`crate::sim::target::simulate_targets`].
    Targets(TargetRequest),
    /// Sphere profiles: [`crate::sim::sphere::simulate_sphere`].
    Sphere(SphereRequest),
    /// Seam profiles: [`crate::sim::seam::simulate_seam`].
    Seam(SeamRequest),
    /// The seam-tracking loop (infer's `motion::tracking`), with `out` and `seed`.
    Tracking,
}

impl SimArgs {
    /// The request of the kind asked for. A stream's `--frames` overrides
    /// `--count`; a multi-pass stream has [`MULTIPASS_FRAMES`] without it.
    pub fn job(&self) -> SimJob {
        let (count, seed, shift, out) = (self.count, self.seed, self.shift, self.out.clone());
        let scene = match self.kind {
            SimKind::Target => {
                let (laser, cross, hand_eye) = (self.laser, self.cross, self.hand_eye);
                return SimJob::Targets(TargetRequest { count, seed, shift, laser, cross, hand_eye, out });
            }
            SimKind::Sphere => return SimJob::Sphere(SphereRequest { count, seed, shift, out }),
            SimKind::Seam => {
                let (curved, pose_noise) = (self.curved, self.pose_noise);
                return SimJob::Seam(SeamRequest { count, seed, shift, curved, pose_noise, out });
            }
            SimKind::Tracking => return SimJob::Tracking,
            SimKind::ButtJoint => Scene::ButtJoint,
            SimKind::Bead => Scene::Bead,
            SimKind::Profile => Scene::Profile,
            SimKind::NarrowButt => Scene::NarrowButt,
            SimKind::Multipass => Scene::Multipass,
            SimKind::Nugget => Scene::Nugget(self.camera.into()),
        };
        let count = self.frames.unwrap_or(if scene == Scene::Multipass { MULTIPASS_FRAMES } else { count });
        SimJob::Captures(SimRequest { scene, count, seed, shift, out, without: self.without })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[derive(Parser)]
    struct Line {
        #[command(flatten)]
        sim: SimArgs,
    }

    fn job(args: &[&str]) -> Result<SimJob, clap::Error> {
        Ok(Line::try_parse_from(std::iter::once("simulate").chain(args.iter().copied()))?.sim.job())
    }

    #[test]
    fn a_stream_counts_frames_and_a_multipass_stream_has_thirty_by_default() -> Result<(), clap::Error> {
        let mp = job(&["multipass", "--out", "mp"])?;
        assert!(matches!(mp, SimJob::Captures(SimRequest { scene: Scene::Multipass, count: MULTIPASS_FRAMES, .. })));
        let nb = job(&["narrow-butt", "--count", "7", "--frames", "3", "--out", "nb"])?;
        assert!(matches!(nb, SimJob::Captures(SimRequest { scene: Scene::NarrowButt, count: 3, .. })), "{nb:?}");
        let n = job(&["nugget", "--camera", "vga", "--seed", "4", "--out", "n"])?;
        let vga = Scene::Nugget(NuggetCamera::Vga);
        assert!(matches!(n, SimJob::Captures(SimRequest { scene, count: 100, seed: 4, .. }) if scene == vga), "{n:?}");
        Ok(())
    }

    #[test]
    fn targets_seams_and_tracking_have_their_own_requests() -> Result<(), clap::Error> {
        let t = job(&["target", "--laser", "--count", "5", "--out", "t"])?;
        assert!(
            matches!(t, SimJob::Targets(TargetRequest { laser: true, cross: false, hand_eye: false, count: 5, .. })),
            "{t:?}"
        );
        let t = job(&["target", "--laser", "--cross", "--out", "t"])?;
        assert!(matches!(t, SimJob::Targets(TargetRequest { laser: true, cross: true, .. })), "{t:?}");
        assert!(job(&["target", "--cross", "--out", "t"]).is_err(), "--cross without --laser was accepted");
        let s = job(&["seam", "--curved", "--shift", "1", "--out", "s"])?;
        assert!(matches!(s, SimJob::Seam(SeamRequest { curved: true, pose_noise: false, shift: 1, .. })), "{s:?}");
        assert!(matches!(job(&["tracking", "--out", "tr"])?, SimJob::Tracking));
        assert!(job(&["bead", "--count", "0", "--out", "b"]).is_err(), "a count of 0 is refused");
        Ok(())
    }
}
