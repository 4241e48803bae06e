//! The calibration reports (`calibrate camera --report FILE.html`,
//! `calibrate laser --report FILE.html`): one self-contained HTML page
//! (inline SVG, no scripts, no external files) each, because a person
//! checks a calibration by looking: whether the corners cover the image
//! (a calibration is only trusted where it saw corners), whether the
//! residuals are small and without pattern (a pattern is a model error, a
//! few long arrows are outliers), whether one frame is worse than the rest,
//! and where in the image the expected error from the corner noise grows
//! (mrcal's uncertainty map). For the laser: the stripe points on their
//! plane in in-plane coordinates (placements should spread over the working
//! area) and the histogram of their distances to the plane.
//!
//! Image-space plots keep the image's orientation (v downwards) and its
//! whole rectangle as the plot's extent.

use std::fmt::Write as _;
use std::path::Path;

use plotters::prelude::*;

use crate::Result;
use crate::calibrate::CameraReport;
use crate::calibrate_hand_eye::HandEyeReport;
use crate::calibrate_laser::{LaserReport, PlaneResult};
use crate::report::esc;
use crate::report::plot::{self, Axis, COLOURS, FONT, GREY, Legend, Mark, SIZE, Series, Ticks, fail, svg};

/// Section titles of the camera page, in order.
pub const CAMERA_SECTIONS: [&str; 5] =
    ["Summary", "Corner coverage", "Residual vectors", "Per-frame RMS", "Expected error across the image"];
/// Section titles of the laser page, in order.
pub const LASER_SECTIONS: [&str; 4] = ["Summary", "Per-placement RMS", "Points on the plane", "Residuals"];
/// Section titles of the hand-eye report, in page order.
pub const HAND_EYE_SECTIONS: [&str; 3] = ["Summary", "Per-pose RMS", "Poses"];
/// Width of an image-space plot (px); its height follows the image's aspect.
const IMAGE_PLOT_WIDTH: u32 = 720;
/// Residual arrows are scaled so that the 95th-percentile residual is about this long (image px).
const ARROW_TARGET_PX: f64 = 12.0;
/// Bins of the laser residual histogram: √n within these bounds.
const BINS: (usize, usize) = (8, 40);
/// A chart over an image's pixel coordinates.
type ImageChart<'a, 'b> = plot::Chart<'a, 'b>;

/// Size of an image-space plot of a `w`×`h` image: [`IMAGE_PLOT_WIDTH`]
/// wide, the plotting area with the image's aspect.
fn image_plot_size(w: u32, h: u32) -> (u32, u32) {
    let inner_w = f64::from(IMAGE_PLOT_WIDTH - 90);
    let inner_h = inner_w * f64::from(h.max(1)) / f64::from(w.max(1));
    (IMAGE_PLOT_WIDTH, (inner_h + 90.0).round() as u32)
}

/// The image rectangle `[0, w−1] × [0, h−1]` as a chart, v downwards, with
/// `draw` adding its content in pixel coordinates.
fn image_chart(
    title: &str,
    (w, h): (u32, u32),
    draw: impl FnOnce(&mut ImageChart<'_, '_>) -> std::result::Result<(), String>,
) -> String {
    let (wf, hf) = (f64::from(w) - 1.0, f64::from(h) - 1.0);
    svg(title, image_plot_size(w, h), |root| {
        let mut chart = ChartBuilder::on(root)
            .caption(title, (FONT, 17))
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(50)
            .build_cartesian_2d(0.0..wf, hf..0.0)
            .map_err(fail)?;
        chart
            .configure_mesh()
            .x_desc("u (px)")
            .y_desc("v (px)")
            .axis_desc_style((FONT, 14))
            .label_style((FONT, 12))
            .light_line_style(RGBColor(238, 238, 238))
            .x_label_formatter(&|v: &f64| format!("{v:.0}"))
            .y_label_formatter(&|v: &f64| format!("{v:.0}"))
            .draw()
            .map_err(fail)?;
        chart
            .draw_series(std::iter::once(PathElement::new(
                vec![(0.0, 0.0), (wf, 0.0), (wf, hf), (0.0, hf), (0.0, 0.0)],
                ShapeStyle::from(&GREY).stroke_width(1),
            )))
            .map_err(fail)?;
        draw(&mut chart)
    })
}

