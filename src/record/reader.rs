//! Reading a recording back, complete or cut short (killed mid-write, disk full).
//!
//! The file is memory-mapped. A walk over its top-level records (opcode + length, no
//! decompression) finds the channels, the `session` metadata, the tick digests, the chunks
//! and the message indexes after each chunk, and stops cleanly at the first incomplete
//! record: what follows is the unreadable tail. Message counts per topic come from the
//! lengths of the message indexes (their entries are not read), so topics nobody asked for
//! are never decompressed, nor even paged in. Chunks holding a wanted topic are then
//! decompressed in parallel (rayon), through mcap's sans-io linear reader with each chunk's
//! CRC checked *before* any of its records is handed out, and their messages are handed to a
//! visitor as borrowed JSON — no allocation per message beyond what the caller's decoding does.
//!
//! A damaged chunk (CRC, decompression, framing, a size beyond what the file could hold) is
//! skipped and reported — which topics, which session seconds, why — in [`Recovery`]; every
//! other chunk is read. A message that does not decode inside a chunk that verifies is a real
//! error ([`RecordError::Decode`]): a writer and a reader that disagree. `info` verifies every
//! chunk (`Index::verify_chunks`); the other readers verify the chunks they decode.
//!
//! A file is `complete` when it has its data-end record, a summary whose CRC checks, the
//! footer and the closing magic; a complete file may still have damaged chunks.

use std::collections::{BTreeMap, HashMap};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use mcap::records::{Record, op};
use rayon::prelude::*;
use serde::Serialize;
use serde::de::DeserializeOwned;

use super::chunk::{
    ChunkFailure, VisitError, check_summary, failure_reason, for_each_inner_record, metadata_name, parse_record,
    split_message, u16_at, u32_at, u64_at, verify_chunk,
};
use super::digest::{DIGEST_METADATA, TickDigest};
use super::error::{MessageError, RecordError};
pub use super::filter::TopicFilter;
use super::mmap::FileBytes;
use super::preview::PREVIEW_METADATA;
pub use super::recovery::{DamagedChunk, Recovery};
use super::topic::Topic;
use super::topic::log_time_ns;
use super::types::SessionInfo;
use super::types::topics::{SampleMsg, StateMsg, TickMsg, TruthMsg};
use super::writer::SESSION_METADATA;
use crate::vocab::{EventRecord, ParamRecord, StatsRecord};

/// Messages of one topic (any topic on any channel of that name).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TopicCount {
    /// The topic's name, or `<channel N>` for a channel the file never described.
    pub topic: String,
    /// Messages in the readable part, counted from the message indexes (damaged chunks included).
    pub messages: u64,
    /// MCAP log time of its first message \[ns\]; `None` without messages.
    pub first_log_time_ns: Option<u64>,
    /// MCAP log time of its last message \[ns\]; `None` without messages.
    pub last_log_time_ns: Option<u64>,
}

/// A decoded recording: the topics the filter asked for (the others left empty).
#[derive(Debug, Clone, PartialEq)]
pub struct Recording {
    /// The file read, as given.
    pub path: PathBuf,
    /// The session metadata; `None` when the file lacks its `session` record.
    pub session: Option<SessionInfo>,
    /// `/cart/sample` messages, in file order; empty unless the filter asks for the topic.
    pub samples: Vec<SampleMsg>,
    /// `/cart/state` messages, in file order; empty unless the filter asks for the topic.
    pub states: Vec<StateMsg>,
    /// `/sim/truth` messages (simulated sessions only), in file order; empty unless the filter asks for them.
    pub truth: Vec<TruthMsg>,
    /// `/control/tick` messages, in file order; empty unless the filter asks for the topic.
    pub ticks: Vec<TickMsg>,
    /// `/control/params` records, in file order; empty unless the filter asks for the topic.
    pub params: Vec<ParamRecord>,
    /// `/events` records, in file order; empty unless the filter asks for the topic.
    pub events: Vec<EventRecord>,
    /// `/loop/stats` records, in file order; empty unless the filter asks for the topic.
    pub stats: Vec<StatsRecord>,
    /// Every topic present, known or not, with its message count in the readable part.
    pub topics: Vec<TopicCount>,
    /// How much of the file could be read, and which chunks were skipped as damaged.
    pub recovery: Recovery,
}

