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

/// Why a figure was not drawn or not written.
#[derive(Debug, Error)]
pub enum FigureError {
    /// The output's extension is neither `.svg` nor `.png`.
    #[error("{path}: a figure is written as .svg or .png (by the file's extension)")]
    Format {
        /// The output path asked for.
        path: PathBuf,
    },
    /// The record module's error names the file; its text is this one's (not the `source`,
    /// which `{:#}` would print twice).
    #[error("cannot plot {path}: {cause}")]
    Recording {
        /// The recording that could not be read.
        path: PathBuf,
        /// What the record module found wrong with it.
        cause: crate::record::RecordError,
    },
    /// The recording holds no tick (`/control/tick` topic) at all.
    #[error("{path} has no /control/tick messages to plot")]
    NoTicks {
        /// The recording.
        path: PathBuf,
    },
    /// The asked time window holds none of the recording's ticks.
    #[error("{path}: no ticks between {from_s} s and {to_s} s (the recording spans {first_s:.3} s to {last_s:.3} s)")]
    EmptyWindow {
        /// The recording.
        path: PathBuf,
        /// Start of the asked window, session time \[s\].
        from_s: f64,
        /// End of the asked window, session time \[s\].
        to_s: f64,
        /// Session time of the recording's first tick \[s\].
        first_s: f64,
        /// Session time of the recording's last tick \[s\].
        last_s: f64,
    },
    /// `--from` and `--to` were both given and do not run forwards.
    #[error("--from {from_s} s is not before --to {to_s} s")]
    Window {
        /// The asked `--from` \[s\].
        from_s: f64,
        /// The asked `--to` \[s\].
        to_s: f64,
    },
    /// A `--panels` name that is no `PanelKind`.
    #[error("unknown panel `{0}` (panels: x, delta, u, h, V, w)")]
    Panel(String),
    /// The experiment's report has no rows (or its traces do not match them).
    #[error("the experiment produced no runs to plot")]
    NoRuns,
    /// The bundled DejaVu Sans could not be registered with plotters.
    #[error("the bundled font could not be loaded")]
    Font,
    /// The plotters backend failed while drawing or encoding the figure.
    #[error("drawing {path}: {message}")]
    Draw {
        /// The figure's output path.
        path: PathBuf,
        /// The backend's error, as text.
        message: String,
    },
    /// Something is already at the output path and may not be replaced (`Existing`).
    #[error("{path} not written: {reason}")]
    NotReplaced {
        /// The figure's output path.
        path: PathBuf,
        /// Why it is kept (it exists, is a link, not a regular file or not an earlier figure).
        reason: String,
    },
    /// Writing the figure's file whole (temporary file, rename) failed.
    #[error(transparent)]
    Output(#[from] crate::output::OutputError),
}
