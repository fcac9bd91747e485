//! One panel of a figure on a time (or any numeric) axis: lines already decimated, markers,
//! shaded spans and event ticks, drawn with plotters. Both figures (a recording's panels and
//! Fig. 7's cases) are stacks of these, so they share one look.

use std::ops::Range;

use plotters::coord::Shift;
use plotters::prelude::*;

use super::decimate::{Columns, min_max, runs};
use super::output::DrawResult;
use super::style::{self, FONT, LABEL_PX, TICK_PX, TRACE_PX};

/// A polyline in one colour; `label` puts it in the panel's legend.
#[derive(Debug, Clone)]
pub struct Line {
    pub points: Vec<(f64, f64)>,
    pub colour: RGBColor,
    pub width: u32,
    pub label: Option<String>,
}

/// A shaded time span (drawn behind the lines, over the panel's full height).
#[derive(Debug, Clone, Copy)]
pub struct Span {
    pub t0: f64,
    pub t1: f64,
    pub colour: RGBColor,
}

#[derive(Debug, Clone, Default)]
pub struct Panel {
    pub caption: Option<String>,
    pub x_label: Option<String>,
    pub y_label: String,
    pub x_range: (f64, f64),
    pub y_range: (f64, f64),
    pub lines: Vec<Line>,
    /// Crosses (e.g. x1 going above x_max), in [`style::CROSSING`].
    pub markers: Vec<(f64, f64)>,
    pub spans: Vec<Span>,
    /// Times of events: a short tick at the panel's top.
    pub events: Vec<f64>,
}

/// Decimated lines of `v` over `t[range]`, one per run of equal `keys` (a controller in
/// force), coloured by `colour(key)`; each key labelled once, on its first run. Each run
/// starts at the previous run's last point so the trace stays connected where it changes
/// colour.
pub fn lines_by_key<K: PartialEq + Copy>(
    t: &[f64],
    v: &[f64],
    keys: &[K],
    range: Range<usize>,
    grid: &Columns,
    colour: impl Fn(K) -> RGBColor,
    label: impl Fn(K) -> String,
) -> Vec<Line> {
    let mut out: Vec<Line> = Vec::new();
    let mut labelled: Vec<K> = Vec::new();
    let keys_in = &keys[range.start.min(keys.len())..range.end.min(keys.len())];
    for (k, r) in runs(keys_in) {
        let r = (r.start + range.start)..(r.end + range.start);
        let mut points = Vec::new();
        if r.start > range.start && !v[r.start - 1].is_nan() {
            points.push((t[r.start - 1], v[r.start - 1]));
        }
        points.extend(min_max(t, v, r, grid));
        let first = !labelled.contains(&k);
        if first {
            labelled.push(k);
        }
        out.push(Line { points, colour: colour(k), width: TRACE_PX, label: first.then(|| label(k)) });
    }
    out
}

/// A padded range holding every point of `lines` and the `extra` values; `(-1, 1)` when
/// there is nothing finite to hold.
pub fn y_range<'a>(lines: impl IntoIterator<Item = &'a Line>, extra: &[f64]) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    let values = lines.into_iter().flat_map(|l| l.points.iter().map(|p| p.1)).chain(extra.iter().copied());
    for y in values.filter(|y| y.is_finite()) {
        lo = lo.min(y);
        hi = hi.max(y);
    }
    if lo > hi {
        return (-1.0, 1.0);
    }
    // A flat quantity (δ ≡ 0 on a run that never relaxed) still gets a readable axis.
    let pad = if hi > lo { 0.06 * (hi - lo) } else { lo.abs().max(1e-3) * 0.1 };
    (lo - pad, hi + pad)
}

/// Draws `p` on `area`.
pub fn draw<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>, p: &Panel) -> Result<(), String> {
    let (x0, x1) = p.x_range;
    let (y0, y1) = p.y_range;
    let mut builder = ChartBuilder::on(area);
    builder
        .margin(8)
        .margin_right(16)
        .x_label_area_size(if p.x_label.is_some() { 42 } else { 26 })
        .y_label_area_size(78);
    if let Some(c) = &p.caption {
        builder.caption(c, (FONT, LABEL_PX));
    }
    let mut chart = builder.build_cartesian_2d(x0..x1, y0..y1).drawn()?;
    let mut mesh = chart.configure_mesh();
    mesh.y_desc(p.y_label.as_str())
        .label_style((FONT, TICK_PX))
        .axis_desc_style((FONT, LABEL_PX))
        .light_line_style(WHITE.mix(0.0))
        .bold_line_style(BLACK.mix(0.08))
        .x_labels(10)
        .y_labels(5);
    if let Some(x) = &p.x_label {
        mesh.x_desc(x.as_str());
    }
    mesh.draw().drawn()?;

    chart
        .draw_series(p.spans.iter().map(|s| Rectangle::new([(s.t0, y0), (s.t1, y1)], s.colour.mix(0.5).filled())))
        .drawn()?;
    let tick = (y1 - y0) * 0.06;
    chart
        .draw_series(
            p.events.iter().map(|&t| PathElement::new(vec![(t, y1), (t, y1 - tick)], style::EVENT.stroke_width(2))),
        )
        .drawn()?;
    let mut any_label = false;
    for l in &p.lines {
        let series =
            chart.draw_series(LineSeries::new(l.points.iter().copied(), l.colour.stroke_width(l.width))).drawn()?;
        if let Some(label) = &l.label {
            let (c, w) = (l.colour, l.width);
            series
                .label(label.as_str())
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], c.stroke_width(w)));
            any_label = true;
        }
    }
    chart.draw_series(p.markers.iter().map(|&m| Cross::new(m, 4, style::CROSSING.stroke_width(2)))).drawn()?;
    if any_label {
        chart
            .configure_series_labels()
            .label_font((FONT, TICK_PX))
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK.mix(0.3))
            .position(SeriesLabelPosition::LowerRight)
            .draw()
            .drawn()?;
    }
    Ok(())
}
