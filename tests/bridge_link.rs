//! The bridges end to end: the console's engine on a real pseudo-terminal
//! (`serialport::TTYPort::pair`) and on loopback UDP, against the emulator playing the bridge
//! in front of the simulated plant of case 2 — closed-loop agreement with the in-process
//! simulator, fault counters against what was injected, the watchdogs on both sides after a
//! cut, a serial port that comes back, and datagrams from a stranger.
//!
//! These run in real time, one at a time (a lock), so that two loops do not share the two
//! cores of the CI machine.

// A test states what it expects with `expect`: its failure is the test's report (the crate forbids
// them outside tests, Cargo.toml `[lints]`).
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use common::bridge::{ARM_AT_0, keep_armed, link_profile, tolerant};

use std::net::{SocketAddr, UdpSocket};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::Receiver;
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::Duration;
use std::time::Instant;

use cartlab::bridge::backend::{BridgeBackend, BridgeExpectations};
use cartlab::bridge::emulator::{
    Emulator, EmulatorError, EmulatorOptions, EmulatorPort, EmulatorReport, Faults, PtyPort, UdpPort, spawn,
};
use cartlab::bridge::protocol::{Message, SampleMsg, encode_frame};
use cartlab::bridge::transport::{DatagramTransport, SerialLink, StreamTransport, Transport};
use cartlab::clock::{ManualClock, RealClock};
use cartlab::engine::{EngineOptions, LoopMode, RunSummary, Script};
use cartlab::rig::Rig;
use cartlab::session::sim_engine;
use cartlab::vocab::ChannelTap;
use cartlab::vocab::{EventKind, EventRecord, LinkHealth, RecordMsg, SafetyState, StatsRecord, TickRecord};
use serialport::{SerialPort, TTYPort};

static REAL_TIME: Mutex<()> = Mutex::new(());

fn one_at_a_time() -> std::sync::MutexGuard<'static, ()> {
    REAL_TIME.lock().unwrap_or_else(|p| p.into_inner())
}

fn repo(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(rel)
}

fn bridge_rig(file: &str) -> Rig {
    Rig::load(&repo(file)).unwrap_or_else(|e| panic!("{e}"))
}

fn opts(duration_s: f64, script: &str, mode: LoopMode) -> EngineOptions {
    EngineOptions {
        rate_hz: 1000.0,
        mode,
        duration_s: Some(duration_s),
        script: Script::parse(Path::new("test-script.toml"), script).expect("script"),
        realtime_priority: true,
    }
}

/// A pty pair whose slave the console has opened before the emulator sends anything, so the
/// console sees every frame the emulator writes.
struct PrePairedPty {
    master: Option<TTYPort>,
    /// Held so the pty lives as long as the test wants.
    _slave: TTYPort,
}

impl EmulatorPort for PrePairedPty {
    fn connect(&mut self) -> Result<Box<dyn Transport>, EmulatorError> {
        let m = self.master.take().ok_or_else(|| EmulatorError::Pty("connected once only".into()))?;
        Ok(Box::new(StreamTransport::new(m, "test pty")))
    }
    fn describe(&self) -> String {
        "test pty".into()
    }
}

type Running = JoinHandle<Result<EmulatorReport, EmulatorError>>;

/// A pty pair: the console's end opened like a serial port (before the emulator sends
/// anything), what starts `emu` on the other end, and a second handle on the master to hold
/// while the console drains: closing the last master hangs the pty up, and a hang-up discards
/// what the console had not read yet.
fn over_pty(emu: Emulator) -> (Box<dyn Transport>, impl FnOnce() -> Running, TTYPort) {
    let (master, slave) = TTYPort::pair().expect("pty pair");
    let hold = master.try_clone_native().expect("a second handle on the master");
    let path = PathBuf::from(slave.name().expect("slave name"));
    let console = SerialLink::open(&path, 921_600).expect("open the pty like a serial port");
    let port = PrePairedPty { master: Some(master), _slave: slave };
    (Box::new(console), move || spawn(emu, Box::new(port), Arc::new(AtomicBool::new(false))), hold)
}

