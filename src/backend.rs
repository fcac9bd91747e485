//! What crosses between the console and a rig, whatever carries it (simulator, serial
//! bridge, UDP DAQ): samples of encoder counts in, commands of DAC codes out.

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