impl Recording {
    /// Messages of the topic named `topic` in the readable part, decoded or not (0 when absent).
    pub fn count(&self, topic: &str) -> u64 {
        self.topics.iter().find(|t| t.topic == topic).map_or(0, |t| t.messages)
    }
}

/// Reads `path` and decodes the topics in `filter`.
pub fn read_recording(path: &Path, filter: &TopicFilter) -> Result<Recording, RecordError> {
    let bytes = FileBytes::open(path)?;
    read_recording_bytes(path, bytes.as_slice(), filter)
}

/// [`read_recording`] of a file already in memory; `path` only names it (in errors and in
/// [`Recording::path`]).
pub fn read_recording_bytes(path: &Path, bytes: &[u8], filter: &TopicFilter) -> Result<Recording, RecordError> {
    Index::build(path, bytes)?.read(filter, None)
}

/// Per-chunk accumulator of [`read_recording`].
#[derive(Default)]
struct Decoded {
    samples: Vec<SampleMsg>,
    states: Vec<StateMsg>,
    truth: Vec<TruthMsg>,
    ticks: Vec<TickMsg>,
    params: Vec<ParamRecord>,
    events: Vec<EventRecord>,
    stats: Vec<StatsRecord>,
}

fn json<T: DeserializeOwned>(data: &[u8]) -> Result<T, MessageError> {
    Ok(serde_json::from_slice(data)?)
}

impl Decoded {
    fn push(&mut self, topic: Topic, _log_time: u64, data: &[u8]) -> Result<(), MessageError> {
        match topic {
            Topic::Sample => self.samples.push(json(data)?),
            Topic::State => self.states.push(json(data)?),
            Topic::Truth => self.truth.push(json(data)?),
            Topic::Tick => self.ticks.push(json(data)?),
            Topic::Params => self.params.push(json(data)?),
            Topic::Events => self.events.push(json(data)?),
            Topic::Stats => self.stats.push(json(data)?),
        }
        Ok(())
    }
}

const MAGIC_LEN: usize = 8;
const RECORD_HEAD: usize = 9; // opcode u8 + length u64

/// Messages of one channel in one place (a chunk or the top level).
#[derive(Debug, Clone, Copy)]
struct ChannelSpan {
    channel: u16,
    messages: u64,
    first: u64,
    last: u64,
}

/// A unit of data, in file order.
#[derive(Debug)]
struct Unit {
    start: usize,
    end: usize,
    kind: UnitKind,
    /// Channels with messages in it, from the message indexes (or from decoding it once).
    spans: Vec<ChannelSpan>,
    /// Its message indexes were all seen (a record other than a message index followed).
    indexed: bool,
    /// A chunk's message start and end times (from its header).
    times: Option<(u64, u64)>,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum UnitKind {
    Chunk,
    Message,
}

/// The result of the top-level walk of a file in memory.
pub(crate) struct Index<'a> {
    path: PathBuf,
    pub(super) bytes: &'a [u8],
    units: Vec<Unit>,
    /// Channel id → (topic name, known topic).
    channels: HashMap<u16, (String, Option<Topic>)>,
    pub(crate) session: Option<SessionInfo>,
    /// Tick digests, in file order.
    pub(crate) digests: Vec<TickDigest>,
    /// Body ranges of the preview metadata records, in file order (parsed on demand: an
    /// hour's are megabytes of JSON that only a figure reads).
    pub(super) previews: Vec<(usize, usize)>,
    complete: bool,
    readable_end: usize,
    notes: Vec<String>,
    /// Chunks found damaged by the walk itself (those it had to decode to index them).
    skips: Vec<Skip>,
}

/// Entries up to which a message index is scanned for its exact first and last log times;
/// a longer one gives its first and last entries (our writer's are in time order), and a
/// chunk with one channel takes them from its header anyway.
const INDEX_SCAN_LIMIT: usize = 256;