/// Two loopback sockets, the console's bound first; also the console's address.
fn over_udp(emu: Emulator) -> (Box<dyn Transport>, impl FnOnce() -> Running, SocketAddr) {
    let console_sock = UdpSocket::bind("127.0.0.1:0").expect("bind");
    let bridge_sock = UdpSocket::bind("127.0.0.1:0").expect("bind");
    let (console_addr, bridge_addr) = (addr(&console_sock), addr(&bridge_sock));
    let console = DatagramTransport::new(console_sock, bridge_addr).expect("udp");
    let port = UdpPort::new(bridge_sock, console_addr);
    (Box::new(console), move || spawn(emu, Box::new(port), Arc::new(AtomicBool::new(false))), console_addr)
}

struct Console {
    summary: RunSummary,
    ticks: Vec<TickRecord>,
    events: Vec<EventRecord>,
    stats: Vec<StatsRecord>,
}

fn link(s: &RunSummary) -> LinkHealth {
    s.link.expect("a bridge backend reports its link")
}

/// Runs the console against the emulator `start_emulator` starts, until the emulator has
/// stopped (plus half a second, for the frames in flight), or `max_s` of console time.
fn run_console(
    rig: &Rig,
    transport: Box<dyn Transport>,
    start_emulator: impl FnOnce() -> Running,
    max_s: f64,
    script: &str,
) -> (Console, EmulatorReport) {
    let backend = BridgeBackend::new(transport, BridgeExpectations::of(rig, 1000));
    let profile = link_profile();
    let (mut engine, mut handle) = cartlab::session::assemble(
        Box::new(backend),
        Box::new(RealClock),
        rig,
        &profile,
        opts(max_s, script, LoopMode::RealTime),
    )
    .expect("engine");
    let stop = Arc::new(AtomicBool::new(false));
    engine.share_stop_flag(&mut handle, stop.clone());
    // The bridge starts sampling once the console is ready to answer (as when an operator
    // powers the bridge with the console running); the console has already opened its link.
    let emulator = start_emulator();
    let watcher = std::thread::spawn(move || {
        let report = emulator.join().expect("emulator thread").expect("emulator ran");
        // Time for the console to read what is still in flight, even on a loaded host.
        std::thread::sleep(Duration::from_millis(500));
        stop.store(true, Ordering::SeqCst);
        report
    });
    let (tap, rx, dropped) = ChannelTap::new(1 << 16);
    engine.add_tap(Box::new(tap));
    let summary = engine.run().expect("the engine runs");
    let report = watcher.join().expect("watcher");
    assert_eq!(dropped.load(Ordering::Relaxed), 0, "the test tap must see every tick");
    let (ticks, events, stats) = split(&rx);
    (Console { summary, ticks, events, stats }, report)
}

fn split(rx: &Receiver<RecordMsg>) -> (Vec<TickRecord>, Vec<EventRecord>, Vec<StatsRecord>) {
    let mut ticks = Vec::new();
    let mut events = Vec::new();
    let mut stats = Vec::new();
    for m in rx.try_iter() {
        match m {
            RecordMsg::Tick(t) => ticks.push(t),
            RecordMsg::Event(e) => events.push(e),
            RecordMsg::Stats(s) => stats.push(s),
            _ => {}
        }
    }
    (ticks, events, stats)
}

fn emulator(faults: Faults, duration_s: f64, serial: bool) -> Emulator {
    emulator_with_watchdog(faults, duration_s, serial, 3000)
}

fn emulator_with_watchdog(faults: Faults, duration_s: f64, serial: bool, watchdog_us: u32) -> Emulator {
    let case2 = Rig::sim_case(2).expect("case 2");
    let opts = EmulatorOptions { duration_s: Some(duration_s), faults, watchdog_us, ..EmulatorOptions::default() };
    Emulator::new(&case2, opts, serial).expect("emulator")
}

/// The in-process simulator's case 2 with the same controller, armed at 0: encoder counts of
/// cart 1 per 1 ms tick.
fn sim_counts(duration_s: f64) -> Vec<i32> {
    let rig = Rig::sim_case(2).expect("case 2");
    let profile = link_profile();
    let (mut engine, _h) =
        sim_engine(&rig, &profile, opts(duration_s, ARM_AT_0, LoopMode::LockStep), Box::new(ManualClock::default()))
            .expect("sim engine");
    let (tap, rx, _) = ChannelTap::new(1 << 16);
    engine.add_tap(Box::new(tap));
    engine.run().expect("sim runs");
    split(&rx).0.iter().map(|t| t.counts[0]).collect()
}

