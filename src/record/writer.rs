//! The recorder: an MCAP file owned by its own writer thread, fed by [`RecorderTap`]s that
//! never block and never allocate for a tick.
//!
//! Layout of a recording (what the reader relies on):
//! - a header, then the metadata record `session` (every [`SessionInfo`] field as a string),
//!   flushed at once; the seven JSON-schema'd channels (`types::topics`, in the viewers' subset,
//!   module `schema`) open the first chunk of messages;
//! - after them the well-known channels (module `wellknown`): `/events/log` (`foxglove.Log`,
//!   JSON) and the 3D scene, `/scene` and `/tf` (`foxglove.SceneUpdate` and
//!   `foxglove.FrameTransforms`, protobuf with the Foxglove SDK's descriptors, at 50 Hz);
//! - messages in chunks of **one group of topics each**: `/cart/sample`, `/cart/state`,
//!   `/sim/truth`, `/control/tick`, one chunk for the slow topics (`/control/params`,
//!   `/events`, `/events/log`, `/loop/stats`) and one for the scene's two. The thread batches each group in memory and writes **all groups
//!   together** as chunks at least once per second of wall time, or as soon as one group nears
//!   [`CHUNK_TARGET_BYTES`] (a lock-step session reaches that long before a second of wall
//!   time), then flushes the file: a SIGKILL loses at most about a second, or one cut, of
//!   every topic alike. Grouping by topic lets `info` and export decompress only the topics
//!   they read; the MCAP spec allows chunks to overlap in time, and indexed readers order by
//!   log time.
//! - chunks are zstd-compressed ([`COMPRESSION`]) on the writer thread alone (no zstd worker
//!   threads: the loop's CPU is not the recorder's to take);
//! - after each flush's chunks, a metadata record `cartlab.digest` ([`super::digest`])
//!   summarising the ticks written since the previous one, for a fast `info`, and a
//!   metadata record `cartlab.preview` ([`super::preview`]) of their min/max per 100 ms, for a
//!   fast `plot`;
//! - log time = publish time = `start_unix_ns + t_s·1e9`, with `start_unix_ns` session time 0
//!   (`vocab::origin`): estimated when the session is built, the loop's own start once it
//!   begins, and then the `session` metadata is written again with it, after the chunks that
//!   first used it (a reader takes the last `session` record).

use std::collections::BTreeMap;
use std::fs::{File, OpenOptions};
use std::io::{BufWriter, ErrorKind};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::{Receiver, RecvTimeoutError, SyncSender, TrySendError, sync_channel};
use std::sync::{Arc, OnceLock};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use mcap::records::{MessageHeader, Metadata};
use mcap::{Compression, WriteOptions};
use serde::Serialize;

use super::digest::{Accumulator, DIGEST_METADATA, TickFacts};
use super::error::{RecordError, Serialised};
use super::preview::{PREVIEW_METADATA, PreviewAccumulator};
use super::topic::{Topic, log_time_ns, tick_messages};
use super::types::SessionInfo;
use super::wellknown::log::{LOG_SCHEMA_NAME, LogMsg};
use super::wellknown::scene::{self, SceneFrames};
use super::wellknown::{LOG_TOPIC, SCENE_TOPIC, TRANSFORMS_TOPIC};
use crate::vocab::{EventKind, EventRecord, RecordMsg, SafetyState, SessionOrigin, TickRecord};

