//! Overlays: the capture in grey with what a pipeline detected drawn on it in
//! colour, one PNG per capture (or frame set), so that a user can see at a
//! glance whether the stripe, the toes, the groove or the ellipses were
//! found where they are (docs/overlays.md).
//!
//! The drawing functions are pure: an image and the detection geometry in
//! pixel coordinates in, an [`RgbImage`] out; [`write_overlay`] writes one
//! atomically (`DIR/<stem>.png`). Drawing uses imageproc's line, circle and
//! polygon primitives; every segment is clipped to the image first and every
//! non-finite coordinate is skipped, so no geometry can make a drawing loop
//! run long or panic. There is no text (imageproc needs a font file for
//! it); the colours say what is what:
//!
//! | pipeline | colour | what |
//! |---|---|---|
//! | bead | green [`STRIPE`] | the stripe centre line the method used |
//! | bead | blue [`BASE`] | each side's base metal: the straight image line through the stripe points the base fit spans, drawn on under the bead to the other toe |
//! | bead | red [`POINT`] | the toes (an X in a circle) |
//! | bead | yellow [`CENTRE`] | the crest (a circle) |
//! | butt joint | green [`STRIPE`] | the stripe |
//! | butt joint | blue [`BASE`] | each plate's line, drawn on across the joint to the other plate's edge (the step between them is the misalignment) |
//! | butt joint | red [`POINT`] | the plate edges, the ends of the step / gap (X) |
//! | butt joint | yellow [`CENTRE`] | the joint centre (a circle) |
//! | narrow butt, USLS frame | magenta [`EDGE`] | the groove's left and right edges, row by row |
//! | narrow butt, USLS frame | yellow [`CENTRE`] | the groove centre, row by row |
//! | narrow butt, laser frame | blue [`BASE`] | each cross-laser line (its Hough fit, across the image) |
//! | narrow butt, laser frame | green [`STRIPE`] | the sub-pixel stripe points of each line |
//! | multipass | magenta [`EDGE`] | each bead border: a vertical tick through its point |
//! | multipass | red [`POINT`] | each border point (a circle) |
//! | nugget | cyan [`OUTER`] | the outer ellipse (heat-affected zone) |
//! | nugget | red [`POINT`] | the inner ellipse (fusion zone) |
//! | nugget | yellow [`CENTRE`] | the fusion zone's edge points the inner ellipse was fitted to |
//!
//! A 16-bit capture is shown as its 8-bit value (`(p + 128) / 257`).

use std::path::{Path, PathBuf};

use features::fit::LineSums;
use features::fit::ellipse::Ellipse;
use features::image::GrayImage;
use features::narrow_butt::cross_laser::StripeLine;
use features::section::SectionPoint;
use image::{ImageFormat, Rgb, RgbImage};
use imageproc::drawing::{draw_hollow_circle_mut, draw_hollow_polygon_mut, draw_line_segment_mut};
use imageproc::point::Point;

use crate::{InferError, Result};

/// Stripe points and centre lines.
pub const STRIPE: Rgb<u8> = Rgb([0, 255, 0]);
/// Base metal, plate and cross-laser lines.
pub const BASE: Rgb<u8> = Rgb([0, 128, 255]);
/// Feature points: toes, plate edges, border points; the inner ellipse.
pub const POINT: Rgb<u8> = Rgb([255, 0, 0]);
/// Centres: the crest, the joint, the groove centre; the fusion zone's edge points.
pub const CENTRE: Rgb<u8> = Rgb([255, 255, 0]);
/// Edges: the groove's edges, multipass borders.
pub const EDGE: Rgb<u8> = Rgb([255, 0, 255]);
/// The outer ellipse of a nugget.
pub const OUTER: Rgb<u8> = Rgb([0, 255, 255]);

/// Half size (px) of the X that marks a toe or an edge.
pub const MARK_HALF_PX: f64 = 6.0;
/// Radius (px) of the circle around a feature point.
pub const MARK_RADIUS_PX: i32 = 5;
/// Half length (rows) of the tick through a multipass border.
pub const BORDER_TICK_PX: f64 = 20.0;
/// Neighbouring stripe points farther apart than this (columns or rows) are
/// not joined: the line breaks at a gap of the stripe.
pub const MAX_JOIN_PX: f64 = 2.5;
/// Points on a drawn ellipse.
const ELLIPSE_POINTS: usize = 180;

