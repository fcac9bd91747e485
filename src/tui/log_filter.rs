//! Which events the console's log shows (`l` cycles it): the filter and the kinds each admits.

use crate::vocab::EventKind;

/// Which events the log shows (`l` cycles).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LogFilter {
    /// Every event and applied edit.
    All,
    /// Alarms and the safety layer: e-stops, limits, trips, refusals, arming.
    Alarms,
    /// The link to a bridge.
    Link,
    /// Edits: applied parameter changes, controller switches, refusals, re-homes, pushes.
    Edits,
}

impl LogFilter {
    /// The filter `l` moves to: all → alarms/safety → link → edits → all.
    pub fn next(self) -> Self {
        match self {
            LogFilter::All => LogFilter::Alarms,
            LogFilter::Alarms => LogFilter::Link,
            LogFilter::Link => LogFilter::Edits,
            LogFilter::Edits => LogFilter::All,
        }
    }

    /// The filter's name as the event log's title shows it.
    pub fn name(self) -> &'static str {
        match self {
            LogFilter::All => "all",
            LogFilter::Alarms => "alarms/safety",
            LogFilter::Link => "link",
            LogFilter::Edits => "edits",
        }
    }

    /// Whether a line of this kind (`None`: an applied edit) is shown.
    pub fn admits(self, kind: Option<EventKind>) -> bool {
        use EventKind as K;
        match (self, kind) {
            (LogFilter::All, _) => true,
            (LogFilter::Edits, None) => true,
            (_, None) => false,
            (LogFilter::Alarms, Some(k)) => matches!(
                k,
                K::Armed
                    | K::Disarmed
                    | K::EStop
                    | K::Reset
                    | K::TravelLimit
                    | K::WatchdogTrip
                    | K::WatchdogClear
                    | K::NonFinite
                    | K::Infeasible
                    | K::Refused
                    | K::RecorderDropped
                    | K::RecorderFailed
                    | K::Panic
                    | K::Shutdown
                    | K::BridgeAlarm
                    | K::BridgeBraking
                    | K::Stall
            ),
            (LogFilter::Link, Some(k)) => matches!(
                k,
                K::LinkDown
                    | K::LinkUp
                    | K::BridgeHello
                    | K::BridgeError
                    | K::BridgeAlarm
                    | K::BridgeBraking
                    | K::Failsafe
                    | K::WatchdogTrip
                    | K::WatchdogClear
            ),
            (LogFilter::Edits, Some(k)) => {
                matches!(k, K::ControllerChanged | K::Refused | K::Rehomed | K::Push)
            }
        }
    }
}
