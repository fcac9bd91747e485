//! Consistent Overhead Byte Stuffing (Cheshire & Baker, 1999): rewrites a byte string so that
//! it holds no 0x00, at a cost of one byte per 254 (at least one), so that 0x00 can delimit
//! frames.
//!
//! The encoded string is a sequence of blocks. Each block is a code byte `c` (1 to 255)
//! followed by `c − 1` data bytes, none of them 0x00. A block with `c < 255` stands for its
//! data bytes followed by one 0x00, except the last block, whose 0x00 is dropped; a block
//! with `c = 255` stands for its 254 data bytes alone.
//!
//! Hand-written rather than taken from a crate: it is 50 lines, the decoder must be strict
//! (never panic, reject every malformed input) and the firmware author gets the same
//! algorithm in C in `rigs/README.md`.

use thiserror::Error;

/// Why COBS encoding or decoding failed. The codec turns each variant into its own variant of
/// the same name and fields (`CodecError::Cobs`, …).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Error)]
pub enum CobsError {
    /// A code byte runs past the end of the input.
    #[error("the COBS code byte at offset {at} runs past the end of the input")]
    Cobs {
        /// Offset of that code byte in the encoded input.
        at: usize,
    },
    /// A 0x00 in the encoded input.
    #[error("a 0x00 at offset {at} in COBS-encoded bytes")]
    ZeroInFrame {
        /// Offset of the 0x00 in the encoded input.
        at: usize,
    },
    /// An output buffer too small.
    #[error("an output buffer of {got} bytes, {need} needed")]
    BufferTooSmall {
        /// Bytes the output needs: the longest encoding, or the input's length when decoding.
        need: usize,
        /// Bytes the output buffer holds.
        got: usize,
    },
}

/// The longest encoding of `n` bytes: one code byte per started run of 254 bytes. For
/// `n ≤ 253` it is exactly `n + 1`.
pub const fn max_encoded_len(n: usize) -> usize {
    n + n / 254 + 1
}

/// Encodes `src` into `dst` (without the 0x00 delimiter) and returns the encoded length.
/// The encoding is canonical: a block of 254 data bytes that ends the input is not followed by
/// an empty block.
pub fn encode(src: &[u8], dst: &mut [u8]) -> Result<usize, CobsError> {
    let need = max_encoded_len(src.len());
    if dst.len() < need {
        return Err(CobsError::BufferTooSmall { need, got: dst.len() });
    }
    let mut code_at = 0; // where the current block's code byte goes
    let mut out = 1; // next data byte
    let mut code: u8 = 1; // 1 + data bytes in the current block
    for (i, &byte) in src.iter().enumerate() {
        if byte != 0 {
            dst[out] = byte;
            out += 1;
            code += 1;
        }
        if byte == 0 || (code == 0xFF && i + 1 < src.len()) {
            dst[code_at] = code;
            code_at = out;
            out += 1;
            code = 1;
        }
    }
    dst[code_at] = code;
    Ok(out)
}