/// Span of a message-index record body: channel id, then a u32 byte length of
/// (log time u64, offset u64) entries. The count comes from the length alone.
fn parse_message_index(body: &[u8]) -> Option<ChannelSpan> {
    let channel = u16_at(body, 0)?;
    let len = u32_at(body, 2)? as usize;
    let entries = body.get(6..6 + len)?;
    let n = entries.len() / 16;
    let time = |i: usize| u64_at(entries, i * 16);
    let (mut first, mut last) = (u64::MAX, 0);
    if n <= INDEX_SCAN_LIMIT {
        for i in 0..n {
            let t = time(i)?;
            first = first.min(t);
            last = last.max(t);
        }
    } else {
        let (a, b) = (time(0)?, time(n - 1)?);
        (first, last) = (a.min(b), a.max(b));
    }
    Some(ChannelSpan { channel, messages: n as u64, first, last })
}

impl Unit {
    /// All of a chunk's message indexes were seen: one channel's span is the chunk's.
    fn close_index(&mut self) {
        self.indexed = true;
        if let ([span], Some((first, last))) = (self.spans.as_mut_slice(), self.times) {
            span.first = first;
            span.last = last;
        }
    }
}

/// A unit skipped as damaged, with what its message indexes said of it.
#[derive(Debug, Clone)]
pub(crate) struct Skip {
    unit: usize,
    start: usize,
    spans: Vec<ChannelSpan>,
    times: Option<(u64, u64)>,
    reason: String,
}

impl Skip {
    /// The unit skipped.
    pub(crate) fn unit(&self) -> usize {
        self.unit
    }

    fn new(unit: usize, u: &Unit, failure: &ChunkFailure) -> Skip {
        Skip { unit, start: u.start, spans: u.spans.clone(), times: u.times, reason: failure_reason(failure) }
    }
}

/// The kernel's fault-around window (`fault_around_bytes`, 64 KiB by default): what a read
/// of one mapped page may map of the cached pages around it.
pub(crate) const FAULT_AROUND: usize = 64 << 10;

/// Longest a chunk header's time range may be to be believed for a chunk without indexes.
const PLAUSIBLE_CHUNK_SPAN_NS: u64 = 24 * 3600 * 1_000_000_000;