/// How a bridge run compares with the simulator, aligned on the first tick where the cart has
/// moved (it rests at 0 until the first armed command acts).
struct Agreement {
    /// Ticks compared.
    n: usize,
    /// Transient (first second): |Δcounts| against the simulator at the nearest time within
    /// ±`SLIP_TICKS` (a host that preempts a loop for a few ms shifts the trajectory in time;
    /// on the steep first rise 1 ms is ~7 counts): its 90th percentile and its largest.
    transient_p90: i64,
    transient_max: i64,
    /// Settled (after the first second): median, 99th percentile and largest |Δcounts| at
    /// the same time.
    settled_median: i64,
    settled_p99: i64,
    settled_max: i64,
}

const SLIP_TICKS: usize = 5;

fn agreement(bridge: &[TickRecord], sim: &[i32]) -> Agreement {
    // Aligned on the first tick that sees the cart move: before it, nothing has happened to
    // the plant, whatever the link did (a backlog of samples at start-up answered too late).
    let moved = |c: i32| c != 0;
    let first = bridge.iter().position(|t| moved(t.counts[0])).expect("the bridge run moved the cart");
    let sim_first = sim.iter().position(|&c| moved(c)).expect("the simulator moved the cart");
    let t0_us = bridge[first].sample_t_us - 1000 * sim_first as u64;
    let mut transient = Vec::new();
    let mut settled = Vec::new();
    for t in &bridge[first..] {
        let k = ((t.sample_t_us - t0_us) / 1000) as usize;
        if k >= sim.len() {
            break;
        }
        let c = i64::from(t.counts[0]);
        if k < 1000 {
            let near = sim[k.saturating_sub(SLIP_TICKS)..(k + SLIP_TICKS + 1).min(sim.len())]
                .iter()
                .map(|&s| (c - i64::from(s)).abs())
                .min()
                .unwrap_or(i64::MAX);
            transient.push(near);
        } else {
            settled.push((c - i64::from(sim[k])).abs());
        }
    }
    let n = 1000.min(bridge.len() - first) + settled.len();
    settled.sort_unstable();
    transient.sort_unstable();
    Agreement {
        n,
        transient_p90: transient.get(transient.len() * 90 / 100).copied().unwrap_or(i64::MAX),
        transient_max: transient.last().copied().unwrap_or(i64::MAX),
        settled_median: settled.get(settled.len() / 2).copied().unwrap_or(i64::MAX),
        settled_p99: settled.get(settled.len() * 99 / 100).copied().unwrap_or(i64::MAX),
        settled_max: settled.last().copied().unwrap_or(i64::MAX),
    }
}

fn x_max_counts(rig: &Rig) -> f64 {
    0.01 * rig.conv.counts_per_m[0]
}