/// A grey capture as RGB (each channel the 8-bit value).
pub fn grey_rgb(img: &GrayImage) -> RgbImage {
    let (w, h) = (img.width() as u32, img.height() as u32);
    RgbImage::from_fn(w, h, |u, v| {
        let p = img.get(u as usize, v as usize).unwrap_or(0);
        let g = ((u32::from(p) + 128) / 257) as u8;
        Rgb([g, g, g])
    })
}

/// An 8-bit grey frame (`width × height`, row-major) as RGB; missing pixels are black.
pub fn grey_rgb_u8(width: usize, height: usize, data: &[u8]) -> RgbImage {
    RgbImage::from_fn(width as u32, height as u32, |u, v| {
        let g = data.get(v as usize * width + u as usize).copied().unwrap_or(0);
        Rgb([g, g, g])
    })
}

/// The part of segment `a`–`b` inside the box `[-1, w] × [-1, h]`
/// (Liang–Barsky), or `None` when it misses the box or is not finite.
pub fn clip_segment(a: [f64; 2], b: [f64; 2], w: u32, h: u32) -> Option<([f64; 2], [f64; 2])> {
    if !(a.iter().chain(&b).all(|x| x.is_finite())) {
        return None;
    }
    let (x0, y0, x1, y1) = (-1.0, -1.0, f64::from(w), f64::from(h));
    let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
    let (mut t0, mut t1) = (0.0f64, 1.0f64);
    for (p, q) in [(-dx, a[0] - x0), (dx, x1 - a[0]), (-dy, a[1] - y0), (dy, y1 - a[1])] {
        if p == 0.0 {
            if q < 0.0 {
                return None;
            }
        } else {
            let r = q / p;
            if p < 0.0 {
                t0 = t0.max(r);
            } else {
                t1 = t1.min(r);
            }
        }
    }
    (t0 <= t1).then(|| ([a[0] + t0 * dx, a[1] + t0 * dy], [a[0] + t1 * dx, a[1] + t1 * dy]))
}

/// Draws segment `a`–`b`, clipped to the image.
pub fn segment(img: &mut RgbImage, a: [f64; 2], b: [f64; 2], colour: Rgb<u8>) {
    if let Some((p, q)) = clip_segment(a, b, img.width(), img.height()) {
        // imageproc truncates; rounding puts each end on its nearest pixel.
        let r = |x: f64| x.round() as f32;
        draw_line_segment_mut(img, (r(p[0]), r(p[1])), (r(q[0]), r(q[1])), colour);
    }
}

/// Joins consecutive points (`None` breaks the line) closer than [`MAX_JOIN_PX`]
/// along both axes; a point with no joined neighbour is drawn as one pixel.
pub fn polyline(img: &mut RgbImage, points: impl IntoIterator<Item = Option<[f64; 2]>>, colour: Rgb<u8>) {
    let mut last: Option<[f64; 2]> = None;
    for p in points {
        match (last, p) {
            (Some(a), Some(b)) if (b[0] - a[0]).abs() <= MAX_JOIN_PX && (b[1] - a[1]).abs() <= MAX_JOIN_PX => {
                segment(img, a, b, colour);
            }
            (_, Some(b)) => dot(img, b, colour),
            _ => {}
        }
        last = p;
    }
}

/// Colours the pixel nearest `p`, when it is in the image.
pub fn dot(img: &mut RgbImage, p: [f64; 2], colour: Rgb<u8>) {
    let (u, v) = (p[0].round(), p[1].round());
    if u >= 0.0 && v >= 0.0 && u < f64::from(img.width()) && v < f64::from(img.height()) {
        img.put_pixel(u as u32, v as u32, colour);
    }
}

/// A circle of `radius` px around `c`, when `c` is finite and near the image.
pub fn circle(img: &mut RgbImage, c: [f64; 2], radius: i32, colour: Rgb<u8>) {
    let near = |x: f64, n: u32| x.is_finite() && x > -f64::from(radius) && x < f64::from(n) + f64::from(radius);
    if near(c[0], img.width()) && near(c[1], img.height()) {
        draw_hollow_circle_mut(img, (c[0].round() as i32, c[1].round() as i32), radius, colour);
    }
}

