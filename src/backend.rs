//! What crosses between the console and a rig, whatever carries it (simulator, serial
//! bridge, UDP DAQ): samples of encoder counts in, commands of DAC codes out.

use std::time::Instant;

use thiserror::Error;

use crate::record::{EventKind, LinkHealth, Truth};
use crate::rig::convert::MAX_CHANNELS;

/// One sample from the rig.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Sample {
    /// Sequence number, incremented by the rig for every sample.
    pub seq: u32,
    /// Rig time of the sample [µs].
    pub t_us: u64,
    /// Encoder counts per channel.
    pub counts: [i32; MAX_CHANNELS],
    pub channels: u8,
    /// Status bits (see `rigs/README.md`).
    pub status: u8,
}

/// One command to the rig, answering the sample `seq`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Command {
    pub seq: u32,
    /// DAC code for the motor amplifier.
    pub dac: i32,
    pub armed: bool,
}

/// A link that cannot carry a sample or a command right now. Transient errors (a corrupt
/// frame, a timeout) are counted by the backend and reported as "no sample"; these are the
/// ones the engine must see.
#[derive(Debug, Error)]
pub enum LinkError {
    #[error("link down: {0}")]
    Down(String),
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

/// Anything the engine can drive: the simulator, a serial bridge, a UDP DAQ bridge.
pub trait Backend: Send {
    /// Human-readable description for headers and recordings ("SIM case 2", "serial /dev/ttyACM0").
    fn describe(&self) -> String;
    fn pacing(&self) -> BackendPacing;
    /// The next sample. A host-paced backend samples now; a rig-paced one waits for the
    /// rig's next sample until `deadline` and returns `Ok(None)` if none came.
    fn recv(&mut self, deadline: Instant) -> Result<Option<Sample>, LinkError>;
    /// Sends a command (the answer to the last sample, or a zero command).
    fn send(&mut self, cmd: &Command) -> Result<(), LinkError>;
    /// The true state, where the backend knows it (simulator only).
    fn truth(&self) -> Option<Truth> {
        None
    }
    /// Link health counters (bridges; the simulator has no link).
    fn link_health(&self) -> Option<LinkHealth> {
        None
    }
    /// Something the operator should see in the event log, taken once (a bridge's Hello or
    /// Error message, a link going down or coming back). Polled by the engine each tick.
    fn take_event(&mut self) -> Option<(EventKind, String)> {
        None
    }
}