/// A colour for `t` in [0, 1] on a viridis-like ramp (dark blue, teal,
/// green, yellow): perceptually ordered, readable in grey.
pub fn ramp(t: f64) -> RGBColor {
    const STOPS: [(f64, f64, f64); 5] =
        [(68.0, 1.0, 84.0), (59.0, 82.0, 139.0), (33.0, 145.0, 140.0), (94.0, 201.0, 98.0), (253.0, 231.0, 37.0)];
    let t = if t.is_finite() { t.clamp(0.0, 1.0) } else { 0.0 };
    let x = t * (STOPS.len() - 1) as f64;
    let i = (x.floor() as usize).min(STOPS.len() - 2);
    let f = x - i as f64;
    let (a, b) = (STOPS[i], STOPS[i + 1]);
    let mix = |p: f64, q: f64| (p + f * (q - p)).round().clamp(0.0, 255.0) as u8;
    RGBColor(mix(a.0, b.0), mix(a.1, b.1), mix(a.2, b.2))
}

/// The 95th percentile of `values` (0 without values).
fn p95(values: &[f64]) -> f64 {
    let mut v: Vec<f64> = values.iter().copied().filter(|x| x.is_finite()).collect();
    v.sort_by(f64::total_cmp);
    match v.len() {
        0 => 0.0,
        n => v.get(((n - 1) as f64 * 0.95).round() as usize).copied().unwrap_or(0.0),
    }
}

/// A round arrow scale (1, 2 or 5 × 10ᵏ) that draws a residual of `typical`
/// px about [`ARROW_TARGET_PX`] long.
pub fn arrow_scale(typical: f64) -> f64 {
    if !(typical > 0.0 && typical.is_finite()) {
        return 1.0;
    }
    let raw = ARROW_TARGET_PX / typical;
    let k = raw.log10().floor();
    let base = 10f64.powf(k);
    let m = raw / base;
    let nice = if m < 2.0 {
        1.0
    } else if m < 5.0 {
        2.0
    } else {
        5.0
    };
    nice * base
}

fn row(t: &mut String, name: &str, value: String) {
    let _ = write!(t, "<tr><th>{}</th><td>{}</td></tr>", esc(name), esc(&value));
}

fn page_head(title: &str) -> String {
    format!(
        "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><title>{}</title>\
         <style>body{{font-family:sans-serif;max-width:1320px;margin:2em auto;color:#222}}table{{border-collapse:collapse}}\
         td,th{{border:1px solid #bbb;padding:3px 8px;text-align:right}}th{{background:#eee;text-align:left}}\
         .pair svg{{display:inline-block;vertical-align:top;margin:4px}}.key span{{display:inline-block;width:14px;height:12px}}</style>\
         </head><body>\n<h1>{}</h1>",
        esc(title),
        esc(title)
    )
}

/// The camera page's summary table.
fn camera_summary(r: &CameraReport) -> String {
    let c = &r.camera;
    let mut t = String::from("<table>");
    row(&mut t, "calibration written", r.out.display().to_string());
    row(&mut t, "image", format!("{} × {} px", c.width, c.height));
    row(&mut t, "frames used / skipped", format!("{} / {}", r.frames.len(), r.skipped.len()));
    let corners: usize = r.frames.iter().map(|f| f.corners).sum();
    row(&mut t, "corners kept / rejected as outliers", format!("{corners} / {}", r.outliers));
    row(&mut t, "RMS reprojection error", format!("{:.4} px", r.rms_px));
    row(&mut t, "corner noise σ", format!("{:.4} px", r.sigma_px));
    row(&mut t, "fx, fy", format!("{:.3}, {:.3} px", c.fx, c.fy));
    row(&mut t, "cx, cy", format!("{:.3}, {:.3} px", c.cx, c.cy));
    let k: Vec<String> = c.coefficients().iter().map(|k| format!("{k:.6}")).collect();
    row(&mut t, "k1 k2 p1 p2 k3", k.join(" "));
    row(
        &mut t,
        "expected error from the corner noise",
        format!("mean {:.4} px, max {:.4} px", r.expected.mean, r.expected.max),
    );
    if let Some(j) = &r.judged {
        row(&mut t, "error field against the truth", format!("mean {:.4} px, max {:.4} px", j.mean, j.max));
    }
    row(&mut t, "time", format!("{:.2} s ({:.2} s corner detection)", r.total_s, r.detect_s));
    t.push_str("</table>");
    skipped_list(&mut t, &r.skipped);
    t
}

