//! The command line's types (clap). Every command's work is a library call;
//! `run.rs` dispatches to it.

use std::path::PathBuf;

use clap::{Args, Parser, Subcommand, ValueEnum};

/// Vision-based weld inspection: laser-stripe bead and joint measurement,
/// laser-profile segmentation, and a capture simulator with ground truth.
#[derive(Debug, Parser)]
#[command(name = "weldsight", version, about)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Debug, Subcommand)]
pub enum Command {
    /// Simulate labelled captures with ground truth.
    #[command(
        after_help = "Examples:\n  weldsight simulate bead --count 20 --seed 1 --out beads\n  weldsight simulate butt-joint --count 20 --seed 1 --shift 1 --out joints\n  weldsight simulate nugget --count 350 --seed 1 --camera vga --out nuggets"
    )]
    Simulate(SimulateArgs),
    /// Measure captures or profiles.
    #[command(subcommand)]
    Measure(MeasureCommand),
    /// Compare measurements with the truth in a directory.
    #[command(subcommand)]
    Evaluate(EvaluateCommand),
    /// Track seams over a stream of frames.
    #[command(subcommand)]
    Track(TrackCommand),
    /// Train a learned model.
    #[cfg(feature = "training")]
    #[command(subcommand)]
    Train(TrainCommand),
    /// Export a trained model to ONNX.
    #[cfg(feature = "training")]
    #[command(subcommand)]
    Export(ExportCommand),
    /// Run a learned model on captures.
    #[command(subcommand)]
    Infer(InferCommand),
    /// Calibrate from checkerboard captures (FORMATS.md §5).
    #[command(subcommand)]
    Calibrate(CalibrateCommand),
    /// Run the inspection station: captures in (HTTP, watched directories), results stored, verdicts served (docs/station.md).
    #[command(
        after_help = "Examples:\n  weldsight station --config station.toml\n  weldsight station --config station.toml --db postgres://postgres@127.0.0.1:5432/test"
    )]
    Station(StationArgs),
    /// Robot kinematics: forward, inverse (every branch), camera standoff pose (docs/motion.md).
    #[command(
        subcommand,
        after_help = "Examples:\n  weldsight robot fk --dh docs/robot.toml --joints 0,0,0,0,0,0 --deg\n  weldsight robot ik --dh docs/robot.toml --pose 450,0,100,0,180,0\n  weldsight robot standoff --dh docs/robot.toml --point 450,0,-200 --normal 0,0,1 --standoff 150"
    )]
    Robot(infer::motion::robot::RobotCommand),
    /// Reconstruct a weld in 3-D from laser profiles and robot poses (docs/motion.md).
    #[command(subcommand)]
    Reconstruct(ReconstructCommand),
    /// Plan robot paths over a reconstructed weld (docs/motion.md).
    #[command(subcommand)]
    Plan(PlanCommand),
    /// Simulate, measure, train and evaluate every pipeline end to end.
    #[cfg(feature = "training")]
    #[command(
        after_help = "Examples:\n  weldsight demo\n  weldsight demo --count 3 --out /tmp/demo\n  weldsight demo --full"
    )]
    Demo(DemoArgs),
}

/// `weldsight station`.
#[derive(Debug, Args)]
pub struct StationArgs {
    /// The station's configuration (docs/station.md).
    #[arg(long)]
    pub config: PathBuf,
    /// Results store, overriding `station.db`: `sqlite:PATH` or `postgres://…`.
    #[arg(long)]
    pub db: Option<String>,
}

/// The weld's direction in the robot's base frame.
#[derive(Debug, Args)]
pub struct SeamAxisArg {
    /// The weld's direction `X,Y,Z` in the robot's base frame: captures with a `robot_pose`, measured with a
    /// calibration that has `tool_from_camera`, are measured in the weld's true cross-section (FORMATS.md §2).
    #[arg(long, value_name = "X,Y,Z", value_parser = direction)]
    pub seam_axis: Option<[f64; 3]>,
}