/// Longest wall time between two flushes of the file (default of
/// [`RecorderOptions::flush_interval`]).
pub const FLUSH_INTERVAL: Duration = Duration::from_secs(1);
/// Uncompressed size, record headers counted, at which the groups are cut into chunks before
/// the next flush (default of [`RecorderOptions::chunk_target_bytes`]): Foxglove recommends
/// chunks under 1 MiB, and this leaves room below it for the schemas and channels the first
/// chunk carries and for the message that crosses the mark.
pub const CHUNK_TARGET_BYTES: usize = 896 * 1024;
/// An MCAP message record's bytes besides its payload: opcode, length, channel, sequence and
/// the two times.
const MESSAGE_RECORD_HEAD_BYTES: usize = 1 + 8 + 2 + 4 + 8 + 8;
/// Chunk compression: zstd at its default level. About 4× on this JSON (~1.1 kB of JSON per
/// tick → ~0.3–0.37 kB on disk; full-precision floats are mostly entropy), at well over
/// 10 000 ticks/s on one core.
pub const COMPRESSION: Compression = Compression::Zstd;
/// The metadata record holding the [`SessionInfo`].
pub const SESSION_METADATA: &str = "session";
/// Schema encoding and message encoding of every channel.
pub const SCHEMA_ENCODING: &str = "jsonschema";
/// Message encoding of every channel: compact JSON, one object per message.
pub const MESSAGE_ENCODING: &str = "json";

/// The recording's channels: the seven topics at their [`Topic::index`], then the
/// well-known ones (module `wellknown`).
const LOG_SLOT: usize = 7;
const SCENE_SLOT: usize = 8;
const TRANSFORMS_SLOT: usize = 9;
const SLOTS: usize = 10;

fn slot_name(slot: usize) -> &'static str {
    match slot {
        LOG_SLOT => LOG_TOPIC,
        SCENE_SLOT => SCENE_TOPIC,
        TRANSFORMS_SLOT => TRANSFORMS_TOPIC,
        i => Topic::ALL.get(i).map_or("?", |t| t.name()),
    }
}

/// Topic groups, one chunk each per flush.
const GROUPS: usize = 6;
fn group_of(slot: usize) -> usize {
    match slot {
        i if i == Topic::Sample.index() => 0,
        i if i == Topic::State.index() => 1,
        i if i == Topic::Truth.index() => 2,
        i if i == Topic::Tick.index() => 3,
        SCENE_SLOT | TRANSFORMS_SLOT => 5,
        _ => 4,
    }
}

/// Tuning of a [`Recorder`]; [`Recorder::create`] takes the defaults but the queue size.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RecorderOptions {
    /// Records the queue holds (at least 1); a tap drops (and counts) when it is full.
    pub queue_capacity: usize,
    /// Longest wall time data waits in memory before it reaches the file.
    pub flush_interval: Duration,
    /// Uncompressed size at which a topic group is cut into a chunk early.
    pub chunk_target_bytes: usize,
}

impl Default for RecorderOptions {
    fn default() -> Self {
        RecorderOptions { queue_capacity: 4096, flush_interval: FLUSH_INTERVAL, chunk_target_bytes: CHUNK_TARGET_BYTES }
    }
}

/// What [`Recorder::finish`] reports.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RecordingSummary {
    /// The recording's file.
    pub path: PathBuf,
    /// Messages written per topic (every topic listed, zeros included).
    pub messages: BTreeMap<String, u64>,
    /// Messages written, all topics together.
    pub messages_total: u64,
    /// Records the taps could not queue (queue full, or the writer gone).
    pub dropped: u64,
    /// File size.
    pub bytes: u64,
    /// Chunks in the finished file's summary (0 when writing stopped on an error).
    pub chunks: u64,
    /// Why writing stopped before the end (a full disk, an I/O error), with the session time:
    /// what is in the file up to there is kept, unfinished (`cartlab info` recovers it).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub error: Option<String>,
}

/// Failures the tests inject into the writer thread (hidden from the docs: not for users).
#[doc(hidden)]
#[derive(Debug, Clone, Copy)]
pub enum WriterFault {
    /// The thread sleeps, as a stalled disk would make it.
    Stall(Duration),
    /// The thread panics.
    Panic,
}

// Boxing the record would allocate per tick; the queue's slots are preallocated instead.
#[allow(clippy::large_enum_variant)]
enum Envelope {
    Record(RecordMsg),
    Fault(WriterFault),
    Finish,
}

