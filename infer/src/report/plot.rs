//! Plots of the reports, drawn with plotters' SVG backend into strings that
//! the pages inline: x–y charts (lines, points, both), grouped bar charts,
//! histograms and confusion matrices.
//!
//! Contract: every plot has a title, both axes labelled with their unit, tick
//! labels with as many decimals as the tick step needs (a percentage axis
//! over 99.0–100 % reads "99.2 %", not "99 %" twice), a legend where it
//! shows more than one series, and axes that span the data: a bar chart's
//! value axis starts at zero (bars are lengths), an x–y chart's axes span
//! the data with [`PAD`] of their extent on each side. No fonts are loaded:
//! the SVG names `sans-serif` and the browser lays the text out, plotters
//! only estimates text extents. A plot that cannot be drawn gives an HTML
//! paragraph saying so in place of the picture, never a panic.

use plotters::chart::MeshStyle;
/// Where an x–y chart's legend sits inside the plot (pick the corner the
/// data leave empty).
pub use plotters::chart::SeriesLabelPosition as Legend;
use plotters::coord::Shift;
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;

use crate::report::esc;

/// Share of an axis' data extent added on each side of an x–y chart.
pub const PAD: f64 = 0.04;
/// Default plot size (px).
pub const SIZE: (u32, u32) = (640, 360);
/// Font of titles, labels and ticks.
pub(crate) const FONT: &str = "sans-serif";
/// Title size (px).
const TITLE_PX: u32 = 17;
/// Axis description size (px).
const DESC_PX: u32 = 14;
/// Tick label size (px).
const TICK_PX: u32 = 12;
/// Most ticks on an axis.
const TICKS: usize = 10;

/// The report colours (colour-blind-safe Okabe–Ito palette).
pub const COLOURS: [RGBColor; 6] = [
    RGBColor(0, 114, 178),
    RGBColor(230, 159, 0),
    RGBColor(0, 158, 115),
    RGBColor(204, 121, 167),
    RGBColor(86, 180, 233),
    RGBColor(213, 94, 0),
];
/// Grey for reference lines (chance, thresholds).
pub const GREY: RGBColor = RGBColor(120, 120, 120);

/// How an axis' ticks read.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Ticks {
    /// Plain numbers, decimals from the tick step.
    Number,
    /// Fractions shown as percentages, decimals from the tick step.
    Percent,
    /// Whole numbers (counts, epochs).
    Integer,
}

/// One axis: its label (with the unit), its range and how ticks read.
#[derive(Debug, Clone, PartialEq)]
pub struct Axis {
    /// The description, unit included ("true width (mm)").
    pub label: String,
    /// Lower end.
    pub min: f64,
    /// Upper end.
    pub max: f64,
    /// Tick style.
    pub ticks: Ticks,
}

impl Axis {
    /// An axis over `[min, max]`.
    pub fn new(label: impl Into<String>, min: f64, max: f64, ticks: Ticks) -> Self {
        Self { label: label.into(), min, max, ticks }
    }

    /// An axis spanning `values` (non-finite ones ignored) with [`PAD`] on
    /// each side; `[0, 1]` when there is nothing, a unit-wide span around a
    /// single value.
    pub fn spanning(label: impl Into<String>, values: impl IntoIterator<Item = f64>, ticks: Ticks) -> Self {
        let (lo, hi) = finite_extent(values).unwrap_or((0.0, 1.0));
        let (lo, hi) = if hi - lo > 0.0 {
            let pad = PAD * (hi - lo);
            (lo - pad, hi + pad)
        } else {
            let half = if lo.abs() > 0.0 { 0.05 * lo.abs() } else { 0.5 };
            (lo - half, hi + half)
        };
        Self::new(label, lo, hi, ticks)
    }

    /// This axis, with its range widened to hold `[lo, hi]`.
    pub fn holding(mut self, lo: f64, hi: f64) -> Self {
        self.min = self.min.min(lo);
        self.max = self.max.max(hi);
        self
    }

    fn format(&self, v: f64) -> String {
        let step = (self.max - self.min) / TICKS as f64;
        match self.ticks {
            Ticks::Integer => format!("{v:.0}"),
            Ticks::Number => format!("{:.*}", decimals(step), clean(v)),
            Ticks::Percent => format!("{:.*} %", decimals(100.0 * step), clean(100.0 * v)),
        }
    }
}

/// `-0.0` and rounding dust printed as 0.
fn clean(v: f64) -> f64 {
    if v.abs() < 1e-12 { 0.0 } else { v }
}

