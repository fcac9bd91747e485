//! The messages of protocol version 1 and their payloads: one struct per message type, the
//! [`Message`] enum, and the encoding and decoding of a payload (no CRC, no COBS) byte by
//! byte as `rigs/README.md` lays it out.
//!
//! The decoder accepts only what the encoder produces: if [`Message::decode`] accepts a
//! payload, [`Message::encode`] gives it back byte for byte.

use super::cobs;
use super::error::CodecError;
use super::wire::{
    COMMAND_LEN, CRC_LEN, ERROR_LEN, FAILSAFE_LEN, HELLO_LEN, PING_LEN, PONG_LEN, PROTOCOL_VERSION, flags, msg_type,
    sample_len, status, type_name,
};
use crate::rig::convert::MAX_CHANNELS;

/// Hello (bridge → console): who the bridge is and how it samples. The protocol version is
/// byte 1, as in every message; [`Message::decode`] rejects any other version, so a decoded
/// Hello is always of [`PROTOCOL_VERSION`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct HelloMsg {
    /// The bridge's identity (serial number or configured id).
    pub bridge_id: u32,
    /// Sampling rate \[Hz\], ≥ 1.
    pub sample_rate_hz: u32,
    /// Encoder channels in every Sample, 1 to 3.
    pub channels: u8,
    /// DAC resolution \[bits\], 2 to 32.
    pub dac_bits: u8,
    /// Watchdog period \[µs\], ≥ 1: without a valid Command for this long the output goes to 0 V.
    pub watchdog_us: u32,
}

/// Sample (bridge → console): one reading of the encoders.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SampleMsg {
    /// Incremented by one for every sample (wrapping).
    pub seq: u32,
    /// Bridge time at which the encoders were latched \[µs\].
    pub t_us: u64,
    /// Status bits ([`status`]); bits 4 (failsafe ready) and 5 (braking) are protocol 1.1's,
    /// bits 6–7 must be zero.
    pub status: u8,
    /// Encoder channels carried, 1 to 3.
    pub channels: u8,
    /// Encoder counts; only the first `channels` are sent, the others decode as 0.
    pub counts: [i32; MAX_CHANNELS],
}

/// Command (console → bridge): the answer to the Sample `seq`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CommandMsg {
    /// The seq of the Sample this command answers.
    pub seq: u32,
    /// DAC code.
    pub dac: i32,
    /// Drive the DAC with `dac`; unarmed means 0 V whatever the code.
    pub armed: bool,
    /// 1.1, unarmed only: start the failsafe braking now.
    pub brake: bool,
}

/// Failsafe (console → bridge, 1.1) and FailsafeAck (bridge → console, its echo): the braking
/// law after a trip, in the bridge's own units (rigs/README.md, "Failsafe braking").
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FailsafeMsg {
    /// DAC codes per (count/s) of channel 0, Q16.16, signed: `dac = −(gain · v) / 65536`; ≠ 0.
    pub brake_gain_q16: i32,
    /// The largest |DAC code| while braking, ≥ 1.
    pub brake_limit_dac: u32,
    /// Braking ends once |v| ≤ this \[counts/s\].
    pub v_stop_counts_per_s: u32,
    /// Braking ends this long after it began \[µs\], ≥ 1.
    pub brake_max_us: u32,
}

/// Ping (console → bridge): asks for a Pong, to measure the link's round trip.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PingMsg {
    /// Any number; echoed.
    pub nonce: u32,
    /// Console time at sending \[µs\]; echoed.
    pub console_t_us: u64,
}

/// Pong (bridge → console): the answer to a Ping.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PongMsg {
    /// The Ping's nonce.
    pub nonce: u32,
    /// The Ping's console time \[µs\].
    pub console_t_us: u64,
    /// Bridge time at sending the Pong \[µs\].
    pub bridge_t_us: u64,
}

/// Error (bridge → console): a report, see [`error_code`](super::error_code).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ErrorMsg {
    /// What happened: an [`error_code`](super::error_code) (0x0001 to 0x0006), or the bridge's own from 0x8000.
    pub code: u16,
    /// Depends on `code`: a count of bad frames, a seq, µs since the last applied Command, or a refused field's offset.
    pub detail: u32,
}

