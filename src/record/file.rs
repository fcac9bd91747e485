//! [`RecordingFile`]: a recording opened once and read in several passes over one index —
//! a figure's (the sparse topics whole, the dense ones inside its window, or the preview), a
//! streaming reader's (`RecordingIndex::stream`: a few chunks at a time, the mapped pages given
//! back as it goes).

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};

use mcap::records::{Record, op};

use super::chunk::parse_record;
use super::error::{MessageError, RecordError};
use super::mmap::FileBytes;
use super::preview::Preview;
use super::reader::{Index, Recording, Recovery, Skip, TopicFilter};
use super::topic::Topic;
use super::types::SessionInfo;

/// What [`RecordingIndex::decode_units`] gives back: each decoded unit's number and
/// accumulator, in order, and the damaged units apart.
pub(crate) type Decoded<A> = (Vec<(usize, A)>, Vec<Skip>);

/// An open recording, for a reader that decodes it in several passes over one index (a
/// figure: the sparse topics whole, the dense ones only inside its window, or the preview
/// instead of them).
pub struct RecordingFile {
    path: PathBuf,
    bytes: FileBytes,
}

impl RecordingFile {
    /// Opens the recording at `path`, memory-mapped; nothing is parsed until `RecordingFile::index`.
    pub fn open(path: &Path) -> Result<RecordingFile, RecordError> {
        Ok(RecordingFile { path: path.to_path_buf(), bytes: FileBytes::open(path)? })
    }

    /// The top-level walk (no decompression).
    pub fn index(&self) -> Result<RecordingIndex<'_>, RecordError> {
        // The walk touches every chunk's header and message indexes (on a 1 kHz recording,
        // 40 % of the file): what it needs is parsed, so the pages go back to the kernel
        // behind it, and the rest after it.
        let index = Index::build_releasing(&self.path, self.bytes.as_slice(), &|r| self.bytes.release(r))?;
        self.bytes.release(0..self.bytes.as_slice().len());
        Ok(RecordingIndex { index, file: Some(&self.bytes) })
    }
}

/// The index of a [`RecordingFile`].
pub struct RecordingIndex<'a> {
    index: Index<'a>,
    /// The mapping the index reads, for a streaming reader to give pages back (`stream`).
    file: Option<&'a FileBytes>,
}

