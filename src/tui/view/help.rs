//! The help overlay: the keys of the current mode, one a line, with what each does.

use ratatui::Frame;
use ratatui::layout::Rect;
use ratatui::text::Line;
use ratatui::widgets::{Block, Clear, Paragraph};

use super::centered;
use crate::tui::app::{App, Mode};

/// The overlay's lines; each fits the overlay's 70 columns inside its border.
pub(super) fn text(mode: Mode) -> &'static [&'static str] {
    match mode {
        Mode::Live => &[
            "!              E-STOP (zero command, latched) — works everywhere",
            "Esc            E-STOP, or closes the open dialog (never both)",
            "R              reset a latched e-stop (stays disarmed)",
            "Space          arm / disarm",
            "q              quit (asks first while armed): disarm, zero, finish",
            "c              choose the controller",
            "↑ ↓            select a parameter",
            "← →            nudge it by 1 % (Shift: 10 %)",
            "Enter          type a value in the unit shown (cm for x_d, x_max)",
            "u / U          undo the last edit / revert every value to the profile",
            "h              re-home: simulated carts back to 0 (disarmed only)",
            "p / P          push cart 1 by +20 N / −20 N for 0.2 s (simulator)",
            "S              restart the case's scripted pushes from now (simulator)",
            "l              event log filter: all, alarms, link, edits",
            "PgUp PgDn      scroll the event log; Home oldest, End newest",
            "r              pause / resume recording (not while armed)",
            "f              freeze the plots    + / -  window 2–60 s (wheel)",
            "click          select a parameter",
            "",
            "margin: x_max − x1 of the plotted x1, true on the simulator (true) or",
            "the estimate (est.); ĥ: the controller's barrier, on the estimate.",
            "A refused intent changes nothing: its reason stays until a key.",
        ],
        Mode::Review => &[
            "← →            move the cursor",
            "PgUp PgDn      jump a window",
            "[ ]            previous / next applied edit or x_max crossing",
            "{ }            previous / next event",
            "Home End       start / end of the recording",
            "e              export the visible window to CSV",
            "s              residual scatter r = ÿ − μ vs μ with the Δ bounds",
            "l              event log filter: all, alarms, link, edits",
            ", .            one recorded tick back / on",
            "f              the visible window as a figure (PNG and SVG)",
            "+ / -          window, 2 s to the whole recording (past 60 s an",
            "               overview of min/max per 0.1 s, ticks at the cursor)",
            "q              quit",
            "",
            "The table shows the values in force at the cursor.",
        ],
    }
}

pub(super) fn draw(f: &mut Frame, app: &App, area: Rect) {
    let lines = text(app.mode());
    let r = centered(area, 72, lines.len() as u16 + 2);
    f.render_widget(Clear, r);
    let lines: Vec<Line> = lines.iter().map(|l| Line::raw(*l)).collect();
    f.render_widget(Paragraph::new(lines).block(Block::bordered().title(" help — any key closes ")), r);
}