/// Every detected corner of every frame on the image rectangle.
fn coverage_plot(r: &CameraReport) -> String {
    let (mut kept, mut out) = (Vec::new(), Vec::new());
    for (frame, keep) in r.corners.iter().zip(&r.inliers) {
        for (p, k) in frame.iter().zip(keep) {
            if *k { kept.push(*p) } else { out.push(*p) }
        }
    }
    let title = format!("Corners of all {} frames ({} kept, {} outliers)", r.corners.len(), kept.len(), out.len());
    image_chart(&title, (r.camera.width, r.camera.height), |chart| {
        chart
            .draw_series(kept.iter().map(|p| Circle::new((p[0], p[1]), 2, COLOURS[0].mix(0.6).filled())))
            .map_err(fail)?;
        chart
            .draw_series(out.iter().map(|p| Cross::new((p[0], p[1]), 4, ShapeStyle::from(&COLOURS[5]).stroke_width(2))))
            .map_err(fail)?;
        Ok(())
    })
}

/// The residual of each corner as an arrow from the corner, scaled by
/// `scale`; outliers in another colour.
fn residual_plot(r: &CameraReport, scale: f64) -> String {
    let title = format!("Residuals observed − projected, drawn ×{scale} (outliers in orange)");
    image_chart(&title, (r.camera.width, r.camera.height), |chart| {
        for ((frame, res), keep) in r.corners.iter().zip(&r.residuals).zip(&r.inliers) {
            let arrows = frame
                .iter()
                .zip(res)
                .zip(keep)
                .filter(|((p, e), _)| p[0].is_finite() && p[1].is_finite() && e[0].is_finite() && e[1].is_finite());
            chart
                .draw_series(arrows.map(|((p, e), k)| {
                    let colour = if *k { COLOURS[0] } else { COLOURS[5] };
                    PathElement::new(
                        vec![(p[0], p[1]), (p[0] + scale * e[0], p[1] + scale * e[1])],
                        ShapeStyle::from(&colour).stroke_width(1),
                    )
                }))
                .map_err(fail)?;
        }
        Ok(())
    })
}

/// The residuals as a scatter of (du, dv), kept and outliers.
fn residual_scatter(r: &CameraReport) -> String {
    let (mut kept, mut out) = (Vec::new(), Vec::new());
    for (res, keep) in r.residuals.iter().zip(&r.inliers) {
        for (e, k) in res.iter().zip(keep) {
            if *k { kept.push((e[0], e[1])) } else { out.push((e[0], e[1])) }
        }
    }
    let all = || kept.iter().chain(&out);
    let x = Axis::spanning("residual u (px)", all().map(|p| p.0), Ticks::Number);
    let y = Axis::spanning("residual v (px)", all().map(|p| p.1), Ticks::Number);
    plot::xy_chart(
        "Residuals, observed − projected",
        (480, 420),
        (&x, &y),
        &[Series::new("kept", COLOURS[0], kept, Mark::Points), Series::new("outliers", COLOURS[5], out, Mark::Points)],
        &[],
        Legend::UpperRight,
    )
}

/// Per-frame RMS bars (`frames` names, `values`), with the unit in `unit`.
fn rms_bars(title: &str, x_label: &str, names: &[String], values: Vec<Option<f64>>, unit: &str) -> String {
    let y = Axis::spanning(format!("RMS ({unit})"), values.iter().flatten().copied(), Ticks::Number);
    let width = (80 + 28 * names.len() as u32).clamp(SIZE.0, 1300);
    plot::bar_chart(title, (width, SIZE.1), x_label, names, &y, &[("RMS".into(), COLOURS[0], values)])
}

