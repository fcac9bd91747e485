//! The message of every recorded topic and the session's metadata. The data the engine hands
//! its taps is the house's shared vocabulary (`crate::vocab`); this file only says how the
//! recorder writes it.

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

use crate::control::{ControllerKind, QpStatus, SolverKind};
use crate::vocab::SafetyState;

/// Session metadata written once (MCAP metadata record `session`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SessionInfo {
    pub rig_name: String,
    pub rig_source: String,
    pub backend: String,
    pub profile_source: String,
    /// The controller settings in force at the start, as JSON (for a reviewer to see what
    /// ran, and for review mode to read the input bounds from).
    pub profile: String,
    pub cartlab_version: String,
    pub rate_hz: f64,
    pub start_unix_ns: u64,
    /// The settings the session started with as its controllers ran them (the profile at the
    /// session's rate, with the sampling fields the rig and the rate fill in), JSON of
    /// `QpSettings` (its schema in `settings_schema`); empty in older recordings.
    pub settings: String,
    /// JSON schema of `settings` and of every `/control/params` message's `settings`.
    pub settings_schema: String,
    /// `x_max` \[m\] at the start (NaN in older recordings).
    pub x_max_m: f64,
    /// The nominal model (m̃, c̃, k̃) as JSON.
    pub model: String,
    /// The profile's and the rig's files as read.
    pub profile_text: String,
    pub rig_text: String,
}

impl SessionInfo {
    /// The input bounds `(u_min, u_max)` \[N\] in force when the session started, read from
    /// the settings the session recorded (`profile` is their JSON); `None` for a recording
    /// that kept only their debug text (cartlab before 0.1's composition root).
    pub fn input_bounds_n(&self) -> Option<(f64, f64)> {
        let v: serde_json::Value = serde_json::from_str(&self.profile).ok()?;
        let first = |k: &str| v.get(k)?.get(0)?.as_f64();
        Some((first("u_min")?, first("u_max")?))
    }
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

        /// The value of a float field that older recordings lack: NaN, "not recorded".
        pub fn absent() -> f64 {
            f64::NAN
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

    /// `/sim/truth`: the simulator's true state at the end of the tick's hold, and what
    /// cart 1 did during the hold on the plant's RK4 substeps.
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
        /// Highest x1 during the hold \[m\]; NaN (absent) in recordings made before it was
        /// recorded.
        #[serde(default = "nullable::absent", deserialize_with = "nullable::f64")]
        #[schemars(with = "Option<f64>")]
        pub x1_peak_m: f64,
        /// Time x1 spent above the x_max in force during the hold \[s\]; NaN (absent) in
        /// older recordings.
        #[serde(default = "nullable::absent", deserialize_with = "nullable::f64")]
        #[schemars(with = "Option<f64>")]
        pub above_s: f64,
    }

    /// `/control/tick`: the tick report (spec §6) and what was sent.
    #[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
    pub struct TickMsg {
        pub tick: u64,
        pub t_s: f64,
        pub controller: ControllerKind,
        /// The solver that answered this tick (the exact one when clarabel could not,
        /// spec §5); absent in recordings made before it was recorded.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        pub solver: Option<SolverKind>,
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
