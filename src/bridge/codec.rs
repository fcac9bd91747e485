//! The bridge codec: messages and their payload layouts, framing
//! (`COBS(payload ‖ CRC-32 LE) ‖ 0x00`), a stream decoder for serial lines, a datagram decoder
//! for UDP, and the sequence-number rules. The layouts are specified byte by byte in
//! `rigs/README.md` ("Bridge wire protocol"); the constants below are the same numbers.
//!
//! Every decoder accepts only what the encoder produces: if [`Message::decode`] accepts a
//! payload, [`Message::encode`] gives it back byte for byte, and the same holds for frames.
//! With the CRC this makes a corrupted data byte always detected, and any other single-byte
//! corruption detected but for the CRC's 2⁻³² (see the README).

use std::fmt;

use thiserror::Error;

use super::cobs;
use crate::backend;
use crate::rig::convert::MAX_CHANNELS;

/// The protocol version this console speaks: byte 1 of every payload.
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
    /// Bits 4–7: zero in version 1; a payload with any of them set is rejected.
    pub const RESERVED: u8 = 0xF0;
}

/// The flag bits of a Command.
pub mod flags {
    /// Drive the DAC with this command's code. Without it the output is 0 V whatever the code.
    pub const ARMED: u8 = 1 << 0;
    /// Bits 1–7: zero in version 1; a payload with any of them set is rejected.
    pub const RESERVED: u8 = 0xFE;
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
fn type_name(msg_type: &u8) -> &'static str {
    match *msg_type {
        msg_type::HELLO => "Hello",
        msg_type::SAMPLE => "Sample",
        msg_type::COMMAND => "Command",
        msg_type::PING => "Ping",
        msg_type::PONG => "Pong",
        msg_type::ERROR => "Error",
        _ => "message of unknown type",
    }
}

/// The failure classes a link counts (see [`DecoderStats`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ErrorKind {
    /// The bytes between two delimiters are not one COBS frame with room for a CRC.
    Framing,
    /// The CRC does not match the payload.
    Crc,
    /// The payload is intact but is not a valid message of this protocol version.
    Layout,
    /// A run of bytes longer than any frame, without a delimiter.
    Overlong,
    /// An output buffer too small (encoding only).
    Buffer,
}

/// Why bytes did not make a message, or a message did not make bytes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Error)]
pub enum CodecError {
    /// A COBS code byte runs past the end of the frame.
    #[error("COBS framing: the code byte at offset {at} runs past the end of the frame")]
    Cobs { at: usize },
    /// A 0x00 inside a frame (only a datagram can hold one: a stream splits there).
    #[error("a 0x00 at offset {at} inside the frame: a datagram carries exactly one frame")]
    ZeroInFrame { at: usize },
    /// A datagram that does not end with the 0x00 delimiter.
    #[error("the datagram does not end with the 0x00 delimiter")]
    NoDelimiter,
    /// The frame decodes to fewer bytes than a CRC.
    #[error("the frame decodes to {len} bytes, fewer than its 4-byte CRC")]
    ShortFrame { len: usize },
    /// The CRC carried by the frame is not the payload's.
    #[error("CRC mismatch: the frame carries 0x{received:08X}, its payload gives 0x{computed:08X}")]
    Crc { received: u32, computed: u32 },
    /// A payload too short to hold a type and a version.
    #[error("a payload of {len} bytes, too short for a type and a version")]
    TooShort { len: usize },
    /// A payload of another protocol version.
    #[error("{} of protocol version {got}; this console speaks version {PROTOCOL_VERSION}", type_name(.msg_type))]
    Version { msg_type: u8, got: u8 },
    /// A type byte this protocol version does not define.
    #[error("unknown message type 0x{0:02X}")]
    UnknownType(u8),
    /// A payload whose length is not its type's.
    #[error("{} payload of {got} bytes, expected {expected}", type_name(.msg_type))]
    Length { msg_type: u8, got: usize, expected: usize },
    /// A field outside its valid range, decoding or encoding.
    #[error("{}: `{field}` = {value}, valid: {valid}", type_name(.msg_type))]
    Field { msg_type: u8, field: &'static str, value: u64, valid: &'static str },
    /// A run of more than `MAX_FRAME_LEN − 1` bytes without a delimiter, discarded.
    #[error("{len} bytes without a 0x00 delimiter (a frame has at most {MAX_FRAME_LEN}): discarded")]
    Overlong { len: usize },
    /// An output buffer too small.
    #[error("an output buffer of {got} bytes, {need} needed")]
    BufferTooSmall { need: usize, got: usize },
}

