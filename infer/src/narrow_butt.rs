//! The narrow-butt stream of Zeng et al. (2016) §4.2 ("shutter-synchronized
//! dual light stroboscopic"): frames are demultiplexed by their sidecar's
//! `light` (`usls` / `laser`), or by alternation (USLS first) when a frame
//! has no sidecar; the groove of each USLS frame is put on the workpiece
//! planes of the nearest laser frames in time — the one just before and the
//! one just after, or the two nearest at the ends of the stream — and the
//! groove point interpolated linearly in the frame number between them,
//! which cancels the plane's drift under a moving stage to first order. A
//! stream with a single good laser frame uses that one. Each laser frame
//! leaves out the stripe points that the previous USLS frame's groove cuts.
//!
//! Each USLS frame gives `groove_u_px` (the centre at the image's middle
//! row), `groove_width_mm`, `separation_degree`, `plane {normal, d_mm}`,
//! `groove_point_mm` (Eq. 16, camera frame), `tool_point_mm` (Eq. 22, when
//! the calibration has `tool_from_camera`) and, with stage displacements
//! (CSV `sequence,lx_mm,ly_mm`), `path_point_mm` (Eq. 23). Each laser frame
//! gives its plane. A frame that cannot be measured is an `ok: false` record
//! naming the reason; a USLS frame whose groove is found but which has no
//! usable plane is `ok: true` with `missing` saying what is absent.
//! `elapsed_us` times the method alone (decoding excluded).
//!
//! With [`StreamOptions::overlay`] each measured frame is drawn there, named
//! after the frame: the groove's edges and centre on a USLS frame, the
//! cross-laser lines on a laser frame ([`crate::overlay`]); a failed write
//! keeps the record ([`track_stream`] returns the failures).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

use data::calib::load_calibration;
use data::capture::{calibration_path, collect_captures, decode_image, load_sidecar};
use features::camera::{Calibration, RayTable, Vec3};
use features::image::GrayImage;
use features::narrow_butt::{
    CrossLaser, CrossLaserParams, CrossLaserScratch, Groove, GrooveBand, GrooveParams, GrooveTracker, SurfacePlane,
    groove_point, measure_cross_laser,
};
use serde::Serialize;

use crate::overlay;
use crate::record::Record;
use crate::{InferError, Result};

/// Rows on each side of a row missing its centre that give it one by a local quadratic fit.
const NEAR_ROWS: usize = 150;
/// Rows above and below the middle row that give the groove's direction for its width.
const DIRECTION_ROWS: usize = 40;

/// Table columns of `track narrow-butt`.
pub const COLUMNS: &[&str] =
    &["light", "groove_u_px", "groove_width_mm", "separation_degree", "groove_point_mm", "elapsed_us"];

/// Options of a stream.
#[derive(Debug, Clone, Default)]
pub struct StreamOptions {
    /// Groove chain.
    pub groove: GrooveParams,
    /// Cross-laser chain.
    pub laser: CrossLaserParams,
    /// Calibration overriding the sidecars'.
    pub calib: Option<PathBuf>,
    /// Stage displacements, CSV `sequence,lx_mm,ly_mm`.
    pub stage: Option<PathBuf>,
    /// Directory to draw each measured frame into (`<stem>.png`).
    pub overlay: Option<PathBuf>,
}

/// Which light lit a frame (serialised `usls` / `laser`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Light {
    /// The uniform surface light source.
    Usls,
    /// The cross-line laser.
    Laser,
}

/// A plane `normal . X = d_mm` in the camera frame.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct PlaneResult {
    /// Unit normal.
    pub normal: [f64; 3],
    /// Distance along the normal (mm).
    pub d_mm: f64,
}

/// What a laser frame gives: the workpiece plane.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LaserFrameResult {
    /// Always `laser`.
    pub light: Light,
    /// Frame number.
    pub sequence: u64,
    /// The workpiece plane.
    pub plane: PlaneResult,
    /// RMS distance of the stripe points to it (mm).
    pub plane_rms_mm: f64,
    /// Stripe points fitted.
    pub stripe_points: usize,
    /// Time of the method alone (µs).
    pub elapsed_us: u64,
}

