//! Health of the console ↔ bridge link.

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

/// Health of the console ↔ bridge link, cumulative since the session started (rigs/README.md,
/// "Bridge wire protocol"). Every frame that arrives is counted once: in `frames_ok` or in one
/// of the error counters.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize, JsonSchema)]
pub struct LinkHealth {
    /// The link is up (port open, socket bound).
    pub up: bool,
    /// A Hello of this protocol version matching the rig file has been received.
    pub hello: bool,
    /// Frames decoded into a message.
    pub frames_ok: u64,
    /// Frames whose CRC did not match.
    pub crc_errors: u64,
    /// Runs that were not a COBS frame (garbage on the line, a datagram without its delimiter).
    pub framing_errors: u64,
    /// Intact frames that are not a valid message (type, version, length, fields).
    pub decode_errors: u64,
    /// Runs longer than any frame, dropped.
    pub overlong: u64,
    /// UDP datagrams from an address other than the bridge's, dropped.
    pub foreign_datagrams: u64,
    /// Samples used.
    pub samples: u64,
    /// Samples never received (gaps in seq).
    pub missed_samples: u64,
    /// Samples dropped as older than the last one used.
    pub stale_samples: u64,
    /// Samples dropped as a repeat of the last one used.
    #[serde(default)]
    pub duplicate_samples: u64,
    /// Samples dropped whose channel count differs from the Hello's.
    #[serde(default)]
    pub wrong_channels: u64,
    /// Samples whose `t_us` did not advance past the previous one's (a bridge clock that
    /// went backwards or froze); used with the nominal period.
    #[serde(default)]
    pub clock_faults: u64,
    /// Bytes of every dropped run or datagram (the decoder's `bytes_discarded`).
    #[serde(default)]
    pub bytes_discarded: u64,
    /// Protocol 1.1: the bridge confirmed the console's Failsafe and reports it held.
    #[serde(default)]
    pub failsafe_ready: bool,
    /// Protocol 1.1: the bridge reports its failsafe braking running.
    #[serde(default)]
    pub braking: bool,
    /// Samples that arrived more than 1.5 sampling periods after the one before.
    pub late_samples: u64,
    /// Samples dropped because no matching Hello had been received yet.
    pub samples_before_hello: u64,
    /// Error messages received from the bridge.
    pub bridge_errors: u64,
    /// Commands and Pings not sent because the line could not take them.
    pub tx_dropped: u64,
    /// Times the link went down, and came back.
    pub disconnects: u64,
    /// Times the link came back after going down (a serial port reopened).
    pub reconnects: u64,
    /// Ping → Pong round trip of the link alone \[µs\] (0 before the first Pong).
    pub rtt_p50_us: f64,
    /// 99th percentile of the same round trip \[µs\] (0 before the first Pong).
    pub rtt_p99_us: f64,
    /// Pongs received: the round trips measured.
    pub pongs: u64,
}

impl LinkHealth {
    /// Every frame that did not make a message.
    pub fn bad_frames(&self) -> u64 {
        self.crc_errors + self.framing_errors + self.decode_errors + self.overlong
    }
}
