//! The message of every recorded topic and the session's metadata. The data the engine hands
//! its taps is the house's shared vocabulary (`crate::vocab`); this file only says how the
//! recorder writes it.

use std::collections::BTreeMap;

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

use crate::control::{ControllerKind, QpStatus, SolverKind};
use crate::vocab::SafetyState;

/// Session metadata written once (MCAP metadata record `session`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SessionInfo {
    /// The rig's name (its rig file's `name`).
    pub rig_name: String,
    /// Path of the rig file the session read.
    pub rig_source: String,
    /// What the loop ran against: `simulator`, or the bridge link (serial or UDP) and its sample rate.
    pub backend: String,
    /// Where the profile came from: its path, or `embedded:NAME` for a built-in one.
    pub profile_source: String,
    /// The controller settings in force at the start, as JSON (for a reviewer to see what
    /// ran, and for review mode to read the input bounds from).
    pub profile: String,
    /// Version of cartlab that recorded the session.
    pub cartlab_version: String,
    /// The loop rate the session ran at \[Hz\] (NaN when the metadata lacks it).
    pub rate_hz: f64,
    /// Wall-clock start of the session, Unix time \[ns\]: session time 0, the origin of every log time.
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
    /// The rig file's text as read.
    pub rig_text: String,
}

impl SessionInfo {
    /// The session as the string map of the `session` metadata record (`from_metadata` reads
    /// it back).
    pub fn to_metadata(&self) -> BTreeMap<String, String> {
        let mut m = BTreeMap::new();
        m.insert("rig_name".into(), self.rig_name.clone());
        m.insert("rig_source".into(), self.rig_source.clone());
        m.insert("backend".into(), self.backend.clone());
        m.insert("profile_source".into(), self.profile_source.clone());
        m.insert("profile".into(), self.profile.clone());
        m.insert("cartlab_version".into(), self.cartlab_version.clone());
        // `{}` of an f64 is the shortest text that parses back to the same value.
        m.insert("rate_hz".into(), self.rate_hz.to_string());
        m.insert("start_unix_ns".into(), self.start_unix_ns.to_string());
        m.insert("settings".into(), self.settings.clone());
        m.insert("settings_schema".into(), self.settings_schema.clone());
        m.insert("x_max_m".into(), self.x_max_m.to_string());
        m.insert("model".into(), self.model.clone());
        m.insert("profile_text".into(), self.profile_text.clone());
        m.insert("rig_text".into(), self.rig_text.clone());
        m
    }

    /// The session from its `session` metadata record: a missing key reads as empty (a number
    /// as NaN or 0), so an older recording still opens.
    pub fn from_metadata(m: &BTreeMap<String, String>) -> SessionInfo {
        let s = |k: &str| m.get(k).cloned().unwrap_or_default();
        SessionInfo {
            rig_name: s("rig_name"),
            rig_source: s("rig_source"),
            backend: s("backend"),
            profile_source: s("profile_source"),
            profile: s("profile"),
            cartlab_version: s("cartlab_version"),
            rate_hz: m.get("rate_hz").and_then(|v| v.parse().ok()).unwrap_or(f64::NAN),
            start_unix_ns: m.get("start_unix_ns").and_then(|v| v.parse().ok()).unwrap_or(0),
            settings: s("settings"),
            settings_schema: s("settings_schema"),
            x_max_m: m.get("x_max_m").and_then(|v| v.parse().ok()).unwrap_or(f64::NAN),
            model: s("model"),
            profile_text: s("profile_text"),
            rig_text: s("rig_text"),
        }
    }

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
/// JSON has no NaN. A scalar float with no number this tick (the report of a tick that solved
/// nothing, a reciprocal term of the exponential barrier) is left out of the message and read
/// back as NaN, and so is an optional field without a value: no field is ever `null`, which is
/// what lets the schemas say one type per field (the viewers' subset, module `schema`). A
/// non-finite element of a per-channel vector (a NaN state) cannot be left out: it is written
/// `null` and read back as NaN. Older recordings wrote `null` for scalars too; they read the
/// same.
pub mod topics {
    use super::*;

