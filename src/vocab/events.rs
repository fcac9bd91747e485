//! The safety layer's state and the events of a session's log.

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

/// Something for the event log, before it has a tick and a time: its kind and its text (an
/// applied intent's confirmation, a bridge's news, the safety layer's verdict).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Notice {
    /// What the notice is about: the kind its event-log entry will carry.
    pub kind: EventKind,
    /// The text the event log shows for it.
    pub message: String,
}

impl Notice {
    /// A notice of `kind` saying `message`.
    pub fn new(kind: EventKind, message: impl Into<String>) -> Self {
        Notice { kind, message: message.into() }
    }
}

/// The safety layer's state (engine `safety`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "kebab-case")]
pub enum SafetyState {
    /// Not driving: the controller runs but a zero command is sent; the operator may arm.
    Disarmed,
    /// Driving: the controller's force is sent while the safety layer's checks pass.
    Armed,
    /// Latched until a reset.
    EStop,
    /// No sample for the watchdog period: zero command until samples return.
    Watchdog,
}

/// What an event-log entry is about: a safety transition, a refused intent, news from the recorder or a bridge.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "kebab-case")]
pub enum EventKind {
    /// The rig was armed: the controller's force is sent from now on.
    Armed,
    /// The rig was disarmed on request (a disarm intent): zero command from now on.
    Disarmed,
    /// An e-stop was requested: zero command, latched until a reset.
    EStop,
    /// A reset: a latched e-stop clears to disarmed, and the controllers' monitors start over.
    Reset,
    /// The estimated x1 went past the software travel limit ±x_hard while armed: zero command, disarmed.
    TravelLimit,
    /// No sample for the watchdog period: zero command until samples return.
    WatchdogTrip,
    /// Samples are back after a watchdog trip: disarmed (a latched e-stop stays latched).
    WatchdogClear,
    /// A non-finite estimate or controller force (NaN, ∞): zero command; one event per episode.
    NonFinite,
    /// An armed tick's QP had no solution or its solver failed: full braking; one event per episode.
    Infeasible,
    /// Another controller of the family was selected (from → to).
    ControllerChanged,
    /// An intent was refused, and why: nothing changed.
    Refused,
    /// The recorder's queue was full and records were lost: how many so far.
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
    /// The control loop panicked: the zero command was sent and the session ended.
    Panic,
    /// The session ended (its duration, or a stop): the zero command was sent.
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
    /// Tick at which the event was logged.
    pub tick: u64,
    /// Session time of the event \[s\].
    pub t_s: f64,
    /// What the event is about.
    pub kind: EventKind,
    /// The event's text, as the log shows it.
    pub message: String,
}