/// A cheap handle the engine (or anything) sends records through.
#[derive(Clone)]
pub struct RecorderTap {
    tx: SyncSender<Envelope>,
    dropped: Arc<AtomicU64>,
    /// Set once by the writer thread when writing fails (read without a lock).
    failure: Arc<OnceLock<String>>,
}

impl RecorderTap {
    /// Queues `msg` if there is room; otherwise counts it as dropped. Never blocks; a tick
    /// moves by value into the preallocated queue, so it never allocates either.
    pub fn send(&self, msg: RecordMsg) {
        if let Err(TrySendError::Full(_) | TrySendError::Disconnected(_)) = self.tx.try_send(Envelope::Record(msg)) {
            self.dropped.fetch_add(1, Ordering::Relaxed);
        }
    }

    /// Records dropped so far, by every tap of this recorder.
    pub fn dropped(&self) -> u64 {
        self.dropped.load(Ordering::Relaxed)
    }
}

impl crate::vocab::Tap for RecorderTap {
    fn offer(&self, msg: &RecordMsg) {
        // Cloning a tick is a copy (TickRecord is Copy); params and events own strings,
        // but those are rare and already allocated by the engine.
        self.send(msg.clone());
    }
    fn dropped(&self) -> u64 {
        RecorderTap::dropped(self)
    }
    fn failure(&self) -> Option<&str> {
        self.failure.get().map(String::as_str)
    }
}

/// An open recording. Finish it with [`Recorder::finish`]; dropping it finishes it too (so
/// a panic unwinding through the owner still leaves a complete file).
pub struct Recorder {
    path: PathBuf,
    tx: SyncSender<Envelope>,
    dropped: Arc<AtomicU64>,
    failure: Arc<OnceLock<String>>,
    thread: Option<JoinHandle<Result<RecordingSummary, RecordError>>>,
}

impl Recorder {
    /// Creates `path` (never overwriting: an existing file is an error naming it), writes the
    /// header and the session metadata (the schemas and channels open the first chunk of
    /// messages), and starts the writer thread with a queue of `queue_capacity` records (at
    /// least 1).
    pub fn create(path: &Path, info: &SessionInfo, queue_capacity: usize) -> Result<Recorder, RecordError> {
        Self::create_with(path, info, RecorderOptions { queue_capacity, ..RecorderOptions::default() })
    }

    /// [`Recorder::create`] for a session whose time 0 is `origin` (module `vocab::origin`):
    /// log times follow it, and once the loop's start has moved it from the estimate in `info`
    /// the `session` metadata is written again with the loop's own start (readers take the
    /// last one), after the chunks that first used it.
    pub fn create_for_session(
        path: &Path,
        info: &SessionInfo,
        queue_capacity: usize,
        origin: SessionOrigin,
    ) -> Result<Recorder, RecordError> {
        Self::create_inner(path, info, RecorderOptions { queue_capacity, ..RecorderOptions::default() }, Some(origin))
    }

    /// [`Recorder::create`] with every option.
    pub fn create_with(path: &Path, info: &SessionInfo, opts: RecorderOptions) -> Result<Recorder, RecordError> {
        Self::create_inner(path, info, opts, None)
    }

