//! `weldsight robot fk|ik|standoff`: the D-H table read from `robot.toml`
//! (docs/motion.md, the paper's arm in docs/robot.toml), joint and pose
//! arguments parsed, and the results of `motion::{dh, ik, standoff}`
//! printed as a table or JSON Lines, one record per result (FORMATS.md §4).
//!
//! Pose syntax (`--pose`, `--tool-from-camera`): either `x,y,z,rx,ry,rz` in
//! mm and degrees with `R = Rz(rz)·Ry(ry)·Rx(rx)` (roll–pitch–yaw, the
//! paper's Eq. 4), or a JSON object `{"rotation": [[…],[…],[…]],
//! "translation_mm": [x, y, z]}` like FORMATS.md's `robot_pose` (a rotation
//! that is not one is an error). Joints (`--joints`): six comma-separated
//! angles, radians unless `--deg`.

use std::io::Write;
use std::path::{Path, PathBuf};

use features::calib::Pose;
use motion::dh::{Arm, DhTable, N_JOINTS, RigidPose, pose_from_xyz_rpy, xyz_rpy_of};
use motion::ik::{self, IkSolution};
use motion::standoff::{Standoff, flange_for_camera};
use serde::Serialize;

use crate::error::InferError;
use crate::record::{Format, Record, write_records};

/// How results are printed.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
#[cfg_attr(feature = "cli", derive(clap::ValueEnum))]
pub enum RobotFormat {
    /// Aligned columns.
    #[default]
    Table,
    /// JSON Lines, one record per result.
    Json,
}

impl From<RobotFormat> for Format {
    fn from(f: RobotFormat) -> Self {
        match f {
            RobotFormat::Table => Format::Table,
            RobotFormat::Json => Format::Json,
        }
    }
}

/// `weldsight robot …`.
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(feature = "cli", derive(clap::Subcommand))]
pub enum RobotCommand {
    /// Forward kinematics: the flange and tool poses of six joint angles.
    Fk(FkRequest),
    /// Inverse kinematics: every branch (up to 8) of a tool pose, with joint limits and singularities.
    Ik(IkRequest),
    /// The camera standoff pose over a surface point and normal (spot-weld-fsvm-2020 Eq. 1), and the joints for it.
    Standoff(StandoffRequest),
}

/// `weldsight robot fk`.
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(feature = "cli", derive(clap::Args))]
pub struct FkRequest {
    /// The arm's D-H table (TOML, docs/motion.md; the paper's arm: docs/robot.toml).
    #[cfg_attr(feature = "cli", arg(long))]
    pub dh: PathBuf,
    /// Six joint angles, comma-separated: `j1,j2,j3,j4,j5,j6` (radians, or degrees with --deg).
    #[cfg_attr(feature = "cli", arg(long, allow_hyphen_values = true))]
    pub joints: String,
    /// The joint angles are in degrees.
    #[cfg_attr(feature = "cli", arg(long))]
    pub deg: bool,
    /// Output format.
    #[cfg_attr(feature = "cli", arg(long, value_enum, default_value_t))]
    pub format: RobotFormat,
}

/// `weldsight robot ik`.
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(feature = "cli", derive(clap::Args))]
pub struct IkRequest {
    /// The arm's D-H table (TOML, docs/motion.md).
    #[cfg_attr(feature = "cli", arg(long))]
    pub dh: PathBuf,
    /// The tool pose `base_from_tool`: `x,y,z,rx,ry,rz` (mm, deg, R = Rz·Ry·Rx) or JSON `{"rotation":[[..]],"translation_mm":[..]}`.
    #[cfg_attr(feature = "cli", arg(long, allow_hyphen_values = true))]
    pub pose: String,
    /// Only the branches within the joint limits.
    #[cfg_attr(feature = "cli", arg(long))]
    pub within_limits: bool,
    /// Output format.
    #[cfg_attr(feature = "cli", arg(long, value_enum, default_value_t))]
    pub format: RobotFormat,
}