/// An X of half size [`MARK_HALF_PX`] through `c`, in a circle.
pub fn mark(img: &mut RgbImage, c: [f64; 2], colour: Rgb<u8>) {
    let h = MARK_HALF_PX;
    segment(img, [c[0] - h, c[1] - h], [c[0] + h, c[1] + h], colour);
    segment(img, [c[0] - h, c[1] + h], [c[0] + h, c[1] - h], colour);
    circle(img, c, MARK_RADIUS_PX, colour);
}

/// An ellipse as a closed polygon of [`ELLIPSE_POINTS`] points; an invalid
/// or non-finite ellipse draws nothing.
pub fn ellipse(img: &mut RgbImage, e: &Ellipse, colour: Rgb<u8>) {
    let limit = 4.0 * f64::from(img.width().max(img.height()));
    let ok = [e.cx, e.cy, e.a, e.b, e.angle_deg].iter().all(|x| x.is_finite())
        && e.a > 0.0
        && e.b > 0.0
        && e.a < limit
        && e.cx.abs() < limit
        && e.cy.abs() < limit;
    if !ok {
        return;
    }
    let poly: Vec<Point<f32>> = (0..ELLIPSE_POINTS)
        .map(|i| {
            let [u, v] = e.point(std::f64::consts::TAU * i as f64 / ELLIPSE_POINTS as f64);
            Point::new(u.round() as f32, v.round() as f32)
        })
        .collect();
    draw_hollow_polygon_mut(img, &poly, colour);
}

/// The straight line `v = a + b·u` through points, by least squares; `None`
/// for fewer than two distinct columns.
pub fn fit_row_line(points: impl IntoIterator<Item = [f64; 2]>) -> Option<(f64, f64)> {
    let mut sums = LineSums::default();
    for [u, v] in points {
        sums.add(u, v);
    }
    let n = sums.n;
    if n < 2.0 || !(sums.det().abs() > 1e-9 * n * n) {
        return None;
    }
    let (b, a) = sums.line();
    Some((a, b))
}

/// The image point at section position `s`: linear between the two
/// consecutive stripe points whose `s` bracket it, else the nearest point.
pub fn image_at_s(points: &[SectionPoint], s: f64) -> Option<[f64; 2]> {
    for w in points.windows(2) {
        let (a, b) = (&w[0], &w[1]);
        let (lo, hi) = (a.s.min(b.s), a.s.max(b.s));
        if (lo..=hi).contains(&s) {
            let t = if hi - lo > 1e-12 { (s - a.s) / (b.s - a.s) } else { 0.0 };
            return Some([a.u + t * (b.u - a.u), a.v + t * (b.v - a.v)]);
        }
    }
    points.iter().min_by(|a, b| (a.s - s).abs().total_cmp(&(b.s - s).abs())).map(|q| [q.u, q.v])
}

/// The image line through the stripe points whose `s` lies between `from`
/// and `to` (either order), drawn from the outermost of them (the one
/// farthest from `to`) to column `until`.
fn side_line(points: &[SectionPoint], from: f64, to: f64, until: f64) -> Option<[[f64; 2]; 2]> {
    let (lo, hi) = (from.min(to), from.max(to));
    let side = || points.iter().filter(move |q| (lo..=hi).contains(&q.s));
    let (a, b) = fit_row_line(side().map(|q| [q.u, q.v]))?;
    let outer = side().max_by(|p, q| (p.s - to).abs().total_cmp(&(q.s - to).abs()))?;
    Some([[outer.u, a + b * outer.u], [until, a + b * until]])
}

/// What a bead overlay shows, in image pixels.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct BeadOverlay {
    /// Stripe centre points, in stripe order.
    pub stripe: Vec<[f64; 2]>,
    /// Left and right base metal lines (start, end), where they could be fitted.
    pub base: [Option<[[f64; 2]; 2]>; 2],
    /// Left and right toe.
    pub toes: [[f64; 2]; 2],
    /// Crest.
    pub crest: [f64; 2],
}

impl BeadOverlay {
    /// From the section points the method used, the toes' section positions
    /// `toes_s` (mm), their image points, the crest's, and the span of base
    /// metal fitted beside each toe (mm).
    pub fn from_section(
        points: &[SectionPoint],
        toes_s: [f64; 2],
        toes_px: [[f64; 2]; 2],
        crest_px: [f64; 2],
        base_span_mm: f64,
    ) -> Self {
        let side = |i: usize| {
            let (t, other) = (toes_s[i], toes_s[1 - i]);
            let out = if t <= other { -1.0 } else { 1.0 };
            side_line(points, t + out * base_span_mm, t, toes_px[1 - i][0])
        };
        Self {
            stripe: points.iter().map(|q| [q.u, q.v]).collect(),
            base: [side(0), side(1)],
            toes: toes_px,
            crest: crest_px,
        }
    }
}