/// What a USLS frame gives: the groove and, paired with the laser frames
/// nearest in time, its 3-D point.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct UslsFrameResult {
    /// Always `usls`.
    pub light: Light,
    /// Frame number.
    pub sequence: u64,
    /// Groove centre at the middle row (px).
    pub groove_u_px: f64,
    /// Groove width at the middle row (px).
    pub groove_width_px: Option<f64>,
    /// How far the groove stands out of the background (the paper's separation degree).
    pub separation_degree: f64,
    /// Area-to-perimeter ratio of the groove's region (px).
    pub apr_px: f64,
    /// The workpiece plane at this frame (interpolated between laser frames).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub plane: Option<PlaneResult>,
    /// The laser frames whose planes were used.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub laser_frames: Vec<String>,
    /// Groove point at the middle row, camera frame (mm; Eq. 16).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub groove_point_mm: Option<[f64; 3]>,
    /// Groove width across the groove on the plane (mm).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub groove_width_mm: Option<f64>,
    /// Groove point in the tool frame (mm; Eq. 22).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub tool_point_mm: Option<[f64; 3]>,
    /// Groove point on the path, stage displacement removed (mm; Eq. 23).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub path_point_mm: Option<[f64; 3]>,
    /// What could not be given, and why.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub missing: Option<String>,
    /// Time of the method alone (µs).
    pub elapsed_us: u64,
}

/// One frame's result.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(untagged)]
pub enum FrameResult {
    /// A laser frame.
    Laser(LaserFrameResult),
    /// A USLS frame.
    Usls(UslsFrameResult),
}

impl Light {
    /// The light a sidecar's `light` names (`usls`, `laser`).
    pub fn parse(name: &str) -> Option<Self> {
        match name {
            "usls" => Some(Self::Usls),
            "laser" => Some(Self::Laser),
            _ => None,
        }
    }
}

impl FrameResult {
    /// The light of the frame.
    pub fn light(&self) -> Light {
        match self {
            Self::Laser(_) => Light::Laser,
            Self::Usls(_) => Light::Usls,
        }
    }
}

/// One frame of the stream after demultiplexing.
#[derive(Debug, Clone)]
struct Frame {
    path: PathBuf,
    light: Light,
    sequence: u64,
    calib: Option<PathBuf>,
}

/// What a USLS frame gave before pairing.
#[derive(Debug, Clone)]
struct GrooveFrame {
    u_mid: f64,
    width_px: Option<f64>,
    edge_rows: [Option<f64>; 2],
    separation: f64,
    apr: f64,
    elapsed_us: u64,
}

/// Reads the stage CSV `sequence,lx_mm,ly_mm`; errors name the line.
pub fn read_stage_csv(path: &Path) -> Result<BTreeMap<u64, (f64, f64)>> {
    let bad = |problem: String| InferError::Data(data::DataError::Parse { path: path.to_path_buf(), problem });
    let text = std::fs::read_to_string(path)
        .map_err(|source| InferError::Data(data::DataError::Io { path: path.to_path_buf(), source }))?;
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap_or_default().split(',').map(str::trim).collect();
    if header.len() < 3 || header[..3] != ["sequence", "lx_mm", "ly_mm"] {
        return Err(bad(format!("line 1: expected the header `sequence,lx_mm,ly_mm`, got `{}`", header.join(","))));
    }
    let mut out = BTreeMap::new();
    for (i, line) in lines.enumerate() {
        if line.trim().is_empty() {
            continue;
        }
        let f: Vec<&str> = line.split(',').map(str::trim).collect();
        let parse = |k: usize| f.get(k).and_then(|s| s.parse::<f64>().ok()).filter(|x| x.is_finite());
        match (f.first().and_then(|s| s.parse::<u64>().ok()), parse(1), parse(2)) {
            (Some(s), Some(x), Some(y)) => {
                out.insert(s, (x, y));
            }
            _ => {
                return Err(bad(format!(
                    "line {}: expected a frame number and two finite millimetre values, got `{line}`",
                    i + 2
                )));
            }
        }
    }
    Ok(out)
}