/// `weldsight robot standoff`.
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(feature = "cli", derive(clap::Args))]
pub struct StandoffRequest {
    /// The arm's D-H table (TOML, docs/motion.md).
    #[cfg_attr(feature = "cli", arg(long))]
    pub dh: PathBuf,
    /// The surface point in the base frame: `x,y,z` (mm).
    #[cfg_attr(feature = "cli", arg(long, allow_hyphen_values = true))]
    pub point: String,
    /// The outward surface normal: `nx,ny,nz` (any length).
    #[cfg_attr(feature = "cli", arg(long, allow_hyphen_values = true))]
    pub normal: String,
    /// Camera-to-point distance along the normal (mm).
    #[cfg_attr(feature = "cli", arg(long))]
    pub standoff: f64,
    /// Turn of the camera about its optical axis (deg).
    #[cfg_attr(feature = "cli", arg(long, default_value_t = 0.0, allow_hyphen_values = true))]
    pub roll: f64,
    /// The camera on the tool, `tool_from_camera` (pose syntax as --pose of `ik`); the identity when absent.
    #[cfg_attr(feature = "cli", arg(long, allow_hyphen_values = true, conflicts_with = "calib"))]
    pub tool_from_camera: Option<String>,
    /// A calibration file whose `tool_from_camera` (hand-eye) places the camera on the tool.
    #[cfg_attr(feature = "cli", arg(long))]
    pub calib: Option<PathBuf>,
    /// Output format.
    #[cfg_attr(feature = "cli", arg(long, value_enum, default_value_t))]
    pub format: RobotFormat,
}

/// A pose as printed: position, roll–pitch–yaw and the matrix.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct PoseOut {
    /// Translation (mm).
    pub translation_mm: [f64; 3],
    /// Roll–pitch–yaw `[rx, ry, rz]` (deg), `R = Rz(rz)·Ry(ry)·Rx(rx)`.
    pub rpy_deg: [f64; 3],
    /// Row-major rotation.
    pub rotation: [[f64; 3]; 3],
}

impl PoseOut {
    /// The printed form of a pose.
    pub fn of(p: &Pose) -> Self {
        let v = xyz_rpy_of(p);
        Self {
            translation_mm: [v[0], v[1], v[2]],
            rpy_deg: [v[3], v[4], v[5]],
            rotation: RigidPose::from_pose(p).rotation,
        }
    }
}

/// `robot fk`'s result.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FkResult {
    /// The joints (deg).
    pub joints_deg: [f64; N_JOINTS],
    /// Tool position (mm), for the table.
    pub x_mm: f64,
    /// .
    pub y_mm: f64,
    /// .
    pub z_mm: f64,
    /// Tool roll–pitch–yaw (deg), for the table.
    pub rx_deg: f64,
    /// .
    pub ry_deg: f64,
    /// .
    pub rz_deg: f64,
    /// `base_from_flange`.
    pub flange: PoseOut,
    /// `base_from_tool` (the flange when the table has no tool).
    pub tool: PoseOut,
    /// Every joint within its limits.
    pub within_limits: bool,
    /// The joints outside their limits (numbered from 1).
    pub outside_limits: Vec<usize>,
}

/// One `robot ik` branch.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct IkResult {
    /// `front|back / up|down / noflip|flip`.
    pub branch: String,
    /// The joints (deg).
    pub joints_deg: [f64; N_JOINTS],
    /// Every joint within its limits.
    pub within_limits: bool,
    /// The joints outside their limits (numbered from 1).
    pub outside_limits: Vec<usize>,
    /// `|sin q5|` (0: wrist singular).
    pub wrist_sin: f64,
    /// Wrist centre to joint 1's singular set (mm).
    pub shoulder_mm: f64,
    /// `|sin β|` of the elbow (0: stretched or folded).
    pub elbow_sin: f64,
    /// The singular neighbourhoods the branch is in (`wrist`, `shoulder`, `elbow`).
    pub singular: Vec<&'static str>,
    /// The full solution.
    pub solution: IkSolution,
}