/// Decimals a tick step of `step` needs to tell neighbouring ticks apart.
pub fn decimals(step: f64) -> usize {
    if !(step > 0.0) || !step.is_finite() {
        return 2;
    }
    (-step.log10().floor()).clamp(0.0, 6.0) as usize
}

/// The smallest and largest finite value.
pub fn finite_extent(values: impl IntoIterator<Item = f64>) -> Option<(f64, f64)> {
    values.into_iter().filter(|v| v.is_finite()).fold(None, |acc, v| match acc {
        None => Some((v, v)),
        Some((lo, hi)) => Some((lo.min(v), hi.max(v))),
    })
}

/// How a series is drawn.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mark {
    /// A solid line.
    Line,
    /// A dashed line (reference lines, or a second curve over a first).
    Dashed,
    /// Points only (scatter plots).
    Points,
    /// A line with a point at each value.
    LineAndPoints,
    /// A dashed line with a point at each value (a second curve that may
    /// lie on a first: both stay visible).
    DashedAndPoints,
}

/// A named series of `(x, y)` points.
#[derive(Debug, Clone, PartialEq)]
pub struct Series {
    /// Legend entry; empty for none.
    pub name: String,
    /// Colour.
    pub colour: RGBColor,
    /// The points (non-finite ones are skipped).
    pub points: Vec<(f64, f64)>,
    /// How it is drawn.
    pub mark: Mark,
}

impl Series {
    /// A series.
    pub fn new(name: impl Into<String>, colour: RGBColor, points: Vec<(f64, f64)>, mark: Mark) -> Self {
        Self { name: name.into(), colour, points, mark }
    }
}

/// The drawing area of an SVG plot.
pub(crate) type Area<'a> = DrawingArea<SVGBackend<'a>, Shift>;
type Failure = String;

/// A plotters error as the text of a [`Failure`].
pub(crate) fn fail<E: std::fmt::Debug>(e: E) -> Failure {
    format!("{e:?}")
}

/// Draws into an SVG string of `size`; a failure becomes a paragraph. The
/// calibration pages draw their image-space plots through it too.
pub(crate) fn svg(title: &str, size: (u32, u32), draw: impl FnOnce(&Area<'_>) -> Result<(), Failure>) -> String {
    let mut out = String::new();
    let result = {
        let root = SVGBackend::with_string(&mut out, size).into_drawing_area();
        root.fill(&WHITE).map_err(fail).and_then(|()| draw(&root)).and_then(|()| root.present().map_err(fail))
    };
    match result {
        Ok(()) => out,
        Err(e) => format!("<p class=\"plot-error\">The plot “{}” could not be drawn: {}.</p>", esc(title), esc(&e)),
    }
}

/// A chart over two `f64` axes.
pub(crate) type Chart<'a, 'b> = ChartContext<'a, SVGBackend<'b>, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// Draws the non-empty `bins` (left edge, right edge, count) as bars filled
/// with `fill`, then their white outlines: every histogram of the reports.
pub(crate) fn draw_bars(
    chart: &mut Chart<'_, '_>,
    bins: &[(f64, f64, usize)],
    fill: ShapeStyle,
) -> Result<(), Failure> {
    let bars = |style: ShapeStyle| {
        bins.iter().filter(|bin| bin.2 > 0).map(move |&(l, r, c)| Rectangle::new([(l, 0.0), (r, c as f64)], style))
    };
    chart.draw_series(bars(fill)).map_err(fail)?;
    chart.draw_series(bars(ShapeStyle::from(&WHITE).stroke_width(1))).map_err(fail)?;
    Ok(())
}

/// The frame every plot shares: title, margin and the label areas
/// `(below, left)` in px.
fn frame<'a, 'b, 'c>(root: &'a Area<'c>, title: &str, areas: (u32, u32)) -> ChartBuilder<'a, 'b, SVGBackend<'c>> {
    let mut b = ChartBuilder::on(root);
    b.caption(title, (FONT, TITLE_PX)).margin(12).x_label_area_size(areas.0).y_label_area_size(areas.1);
    b
}

/// The axis descriptions, fonts and light grid every plot shares.
fn styled<'m, 'a, 'b, X: Ranged, Y: Ranged, DB: DrawingBackend>(
    mesh: &'m mut MeshStyle<'a, 'b, X, Y, DB>,
    x_desc: &str,
    y_desc: &str,
) -> &'m mut MeshStyle<'a, 'b, X, Y, DB> {
    mesh.x_desc(x_desc)
        .y_desc(y_desc)
        .axis_desc_style((FONT, DESC_PX))
        .label_style((FONT, TICK_PX))
        .light_line_style(RGBColor(238, 238, 238))
}