/// An error field as a grid heat map over the image, with its colour key.
fn field_map(title: &str, field: &features::calib::ErrorField, (w, h): (u32, u32)) -> String {
    let hi = field.values.iter().copied().filter(|v| v.is_finite()).fold(0.0f64, f64::max);
    let top = if hi > 0.0 { hi } else { 1.0 };
    let step = field.step as f64;
    let svg = image_chart(title, (w, h), |chart| {
        let cells = field.values.iter().enumerate().map(|(k, v)| {
            let (i, j) = ((k % field.cols.max(1)) as f64, (k / field.cols.max(1)) as f64);
            let (u0, v0) = ((i * step - 0.5 * step).max(0.0), (j * step - 0.5 * step).max(0.0));
            let (u1, v1) =
                ((i * step + 0.5 * step).min(f64::from(w) - 1.0), (j * step + 0.5 * step).min(f64::from(h) - 1.0));
            let colour = if v.is_finite() { ramp(v / top) } else { RGBColor(200, 200, 200) };
            Rectangle::new([(u0, v0), (u1, v1)], colour.filled())
        });
        chart.draw_series(cells).map_err(fail)?;
        Ok(())
    });
    let mut key = String::from("<p class=\"key\">Colour key (px): ");
    for k in 0..=5 {
        let v = top * f64::from(k) / 5.0;
        let RGBColor(r, g, b) = ramp(v / top);
        let _ = write!(key, "<span style=\"background:rgb({r},{g},{b})\"></span> {v:.4} &nbsp;");
    }
    key.push_str("(grey: not computable)</p>");
    format!("{svg}{key}")
}

/// The HTML page of a camera calibration.
pub fn render_camera(r: &CameraReport) -> String {
    let mut h = page_head("weldsight: camera calibration");
    let [summary, coverage, residuals, rms, expected] = CAMERA_SECTIONS;
    let _ = write!(h, "<h2>{summary}</h2>{}", camera_summary(r));
    let _ = write!(
        h,
        "<h2>{coverage}</h2><p>Every detected corner of every frame on the image rectangle; the calibration is \
         trusted where corners were seen, extrapolated elsewhere.</p>{}",
        coverage_plot(r)
    );
    let mags: Vec<f64> = r
        .residuals
        .iter()
        .zip(&r.inliers)
        .flat_map(|(res, keep)| res.iter().zip(keep).filter(|(_, k)| **k).map(|(e, _)| e[0].hypot(e[1])))
        .collect();
    let scale = arrow_scale(p95(&mags));
    let _ = write!(
        h,
        "<h2>{residuals}</h2><p>Each corner's residual (observed − projected) as an arrow from the corner, drawn \
         {scale}× longer than it is (95 % of the kept residuals are under {:.4} px). Arrows should point every which \
         way; a swirl or a radial pattern is a lens-model error.</p><div class=\"pair\">{}{}</div>",
        p95(&mags),
        residual_plot(r, scale),
        residual_scatter(r)
    );
    let names: Vec<String> = (0..r.frames.len()).map(|i| i.to_string()).collect();
    let values = r.frames.iter().map(|f| Some(f.rms_px)).collect();
    let mut list =
        String::from("<table><tr><th>#</th><th>frame</th><th>corners</th><th>outliers</th><th>RMS (px)</th></tr>");
    for (i, f) in r.frames.iter().enumerate() {
        let _ = write!(
            list,
            "<tr><td>{i}</td><td>{}</td><td>{}</td><td>{}</td><td>{:.4}</td></tr>",
            esc(&f.frame),
            f.corners,
            f.outliers,
            f.rms_px
        );
    }
    list.push_str("</table>");
    let _ = write!(
        h,
        "<h2>{rms}</h2>{}{list}",
        rms_bars("RMS reprojection error of each frame's kept corners", "frame", &names, values, "px")
    );
    let size = (r.camera.width, r.camera.height);
    let _ = write!(
        h,
        "<h2>{expected}</h2><p>The projection error expected from the corner noise (first order, from the \
         covariance of the intrinsics and distortion, after the best aligning rotation), on a {} px grid: mean {:.4} \
         px, max {:.4} px. It grows where no corners were seen.</p>{}",
        r.expected.step,
        r.expected.mean,
        r.expected.max,
        field_map("Expected projection error (px, 1 σ)", &r.expected, size)
    );
    if let Some(j) = &r.judged {
        let _ = write!(
            h,
            "<p>Against the true calibration (the error field of FORMATS.md §5): mean {:.4} px, max {:.4} px.</p>{}",
            j.mean,
            j.max,
            field_map("Error field against the truth (px)", j, size)
        );
    }
    h.push_str("</body></html>\n");
    h
}

