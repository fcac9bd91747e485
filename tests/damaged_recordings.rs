//! Damaged recordings never crash a reader: a chunk whose length fields lie is skipped and
//! reported, not allocated for; a chunk whose bytes were flipped loses its own messages and
//! nothing else, and `info`, `export` and `review` all say so (issue: hardening, "Readers that
//! never trust a length", "one flipped byte refuses the whole file").

// A test states what it expects with `expect`: its failure is the test's report (the crate forbids
// them outside tests, Cargo.toml `[lints]`).
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

use cartlab::config::Profile;
use cartlab::engine::{Intent, LoopMode, Script};
use cartlab::record::export::export_csv_bytes;
use cartlab::record::info::info_bytes;
use cartlab::record::reader::{Recording, Recovery, TopicFilter, read_recording, read_recording_bytes};
use cartlab::record::{InfoOptions, Topic, export_csv, info};
use cartlab::rig::Rig;
use cartlab::session::{SessionConfig, run_headless};
use common::Rng;

// ---- the largest single allocation, on any thread (rayon decodes on its pool) ----

struct Largest;

thread_local! {
    /// The largest single allocation on this thread since the last reset.
    static LARGEST: Cell<usize> = const { Cell::new(0) };
}
/// The largest single allocation any reader call of the fuzz made.
static FUZZ_LARGEST: AtomicUsize = AtomicUsize::new(0);

fn note(size: usize) {
    let _ = LARGEST.try_with(|c| c.set(c.get().max(size)));
}