/// One closed-loop run against the simulator's trajectory `sim`. What must hold on every run
/// whatever the host did is asserted here: the robust controller keeps the loaded cart below
/// x_max (case 2, spec §7), most of the run was compared, and the cart really moved. How closely
/// the two trajectories agree is returned as `Err(reason)` when it misses: that one is a
/// real-time comparison and a shared host's stall can spoil a run of it.
fn check_closed_loop(c: &Console, rig: &Rig, sim: &[i32], label: &str) -> Result<(), String> {
    let a = agreement(&c.ticks, sim);
    let max_counts = c.ticks.iter().map(|t| t.counts[0]).max().expect("ticks");
    let l = link(&c.summary);
    eprintln!(
        "{label}: {} ticks, {} compared; |Δcounts| transient p90 {} max {} (±{SLIP_TICKS} ms), settled median {} p99 {} max {}; \
         max x1 {max_counts} counts (x_max {:.0}); late samples {}, link rtt p50 {} µs p99 {} µs",
        c.ticks.len(),
        a.n,
        a.transient_p90,
        a.transient_max,
        a.settled_median,
        a.settled_p99,
        a.settled_max,
        x_max_counts(rig),
        l.late_samples,
        l.rtt_p50_us,
        l.rtt_p99_us
    );
    assert!(f64::from(max_counts) <= x_max_counts(rig), "{label}: x1 reached {max_counts} counts");
    assert!(a.n >= 9000, "{label}: only {} ticks compared", a.n);
    assert!(f64::from(max_counts) > 0.8 * x_max_counts(rig), "{label}: the cart did not move ({max_counts})");
    // The same trajectory within a few counts. The bridge's commands act a round trip
    // (~0.1 ms) after their sample instead of at once, and Coulomb friction makes where the
    // cart comes to rest depend on such details by a few counts (4.4 µm each).
    // A host stall on the steep rise costs ~7 counts a millisecond, hence a percentile: 90 %
    // of the first second within 10 counts (typical runs: 2–6).
    if a.transient_p90 > 10 {
        return Err(format!("{label}: transient |Δcounts| p90 {} (late samples {})", a.transient_p90, l.late_samples));
    }
    // Settled: a few counts, bar the odd host stall (29 counts once, on a fresh CI clone).
    if a.settled_median > 8 || a.settled_p99 > 15 || a.settled_max > 60 {
        return Err(format!(
            "{label}: settled |Δcounts| median {} p99 {} max {}",
            a.settled_median, a.settled_p99, a.settled_max
        ));
    }
    Ok(())
}

/// Runs `attempt` until one run agrees with the simulator, at most `CLOSED_LOOP_ATTEMPTS`
/// times, and returns that run. On the CI machine a run once reached transient p90 20 with 22
/// late samples (host preemption), where quiet runs give 2–6: a real-time comparison on a
/// shared host is judged on its best of three. A link that is wrong (a command answering the
/// wrong sample, a scaling error) misses on every run; the safety and coverage checks in
/// `check_closed_loop` hold on every run.
fn closed_loop_agrees(
    rig: &Rig,
    label: &str,
    mut attempt: impl FnMut() -> (Console, EmulatorReport),
) -> (Console, EmulatorReport) {
    let sim = sim_counts(10.0);
    let mut misses = Vec::new();
    for _ in 0..CLOSED_LOOP_ATTEMPTS {
        let (c, r) = attempt();
        match check_closed_loop(&c, rig, &sim, label) {
            Ok(()) => return (c, r),
            Err(why) => misses.push(why),
        }
    }
    panic!("no run of {CLOSED_LOOP_ATTEMPTS} agreed with the simulator: {misses:?}");
}

const CLOSED_LOOP_ATTEMPTS: usize = 3;

/// The operator arms at once, and again every 50 ms for half a second: on a loaded host the
/// bridge's first Sample can come after the console's watchdog has already tripped (an arm
/// then is refused, "no samples"), and the run would compare a cart that never moved. The
/// comparison aligns on the first tick that sees the cart move, so a later arm costs nothing.
static ARM_AT_START: std::sync::LazyLock<String> = std::sync::LazyLock::new(|| keep_armed(0.0, 0.5));

#[test]
fn serial_pty_closed_loop_matches_the_simulator() {
    let _rt = one_at_a_time();
    common::realtime::judged_against_host("serial_pty_closed_loop_matches_the_simulator", || {
        let rig = tolerant(bridge_rig("rigs/ecp210-serial.toml"));
        let (c, report) = closed_loop_agrees(&rig, "serial", || {
            let (console_link, emu, master) = over_pty(emulator_with_watchdog(Faults::default(), 10.6, true, 30_000));
            let run = run_console(&rig, console_link, emu, 60.0, &ARM_AT_START);
            drop(master);
            run
        });
        // Every Sample answered once, and the bridge applied them.
        assert_eq!(link(&c.summary).bad_frames(), 0);
        assert!(report.commands_applied >= 10_000, "{report:?}");
        assert!(report.rtt_count > 9000, "{report:?}");
    });
}

