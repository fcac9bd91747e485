//! The numbers pane, always on screen: the newest tick's values (live) or the cursor's (review)
//! with their units — positions in cm, the margin to x_max in mm (red when negative), the
//! command in N and as a share of its limit, the solver's status and times, and the worst x1
//! against x_max so far.

use ratatui::Frame;
use ratatui::layout::Rect;
use ratatui::style::Style;
use ratatui::text::{Line, Span};
use ratatui::widgets::{Block, Paragraph};

use super::theme;
use crate::control::QpStatus;
use crate::tui::app::{App, Mode};

/// The pane's rows, its border included.
pub const HEIGHT: u16 = 10;

/// `v` with `prec` decimals and a sign, or a dash when it is not a number.
fn num(v: f64, prec: usize) -> String {
    if v.is_finite() { format!("{v:+.prec$}") } else { "—".into() }
}

/// Like [`num`], unsigned (V, δ, w are never negative in the cases shown).
fn unum(v: f64, prec: usize) -> String {
    if v.is_finite() { format!("{v:.prec$}") } else { "—".into() }
}

fn label(s: &str) -> Span<'static> {
    Span::styled(s.to_string(), theme::LABEL)
}

pub(super) fn draw(f: &mut Frame, app: &App, area: Rect) {
    let title = match app.mode() {
        Mode::Live => " now ".to_string(),
        Mode::Review => format!(" at cursor {:.3} s ", app.cursor_s()),
    };
    let block = Block::bordered().title(title);
    let Some(p) = app.shown_point() else {
        f.render_widget(Paragraph::new("no data yet").block(block), area);
        return;
    };
    let tick = if app.mode() == Mode::Live { app.last_tick } else { None };
    // What the tick (live) or the recording at the cursor (review) says.
    let v1 = p.v1;
    let margin_mm = (p.x_max - p.x1) * 1000.0;
    let x1_true = p.x1_true;
    let margin_style = if margin_mm < 0.0 { theme::ALARM } else { theme::EMPHASIS };
    // The limit the command is measured against: the profile's bounds live, the recording's
    // in review.
    let (u_min, u_max) = match app.mode() {
        Mode::Live => (app.settings.u_min[0], app.settings.u_max[0]),
        Mode::Review => (p.u_min, p.u_max),
    };
    let limit = if p.u >= 0.0 { u_max } else { u_min };
    let share = if limit != 0.0 { 100.0 * p.u / limit } else { f64::NAN };
    let share_style = if share.abs() >= 99.5 { theme::WARNING } else { Style::new() };
    let status = match p.status {
        Some(QpStatus::Solved) => Span::raw("solved"),
        Some(QpStatus::Infeasible) => Span::styled("INFEASIBLE", theme::WARNING),
        Some(QpStatus::SolverFailed) => Span::styled("FAILED", theme::WARNING),
        Some(QpStatus::InvalidState) => Span::styled("INVALID", theme::WARNING),
        None => Span::raw("—"),
    };
    let us = |v: Option<f64>| v.filter(|v| v.is_finite()).map(|v| format!("{v:.0} µs")).unwrap_or_else(|| "—".into());
    let worst = match app.worst {
        Some(w) => {
            let m = w.margin_m() * 1000.0;
            let style = if m < 0.0 { theme::ALARM } else { Style::new() };
            let mut spans = vec![
                label("worst x1 "),
                Span::raw(format!("{} cm ", num(w.x1 * 100.0, 3))),
                Span::styled(format!("{} mm", num(m, 2)), style),
            ];
            // When it was, if the pane is wide enough.
            let at = format!(" @{:.1} s", w.t_s);
            let len: usize = spans.iter().map(|s| s.content.chars().count()).sum();
            if len + at.chars().count() <= area.width.saturating_sub(2) as usize {
                spans.push(label(&at));
            }
            spans
        }
        None => vec![label("worst x1 "), Span::raw("—")],
    };
    let lines = vec![
        Line::from(vec![
            label("x1    "),
            Span::styled(format!("{} cm", num(p.x1 * 100.0, 4)), theme::X1_TRACE),
            label("  v1 "),
            Span::raw(if v1.is_finite() { format!("{} m/s", num(v1, 4)) } else { "—".into() }),
        ]),
        Line::from(vec![
            label("x_max "),
            Span::styled(format!("{} cm", num(p.x_max * 100.0, 4)), theme::X_MAX_TRACE),
            label("  x_d "),
            Span::raw(format!("{} cm", num(p.x_d * 100.0, 3))),
        ]),
        // Two margins, never unlabelled: this one is of the plotted x1 — the true x1 where
        // the backend knows it (the simulator), else the estimate — and `h` below is the
        // controller's, always of the estimate.
        Line::from(vec![
            label("margin "),
            Span::styled(format!("{} mm", num(margin_mm, 3)), margin_style),
            label(if x1_true { " to x_max (true)" } else { " to x_max (est.)" }),
        ]),
        Line::from(vec![
            label("u     "),
            Span::styled(format!("{} N", num(p.u, 2)), theme::U_TRACE),
            Span::styled(format!("  {} % of {} N", unum(share, 0), num(limit, 0)), share_style),
        ]),
        Line::from(vec![
            label("δ     "),
            Span::raw(format!("{} V/s", unum(p.delta, 3))),
            label("  ĥ "),
            Span::raw(format!("{} cm", num(p.h * 100.0, 3))),
        ]),
        Line::from(vec![label("V     "), Span::raw(unum(p.v, 4)), label("  w "), Span::raw(unum(p.w, 4))]),
        Line::from(vec![
            label("QP "),
            status,
            label("  solve "),
            Span::raw(us(p.status.map(|_| p.solve_us))),
            label("  step "),
            Span::raw(us(tick.map(|t| t.latency_us))),
        ]),
        Line::from(worst),
    ];
    f.render_widget(Paragraph::new(lines).block(block), area);
}