    /// Deserializers that read the `null` serde_json writes for a non-finite float as NaN.
    pub(crate) mod nullable {
        use serde::{Deserialize, Deserializer};

        pub fn f64<'de, D: Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
            Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN))
        }

        pub fn vec_f64<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<f64>, D::Error> {
            let v = Vec::<Option<f64>>::deserialize(d)?;
            Ok(v.into_iter().map(|x| x.unwrap_or(f64::NAN)).collect())
        }

        /// The value of a float field that is absent: NaN, "no number this tick" (or "not
        /// recorded", in older recordings).
        pub fn absent() -> f64 {
            f64::NAN
        }

        /// Whether a float has no JSON number (NaN, ±∞): then its field is left out.
        pub fn no_number(x: &f64) -> bool {
            !x.is_finite()
        }
    }

    /// Topic of the raw samples as the rig sent them (`SampleMsg`).
    pub const SAMPLE: &str = "/cart/sample";
    /// Topic of the estimated state (`StateMsg`).
    pub const STATE: &str = "/cart/state";
    /// Topic of the simulator's true state, recorded only from a simulator (`TruthMsg`).
    pub const TRUTH: &str = "/sim/truth";
    /// Topic of the per-tick controller report and command (`TickMsg`).
    pub const TICK: &str = "/control/tick";
    /// Topic of every intent, applied or refused, with the settings in force after it (`ParamRecord`).
    pub const PARAMS: &str = "/control/params";
    /// Topic of the session's events: arming, e-stops, trips, refusals (`EventRecord`).
    pub const EVENTS: &str = "/events";
    /// Topic of the loop's cumulative health, once a second (`StatsRecord`).
    pub const STATS: &str = "/loop/stats";

    /// `/cart/sample`: raw counts as the rig sent them.
    #[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
    pub struct SampleMsg {
        /// Loop tick the sample was processed in (from 0, one per sample received).
        pub tick: u64,
        /// Session time of the sample \[s\].
        pub t_s: f64,
        /// The rig's sequence number of the sample (incremented for every sample it sends).
        pub seq: u32,
        /// The rig's own clock at the sample \[µs\] (any origin, e.g. the bridge's power-up).
        pub rig_t_us: u64,
        /// Encoder counts, one per channel (cut to the rig's channel count).
        pub counts: Vec<i32>,
        /// The rig's status bits (amplifier fault, limit switch, watchdog, armed, …; `rigs/README.md`).
        pub status: u8,
    }

    /// `/cart/state`: the estimate [m, m/s].
    #[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
    pub struct StateMsg {
        /// Loop tick of the estimate.
        pub tick: u64,
        /// Session time of the sample it was estimated from \[s\].
        pub t_s: f64,
        /// Estimated position per channel \[m\] (channel 0 is cart 1's x1).
        #[serde(deserialize_with = "nullable::vec_f64")]
        #[schemars(with = "Vec<Option<f64>>")]
        pub x_m: Vec<f64>,
        /// Estimated velocity per channel \[m/s\].
        #[serde(deserialize_with = "nullable::vec_f64")]
        #[schemars(with = "Vec<Option<f64>>")]
        pub v_m_s: Vec<f64>,
    }

    /// `/sim/truth`: the simulator's true state at the end of the tick's hold, and what
    /// cart 1 did during the hold on the plant's RK4 substeps.
    #[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
    pub struct TruthMsg {
        /// Loop tick whose hold this truth ends.
        pub tick: u64,
        /// Session time of that tick's sample \[s\] (the state itself is at the end of its hold).
        pub t_s: f64,
        /// True position of each simulated cart at the end of the hold \[m\] (index 0 is cart 1).
        #[serde(deserialize_with = "nullable::vec_f64")]
        #[schemars(with = "Vec<Option<f64>>")]
        pub x_m: Vec<f64>,
        /// True velocity of each simulated cart at the end of the hold \[m/s\].
        #[serde(deserialize_with = "nullable::vec_f64")]
        #[schemars(with = "Vec<Option<f64>>")]
        pub v_m_s: Vec<f64>,
        /// Highest x1 during the hold \[m\]; NaN (absent) in recordings made before it was
        /// recorded.
        #[serde(
            default = "nullable::absent",
            deserialize_with = "nullable::f64",
            skip_serializing_if = "nullable::no_number"
        )]
        #[schemars(with = "Option<f64>")]
        pub x1_peak_m: f64,
        /// Time x1 spent above the x_max in force during the hold \[s\]; NaN (absent) in
        /// older recordings.
        #[serde(
            default = "nullable::absent",
            deserialize_with = "nullable::f64",
            skip_serializing_if = "nullable::no_number"
        )]
        #[schemars(with = "Option<f64>")]
        pub above_s: f64,
        /// The table's acceleration at the end of the hold \[m/s²\] (spec §7: 0 on a still
        /// table); NaN (absent) in recordings made before it was recorded.
        #[serde(
            default = "nullable::absent",
            deserialize_with = "nullable::f64",
            skip_serializing_if = "nullable::no_number"
        )]
        #[schemars(with = "Option<f64>")]
        pub table_accel_m_s2: f64,
    }

    /// `/control/tick`: the tick report (spec §6) and what was sent.
    #[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
    pub struct TickMsg {
        /// Loop tick number (from 0, one per sample received).
        pub tick: u64,
        /// Session time of the tick's sample \[s\].
        pub t_s: f64,
        /// The controller that ran this tick, by its stable `ControllerKind` name.
        pub controller: ControllerKind,
        /// The solver that answered this tick (the exact one when clarabel could not,
        /// spec §5); absent in recordings made before it was recorded.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        pub solver: Option<SolverKind>,
        /// How the QP ended: solved, infeasible, solver-failed or invalid-state.
        pub status: QpStatus,
        /// Whether the command is the full-braking fallback instead of the QP's answer (spec §5).
        pub fallback: bool,
        /// Set point x_d in force at this tick \[m\].
        #[serde(
            default = "nullable::absent",
            deserialize_with = "nullable::f64",
            skip_serializing_if = "nullable::no_number"
        )]
        #[schemars(with = "Option<f64>")]
        pub x_d_m: f64,
        /// `x_max` in force at this tick \[m\].
        #[serde(
            default = "nullable::absent",
            deserialize_with = "nullable::f64",
            skip_serializing_if = "nullable::no_number"
        )]
        #[schemars(with = "Option<f64>")]
        pub x_max_m: f64,
        /// RES-CLF value `V(η) = ηᵀ P_ε η`.
        #[serde(
            default = "nullable::absent",
            deserialize_with = "nullable::f64",
            skip_serializing_if = "nullable::no_number"
        )]
        #[schemars(with = "Option<f64>")]
        pub v: f64,
        /// Barrier `h = x_max − x1` as the controller saw it \[m\].
        #[serde(
            default = "nullable::absent",
            deserialize_with = "nullable::f64",
            skip_serializing_if = "nullable::no_number"
        )]
        #[schemars(with = "Option<f64>")]
        pub h: f64,
        /// Barrier rate `ḣ = −ẋ1` \[m/s\].
        #[serde(
            default = "nullable::absent",
            deserialize_with = "nullable::f64",
            skip_serializing_if = "nullable::no_number"
        )]
        #[schemars(with = "Option<f64>")]
        pub h_dot: f64,
        /// Reciprocal barrier `B = 1/h1` \[s/m\]; absent unless the reciprocal form is in use.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        pub b_recip: Option<f64>,
        /// CLF slack δ (on a fallback tick: the CLF violation the command implies, at least 0).
        #[serde(
            default = "nullable::absent",
            deserialize_with = "nullable::f64",
            skip_serializing_if = "nullable::no_number"
        )]
        #[schemars(with = "Option<f64>")]
        pub delta_slack: f64,
        /// Virtual input μ, the commanded nominal `ẍ1` \[m/s²\].
        #[serde(
            default = "nullable::absent",
            deserialize_with = "nullable::f64",
            skip_serializing_if = "nullable::no_number"
        )]
        #[schemars(with = "Option<f64>")]
        pub mu: f64,
        /// Force from the pre-control law (42) before clipping to `u_min`, `u_max` \[N\].
        #[serde(
            default = "nullable::absent",
            deserialize_with = "nullable::f64",
            skip_serializing_if = "nullable::no_number"
        )]
        #[schemars(with = "Option<f64>")]
        pub u_qp_n: f64,
        /// Force from (42) after clipping to `u_min`, `u_max` \[N\].
        #[serde(
            default = "nullable::absent",
            deserialize_with = "nullable::f64",
            skip_serializing_if = "nullable::no_number"
        )]
        #[schemars(with = "Option<f64>")]
        pub u_n: f64,
        /// Force the DAC code sent stands for, after DAC rounding and the safety layer \[N\].
        #[serde(
            default = "nullable::absent",
            deserialize_with = "nullable::f64",
            skip_serializing_if = "nullable::no_number"
        )]
        #[schemars(with = "Option<f64>")]
        pub u_sent_n: f64,
        /// DAC code sent to the motor amplifier, after the safety layer.
        pub dac: i32,
        /// CLF virtual input `μ_v = L_G V μ`.
        #[serde(
            default = "nullable::absent",
            deserialize_with = "nullable::f64",
            skip_serializing_if = "nullable::no_number"
        )]
        #[schemars(with = "Option<f64>")]
        pub mu_v: f64,
        /// Barrier virtual input `μ_b`, the nominal `ḧ` \[m/s²\] (`−μ` for the cart).
        #[serde(
            default = "nullable::absent",
            deserialize_with = "nullable::f64",
            skip_serializing_if = "nullable::no_number"
        )]
        #[schemars(with = "Option<f64>")]
        pub mu_b: f64,
        /// Nominal CLF condition `L_F V + L_G V μ + (c3/ε) V`; at most δ when the CLF row holds.
        #[serde(
            default = "nullable::absent",
            deserialize_with = "nullable::f64",
            skip_serializing_if = "nullable::no_number"
        )]
        #[schemars(with = "Option<f64>")]
        pub clf_condition: f64,
        /// Nominal barrier condition `μ_b + bound` \[m/s²\]; non-negative when it holds.
        #[serde(
            default = "nullable::absent",
            deserialize_with = "nullable::f64",
            skip_serializing_if = "nullable::no_number"
        )]
        #[schemars(with = "Option<f64>")]
        pub barrier_condition: f64,
        /// Active QP rows, one `'1'` or `'0'` per row in `row_labels` order (see `active_rows_string`).
        pub active_rows: String,
        /// Solver iterations this tick (clarabel's and the exact solver's when it answered instead).
        pub iterations: u32,
        /// Wall time of the QP solve \[µs\], the exact solver's re-solve included.
        #[serde(
            default = "nullable::absent",
            deserialize_with = "nullable::f64",
            skip_serializing_if = "nullable::no_number"
        )]
        #[schemars(with = "Option<f64>")]
        pub solve_time_us: f64,
        /// Theorem 1 monitor `w(t) = ∫ max(δ, 0)/V dt` (spec §6).
        #[serde(
            default = "nullable::absent",
            deserialize_with = "nullable::f64",
            skip_serializing_if = "nullable::no_number"
        )]
        #[schemars(with = "Option<f64>")]
        pub w_monitor: f64,
        /// The safety layer's state at this tick: disarmed, armed, e-stop or watchdog.
        pub safety: SafetyState,
        /// Sample → command latency, to just after the send \[µs\].
        #[serde(
            default = "nullable::absent",
            deserialize_with = "nullable::f64",
            skip_serializing_if = "nullable::no_number"
        )]
        #[schemars(with = "Option<f64>")]
        pub latency_us: f64,
        /// Lateness of the tick against its deadline \[µs\] (0 when backend-paced or lock-step).
        #[serde(
            default = "nullable::absent",
            deserialize_with = "nullable::f64",
            skip_serializing_if = "nullable::no_number"
        )]
        #[schemars(with = "Option<f64>")]
        pub period_error_us: f64,
    }
}