/// `robot standoff`'s result (one record; its IK branches follow as `ik` records).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct StandoffResult {
    /// `base_from_camera`.
    pub camera: PoseOut,
    /// `base_from_flange` that puts the camera there.
    pub flange: PoseOut,
    /// `base_from_tool`.
    pub tool: PoseOut,
    /// Branches found / within the limits.
    pub branches: usize,
    /// Of those, within the joint limits.
    pub within_limits: usize,
}

/// Reads and validates a D-H table (TOML).
pub fn read_dh(path: &Path) -> Result<Arm, InferError> {
    let text = std::fs::read_to_string(path).map_err(|source| InferError::Io { path: path.into(), source })?;
    let table: DhTable =
        toml::from_str(&text).map_err(|e| InferError::Evaluate(format!("{}: {}", path.display(), e.message())))?;
    Arm::new(&table).map_err(|e| InferError::Evaluate(format!("{}: {e}", path.display())))
}

/// `n` comma-separated numbers; `what` names the argument in the error.
pub fn parse_numbers<const N: usize>(s: &str, what: &str) -> Result<[f64; N], InferError> {
    let parts: Vec<&str> = s.split(',').map(str::trim).collect();
    if parts.len() != N {
        return Err(InferError::Evaluate(format!(
            "{what}: expected {N} comma-separated numbers, got {} in `{s}`",
            parts.len()
        )));
    }
    let mut out = [0.0; N];
    for (i, (o, p)) in out.iter_mut().zip(&parts).enumerate() {
        *o = p
            .parse::<f64>()
            .ok()
            .filter(|v| v.is_finite())
            .ok_or_else(|| InferError::Evaluate(format!("{what}: value {} `{p}` is not a finite number", i + 1)))?;
    }
    Ok(out)
}

/// A pose argument: `x,y,z,rx,ry,rz` (mm, deg) or a JSON `{rotation, translation_mm}`.
pub fn parse_pose(s: &str, what: &str) -> Result<Pose, InferError> {
    let t = s.trim();
    if t.starts_with('{') {
        let r: RigidPose = serde_json::from_str(t)
            .map_err(|e| InferError::Evaluate(format!("{what}: not a {{rotation, translation_mm}} object: {e}")))?;
        Ok(r.to_pose(what)?)
    } else {
        Ok(pose_from_xyz_rpy(parse_numbers::<6>(t, what)?, what)?)
    }
}

fn outside(s: &[bool; N_JOINTS]) -> Vec<usize> {
    s.iter().enumerate().filter(|(_, o)| **o).map(|(i, _)| i + 1).collect()
}

fn deg(j: &[f64; N_JOINTS]) -> [f64; N_JOINTS] {
    j.map(f64::to_degrees)
}

/// Forward kinematics.
pub fn fk(req: &FkRequest) -> Result<FkResult, InferError> {
    let arm = read_dh(&req.dh)?;
    let mut j = parse_numbers::<N_JOINTS>(&req.joints, "--joints")?;
    if req.deg {
        j = j.map(f64::to_radians);
    }
    let flange = arm.base_from_flange(&j)?;
    let tool = arm.base_from_tool(&j)?;
    let t = PoseOut::of(&tool);
    let out = outside(&arm.outside_limits(&j));
    Ok(FkResult {
        joints_deg: deg(&j),
        x_mm: t.translation_mm[0],
        y_mm: t.translation_mm[1],
        z_mm: t.translation_mm[2],
        rx_deg: t.rpy_deg[0],
        ry_deg: t.rpy_deg[1],
        rz_deg: t.rpy_deg[2],
        flange: PoseOut::of(&flange),
        tool: t,
        within_limits: out.is_empty(),
        outside_limits: out,
    })
}

