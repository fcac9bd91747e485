//! Why a recording cannot be identified from, or a profile not written: each refusal its own
//! variant with the reason in the recording's terms (spec §10.5).

use std::path::PathBuf;

use thiserror::Error;

#[derive(Debug, Error)]
pub enum IdentifyError {
    #[error(transparent)]
    Record(#[from] crate::record::RecordError),
    #[error("{path}: the recording has no session metadata (not made by cartlab, or cut before it)")]
    NoSession { path: PathBuf },
    #[error(
        "{path}: the session's settings do not read ({cause}): recorded by a cartlab older than the identification"
    )]
    Settings { path: PathBuf, cause: String },
    /// No tick has a recorded cart position to differentiate.
    #[error("{path}: no tick with a recorded cart position ({ticks} control ticks, {states} cart states read){why}")]
    NoPositions { path: PathBuf, ticks: usize, states: usize, why: String },
    #[error(
        "{path}: tick numbers {first}..={last} span {} ticks for {ticks} recorded: a corrupt or crafted file (nothing was sized from it)",
        .last.saturating_sub(*.first).saturating_add(1)
    )]
    TickSpan { path: PathBuf, first: u64, last: u64, ticks: usize },
    #[error("--coverage must be a number in (0, 1), got {0}")]
    Coverage(f64),
    /// Armed less than half of the recorded ticks.
    #[error(
        "{path}: armed in only {:.0} % of the {ticks} ticks: an identification needs the controller driving the cart most of the session",
        armed_fraction * 100.0
    )]
    MostlyDisarmed { path: PathBuf, armed_fraction: f64, ticks: usize },
    /// Too little usable data for the fit and the coverage asked.
    #[error(
        "{path}: too short: {usable_s:.1} s of armed, unsaturated ticks give {segments} held-out segments of {segment_s} s; coverage {coverage} needs {needed} (about {needed_s:.0} s of excitation; see the README, \"Identifying Δ bounds\")"
    )]
    TooShort {
        path: PathBuf,
        usable_s: f64,
        segments: usize,
        segment_s: f64,
        coverage: f64,
        needed: usize,
        needed_s: f64,
    },
    /// The command sat at an input bound too often: the force acting is not the controller's.
    #[error(
        "{path}: saturated: the force sent was at an input bound in {:.1} % of the armed ticks (at most {:.0} %): lower the excitation's amplitude or band",
        fraction * 100.0,
        limit * 100.0
    )]
    Saturated { path: PathBuf, fraction: f64, limit: f64 },
    /// The regressors are nearly collinear: the law's terms cannot be told apart.
    #[error(
        "{path}: ill-conditioned: the regressors (acceleration, velocity, position, sgn velocity) have condition number {condition:.3e} (at most {limit:e}): the motion does not separate mass, damping, stiffness and friction; excite a wider band"
    )]
    IllConditioned { path: PathBuf, condition: f64, limit: f64 },
    /// The cart hardly moved, or its acceleration is lost in the differentiator's noise.
    #[error("{path}: no excitation: {reason}")]
    Unexcited { path: PathBuf, reason: String },
    #[error("{path} already exists; refusing to overwrite it")]
    ProfileExists { path: PathBuf },
    #[error("{path}: {cause}")]
    Write { path: PathBuf, cause: std::io::Error },
    #[error("the recorded profile ({source_name}) does not edit as TOML: {cause}")]
    BaseProfile { source_name: String, cause: String },
    /// The profile written would not load: a bug, caught before the file exists.
    #[error("the written profile does not validate: {0}")]
    Invalid(#[from] crate::config::ConfigError),
}
