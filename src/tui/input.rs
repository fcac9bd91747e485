//! Keys (and mouse) → actions. E-stop is handled before anything else in every mode: `!`
//! always, Esc when no dialog is open. With a dialog open (an edit, the picker, the help, a
//! confirmation, the quit question) Esc only closes it: an operator closing a dialog must
//! never latch an e-stop.
//!
//! A key also ends the status line's message (a refusal stays on screen until the next key).

use ratatui::crossterm::event::{KeyCode, KeyEvent, KeyModifiers, MouseEvent, MouseEventKind};

use super::app::{Action, App, Dialog, Mode, PUSH_N, PUSH_S, TABLE, display_scale};
use crate::control::ControllerKind;
use crate::engine::Intent;
use crate::engine::intent::{Edits, narrowed_bounds};

/// Relative nudge per ←/→ press (×10 with Shift).
const NUDGE: f64 = 0.01;
/// Lines per PgUp/PgDn in the live event log.
const LOG_PAGE: usize = 5;

/// Whether a dialog is open: then Esc closes it and never e-stops.
pub fn dialog_open(app: &App) -> bool {
    app.dialog.is_some()
}

/// An edit's action: sent, unless it narrows the Δ bounds below the profile's while armed
/// (`engine::intent::narrowed_bounds`, the engine's own rule), which asks first.
fn edit(app: &mut App, intent: Intent) -> Vec<Action> {
    let edits = match &intent {
        Intent::Set(p, v) => Edits::default().with(*p, *v),
        Intent::SetMany(e) => *e,
        _ => return vec![Action::Intent(intent)],
    };
    if app.safety == crate::vocab::SafetyState::Armed
        && let Some(why) = narrowed_bounds(&app.initial_settings.uncertainty, &app.settings, app.x_max, &edits)
    {
        app.dialog = Some(Dialog::ConfirmNarrow(edits, why));
        return vec![];
    }
    vec![Action::Intent(intent)]
}

/// What one key does: the e-stop first, then the open dialog's answer, then the mode's keys.
pub fn handle_key(app: &mut App, key: KeyEvent) -> Vec<Action> {
    // E-stop first, whatever else is open.
    let dialog_open = dialog_open(app);
    app.status = None;
    if key.code == KeyCode::Char('!') || (key.code == KeyCode::Esc && !dialog_open) {
        if app.mode() == Mode::Live {
            // Every question closes with the e-stop; a value being typed stays in its prompt.
            if !matches!(app.dialog, Some(Dialog::Edit(_))) {
                app.dialog = None;
            }
            return vec![Action::Intent(Intent::EStop)];
        }
        if key.code == KeyCode::Esc {
            return vec![];
        }
    }
    if key.modifiers.contains(KeyModifiers::CONTROL) && key.code == KeyCode::Char('c') {
        return vec![Action::Quit];
    }
    match app.dialog.take() {
        Some(dialog) => dialog_key(app, dialog, key),
        None => match app.mode() {
            Mode::Live => live_key(app, key),
            Mode::Review => review_key(app, key),
        },
    }
}

/// A key while `dialog` is open (taken out of the state: it is put back unless the key closes
/// it). Each question is answered by `y`; any other key, Esc included, declines it.
fn dialog_key(app: &mut App, dialog: Dialog, key: KeyEvent) -> Vec<Action> {
    let yes = key.code == KeyCode::Char('y');
    match dialog {
        Dialog::Help => {}
        Dialog::ConfirmQuit if yes => return vec![Action::Quit],
        Dialog::ConfirmQuit => app.status = Some("still running: quit cancelled".into()),
        Dialog::ScriptArm(_) if yes => return vec![Action::Intent(Intent::Arm)],
        Dialog::ScriptArm(at) => {
            app.status = Some(format!("the script's arm at {at:.2} s was not taken: Space arms when you are ready"));
        }
        Dialog::ConfirmNarrow(edits, _) if yes => return vec![Action::Intent(Intent::SetForced(edits))],
        Dialog::ConfirmNarrow(..) => app.status = Some("kept the Δ bounds: the narrowing edit was cancelled".into()),
        Dialog::ConfirmSwitch(kind) if yes => {
            return vec![Action::Intent(Intent::SelectController { kind, force: true })];
        }
        Dialog::ConfirmSwitch(kind) => {
            app.status = Some(format!("kept {}: the switch to {kind} was cancelled", app.controller));
        }
        Dialog::Edit(buf) => return edit_key(app, buf, key),
        Dialog::Picker(i) => return picker_key(app, i, key),
    }
    vec![]
}