impl RecordingIndex<'_> {
    /// The session metadata; `None` when the file lacks its `session` record.
    pub fn session(&self) -> Option<&SessionInfo> {
        self.index.session.as_ref()
    }

    /// The drawing preview (`super::preview`) when it covers every tick in the file — as
    /// many ticks as `/control/tick` has messages; `None` otherwise (no preview, a file cut
    /// before its last flush, an unreadable preview record).
    pub fn preview(&self) -> Option<Preview> {
        let mut whole = Preview::default();
        for &(start, end) in &self.index.previews {
            let record = parse_record(op::METADATA, &self.index.bytes[start..end]);
            self.release_around(start..end);
            match record {
                Ok(Record::Metadata(m)) => whole.merge(Preview::from_metadata(&m.metadata)?),
                _ => return None,
            }
        }
        let ticks = self.index.topic_counts().iter().find(|t| t.topic == Topic::Tick.name()).map_or(0, |t| t.messages);
        (ticks > 0 && whole.ticks() == ticks).then_some(whole)
    }

    /// The preview records the file holds, merged in file order up to the first that does not
    /// read: on a file cut before its last flush, the ticks up to the last whole flush (the
    /// rest are after its last bucket). Empty without any.
    pub fn preview_prefix(&self) -> Preview {
        let mut whole = Preview::default();
        for &(start, end) in &self.index.previews {
            let record = parse_record(op::METADATA, &self.index.bytes[start..end]);
            self.release_around(start..end);
            match record {
                Ok(Record::Metadata(m)) => match Preview::from_metadata(&m.metadata) {
                    Some(p) => whole.merge(p),
                    None => break,
                },
                _ => break,
            }
        }
        whole
    }

    /// Gives back the mapped pages of a record read (a preview's, between chunks all over the
    /// file), with the neighbours the kernel maps around each page read (`Index::unit_range`):
    /// an hour's previews had otherwise kept 80 MB of the file resident.
    fn release_around(&self, range: std::ops::Range<usize>) {
        if let Some(file) = self.file {
            file.release(
                range.start.saturating_sub(super::reader::FAULT_AROUND)..range.end + super::reader::FAULT_AROUND,
            );
        }
    }

    /// Session times of the first and the last message of `topic` (from the message indexes).
    pub fn span_s(&self, topic: Topic) -> Option<(f64, f64)> {
        let c = self.index.topic_counts().into_iter().find(|t| t.topic == topic.name())?;
        let origin = self.index.time_origin();
        let s = |ns: u64| ns.saturating_sub(origin) as f64 * 1e-9;
        Some((s(c.first_log_time_ns?), s(c.last_log_time_ns?)))
    }

    /// Decodes the topics in `filter`, only the messages inside `window_s` (session time,
    /// both ends included) when given — and only the chunks that hold some.
    pub fn read(&self, filter: &TopicFilter, window_s: Option<(f64, f64)>) -> Result<Recording, RecordError> {
        self.index.read(filter, window_s)
    }

    /// Visits every message of the topics in `filter` a few chunks at a time, so memory is
    /// bounded by those chunks and whatever `merge` keeps, not by the file: each chunk's
    /// messages go to `visit` (in parallel, one accumulator per chunk), the accumulators to
    /// `merge` in file order. Returns the recovery, damaged chunks skipped as in `read`.
    pub(crate) fn stream<A, F>(
        &self,
        filter: &TopicFilter,
        visit: F,
        merge: impl FnMut(A),
    ) -> Result<Recovery, RecordError>
    where
        A: Default + Send,
        F: Fn(&mut A, Topic, u64, &[u8]) -> Result<(), MessageError> + Sync,
    {
        self.stream_units(&self.index.units_with(filter), filter, visit, merge)
    }

    /// [`RecordingIndex::stream`] over `units` only (from [`RecordingIndex::units_in`]).
    pub(crate) fn stream_units<A, F>(
        &self,
        units: &[usize],
        filter: &TopicFilter,
        visit: F,
        mut merge: impl FnMut(A),
    ) -> Result<Recovery, RecordError>
    where
        A: Default + Send,
        F: Fn(&mut A, Topic, u64, &[u8]) -> Result<(), MessageError> + Sync,
    {
        /// Chunks decoded at once: a few MiB of JSON, and both cores busy.
        const UNITS_PER_BATCH: usize = 16;
        let mut skips = Vec::new();
        for batch in units.chunks(UNITS_PER_BATCH) {
            let (parts, mut s) = self.index.decode_units(batch, filter, &visit)?;
            skips.append(&mut s);
            parts.into_iter().for_each(&mut merge);
            for &i in batch {
                if let (Some(file), Some(range)) = (self.file, self.index.unit_range(i)) {
                    file.release(range);
                }
            }
        }
        Ok(self.index.recovery(&skips))
    }

    /// The units (chunks, or messages outside any chunk), in file order, that hold a message
    /// of a topic in `filter` logged inside `window_s` (session time, both ends included), by
    /// their message indexes: nothing is decompressed to find them.
    pub(crate) fn units_in(&self, filter: &TopicFilter, window_s: (f64, f64)) -> Vec<usize> {
        let origin = self.index.time_origin();
        let ns = |s: f64| if s == f64::INFINITY { u64::MAX } else { super::topic::log_time_ns(origin, s) };
        let (a, b) = (ns(window_s.0), ns(window_s.1));
        self.index.units_where(|topic, first, last| filter.contains(topic) && first <= b && last >= a)
    }

    /// Decodes `units` (from [`RecordingIndex::units_in`]) as `RecordingIndex::stream` does one
    /// batch: each unit's messages of the topics in `filter` to `visit`, in parallel, one
    /// accumulator per unit, back in the order of `units` with the unit's number; a damaged
    /// unit is left out and returned apart (for [`RecordingIndex::recovery`]). The units'
    /// mapped pages are given back afterwards.
    pub(crate) fn decode_units<A, F>(
        &self,
        units: &[usize],
        filter: &TopicFilter,
        visit: F,
    ) -> Result<Decoded<A>, RecordError>
    where
        A: Default + Send,
        F: Fn(&mut A, Topic, u64, &[u8]) -> Result<(), MessageError> + Sync,
    {
        let (parts, skips) = self.index.decode_units(units, filter, &visit)?;
        let damaged: Vec<usize> = skips.iter().map(Skip::unit).collect();
        let decoded = units.iter().copied().filter(|u| !damaged.contains(u)).zip(parts).collect();
        for &i in units {
            if let (Some(file), Some(range)) = (self.file, self.index.unit_range(i)) {
                file.release(range);
            }
        }
        Ok((decoded, skips))
    }

    /// Verifies every chunk (decompression, CRC, framing), the pages given back as it goes:
    /// the damaged ones, for [`RecordingIndex::recovery`]; `None` when `stop` was raised
    /// before the last chunk (the check was cut short: its verdict would be partial).
    pub(crate) fn verify_chunks(&self, stop: &AtomicBool) -> Option<Vec<Skip>> {
        let keep_going = || !stop.load(Ordering::Relaxed);
        let skips = match self.file {
            Some(file) => self.index.verify_chunks_releasing(&[], &|r| file.release(r), &keep_going),
            None => self.index.verify_chunks_releasing(&[], &|_| {}, &keep_going),
        };
        keep_going().then_some(skips)
    }

    /// How much of the file reads, with the units in `skips` damaged besides those the walk
    /// found.
    pub(crate) fn recovery(&self, skips: &[Skip]) -> Recovery {
        self.index.recovery(skips)
    }
}
