//! MCAP round trips without the engine: hand-built tick, param, event and stats records go
//! through the recorder, then come back through `read_recording`, `info`, a truncated copy,
//! the CSV export, and an independent Python reader (official `mcap` package, CRCs checked,
//! every message validated against its channel's JSON schema).

// A test states what it expects with `expect`: its failure is the test's report (the crate forbids
// them outside tests, Cargo.toml `[lints]`).
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;
use std::time::{Duration, Instant};

use cartlab::config::Profile;
use cartlab::control::{ControllerKind, QpStatus, TickReport};
use cartlab::record::info::ENCODER_COUNT_M;
use cartlab::record::topic::log_time_ns;
use cartlab::record::writer::WriterFault;
use cartlab::record::{InfoOptions, InfoReport, info_with};
use cartlab::record::{
    RecordError, Recorder, RecorderOptions, SessionInfo, Topic, TopicFilter, export_csv, info, parse_active_rows,
    read_recording, tick_messages,
};
use cartlab::vocab::{
    EventKind, EventRecord, IntentSource, ParamRecord, RecordMsg, SafetyState, StatsRecord, TickRecord, Truth,
};

// ---- allocation counting on the current thread only (other tests run in parallel) ----

struct Counting;

thread_local! {
    static COUNTING: Cell<bool> = const { Cell::new(false) };
    static ALLOCS: Cell<u64> = const { Cell::new(0) };
}

// SAFETY: every method forwards the caller's arguments unchanged to the system allocator, whose
// contract the caller upholds; the bookkeeping beside it never allocates.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        if COUNTING.with(|c| c.get()) {
            ALLOCS.with(|a| a.set(a.get() + 1));
        }
        // SAFETY: forwarded unchanged; see the impl.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: forwarded unchanged; see the impl.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        if COUNTING.with(|c| c.get()) {
            ALLOCS.with(|a| a.set(a.get() + 1));
        }
        // SAFETY: forwarded unchanged; see the impl.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

fn allocations_during(f: impl FnOnce()) -> u64 {
    ALLOCS.with(|a| a.set(0));
    COUNTING.with(|c| c.set(true));
    f();
    COUNTING.with(|c| c.set(false));
    ALLOCS.with(|a| a.get())
}

// ---- fixtures ----

const N_TICKS: u64 = 3000;
const X_MAX: f64 = 0.01;
const START_NS: u64 = 1_700_000_000_123_456_789;
/// Ticks 1000..1010 exceed x_max by 5.0…5.9 counts (violations); 2000..2005 by half a count
/// (quantisation, not violations).
const VIOLATION: std::ops::Range<u64> = 1000..1010;
const SUB_COUNT: std::ops::Range<u64> = 2000..2005;
/// The controller changes here.
const SWITCH_TICK: u64 = 1500;