/// An x–y chart: lines and/or points, a legend at `legend` when any series
/// is named, dashed vertical reference lines at `vlines` (x, legend name).
pub fn xy_chart(
    title: &str,
    size: (u32, u32),
    (x, y): (&Axis, &Axis),
    series: &[Series],
    vlines: &[(f64, &str)],
    legend: Legend,
) -> String {
    svg(title, size, |root| {
        let mut chart = frame(root, title, (46, 64)).build_cartesian_2d(x.min..x.max, y.min..y.max).map_err(fail)?;
        let fx = |v: &f64| x.format(*v);
        let fy = |v: &f64| y.format(*v);
        styled(&mut chart.configure_mesh(), &x.label, &y.label)
            .x_labels(TICKS)
            .y_labels(TICKS)
            .x_label_formatter(&fx)
            .y_label_formatter(&fy)
            .draw()
            .map_err(fail)?;
        let mut named = false;
        for &(at, name) in vlines {
            if !(at.is_finite() && at >= x.min && at <= x.max) {
                continue;
            }
            let s = chart
                .draw_series(DashedLineSeries::new(
                    [(at, y.min), (at, y.max)],
                    6,
                    4,
                    ShapeStyle::from(&GREY).stroke_width(1),
                ))
                .map_err(fail)?;
            if !name.is_empty() {
                named = true;
                s.label(name).legend(|(lx, ly)| PathElement::new(vec![(lx, ly), (lx + 18, ly)], GREY));
            }
        }
        for s in series {
            let pts: Vec<(f64, f64)> =
                s.points.iter().copied().filter(|(a, b)| a.is_finite() && b.is_finite()).collect();
            let colour = s.colour;
            let line = ShapeStyle::from(&colour).stroke_width(2);
            let anno = match s.mark {
                Mark::Line => chart.draw_series(LineSeries::new(pts, line)).map_err(fail)?,
                Mark::Dashed => chart.draw_series(DashedLineSeries::new(pts, 8, 5, line)).map_err(fail)?,
                Mark::Points => {
                    chart.draw_series(pts.iter().map(|&p| Circle::new(p, 3, colour.mix(0.7).filled()))).map_err(fail)?
                }
                Mark::LineAndPoints => {
                    chart.draw_series(LineSeries::new(pts.iter().copied(), line)).map_err(fail)?;
                    chart.draw_series(pts.iter().map(|&p| Circle::new(p, 3, colour.filled()))).map_err(fail)?
                }
                Mark::DashedAndPoints => {
                    chart.draw_series(DashedLineSeries::new(pts.iter().copied(), 8, 5, line)).map_err(fail)?;
                    chart.draw_series(pts.iter().map(|&p| TriangleMarker::new(p, 4, colour.filled()))).map_err(fail)?
                }
            };
            if !s.name.is_empty() {
                named = true;
                let line = match s.mark {
                    Mark::Points => ShapeStyle::from(&colour.mix(0.0)),
                    _ => ShapeStyle::from(&colour).stroke_width(2),
                };
                let r = if matches!(s.mark, Mark::Line | Mark::Dashed) { 0 } else { 3 };
                anno.label(s.name.as_str()).legend(move |(x, y)| {
                    EmptyElement::at((x, y))
                        + PathElement::new(vec![(0, 0), (18, 0)], line)
                        + Circle::new((9, 0), r, colour.filled())
                });
            }
        }
        if named {
            chart
                .configure_series_labels()
                .position(legend)
                .label_font((FONT, TICK_PX))
                .background_style(WHITE.mix(0.85))
                .border_style(RGBColor(180, 180, 180))
                .draw()
                .map_err(fail)?;
        }
        Ok(())
    })
}