#[test]
fn udp_closed_loop_matches_the_simulator() {
    let _rt = one_at_a_time();
    common::realtime::judged_against_host("udp_closed_loop_matches_the_simulator", || {
        let rig = tolerant(bridge_rig("rigs/ecp210-daq.toml"));
        let (c, _) = closed_loop_agrees(&rig, "udp", || {
            let (udp, emu, _) = over_udp(emulator_with_watchdog(Faults::default(), 10.6, false, 30_000));
            run_console(&rig, udp, emu, 60.0, &ARM_AT_START)
        });
        assert_eq!(link(&c.summary).foreign_datagrams, 0);
    });
}

fn addr(s: &UdpSocket) -> SocketAddr {
    s.local_addr().expect("local addr")
}

const FAULTS: Faults = Faults {
    drop: 0.05,
    corrupt: 0.05,
    garbage: 0.05,
    delay_ms: 0.0,
    jitter_ms: 0.0,
    disconnect_after_s: None,
    reconnect_after_s: None,
    restart_after_s: None,
};

/// The console's counters against what the emulator injected: every corrupted frame and every
/// garbage run is exactly one bad frame; every Sample that arrived intact is used, or dropped
/// as early or stale; the gaps are drops and corruptions.
fn assert_faults_agree(c: &Console, r: &EmulatorReport, label: &str) {
    let l = link(&c.summary);
    eprintln!("{label}: console {l:?}\nemulator {r:?}");
    assert!(r.samples_dropped > 50 && r.samples_corrupted > 50 && r.garbage_runs > 50, "{label}: {r:?}");
    assert_eq!(r.tx_dropped, 0, "{label}: the console kept up with the line");
    assert_eq!(l.bad_frames(), r.samples_corrupted + r.other_corrupted + r.garbage_runs, "{label}: bad frames");
    assert_eq!(l.crc_errors + l.framing_errors + l.decode_errors + l.overlong, l.bad_frames());
    let intact = r.samples_sent - r.samples_corrupted;
    assert_eq!(l.samples + l.samples_before_hello + l.stale_samples, intact, "{label}: intact samples");
    // Gaps: every lost Sample between the first and the last one used.
    let lost = r.samples_dropped + r.samples_corrupted;
    assert!(
        l.missed_samples <= lost && l.missed_samples + 10 >= lost,
        "{label}: missed {} vs lost {lost}",
        l.missed_samples
    );
    // The loop kept running: a tick for every Sample used.
    assert_eq!(c.summary.ticks, l.samples, "{label}");
    assert!(c.ticks.len() as u64 == l.samples);
}

#[test]
fn serial_faults_are_counted_as_injected() {
    let _rt = one_at_a_time();
    common::realtime::judged_against_host("serial_faults_are_counted_as_injected", || {
        let rig = bridge_rig("rigs/ecp210-serial.toml");
        let (console_link, emu, _master) = over_pty(emulator(FAULTS, 3.0, true));
        let (c, r) = run_console(&rig, console_link, emu, 60.0, &ARM_AT_START);
        assert_faults_agree(&c, &r, "serial");
    });
}

#[test]
fn udp_faults_are_counted_as_injected_and_strangers_ignored() {
    let _rt = one_at_a_time();
    common::realtime::judged_against_host("udp_faults_are_counted_as_injected_and_strangers_ignored", || {
        let rig = bridge_rig("rigs/ecp210-daq.toml");
        let (udp, emu, console_addr) = over_udp(emulator(FAULTS, 3.0, false));
        // A third socket sends well-formed Samples with seqs of its own: all dropped, all counted.
        let stranger = std::thread::spawn(move || {
            let s = UdpSocket::bind("127.0.0.1:0").expect("bind");
            let mut frame = [0u8; 64];
            for i in 0..200u32 {
                let msg = Message::Sample(SampleMsg {
                    seq: 1_000_000 + i,
                    t_us: 0,
                    status: 0,
                    channels: 1,
                    counts: [5000, 0, 0],
                });
                let n = encode_frame(&msg, &mut frame).expect("encode");
                s.send_to(&frame[..n], console_addr).expect("send");
                std::thread::sleep(Duration::from_millis(5));
            }
        });
        let (c, r) = run_console(&rig, udp, emu, 60.0, &ARM_AT_START);
        stranger.join().expect("stranger");
        assert_eq!(link(&c.summary).foreign_datagrams, 200);
        assert!(c.ticks.iter().all(|t| t.sample_seq < 1_000_000), "a stranger's sample was used");
        assert_faults_agree(&c, &r, "udp");
    });
}