fn scratch(name: &str) -> PathBuf {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("target").join("test-record-mcap");
    std::fs::create_dir_all(&dir).unwrap();
    // Leftovers of earlier runs (an hour old) go; a concurrent run's files are younger.
    static CLEAN: OnceLock<()> = OnceLock::new();
    CLEAN.get_or_init(|| {
        for e in std::fs::read_dir(&dir).into_iter().flatten().flatten() {
            let old = e.metadata().and_then(|m| m.modified()).ok().and_then(|t| t.elapsed().ok());
            if old.is_some_and(|age| age > Duration::from_secs(3600)) {
                let _ = std::fs::remove_dir_all(e.path());
                let _ = std::fs::remove_file(e.path());
            }
        }
    });
    let p = dir.join(format!("{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&p);
    let _ = std::fs::remove_file(&p);
    p
}

fn session() -> SessionInfo {
    SessionInfo {
        rig_name: "test-rig".into(),
        rig_source: "rigs/test.toml".into(),
        backend: "sim".into(),
        profile_source: "embedded:default".into(),
        profile: "controller = \"cbf-clf-qp\"\nx_max = 0.01\n".into(),
        cartlab_version: env!("CARGO_PKG_VERSION").into(),
        rate_hz: 1000.0,
        start_unix_ns: START_NS,
        settings: "{}".into(),
        settings_schema: "{}".into(),
        x_max_m: 0.01,
        model: "{}".into(),
        profile_text: "controller = \"cbf-clf-qp\"\n".into(),
        rig_text: "name = \"test-rig\"\n".into(),
    }
}

fn base_report() -> TickReport {
    Profile::embedded_default().unwrap().controller().unwrap().step(&[0.0, 0.0], 1e-3)
}

fn x1_of(k: u64) -> f64 {
    if VIOLATION.contains(&k) {
        X_MAX + (5.0 + 0.1 * (k - VIOLATION.start) as f64) * ENCODER_COUNT_M
    } else if SUB_COUNT.contains(&k) {
        X_MAX + 0.5 * ENCODER_COUNT_M
    } else {
        0.008 * (k as f64 * 0.0123).sin()
    }
}

/// A tick with every field distinct and full-precision (so a lossy round trip shows).
fn tick(k: u64, base: &TickReport) -> TickRecord {
    let kf = k as f64;
    let x1 = x1_of(k);
    let mut report = *base;
    report.controller = if k < SWITCH_TICK { ControllerKind::CbfClfQp } else { ControllerKind::RobustCbfClfQp };
    report.v = (kf * 0.37).cos().abs() * 1e-3 + 1e-17;
    report.h = X_MAX - x1;
    report.h_dot = -(kf * 0.0123).cos() * 0.008 * 0.0123e3;
    report.b_recip = if k.is_multiple_of(3) { Some(1.0 / (X_MAX - x1).abs().max(1e-6)) } else { None };
    report.delta_slack = (kf / 7.0).sin() * 1e-9;
    report.mu[0] = (kf * 0.01).sin() * 3.3;
    report.u_qp[0] = (kf * 0.02).sin() * 4.4;
    report.u[0] = report.u_qp[0].clamp(-4.0, 4.0);
    report.mu_v = kf * 1.1e-5;
    report.mu_b = -kf * 2.2e-5;
    report.clf_condition = (kf * 0.5).sin() * 1e-4;
    report.barrier_condition = (kf * 0.25).cos();
    report.n_rows = 5;
    report.active_rows = u128::from(k as u8 & 0x1f);
    report.iterations = (k % 17) as u32;
    report.solve_time_us = 10.0 + (kf * 0.3).sin();
    report.w_monitor = kf * 1e-7;
    report.status = if k % 500 == 7 { QpStatus::Infeasible } else { QpStatus::Solved };
    report.fallback = k % 500 == 7;
    TickRecord {
        tick: k,
        t_s: kf * 1e-3,
        sample_seq: k as u32 + 10,
        sample_t_us: 5_000 + k * 1000,
        counts: [(x1 / ENCODER_COUNT_M).round() as i32, -(k as i32), 0],
        channels: 2,
        status: (k % 4) as u8,
        x_m: [x1 + 1e-7, -x1, 0.0],
        v_m_s: [(kf * 0.0123).cos() * 0.0984, 0.5 / (kf + 1.0), 0.0],
        truth: Some(Truth {
            carts: 2,
            x_m: [x1, x1 * 0.5, 0.0],
            v_m_s: [(kf * 0.0123).cos() * 0.0984, 1.0 / 3.0, 0.0],
            // The hold's peak is its end point here, and a tick above x_max was above it for
            // its whole millisecond: info's figures are the tick-end ones.
            x1_peak_m: x1,
            above_s: if x1 > X_MAX { 1e-3 } else { 0.0 },
            table_accel_m_s2: 0.0,
        }),
        x_d_m: 0.005,
        x_max_m: X_MAX,
        report,
        dac: ((kf * 0.02).sin() * 2047.0) as i32,
        u_sent_n: report.u[0],
        safety: SafetyState::Armed,
        latency_us: 30.0 + (kf * 0.7).sin() * 3.0,
        period_error_us: (kf * 0.9).cos() * 12.5,
    }
}

fn param(tick: u64, controller: ControllerKind, intent: &str, applied: bool) -> ParamRecord {
    ParamRecord {
        tick,
        t_s: tick as f64 * 1e-3,
        source: if applied { IntentSource::Script } else { IntentSource::Operator },
        intent: intent.into(),
        applied,
        reason: if applied { None } else { Some("x_max must be positive, got -1".into()) },
        controller,
        x_d_m: 0.005,
        x_max_m: X_MAX,
        delta1_max: 0.25,
        delta2_max: 1.5,
        settings: None,
    }
}

fn event(tick: u64, kind: EventKind, message: &str) -> EventRecord {
    EventRecord { tick, t_s: tick as f64 * 1e-3, kind, message: message.into() }
}

fn stats(t_s: f64, ticks: u64) -> StatsRecord {
    StatsRecord {
        tick: ticks,
        t_s,
        ticks,
        period_error_p50_us: 1.5,
        period_error_p99_us: 9.25,
        period_error_max_us: 40.125,
        missed_deadlines: 1,
        latency_p50_us: 30.5,
        latency_p99_us: 44.0,
        solve_p99_us: 12.75,
        step_p50_us: 15.0,
        step_p99_us: 25.5,
        recorder_dropped: 0,
        live_dropped: 3,
        infeasible_ticks: ticks / 500,
        disarmed_infeasible_ticks: 0,
        // A bridge session's link health (the simulator sessions of other tests have none).
        link: Some(cartlab::vocab::LinkHealth {
            up: true,
            hello: true,
            frames_ok: ticks,
            crc_errors: 3,
            rtt_p50_us: 120.5,
            rtt_p99_us: 250.25,
            ..Default::default()
        }),
    }
}

struct Written {
    ticks: Vec<TickRecord>,
    params: Vec<ParamRecord>,
    events: Vec<EventRecord>,
    stats: Vec<StatsRecord>,
    summary: cartlab::record::RecordingSummary,
}

/// Records the reference session: 3000 ticks with truth, params, events, stats.
fn write_reference(path: &Path, opts: RecorderOptions) -> Written {
    let base = base_report();
    let params = vec![
        param(0, ControllerKind::CbfClfQp, "controller cbf-clf-qp", true),
        param(800, ControllerKind::CbfClfQp, "set x_max = -1", false),
        param(SWITCH_TICK, ControllerKind::RobustCbfClfQp, "controller robust-cbf-clf-qp", true),
    ];
    let events = vec![
        event(0, EventKind::Armed, "armed by the script"),
        event(VIOLATION.start, EventKind::TravelLimit, "x1 = 10.02 mm > x_max, zero command"),
        event(SWITCH_TICK, EventKind::ControllerChanged, "cbf-clf-qp → robust-cbf-clf-qp, at a tick boundary"),
    ];
    let stats = vec![stats(1.0, 1000), stats(2.0, 2000)];
    let rec = Recorder::create_with(path, &session(), opts).unwrap();
    let tap = rec.tap();
    let mut ticks = Vec::new();
    let (mut p, mut e, mut s) = (0, 0, 0);
    for k in 0..N_TICKS {
        while p < params.len() && params[p].tick == k {
            tap.send(RecordMsg::Param(params[p].clone()));
            p += 1;
        }
        while e < events.len() && events[e].tick == k {
            tap.send(RecordMsg::Event(events[e].clone()));
            e += 1;
        }
        if s < stats.len() && stats[s].ticks == k {
            tap.send(RecordMsg::Stats(stats[s]));
            s += 1;
        }
        let t = tick(k, &base);
        tap.send(RecordMsg::Tick(t));
        ticks.push(t);
    }
    let summary = rec.finish().unwrap();
    assert_eq!(summary.dropped, 0, "the reference recording must not drop (queue too small?)");
    Written { ticks, params, events, stats, summary }
}

/// Small chunks, so a cut file has many complete ones; a queue that holds everything.
fn small_chunks() -> RecorderOptions {
    RecorderOptions { queue_capacity: 10_000, chunk_target_bytes: 64 * 1024, ..RecorderOptions::default() }
}

fn reference() -> &'static (PathBuf, Written) {
    static REF: OnceLock<(PathBuf, Written)> = OnceLock::new();
    REF.get_or_init(|| {
        let path = scratch("reference.mcap");
        let w = write_reference(&path, small_chunks());
        (path, w)
    })
}

// ---- (a) read back exactly what was written ----

#[test]
fn read_recording_returns_what_was_written() {
    let (path, w) = reference();
    let r = read_recording(path, &TopicFilter::all()).unwrap();
    assert!(r.recovery.complete, "{:?}", r.recovery);
    assert_eq!(r.recovery.bytes_unread_tail, 0);
    assert_eq!(r.recovery.bytes_total, w.summary.bytes);
    assert_eq!(r.session.as_ref(), Some(&session()));

    let n = N_TICKS as usize;
    assert_eq!((r.samples.len(), r.states.len(), r.truth.len(), r.ticks.len()), (n, n, n, n));
    for (k, t) in w.ticks.iter().enumerate() {
        let m = tick_messages(t);
        assert_eq!(r.samples[k], m.sample, "sample {k}");
        assert_eq!(r.states[k], m.state, "state {k}");
        assert_eq!(Some(&r.truth[k]), m.truth.as_ref(), "truth {k}");
        assert_eq!(r.ticks[k], m.tick, "tick {k}");
    }
    assert_eq!(r.ticks[3].active_rows, "11000", "row 0 first");
    assert_eq!(r.params, w.params);
    assert_eq!(r.events, w.events);
    assert_eq!(r.stats, w.stats);

    // Counts per topic, from the indexes, equal what the writer reports.
    for t in Topic::ALL {
        assert_eq!(r.count(t.name()), w.summary.messages[t.name()], "{t}");
    }
    // And the well-known channels: each event again as foxglove.Log, the scene at 50 Hz.
    let scenes = w.summary.messages["/scene"];
    assert_eq!(scenes, N_TICKS.div_ceil(20), "the first tick of every 20 ms");
    assert_eq!(w.summary.messages["/tf"], scenes);
    assert_eq!(w.summary.messages["/events/log"], w.summary.messages["/events"]);
    let total: u64 = w.summary.messages.values().sum();
    assert_eq!(total, 4 * N_TICKS + 3 + 3 + 2 + 3 + 2 * scenes);
    assert_eq!(r.recovery.messages_recovered, total);
    assert_eq!(r.recovery.last_log_time_ns, Some(START_NS + (N_TICKS - 1) * 1_000_000));
}

#[test]
fn a_filter_decodes_only_its_topics() {
    let (path, w) = reference();
    let r = read_recording(path, &TopicFilter::from_names(&["/control/params", "/events"]).unwrap()).unwrap();
    assert!(r.ticks.is_empty() && r.samples.is_empty() && r.truth.is_empty());
    assert_eq!(r.params, w.params);
    assert_eq!(r.events, w.events);
    // Counts cover every topic all the same.
    assert_eq!(r.count("/cart/sample"), N_TICKS);
    assert!(matches!(TopicFilter::from_names(&["/nope"]), Err(RecordError::UnknownTopic(_))));
}

// ---- (b) info ----

#[test]
fn info_reports_counts_duration_travel_and_the_planted_violation() {
    let (path, _) = reference();
    let t0 = Instant::now();
    let rep = info(path).unwrap();
    let elapsed = t0.elapsed();
    assert!(rep.recovery.complete);
    assert!((rep.duration_s - (N_TICKS - 1) as f64 * 1e-3).abs() < 1e-9, "{}", rep.duration_s);
    let topic = |name: &str| rep.topics.iter().find(|t| t.topic == name).unwrap();
    for name in ["/cart/sample", "/cart/state", "/sim/truth", "/control/tick"] {
        assert_eq!(topic(name).messages, N_TICKS, "{name}");
        let rate = topic(name).rate_hz.unwrap();
        assert!((rate - 1000.0).abs() < 1e-6, "{name}: {rate}");
    }
    assert_eq!(topic("/control/params").messages, 3);
    assert_eq!(topic("/events").messages, 3);
    assert_eq!(topic("/loop/stats").messages, 2);

    let kinds: Vec<(ControllerKind, u64)> = rep.controllers.iter().map(|c| (c.controller, c.ticks)).collect();
    assert_eq!(
        kinds,
        [(ControllerKind::CbfClfQp, SWITCH_TICK), (ControllerKind::RobustCbfClfQp, N_TICKS - SWITCH_TICK)]
    );
    assert!(rep.controllers.iter().all(|c| c.in_params));
    assert_eq!(rep.events.len(), 3);
    assert_eq!(rep.events[1].kind, EventKind::TravelLimit);

    let tr = rep.travel.as_ref().unwrap();
    assert_eq!(tr.x1_source, "/sim/truth");
    let last = VIOLATION.end - 1;
    assert_eq!(tr.max_x1_tick, last);
    assert_eq!(tr.max_x1_m, x1_of(last));
    assert_eq!(tr.x_max_at_max_m, X_MAX);
    assert_eq!((tr.x_max_min_m, tr.x_max_max_m), (Some(X_MAX), Some(X_MAX)));
    assert_eq!(tr.joined_ticks, N_TICKS);
    assert_eq!(tr.violation_samples, VIOLATION.end - VIOLATION.start, "sub-count excursions are not violations");
    assert!((tr.violation_time_s - 10.0 * 1e-3).abs() < 1e-9, "{}", tr.violation_time_s);
    assert_eq!(tr.first_violation_t_s, Some(VIOLATION.start as f64 * 1e-3));
    assert!((tr.worst_excess_m.unwrap() - 5.9 * ENCODER_COUNT_M).abs() < 1e-15);

    // Every tick came from the writer's digests; none had to be decoded.
    assert_eq!(rep.method.ticks_from_digests, N_TICKS);
    assert_eq!(rep.method.ticks_decoded, 0);
    assert_same_info(&rep, &info_with(path, &InfoOptions { use_digests: false }).unwrap());

    let text = rep.text();
    for needle in ["complete", "/control/tick", "robust-cbf-clf-qp", "10 samples", "travel-limit"] {
        assert!(text.contains(needle), "{needle:?} missing from:\n{text}");
    }
    let _json = serde_json::to_string(&rep).unwrap();
    eprintln!("info on {} ticks: {:?}", N_TICKS, elapsed);
}

/// The digest path and the decode path agree (up to the order float sums were taken in).
fn assert_same_info(fast: &InfoReport, slow: &InfoReport) {
    assert_eq!(slow.method.ticks_from_digests, 0);
    assert_eq!(fast.method.ticks_from_digests + fast.method.ticks_decoded, slow.method.ticks_decoded);
    let (mut a, mut b) = (fast.clone(), slow.clone());
    let (ta, tb) = (a.travel.take(), b.travel.take());
    a.method = b.method.clone();
    assert_eq!(a, b);
    match (ta, tb) {
        (Some(mut x), Some(y)) => {
            assert!((x.violation_time_s - y.violation_time_s).abs() < 1e-12, "{x:?} vs {y:?}");
            x.violation_time_s = y.violation_time_s;
            assert_eq!(x, y);
        }
        (x, y) => assert_eq!(x, y),
    }
}

#[test]
fn info_takes_the_peak_and_the_time_above_from_the_truth_of_each_hold() {
    // Ticks 10..13 end below x_max, but during each hold the true x1 rose 3 counts above it
    // for 0.4 ms: that is what info reports, whichever path it takes.
    let path = scratch("hold-peak.mcap");
    let rec = Recorder::create(&path, &session(), 256).unwrap();
    let base = base_report();
    for k in 0..20 {
        let mut t = tick(k, &base);
        let truth = t.truth.as_mut().unwrap();
        truth.x_m[0] = X_MAX - 2.0 * ENCODER_COUNT_M;
        (truth.x1_peak_m, truth.above_s) = if (10..13).contains(&k) {
            (X_MAX + (3.0 + 0.1 * (k - 10) as f64) * ENCODER_COUNT_M, 0.4e-3)
        } else {
            (truth.x_m[0], 0.0)
        };
        rec.tap().send(RecordMsg::Tick(t));
    }
    rec.finish().unwrap();
    let fast = info(&path).unwrap();
    let slow = info_with(&path, &InfoOptions { use_digests: false }).unwrap();
    assert_same_info(&fast, &slow);
    let tr = fast.travel.unwrap();
    assert_eq!(tr.x1_source, "/sim/truth");
    assert_eq!(tr.max_x1_tick, 12);
    assert!((tr.max_x1_m - (X_MAX + 3.2 * ENCODER_COUNT_M)).abs() < 1e-15, "{}", tr.max_x1_m);
    assert_eq!(tr.violation_samples, 3);
    assert!((tr.violation_time_s - 1.2e-3).abs() < 1e-12, "{}", tr.violation_time_s);
    assert_eq!(tr.first_violation_t_s, Some(0.010));
}

// ---- (c) a truncated copy ----

#[test]
fn a_truncated_copy_recovers_every_complete_chunk() {
    let (path, w) = reference();
    let bytes = std::fs::read(path).unwrap();
    let cut = bytes.len() * 6 / 10;
    let cut_path = scratch("cut60.mcap");
    std::fs::write(&cut_path, &bytes[..cut]).unwrap();

    let r = read_recording(&cut_path, &TopicFilter::all()).unwrap();
    let rec = &r.recovery;
    assert!(!rec.complete);
    assert!(rec.messages_recovered > 0, "{rec:?}");
    assert_eq!(rec.bytes_total, cut as u64);
    assert!(rec.bytes_unread_tail > 0 && rec.bytes_unread_tail < cut as u64, "{rec:?}");
    assert!(!rec.note.is_empty());
    assert_eq!(r.session.as_ref(), Some(&session()));
    assert!(!r.ticks.is_empty());
    let decoded = (r.samples.len()
        + r.states.len()
        + r.truth.len()
        + r.ticks.len()
        + r.params.len()
        + r.events.len()
        + r.stats.len()) as u64;
    // The well-known channels are recovered (counted from their indexes), not decoded.
    let well_known: u64 = ["/events/log", "/scene", "/tf"].iter().map(|t| r.count(t)).sum();
    assert!(well_known > 0, "the cut keeps scene chunks too");
    assert_eq!(decoded + well_known, rec.messages_recovered);
    for m in &r.ticks {
        assert_eq!(m, &tick_messages(&w.ticks[m.tick as usize]).tick, "tick {}", m.tick);
    }
    for m in &r.truth {
        assert_eq!(Some(m), tick_messages(&w.ticks[m.tick as usize]).truth.as_ref());
    }
    // info works on it too, says it is incomplete, and decodes what no digest covers.
    let rep = info(&cut_path).unwrap();
    assert!(!rep.recovery.complete);
    assert!(rep.text().contains("INCOMPLETE"));
    assert_eq!(rep.method.ticks_from_digests + rep.method.ticks_decoded, r.ticks.len() as u64);
    assert_same_info(&rep, &info_with(&cut_path, &InfoOptions { use_digests: false }).unwrap());
    eprintln!("cut at 60 %: {rec:?}");
}

#[test]
fn every_cut_point_reads_cleanly_and_recovery_grows_with_the_length() {
    let (path, _) = reference();
    let bytes = std::fs::read(path).unwrap();
    let cut_path = scratch("cuts.mcap");
    let mut last = 0;
    for pct in (0..=100).step_by(4) {
        let cut = (bytes.len() * pct / 100).max(8);
        std::fs::write(&cut_path, &bytes[..cut]).unwrap();
        let r = read_recording(&cut_path, &TopicFilter::all()).unwrap_or_else(|e| panic!("cut at {cut}: {e}"));
        assert!(r.recovery.messages_recovered >= last, "cut at {cut}");
        let fast = info(&cut_path).unwrap_or_else(|e| panic!("info, cut at {cut}: {e}"));
        assert_same_info(&fast, &info_with(&cut_path, &InfoOptions { use_digests: false }).unwrap());
        assert_eq!(r.recovery.complete, pct == 100, "cut at {cut}: {:?}", r.recovery);
        last = r.recovery.messages_recovered;
    }
    std::fs::write(&cut_path, &bytes[..5]).unwrap();
    assert!(matches!(read_recording(&cut_path, &TopicFilter::all()), Err(RecordError::NotMcap { .. })));
}

#[test]
fn a_damaged_chunk_is_skipped_with_a_note() {
    let (path, _) = reference();
    let mut bytes = std::fs::read(path).unwrap();
    let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
    // A chunk of /control/tick, hit inside its compressed data.
    let tick_channel = summary.channels.values().find(|c| c.topic == "/control/tick").unwrap().id;
    let ci =
        summary.chunk_indexes.iter().filter(|c| c.message_index_offsets.contains_key(&tick_channel)).nth(2).unwrap();
    let at = (ci.chunk_start_offset + ci.chunk_length - 64) as usize;
    bytes[at] ^= 0xff;
    let bad = scratch("damaged.mcap");
    std::fs::write(&bad, &bytes).unwrap();
    let r = read_recording(&bad, &TopicFilter::all()).unwrap();
    assert!(r.recovery.note.contains("damaged chunk"), "{:?}", r.recovery);
    assert!(!r.ticks.is_empty() && (r.ticks.len() as u64) < N_TICKS);
    assert_eq!(r.samples.len() as u64, N_TICKS, "other topics are untouched");
}

// ---- (d) CSV export ----

fn parse_csv(path: &Path) -> (Vec<String>, Vec<Vec<String>>) {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    let header: Vec<String> = lines.next().unwrap().split(',').map(str::to_string).collect();
    let rows = lines.map(|l| l.split(',').map(str::to_string).collect::<Vec<_>>()).collect();
    (header, rows)
}

fn close(a: f64, b: f64) -> bool {
    a == b || (a - b).abs() <= 1e-12 * a.abs().max(b.abs())
}

#[test]
fn export_csv_round_trips_the_tick_data() {
    let (path, w) = reference();
    let dir = scratch("csv");
    let s = export_csv(path, &dir, &[], false).unwrap();
    assert_eq!(s.files.len(), 7);
    let (h, rows) = parse_csv(&dir.join("_control_tick.csv"));
    assert_eq!(rows.len(), N_TICKS as usize);
    let col: HashMap<&str, usize> = h.iter().enumerate().map(|(i, n)| (n.as_str(), i)).collect();
    let f = |row: &[String], name: &str| -> f64 {
        row[col[name]].parse().unwrap_or_else(|_| panic!("{name}: {:?}", row[col[name]]))
    };
    for (row, t) in rows.iter().zip(&w.ticks) {
        let m = tick_messages(t).tick;
        assert_eq!(f(row, "tick") as u64, m.tick);
        for (name, v) in [
            ("t_s", m.t_s),
            ("x_d_m", m.x_d_m),
            ("x_max_m", m.x_max_m),
            ("v_m2_s2", m.v),
            ("h_m", m.h),
            ("h_dot_m_s", m.h_dot),
            ("delta_slack_m2_s3", m.delta_slack),
            ("mu_m_s2", m.mu),
            ("u_qp_n", m.u_qp_n),
            ("u_n", m.u_n),
            ("u_sent_n", m.u_sent_n),
            ("mu_v_m2_s3", m.mu_v),
            ("mu_b_m_s2", m.mu_b),
            ("clf_condition_m2_s3", m.clf_condition),
            ("barrier_condition_m_s2", m.barrier_condition),
            ("solve_time_us", m.solve_time_us),
            ("w_monitor_unitless", m.w_monitor),
            ("latency_us", m.latency_us),
            ("period_error_us", m.period_error_us),
        ] {
            assert!(close(f(row, name), v), "tick {}: {name} {} vs {v}", m.tick, row[col[name]]);
        }
        match m.b_recip {
            Some(b) => assert!(close(f(row, "b_recip_s_m"), b)),
            None => assert_eq!(row[col["b_recip_s_m"]], ""),
        }
        assert_eq!(row[col["controller"]], m.controller.name());
        // Text a CSV reader keeps as text (leading zeros and all), and the absolute time.
        assert_eq!(row[col["active_rows"]], format!("b{}", m.active_rows));
        assert_eq!(parse_active_rows(&row[col["active_rows"]]), parse_active_rows(&m.active_rows));
        assert_eq!(row[col["log_time_ns"]].parse::<u64>().unwrap(), log_time_ns(START_NS, m.t_s));
        assert_eq!(f(row, "dac_code") as i32, m.dac);
        assert_eq!(f(row, "iterations_count") as u32, m.iterations);
    }
    // Every file joins on `tick`, and carries the absolute time after `t_s`.
    for t in Topic::ALL {
        let (h, _) = parse_csv(&dir.join(t.csv_file_name()));
        assert_eq!(h[..3], ["tick", "t_s", "log_time_ns"], "{t}: {h:?}");
    }
    let (h, rows) = parse_csv(&dir.join("_sim_truth.csv"));
    assert_eq!(
        h,
        [
            "tick",
            "t_s",
            "log_time_ns",
            "x_m_0",
            "x_m_1",
            "v_m_s_0",
            "v_m_s_1",
            "x1_peak_m",
            "above_s",
            "table_accel_m_s2"
        ]
    );
    for (row, t) in rows.iter().zip(&w.ticks) {
        let truth = t.truth.unwrap();
        assert_eq!(row[2].parse::<u64>().unwrap(), log_time_ns(START_NS, t.t_s));
        assert!(close(row[3].parse().unwrap(), truth.x_m[0]));
        assert!(close(row[6].parse().unwrap(), truth.v_m_s[1]));
        assert!(close(row[7].parse().unwrap(), truth.x1_peak_m));
        assert!(close(row[8].parse().unwrap(), truth.above_s));
    }

    // Merged: one row per tick, state_ and truth_ columns joined on tick.
    let merged = dir.join("merged.csv");
    let s = export_csv(path, &merged, &[], true).unwrap();
    assert_eq!(s.files, vec![(merged.clone(), N_TICKS)]);
    let (h, rows) = parse_csv(&merged);
    let col: HashMap<&str, usize> = h.iter().enumerate().map(|(i, n)| (n.as_str(), i)).collect();
    assert!(!col.contains_key("state_tick") && !col.contains_key("truth_t_s"));
    for (row, t) in rows.iter().zip(&w.ticks) {
        assert_eq!(row[col["tick"]].parse::<u64>().unwrap(), t.tick);
        assert!(close(row[col["state_x_m_0"]].parse().unwrap(), t.x_m[0]));
        assert!(close(row[col["state_v_m_s_1"]].parse().unwrap(), t.v_m_s[1]));
        assert!(close(row[col["truth_x_m_0"]].parse().unwrap(), t.truth.unwrap().x_m[0]));
        assert!(close(row[col["h_m"]].parse().unwrap(), t.report.h));
        assert_eq!(row[col["log_time_ns"]].parse::<u64>().unwrap(), log_time_ns(START_NS, t.t_s));
    }
    // A merged export names only joinable topics.
    let err = export_csv(path, &dir.join("m2.csv"), &["/events".into()], true).unwrap_err();
    assert!(matches!(err, RecordError::Export { .. }), "{err}");
}

// ---- (e) never overwrite ----

#[test]
fn an_existing_path_is_refused_by_create_and_export() {
    let (path, _) = reference();
    let before = std::fs::read(path).unwrap();
    let err = Recorder::create(path, &session(), 16).err().expect("create over an existing file");
    assert!(matches!(&err, RecordError::Exists { path: p } if p == path), "{err}");
    assert!(err.to_string().contains(&path.display().to_string()), "{err}");
    assert_eq!(std::fs::read(path).unwrap(), before, "the recording was touched");

    let dir = scratch("csv-exists");
    std::fs::create_dir_all(&dir).unwrap();
    let taken = dir.join("_control_tick.csv");
    std::fs::write(&taken, "mine").unwrap();
    let err = export_csv(path, &dir, &[], false).unwrap_err();
    assert!(matches!(&err, RecordError::Exists { path: p } if p == &taken), "{err}");
    assert!(err.to_string().contains("_control_tick.csv"), "{err}");
    assert_eq!(std::fs::read_to_string(&taken).unwrap(), "mine");
    assert_eq!(std::fs::read_dir(&dir).unwrap().count(), 1, "nothing else was written");

    let err = export_csv(path, &taken, &[], true).unwrap_err();
    assert!(matches!(&err, RecordError::Exists { path: p } if p == &taken), "{err}");
}

// ---- (f) the tap never blocks ----

#[test]
fn the_tap_never_blocks_and_counts_what_it_drops() {
    let path = scratch("stalled.mcap");
    let rec = Recorder::create(&path, &session(), 4).unwrap();
    let tap = rec.tap();
    let base = base_report();
    let t = tick(1, &base);
    rec.inject_fault(WriterFault::Stall(Duration::from_millis(1500)));

    let mut worst = Duration::ZERO;
    let t0 = Instant::now();
    let allocs = allocations_during(|| {
        for _ in 0..10_000 {
            let s = Instant::now();
            tap.send(RecordMsg::Tick(t));
            worst = worst.max(s.elapsed());
        }
    });
    let total = t0.elapsed();
    let dropped = tap.dropped();
    assert!(total < Duration::from_millis(500), "10 000 sends took {total:?}");
    assert!(worst < Duration::from_millis(50), "one send took {worst:?}");
    assert_eq!(allocs, 0, "sending a tick allocated");
    assert!(dropped >= 10_000 - 5, "dropped {dropped}");

    let s = rec.finish().unwrap();
    assert_eq!(s.dropped, dropped);
    assert_eq!(s.messages["/control/tick"] + dropped, 10_000, "every send is written or counted");
    let r = read_recording(&path, &TopicFilter::only(&[Topic::Events])).unwrap();
    let ev: Vec<&EventRecord> = r.events.iter().filter(|e| e.kind == EventKind::RecorderDropped).collect();
    assert!(!ev.is_empty(), "no recorder-dropped event");
    assert!(ev.last().unwrap().message.contains(&format!("dropped {dropped} records")), "{:?}", ev);
    eprintln!("10 000 sends: {total:?} (worst {worst:?}), {dropped} dropped");
}

#[test]
fn a_busy_writer_loses_nothing_uncounted_and_sends_do_not_allocate() {
    let path = scratch("busy.mcap");
    let rec = Recorder::create(&path, &session(), 64).unwrap();
    let tap = rec.tap();
    let base = base_report();
    let ticks: Vec<TickRecord> = (0..20_000).map(|k| tick(k, &base)).collect();
    let allocs = allocations_during(|| {
        for t in &ticks {
            tap.send(RecordMsg::Tick(*t));
        }
    });
    assert_eq!(allocs, 0);
    let dropped = tap.dropped();
    let s = rec.finish().unwrap();
    assert_eq!(s.messages["/control/tick"] + dropped, 20_000);
    let r = read_recording(&path, &TopicFilter::only(&[Topic::Tick])).unwrap();
    assert_eq!(r.ticks.len() as u64, s.messages["/control/tick"]);
    // What was written is in order and intact.
    assert!(r.ticks.windows(2).all(|w| w[0].tick < w[1].tick));
    for m in &r.ticks {
        assert_eq!(m, &tick_messages(&ticks[m.tick as usize]).tick);
    }
}

// ---- flushing, drop, panic ----

#[test]
fn an_idle_recorder_flushes_within_a_second() {
    let path = scratch("idle.mcap");
    let rec = Recorder::create(&path, &session(), 64).unwrap();
    let tap = rec.tap();
    let base = base_report();
    for k in 0..10 {
        tap.send(RecordMsg::Tick(tick(k, &base)));
    }
    // One flush interval (1 s) plus margin for a loaded machine.
    std::thread::sleep(Duration::from_millis(1800));
    // What a SIGKILL now would leave behind.
    let snapshot = scratch("idle-snapshot.mcap");
    std::fs::copy(&path, &snapshot).unwrap();
    let r = read_recording(&snapshot, &TopicFilter::all()).unwrap();
    assert!(!r.recovery.complete);
    assert_eq!(r.ticks.len(), 10, "{:?}", r.recovery);
    assert_eq!(r.truth.len(), 10);
    rec.finish().unwrap();
}

#[test]
fn dropping_a_recorder_finishes_the_file() {
    let path = scratch("dropped.mcap");
    {
        let rec = Recorder::create(&path, &session(), 64).unwrap();
        let base = base_report();
        for k in 0..50 {
            rec.tap().send(RecordMsg::Tick(tick(k, &base)));
        }
    }
    let r = read_recording(&path, &TopicFilter::all()).unwrap();
    assert!(r.recovery.complete, "{:?}", r.recovery);
    assert_eq!(r.ticks.len(), 50);
}

#[test]
fn a_panic_in_the_writer_thread_is_an_error_from_finish() {
    let path = scratch("panic.mcap");
    let rec = Recorder::create(&path, &session(), 64).unwrap();
    let tap = rec.tap();
    let base = base_report();
    tap.send(RecordMsg::Tick(tick(0, &base)));
    rec.inject_fault(WriterFault::Panic);
    // Wait for the thread to be gone: then sends are refused and counted.
    let t0 = Instant::now();
    while tap.dropped() == 0 && t0.elapsed() < Duration::from_secs(5) {
        tap.send(RecordMsg::Tick(tick(1, &base)));
        std::thread::sleep(Duration::from_millis(5));
    }
    assert!(tap.dropped() > 0);
    let err = rec.finish().unwrap_err();
    assert!(matches!(err, RecordError::Thread(_)), "{err}");
    assert!(err.to_string().contains("panicked"), "{err}");
    // The file is still an MCAP a reader can open.
    read_recording(&path, &TopicFilter::all()).unwrap();
}

#[test]
fn non_finite_values_are_recorded_as_null_and_read_back_as_nan() {
    let path = scratch("nan.mcap");
    let rec = Recorder::create(&path, &session(), 64).unwrap();
    let base = base_report();
    let mut t = tick(5, &base);
    t.report.status = QpStatus::InvalidState;
    t.report.v = f64::NAN;
    t.report.h = f64::INFINITY;
    t.x_m[0] = f64::NAN;
    t.truth = None;
    rec.tap().send(RecordMsg::Tick(t));
    rec.tap().send(RecordMsg::Tick(tick(6, &base)));
    rec.finish().unwrap();
    let r = read_recording(&path, &TopicFilter::all()).unwrap();
    assert_eq!(r.ticks.len(), 2);
    assert!(r.ticks[0].v.is_nan() && r.ticks[0].h.is_nan());
    assert_eq!(r.ticks[0].status, QpStatus::InvalidState);
    assert!(r.states[0].x_m[0].is_nan());
    assert_eq!(r.truth.len(), 1, "no truth for the tick without one");
    // The independent reader accepts it against the schemas.
    let out = run_python_reader(&path);
    assert_eq!(out["counts"]["/control/tick"], 2);
}

// ---- (g) the independent reader ----

fn repo() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

fn run_python_reader(file: &Path) -> serde_json::Value {
    let py = common::python();
    let script = repo().join("tests").join("support").join("read_mcap.py");
    let out = Command::new(py)
        .arg(&script)
        .arg(file)
        .output()
        .unwrap_or_else(|e| panic!("running {} {}: {e}", py.display(), script.display()));
    assert!(
        out.status.success(),
        "the independent reader rejected {}:\n{}{}",
        file.display(),
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout)
        .unwrap_or_else(|e| panic!("reader output {:?}: {e}", String::from_utf8_lossy(&out.stdout)))
}

#[test]
fn the_independent_python_reader_validates_every_message() {
    let (path, w) = reference();
    let out = run_python_reader(path);
    for (topic, n) in &w.summary.messages {
        assert_eq!(out["counts"][topic.as_str()].as_u64().unwrap_or(0), *n, "{topic}: {out}");
    }
    assert_eq!(out["messages"].as_u64(), Some(w.summary.messages_total));
    assert_eq!(out["session"]["rig_name"], "test-rig");
    assert_eq!(out["session"]["start_unix_ns"], START_NS.to_string());
    assert_eq!(out["schemas"]["/control/tick"], "cartlab.TickMsg");
}

// ---- measurements (release: `cargo test --release --test record_mcap -- --ignored --nocapture`) ----

/// Writes `CARTLAB_BENCH_TICKS` ticks (default 3.6 M: an hour at 1 kHz) as fast as the writer
/// takes them, then times `info` and a full tick decode. Prints bytes per tick and rates.
#[test]
#[ignore = "a long measurement; run in release"]
fn bench_long_recording() {
    let n: u64 = std::env::var("CARTLAB_BENCH_TICKS").ok().and_then(|v| v.parse().ok()).unwrap_or(3_600_000);
    let path = scratch("bench.mcap");
    let rec = Recorder::create(&path, &session(), 4096).unwrap();
    let tap = rec.tap();
    let base = base_report();
    let t0 = Instant::now();
    for k in 0..n {
        let t = tick(k % N_TICKS + (k / N_TICKS) * N_TICKS, &base);
        // Wait for room rather than drop: this measures the writer, not the queue.
        loop {
            let d = tap.dropped();
            tap.send(RecordMsg::Tick(t));
            if tap.dropped() == d {
                break;
            }
            std::thread::yield_now();
        }
        if k % 1000 == 999 {
            tap.send(RecordMsg::Stats(stats(k as f64 * 1e-3, k)));
        }
    }
    let s = rec.finish().unwrap();
    let write = t0.elapsed();
    eprintln!(
        "wrote {n} ticks in {write:?}: {:.0} ticks/s, {} bytes = {:.1} B/tick, {} chunks",
        n as f64 / write.as_secs_f64(),
        s.bytes,
        s.bytes as f64 / n as f64,
        s.chunks
    );
    let t0 = Instant::now();
    let rep = info(&path).unwrap();
    eprintln!("info: {:?} ({:?})", t0.elapsed(), rep.method);
    let t0 = Instant::now();
    let _ = info(&path).unwrap();
    eprintln!("info again: {:?}", t0.elapsed());
    assert_eq!(rep.topics.iter().find(|t| t.topic == "/control/tick").unwrap().messages, n);
    // A cut copy: the digests cover all but the tail.
    let cut = scratch("bench-cut.mcap");
    let bytes = std::fs::read(&path).unwrap();
    std::fs::write(&cut, &bytes[..bytes.len() * 9 / 10]).unwrap();
    drop(bytes);
    let t0 = Instant::now();
    let rep = info(&cut).unwrap();
    eprintln!("info on a 90 % cut: {:?} ({:?})", t0.elapsed(), rep.method);
    let _ = std::fs::remove_file(&cut);
    // Decoding every tick holds them all in memory: only on the shorter runs.
    if n <= 1_000_000 {
        let t0 = Instant::now();
        let r = read_recording(&path, &TopicFilter::only(&[Topic::Tick])).unwrap();
        eprintln!("read_recording(/control/tick): {:?} for {} ticks", t0.elapsed(), r.ticks.len());
    }
    let t0 = Instant::now();
    let r = read_recording(&path, &TopicFilter::none()).unwrap();
    eprintln!("read_recording(no topic): {:?}, complete {}", t0.elapsed(), r.recovery.complete);
    let _ = std::fs::remove_file(&path);
}
