//! From a stripe in the image to the weld's cross-section in millimetres.
//!
//! Each stripe centre is triangulated on the laser plane (per-pixel ray
//! table); the points are then expressed in the cross-section, the plane
//! spanned by the stripe's direction on the workpiece and the optical axis
//! (FORMATS.md, bead truth): `s` along the stripe (mm, increasing with the
//! column), `z` along the optical axis (mm, larger = farther). A tilted laser
//! plane cuts the bead obliquely; dropping the coordinate along the weld axis
//! maps the in-plane distances into the cross-section.
//!
//! That frame assumes the sensor looks along the workpiece normal. A camera
//! rolled about the stripe (about the axis across the weld) turns the laser
//! sheet about the stripe itself: one stripe looks the same and cannot tell.
//! When the weld's axis is known in the camera frame (a robot pose and the
//! hand-eye transform, with the seam direction: [`StripeGeometry::weld_axis`]),
//! the section is instead the plane perpendicular to that axis
//! ([`SectionFrame::across_weld`]): `s` along the stripe's direction with its
//! along-weld part removed, `z` perpendicular to both, pointing away from the
//! camera.

use crate::camera::{Calibration, LaserPlane, RayTable, RigidTransform, Vec3};
use crate::fit::{fit_line, fit_line_total};
use crate::{FeatureError, Result};

/// The calibrated geometry of a single-stripe sensor, built once per calibration.
#[derive(Debug, Clone)]
pub struct StripeGeometry {
    /// Rays of every pixel.
    pub table: RayTable,
    /// The laser plane.
    pub plane: LaserPlane,
    /// Hand-eye transform to the tool frame, when calibrated.
    pub tool_from_camera: Option<RigidTransform>,
    /// The weld's axis in the camera frame (unit), when known for the capture
    /// at hand (a robot pose, the hand-eye transform and the seam direction);
    /// `None`: the sensor is taken to look along the workpiece normal.
    pub weld_axis: Option<Vec3>,
}

impl StripeGeometry {
    /// Builds the ray table; needs a validated calibration with a laser plane.
    pub fn new(cal: &Calibration) -> Result<Self> {
        let plane = cal.main_plane()?.clone();
        Ok(Self {
            table: RayTable::new(&cal.camera)?,
            plane,
            tool_from_camera: cal.tool_from_camera.clone(),
            weld_axis: None,
        })
    }

    /// Sets the weld's axis in the camera frame for the next captures
    /// (normalised; `None`, or a zero or non-finite vector: unknown).
    pub fn set_weld_axis(&mut self, axis: Option<Vec3>) {
        self.weld_axis = axis.filter(|a| a.iter().all(|x| x.is_finite())).and_then(|a| a.try_normalize(1e-12));
    }

    /// Checks that an image has the calibrated size.
    pub fn check_size(&self, width: usize, height: usize) -> Result<()> {
        if width != self.table.width() || height != self.table.height() {
            return Err(FeatureError::Image {
                width,
                height,
                problem: format!(
                    "the calibration is for {}x{} images (camera.width, camera.height)",
                    self.table.width(),
                    self.table.height()
                ),
            });
        }
        Ok(())
    }
}

/// One stripe point: image position, camera-frame point and cross-section coordinates.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SectionPoint {
    /// Column (px).
    pub u: f64,
    /// Row (px).
    pub v: f64,
    /// Camera-frame point (mm).
    pub p: Vec3,
    /// Along the stripe in the cross-section (mm).
    pub s: f64,
    /// Along the optical axis (mm, larger = farther).
    pub z: f64,
}

/// Triangulates stripe centres (one row per column) into `out`, ordered by column.
pub fn triangulate(centres: &[Option<f64>], geo: &StripeGeometry, out: &mut Vec<SectionPoint>) {
    out.clear();
    for (u, c) in centres.iter().enumerate() {
        let Some(v) = *c else { continue };
        if let Some(p) = geo.table.triangulate(&geo.plane, u as f64, v) {
            out.push(SectionPoint { u: u as f64, v, p, s: 0.0, z: p.z });
        }
    }
}