/// A direction `X,Y,Z`: three finite numbers, not all zero.
fn direction(s: &str) -> Result<[f64; 3], String> {
    let v: Vec<f64> = s
        .split(',')
        .map(|x| x.trim().parse::<f64>())
        .collect::<Result<_, _>>()
        .map_err(|e| format!("`{s}`: {e}; expected three numbers X,Y,Z"))?;
    match v.as_slice() {
        [x, y, z] if v.iter().all(|c| c.is_finite()) && v.iter().any(|c| *c != 0.0) => Ok([*x, *y, *z]),
        _ => Err(format!("`{s}` is not a direction; expected three finite numbers X,Y,Z, not all zero")),
    }
}

/// A count of one or more.
fn at_least_one(s: &str) -> Result<usize, String> {
    match s.parse::<usize>() {
        Ok(n) if n >= 1 => Ok(n),
        _ => Err(format!("`{s}` is not a whole number of at least 1")),
    }
}

/// Output format.
#[derive(Debug, Clone, Copy, ValueEnum, Default, PartialEq, Eq)]
pub enum OutputFormat {
    /// Aligned columns.
    #[default]
    Table,
    /// JSON Lines.
    Json,
}

/// weldsight's default method, or the paper's as written.
#[derive(Debug, Clone, Copy, ValueEnum, Default, PartialEq, Eq)]
pub enum Method {
    /// weldsight's default (sub-pixel, robust fits).
    #[default]
    Robust,
    /// The paper's method as written.
    Paper,
}

/// Stripe method of bead measurement and evaluation.
#[derive(Debug, Clone, Copy, ValueEnum, Default, PartialEq, Eq)]
pub enum StripeMethod {
    /// weldsight's default: sub-pixel ridge stripe, robust base fits, hinge toes.
    #[default]
    Robust,
    /// The LPG paper's second-derivative method on the one-pixel stripe.
    Derivative,
}

#[derive(Debug, Subcommand)]
pub enum ReconstructCommand {
    /// Toe and crest lines, width, height and seam frame along the seam (weld.ply, stations.csv, weld.json).
    #[command(
        after_help = "Example:\n  weldsight simulate seam --count 60 --seed 1 --out seam\n  weldsight reconstruct weld --profiles seam --calib seam/calib.toml --out weld"
    )]
    Weld(infer::motion::reconstruct::ReconstructRequest),
}

#[derive(Debug, Subcommand)]
pub enum PlanCommand {
    /// The grinding paper's B-spline path (U step 15 mm, V step = wheel width) as robot poses (CSV).
    #[command(after_help = "Example:\n  weldsight plan grind --weld weld --wheel-width 10 --out path.csv")]
    Grind(infer::motion::grind::GrindRequest),
}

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

#[derive(Debug, Clone, Copy, ValueEnum, Default, PartialEq, Eq)]
pub enum NuggetCameraArg {
    /// The paper's camera, 1292x964.
    #[default]
    Paper,
    /// 640x480.
    Vga,
}

#[derive(Debug, Args)]
pub struct SimulateArgs {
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
    #[arg(long, value_parser = data::sim::Nuisances::parse, default_value = "")]
    pub without: data::sim::Nuisances,
    /// Target sets: a laser frame per pose (the room dimmed, the stripe on the board).
    #[arg(long)]
    pub laser: bool,
    /// Target sets: the robot's pose (`robot_pose`) in each sidecar, for hand-eye calibration.
    #[arg(long)]
    pub hand_eye: bool,
    /// Seam sets: a circumferential weld on a cylinder instead of a straight weld on a plate.
    #[arg(long)]
    pub curved: bool,
    /// Seam sets: record the robot poses with noise (0.05 mm and 0.05° per axis, 1 σ; FORMATS.md §5 "Seam profiles").
    #[arg(long)]
    pub pose_noise: bool,
    #[command(flatten)]
    pub tracking: infer::motion::tracking::TrackingArgs,
}

