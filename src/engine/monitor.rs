//! What a run did, as the operator reads it at the end: the session monitor keeps the
//! figures the loop does not need (worst x1 against x_max, intents applied and refused, the
//! event log) and [`RunSummary`] is what `cartlab run --headless` prints.

use serde::Serialize;

use crate::control::ControllerKind;
use crate::vocab::{EventRecord, LinkHealth};

/// What a run did (printed by `cartlab run --headless`).
#[derive(Debug, Clone, Serialize)]
pub struct RunSummary {
    pub backend: String,
    pub mode: String,
    pub rate_hz: f64,
    pub ticks: u64,
    pub duration_s: f64,
    pub period_error_p50_us: f64,
    pub period_error_p99_us: f64,
    pub period_error_max_us: f64,
    pub missed_deadlines: u64,
    /// The control step: sample arrival → just before the send \[µs\].
    pub step_p50_us: f64,
    pub step_p99_us: f64,
    pub solve_p99_us: f64,
    /// Sample → just after the send (on the simulator, with its integration) \[µs\].
    pub latency_p99_us: f64,
    pub controller: ControllerKind,
    /// Largest x1 \[m\]: where the backend knows the truth (the simulator), the true peak
    /// over each hold, seen on the plant's RK4 substeps; else the estimate at each tick.
    pub max_x1_m: f64,
    pub x1_source: &'static str,
    pub x_max_m: f64,
    /// Ticks whose x1 (the true peak over the hold, where known) exceeded the x_max then
    /// in force by more than one encoder count.
    pub violations: u64,
    pub infeasible_ticks: u64,
    pub intents_applied: u64,
    pub intents_refused: u64,
    /// Script intents timed after the session's end, never run.
    pub script_steps_not_run: usize,
    pub events: Vec<EventRecord>,
    pub tap_dropped: u64,
    /// Records the live view (`--foxglove`) dropped: its queue was full while watched.
    pub live_dropped: u64,
    pub realtime_scheduling: bool,
    /// Process CPU time over wall time [% of one core].
    pub cpu_percent: f64,
    /// The bridge link's health at the end (bridges only).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub link: Option<LinkHealth>,
}

/// The running figures behind a [`RunSummary`].
pub(super) struct SessionMonitor {
    pub max_x1: f64,
    pub violations: u64,
    pub applied: u64,
    pub refused: u64,
    pub events: Vec<EventRecord>,
}

impl Default for SessionMonitor {
    fn default() -> Self {
        Self { max_x1: f64::MIN, violations: 0, applied: 0, refused: 0, events: Vec::new() }
    }
}

impl SessionMonitor {
    /// One tick's x1 (the true peak over its hold where known) against the `x_max` in
    /// force; a violation is more than one encoder count above it (spec §7's verdict).
    pub fn observe_x1(&mut self, x1: f64, x_max: f64, one_count_m: f64) {
        self.max_x1 = self.max_x1.max(x1);
        if x1 > x_max + one_count_m {
            self.violations += 1;
        }
    }

    pub fn intent(&mut self, applied: bool) {
        if applied {
            self.applied += 1;
        } else {
            self.refused += 1;
        }
    }
}