/// The stripe direction in the cross-section (unit, perpendicular to the
/// optical axis, pointing toward larger columns), from a total least-squares
/// line through the points' x–y coordinates.
pub fn stripe_direction(points: &[SectionPoint], scratch: &mut Vec<[f64; 2]>) -> Option<Vec3> {
    scratch.clear();
    scratch.extend(points.iter().map(|q| [q.p.x, q.p.y]));
    let line = fit_line_total(scratch)?;
    let mut dir = Vec3::new(line.normal[1], -line.normal[0], 0.0);
    if let (Some(a), Some(b)) = (points.first(), points.last())
        && dir.dot(&(b.p - a.p)) < 0.0
    {
        dir = -dir;
    }
    Some(dir)
}

/// The cross-section's axes in the camera frame: `s = p · along`,
/// `z = p · depth`; the weld's `axis` is perpendicular to both.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SectionFrame {
    /// Along the stripe, toward larger columns (unit).
    pub along: Vec3,
    /// Depth, away from the camera (unit).
    pub depth: Vec3,
    /// The weld's axis (unit).
    pub axis: Vec3,
}

impl SectionFrame {
    /// The section of a sensor looking along the workpiece normal: `along`
    /// the stripe direction (perpendicular to the optical axis), `depth` the
    /// optical axis.
    pub fn of_stripe(dir: &Vec3) -> Self {
        let depth = Vec3::new(0.0, 0.0, 1.0);
        Self { along: *dir, depth, axis: depth.cross(dir) }
    }

    /// The plane perpendicular to the weld's `axis` (camera frame, unit):
    /// `along` the stripe direction `dir` with its along-weld part removed,
    /// `depth` perpendicular to both and away from the camera. `None` when
    /// the stripe runs along the weld (within about 6°).
    pub fn across_weld(dir: &Vec3, axis: &Vec3) -> Option<Self> {
        let along = (dir - axis * dir.dot(axis)).try_normalize(0.1)?;
        let mut depth = axis.cross(&along);
        if depth.z < 0.0 {
            depth = -depth;
        }
        Some(Self { along, depth, axis: *axis })
    }

    /// The section coordinates `[s, z]` of a camera-frame point.
    pub fn coords(&self, p: &Vec3) -> [f64; 2] {
        [p.dot(&self.along), p.dot(&self.depth)]
    }

    /// A section point `(s, z)` back to the camera frame, on the laser plane
    /// (moved along the weld's axis); `None` when the plane contains the axis.
    pub fn to_camera(&self, s: f64, z: f64, plane: &LaserPlane) -> Option<Vec3> {
        let n = plane.normal();
        let base = self.along * s + self.depth * z;
        let denom = n.dot(&self.axis);
        if denom.abs() < 1e-12 {
            return None;
        }
        Some(base + self.axis * ((plane.d_mm - n.dot(&base)) / denom))
    }
}

/// Fills `s` and `z` of every point for the cross-section `frame`.
pub fn project_to_section(points: &mut [SectionPoint], frame: &SectionFrame) {
    for q in points.iter_mut() {
        [q.s, q.z] = frame.coords(&q.p);
    }
}

/// The cross-section of triangulated stripe points: refuses fewer than
/// `min_points` (naming how many there were), finds the stripe direction
/// ([`stripe_direction`]), the section frame ([`SectionFrame::of_stripe`], or
/// [`SectionFrame::across_weld`] when `weld_axis` is known) and fills every
/// point's `s` and `z` ([`project_to_section`]). `xy` is scratch.
pub fn section_axis(
    points: &mut [SectionPoint],
    min_points: usize,
    weld_axis: Option<&Vec3>,
    xy: &mut Vec<[f64; 2]>,
) -> Result<SectionFrame> {
    if points.len() < min_points {
        return Err(FeatureError::not_found(
            "laser stripe",
            format!("only {} stripe points triangulated, expected at least {min_points}", points.len()),
        ));
    }
    let dir = stripe_direction(points, xy)
        .ok_or_else(|| FeatureError::not_found("laser stripe", "the stripe points are degenerate"))?;
    let frame = match weld_axis {
        Some(axis) => SectionFrame::across_weld(&dir, axis).ok_or_else(|| {
            FeatureError::not_found("laser stripe", "the stripe runs along the weld's axis (from the robot pose)")
        })?,
        None => SectionFrame::of_stripe(&dir),
    };
    project_to_section(points, &frame);
    Ok(frame)
}

