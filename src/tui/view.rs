//! Rendering: a pure function from [`App`] to the frame. No logic beyond layout.

use ratatui::Frame;
use ratatui::layout::{Constraint, Layout, Rect};
use ratatui::style::{Color, Modifier, Style};
use ratatui::symbols::Marker;
use ratatui::text::{Line, Span};
use ratatui::widgets::{
    Axis, Block, Borders, Cell, Chart, Clear, Dataset, GraphType, List, ListItem, Paragraph, Row, Table, Wrap,
};

use super::app::{App, Mode, TABLE, display_unit};
use super::plot::{CHANNELS, Decimated, Decimation, Grid};
use crate::control::ControllerKind;
use crate::vocab::{LinkHealth, SafetyState};

pub const MIN_WIDTH: u16 = 80;
pub const MIN_HEIGHT: u16 = 24;

/// Where the parameter table's top border sits (for mouse clicks).
pub fn table_top(area: Rect) -> u16 {
    area.y + 3 + 1
}

pub fn draw(f: &mut Frame, app: &App) {
    let area = f.area();
    if area.width < MIN_WIDTH || area.height < MIN_HEIGHT {
        let msg = format!(
            "terminal too small: {}×{} (cartlab needs at least {MIN_WIDTH}×{MIN_HEIGHT})\n\n! or Esc: E-STOP    q: quit",
            area.width, area.height
        );
        f.render_widget(Paragraph::new(msg).style(Style::new().fg(Color::Yellow)), area);
        return;
    }
    let [header, body, events, footer] =
        Layout::vertical([Constraint::Length(3), Constraint::Min(12), Constraint::Length(6), Constraint::Length(1)])
            .areas(area);
    draw_header(f, app, header);
    let [left, right] = Layout::horizontal([Constraint::Length(36), Constraint::Min(40)]).areas(body);
    draw_left(f, app, left);
    draw_plots(f, app, right);
    draw_events(f, app, events);
    draw_footer(f, app, footer);
    if let Some(i) = app.picker {
        draw_picker(f, app, i, area);
    }
    if app.help {
        draw_help(f, app, area);
    }
}

fn safety_span(s: SafetyState) -> Span<'static> {
    let (text, style) = match s {
        SafetyState::Armed => (" ARMED ", Style::new().fg(Color::Black).bg(Color::Green)),
        SafetyState::Disarmed => (" DISARMED ", Style::new().fg(Color::Black).bg(Color::Gray)),
        SafetyState::EStop => (" E-STOP ", Style::new().fg(Color::White).bg(Color::Red)),
        SafetyState::Watchdog => (" NO LINK ", Style::new().fg(Color::Black).bg(Color::Yellow)),
    };
    Span::styled(text, style.add_modifier(Modifier::BOLD))
}

/// A bridge's link at a glance: up or down in colour, then what went wrong since the start
/// (bad frames, missed and late samples) and the link's round trip.
fn link_spans(l: &LinkHealth) -> Vec<Span<'static>> {
    let state = match (l.up, l.hello) {
        (false, _) => {
            Span::styled(" LINK DOWN ", Style::new().fg(Color::White).bg(Color::Red).add_modifier(Modifier::BOLD))
        }
        (true, false) => Span::styled(" no Hello ", Style::new().fg(Color::Black).bg(Color::Yellow)),
        (true, true) => Span::styled("link up", Style::new().fg(Color::Green)),
    };
    let trouble = l.bad_frames() + l.missed_samples + l.late_samples;
    let counts = format!(
        " rtt p99 {:.0} µs  bad {}  missed {}  late {}",
        l.rtt_p99_us,
        l.bad_frames(),
        l.missed_samples,
        l.late_samples
    );
    let style = if trouble > 0 { Style::new().fg(Color::Yellow) } else { Style::new() };
    vec![state, Span::styled(counts, style)]
}

