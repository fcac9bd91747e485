//! What the engine hands its taps each tick and at every intent, event and second: plain
//! data; a tick record is `Copy` and crosses a bounded channel without allocating. The
//! recorder turns it into per-topic messages on its own thread (`record::convert`).

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

use super::events::{EventRecord, SafetyState};
use super::io::MAX_CHANNELS;
use super::link::LinkHealth;
use crate::control::{ControllerKind, TickReport};

/// Everything about one tick (engine → taps).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TickRecord {
    pub tick: u64,
    /// Session time of the sample \[s\].
    pub t_s: f64,
    pub sample_seq: u32,
    pub sample_t_us: u64,
    pub counts: [i32; MAX_CHANNELS],
    pub channels: u8,
    pub status: u8,
    pub x_m: [f64; MAX_CHANNELS],
    pub v_m_s: [f64; MAX_CHANNELS],
    /// True state (simulator only).
    pub truth: Option<Truth>,
    pub x_d_m: f64,
    pub x_max_m: f64,
    pub report: TickReport,
    /// What was sent: the DAC code and the force it stands for, after the safety layer.
    pub dac: i32,
    pub u_sent_n: f64,
    pub safety: SafetyState,
    /// Sample → command latency, to just after the send \[µs\].
    pub latency_us: f64,
    /// Lateness of the tick against its deadline \[µs\] (0 when backend-paced or lock-step).
    pub period_error_us: f64,
}

/// The simulator's true state at the end of the hold just applied, and what cart 1 did
/// during it, seen on the plant's RK4 substeps (`plant::HoldWatch`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct Truth {
    pub carts: u8,
    pub x_m: [f64; MAX_CHANNELS],
    pub v_m_s: [f64; MAX_CHANNELS],
    /// Highest true x1 during the hold \[m\] (≥ `x_m[0]`, its end point).
    pub x1_peak_m: f64,
    /// Time the true x1 spent above the watch level (the x_max in force) during the hold \[s\].
    pub above_s: f64,
}

/// Who asked for an intent.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "kebab-case")]
pub enum IntentSource {
    Script,
    Operator,
    Cli,
    Engine,
    Test,
}

/// `/control/params`: every intent, applied or refused.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct ParamRecord {
    pub tick: u64,
    pub t_s: f64,
    pub source: IntentSource,
    /// The intent as the operator would write it, e.g. `set x_max = 0.008`.
    pub intent: String,
    pub applied: bool,
    /// Why it was refused.
    pub reason: Option<String>,
    /// Controller and parameters in force after the intent.
    pub controller: ControllerKind,
    pub x_d_m: f64,
    pub x_max_m: f64,
    pub delta1_max: f64,
    pub delta2_max: f64,
    /// Every controller setting in force after the intent (gains, bounds, poles, Δ2min, the
    /// sampled-data fields), structured: with the session metadata's nominal model, what a
    /// reviewer needs to re-solve any tick from the recording alone. `None` in recordings made
    /// before cartlab recorded it.
    #[serde(default)]
    pub settings: Option<crate::control::QpSettings>,
}

/// `/loop/stats` (1 Hz): cumulative loop health.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct StatsRecord {
    pub t_s: f64,
    pub ticks: u64,
    pub period_error_p50_us: f64,
    pub period_error_p99_us: f64,
    pub period_error_max_us: f64,
    pub missed_deadlines: u64,
    pub latency_p50_us: f64,
    pub latency_p99_us: f64,
    pub solve_p99_us: f64,
    /// The control step, sample arrival → just before the send (without the backend's
    /// send: on the simulator, without its integration) \[µs\].
    pub step_p50_us: f64,
    pub step_p99_us: f64,
    /// Ticks the recorder could not take (its queue was full) since the start.
    pub recorder_dropped: u64,
    /// Records the live view (`--foxglove`) could not take since the start: its queue was
    /// full while a client was subscribed. Absent (0) in recordings made before it existed.
    #[serde(default)]
    pub live_dropped: u64,
    /// Armed ticks whose QP had no solution (full braking) since the start. Recordings made
    /// before issue 26 counted every tick here.
    pub infeasible_ticks: u64,
    /// The same over the ticks not armed (the controller runs, nothing is driven). Absent (0)
    /// in recordings made before it existed.
    #[serde(default)]
    pub disarmed_infeasible_ticks: u64,
    /// The bridge link's health (serial and UDP backends; absent for the simulator).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub link: Option<LinkHealth>,
}

/// What the engine sends its taps.
// A tick is by far the largest variant and also by far the most frequent: boxing it would
// allocate on the control path every tick, which is exactly what this type exists to avoid.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone)]
pub enum RecordMsg {
    Tick(TickRecord),
    Param(ParamRecord),
    Event(EventRecord),
    Stats(StatsRecord),
}