impl CodecError {
    /// The class this error is counted in.
    pub fn kind(&self) -> ErrorKind {
        match self {
            Self::Cobs { .. } | Self::ZeroInFrame { .. } | Self::NoDelimiter | Self::ShortFrame { .. } => {
                ErrorKind::Framing
            }
            Self::Crc { .. } => ErrorKind::Crc,
            Self::TooShort { .. }
            | Self::Version { .. }
            | Self::UnknownType(_)
            | Self::Length { .. }
            | Self::Field { .. } => ErrorKind::Layout,
            Self::Overlong { .. } => ErrorKind::Overlong,
            Self::BufferTooSmall { .. } => ErrorKind::Buffer,
        }
    }
}

/// Hello (bridge → console): who the bridge is and how it samples. The protocol version is
/// byte 1, as in every message; [`Message::decode`] rejects any other version, so a decoded
/// Hello is always of [`PROTOCOL_VERSION`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct HelloMsg {
    /// The bridge's identity (serial number or configured id).
    pub bridge_id: u32,
    /// Sampling rate [Hz], ≥ 1.
    pub sample_rate_hz: u32,
    /// Encoder channels in every Sample, 1 to 3.
    pub channels: u8,
    /// DAC resolution [bits], 2 to 32.
    pub dac_bits: u8,
    /// Watchdog period [µs], ≥ 1: without a valid Command for this long the output goes to 0 V.
    pub watchdog_us: u32,
}

/// Sample (bridge → console): one reading of the encoders.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SampleMsg {
    /// Incremented by one for every sample (wrapping).
    pub seq: u32,
    /// Bridge time at which the encoders were latched [µs].
    pub t_us: u64,
    /// Status bits ([`status`]); bits 4–7 must be zero.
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
}

/// Ping (console → bridge): asks for a Pong, to measure the link's round trip.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PingMsg {
    /// Any number; echoed.
    pub nonce: u32,
    /// Console time at sending [µs]; echoed.
    pub console_t_us: u64,
}

/// Pong (bridge → console): the answer to a Ping.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PongMsg {
    /// The Ping's nonce.
    pub nonce: u32,
    /// The Ping's console time [µs].
    pub console_t_us: u64,
    /// Bridge time at sending the Pong [µs].
    pub bridge_t_us: u64,
}

/// Error (bridge → console): a report, see [`error_code`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ErrorMsg {
    pub code: u16,
    pub detail: u32,
}

/// Every message of protocol version 1.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Message {
    Hello(HelloMsg),
    Sample(SampleMsg),
    Command(CommandMsg),
    Ping(PingMsg),
    Pong(PongMsg),
    Error(ErrorMsg),
}

// ---- conversions to and from the backend's types ------------------------------------------

impl From<backend::Sample> for SampleMsg {
    /// Counts beyond `channels` are not sent, so they are zeroed here.
    fn from(s: backend::Sample) -> Self {
        let mut counts = s.counts;
        for (ch, c) in counts.iter_mut().enumerate() {
            if ch >= s.channels as usize {
                *c = 0;
            }
        }
        Self { seq: s.seq, t_us: s.t_us, status: s.status, channels: s.channels, counts }
    }
}

impl From<SampleMsg> for backend::Sample {
    fn from(s: SampleMsg) -> Self {
        Self { seq: s.seq, t_us: s.t_us, counts: s.counts, channels: s.channels, status: s.status }
    }
}

impl From<backend::Command> for CommandMsg {
    fn from(c: backend::Command) -> Self {
        Self { seq: c.seq, dac: c.dac, armed: c.armed }
    }
}

impl From<CommandMsg> for backend::Command {
    fn from(c: CommandMsg) -> Self {
        Self { seq: c.seq, dac: c.dac, armed: c.armed }
    }
}