/// The stripe → triangulation → section front end every single-stripe
/// measurement shares (beads, butt joints, the alignment CNN's input):
/// the stripe centres (one row per column) triangulated on the laser plane
/// ([`triangulate`]), the cross-section axis ([`section_axis`], at least
/// `min_points` points), then the outliers dropped ([`drop_outliers`]).
/// The section is across the weld's axis when `geo` knows it
/// ([`StripeGeometry::weld_axis`]). Returns the section frame; the points,
/// ordered by column, are in `points`. Allocation-free once the buffers are
/// warm.
pub fn stripe_section(
    centres: &[Option<f64>],
    geo: &StripeGeometry,
    min_points: usize,
    points: &mut Vec<SectionPoint>,
    xy: &mut Vec<[f64; 2]>,
    stray: &mut StrayScratch,
) -> Result<SectionFrame> {
    triangulate(centres, geo, points);
    let frame = section_axis(points, min_points, geo.weld_axis.as_ref(), xy)?;
    drop_outliers(points, stray);
    Ok(frame)
}

/// Half-window (points) of the running median that finds spikes.
const DESPIKE_HALF: usize = 7;
/// A point this far (mm) from its running median is a spike...
const DESPIKE_MIN_MM: f64 = 0.3;
/// ...or this many robust scales, whichever is larger.
const DESPIKE_SIGMAS: f64 = 6.0;

/// Drops stripe points that jump away from their neighbours (spatter, glare
/// edges): farther from the running median than a floor and than a multiple
/// of the median deviation.
pub fn despike(points: &mut Vec<SectionPoint>, scratch: &mut Vec<f64>) {
    let n = points.len();
    if n < 2 * DESPIKE_HALF + 1 {
        return;
    }
    scratch.clear();
    scratch.resize(2 * n, 0.0);
    let (dev, abs) = scratch.split_at_mut(n);
    // Running median of 2·DESPIKE_HALF + 1 points, kept as a sorted sliding
    // window (integer keys, 0.1 µm): one removal and one insertion per step.
    const W: usize = 2 * DESPIKE_HALF + 1;
    let key = |i: usize| points.get(i).map_or(0, |q| (q.z * 1e4).round() as i64);
    let mut win = [0i64; W];
    for (k, slot) in win.iter_mut().enumerate() {
        *slot = key(k);
    }
    win.sort_unstable();
    let mut lo = 0;
    for (i, d) in dev.iter_mut().enumerate() {
        let want = i.saturating_sub(DESPIKE_HALF).min(n - W);
        while lo < want {
            let (out, inc) = (key(lo), key(lo + W));
            let pos = win.partition_point(|&x| x < out).min(W - 1);
            win.copy_within(pos + 1.., pos);
            let at = win[..W - 1].partition_point(|&x| x < inc);
            win.copy_within(at..W - 1, at + 1);
            win[at] = inc;
            lo += 1;
        }
        *d = points.get(i).map_or(0.0, |q| q.z) - win[DESPIKE_HALF] as f64 * 1e-4;
    }
    for (a, d) in abs.iter_mut().zip(dev.iter()) {
        *a = d.abs();
    }
    let mid = n / 2;
    abs.select_nth_unstable_by(mid, f64::total_cmp);
    let limit = DESPIKE_MIN_MM.max(DESPIKE_SIGMAS * crate::stats::MAD_TO_SIGMA * abs.get(mid).copied().unwrap_or(0.0));
    let mut i = 0;
    points.retain(|_| {
        let keep = dev.get(i).is_none_or(|d| d.abs() <= limit);
        i += 1;
        keep
    });
}