/// The console's watchdog trip after the cut at `cut_s` of plant (bridge) time, against the
/// last sample before it.
fn assert_zero_within_3_periods(c: &Console, cut_s: f64, label: &str) {
    let cut_us = (cut_s * 1e6) as u64;
    let last = c.ticks.iter().rev().find(|t| t.sample_t_us < cut_us).expect("ticks before the cut");
    let trip = c
        .events
        .iter()
        .find(|e| e.kind == EventKind::WatchdogTrip && e.t_s >= last.t_s)
        .unwrap_or_else(|| panic!("{label}: no watchdog trip after the cut: {:?}", c.events));
    let after_ms = (trip.t_s - last.t_s) * 1e3;
    eprintln!("{label}: watchdog {after_ms:.3} ms after the last sample (tick {})", last.tick);
    // The engine trips when the third period without a sample ends: never sooner. Later only
    // by the host's wake-up latency, which on a shared VM with heavy steal reaches a few ms
    // (measured 3.0 ms here when quiet, 5.0 ms under 46 % steal); the exact count of periods is
    // checked against a manual clock in tests/engine.rs.
    assert!((2.9..=10.0).contains(&after_ms), "{label}: zero command {after_ms:.3} ms after the last sample");
    // Nothing driven from then on, until samples come back.
    assert!(c.ticks.iter().filter(|t| t.t_s > trip.t_s && t.sample_t_us < cut_us).all(|t| t.dac == 0));
}

#[test]
fn udp_cut_zeroes_the_command_and_trips_both_watchdogs() {
    let _rt = one_at_a_time();
    common::realtime::judged_against_host("udp_cut_zeroes_the_command_and_trips_both_watchdogs", || {
        let rig = bridge_rig("rigs/ecp210-daq.toml");
        let faults = Faults { disconnect_after_s: Some(1.5), ..Faults::default() };
        let (udp, emu, _) = over_udp(emulator(faults, 2.5, false));
        let (c, r) = run_console(&rig, udp, emu, 60.0, &keep_armed(0.0, 3.0));
        assert_zero_within_3_periods(&c, 1.5, "udp");
        // Loop health keeps coming while the link is dead, with the samples that stopped.
        let last_tick_s = c.ticks.last().map_or(0.0, |t| t.t_s);
        let during = c.stats.iter().find(|s| s.t_s > last_tick_s + 0.1).expect("/loop/stats while the link is dead");
        assert_eq!(during.link.map(|l| l.samples), Some(c.ticks.len() as u64), "{during:?}");
        // The bridge's own watchdog: 3 ms without a Command after the cut at 1.5 s of plant time.
        let trip = r.last_trip_s.expect("the emulator's watchdog tripped");
        assert!((1.5..1.52).contains(&trip), "emulator watchdog at {trip} s: {r:?}");
        assert_eq!(r.disconnects, 1);
        assert!(c.summary.events.iter().any(|e| e.kind == EventKind::WatchdogTrip));
    });
}