/// The bead overlay of a capture.
pub fn draw_bead(img: &GrayImage, o: &BeadOverlay) -> RgbImage {
    let mut out = grey_rgb(img);
    polyline(&mut out, o.stripe.iter().copied().map(Some), STRIPE);
    for [a, b] in o.base.iter().flatten() {
        segment(&mut out, *a, *b, BASE);
    }
    for t in o.toes {
        mark(&mut out, t, POINT);
    }
    circle(&mut out, o.crest, MARK_RADIUS_PX, CENTRE);
    dot(&mut out, o.crest, CENTRE);
    out
}

/// What a butt-joint overlay shows, in image pixels.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct JointOverlay {
    /// Stripe points, in stripe order.
    pub stripe: Vec<[f64; 2]>,
    /// Left and right plate lines (start, end), where they could be fitted.
    pub plates: [Option<[[f64; 2]; 2]>; 2],
    /// Left and right plate edge: the ends of the step and of the gap.
    pub edges: [[f64; 2]; 2],
    /// The joint centre.
    pub joint: [f64; 2],
}

impl JointOverlay {
    /// From the section points, the plate edges' section positions `edges_s`
    /// (mm), the joint's image point, and the plate fit's margin from the edge
    /// and span (mm). Edges that fall outside the stripe are placed at its
    /// nearest point.
    pub fn from_section(
        points: &[SectionPoint],
        edges_s: [f64; 2],
        joint_px: [f64; 2],
        margin_mm: f64,
        span_mm: f64,
    ) -> Self {
        let edges = [0, 1].map(|i| image_at_s(points, edges_s[i]).unwrap_or(joint_px));
        let plate = |i: usize| {
            let (e, other) = (edges_s[i], edges_s[1 - i]);
            let out = if e <= other { -1.0 } else { 1.0 };
            side_line(points, e + out * span_mm, e + out * margin_mm, edges[1 - i][0])
        };
        Self {
            stripe: points.iter().map(|q| [q.u, q.v]).collect(),
            plates: [plate(0), plate(1)],
            edges,
            joint: joint_px,
        }
    }
}

/// The butt-joint overlay of a capture.
pub fn draw_joint(img: &GrayImage, o: &JointOverlay) -> RgbImage {
    let mut out = grey_rgb(img);
    polyline(&mut out, o.stripe.iter().copied().map(Some), STRIPE);
    for [a, b] in o.plates.iter().flatten() {
        segment(&mut out, *a, *b, BASE);
    }
    for e in o.edges {
        mark(&mut out, e, POINT);
    }
    circle(&mut out, o.joint, MARK_RADIUS_PX, CENTRE);
    dot(&mut out, o.joint, CENTRE);
    out
}

/// The narrow-butt groove of a USLS frame: per image row its centre column
/// and width (px); the edges are the centre ± half the width.
pub fn draw_groove(img: &GrayImage, centres: &[Option<f64>], widths_px: &[Option<f64>]) -> RgbImage {
    let mut out = grey_rgb(img);
    let edge = |sign: f64| {
        centres.iter().zip(widths_px).enumerate().map(move |(v, (c, w))| match (c, w) {
            (Some(c), Some(w)) => Some([c + sign * w / 2.0, v as f64]),
            _ => None,
        })
    };
    polyline(&mut out, edge(-1.0), EDGE);
    polyline(&mut out, edge(1.0), EDGE);
    polyline(&mut out, centres.iter().enumerate().map(|(v, c)| c.map(|c| [c, v as f64])), CENTRE);
    out
}

/// The cross-laser lines of a laser frame: each line's Hough fit
/// (`ρ = u·cos θ + v·sin θ`) across the image, then its stripe points.
pub fn draw_cross_laser(img: &GrayImage, lines: &[StripeLine]) -> RgbImage {
    let mut out = grey_rgb(img);
    let reach = f64::from(out.width() + out.height());
    for l in lines {
        let (c, s) = (l.theta.cos(), l.theta.sin());
        let (p, d) = ([l.rho * c, l.rho * s], [-s, c]);
        segment(&mut out, [p[0] - reach * d[0], p[1] - reach * d[1]], [p[0] + reach * d[0], p[1] + reach * d[1]], BASE);
    }
    for l in lines {
        for p in &l.points {
            dot(&mut out, *p, STRIPE);
        }
    }
    out
}