/// A grouped bar chart: one group per category, one bar per series
/// (`None`: no bar; the group's label still shows). The value axis holds
/// zero whatever `y` says: bars are lengths from zero.
pub fn bar_chart(
    title: &str,
    size: (u32, u32),
    x_label: &str,
    categories: &[String],
    y: &Axis,
    series: &[(String, RGBColor, Vec<Option<f64>>)],
) -> String {
    let y = &y.clone().holding(0.0, 0.0);
    svg(title, size, |root| {
        let n = categories.len().max(1);
        let mut chart = frame(root, title, (46, 64))
            // plotters' integer ranges hold both ends: 0..n - 1 is n segments.
            .build_cartesian_2d((0..n.saturating_sub(1).max(1)).into_segmented(), y.min..y.max)
            .map_err(fail)?;
        let fx = |v: &SegmentValue<usize>| match v {
            SegmentValue::CenterOf(i) => categories.get(*i).cloned().unwrap_or_default(),
            _ => String::new(),
        };
        let fy = |v: &f64| y.format(*v);
        styled(&mut chart.configure_mesh(), x_label, &y.label)
            .disable_x_mesh()
            .x_labels(n)
            .y_labels(TICKS)
            .x_label_formatter(&fx)
            .y_label_formatter(&fy)
            .draw()
            .map_err(fail)?;
        // Bars in the plotting area's pixels: plotters' segmented coordinate
        // has no sub-segment positions.
        let k = series.len().max(1);
        for (si, (_, colour, values)) in series.iter().enumerate() {
            let colour = *colour;
            let area = chart.plotting_area();
            let screen = area.use_screen_coord();
            for (g, v) in values.iter().enumerate() {
                let Some(v) = v.filter(|v| v.is_finite()) else { continue };
                let (x0, yb) = area.map_coordinate(&(SegmentValue::Exact(g), 0.0));
                let (x1, yt) = area.map_coordinate(&(SegmentValue::Exact(g + 1), v.clamp(y.min, y.max)));
                let w = f64::from(x1 - x0);
                let bw = 0.8 * w / k as f64;
                let left = f64::from(x0) + 0.1 * w + bw * si as f64;
                let rect = Rectangle::new(
                    [(left as i32, yt), ((left + bw) as i32 - 1, yb)],
                    ShapeStyle::from(&colour).filled(),
                );
                screen.draw(&rect).map_err(fail)?;
            }
        }
        // The legend above the plot, right-aligned, where no bar can lie.
        let mut right = i32::try_from(size.0).unwrap_or(i32::MAX) - 12;
        for (name, colour, _) in series.iter().rev() {
            let width = 20 + 7 * i32::try_from(name.chars().count()).unwrap_or(0);
            let left = right - width;
            root.draw(&Rectangle::new([(left, 10), (left + 12, 20)], colour.filled())).map_err(fail)?;
            root.draw(&Text::new(name.clone(), (left + 16, 9), (FONT, TICK_PX))).map_err(fail)?;
            right = left - 14;
        }
        Ok(())
    })
}

/// Equal-width bins of `values` (non-finite ones left out): `(lower edge,
/// upper edge, count)`, `bins` of them over the values' extent (one bin of
/// width 1 around a single value; none without values).
pub fn bins(values: &[f64], bins: usize) -> Vec<(f64, f64, usize)> {
    let Some((lo, hi)) = finite_extent(values.iter().copied()) else { return Vec::new() };
    let n = bins.max(1);
    let (lo, hi) = if hi > lo { (lo, hi) } else { (lo - 0.5, hi + 0.5) };
    let w = (hi - lo) / n as f64;
    let mut out: Vec<(f64, f64, usize)> = (0..n).map(|i| (lo + w * i as f64, lo + w * (i + 1) as f64, 0)).collect();
    for v in values.iter().filter(|v| v.is_finite()) {
        let i = (((v - lo) / w).floor() as usize).min(n - 1);
        if let Some(b) = out.get_mut(i) {
            b.2 += 1;
        }
    }
    out
}

/// A histogram of `values` in `n_bins` bins; the count axis starts at
/// zero, the value axis spans the bins; a dashed line at zero error when
/// the bins straddle it.
pub fn histogram(
    title: &str,
    size: (u32, u32),
    x_label: &str,
    values: &[f64],
    n_bins: usize,
    colour: RGBColor,
) -> String {
    let b = bins(values, n_bins);
    let (lo, hi) = (b.first().map_or(0.0, |f| f.0), b.last().map_or(1.0, |l| l.1));
    let top = b.iter().map(|x| x.2).max().unwrap_or(0).max(1) as f64 * 1.08;
    let x = Axis::new(x_label, lo, hi, Ticks::Number);
    let y = Axis::new("captures", 0.0, top, Ticks::Integer);
    svg(title, size, |root| {
        let mut chart = frame(root, title, (46, 64)).build_cartesian_2d(x.min..x.max, y.min..y.max).map_err(fail)?;
        let fx = |v: &f64| x.format(*v);
        let y_ticks = (top as usize).clamp(1, TICKS);
        styled(&mut chart.configure_mesh(), &x.label, &y.label)
            .disable_x_mesh()
            .x_labels(TICKS)
            .y_labels(y_ticks)
            .x_label_formatter(&fx)
            .y_label_formatter(&|v: &f64| if (v - v.round()).abs() < 1e-9 { format!("{v:.0}") } else { String::new() })
            .draw()
            .map_err(fail)?;
        draw_bars(&mut chart, &b, ShapeStyle::from(&colour).filled().stroke_width(1))?;
        if lo < 0.0 && hi > 0.0 {
            chart
                .draw_series(DashedLineSeries::new([(0.0, 0.0), (0.0, top)], 6, 4, ShapeStyle::from(&GREY)))
                .map_err(fail)?;
        }
        Ok(())
    })
}

