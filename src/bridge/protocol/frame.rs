//! Framing: `COBS(payload ‖ CRC-32(payload) LE) ‖ 0x00`. The CRC, the frame encoder, the
//! decoder of the bytes between two delimiters, and the datagram decoder for UDP (one frame
//! per datagram).
//!
//! As for payloads, only what the encoder produces decodes. With the CRC this makes a
//! corrupted data byte always detected, and any other single-byte corruption detected but for
//! the CRC's 2⁻³² (see the README).

use super::cobs;
use super::error::CodecError;
use super::message::Message;
use super::wire::{CRC_LEN, MAX_FRAME_LEN, MAX_PAYLOAD_LEN};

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
pub(super) fn decode_body(encoded: &[u8]) -> Result<Message, CodecError> {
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
    // Longer than any frame is over-long first, whatever its last byte (rigs/README.md,
    // "Counters").
    if datagram.len() > MAX_FRAME_LEN {
        return Err(CodecError::Overlong { len: datagram.len() - usize::from(datagram.last() == Some(&0)) });
    }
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bridge::protocol::message::CommandMsg;
    use crate::bridge::protocol::wire::COMMAND_LEN;

    #[test]
    fn crc_check_value() {
        assert_eq!(crc32(b"123456789"), 0xCBF4_3926);
    }

    #[test]
    fn frame_lengths_are_payload_plus_six() {
        assert_eq!(MAX_FRAME_LEN, MAX_PAYLOAD_LEN + 6);
        let c = Message::Command(CommandMsg { seq: 0, dac: 0, armed: false, brake: false });
        assert_eq!(c.frame_len(), COMMAND_LEN + 6);
    }
}
