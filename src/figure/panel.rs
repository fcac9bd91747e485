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
    /// The vertices `(x, y)` in the panel's units, in drawing order; a NaN y breaks the line.
    pub points: Vec<(f64, f64)>,
    /// Stroke colour (a controller's, or a reference line's from `style`).
    pub colour: RGBColor,
    /// Stroke width \[px\].
    pub width: u32,
    /// Its legend entry; `None` keeps it out of the legend.
    pub label: Option<String>,
}

/// A shaded time span (drawn behind the lines, over the panel's full height).
#[derive(Debug, Clone, Copy)]
pub struct Span {
    /// Where the span begins on the panel's x axis \[s\].
    pub t0: f64,
    /// Where the span ends on the panel's x axis \[s\].
    pub t1: f64,
    /// Its shade (drawn half transparent), e.g. `style::DISARMED`.
    pub colour: RGBColor,
}

/// Everything one panel draws: its axes and labels, and what goes on them.
#[derive(Debug, Clone, Default)]
pub struct Panel {
    /// Title above the panel (Fig. 7: the case); `None`: none.
    pub caption: Option<String>,
    /// Description under the x axis (`t [s]`), usually on the bottom panels only.
    pub x_label: Option<String>,
    /// Description of the y axis, with its unit (`x₁ (true) [mm]`).
    pub y_label: String,
    /// The x axis from and to, in its unit (time \[s\], or the loop rate \[Hz\]).
    pub x_range: (f64, f64),
    /// The y axis from and to, in its unit; lines are cut where they leave it.
    pub y_range: (f64, f64),
    /// The traces and reference lines, drawn in order (later on top).
    pub lines: Vec<Line>,
    /// Crosses (e.g. x1 going above x_max), in [`style::CROSSING`].
    pub markers: Vec<(f64, f64)>,
    /// Excursions drawn column by column: `(t, from, to)` a vertical stroke in
    /// [`style::CROSSING`] (x1 above x_max in every pixel column it was, not only where it began).
    pub bands: Vec<(f64, f64, f64)>,
    /// Shaded time spans behind everything else (where the loop was not armed).
    pub spans: Vec<Span>,
    /// Events: a short tick at the panel's top at each time, labelled with its short name
    /// when `event_labels` (one panel of a stack carries the names).
    pub events: Vec<(f64, String)>,
    /// Write the events' short names under their ticks (the top panel of a stack only).
    pub event_labels: bool,
    /// How many y labels the axis aims at (plotters picks round values, at most this many);
    /// 0: five.
    pub y_ticks: usize,
    /// Width of the legend strip right of the axes \[px\]: the legend never covers data.
    pub legend_px: u32,
    /// The legend in a strip above the axes instead (narrow panels side by side).
    pub legend_above: bool,
}

/// Default width of the legend strip \[px\].
pub const LEGEND_PX: u32 = 210;