/// Every message of protocol version 1.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Message {
    /// Bridge → console: who the bridge is and how it samples.
    Hello(HelloMsg),
    /// Bridge → console: the encoders latched at one sampling instant, once per period.
    Sample(SampleMsg),
    /// Console → bridge: the DAC code answering one Sample.
    Command(CommandMsg),
    /// Console → bridge: a probe of the link's round trip, answered by a Pong.
    Ping(PingMsg),
    /// Bridge → console: the answer to a Ping, with the bridge's time.
    Pong(PongMsg),
    /// Bridge → console: a report, counted and logged; the console acts on none.
    Error(ErrorMsg),
    /// Console → bridge (1.1): how to brake the cart after a trip.
    Failsafe(FailsafeMsg),
    /// Bridge → console (1.1): the echo of the Failsafe the bridge now holds.
    FailsafeAck(FailsafeMsg),
}

// ---- payload layout --------------------------------------------------------------------------

/// Writes little-endian fields into a buffer whose length has been checked.
struct Writer<'a> {
    buf: &'a mut [u8],
    at: usize,
}

impl Writer<'_> {
    fn bytes(&mut self, b: &[u8]) {
        self.buf[self.at..self.at + b.len()].copy_from_slice(b);
        self.at += b.len();
    }
    fn u8(&mut self, v: u8) {
        self.bytes(&[v]);
    }
    fn u16(&mut self, v: u16) {
        self.bytes(&v.to_le_bytes());
    }
    fn u32(&mut self, v: u32) {
        self.bytes(&v.to_le_bytes());
    }
    fn i32(&mut self, v: i32) {
        self.bytes(&v.to_le_bytes());
    }
    fn u64(&mut self, v: u64) {
        self.bytes(&v.to_le_bytes());
    }
}

/// Reads little-endian fields from a payload whose length has been checked.
struct Reader<'a> {
    buf: &'a [u8],
    at: usize,
}

impl Reader<'_> {
    fn take<const N: usize>(&mut self) -> [u8; N] {
        let mut out = [0; N];
        out.copy_from_slice(&self.buf[self.at..self.at + N]);
        self.at += N;
        out
    }
    fn u8(&mut self) -> u8 {
        self.take::<1>()[0]
    }
    fn u16(&mut self) -> u16 {
        u16::from_le_bytes(self.take())
    }
    fn u32(&mut self) -> u32 {
        u32::from_le_bytes(self.take())
    }
    fn i32(&mut self) -> i32 {
        i32::from_le_bytes(self.take())
    }
    fn u64(&mut self) -> u64 {
        u64::from_le_bytes(self.take())
    }
}

fn check_channels(msg_type: u8, channels: u8) -> Result<(), CodecError> {
    if (1..=MAX_CHANNELS as u8).contains(&channels) {
        Ok(())
    } else {
        Err(CodecError::Field { msg_type, field: "channels", value: channels.into(), valid: "1 to 3" })
    }
}

impl Message {
    /// The type byte.
    pub fn msg_type(&self) -> u8 {
        match self {
            Self::Hello(_) => msg_type::HELLO,
            Self::Sample(_) => msg_type::SAMPLE,
            Self::Command(_) => msg_type::COMMAND,
            Self::Ping(_) => msg_type::PING,
            Self::Pong(_) => msg_type::PONG,
            Self::Error(_) => msg_type::ERROR,
            Self::Failsafe(_) => msg_type::FAILSAFE,
            Self::FailsafeAck(_) => msg_type::FAILSAFE_ACK,
        }
    }

