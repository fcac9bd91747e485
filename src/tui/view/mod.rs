//! Rendering: a pure function from [`App`] to the frame. No logic beyond layout.
//!
//! This file owns the screen's layout and the public entry points (the frame, the plots' time
//! window, where the parameter table sits for the mouse); each panel draws itself in its own
//! file, with the styles of `theme`.
//!
//! The layout goes by priority, not fixed fractions: the header, the status line and the
//! footer always; on the left the numbers pane (always) over the parameter table (what is
//! left, scrolled to the selected row); on the right the plots (`plots::layout`: x against
//! x_max first, then δ, u, V, w, h as rows allow); the event log under both only on screens
//! tall enough for it.

mod confirm;
mod events;
mod footer;
mod header;
mod help;
mod numbers;
mod params;
mod picker;
mod plots;
mod quit;
pub mod scatter;
mod theme;

use ratatui::Frame;
use ratatui::layout::{Constraint, Layout, Rect};
use ratatui::text::Line;
use ratatui::widgets::{Paragraph, Wrap};

use crate::tui::app::{App, Dialog, Mode, Review};
use crate::tui::decimation::Grid;

/// Narrowest terminal the console draws in, in columns; a smaller one gets only a "too small" note.
pub const MIN_WIDTH: u16 = 80;
/// Lowest terminal the console draws in, in rows; a smaller one gets only a "too small" note.
pub const MIN_HEIGHT: u16 = 24;

/// The header's rows. Shared by the layout and [`table_top`], so a click lands where the
/// table is drawn.
const HEADER_HEIGHT: u16 = 3;

/// Where the parameter table's header row sits (for mouse clicks; the table also records
/// where it was drawn in `App::table_view`).
pub fn table_top(area: Rect) -> u16 {
    area.y + HEADER_HEIGHT + numbers::HEIGHT + 1
}

/// Rows of the event log for a screen `height` rows tall: at least three lines inside its
/// border even at the smallest screen (issue 26: at 80×24 the log had vanished).
fn events_height(height: u16) -> u16 {
    match height {
        0..48 => 5,
        _ => 8,
    }
}

/// The left column's width.
fn left_width(width: u16) -> u16 {
    if width >= 120 { 40 } else { 36 }
}

/// Draws the whole console for `app`: header, numbers, table, plots (or the scatter), log, status line, footer
/// and any open dialog; below `MIN_WIDTH`×`MIN_HEIGHT` only a note that the terminal is too small.
pub fn draw(f: &mut Frame, app: &App) {
    let area = f.area();
    if area.width < MIN_WIDTH || area.height < MIN_HEIGHT {
        let msg = format!(
            "terminal too small: {}×{} (cartlab needs at least {MIN_WIDTH}×{MIN_HEIGHT})\n\n! or Esc: E-STOP    q: quit",
            area.width, area.height
        );
        f.render_widget(Paragraph::new(msg).style(theme::WARNING), area);
        return;
    }
    let footer_lines = footer::lines(app, area.width, if area.height >= 30 { 2 } else { 1 });
    // A long refusal gets a second line rather than losing its end.
    let status_rows = match &app.status {
        Some(s) if s.chars().count() > area.width as usize => 2,
        _ => 1,
    };
    let [header, body, events, status, footer] = Layout::vertical([
        Constraint::Length(HEADER_HEIGHT),
        Constraint::Min(12),
        Constraint::Length(events_height(area.height)),
        Constraint::Length(status_rows),
        Constraint::Length(footer_lines.len() as u16),
    ])
    .areas(area);
    header::draw(f, app, header);
    let [left, right] =
        Layout::horizontal([Constraint::Length(left_width(area.width)), Constraint::Min(40)]).areas(body);
    let [numbers_area, table] = Layout::vertical([Constraint::Length(numbers::HEIGHT), Constraint::Min(0)]).areas(left);
    numbers::draw(f, app, numbers_area);
    params::draw(f, app, table);
    match &app.review {
        Some(Review { residuals: Ok(res), scatter: true, .. }) => scatter::draw(f, app, res, right),
        _ => plots::draw(f, app, right),
    }
    if events.height > 0 {
        events::draw(f, app, events);
    }
    // While a value is typed, the status line is its prompt: the key, its unit, what it
    // would set in SI, and whether the settings take it.
    if let Some((prompt, ok)) = app.edit_prompt() {
        let style = if ok { theme::EMPHASIS } else { theme::WARNING };
        f.render_widget(Paragraph::new(Line::styled(prompt, style)).wrap(Wrap { trim: true }), status);
    } else if let Some(s) = &app.status {
        let text = Paragraph::new(Line::styled(s.clone(), theme::STATUS)).wrap(Wrap { trim: true });
        f.render_widget(text, status);
    }
    footer::draw(f, footer_lines, footer);
    match &app.dialog {
        Some(Dialog::Picker(i)) => picker::draw(f, app, *i, area),
        Some(Dialog::ConfirmNarrow(_, why)) => confirm::draw_narrow(f, why, area),
        Some(Dialog::ConfirmSwitch(kind)) => confirm::draw(f, app, *kind, area),
        Some(Dialog::ScriptArm(at)) => confirm::draw_script_arm(f, *at, area),
        Some(Dialog::ConfirmQuit) => quit::draw(f, area),
        Some(Dialog::Help) => help::draw(f, app, area),
        Some(Dialog::Edit(_)) | None => {}
    }
}

/// The time window: the last `window_s` live, centred on the cursor in review. The live plots
/// show [`plot_grid`]'s window, this one's end rounded up to a whole column.
pub fn time_window(app: &App) -> (f64, f64) {
    match app.mode() {
        Mode::Live => {
            let t1 = app.t_end().max(app.window_s);
            (t1 - app.window_s, t1)
        }
        Mode::Review => {
            let t0 = (app.cursor_s() - app.window_s / 2.0).max(app.t_start());
            (t0, t0 + app.window_s)
        }
    }
}

/// The plots' columns: live, on a grid fixed in time so the columns already drawn can be
/// kept; in review, exactly [`time_window`], centred on the cursor as before (a moving cursor
/// reads its window afresh, a still one reuses all of it).
pub fn plot_grid(app: &App, columns: usize) -> Grid {
    match app.mode() {
        Mode::Live => Grid::live(app.t_end(), app.window_s, columns),
        Mode::Review => Grid::anchored(time_window(app).0, app.window_s, columns),
    }
}

/// A `w`×`h` box in the middle of `area` (clipped to it), for the overlays.
fn centered(area: Rect, w: u16, h: u16) -> Rect {
    let w = w.min(area.width);
    let h = h.min(area.height);
    Rect { x: area.x + (area.width - w) / 2, y: area.y + (area.height - h) / 2, width: w, height: h }
}
