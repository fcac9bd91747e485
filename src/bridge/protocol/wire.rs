//! The protocol's numbers, as `rigs/README.md` ("Bridge wire protocol") gives them: the
//! version, the type bytes, the status, flag and error-code values, every payload length and
//! the frame lengths that follow from them. Only numbers live here, so that every other file
//! of the protocol (the errors included) can use them.

use super::cobs;
use crate::rig::convert::MAX_CHANNELS;

/// The protocol version this console speaks: byte 1 of every payload. Revision 1 of it
/// ("1.1") adds the failsafe messages, two status bits and the brake flag, used only once
/// both sides have said they speak it (rigs/README.md, "Versioning").
pub const PROTOCOL_VERSION: u8 = 1;

/// Message type bytes (byte 0 of every payload).
pub mod msg_type {
    /// Bridge → console, at start-up and then about once a second while the bridge is not
    /// armed.
    pub const HELLO: u8 = 0x01;
    /// Bridge → console, once per sampling period.
    pub const SAMPLE: u8 = 0x02;
    /// Console → bridge, one per Sample.
    pub const COMMAND: u8 = 0x03;
    /// Console → bridge, any time.
    pub const PING: u8 = 0x04;
    /// Bridge → console, the answer to a Ping.
    pub const PONG: u8 = 0x05;
    /// Bridge → console, a report (informational).
    pub const ERROR: u8 = 0x06;
    /// Console → bridge (1.1): how to brake the cart after a trip.
    pub const FAILSAFE: u8 = 0x07;
    /// Bridge → console (1.1): the Failsafe as the bridge now holds it.
    pub const FAILSAFE_ACK: u8 = 0x08;
}

/// The status bits of a Sample.
pub mod status {
    /// The amplifier reports a fault.
    pub const AMP_FAULT: u8 = 1 << 0;
    /// A limit switch is active.
    pub const LIMIT_SWITCH: u8 = 1 << 1;
    /// The bridge's watchdog has tripped: the output is held at 0 V.
    pub const WATCHDOG: u8 = 1 << 2;
    /// The bridge is driving the DAC with the console's codes.
    pub const ARMED: u8 = 1 << 3;
    /// 1.1: the bridge holds a Failsafe configuration from this console.
    pub const FAILSAFE_READY: u8 = 1 << 4;
    /// 1.1: the bridge is running its failsafe braking.
    pub const BRAKING: u8 = 1 << 5;
    /// Bits 6–7: always zero; a payload with either set is rejected.
    pub const RESERVED: u8 = 0xC0;
}

/// The flag bits of a Command.
pub mod flags {
    /// Drive the DAC with this command's code. Without it the output is 0 V whatever the code.
    pub const ARMED: u8 = 1 << 0;
    /// 1.1, only in an unarmed Command, only to a bridge holding a Failsafe: start braking.
    pub const BRAKE: u8 = 1 << 1;
    /// Bits 2–7: always zero; a payload with any of them set is rejected.
    pub const RESERVED: u8 = 0xFC;
}

/// The codes of an Error message. Codes the console does not know are still decoded.
pub mod error_code {
    /// The bridge received a frame it could not decode (COBS, CRC or layout).
    /// Detail: its count of such frames since start-up (wrapping).
    pub const BAD_FRAME: u16 = 0x0001;
    /// The bridge received a well-formed message it does not accept (a type meant for the
    /// console, or another protocol version). Detail: `type | version << 8`.
    pub const UNEXPECTED: u16 = 0x0002;
    /// A Command whose seq was neither the latest sample's nor the one before: not applied.
    /// Detail: that seq.
    pub const STALE_COMMAND: u16 = 0x0003;
    /// The watchdog tripped and the output went to 0 V. Detail: µs since the last valid
    /// Command (saturating).
    pub const WATCHDOG: u16 = 0x0004;
    /// The bridge missed sampling instants. Detail: how many.
    pub const OVERRUN: u16 = 0x0005;
    /// 1.1: a Failsafe the bridge cannot honour (no FailsafeAck follows). Detail: the offset
    /// of the first field it refused.
    pub const FAILSAFE_REFUSED: u16 = 0x0006;
    /// Codes from here to 0xFFFF are the bridge's own; their detail is the bridge's to define.
    pub const VENDOR_FIRST: u16 = 0x8000;
}

/// Payload length of a Hello.
pub const HELLO_LEN: usize = 16;
/// Payload length of a Command.
pub const COMMAND_LEN: usize = 11;
/// Payload length of a Ping.
pub const PING_LEN: usize = 14;
/// Payload length of a Pong.
pub const PONG_LEN: usize = 22;
/// Payload length of an Error.
pub const ERROR_LEN: usize = 8;
/// Payload length of a Failsafe and of a FailsafeAck.
pub const FAILSAFE_LEN: usize = 18;
/// Payload length of a Sample with `channels` encoder channels: 16 + 4 · channels.
pub const fn sample_len(channels: usize) -> usize {
    16 + 4 * channels
}
/// The longest payload: a Sample with three channels.
pub const MAX_PAYLOAD_LEN: usize = sample_len(MAX_CHANNELS);
/// Bytes of the CRC that follows the payload inside the COBS encoding.
pub const CRC_LEN: usize = 4;
/// The longest frame on the wire, delimiter included: payload + CRC + 1 COBS code byte
/// (every encoded frame is shorter than 254 bytes) + the 0x00 delimiter = 34.
pub const MAX_FRAME_LEN: usize = cobs::max_encoded_len(MAX_PAYLOAD_LEN + CRC_LEN) + 1;

const _: () = assert!(MAX_FRAME_LEN == 34);

/// The name of a message type, for errors.
pub(super) fn type_name(msg_type: &u8) -> &'static str {
    match *msg_type {
        msg_type::HELLO => "Hello",
        msg_type::SAMPLE => "Sample",
        msg_type::COMMAND => "Command",
        msg_type::PING => "Ping",
        msg_type::PONG => "Pong",
        msg_type::ERROR => "Error",
        msg_type::FAILSAFE => "Failsafe",
        msg_type::FAILSAFE_ACK => "FailsafeAck",
        _ => "message of unknown type",
    }
}