impl From<backend::Sample> for Message {
    fn from(s: backend::Sample) -> Self {
        Self::Sample(s.into())
    }
}

impl From<backend::Command> for Message {
    fn from(c: backend::Command) -> Self {
        Self::Command(c.into())
    }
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
                        valid: "bits 4 to 7 clear",
                    });
                }
            }
            Self::Command(_) | Self::Ping(_) | Self::Pong(_) | Self::Error(_) => {}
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
                w.u8(if c.armed { flags::ARMED } else { 0 });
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
                        valid: "bits 1 to 7 clear",
                    });
                }
                Self::Command(CommandMsg { seq, dac, armed: fl & flags::ARMED != 0 })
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

// ---- framing ----------------------------------------------------------------------------------

/// CRC-32 as on the wire: IEEE 802.3 (poly 0x04C11DB7 reflected, init and xorout 0xFFFFFFFF).
pub fn crc32(bytes: &[u8]) -> u32 {
    crc32fast::hash(bytes)
}

/// Writes `msg`'s frame, `COBS(payload ‖ CRC-32(payload) LE) ‖ 0x00`, into `out` and returns
/// its length ([`Message::frame_len`], at most [`MAX_FRAME_LEN`]).
pub fn encode_frame(msg: &Message, out: &mut [u8]) -> Result<usize, CodecError> {
    let need = msg.frame_len();
    if out.len() < need {
        msg.validate()?;
        return Err(CodecError::BufferTooSmall { need, got: out.len() });
    }
    let mut raw = [0u8; MAX_PAYLOAD_LEN + CRC_LEN];
    let n = msg.encode(&mut raw)?;
    let crc = crc32(&raw[..n]);
    raw[n..n + CRC_LEN].copy_from_slice(&crc.to_le_bytes());
    let m = cobs::encode(&raw[..n + CRC_LEN], out)?;
    out[m] = 0;
    debug_assert_eq!(m + 1, need);
    Ok(m + 1)
}

/// Decodes the bytes of one frame between delimiters (non-empty, at most
/// `MAX_FRAME_LEN − 1` of them): COBS, then the CRC, then the payload.
fn decode_body(encoded: &[u8]) -> Result<Message, CodecError> {
    let mut raw = [0u8; MAX_FRAME_LEN];
    let n = cobs::decode(encoded, &mut raw)?;
    if n < CRC_LEN {
        return Err(CodecError::ShortFrame { len: n });
    }
    let (payload, crc) = raw[..n].split_at(n - CRC_LEN);
    let mut carried = [0u8; CRC_LEN];
    carried.copy_from_slice(crc);
    let received = u32::from_le_bytes(carried);
    let computed = crc32(payload);
    if received != computed {
        return Err(CodecError::Crc { received, computed });
    }
    Message::decode(payload)
}

/// Decodes a UDP datagram, which must hold exactly one frame: the frame's bytes, then one
/// 0x00, nothing before or after.
pub fn decode_datagram(datagram: &[u8]) -> Result<Message, CodecError> {
    let Some((&0, body)) = datagram.split_last() else {
        return Err(CodecError::NoDelimiter);
    };
    if let Some(at) = body.iter().position(|&b| b == 0) {
        return Err(CodecError::ZeroInFrame { at });
    }
    if body.len() > MAX_FRAME_LEN - 1 {
        return Err(CodecError::Overlong { len: body.len() });
    }
    decode_body(body)
}

// ---- the stream decoder -----------------------------------------------------------------------

/// What a [`FrameDecoder`] has seen. Every run of bytes ended by a delimiter is counted once:
/// in `frames_ok` or in exactly one error counter. Empty runs (0x00 after 0x00) are not frames
/// and count nowhere.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct DecoderStats {
    /// Frames decoded into a message.
    pub frames_ok: u64,
    /// Frames whose CRC did not match.
    pub crc_errors: u64,
    /// Runs that were not a COBS frame with room for a CRC.
    pub framing_errors: u64,
    /// Intact frames whose payload is not a valid message (type, version, length, fields).
    pub decode_errors: u64,
    /// Runs longer than any frame.
    pub overlong: u64,
    /// Bytes of every run that did not make a message (delimiters not counted), including
    /// the unfinished run dropped by [`FrameDecoder::reset`].
    pub bytes_discarded: u64,
}

