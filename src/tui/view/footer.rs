//! The footer: the keys of the current mode, after a tag while the plots are frozen, packed
//! onto as many lines as it is given at whole keys (a key is never cut), the most needed
//! first.

use ratatui::Frame;
use ratatui::layout::Rect;
use ratatui::text::{Line, Span};
use ratatui::widgets::Paragraph;

use super::theme;
use crate::tui::app::{App, Mode};

/// The keys, most needed first.
fn keys(mode: Mode) -> &'static [(&'static str, &'static str)] {
    match mode {
        Mode::Live => &[
            ("!", "E-STOP"),
            ("Space", "arm/disarm"),
            ("q", "quit"),
            ("?", "help"),
            ("R", "reset"),
            ("c", "controller"),
            ("↑↓", "select"),
            ("←→", "nudge"),
            ("Enter", "type"),
            ("h", "re-home"),
            ("p/P", "push ±20 N"),
            ("l", "log filter"),
            ("PgUp/PgDn", "log"),
            ("r", "rec"),
            ("f", "freeze"),
            ("+/-", "window"),
        ],
        Mode::Review => &[
            ("←→", "scrub"),
            ("?", "help"),
            ("q", "quit"),
            ("[ ]", "edit/crossing"),
            ("{ }", "event"),
            ("PgUp/PgDn", "jump"),
            ("Home/End", "ends"),
            ("e", "export"),
            ("f", "figure"),
            (", .", "tick"),
            ("s", "residuals"),
            ("l", "log filter"),
            ("+/-", "window"),
        ],
    }
}

/// The footer's lines for `width` columns, at most `max_lines` (the keys that do not fit are
/// left off whole; `?` shows them all).
pub(super) fn lines(app: &App, width: u16, max_lines: usize) -> Vec<Line<'static>> {
    let width = width as usize;
    let mut out: Vec<Line> = Vec::new();
    let mut line: Vec<Span> = Vec::new();
    let mut used = 0;
    if app.frozen {
        line.push(Span::styled(" [FROZEN] ", theme::WARNING));
        used = 10;
    }
    for (key, what) in keys(app.mode()) {
        let text_len = key.chars().count() + 1 + what.chars().count();
        let sep = if used == 0 { 0 } else { 2 };
        if used + sep + text_len > width {
            out.push(Line::from(std::mem::take(&mut line)));
            if out.len() == max_lines {
                return out;
            }
            used = 0;
        }
        if used > 0 {
            line.push(Span::raw("  "));
            used += 2;
        }
        line.push(Span::styled(key.to_string(), theme::EMPHASIS));
        line.push(Span::raw(format!(" {what}")));
        used += text_len;
    }
    if !line.is_empty() {
        out.push(Line::from(line));
    }
    out
}

pub(super) fn draw(f: &mut Frame, lines: Vec<Line<'static>>, area: Rect) {
    f.render_widget(Paragraph::new(lines), area);
}
