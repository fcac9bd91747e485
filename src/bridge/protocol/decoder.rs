//! [`FrameDecoder`]: the sans-io decoder of a byte stream of frames (a serial line), which
//! splits the stream at each 0x00, decodes each run as a frame and counts the outcome.

use super::error::CodecError;
use super::frame::decode_body;
use super::message::Message;
use super::stats::DecoderStats;
use super::wire::MAX_FRAME_LEN;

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
    /// A decoder at the start of a run, with every counter at zero.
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