/// A jump along `z` (mm) between consecutive stripe points that starts a new
/// run: more than a bead flank rises between two columns, or across a
/// dropout of a few (a 45° flank across 5 missing columns of 0.1 mm: 0.5 mm).
const RUN_JUMP_MM: f64 = 0.6;
/// Runs of fewer points may be stray (fewer than a plate needs in the split search).
const STRAY_MAX_POINTS: usize = 40;
/// Points of the long runs on each side that a short run is compared with.
const STRAY_CONTEXT_POINTS: usize = 30;
/// Fewest context points on a side for its line to count.
const STRAY_MIN_CONTEXT: usize = 5;
/// A short run this far (mm) from the level where its two sides' lines
/// meet it, when they agree, is stray: the surface does not leave itself
/// by 0.8 mm for a few millimetres and come back (a spatter streak or a
/// reflection 1–1.5 mm over a bead's crest had been read as its crest).
const STRAY_BRIDGE_MM: f64 = 0.8;
/// With one side only (at the section's ends), or at a step, a short run
/// this far (mm) from the side's line, or outside the two sides' levels, is stray.
const STRAY_OFFSET_MM: f64 = 1.5;
/// Two sides that disagree by more than this (mm) make a step (the joint):
/// a short run between them is kept if its level is between the two sides'.
const STRAY_SIDES_MM: f64 = 1.0;

/// Buffers of [`drop_stray_runs`] and [`drop_outliers`].
#[derive(Debug, Clone, Default)]
pub struct StrayScratch {
    spike: Vec<f64>,
    runs: Vec<[usize; 2]>,
    long: Vec<bool>,
    keep: Vec<bool>,
    level: Vec<f64>,
    side: Vec<[f64; 2]>,
}

/// The outliers of a stripe's section, as every stripe measurement drops
/// them before fitting: single spikes ([`despike`]), then short stray runs
/// ([`drop_stray_runs`]).
pub fn drop_outliers(points: &mut Vec<SectionPoint>, s: &mut StrayScratch) {
    despike(points, &mut s.spike);
    drop_stray_runs(points, s);
}

