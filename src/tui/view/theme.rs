//! The console's one palette: every colour and emphasis a panel draws, named by what it tells
//! the operator. Panels take their styles from here and hold no colour of their own, so one
//! meaning keeps one look across the screen, and a change of look is made in one place.
//!
//! Several names share a colour (a warning and the slack trace are both yellow); they stay
//! apart because they mean different things and may come to look different.

use ratatui::style::{Color, Modifier, Style};

// Safety badges, the first thing in the header: bold on a solid background so the state reads
// at a glance.

/// The controller drives the cart.
pub const ARMED: Style = Style::new().fg(Color::Black).bg(Color::Green).add_modifier(Modifier::BOLD);
/// Safe and idle: the command is zero.
pub const DISARMED: Style = Style::new().fg(Color::Black).bg(Color::Gray).add_modifier(Modifier::BOLD);
/// Needs the operator now: a latched E-STOP, a bridge's link down, x_max crossed.
pub const ALARM: Style = Style::new().fg(Color::White).bg(Color::Red).add_modifier(Modifier::BOLD);
/// The engine's watchdog holds the rig at zero: no link to the hardware.
pub const NO_LINK: Style = NO_HELLO.add_modifier(Modifier::BOLD);
/// A bridge whose link is up but that has not said Hello yet: odd, not yet an alarm.
pub const NO_HELLO: Style = Style::new().fg(Color::Black).bg(Color::Yellow);
/// A bridge's link is up and has said Hello.
pub const LINK_UP: Style = Style::new().fg(Color::Green);
/// The review badge: a recording on screen, nothing live.
pub const REVIEW: Style = Style::new().fg(Color::Black).bg(Color::Cyan);

/// A header's or a name's weight, without colour.
pub const EMPHASIS: Style = Style::new().add_modifier(Modifier::BOLD);
/// The highlighted row of a table or list (the parameter, the picker's entry).
pub const SELECTED: Style = Style::new().fg(Color::Black).bg(Color::Cyan);
/// The recording indicator in the header (recording, paused or off).
pub const RECORDING: Style = Style::new().fg(Color::Red);
/// The status line under the table: the last refusal or notice.
pub const STATUS: Style = Style::new().fg(Color::Red).add_modifier(Modifier::BOLD);
/// Worth a look, not an alarm: link counters above zero, frozen plots, a terminal too small,
/// and events such as a refused intent, a watchdog trip or an infeasible solve.
pub const WARNING: Style = Style::new().fg(Color::Yellow);
/// Events that stopped the cart: E-STOP, the travel limit, a panic.
pub const FAULT: Style = Style::new().fg(Color::Red);
/// An applied edit in the event log.
pub const EDIT: Style = Style::new().fg(Color::Cyan);
/// A number's label in the numbers pane.
pub const LABEL: Style = Style::new().fg(Color::Gray);
/// The event nearest the review cursor.
pub const AT_CURSOR: Modifier = Modifier::REVERSED;
/// The review cursor's column across the plots (a background, so the traces stay visible).
pub const CURSOR: Color = Color::DarkGray;

// Plot traces. Limits and setpoints are grey or red so the measured traces stand out.

/// Cart 1's position.
pub const X1_TRACE: Style = Style::new().fg(Color::Cyan);
/// Cart 2's position, when there is one.
pub const X2_TRACE: Style = Style::new().fg(Color::Blue);
/// The travel limit x_max.
pub const X_MAX_TRACE: Style = Style::new().fg(Color::Red);
/// The setpoint x_d.
pub const X_D_TRACE: Style = Style::new().fg(Color::DarkGray);
/// The marks where x1 is beyond x_max.
pub const CROSSING: Style = Style::new().fg(Color::LightRed);
/// The CBF slack δ.
pub const DELTA_TRACE: Style = Style::new().fg(Color::Yellow);
/// The command u sent.
pub const U_TRACE: Style = Style::new().fg(Color::Green);
/// The command's bounds u_min and u_max.
pub const U_LIMIT_TRACE: Style = Style::new().fg(Color::DarkGray);
/// The Lyapunov function V.
pub const V_TRACE: Style = Style::new().fg(Color::Magenta);
/// The barrier h.
pub const H_TRACE: Style = Style::new().fg(Color::White);
/// The Theorem-1 monitor w(t).
pub const W_TRACE: Style = Style::new().fg(Color::LightBlue);
