//! The right pane: the five stacked time plots (positions, slack, command, V and h, the
//! Theorem-1 monitor), drawn from the per-column min/max of [`crate::tui::plot`], and in
//! review the cursor's column across them.

use ratatui::Frame;
use ratatui::layout::{Constraint, Layout, Rect};
use ratatui::style::Style;
use ratatui::symbols::Marker;
use ratatui::text::Span;
use ratatui::widgets::{Axis, Block, Chart, Dataset, GraphType};

use super::{plot_grid, theme};
use crate::tui::app::{App, Mode};
use crate::tui::plot::{CHANNELS, Decimated, Decimation};

/// Positions in cm on screen (x1, x2, x_max, x_d, h, the crossing marks), the rest in SI.
const SCALE: [f64; CHANNELS] = [100.0, 100.0, 100.0, 100.0, 1.0, 1.0, 1.0, 1.0, 1.0, 100.0, 1.0, 100.0];

pub(super) fn draw(f: &mut Frame, app: &App, area: Rect) {
    let areas = Layout::vertical([
        Constraint::Percentage(36),
        Constraint::Percentage(16),
        Constraint::Percentage(16),
        Constraint::Percentage(16),
        Constraint::Percentage(16),
    ])
    .split(area);
    let cols = area.width.saturating_sub(10).max(10) as usize;
    let grid = plot_grid(app, cols);
    let (t0, t1) = (grid.t0(), grid.t1);
    let plot = match app.decimation.try_borrow_mut() {
        Ok(mut cached) => cached.decimate(&app.series, &grid, SCALE),
        // Only a draw nested inside a draw could find it borrowed; it still gets a correct
        // (uncached) plot.
        Err(_) => Decimation::default().decimate(&app.series, &grid, SCALE),
    };
    let (points, positive) = (plot.points, plot.positive);
    let [x1, x2, xmax, xd, delta, u, umin, umax, v, h, w, crossed_x1] = plot.channels;
    let cross = crossed_x1.points;
    let mut x_sets = vec![
        trace("x_max", theme::X_MAX_TRACE, &xmax),
        trace("x_d", theme::X_D_TRACE, &xd),
        trace("x1", theme::X1_TRACE, &x1),
    ];
    if !x2.points.is_empty() {
        x_sets.push(trace("x2", theme::X2_TRACE, &x2));
    }
    let crossed = !cross.is_empty();
    if crossed {
        // Marks, not a line: a crossing of one tick must still show as a block.
        x_sets.push(
            Dataset::default()
                .name("x1 > x_max")
                .graph_type(GraphType::Scatter)
                .marker(Marker::Block)
                .style(theme::CROSSING)
                .data(&cross),
        );
    }
    let title = if crossed { " x [cm] — x_max CROSSED " } else { " x [cm] " };
    chart(f, areas[0], title, x_sets, [t0, t1], bounds(&[&x1, &xmax, &xd, &x2], 0.1), crossed);

    let share = if points > 0 { 100.0 * positive as f64 / points as f64 } else { 0.0 };
    let dset = vec![trace("δ", theme::DELTA_TRACE, &delta)];
    chart(
        f,
        areas[1],
        &format!(" slack δ — δ > 0 for {share:.0} % of the window "),
        dset,
        [t0, t1],
        bounds(&[&delta], 0.1),
        false,
    );

    let uset = vec![
        trace("u_min", theme::U_LIMIT_TRACE, &umin),
        trace("u_max", theme::U_LIMIT_TRACE, &umax),
        trace("u", theme::U_TRACE, &u),
    ];
    chart(f, areas[2], " u [N] ", uset, [t0, t1], bounds(&[&u, &umin, &umax], 0.05), false);

    let vset = vec![trace("V", theme::V_TRACE, &v), trace("h cm", theme::H_TRACE, &h)];
    chart(f, areas[3], " V and h [cm] ", vset, [t0, t1], bounds(&[&v, &h], 0.1), false);

    let wset = vec![trace("w", theme::W_TRACE, &w)];
    chart(f, areas[4], " Theorem-1 monitor w(t) ", wset, [t0, t1], bounds(&[&w], 0.1), false);

    if app.mode == Mode::Review && area.width > 12 {
        let frac = ((app.cursor_s - t0) / (t1 - t0)).clamp(0.0, 1.0);
        let x = area.x + 8 + ((area.width - 10) as f64 * frac) as u16;
        for y in area.y + 1..area.y + area.height.saturating_sub(1) {
            if let Some(cell) = f.buffer_mut().cell_mut((x, y)) {
                cell.set_bg(theme::CURSOR);
            }
        }
    }
}

/// One channel as a line of Braille dots.
fn trace<'a>(name: &'a str, style: Style, d: &'a Decimated) -> Dataset<'a> {
    Dataset::default().name(name).graph_type(GraphType::Line).marker(Marker::Braille).style(style).data(&d.points)
}

/// The y range that holds all of `d`, padded by `pad_frac` of its span (and never empty, so a
/// flat trace still gets an axis).
fn bounds(d: &[&Decimated], pad_frac: f64) -> [f64; 2] {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for x in d {
        lo = lo.min(x.min);
        hi = hi.max(x.max);
    }
    if !lo.is_finite() || !hi.is_finite() {
        return [-1.0, 1.0];
    }
    let pad = ((hi - lo) * pad_frac).max(1e-9 + hi.abs().max(lo.abs()) * 1e-3);
    [lo - pad, hi + pad]
}

fn chart(f: &mut Frame, area: Rect, title: &str, sets: Vec<Dataset>, x: [f64; 2], y: [f64; 2], alarm: bool) {
    let title_style = if alarm { theme::ALARM } else { Style::new() };
    let labels = |b: [f64; 2], prec: usize| {
        vec![Span::raw(format!("{:.*}", prec, b[0])), Span::raw(format!("{:.*}", prec, b[1]))]
    };
    let chart = Chart::new(sets)
        .block(Block::bordered().title(Span::styled(title.to_string(), title_style)))
        .x_axis(Axis::default().bounds(x).labels(labels(x, 1)))
        .y_axis(Axis::default().bounds(y).labels(labels(y, 2)))
        .legend_position(None);
    f.render_widget(chart, area);
}
