//! `station.toml`: the station's sources, pipelines and limits in one file
//! (docs/station.md). Unknown keys are refused and every value is checked on
//! load, so that a typo stops the station at start with the key named, not
//! hours later on the line.

use std::collections::HashSet;
use std::net::SocketAddr;
use std::path::{Path, PathBuf};

use serde::Deserialize;

use crate::{Result, StationError};

/// The port a station listens on when `listen` is not given.
pub const DEFAULT_PORT: u16 = 8470;
/// Captures waiting for a worker before `submit` answers "queue full".
pub const DEFAULT_QUEUE_CAPACITY: usize = 256;
/// Per-capture time limit of the pipeline (ms).
pub const DEFAULT_CAPTURE_TIME_LIMIT_MS: u64 = 1000;
/// Largest upload, image and sidecar together (bytes).
pub const DEFAULT_UPLOAD_LIMIT_BYTES: usize = 16 * 1024 * 1024;
/// Frames per part (the LPG paper inspects 60 frames per vessel).
pub const DEFAULT_FRAMES_PER_PART: u32 = 60;
/// Seconds after a part's last frame before it is `incomplete`.
pub const DEFAULT_PART_TIMEOUT_S: f64 = 120.0;
/// The MQTT broker when `[mqtt]` names none (the line's Mosquitto).
pub const DEFAULT_MQTT_BROKER: &str = "127.0.0.1:1883";
/// The first level of every MQTT topic.
pub const DEFAULT_MQTT_TOPIC_PREFIX: &str = "weldsight";
/// MQTT keep-alive (s): a dead broker is noticed within about 1.5 times it.
pub const DEFAULT_MQTT_KEEP_ALIVE_S: u64 = 5;
/// Messages waiting for the broker (while it is away) before new ones are dropped and counted.
pub const DEFAULT_MQTT_QUEUE: usize = 10_000;
/// The longest client id accepted (bytes; Mosquitto takes any length, the MQTT 3.1.1 floor is 23).
pub const MAX_MQTT_CLIENT_ID: usize = 256;
/// Pause between two connection attempts to a broker that is away (ms).
pub const DEFAULT_MQTT_RECONNECT_MS: u64 = 500;

/// The whole configuration file.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StationConfig {
    /// The `[station]` table.
    pub station: StationSection,
    /// The `[[source]]` tables, one per camera or input.
    #[serde(rename = "source", default)]
    pub sources: Vec<SourceConfig>,
    /// The `[mqtt]` table: verdicts published to a broker; absent, nothing is published.
    #[serde(default)]
    pub mqtt: Option<MqttConfig>,
}

/// `[mqtt]`: where verdicts and part verdicts are published (FORMATS.md §6).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MqttConfig {
    /// The broker, `host:port`.
    #[serde(default = "default_broker")]
    pub broker: String,
    /// The client id; `weldsight-<station name>` when absent.
    #[serde(default)]
    pub client_id: Option<String>,
    /// The topics' first level (`<prefix>/<station>/result/<source>`).
    #[serde(default = "default_topic_prefix")]
    pub topic_prefix: String,
    /// Quality of service of every message: 0 (at most once) or 1 (the default: at least once).
    #[serde(default = "default_qos")]
    pub qos: u8,
    /// Keep-alive interval (s).
    #[serde(default = "default_keep_alive")]
    pub keep_alive_s: u64,
    /// Messages held while the broker is away; beyond, new ones are dropped and counted.
    #[serde(default = "default_mqtt_queue")]
    pub queue_capacity: usize,
    /// Pause between connection attempts (ms).
    #[serde(default = "default_reconnect")]
    pub reconnect_ms: u64,
}

impl MqttConfig {
    /// The broker's host and port.
    pub fn host_port(&self) -> Option<(String, u16)> {
        let (h, p) = self.broker.rsplit_once(':')?;
        let p: u16 = p.parse().ok()?;
        let h = h.trim_start_matches('[').trim_end_matches(']');
        (!h.is_empty() && p != 0).then(|| (h.to_string(), p))
    }
}