impl<'a> Index<'a> {
    /// Walks the top-level records of `bytes` (the whole file).
    pub(crate) fn build(path: &Path, bytes: &'a [u8]) -> Result<Index<'a>, RecordError> {
        Self::build_releasing(path, bytes, &|_| {})
    }

    /// [`Index::build`], giving the bytes behind the walk back every few MiB through
    /// `release` (a mapping's pages: the walk reads every chunk's header and message indexes,
    /// 40 % of a 1 kHz recording, and keeps only what it parsed of them).
    pub(crate) fn build_releasing(
        path: &Path,
        bytes: &'a [u8],
        release: &dyn Fn(std::ops::Range<usize>),
    ) -> Result<Index<'a>, RecordError> {
        /// Bytes walked between two releases.
        const RELEASE_STEP: usize = 8 << 20;
        let mut released = 0;
        if bytes.len() < MAGIC_LEN || &bytes[..MAGIC_LEN] != mcap::MAGIC {
            return Err(RecordError::NotMcap { path: path.to_path_buf() });
        }
        let mut ix = Index {
            path: path.to_path_buf(),
            bytes,
            units: Vec::new(),
            channels: HashMap::new(),
            session: None,
            digests: Vec::new(),
            previews: Vec::new(),
            complete: false,
            readable_end: MAGIC_LEN,
            notes: Vec::new(),
            skips: Vec::new(),
        };
        let mut pos = MAGIC_LEN;
        let mut data_end_at = None;
        let mut footer_end = None;
        let mut stop_reason = None;
        while pos < bytes.len() {
            let Some(len) = u64_at(bytes, pos + 1) else {
                stop_reason = Some(format!("a record header cut short at byte {pos}"));
                break;
            };
            let opcode = bytes[pos];
            let end = usize::try_from(len)
                .ok()
                .and_then(|l| pos.checked_add(RECORD_HEAD)?.checked_add(l))
                .filter(|&e| e <= bytes.len());
            let Some(end) = end else {
                stop_reason = Some(format!(
                    "an incomplete record (opcode 0x{opcode:02x}, {} bytes announced, {} present) at byte {pos}",
                    len,
                    bytes.len() - pos - RECORD_HEAD.min(bytes.len() - pos)
                ));
                break;
            };
            if opcode == 0 {
                stop_reason = Some(format!("an invalid record (opcode 0) at byte {pos}"));
                break;
            }
            let body = &bytes[pos + RECORD_HEAD..end];
            if opcode != op::MESSAGE_INDEX
                && let Some(u) = ix.units.last_mut()
                && !u.indexed
            {
                u.close_index();
            }
            match opcode {
                op::CHUNK => ix.units.push(Unit {
                    start: pos,
                    end,
                    kind: UnitKind::Chunk,
                    spans: Vec::new(),
                    indexed: false,
                    times: u64_at(body, 0).zip(u64_at(body, 8)),
                }),
                op::MESSAGE_INDEX => match (parse_message_index(body), ix.units.last_mut()) {
                    (Some(span), Some(u)) if u.kind == UnitKind::Chunk && !u.indexed => {
                        if span.messages > 0 {
                            u.spans.push(span)
                        }
                    }
                    _ => ix.notes.push(format!("a stray message index at byte {pos}")),
                },
                op::MESSAGE => {
                    let spans = split_message(body)
                        .map(|(channel, t, _)| vec![ChannelSpan { channel, messages: 1, first: t, last: t }])
                        .unwrap_or_default();
                    ix.units.push(Unit { start: pos, end, kind: UnitKind::Message, spans, indexed: true, times: None });
                }
                op::CHANNEL | op::SCHEMA | op::METADATA => ix.top_level_record(opcode, body, pos),
                op::DATA_END => data_end_at = Some(pos),
                op::FOOTER => {
                    footer_end = Some(end);
                    pos = end;
                    break;
                }
                _ => {}
            }
            pos = end;
            if pos - released >= RELEASE_STEP {
                release(released..pos);
                released = pos;
            }
        }
        ix.readable_end = pos;
        // Complete: footer, then exactly the end magic, and a summary whose CRC checks.
        if let (Some(data_end), Some(fend)) = (data_end_at, footer_end) {
            if bytes.len() == fend + MAGIC_LEN && &bytes[fend..] == mcap::MAGIC {
                match check_summary(&bytes[data_end..]) {
                    Ok(()) => {
                        ix.complete = true;
                        ix.readable_end = bytes.len();
                    }
                    Err(e) => ix.notes.push(format!("the summary is damaged: {e}")),
                }
            } else {
                ix.notes.push("the footer is not followed by the end magic".into());
            }
        } else if let Some(r) = stop_reason {
            ix.notes.push(format!("stopped at {r}"));
        } else if data_end_at.is_none() {
            ix.notes.push("the file ends after a complete record but has no data end, summary or footer".into());
        }
        ix.open_unindexed_chunks();
        Ok(ix)
    }

    fn top_level_record(&mut self, opcode: u8, body: &[u8], pos: usize) {
        // A preview is kept as a byte range unparsed: parsing copies its megabytes of JSON
        // on every open, and only a figure reads it.
        if opcode == op::METADATA && metadata_name(body) == Some(PREVIEW_METADATA.as_bytes()) {
            self.previews.push((pos + RECORD_HEAD, pos + RECORD_HEAD + body.len()));
            return;
        }
        match parse_record(opcode, body) {
            Ok(Record::Channel(c)) => {
                let known = Topic::from_name(&c.topic);
                self.channels.insert(c.id, (c.topic, known));
            }
            Ok(Record::Metadata(m)) if m.name == SESSION_METADATA => {
                self.session = Some(SessionInfo::from_metadata(&m.metadata));
            }
            Ok(Record::Metadata(m)) if m.name == DIGEST_METADATA => match TickDigest::from_metadata(&m.metadata) {
                Some(d) => self.digests.push(d),
                None => self.notes.push(format!("an unreadable tick digest at byte {pos}")),
            },
            Ok(_) => {}
            Err(e) => self.notes.push(format!("an unreadable record (opcode 0x{opcode:02x}) at byte {pos}: {e}")),
        }
    }