/// Captures to measure (the place for `--overlay DIR` too).
#[derive(Debug, Args)]
pub struct StripeArgs {
    /// Calibration file (TOML or JSON); optional when the captures' sidecars name one.
    #[arg(long)]
    pub calib: Option<PathBuf>,
    /// Output format.
    #[arg(long, value_enum, default_value_t)]
    pub format: OutputFormat,
    /// Directory to write one PNG per capture into (`<stem>.png`), the detections drawn on it.
    #[arg(long, value_name = "DIR")]
    pub overlay: Option<PathBuf>,
    #[command(flatten)]
    pub seam: SeamAxisArg,
    /// Captures or directories of captures.
    #[arg(required = true)]
    pub inputs: Vec<PathBuf>,
}

#[derive(Debug, Args)]
pub struct LimitArgs {
    /// Lower height limit (mm): below it, reject.
    #[arg(long, default_value_t = features::bead::MIN_HEIGHT_MM)]
    pub min_height: f64,
    /// Upper height limit (mm): above it, warn.
    #[arg(long, default_value_t = features::bead::MAX_HEIGHT_MM)]
    pub max_height: f64,
    /// Lower width limit (mm): below it, reject.
    #[arg(long, default_value_t = features::bead::MIN_WIDTH_MM)]
    pub min_width: f64,
    /// Upper width limit (mm): above it, warn.
    #[arg(long, default_value_t = features::bead::MAX_WIDTH_MM)]
    pub max_width: f64,
}

#[derive(Debug, Subcommand)]
pub enum MeasureCommand {
    /// Bead width and height, with the accept / warn / reject rules.
    #[command(
        after_help = "Examples:\n  weldsight measure bead beads\n  weldsight measure bead beads --format json --method derivative --min-width 6.5"
    )]
    Bead {
        #[command(flatten)]
        stripe: StripeArgs,
        /// Method.
        #[arg(long, value_enum, default_value_t)]
        method: StripeMethod,
        #[command(flatten)]
        limits: LimitArgs,
    },
    /// Butt-joint misalignment, gap and alignment label.
    #[command(after_help = "Example:\n  weldsight measure butt-joint joints --calib joints/calib.toml --threshold 1.0")]
    ButtJoint {
        #[command(flatten)]
        stripe: StripeArgs,
        /// Misalignment at or above which the joint is misaligned (mm).
        #[arg(long, default_value_t = features::butt_joint::MISALIGNMENT_THRESHOLD_MM)]
        threshold: f64,
    },
    /// Weld start, end, width and height of laser-profile CSVs (x_mm,z_mm).
    #[command(after_help = "Example:\n  weldsight measure profile profiles/profile_*.csv --method paper --ds 0.15")]
    Profile {
        /// Output format.
        #[arg(long, value_enum, default_value_t)]
        format: OutputFormat,
        /// Method: robust (the paper's walks refined by hinge fits) or paper (least squares as written).
        #[arg(long, value_enum, default_value_t)]
        method: Method,
        /// The segmentation threshold d_s (mm).
        #[arg(long, default_value_t = features::profile::DEFAULT_DS_MM)]
        ds: f64,
        /// Profile CSV files.
        #[arg(required = true)]
        files: Vec<PathBuf>,
    },
}

#[derive(Debug, Subcommand)]
pub enum TrackCommand {
    /// Narrow-butt groove, workpiece plane and 3-D groove point from a strobed USLS / cross-laser stream.
    #[command(
        after_help = "Example:\n  weldsight simulate narrow-butt --frames 10 --seed 1 --out nb\n  weldsight track narrow-butt nb --stage nb/stage.csv"
    )]
    NarrowButt(NarrowButtArgs),
    /// Multi-pass bead borders from strobed L1 / L2 / L3 frames (one record per frame set).
    #[command(
        after_help = "Example:\n  weldsight simulate multipass --frames 30 --seed 1 --out mp\n  weldsight track multipass mp --format json"
    )]
    Multipass(StreamArgs),
}

/// A stream of frames and how to run it (`track` and `evaluate`).
#[derive(Debug, Args)]
pub struct StreamArgs {
    /// Calibration file (TOML or JSON) with the laser plane(s); optional when the frames' sidecars name one.
    #[arg(long)]
    pub calib: Option<PathBuf>,
    /// Output format.
    #[arg(long, value_enum, default_value_t)]
    pub format: OutputFormat,
    /// Method: robust (weldsight's default) or paper (the paper's chain as written).
    #[arg(long, value_enum, default_value_t)]
    pub method: Method,
    /// Directory to write one PNG per frame (set) into (`<stem>.png`), the detections drawn on it.
    #[arg(long, value_name = "DIR")]
    pub overlay: Option<PathBuf>,
    /// Directory of frames with sidecars (`light`, `sequence`; `truth` to evaluate).
    pub frames_dir: PathBuf,
}

