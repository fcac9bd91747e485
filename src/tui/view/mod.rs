//! Rendering: a pure function from [`App`] to the frame. No logic beyond layout.
//!
//! This file owns the screen's layout and the public entry points (the frame, the plots' time
//! window, where the parameter table sits for the mouse); each panel draws itself in its own
//! file, with the styles of `theme`.

mod confirm;
mod events;
mod footer;
mod header;
mod help;
mod params;
mod picker;
mod plots;
mod theme;

use ratatui::Frame;
use ratatui::layout::{Constraint, Layout, Rect};
use ratatui::widgets::Paragraph;

use crate::tui::app::{App, Mode};
use crate::tui::plot::Grid;

pub const MIN_WIDTH: u16 = 80;
pub const MIN_HEIGHT: u16 = 24;

/// The header's rows. Shared by the layout and [`table_top`], so a click lands where the
/// table is drawn.
const HEADER_HEIGHT: u16 = 3;

/// Where the parameter table's top border sits (for mouse clicks).
pub fn table_top(area: Rect) -> u16 {
    area.y + HEADER_HEIGHT + 1
}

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
    let [header, body, events, footer] = Layout::vertical([
        Constraint::Length(HEADER_HEIGHT),
        Constraint::Min(12),
        Constraint::Length(6),
        Constraint::Length(1),
    ])
    .areas(area);
    header::draw(f, app, header);
    let [left, right] = Layout::horizontal([Constraint::Length(36), Constraint::Min(40)]).areas(body);
    params::draw(f, app, left);
    plots::draw(f, app, right);
    events::draw(f, app, events);
    footer::draw(f, app, footer);
    if let Some(i) = app.picker {
        picker::draw(f, app, i, area);
    }
    if let Some(kind) = app.confirm {
        confirm::draw(f, app, kind, area);
    }
    if app.help {
        help::draw(f, app, area);
    }
}

/// The time window: the last `window_s` live, centred on the cursor in review. The live plots
/// show [`plot_grid`]'s window, this one's end rounded up to a whole column.
pub fn time_window(app: &App) -> (f64, f64) {
    match app.mode {
        Mode::Live => {
            let t1 = app.t_end().max(app.window_s);
            (t1 - app.window_s, t1)
        }
        Mode::Review => {
            let t0 = (app.cursor_s - app.window_s / 2.0).max(app.series.front().map(|p| p.t_s).unwrap_or(0.0));
            (t0, t0 + app.window_s)
        }
    }
}

/// The plots' columns: live, on a grid fixed in time so the columns already drawn can be
/// kept; in review, exactly [`time_window`], centred on the cursor as before (a moving cursor
/// reads its window afresh, a still one reuses all of it).
pub fn plot_grid(app: &App, columns: usize) -> Grid {
    match app.mode {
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
