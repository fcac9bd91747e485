//! [`DecoderStats`]: what a link's decoder has seen, one counter per outcome.

use std::fmt;

use super::error::{CodecError, ErrorKind};
use super::message::Message;

/// What a [`FrameDecoder`](super::FrameDecoder) has seen. Every run of bytes ended by a
/// delimiter is counted once: in `frames_ok` or in exactly one error counter. Empty runs (0x00
/// after 0x00) are not frames and count nowhere.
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
    /// the unfinished run dropped by [`FrameDecoder::reset`](super::FrameDecoder::reset).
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