/// The kept points in the plane's coordinates (mm from their centroid along
/// the fit's two in-plane axes), then the outliers, and the kept points'
/// signed distances to the plane (mm).
#[allow(clippy::type_complexity)]
pub fn in_plane(r: &PlaneResult) -> (Vec<(f64, f64)>, Vec<(f64, f64)>, Vec<f64>) {
    let fit = &r.fit;
    let n = features::camera::Vec3::from(fit.plane.normal);
    let [a, b] = fit.axes.map(features::camera::Vec3::from);
    let kept = |i: usize| fit.kept.get(i).copied().unwrap_or(false);
    let count = r.points.iter().enumerate().filter(|(i, _)| kept(*i)).count().max(1) as f64;
    let centroid =
        r.points.iter().enumerate().filter(|(i, _)| kept(*i)).fold(features::camera::Vec3::zeros(), |s, (_, p)| s + p)
            / count;
    let (mut inl, mut out, mut dist) = (Vec::new(), Vec::new(), Vec::new());
    for (i, p) in r.points.iter().enumerate() {
        let q = p - centroid;
        let xy = (q.dot(&a), q.dot(&b));
        if kept(i) {
            inl.push(xy);
            dist.push(p.dot(&n) - fit.plane.d_mm);
        } else {
            out.push(xy);
        }
    }
    (inl, out, dist)
}

/// A histogram of the residuals `values` (mm), counts of points.
fn residual_histogram(title: &str, values: &[f64]) -> String {
    let n = ((values.len() as f64).sqrt().ceil() as usize).clamp(BINS.0, BINS.1);
    let b = plot::bins(values, n);
    let (lo, hi) = (b.first().map_or(-1.0, |f| f.0), b.last().map_or(1.0, |l| l.1));
    let top = b.iter().map(|x| x.2).max().unwrap_or(0).max(1) as f64 * 1.08;
    let decimals = plot::decimals((hi - lo) / 10.0);
    svg(title, SIZE, |root| {
        let mut chart = ChartBuilder::on(root)
            .caption(title, (FONT, 17))
            .margin(12)
            .x_label_area_size(46)
            .y_label_area_size(64)
            .build_cartesian_2d(lo..hi, 0.0..top)
            .map_err(fail)?;
        chart
            .configure_mesh()
            .disable_x_mesh()
            .x_desc("distance to the plane (mm)")
            .y_desc("points")
            .axis_desc_style((FONT, 14))
            .label_style((FONT, 12))
            .light_line_style(RGBColor(238, 238, 238))
            .x_label_formatter(&|v: &f64| format!("{:.*}", decimals, v))
            .y_label_formatter(&|v: &f64| if (v - v.round()).abs() < 1e-9 { format!("{v:.0}") } else { String::new() })
            .draw()
            .map_err(fail)?;
        plot::draw_bars(&mut chart, &b, ShapeStyle::from(&COLOURS[0]).filled())
    })
}

