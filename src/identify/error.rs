//! Why a recording cannot be identified from, or a profile not written: each refusal its own
//! variant with the reason in the recording's terms (spec §10.5).

use std::path::PathBuf;

use thiserror::Error;

/// Why `cartlab identify` refused a recording or did not write the profile (spec §10.5, §10.6).
#[derive(Debug, Error)]
pub enum IdentifyError {
    /// The recording could not be read or decoded.
    #[error(transparent)]
    Record(#[from] crate::record::RecordError),
    /// The recording has no session record (rate, rig, profile, settings) to interpret its ticks by.
    #[error("{path}: the recording has no session metadata (not made by cartlab, or cut before it)")]
    NoSession {
        /// The recording.
        path: PathBuf,
    },
    /// The session's recorded settings (or model) do not parse as this cartlab's.
    #[error(
        "{path}: the session's settings do not read ({cause}): recorded by a cartlab older than the identification"
    )]
    Settings {
        /// The recording.
        path: PathBuf,
        /// The parser's message, or the key that is missing.
        cause: String,
    },
    /// No tick has a recorded cart position to differentiate.
    #[error("{path}: no tick with a recorded cart position ({ticks} control ticks, {states} cart states read){why}")]
    NoPositions {
        /// The recording.
        path: PathBuf,
        /// Control ticks read.
        ticks: usize,
        /// Cart state records read.
        states: usize,
        /// The likely cause (a file cut short, damaged chunks), as a `: …` clause; empty when unknown.
        why: String,
    },
    /// The tick numbers span far more ticks than were recorded: the series was not sized from them.
    #[error(
        "{path}: tick numbers {first}..={last} span {} ticks for {ticks} recorded: a corrupt or crafted file (nothing was sized from it)",
        .last.saturating_sub(*.first).saturating_add(1)
    )]
    TickSpan {
        /// The recording.
        path: PathBuf,
        /// The lowest tick number recorded.
        first: u64,
        /// The highest tick number recorded.
        last: u64,
        /// Ticks actually recorded.
        ticks: usize,
    },
    /// The `--coverage` asked is not a number strictly between 0 and 1.
    #[error("--coverage must be a number in (0, 1), got {0}")]
    Coverage(f64),
    /// Fewer than half the ticks between the first and the last recorded with a position and
    /// a force (damaged chunks, a recorder that dropped, a file cut short).
    #[error(
        "{path}: only {:.0} % of the {span} ticks between the first and the last were recorded with a position and a force (at least {:.0} %): {lost}",
        *recorded as f64 / (*span).max(1) as f64 * 100.0,
        min_share * 100.0
    )]
    MostlyLost {
        /// The recording.
        path: PathBuf,
        /// Ticks recorded with a position and a force.
        recorded: usize,
        /// Ticks between the first and the last.
        span: usize,
        /// The least share accepted (`MIN_RECORDED_FRACTION`).
        min_share: f64,
        /// What the recording lost, as the report says it.
        lost: String,
    },
    /// Armed less than half of the recorded ticks.
    #[error(
        "{path}: armed in only {:.0} % of the {ticks} ticks: an identification needs the controller driving the cart most of the session{disarmed_by}",
        armed_fraction * 100.0
    )]
    MostlyDisarmed {
        /// The recording.
        path: PathBuf,
        /// What ended the armed time, from the recording's events (`"; the rig was disarmed …"`), or empty.
        disarmed_by: String,
        /// Fraction of the recorded ticks that were armed, in \[0, 1\].
        armed_fraction: f64,
        /// Ticks recorded with a position and a force.
        ticks: usize,
    },
    /// Too little usable data for the fit and the coverage asked.
    #[error(
        "{path}: too short: {usable_s:.1} s of armed, unsaturated ticks give {segments} held-out segments of {segment_s} s; coverage {coverage} needs {needed} (about {needed_s:.0} s of excitation; see the README, \"Identifying Δ bounds\"){disarmed_by}"
    )]
    TooShort {
        /// The recording.
        path: PathBuf,
        /// What ended the armed time, from the recording's events (`"; the rig was disarmed …"`), or empty.
        disarmed_by: String,
        /// Time covered by the usable ticks (armed, unsaturated, their whole window recorded) \[s\].
        usable_s: f64,
        /// Held-out (calibration) segments the recording gives.
        segments: usize,
        /// Length of one segment \[s\].
        segment_s: f64,
        /// The conformal coverage `C` asked.
        coverage: f64,
        /// Held-out segments `C` needs, `⌈C / (1 − C)⌉`.
        needed: usize,
        /// Excitation that would give them, fit and held-out segments alike \[s\].
        needed_s: f64,
    },
    /// The command sat at an input bound too often: the force acting is not the controller's.
    #[error(
        "{path}: saturated: the force sent was at an input bound in {:.1} % of the armed ticks (at most {:.0} %): lower the excitation's amplitude or band{disarmed_by}",
        fraction * 100.0,
        limit * 100.0
    )]
    Saturated {
        /// The recording.
        path: PathBuf,
        /// What ended the armed time, from the recording's events (`"; the rig was disarmed …"`), or empty.
        disarmed_by: String,
        /// Fraction of the armed ticks whose force sent sat at `u_min` or `u_max`.
        fraction: f64,
        /// The largest fraction accepted (`MAX_SATURATED_FRACTION`).
        limit: f64,
    },
    /// The regressors are nearly collinear: the law's terms cannot be told apart.
    #[error(
        "{path}: ill-conditioned: the regressors (acceleration, velocity, position, sgn velocity) have condition number {condition:.3e} (at most {limit:e}): the motion does not separate mass, damping, stiffness and friction; excite a wider band{disarmed_by}"
    )]
    IllConditioned {
        /// The recording.
        path: PathBuf,
        /// What ended the armed time, from the recording's events (`"; the rig was disarmed …"`), or empty.
        disarmed_by: String,
        /// Condition number of the unit-norm regressors (infinite when singular or too few rows).
        condition: f64,
        /// The largest condition number accepted (`MAX_CONDITION`).
        limit: f64,
    },
    /// The cart hardly moved, or its acceleration is lost in the differentiator's noise.
    #[error("{path}: no excitation: {reason}{disarmed_by}")]
    Unexcited {
        /// The recording.
        path: PathBuf,
        /// What ended the armed time, from the recording's events (`"; the rig was disarmed …"`), or empty.
        disarmed_by: String,
        /// Which test failed, with the measured value and the threshold.
        reason: String,
    },
    /// The profile would cross `x_max` on the recording's own disturbance (spec §10.4, the
    /// replay check): not written.
    #[error(
        "{path}: not written: pressed against x_max {x_max_mm:.2} mm under this recording's own disturbance, the profile lets the cart reach {max_x1_mm:.2} mm at t = {at_t_s:.2} s (more than one encoder count over): its bounds do not hold the data they came from; identify from a longer or calmer session, or raise delta1_max"
    )]
    ReplayCrosses {
        /// The profile that would have been written.
        path: PathBuf,
        /// The profile's x_max \[mm\].
        x_max_mm: f64,
        /// The highest position the replay reached \[mm\].
        max_x1_mm: f64,
        /// When \[s of the recording's session time\].
        at_t_s: f64,
    },
    /// The `--write-profile` target exists already: a profile is never overwritten.
    #[error("{path} already exists; refusing to overwrite it")]
    ProfileExists {
        /// The profile that would have been written.
        path: PathBuf,
    },
    /// Writing the profile failed.
    #[error("{path}: {cause}")]
    Write {
        /// The profile being written.
        path: PathBuf,
        /// The OS's error.
        cause: std::io::Error,
    },
    /// The profile text the recording holds cannot be edited as TOML (or `[model]`/`[robust]` is no table).
    #[error("the recorded profile ({source_name}) does not edit as TOML: {cause}")]
    BaseProfile {
        /// Where the recorded profile came from (its path, or `embedded:NAME`).
        source_name: String,
        /// The TOML editor's message, or the key that is not a table.
        cause: String,
    },
    /// The profile written would not load: a bug, caught before the file exists.
    #[error("the written profile does not validate: {0}")]
    Invalid(#[from] crate::config::ConfigError),
}