fn ik_result(s: &IkSolution) -> IkResult {
    let b = s.branch;
    let name = |v: &dyn erased::Name| v.name();
    let mut singular = Vec::new();
    if s.singularity.wrist {
        singular.push("wrist");
    }
    if s.singularity.shoulder {
        singular.push("shoulder");
    }
    if s.singularity.elbow {
        singular.push("elbow");
    }
    IkResult {
        branch: format!("{}/{}/{}", name(&b.shoulder), name(&b.elbow), name(&b.wrist)),
        joints_deg: deg(&s.joints),
        within_limits: s.within_limits,
        outside_limits: outside(&s.outside_limits),
        wrist_sin: s.singularity.wrist_sin,
        shoulder_mm: s.singularity.shoulder_mm,
        elbow_sin: s.singularity.elbow_sin,
        singular,
        solution: *s,
    }
}

/// The branches' names as printed.
mod erased {
    use motion::ik::{Elbow, Shoulder, Wrist};

    pub trait Name {
        fn name(&self) -> &'static str;
    }
    impl Name for Shoulder {
        fn name(&self) -> &'static str {
            match self {
                Shoulder::Front => "front",
                Shoulder::Back => "back",
            }
        }
    }
    impl Name for Elbow {
        fn name(&self) -> &'static str {
            match self {
                Elbow::Up => "up",
                Elbow::Down => "down",
            }
        }
    }
    impl Name for Wrist {
        fn name(&self) -> &'static str {
            match self {
                Wrist::NoFlip => "noflip",
                Wrist::Flip => "flip",
            }
        }
    }
}

/// Inverse kinematics of a tool pose: every branch.
pub fn ik(req: &IkRequest) -> Result<Vec<IkResult>, InferError> {
    let arm = read_dh(&req.dh)?;
    let pose = parse_pose(&req.pose, "--pose")?;
    let sols = ik::solve_tool(&arm, &pose)?;
    Ok(sols.iter().filter(|s| s.within_limits || !req.within_limits).map(ik_result).collect())
}

/// The standoff pose and its branches.
pub fn standoff(req: &StandoffRequest) -> Result<(StandoffResult, Vec<IkResult>), InferError> {
    let arm = read_dh(&req.dh)?;
    let point = parse_numbers::<3>(&req.point, "--point")?;
    let normal = parse_numbers::<3>(&req.normal, "--normal")?;
    let tool_from_camera = match (&req.tool_from_camera, &req.calib) {
        (Some(s), _) => parse_pose(s, "--tool-from-camera")?,
        (None, Some(path)) => {
            let calib = data::calib::load_calibration(path)?;
            let t = calib.tool_from_camera.ok_or_else(|| {
                InferError::Calibration(format!("{}: no tool_from_camera (run `calibrate hand-eye`)", path.display()))
            })?;
            RigidPose { rotation: t.rotation, translation_mm: t.translation_mm }
                .to_pose(&format!("{}: tool_from_camera", path.display()))?
        }
        (None, None) => Pose::identity(),
    };
    let req_m = Standoff { point_mm: point, normal, standoff_mm: req.standoff, roll_deg: req.roll };
    let camera = req_m.base_from_camera()?;
    let flange = flange_for_camera(&arm, &camera, &tool_from_camera);
    let tool = flange.compose(&arm.flange_from_tool);
    let sols = ik::solve(&arm, &flange)?;
    let results: Vec<IkResult> = sols.iter().map(ik_result).collect();
    Ok((
        StandoffResult {
            camera: PoseOut::of(&camera),
            flange: PoseOut::of(&flange),
            tool: PoseOut::of(&tool),
            branches: sols.len(),
            within_limits: sols.iter().filter(|s| s.within_limits).count(),
        },
        results,
    ))
}

/// Table columns of `ik` records.
const IK_COLUMNS: [&str; 7] =
    ["joints_deg", "within_limits", "outside_limits", "wrist_sin", "shoulder_mm", "elbow_sin", "singular"];