/// Decodes `src` (one frame's bytes, without the delimiter) into `dst`, which must hold at
/// least `src.len()` bytes (the decoding is always shorter). Rejects a 0x00 anywhere in `src`
/// ([`CobsError::ZeroInFrame`]) and a code byte that runs past the end ([`CobsError::Cobs`]).
/// An empty `src` decodes to nothing.
pub fn decode(src: &[u8], dst: &mut [u8]) -> Result<usize, CobsError> {
    if dst.len() < src.len() {
        return Err(CobsError::BufferTooSmall { need: src.len(), got: dst.len() });
    }
    // Invariant: out ≤ at (every block of `code` source bytes yields at most `code` bytes).
    let mut at = 0;
    let mut out = 0;
    while at < src.len() {
        let code = src[at];
        if code == 0 {
            return Err(CobsError::ZeroInFrame { at });
        }
        let end = at + code as usize;
        if end > src.len() {
            return Err(CobsError::Cobs { at });
        }
        for (j, &byte) in src.iter().enumerate().take(end).skip(at + 1) {
            if byte == 0 {
                return Err(CobsError::ZeroInFrame { at: j });
            }
            dst[out] = byte;
            out += 1;
        }
        at = end;
        if code != 0xFF && at < src.len() {
            dst[out] = 0;
            out += 1;
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn enc(src: &[u8]) -> Vec<u8> {
        let mut dst = vec![0; max_encoded_len(src.len())];
        let n = encode(src, &mut dst).unwrap();
        dst.truncate(n);
        dst
    }

    fn dec(src: &[u8]) -> Result<Vec<u8>, CobsError> {
        let mut dst = vec![0; src.len()];
        let n = decode(src, &mut dst)?;
        dst.truncate(n);
        Ok(dst)
    }

    /// The examples of the COBS article (Wikipedia), both ways.
    #[test]
    fn known_vectors() {
        let seq: Vec<u8> = (1..=0xFE).collect(); // 01 … FE
        let cases: Vec<(Vec<u8>, Vec<u8>)> = vec![
            (vec![], vec![0x01]),
            (vec![0x00], vec![0x01, 0x01]),
            (vec![0x00, 0x00], vec![0x01, 0x01, 0x01]),
            (vec![0x00, 0x11, 0x00], vec![0x01, 0x02, 0x11, 0x01]),
            (vec![0x11, 0x22, 0x00, 0x33], vec![0x03, 0x11, 0x22, 0x02, 0x33]),
            (vec![0x11, 0x22, 0x33, 0x44], vec![0x05, 0x11, 0x22, 0x33, 0x44]),
            (vec![0x11, 0x00, 0x00, 0x00], vec![0x02, 0x11, 0x01, 0x01, 0x01]),
            (seq.clone(), [&[0xFF][..], &seq].concat()),
            ([&[0x00][..], &seq].concat(), [&[0x01, 0xFF][..], &seq].concat()),
            ([&seq[..], &[0xFF]].concat(), [&[0xFF][..], &seq, &[0x02, 0xFF]].concat()),
            ([&seq[1..], &[0xFF, 0x00]].concat(), [&[0xFF][..], &seq[1..], &[0xFF, 0x01, 0x01]].concat()),
        ];
        for (plain, coded) in cases {
            assert_eq!(enc(&plain), coded, "encode {plain:02X?}");
            assert_eq!(dec(&coded).unwrap(), plain, "decode {coded:02X?}");
        }
    }

    #[test]
    fn round_trips_every_short_pattern_of_zeros() {
        for len in 0..=12usize {
            for mask in 0u32..(1 << len) {
                let plain: Vec<u8> = (0..len).map(|i| if mask & (1 << i) != 0 { 0 } else { i as u8 + 1 }).collect();
                let coded = enc(&plain);
                assert_eq!(coded.len(), len + 1);
                assert!(!coded.contains(&0));
                assert_eq!(dec(&coded).unwrap(), plain);
            }
        }
    }

    #[test]
    fn rejects_malformed_input() {
        assert_eq!(dec(&[0x03, 0x11]), Err(CobsError::Cobs { at: 0 }));
        assert_eq!(dec(&[0x02, 0x11, 0x05, 0x01]), Err(CobsError::Cobs { at: 2 }));
        assert_eq!(dec(&[0x00]), Err(CobsError::ZeroInFrame { at: 0 }));
        assert_eq!(dec(&[0x03, 0x11, 0x00]), Err(CobsError::ZeroInFrame { at: 2 }));
        assert_eq!(dec(&[]), Ok(vec![]));
        let mut small = [0u8; 2];
        assert_eq!(encode(&[1, 2, 3], &mut small), Err(CobsError::BufferTooSmall { need: 4, got: 2 }));
        assert_eq!(decode(&[4, 1, 2, 3], &mut small), Err(CobsError::BufferTooSmall { need: 4, got: 2 }));
    }
}