    /// Decodes, once, every chunk whose message indexes we lack or that has none (the last
    /// chunk of a cut file, a channel chunk of older recordings), or whose indexes name a
    /// channel not yet known (the first chunk, which carries the schemas and channels when the
    /// summary is missing): picks up the channels and schemas inside, and counts its messages.
    fn open_unindexed_chunks(&mut self) {
        let bytes = self.bytes;
        for i in 0..self.units.len() {
            let u = &self.units[i];
            let unknown_channel = u.spans.iter().any(|s| !self.channels.contains_key(&s.channel));
            if u.kind != UnitKind::Chunk || (u.indexed && !u.spans.is_empty() && !unknown_channel) {
                continue;
            }
            let (start, end) = (u.start, u.end);
            let mut spans: Vec<ChannelSpan> = Vec::new();
            let mut channels = Vec::new();
            let r = for_each_inner_record(&bytes[start..end], |opcode, body| {
                match opcode {
                    op::MESSAGE => {
                        if let Some((channel, t, _)) = split_message(body) {
                            match spans.iter_mut().find(|s| s.channel == channel) {
                                Some(s) => {
                                    s.messages += 1;
                                    s.first = s.first.min(t);
                                    s.last = s.last.max(t);
                                }
                                None => spans.push(ChannelSpan { channel, messages: 1, first: t, last: t }),
                            }
                        }
                    }
                    op::CHANNEL => {
                        if let Ok(Record::Channel(c)) = parse_record(opcode, body) {
                            channels.push(c);
                        }
                    }
                    _ => {}
                }
                Ok::<(), VisitError>(())
            });
            for c in channels {
                let known = Topic::from_name(&c.topic);
                self.channels.insert(c.id, (c.topic, known));
            }
            match r {
                Ok(()) => {
                    let u = &mut self.units[i];
                    u.spans = spans;
                    u.indexed = true;
                }
                Err(failure) => {
                    let skip = Skip::new(i, &self.units[i], &failure);
                    self.skips.push(skip);
                    self.units[i].spans.clear();
                }
            }
        }
    }

    pub(crate) fn path(&self) -> &Path {
        &self.path
    }

    /// See [`RecordingIndex::read`].
    pub(super) fn read(&self, filter: &TopicFilter, window_s: Option<(f64, f64)>) -> Result<Recording, RecordError> {
        let origin = self.time_origin();
        // An open end (infinite) is the end of the file.
        let ns = |s: f64| if s == f64::INFINITY { u64::MAX } else { log_time_ns(origin, s) };
        let window = window_s.map(|(a, b)| (ns(a), ns(b)));
        let inside = |t: u64| window.is_none_or(|(a, b)| a <= t && t <= b);
        let units = match window {
            None => self.units_with(filter),
            Some((a, b)) => self.units_where(|topic, first, last| filter.contains(topic) && first <= b && last >= a),
        };
        let (parts, skips) =
            self.decode_units(
                &units,
                filter,
                |acc: &mut Decoded, topic, log_time, data| {
                    if inside(log_time) { acc.push(topic, log_time, data) } else { Ok(()) }
                },
            )?;
        let mut rec = Recording {
            path: self.path.clone(),
            session: self.session.clone(),
            samples: Vec::new(),
            states: Vec::new(),
            truth: Vec::new(),
            ticks: Vec::new(),
            params: Vec::new(),
            events: Vec::new(),
            stats: Vec::new(),
            topics: self.topic_counts(),
            recovery: self.recovery(&skips),
        };
        for mut p in parts {
            rec.samples.append(&mut p.samples);
            rec.states.append(&mut p.states);
            rec.truth.append(&mut p.truth);
            rec.ticks.append(&mut p.ticks);
            rec.params.append(&mut p.params);
            rec.events.append(&mut p.events);
            rec.stats.append(&mut p.stats);
        }
        Ok(rec)
    }