    fn create_inner(
        path: &Path,
        info: &SessionInfo,
        opts: RecorderOptions,
        origin: Option<SessionOrigin>,
    ) -> Result<Recorder, RecordError> {
        let file = OpenOptions::new().write(true).create_new(true).open(path).map_err(|e| {
            if e.kind() == ErrorKind::AlreadyExists {
                RecordError::Exists { path: path.to_path_buf() }
            } else {
                RecordError::io(path, e)
            }
        })?;
        let sink = match Sink::start(path, file, info, opts.chunk_target_bytes.max(1), origin) {
            Ok(sink) => sink,
            Err(e) => {
                // We created the file a moment ago (create_new), so removing the stub is safe.
                let _ = std::fs::remove_file(path);
                return Err(e);
            }
        };
        let dropped = Arc::new(AtomicU64::new(0));
        let (tx, rx) = sync_channel(opts.queue_capacity.max(1));
        let thread_dropped = dropped.clone();
        let failure = Arc::new(OnceLock::new());
        let thread_failure = failure.clone();
        let flush_interval = opts.flush_interval;
        let thread = std::thread::Builder::new()
            .name("cartlab-recorder".into())
            .spawn(move || run(sink, rx, thread_dropped, thread_failure, flush_interval))
            .map_err(|e| RecordError::Thread(format!("cannot start the writer thread: {e}")))?;
        Ok(Recorder { path: path.to_path_buf(), tx, dropped, failure, thread: Some(thread) })
    }

    /// The file this recorder writes.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// A handle to send records with; clone it freely.
    pub fn tap(&self) -> RecorderTap {
        RecorderTap { tx: self.tx.clone(), dropped: self.dropped.clone(), failure: self.failure.clone() }
    }

    /// Records dropped so far by every tap of this recorder (queue full, or the writer gone).
    pub fn dropped(&self) -> u64 {
        self.dropped.load(Ordering::Relaxed)
    }

    #[doc(hidden)]
    pub fn inject_fault(&self, fault: WriterFault) {
        // Blocking is fine here: tests only.
        let _ = self.tx.send(Envelope::Fault(fault));
    }

    /// Writes what is queued, the summary and the footer; returns what was written. Records
    /// taps send after this are dropped (and counted).
    pub fn finish(mut self) -> Result<RecordingSummary, RecordError> {
        self.finish_inner()
    }

    fn finish_inner(&mut self) -> Result<RecordingSummary, RecordError> {
        let Some(thread) = self.thread.take() else {
            return Err(RecordError::Thread("the recorder was already finished".into()));
        };
        // A blocking send: the queue may be full, and the thread is draining it. If the thread
        // is gone (it failed), the send fails and the join below reports why.
        let _ = self.tx.send(Envelope::Finish);
        match thread.join() {
            Ok(result) => result,
            Err(payload) => {
                let what = payload
                    .downcast_ref::<&str>()
                    .map(|s| s.to_string())
                    .or_else(|| payload.downcast_ref::<String>().cloned())
                    .unwrap_or_else(|| "unknown panic payload".into());
                Err(RecordError::Thread(format!("the writer thread of {} panicked: {what}", self.path.display())))
            }
        }
    }
}

impl Drop for Recorder {
    fn drop(&mut self) {
        if self.thread.is_some()
            && let Err(e) = self.finish_inner()
        {
            // Nobody is left to return the error to; say it rather than lose it.
            eprintln!("cartlab: finishing recording {} on drop: {e}", self.path.display());
        }
    }
}

/// Messages of one topic group waiting for the next chunk: their bytes back to back.
#[derive(Default)]
struct Batch {
    data: Vec<u8>,
    /// (channel slot, log time, end offset in `data`)
    msgs: Vec<(usize, u64, usize)>,
}

impl Batch {
    /// Whether the batch has reached `target` bytes of message records.
    fn full(&self, target: usize) -> bool {
        self.data.len() + MESSAGE_RECORD_HEAD_BYTES * self.msgs.len() >= target
    }
}

/// The writer thread's state.
struct Sink {
    path: PathBuf,
    mcap: mcap::Writer<BufWriter<File>>,
    channel_ids: [u16; SLOTS],
    sequence: [u32; SLOTS],
    written: [u64; SLOTS],
    batches: [Batch; GROUPS],
    /// The 3D scene's decimation and buffers.
    scene: SceneFrames,
    start_unix_ns: u64,
    /// Where `start_unix_ns` comes from once the loop starts (a session's recorder).
    origin: Option<SessionOrigin>,
    /// The origin moved since the `session` metadata was last written.
    origin_moved: bool,
    /// The session, for writing its metadata again with the loop's own start.
    info: SessionInfo,
    chunk_target_bytes: usize,
    /// Tick and time of the last tick seen, to place recorder events.
    last_tick: u64,
    last_t_s: f64,
    dropped_reported: u64,
    /// Digest of the ticks since the last one written.
    digest: Accumulator,
    /// Drawing preview of the same ticks.
    preview: PreviewAccumulator,
}

