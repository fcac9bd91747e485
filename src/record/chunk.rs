//! One top-level record of a recording, read without trusting a length in it: a chunk's
//! declared sizes bounded by what the file could hold, its CRC checked before any inner
//! record is handed out, every record's string and map lengths checked against the record
//! before mcap parses it, the summary section's CRC, and the little-endian field access the
//! walk over the file uses. [`super::reader`] builds the index and decodes on top of this.

use mcap::records::{Record, op};
use mcap::sans_io::{LinearReadEvent, LinearReader, LinearReaderOptions};

use super::error::{MessageError, SummaryError};

/// Bytes of a message record's header: channel, sequence, log time, publish time.
pub(super) const MESSAGE_HEAD: usize = 2 + 4 + 8 + 8;

pub(super) fn u16_at(b: &[u8], at: usize) -> Option<u16> {
    Some(u16::from_le_bytes(b.get(at..at + 2)?.try_into().ok()?))
}
pub(super) fn u32_at(b: &[u8], at: usize) -> Option<u32> {
    Some(u32::from_le_bytes(b.get(at..at + 4)?.try_into().ok()?))
}
pub(super) fn u64_at(b: &[u8], at: usize) -> Option<u64> {
    Some(u64::from_le_bytes(b.get(at..at + 8)?.try_into().ok()?))
}

/// The name of a metadata record body (a u32 length, then the bytes), if it is whole.
pub(super) fn metadata_name(body: &[u8]) -> Option<&[u8]> {
    let len = u32_at(body, 0)? as usize;
    body.get(4..4usize.checked_add(len)?)
}

/// Feeds `record` (one whole top-level record, opcode and length included) through mcap's
/// sans-io reader and hands every record it yields — a chunk's inner records, decompressed
/// and CRC-checked — to `f`.
pub(super) fn for_each_inner_record(
    record: &[u8],
    mut f: impl FnMut(u8, &[u8]) -> Result<(), VisitError>,
) -> Result<(), ChunkFailure> {
    check_chunk_size(record)?;
    // No record inside may be longer than the chunk could hold either: a damaged inner length
    // would otherwise be allocated for before it is read.
    let limit = usize::try_from(chunk_size_bound(record.len())).unwrap_or(usize::MAX);
    // The CRC is checked before the first record is handed out (the chunk is decompressed
    // whole first): a damaged chunk's garbage never reaches the visitor, which could only
    // refuse it as a message that does not decode.
    let mut reader = LinearReader::new_with_options(
        LinearReaderOptions::default()
            .with_skip_start_magic(true)
            .with_skip_end_magic(true)
            .with_prevalidate_chunk_crcs(true)
            .with_record_length_limit(limit),
    );
    let mut rest = record;
    while let Some(event) = reader.next_event() {
        match event.map_err(ChunkFailure::Damaged)? {
            LinearReadEvent::ReadRequest(n) => {
                let k = n.min(rest.len());
                reader.insert(k).copy_from_slice(&rest[..k]);
                reader.notify_read(k);
                rest = &rest[k..];
            }
            LinearReadEvent::Record { opcode, data } => f(opcode, data).map_err(ChunkFailure::Visitor)?,
        }
    }
    Ok(())
}

/// The most a chunk may say it decompresses to: 256 times its compressed bytes (JSON under
/// zstd compresses about tenfold), at least 64 MiB, at most 1 GiB. A damaged length field
/// could otherwise ask mcap's decompressor for exabytes, and the allocation failure aborts the
/// process — a reader must never trust a length it has not bounded by the file.
pub(super) fn chunk_size_bound(compressed: usize) -> u64 {
    (256 * compressed as u64).clamp(64 << 20, 1 << 30)
}

