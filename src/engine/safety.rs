//! The safety layer, independent of the QP: arming, the latched e-stop, the software travel
//! limit, the watchdog and non-finite numbers. It decides whether the controller's force is
//! sent or a zero command is.

use super::intent::{Intent, Refusal};
use crate::vocab::{EventKind, Notice, SafetyState};

/// The safety layer: the arming state (disarmed, armed, e-stop, watchdog) and the verdict on
/// each tick that follows from it.
#[derive(Debug, Clone)]
pub struct Safety {
    state: SafetyState,
    /// A non-finite number was seen and not yet followed by a finite tick (one event per episode).
    nonfinite: bool,
}

impl Default for Safety {
    fn default() -> Self {
        Self { state: SafetyState::Disarmed, nonfinite: false }
    }
}

/// What the safety layer allows this tick.
#[derive(Debug, Clone, PartialEq)]
pub struct Verdict {
    /// Send the controller's force (else a zero command).
    pub drive: bool,
    /// What the log should say of this tick (a travel-limit disarm, a non-finite number), if anything.
    pub event: Option<Notice>,
}

impl Safety {
    /// The arming state now.
    pub fn state(&self) -> SafetyState {
        self.state
    }

    /// Arm / disarm / e-stop / reset. A refusal says why and changes nothing.
    pub fn request(&mut self, intent: Intent) -> Result<Option<Notice>, Refusal> {
        use SafetyState::*;
        match (intent, self.state) {
            (Intent::EStop, _) => {
                self.state = EStop;
                Ok(Some(Notice::new(EventKind::EStop, "E-STOP: zero command, latched until reset")))
            }
            (Intent::Arm, EStop) => Err(Refusal::EStopLatched),
            (Intent::Arm, Watchdog) => Err(Refusal::NoSamples),
            (Intent::Arm, Armed) => Ok(None),
            (Intent::Arm, Disarmed) => {
                self.state = Armed;
                Ok(Some(Notice::new(EventKind::Armed, "armed")))
            }
            (Intent::Disarm, Armed) => {
                self.state = Disarmed;
                Ok(Some(Notice::new(EventKind::Disarmed, "disarmed")))
            }
            (Intent::Disarm, _) => Ok(None),
            (Intent::Reset, EStop) => {
                self.state = Disarmed;
                Ok(Some(Notice::new(EventKind::Reset, "e-stop reset: disarmed")))
            }
            (Intent::Reset, _) => Ok(Some(Notice::new(EventKind::Reset, "reset"))),
            (Intent::Rehome, Armed) => Err(Refusal::RehomeArmed),
            (
                Intent::SelectController { .. }
                | Intent::Set(..)
                | Intent::SetMany(_)
                | Intent::SetForced(_)
                | Intent::Rehome
                | Intent::Push { .. }
                | Intent::RestartScenario
                | Intent::Excite(_),
                _,
            ) => Ok(None),
        }
    }

    /// Disarms an armed rig: the loop was held up (a stopped process, a host stall), so the
    /// operator did not see what the cart did meanwhile, or the bridge raised an alarm (an
    /// amplifier fault, a limit switch, its own watchdog). Re-arming is the operator's.
    /// Returns whether it was armed.
    pub fn drop_arm(&mut self) -> bool {
        let armed = self.state == SafetyState::Armed;
        if armed {
            self.state = SafetyState::Disarmed;
        }
        armed
    }

    /// The samples stopped: the watchdog state (zero commands, no arming), unless an e-stop is latched.
    pub fn trip_watchdog(&mut self) {
        // An e-stop stays latched through a link outage.
        if self.state != SafetyState::EStop {
            self.state = SafetyState::Watchdog;
        }
    }

    /// The samples are back: from the watchdog state to disarmed (an e-stop stays latched).
    pub fn clear_watchdog(&mut self) {
        if self.state == SafetyState::Watchdog {
            self.state = SafetyState::Disarmed;
        }
    }

    /// Judges one tick from the estimate and the controller's force.
    pub fn judge(&mut self, x_m: f64, v_m_s: f64, u_n: f64, x_hard_m: f64) -> Verdict {
        if !(x_m.is_finite() && v_m_s.is_finite() && u_n.is_finite()) {
            let event = (!self.nonfinite).then(|| {
                Notice::new(
                    EventKind::NonFinite,
                    format!("non-finite number (x = {x_m}, ẋ = {v_m_s}, u = {u_n}): zero command"),
                )
            });
            self.nonfinite = true;
            return Verdict { drive: false, event };
        }
        self.nonfinite = false;
        if x_m.abs() > x_hard_m {
            let event = (self.state == SafetyState::Armed).then(|| {
                self.state = SafetyState::Disarmed;
                Notice::new(
                    EventKind::TravelLimit,
                    format!("travel limit: x1 = {:.2} cm beyond ±{:.2} cm: disarmed", x_m * 100.0, x_hard_m * 100.0),
                )
            });
            return Verdict { drive: false, event };
        }
        Verdict { drive: self.state == SafetyState::Armed, event: None }
    }
}