impl Sink {
    fn start(
        path: &Path,
        file: File,
        info: &SessionInfo,
        chunk_target_bytes: usize,
        origin: Option<SessionOrigin>,
    ) -> Result<Sink, RecordError> {
        let out = BufWriter::with_capacity(256 * 1024, file);
        let opts = WriteOptions::new()
            .compression(Some(COMPRESSION))
            // Chunks are cut by the batching below, not by size inside mcap.
            .chunk_size(None)
            .compression_threads(0)
            .library(format!("cartlab/{} {}", env!("CARGO_PKG_VERSION"), mcap::LIBRARY_IDENTIFIER));
        let mut mcap = opts.create(out).map_err(RecordError::mcap)?;
        // The session's metadata first, on its own, and flushed: a file killed at once still
        // says what ran. The schemas and channels then open the first chunk and travel with its
        // messages: a chunk of schemas and channels alone would be indexed as starting at time
        // 0, and the viewers take the least start over the chunk indexes as the timeline's.
        mcap.write_metadata(&Metadata { name: SESSION_METADATA.into(), metadata: info.to_metadata() })
            .map_err(RecordError::mcap)?;
        mcap.flush().map_err(RecordError::mcap)?;
        let channel_ids = add_channels(&mut mcap)?;
        Ok(Sink {
            path: path.to_path_buf(),
            mcap,
            channel_ids,
            sequence: [0; SLOTS],
            written: [0; SLOTS],
            batches: Default::default(),
            scene: SceneFrames::new(),
            start_unix_ns: info.start_unix_ns,
            origin,
            origin_moved: false,
            info: info.clone(),
            chunk_target_bytes,
            last_tick: 0,
            last_t_s: 0.0,
            dropped_reported: 0,
            digest: Accumulator::new(info.rate_hz, None),
            preview: PreviewAccumulator::default(),
        })
    }

    fn queue<T: Serialize>(&mut self, topic: Topic, t_s: f64, msg: &T) -> Result<(), RecordError> {
        self.queue_json(topic.index(), log_time_ns(self.start_unix_ns, t_s), msg)
    }

    /// `msg` as JSON on the channel of `slot`, at `log_time`.
    fn queue_json<T: Serialize>(&mut self, slot: usize, log_time: u64, msg: &T) -> Result<(), RecordError> {
        let batch = &mut self.batches[group_of(slot)];
        serde_json::to_writer(&mut batch.data, msg)
            .map_err(|cause| RecordError::Serialise { what: Serialised::Message(slot_name(slot)), cause })?;
        batch.msgs.push((slot, log_time, batch.data.len()));
        self.cut_if_full(slot)
    }

    /// When the group of `slot` nears the chunk target, writes every group, not that one
    /// alone: a file cut later then holds the same stretch of session time on every topic.
    fn cut_if_full(&mut self, slot: usize) -> Result<(), RecordError> {
        if self.batches[group_of(slot)].full(self.chunk_target_bytes) { self.write_groups() } else { Ok(()) }
    }

    /// The tick's 3D scene, when it opens a new slot of the scene's rate.
    fn queue_scene(&mut self, r: &TickRecord) -> Result<(), RecordError> {
        let log_time = log_time_ns(self.start_unix_ns, r.t_s);
        let Some((scene, transforms)) = self.scene.on_tick(r, log_time) else {
            return Ok(());
        };
        let batch = &mut self.batches[group_of(SCENE_SLOT)];
        for (slot, bytes) in [(SCENE_SLOT, scene), (TRANSFORMS_SLOT, transforms)] {
            batch.data.extend_from_slice(bytes);
            batch.msgs.push((slot, log_time, batch.data.len()));
        }
        self.cut_if_full(SCENE_SLOT)
    }

