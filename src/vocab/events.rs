//! The safety layer's state and the events of a session's log.

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

/// Something for the event log, before it has a tick and a time: its kind and its text (an
/// applied intent's confirmation, a bridge's news, the safety layer's verdict).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Notice {
    pub kind: EventKind,
    pub message: String,
}

impl Notice {
    pub fn new(kind: EventKind, message: impl Into<String>) -> Self {
        Notice { kind, message: message.into() }
    }
}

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
    /// The recording stopped: a write failed (a full disk). The session goes on, disarmed.
    RecorderFailed,
    /// A live edit was applied: each value it changed, old → new.
    Edited,
    /// The simulated carts were put back at rest at 0 (the console's re-home).
    Rehomed,
    /// The operator pushed a simulated cart.
    Push,
    /// The simulated case's scripted pushes were started again from now.
    ScenarioRestarted,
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
    /// A bridge status bit that stops the drive rose (amplifier fault, limit switch, the
    /// bridge's watchdog): an armed console disarms.
    BridgeAlarm,
    /// The bridge's failsafe braking began or ended (protocol 1.1), with the stop distance.
    BridgeBraking,
    /// Whether the bridge confirmed the console's Failsafe (protocol 1.1), and what was sent.
    Failsafe,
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
