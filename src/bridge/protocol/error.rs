//! Why bytes did not make a message, or a message did not make bytes: [`CodecError`], and the
//! classes a link counts it in, [`ErrorKind`].

use thiserror::Error;

use super::cobs::CobsError;
use super::wire::{MAX_FRAME_LEN, PROTOCOL_VERSION, type_name};

/// The failure classes a link counts (see [`DecoderStats`](super::DecoderStats)).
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
    Cobs {
        /// Offset of that code byte among the frame's encoded bytes.
        at: usize,
    },
    /// A 0x00 inside a frame (only a datagram can hold one: a stream splits there).
    #[error("a 0x00 at offset {at} inside the frame: a datagram carries exactly one frame")]
    ZeroInFrame {
        /// Offset of the 0x00 among the frame's encoded bytes (the datagram without its final 0x00).
        at: usize,
    },
    /// A datagram that does not end with the 0x00 delimiter.
    #[error("the datagram does not end with the 0x00 delimiter")]
    NoDelimiter,
    /// The frame decodes to fewer bytes than a CRC.
    #[error("the frame decodes to {len} bytes, fewer than its 4-byte CRC")]
    ShortFrame {
        /// Bytes the COBS decoding gave (0 to 3).
        len: usize,
    },
    /// The CRC carried by the frame is not the payload's.
    #[error("CRC mismatch: the frame carries 0x{received:08X}, its payload gives 0x{computed:08X}")]
    Crc {
        /// The CRC the frame carries: its last four decoded bytes, little-endian.
        received: u32,
        /// The CRC-32 of the payload as it arrived.
        computed: u32,
    },
    /// A payload too short to hold a type and a version.
    #[error("a payload of {len} bytes, too short for a type and a version")]
    TooShort {
        /// The payload's length \[bytes\] (0 or 1).
        len: usize,
    },
    /// A payload of another protocol version.
    #[error("{} of protocol version {got}; this console speaks version {PROTOCOL_VERSION}", type_name(.msg_type))]
    Version {
        /// The payload's type byte (byte 0), which names the message in the error.
        msg_type: u8,
        /// The version byte it carries (byte 1).
        got: u8,
    },
    /// A type byte this protocol version does not define.
    #[error("unknown message type 0x{0:02X}")]
    UnknownType(u8),
    /// A payload whose length is not its type's.
    #[error("{} payload of {got} bytes, expected {expected}", type_name(.msg_type))]
    Length {
        /// The payload's type byte (byte 0).
        msg_type: u8,
        /// The payload's length \[bytes\].
        got: usize,
        /// Its type's length \[bytes\]: a Sample's from its channel byte (20 if too short to hold one).
        expected: usize,
    },
    /// A field outside its valid range, decoding or encoding.
    #[error("{}: `{field}` = {value}, valid: {valid}", type_name(.msg_type))]
    Field {
        /// The message's type byte.
        msg_type: u8,
        /// The field's name, as in the wire protocol's tables (`channels`, `flags`, …).
        field: &'static str,
        /// The value found, widened to `u64`.
        value: u64,
        /// Its valid range, in words (`1 to 3`).
        valid: &'static str,
    },
    /// A run of more than `MAX_FRAME_LEN − 1` bytes without a delimiter, discarded.
    #[error("{len} bytes without a 0x00 delimiter (a frame has at most {MAX_FRAME_LEN}): discarded")]
    Overlong {
        /// Bytes of the run, or of the datagram without a final 0x00.
        len: usize,
    },
    /// An output buffer too small.
    #[error("an output buffer of {got} bytes, {need} needed")]
    BufferTooSmall {
        /// Bytes the output needs (the payload's or the frame's length, or its COBS encoding's).
        need: usize,
        /// Bytes the output buffer holds.
        got: usize,
    },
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

impl From<CobsError> for CodecError {
    fn from(e: CobsError) -> Self {
        match e {
            CobsError::Cobs { at } => Self::Cobs { at },
            CobsError::ZeroInFrame { at } => Self::ZeroInFrame { at },
            CobsError::BufferTooSmall { need, got } => Self::BufferTooSmall { need, got },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bridge::protocol::wire::msg_type;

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