/// Lists and demultiplexes the frames of a directory.
fn frames_of(dir: &Path) -> Result<Vec<std::result::Result<Frame, Record<FrameResult>>>> {
    let paths = collect_captures(std::slice::from_ref(&dir.to_path_buf()))?;
    let mut out = Vec::with_capacity(paths.len());
    for (i, path) in paths.into_iter().enumerate() {
        let name = path.display().to_string();
        let frame = match load_sidecar(&path) {
            Err(e) => Err(Record::failed(name, e)),
            Ok(None) => Ok(Frame {
                light: if i.is_multiple_of(2) { Light::Usls } else { Light::Laser },
                sequence: i as u64,
                calib: None,
                path,
            }),
            Ok(Some(s)) => {
                let light = match s.light.as_deref() {
                    None => Ok(if i.is_multiple_of(2) { Light::Usls } else { Light::Laser }),
                    Some(l) => Light::parse(l).ok_or_else(|| {
                        format!(
                            "capture {name}: sidecar `light` is `{l}`; a narrow-butt stream expects `usls` or `laser`"
                        )
                    }),
                };
                match light {
                    Ok(light) => Ok(Frame {
                        light,
                        sequence: s.sequence.unwrap_or(i as u64),
                        calib: calibration_path(&path, &s),
                        path,
                    }),
                    Err(e) => Err(Record::failed(name, e)),
                }
            }
        };
        out.push(frame);
    }
    Ok(out)
}

/// The calibration of a stream and its ray table.
#[derive(Debug)]
struct Geometry {
    cal: Calibration,
    rays: RayTable,
}

fn geometry(path: &Path) -> std::result::Result<Geometry, String> {
    let cal = load_calibration(path).map_err(|e| e.to_string())?;
    let rays = RayTable::new(&cal.camera).map_err(|e| format!("calibration {}: {e}", path.display()))?;
    Ok(Geometry { cal, rays })
}

fn check_size(img: &GrayImage, g: &Geometry, path: &Path) -> std::result::Result<(), String> {
    let (w, h) = (g.cal.camera.width as usize, g.cal.camera.height as usize);
    if img.width() != w || img.height() != h {
        return Err(format!(
            "capture {}: image is {}x{}, the calibration's camera is {w}x{h}",
            path.display(),
            img.width(),
            img.height()
        ));
    }
    Ok(())
}

fn arr(p: &Vec3) -> [f64; 3] {
    [p.x, p.y, p.z]
}

/// What one frame gave before pairing: its record, the groove of a USLS
/// frame, and whether the frame has something to draw.
struct Measured {
    record: Record<FrameResult>,
    groove: Option<GrooveFrame>,
    drawable: bool,
}

/// Frames before the newest whose laser planes a [`NarrowButtStream`] keeps
/// (a frame in order uses the two newest; one arriving late finds its own).
const KEEP_PLANES: usize = 8;

/// A narrow-butt stream measured frame by frame, as a station receives it:
/// the calibration and its ray table, the groove and cross-laser chains
/// with their buffers, the last USLS frame's groove (which the next laser
/// frame leaves out) and the laser planes seen so far.
///
/// [`track_stream`] measures a directory's frames through it and pairs each
/// groove with the laser planes on both sides once the stream is read.
/// [`NarrowButtStream::push`] cannot wait for the next laser frame: it
/// pairs a USLS frame with the planes already seen, the two newest before
/// it extrapolated linearly in the frame number (what [`track_stream`] does
/// at a stream's end), so that its result for frame *k* is the one
/// [`track_stream`] gives frame *k* on the frames up to *k*. A clone of a
/// fresh stream is another fresh stream sharing its calibration and ray table.
#[derive(Clone)]
pub struct NarrowButtStream {
    geometry: Arc<Geometry>,
    laser_params: CrossLaserParams,
    tracker: GrooveTracker,
    scratch: CrossLaserScratch,
    laser: CrossLaser,
    groove: Groove,
    band: Option<(Vec<Option<f64>>, f64)>,
    planes: BTreeMap<u64, (SurfacePlane, String)>,
}

impl std::fmt::Debug for NarrowButtStream {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("NarrowButtStream").field("planes", &self.planes.len()).finish()
    }
}

impl NarrowButtStream {
    /// A stream under the calibration file `calib` (its camera, laser planes
    /// and, for `tool_point_mm`, `tool_from_camera`).
    pub fn new(calib: &Path, groove: GrooveParams, laser: CrossLaserParams) -> Result<Self> {
        let geometry = geometry(calib).map_err(InferError::Calibration)?;
        Self::with_geometry(geometry, groove, laser)
    }

    fn with_geometry(geometry: Geometry, groove: GrooveParams, laser: CrossLaserParams) -> Result<Self> {
        Ok(Self {
            geometry: Arc::new(geometry),
            laser_params: laser,
            tracker: GrooveTracker::new(groove)?,
            scratch: CrossLaserScratch::new(),
            laser: CrossLaser::default(),
            groove: Groove::default(),
            band: None,
            planes: BTreeMap::new(),
        })
    }

    /// The groove of the last USLS frame measured.
    pub fn last_groove(&self) -> &Groove {
        &self.groove
    }