/// Drops short runs of stripe points that leave the surface and come back
/// (a glare spot or a reflection read as stripe, a bright border artefact):
/// [`despike`] removes single points, not clusters of 6–25 columns several
/// millimetres off, which pull the least-squares split of
/// [`crate::butt_joint`] onto themselves. The points are cut into runs where
/// consecutive points jump by more than [`RUN_JUMP_MM`]; a run shorter than
/// [`STRAY_MAX_POINTS`] is dropped when its median `z` is farther than
/// [`STRAY_BRIDGE_MM`] from the lines through the nearest
/// [`STRAY_CONTEXT_POINTS`] points of long runs on each side, and those two
/// sides agree within [`STRAY_SIDES_MM`] (one side suffices at the ends,
/// with [`STRAY_OFFSET_MM`]).
/// A short run between two plates at different heights is kept when its
/// level lies between theirs (within [`STRAY_OFFSET_MM`]): it may be the
/// joint's edge. Returns the number of points dropped.
pub fn drop_stray_runs(points: &mut Vec<SectionPoint>, s: &mut StrayScratch) -> usize {
    let n = points.len();
    s.runs.clear();
    let mut start = 0;
    for (i, pair) in points.windows(2).enumerate() {
        if (pair[1].z - pair[0].z).abs() > RUN_JUMP_MM {
            s.runs.push([start, i + 1]);
            start = i + 1;
        }
    }
    s.runs.push([start, n]);
    if s.runs.len() < 2 {
        return 0;
    }
    s.long.clear();
    s.long.resize(n, false);
    for &[a, b] in &s.runs {
        if b - a >= STRAY_MAX_POINTS {
            s.long.get_mut(a..b).into_iter().flatten().for_each(|l| *l = true);
        }
    }
    s.keep.clear();
    s.keep.resize(n, true);
    for &[a, b] in &s.runs {
        let Some(run) = points.get(a..b) else { continue };
        if run.len() >= STRAY_MAX_POINTS || run.is_empty() {
            continue;
        }
        s.level.clear();
        s.level.extend(run.iter().map(|q| q.z));
        let mid = s.level.len() / 2;
        s.level.select_nth_unstable_by(mid, f64::total_cmp);
        let level = s.level.get(mid).copied().unwrap_or(0.0);
        let centre = run.iter().map(|q| q.s).sum::<f64>() / run.len() as f64;
        // The line z(s) through each side's nearest long-run points, at the run's centre.
        let mut refs = [None, None];
        for (k, slot) in refs.iter_mut().enumerate() {
            s.side.clear();
            let long = |i: &usize| s.long.get(*i).copied().unwrap_or(false);
            let pick = |i: usize| points.get(i).map(|q| [q.s - centre, q.z]);
            if k == 0 {
                s.side.extend((0..a).rev().filter(long).take(STRAY_CONTEXT_POINTS).filter_map(pick));
            } else {
                s.side.extend((b..n).filter(long).take(STRAY_CONTEXT_POINTS).filter_map(pick));
            }
            *slot = (s.side.len() >= STRAY_MIN_CONTEXT).then(|| fit_line(&s.side)).flatten().map(|l| l.intercept);
        }
        let stray = match refs {
            [Some(l), Some(r)] if (l - r).abs() <= STRAY_SIDES_MM => (level - 0.5 * (l + r)).abs() > STRAY_BRIDGE_MM,
            // At a step, a joint edge lies between the two plates' levels; a
            // run far outside both (a spatter streak beside the joint) is not one.
            [Some(l), Some(r)] => level < l.min(r) - STRAY_OFFSET_MM || level > l.max(r) + STRAY_OFFSET_MM,
            [Some(x), None] | [None, Some(x)] => (level - x).abs() > STRAY_OFFSET_MM,
            [None, None] => false,
        };
        if stray {
            s.keep.get_mut(a..b).into_iter().flatten().for_each(|k| *k = false);
        }
    }
    let before = points.len();
    let mut i = 0;
    points.retain(|_| {
        let keep = s.keep.get(i).copied().unwrap_or(true);
        i += 1;
        keep
    });
    before - points.len()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::Camera;

    #[test]
    fn stray_runs_leave_and_steps_stay() {
        let mk = |i: usize, z: f64| SectionPoint { u: i as f64, v: 0.0, p: Vec3::zeros(), s: i as f64 * 0.1, z };
        let wall = |i: usize| 70.0 + 0.01 * i as f64 + 0.0005 * ((i * 7919) % 13) as f64;
        let mut st = StrayScratch::default();
        // A glare cluster of 20 points 6 mm off in the middle of a plate, and
        // 8 border points 20 mm off at the start: both go, nothing else.
        let mut pts: Vec<SectionPoint> = (0..400)
            .map(|i| {
                let off = if (200..220).contains(&i) {
                    -6.0
                } else if i < 8 {
                    -20.0
                } else {
                    0.0
                };
                mk(i, wall(i) + off)
            })
            .collect();
        assert_eq!(drop_stray_runs(&mut pts, &mut st), 28);
        assert!(pts.iter().all(|q| (q.z - wall(q.u as usize)).abs() < 1e-12));
        // A 2.5 mm step with a short run between the plates (the joint's
        // edge) is kept; so is a clean section.
        // 400 points: the left plate, a short run `off` from it from `start`
        // to point 200, and the right plate `step` from it after.
        let stepped = |start: usize, off: f64, step: f64| -> Vec<SectionPoint> {
            (0..400)
                .map(|i| {
                    mk(
                        i,
                        wall(i)
                            + if i < start {
                                0.0
                            } else if i < 200 {
                                off
                            } else {
                                step
                            },
                    )
                })
                .collect()
        };
        let mut pts = stepped(190, -1.25, -2.5);
        assert_eq!(drop_stray_runs(&mut pts, &mut st), 0);
        assert_eq!(pts.len(), 400);
        // At a 1.6 mm step, a spatter streak of 22 points 15 mm off both
        // plates, right before the joint, is not the joint's edge: it goes.
        let mut pts = stepped(178, -15.0, -1.6);
        assert_eq!(drop_stray_runs(&mut pts, &mut st), 22);
        assert!(pts.iter().all(|q| (q.z - wall(q.u as usize)).abs() < 1e-12 || q.u >= 200.0));
        // A cluster 3 mm below the surface (farther from the camera) goes too.
        let mut pts: Vec<SectionPoint> =
            (0..300).map(|i| mk(i, wall(i) + if (100..110).contains(&i) { 3.0 } else { 0.0 })).collect();
        assert_eq!(drop_stray_runs(&mut pts, &mut st), 10);
        // A streak of 20 points 0.9 mm over a sloped surface (a reflection
        // over a bead's flank, whose crest it had become) goes; the slope,
        // and a smooth 1.5 mm bump 6 mm wide, stay.
        let bump = |i: usize| {
            let x = (i as f64 - 220.0) / 30.0;
            if x.abs() < 1.0 { -1.5 * (1.0 - x * x) } else { 0.0 }
        };
        let sloped = |i: usize| wall(i) - 0.03 * i as f64 + bump(i);
        let mut pts: Vec<SectionPoint> =
            (0..300).map(|i| mk(i, sloped(i) + if (100..120).contains(&i) { -0.9 } else { 0.0 })).collect();
        assert_eq!(drop_stray_runs(&mut pts, &mut st), 20);
        assert!(pts.iter().all(|q| (q.z - sloped(q.u as usize)).abs() < 1e-12));
        // The bump's flanks across dropouts of 4 columns are not cut off.
        let mut pts: Vec<SectionPoint> =
            (0..300).filter(|i| !(195..199).contains(i) && !(241..245).contains(i)).map(|i| mk(i, sloped(i))).collect();
        assert_eq!(drop_stray_runs(&mut pts, &mut st), 0);
    }

    #[test]
    fn despike_drops_spikes_and_runs_up_to_the_window_and_keeps_steps() {
        let mk = |i: usize, z: f64| SectionPoint { u: i as f64, v: 0.0, p: Vec3::zeros(), s: i as f64 * 0.1, z };
        // A step of 1 mm at 100, a single spike at 40, a run of 5 spikes at 150.
        let mut pts: Vec<SectionPoint> = (0..200)
            .map(|i| {
                let base = if i < 100 { 70.0 } else { 69.0 } + 0.001 * ((i * 7919) % 13) as f64;
                let spike = i == 40 || (150..155).contains(&i);
                mk(i, if spike { base - 2.0 } else { base })
            })
            .collect();
        despike(&mut pts, &mut Vec::new());
        let kept: Vec<usize> = pts.iter().map(|q| q.u as usize).collect();
        assert_eq!(pts.len(), 194, "{kept:?}");
        assert!(!kept.contains(&40) && !(150..155).any(|i| kept.contains(&i)));
        assert!(kept.contains(&99) && kept.contains(&100));
    }

    #[test]
    fn a_flat_wall_maps_to_a_straight_section_at_its_depth() -> Result<()> {
        let mut cal = Calibration {
            mm_per_px: None,
            camera: Camera { width: 64, height: 48, fx: 70.0, fy: 70.0, cx: 31.5, cy: 23.5, distortion: vec![-0.05] },
            laser_planes: vec![LaserPlane { name: "main".into(), normal: [0.0, -0.866_025_4, 0.5], d_mm: 36.0 }],
            tool_from_camera: None,
        };
        cal.validate()?;
        let geo = StripeGeometry::new(&cal)?;
        // The wall z = 72: the stripe is where the plane meets it, y = (0.5·72 − 36)/0.866 = 0.
        let centres: Vec<Option<f64>> = (0..64)
            .map(|u| {
                let x = (u as f64 - 31.5) / 70.0;
                // Undistorted (x, 0) distorts to (x·(1 + k1 x²), 0): the row is cy.
                let _ = x;
                Some(23.5)
            })
            .collect();
        let mut pts = Vec::new();
        triangulate(&centres, &geo, &mut pts);
        let dir = stripe_direction(&pts, &mut Vec::new()).ok_or_else(|| FeatureError::param("dir", "none"))?;
        let frame = SectionFrame::of_stripe(&dir);
        project_to_section(&mut pts, &frame);
        assert!((dir.x - 1.0).abs() < 1e-9);
        for q in &pts {
            assert!((q.z - 72.0).abs() < 1e-9, "{}", q.z);
        }
        let back = frame.to_camera(pts[10].s, pts[10].z, &geo.plane).ok_or_else(|| FeatureError::param("p", "none"))?;
        assert!((back - pts[10].p).norm() < 1e-9);
        Ok(())
    }
}