    /// An event on `/events`, and again as `foxglove.Log` on `/events/log`.
    fn queue_event(&mut self, e: &EventRecord) -> Result<(), RecordError> {
        self.queue(Topic::Events, e.t_s, e)?;
        let log_time = log_time_ns(self.start_unix_ns, e.t_s);
        self.queue_json(LOG_SLOT, log_time, &LogMsg::of(e, log_time))
    }

    fn push(&mut self, msg: RecordMsg) -> Result<(), RecordError> {
        self.follow_origin();
        match msg {
            RecordMsg::Tick(r) => {
                self.last_tick = r.tick;
                self.last_t_s = r.t_s;
                self.digest.add(&TickFacts {
                    tick: r.tick,
                    t_s: r.t_s,
                    log_time_ns: log_time_ns(self.start_unix_ns, r.t_s),
                    controller: r.report.controller,
                    x_max_m: r.x_max_m,
                    armed: r.safety == SafetyState::Armed,
                    x1: match (&r.truth, r.channels) {
                        (Some(t), _) if t.carts > 0 => Some((t.x_m[0], true)),
                        (_, c) if c > 0 => Some((r.x_m[0], false)),
                        _ => None,
                    },
                    hold: r.truth.filter(|t| t.carts > 0).map(|t| (t.x1_peak_m, t.above_s)),
                });
                let m = tick_messages(&r);
                self.preview.add(&m.tick, &m.state, m.truth.as_ref());
                self.queue(Topic::Sample, r.t_s, &m.sample)?;
                self.queue(Topic::State, r.t_s, &m.state)?;
                if let Some(truth) = &m.truth {
                    self.queue(Topic::Truth, r.t_s, truth)?;
                }
                self.queue(Topic::Tick, r.t_s, &m.tick)?;
                self.queue_scene(&r)
            }
            RecordMsg::Param(p) => self.queue(Topic::Params, p.t_s, &p),
            RecordMsg::Event(e) => self.queue_event(&e),
            RecordMsg::Stats(s) => self.queue(Topic::Stats, s.t_s, &s),
        }
    }

    /// Writes one group's batch as one chunk and flushes the file.
    fn write_group(&mut self, g: usize) -> Result<(), RecordError> {
        let batch = &mut self.batches[g];
        if batch.msgs.is_empty() {
            return Ok(());
        }
        let mut start = 0;
        for &(i, log_time, end) in &batch.msgs {
            let header = MessageHeader {
                channel_id: self.channel_ids[i],
                sequence: self.sequence[i],
                log_time,
                publish_time: log_time,
            };
            self.mcap.write_to_known_channel(&header, &batch.data[start..end]).map_err(RecordError::mcap)?;
            self.sequence[i] = self.sequence[i].wrapping_add(1);
            self.written[i] += 1;
            start = end;
        }
        batch.msgs.clear();
        batch.data.clear();
        // Closes the chunk (so a reader can use it even if we die now) and flushes the file.
        self.mcap.flush().map_err(RecordError::mcap)
    }

    /// Takes the session's time 0 as it is now (the loop's own once it started).
    fn follow_origin(&mut self) {
        if let Some(start) = self.origin.as_ref().map(SessionOrigin::unix_ns)
            && start != self.start_unix_ns
        {
            self.start_unix_ns = start;
            self.origin_moved = true;
        }
    }