/// How many y labels give a tick every 1, 2 or 5 units (the smallest of those steps that
/// keeps at most `most` labels) over `(lo, hi)`: the x panels ask for ticks every 1–2 mm.
pub fn ticks_every_nice_step((lo, hi): (f64, f64), most: usize) -> usize {
    let span = hi - lo;
    if span.is_nan() || span <= 0.0 || !span.is_finite() {
        return 5;
    }
    let mut step = 10f64.powf((span / most as f64).log10().floor());
    for m in [1.0, 2.0, 5.0, 10.0] {
        if span / (step * m) <= most as f64 {
            step *= m;
            break;
        }
    }
    ((span / step).floor() as usize + 1).clamp(2, most + 1)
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

/// Clamps every drawn value of `p` beyond `±limit` (a crafted or corrupted recording: a value
/// no rig produces) to `±limit` and returns how many were; a NaN stays a gap. Plotters' axis
/// spins for minutes on a range of ±1e308, and such a range would hide every real value.
pub fn clip_absurd(p: &mut Panel, limit: f64) -> usize {
    let mut clipped = 0;
    let mut clip = |y: &mut f64| {
        if y.abs() > limit {
            *y = limit.copysign(*y);
            clipped += 1;
        }
    };
    for line in &mut p.lines {
        line.points.iter_mut().for_each(|(_, y)| clip(y));
    }
    p.markers.iter_mut().for_each(|(_, y)| clip(y));
    for (_, from, to) in &mut p.bands {
        clip(from);
        clip(to);
    }
    clipped
}

/// The pieces of the polyline `points` inside `lo ≤ y ≤ hi`, each segment cut where it
/// leaves or enters the band: a zoomed axis (`--ylim`, Fig. 7's rest) shows where a trace
/// left it rather than a false line along its edge (plotters would clamp it there).
pub fn clip_to_band(points: &[(f64, f64)], (lo, hi): (f64, f64)) -> Vec<Vec<(f64, f64)>> {
    let inside = |y: f64| (lo..=hi).contains(&y);
    let mut pieces: Vec<Vec<(f64, f64)>> = Vec::new();
    let mut current: Vec<(f64, f64)> = Vec::new();
    let at = |a: (f64, f64), b: (f64, f64), y: f64| (a.0 + (b.0 - a.0) * (y - a.1) / (b.1 - a.1), y);
    for (i, &p) in points.iter().enumerate() {
        if i == 0 || p.1.is_nan() || points[i - 1].1.is_nan() {
            if !current.is_empty() {
                pieces.push(std::mem::take(&mut current));
            }
            if inside(p.1) {
                current.push(p);
            }
            continue;
        }
        let q = points[i - 1];
        match (inside(q.1), inside(p.1)) {
            (true, true) => current.push(p),
            (true, false) => {
                current.push(at(q, p, if p.1 > hi { hi } else { lo }));
                pieces.push(std::mem::take(&mut current));
            }
            (false, true) => {
                current.push(at(q, p, if q.1 > hi { hi } else { lo }));
                current.push(p);
            }
            // Both outside: through the band only when they lie on opposite sides.
            (false, false) if (q.1 < lo) != (p.1 < lo) => {
                let (a, b) = if q.1 < lo { (lo, hi) } else { (hi, lo) };
                pieces.push(vec![at(q, p, a), at(q, p, b)]);
            }
            (false, false) => {}
        }
    }
    if !current.is_empty() {
        pieces.push(current);
    }
    pieces
}

/// Draws `p` on `area`: the axes, and right of them the legend strip when a line is labelled.
pub fn draw<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>, p: &Panel) -> Result<(), String> {
    let labelled: Vec<&Line> = p.lines.iter().filter(|l| l.label.is_some()).collect();
    if labelled.is_empty() {
        return draw_axes(area, p);
    }
    let (width, height) = area.dim_in_pixel();
    if p.legend_above {
        let strip = (LEGEND_ROW_PX * labelled.len() as u32 + 10).min(height / 3);
        let (legend, plot) = area.split_vertically(strip);
        draw_legend(&legend, &labelled, 78)?;
        return draw_axes(&plot, p);
    }
    let strip = if p.legend_px == 0 { LEGEND_PX } else { p.legend_px }.min(width / 2);
    let (plot, legend) = area.split_horizontally(width - strip);
    draw_axes(&plot, p)?;
    draw_legend(&legend, &labelled, 4)
}

fn draw_axes<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>, p: &Panel) -> Result<(), String> {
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
        .y_labels(if p.y_ticks == 0 { 5 } else { p.y_ticks });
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
            p.events
                .iter()
                .map(|(t, _)| PathElement::new(vec![(*t, y1), (*t, y1 - tick)], style::EVENT.stroke_width(2))),
        )
        .drawn()?;
    if p.event_labels {
        draw_event_labels(&mut chart, p, y1 - tick)?;
    }
    // Under the traces, light: the excursion reads as a band and the trace stays on top.
    chart
        .draw_series(
            p.bands
                .iter()
                .map(|&(t, a, b)| PathElement::new(vec![(t, a), (t, b)], style::CROSSING.mix(0.3).stroke_width(2))),
        )
        .drawn()?;
    for l in &p.lines {
        for piece in clip_to_band(&l.points, (y0, y1)) {
            chart.draw_series(LineSeries::new(piece, l.colour.stroke_width(l.width))).drawn()?;
        }
    }
    chart.draw_series(p.markers.iter().map(|&m| Cross::new(m, 4, style::CROSSING.stroke_width(2)))).drawn()?;
    Ok(())
}