impl DecoderStats {
    /// Every run that did not make a message.
    pub fn errors(&self) -> u64 {
        self.crc_errors + self.framing_errors + self.decode_errors + self.overlong
    }

    /// Counts one run of `run` bytes that decoded to `result` (the stream decoder does this
    /// itself; a datagram transport calls it per datagram).
    pub fn record(&mut self, result: &Result<Message, CodecError>, run: usize) {
        match result {
            Ok(_) => self.frames_ok += 1,
            Err(e) => {
                match e.kind() {
                    ErrorKind::Crc => self.crc_errors += 1,
                    ErrorKind::Framing => self.framing_errors += 1,
                    ErrorKind::Layout => self.decode_errors += 1,
                    ErrorKind::Overlong => self.overlong += 1,
                    ErrorKind::Buffer => {} // never from decoding
                }
                self.bytes_discarded += run as u64;
            }
        }
    }
}

impl fmt::Display for DecoderStats {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{} frames ok, {} crc, {} framing, {} decode, {} overlong, {} bytes discarded",
            self.frames_ok,
            self.crc_errors,
            self.framing_errors,
            self.decode_errors,
            self.overlong,
            self.bytes_discarded
        )
    }
}

/// The sans-io decoder of a byte stream of frames (a serial line). Feed it bytes as they come,
/// in pieces of any size; each 0x00 ends a run, which yields one message or one error.
///
/// It never panics, holds one fixed buffer (no allocation), and resynchronises by itself:
/// whatever garbage came before, the first frame after the next 0x00 decodes. A run longer
/// than any frame stops being stored; it is reported once, as [`CodecError::Overlong`], when
/// its delimiter comes.
#[derive(Debug, Clone)]
pub struct FrameDecoder {
    buf: [u8; MAX_FRAME_LEN - 1],
    /// Bytes in the current run (stored up to `buf.len()`, counted beyond).
    run: usize,
    stats: DecoderStats,
}

impl Default for FrameDecoder {
    fn default() -> Self {
        Self::new()
    }
}

impl FrameDecoder {
    pub const fn new() -> Self {
        Self {
            buf: [0; MAX_FRAME_LEN - 1],
            run: 0,
            stats: DecoderStats {
                frames_ok: 0,
                crc_errors: 0,
                framing_errors: 0,
                decode_errors: 0,
                overlong: 0,
                bytes_discarded: 0,
            },
        }
    }

    /// One byte in; a message or an error out when the byte is a delimiter that ends a
    /// non-empty run.
    pub fn feed(&mut self, byte: u8) -> Option<Result<Message, CodecError>> {
        if byte != 0 {
            if let Some(slot) = self.buf.get_mut(self.run) {
                *slot = byte;
            }
            self.run = self.run.saturating_add(1);
            return None;
        }
        let run = std::mem::take(&mut self.run);
        if run == 0 {
            return None;
        }
        let result = match self.buf.get(..run) {
            Some(body) => decode_body(body),
            None => Err(CodecError::Overlong { len: run }),
        };
        self.stats.record(&result, run);
        Some(result)
    }

    /// Feeds `bytes` and calls `on_frame` for every run they complete, in order.
    pub fn push(&mut self, bytes: &[u8], mut on_frame: impl FnMut(Result<Message, CodecError>)) {
        for &b in bytes {
            if let Some(result) = self.feed(b) {
                on_frame(result);
            }
        }
    }

    /// The counters so far.
    pub fn stats(&self) -> &DecoderStats {
        &self.stats
    }

    /// Bytes of the current, unfinished run.
    pub fn pending(&self) -> usize {
        self.run
    }

    /// Drops the unfinished run (counted in `bytes_discarded`, in no error counter), e.g. after
    /// reopening a port. The counters stay.
    pub fn reset(&mut self) {
        self.stats.bytes_discarded += std::mem::take(&mut self.run) as u64;
    }
}

// ---- sequence rules ---------------------------------------------------------------------------