    fn topic_of(&self, channel: u16) -> Option<Topic> {
        self.channels.get(&channel).and_then(|(_, t)| *t)
    }

    /// Messages per topic name, in first-seen channel order for unknown topics after the
    /// known ones.
    pub(crate) fn topic_counts(&self) -> Vec<TopicCount> {
        let mut by_name: BTreeMap<String, TopicCount> = BTreeMap::new();
        for u in &self.units {
            for s in &u.spans {
                let name =
                    self.channels.get(&s.channel).map_or_else(|| format!("<channel {}>", s.channel), |c| c.0.clone());
                let e = by_name.entry(name.clone()).or_insert(TopicCount {
                    topic: name,
                    messages: 0,
                    first_log_time_ns: None,
                    last_log_time_ns: None,
                });
                e.messages += s.messages;
                e.first_log_time_ns = Some(e.first_log_time_ns.map_or(s.first, |f| f.min(s.first)));
                e.last_log_time_ns = Some(e.last_log_time_ns.map_or(s.last, |l| l.max(s.last)));
            }
        }
        let mut out: Vec<TopicCount> = Topic::ALL
            .iter()
            .map(|t| {
                by_name.remove(t.name()).unwrap_or(TopicCount {
                    topic: t.name().into(),
                    messages: 0,
                    first_log_time_ns: None,
                    last_log_time_ns: None,
                })
            })
            .collect();
        out.extend(by_name.into_values());
        out
    }

    /// Log time of session time 0: the session's start, else the first message's log time.
    pub(crate) fn time_origin(&self) -> u64 {
        match self.session.as_ref().map(|s| s.start_unix_ns) {
            Some(t) if t > 0 => t,
            _ => self.units.iter().flat_map(|u| u.spans.iter()).map(|s| s.first).min().unwrap_or(0),
        }
    }

    /// What the recovery block says of a skipped chunk.
    fn damaged_chunk(&self, skip: &Skip, origin: u64) -> (DamagedChunk, Option<(u64, u64)>) {
        let mut topics: Vec<String> = Vec::new();
        for s in &skip.spans {
            let name =
                self.channels.get(&s.channel).map_or_else(|| format!("<channel {}>", s.channel), |c| c.0.clone());
            if !topics.contains(&name) {
                topics.push(name);
            }
        }
        let range = if skip.spans.is_empty() {
            // Only the chunk header's times, which nothing checks: believed when they make sense.
            skip.times.filter(|&(a, b)| a > 0 && a <= b && b - a <= PLAUSIBLE_CHUNK_SPAN_NS && a >= origin)
        } else {
            let first = skip.spans.iter().map(|s| s.first).min().unwrap_or(0);
            let last = skip.spans.iter().map(|s| s.last).max().unwrap_or(0);
            Some((first, last.max(first)))
        };
        let t_s = |ns: u64| (ns as i128 - origin as i128) as f64 * 1e-9;
        let d = DamagedChunk {
            at_byte: skip.start as u64,
            topics,
            messages: skip.spans.iter().map(|s| s.messages).sum(),
            first_t_s: range.map(|r| t_s(r.0)),
            last_t_s: range.map(|r| t_s(r.1)),
            reason: skip.reason.clone(),
        };
        (d, range)
    }

