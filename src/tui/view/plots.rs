//! The right pane: the stacked time plots, laid out by priority (`layout`): positions with
//! x_max first, then the slack δ, the command u with its bounds, V on its own scale, the
//! Theorem-1 monitor w and the barrier h. Drawn from the per-column min/max of
//! [`crate::tui::plot`]; in review, the cursor's column across them. Each title carries its
//! unit and a legend in the traces' colours; the time axis (s) is on the bottom borders; with
//! no data arriving (live) every title says STALE.

use ratatui::Frame;
use ratatui::layout::Rect;
use ratatui::style::Style;
use ratatui::symbols::Marker;
use ratatui::text::{Line, Span};
use ratatui::widgets::{Axis, Block, Chart, Dataset, GraphType};

use super::{plot_grid, theme};
use crate::tui::app::{App, Mode, STALE_AFTER};
use crate::tui::decimation::{CHANNELS, Decimated, Decimation};

/// Positions in cm on screen (x1, x2, x_max, x_d, h, the crossing marks), the rest in SI.
const SCALE: [f64; CHANNELS] = [100.0, 100.0, 100.0, 100.0, 1.0, 1.0, 1.0, 1.0, 1.0, 100.0, 1.0, 100.0];

/// Width of the y labels: fixed, so every panel's graph starts in the same column (the
/// review cursor is one column across all of them).
const Y_LABEL: usize = 7;

/// The panels, most needed first.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Panel {
    X,
    Delta,
    U,
    V,
    W,
    H,
}

/// (panel, least rows, preferred rows) in priority order. δ and u prefer 4 rows of plot
/// inside their borders.
const PANELS: [(Panel, u16, u16); 6] =
    [(Panel::X, 8, 10), (Panel::Delta, 5, 6), (Panel::U, 5, 6), (Panel::V, 4, 4), (Panel::W, 4, 4), (Panel::H, 4, 4)];

/// The rows of each panel in `height` rows: panels are taken in priority order while their
/// least rows fit (the rest are hidden), then δ, u and x grow to their preferred heights,
/// then x takes half of what is left and the others share the rest.
pub(super) fn layout(height: u16) -> Vec<(Panel, u16)> {
    let mut shown: Vec<(Panel, u16, u16)> = Vec::new();
    let mut used = 0;
    for (p, min, pref) in PANELS {
        if used + min > height {
            break;
        }
        used += min;
        shown.push((p, min, pref));
    }
    let mut spare = height - used;
    for i in [1, 2, 0] {
        if let Some((_, rows, pref)) = shown.get_mut(i) {
            let grow = (*pref - *rows).min(spare);
            *rows += grow;
            spare -= grow;
        }
    }
    if let Some(x) = shown.first_mut() {
        let half = spare.div_ceil(2);
        x.1 += half;
        spare -= half;
    }
    let n = shown.len().saturating_sub(1).max(1);
    let mut k = 0;
    while spare > 0 && shown.len() > 1 {
        shown[1 + k % n].1 += 1;
        spare -= 1;
        k += 1;
    }
    if spare > 0
        && let Some(x) = shown.first_mut()
    {
        x.1 += spare;
    }
    shown.into_iter().map(|(p, rows, _)| (p, rows)).collect()
}