/// `[station]`: the service itself.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StationSection {
    /// The station's name (MQTT topics, `/v1/health`).
    pub name: String,
    /// Address and port of the HTTP listener.
    #[serde(default = "default_listen")]
    pub listen: String,
    /// Bearer token for writes; required when `listen` is not a loopback address.
    #[serde(default)]
    pub token: Option<String>,
    /// Results store: `sqlite:PATH` (relative to this file) or `postgres://…`.
    #[serde(default = "default_db")]
    pub db: String,
    /// Captures that may wait for a worker.
    #[serde(default = "default_queue")]
    pub queue_capacity: usize,
    /// Pipeline time allowed per capture (ms).
    #[serde(default = "default_time_limit")]
    pub capture_time_limit_ms: u64,
    /// Largest accepted capture, image and sidecar together (bytes).
    #[serde(default = "default_upload_limit")]
    pub upload_limit_bytes: usize,
    /// Worker threads; absent means one per core.
    #[serde(default)]
    pub workers: Option<usize>,
    /// SQLite's `synchronous`: `full` (every commit on the disk) or `normal`
    /// (commits survive a crash of the station, not a power loss).
    #[serde(default)]
    pub sqlite_synchronous: SqliteSync,
    /// The ONNX Runtime library for CNN butt-joint sources; absent, it is
    /// found as `weldsight infer align` finds it (`ORT_DYLIB_PATH`, the
    /// `onnxruntime` Python package, the cache).
    #[serde(default)]
    pub ort_lib: Option<PathBuf>,
}

/// How SQLite syncs its commits (`station.sqlite_synchronous`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum SqliteSync {
    /// `synchronous = FULL`: each commit is synced to the disk before it is
    /// answered (about 3.4 ms a commit on this project's VM disk).
    #[default]
    Full,
    /// `synchronous = NORMAL` in WAL mode: a commit is in the WAL (the OS's
    /// cache) when answered; it survives the station's crash (`kill -9`),
    /// the last ones may be lost with the machine's power.
    Normal,
}

/// What a source's captures show, which decides its pipeline.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum SourceKind {
    /// Finished beads, after welding (the bead measurement and its limits).
    Bead,
    /// Butt joints before welding (the geometric misalignment measurement).
    ButtJoint,
    /// Resistance spot welds (the fuzzy-SVM failure-mode model).
    Spot,
    /// A narrow-butt sensor's strobed stream (USLS and cross-laser frames):
    /// the groove of each USLS frame on the workpiece plane of the laser
    /// frames before it.
    NarrowButt,
    /// A multi-layer / multi-pass sensor's strobed stream (L1, L2, L3
    /// frames): the bead borders of each frame set.
    Multipass,
}

impl SourceKind {
    /// The sidecar `kind` this source accepts.
    pub fn capture_kind(self) -> data::capture::Kind {
        match self {
            Self::Bead => data::capture::Kind::Bead,
            Self::ButtJoint => data::capture::Kind::ButtJoint,
            Self::Spot => data::capture::Kind::Nugget,
            Self::NarrowButt => data::capture::Kind::NarrowButt,
            Self::Multipass => data::capture::Kind::Multipass,
        }
    }

    /// The name used in the configuration and the store.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Bead => "bead",
            Self::ButtJoint => "butt-joint",
            Self::Spot => "spot",
            Self::NarrowButt => "narrow-butt",
            Self::Multipass => "multipass",
        }
    }

    /// Whether the source's frames are a stream (measured in the order they
    /// arrive, each with the state the earlier ones left).
    pub fn is_stream(self) -> bool {
        matches!(self, Self::NarrowButt | Self::Multipass)
    }
}

/// How a butt-joint source labels its joints (`method`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum JointMethod {
    /// The geometric misalignment measurement against the threshold.
    #[default]
    Geometric,
    /// The alignment CNN (LPG paper §2.2), an exported `.onnx` model run by
    /// ONNX Runtime (`model`).
    Cnn,
}

/// A bead source's acceptance limits (mm); absent keys keep the defaults of
/// `features::bead::AcceptanceLimits`.
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LimitsConfig {
    /// Lowest accepted height (mm).
    pub min_height_mm: Option<f64>,
    /// Highest accepted height (mm).
    pub max_height_mm: Option<f64>,
    /// Narrowest accepted width (mm).
    pub min_width_mm: Option<f64>,
    /// Widest accepted width (mm).
    pub max_width_mm: Option<f64>,
}

