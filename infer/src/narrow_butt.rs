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

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

use data::calib::load_calibration;
use data::capture::{calibration_path, collect_captures, decode_image, load_sidecar};
use features::camera::{Calibration, RayTable, Vec3};
use features::image::GrayImage;
use features::narrow_butt::{
    CrossLaser, CrossLaserParams, CrossLaserScratch, Groove, GrooveBand, GrooveParams, GrooveTracker, SurfacePlane,
    groove_point, measure_cross_laser,
};
use serde_json::{Map, Value, json};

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
}

/// Which light lit a frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Light {
    /// The uniform surface light source.
    Usls,
    /// The cross-line laser.
    Laser,
}

impl Light {
    fn as_str(self) -> &'static str {
        match self {
            Light::Usls => "usls",
            Light::Laser => "laser",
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
fn frames_of(dir: &Path) -> Result<Vec<std::result::Result<Frame, Record>>> {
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
                    Some("usls") => Ok(Light::Usls),
                    Some("laser") => Ok(Light::Laser),
                    None => Ok(if i.is_multiple_of(2) { Light::Usls } else { Light::Laser }),
                    Some(other) => Err(format!(
                        "capture {name}: sidecar `light` is `{other}`; a narrow-butt stream expects `usls` or `laser`"
                    )),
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

fn vec_json(p: &Vec3) -> Value {
    json!([p.x, p.y, p.z])
}

/// Runs a stream directory and returns one record per frame, in frame order.
/// Only an unreadable directory is an error; every frame's problem is a record.
pub fn track_stream(dir: &Path, opts: &StreamOptions) -> Result<Vec<Record>> {
    let stage = opts.stage.as_deref().map(read_stage_csv).transpose()?;
    let mut frames = frames_of(dir)?;
    frames.sort_by_key(|f| match f {
        Ok(f) => f.sequence,
        Err(_) => 0,
    });
    let calib_path = opts.calib.clone().or_else(|| frames.iter().find_map(|f| f.as_ref().ok()?.calib.clone()));
    let geometry = match &calib_path {
        Some(p) => geometry(p),
        None => Err(format!("{}: no calibration; pass --calib or give the frames sidecars naming one", dir.display())),
    };
    let mut tracker = GrooveTracker::new(opts.groove)?;
    let mut scratch = CrossLaserScratch::new();
    let mut laser = CrossLaser::default();
    let mut groove = Groove::default();
    // The last USLS frame's groove, which the next laser frame leaves out.
    let mut last_groove: Option<(Vec<Option<f64>>, f64)> = None;
    let mut records: Vec<Record> = Vec::with_capacity(frames.len());
    // Per frame: its record index and what it gave.
    let mut planes: BTreeMap<u64, (SurfacePlane, String)> = BTreeMap::new();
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
        let g = match &geometry {
            Ok(g) => g,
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
        if let Err(e) = check_size(&img, g, &f.path) {
            records.push(Record::failed(name, e));
            continue;
        }
        let mut fields = Map::new();
        fields.insert("light".into(), json!(f.light.as_str()));
        fields.insert("sequence".into(), json!(f.sequence));
        let start = Instant::now();
        match f.light {
            Light::Laser => {
                let band = last_groove.as_ref().map(|(c, hw)| GrooveBand { centres: c, half_width_px: *hw });
                let r = measure_cross_laser(
                    &img,
                    &g.cal.laser_planes,
                    &g.rays,
                    &opts.laser,
                    band,
                    &mut scratch,
                    &mut laser,
                );
                let elapsed = start.elapsed().as_micros() as u64;
                match (r, laser.plane) {
                    (Ok(()), Some(p)) => {
                        fields.insert("plane".into(), json!({ "normal": vec_json(&p.normal), "d_mm": p.d_mm }));
                        fields.insert("plane_rms_mm".into(), json!(p.rms_mm));
                        fields.insert("stripe_points".into(), json!(p.points));
                        fields.insert("elapsed_us".into(), json!(elapsed));
                        planes.insert(f.sequence, (p, name.clone()));
                        records.push(Record::ok(name, fields));
                    }
                    (Err(e), _) => records.push(Record::failed(name, format!("laser frame: {e}"))),
                    (Ok(()), None) => records.push(Record::failed(name, "laser frame: no plane")),
                }
            }
            Light::Usls => match tracker.detect(&img, &mut groove) {
                Err(e) => records.push(Record::failed(name, format!("USLS frame: {e}"))),
                Ok(()) => {
                    let elapsed = start.elapsed().as_micros() as u64;
                    let mid = img.height() / 2;
                    let Some(u_mid) = groove.centre_near(mid, NEAR_ROWS) else {
                        records.push(Record::failed(
                            name,
                            format!("USLS frame: groove not found within {NEAR_ROWS} rows of the middle row"),
                        ));
                        continue;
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
                    records.push(Record::ok(name, fields));
                    let hw = gf.width_px.unwrap_or(0.0) / 2.0;
                    match &mut last_groove {
                        Some((c, w)) => {
                            c.clear();
                            c.extend_from_slice(&groove.centres);
                            *w = hw;
                        }
                        None => last_groove = Some((groove.centres.clone(), hw)),
                    }
                    grooves.push((records.len() - 1, f.sequence, gf));
                }
            },
        }
    }
    // Pair each groove with the nearest laser plane(s).
    for (idx, seq, gf) in grooves {
        let Some(rec) = records.get_mut(idx) else { continue };
        let f = &mut rec.fields;
        f.insert("groove_u_px".into(), json!(gf.u_mid));
        f.insert("groove_width_px".into(), json!(gf.width_px));
        f.insert("separation_degree".into(), json!(gf.separation));
        f.insert("apr_px".into(), json!(gf.apr));
        f.insert("elapsed_us".into(), json!(gf.elapsed_us));
        let Ok(g) = &geometry else { continue };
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
            f.insert("missing".into(), json!("plane, groove_point_mm: no laser frame of the stream gave a plane"));
            continue;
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
            _ => continue,
        };
        let chosen: Vec<&(SurfacePlane, String)> = near.iter().map(|(_, p)| *p).collect();
        f.insert("plane".into(), json!({ "normal": vec_json(&normal), "d_mm": d }));
        f.insert("laser_frames".into(), json!(chosen.iter().map(|(_, n)| n.clone()).collect::<Vec<_>>()));
        let Some(point) = point else {
            f.insert("missing".into(), json!("groove_point_mm: the groove's ray does not meet the plane"));
            continue;
        };
        f.insert("groove_point_mm".into(), vec_json(&point));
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
            f.insert("groove_width_mm".into(), json!(width));
        }
        match g.cal.to_tool(&point) {
            Some(t) => {
                f.insert("tool_point_mm".into(), vec_json(&t));
                if let Some(stage) = &stage {
                    match stage.get(&seq) {
                        Some(&(lx, ly)) => {
                            f.insert("path_point_mm".into(), json!([t.x - lx, t.y - ly, t.z]));
                        }
                        None => {
                            f.insert("missing".into(), json!(format!("path_point_mm: no stage row for frame {seq}")));
                        }
                    }
                }
            }
            None => {
                f.insert("missing".into(), json!("tool_point_mm: the calibration has no tool_from_camera"));
            }
        }
    }
    Ok(records)
}

/// Accuracy of a simulated stream against its sidecars' truth.
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct StreamAccuracy {
    /// USLS frames compared.
    pub usls_frames: usize,
    /// Laser frames compared.
    pub laser_frames: usize,
    /// Frames whose record failed.
    pub failed: usize,
    /// Median and largest groove-centre error over all rows of all USLS frames (px).
    pub centre_err_px: [f64; 2],
    /// Rows compared.
    pub rows: usize,
    /// Median and largest 3-D groove-point error (mm).
    pub point_err_mm: [f64; 2],
    /// Median and largest plane-normal error of the laser frames (degrees).
    pub normal_err_deg: [f64; 2],
    /// Median and largest groove-width error (mm).
    pub width_err_mm: [f64; 2],
}

fn med_max(v: &mut [f64]) -> [f64; 2] {
    if v.is_empty() {
        return [f64::NAN, f64::NAN];
    }
    v.sort_by(f64::total_cmp);
    [v[v.len() / 2], v[v.len() - 1]]
}

fn truth_vec(t: &Value, key: &str) -> Option<Vec3> {
    let a = t.get(key)?.as_array()?;
    Some(Vec3::new(a.first()?.as_f64()?, a.get(1)?.as_f64()?, a.get(2)?.as_f64()?))
}

fn field_vec(r: &Record, key: &str) -> Option<Vec3> {
    let a = r.fields.get(key)?.as_array()?;
    Some(Vec3::new(a.first()?.as_f64()?, a.get(1)?.as_f64()?, a.get(2)?.as_f64()?))
}

/// Compares a stream's records with the truth of its sidecars. The per-row
/// centre errors are recomputed with a fresh tracker, as the stream ran.
pub fn stream_accuracy(dir: &Path, opts: &StreamOptions) -> Result<(Vec<Record>, StreamAccuracy)> {
    let records = track_stream(dir, opts)?;
    let mut acc = StreamAccuracy::default();
    let (mut centre, mut point, mut normal, mut width) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    let mut tracker = GrooveTracker::new(opts.groove)?;
    let mut groove = Groove::default();
    for r in &records {
        if !r.is_ok() {
            acc.failed += 1;
            continue;
        }
        let path = PathBuf::from(&r.capture);
        let Some(truth) = load_sidecar(&path)?.and_then(|s| s.truth) else { continue };
        if let Some(n) = truth_vec(&truth, "surface_normal")
            && r.text("light") == Some("laser")
            && let Some(m) = r.fields.get("plane").and_then(|p| p.get("normal")).and_then(Value::as_array)
            && let (Some(x), Some(y), Some(z)) =
                (m.first().and_then(Value::as_f64), m.get(1).and_then(Value::as_f64), m.get(2).and_then(Value::as_f64))
        {
            let c = (Vec3::new(x, y, z).dot(&n) / n.norm()).abs().min(1.0);
            normal.push(c.acos().to_degrees());
            acc.laser_frames += 1;
        }
        if r.text("light") != Some("usls") {
            continue;
        }
        acc.usls_frames += 1;
        if let (Some(t), Some(m)) = (truth_vec(&truth, "groove_point_mm"), field_vec(r, "groove_point_mm")) {
            point.push((t - m).norm());
        }
        if let (Some(t), Some(m)) = (truth.get("groove_width_mm").and_then(Value::as_f64), r.number("groove_width_mm"))
        {
            width.push((t - m).abs());
        }
        let img = decode_image(&path)?;
        if tracker.detect(&img, &mut groove).is_ok()
            && let Some(us) = truth.get("groove_u_px").and_then(Value::as_array)
        {
            for (v, t) in us.iter().enumerate() {
                if let (Some(t), Some(m)) = (t.as_f64(), groove.centre_at(v)) {
                    centre.push((t - m).abs());
                }
            }
        }
    }
    acc.rows = centre.len();
    acc.centre_err_px = med_max(&mut centre);
    acc.point_err_mm = med_max(&mut point);
    acc.normal_err_deg = med_max(&mut normal);
    acc.width_err_mm = med_max(&mut width);
    Ok((records, acc))
}

impl StreamAccuracy {
    /// A table for people; a quantity no frame gave reads "none measured", not NaN.
    pub fn table(&self) -> String {
        let stat = |x: [f64; 2], digits: usize| {
            if x.iter().any(|v| v.is_nan()) {
                "none measured".to_string()
            } else {
                format!("median {:.*}, max {:.*}", digits, x[0], digits, x[1])
            }
        };
        format!(
            "frames: {} USLS, {} laser, {} failed\n\
             groove centre error (px, {} rows): {}\n\
             groove point 3-D error (mm): {}\n\
             plane normal error (deg): {}\n\
             groove width error (mm): {}\n",
            self.usls_frames,
            self.laser_frames,
            self.failed,
            self.rows,
            stat(self.centre_err_px, 3),
            stat(self.point_err_mm, 4),
            stat(self.normal_err_deg, 3),
            stat(self.width_err_mm, 4),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_quantity_no_frame_gave_reads_none_measured() {
        let mut v: Vec<f64> = Vec::new();
        let acc = StreamAccuracy {
            laser_frames: 3,
            failed: 3,
            centre_err_px: med_max(&mut v),
            point_err_mm: med_max(&mut v),
            normal_err_deg: med_max(&mut [0.031, 0.041, 0.02]),
            width_err_mm: med_max(&mut v),
            ..StreamAccuracy::default()
        };
        let t = acc.table();
        assert!(!t.contains("NaN"), "{t}");
        assert!(t.contains("groove centre error (px, 0 rows): none measured"), "{t}");
        assert!(t.contains("plane normal error (deg): median 0.031, max 0.041"), "{t}");
    }
}