    /// The recovery block, with the chunks `extra` skipped (from [`Index::decode`] and
    /// [`Index::verify_chunks_releasing`]; one unit reported once however often it was skipped).
    pub(crate) fn recovery(&self, extra: &[Skip]) -> Recovery {
        let spans = self.units.iter().flat_map(|u| u.spans.iter());
        let messages: u64 = spans.clone().map(|s| s.messages).sum();
        let last = spans.map(|s| s.last).max();
        let tail = (self.bytes.len() - self.readable_end) as u64;

        let mut skips: Vec<&Skip> = self.skips.iter().chain(extra).collect();
        skips.sort_by_key(|s| s.unit);
        skips.dedup_by_key(|s| s.unit);
        let origin = self.time_origin();
        let mut damaged = Vec::with_capacity(skips.len());
        let mut ranges = Vec::with_capacity(skips.len());
        for s in skips {
            let (d, range) = self.damaged_chunk(s, origin);
            damaged.push(d);
            ranges.extend(range);
        }
        // The union of the damaged ranges.
        ranges.sort_unstable();
        let (mut lost_ns, mut covered_to) = (0u64, None::<u64>);
        for (a, b) in ranges {
            let from = covered_to.map_or(a, |c| a.max(c));
            lost_ns += b.saturating_sub(from);
            covered_to = Some(covered_to.map_or(b, |c| c.max(b)));
        }
        let damaged_messages = damaged.iter().map(|d| d.messages).sum();
        let damaged_s = lost_ns as f64 * 1e-9;

        let mut note = if self.complete {
            "complete: summary and footer present and valid".to_string()
        } else {
            format!(
                "incomplete (no valid summary/footer): {messages} messages recovered, {tail} trailing bytes unreadable"
            )
        };
        if !damaged.is_empty() {
            let n = damaged.len();
            let _ = write!(
                note,
                "{} {n} damaged chunk{} skipped ({damaged_s:.2} s, {damaged_messages} messages lost)",
                if self.complete { ", but" } else { ";" },
                if n == 1 { "" } else { "s" }
            );
        }
        for n in self.notes.iter().cloned().chain(damaged.iter().map(DamagedChunk::note)) {
            note.push_str("; ");
            note.push_str(&n);
        }
        Recovery {
            complete: self.complete,
            messages_recovered: messages,
            last_log_time_ns: last,
            bytes_total: self.bytes.len() as u64,
            bytes_unread_tail: tail,
            damaged_chunks: damaged.len() as u64,
            damaged_s,
            damaged_messages,
            damaged,
            note,
        }
    }

    /// Verifies, in parallel, every chunk not in `done` (sorted unit indices already decoded
    /// — and so verified, or skipped — by [`Index::decode_units`]) nor skipped by the walk:
    /// decompression, CRC, sizes and the framing inside. The damaged ones, for
    /// [`Index::recovery`]. Each chunk's bytes are handed to `release` once verified (a mapping's pages: a reader
    /// beside a screen must not hold the whole file), and no chunk is verified once
    /// `keep_going` says no (the screen it ran beside has ended: the result is then partial).
    pub(crate) fn verify_chunks_releasing(
        &self,
        done: &[usize],
        release: &(dyn Fn(std::ops::Range<usize>) + Sync),
        keep_going: &(dyn Fn() -> bool + Sync),
    ) -> Vec<Skip> {
        let todo: Vec<usize> = (0..self.units.len())
            .filter(|&i| self.units[i].kind == UnitKind::Chunk)
            .filter(|i| done.binary_search(i).is_err() && !self.skips.iter().any(|s| s.unit == *i))
            .collect();
        let mut skips: Vec<Skip> = todo
            .par_iter()
            .filter_map(|&i| {
                if !keep_going() {
                    return None;
                }
                let u = &self.units[i];
                let verdict = verify_chunk(&self.bytes[u.start..u.end]);
                if let Some(range) = self.unit_range(i) {
                    release(range);
                }
                verdict.err().map(|f| Skip::new(i, u, &f))
            })
            .collect();
        skips.sort_by_key(|s| s.unit);
        skips
    }

    /// The bytes to give back once unit `i` is read: the unit, the message indexes after it
    /// (up to the next unit), and [`FAULT_AROUND`] before it. Reading a mapped page maps its
    /// cached neighbours too (the kernel's fault-around, 64 KiB): released only the unit's own
    /// bytes, an hour's verification kept 300 MB of those neighbours mapped. Handing back a
    /// page still being read costs a fault, never a byte (the mapping is a clean file's).
    pub(crate) fn unit_range(&self, i: usize) -> Option<std::ops::Range<usize>> {
        let u = self.units.get(i)?;
        let end = self.units.get(i + 1).map_or(u.end, |next| next.start.max(u.end));
        Some(u.start.saturating_sub(FAULT_AROUND)..end)
    }