impl LimitsConfig {
    /// The limits, defaults filled in.
    pub fn limits(&self) -> features::bead::AcceptanceLimits {
        let d = features::bead::AcceptanceLimits::default();
        features::bead::AcceptanceLimits {
            height_mm: [self.min_height_mm.unwrap_or(d.height_mm[0]), self.max_height_mm.unwrap_or(d.height_mm[1])],
            width_mm: [self.min_width_mm.unwrap_or(d.width_mm[0]), self.max_width_mm.unwrap_or(d.width_mm[1])],
        }
    }
}

/// `[[source]]`: one input of captures and its pipeline.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SourceConfig {
    /// Unique name (`POST /v1/captures?source=NAME`, the store's `source`).
    pub name: String,
    /// The pipeline.
    pub kind: SourceKind,
    /// Calibration file (bead, butt-joint; the sensor's for narrow-butt and
    /// multipass); relative paths are relative to
    /// the configuration file. It overrides any the sidecars name.
    #[serde(default)]
    pub calibration: Option<PathBuf>,
    /// The spot-weld model (spot) or the exported alignment CNN
    /// (butt-joint with `method = "cnn"`).
    #[serde(default)]
    pub model: Option<PathBuf>,
    /// Butt-joint sources: `geometric` (the default) or `cnn`.
    #[serde(default)]
    pub method: Option<JointMethod>,
    /// Acceptance limits (bead only).
    #[serde(default)]
    pub limits: Option<LimitsConfig>,
    /// Frames that complete a part.
    #[serde(default = "default_frames")]
    pub frames_per_part: u32,
    /// Seconds after a part's last frame before it is `incomplete`.
    #[serde(default = "default_part_timeout")]
    pub part_timeout_s: f64,
    /// A directory watched for new capture + sidecar pairs.
    #[serde(default)]
    pub watch: Option<PathBuf>,
    /// Bead and butt-joint sources: the weld's direction in the robot's base
    /// frame; captures with a `robot_pose`, under a calibration with
    /// `tool_from_camera`, are measured in the weld's true cross-section
    /// (`infer::measure::StripeStation::with_seam_axis`).
    #[serde(default)]
    pub seam_axis: Option<[f64; 3]>,
}

fn default_broker() -> String {
    DEFAULT_MQTT_BROKER.into()
}
fn default_topic_prefix() -> String {
    DEFAULT_MQTT_TOPIC_PREFIX.into()
}
fn default_qos() -> u8 {
    1
}
fn default_keep_alive() -> u64 {
    DEFAULT_MQTT_KEEP_ALIVE_S
}
fn default_mqtt_queue() -> usize {
    DEFAULT_MQTT_QUEUE
}
fn default_reconnect() -> u64 {
    DEFAULT_MQTT_RECONNECT_MS
}
fn default_listen() -> String {
    format!("127.0.0.1:{DEFAULT_PORT}")
}
fn default_db() -> String {
    "sqlite:station.db".into()
}
fn default_queue() -> usize {
    DEFAULT_QUEUE_CAPACITY
}
fn default_time_limit() -> u64 {
    DEFAULT_CAPTURE_TIME_LIMIT_MS
}
fn default_upload_limit() -> usize {
    DEFAULT_UPLOAD_LIMIT_BYTES
}
fn default_frames() -> u32 {
    DEFAULT_FRAMES_PER_PART
}
fn default_part_timeout() -> f64 {
    DEFAULT_PART_TIMEOUT_S
}

impl StationConfig {
    /// Reads, parses and checks a configuration file; relative paths in it
    /// are resolved against its directory.
    pub fn load(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(|e| StationError::Config {
            file: path.to_path_buf(),
            key: String::new(),
            message: e.to_string(),
        })?;
        let base = path.parent().map(Path::to_path_buf).unwrap_or_default();
        Self::parse(&text, path, &base)
    }

    /// Parses and checks configuration text; `origin` names it in errors,
    /// `base` is the directory relative paths start from.
    pub fn parse(text: &str, origin: &Path, base: &Path) -> Result<Self> {
        let mut c: StationConfig = toml::from_str(text).map_err(|e| StationError::Config {
            file: origin.to_path_buf(),
            key: String::new(),
            message: e.to_string(),
        })?;
        c.resolve(base);
        c.validate().map_err(|(key, message)| StationError::Config { file: origin.to_path_buf(), key, message })?;
        Ok(c)
    }