/// A narrow-butt stream: a [`StreamArgs`] and the stage displacements.
#[derive(Debug, Args)]
pub struct NarrowButtArgs {
    #[command(flatten)]
    pub stream: StreamArgs,
    /// Stage displacements, CSV `sequence,lx_mm,ly_mm`, for the 3-D groove path (Eq. 23).
    #[arg(long)]
    pub stage: Option<PathBuf>,
}

#[derive(Debug, Subcommand)]
pub enum EvaluateCommand {
    /// Measure a simulated or labelled directory and compare with its truth.
    #[command(
        after_help = "Examples:\n  weldsight evaluate measure beads\n  weldsight evaluate measure beads --report beads.html\n  weldsight evaluate measure profiles --method derivative --format json"
    )]
    Measure {
        /// The directory (captures with sidecars, profile CSVs with sidecars).
        dir: PathBuf,
        /// Method for stripes (the profile method follows: robust, or paper for derivative).
        #[arg(long, value_enum, default_value_t)]
        method: StripeMethod,
        /// Output format of the summary.
        #[arg(long, value_enum, default_value_t)]
        format: OutputFormat,
        /// HTML report to write: per quantity, a histogram of the error and the error against the truth.
        #[arg(long)]
        report: Option<PathBuf>,
        #[command(flatten)]
        seam: SeamAxisArg,
    },
    /// Track a simulated narrow-butt stream and compare with its truth.
    #[command(
        after_help = "Example:\n  weldsight simulate narrow-butt --frames 10 --seed 1 --out nb\n  weldsight evaluate narrow-butt nb"
    )]
    NarrowButt(NarrowButtArgs),
    /// Track a simulated multi-pass stream and compare its borders with the truth.
    #[command(
        after_help = "Example:\n  weldsight simulate multipass --frames 30 --seed 1 --out mp\n  weldsight evaluate multipass mp"
    )]
    Multipass(StreamArgs),
    /// Classify a labelled directory of nuggets with a spot-weld model.
    #[command(
        after_help = "Example:\n  weldsight evaluate spot nuggets-test --model spot.json --train nuggets --report report.html"
    )]
    Spot {
        /// Model file (from `train spot`).
        #[arg(long)]
        model: PathBuf,
        /// The labelled directory.
        data: PathBuf,
        /// Training directory: adds the plain SVM and the noise curves (needs the `training` feature).
        #[arg(long)]
        train: Option<PathBuf>,
        /// HTML report to write.
        #[arg(long)]
        report: Option<PathBuf>,
        /// Seed of the injected noise.
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Output format of the summary.
        #[arg(long, value_enum, default_value_t)]
        format: OutputFormat,
    },
    /// Evaluate the alignment CNN on labelled captures and write an HTML report.
    #[command(after_help = "Example:\n  weldsight evaluate align joints --model align.onnx --report align-report.html")]
    Align {
        #[command(flatten)]
        ort: OrtArgs,
        /// Directory of labelled captures (a dataset, or captures with sidecar truth).
        data: PathBuf,
        /// The HTML report to write.
        #[arg(long)]
        report: PathBuf,
        /// The training's metrics.json (default: beside the model, or in its model directory).
        #[arg(long)]
        metrics: Option<PathBuf>,
        /// Output format of the summary.
        #[arg(long, value_enum, default_value_t)]
        format: OutputFormat,
    },
}