    /// Writes every group's batch, each as one chunk, the largest first: a file cut inside
    /// this write is most likely cut inside the largest chunk, and then every group of the
    /// write is lost alike.
    fn write_groups(&mut self) -> Result<(), RecordError> {
        let mut order: [usize; GROUPS] = std::array::from_fn(|g| g);
        order.sort_by_key(|&g| std::cmp::Reverse(self.batches[g].data.len()));
        for g in order {
            self.write_group(g)?;
        }
        if self.origin_moved {
            // The loop's own start, after the chunks whose log times use it.
            self.origin_moved = false;
            self.info.start_unix_ns = self.start_unix_ns;
            self.mcap
                .write_metadata(&Metadata { name: SESSION_METADATA.into(), metadata: self.info.to_metadata() })
                .map_err(RecordError::mcap)?;
            self.mcap.flush().map_err(RecordError::mcap)?;
        }
        Ok(())
    }

    /// Notes new drops as an event, then writes every group.
    fn flush_all(&mut self, dropped: &AtomicU64) -> Result<(), RecordError> {
        let d = dropped.load(Ordering::Relaxed);
        if d > self.dropped_reported {
            let e = EventRecord {
                tick: self.last_tick,
                t_s: self.last_t_s,
                kind: EventKind::RecorderDropped,
                message: format!(
                    "recorder dropped {d} records so far ({} since the last report): its queue was full",
                    d - self.dropped_reported
                ),
            };
            self.dropped_reported = d;
            self.queue_event(&e)?;
        }
        self.write_groups()?;
        // After the chunks it describes, so a digest present means its ticks are too.
        if self.digest.digest().ticks > 0 {
            let d = self.digest.take();
            let metadata =
                d.to_metadata().map_err(|cause| RecordError::Serialise { what: Serialised::Digest, cause })?;
            self.mcap
                .write_metadata(&Metadata { name: DIGEST_METADATA.into(), metadata })
                .map_err(RecordError::mcap)?;
            self.mcap.flush().map_err(RecordError::mcap)?;
        }
        if self.preview.ticks() > 0 {
            let metadata = self
                .preview
                .take()
                .to_metadata()
                .map_err(|cause| RecordError::Serialise { what: Serialised::Preview, cause })?;
            self.mcap
                .write_metadata(&Metadata { name: PREVIEW_METADATA.into(), metadata })
                .map_err(RecordError::mcap)?;
            self.mcap.flush().map_err(RecordError::mcap)?;
        }
        Ok(())
    }

    /// What was written before a failure: counted messages and the file's size on disk.
    fn abandoned(self, error: String) -> RecordingSummary {
        let bytes = std::fs::metadata(&self.path).map(|m| m.len()).unwrap_or(0);
        RecordingSummary {
            messages: self.counts(),
            messages_total: self.written.iter().sum(),
            dropped: self.dropped_reported,
            bytes,
            chunks: 0,
            error: Some(error),
            path: self.path,
        }
    }

    /// Messages written per channel, by topic name.
    fn counts(&self) -> BTreeMap<String, u64> {
        (0..SLOTS).map(|i| (slot_name(i).to_string(), self.written[i])).collect()
    }

    fn finish(mut self, dropped: &AtomicU64) -> Result<RecordingSummary, RecordError> {
        self.flush_all(dropped)?;
        let messages = self.counts();
        let summary = self.mcap.finish().map_err(RecordError::mcap)?;
        let file = self.mcap.into_inner().into_inner().map_err(|e| RecordError::io(&self.path, e.into_error()))?;
        file.sync_all().map_err(|e| RecordError::io(&self.path, e))?;
        let bytes = file.metadata().map_err(|e| RecordError::io(&self.path, e))?.len();
        Ok(RecordingSummary {
            path: self.path,
            messages_total: self.written.iter().sum(),
            messages,
            dropped: self.dropped_reported,
            bytes,
            chunks: summary.chunk_indexes.len() as u64,
            error: None,
        })
    }
}

