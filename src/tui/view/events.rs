//! The event log under the plots: the newest events live; in review, the events around the
//! cursor with the nearest one highlighted.

use ratatui::Frame;
use ratatui::layout::Rect;
use ratatui::style::Style;
use ratatui::widgets::{Block, List, ListItem};

use super::theme;
use crate::tui::app::{App, Mode};
use crate::vocab::EventKind;

pub(super) fn draw(f: &mut Frame, app: &App, area: Rect) {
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
                EventKind::EStop | EventKind::TravelLimit | EventKind::Panic => theme::FAULT,
                EventKind::Refused | EventKind::WatchdogTrip | EventKind::Infeasible => theme::WARNING,
                _ => Style::new(),
            };
            let style = if Some(i) == near { style.add_modifier(theme::AT_CURSOR) } else { style };
            ListItem::new(format!("{:>8.3} s  {:?}: {}", e.t_s, e.kind, e.message)).style(style)
        })
        .collect();
    f.render_widget(List::new(items).block(Block::bordered().title(" events ")), area);
}
