//! What crosses between the console and a rig, whatever carries it (simulator, serial
//! bridge, UDP DAQ): samples of encoder counts in, commands of DAC codes out.

/// Most encoder channels a rig carries (one per cart).
pub const MAX_CHANNELS: usize = 3;

/// One sample from the rig.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Sample {
    /// Sequence number, incremented by the rig for every sample.
    pub seq: u32,
    /// Rig time of the sample \[µs\].
    pub t_us: u64,
    /// Encoder counts per channel.
    pub counts: [i32; MAX_CHANNELS],
    /// Encoder channels the rig carries: the first `channels` entries of `counts` are read.
    pub channels: u8,
    /// Status bits (see `rigs/README.md`).
    pub status: u8,
}

/// One command to the rig, answering the sample `seq`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Command {
    /// The `seq` of the sample this command answers.
    pub seq: u32,
    /// DAC code for the motor amplifier.
    pub dac: i32,
    /// The console is armed: the rig may drive with `dac` (an unarmed command drives nothing).
    pub armed: bool,
    /// Unarmed only: the rig should stop the cart (a protocol 1.1 bridge brakes; see
    /// rigs/README.md, "Failsafe braking"), not only cut the drive.
    pub brake: bool,
}

impl Command {
    /// The unarmed DAC-0 command answering `seq`: what every way out of a session sends.
    pub fn zero(seq: u32) -> Self {
        Self { seq, dac: 0, armed: false, brake: false }
    }

    /// The zero command that also asks the rig to brake: what ends armed driving.
    pub fn stop(seq: u32) -> Self {
        Self { brake: true, ..Self::zero(seq) }
    }
}