    /// Units (in file order) holding a message of a topic in `filter`.
    pub(crate) fn units_with(&self, filter: &TopicFilter) -> Vec<usize> {
        (0..self.units.len())
            .filter(|&i| {
                self.units[i].spans.iter().any(|s| self.topic_of(s.channel).is_some_and(|t| filter.contains(t)))
            })
            .collect()
    }

    /// Units (in file order) with a span of a known topic for which `pred(topic, first log
    /// time, last log time)` holds.
    pub(crate) fn units_where(&self, pred: impl Fn(Topic, u64, u64) -> bool) -> Vec<usize> {
        (0..self.units.len())
            .filter(|&i| {
                self.units[i].spans.iter().any(|s| self.topic_of(s.channel).is_some_and(|t| pred(t, s.first, s.last)))
            })
            .collect()
    }

    /// Visits every message of a topic in `filter` in `units` (from [`Index::units_with`] or
    /// [`Index::units_where`]), in file order within each topic. Units are decoded in
    /// parallel, each into its own `A`; the accumulators come back in file order, with each
    /// damaged chunk skipped (its messages stay counted from its index; the visitor may have
    /// seen some of them, but its accumulator for that chunk is dropped).
    pub(crate) fn decode_units<A, F>(
        &self,
        units: &[usize],
        filter: &TopicFilter,
        visit: F,
    ) -> Result<(Vec<A>, Vec<Skip>), RecordError>
    where
        A: Default + Send,
        F: Fn(&mut A, Topic, u64, &[u8]) -> Result<(), MessageError> + Sync,
    {
        let results: Vec<Result<A, (usize, ChunkFailure)>> = units
            .par_iter()
            .filter_map(|&i| Some((i, self.units.get(i)?)))
            .map(|(i, u)| {
                let mut acc = A::default();
                let mut on_message = |body: &[u8]| -> Result<(), VisitError> {
                    let Some((channel, t, data)) = split_message(body) else {
                        return Err(VisitError { topic: "?", log_time_ns: 0, cause: MessageError::ShortRecord });
                    };
                    match self.topic_of(channel) {
                        Some(topic) if filter.contains(topic) => visit(&mut acc, topic, t, data)
                            .map_err(|cause| VisitError { topic: topic.name(), log_time_ns: t, cause }),
                        _ => Ok(()),
                    }
                };
                let record = &self.bytes[u.start..u.end];
                let r = match u.kind {
                    UnitKind::Chunk => {
                        match for_each_inner_record(record, |opcode, body| {
                            if opcode == op::MESSAGE { on_message(body) } else { Ok(()) }
                        }) {
                            // The CRC was checked before the first message (where the chunk has
                            // one): still, a message the visitor refuses is a real error only in
                            // a chunk that verifies through to its end.
                            Err(refused @ ChunkFailure::Visitor(_)) => verify_chunk(record).and(Err(refused)),
                            r => r,
                        }
                    }
                    UnitKind::Message => on_message(&record[RECORD_HEAD..]).map_err(ChunkFailure::Visitor),
                };
                r.map(|()| acc).map_err(|failure| (i, failure))
            })
            .collect();
        let mut out = Vec::with_capacity(results.len());
        let mut skips = Vec::new();
        for r in results {
            match r {
                Ok(acc) => out.push(acc),
                Err((i, failure @ (ChunkFailure::Damaged(_) | ChunkFailure::Implausible { .. }))) => {
                    skips.push(Skip::new(i, &self.units[i], &failure))
                }
                Err((_, ChunkFailure::Visitor(v))) => {
                    return Err(RecordError::Decode {
                        path: self.path.clone(),
                        topic: v.topic,
                        log_time_ns: v.log_time_ns,
                        cause: v.cause,
                    });
                }
            }
        }
        Ok((out, skips))
    }
}
