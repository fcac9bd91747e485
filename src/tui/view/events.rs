//! The event log: events and applied edits, filtered (`l`) and with runs of alike entries
//! coalesced (`App::log_lines`). Live, the newest lines, or older ones scrolled to with
//! PgUp/PgDn/Home/End; in review, the lines around the cursor with the nearest one
//! highlighted.

use ratatui::Frame;
use ratatui::layout::Rect;
use ratatui::style::Style;
use ratatui::widgets::{Block, List, ListItem};

use super::theme;
use crate::tui::app::{App, LogFilter, Mode};
use crate::vocab::EventKind;

pub(super) fn draw(f: &mut Frame, app: &App, area: Rect) {
    let n = area.height.saturating_sub(2) as usize;
    let width = area.width.saturating_sub(2) as usize;
    let lines = app.log_lines();
    let near = if app.mode() == Mode::Review {
        lines
            .iter()
            .enumerate()
            .min_by(|a, b| (a.1.t_s - app.cursor_s()).abs().total_cmp(&(b.1.t_s - app.cursor_s()).abs()))
            .map(|(i, _)| i)
    } else {
        None
    };
    let scroll = app.log_scroll.min(lines.len());
    let skip = match near {
        Some(i) => i.saturating_sub(n / 2),
        None => lines.len().saturating_sub(scroll).saturating_sub(n),
    };
    let items: Vec<ListItem> = lines
        .iter()
        .enumerate()
        .skip(skip)
        .take(n)
        .map(|(i, l)| {
            let style = match l.kind {
                None => theme::EDIT,
                Some(
                    EventKind::EStop
                    | EventKind::TravelLimit
                    | EventKind::Panic
                    | EventKind::RecorderFailed
                    | EventKind::BridgeAlarm
                    | EventKind::LinkDown,
                ) => theme::FAULT,
                Some(
                    EventKind::Refused
                    | EventKind::WatchdogTrip
                    | EventKind::Infeasible
                    | EventKind::Stall
                    | EventKind::BridgeBraking
                    | EventKind::RecorderDropped,
                ) => theme::WARNING,
                _ => Style::new(),
            };
            let style = if Some(i) == near { style.add_modifier(theme::AT_CURSOR) } else { style };
            ListItem::new(ellipsised(format!("{:>8.3} s  {}", l.t_s, l.text()), width)).style(style)
        })
        .collect();
    let filter = match app.log_filter {
        LogFilter::All => String::new(),
        other => format!(" [{}]", other.name()),
    };
    let position = if app.mode() == Mode::Live && scroll > 0 {
        format!(" — {scroll} newer below, End follows")
    } else {
        String::new()
    };
    let title = format!(" events{filter}{position} (l filter, PgUp/PgDn) ");
    f.render_widget(List::new(items).block(Block::bordered().title(title)), area);
}

/// `text` cut to `width` columns with a `…` where it was cut, never silently (the full line
/// is in `cartlab info` and the recording's `/events`).
fn ellipsised(text: String, width: usize) -> String {
    if text.chars().count() <= width || width == 0 {
        return text;
    }
    let mut cut: String = text.chars().take(width - 1).collect();
    cut.push('…');
    cut
}