/// A key in the edit prompt holding `buf`: digits and the number's signs type, Enter sends,
/// Esc cancels.
fn edit_key(app: &mut App, mut buf: String, key: KeyEvent) -> Vec<Action> {
    match key.code {
        KeyCode::Esc => return vec![],
        KeyCode::Backspace => {
            buf.pop();
        }
        KeyCode::Char(c) if c.is_ascii_digit() || matches!(c, '.' | '-' | '+' | 'e' | 'E') => buf.push(c),
        KeyCode::Enter => {
            let p = TABLE[app.selected];
            return match buf.trim().parse::<f64>() {
                Ok(v) => edit(app, Intent::Set(p, v / display_scale(p))),
                Err(_) => {
                    app.status = Some(format!("refused: `{buf}` is not a number — {p} unchanged"));
                    vec![]
                }
            };
        }
        _ => {}
    }
    app.dialog = Some(Dialog::Edit(buf));
    vec![]
}

/// A key in the controller picker at entry `i`: ↑/↓ move, Enter chooses, `c`, `q` or Esc close.
fn picker_key(app: &mut App, i: usize, key: KeyEvent) -> Vec<Action> {
    let n = ControllerKind::ALL.len();
    match key.code {
        KeyCode::Up => app.dialog = Some(Dialog::Picker((i + n - 1) % n)),
        KeyCode::Down => app.dialog = Some(Dialog::Picker((i + 1) % n)),
        KeyCode::Enter => {
            let kind = ControllerKind::ALL[i];
            // Without a barrier nothing holds x_max: armed, the operator confirms first.
            if !kind.has_barrier() && app.safety == crate::vocab::SafetyState::Armed {
                app.dialog = Some(Dialog::ConfirmSwitch(kind));
                return vec![];
            }
            return vec![Action::Intent(Intent::SelectController { kind, force: false })];
        }
        KeyCode::Char('c') | KeyCode::Char('q') | KeyCode::Esc => {}
        _ => app.dialog = Some(Dialog::Picker(i)),
    }
    vec![]
}

fn live_key(app: &mut App, key: KeyEvent) -> Vec<Action> {
    let shift = key.modifiers.contains(KeyModifiers::SHIFT);
    match key.code {
        KeyCode::Char(' ') => {
            let arm = app.safety != crate::vocab::SafetyState::Armed;
            vec![Action::Intent(if arm { Intent::Arm } else { Intent::Disarm })]
        }
        KeyCode::Char('R') => vec![Action::Intent(Intent::Reset)],
        KeyCode::Char('c') => {
            let at = ControllerKind::ALL.iter().position(|k| *k == app.controller).unwrap_or(0);
            app.dialog = Some(Dialog::Picker(at));
            vec![]
        }
        // No wrap-around: Up on the first row stays there (a wrap once landed on a_max and
        // the next digit typed set it while armed).
        KeyCode::Up => {
            app.selected = app.selected.saturating_sub(1);
            vec![]
        }
        KeyCode::Down => {
            app.selected = (app.selected + 1).min(TABLE.len() - 1);
            vec![]
        }
        KeyCode::Char('u') => match app.undo_intent() {
            Ok(i) => edit(app, i),
            Err(why) => {
                app.status = Some(why);
                vec![]
            }
        },
        KeyCode::Char('U') => match app.revert_intent() {
            Ok(i) => vec![Action::Intent(i)],
            Err(why) => {
                app.status = Some(why);
                vec![]
            }
        },
        KeyCode::Left | KeyCode::Right => {
            let p = TABLE[app.selected];
            let Some(v) = p.get(&app.settings, app.x_max) else {
                app.status = Some(format!("{p} does not apply to this barrier"));
                return vec![];
            };
            let step = if v == 0.0 { 1e-3 } else { v.abs() * NUDGE } * if shift { 10.0 } else { 1.0 };
            let next = if key.code == KeyCode::Right { v + step } else { v - step };
            edit(app, Intent::Set(p, next))
        }
        KeyCode::Enter => {
            app.dialog = Some(Dialog::Edit(String::new()));
            vec![]
        }
        KeyCode::Char('r') => vec![Action::ToggleRecording],
        KeyCode::Char('?') => {
            app.dialog = Some(Dialog::Help);
            vec![]
        }
        KeyCode::Char('h') => vec![Action::Intent(Intent::Rehome)],
        KeyCode::Char('S') => vec![Action::Intent(Intent::RestartScenario)],
        KeyCode::Char('p') => vec![Action::Intent(Intent::Push { cart: 0, force_n: PUSH_N, duration_s: PUSH_S })],
        KeyCode::Char('P') => vec![Action::Intent(Intent::Push { cart: 0, force_n: -PUSH_N, duration_s: PUSH_S })],
        KeyCode::Char('q') if app.safety == crate::vocab::SafetyState::Armed => {
            app.dialog = Some(Dialog::ConfirmQuit);
            vec![]
        }
        // The event log: older / newer by a page, the oldest, the newest (and follow).
        KeyCode::PageUp => {
            app.log_scroll = app.log_scroll.saturating_add(LOG_PAGE).min(app.log_lines().len());
            vec![]
        }
        KeyCode::PageDown => {
            app.log_scroll = app.log_scroll.saturating_sub(LOG_PAGE);
            vec![]
        }
        KeyCode::Home => {
            app.log_scroll = app.log_lines().len();
            vec![]
        }
        KeyCode::End => {
            app.log_scroll = 0;
            vec![]
        }
        KeyCode::Char(c) => common_key(app, c),
        _ => vec![],
    }
}