fn draw_header(f: &mut Frame, app: &App, area: Rect) {
    let mut first = vec![
        if app.mode == Mode::Live {
            safety_span(app.safety)
        } else {
            Span::styled(" REVIEW ", Style::new().fg(Color::Black).bg(Color::Cyan))
        },
        Span::raw("  "),
        Span::styled(app.controller.name(), Style::new().add_modifier(Modifier::BOLD)),
        Span::raw(format!("   {}", app.header.backend)),
    ];
    if let Some(l) = app.stats.as_ref().and_then(|s| s.link) {
        first.push(Span::raw("   "));
        first.extend(link_spans(&l));
    }
    let stats = match &app.stats {
        // A bridge owns the period: what the console owes it is a quick answer to each sample.
        Some(s) if s.link.is_some() => format!(
            "{:.0} Hz (bridge)   turnaround p99 {:.0} µs   solve p99 {:.0} µs   infeasible {}",
            app.header.rate_hz, s.latency_p99_us, s.solve_p99_us, s.infeasible_ticks
        ),
        Some(s) => format!(
            "{:.0} Hz   period err p99 {:.0} µs   solve p99 {:.0} µs   missed {}   infeasible {}",
            app.header.rate_hz, s.period_error_p99_us, s.solve_p99_us, s.missed_deadlines, s.infeasible_ticks
        ),
        None => format!("{:.0} Hz", app.header.rate_hz),
    };
    let rec = match (&app.header.recording, app.recording_on) {
        (Some(p), true) => format!("   ● REC {p} ({:.1} MB)", app.header.recording_bytes as f64 / 1e6),
        (Some(p), false) => format!("   ‖ paused {p}"),
        (None, _) => "   not recording".into(),
    };
    let lines =
        vec![Line::from(first), Line::from(vec![Span::raw(stats), Span::styled(rec, Style::new().fg(Color::Red))])];
    f.render_widget(Paragraph::new(lines).block(Block::new().borders(Borders::BOTTOM)), area);
}

fn draw_left(f: &mut Frame, app: &App, area: Rect) {
    let [table_area, status_area] =
        Layout::vertical([Constraint::Length(TABLE.len() as u16 + 3), Constraint::Min(1)]).areas(area);
    let rows = TABLE.iter().enumerate().map(|(i, p)| {
        let value = match (i == app.selected, &app.edit) {
            (true, Some(buf)) => format!("{buf}▏"),
            _ => app.display_value(*p).map(|v| format!("{v:.4}")).unwrap_or_else(|| "—".into()),
        };
        let style = if i == app.selected { Style::new().fg(Color::Black).bg(Color::Cyan) } else { Style::new() };
        Row::new(vec![Cell::from(p.name()), Cell::from(value), Cell::from(display_unit(*p))]).style(style)
    });
    let title = if app.mode == Mode::Live { " parameters (↑↓ ←→ Enter) " } else { " at cursor " };
    let table = Table::new(rows, [Constraint::Length(13), Constraint::Length(12), Constraint::Length(6)])
        .header(Row::new(vec!["param", "value", "unit"]).style(Style::new().add_modifier(Modifier::BOLD)))
        .block(Block::bordered().title(title));
    f.render_widget(table, table_area);
    let mut lines = Vec::new();
    if let Some(s) = &app.status {
        lines.push(Line::styled(s.clone(), Style::new().fg(Color::Red).add_modifier(Modifier::BOLD)));
    }
    if app.mode == Mode::Review
        && let Some(p) = cursor_point(app)
    {
        lines.push(Line::raw(format!("t {:.3} s  {}", p.t_s, p.controller.map(|k| k.name()).unwrap_or("?"))));
        lines.push(Line::raw(format!("x1 {:.4} cm  x_max {:.4} cm", p.x1 * 100.0, p.x_max * 100.0)));
        lines.push(Line::raw(format!("x_d {:.4} cm  δ {:.3}", p.x_d * 100.0, p.delta)));
        lines.push(Line::raw(format!("u {:.2} N  w {:.3}", p.u, p.w)));
    }
    f.render_widget(
        Paragraph::new(lines).wrap(Wrap { trim: true }).block(Block::bordered().title(" status ")),
        status_area,
    );
}

fn cursor_point(app: &App) -> Option<&super::app::Point> {
    let i = app.series.partition_point(|p| p.t_s < app.cursor_s);
    app.series.get(i.min(app.series.len().saturating_sub(1)))
}

/// The time window: the last `window_s` live, centred on the cursor in review. The live plots
/// show [`plot_grid`]'s window, this one's end rounded up to a whole column.
pub fn time_window(app: &App) -> (f64, f64) {
    match app.mode {
        Mode::Live => {
            let t1 = app.t_end().max(app.window_s);
            (t1 - app.window_s, t1)
        }
        Mode::Review => {
            let t0 = (app.cursor_s - app.window_s / 2.0).max(app.series.front().map(|p| p.t_s).unwrap_or(0.0));
            (t0, t0 + app.window_s)
        }
    }
}

/// The plots' columns: live, on a grid fixed in time so the columns already drawn can be
/// kept; in review, exactly [`time_window`], centred on the cursor as before (a moving cursor
/// reads its window afresh, a still one reuses all of it).
pub fn plot_grid(app: &App, columns: usize) -> Grid {
    match app.mode {
        Mode::Live => Grid::live(app.t_end(), app.window_s, columns),
        Mode::Review => Grid::anchored(time_window(app).0, app.window_s, columns),
    }
}