/// The HTML page of a laser-plane calibration: the summary, then each
/// plane's sections (a cross laser's two, their headings naming the plane).
pub fn render_laser(r: &LaserReport) -> String {
    let mut h = page_head("weldsight: laser plane calibration");
    let [summary, rms, on_plane, residuals] = LASER_SECTIONS;
    let mut t = String::from("<table>");
    row(&mut t, "calibration written", r.out.display().to_string());
    for pr in &r.planes {
        let f = &pr.fit;
        let p = &f.plane;
        let name = |what: &str| if r.planes.len() > 1 { format!("{what} ({})", p.name) } else { what.to_string() };
        row(
            &mut t,
            &name("plane"),
            format!("normal [{:.6}, {:.6}, {:.6}], d {:.4} mm", p.normal[0], p.normal[1], p.normal[2], p.d_mm),
        );
        row(&mut t, &name("placements used"), pr.placements.len().to_string());
        row(&mut t, &name("points kept / rejected as outliers"), format!("{} / {}", f.inliers, f.outliers));
        row(&mut t, &name("RMS distance to the plane"), format!("{:.4} mm", f.rms_mm));
        row(&mut t, &name("uncertainty (1 σ)"), format!("normal {:.4}°, d {:.4} mm", f.normal_std_deg, f.d_std_mm));
        if let Some([mean, max]) = pr.predicted_mm {
            row(&mut t, &name("expected triangulation error"), format!("mean {mean:.4} mm, max {max:.4} mm (1 σ)"));
        }
        if let Some(j) = &pr.judged {
            row(
                &mut t,
                &name("triangulation error against the truth"),
                format!("mean {:.4} mm, max {:.4} mm", j.mean_mm, j.max_mm),
            );
        }
    }
    row(&mut t, "frames skipped", r.skipped.len().to_string());
    row(&mut t, "working range (depth)", format!("{:.1}–{:.1} mm", r.z_range_mm[0], r.z_range_mm[1]));
    row(&mut t, "time", format!("{:.2} s", r.total_s));
    for w in &r.warnings {
        row(&mut t, "warning", w.clone());
    }
    t.push_str("</table>");
    skipped_list(&mut t, &r.skipped);
    let _ = write!(h, "<h2>{summary}</h2>{t}");
    for pr in &r.planes {
        let heading =
            |what: &str| if r.planes.len() > 1 { format!("{what}: {}", pr.fit.plane.name) } else { what.to_string() };
        let names: Vec<String> = pr.placements.iter().map(|p| p.pose.to_string()).collect();
        let values = pr.placements.iter().map(|p| Some(p.rms_mm)).collect();
        let _ = write!(
            h,
            "<h2>{}</h2>{}",
            heading(rms),
            rms_bars("RMS distance of each placement's kept points to the plane", "pose", &names, values, "mm")
        );
        let (inl, out, dist) = in_plane(pr);
        let all = || inl.iter().chain(&out);
        let x = Axis::spanning("along the first in-plane axis (mm)", all().map(|p| p.0), Ticks::Number);
        let y = Axis::spanning("along the second in-plane axis (mm)", all().map(|p| p.1), Ticks::Number);
        let scatter = plot::xy_chart(
            "Stripe points on the fitted plane",
            (720, 460),
            (&x, &y),
            &[
                Series::new("kept", COLOURS[0], inl, Mark::Points),
                Series::new("outliers", COLOURS[5], out, Mark::Points),
            ],
            &[],
            Legend::UpperRight,
        );
        let _ = write!(
            h,
            "<h2>{}</h2><p>Each placement's stripe is one line of points; the lines should spread over the \
             area the sensor measures in (mm from the kept points' centroid).</p>{scatter}",
            heading(on_plane)
        );
        let _ = write!(
            h,
            "<h2>{}</h2><p>Signed distance of each kept point to the plane (mm), {} points.</p>{}",
            heading(residuals),
            dist.len(),
            residual_histogram("Distances of the kept stripe points to the plane", &dist)
        );
    }
    h.push_str("</body></html>\n");
    h
}

/// A pose as `R` (its rotation vector, degrees) and `t` (mm).
fn pose_text(p: &features::calib::Pose) -> String {
    let w = p.rotation.scaled_axis() * (180.0 / std::f64::consts::PI);
    let t = p.translation;
    format!(
        "rotation vector [{:.4}, {:.4}, {:.4}]°, translation [{:.3}, {:.3}, {:.3}] mm",
        w.x, w.y, w.z, t.x, t.y, t.z
    )
}