/// A confusion matrix: rows truth, columns predicted, each cell shaded by
/// its share of the row and labelled with its count.
pub fn matrix(title: &str, classes: &[String], counts: &[Vec<usize>]) -> String {
    let n = classes.len().max(1);
    let cell = if n > 3 { 62 } else { 110 };
    let size = (150 + cell * n as u32, 120 + cell * n as u32);
    svg(title, size, |root| {
        let mut chart = frame(root, title, (52, 110)).build_cartesian_2d(0.0..n as f64, 0.0..n as f64).map_err(fail)?;
        let name_at = |v: f64, flip: bool| -> String {
            let k = v - 0.5;
            if (k - k.round()).abs() > 1e-6 || k < -0.1 {
                return String::new();
            }
            let i = k.round() as usize;
            let i = if flip { n.saturating_sub(1 + i) } else { i };
            classes.get(i).cloned().unwrap_or_default()
        };
        let fx = |v: &f64| name_at(*v, false);
        let fy = |v: &f64| name_at(*v, true);
        styled(&mut chart.configure_mesh(), "predicted", "truth")
            .disable_mesh()
            .x_labels(2 * n + 1)
            .y_labels(2 * n + 1)
            .x_label_formatter(&fx)
            .y_label_formatter(&fy)
            .draw()
            .map_err(fail)?;
        for (i, row) in counts.iter().enumerate() {
            let total = row.iter().sum::<usize>().max(1) as f64;
            let yb = (n - 1 - i.min(n - 1)) as f64;
            for (j, &c) in row.iter().enumerate() {
                let share = c as f64 / total;
                let shade = (255.0 * (1.0 - 0.75 * share)) as u8;
                let fill = if i == j { RGBColor(shade, 255, shade) } else { RGBColor(255, shade, shade) };
                let (x0, x1) = (j as f64, j as f64 + 1.0);
                chart
                    .draw_series([
                        Rectangle::new([(x0, yb), (x1, yb + 1.0)], fill.filled()),
                        Rectangle::new([(x0, yb), (x1, yb + 1.0)], ShapeStyle::from(&RGBColor(150, 150, 150))),
                    ])
                    .map_err(fail)?;
                let style = TextStyle::from((FONT, if n > 3 { 14 } else { 20 }).into_font()).pos(
                    plotters::style::text_anchor::Pos::new(
                        plotters::style::text_anchor::HPos::Center,
                        plotters::style::text_anchor::VPos::Center,
                    ),
                );
                chart.draw_series([Text::new(c.to_string(), (x0 + 0.5, yb + 0.5), style)]).map_err(fail)?;
            }
        }
        Ok(())
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tick_decimals_follow_the_step() {
        assert_eq!(decimals(10.0), 0);
        assert_eq!(decimals(1.0), 0);
        assert_eq!(decimals(0.25), 1);
        assert_eq!(decimals(0.02), 2);
        // A percentage axis over 99–100 %: steps of 0.1 % need one decimal.
        let a = Axis::new("accuracy (%)", 0.99, 1.0, Ticks::Percent);
        assert_eq!(a.format(0.992), "99.2 %");
        assert_eq!(a.format(0.998), "99.8 %");
        let b = Axis::new("accuracy (%)", 0.0, 1.0, Ticks::Percent);
        assert_eq!(b.format(0.9), "90 %");
    }

    #[test]
    fn bins_count_every_value_once() {
        let b = bins(&[0.0, 0.1, 0.5, 0.99, 1.0, f64::NAN], 4);
        assert_eq!(b.len(), 4);
        assert_eq!(b.iter().map(|x| x.2).collect::<Vec<_>>(), vec![2, 0, 1, 2]);
        assert!((b[1].0 - 0.25).abs() < 1e-12 && (b[3].1 - 1.0).abs() < 1e-12);
        assert!(bins(&[], 4).is_empty());
        assert_eq!(bins(&[2.0, 2.0], 3).iter().map(|x| x.2).sum::<usize>(), 2);
    }

    #[test]
    fn spanning_axes_hold_the_data() {
        let a = Axis::spanning("x (mm)", [1.0, 3.0, f64::INFINITY], Ticks::Number);
        assert!(a.min < 1.0 && a.max > 3.0 && a.max < 3.2);
        let single = Axis::spanning("x", [2.0], Ticks::Number);
        assert!(single.min < 2.0 && single.max > 2.0);
    }

    /// The text contents of an SVG's elements, trimmed.
    fn texts(svg: &str) -> Vec<String> {
        svg.split('<')
            .filter_map(|part| part.split_once('>'))
            .map(|(_, t)| t.trim().to_string())
            .filter(|t| !t.is_empty())
            .collect()
    }

    fn has(svg: &str, wanted: &[&str]) {
        let t = texts(svg);
        for w in wanted {
            assert!(t.iter().any(|x| x == w), "{w} missing from {t:?}");
        }
    }

    #[test]
    fn a_percentage_axis_over_99_to_100_has_distinct_tick_labels() {
        let x = Axis::new("level", 0.0, 1.0, Ticks::Number);
        let y = Axis::new("accuracy", 0.99, 1.0, Ticks::Percent);
        let line = [Series::new("", COLOURS[0], vec![(0.0, 0.995)], Mark::Line)];
        let s = xy_chart("Accuracy", SIZE, (&x, &y), &line, &[], Legend::UpperRight);
        let ticks: Vec<String> = texts(&s).into_iter().filter(|t| t.ends_with(" %")).collect();
        assert!(ticks.len() >= 5, "{ticks:?}");
        let mut unique = ticks.clone();
        unique.sort();
        unique.dedup();
        assert_eq!(unique.len(), ticks.len(), "repeated tick labels: {ticks:?}");
        assert!(ticks.iter().all(|t| t.starts_with("99.") || t == "100.0 %"), "{ticks:?}");
    }

    #[test]
    fn a_bar_axis_starts_at_zero_whatever_it_is_given() {
        let bars = bar_chart(
            "Accuracy",
            SIZE,
            "bin",
            &["a".into(), "b".into()],
            &Axis::new("accuracy", 0.5, 1.0, Ticks::Percent),
            &[("CNN".into(), COLOURS[0], vec![Some(0.97), Some(0.6)])],
        );
        has(&bars, &["0 %", "100 %", "accuracy", "bin"]);
        assert!(!texts(&bars).iter().any(|t| t.starts_with('-')), "no tick below zero");
    }

    #[test]
    fn charts_are_svg_with_ticks_labels_and_legends() {
        let x = Axis::new("epoch", 1.0, 10.0, Ticks::Integer);
        let y = Axis::new("loss", 0.0, 1.0, Ticks::Number);
        let s = xy_chart(
            "Loss",
            SIZE,
            (&x, &y),
            &[
                Series::new("train", COLOURS[0], vec![(1.0, 0.9), (10.0, 0.1)], Mark::LineAndPoints),
                Series::new("validation", COLOURS[1], vec![(1.0, 0.8), (10.0, 0.2)], Mark::Dashed),
            ],
            &[],
            Legend::UpperRight,
        );
        assert!(s.starts_with("<svg"), "{s}");
        has(&s, &["epoch", "loss", "train", "validation", "Loss", "0.4", "5"]);
        let bars = bar_chart(
            "Accuracy",
            SIZE,
            "bin (mm)",
            &["0.00".into(), "0.25".into()],
            &Axis::new("accuracy", 0.0, 1.0, Ticks::Percent),
            &[("CNN".into(), COLOURS[0], vec![Some(0.4), None])],
        );
        has(&bars, &["0.25", "0 %", "CNN", "bin (mm)"]);
        let m = matrix("Confusion", &["a".into(), "b".into()], &[vec![3, 1], vec![0, 4]]);
        has(&m, &["predicted", "truth", "a", "b", "3", "4"]);
        let h = histogram("Errors", SIZE, "error (mm)", &[-0.1, 0.0, 0.05, 0.1], 4, COLOURS[0]);
        has(&h, &["captures", "error (mm)", "Errors"]);
    }
}