    /// The cross laser of the last laser frame measured.
    pub fn last_cross_laser(&self) -> &CrossLaser {
        &self.laser
    }

    /// Measures one frame (`name` labels its record) and, for a USLS frame,
    /// puts its groove on the laser planes seen so far; see the type's doc.
    /// With the stage's displacement `stage_mm` (`[lx, ly]`, a stage row) a
    /// USLS frame's result gets its `path_point_mm`.
    pub fn push(
        &mut self,
        name: &str,
        light: Light,
        sequence: u64,
        stage_mm: Option<[f64; 2]>,
        img: &GrayImage,
    ) -> Record<FrameResult> {
        let m = self.measure(name.to_string(), Path::new(name), light, sequence, img);
        let mut record = m.record;
        if let (Some(gf), Some(FrameResult::Usls(f))) = (m.groove, record.value_mut()) {
            self.pair(sequence, &gf, stage_mm.map(|[lx, ly]| Some((lx, ly))), f);
        }
        while self.planes.len() > KEEP_PLANES {
            self.planes.pop_first();
        }
        record.rechecked()
    }

    /// Measures one frame: a laser frame's plane (kept for pairing) or a
    /// USLS frame's groove (unpaired).
    fn measure(&mut self, name: String, path: &Path, light: Light, sequence: u64, img: &GrayImage) -> Measured {
        let failed = |record| Measured { record, groove: None, drawable: false };
        let g = &self.geometry;
        if let Err(e) = check_size(img, g, path) {
            return failed(Record::failed(name, e));
        }
        let start = Instant::now();
        match light {
            Light::Laser => {
                let band = self.band.as_ref().map(|(c, hw)| GrooveBand { centres: c, half_width_px: *hw });
                let r = measure_cross_laser(
                    img,
                    &g.cal.laser_planes,
                    &g.rays,
                    &self.laser_params,
                    band,
                    &mut self.scratch,
                    &mut self.laser,
                );
                let elapsed = start.elapsed().as_micros() as u64;
                match (r, self.laser.plane) {
                    (Ok(()), Some(p)) => {
                        let result = LaserFrameResult {
                            light: Light::Laser,
                            sequence,
                            plane: PlaneResult { normal: arr(&p.normal), d_mm: p.d_mm },
                            plane_rms_mm: p.rms_mm,
                            stripe_points: p.points,
                            elapsed_us: elapsed,
                        };
                        let record = Record::ok(name.clone(), FrameResult::Laser(result));
                        if record.is_ok() {
                            self.planes.insert(sequence, (p, name));
                        }
                        Measured { record, groove: None, drawable: true }
                    }
                    (Err(e), _) => failed(Record::failed(name, format!("laser frame: {e}"))),
                    (Ok(()), None) => failed(Record::failed(name, "laser frame: no plane")),
                }
            }
            Light::Usls => {
                let groove = &mut self.groove;
                if let Err(e) = self.tracker.detect(img, groove) {
                    return failed(Record::failed(name, format!("USLS frame: {e}")));
                }
                let elapsed = start.elapsed().as_micros() as u64;
                let mid = img.height() / 2;
                let Some(u_mid) = groove.centre_near(mid, NEAR_ROWS) else {
                    return failed(Record::failed(
                        name,
                        format!("USLS frame: groove not found within {NEAR_ROWS} rows of the middle row"),
                    ));
                };
                let row = |v: usize| groove.centre_near(v, NEAR_ROWS);
                let gf = GrooveFrame {
                    u_mid,
                    width_px: groove.width_near(mid, NEAR_ROWS),
                    edge_rows: [row(mid.saturating_sub(DIRECTION_ROWS)), row(mid + DIRECTION_ROWS)],
                    separation: groove.separation,
                    apr: groove.region.apr(),
                    elapsed_us: elapsed,
                };
                let record = Record::ok(
                    name,
                    FrameResult::Usls(UslsFrameResult {
                        light: Light::Usls,
                        sequence,
                        groove_u_px: gf.u_mid,
                        groove_width_px: gf.width_px,
                        separation_degree: gf.separation,
                        apr_px: gf.apr,
                        plane: None,
                        laser_frames: Vec::new(),
                        groove_point_mm: None,
                        groove_width_mm: None,
                        tool_point_mm: None,
                        path_point_mm: None,
                        missing: None,
                        elapsed_us: gf.elapsed_us,
                    }),
                );
                let hw = gf.width_px.unwrap_or(0.0) / 2.0;
                match &mut self.band {
                    Some((c, w)) => {
                        c.clear();
                        c.extend_from_slice(&groove.centres);
                        *w = hw;
                    }
                    None => self.band = Some((groove.centres.clone(), hw)),
                }
                Measured { record, groove: Some(gf), drawable: true }
            }
        }
    }