#[cfg(feature = "training")]
#[derive(Debug, Subcommand)]
pub enum TrainCommand {
    /// Train the alignment CNN on labelled butt-joint captures.
    #[command(after_help = "Example:\n  weldsight train align --data joints --out align-model --epochs 20")]
    Align(TrainAlignArgs),
    /// The spot-weld failure-mode ensemble (fuzzy SVMs) on nugget captures.
    #[command(after_help = "Example:\n  weldsight train spot --data nuggets --out spot.json")]
    Spot {
        /// Dataset directory (captures with sidecars, or ImageFolder / manifest).
        #[arg(long)]
        data: PathBuf,
        /// Model file to write (JSON).
        #[arg(long)]
        out: PathBuf,
    },
}

/// Options of `train align`.
#[cfg(feature = "training")]
#[derive(Debug, Args)]
pub struct TrainAlignArgs {
    /// Dataset directory (manifest.csv or ImageFolder), labels `aligned` / `misaligned`.
    #[arg(long)]
    pub data: PathBuf,
    /// Model directory to write.
    #[arg(long)]
    pub out: PathBuf,
    /// Largest number of epochs.
    #[arg(long, default_value_t = train::align::DEFAULT_EPOCHS)]
    pub epochs: usize,
    /// Batch size.
    #[arg(long, default_value_t = train::align::DEFAULT_BATCH)]
    pub batch: usize,
    /// Adam learning rate.
    #[arg(long, default_value_t = train::align::DEFAULT_LR)]
    pub lr: f64,
    /// Seed of the split, shuffling, augmentation and initial weights.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Early-stopping patience (epochs without a better validation loss).
    #[arg(long, default_value_t = train::align::DEFAULT_PATIENCE)]
    pub patience: usize,
    /// Calibration overriding the sidecars.
    #[arg(long)]
    pub calib: Option<PathBuf>,
    /// Stripe extractor of the input: robust (sub-pixel ridge centre) or paper (Bradley–Roth, biggest object).
    #[arg(long, value_enum, default_value_t)]
    pub stripe: Method,
}

#[cfg(feature = "training")]
#[derive(Debug, Subcommand)]
pub enum ExportCommand {
    /// Export a trained alignment CNN to ONNX.
    #[command(after_help = "Example:\n  weldsight export align align-model --out align.onnx")]
    Align {
        /// Model directory written by `train align`.
        model_dir: PathBuf,
        /// The ONNX file to write.
        #[arg(long)]
        out: PathBuf,
    },
}

/// Options shared by the ONNX Runtime commands.
#[derive(Debug, Args)]
pub struct OrtArgs {
    /// The ONNX model written by `export align`.
    #[arg(long)]
    pub model: PathBuf,
    /// ONNX Runtime library (libonnxruntime.so.1.31.1); else ORT_DYLIB_PATH, then the python3 package.
    #[arg(long)]
    pub ort_lib: Option<PathBuf>,
    /// Calibration overriding the sidecars.
    #[arg(long)]
    pub calib: Option<PathBuf>,
}

#[derive(Debug, Subcommand)]
pub enum InferCommand {
    /// Classify butt-joint captures as aligned or misaligned.
    #[command(after_help = "Example:\n  weldsight infer align --model align.onnx joints --format json")]
    Align {
        #[command(flatten)]
        ort: OrtArgs,
        /// Captures per ONNX Runtime run (at least 1).
        #[arg(long, default_value_t = 64, value_parser = at_least_one)]
        batch: usize,
        /// Output format.
        #[arg(long, value_enum, default_value_t)]
        format: OutputFormat,
        /// Captures or directories of captures.
        #[arg(required = true)]
        inputs: Vec<PathBuf>,
    },
    /// Accept or reject vessels: the first misaligned frame rejects a vessel.
    #[command(after_help = "Example:\n  weldsight infer vessel --model align.onnx vessel-01 vessel-02")]
    Vessel {
        #[command(flatten)]
        ort: OrtArgs,
        /// Output format.
        #[arg(long, value_enum, default_value_t)]
        format: OutputFormat,
        /// One directory per vessel, or a manifest.csv with `path` and `vessel` columns.
        #[arg(required = true)]
        inputs: Vec<PathBuf>,
    },
    /// Failure mode of nugget captures.
    #[command(after_help = "Example:\n  weldsight infer spot --model spot.json nuggets/nugget_00003.png --format json")]
    Spot {
        /// Model file (from `train spot`).
        #[arg(long)]
        model: PathBuf,
        /// Output format.
        #[arg(long, value_enum, default_value_t)]
        format: OutputFormat,
        /// Directory to write one PNG per capture into (`<stem>.png`), the ellipses drawn on it.
        #[arg(long, value_name = "DIR")]
        overlay: Option<PathBuf>,
        /// Captures or directories of captures.
        #[arg(required = true)]
        inputs: Vec<PathBuf>,
    },
}

