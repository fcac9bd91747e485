//! Keys (and mouse) → actions. E-stop is handled before anything else in every mode: `!`
//! always, Esc when no dialog is open. With a dialog open (an edit, the picker, the help)
//! Esc only closes it: an operator closing a dialog must never latch an e-stop.

use ratatui::crossterm::event::{KeyCode, KeyEvent, KeyModifiers, MouseEvent, MouseEventKind};

use super::app::{Action, App, Mode, TABLE, display_scale};
use crate::control::ControllerKind;
use crate::engine::Intent;

/// Relative nudge per ←/→ press (×10 with Shift).
const NUDGE: f64 = 0.01;

pub fn handle_key(app: &mut App, key: KeyEvent) -> Vec<Action> {
    // E-stop first, whatever else is open.
    let dialog_open = app.edit.is_some() || app.picker.is_some() || app.help || app.confirm.is_some();
    if key.code == KeyCode::Char('!') || (key.code == KeyCode::Esc && !dialog_open) {
        if app.mode == Mode::Live {
            app.picker = None;
            app.help = false;
            app.confirm = None;
            return vec![Action::Intent(Intent::EStop)];
        }
        if key.code == KeyCode::Esc {
            app.help = false;
            return vec![];
        }
    }
    if key.modifiers.contains(KeyModifiers::CONTROL) && key.code == KeyCode::Char('c') {
        return vec![Action::Quit];
    }
    if app.help {
        app.help = false;
        return vec![];
    }
    if let Some(kind) = app.confirm.take() {
        // `y` confirms; any other key (Esc included, see above) cancels.
        if key.code == KeyCode::Char('y') {
            return vec![Action::Intent(Intent::SelectController { kind, force: true })];
        }
        app.status = Some(format!("kept {}: the switch to {kind} was cancelled", app.controller));
        return vec![];
    }
    if let Some(buf) = app.edit.as_mut() {
        match key.code {
            KeyCode::Esc => app.edit = None,
            KeyCode::Backspace => {
                buf.pop();
            }
            KeyCode::Char(c) if c.is_ascii_digit() || matches!(c, '.' | '-' | '+' | 'e' | 'E') => buf.push(c),
            KeyCode::Enter => {
                let text = app.edit.take().unwrap_or_default();
                let p = TABLE[app.selected];
                return match text.trim().parse::<f64>() {
                    Ok(v) => vec![Action::Intent(Intent::Set(p, v / display_scale(p)))],
                    Err(_) => {
                        app.status = Some(format!("refused: `{text}` is not a number — {p} unchanged"));
                        vec![]
                    }
                };
            }
            _ => {}
        }
        return vec![];
    }
    if let Some(i) = app.picker {
        let n = ControllerKind::ALL.len();
        match key.code {
            KeyCode::Up => app.picker = Some((i + n - 1) % n),
            KeyCode::Down => app.picker = Some((i + 1) % n),
            KeyCode::Enter => {
                app.picker = None;
                let kind = ControllerKind::ALL[i];
                // Without a barrier nothing holds x_max: armed, the operator confirms first.
                if !kind.has_barrier() && app.safety == crate::vocab::SafetyState::Armed {
                    app.confirm = Some(kind);
                    return vec![];
                }
                return vec![Action::Intent(Intent::SelectController { kind, force: false })];
            }
            KeyCode::Char('c') | KeyCode::Char('q') | KeyCode::Esc => app.picker = None,
            _ => {}
        }
        return vec![];
    }
    match app.mode {
        Mode::Live => live_key(app, key),
        Mode::Review => review_key(app, key),
    }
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
            app.picker = Some(ControllerKind::ALL.iter().position(|k| *k == app.controller).unwrap_or(0));
            vec![]
        }
        KeyCode::Up => {
            app.selected = (app.selected + TABLE.len() - 1) % TABLE.len();
            vec![]
        }
        KeyCode::Down => {
            app.selected = (app.selected + 1) % TABLE.len();
            vec![]
        }
        KeyCode::Left | KeyCode::Right => {
            let p = TABLE[app.selected];
            let Some(v) = p.get(&app.settings, app.x_max) else {
                app.status = Some(format!("{p} does not apply to this barrier"));
                return vec![];
            };
            let step = if v == 0.0 { 1e-3 } else { v.abs() * NUDGE } * if shift { 10.0 } else { 1.0 };
            let next = if key.code == KeyCode::Right { v + step } else { v - step };
            vec![Action::Intent(Intent::Set(p, next))]
        }
        KeyCode::Enter => {
            app.edit = Some(String::new());
            vec![]
        }
        KeyCode::Char('r') => vec![Action::ToggleRecording],
        KeyCode::Char('?') => {
            app.help = true;
            vec![]
        }
        KeyCode::Char(c) => common_key(app, c),
        _ => vec![],
    }
}

fn common_key(app: &mut App, c: char) -> Vec<Action> {
    match c {
        'f' => app.frozen = !app.frozen,
        '+' | '=' => app.window_s = (app.window_s / 1.5).clamp(2.0, 60.0),
        '-' => app.window_s = (app.window_s * 1.5).clamp(2.0, 60.0),
        '?' => app.help = true,
        'q' => return vec![Action::Quit],
        'e' => return vec![Action::ExportWindow],
        _ => {}
    }
    vec![]
}

fn review_key(app: &mut App, key: KeyEvent) -> Vec<Action> {
    let (t0, t1) = (app.series.front().map(|p| p.t_s).unwrap_or(0.0), app.t_end());
    let step = app.window_s / 100.0;
    match key.code {
        KeyCode::Left => app.cursor_s = (app.cursor_s - step).max(t0),
        KeyCode::Right => app.cursor_s = (app.cursor_s + step).min(t1),
        KeyCode::PageUp => app.cursor_s = (app.cursor_s - app.window_s).max(t0),
        KeyCode::PageDown => app.cursor_s = (app.cursor_s + app.window_s).min(t1),
        KeyCode::Home => app.cursor_s = t0,
        KeyCode::End => app.cursor_s = t1,
        KeyCode::Char('[') => {
            if let Some(e) = app.events.iter().rev().find(|e| e.t_s < app.cursor_s - 1e-9) {
                app.cursor_s = e.t_s;
            }
        }
        KeyCode::Char(']') => {
            if let Some(e) = app.events.iter().find(|e| e.t_s > app.cursor_s + 1e-9) {
                app.cursor_s = e.t_s;
            }
        }
        KeyCode::Char(c) => return common_key(app, c),
        _ => {}
    }
    vec![]
}

/// Mouse: a click on a table row selects it; the wheel changes the time window.
pub fn handle_mouse(app: &mut App, ev: MouseEvent, table_top: u16) -> Vec<Action> {
    match ev.kind {
        MouseEventKind::ScrollUp => app.window_s = (app.window_s / 1.25).clamp(2.0, 60.0),
        MouseEventKind::ScrollDown => app.window_s = (app.window_s * 1.25).clamp(2.0, 60.0),
        MouseEventKind::Down(_) if ev.row > table_top => {
            let row = (ev.row - table_top - 1) as usize;
            if row < TABLE.len() {
                app.selected = row;
            }
        }
        _ => {}
    }
    vec![]
}