    /// Puts the groove of USLS frame `seq` on the nearest laser planes kept
    /// and completes its result `f`. `stage`: `None` without stage
    /// displacements; `Some(None)` when they are given but not this frame's
    /// (its `missing` says so).
    fn pair(&self, seq: u64, gf: &GrooveFrame, stage: Option<Option<(f64, f64)>>, f: &mut UslsFrameResult) {
        let (g, planes) = (&self.geometry, &self.planes);
        // The two planes nearest in time, one on each side when there are:
        // the groove point is interpolated (or, at the ends of the stream,
        // extrapolated) linearly in the frame number between them.
        let mut near: Vec<(u64, &(SurfacePlane, String))> = Vec::with_capacity(2);
        match (planes.range(..seq).next_back(), planes.range(seq + 1..).next()) {
            (Some((b, pb)), Some((a, pa))) => near.extend([(*b, pb), (*a, pa)]),
            (Some((b, pb)), None) => {
                near.push((*b, pb));
                near.extend(planes.range(..*b).next_back().map(|(s, p)| (*s, p)));
            }
            (None, Some((a, pa))) => {
                near.push((*a, pa));
                near.extend(planes.range(a + 1..).next().map(|(s, p)| (*s, p)));
            }
            (None, None) => {}
        }
        if near.is_empty() {
            f.missing = Some("plane, groove_point_mm: no laser frame of the stream gave a plane".into());
            return;
        }
        let mid = (g.cal.camera.height as f64 / 2.0).floor();
        let on = |pl: &SurfacePlane, u: f64, v: f64| groove_point(pl, &g.rays, u, v);
        // Weight of the second plane: t = (k - s1) / (s2 - s1).
        let t = match near.as_slice() {
            [(s1, _), (s2, _)] if s1 != s2 => (seq as f64 - *s1 as f64) / (*s2 as f64 - *s1 as f64),
            _ => 0.0,
        };
        let blend = |a: Vec3, b: Option<Vec3>| b.map_or(a, |b| a + (b - a) * t);
        let first = near.first().map(|(_, p)| p.0);
        let second = near.get(1).map(|(_, p)| p.0);
        let point = first.and_then(|p1| {
            let a = on(&p1, gf.u_mid, mid)?;
            Some(blend(a, second.and_then(|p2| on(&p2, gf.u_mid, mid))))
        });
        let (normal, d) = match (first, second) {
            (Some(p1), Some(p2)) => {
                ((p1.normal + (p2.normal - p1.normal) * t).normalize(), p1.d_mm + (p2.d_mm - p1.d_mm) * t)
            }
            (Some(p1), None) => (p1.normal, p1.d_mm),
            _ => return,
        };
        let chosen: Vec<&(SurfacePlane, String)> = near.iter().map(|(_, p)| *p).collect();
        f.plane = Some(PlaneResult { normal: arr(&normal), d_mm: d });
        f.laser_frames = chosen.iter().map(|(_, n)| n.clone()).collect();
        let Some(point) = point else {
            f.missing = Some("groove_point_mm: the groove's ray does not meet the plane".into());
            return;
        };
        f.groove_point_mm = Some(arr(&point));
        // Width across the groove: edges at the middle row on the plane, less
        // their component along the groove's 3-D direction.
        if let Some(wpx) = gf.width_px {
            let plane0 = chosen.first().map(|(pl, _)| *pl);
            let width = plane0.and_then(|pl| {
                let e1 = on(&pl, gf.u_mid - wpx / 2.0, mid)?;
                let e2 = on(&pl, gf.u_mid + wpx / 2.0, mid)?;
                let across = e2 - e1;
                let dir = match gf.edge_rows {
                    [Some(a), Some(b)] => {
                        let p1 = on(&pl, a, mid - DIRECTION_ROWS as f64)?;
                        let p2 = on(&pl, b, mid + DIRECTION_ROWS as f64)?;
                        Some((p2 - p1).normalize())
                    }
                    _ => None,
                };
                Some(match dir {
                    Some(dv) => (across - dv * across.dot(&dv)).norm(),
                    None => across.norm(),
                })
            });
            f.groove_width_mm = width;
        }
        match g.cal.to_tool(&point) {
            Some(t) => {
                f.tool_point_mm = Some(arr(&t));
                if let Some(row) = stage {
                    match row {
                        Some((lx, ly)) => f.path_point_mm = Some([t.x - lx, t.y - ly, t.z]),
                        None => f.missing = Some(format!("path_point_mm: no stage row for frame {seq}")),
                    }
                }
            }
            None => f.missing = Some("tool_point_mm: the calibration has no tool_from_camera".into()),
        }
    }
}