/// The bead borders of a multipass frame set, drawn on its 8-bit L3 frame:
/// a vertical tick and a circle at each border point `[u, v]`.
pub fn draw_borders(width: usize, height: usize, frame: &[u8], borders: &[[f64; 2]]) -> RgbImage {
    let mut out = grey_rgb_u8(width, height, frame);
    for &[u, v] in borders {
        segment(&mut out, [u, v - BORDER_TICK_PX], [u, v + BORDER_TICK_PX], EDGE);
        circle(&mut out, [u, v], MARK_RADIUS_PX, POINT);
    }
    out
}

/// The nugget overlay: outer and inner ellipse and the fusion zone's edge points.
pub fn draw_nugget(img: &GrayImage, outer: &Ellipse, inner: &Ellipse, edge_points: &[[f64; 2]]) -> RgbImage {
    let mut out = grey_rgb(img);
    ellipse(&mut out, outer, OUTER);
    ellipse(&mut out, inner, POINT);
    for p in edge_points {
        dot(&mut out, *p, CENTRE);
    }
    out
}

/// Where the overlay of `capture` goes: `dir/<stem>.png`. Refused when the
/// capture has no file stem, or when that path is the capture itself (an
/// overlay never overwrites its input).
pub fn overlay_path(dir: &Path, capture: &Path) -> Result<PathBuf> {
    let refuse = |why: &str| {
        InferError::Data(data::DataError::Io {
            path: capture.to_path_buf(),
            source: std::io::Error::other(why.to_string()),
        })
    };
    let stem = capture.file_stem().ok_or_else(|| refuse("overlay: the capture's path names no file"))?;
    let mut name = stem.to_os_string();
    name.push(".png");
    let path = dir.join(name);
    let same = match (path.canonicalize(), capture.canonicalize()) {
        (Ok(a), Ok(b)) => a == b,
        _ => path == capture,
    };
    if same {
        return Err(refuse(&format!(
            "overlay: {} is the capture itself; give --overlay a directory other than the captures'",
            path.display()
        )));
    }
    Ok(path)
}

/// Writes `img` as `dir/<stem>.png`, atomically; returns the path.
pub fn write_overlay(dir: &Path, stem: &str, img: &RgbImage) -> Result<PathBuf> {
    let path = dir.join(format!("{stem}.png"));
    write_png(&path, img)?;
    Ok(path)
}

/// Writes the overlay of `capture` ([`overlay_path`]); returns the path.
pub fn write_overlay_for(dir: &Path, capture: &Path, img: &RgbImage) -> Result<PathBuf> {
    let path = overlay_path(dir, capture)?;
    write_png(&path, img)?;
    Ok(path)
}

fn write_png(path: &Path, img: &RgbImage) -> Result<()> {
    data::write_atomic_with(path, |f| img.write_to(f, ImageFormat::Png).map_err(std::io::Error::other))?;
    Ok(())
}

/// Where a station draws its overlays (a directory, or nowhere) and the
/// writes that failed: each station holds one, so the drawing is asked for,
/// written and its failures kept in one place.
#[derive(Debug, Clone, Default)]
pub struct OverlaySink {
    dir: Option<PathBuf>,
    errors: Vec<String>,
}

impl OverlaySink {
    /// Overlays into `dir`; `None` draws nothing and allocates nothing.
    pub fn new(dir: Option<&Path>) -> Self {
        Self { dir: dir.map(Path::to_path_buf), errors: Vec::new() }
    }

    /// Draws the overlay of `capture` with `render` (called only when there
    /// is a directory) and writes it ([`write_overlay_for`]); a failure is
    /// kept as a sentence ([`failure`]) for [`OverlaySink::take_errors`].
    pub fn draw(&mut self, capture: &Path, render: impl FnOnce() -> RgbImage) {
        if let Some(dir) = &self.dir
            && let Err(e) = write_overlay_for(dir, capture, &render())
        {
            self.errors.push(failure(capture, &e));
        }
    }