/// The events' short names under their ticks, left to right, in two rows so that close
/// events both read; a name is skipped only when both rows are taken there (the notes name
/// the events and count the rest).
fn draw_event_labels<DB: DrawingBackend>(
    chart: &mut ChartContext<
        '_,
        DB,
        Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>,
    >,
    p: &Panel,
    y: f64,
) -> Result<(), String> {
    let style = TextStyle::from((FONT, EVENT_LABEL_PX)).color(&style::EVENT);
    let area = chart.plotting_area().strip_coord_spec();
    let (base_x, base_y) = area.get_base_pixel();
    let mut next_free = [i32::MIN; 2];
    for (t, name) in &p.events {
        let (px, py) = chart.backend_coord(&(*t, y));
        let Some(row) = (0..2).find(|&r| px >= next_free[r]) else { continue };
        let text: String = name.chars().take(EVENT_LABEL_CHARS).collect();
        let at = (px - base_x + 3, py - base_y + 2 + row as i32 * (EVENT_LABEL_PX as i32 + 2));
        area.draw_text(&text, &style, at).drawn()?;
        next_free[row] = px + (text.chars().count() as i32 + 1) * EVENT_LABEL_PX as i32 * 6 / 10;
    }
    Ok(())
}

/// Font size and the longest name of an event label.
const EVENT_LABEL_PX: u32 = 10;
const EVENT_LABEL_CHARS: usize = 14;

/// The legend in its own strip: a stroke of each labelled line's colour and width, and its label.
fn draw_legend<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>, lines: &[&Line], left: i32) -> Result<(), String> {
    let text = TextStyle::from((FONT, TICK_PX)).color(&BLACK);
    for (i, l) in lines.iter().enumerate() {
        let y = 12 + i as i32 * LEGEND_ROW_PX as i32;
        area.draw(&PathElement::new(vec![(left, y), (left + 22, y)], l.colour.stroke_width(l.width))).drawn()?;
        if let Some(label) = &l.label {
            area.draw_text(label, &text, (left + 28, y - TICK_PX as i32 / 2)).drawn()?;
        }
    }
    Ok(())
}

/// Height of one legend entry \[px\].
const LEGEND_ROW_PX: u32 = TICK_PX + 6;

#[cfg(test)]
mod tests {
    use super::clip_to_band;

    #[test]
    fn a_polyline_is_cut_where_it_leaves_the_band_and_resumes_where_it_enters() {
        // In, up through the top, back in, straight through from below to above, out below.
        let pts = [(0.0, 1.0), (1.0, 3.0), (2.0, 1.0), (3.0, -1.0), (4.0, 5.0), (5.0, -3.0)];
        let pieces = clip_to_band(&pts, (0.0, 2.0));
        assert_eq!(pieces.len(), 4, "{pieces:?}");
        assert_eq!(pieces[0], vec![(0.0, 1.0), (0.5, 2.0)]);
        assert_eq!(pieces[1], vec![(1.5, 2.0), (2.0, 1.0), (2.5, 0.0)]);
        assert_eq!(pieces[2], vec![(3.0 + 1.0 / 6.0, 0.0), (3.5, 2.0)]);
        assert_eq!(pieces[3], vec![(4.375, 2.0), (4.625, 0.0)]);
        assert!(clip_to_band(&[(0.0, 5.0), (1.0, 6.0)], (0.0, 2.0)).is_empty());
    }
}
