//! What the engine hands its taps (recorder, UI, stats) each tick, and the message of every
//! recorded topic. Plain data: a tick record is `Copy` and crosses a bounded channel without
//! allocating; the recorder turns it into the per-topic messages on its own thread.

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

use crate::control::{ControllerKind, QpStatus};
use crate::rig::convert::MAX_CHANNELS;

/// The safety layer's state (engine `safety`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "kebab-case")]
pub enum SafetyState {
    Disarmed,
    Armed,
    /// Latched until a reset.
    EStop,
    /// No sample for the watchdog period: zero command until samples return.
    Watchdog,
}

/// Everything about one tick (engine → taps).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TickRecord {
    pub tick: u64,
    /// Session time of the sample [s].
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
    pub report: crate::control::TickReport,
    /// What was sent: the DAC code and the force it stands for, after the safety layer.
    pub dac: i32,
    pub u_sent_n: f64,
    pub safety: SafetyState,
    /// Sample → command latency [µs].
    pub latency_us: f64,
    /// Lateness of the tick against its deadline [µs] (0 when backend-paced or lock-step).
    pub period_error_us: f64,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct Truth {
    pub carts: u8,
    pub x_m: [f64; MAX_CHANNELS],
    pub v_m_s: [f64; MAX_CHANNELS],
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
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "kebab-case")]
pub enum EventKind {
    Armed,
    Disarmed,
    EStop,
    Reset,
    TravelLimit,
    WatchdogTrip,
    WatchdogClear,
    NonFinite,
    Infeasible,
    ControllerChanged,
    Refused,
    RecorderDropped,
    Panic,
    Shutdown,
    /// The link to a bridge failed (serial port gone, socket error): watchdog state.
    LinkDown,
    /// The link is back (a serial port reopened).
    LinkUp,
    /// The bridge's Hello: who it is, or why its samples are not used.
    BridgeHello,
    /// An Error message from the bridge (logged, never acted on).
    BridgeError,
}

/// `/events`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct EventRecord {
    pub tick: u64,
    pub t_s: f64,
    pub kind: EventKind,
    pub message: String,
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
    pub step_p50_us: f64,
    pub step_p99_us: f64,
    /// Ticks the recorder could not take (its queue was full) since the start.
    pub recorder_dropped: u64,
    pub infeasible_ticks: u64,
    /// The bridge link's health (serial and UDP backends; absent for the simulator).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub link: Option<LinkHealth>,
}

/// Health of the console ↔ bridge link, cumulative since the session started (rigs/README.md,
/// "Bridge wire protocol"). Every frame that arrives is counted once: in `frames_ok` or in one
/// of the error counters.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize, JsonSchema)]
pub struct LinkHealth {
    /// The link is up (port open, socket bound).
    pub up: bool,
    /// A Hello of this protocol version matching the rig file has been received.
    pub hello: bool,
    pub frames_ok: u64,
    pub crc_errors: u64,
    /// Runs that were not a COBS frame (garbage on the line, a datagram without its delimiter).
    pub framing_errors: u64,
    /// Intact frames that are not a valid message (type, version, length, fields).
    pub decode_errors: u64,
    pub overlong: u64,
    /// UDP datagrams from an address other than the bridge's, dropped.
    pub foreign_datagrams: u64,
    /// Samples used.
    pub samples: u64,
    /// Samples never received (gaps in seq).
    pub missed_samples: u64,
    /// Duplicate or stale samples dropped.
    pub stale_samples: u64,
    /// Samples that arrived more than 1.5 sampling periods after the one before.
    pub late_samples: u64,
    /// Samples dropped because no matching Hello had been received yet.
    pub samples_before_hello: u64,
    /// Error messages received from the bridge.
    pub bridge_errors: u64,
    /// Commands and Pings not sent because the line could not take them.
    pub tx_dropped: u64,
    /// Times the link went down, and came back.
    pub disconnects: u64,
    pub reconnects: u64,
    /// Ping → Pong round trip of the link alone [µs] (0 before the first Pong).
    pub rtt_p50_us: f64,
    pub rtt_p99_us: f64,
    pub pongs: u64,
}

impl LinkHealth {
    /// Every frame that did not make a message.
    pub fn bad_frames(&self) -> u64 {
        self.crc_errors + self.framing_errors + self.decode_errors + self.overlong
    }
}

/// Session metadata written once (MCAP metadata record `session`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SessionInfo {
    pub rig_name: String,
    pub rig_source: String,
    pub backend: String,
    pub profile_source: String,
    /// The profile as TOML-ish text (for a reviewer to see what ran).
    pub profile: String,
    pub cartlab_version: String,
    pub rate_hz: f64,
    pub start_unix_ns: u64,
}

/// What the engine sends the recorder.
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

/// Message schemas of the per-topic JSON (built from a tick on the recorder thread).
///
/// Non-finite floats in the per-tick messages (a NaN state, the report of a tick that solved
/// nothing) are written as JSON `null` — JSON has no NaN — and read back as NaN: the float
/// fields of [`topics::StateMsg`], [`topics::TruthMsg`] and [`topics::TickMsg`] (all but
/// `t_s`) accept `null`, and their JSON schemas say `["number", "null"]`.
pub mod topics {
    use super::*;