    /// The writes that failed since the last call, one sentence each (their
    /// measurements are in the records as usual).
    pub fn take_errors(&mut self) -> Vec<String> {
        std::mem::take(&mut self.errors)
    }
}

/// The sentence a failed overlay write is reported with (the measurement stands).
pub fn failure(capture: &Path, e: &InferError) -> String {
    format!("capture {}: overlay not written ({e}); the measurement stands", capture.display())
}

#[cfg(test)]
mod tests {
    use super::*;

    type TestResult = std::result::Result<(), Box<dyn std::error::Error>>;

    fn grey(w: usize, h: usize, level: u16) -> std::result::Result<GrayImage, features::FeatureError> {
        GrayImage::new(w, h, vec![level; w * h])
    }

    fn is_grey(p: &Rgb<u8>) -> bool {
        p.0[0] == p.0[1] && p.0[1] == p.0[2]
    }

    fn coloured(img: &RgbImage) -> Vec<(u32, u32, Rgb<u8>)> {
        img.enumerate_pixels().filter(|(_, _, p)| !is_grey(p)).map(|(u, v, p)| (u, v, *p)).collect()
    }

    fn sp(u: f64, v: f64, s: f64) -> SectionPoint {
        SectionPoint { u, v, p: features::camera::Vec3::new(0.0, 0.0, 0.0), s, z: 0.0 }
    }

    fn close(a: [[f64; 2]; 2], b: [[f64; 2]; 2]) -> bool {
        a.iter().flatten().zip(b.iter().flatten()).all(|(x, y)| (x - y).abs() < 1e-9)
    }

    #[test]
    fn grey_is_the_eight_bit_value() -> TestResult {
        let img = GrayImage::new(2, 1, vec![0, 257 * 200])?;
        let out = grey_rgb(&img);
        assert_eq!(out.get_pixel(0, 0), &Rgb([0, 0, 0]));
        assert_eq!(out.get_pixel(1, 0), &Rgb([200, 200, 200]));
        assert_eq!(grey_rgb_u8(2, 1, &[7]).get_pixel(1, 0), &Rgb([0, 0, 0]), "missing pixels are black");
        Ok(())
    }

    /// Hand-computed: a segment from (-10, 2) to (20, 2) in a 10×5 image is
    /// cut at u = -1 and u = 10; one that passes outside is dropped.
    #[test]
    fn segments_are_clipped_to_the_image() {
        let (a, b) = clip_segment([-10.0, 2.0], [20.0, 2.0], 10, 5).unwrap_or_default();
        assert!((a[0] + 1.0).abs() < 1e-12 && (b[0] - 10.0).abs() < 1e-12 && a[1] == 2.0 && b[1] == 2.0);
        assert_eq!(clip_segment([-10.0, -3.0], [20.0, -3.0], 10, 5), None);
        assert_eq!(clip_segment([f64::NAN, 0.0], [1.0, 1.0], 10, 5), None);
        let (a, b) = clip_segment([-1e12, -1e12], [1e12, 1e12], 10, 10).unwrap_or_default();
        assert!((a[0] + 1.0).abs() < 1e-3 && (b[0] - 10.0).abs() < 1e-3, "{a:?} {b:?}");
    }

    /// A horizontal segment colours exactly its row between its ends.
    #[test]
    fn a_segment_colours_its_pixels_only() -> TestResult {
        let mut out = grey_rgb(&grey(12, 6, 1000)?);
        segment(&mut out, [2.0, 3.0], [8.0, 3.0], BASE);
        let got: Vec<(u32, u32)> = coloured(&out).iter().map(|&(u, v, _)| (u, v)).collect();
        assert_eq!(got, (2..=8).map(|u| (u, 3)).collect::<Vec<_>>());
        Ok(())
    }

    /// The polyline breaks at a gap wider than MAX_JOIN_PX and at `None`.
    #[test]
    fn the_stripe_line_breaks_at_gaps() -> TestResult {
        let mut out = grey_rgb(&grey(20, 5, 0)?);
        let pts = [Some([1.0, 2.0]), Some([2.0, 2.0]), Some([9.0, 2.0]), None, Some([11.0, 2.0]), Some([12.0, 2.0])];
        polyline(&mut out, pts, STRIPE);
        let cols: Vec<u32> = coloured(&out).iter().map(|&(u, _, _)| u).collect();
        assert_eq!(cols, vec![1, 2, 9, 11, 12]);
        Ok(())
    }

