//! The confirmations an armed rig needs: a switch to a controller without a barrier (nothing
//! would hold x_max) and an edit that narrows the Δ bounds below the profile's (the robust
//! rows would hold for fewer carts). The operator says so with `y`; any other key keeps
//! things as they are.

use ratatui::Frame;
use ratatui::layout::Rect;
use ratatui::text::Line;
use ratatui::widgets::{Block, Clear, Paragraph, Wrap};

use super::{centered, theme};
use crate::control::ControllerKind;
use crate::tui::app::App;

/// The script's arming step, asked: in the console only the operator arms.
pub(super) fn draw_script_arm(f: &mut Frame, at_s: f64, area: Rect) {
    let r = centered(area, 58, 6);
    f.render_widget(Clear, r);
    let text = vec![
        Line::styled(format!("The script arms the rig at {at_s:.2} s."), theme::WARNING),
        Line::from("Arm now? The cart will be driven."),
        Line::from("y: arm    any other key: stay disarmed"),
    ];
    let block = Block::bordered().title(" the script asks ");
    f.render_widget(Paragraph::new(text).wrap(Wrap { trim: true }).block(block), r);
}

pub(super) fn draw(f: &mut Frame, app: &App, kind: ControllerKind, area: Rect) {
    let r = centered(area, 58, 6);
    f.render_widget(Clear, r);
    let text = vec![
        Line::styled(
            format!("{kind} has no barrier: x_max = {:.2} cm is not held.", app.x_max * 100.0),
            theme::WARNING,
        ),
        Line::from(format!("Switch from {} while armed?", app.controller)),
        Line::from("y: switch    any other key: keep it"),
    ];
    let block = Block::bordered().title(" confirm ");
    f.render_widget(Paragraph::new(text).wrap(Wrap { trim: true }).block(block), r);
}

/// An edit that narrows the Δ bounds below the profile's, with the engine's reason.
pub(super) fn draw_narrow(f: &mut Frame, why: &str, area: Rect) {
    let r = centered(area, 70, 9);
    f.render_widget(Clear, r);
    let text = vec![
        Line::styled(why.to_string(), theme::WARNING),
        Line::from("Apply it while armed?"),
        Line::from("y: apply    any other key: keep the bounds"),
    ];
    let block = Block::bordered().title(" confirm ");
    f.render_widget(Paragraph::new(text).wrap(Wrap { trim: true }).block(block), r);
}
