//! The left pane: the parameter table (live: the values to edit; review: the values at the
//! cursor) and, under it, the status box (the last refusal or notice, and in review the
//! sample at the cursor).

use ratatui::Frame;
use ratatui::layout::{Constraint, Layout, Rect};
use ratatui::style::Style;
use ratatui::text::Line;
use ratatui::widgets::{Block, Cell, Paragraph, Row, Table, Wrap};

use super::theme;
use crate::tui::app::{App, Mode, TABLE, display_unit};
use crate::tui::plot::Point;

pub(super) fn draw(f: &mut Frame, app: &App, area: Rect) {
    let [table_area, status_area] =
        Layout::vertical([Constraint::Length(TABLE.len() as u16 + 3), Constraint::Min(1)]).areas(area);
    let rows = TABLE.iter().enumerate().map(|(i, p)| {
        let value = match (i == app.selected, &app.edit) {
            (true, Some(buf)) => format!("{buf}▏"),
            _ => app.display_value(*p).map(|v| format!("{v:.4}")).unwrap_or_else(|| "—".into()),
        };
        let style = if i == app.selected { theme::SELECTED } else { Style::new() };
        Row::new(vec![Cell::from(p.name()), Cell::from(value), Cell::from(display_unit(*p))]).style(style)
    });
    let title = if app.mode == Mode::Live { " parameters (↑↓ ←→ Enter) " } else { " at cursor " };
    let table = Table::new(rows, [Constraint::Length(13), Constraint::Length(12), Constraint::Length(6)])
        .header(Row::new(vec!["param", "value", "unit"]).style(theme::EMPHASIS))
        .block(Block::bordered().title(title));
    f.render_widget(table, table_area);
    let mut lines = Vec::new();
    if let Some(s) = &app.status {
        lines.push(Line::styled(s.clone(), theme::STATUS));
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

/// The first sample at or after the cursor (the last one past the end).
fn cursor_point(app: &App) -> Option<&Point> {
    let i = app.series.partition_point(|p| p.t_s < app.cursor_s);
    app.series.get(i.min(app.series.len().saturating_sub(1)))
}