/// Runs a stream directory and returns one record per frame, in frame
/// order, and the overlays that could not be written (one sentence each;
/// their frames' records stand). Only an unreadable directory is an error;
/// every frame's problem is a record.
pub fn track_stream(dir: &Path, opts: &StreamOptions) -> Result<(Vec<Record<FrameResult>>, Vec<String>)> {
    let mut overlay_errors = Vec::new();
    let mut draw = |path: &Path, img: &image::RgbImage| {
        if let Some(out) = &opts.overlay
            && let Err(e) = overlay::write_overlay_for(out, path, img)
        {
            overlay_errors.push(overlay::failure(path, &e));
        }
    };
    let stage = opts.stage.as_deref().map(read_stage_csv).transpose()?;
    let mut frames = frames_of(dir)?;
    frames.sort_by_key(|f| match f {
        Ok(f) => f.sequence,
        Err(_) => 0,
    });
    // Two frames claiming one sequence number: the pairing in time is unknown there.
    let mut seen: BTreeMap<u64, PathBuf> = BTreeMap::new();
    for f in &mut frames {
        if let Ok(frame) = f {
            if let Some(first) = seen.get(&frame.sequence) {
                *f = Err(Record::failed(
                    frame.path.display().to_string(),
                    format!(
                        "sequence {} is also the sequence of {}; each frame of a stream needs its own",
                        frame.sequence,
                        first.display()
                    ),
                ));
            } else {
                seen.insert(frame.sequence, frame.path.clone());
            }
        }
    }
    let calib_path = opts.calib.clone().or_else(|| frames.iter().find_map(|f| f.as_ref().ok()?.calib.clone()));
    let geometry = match &calib_path {
        Some(p) => geometry(p),
        None => Err(format!("{}: no calibration; pass --calib or give the frames sidecars naming one", dir.display())),
    };
    // Without a calibration every frame fails; bad chain parameters fail the run.
    let mut stream = match geometry {
        Ok(g) => Ok(NarrowButtStream::with_geometry(g, opts.groove, opts.laser)?),
        Err(e) => {
            GrooveTracker::new(opts.groove)?;
            Err(e)
        }
    };
    let mut records: Vec<Record<FrameResult>> = Vec::with_capacity(frames.len());
    // Per USLS frame: its record index and what it gave.
    let mut grooves: Vec<(usize, u64, GrooveFrame)> = Vec::new();
    for f in frames {
        let f = match f {
            Ok(f) => f,
            Err(r) => {
                records.push(r);
                continue;
            }
        };
        let name = f.path.display().to_string();
        let s = match &mut stream {
            Ok(s) => s,
            Err(e) => {
                records.push(Record::failed(name, e));
                continue;
            }
        };
        let img = match decode_image(&f.path) {
            Ok(i) => i,
            Err(e) => {
                records.push(Record::failed(name, e));
                continue;
            }
        };
        let m = s.measure(name, &f.path, f.light, f.sequence, &img);
        if m.drawable && opts.overlay.is_some() {
            match f.light {
                Light::Laser => draw(&f.path, &overlay::draw_cross_laser(&img, &s.laser.lines)),
                Light::Usls => draw(&f.path, &overlay::draw_groove(&img, &s.groove.centres, &s.groove.widths_px)),
            }
        }
        records.push(m.record);
        if let Some(gf) = m.groove {
            grooves.push((records.len() - 1, f.sequence, gf));
        }
    }
    // Pair each groove with the nearest laser plane(s), once every plane is known.
    if let Ok(s) = &stream {
        for (idx, seq, gf) in grooves {
            if let Some(FrameResult::Usls(f)) = records.get_mut(idx).and_then(Record::value_mut) {
                s.pair(seq, &gf, stage.as_ref().map(|rows| rows.get(&seq).copied()), f);
            }
        }
    }
    Ok((records.into_iter().map(Record::rechecked).collect(), overlay_errors))
}
