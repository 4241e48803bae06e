//! The paper's method, faithful ([`super::BeadMethod::Derivative`]): the
//! one-pixel stripe (Bradley–Roth, largest object), its second difference
//! with step `h` (Eq. 3); the minimum is the bead centre, the maxima on
//! either side the edges; the three feature points are triangulated.

use super::{BeadMeasurement, BeadParams, BeadScratch, MIN_STRIPE_POINTS, finish};
use crate::image::GrayImage;
use crate::section::{StripeGeometry, section_axis, triangulate};
use crate::signal::second_difference;
use crate::stripe::one_pixel::paper_stripe;
use crate::{FeatureError, Result};

pub(super) fn derivative(
    img: &GrayImage,
    geo: &StripeGeometry,
    p: &BeadParams,
    s: &mut BeadScratch,
) -> Result<BeadMeasurement> {
    paper_stripe(img, &p.bradley_roth, &mut s.one_pixel, &mut s.rows)?;
    // Height-like profile in pixels: up is positive.
    s.centres.clear();
    s.centres.extend(s.rows.iter().map(|r| r.map(|v| -(v as f64))));
    let h = p.derivative_step_px;
    second_difference(&s.centres, h, &mut s.d2);
    let (ic, _) =
        s.d2.iter().enumerate().filter_map(|(i, d)| d.map(|d| (i, d))).min_by(|a, b| a.1.total_cmp(&b.1)).ok_or_else(
            || FeatureError::not_found("weld bead", "the one-pixel stripe is shorter than the derivative stencil"),
        )?;
    let argmax = |range: std::ops::Range<usize>| {
        s.d2.get(range.clone())
            .unwrap_or(&[])
            .iter()
            .enumerate()
            .filter_map(|(i, d)| d.map(|d| (i + range.start, d)))
            .max_by(|a, b| a.1.total_cmp(&b.1))
            .map(|(i, _)| i)
    };
    let il = argmax(0..ic).ok_or_else(|| FeatureError::not_found("weld bead edge", "no left edge"))?;
    let ir = argmax(ic + 1..s.d2.len()).ok_or_else(|| FeatureError::not_found("weld bead edge", "no right edge"))?;
    s.centres.clear();
    s.centres.extend(s.rows.iter().map(|r| r.map(|v| v as f64)));
    triangulate(&s.centres, geo, &mut s.points);
    let frame = section_axis(&mut s.points, MIN_STRIPE_POINTS, geo.weld_axis.as_ref(), &mut s.xy)?;
    let at = |u: usize| -> Result<[f64; 2]> {
        let v = s
            .rows
            .get(u)
            .copied()
            .flatten()
            .ok_or_else(|| FeatureError::not_found("weld bead", "feature column has no stripe"))?;
        let pnt = geo
            .table
            .triangulate(&geo.plane, u as f64, v as f64)
            .ok_or_else(|| FeatureError::not_found("weld bead", "feature point does not triangulate"))?;
        let [sv, z] = frame.coords(&pnt);
        Ok([sv, -z])
    };
    let (tl, c, tr) = (at(il)?, at(ic)?, at(ir)?);
    let (dx, dy) = (tr[0] - tl[0], tr[1] - tl[1]);
    let width = (dx * dx + dy * dy).sqrt();
    let height = if width > 0.0 { (dx * (c[1] - tl[1]) - dy * (c[0] - tl[0])) / width } else { 0.0 };
    let mut m = finish(s, &frame, &geo.plane, [tl, tr], c, width, height, Vec::new())?;
    let row = |u: usize| s.rows.get(u).copied().flatten().map_or(0.0, |v| v as f64);
    m.toes_px = [[il as f64, row(il)], [ir as f64, row(ir)]];
    m.crest_px = [ic as f64, row(ic)];
    Ok(m)
}
