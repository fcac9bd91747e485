//! The help overlay: the keys of the current mode, one a line, with what each does.

use ratatui::Frame;
use ratatui::layout::Rect;
use ratatui::text::Line;
use ratatui::widgets::{Block, Clear, Paragraph};

use super::centered;
use crate::tui::app::{App, Mode};

pub(super) fn draw(f: &mut Frame, app: &App, area: Rect) {
    let r = centered(area, 64, 20);
    f.render_widget(Clear, r);
    let text = match app.mode {
        Mode::Live => vec![
            "!              E-STOP (zero command, latched) — works everywhere",
            "Esc            E-STOP, or closes the open dialog (never both)",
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
