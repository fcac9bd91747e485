//! The parameter table (live: the values to edit; review: the values in force at the
//! cursor). On a short screen it shows the rows around the selected one.

use ratatui::Frame;
use ratatui::layout::{Constraint, Rect};
use ratatui::style::Style;
use ratatui::widgets::{Block, Cell, Row, Table};

use super::theme;
use crate::tui::app::{App, Mode, TABLE, display_unit};

pub(super) fn draw(f: &mut Frame, app: &App, area: Rect) {
    let shown = (area.height.saturating_sub(3) as usize).min(TABLE.len());
    let offset = if shown == 0 { 0 } else { app.selected.saturating_sub(shown - 1) };
    app.table_view.set((area.y + 1, offset, shown));
    let rows = TABLE.iter().enumerate().skip(offset).take(shown).map(|(i, p)| {
        let value = match (i == app.selected, app.edit_buffer()) {
            (true, Some(buf)) => format!("{buf}▏"),
            _ => app.table_value(*p).map(|v| format!("{v:.4}")).unwrap_or_else(|| "—".into()),
        };
        let style = if i == app.selected { theme::SELECTED } else { Style::new() };
        Row::new(vec![Cell::from(p.name()), Cell::from(value), Cell::from(display_unit(*p))]).style(style)
    });
    let more = if shown < TABLE.len() { format!(" {}/{}", app.selected + 1, TABLE.len()) } else { String::new() };
    let title = match app.mode() {
        Mode::Live => format!(" parameters (↑↓ ←→ Enter){more} "),
        Mode::Review => format!(" in force at cursor{more} "),
    };
    let table = Table::new(rows, [Constraint::Length(13), Constraint::Length(12), Constraint::Length(6)])
        .header(Row::new(vec!["param", "value", "unit"]).style(theme::EMPHASIS))
        .block(Block::bordered().title(title));
    f.render_widget(table, area);
}