// SAFETY: every method forwards the caller's arguments unchanged to the system allocator, whose
// contract the caller upholds; the bookkeeping beside it never allocates.
unsafe impl GlobalAlloc for Largest {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        note(layout.size());
        // SAFETY: forwarded unchanged; see the impl.
        unsafe { System.alloc(layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        note(layout.size());
        // SAFETY: forwarded unchanged; see the impl.
        unsafe { System.alloc_zeroed(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: forwarded unchanged; see the impl.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        note(new_size);
        // SAFETY: forwarded unchanged; see the impl.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Largest = Largest;

/// What a reader may allocate at once for a file of `len` bytes: the reader's own bound on a
/// chunk's decompressed size (`chunk_size_bound`: 256 × its compressed bytes, at least 64 MiB).
fn allocation_bound(len: usize) -> usize {
    (64 << 20) + 256 * len
}

// ---- recordings ----

fn recording(name: &str, seconds: f64) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("cartlab-damaged-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("dir");
    let path = dir.join("run.mcap");
    let cfg = SessionConfig {
        mode: LoopMode::LockStep,
        duration_s: Some(seconds),
        script: Script { steps: vec![(0.0, Intent::Arm)] },
        record: Some(path.clone()),
        ..SessionConfig::new(Rig::sim_case(3).expect("case"), Profile::embedded_default().expect("profile"), 1000.0)
    };
    run_headless(&cfg, std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false))).expect("runs");
    path
}

fn damaged(src: &Path, name: &str, mutate: impl FnOnce(&mut Vec<u8>)) -> PathBuf {
    let mut bytes = std::fs::read(src).expect("read");
    mutate(&mut bytes);
    let out = src.with_file_name(format!("{name}.mcap"));
    std::fs::write(&out, &bytes).expect("write");
    out
}

/// A chunk record of a file: where it is, its compressed data, and the messages its message
/// indexes count — read here from the bytes, independently of the reader under test.
#[derive(Debug, Clone)]
struct ChunkAt {
    start: usize,
    data: std::ops::Range<usize>,
    /// Messages of the seven topics, from the chunk's message indexes.
    messages: u64,
    /// Messages of the well-known channels (`/events/log`, `/scene`, `/tf`), which cartlab's
    /// reader does not decode.
    well_known: u64,
}

/// The top-level records (start, opcode, end) up to the footer.
fn records(b: &[u8]) -> Vec<(usize, u8, usize)> {
    let mut out = Vec::new();
    let mut pos = 8;
    while pos + 9 <= b.len() {
        let op = b[pos];
        let len = u64::from_le_bytes(b[pos + 1..pos + 9].try_into().unwrap()) as usize;
        let end = pos + 9 + len;
        assert!(end <= b.len(), "an undamaged recording walks to its end");
        out.push((pos, op, end));
        pos = end;
        if op == 0x02 {
            break; // footer
        }
    }
    out
}

fn chunks(b: &[u8]) -> Vec<ChunkAt> {
    let recs = records(b);
    // The summary's channel records: id, schema id, then the topic (u32 length, bytes).
    let mut seven = std::collections::HashSet::new();
    for &(start, op, _) in &recs {
        if op == 0x04 {
            let id = u16::from_le_bytes(b[start + 9..start + 11].try_into().unwrap());
            let len = u32::from_le_bytes(b[start + 13..start + 17].try_into().unwrap()) as usize;
            let topic = std::str::from_utf8(&b[start + 17..start + 17 + len]).unwrap();
            if Topic::from_name(topic).is_some() {
                seven.insert(id);
            }
        }
    }
    assert_eq!(seven.len(), 7, "the summary names the seven topics' channels");
    let mut out: Vec<ChunkAt> = Vec::new();
    for &(start, op, end) in &recs {
        match op {
            0x06 => {
                let body = start + 9;
                let clen = u32::from_le_bytes(b[body + 28..body + 32].try_into().unwrap()) as usize;
                let size_at = body + 32 + clen;
                let csize = u64::from_le_bytes(b[size_at..size_at + 8].try_into().unwrap()) as usize;
                let data = size_at + 8..size_at + 8 + csize;
                assert!(data.end <= end);
                out.push(ChunkAt { start, data, messages: 0, well_known: 0 });
            }
            0x07 => {
                let channel = u16::from_le_bytes(b[start + 9..start + 11].try_into().unwrap());
                let entries = u32::from_le_bytes(b[start + 11..start + 15].try_into().unwrap()) as u64;
                if let Some(c) = out.last_mut() {
                    if seven.contains(&channel) {
                        c.messages += entries / 16;
                    } else {
                        c.well_known += entries / 16;
                    }
                }
            }
            _ => {}
        }
    }
    out
}

/// Messages of each topic a full read decoded.
fn decoded(r: &Recording) -> [usize; 7] {
    [r.samples.len(), r.states.len(), r.truth.len(), r.ticks.len(), r.params.len(), r.events.len(), r.stats.len()]
}

fn rows(files: &[(PathBuf, u64)], topic: Topic) -> u64 {
    files.iter().find(|(p, _)| p.file_name() == Some(topic.csv_file_name().as_ref())).map_or(0, |f| f.1)
}

// ---- the findings ----

#[test]
fn a_chunk_with_a_zeroed_header_is_skipped_by_info_export_and_review_not_aborted_on() {
    // The finding: zero 60 bytes at offset 264 of a 5 s recording, and `info`, `export` and
    // `review` died with "memory allocation of 8028075772644521074 bytes failed" (SIGABRT).
    let good = recording("zeroed", 5.0);
    let bad = damaged(&good, "zeroed-264", |b| b[264..324].fill(0));
    for args in [vec!["info", "--json"], vec!["export", "--csv"]] {
        let mut cmd = common::cartlab();
        cmd.arg(args[0]).arg(&bad);
        if args[0] == "export" {
            cmd.arg(bad.with_extension("csv-dir"));
        } else {
            cmd.arg(args[1]);
        }
        let out = cmd.output().expect("runs");
        assert_ne!(out.status.code(), None, "{args:?} was killed by a signal: {out:?}");
        assert_ne!(out.status.code(), Some(134), "{args:?} aborted");
        assert_ne!(out.status.code(), Some(101), "{args:?} panicked: {}", String::from_utf8_lossy(&out.stderr));
    }
    // The console's review loads whatever survives.
    let _ = cartlab::tui::review_app(&bad);
}

#[test]
fn a_flipped_byte_in_a_chunk_loses_that_chunk_only_and_is_reported_by_info_export_and_review() {
    // The finding: `b[len/2] ^= 0x5A` in a 5 s recording, and `export` and `review` refused
    // the whole file ("a /cart/state message … does not decode") while `info` said "complete".
    let good = recording("flipped", 5.0);
    let original = std::fs::read(&good).expect("read");
    // The byte at the middle of the file, or (when the middle falls on a flush's metadata
    // between chunks) the middle of the chunk data nearest to it.
    let mid = original.len() / 2;
    let all = chunks(&original);
    let hit = all
        .iter()
        .min_by_key(
            |c| if c.data.contains(&mid) { 0 } else { c.data.start.abs_diff(mid).min(c.data.end.abs_diff(mid)) },
        )
        .cloned()
        .expect("the recording has chunks");
    let at = if hit.data.contains(&mid) { mid } else { (hit.data.start + hit.data.end) / 2 };
    assert!(hit.messages > 0);
    let bad = damaged(&good, "flipped-middle", |b| b[at] ^= 0x5A);

    // info: damaged, found by verifying the chunks (the digests cover every tick: nothing is
    // decoded to find it).
    let clean = info(&good).expect("info");
    assert_eq!(clean.recovery.damaged_chunks, 0, "{:?}", clean.recovery);
    let rep = info(&bad).expect("info of a damaged file");
    let r = &rep.recovery;
    assert!(r.complete, "summary and footer are intact: {r:?}");
    assert_eq!(r.damaged_chunks, 1, "{r:?}");
    assert_eq!(r.damaged[0].at_byte, hit.start as u64);
    assert_eq!(r.damaged_messages, hit.messages + hit.well_known, "the chunk's messages, from its indexes");
    assert!(r.damaged_s > 0.0 && r.damaged_s <= rep.duration_s + 1e-9, "{r:?}");
    let d = &r.damaged[0];
    assert!(!d.topics.is_empty() && !d.reason.is_empty(), "{d:?}");
    let (a, b) = (d.first_t_s.expect("first"), d.last_t_s.expect("last"));
    assert!(0.0 <= a && a <= b && b <= 5.0 + 1e-9, "{d:?}");
    let text = rep.text();
    assert!(text.contains("DAMAGED") && text.contains("damaged: 1 chunk"), "{text}");
    assert!(text.contains(&format!("skipped a damaged chunk at byte {}", hit.start)), "{text}");
    assert!(text.contains(&d.topics[0]), "{text}");
    let json = serde_json::to_value(&rep).expect("json");
    assert_eq!(json["recovery"]["damaged_chunks"], 1);
    assert!(json["recovery"]["damaged_s"].as_f64().is_some_and(|s| s > 0.0));

    // read_recording: everything but that chunk.
    let full = read_recording(&good, &TopicFilter::all()).expect("reads");
    let part = read_recording(&bad, &TopicFilter::all()).expect("a damaged chunk is not an error");
    assert_eq!(part.recovery.damaged, r.damaged, "read and info report the same damage");
    let lost: usize = decoded(&full).iter().zip(decoded(&part)).map(|(a, b)| a - b).sum();
    assert_eq!(lost as u64, hit.messages, "exactly the chunk's messages are lost");

    // export: every other row, and the damage in the summary for the CLI to warn with.
    let out = bad.with_file_name("flipped-csv");
    let clean_out = good.with_file_name("clean-csv");
    let s = export_csv(&bad, &out, &[], false).expect("export of a damaged file");
    let c = export_csv(&good, &clean_out, &[], false).expect("export");
    assert_eq!((s.damaged_chunks, s.damaged_messages), (1, hit.messages + hit.well_known), "{s:?}");
    assert!(s.warning().is_some_and(|w| w.contains("damaged: 1 chunk")), "{s:?}");
    assert_eq!(c.warning(), None);
    let lost_rows: u64 = Topic::ALL.iter().map(|&t| rows(&c.files, t) - rows(&s.files, t)).sum();
    assert!(lost_rows <= hit.messages, "lost {lost_rows} rows, the chunk held {}", hit.messages);
    assert_eq!(lost_rows, hit.messages, "each chunk holds one topic: all of its rows and no other");
    // Merged: a tick row for every tick (the damaged topic's cells left empty where it was).
    let m = export_csv(&bad, &out.join("merged.csv"), &[], true).expect("merged export of a damaged file");
    let mc = export_csv(&good, &clean_out.join("merged.csv"), &[], true).expect("merged export");
    assert_eq!(m.damaged_chunks, u64::from(d.topics.iter().any(|t| t != "/cart/sample")));
    assert!(mc.files[0].1 - m.files[0].1 <= hit.messages);

    // review: the header says so.
    let app = cartlab::tui::review_app(&bad).expect("review loads a damaged file");
    let header = app.header.recording.clone().unwrap_or_default();
    assert!(header.contains("damaged: 1 chunk") && header.contains("s lost"), "{header}");
    let clean_app = cartlab::tui::review_app(&good).expect("review");
    assert!(!clean_app.header.recording.unwrap_or_default().contains("(damaged:"));

    // The CLI: exit 0 for both, the export's JSON carries the damage.
    let cli = common::cartlab().arg("export").arg(&bad).arg("--csv").arg(bad.with_file_name("cli-csv")).output();
    let cli = cli.expect("runs");
    assert!(cli.status.success(), "{cli:?}");
    assert!(String::from_utf8_lossy(&cli.stdout).contains("\"damaged_chunks\":1"), "{cli:?}");
    let cli = common::cartlab().arg("info").arg(&bad).output().expect("runs");
    assert!(cli.status.success() && String::from_utf8_lossy(&cli.stdout).contains("damaged: 1 chunk"), "{cli:?}");
}

#[test]
fn a_message_that_does_not_decode_in_an_intact_chunk_is_still_an_error() {
    // A writer and a reader that disagree must not pass for damage: a chunk whose CRC checks,
    // holding a /control/tick message that is not a tick.
    let path = std::env::temp_dir().join(format!("cartlab-damaged-{}-bad-json.mcap", std::process::id()));
    let mut w = mcap::WriteOptions::new()
        .compression(Some(mcap::Compression::Zstd))
        .create(std::io::BufWriter::new(std::fs::File::create(&path).expect("create")))
        .expect("writer");
    let ch = w.add_channel(0, "/control/tick", "json", &Default::default()).expect("channel");
    let header = mcap::records::MessageHeader { channel_id: ch, sequence: 0, log_time: 1, publish_time: 1 };
    w.write_to_known_channel(&header, b"{\"not\":\"a tick\"}").expect("message");
    w.finish().expect("finish");
    drop(w);
    let err = read_recording(&path, &TopicFilter::all()).expect_err("an undecodable message in an intact chunk");
    assert!(err.to_string().contains("does not decode"), "{err}");
    // No digest covers the tick: info decodes it, and refuses it the same way.
    let err = info(&path).expect_err("info decodes the undigested tick");
    assert!(err.to_string().contains("does not decode"), "{err}");
}

// ---- the fuzz ----

/// One random mutation of `b` (the recording whose top-level records are `recs`); what it did.
fn mutate(rng: &mut Rng, b: &mut Vec<u8>, recs: &[(usize, u8, usize)], depth: u32) -> String {
    let len = b.len().max(1) as u64;
    match rng.below(if depth == 0 { 8 } else { 6 }) {
        0 => {
            let n = rng.below(8) + 1;
            let mut what = String::from("flip");
            for _ in 0..n {
                let at = rng.below(len) as usize;
                let bit = rng.below(8);
                if at < b.len() {
                    b[at] ^= 1 << bit;
                }
                what += &format!(" {at}:{bit}");
            }
            what
        }
        1 => {
            let at = rng.below(len) as usize;
            let n = if rng.below(8) == 0 { rng.below(4096) } else { rng.below(128) + 1 } as usize;
            let end = (at + n).min(b.len());
            b[at.min(end)..end].fill(0);
            format!("zero {at}..{end}")
        }
        2 => {
            let at = rng.below(len) as usize;
            b.truncate(at);
            format!("truncate {at}")
        }
        3 => {
            // A range copied over another (a stale block written back).
            let at = rng.below(len) as usize;
            let n = (rng.below(256) as usize).min(b.len().saturating_sub(at));
            let copy = b[at..at + n].to_vec();
            let to = rng.below(len) as usize;
            let end = (to + copy.len()).min(b.len());
            b[to.min(end)..end].copy_from_slice(&copy[..end - to.min(end)]);
            format!("copy {at}+{n} over {to}")
        }
        4 => {
            // A range duplicated in place (the file grows; everything after it shifts).
            let at = rng.below(len) as usize;
            let n = (rng.below(512) as usize).min(b.len().saturating_sub(at));
            let copy = b[at..at + n].to_vec();
            let to = (rng.below(len) as usize).min(b.len());
            b.splice(to..to, copy);
            format!("duplicate {at}+{n} at {to}")
        }
        5 => {
            // A record header hit: opcode, length, and a chunk's times, sizes, CRC, compression.
            let (start, _, end) = recs[rng.below(recs.len() as u64) as usize];
            let at = start + rng.below(((end - start) as u64).min(64)) as usize;
            if at < b.len() {
                match rng.below(3) {
                    0 => b[at] ^= 1 << rng.below(8),
                    1 => b[at] = 0xff,
                    _ => b[at] = 0,
                }
            }
            format!("header byte {at} of the record at {start}")
        }
        _ => {
            let n = rng.below(3) + 2;
            let parts: Vec<String> = (0..n).map(|_| mutate(rng, b, recs, depth + 1)).collect();
            parts.join(" + ")
        }
    }
}

fn check_recovery(r: &Recovery, len: usize, what: &str) {
    assert_eq!(r.bytes_total, len as u64, "{what}");
    assert!(r.bytes_unread_tail <= len as u64, "{what}: {r:?}");
    assert_eq!(r.damaged_chunks, r.damaged.len() as u64, "{what}: {r:?}");
    assert_eq!(r.damaged_messages, r.damaged.iter().map(|d| d.messages).sum::<u64>(), "{what}: {r:?}");
    assert!(r.damaged_s.is_finite() && r.damaged_s >= 0.0, "{what}: {r:?}");
    assert!(r.damaged.windows(2).all(|w| w[0].at_byte < w[1].at_byte), "{what}: in file order, once each: {r:?}");
    assert!(!r.note.is_empty());
}

/// Runs `f` on the mutant: no panic (caught, and reported with the mutation), no single
/// allocation beyond the bound on this thread (a reader's work that another pool thread
/// steals is counted there, against that thread's mutant, of about the same size).
fn guarded<T>(name: &str, what: &str, len: usize, f: impl FnOnce() -> T) -> T {
    LARGEST.with(|c| c.set(0));
    let out = catch_unwind(AssertUnwindSafe(f)).unwrap_or_else(|_| panic!("{name} panicked on: {what}"));
    let largest = LARGEST.with(|c| c.get());
    FUZZ_LARGEST.fetch_max(largest, Ordering::Relaxed);
    assert!(
        largest <= allocation_bound(len),
        "{name} allocated {largest} bytes at once for a {len}-byte file ({what})"
    );
    out
}

#[test]
fn a_hundred_thousand_mutated_recordings_never_panic_abort_or_allocate_beyond_the_file() {
    let count: usize = std::env::var("CARTLAB_FUZZ_MUTATIONS").ok().and_then(|v| v.parse().ok()).unwrap_or(100_000);
    let good = recording("fuzz", 0.05);
    let original = std::fs::read(&good).expect("read");
    let recs = records(&original);
    let out_dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("damaged-fuzz-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out_dir);
    let t0 = Instant::now();
    // The mutants in parallel, on the pool the readers decode on: a reader's own parallel
    // decode then mostly runs inline on the thread reading that mutant (handing chunks this
    // small to another thread costs more than decoding them).
    use rayon::prelude::*;
    let seen =
        (0..count).into_par_iter().map(|i| fuzz_one(i, &original, &recs, &out_dir)).reduce(Seen::default, Seen::add);
    let (ok_read, ok_info, damaged_seen, exports) = (seen.read, seen.info, seen.damaged, seen.exported);
    let _ = std::fs::remove_dir_all(&out_dir);
    let elapsed = t0.elapsed();
    eprintln!(
        "{count} mutants of a {} byte recording in {elapsed:.1?}: {ok_read} read, {ok_info} info'd, \
         {damaged_seen} with damaged chunks reported, {exports} exported",
        original.len()
    );
    eprintln!("largest single allocation of a reader: {} bytes", FUZZ_LARGEST.load(Ordering::Relaxed));
    // The mutations are not all refused: most leave something to read.
    assert!(ok_read > count as u64 / 4 && ok_info > count as u64 / 4, "{ok_read} {ok_info}");
    assert!(damaged_seen > count as u64 / 20, "{damaged_seen}");
    let _ = std::fs::remove_dir_all(good.parent().expect("dir"));
}

/// What the fuzz saw.
#[derive(Default)]
struct Seen {
    read: u64,
    info: u64,
    damaged: u64,
    exported: u64,
}

impl Seen {
    fn add(self, o: Seen) -> Seen {
        Seen {
            read: self.read + o.read,
            info: self.info + o.info,
            damaged: self.damaged + o.damaged,
            exported: self.exported + o.exported,
        }
    }
}

/// Mutant `i` of `original` through every reader (its own seed: the same mutants whatever the
/// scheduling).
fn fuzz_one(i: usize, original: &[u8], recs: &[(usize, u8, usize)], out_dir: &Path) -> Seen {
    let label = Path::new("mutant.mcap");
    let mut seen = Seen::default();
    let mut rng = Rng::new(0xDA_4A6E ^ (i as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15));
    let mut b = original.to_vec();
    let what = format!("mutation {i}: {}", mutate(&mut rng, &mut b, recs, 0));
    let len = b.len();
    // All topics one time in four, else a random set of them (the chunks of the others are
    // then neither decoded nor verified by the read).
    let filter = if i.is_multiple_of(4) {
        TopicFilter::all()
    } else {
        Topic::ALL.into_iter().filter(|_| rng.below(2) == 0).fold(TopicFilter::none(), TopicFilter::with)
    };
    let read = guarded("read_recording", &what, len, || read_recording_bytes(label, &b, &filter));
    let rep = guarded("info", &what, len, || info_bytes(label, &b, &InfoOptions::default()));
    // A clean error says what it is.
    for e in [read.as_ref().err(), rep.as_ref().err()].into_iter().flatten() {
        assert!(!e.to_string().is_empty(), "{what}");
    }
    if let Ok(r) = &read {
        check_recovery(&r.recovery, len, &what);
        seen.read = 1;
    }
    if let Ok(r) = &rep {
        check_recovery(&r.recovery, len, &what);
        seen.info = 1;
        seen.damaged = u64::from(r.recovery.damaged_chunks > 0);
    }
    if let (Ok(r), Ok(rep)) = (&read, &rep) {
        // info verifies every chunk: whatever a read skipped, info reports too.
        for d in &r.recovery.damaged {
            assert!(rep.recovery.damaged.iter().any(|e| e.at_byte == d.at_byte), "{what}: {:?}", rep.recovery);
        }
    }
    if i.is_multiple_of(200) {
        let out = out_dir.join(format!("e{i}"));
        let merged = i.is_multiple_of(400);
        let dest = if merged { out.join("m.csv") } else { out.clone() };
        let s = guarded("export", &what, len, || export_csv_bytes(label, &b, &dest, &[], merged));
        if let Ok(s) = s {
            assert!(s.files.iter().all(|(p, _)| p.exists()), "{what}");
            assert_eq!(s.warning().is_some(), s.damaged_chunks > 0, "{what}");
        }
        let _ = std::fs::remove_dir_all(&out);
        seen.exported = 1;
    }
    seen
}

#[test]
fn a_single_flipped_byte_in_a_chunks_data_loses_at_most_that_chunk_and_is_reported() {
    let good = recording("one-flip", 0.3);
    let original = std::fs::read(&good).expect("read");
    let label = Path::new("one-flip.mcap");
    let full = read_recording_bytes(label, &original, &TopicFilter::all()).expect("reads");
    assert_eq!(full.recovery.damaged_chunks, 0);
    let all = chunks(&original);
    assert!(all.iter().filter(|c| c.messages > 0).count() >= 4, "{all:?}");
    let mut rng = Rng::new(0x0F11_9BAD);
    let mut b = original.clone();
    let mut reported = 0;
    for i in 0..600 {
        let c = &all[i % all.len()];
        let at = c.data.start + rng.below(c.data.len() as u64) as usize;
        let bit = rng.below(8);
        b.copy_from_slice(&original);
        b[at] ^= 1 << bit;
        let what = format!("bit {bit} of byte {at}, in the chunk at {}", c.start);
        let r = read_recording_bytes(label, &b, &TopicFilter::all()).unwrap_or_else(|e| panic!("{what}: {e}"));
        let rep = info_bytes(label, &b, &InfoOptions::default()).unwrap_or_else(|e| panic!("{what}: {e}"));
        assert!(r.recovery.complete && rep.recovery.complete, "{what}");
        let lost: usize = decoded(&full).iter().zip(decoded(&r)).map(|(a, b)| a - b).sum();
        match r.recovery.damaged.as_slice() {
            [] => {
                // A flip zstd and the CRC cannot see would have to leave the data as it was;
                // in a chunk of the scene alone, which a read does not decode, info (which
                // verifies every chunk) still finds it.
                assert_eq!(decoded(&full), decoded(&r), "{what}");
                if c.messages == 0 && rep.recovery.damaged_chunks == 1 {
                    reported += 1;
                } else {
                    assert_eq!(rep.recovery.damaged_chunks, 0, "{what}");
                }
            }
            [d] => {
                reported += 1;
                assert_eq!(d.at_byte, c.start as u64, "{what}");
                assert_eq!(d.messages, c.messages + c.well_known, "{what}");
                assert_eq!(lost as u64, c.messages, "{what}: exactly that chunk's messages are lost");
                assert_eq!(rep.recovery.damaged, r.recovery.damaged, "{what}");
            }
            more => panic!("{what}: {more:?}"),
        }
    }
    assert!(reported >= 590, "{reported} of 600 flips reported");
}
