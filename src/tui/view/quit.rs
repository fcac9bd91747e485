//! The question `q` asks while armed: leaving disarms the rig mid-run, so the operator says so
//! with `y`; any other key (Esc included, which here never e-stops) keeps the console running.

use ratatui::Frame;
use ratatui::layout::Rect;
use ratatui::text::Line;
use ratatui::widgets::{Block, Clear, Paragraph, Wrap};

use super::{centered, theme};

pub(super) fn draw(f: &mut Frame, area: Rect) {
    let r = centered(area, 58, 6);
    f.render_widget(Clear, r);
    let text = vec![
        Line::styled("The rig is ARMED. Quit now?", theme::WARNING),
        Line::from("Quitting disarms, sends zero and finishes the recording."),
        Line::from("y: quit    any other key: keep running"),
    ];
    let block = Block::bordered().title(" quit while armed ");
    f.render_widget(Paragraph::new(text).wrap(Wrap { trim: true }).block(block), r);
}
