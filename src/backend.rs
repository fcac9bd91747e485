//! The two edges of the loop, whatever carries them (simulator, serial bridge, UDP DAQ): a
//! [`SampleSource`] the engine reads encoder counts from and an [`Actuator`] it sends DAC
//! codes to, joined with a lifecycle into a [`Backend`]. What only some backends have is a
//! separate, optional trait: [`Diagnostics`] (a bridge's link health and messages) and
//! [`GroundTruth`] (the simulator's true state).
//!
//! Lifecycle, in the engine's order: [`Backend::start`] once, then `recv`/`send` once per
//! tick, then [`Backend::stop`] once on every way out (end, stop flag, panic). `stop` leaves
//! the motor undriven: that is the backend's contract, checked for every implementor by
//! `tests/backend_contract.rs`.

use std::time::Instant;

use thiserror::Error;

pub use crate::vocab::{Command, Sample};
use crate::vocab::{LinkHealth, Notice, Truth};

/// A link that cannot carry a sample or a command right now. Transient errors (a corrupt
/// frame, a timeout) are counted by the backend and reported as "no sample"; these are the
/// ones the engine must see.
#[derive(Debug, Error)]
pub enum LinkError {
    /// The link is down (a serial port gone, a socket error), with the transport's reason.
    #[error("link down: {0}")]
    Down(String),
    /// An I/O error from the operating system on the link's port or socket.
    #[error("i/o: {0}")]
    Io(#[from] std::io::Error),
}

/// Who owns the sampling period.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BackendPacing {
    /// The console decides when to sample (the simulator): host-paced or lock-step.
    Host,
    /// The rig samples at its own rate and the console answers each sample (bridges).
    Rig,
}

/// Where the loop's samples come from.
pub trait SampleSource {
    /// Who owns the sampling period with this source: the console or the rig.
    fn pacing(&self) -> BackendPacing;
    /// The next sample. A host-paced source samples now; a rig-paced one waits for the
    /// rig's next sample until `deadline` and returns `Ok(None)` if none came.
    fn recv(&mut self, deadline: Instant) -> Result<Option<Sample>, LinkError>;
}

/// Where the loop's commands go.
pub trait Actuator {
    /// Sends a command (the answer to the last sample, or a zero command).
    fn send(&mut self, cmd: &Command) -> Result<(), LinkError>;
}

/// A link's health and what it has to say (bridges; the simulator has no link).
pub trait Diagnostics {
    /// Link health counters, cumulative since the session started.
    fn link_health(&self) -> LinkHealth;
    /// Something the operator should see in the event log, taken once (a bridge's Hello or
    /// Error message, a link going down or coming back). Polled by the engine each tick.
    fn take_event(&mut self) -> Option<Notice>;
    /// Why arming must wait, if it must (a bridge that has not confirmed the failsafe braking
    /// its rig requires). The default: nothing.
    fn arm_blocker(&self) -> Option<String> {
        None
    }
}

/// The true state of the plant, where the backend knows it (the simulator).
pub trait GroundTruth {
    /// The plant's true state now, and what cart 1 did during the hold just applied.
    fn truth(&self) -> Truth;
    /// The level \[m\] that [`Truth::above_s`] measures x1 against from the next command on
    /// (the engine sets the x_max in force before each send). The default ignores it.
    fn watch_level(&mut self, _level_m: f64) {}
}

/// The operator's hands on a simulated plant (the console's re-home and push keys). A real
/// rig has none: its cart is moved by hand.
pub trait SimControls {
    /// Puts every cart back at rest at 0, the motor undriven (the delay line emptied).
    fn rehome(&mut self);
    /// A push starting now: `force_n` on cart `cart` (0-based) for `duration_s`.
    fn push(&mut self, cart: usize, force_n: f64, duration_s: f64) -> Result<(), PushError>;
    /// The case's scripted pushes again from now, so a disturbance can be watched twice
    /// without a new session; the table and random pushes run on.
    fn restart_scenario(&mut self);
}

/// Why a push on a simulated cart is refused (the console's `p` key, a script's `push`).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PushError {
    /// `cart` is 1-based, as the operator names carts.
    #[error("there is no cart {cart} (this rig has {carts})")]
    NoSuchCart {
        /// The cart asked for (1-based).
        cart: usize,
        /// Carts the simulated rig has.
        carts: usize,
    },
    /// The push's force is not finite or beyond the limit, either way.
    #[error("a push of {force_n} N: at most ±{limit_n} N")]
    Force {
        /// The force asked for \[N\].
        force_n: f64,
        /// The strongest push allowed, either way \[N\].
        limit_n: f64,
    },
    /// The push's duration is not finite, not positive, or longer than the limit.
    #[error("a push of {duration_s} s: more than 0 and at most {limit_s} s")]
    Duration {
        /// The duration asked for \[s\].
        duration_s: f64,
        /// The longest push allowed \[s\].
        limit_s: f64,
    },
}

/// Anything the engine can drive: the simulator, a serial bridge, a UDP DAQ bridge.
pub trait Backend: SampleSource + Actuator + Send {
    /// Human-readable description for headers and recordings ("SIM case 2", "serial /dev/ttyACM0").
    fn describe(&self) -> String;
    /// Called once before the first `recv`.
    fn start(&mut self) -> Result<(), LinkError> {
        Ok(())
    }
    /// Called once on every way out of a session: leaves the motor undriven. The default
    /// sends the unarmed zero command answering `last_seq` (the last sample answered), with
    /// the brake flag when `brake` (the session ends armed driving; a 1.1 bridge brakes).
    fn stop(&mut self, last_seq: u32, brake: bool) -> Result<(), LinkError> {
        self.send(&if brake { Command::stop(last_seq) } else { Command::zero(last_seq) })
    }
    /// The link's diagnostics, if this backend has a link.
    fn diagnostics(&mut self) -> Option<&mut dyn Diagnostics> {
        None
    }
    /// The plant's true state, if this backend knows it.
    fn ground_truth(&self) -> Option<&dyn GroundTruth> {
        None
    }
    /// The operator's hands on the plant, if it is simulated.
    fn sim_controls(&mut self) -> Option<&mut dyn SimControls> {
        None
    }
    /// [`Backend::ground_truth`], to set its watch level.
    fn ground_truth_mut(&mut self) -> Option<&mut dyn GroundTruth> {
        None
    }
}