    /// Deserializers that read the `null` serde_json writes for a non-finite float as NaN.
    mod nullable {
        use serde::{Deserialize, Deserializer};

        pub fn f64<'de, D: Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
            Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN))
        }

        pub fn vec_f64<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<f64>, D::Error> {
            let v = Vec::<Option<f64>>::deserialize(d)?;
            Ok(v.into_iter().map(|x| x.unwrap_or(f64::NAN)).collect())
        }
    }

    pub const SAMPLE: &str = "/cart/sample";
    pub const STATE: &str = "/cart/state";
    pub const TRUTH: &str = "/sim/truth";
    pub const TICK: &str = "/control/tick";
    pub const PARAMS: &str = "/control/params";
    pub const EVENTS: &str = "/events";
    pub const STATS: &str = "/loop/stats";

    /// `/cart/sample`: raw counts as the rig sent them.
    #[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
    pub struct SampleMsg {
        pub tick: u64,
        pub t_s: f64,
        pub seq: u32,
        pub rig_t_us: u64,
        pub counts: Vec<i32>,
        pub status: u8,
    }

    /// `/cart/state`: the estimate [m, m/s].
    #[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
    pub struct StateMsg {
        pub tick: u64,
        pub t_s: f64,
        #[serde(deserialize_with = "nullable::vec_f64")]
        #[schemars(with = "Vec<Option<f64>>")]
        pub x_m: Vec<f64>,
        #[serde(deserialize_with = "nullable::vec_f64")]
        #[schemars(with = "Vec<Option<f64>>")]
        pub v_m_s: Vec<f64>,
    }

    /// `/sim/truth`: the simulator's true state.
    #[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
    pub struct TruthMsg {
        pub tick: u64,
        pub t_s: f64,
        #[serde(deserialize_with = "nullable::vec_f64")]
        #[schemars(with = "Vec<Option<f64>>")]
        pub x_m: Vec<f64>,
        #[serde(deserialize_with = "nullable::vec_f64")]
        #[schemars(with = "Vec<Option<f64>>")]
        pub v_m_s: Vec<f64>,
    }

    /// `/control/tick`: the tick report (control-spec §6) and what was sent.
    #[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
    pub struct TickMsg {
        pub tick: u64,
        pub t_s: f64,
        pub controller: ControllerKind,
        pub status: QpStatus,
        pub fallback: bool,
        #[serde(deserialize_with = "nullable::f64")]
        #[schemars(with = "Option<f64>")]
        pub x_d_m: f64,
        #[serde(deserialize_with = "nullable::f64")]
        #[schemars(with = "Option<f64>")]
        pub x_max_m: f64,
        #[serde(deserialize_with = "nullable::f64")]
        #[schemars(with = "Option<f64>")]
        pub v: f64,
        #[serde(deserialize_with = "nullable::f64")]
        #[schemars(with = "Option<f64>")]
        pub h: f64,
        #[serde(deserialize_with = "nullable::f64")]
        #[schemars(with = "Option<f64>")]
        pub h_dot: f64,
        pub b_recip: Option<f64>,
        #[serde(deserialize_with = "nullable::f64")]
        #[schemars(with = "Option<f64>")]
        pub delta_slack: f64,
        #[serde(deserialize_with = "nullable::f64")]
        #[schemars(with = "Option<f64>")]
        pub mu: f64,
        #[serde(deserialize_with = "nullable::f64")]
        #[schemars(with = "Option<f64>")]
        pub u_qp_n: f64,
        #[serde(deserialize_with = "nullable::f64")]
        #[schemars(with = "Option<f64>")]
        pub u_n: f64,
        #[serde(deserialize_with = "nullable::f64")]
        #[schemars(with = "Option<f64>")]
        pub u_sent_n: f64,
        pub dac: i32,
        #[serde(deserialize_with = "nullable::f64")]
        #[schemars(with = "Option<f64>")]
        pub mu_v: f64,
        #[serde(deserialize_with = "nullable::f64")]
        #[schemars(with = "Option<f64>")]
        pub mu_b: f64,
        #[serde(deserialize_with = "nullable::f64")]
        #[schemars(with = "Option<f64>")]
        pub clf_condition: f64,
        #[serde(deserialize_with = "nullable::f64")]
        #[schemars(with = "Option<f64>")]
        pub barrier_condition: f64,
        pub active_rows: String,
        pub iterations: u32,
        #[serde(deserialize_with = "nullable::f64")]
        #[schemars(with = "Option<f64>")]
        pub solve_time_us: f64,
        #[serde(deserialize_with = "nullable::f64")]
        #[schemars(with = "Option<f64>")]
        pub w_monitor: f64,
        pub safety: SafetyState,
        #[serde(deserialize_with = "nullable::f64")]
        #[schemars(with = "Option<f64>")]
        pub latency_us: f64,
        #[serde(deserialize_with = "nullable::f64")]
        #[schemars(with = "Option<f64>")]
        pub period_error_us: f64,
    }
}