/// Refuses a chunk record whose declared uncompressed size is beyond [`chunk_size_bound`]
/// before anything is allocated for it. Layout: opcode, length (u64), message start and end
/// times (u64 each), uncompressed size (u64), …
pub(super) fn check_chunk_size(record: &[u8]) -> Result<(), ChunkFailure> {
    if record.first() != Some(&op::CHUNK) {
        return Ok(());
    }
    let Some(field) = record.get(25..33) else {
        return Err(ChunkFailure::Implausible { declared: 0, bound: 0 });
    };
    let mut le = [0u8; 8];
    le.copy_from_slice(field);
    let declared = u64::from_le_bytes(le);
    let bound = chunk_size_bound(record.len());
    if declared > bound { Err(ChunkFailure::Implausible { declared, bound }) } else { Ok(()) }
}

/// Walks the length-prefixed fields of a record body without allocating.
pub(super) struct Fields<'b> {
    body: &'b [u8],
    at: usize,
}

impl Fields<'_> {
    fn rest(&self) -> usize {
        self.body.len().saturating_sub(self.at)
    }
    fn skip(&mut self, n: usize) -> bool {
        if n > self.rest() {
            return false;
        }
        self.at += n;
        true
    }
    /// A u32 length and that many bytes.
    fn prefixed(&mut self) -> bool {
        match u32_at(self.body, self.at) {
            Some(n) => self.skip(4) && self.skip(n as usize),
            None => false,
        }
    }
    /// A map of strings to strings: a u32 byte length, then the pairs.
    fn string_map(&mut self) -> bool {
        let Some(n) = u32_at(self.body, self.at) else { return false };
        if !self.skip(4) || n as usize > self.rest() {
            return false;
        }
        let end = self.at + n as usize;
        while self.at < end {
            if !(self.prefixed() && self.prefixed()) {
                return false;
            }
        }
        true
    }
}

/// Whether mcap's record parser may be handed `body`: every length-prefixed string and map in
/// it fits in the body. The parser reserves a string's announced length before reading it (a
/// damaged length asks for up to 4 GiB), and slices an attachment by its lengths unchecked.
pub(super) fn parse_is_bounded(opcode: u8, body: &[u8]) -> bool {
    let mut f = Fields { body, at: 0 };
    match opcode {
        op::HEADER => f.prefixed() && f.prefixed(),
        op::SCHEMA => f.skip(2) && f.prefixed() && f.prefixed(),
        op::CHANNEL => f.skip(4) && f.prefixed() && f.prefixed() && f.string_map(),
        op::CHUNK => f.skip(28) && f.prefixed(),
        op::CHUNK_INDEX => f.skip(32) && f.prefixed() && f.skip(8) && f.prefixed(),
        op::ATTACHMENT => f.skip(16) && f.prefixed() && f.prefixed() && f.skip(8) && f.rest() >= 4,
        op::ATTACHMENT_INDEX => f.skip(40) && f.prefixed() && f.prefixed(),
        op::METADATA => f.prefixed() && f.string_map(),
        op::METADATA_INDEX => f.skip(16) && f.prefixed(),
        _ => true,
    }
}

/// `mcap::parse_record`, refusing a record whose lengths run past its end before mcap
/// allocates for them.
pub(super) fn parse_record(opcode: u8, body: &[u8]) -> Result<Record<'_>, SummaryError> {
    if !parse_is_bounded(opcode, body) {
        return Err(SummaryError::Lengths { opcode });
    }
    Ok(mcap::parse_record(opcode, body)?)
}

/// A message the visitor refused.
#[derive(Debug)]
pub(super) struct VisitError {
    pub(super) topic: &'static str,
    pub(super) log_time_ns: u64,
    pub(super) cause: MessageError,
}

pub(super) enum ChunkFailure {
    /// CRC, decompression or framing: the chunk is skipped.
    Damaged(mcap::McapError),
    /// A size field beyond any this file could hold: the chunk is skipped unread.
    Implausible { declared: u64, bound: u64 },
    /// The visitor refused a message: a real error.
    Visitor(VisitError),
}

