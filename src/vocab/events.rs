//! The safety layer's state and the events of a session's log.

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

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
    /// The host-paced loop woke far past its deadline (a stopped process, a host stall):
    /// disarmed, the schedule moved on without catch-up ticks.
    Stall,
}

/// One entry of the event log (`/events`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct EventRecord {
    pub tick: u64,
    pub t_s: f64,
    pub kind: EventKind,
    pub message: String,
}