pub(super) fn draw(f: &mut Frame, app: &App, area: Rect) {
    let cols = area.width.saturating_sub(2 + Y_LABEL as u16 + 1).max(10) as usize;
    let grid = plot_grid(app, cols);
    let (t0, t1) = (grid.t0(), grid.t1);
    let plot = match app.decimation.try_borrow_mut() {
        Ok(mut cached) => cached.decimate(&app.series, &grid, SCALE),
        // Only a draw nested inside a draw could find it borrowed; it still gets a correct
        // (uncached) plot.
        Err(_) => Decimation::default().decimate(&app.series, &grid, SCALE),
    };
    let (points, positive) = (plot.points, plot.positive);
    let [x1, x2, xmax, xd, delta, u, umin, umax, v, h, w, crossed_x1] = &plot.channels;
    let stale = app.stale_for().map(|d| match d > STALE_AFTER {
        true => format!(" STALE (no data for {:.1} s) ", d.as_secs_f64()),
        // The watchdog's word, before the console has waited long itself.
        false => " STALE (watchdog: no samples) ".to_string(),
    });
    let panels = layout(area.height);
    let last = panels.len().saturating_sub(1);
    let mut y = area.y;
    for (i, (panel, rows)) in panels.iter().enumerate() {
        let r = Rect { x: area.x, y, width: area.width, height: *rows };
        y += rows;
        let mut title: Vec<Span> = Vec::new();
        if let Some(s) = &stale {
            title.push(Span::styled(s.clone(), theme::ALARM));
        }
        // The time axis on the x plot's and the bottom plot's lower border.
        let time_axis = i == 0 || i == last;
        match panel {
            Panel::X => {
                let mut sets = vec![
                    trace("x_max", theme::X_MAX_TRACE, xmax),
                    trace("x_d", theme::X_D_TRACE, xd),
                    trace("x1", theme::X1_TRACE, x1),
                ];
                let has_x2 = !x2.points.is_empty();
                if has_x2 {
                    sets.push(trace("x2", theme::X2_TRACE, x2));
                }
                let crossed = !crossed_x1.points.is_empty();
                if crossed {
                    // Marks, not a line: a crossing of one tick must still show as a block.
                    sets.push(
                        Dataset::default()
                            .name("x1 > x_max")
                            .graph_type(GraphType::Scatter)
                            .marker(Marker::Block)
                            .style(theme::CROSSING)
                            .data(&crossed_x1.points),
                    );
                    title.push(Span::styled(" x [cm] — x_max CROSSED ", theme::ALARM));
                } else {
                    title.push(Span::raw(" x [cm] "));
                }
                title.extend(legend(&[
                    ("x1", theme::X1_TRACE),
                    ("x_max", theme::X_MAX_TRACE),
                    ("x_d", theme::X_D_TRACE),
                ]));
                if has_x2 {
                    title.extend(legend(&[("x2", theme::X2_TRACE)]));
                }
                if app.is_overview() {
                    title.push(Span::styled(" overview: min/max per 0.1 s, ticks at the cursor ", theme::STATUS));
                }
                chart(f, r, title, sets, [t0, t1], bounds(&[x1, xmax, xd, x2], 0.1), time_axis);
            }
            Panel::Delta => {
                let share = if points > 0 { 100.0 * positive as f64 / points as f64 } else { 0.0 };
                title.push(Span::raw(format!(" slack δ [V/s]  δ>0 {share:.0} % of window ")));
                let sets = vec![trace("δ", theme::DELTA_TRACE, delta)];
                chart(f, r, title, sets, [t0, t1], bounds(&[delta], 0.1), time_axis);
            }
            Panel::U => {
                title.push(Span::raw(" u [N] "));
                title.extend(legend(&[("u", theme::U_TRACE), ("u_min/u_max", theme::U_LIMIT_TRACE)]));
                let sets = vec![
                    trace("u_min", theme::U_LIMIT_TRACE, umin),
                    trace("u_max", theme::U_LIMIT_TRACE, umax),
                    trace("u", theme::U_TRACE, u),
                ];
                chart(f, r, title, sets, [t0, t1], bounds(&[u, umin, umax], 0.05), time_axis);
            }
            Panel::V => {
                title.push(Span::raw(" V — CLF value (own scale) "));
                chart(f, r, title, vec![trace("V", theme::V_TRACE, v)], [t0, t1], bounds(&[v], 0.1), time_axis);
            }
            Panel::W => {
                title.push(Span::raw(" Theorem-1 monitor w(t) [1] "));
                chart(f, r, title, vec![trace("w", theme::W_TRACE, w)], [t0, t1], bounds(&[w], 0.1), time_axis);
            }
            Panel::H => {
                title.push(Span::raw(" barrier h = x_max − x1 [cm] "));
                chart(f, r, title, vec![trace("h", theme::H_TRACE, h)], [t0, t1], bounds(&[h], 0.1), time_axis);
            }
        }
    }

    if app.mode() == Mode::Review && area.width > 12 {
        let frac = ((app.cursor_s() - t0) / (t1 - t0)).clamp(0.0, 1.0);
        let left = area.x + 1 + Y_LABEL as u16 + 1;
        let width = area.width.saturating_sub(2 + Y_LABEL as u16 + 1).max(1);
        let x = left + ((width - 1) as f64 * frac) as u16;
        for y in area.y + 1..area.y + area.height.saturating_sub(1) {
            if let Some(cell) = f.buffer_mut().cell_mut((x, y)) {
                cell.set_bg(theme::CURSOR);
            }
        }
    }
}

/// `━name` in each trace's colour, for a title.
fn legend(items: &[(&str, Style)]) -> Vec<Span<'static>> {
    items.iter().flat_map(|(name, style)| [Span::styled(format!("━{name}"), *style), Span::raw(" ")]).collect()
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

/// The axis bounds in [`Y_LABEL`] columns each, with enough decimals to tell them apart
/// (up to 4), or in exponent form when they would not fit.
fn y_labels(y: [f64; 2]) -> Vec<Span<'static>> {
    let span = (y[1] - y[0]).abs();
    let prec = if span > 0.0 { (1.0 - span.log10()).ceil().clamp(1.0, 4.0) as usize } else { 2 };
    y.iter()
        .map(|v| {
            let s = format!("{v:.prec$}");
            let s = if s.chars().count() > Y_LABEL { format!("{v:.1e}") } else { s };
            Span::raw(format!("{s:>Y_LABEL$}"))
        })
        .collect()
}

fn chart(f: &mut Frame, area: Rect, title: Vec<Span>, sets: Vec<Dataset>, x: [f64; 2], y: [f64; 2], time_axis: bool) {
    let mut block = Block::bordered().title(Line::from(title));
    if time_axis {
        block = block
            .title_bottom(Line::from(format!(" {:.1} s ", x[0])).left_aligned())
            .title_bottom(Line::from(" t [s] ").centered())
            .title_bottom(Line::from(format!(" {:.1} s ", x[1])).right_aligned());
    }
    let chart = Chart::new(sets)
        .block(block)
        .x_axis(Axis::default().bounds(x))
        .y_axis(Axis::default().bounds(y).labels(y_labels(y)))
        .legend_position(None);
    f.render_widget(chart, area);
}
