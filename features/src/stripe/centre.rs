//! weldsight's default stripe extractor: a symmetric ridge detector, two
//! candidates per column, a Viterbi path across columns, and a grey-centroid
//! sub-pixel centre.
//!
//! Why not the paper's chain (Bradley–Roth, largest object, one pixel per
//! column): speckle splits the binary stripe, an open joint splits it in two
//! (so "largest object" drops a plate), glare and spatter win the threshold,
//! and one integer row per column cannot resolve a 0.1 mm step. Here:
//!
//! 1. per pixel, the ridge response `r = min(c − 4·I(v−k), c − 4·I(v+k))`
//!    with `c = I(v−1) + 2·I(v) + I(v+1)`: high only where the pixel is
//!    brighter than *both* neighbours `k` rows away, so glare edges and broad
//!    highlights score low;
//! 2. per column, the two strongest responses at least `2k` rows apart;
//! 3. a Viterbi path over columns choosing one candidate each, rewarding the
//!    response (capped at the typical stripe response, so a brighter spatter
//!    streak is no better than the stripe) and penalising jumps;
//! 4. columns on the path whose response is below the threshold are gaps,
//!    reported as such, never filled;
//! 5. the sub-pixel centre is the grey centroid above a linear background in
//!    a window of ±3 σ of the stripe around the chosen row, re-centred once.
//!
//! Contract: `centres[u]` is the stripe's row at column `u` in pixels (origin
//! at the centre of the top-left pixel), `None` where the column has no
//! stripe. All buffers are reused across frames.

use crate::image::GrayImage;
use crate::{FeatureError, Result};

/// Default ridge half-span `k` (rows): wider than the stripe's half-width.
pub const DEFAULT_HALF_SPAN: usize = 6;
/// Default minimum ridge response, as a fraction of full scale (≈ 8 DN of 255).
pub const DEFAULT_MIN_RESPONSE: f64 = 0.03;
/// Default fraction of the typical stripe response below which a column is a gap.
pub const DEFAULT_RELATIVE_THRESHOLD: f64 = 0.25;
/// Default jump (rows) between adjacent columns that costs nothing.
pub const DEFAULT_JUMP_SLACK_PX: f64 = 2.0;
/// Default penalty per row of jump beyond the slack, in units of the typical
/// response: a jump of a few rows costs a column's worth, a jump to a spatter
/// streak far away costs more than the streak can ever earn.
pub const DEFAULT_JUMP_PENALTY: f64 = 0.4;
/// Across a gap, the stripe may move this many rows per missing column.
const MAX_SLOPE_PX_PER_COLUMN: f32 = 1.5;
/// Default smallest centroid half-window (rows); wider stripes get a wider one.
pub const DEFAULT_CENTROID_HALF_WINDOW: usize = 4;

/// Parameters of [`extract_stripe`].
#[derive(Debug, Clone, PartialEq)]
pub struct RidgeParams {
    /// Ridge half-span `k` in rows.
    pub half_span: usize,
    /// Minimum ridge response (fraction of full scale).
    pub min_response: f64,
    /// Gap threshold relative to the typical (median) stripe response.
    pub relative_threshold: f64,
    /// Jump between adjacent columns that costs nothing (rows).
    pub jump_slack_px: f64,
    /// Cost per row of jump beyond the slack, relative to the typical response.
    pub jump_penalty: f64,
    /// Half-window of the grey centroid (rows).
    pub centroid_half_window: usize,
}

impl Default for RidgeParams {
    fn default() -> Self {
        Self {
            half_span: DEFAULT_HALF_SPAN,
            min_response: DEFAULT_MIN_RESPONSE,
            relative_threshold: DEFAULT_RELATIVE_THRESHOLD,
            jump_slack_px: DEFAULT_JUMP_SLACK_PX,
            jump_penalty: DEFAULT_JUMP_PENALTY,
            centroid_half_window: DEFAULT_CENTROID_HALF_WINDOW,
        }
    }
}