    fn resolve(&mut self, base: &Path) {
        let join = |p: &mut Option<PathBuf>| {
            if let Some(q) = p
                && q.is_relative()
            {
                *q = base.join(&*q);
            }
        };
        for s in &mut self.sources {
            join(&mut s.calibration);
            join(&mut s.model);
            join(&mut s.watch);
        }
        join(&mut self.station.ort_lib);
        if let Some(rest) = self.station.db.strip_prefix("sqlite:")
            && Path::new(rest).is_relative()
        {
            self.station.db = format!("sqlite:{}", base.join(rest).display());
        }
    }

    /// The listen address, parsed.
    pub fn listen_addr(&self) -> Result<SocketAddr> {
        self.station.listen.parse().map_err(|e| StationError::Config {
            file: PathBuf::new(),
            key: "station.listen".into(),
            message: format!("`{}` is not an address:port ({e})", self.station.listen),
        })
    }

    /// The source named `name`.
    pub fn source(&self, name: &str) -> Option<&SourceConfig> {
        self.sources.iter().find(|s| s.name == name)
    }

    /// Checks every value; the error is `(key, what was expected)`.
    pub fn validate(&self) -> std::result::Result<(), (String, String)> {
        let st = &self.station;
        let bad = |key: &str, msg: String| Err((key.to_string(), msg));
        if st.name.trim().is_empty() || st.name.contains(['/', '#', '+']) {
            return bad("station.name", format!("expected a non-empty name without / # +, got `{}`", st.name));
        }
        let addr: SocketAddr = match st.listen.parse() {
            Ok(a) => a,
            Err(e) => return bad("station.listen", format!("expected address:port, got `{}` ({e})", st.listen)),
        };
        match &st.token {
            Some(t) if t.trim().is_empty() => return bad("station.token", "expected a non-empty token".into()),
            None if !addr.ip().is_loopback() => {
                return bad(
                    "station.token",
                    format!("a token is required to listen on {addr}, which is not a loopback address"),
                );
            }
            _ => {}
        }
        if !(st.db.starts_with("sqlite:") || st.db.starts_with("postgres://") || st.db.starts_with("postgresql://")) {
            return bad("station.db", format!("expected `sqlite:PATH` or `postgres://…`, got `{}`", st.db));
        }
        if st.queue_capacity == 0 {
            return bad("station.queue_capacity", "expected at least 1".into());
        }
        if let Some(l) = &st.ort_lib
            && let Err(e) = infer::align::check_library(l, "station.ort_lib")
        {
            return bad("station.ort_lib", e.to_string());
        }
        if st.capture_time_limit_ms == 0 {
            return bad("station.capture_time_limit_ms", "expected at least 1 ms".into());
        }
        if st.upload_limit_bytes == 0 {
            return bad("station.upload_limit_bytes", "expected at least 1 byte".into());
        }
        if st.workers == Some(0) {
            return bad("station.workers", "expected at least 1 (or leave it out for one per core)".into());
        }
        if let Some(m) = &self.mqtt {
            if m.host_port().is_none() {
                return bad("mqtt.broker", format!("expected host:port, got `{}`", m.broker));
            }
            if m.client_id.as_ref().is_some_and(|c| c.trim().is_empty() || c.len() > MAX_MQTT_CLIENT_ID) {
                return bad("mqtt.client_id", format!("expected a non-empty id of at most {MAX_MQTT_CLIENT_ID} bytes"));
            }
            let p = &m.topic_prefix;
            if p.is_empty() || p.contains(['#', '+', '\0']) || p.starts_with('/') || p.ends_with('/') {
                return bad(
                    "mqtt.topic_prefix",
                    format!("expected topic levels without # + and no leading or trailing /, got `{p}`"),
                );
            }
            if m.qos > 1 {
                return bad("mqtt.qos", format!("expected 0 or 1, got {}", m.qos));
            }
            if !(1..=65_535).contains(&m.keep_alive_s) {
                return bad("mqtt.keep_alive_s", format!("expected 1 to 65535 s, got {}", m.keep_alive_s));
            }
            if m.queue_capacity == 0 {
                return bad("mqtt.queue_capacity", "expected at least 1".into());
            }
            if m.reconnect_ms == 0 {
                return bad("mqtt.reconnect_ms", "expected at least 1 ms".into());
            }
        }
        if self.sources.is_empty() {
            return bad("source", "expected at least one [[source]]".into());
        }
        let mut names = HashSet::new();
        for (i, s) in self.sources.iter().enumerate() {
            let key = |k: &str| format!("source[{i}].{k}");
            if s.name.trim().is_empty() || !names.insert(s.name.as_str()) {
                return Err((key("name"), format!("expected a unique non-empty name, got `{}`", s.name)));
            }
            if s.method.is_some() && s.kind != SourceKind::ButtJoint {
                return Err((key("method"), "a method (geometric or cnn) is for butt-joint sources".into()));
            }
            match s.kind {
                SourceKind::NarrowButt | SourceKind::Multipass => {
                    if s.calibration.is_none() {
                        return Err((
                            key("calibration"),
                            format!("a {} source needs the sensor's calibration", s.kind.as_str()),
                        ));
                    }
                    if s.model.is_some() {
                        return Err((key("model"), format!("a {} source takes no model", s.kind.as_str())));
                    }
                }
                SourceKind::Bead | SourceKind::ButtJoint => {
                    if s.calibration.is_none() {
                        return Err((key("calibration"), format!("a {} source needs a calibration", s.kind.as_str())));
                    }
                    let cnn = s.method == Some(JointMethod::Cnn);
                    match (&s.model, cnn) {
                        (Some(_), false) => {
                            return Err((
                                key("model"),
                                format!(
                                    "a {} source takes no model (a butt-joint source with method = \"cnn\" takes its .onnx)",
                                    s.kind.as_str()
                                ),
                            ));
                        }
                        (None, true) => {
                            return Err((
                                key("model"),
                                "a cnn butt-joint source needs its exported .onnx model".into(),
                            ));
                        }
                        _ => {}
                    }
                    if let Some(m) = &s.model
                        && !m.extension().is_some_and(|e| e.eq_ignore_ascii_case("onnx"))
                    {
                        return Err((key("model"), format!("{}: expected an exported .onnx model", m.display())));
                    }
                }
                SourceKind::Spot => {
                    if s.model.is_none() {
                        return Err((key("model"), "a spot source needs a model file".into()));
                    }
                }
            }
            for (k, p) in [("calibration", &s.calibration), ("model", &s.model)] {
                if let Some(p) = p
                    && !p.is_file()
                {
                    return Err((key(k), format!("{} is not a file", p.display())));
                }
            }
            if let Some(l) = &s.limits {
                if s.kind != SourceKind::Bead {
                    return Err((key("limits"), "acceptance limits are for bead sources".into()));
                }
                if let Err(e) = l.limits().validate() {
                    return Err((key("limits"), e.to_string()));
                }
            }
            if let Some(a) = s.seam_axis {
                if !matches!(s.kind, SourceKind::Bead | SourceKind::ButtJoint) {
                    return Err((key("seam_axis"), "a seam axis is for bead and butt-joint sources".into()));
                }
                if !a.iter().all(|v| v.is_finite()) || a.iter().all(|v| *v == 0.0) {
                    return Err((key("seam_axis"), format!("expected a direction [x, y, z], not all zero, got {a:?}")));
                }
            }
            if s.frames_per_part == 0 {
                return Err((key("frames_per_part"), "expected at least 1".into()));
            }
            if !(s.part_timeout_s > 0.0 && s.part_timeout_s.is_finite()) {
                return Err((key("part_timeout_s"), format!("expected a positive number, got {}", s.part_timeout_s)));
            }
            if let Some(w) = &s.watch
                && !w.is_dir()
            {
                return Err((key("watch"), format!("{} is not a directory", w.display())));
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str, dir: &Path) -> std::result::Result<StationConfig, String> {
        StationConfig::parse(text, Path::new("station.toml"), dir).map_err(|e| e.to_string())
    }

    fn dir_with_calib() -> std::result::Result<tempfile::TempDir, std::io::Error> {
        let d = tempfile::tempdir()?;
        std::fs::write(d.path().join("calib.toml"), "mm_per_px = 0.1\n")?;
        Ok(d)
    }

    const GOOD: &str = r#"
[station]
name = "cell-3"

[[source]]
name = "cam-bead"
kind = "bead"
calibration = "calib.toml"
limits = { max_height_mm = 3.0 }
"#;

    /// [`GOOD`] as a butt-joint source with `keys` in place of its limits.
    fn joint(keys: &str) -> String {
        GOOD.replace("kind = \"bead\"", "kind = \"butt-joint\"").replace("limits = { max_height_mm = 3.0 }", keys)
    }

    /// A stream source of `kind` with `keys`.
    fn stream(kind: &str, keys: &str) -> String {
        format!("[station]\nname = \"cell-3\"\n\n[[source]]\nname = \"s\"\nkind = \"{kind}\"\n{keys}\n")
    }

    #[test]
    fn stream_sources_parse() -> std::result::Result<(), String> {
        let d = dir_with_calib().map_err(|e| e.to_string())?;
        for kind in ["narrow-butt", "multipass"] {
            let c = parse(&stream(kind, "calibration = \"calib.toml\""), d.path())?;
            let s = c.source("s").ok_or("source missing")?;
            assert!(s.kind.is_stream() && s.kind.as_str() == kind);
        }
        Ok(())
    }

    #[test]
    fn defaults_and_relative_paths() -> std::result::Result<(), String> {
        let d = dir_with_calib().map_err(|e| e.to_string())?;
        let c = parse(GOOD, d.path())?;
        assert_eq!(c.station.listen, format!("127.0.0.1:{DEFAULT_PORT}"));
        assert_eq!(c.station.queue_capacity, DEFAULT_QUEUE_CAPACITY);
        assert_eq!(c.station.db, format!("sqlite:{}", d.path().join("station.db").display()));
        let s = c.source("cam-bead").ok_or("source missing")?;
        assert_eq!(s.frames_per_part, 60);
        assert_eq!(s.calibration.as_deref(), Some(d.path().join("calib.toml").as_path()));
        let l = s.limits.as_ref().ok_or("limits missing")?.limits();
        assert_eq!(l.height_mm[1], 3.0);
        assert_eq!(l.width_mm, features::bead::AcceptanceLimits::default().width_mm);
        Ok(())
    }

    #[test]
    fn errors_name_the_key() -> std::result::Result<(), String> {
        let d = dir_with_calib().map_err(|e| e.to_string())?;
        let cases = [
            (GOOD.replace("name = \"cell-3\"", "name = \"cell-3\"\nqueue = 3"), "queue"),
            (GOOD.replace("name = \"cell-3\"", "name = \"cell-3\"\nqueue_capacity = 0"), "station.queue_capacity"),
            (GOOD.replace("name = \"cell-3\"", "name = \"cell-3\"\nlisten = \"0.0.0.0:80\""), "station.token"),
            (GOOD.replace("name = \"cell-3\"", "name = \"cell-3\"\nlisten = \"here\""), "station.listen"),
            (GOOD.replace("name = \"cell-3\"", "name = \"cell-3\"\ndb = \"mysql://x\""), "station.db"),
            (GOOD.replace("calib.toml", "missing.toml"), "source[0].calibration"),
            (GOOD.replace("kind = \"bead\"", "kind = \"weld\""), "weld"),
            (GOOD.replace("kind = \"bead\"", "kind = \"butt-joint\""), "source[0].limits"),
            (GOOD.replace("max_height_mm = 3.0", "max_height_mm = -1.0"), "source[0].limits"),
            (format!("{GOOD}frames_per_part = 0\n"), "source[0].frames_per_part"),
            (format!("{GOOD}seam_axis = [0.0, 0.0, 0.0]\n"), "source[0].seam_axis"),
            (format!("{GOOD}part_timeout_s = -2.0\n"), "source[0].part_timeout_s"),
            (format!("{GOOD}watch = \"nowhere\"\n"), "source[0].watch"),
            (format!("{GOOD}colour = 1\n"), "colour"),
            ("[station]\nname = \"a\"\n".to_string(), "source"),
            (format!("{GOOD}\n[mqtt]\nbroker = \"localhost\"\n"), "mqtt.broker"),
            (format!("{GOOD}\n[mqtt]\nbroker = \"h:0\"\n"), "mqtt.broker"),
            (format!("{GOOD}\n[mqtt]\nqos = 3\n"), "mqtt.qos"),
            (format!("{GOOD}\n[mqtt]\ntopic_prefix = \"a/#\"\n"), "mqtt.topic_prefix"),
            (format!("{GOOD}\n[mqtt]\ntopic_prefix = \"a/\"\n"), "mqtt.topic_prefix"),
            (format!("{GOOD}\n[mqtt]\nkeep_alive_s = 0\n"), "mqtt.keep_alive_s"),
            (format!("{GOOD}\n[mqtt]\nqueue_capacity = 0\n"), "mqtt.queue_capacity"),
            (format!("{GOOD}\n[mqtt]\nclient_id = \" \"\n"), "mqtt.client_id"),
            (format!("{GOOD}\n[mqtt]\nport = 1883\n"), "port"),
            (GOOD.replace("name = \"cell-3\"", "name = \"cell-3\"\nsqlite_synchronous = \"off\""), "off"),
            (GOOD.replace("name = \"cell-3\"", "name = \"cell-3\"\nort_lib = \"no-such.so\""), "station.ort_lib"),
            (GOOD.replace("name = \"cell-3\"", "name = \"cell-3\"\nort_lib = \"calib.toml\""), "not a shared library"),
            (format!("{GOOD}method = \"cnn\"\n"), "source[0].method"),
            (joint("method = \"cnn\""), "source[0].model"),
            (joint("model = \"calib.toml\""), "source[0].model"),
            (joint("method = \"cnn\"\nmodel = \"calib.toml\""), "source[0].model"),
            (joint("method = \"cnn\"\nmodel = \"no.onnx\""), "source[0].model"),
            (joint("method = \"neural\""), "neural"),
            (stream("narrow-butt", "calibration = \"calib.toml\"\nmethod = \"cnn\""), "source[0].method"),
            (stream("multipass", "calibration = \"calib.toml\"\nmodel = \"calib.toml\""), "source[0].model"),
            (stream("multipass", ""), "source[0].calibration"),
            (stream("narrow-butt", "calibration = \"calib.toml\"\nlimits = {}"), "source[0].limits"),
            (stream("narrow-butt", "calibration = \"calib.toml\"\nseam_axis = [1.0, 0.0, 0.0]"), "source[0].seam_axis"),
        ];
        for (text, key) in cases {
            match parse(&text, d.path()) {
                Ok(_) => return Err(format!("accepted a config that should fail on `{key}`:\n{text}")),
                Err(e) => assert!(e.contains(key), "error `{e}` does not name `{key}`"),
            }
        }
        Ok(())
    }

    #[test]
    fn mqtt_defaults() -> std::result::Result<(), String> {
        let d = dir_with_calib().map_err(|e| e.to_string())?;
        assert!(parse(GOOD, d.path())?.mqtt.is_none(), "no [mqtt], nothing published");
        let c = parse(&format!("{GOOD}\n[mqtt]\n"), d.path())?;
        let m = c.mqtt.ok_or("no mqtt")?;
        assert_eq!(m.host_port(), Some(("127.0.0.1".to_string(), 1883)));
        assert_eq!((m.qos, m.topic_prefix.as_str(), m.keep_alive_s), (1, "weldsight", DEFAULT_MQTT_KEEP_ALIVE_S));
        let c = parse(&format!("{GOOD}\n[mqtt]\nbroker = \"[::1]:1884\"\n"), d.path())?;
        assert_eq!(c.mqtt.ok_or("no mqtt")?.host_port(), Some(("::1".to_string(), 1884)));
        Ok(())
    }

    #[test]
    fn a_token_allows_a_public_bind() -> std::result::Result<(), String> {
        let d = dir_with_calib().map_err(|e| e.to_string())?;
        let text =
            GOOD.replace("name = \"cell-3\"", "name = \"cell-3\"\nlisten = \"0.0.0.0:8470\"\ntoken = \"s3cret\"");
        let c = parse(&text, d.path())?;
        assert!(!c.listen_addr().map_err(|e| e.to_string())?.ip().is_loopback());
        Ok(())
    }
}
