//! The footer: the keys of the current mode on one line, after a tag while the plots are
//! frozen.

use ratatui::Frame;
use ratatui::layout::Rect;
use ratatui::text::{Line, Span};
use ratatui::widgets::Paragraph;

use super::theme;
use crate::tui::app::{App, Mode};

pub(super) fn draw(f: &mut Frame, app: &App, area: Rect) {
    let keys = match app.mode {
        Mode::Live => {
            "Space arm/disarm  ! E-STOP  R reset  c controller  ↑↓ select  ←→ nudge (⇧×10)  Enter type  r rec  f freeze  +/- window  ? help  q quit"
        }
        Mode::Review => {
            "←→ scrub  PgUp/PgDn jump  [ ] events  Home/End  e export window  f freeze  +/- window  ? help  q quit"
        }
    };
    let frozen = if app.frozen { " [FROZEN] " } else { "" };
    f.render_widget(Paragraph::new(Line::from(vec![Span::styled(frozen, theme::WARNING), Span::raw(keys)])), area);
}