impl RidgeParams {
    /// Checks the ranges.
    pub fn validate(&self) -> Result<()> {
        if !(2..=64).contains(&self.half_span) {
            return Err(FeatureError::param("half_span", format!("expected 2..=64 rows, got {}", self.half_span)));
        }
        if !(self.min_response > 0.0 && self.min_response < 1.0) {
            return Err(FeatureError::param("min_response", format!("expected (0, 1), got {}", self.min_response)));
        }
        if !(self.relative_threshold >= 0.0 && self.relative_threshold < 1.0) {
            return Err(FeatureError::param(
                "relative_threshold",
                format!("expected [0, 1), got {}", self.relative_threshold),
            ));
        }
        if !(self.jump_slack_px >= 0.0 && self.jump_penalty >= 0.0) {
            return Err(FeatureError::param("jump_penalty", "expected non-negative jump slack and penalty"));
        }
        if !(1..=32).contains(&self.centroid_half_window) {
            return Err(FeatureError::param(
                "centroid_half_window",
                format!("expected 1..=32 rows, got {}", self.centroid_half_window),
            ));
        }
        Ok(())
    }
}

/// The extracted stripe.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Stripe {
    /// Sub-pixel row of the stripe per column; `None` where there is none.
    pub centres: Vec<Option<f64>>,
    /// Ridge response per column (12-bit pixel units ×4), 0 in gaps.
    pub response: Vec<f32>,
    /// Typical (median) response of the stripe's columns.
    pub typical_response: f32,
    /// Half-window of the centroid actually used (rows), from the stripe's width.
    pub centroid_half_window: usize,
    /// Runs of columns without stripe between the first and last stripe column, `[first, last]`.
    pub gaps: Vec<[usize; 2]>,
}

impl Stripe {
    /// Number of columns with a stripe centre.
    pub fn len(&self) -> usize {
        self.centres.iter().filter(|c| c.is_some()).count()
    }

