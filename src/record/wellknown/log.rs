//! Events as Foxglove's well-known `foxglove.Log` message, JSON-encoded, so that the Log panel
//! shows them with their level. The message's JSON shape is Foxglove's (a `timestamp` of
//! `sec` and `nsec`, an integer `level`, `message`, `name`, `file`, `line`); its JSON schema
//! is derived from [`LogMsg`] like the recording's.

use schemars::JsonSchema;
use serde::Serialize;

use crate::vocab::{EventKind, EventRecord};

/// The schema name Foxglove's Log panel recognises.
pub const LOG_SCHEMA_NAME: &str = "foxglove.Log";

/// `foxglove.Log`'s level: the enum's integer values.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
pub enum LogLevel {
    /// Routine events: arming, edits, controller changes, the session's end.
    Info = 2,
    /// A refusal or a degraded loop: a refused intent, a watchdog trip, an infeasible QP, a stall, lost records.
    Warning = 3,
    /// A fault that stops the drive or the record: an e-stop, the travel limit, a lost link or recorder.
    Error = 4,
    /// The control loop panicked and the session ended.
    Fatal = 5,
}

impl LogLevel {
    /// The level of an event: faults are errors and warnings warnings, as the console colours
    /// them (`tui::view::events`); a panic of the loop is fatal.
    pub fn of(kind: EventKind) -> Self {
        match kind {
            EventKind::Panic => LogLevel::Fatal,
            EventKind::EStop
            | EventKind::TravelLimit
            | EventKind::RecorderFailed
            | EventKind::BridgeAlarm
            | EventKind::LinkDown => LogLevel::Error,
            EventKind::Refused
            | EventKind::WatchdogTrip
            | EventKind::Infeasible
            | EventKind::Stall
            | EventKind::BridgeBraking
            | EventKind::RecorderDropped => LogLevel::Warning,
            _ => LogLevel::Info,
        }
    }
}

/// `foxglove.Log`'s time: seconds and nanoseconds since the Unix epoch.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, JsonSchema)]
pub struct LogTime {
    /// Whole seconds since the Unix epoch (`u32::MAX` past 2106).
    pub sec: u32,
    /// Nanoseconds past `sec`, 0 to 999 999 999.
    #[schemars(range(max = 999_999_999))]
    pub nsec: u32,
}

/// One `foxglove.Log` message.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, JsonSchema)]
#[schemars(title = "foxglove.Log")]
pub struct LogMsg {
    /// When the event was logged: its log time in the recording.
    pub timestamp: LogTime,
    /// 1 debug, 2 info, 3 warning, 4 error, 5 fatal.
    #[schemars(range(min = 1, max = 5))]
    pub level: u8,
    /// The event's text, as the console's event log shows it.
    pub message: String,
    /// Who logged it: `cartlab/<event kind>`.
    pub name: String,
    /// Source file of the log call: always empty (an event has none).
    pub file: String,
    /// Source line of the log call: always 0.
    pub line: u32,
}

impl LogMsg {
    /// The log message of `event`, at `log_time_ns` (the recording's log time of the event).
    pub fn of(event: &EventRecord, log_time_ns: u64) -> Self {
        let kind = serde_json::to_value(event.kind).ok().and_then(|v| v.as_str().map(str::to_owned));
        LogMsg {
            timestamp: LogTime {
                sec: u32::try_from(log_time_ns / 1_000_000_000).unwrap_or(u32::MAX),
                nsec: (log_time_ns % 1_000_000_000) as u32,
            },
            level: LogLevel::of(event.kind) as u8,
            message: event.message.clone(),
            name: format!("cartlab/{}", kind.as_deref().unwrap_or("event")),
            file: String::new(),
            line: 0,
        }
    }

    /// The JSON schema of the message in the subset the viewers parse (`record::schema`),
    /// serialised.
    pub fn schema_json() -> Result<Vec<u8>, serde_json::Error> {
        let schema = serde_json::to_value(schemars::schema_for!(LogMsg))?;
        serde_json::to_vec(&crate::record::schema::for_viewers(&schema))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_event_becomes_foxglove_log_with_its_level_and_time() {
        let e = EventRecord { tick: 7, t_s: 0.007, kind: EventKind::TravelLimit, message: "x1 beyond".into() };
        let m = LogMsg::of(&e, 1_700_000_000_123_456_789);
        assert_eq!(m.timestamp, LogTime { sec: 1_700_000_000, nsec: 123_456_789 });
        assert_eq!(m.level, 4);
        assert_eq!(m.name, "cartlab/travel-limit");
        assert_eq!(m.message, "x1 beyond");
        let v = serde_json::to_value(&m).unwrap();
        assert_eq!(v["timestamp"]["nsec"], 123_456_789);
        assert_eq!(LogLevel::of(EventKind::Panic) as u8, 5);
        assert_eq!(LogLevel::of(EventKind::Refused) as u8, 3);
        assert_eq!(LogLevel::of(EventKind::Armed) as u8, 2);
    }

    #[test]
    fn the_schema_bounds_the_level() {
        let v: serde_json::Value = serde_json::from_slice(&LogMsg::schema_json().unwrap()).unwrap();
        assert_eq!(v["properties"]["level"]["maximum"], 5, "{v}");
        assert!(v["required"].as_array().unwrap().iter().any(|k| k == "timestamp"), "{v}");
    }
}
