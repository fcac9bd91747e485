//! The bridge wire protocol, sans-io: messages and their payload layouts, framing
//! (`COBS(payload ‖ CRC-32 LE) ‖ 0x00`), a stream decoder for serial lines, a datagram decoder
//! for UDP, and the sequence-number rules. The layouts are specified byte by byte in
//! `rigs/README.md` ("Bridge wire protocol"); the constants are the same numbers.
//!
//! One concern per file, each using only the files below it:
//!
//! | file | owns |
//! | --- | --- |
//! | [`cobs`] | Consistent Overhead Byte Stuffing and its own error type |
//! | `wire` | the numbers: version, type bytes, bits, error codes, payload and frame lengths |
//! | `error` | [`CodecError`] and the classes it is counted in, [`ErrorKind`] |
//! | `message` | the message structs, [`Message`], payload encoding and decoding |
//! | `convert` | conversions between messages and the backend's `Sample` and `Command` |
//! | `frame` | the CRC, [`encode_frame`], [`decode_datagram`] |
//! | `stats` | [`DecoderStats`] |
//! | `decoder` | [`FrameDecoder`], for a byte stream |
//! | `sequence` | [`SeqClass`], [`SeqTracker`], [`command_is_current`] |
//!
//! Every decoder accepts only what the encoder produces: if [`Message::decode`] accepts a
//! payload, [`Message::encode`] gives it back byte for byte, and the same holds for frames.
//! With the CRC this makes a corrupted data byte always detected, and any other single-byte
//! corruption detected but for the CRC's 2⁻³² (see the README).

pub mod cobs;
mod convert;
mod decoder;
mod error;
mod frame;
mod message;
mod sequence;
mod stats;
mod wire;

pub use decoder::FrameDecoder;
pub use error::{CodecError, ErrorKind};
pub use frame::{crc32, decode_datagram, encode_frame};
pub use message::{CommandMsg, ErrorMsg, FailsafeMsg, HelloMsg, Message, PingMsg, PongMsg, SampleMsg};
pub use sequence::{SeqClass, SeqTracker, command_is_current};
pub use stats::DecoderStats;
pub use wire::{
    COMMAND_LEN, CRC_LEN, ERROR_LEN, FAILSAFE_LEN, HELLO_LEN, MAX_FRAME_LEN, MAX_PAYLOAD_LEN, PING_LEN, PONG_LEN,
    PROTOCOL_VERSION, error_code, flags, msg_type, sample_len, status,
};