#[derive(Debug, Subcommand)]
pub enum CalibrateCommand {
    /// Camera intrinsics and distortion from checkerboard captures (FORMATS.md §5).
    #[command(
        after_help = "Example:\n  weldsight simulate target --count 20 --seed 7 --out target\n  weldsight calibrate camera target --out calib.toml --truth target/truth-calib.toml"
    )]
    Camera(CameraArgs),
    /// The laser plane from ambient + laser frames of a target and a calibrated camera.
    #[command(
        after_help = "Example:\n  weldsight simulate target --laser --count 20 --seed 7 --out target\n  weldsight calibrate camera target --out camera.toml\n  weldsight calibrate laser --calib camera.toml target --out calib.toml --truth target/truth-calib.toml"
    )]
    Laser(LaserArgs),
    /// `tool_from_camera` from sphere profiles or target frames taken at robot poses.
    #[command(
        after_help = "Examples:\n  weldsight simulate sphere --count 20 --seed 7 --out sphere\n  weldsight calibrate hand-eye sphere --out calib.toml --truth sphere/truth-calib.toml\n  weldsight simulate target --hand-eye --count 20 --seed 7 --out target\n  weldsight calibrate hand-eye --calib target/truth-calib.toml target --out calib.toml"
    )]
    HandEye(HandEyeArgs),
}

#[derive(Debug, Args)]
pub struct HandEyeArgs {
    #[command(flatten)]
    pub job: infer::calibrate_hand_eye::HandEyeJob,
    /// Also write an HTML report (the transform, its spread and error, per-pose RMS, the poses), atomically.
    #[arg(long)]
    pub report: Option<PathBuf>,
    /// Output: a table for people, or one JSON summary object.
    #[arg(long, value_enum, default_value_t)]
    pub format: OutputFormat,
}

#[derive(Debug, Args)]
pub struct LaserArgs {
    #[command(flatten)]
    pub job: infer::calibrate_laser::LaserJob,
    /// Also write an HTML report (points on the plane, residual histogram, per-placement RMS), atomically.
    #[arg(long)]
    pub report: Option<PathBuf>,
    /// Output: a table for people, or one JSON summary object.
    #[arg(long, value_enum, default_value_t)]
    pub format: OutputFormat,
}

/// What `calibrate camera` prints.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, clap::ValueEnum)]
pub enum CameraFormat {
    /// Per-frame and overall RMS, for people.
    #[default]
    Table,
    /// One JSON summary object.
    Json,
    /// The calibration as an OpenCV FileStorage YAML (`cv::FileStorage` reads it).
    Opencv,
}

#[derive(Debug, Args)]
pub struct CameraArgs {
    #[command(flatten)]
    pub job: infer::calibrate::CameraJob,
    /// Output: a table, one JSON summary object, or the calibration as OpenCV YAML.
    #[arg(long, value_enum, default_value_t)]
    pub format: CameraFormat,
    /// Also write an HTML report (corner coverage, residuals, per-frame RMS, expected-error map), atomically.
    #[arg(long)]
    pub report: Option<PathBuf>,
}

#[cfg(feature = "training")]
#[derive(Debug, Args)]
pub struct DemoArgs {
    /// Working directory of the demo.
    #[arg(long, default_value = "demo-out")]
    pub out: PathBuf,
    /// Captures per simulated stripe set (default 40, or 100 with --full); the other sets scale with it.
    #[arg(long, value_parser = at_least_one)]
    pub count: Option<usize>,
    /// Seed of the demo's data sets.
    #[arg(long, default_value_t = 2026)]
    pub seed: u64,
    /// The large run: more captures and frames, the CNN trained to early stopping (takes longer).
    #[arg(long)]
    pub full: bool,
}