/// Why a chunk was skipped because of `failure`, for a human.
pub(super) fn failure_reason(failure: &ChunkFailure) -> String {
    match failure {
        ChunkFailure::Damaged(mcap::McapError::BadChunkCrc { saved, calculated }) => {
            format!("CRC mismatch (stored {saved:08x}, computed {calculated:08x})")
        }
        ChunkFailure::Damaged(e) => e.to_string(),
        ChunkFailure::Implausible { declared, bound } => {
            format!("it claims {declared} bytes uncompressed, more than the {bound} this chunk could hold")
        }
        ChunkFailure::Visitor(v) => format!("a {} message does not decode: {}", v.topic, v.cause),
    }
}

/// Decompresses `record` (a whole chunk record) and checks its CRC, sizes and the framing of
/// the records inside, handing them to no one.
pub(super) fn verify_chunk(record: &[u8]) -> Result<(), ChunkFailure> {
    for_each_inner_record(record, |_, _| Ok(()))
}

/// Channel, log time and JSON of a message record body.
pub(super) fn split_message(body: &[u8]) -> Option<(u16, u64, &[u8])> {
    if body.len() < MESSAGE_HEAD {
        return None;
    }
    Some((u16_at(body, 0)?, u64_at(body, 6)?, &body[MESSAGE_HEAD..]))
}

/// Runs mcap's linear reader over the summary section (from the data-end record to the end
/// of the file) with the summary CRC check on.
pub(super) fn check_summary(from_data_end: &[u8]) -> Result<(), SummaryError> {
    let limit = usize::try_from(chunk_size_bound(from_data_end.len())).unwrap_or(usize::MAX);
    let mut reader = LinearReader::new_with_options(
        LinearReaderOptions::default()
            .with_record_length_limit(limit)
            .with_skip_start_magic(true)
            .with_emit_chunks(true)
            .with_validate_summary_section_crc(true)
            .with_check_finishes_after_end_magic(true),
    );
    let mut rest = from_data_end;
    let mut saw_footer = false;
    while let Some(event) = reader.next_event() {
        match event? {
            LinearReadEvent::ReadRequest(n) => {
                let k = n.min(rest.len());
                reader.insert(k).copy_from_slice(&rest[..k]);
                reader.notify_read(k);
                rest = &rest[k..];
            }
            LinearReadEvent::Record { opcode, data } => {
                if opcode == op::FOOTER {
                    saw_footer = true;
                } else if opcode != op::DATA_END {
                    parse_record(opcode, data)?;
                }
            }
        }
    }
    if saw_footer { Ok(()) } else { Err(SummaryError::NoFooter) }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_metadata_name_is_read_only_when_whole() {
        let mut body = 15u32.to_le_bytes().to_vec();
        body.extend_from_slice(b"cartlab.preview");
        body.extend_from_slice(&[0, 0, 0, 0]);
        assert_eq!(metadata_name(&body), Some(&b"cartlab.preview"[..]));
        assert_eq!(metadata_name(&body[..10]), None, "a name cut short");
        assert_eq!(metadata_name(&u32::MAX.to_le_bytes()), None, "a length past the end");
    }

    #[test]
    fn a_record_whose_string_length_runs_past_its_end_is_refused_before_mcap_allocates_for_it() {
        // A channel record: id, schema id, then a topic "announcing" 4 GiB (mcap's parser would
        // reserve that much before finding the record too short).
        let mut body = vec![1, 0, 1, 0];
        body.extend_from_slice(&0xffff_fff0u32.to_le_bytes());
        body.extend_from_slice(b"/cart/state");
        assert!(matches!(parse_record(op::CHANNEL, &body), Err(SummaryError::Lengths { opcode: op::CHANNEL })));
        // The same record with honest lengths parses.
        let mut ok = vec![1, 0, 1, 0];
        for s in ["/cart/state", "json"] {
            ok.extend_from_slice(&(s.len() as u32).to_le_bytes());
            ok.extend_from_slice(s.as_bytes());
        }
        ok.extend_from_slice(&0u32.to_le_bytes());
        assert!(matches!(parse_record(op::CHANNEL, &ok), Ok(Record::Channel(c)) if c.topic == "/cart/state"));
        // An attachment too short for its CRC is refused (mcap would slice out of bounds).
        assert!(!parse_is_bounded(op::ATTACHMENT, &[0; 34]));
    }
}