    /// "Hello", "Sample", …
    pub fn name(&self) -> &'static str {
        type_name(&self.msg_type())
    }

    /// The payload length of this message (a Sample's depends on its channels; an invalid
    /// channel count is clamped here and rejected by [`Message::encode`]).
    pub fn payload_len(&self) -> usize {
        match self {
            Self::Hello(_) => HELLO_LEN,
            Self::Sample(s) => sample_len((s.channels as usize).min(MAX_CHANNELS)),
            Self::Command(_) => COMMAND_LEN,
            Self::Ping(_) => PING_LEN,
            Self::Pong(_) => PONG_LEN,
            Self::Error(_) => ERROR_LEN,
            Self::Failsafe(_) | Self::FailsafeAck(_) => FAILSAFE_LEN,
        }
    }

    /// The length of this message's frame on the wire, delimiter included: payload + 6.
    pub fn frame_len(&self) -> usize {
        cobs::max_encoded_len(self.payload_len() + CRC_LEN) + 1
    }

    /// Checks every field against its valid range (what [`Message::decode`] checks beyond the
    /// lengths).
    pub fn validate(&self) -> Result<(), CodecError> {
        let ty = self.msg_type();
        match self {
            Self::Hello(h) => {
                check_channels(ty, h.channels)?;
                if !(2..=32).contains(&h.dac_bits) {
                    return Err(CodecError::Field {
                        msg_type: ty,
                        field: "dac_bits",
                        value: h.dac_bits.into(),
                        valid: "2 to 32",
                    });
                }
                if h.sample_rate_hz == 0 {
                    return Err(CodecError::Field { msg_type: ty, field: "sample_rate_hz", value: 0, valid: "≥ 1" });
                }
                if h.watchdog_us == 0 {
                    return Err(CodecError::Field { msg_type: ty, field: "watchdog_us", value: 0, valid: "≥ 1" });
                }
            }
            Self::Sample(s) => {
                check_channels(ty, s.channels)?;
                if s.status & status::RESERVED != 0 {
                    return Err(CodecError::Field {
                        msg_type: ty,
                        field: "status",
                        value: s.status.into(),
                        valid: "bits 6 and 7 clear",
                    });
                }
            }
            Self::Command(c) => {
                if c.armed && c.brake {
                    return Err(CodecError::Field {
                        msg_type: ty,
                        field: "flags",
                        value: u64::from(flags::ARMED | flags::BRAKE),
                        valid: "brake only in an unarmed Command",
                    });
                }
            }
            // A Failsafe's fields are the bridge's to judge (it answers Error 0x0006 for one it
            // cannot honour, rigs/README.md "Failsafe braking"), so every value decodes.
            Self::Failsafe(_) | Self::FailsafeAck(_) | Self::Ping(_) | Self::Pong(_) | Self::Error(_) => {}
        }
        Ok(())
    }

    /// Writes the payload into `out` and returns its length. Fails on a field out of range
    /// (see [`Message::validate`]) or an `out` shorter than [`Message::payload_len`].
    pub fn encode(&self, out: &mut [u8]) -> Result<usize, CodecError> {
        self.validate()?;
        let need = self.payload_len();
        if out.len() < need {
            return Err(CodecError::BufferTooSmall { need, got: out.len() });
        }
        let mut w = Writer { buf: out, at: 0 };
        w.u8(self.msg_type());
        w.u8(PROTOCOL_VERSION);
        match self {
            Self::Hello(h) => {
                w.u32(h.bridge_id);
                w.u32(h.sample_rate_hz);
                w.u8(h.channels);
                w.u8(h.dac_bits);
                w.u32(h.watchdog_us);
            }
            Self::Sample(s) => {
                w.u32(s.seq);
                w.u64(s.t_us);
                w.u8(s.status);
                w.u8(s.channels);
                for &c in &s.counts[..s.channels as usize] {
                    w.i32(c);
                }
            }
            Self::Command(c) => {
                w.u32(c.seq);
                w.i32(c.dac);
                w.u8(if c.armed { flags::ARMED } else { 0 } | if c.brake { flags::BRAKE } else { 0 });
            }
            Self::Ping(p) => {
                w.u32(p.nonce);
                w.u64(p.console_t_us);
            }
            Self::Pong(p) => {
                w.u32(p.nonce);
                w.u64(p.console_t_us);
                w.u64(p.bridge_t_us);
            }
            Self::Error(e) => {
                w.u16(e.code);
                w.u32(e.detail);
            }
            Self::Failsafe(f) | Self::FailsafeAck(f) => {
                w.i32(f.brake_gain_q16);
                w.u32(f.brake_limit_dac);
                w.u32(f.v_stop_counts_per_s);
                w.u32(f.brake_max_us);
            }
        }
        debug_assert_eq!(w.at, need);
        Ok(need)
    }

    /// Reads one payload (no CRC, no COBS). Rejects, in this order: a payload shorter than 2
    /// bytes, another protocol version, an unknown type, a length other than the type's
    /// (a Sample's from its channel byte, after checking it), and fields out of range.
    pub fn decode(payload: &[u8]) -> Result<Message, CodecError> {
        let len = payload.len();
        if len < 2 {
            return Err(CodecError::TooShort { len });
        }
        let ty = payload[0];
        if payload[1] != PROTOCOL_VERSION {
            return Err(CodecError::Version { msg_type: ty, got: payload[1] });
        }
        let expected = match ty {
            msg_type::HELLO => HELLO_LEN,
            msg_type::SAMPLE => {
                if len < sample_len(0) {
                    return Err(CodecError::Length { msg_type: ty, got: len, expected: sample_len(1) });
                }
                let channels = payload[15];
                check_channels(ty, channels)?;
                sample_len(channels as usize)
            }
            msg_type::COMMAND => COMMAND_LEN,
            msg_type::PING => PING_LEN,
            msg_type::PONG => PONG_LEN,
            msg_type::ERROR => ERROR_LEN,
            msg_type::FAILSAFE | msg_type::FAILSAFE_ACK => FAILSAFE_LEN,
            other => return Err(CodecError::UnknownType(other)),
        };
        if len != expected {
            return Err(CodecError::Length { msg_type: ty, got: len, expected });
        }
        let mut r = Reader { buf: payload, at: 2 };
        let msg = match ty {
            msg_type::HELLO => Self::Hello(HelloMsg {
                bridge_id: r.u32(),
                sample_rate_hz: r.u32(),
                channels: r.u8(),
                dac_bits: r.u8(),
                watchdog_us: r.u32(),
            }),
            msg_type::SAMPLE => {
                let seq = r.u32();
                let t_us = r.u64();
                let status = r.u8();
                let channels = r.u8();
                let mut counts = [0; MAX_CHANNELS];
                for c in &mut counts[..channels as usize] {
                    *c = r.i32();
                }
                Self::Sample(SampleMsg { seq, t_us, status, channels, counts })
            }
            msg_type::COMMAND => {
                let seq = r.u32();
                let dac = r.i32();
                let fl = r.u8();
                if fl & flags::RESERVED != 0 {
                    return Err(CodecError::Field {
                        msg_type: ty,
                        field: "flags",
                        value: fl.into(),
                        valid: "bits 2 to 7 clear",
                    });
                }
                Self::Command(CommandMsg { seq, dac, armed: fl & flags::ARMED != 0, brake: fl & flags::BRAKE != 0 })
            }
            msg_type::FAILSAFE | msg_type::FAILSAFE_ACK => {
                let f = FailsafeMsg {
                    brake_gain_q16: r.i32(),
                    brake_limit_dac: r.u32(),
                    v_stop_counts_per_s: r.u32(),
                    brake_max_us: r.u32(),
                };
                if ty == msg_type::FAILSAFE { Self::Failsafe(f) } else { Self::FailsafeAck(f) }
            }
            msg_type::PING => Self::Ping(PingMsg { nonce: r.u32(), console_t_us: r.u64() }),
            msg_type::PONG => Self::Pong(PongMsg { nonce: r.u32(), console_t_us: r.u64(), bridge_t_us: r.u64() }),
            _ => Self::Error(ErrorMsg { code: r.u16(), detail: r.u32() }),
        };
        debug_assert_eq!(r.at, expected);
        msg.validate()?;
        Ok(msg)
    }
}