#[test]
fn a_serial_port_that_comes_back_is_reopened() {
    let _rt = one_at_a_time();
    common::realtime::judged_against_host("a_serial_port_that_comes_back_is_reopened", || {
        let rig = bridge_rig("rigs/ecp210-serial.toml");
        let dir = std::env::temp_dir().join(format!("cartlab-reopen-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("dir");
        let link_path = dir.join("cart0");
        let faults = Faults { disconnect_after_s: Some(1.0), reconnect_after_s: Some(1.6), ..Faults::default() };
        let mut port = PtyPort::new(Some(link_path.clone()));
        // The console opens the symlink once the emulator has made it.
        let (tx, rx) = std::sync::mpsc::channel();
        port = port.on_path(move |p| {
            let _ = tx.send(p.to_path_buf());
        });
        // This bridge is up before the console: the console opens the path the emulator made.
        let running = spawn(emulator(faults, 3.5, true), Box::new(port), Arc::new(AtomicBool::new(false)));
        let emu = move || running;
        rx.recv_timeout(Duration::from_secs(5)).expect("the emulator made its pty");
        let console_link = SerialLink::open(&link_path, 921_600).expect("open the symlink");
        // Armed until the cut, and again once the port is back (whenever that is on a host that
        // makes the emulator slip: the console runs until the emulator has finished).
        let script = keep_armed(0.0, 0.9) + &keep_armed(2.3, 20.0);
        let (c, r) = run_console(&rig, Box::new(console_link), emu, 60.0, &script);
        let kinds: Vec<EventKind> = c.events.iter().map(|e| e.kind).collect();
        eprintln!("reopen: events {:?}\nlink {:?}\nemulator {r:?}", c.events, c.summary.link);
        assert_zero_within_3_periods(&c, 1.0, "serial cut");
        for k in [EventKind::LinkDown, EventKind::LinkUp] {
            assert!(kinds.contains(&k), "{k:?} missing: {kinds:?}");
        }
        let l = link(&c.summary);
        // Down at the cut and again when the emulator exits (the console outlives it by 0.5 s);
        // back once, after the cut.
        assert_eq!((l.disconnects, l.reconnects), (2, 1));
        // Samples again after the reconnect, and driving again once re-armed.
        let back = c.events.iter().find(|e| e.kind == EventKind::LinkUp).map(|e| e.t_s).expect("up");
        assert!(c.ticks.iter().filter(|t| t.t_s > back).count() > 100, "no samples after the reconnect");
        assert!(c.ticks.iter().any(|t| t.t_s > back && t.safety == SafetyState::Armed), "not re-armed");
        // While the link was down, nothing was driven.
        let down = c.events.iter().find(|e| e.kind == EventKind::LinkDown).map(|e| e.t_s).expect("down");
        assert!(c.summary.events.iter().any(|e| e.kind == EventKind::BridgeHello && e.t_s > down), "no Hello after");
        let up = c.events.iter().find(|e| e.kind == EventKind::LinkUp).map(|e| e.t_s).expect("up");
        assert!(c.ticks.iter().filter(|t| t.t_s > down && t.t_s < up).all(|t| t.dac == 0));
        let _ = std::fs::remove_dir_all(&dir);
    });
}

#[test]
fn a_bridge_session_through_the_binaries_records_its_link() {
    let _rt = one_at_a_time();
    common::realtime::judged_against_host("a_bridge_session_through_the_binaries_records_its_link", || {
        // `cartlab emulate` plays the bridge on a pty; `cartlab run` drives it through the rig file,
        // records, and the recording (with the link's health) reads back in Python.
        let dir = std::env::temp_dir().join(format!("cartlab-bridge-cli-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).expect("dir");
        let link = dir.join("cart0");
        let emulator = common::cartlab()
            .args(["emulate", "--pty", "--case", "2", "--duration", "4", "--json", "--link"])
            .arg(&link)
            .stdout(std::process::Stdio::piped())
            .spawn()
            .expect("emulate starts");
        let t0 = Instant::now();
        while !link.exists() {
            assert!(t0.elapsed() < Duration::from_secs(10), "the emulator made no pty link");
            std::thread::sleep(Duration::from_millis(20));
        }
        let rec = dir.join("bridge.mcap");
        let script = dir.join("arm.toml");
        std::fs::write(&script, "[[step]]\nat = 0.1\narm = true\n").expect("script");
        let out = common::cartlab()
            .args(["run", "--rig"])
            .arg(common::repo_path("rigs/ecp210-serial.toml"))
            .arg("--port")
            .arg(&link)
            .args(["--headless", "--duration", "2", "--json", "--script"])
            .arg(&script)
            .arg("--record")
            .arg(&rec)
            .output()
            .expect("run");
        let summary = common::json(&out);
        let emulated = emulator.wait_with_output().expect("emulator exits");
        assert!(emulated.status.success(), "emulator: {}", String::from_utf8_lossy(&emulated.stdout));
        assert_eq!(summary["mode"], "rig-paced");
        assert!(summary["backend"].as_str().is_some_and(|b| b.contains("cart0")), "{summary}");
        // 2 s at 1 kHz; a loaded host makes the emulator slip (its plant pauses with it), so the
        // count says the loop ran for real, not that it kept time.
        let samples = summary["link"]["samples"].as_u64().expect("link.samples");
        assert!(samples > 500, "{summary}");
        assert_eq!(summary["link"]["crc_errors"], 0);
        assert!(summary["link"]["pongs"].as_u64().is_some_and(|p| p > 5), "pings answered: {summary}");
        let report: serde_json::Value =
            serde_json::from_str(String::from_utf8_lossy(&emulated.stdout).lines().last().unwrap_or("{}"))
                .expect("the emulator's JSON report");
        // Every Sample the console used was answered: the bridge applied the Command, or dropped it
        // as not current when it came after the next Sample (a busy host).
        let answered =
            report["commands_applied"].as_u64().unwrap_or(0) + report["commands_stale"].as_u64().unwrap_or(0);
        assert!(answered >= samples, "{samples} samples, {answered} commands: {report}");
        assert!(report["commands_applied"].as_u64().is_some_and(|n| n > samples / 2), "{report}");

        let py = common::python();
        let check =
            Command::new(py).arg(common::repo_path("tests/support/read_mcap.py")).arg(&rec).output().expect("python");
        assert!(check.status.success(), "python reader: {}", String::from_utf8_lossy(&check.stderr));
        let info = common::json(&common::cartlab().arg("info").arg(&rec).arg("--json").output().expect("info"));
        assert!(info.to_string().contains("BridgeHello") || info.to_string().contains("bridge-hello"), "{info}");
        // The link's health at the end is in the recording, and `info` says it.
        let link = &info["last_stats"]["link"];
        assert!(link["samples"].as_u64().is_some_and(|n| n > 500), "{info}");
        assert_eq!(link["failsafe_ready"], true, "the emulator confirmed the shipped rig's failsafe: {link}");
        let text = common::cartlab().arg("info").arg(&rec).output().expect("info");
        let text = String::from_utf8_lossy(&text.stdout);
        assert!(
            text.contains("link: ") && text.contains("failsafe confirmed") && text.contains("backend serial "),
            "{text}"
        );
    });
}

/// CPU time stolen by the hypervisor over a run, in percent of all CPU time (`/proc/stat`).
fn steal_percent(before: &[u64], after: &[u64]) -> f64 {
    let d: Vec<u64> = before.iter().zip(after).map(|(a, b)| b.saturating_sub(*a)).collect();
    let total: u64 = d.iter().sum();
    if total == 0 { 0.0 } else { 100.0 * d.get(7).copied().unwrap_or(0) as f64 / total as f64 }
}

fn cpu_counters() -> Vec<u64> {
    std::fs::read_to_string("/proc/stat")
        .ok()
        .and_then(|s| s.lines().next().map(|l| l.split_whitespace().skip(1).filter_map(|v| v.parse().ok()).collect()))
        .unwrap_or_default()
}

/// A measurement, not a check: `cargo test --release --test bridge_link round_trip -- --ignored
/// --nocapture` prints the loop's round trip over a pty at 1 kHz (Sample written → its Command
/// read, at the emulator) for 30 s of the robust controller on case 2, with the host's steal.
#[test]
#[ignore = "measurement: run in release with --ignored --nocapture"]
fn round_trip_over_a_pty_at_1khz() {
    let _rt = one_at_a_time();
    let rig = bridge_rig("rigs/ecp210-serial.toml");
    let (console_link, emu, _master) = over_pty(emulator(Faults::default(), 30.0, true));
    let before = cpu_counters();
    let (c, r) = run_console(&rig, console_link, emu, 60.0, &ARM_AT_START);
    let steal = steal_percent(&before, &cpu_counters());
    let l = link(&c.summary);
    eprintln!(
        "pty 1 kHz, 30 s: loop round trip p50 {} µs p99 {} µs max {} µs ({} commands); console turnaround p50 \
         {:.0} µs p99 {:.0} µs; ping rtt p50 {} µs p99 {} µs; emulator overruns {}; late samples {}; steal {steal:.1} %",
        r.rtt_p50_us,
        r.rtt_p99_us,
        r.rtt_max_us,
        r.rtt_count,
        c.summary.step_p50_us,
        c.summary.step_p99_us,
        l.rtt_p50_us,
        l.rtt_p99_us,
        r.overruns,
        l.late_samples
    );
}