/// Adds every channel with its schema, in slot order: the seven topics (JSON schemas), then
/// `/events/log` (JSON) and the scene's two (the SDK's protobuf descriptors).
fn add_channels(mcap: &mut mcap::Writer<BufWriter<File>>) -> Result<[u16; SLOTS], RecordError> {
    let mut channel_ids = [0u16; SLOTS];
    let no_metadata = BTreeMap::new();
    for topic in Topic::ALL {
        let schema = topic.schema_json()?;
        let schema_id = mcap.add_schema(topic.schema_name(), SCHEMA_ENCODING, &schema).map_err(RecordError::mcap)?;
        channel_ids[topic.index()] =
            mcap.add_channel(schema_id, topic.name(), MESSAGE_ENCODING, &no_metadata).map_err(RecordError::mcap)?;
    }
    let log_schema =
        LogMsg::schema_json().map_err(|cause| RecordError::Serialise { what: Serialised::Schema(LOG_TOPIC), cause })?;
    let log_id = mcap.add_schema(LOG_SCHEMA_NAME, SCHEMA_ENCODING, &log_schema).map_err(RecordError::mcap)?;
    channel_ids[LOG_SLOT] =
        mcap.add_channel(log_id, LOG_TOPIC, MESSAGE_ENCODING, &no_metadata).map_err(RecordError::mcap)?;
    let encoding = scene::message_encoding();
    for (slot, schema) in [(SCENE_SLOT, scene::scene_schema()), (TRANSFORMS_SLOT, scene::transforms_schema())] {
        // The SDK ships both descriptors; without one the channel still records, schemaless.
        let schema_id = match schema {
            Some(s) => mcap.add_schema(&s.name, &s.encoding, &s.data).map_err(RecordError::mcap)?,
            None => 0,
        };
        channel_ids[slot] =
            mcap.add_channel(schema_id, slot_name(slot), &encoding, &no_metadata).map_err(RecordError::mcap)?;
    }
    Ok(channel_ids)
}

/// The writer thread. Returns on `Finish` (or when every sender is gone). A write error
/// stops it at once: the failure is published for the engine to raise an alarm (with the
/// session time it happened at), the queue is dropped so taps count what follows as dropped,
/// and what was written before is summarised — the file stays as far as it got, readable by
/// recovery.
fn run(
    mut sink: Sink,
    rx: Receiver<Envelope>,
    dropped: Arc<AtomicU64>,
    failure: Arc<OnceLock<String>>,
    flush_interval: Duration,
) -> Result<RecordingSummary, RecordError> {
    match write_until_finished(&mut sink, rx, &dropped, flush_interval) {
        Ok(()) => sink.finish(&dropped),
        Err(e) => {
            let why = format!("{e} (at session time {:.2} s)", sink.last_t_s);
            let _ = failure.set(why.clone());
            Ok(sink.abandoned(why))
        }
    }
}

fn write_until_finished(
    sink: &mut Sink,
    rx: Receiver<Envelope>,
    dropped: &AtomicU64,
    flush_interval: Duration,
) -> Result<(), RecordError> {
    let mut last_flush = Instant::now();
    loop {
        let wait = flush_interval.saturating_sub(last_flush.elapsed());
        match rx.recv_timeout(wait) {
            Ok(Envelope::Record(msg)) => sink.push(msg)?,
            Ok(Envelope::Fault(WriterFault::Stall(d))) => std::thread::sleep(d),
            Ok(Envelope::Fault(WriterFault::Panic)) => panic!("injected writer fault"),
            Ok(Envelope::Finish) | Err(RecvTimeoutError::Disconnected) => break,
            Err(RecvTimeoutError::Timeout) => {}
        }
        if last_flush.elapsed() >= flush_interval {
            sink.flush_all(dropped)?;
            last_flush = Instant::now();
        }
    }
    // What taps queued before the finish still belongs in the file.
    while let Ok(env) = rx.try_recv() {
        if let Envelope::Record(msg) = env {
            sink.push(msg)?;
        }
    }
    Ok(())
}
