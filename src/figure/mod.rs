//! Figures for reports and papers: `cartlab plot` (a recording as panels on one time axis)
//! and `cartlab experiment fig7 --plot` / `rates --plot` (the paper's Fig. 7 analogue), as
//! SVG or PNG, drawn with plotters and the bundled DejaVu Sans.
//!
//! - `decimate`: per-pixel-column min/max, so a one-hour 1 kHz recording plots quickly;
//! - `panel`: one panel (lines clipped to its axes, markers, bands, spans, named event ticks, a
//!   legend strip beside or above the axes); `layout`: title, notes, grid;
//! - `recording`: a recording → its figure; `fig7`: the experiments → theirs;
//! - `style`: colours (one per controller) and sizes; `output`: font, SVG/PNG output.

pub mod decimate;
pub mod fig7;
pub mod layout;
pub mod output;
pub mod panel;
pub mod recording;
pub mod style;

use std::path::PathBuf;

use thiserror::Error;

pub use fig7::{fig7_figure, plot_fig7, plot_rates, rates_figure};
pub use output::{Existing, Figure, Format, check_existing, render, save};
pub use recording::{PanelKind, PlotOptions, plot_recording, read_figure, recording_figure};

#[derive(Debug, Error)]
pub enum FigureError {
    #[error("{path}: a figure is written as .svg or .png (by the file's extension)")]
    Format { path: PathBuf },
    /// The record module's error names the file; its text is this one's (not the `source`,
    /// which `{:#}` would print twice).
    #[error("cannot plot {path}: {cause}")]
    Recording { path: PathBuf, cause: crate::record::RecordError },
    #[error("{path} has no /control/tick messages to plot")]
    NoTicks { path: PathBuf },
    #[error("{path}: no ticks between {from_s} s and {to_s} s (the recording spans {first_s:.3} s to {last_s:.3} s)")]
    EmptyWindow { path: PathBuf, from_s: f64, to_s: f64, first_s: f64, last_s: f64 },
    #[error("--from {from_s} s is not before --to {to_s} s")]
    Window { from_s: f64, to_s: f64 },
    #[error("unknown panel `{0}` (panels: x, delta, u, h, V, w)")]
    Panel(String),
    #[error("the experiment produced no runs to plot")]
    NoRuns,
    #[error("the bundled font could not be loaded")]
    Font,
    #[error("drawing {path}: {message}")]
    Draw { path: PathBuf, message: String },
    #[error("{path} not written: {reason}")]
    NotReplaced { path: PathBuf, reason: String },
    #[error(transparent)]
    Output(#[from] crate::output::OutputError),
}