    /// True when no column has a stripe.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// Rows of the ridge response per band (12 image rows); each band keeps its
/// column maxima, so two ridges 12 or more rows apart, a spatter streak
/// beside the stripe, can both be candidates (18-row bands held one).
const BAND_ROWS: usize = 4;
/// The ridge response is evaluated on every `ROW_STEP`-th row (the centroid
/// then works at full resolution): the stripe is at least ~3 px wide.
const ROW_STEP: usize = 3;
/// Pixels are reduced to 12 bits so the response fits `i16` lanes.
const PIXEL_SHIFT: u32 = 4;

/// Scratch buffers of [`extract_stripe`], reused across frames.
#[derive(Debug, Clone, Default)]
pub struct StripeScratch {
    best: [Vec<i32>; 2],
    arg: [Vec<u32>; 2],
    resp: Vec<i16>,
    band_max: Vec<i16>,
    band_arg: Vec<i16>,
    /// Bands with a response at or above the minimum in some column.
    band_live: Vec<bool>,
    cand: Vec<i16>,
    score: [Vec<f32>; STATES],
    back: [Vec<u8>; STATES],
    sorted: Vec<i32>,
    choice: Vec<u8>,
    widths: Vec<f32>,
}

impl StripeScratch {
    /// Empty scratch.
    pub fn new() -> Self {
        Self::default()
    }
}

/// Ridge responses of one row into `resp` (12-bit pixels, `i16` lanes).
fn ridge_row(up: &[u16], r0: &[u16], r1: &[u16], r2: &[u16], dn: &[u16], resp: &mut [i16]) {
    let n = resp.len().min(up.len()).min(r0.len()).min(r1.len()).min(r2.len()).min(dn.len());
    let (up, r0, r1, r2, dn, resp) = (&up[..n], &r0[..n], &r1[..n], &r2[..n], &dn[..n], &mut resp[..n]);
    for i in 0..n {
        let centre = (r0[i] >> PIXEL_SHIFT) as i16 + 2 * (r1[i] >> PIXEL_SHIFT) as i16 + (r2[i] >> PIXEL_SHIFT) as i16;
        let a = centre - 4 * (up[i] >> PIXEL_SHIFT) as i16;
        let b = centre - 4 * (dn[i] >> PIXEL_SHIFT) as i16;
        resp[i] = a.min(b);
    }
}

/// Keeps the per-column maximum of a band and its row (one `i16` mask
/// selects both, so it vectorises).
fn band_update(resp: &[i16], v: i16, max: &mut [i16], arg: &mut [i16]) {
    let n = resp.len().min(max.len()).min(arg.len());
    let (resp, max, arg) = (&resp[..n], &mut max[..n], &mut arg[..n]);
    for i in 0..n {
        let mask = -i16::from(resp[i] > max[i]);
        max[i] = (resp[i] & mask) | (max[i] & !mask);
        arg[i] = (v & mask) | (arg[i] & !mask);
    }
}

/// Keeps, per column, the strongest band so far: its response, index and
/// row (`top`, `band`, `row`), with `i16` masks so that it vectorises.
fn top_update(max: &[i16], arg: &[i16], bi: i16, [top, band, row]: [&mut [i16]; 3]) {
    let n = max.len().min(arg.len()).min(top.len()).min(band.len()).min(row.len());
    let (max, arg, top, band, row) = (&max[..n], &arg[..n], &mut top[..n], &mut band[..n], &mut row[..n]);
    for i in 0..n {
        let mask = -i16::from(max[i] > top[i]);
        top[i] = (max[i] & mask) | (top[i] & !mask);
        band[i] = (bi & mask) | (band[i] & !mask);
        row[i] = (arg[i] & mask) | (row[i] & !mask);
    }
}

/// Keeps, per column, the strongest band so far that is far enough from the
/// top band (`top_band`, `top_row`): two or more bands away, or the next
/// band with its row at least `apart` rows from the top's; masks as in
/// [`top_update`].
fn second_update(
    max: &[i16],
    arg: &[i16],
    bi: i16,
    apart: i16,
    [top_band, top_row]: [&[i16]; 2],
    [second, band]: [&mut [i16]; 2],
) {
    let n = max.len().min(arg.len()).min(top_band.len()).min(top_row.len()).min(second.len()).min(band.len());
    let (max, arg, top_band, top_row, second, band) =
        (&max[..n], &arg[..n], &top_band[..n], &top_row[..n], &mut second[..n], &mut band[..n]);
    for i in 0..n {
        let db = (bi - top_band[i]).abs();
        let far = (db >= 2) | ((db == 1) & ((arg[i] - top_row[i]).abs() >= apart));
        let mask = -i16::from((max[i] > second[i]) & far);
        second[i] = (max[i] & mask) | (second[i] & !mask);
        band[i] = (bi & mask) | (band[i] & !mask);
    }
}

/// Extracts the stripe of a roughly horizontal laser line (one crossing per column).
pub fn extract_stripe(img: &GrayImage, p: &RidgeParams, s: &mut StripeScratch, out: &mut Stripe) -> Result<()> {
    p.validate()?;
    let (w, h) = (img.width(), img.height());
    let k = p.half_span;
    if h < 2 * k + 3 || h > i16::MAX as usize {
        return Err(FeatureError::Image {
            width: w,
            height: h,
            problem: format!("expected {} to {} rows", 2 * k + 3, i16::MAX),
        });
    }
    let n_rows = (h - 2 * k).div_ceil(ROW_STEP);
    let bands = n_rows.div_ceil(BAND_ROWS);
    s.band_max.clear();
    s.band_max.resize(bands * w, 0);
    s.band_arg.clear();
    s.band_arg.resize(bands * w, 0);
    s.resp.clear();
    s.resp.resize(w, 0);
    for (i, v) in (k..h - k).step_by(ROW_STEP).enumerate() {
        let (Some(up), Some(r0), Some(r1), Some(r2), Some(dn)) =
            (img.row(v - k), img.row(v - 1), img.row(v), img.row(v + 1), img.row(v + k))
        else {
            continue;
        };
        ridge_row(up, r0, r1, r2, dn, &mut s.resp);
        let b = i / BAND_ROWS;
        if let (Some(max), Some(arg)) = (s.band_max.get_mut(b * w..(b + 1) * w), s.band_arg.get_mut(b * w..(b + 1) * w))
        {
            band_update(&s.resp, v as i16, max, arg);
        }
    }
    // Bands below the minimum response in every column cannot give a
    // candidate that counts (the path does not emit there): skipped.
    let min_resp = (p.min_response * 4.0 * f64::from(u16::MAX >> PIXEL_SHIFT)) as i32;
    let floor = i16::try_from(min_resp).unwrap_or(i16::MAX);
    s.band_live.clear();
    s.band_live.extend(s.band_max.chunks(w.max(1)).map(|row| row.iter().fold(i16::MIN, |a, &x| a.max(x)) >= floor));
    // Two candidates per column: the strongest band, and the strongest band
    // not next to it, or next to it with its strongest row at least 2k rows
    // from the first (a spatter streak or a reflection just beside the
    // stripe must not hide it); then the strongest row inside each.
    for i in 0..2 {
        s.best[i].clear();
        s.best[i].resize(w, 0);
        s.arg[i].clear();
        s.arg[i].resize(w, 0);
    }
    // Band index and value of the two candidates, column by column (i16 lanes).
    s.cand.clear();
    s.cand.resize(5 * w, 0);
    let (top, rest) = s.cand.split_at_mut(w);
    let (top_band, rest) = rest.split_at_mut(w);
    let (top_row, rest) = rest.split_at_mut(w);
    let (second, second_band) = rest.split_at_mut(w);
    top_band.iter_mut().for_each(|b| *b = -1);
    second_band.iter_mut().for_each(|b| *b = -1);
    for b in 0..bands {
        let (Some(max), Some(arg)) = (s.band_max.get(b * w..(b + 1) * w), s.band_arg.get(b * w..(b + 1) * w)) else {
            continue;
        };
        if !s.band_live.get(b).copied().unwrap_or(false) {
            continue;
        }
        top_update(max, arg, b as i16, [&mut *top, &mut *top_band, &mut *top_row]);
    }
    let apart = i16::try_from(2 * k).unwrap_or(i16::MAX);
    for b in 0..bands {
        let (Some(max), Some(arg)) = (s.band_max.get(b * w..(b + 1) * w), s.band_arg.get(b * w..(b + 1) * w)) else {
            continue;
        };
        if !s.band_live.get(b).copied().unwrap_or(false) {
            continue;
        }
        second_update(max, arg, b as i16, apart, [&*top_band, &*top_row], [&mut *second, &mut *second_band]);
    }
    let data = img.data();
    for u in 0..w {
        let (tb, sb) = (top_band.get(u).copied().unwrap_or(-1), second_band.get(u).copied().unwrap_or(-1));
        if tb < 0 {
            continue;
        }
        let at = |b: i16| {
            let i = b as usize * w + u;
            (s.band_max.get(i).copied().map_or(0, i32::from), s.band_arg.get(i).copied().map_or(0, |a| a.max(0) as u32))
        };
        let (best0, arg0) = at(tb);
        s.best[0][u] = best0.max(0);
        s.arg[0][u] = arg0;
        if sb < 0 {
            s.arg[1][u] = arg0;
        } else {
            let (best1, arg1) = at(sb);
            s.best[1][u] = best1.max(0);
            s.arg[1][u] = arg1;
        }
    }
    // Typical response: median of the columns' best responses above the floor.
    s.sorted.clear();
    s.sorted.extend(s.best[0].iter().copied().filter(|&r| r >= min_resp));
    out.centres.clear();
    out.centres.resize(w, None);
    out.response.clear();
    out.response.resize(w, 0.0);
    out.gaps.clear();
    out.typical_response = 0.0;
    if s.sorted.is_empty() {
        return Err(FeatureError::not_found("laser stripe", "no column has a ridge above the minimum response"));
    }
    let mid = s.sorted.len() / 2;
    s.sorted.select_nth_unstable(mid);
    let typical = s.sorted.get(mid).copied().unwrap_or(min_resp).max(min_resp) as f32;
    let threshold = (typical * p.relative_threshold as f32).max(min_resp as f32);
    viterbi(s, w, typical, threshold, p);
    let half_window = centroid_window(data, w, h, s, threshold, p);
    out.centroid_half_window = half_window;
    // Centroids along the chosen path.
    for u in 0..w {
        let (Some(&choice), Some(resp)) = (s.choice.get(u), out.response.get_mut(u)) else { continue };
        if choice == NONE {
            continue;
        }
        let c = usize::from(choice).min(1);
        let (r, row) = (s.best[c][u], s.arg[c][u] as usize);
        if (r as f32) < threshold {
            continue;
        }
        *resp = r as f32;
        if let Some(centre) = centroid(data, w, h, u, row, half_window)
            && let Some(slot) = out.centres.get_mut(u)
        {
            *slot = Some(centre);
        }
    }
    out.typical_response = typical;
    // Gaps between the first and last stripe column.
    let first = out.centres.iter().position(Option::is_some);
    let last = out.centres.iter().rposition(Option::is_some);
    if let (Some(first), Some(last)) = (first, last) {
        let mut start = None;
        for u in first..=last {
            match (out.centres.get(u).copied().flatten(), start) {
                (None, None) => start = Some(u),
                (Some(_), Some(s0)) => {
                    out.gaps.push([s0, u - 1]);
                    start = None;
                }
                _ => {}
            }
        }
    }
    if out.is_empty() {
        return Err(FeatureError::not_found("laser stripe", "no column passed the centroid"));
    }
    Ok(())
}

/// Viterbi states: candidate 0, candidate 1, no stripe.
const STATES: usize = 3;
/// The "no stripe" state.
const NONE: u8 = 2;

/// Columns sampled to estimate the stripe's width.
const WIDTH_SAMPLE_STEP: usize = 8;
/// The centroid spans ± this many σ of the stripe's cross-section.
const CENTROID_SIGMAS: f32 = 3.0;
/// Largest centroid half-window (rows).
const MAX_CENTROID_HALF_WINDOW: usize = 20;

/// The centroid half-window for this frame: ± 3 σ of the stripe's median
/// cross-section (σ from the full width at half maximum), at least the
/// parameter's value, so a wide, dim stripe is not truncated.
fn centroid_window(data: &[u16], w: usize, h: usize, s: &mut StripeScratch, threshold: f32, p: &RidgeParams) -> usize {
    s.widths.clear();
    let at = |u: usize, v: usize| data.get(v * w + u).map_or(0.0, |&x| f32::from(x));
    let reach = 3 * p.half_span;
    for u in (0..w).step_by(WIDTH_SAMPLE_STEP) {
        let Some(&choice) = s.choice.get(u) else { continue };
        if choice == NONE {
            continue;
        }
        let c = usize::from(choice);
        let (Some(&r), Some(&row)) = (s.best[c].get(u), s.arg[c].get(u)) else { continue };
        if (r as f32) < threshold {
            continue;
        }
        let row = row as usize;
        let peak_row = (row.saturating_sub(1)..=(row + 1).min(h - 1))
            .max_by(|&a, &b| at(u, a).total_cmp(&at(u, b)))
            .unwrap_or(row);
        let peak = at(u, peak_row);
        let bg = at(u, peak_row.saturating_sub(reach)).min(at(u, (peak_row + reach).min(h - 1)));
        let half = bg + 0.5 * (peak - bg);
        let up = (1..=reach).find(|&d| peak_row < d || at(u, peak_row - d) < half).unwrap_or(reach);
        let down = (1..=reach).find(|&d| peak_row + d >= h || at(u, peak_row + d) < half).unwrap_or(reach);
        s.widths.push((up + down - 1) as f32);
    }
    if s.widths.is_empty() {
        return p.centroid_half_window;
    }
    let mid = s.widths.len() / 2;
    s.widths.select_nth_unstable_by(mid, f32::total_cmp);
    let fwhm = s.widths.get(mid).copied().unwrap_or(0.0);
    let sigma = fwhm / 2.355;
    ((CENTROID_SIGMAS * sigma).ceil() as usize).clamp(p.centroid_half_window, MAX_CENTROID_HALF_WINDOW)
}

/// Chooses one of the two candidates per column, or none (state 2), by
/// dynamic programming; the choice ends in `s.choice`.
fn viterbi(s: &mut StripeScratch, w: usize, typical: f32, threshold: f32, p: &RidgeParams) {
    for i in 0..STATES {
        s.score[i].clear();
        s.score[i].resize(w, 0.0);
        s.back[i].clear();
        s.back[i].resize(w, 0);
    }
    let emit = |r: i32| -> f32 {
        let r = r as f32;
        if r < threshold { 0.0 } else { r.min(typical) }
    };
    let penalty = p.jump_penalty as f32 * typical;
    let slack = p.jump_slack_px as f32;
    // Last stripe row and column on each path, to price jumps across gaps:
    // across `g` empty columns the stripe may move `slack + g · slope` rows.
    let mut last = [(f32::NAN, 0usize); STATES];
    for u in 0..w {
        let rows = [s.arg[0][u] as f32, s.arg[1][u] as f32, f32::NAN];
        let em = [emit(s.best[0][u]), emit(s.best[1][u]), 0.0];
        if u == 0 {
            for c in 0..STATES {
                s.score[c][0] = em[c];
                last[c] = if em[c] > 0.0 { (rows[c], 0) } else { (f32::NAN, 0) };
            }
            continue;
        }
        let mut next = [(f32::NAN, 0usize); STATES];
        for c in 0..STATES {
            let mut best = (f32::NEG_INFINITY, 0u8);
            for prev in 0..STATES {
                let (lr, lu) = last[prev];
                let allowed = slack + MAX_SLOPE_PX_PER_COLUMN * (u - lu).saturating_sub(1) as f32;
                let jump = if em[c] > 0.0 && lr.is_finite() { ((rows[c] - lr).abs() - allowed).max(0.0) } else { 0.0 };
                let sc = s.score[prev][u - 1] - penalty * jump;
                if sc > best.0 {
                    best = (sc, prev as u8);
                }
            }
            s.score[c][u] = best.0 + em[c];
            s.back[c][u] = best.1;
            next[c] = if em[c] > 0.0 { (rows[c], u) } else { last[usize::from(best.1)] };
        }
        last = next;
    }
    let mut c = (0..STATES)
        .max_by(|&a, &b| {
            let sa = s.score[a].last().copied().unwrap_or(0.0);
            let sb = s.score[b].last().copied().unwrap_or(0.0);
            sa.total_cmp(&sb)
        })
        .unwrap_or(0) as u8;
    s.choice.clear();
    s.choice.resize(w, NONE);
    for u in (0..w).rev() {
        if let Some(slot) = s.choice.get_mut(u) {
            *slot = c;
        }
        c = s.back[usize::from(c)].get(u).copied().unwrap_or(NONE);
    }
}

/// Background-subtracted grey centroid of column `u` around `row`, re-centred once.
fn centroid(data: &[u16], w: usize, h: usize, u: usize, row: usize, half: usize) -> Option<f64> {
    let mut centre = row as f32;
    for pass in 0..2 {
        // The second pass re-centres the window only when the first moved it.
        if pass == 1 && (centre - row as f32).abs() < 0.5 {
            break;
        }
        // `centre` is not negative: adding ½ and truncating rounds it.
        let c = (centre + 0.5) as usize;
        let lo = c.saturating_sub(half);
        let hi = (c + half).min(h - 1);
        // The window's pixels, one column of the row-major image.
        let column = data.get(lo * w + u..)?;
        let window = column.iter().step_by(w.max(1)).take((hi + 1).saturating_sub(lo));
        // A linear background between the window's ends: glare and
        // vignetting gradients do not pull the centre toward the bright side.
        let at = |v: usize| data.get(v * w + u).map_or(0.0, |&x| f32::from(x));
        let (b0, b1) = (at(lo), at(hi));
        let slope = if hi > lo { (b1 - b0) / (hi - lo) as f32 } else { 0.0 };
        let (mut sw, mut swv) = (0.0f32, 0.0f32);
        let mut offset = 0.0f32;
        for &px in window {
            let x = (f32::from(px) - (b0 + slope * offset)).max(0.0);
            sw += x;
            swv += x * offset;
            offset += 1.0;
        }
        if !(sw > 0.0) {
            return None;
        }
        centre = lo as f32 + swv / sw;
    }
    Some(f64::from(centre))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn stripe_image(w: usize, h: usize, row: impl Fn(f64) -> Option<f64>, sigma: f64) -> Result<GrayImage> {
        let mut data = vec![0u16; w * h];
        for u in 0..w {
            let Some(c) = row(u as f64) else { continue };
            for v in 0..h {
                let d = v as f64 - c;
                let x = 1000.0 + 40000.0 * (-d * d / (2.0 * sigma * sigma)).exp();
                data[v * w + u] = x as u16;
            }
        }
        GrayImage::new(w, h, data)
    }

    #[test]
    fn recovers_a_subpixel_line_and_reports_gaps() -> Result<()> {
        let truth = |u: f64| if (100.0..120.0).contains(&u) { None } else { Some(200.3 + 0.05 * u) };
        let img = stripe_image(320, 480, truth, 1.6)?;
        let mut out = Stripe::default();
        extract_stripe(&img, &RidgeParams::default(), &mut StripeScratch::new(), &mut out)?;
        for (u, c) in out.centres.iter().enumerate() {
            match (truth(u as f64), c) {
                (Some(t), Some(c)) => assert!((t - c).abs() < 0.02, "u {u}: {c} vs {t}"),
                (None, None) => {}
                (t, c) => return Err(FeatureError::param("u", format!("column {u}: truth {t:?}, got {c:?}"))),
            }
        }
        assert_eq!(out.gaps, vec![[100, 119]]);
        Ok(())
    }

    #[test]
    fn a_bright_spatter_streak_does_not_steal_the_stripe() -> Result<()> {
        let mut img = stripe_image(320, 480, |u| Some(240.0 + 0.02 * u), 1.5)?;
        // A brighter diagonal streak crossing 30 columns, 60 rows above the stripe.
        for i in 0..30usize {
            let (u, v) = (150 + i, 170 + i / 3);
            if let Some(p) = img.data_mut().get_mut(v * 320 + u) {
                *p = 65000;
            }
        }
        let mut out = Stripe::default();
        extract_stripe(&img, &RidgeParams::default(), &mut StripeScratch::new(), &mut out)?;
        for u in 150..180 {
            let c = out.centres[u].unwrap_or(0.0);
            assert!((c - (240.0 + 0.02 * u as f64)).abs() < 0.1, "u {u}: {c}");
        }
        Ok(())
    }

    /// Draws a brighter streak (3 rows thick, columns 100–129) from row
    /// `streak_top` above the stripe `row(u)` and checks the stripe is still
    /// found under it.
    fn streak_keeps_the_stripe(row: impl Fn(f64) -> f64 + Copy, streak_top: usize) -> Result<()> {
        let mut img = stripe_image(320, 480, |u| Some(row(u)), 1.5)?;
        for u in 100..130usize {
            for v in streak_top..=streak_top + 2 {
                if let Some(p) = img.data_mut().get_mut(v * 320 + u) {
                    *p = 60000;
                }
            }
        }
        let mut out = Stripe::default();
        extract_stripe(&img, &RidgeParams::default(), &mut StripeScratch::new(), &mut out)?;
        for u in 100..130 {
            let c = out.centres[u].unwrap_or(0.0);
            assert!((c - row(u as f64)).abs() < 0.1, "u {u}: {c}");
        }
        Ok(())
    }

    #[test]
    fn a_streak_just_above_the_stripe_does_not_hide_it() -> Result<()> {
        // 18 rows above the stripe: in a band next to the stripe's, so both
        // must stay candidates for the path to keep to the stripe.
        streak_keeps_the_stripe(|u| 240.0 + 0.02 * u, 222)
    }

    #[test]
    fn a_streak_14_rows_above_the_stripe_does_not_hide_it() -> Result<()> {
        // Closer still, above a flat stripe: 18-row bands held both in one
        // band (one maximum each).
        streak_keeps_the_stripe(|_| 256.0, 241)
    }

    #[test]
    fn a_black_image_has_no_stripe() -> Result<()> {
        let img = GrayImage::zeros(64, 48)?;
        let r = extract_stripe(&img, &RidgeParams::default(), &mut StripeScratch::new(), &mut Stripe::default());
        assert!(matches!(r, Err(FeatureError::NotFound { .. })));
        Ok(())
    }
}