fn common_key(app: &mut App, c: char) -> Vec<Action> {
    match c {
        'f' => app.frozen = !app.frozen,
        '+' | '=' => app.window_s = (app.window_s / 1.5).clamp(2.0, app.max_window_s()),
        '-' => app.window_s = (app.window_s * 1.5).clamp(2.0, app.max_window_s()),
        '?' => app.dialog = Some(Dialog::Help),
        'q' => return vec![Action::Quit],
        'e' => return vec![Action::ExportWindow],
        'l' => {
            app.log_filter = app.log_filter.next();
            app.log_scroll = 0;
        }
        _ => {}
    }
    vec![]
}

fn review_key(app: &mut App, key: KeyEvent) -> Vec<Action> {
    let (t0, t1) = (app.t_start(), app.t_end());
    let step = app.window_s / 100.0;
    match key.code {
        KeyCode::Left => app.set_cursor_s((app.cursor_s() - step).max(t0)),
        KeyCode::Right => app.set_cursor_s((app.cursor_s() + step).min(t1)),
        KeyCode::PageUp => app.set_cursor_s((app.cursor_s() - app.window_s).max(t0)),
        KeyCode::PageDown => app.set_cursor_s((app.cursor_s() + app.window_s).min(t1)),
        KeyCode::Home => app.set_cursor_s(t0),
        KeyCode::End => app.set_cursor_s(t1),
        // The previous / next applied edit or x_max crossing.
        KeyCode::Char('[') | KeyCode::Char(']') => {
            let marks = app.marks();
            let found = if key.code == KeyCode::Char('[') {
                marks.iter().rev().find(|m| m.0 < app.cursor_s() - 1e-9)
            } else {
                marks.iter().find(|m| m.0 > app.cursor_s() + 1e-9)
            };
            match found {
                Some((t, what)) => {
                    app.set_cursor_s(*t);
                    app.status = Some(format!("at {t:.3} s: {what}"));
                }
                None => app.status = Some("no further edit or x_max crossing that way".into()),
            }
        }
        // The previous / next event.
        KeyCode::Char('{') => {
            if let Some(e) = app.events.iter().rev().find(|e| e.t_s < app.cursor_s() - 1e-9) {
                app.set_cursor_s(e.t_s);
            }
        }
        KeyCode::Char('}') => {
            if let Some(e) = app.events.iter().find(|e| e.t_s > app.cursor_s() + 1e-9) {
                app.set_cursor_s(e.t_s);
            }
        }
        // The residual scatter (spec §10) in place of the time plots, and back.
        KeyCode::Char('s') => {
            if let Some(review) = app.review.as_mut() {
                // The review's source computes the window's residuals before the next
                // draw, or ends the scatter saying why there are none.
                review.scatter = !review.scatter;
            }
        }
        // One recorded tick back / on.
        KeyCode::Char(',') => app.step_cursor_ticks(-1),
        KeyCode::Char('.') => app.step_cursor_ticks(1),
        // Review has nothing to freeze: `f` draws the visible window as a figure.
        KeyCode::Char('f') => return vec![Action::FigureWindow],
        KeyCode::Char(c) => return common_key(app, c),
        _ => {}
    }
    vec![]
}

/// Mouse: a click on a table row selects it; the wheel changes the time window. The table is
/// where the last frame drew it (`App::table_view`); `table_top` is used only before the
/// first frame.
pub fn handle_mouse(app: &mut App, ev: MouseEvent, table_top: u16) -> Vec<Action> {
    let (drawn_top, offset, shown) = app.table_view.get();
    let top = if drawn_top > 0 { drawn_top } else { table_top };
    match ev.kind {
        MouseEventKind::ScrollUp => app.window_s = (app.window_s / 1.25).clamp(2.0, app.max_window_s()),
        MouseEventKind::ScrollDown => app.window_s = (app.window_s * 1.25).clamp(2.0, app.max_window_s()),
        MouseEventKind::Down(_) if ev.row > top => {
            let row = (ev.row - top - 1) as usize;
            if row < shown && offset + row < TABLE.len() {
                app.selected = offset + row;
            }
        }
        _ => {}
    }
    vec![]
}