/// Table columns of `fk` records.
const FK_COLUMNS: [&str; 8] = ["x_mm", "y_mm", "z_mm", "rx_deg", "ry_deg", "rz_deg", "within_limits", "outside_limits"];

/// Runs a `robot` command, writing its records to `out` (errors of a table
/// to `errors`). An error (bad table, bad argument, pose out of reach) is
/// returned, not printed.
pub fn run(cmd: &RobotCommand, out: &mut dyn Write, errors: &mut dyn Write) -> Result<(), InferError> {
    let io = |source| InferError::Io { path: PathBuf::from("<standard output>"), source };
    match cmd {
        RobotCommand::Fk(req) => {
            let r = fk(req)?;
            write_records(out, errors, &[Record::ok("fk", r)], req.format.into(), &FK_COLUMNS).map_err(io)
        }
        RobotCommand::Ik(req) => {
            let rs: Vec<Record<IkResult>> =
                ik(req)?.into_iter().map(|r| Record::ok(format!("ik {}", r.branch), r)).collect();
            write_records(out, errors, &rs, req.format.into(), &IK_COLUMNS).map_err(io)
        }
        RobotCommand::Standoff(req) => {
            let (s, branches) = standoff(req)?;
            let format: Format = req.format.into();
            if format == Format::Table {
                let c = &s.camera;
                writeln!(
                    out,
                    "camera at {:.3}, {:.3}, {:.3} mm, rpy {:.3}, {:.3}, {:.3}°; flange at {:.3}, {:.3}, {:.3} mm; {} branches, {} within the limits",
                    c.translation_mm[0],
                    c.translation_mm[1],
                    c.translation_mm[2],
                    c.rpy_deg[0],
                    c.rpy_deg[1],
                    c.rpy_deg[2],
                    s.flange.translation_mm[0],
                    s.flange.translation_mm[1],
                    s.flange.translation_mm[2],
                    s.branches,
                    s.within_limits
                )
                .map_err(io)?;
            } else {
                crate::record::write_json_line(out, &Record::ok("standoff", &s)).map_err(io)?;
            }
            let rs: Vec<Record<IkResult>> =
                branches.into_iter().map(|r| Record::ok(format!("ik {}", r.branch), r)).collect();
            write_records(out, errors, &rs, format, &IK_COLUMNS).map_err(io)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    type R = std::result::Result<(), Box<dyn std::error::Error>>;

    fn robot_toml() -> PathBuf {
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../docs/robot.toml")
    }

    #[test]
    fn the_shipped_table_is_the_papers_arm() -> R {
        let r =
            fk(&FkRequest { dh: robot_toml(), joints: "0,0,0,0,0,0".into(), deg: true, format: RobotFormat::Json })?;
        // Table 1's initial end-effector position.
        assert!((r.x_mm - 410.0).abs() < 1e-9 && r.y_mm.abs() < 1e-9 && (r.z_mm - 85.5).abs() < 1e-9, "{r:?}");
        assert!(r.within_limits);
        Ok(())
    }

    #[test]
    fn fk_then_ik_gives_the_joints_back() -> R {
        let f = fk(&FkRequest {
            dh: robot_toml(),
            joints: "10,20,-30,40,50,-60".into(),
            deg: true,
            format: RobotFormat::Json,
        })?;
        let pose = serde_json::to_string(
            &serde_json::json!({"rotation": f.tool.rotation, "translation_mm": f.tool.translation_mm}),
        )?;
        let rs = ik(&IkRequest { dh: robot_toml(), pose, within_limits: false, format: RobotFormat::Json })?;
        let want = [10.0, 20.0, -30.0, 40.0, 50.0, -60.0];
        assert!(rs.iter().any(|r| r.joints_deg.iter().zip(&want).all(|(a, b)| (a - b).abs() < 1e-7)), "{rs:?}");
        // The x,y,z,rx,ry,rz form of the same pose.
        let p = format!("{},{},{},{},{},{}", f.x_mm, f.y_mm, f.z_mm, f.rx_deg, f.ry_deg, f.rz_deg);
        let rs2 = ik(&IkRequest { dh: robot_toml(), pose: p, within_limits: true, format: RobotFormat::Table })?;
        assert!(rs2.iter().all(|r| r.within_limits));
        assert!(rs2.iter().any(|r| r.joints_deg.iter().zip(&want).all(|(a, b)| (a - b).abs() < 1e-6)));
        let mut out = Vec::new();
        run(
            &RobotCommand::Ik(IkRequest {
                dh: robot_toml(),
                pose: "450,0,100,0,180,0".into(),
                within_limits: false,
                format: RobotFormat::Json,
            }),
            &mut out,
            &mut Vec::new(),
        )?;
        let lines: Vec<serde_json::Value> =
            String::from_utf8(out)?.lines().map(serde_json::from_str).collect::<Result<_, _>>()?;
        assert!(!lines.is_empty() && lines.iter().all(|l| l["ok"] == true && l["branch"].is_string()));
        Ok(())
    }

    #[test]
    fn bad_arguments_are_named_errors() -> R {
        let dir = tempfile::tempdir()?;
        let bad = dir.path().join("bad.toml");
        let text = std::fs::read_to_string(robot_toml())?.replacen("a_mm = 290.0", "a_mm = nan", 1);
        std::fs::write(&bad, text)?;
        let e = fk(&FkRequest { dh: bad, joints: "0,0,0,0,0,0".into(), deg: false, format: RobotFormat::Table });
        assert!(e.as_ref().err().map(|e| e.to_string()).unwrap_or_default().contains("joint[1].a_mm"), "{e:?}");
        let e = fk(&FkRequest { dh: robot_toml(), joints: "0,0,0".into(), deg: false, format: RobotFormat::Table });
        assert!(e.err().map(|e| e.to_string()).unwrap_or_default().contains("--joints"));
        let e = ik(&IkRequest {
            dh: robot_toml(),
            pose: r#"{"rotation": [[1,0,0],[0,2,0],[0,0,1]], "translation_mm": [500,0,100]}"#.into(),
            within_limits: false,
            format: RobotFormat::Table,
        });
        assert!(e.err().map(|e| e.to_string()).unwrap_or_default().contains("not orthonormal"));
        let e = ik(&IkRequest {
            dh: robot_toml(),
            pose: "3000,0,0,0,0,0".into(),
            within_limits: false,
            format: RobotFormat::Table,
        });
        assert!(e.err().map(|e| e.to_string()).unwrap_or_default().contains("out of reach"));
        let e = fk(&FkRequest {
            dh: dir.path().join("missing.toml"),
            joints: "0,0,0,0,0,0".into(),
            deg: false,
            format: RobotFormat::Table,
        });
        assert!(e.err().map(|e| e.to_string()).unwrap_or_default().contains("missing.toml"));
        Ok(())
    }

    #[test]
    fn standoff_puts_the_camera_over_the_point() -> R {
        let req = StandoffRequest {
            dh: robot_toml(),
            point: "450,0,-200".into(),
            normal: "0,0,1".into(),
            standoff: 150.0,
            roll: 0.0,
            tool_from_camera: Some("0,0,50,0,0,0".into()),
            calib: None,
            format: RobotFormat::Json,
        };
        let (s, branches) = standoff(&req)?;
        assert!((s.camera.translation_mm[2] - (-50.0)).abs() < 1e-9);
        // The camera 50 mm along the tool axis (pointing down) puts the flange 50 mm above it.
        assert!(s.flange.translation_mm[2].abs() < 1e-9, "{:?}", s.flange);
        assert_eq!(s.branches, branches.len());
        assert!(s.within_limits >= 1);
        Ok(())
    }
}