/// Positions in cm on screen (x1, x2, x_max, x_d, h, the crossing marks), the rest in SI.
const SCALE: [f64; CHANNELS] = [100.0, 100.0, 100.0, 100.0, 1.0, 1.0, 1.0, 1.0, 1.0, 100.0, 1.0, 100.0];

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

fn draw_plots(f: &mut Frame, app: &App, area: Rect) {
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
        Dataset::default()
            .name("x_max")
            .graph_type(GraphType::Line)
            .marker(Marker::Braille)
            .style(Style::new().fg(Color::Red))
            .data(&xmax.points),
        Dataset::default()
            .name("x_d")
            .graph_type(GraphType::Line)
            .marker(Marker::Braille)
            .style(Style::new().fg(Color::DarkGray))
            .data(&xd.points),
        Dataset::default()
            .name("x1")
            .graph_type(GraphType::Line)
            .marker(Marker::Braille)
            .style(Style::new().fg(Color::Cyan))
            .data(&x1.points),
    ];
    if !x2.points.is_empty() {
        x_sets.push(
            Dataset::default()
                .name("x2")
                .graph_type(GraphType::Line)
                .marker(Marker::Braille)
                .style(Style::new().fg(Color::Blue))
                .data(&x2.points),
        );
    }
    let crossed = !cross.is_empty();
    if crossed {
        x_sets.push(
            Dataset::default()
                .name("x1 > x_max")
                .graph_type(GraphType::Scatter)
                .marker(Marker::Block)
                .style(Style::new().fg(Color::LightRed))
                .data(&cross),
        );
    }
    let title = if crossed { " x [cm] — x_max CROSSED " } else { " x [cm] " };
    chart(f, areas[0], title, x_sets, [t0, t1], bounds(&[&x1, &xmax, &xd, &x2], 0.1), crossed);

    let share = if points > 0 { 100.0 * positive as f64 / points as f64 } else { 0.0 };
    let dset = vec![
        Dataset::default()
            .name("δ")
            .graph_type(GraphType::Line)
            .marker(Marker::Braille)
            .style(Style::new().fg(Color::Yellow))
            .data(&delta.points),
    ];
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
        Dataset::default()
            .name("u_min")
            .graph_type(GraphType::Line)
            .marker(Marker::Braille)
            .style(Style::new().fg(Color::DarkGray))
            .data(&umin.points),
        Dataset::default()
            .name("u_max")
            .graph_type(GraphType::Line)
            .marker(Marker::Braille)
            .style(Style::new().fg(Color::DarkGray))
            .data(&umax.points),
        Dataset::default()
            .name("u")
            .graph_type(GraphType::Line)
            .marker(Marker::Braille)
            .style(Style::new().fg(Color::Green))
            .data(&u.points),
    ];
    chart(f, areas[2], " u [N] ", uset, [t0, t1], bounds(&[&u, &umin, &umax], 0.05), false);

    let vset = vec![
        Dataset::default()
            .name("V")
            .graph_type(GraphType::Line)
            .marker(Marker::Braille)
            .style(Style::new().fg(Color::Magenta))
            .data(&v.points),
        Dataset::default()
            .name("h cm")
            .graph_type(GraphType::Line)
            .marker(Marker::Braille)
            .style(Style::new().fg(Color::White))
            .data(&h.points),
    ];
    chart(f, areas[3], " V and h [cm] ", vset, [t0, t1], bounds(&[&v, &h], 0.1), false);

    let wset = vec![
        Dataset::default()
            .name("w")
            .graph_type(GraphType::Line)
            .marker(Marker::Braille)
            .style(Style::new().fg(Color::LightBlue))
            .data(&w.points),
    ];
    chart(f, areas[4], " Theorem-1 monitor w(t) ", wset, [t0, t1], bounds(&[&w], 0.1), false);

    if app.mode == Mode::Review && area.width > 12 {
        let frac = ((app.cursor_s - t0) / (t1 - t0)).clamp(0.0, 1.0);
        let x = area.x + 8 + ((area.width - 10) as f64 * frac) as u16;
        for y in area.y + 1..area.y + area.height.saturating_sub(1) {
            if let Some(cell) = f.buffer_mut().cell_mut((x, y)) {
                cell.set_bg(Color::DarkGray);
            }
        }
    }
}