    #[test]
    fn a_row_line_is_fitted_by_least_squares() {
        let (a, b) = fit_row_line([[0.0, 1.0], [1.0, 3.0], [2.0, 5.0]]).unwrap_or_default();
        assert!((a - 1.0).abs() < 1e-12 && (b - 2.0).abs() < 1e-12);
        assert_eq!(fit_row_line([[1.0, 1.0], [1.0, 3.0]]), None, "one column gives no line");
        assert_eq!(fit_row_line([]), None);
    }

    #[test]
    fn section_positions_map_to_the_image() {
        let pts = [sp(10.0, 5.0, 0.0), sp(11.0, 6.0, 0.5), sp(20.0, 6.0, 5.0)];
        assert_eq!(image_at_s(&pts, 0.25), Some([10.5, 5.5]));
        assert_eq!(image_at_s(&pts, 2.75), Some([15.5, 6.0]));
        assert_eq!(image_at_s(&pts, 9.0), Some([20.0, 6.0]), "beyond the stripe: its nearest point");
        assert_eq!(image_at_s(&[], 1.0), None);
    }

    /// A flat stripe at row 10 with a bump: the base lines lie on row 10 and
    /// reach under the bead to the other toe; toes and crest are marked at
    /// their pixels; a pixel far from all of it stays grey.
    #[test]
    fn the_bead_overlay_draws_each_part_where_it_is() -> TestResult {
        let img = grey(80, 30, 20_000)?;
        let pts: Vec<SectionPoint> = (0..80)
            .map(|u| {
                let bump = if (31..50).contains(&u) { 4.0 } else { 0.0 };
                sp(f64::from(u), 10.0 - bump, f64::from(u) / 10.0)
            })
            .collect();
        let o = BeadOverlay::from_section(&pts, [3.0, 5.0], [[30.0, 10.0], [50.0, 10.0]], [40.0, 6.0], 2.0);
        let [Some(l), Some(r)] = o.base else { return Err("no base lines".into()) };
        // Left base: s in [1, 3] = columns 10..=30; the toe at 30 is on it too.
        assert!(close(l, [[10.0, 10.0], [50.0, 10.0]]), "{l:?}");
        assert!(close(r, [[70.0, 10.0], [30.0, 10.0]]), "{r:?}");
        let out = draw_bead(&img, &o);
        assert_eq!(out.get_pixel(40, 6), &CENTRE, "crest");
        assert_eq!(out.get_pixel(30, 10), &POINT, "left toe");
        assert_eq!(out.get_pixel(50, 10), &POINT, "right toe");
        assert_eq!(out.get_pixel(40, 10), &BASE, "the base under the bead");
        assert_eq!(out.get_pixel(5, 10), &STRIPE, "the stripe beyond the base span");
        assert!(is_grey(out.get_pixel(5, 25)), "far from everything");
        Ok(())
    }

    /// Plates at rows 10 and 14, split at s = 4 (column 40): each plate line
    /// runs across the joint to the other edge, the step shows between them.
    #[test]
    fn the_joint_overlay_draws_both_plates_across_the_joint() -> TestResult {
        let img = grey(80, 30, 0)?;
        let pts: Vec<SectionPoint> = (0..80)
            .filter(|u| !(38..42).contains(u))
            .map(|u| sp(f64::from(u), if u < 40 { 10.0 } else { 14.0 }, f64::from(u) / 10.0))
            .collect();
        // Edges at s = 3.75 (a tenth of the way from column 37 to 42 across
        // the gap) and 4.2 (column 42); plates 0.23 to 2.03 mm from them.
        let o = JointOverlay::from_section(&pts, [3.75, 4.2], [40.0, 12.0], 0.23, 2.03);
        assert!(close(o.edges, [[37.5, 10.4], [42.0, 14.0]]), "{:?}", o.edges);
        let [Some(l), Some(r)] = o.plates else { return Err("no plates".into()) };
        assert!(close(l, [[18.0, 10.0], [42.0, 10.0]]), "{l:?}");
        assert!(close(r, [[62.0, 14.0], [37.5, 14.0]]), "{r:?}");
        let out = draw_joint(&img, &o);
        assert_eq!(out.get_pixel(40, 12), &CENTRE);
        assert_eq!(out.get_pixel(42, 14), &POINT);
        assert_eq!(out.get_pixel(41, 10), &BASE, "the left plate carried across the joint");
        assert!(is_grey(out.get_pixel(70, 25)));
        Ok(())
    }

