//! A figure as a title, a few lines of notes (what was in force, read from the data) and a
//! grid of [`Panel`]s: a recording's panels stacked on one time axis, Fig. 7's cases in
//! two rows of three.

use plotters::coord::Shift;
use plotters::prelude::*;

use super::output::{DrawResult, Figure};
use super::panel::{self, Panel};
use super::style::{FONT, TICK_PX, TITLE_PX};

/// A whole figure: a header (title and notes) over `rows` × `cols` equal cells, one panel each.
#[derive(Debug, Clone)]
pub struct GridFigure {
    /// The line at the top: what was run or recorded, on which rig, at what rate.
    pub title: String,
    /// Grey lines under the title, one each (what was in force: controllers, Δ bounds, events).
    pub notes: Vec<String>,
    /// The panels, filling the grid row by row; cells beyond them stay blank.
    pub panels: Vec<Panel>,
    /// Rows of the grid (a recording: one per panel; Fig. 7: two).
    pub rows: usize,
    /// Columns of the grid (a recording: one; Fig. 7: three).
    pub cols: usize,
    /// Width of the whole figure \[px\].
    pub width: u32,
    /// Height of the whole figure, header included \[px\].
    pub height: u32,
}

/// Height of the header: the title and one line per note \[px\].
pub fn header_px(notes: usize) -> u32 {
    12 + TITLE_PX + 6 + notes as u32 * (TICK_PX + 6)
}

impl Figure for GridFigure {
    fn size(&self) -> (u32, u32) {
        (self.width, self.height)
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), String> {
        let (top, body) = root.split_vertically(header_px(self.notes.len()));
        top.draw_text(&self.title, &TextStyle::from((FONT, TITLE_PX)).color(&BLACK), (14, 8)).drawn()?;
        let grey = BLACK.mix(0.75);
        let note = TextStyle::from((FONT, TICK_PX)).color(&grey);
        for (i, n) in self.notes.iter().enumerate() {
            let y = (8 + TITLE_PX + 6 + i as u32 * (TICK_PX + 6)) as i32;
            top.draw_text(n, &note, (14, y)).drawn()?;
        }
        let cells = body.split_evenly((self.rows.max(1), self.cols.max(1)));
        for (cell, p) in cells.iter().zip(&self.panels) {
            panel::draw(cell, p)?;
        }
        Ok(())
    }
}