fn chart(f: &mut Frame, area: Rect, title: &str, sets: Vec<Dataset>, x: [f64; 2], y: [f64; 2], alarm: bool) {
    let title_style =
        if alarm { Style::new().fg(Color::White).bg(Color::Red).add_modifier(Modifier::BOLD) } else { Style::new() };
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

fn draw_events(f: &mut Frame, app: &App, area: Rect) {
    let n = area.height.saturating_sub(2) as usize;
    let near = if app.mode == Mode::Review {
        app.events
            .iter()
            .enumerate()
            .min_by(|a, b| (a.1.t_s - app.cursor_s).abs().total_cmp(&(b.1.t_s - app.cursor_s).abs()))
            .map(|(i, _)| i)
    } else {
        None
    };
    let skip = match near {
        Some(i) => i.saturating_sub(n / 2),
        None => app.events.len().saturating_sub(n),
    };
    let items: Vec<ListItem> = app
        .events
        .iter()
        .enumerate()
        .skip(skip)
        .take(n)
        .map(|(i, e)| {
            let style = match e.kind {
                crate::vocab::EventKind::EStop
                | crate::vocab::EventKind::TravelLimit
                | crate::vocab::EventKind::Panic => Style::new().fg(Color::Red),
                crate::vocab::EventKind::Refused
                | crate::vocab::EventKind::WatchdogTrip
                | crate::vocab::EventKind::Infeasible => Style::new().fg(Color::Yellow),
                _ => Style::new(),
            };
            let style = if Some(i) == near { style.add_modifier(Modifier::REVERSED) } else { style };
            ListItem::new(format!("{:>8.3} s  {:?}: {}", e.t_s, e.kind, e.message)).style(style)
        })
        .collect();
    f.render_widget(List::new(items).block(Block::bordered().title(" events ")), area);
}

fn draw_footer(f: &mut Frame, app: &App, area: Rect) {
    let keys = match app.mode {
        Mode::Live => {
            "Space arm/disarm  ! E-STOP  R reset  c controller  ↑↓ select  ←→ nudge (⇧×10)  Enter type  r rec  f freeze  +/- window  ? help  q quit"
        }
        Mode::Review => {
            "←→ scrub  PgUp/PgDn jump  [ ] events  Home/End  e export window  f freeze  +/- window  ? help  q quit"
        }
    };
    let frozen = if app.frozen { " [FROZEN] " } else { "" };
    f.render_widget(
        Paragraph::new(Line::from(vec![Span::styled(frozen, Style::new().fg(Color::Yellow)), Span::raw(keys)])),
        area,
    );
}

fn centered(area: Rect, w: u16, h: u16) -> Rect {
    let w = w.min(area.width);
    let h = h.min(area.height);
    Rect { x: area.x + (area.width - w) / 2, y: area.y + (area.height - h) / 2, width: w, height: h }
}

fn draw_picker(f: &mut Frame, app: &App, selected: usize, area: Rect) {
    let r = centered(area, 46, ControllerKind::ALL.len() as u16 + 2);
    f.render_widget(Clear, r);
    let items: Vec<ListItem> = ControllerKind::ALL
        .iter()
        .enumerate()
        .map(|(i, k)| {
            let mark = if *k == app.controller { "● " } else { "  " };
            let style = if i == selected { Style::new().fg(Color::Black).bg(Color::Cyan) } else { Style::new() };
            ListItem::new(format!("{mark}{}", k.name())).style(style)
        })
        .collect();
    f.render_widget(List::new(items).block(Block::bordered().title(" controller (↑↓ Enter) ")), r);
}

fn draw_help(f: &mut Frame, app: &App, area: Rect) {
    let r = centered(area, 64, 20);
    f.render_widget(Clear, r);
    let text = match app.mode {
        Mode::Live => vec![
            "!  or Esc      E-STOP (zero command, latched) — works everywhere",
            "R              reset a latched e-stop (stays disarmed)",
            "Space          arm / disarm",
            "c              choose the controller",
            "↑ ↓            select a parameter",
            "← →            nudge it by 1 % (Shift: 10 %)",
            "Enter          type a value (cm for x_d, x_max); Esc cancels",
            "r              pause / resume recording",
            "f              freeze the plots",
            "+ / -          time window 2–60 s (mouse wheel too)",
            "click          select a parameter",
            "q              quit: disarm, zero, finish the recording",
            "",
            "A refused edit keeps the old value; the reason is shown in red.",
        ],
        Mode::Review => vec![
            "← →            move the cursor",
            "PgUp PgDn      jump a window",
            "[ ]            previous / next event",
            "Home End       start / end of the recording",
            "e              export the visible window to CSV",
            "f              freeze    + / -  window    q  quit",
        ],
    };
    let lines: Vec<Line> = text.into_iter().map(Line::raw).collect();
    f.render_widget(Paragraph::new(lines).block(Block::bordered().title(" help — any key closes ")), r);
}