/// Where an incoming Sample's seq stands relative to the last one accepted.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SeqClass {
    /// The next one (or the first one since start or reset).
    New,
    /// Newer, with this many samples missed in between (≥ 1).
    Gap(u32),
    /// The same seq again.
    Duplicate,
    /// Older than the last accepted one (2^31 or more behind it, modulo 2^32).
    Stale,
}

impl SeqClass {
    /// Whether the console uses the sample (`New` or `Gap`); duplicates and stale samples are
    /// dropped.
    pub fn is_accepted(self) -> bool {
        matches!(self, Self::New | Self::Gap(_))
    }

    /// Classifies `seq` against the last accepted `last`, with wrap-around: `seq` is newer when
    /// it is 1 to 2^31 − 1 ahead of `last` modulo 2^32.
    pub fn of(last: u32, seq: u32) -> Self {
        match seq.wrapping_sub(last) {
            0 => Self::Duplicate,
            1 => Self::New,
            d if d < 1 << 31 => Self::Gap(d - 1),
            _ => Self::Stale,
        }
    }
}

/// The console's view of the bridge's sample numbers: classifies each incoming seq against
/// the last accepted one and counts. Reset it when the bridge restarts (a Hello), since a
/// restarted bridge counts from wherever it starts and its samples could look stale.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct SeqTracker {
    last: Option<u32>,
    /// Samples accepted (New or Gap).
    pub accepted: u64,
    /// Samples missed, the sum of every Gap.
    pub missed: u64,
    /// Duplicates dropped.
    pub duplicates: u64,
    /// Stale samples dropped.
    pub stale: u64,
}

impl SeqTracker {
    pub const fn new() -> Self {
        Self { last: None, accepted: 0, missed: 0, duplicates: 0, stale: 0 }
    }

    /// The last accepted seq.
    pub fn last(&self) -> Option<u32> {
        self.last
    }

    /// Where `seq` stands, without recording it.
    pub fn classify(&self, seq: u32) -> SeqClass {
        match self.last {
            None => SeqClass::New,
            Some(last) => SeqClass::of(last, seq),
        }
    }

    /// Classifies `seq`, counts it, and makes it the last accepted one if it is accepted.
    pub fn accept(&mut self, seq: u32) -> SeqClass {
        let class = self.classify(seq);
        match class {
            SeqClass::New => {}
            SeqClass::Gap(n) => self.missed += u64::from(n),
            SeqClass::Duplicate => self.duplicates += 1,
            SeqClass::Stale => self.stale += 1,
        }
        if class.is_accepted() {
            self.last = Some(seq);
            self.accepted += 1;
        }
        class
    }

    /// Forgets the last seq (the next one is `New`); the counters stay.
    pub fn reset(&mut self) {
        self.last = None;
    }
}

/// The bridge's rule: a Command is applied only if it answers the latest Sample sent or the
/// one before it (`command_seq` is `latest_sample_seq` or `latest_sample_seq − 1`, wrapping).
pub fn command_is_current(latest_sample_seq: u32, command_seq: u32) -> bool {
    latest_sample_seq.wrapping_sub(command_seq) <= 1
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn crc_check_value() {
        assert_eq!(crc32(b"123456789"), 0xCBF4_3926);
    }

    #[test]
    fn frame_lengths_are_payload_plus_six() {
        assert_eq!(MAX_FRAME_LEN, MAX_PAYLOAD_LEN + 6);
        let c = Message::Command(CommandMsg { seq: 0, dac: 0, armed: false });
        assert_eq!(c.frame_len(), COMMAND_LEN + 6);
    }

    #[test]
    fn errors_read_well() {
        let e = CodecError::Length { msg_type: msg_type::SAMPLE, got: 23, expected: 24 };
        assert_eq!(e.to_string(), "Sample payload of 23 bytes, expected 24");
        let e = CodecError::Version { msg_type: msg_type::HELLO, got: 2 };
        assert_eq!(e.to_string(), "Hello of protocol version 2; this console speaks version 1");
        let e = CodecError::Field { msg_type: msg_type::HELLO, field: "channels", value: 4, valid: "1 to 3" };
        assert_eq!(e.to_string(), "Hello: `channels` = 4, valid: 1 to 3");
    }
}
