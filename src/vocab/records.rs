//! What the engine hands its taps each tick and at every intent, event and second: plain
//! data; a tick record is `Copy` and crosses a bounded channel without allocating. The
//! recorder turns it into per-topic messages on its own thread (`record::topic`).

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

use super::events::{EventRecord, SafetyState};
use super::io::MAX_CHANNELS;
use super::link::LinkHealth;
use crate::control::{ControllerKind, TickReport};

/// Everything about one tick (engine → taps).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TickRecord {
    /// Tick number, from 0: one per sample answered.
    pub tick: u64,
    /// Session time of the sample \[s\].
    pub t_s: f64,
    /// The rig's sequence number of the sample (`Sample::seq`), which the command echoes.
    pub sample_seq: u32,
    /// Rig time of the sample \[µs\] (`Sample::t_us`: the rig's clock, not the session's).
    pub sample_t_us: u64,
    /// Encoder counts per channel, as sampled.
    pub counts: [i32; MAX_CHANNELS],
    /// Encoder channels the sample carries.
    pub channels: u8,
    /// The sample's status bits (see `rigs/README.md`).
    pub status: u8,
    /// Estimated position per cart: the counts scaled by counts_per_m \[m\].
    pub x_m: [f64; MAX_CHANNELS],
    /// Estimated velocity per cart: the low-passed difference of the positions \[m/s\].
    pub v_m_s: [f64; MAX_CHANNELS],
    /// True state (simulator only).
    pub truth: Option<Truth>,
    /// Set point x_d of cart 1 in force at this tick \[m\].
    pub x_d_m: f64,
    /// Barrier bound x_max in force at this tick \[m\].
    pub x_max_m: f64,
    /// The controller's report for the tick: QP status, h, δ, the force before and after saturation.
    pub report: TickReport,
    /// What was sent: the DAC code and the force it stands for, after the safety layer.
    pub dac: i32,
    /// The force the sent DAC code stands for \[N\] (0 when the safety layer sent a zero command).
    pub u_sent_n: f64,
    /// The safety layer's state after its verdict on this tick.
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
    /// Carts in the simulated plant (at most `MAX_CHANNELS`); the array entries past them are 0.
    pub carts: u8,
    /// True position per cart at the end of the hold \[m\].
    pub x_m: [f64; MAX_CHANNELS],
    /// True velocity per cart at the end of the hold \[m/s\].
    pub v_m_s: [f64; MAX_CHANNELS],
    /// Highest true x1 during the hold \[m\] (≥ `x_m[0]`, its end point).
    pub x1_peak_m: f64,
    /// Time the true x1 spent above the watch level (the x_max in force) during the hold \[s\].
    pub above_s: f64,
    /// The table's acceleration at the end of the hold \[m/s²\] (spec §7; 0 on a still table).
    #[serde(default)]
    pub table_accel_m_s2: f64,
}

/// Who asked for an intent.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "kebab-case")]
pub enum IntentSource {
    /// The session's `--script` file of timed intents.
    Script,
    /// The operator at the console (a key, an edit).
    Operator,
    /// The command line that started the session.
    Cli,
    /// The engine itself.
    Engine,
    /// A test driving the engine.
    Test,
}

/// `/control/params`: every intent, applied or refused.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct ParamRecord {
    /// Tick at whose boundary the intent was applied or refused.
    pub tick: u64,
    /// Session time of that tick \[s\].
    pub t_s: f64,
    /// Who asked for the intent.
    pub source: IntentSource,
    /// The intent as the operator would write it, e.g. `set x_max = 0.008`.
    pub intent: String,
    /// The intent took effect (else `reason` says why not).
    pub applied: bool,
    /// Why it was refused.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reason: Option<String>,
    /// Controller and parameters in force after the intent.
    pub controller: ControllerKind,
    /// Set point x_d of cart 1 in force after the intent \[m\].
    pub x_d_m: f64,
    /// Barrier bound x_max in force after the intent \[m\].
    pub x_max_m: f64,
    /// Δ1max, the bound on each component of the uncertainty Δ1, in force after the intent \[m/s²\].
    pub delta1_max: f64,
    /// Δ2max, the upper bound of the input-gain uncertainty Δ2, in force after the intent (dimensionless).
    pub delta2_max: f64,
    /// Every controller setting in force after the intent (gains, bounds, poles, Δ2min, the
    /// sampled-data fields), structured: with the session metadata's nominal model, what a
    /// reviewer needs to re-solve any tick from the recording alone. `None` in recordings made
    /// before cartlab recorded it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub settings: Option<crate::control::QpSettings>,
}

/// `/loop/stats` (1 Hz): cumulative loop health.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct StatsRecord {
    /// Loop tick the snapshot was taken at (the next tick's number, as events carry it), so
    /// the statistics join the other topics on `tick`; 0 in recordings made before it was.
    #[serde(default)]
    pub tick: u64,
    /// Session time of the snapshot \[s\].
    pub t_s: f64,
    /// Ticks run since the start (samples answered).
    pub ticks: u64,
    /// Median lateness of a host-paced real-time tick against its deadline \[µs\] (0 when none was measured).
    pub period_error_p50_us: f64,
    /// 99th percentile of the same lateness \[µs\].
    pub period_error_p99_us: f64,
    /// Largest lateness of such a tick \[µs\].
    pub period_error_max_us: f64,
    /// Host-paced real-time ticks whose command went out after the next deadline, since the start.
    pub missed_deadlines: u64,
    /// Median sample → command latency, to just after the send \[µs\].
    pub latency_p50_us: f64,
    /// 99th percentile of the same latency \[µs\].
    pub latency_p99_us: f64,
    /// 99th percentile of the QP solve time \[µs\].
    pub solve_p99_us: f64,
    /// The control step, sample arrival → just before the send (without the backend's
    /// send: on the simulator, without its integration) \[µs\].
    pub step_p50_us: f64,
    /// 99th percentile of the control step \[µs\].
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
    /// Everything about one tick, sent every tick.
    Tick(TickRecord),
    /// An intent, applied or refused (`/control/params`).
    Param(ParamRecord),
    /// An entry of the event log (`/events`).
    Event(EventRecord),
    /// Cumulative loop health, once a second and at the end (`/loop/stats`).
    Stats(StatsRecord),
}