/// The HTML page of a hand-eye calibration: the transform, its spread and
/// (with a truth) its error; each pose's RMS residual; the poses used.
pub fn render_hand_eye(r: &HandEyeReport) -> String {
    let mut h = page_head("weldsight: hand-eye calibration");
    let [summary, rms, poses] = HAND_EYE_SECTIONS;
    let e = &r.result;
    let mut t = String::from("<table>");
    row(&mut t, "calibration written", r.out.display().to_string());
    row(&mut t, "method", r.method.to_string());
    row(&mut t, "tool_from_camera", pose_text(&e.tool_from_camera));
    row(&mut t, "closed form", pose_text(&e.closed_form));
    row(&mut t, "poses used / skipped", format!("{} / {}", e.poses, r.skipped.len()));
    row(&mut t, "RMS residual", format!("{:.4} mm ({} iterations)", e.rms_mm, e.iterations));
    if let (Some(rot), Some(tr)) = (e.rotation_std_deg, e.translation_std_mm) {
        row(&mut t, "jackknife spread (1 σ)", format!("rotation {rot:.4}°, translation {tr:.4} mm"));
    }
    if let Some((d, c)) = r.sphere {
        row(
            &mut t,
            "sphere",
            format!("diameter {d:.3} mm, centre in the base [{:.3}, {:.3}, {:.3}] mm", c.x, c.y, c.z),
        );
    }
    if let Some(j) = &r.judged {
        row(
            &mut t,
            "error against the truth",
            format!(
                "rotation {:.4}°, translation {:.4} mm (closed form: {:.4}°, {:.4} mm)",
                j.rotation_deg, j.translation_mm, j.closed_form_rotation_deg, j.closed_form_translation_mm
            ),
        );
    }
    row(&mut t, "time", format!("{:.2} s", r.total_s));
    t.push_str("</table>");
    skipped_list(&mut t, &r.skipped);
    let _ = write!(h, "<h2>{summary}</h2>{t}");
    // The bars are labelled by the pose's number (`sphere_007.csv` → `007`); the table names the files.
    let names: Vec<String> = r
        .poses
        .iter()
        .map(|p| {
            let stem = p.name.rsplit_once('.').map_or(p.name.as_str(), |(s, _)| s);
            stem.rsplit_once('_').map_or(stem, |(_, n)| n).to_string()
        })
        .collect();
    let values = r.poses.iter().map(|p| Some(p.rms_mm)).collect();
    let _ = write!(
        h,
        "<h2>{rms}</h2>{}",
        rms_bars("RMS residual of each pose after the refinement", "pose (number)", &names, values, "mm")
    );
    let mut list = String::from("<table><tr><th>pose</th><th>RMS (mm)</th>");
    let profiles = r.poses.iter().any(|p| p.profile.is_some());
    if profiles {
        list.push_str("<th>points</th><th>circle radius (mm)</th><th>centre offset (mm)</th><th>translation only</th>");
    }
    list.push_str("</tr>");
    for p in &r.poses {
        let _ = write!(list, "<tr><td>{}</td><td>{:.4}</td>", esc(&p.name), p.rms_mm);
        if let Some(q) = &p.profile {
            let _ = write!(
                list,
                "<td>{}</td><td>{:.3}</td><td>{:.3}</td><td>{}</td>",
                q.points,
                q.circle_radius_mm,
                q.offset_mm,
                if q.translation_only { "yes" } else { "no" }
            );
        } else if profiles {
            list.push_str("<td></td><td></td><td></td><td></td>");
        }
        list.push_str("</tr>");
    }
    list.push_str("</table>");
    let _ = write!(h, "<h2>{poses}</h2>{list}");
    h.push_str("</body></html>\n");
    h
}

/// The frames a calibration skipped and why, as a list (nothing when none were).
fn skipped_list(t: &mut String, skipped: &[data::target::Skipped]) {
    if skipped.is_empty() {
        return;
    }
    t.push_str("<p>Frames skipped:</p><ul>");
    for s in skipped {
        let _ = write!(t, "<li><code>{}</code>: {}</li>", esc(&s.frame), esc(&s.why));
    }
    t.push_str("</ul>");
}

/// Writes [`render_camera`]'s page to `path` atomically.
pub fn write_camera(r: &CameraReport, path: &Path) -> Result<()> {
    data::write_atomic(path, render_camera(r).as_bytes())?;
    Ok(())
}

/// Writes [`render_hand_eye`]'s page to `path` atomically.
pub fn write_hand_eye(r: &HandEyeReport, path: &Path) -> Result<()> {
    data::write_atomic(path, render_hand_eye(r).as_bytes())?;
    Ok(())
}

/// Writes [`render_laser`]'s page to `path` atomically.
pub fn write_laser(r: &LaserReport, path: &Path) -> Result<()> {
    data::write_atomic(path, render_laser(r).as_bytes())?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn arrow_scales_are_round_and_ramp_is_ordered() {
        assert_eq!(arrow_scale(0.012), 1000.0);
        assert_eq!(arrow_scale(0.05), 200.0);
        assert_eq!(arrow_scale(0.3), 20.0);
        assert_eq!(arrow_scale(0.0), 1.0);
        assert_eq!(ramp(0.0), RGBColor(68, 1, 84));
        assert_eq!(ramp(1.0), RGBColor(253, 231, 37));
        assert_eq!(ramp(f64::NAN), ramp(0.0));
        // Brightness rises along the ramp.
        let lum = |c: RGBColor| 0.3 * f64::from(c.0) + 0.59 * f64::from(c.1) + 0.11 * f64::from(c.2);
        assert!((0..10).all(|k| lum(ramp(f64::from(k) / 10.0)) < lum(ramp(f64::from(k + 1) / 10.0))));
        assert!((p95(&[1.0, 2.0, 3.0, 4.0, 100.0]) - 100.0).abs() < 1e-12);
        assert_eq!(p95(&[]), 0.0);
    }
}
