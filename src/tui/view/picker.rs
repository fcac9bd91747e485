//! The controller picker: an overlay listing every controller, the running one marked, the
//! highlighted one to switch to on Enter.

use ratatui::Frame;
use ratatui::layout::Rect;
use ratatui::style::Style;
use ratatui::widgets::{Block, Clear, List, ListItem};

use super::{centered, theme};
use crate::control::ControllerKind;
use crate::tui::app::App;

pub(super) fn draw(f: &mut Frame, app: &App, selected: usize, area: Rect) {
    let r = centered(area, 46, ControllerKind::ALL.len() as u16 + 2);
    f.render_widget(Clear, r);
    let items: Vec<ListItem> = ControllerKind::ALL
        .iter()
        .enumerate()
        .map(|(i, k)| {
            let mark = if *k == app.controller { "● " } else { "  " };
            let style = if i == selected { theme::SELECTED } else { Style::new() };
            ListItem::new(format!("{mark}{}", k.name())).style(style)
        })
        .collect();
    f.render_widget(List::new(items).block(Block::bordered().title(" controller (↑↓ Enter) ")), r);
}