    #[test]
    fn the_groove_is_drawn_row_by_row() -> TestResult {
        let img = grey(40, 10, 0)?;
        let centres: Vec<Option<f64>> = (0..10).map(|v| (v != 5).then_some(20.0)).collect();
        let widths = vec![Some(8.0); 10];
        let out = draw_groove(&img, &centres, &widths);
        for v in [0, 4, 6, 9] {
            assert_eq!(out.get_pixel(16, v), &EDGE);
            assert_eq!(out.get_pixel(24, v), &EDGE);
            assert_eq!(out.get_pixel(20, v), &CENTRE);
        }
        assert!(is_grey(out.get_pixel(20, 5)), "no centre at row 5");
        assert!(is_grey(out.get_pixel(30, 5)));
        Ok(())
    }

    /// θ = 0, ρ = 7: the vertical line u = 7 over the whole image.
    #[test]
    fn a_cross_laser_line_spans_the_image() -> TestResult {
        let img = grey(20, 15, 0)?;
        let line = StripeLine { theta: 0.0, rho: 7.0, votes: 1, plane: 0, points: vec![[3.0, 4.0]] };
        let out = draw_cross_laser(&img, &[line]);
        assert!((0..15).all(|v| out.get_pixel(7, v) == &BASE));
        assert_eq!(out.get_pixel(3, 4), &STRIPE);
        assert!(is_grey(out.get_pixel(12, 4)));
        Ok(())
    }

    #[test]
    fn borders_get_a_tick_and_a_circle() {
        let out = draw_borders(60, 60, &[50; 3600], &[[30.0, 30.0]]);
        assert_eq!(out.get_pixel(30, 12), &EDGE);
        assert_eq!(out.get_pixel(30, 48), &EDGE);
        assert_eq!(out.get_pixel(35, 30), &POINT, "circle of radius 5");
        assert_eq!(out.get_pixel(10, 10), &Rgb([50, 50, 50]));
    }

    /// An axis-aligned ellipse (a = 20, b = 10) at (50, 40): its vertices are
    /// coloured, its centre is not.
    #[test]
    fn ellipses_pass_through_their_vertices() -> TestResult {
        let img = grey(100, 80, 0)?;
        let outer = Ellipse { cx: 50.0, cy: 40.0, a: 20.0, b: 10.0, angle_deg: 0.0 };
        let inner = Ellipse { cx: 50.0, cy: 40.0, a: 8.0, b: 6.0, angle_deg: 90.0 };
        let out = draw_nugget(&img, &outer, &inner, &[[50.0, 40.0]]);
        assert_eq!(out.get_pixel(70, 40), &OUTER);
        assert_eq!(out.get_pixel(30, 40), &OUTER);
        assert_eq!(out.get_pixel(50, 30), &OUTER);
        assert_eq!(out.get_pixel(50, 32), &POINT, "inner major axis vertical");
        assert_eq!(out.get_pixel(44, 40), &POINT);
        assert_eq!(out.get_pixel(50, 40), &CENTRE, "edge point");
        assert!(is_grey(out.get_pixel(5, 5)));
        let bad = Ellipse { cx: f64::NAN, ..outer };
        assert!(coloured(&draw_nugget(&img, &bad, &bad, &[])).is_empty());
        Ok(())
    }

    #[test]
    fn an_overlay_never_overwrites_its_capture() -> TestResult {
        let dir = std::env::temp_dir().join(format!("weldsight-overlay-unit-{}", std::process::id()));
        std::fs::create_dir_all(&dir)?;
        let capture = dir.join("frame_0001.png");
        std::fs::write(&capture, b"not really a png")?;
        assert!(overlay_path(&dir, &capture).is_err());
        let other = dir.join("out");
        assert_eq!(overlay_path(&other, &capture)?, other.join("frame_0001.png"));
        let img = grey_rgb(&grey(4, 3, 0)?);
        let written = write_overlay_for(&other, &capture, &img)?;
        let back = image::open(&written)?.to_rgb8();
        assert_eq!(back.dimensions(), (4, 3));
        std::fs::remove_dir_all(&dir)?;
        Ok(())
    }
}
