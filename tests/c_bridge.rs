//! The reference bridge in portable C (`rigs/bridge/`), written from rigs/README.md's "Bridge
//! wire protocol" alone, against the console: compiled here with the system C compiler, run as
//! a subprocess in front of its simulated cart (case 2's numbers), over a pty and over loopback
//! UDP. Closed loop under the robust controller, fault counters against the C bridge's own
//! report, the console's stale-seq zero Command reaching the DAC, and failsafe braking driven
//! by a raw console built from the document's tables.
//!
//! These run in real time, one at a time (a lock), so that two loops do not share the two cores
//! of the CI machine. A missing C compiler is a failure, not a skip.

// A test states what it expects with `expect`: its failure is the test's report (the crate forbids
// them outside tests, Cargo.toml `[lints]`).
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use std::io::{BufRead, BufReader, Read};
use std::net::{SocketAddr, UdpSocket};
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdout, Command, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::Receiver;
use std::sync::{Arc, Mutex, OnceLock};
use std::time::{Duration, Instant};

use cartlab::bridge::backend::{BridgeBackend, BridgeExpectations};
use cartlab::bridge::transport::{DatagramTransport, SerialLink, Transport};
use cartlab::clock::RealClock;
use cartlab::engine::{EngineOptions, LoopMode, RunSummary, Script};
use cartlab::rig::Rig;
use cartlab::vocab::{ChannelTap, LinkHealth, RecordMsg, TickRecord};
use common::bridge::{ARM_AT_0, keep_armed, link_profile, tolerant};
use common::repo_path as repo;
use serde_json::Value;

static REAL_TIME: Mutex<()> = Mutex::new(());

fn one_at_a_time() -> std::sync::MutexGuard<'static, ()> {
    REAL_TIME.lock().unwrap_or_else(|p| p.into_inner())
}

// ---- building the C bridge ----------------------------------------------------------------

const CFLAGS: &[&str] = &["-std=c99", "-Wall", "-Wextra", "-Werror", "-O2"];

/// Compiles `sources` (in rigs/bridge/) into `out` with `cc` and the flags the README gives.
fn cc(sources: &[&str], out: &Path) {
    let dir = repo("rigs/bridge");
    let mut cmd = Command::new("cc");
    cmd.args(CFLAGS).arg("-o").arg(out);
    for s in sources {
        cmd.arg(dir.join(s));
    }
    cmd.arg("-lm");
    let output = match cmd.output() {
        Ok(o) => o,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => panic!(
            "the C bridge tests need a C compiler: `cc` was not found on PATH (install gcc or clang, \
             e.g. `apt-get install gcc`); these tests fail rather than skip without one"
        ),
        Err(e) => panic!("cannot run `cc`: {e}"),
    };
    assert!(
        output.status.success(),
        "cc {} failed (warnings are errors):\n{}{}",
        sources.join(" "),
        String::from_utf8_lossy(&output.stdout),
        String::from_utf8_lossy(&output.stderr)
    );
}

fn build_dir() -> PathBuf {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("c_bridge");
    std::fs::create_dir_all(&dir).expect("build dir");
    dir
}

/// The POSIX bridge, compiled once per test run.
fn bridge_exe() -> &'static Path {
    static EXE: OnceLock<PathBuf> = OnceLock::new();
    EXE.get_or_init(|| {
        let out = build_dir().join(format!("cartlab_bridge-{}", std::process::id()));
        cc(&["posix_main.c", "cartlab_bridge.c"], &out);
        out
    })
}

/// A running C bridge: its first stdout line (where it listens) and the rest.
struct CBridge {
    child: Child,
    stdout: BufReader<ChildStdout>,
    first_line: String,
}

impl CBridge {
    fn spawn(args: &[String]) -> CBridge {
        let mut child = Command::new(bridge_exe())
            .args(args)
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .spawn()
            .expect("the C bridge starts");
        let mut stdout = BufReader::new(child.stdout.take().expect("stdout"));
        let mut first_line = String::new();
        stdout.read_line(&mut first_line).expect("the bridge's first line");
        assert!(!first_line.is_empty(), "the C bridge printed nothing ({args:?})");
        CBridge { child, stdout, first_line: first_line.trim().to_string() }
    }

    /// The pty's slave path, from `pty /dev/pts/N`.
    fn pty_path(&self) -> PathBuf {
        let p = self.first_line.strip_prefix("pty ").unwrap_or_else(|| panic!("not a pty line: {}", self.first_line));
        PathBuf::from(p)
    }

    /// Waits (at most `max`) for the bridge to exit by itself, and returns its JSON report.
    fn report(mut self, max: Duration) -> Value {
        let t0 = Instant::now();
        let status = loop {
            if let Some(s) = self.child.try_wait().expect("wait") {
                break s;
            }
            if t0.elapsed() > max {
                let _ = self.child.kill();
                panic!("the C bridge did not exit within {max:?}");
            }
            std::thread::sleep(Duration::from_millis(10));
        };
        let mut rest = String::new();
        self.stdout.read_to_string(&mut rest).expect("the bridge's stdout");
        assert!(status.success(), "the C bridge exited with {status}: {rest}");
        let last = rest.lines().rev().find(|l| !l.trim().is_empty()).unwrap_or("");
        serde_json::from_str(last).unwrap_or_else(|e| panic!("the bridge's JSON report: {e}: {rest}"))
    }
}

impl Drop for CBridge {
    fn drop(&mut self) {
        // Only a bridge a failed test left running: `report` has reaped the others.
        if let Ok(None) = self.child.try_wait() {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}

fn u(v: &Value, key: &str) -> u64 {
    v[key].as_u64().unwrap_or_else(|| panic!("`{key}` missing from the bridge's report: {v}"))
}

fn f(v: &Value, key: &str) -> f64 {
    v[key].as_f64().unwrap_or_else(|| panic!("`{key}` missing from the bridge's report: {v}"))
}

fn args(list: &[&str]) -> Vec<String> {
    list.iter().map(|s| s.to_string()).collect()
}

/// A free loopback port (bound, then released for the bridge to bind).
fn free_udp_port() -> SocketAddr {
    UdpSocket::bind("127.0.0.1:0").expect("bind").local_addr().expect("addr")
}

// ---- the console side, as tests/bridge_link.rs drives it ------------------------------------

fn bridge_rig(file: &str) -> Rig {
    Rig::load(&repo(file)).unwrap_or_else(|e| panic!("{e}"))
}

fn opts(duration_s: f64, script: &str) -> EngineOptions {
    EngineOptions {
        rate_hz: 1000.0,
        mode: LoopMode::RealTime,
        duration_s: Some(duration_s),
        script: Script::parse(Path::new("test-script.toml"), script).expect("script"),
        realtime_priority: true,
    }
}

struct Console {
    summary: RunSummary,
    ticks: Vec<TickRecord>,
}

fn link(s: &RunSummary) -> LinkHealth {
    s.link.expect("a bridge backend reports its link")
}

/// A counter of `LinkHealth` that may not exist yet (read through its serialisation).
fn link_field(l: &LinkHealth, key: &str) -> Option<u64> {
    serde_json::to_value(l).ok().and_then(|v| v.get(key).and_then(Value::as_u64))
}

/// Runs the console until the bridge has exited (plus a little, for frames in flight), or
/// `max_s` of console time; returns the console's run and the bridge's report.
fn run_console(
    rig: &Rig,
    transport: Box<dyn Transport>,
    bridge: CBridge,
    max_s: f64,
    script: &str,
) -> (Console, Value) {
    let backend = BridgeBackend::new(transport, BridgeExpectations::of(rig, 1000));
    let profile = link_profile();
    let (mut engine, mut handle) =
        cartlab::session::assemble(Box::new(backend), Box::new(RealClock), rig, &profile, opts(max_s, script))
            .expect("engine");
    let stop = Arc::new(AtomicBool::new(false));
    engine.share_stop_flag(&mut handle, stop.clone());
    let watcher = std::thread::spawn(move || {
        let report = bridge.report(Duration::from_secs_f64(max_s + 30.0));
        std::thread::sleep(Duration::from_millis(300));
        stop.store(true, Ordering::SeqCst);
        report
    });
    let (tap, rx, dropped) = ChannelTap::new(1 << 16);
    engine.add_tap(Box::new(tap));
    let summary = engine.run().expect("the engine runs");
    let report = watcher.join().expect("watcher");
    assert_eq!(dropped.load(Ordering::Relaxed), 0, "the test tap must see every tick");
    (Console { summary, ticks: ticks(&rx) }, report)
}

fn ticks(rx: &Receiver<RecordMsg>) -> Vec<TickRecord> {
    rx.try_iter()
        .filter_map(|m| match m {
            RecordMsg::Tick(t) => Some(t),
            _ => None,
        })
        .collect()
}

/// The C bridge on a pty, waiting for the console's first bytes; the console's end opened
/// like a serial port (which flushes) before it starts.
fn over_pty(extra: &[&str]) -> (Box<dyn Transport>, CBridge) {
    let mut a = args(&["--pty", "--start-on-rx", "--linger", "0.5"]);
    a.extend(args(extra));
    let bridge = CBridge::spawn(&a);
    let console = SerialLink::open(&bridge.pty_path(), 921_600).expect("open the pty like a serial port");
    (Box::new(console), bridge)
}

/// The C bridge on loopback UDP, bound before the console starts.
fn over_udp(extra: &[&str]) -> (Box<dyn Transport>, CBridge) {
    let console_sock = UdpSocket::bind("127.0.0.1:0").expect("bind");
    let console_addr = console_sock.local_addr().expect("addr");
    let bridge_addr = free_udp_port();
    let mut a = args(&["--udp", &bridge_addr.to_string(), "--peer", &console_addr.to_string(), "--start-on-rx"]);
    a.extend(args(extra));
    let bridge = CBridge::spawn(&a);
    assert!(bridge.first_line.starts_with("udp "), "{}", bridge.first_line);
    (Box::new(DatagramTransport::new(console_sock, bridge_addr).expect("udp")), bridge)
}

fn x_max_counts(rig: &Rig) -> f64 {
    0.01 * rig.conv.counts_per_m[0]
}

// ---- the tests ------------------------------------------------------------------------------

#[test]
fn the_c_core_reproduces_the_documents_worked_examples() {
    let exe = build_dir().join(format!("selftest-{}", std::process::id()));
    cc(&["selftest.c", "cartlab_bridge.c"], &exe);
    let out = Command::new(&exe).output().expect("selftest runs");
    assert!(
        out.status.success(),
        "selftest: {}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    // And the POSIX port builds warning-free.
    assert!(bridge_exe().exists());
}

/// The robust controller through the C bridge: x1 below x_max, the cart really moved, every
/// Sample decoded and answered, no bad frame either way.
fn check_closed_loop(c: &Console, r: &Value, rig: &Rig, label: &str) {
    let l = link(&c.summary);
    let max_counts = c.ticks.iter().map(|t| t.counts[0]).max().expect("ticks");
    eprintln!(
        "{label}: {} ticks, max x1 {max_counts} counts (x_max {:.0}); bridge: true max x1 {:.6} m, \
         {} commands applied, {} stale, rtt_last {} µs, overruns {}; console {l:?}",
        c.ticks.len(),
        x_max_counts(rig),
        f(r, "max_x1_m"),
        u(r, "commands_applied"),
        u(r, "commands_stale"),
        u(r, "rtt_last_us"),
        u(r, "overruns"),
    );
    assert!(f64::from(max_counts) <= x_max_counts(rig), "{label}: x1 reached {max_counts} counts");
    assert!(f64::from(max_counts) > 0.8 * x_max_counts(rig), "{label}: the cart did not move ({max_counts})");
    // The bridge's own (true, continuous) position: within a count of x_max.
    assert!(f(r, "max_x1_m") <= 0.01 + 1.0 / rig.conv.counts_per_m[0], "{label}: true x1 {}", f(r, "max_x1_m"));
    // Long enough to be a closed loop: at least 2 s of the bridge's 5 s at 1 kHz. On a late host
    // the bridge's own timer overruns and it sends fewer (it latches the missed periods), and
    // every one it sent is accounted for exactly below; 4000 failed runs whose host's 1 ms
    // sleep was late by 5–20 ms at p99 in every attempt.
    assert!(l.samples >= 2000, "{label}: only {} samples used (bridge overruns {})", l.samples, u(r, "overruns"));
    assert_eq!(c.summary.ticks, l.samples, "{label}: a tick for every Sample used");
    // No bad frames, either way.
    assert_eq!(l.bad_frames(), 0, "{label}: {l:?}");
    assert_eq!(u(r, "bad_frames_received"), 0, "{label}: {r}");
    assert_eq!(u(r, "tx_dropped"), 0, "{label}: {r}");
    // Every Sample the bridge sent reached the console and was decoded: used, or dropped for
    // want of the Hello at connect.
    assert_eq!(l.samples + l.samples_before_hello + l.stale_samples, u(r, "samples_sent"), "{label}: {l:?} {r}");
    // Every Sample used was answered: the bridge received a Command for each (and the zero
    // Commands besides), and applied all but the few that came after the next-but-one Sample.
    assert!(u(r, "commands_received") >= l.samples, "{label}: {} samples, {r}", l.samples);
    assert!(u(r, "commands_applied") as f64 >= 0.95 * l.samples as f64, "{label}: {r}");
    assert!(u(r, "armed_applied") as f64 >= 0.9 * l.samples as f64, "{label}: driven armed: {r}");
}

#[test]
fn pty_closed_loop_keeps_x1_below_x_max() {
    let _rt = one_at_a_time();
    common::realtime::judged_against_host("pty_closed_loop_keeps_x1_below_x_max", || {
        let rig = tolerant(bridge_rig("rigs/ecp210-serial.toml"));
        let (console, bridge) = over_pty(&["--duration", "5", "--watchdog-us", "40000"]);
        let (c, r) = run_console(&rig, console, bridge, 30.0, ARM_AT_0);
        check_closed_loop(&c, &r, &rig, "pty");
    });
}

#[test]
fn udp_closed_loop_keeps_x1_below_x_max() {
    let _rt = one_at_a_time();
    common::realtime::judged_against_host("udp_closed_loop_keeps_x1_below_x_max", || {
        let rig = tolerant(bridge_rig("rigs/ecp210-daq.toml"));
        let (console, bridge) = over_udp(&["--duration", "5", "--watchdog-us", "40000"]);
        let (c, r) = run_console(&rig, console, bridge, 30.0, ARM_AT_0);
        check_closed_loop(&c, &r, &rig, "udp");
        assert_eq!(link(&c.summary).foreign_datagrams, 0);
        assert_eq!(u(&r, "foreign_datagrams"), 0);
    });
}

const FAULTS: &[&str] = &["--drop", "0.05", "--corrupt", "0.05", "--garbage", "0.05", "--duplicate", "0.05"];

/// The console's counters against what the C bridge injected.
fn assert_faults_agree(c: &Console, r: &Value, label: &str) {
    let l = link(&c.summary);
    let dup_field = link_field(&l, "duplicate_samples");
    eprintln!("{label}: console {l:?} (duplicate_samples {dup_field:?})\nbridge {r}");
    let (dropped, corrupted, garbage, dups) =
        (u(r, "samples_dropped"), u(r, "samples_corrupted"), u(r, "garbage_runs"), u(r, "duplicates_sent"));
    assert!(dropped > 50 && corrupted > 50 && garbage > 50 && dups > 50, "{label}: {r}");
    assert_eq!(u(r, "tx_dropped"), 0, "{label}: the console kept up with the line");
    // Every corrupted frame (Samples, and the odd Hello, Pong or Error) and every junk run is
    // exactly one bad frame.
    assert_eq!(l.bad_frames(), corrupted + u(r, "other_corrupted") + garbage, "{label}: bad frames");
    // Nothing went wrong the other way.
    assert_eq!(u(r, "bad_frames_received"), 0, "{label}");
    // Every intact Sample that arrived, duplicates included, is used or dropped once, and counted.
    let intact = u(r, "samples_sent") - corrupted + dups;
    let repeats = l.stale_samples + dup_field.unwrap_or(0);
    assert_eq!(l.samples + l.samples_before_hello + repeats, intact, "{label}: intact samples");
    // Each duplicate sent is one counted (bar those that came before the Hello, or right after a
    // repeated Hello, which restarts the count).
    assert!(repeats <= dups && repeats + 10 >= dups, "{label}: {repeats} repeats counted, {dups} sent");
    // Gaps: every lost Sample between the first and the last one used.
    let lost = dropped + corrupted;
    assert!(
        l.missed_samples <= lost && l.missed_samples + 10 >= lost,
        "{label}: missed {} vs lost {lost}",
        l.missed_samples
    );
    assert_eq!(c.summary.ticks, l.samples, "{label}");
}

#[test]
fn pty_faults_are_counted_as_injected() {
    let _rt = one_at_a_time();
    common::realtime::judged_against_host("pty_faults_are_counted_as_injected", || {
        let rig = bridge_rig("rigs/ecp210-serial.toml");
        let mut extra = vec!["--duration", "3", "--seed", "7"];
        extra.extend_from_slice(FAULTS);
        let (console, bridge) = over_pty(&extra);
        let (c, r) = run_console(&rig, console, bridge, 30.0, ARM_AT_0);
        assert_faults_agree(&c, &r, "pty");
    });
}

#[test]
fn udp_faults_are_counted_as_injected() {
    let _rt = one_at_a_time();
    common::realtime::judged_against_host("udp_faults_are_counted_as_injected", || {
        let rig = bridge_rig("rigs/ecp210-daq.toml");
        let mut extra = vec!["--duration", "3", "--seed", "11"];
        extra.extend_from_slice(FAULTS);
        let (console, bridge) = over_udp(&extra);
        let (c, r) = run_console(&rig, console, bridge, 30.0, ARM_AT_0);
        assert_faults_agree(&c, &r, "udp");
    });
}

/// The bridge stops sending Samples for 200 ms (one way: it still receives). The console's
/// watchdog trips after 3 + 1.5 periods and sends its zero Command, whose seq (the last Sample
/// the console accepted) is by then several Samples behind the bridge's latest: the bridge must
/// apply it at once anyway. Its own watchdog (50 ms here) would otherwise be what zeroes the
/// DAC, 50 ms later, and the zero Commands that come once a period keep it from tripping.
#[test]
fn the_consoles_stale_seq_zero_command_is_applied_at_once() {
    let _rt = one_at_a_time();
    common::realtime::judged_against_host("the_consoles_stale_seq_zero_command_is_applied_at_once", || {
        let rig = bridge_rig("rigs/ecp210-daq.toml");
        let (console, bridge) =
            over_udp(&["--duration", "2", "--watchdog-us", "50000", "--mute-after", "1.0", "--mute-for", "0.2"]);
        let (c, r) = run_console(&rig, console, bridge, 30.0, &keep_armed(0.0, 0.96));
        eprintln!("mute: console {:?}\nbridge {r}", link(&c.summary));
        // 0.2 s of 1 kHz, or what a late host's bridge timer managed of it: enough to leave the
        // console's zero Commands stale by several Samples (asserted below).
        assert!(u(&r, "samples_muted") >= 50, "{r}");
        let after_us =
            r["mute_first_unarmed_after_us"].as_u64().unwrap_or_else(|| panic!("no unarmed Command applied: {r}"));
        let behind = u(&r, "mute_first_unarmed_seq_behind");
        // 4.5 periods and the host's latency; far below the bridge's 50 ms watchdog.
        assert!((3000..=20_000).contains(&after_us), "zero Command applied {after_us} µs into the mute: {r}");
        assert!(behind >= 3, "the zero Command was {behind} Samples behind: not a stale-seq test: {r}");
        assert!(r["mute_first_trip_after_us"].is_null(), "the bridge's watchdog tripped during the mute: {r}");
        // One a period while no Sample came, every one applied.
        assert!(u(&r, "unarmed_stale_seq_applied") >= 100, "{r}");
    });
}

// ---- a raw console, from the document's tables -----------------------------------------------

/// COBS, written from rigs/README.md's "COBS" (frames here are under 254 bytes).
fn cobs_encode(src: &[u8]) -> Vec<u8> {
    let mut out = vec![0u8];
    let mut code_at = 0;
    for &b in src {
        if b == 0 {
            out[code_at] = (out.len() - code_at) as u8;
            code_at = out.len();
            out.push(0);
        } else {
            out.push(b);
        }
    }
    out[code_at] = (out.len() - code_at) as u8;
    out
}

fn cobs_decode(src: &[u8]) -> Option<Vec<u8>> {
    let mut out = Vec::new();
    let mut at = 0;
    while at < src.len() {
        let code = src[at] as usize;
        if code == 0 || at + code > src.len() {
            return None;
        }
        out.extend_from_slice(&src[at + 1..at + code]);
        at += code;
        if code != 0xFF && at < src.len() {
            out.push(0);
        }
    }
    Some(out)
}

fn frame(payload: &[u8]) -> Vec<u8> {
    let mut d = payload.to_vec();
    d.extend_from_slice(&crc32fast::hash(payload).to_le_bytes());
    let mut f = cobs_encode(&d);
    f.push(0);
    f
}

fn unframe(datagram: &[u8]) -> Option<Vec<u8>> {
    let (&last, run) = datagram.split_last()?;
    if last != 0 || run.contains(&0) {
        return None;
    }
    let d = cobs_decode(run)?;
    if d.len() < 4 {
        return None;
    }
    let (p, crc) = d.split_at(d.len() - 4);
    (crc32fast::hash(p).to_le_bytes() == crc).then(|| p.to_vec())
}

const ST_WATCHDOG: u8 = 0x04;
const ST_ARMED: u8 = 0x08;
const ST_FAILSAFE_READY: u8 = 0x10;
const ST_BRAKING: u8 = 0x20;

#[derive(Debug, Clone, Copy)]
struct RawSample {
    seq: u32,
    t_us: u64,
    status: u8,
    count: i32,
}

#[derive(Debug, Clone)]
enum Raw {
    Hello { rate: u32, channels: u8, dac_bits: u8, watchdog_us: u32 },
    Sample(RawSample),
    Pong { nonce: u32 },
    Error { code: u16, detail: u32 },
    FailsafeAck([u8; 16]),
}

fn le32(p: &[u8]) -> u32 {
    u32::from_le_bytes(p[..4].try_into().expect("4 bytes"))
}

fn parse(p: &[u8]) -> Raw {
    assert_eq!(p.get(1), Some(&1), "version 1: {p:02X?}");
    match (p[0], p.len()) {
        (0x01, 16) => Raw::Hello { rate: le32(&p[6..]), channels: p[10], dac_bits: p[11], watchdog_us: le32(&p[12..]) },
        (0x02, 20) => Raw::Sample(RawSample {
            seq: le32(&p[2..]),
            t_us: u64::from_le_bytes(p[6..14].try_into().expect("8 bytes")),
            status: p[14],
            count: le32(&p[16..]) as i32,
        }),
        (0x05, 22) => Raw::Pong { nonce: le32(&p[2..]) },
        (0x06, 8) => Raw::Error { code: u16::from_le_bytes([p[2], p[3]]), detail: le32(&p[4..]) },
        (0x08, 18) => Raw::FailsafeAck(p[2..18].try_into().expect("16 bytes")),
        _ => panic!("not a message a bridge sends: {p:02X?}"),
    }
}

fn command(seq: u32, dac: i32, flags: u8) -> Vec<u8> {
    let mut p = vec![0x03, 0x01];
    p.extend_from_slice(&seq.to_le_bytes());
    p.extend_from_slice(&dac.to_le_bytes());
    p.push(flags);
    p
}

fn ping(nonce: u32) -> Vec<u8> {
    let mut p = vec![0x04, 0x01];
    p.extend_from_slice(&nonce.to_le_bytes());
    p.extend_from_slice(&0u64.to_le_bytes());
    p
}

fn failsafe(gain_q16: i32, limit_dac: u32, v_stop: u32, max_us: u32) -> Vec<u8> {
    let mut p = vec![0x07, 0x01];
    for v in [gain_q16 as u32, limit_dac, v_stop, max_us] {
        p.extend_from_slice(&v.to_le_bytes());
    }
    p
}

/// A console in a few lines: UDP to a C bridge it started, every message received logged.
struct RawConsole {
    sock: UdpSocket,
    bridge_addr: SocketAddr,
    bridge: Option<CBridge>,
    latest: Option<RawSample>,
    log: Vec<Raw>,
}

impl RawConsole {
    fn start(extra: &[&str]) -> RawConsole {
        let sock = UdpSocket::bind("127.0.0.1:0").expect("bind");
        sock.set_read_timeout(Some(Duration::from_millis(2))).expect("timeout");
        let bridge_addr = free_udp_port();
        let me = sock.local_addr().expect("addr").to_string();
        let mut a = args(&["--udp", &bridge_addr.to_string(), "--peer", &me, "--start-on-rx"]);
        a.extend(args(extra));
        let bridge = CBridge::spawn(&a);
        RawConsole { sock, bridge_addr, bridge: Some(bridge), latest: None, log: Vec::new() }
    }

    fn send(&self, payload: &[u8]) {
        self.sock.send_to(&frame(payload), self.bridge_addr).expect("send");
    }

    /// The next message, if one comes within the socket's timeout.
    fn recv(&mut self) -> Option<Raw> {
        let mut buf = [0u8; 64];
        let (n, from) = self.sock.recv_from(&mut buf).ok()?;
        assert_eq!(from, self.bridge_addr);
        let p = unframe(&buf[..n]).unwrap_or_else(|| panic!("a bad frame from the bridge: {:02X?}", &buf[..n]));
        let m = parse(&p);
        if let Raw::Sample(s) = &m {
            self.latest = Some(*s);
        }
        self.log.push(m.clone());
        Some(m)
    }

    fn next_sample(&mut self) -> RawSample {
        let t0 = Instant::now();
        loop {
            if let Some(Raw::Sample(s)) = self.recv() {
                return s;
            }
            assert!(t0.elapsed() < Duration::from_secs(2), "no Sample from the bridge");
        }
    }

    /// Messages of any kind for `d`, returned.
    fn collect(&mut self, d: Duration) -> Vec<Raw> {
        let t0 = Instant::now();
        let mut out = Vec::new();
        while t0.elapsed() < d {
            if let Some(m) = self.recv() {
                out.push(m);
            }
        }
        out
    }

    fn report(&mut self) -> Value {
        self.bridge.take().expect("bridge").report(Duration::from_secs(20))
    }
}

fn samples(ms: &[Raw]) -> Vec<RawSample> {
    ms.iter()
        .filter_map(|m| match m {
            Raw::Sample(s) => Some(*s),
            _ => None,
        })
        .collect()
}

/// The sequence rules as a firmware writer reads them: an armed Command acts only if current,
/// a stale one is dropped, an unarmed one acts whatever its seq (the next Sample says 'not
/// armed'); layout errors and messages meant for the console are refused.
#[test]
fn sequence_rules_armed_stale_dropped_unarmed_always_applied() {
    let _rt = one_at_a_time();
    let mut c = RawConsole::start(&["--duration", "1.5", "--watchdog-us", "200000"]);
    c.send(&ping(42));
    let first = c.collect(Duration::from_millis(30));
    assert!(matches!(first.first(), Some(Raw::Hello { .. })), "a Hello first, at start-up: {first:?}");
    assert!(first.iter().any(|m| matches!(m, Raw::Pong { nonce: 42 })), "{first:?}");
    assert!(
        first.iter().any(|m| matches!(m, Raw::Hello { rate: 1000, channels: 1, dac_bits: 16, watchdog_us: 200_000 })),
        "{first:?}"
    );
    // Armed, current: applied (bit 3 from the next Sample on), and driving +x.
    let s = c.next_sample();
    c.send(&command(s.seq, 1500, 0x01));
    let mut armed_seen = false;
    for _ in 0..100 {
        let s = c.next_sample();
        armed_seen |= s.status & ST_ARMED != 0;
        c.send(&command(s.seq, 1500, 0x01));
    }
    assert!(armed_seen, "an applied armed Command sets bit 3");
    let before = c.latest.expect("samples").count;
    assert!(before > 50, "1500 codes (2.5 N) for 0.1 s moved the cart only {before} counts");
    // Armed, 5 behind: dropped; the cart keeps being pushed +x (a −30000 code would reverse it).
    let latest = c.latest.expect("samples").seq;
    c.send(&command(latest.wrapping_sub(5), -30_000, 0x01));
    // Brake and armed both set: a layout error. A Pong: meant for the console.
    c.send(&command(latest, -30_000, 0x03));
    let mut pong = vec![0x05, 0x01];
    pong.extend_from_slice(&[0u8; 20]);
    c.send(&pong);
    let during = c.collect(Duration::from_millis(20));
    let ss = samples(&during);
    assert!(ss.iter().all(|s| s.status & ST_ARMED != 0), "a stale or malformed Command disarmed: {ss:?}");
    assert!(ss.last().expect("samples").count >= before, "a stale armed Command acted: {ss:?}");
    assert!(
        during.iter().any(|m| matches!(m, Raw::Error { code: 2, detail: 0x0105 })),
        "Error 0x0002 for a Pong: {during:?}"
    );
    // Unarmed, 50 behind: applied at once. Within two Samples (one may have left before it
    // arrived) bit 3 is clear, and stays clear.
    let latest = c.latest.expect("samples").seq;
    c.send(&command(latest.wrapping_sub(50), 3000, 0x00));
    let after = samples(&c.collect(Duration::from_millis(50)));
    assert!(after.len() >= 30, "{after:?}");
    let first_clear = after.iter().position(|s| s.status & ST_ARMED == 0);
    assert!(
        first_clear.is_some_and(|i| i <= 1),
        "an unarmed Command with an old seq was not applied at once: {after:?}"
    );
    assert!(after[first_clear.unwrap_or(0)..].iter().all(|s| s.status & ST_ARMED == 0), "{after:?}");
    // Seqs +1 per Sample.
    let all = samples(&c.log);
    assert!(all.windows(2).all(|w| w[1].seq == w[0].seq.wrapping_add(1)), "seq gaps on loopback");
    assert!(all.windows(2).all(|w| w[1].t_us > w[0].t_us));
    let r = c.report();
    eprintln!("sequence rules: bridge {r}");
    // 102 armed Commands: the one 5 behind is dropped; of the 101 answers, a loaded host can
    // make a few arrive after the next-but-one Sample, and those are dropped too.
    assert!(u(&r, "commands_stale") >= 1, "{r}");
    assert_eq!(u(&r, "armed_applied") + u(&r, "commands_stale"), 102, "{r}");
    assert!(u(&r, "armed_applied") >= 50, "{r}");
    assert_eq!(u(&r, "bad_frames_received"), 1, "{r}");
    assert_eq!(u(&r, "unexpected_received"), 1, "{r}");
    assert_eq!(u(&r, "unarmed_stale_seq_applied"), 1, "{r}");
    assert!(u(&r, "max_unarmed_seq_behind") >= 50, "{r}");
    // Silent after the unarmed Command: the watchdog trips 200 ms after it, not before.
    assert_eq!(u(&r, "watchdog_trips"), 1, "{r}");
    assert!(f(&r, "t_trip_s") > 0.3, "{r}");
}

/// rigs/README.md's "What the console sends", for the ECP-210 rigs, b = 385 N·s/m, 50 N,
/// v_stop 0.005 m/s, brake_max 0.5 s.
fn ecp210_failsafe() -> (i32, u32, u32, u32) {
    let rig = bridge_rig("rigs/ecp210-daq.toml");
    // DAC codes per N (16 bits over ±10 V, 5.5 N/V) and counts per m, both signs +1.
    let codes_per_n = rig.conv.dac_counts_per_volt() / rig.conv.n_per_volt;
    let counts_per_m = rig.conv.counts_per_m[0];
    let gain = (385.0 * codes_per_n / counts_per_m * 65536.0).round() as i32;
    let limit = (50.0 * codes_per_n).round() as u32;
    let v_stop = (0.005 * counts_per_m).round() as u32;
    (gain, limit, v_stop, 500_000)
}

/// Drives the cart armed at +8 N until it moves at 0.1 m/s (from the counts over 10 ms), answers
/// that Sample with a cruise force, and returns it.
fn push_to_speed(c: &mut RawConsole, counts_per_m: f64) -> RawSample {
    let code = 4766; // 8 N: 8 / 5.5 V × 3276.8 codes/V
    let mut hist: Vec<RawSample> = Vec::new();
    loop {
        let s = c.next_sample();
        hist.push(s);
        let v = hist.len().checked_sub(11).map_or(0.0, |i| {
            let a = hist[i];
            f64::from(s.count - a.count) / counts_per_m / ((s.t_us - a.t_us) as f64 * 1e-6)
        });
        if v >= 0.1 {
            // Cruise: 0.5 N (damping and Coulomb friction at 0.1 m/s), held until the trip.
            c.send(&command(s.seq, 298, 0x01));
            return s;
        }
        c.send(&command(s.seq, code, 0x01));
        assert!(hist.len() < 1000, "the cart never reached 0.1 m/s: {:?}", hist.last());
    }
}

/// Marks the attempt late (`common::realtime::host_was_late`) when the timing around the
/// first braking Sample of `ss` is the host's, not the bridge's: Samples more than 1.5 periods
/// apart (the law's velocity is a count difference times the nominal rate, so two latched close
/// together after a late wake-up read as a slow cart and end the braking early), or a cart
/// that reached the braking 30 % faster than the 0.1 m/s it was pushed to (this test's thread
/// read the Samples late and kept pushing).
fn overruns_around_braking(ss: &[RawSample], counts_per_m: f64) {
    let Some(p) = ss.iter().position(|s| s.status & ST_BRAKING != 0) else { return };
    let mut gaps: Vec<u64> = ss.windows(2).map(|w| w[1].t_us - w[0].t_us).collect();
    gaps.sort_unstable();
    let period_us = gaps.get(gaps.len() / 2).copied().unwrap_or(1000).max(1);
    let around = &ss[p.saturating_sub(12)..(p + 20).min(ss.len())];
    if around.windows(2).any(|w| (w[1].t_us - w[0].t_us) * 2 > period_us * 3) {
        common::realtime::host_was_late("the bridge's Samples around the braking came more than 1.5 periods apart");
    }
    if let (Some(a), Some(b)) = (p.checked_sub(11).map(|i| ss[i]), p.checked_sub(1).map(|i| ss[i])) {
        let v = f64::from(b.count - a.count) / counts_per_m / ((b.t_us - a.t_us).max(1) as f64 * 1e-6);
        if v > 0.13 {
            common::realtime::host_was_late(&format!("the cart reached the braking at {v:.3} m/s, pushed for 0.1"));
        }
    }
}

/// Braking over a span of Samples that follows `before`: the Sample before bit 5 rose (the
/// count where braking began, to within a Sample) and the first one after it fell.
fn braking_span(before: RawSample, ss: &[RawSample]) -> (RawSample, RawSample) {
    let rise = ss.iter().position(|s| s.status & ST_BRAKING != 0).unwrap_or_else(|| panic!("no braking: {ss:?}"));
    let fall = ss[rise..].iter().position(|s| s.status & ST_BRAKING == 0).map(|i| i + rise);
    let fall = fall.unwrap_or_else(|| panic!("braking never ended: {:?}", &ss[rise..]));
    (if rise == 0 { before } else { ss[rise - 1] }, ss[fall])
}

/// Failsafe braking (protocol 1.1) from the document: refused fields answered with Error
/// 0x0006; a good Failsafe echoed and bit 4 set; a cart pushed to 0.1 m/s stops within 2 mm
/// after the console goes silent (the watchdog trips, bit 2, braking bit 5), where at 0 V it
/// would coast ~28 mm; re-arming clears the trip, and a brake Command brakes too.
#[test]
fn failsafe_brakes_the_cart_within_2_mm_after_a_trip() {
    let _rt = one_at_a_time();
    common::realtime::judged_against_host("failsafe_brakes_the_cart_within_2_mm_after_a_trip", || {
        let cpm = bridge_rig("rigs/ecp210-daq.toml").conv.counts_per_m[0];
        let (gain, limit, v_stop, max_us) = ecp210_failsafe();
        eprintln!("failsafe: gain_q16 {gain}, limit {limit} codes, v_stop {v_stop} counts/s, brake_max {max_us} µs");
        // A 20 ms watchdog: a stall of this test's thread (a loaded host) must not trip it mid-push.
        let mut c = RawConsole::start(&["--duration", "2.5", "--watchdog-us", "20000"]);
        c.send(&ping(1));
        let s = c.next_sample();
        assert_eq!(s.status & (ST_FAILSAFE_READY | ST_BRAKING), 0, "bits 4 and 5 before any Failsafe");
        // Fields it cannot honour: the offset of the first, and no FailsafeAck.
        c.send(&failsafe(0, limit, v_stop, max_us));
        c.send(&failsafe(gain, 40_000, v_stop, max_us));
        c.send(&failsafe(gain, limit, v_stop, 0));
        let refused = c.collect(Duration::from_millis(20));
        for offset in [2, 6, 14] {
            assert!(
                refused.iter().any(|m| matches!(m, Raw::Error { code: 6, detail } if *detail == offset)),
                "no Error 0x0006 at offset {offset}: {refused:?}"
            );
        }
        assert!(!refused.iter().any(|m| matches!(m, Raw::FailsafeAck(_))), "{refused:?}");
        assert!(samples(&refused).iter().all(|s| s.status & ST_FAILSAFE_READY == 0), "bit 4 after a refused Failsafe");
        // The good one: echoed field for field, and bit 4 from then on.
        let fs = failsafe(gain, limit, v_stop, max_us);
        c.send(&fs);
        let acked = c.collect(Duration::from_millis(20));
        let ack = acked.iter().find_map(|m| match m {
            Raw::FailsafeAck(a) => Some(*a),
            _ => None,
        });
        assert_eq!(ack.map(|a| a.to_vec()), Some(fs[2..].to_vec()), "FailsafeAck echo: {acked:?}");
        assert!(samples(&acked).last().is_some_and(|s| s.status & ST_FAILSAFE_READY != 0), "{acked:?}");

        // 1. A trip: pushed to 0.1 m/s, then silence.
        let last = push_to_speed(&mut c, cpm);
        let after = samples(&c.collect(Duration::from_millis(700)));
        let trip = after.iter().position(|s| s.status & ST_WATCHDOG != 0).expect("the watchdog tripped");
        assert!(
            after[trip..]
                .iter()
                .all(|s| s.status & (ST_WATCHDOG | ST_FAILSAFE_READY) == ST_WATCHDOG | ST_FAILSAFE_READY)
        );
        assert!(after.iter().all(|s| s.status & ST_ARMED == 0 || s.seq <= after[trip].seq));
        // The trip 20 ms after the last Command (sampled: within a period or two of it, more on a
        // loaded host).
        let trip_after_us = after[trip].t_us - last.t_us;
        assert!((20_000..=25_000).contains(&trip_after_us), "tripped {trip_after_us} µs after the last Command");
        let (rise, fall) = braking_span(last, &after);
        overruns_around_braking(&after, cpm);
        let stop_counts = after.last().expect("samples").count - rise.count;
        eprintln!(
            "trip: braking from {} counts to {} at the fall ({} Samples), {} at rest; stop {:.3} mm",
            rise.count,
            fall.count,
            fall.seq - rise.seq,
            after.last().expect("samples").count,
            f64::from(stop_counts) / cpm * 1e3
        );
        assert!(stop_counts > 0 && f64::from(stop_counts) <= 0.002 * cpm, "stopped in {stop_counts} counts");
        let tail = &after[after.len() - 50..];
        assert!(tail.iter().all(|s| s.count == tail[0].count), "the cart is at rest after braking");

        // 2. Re-armed (which clears the trip), pushed again, then a brake Command.
        let s = c.next_sample();
        c.send(&command(s.seq, 0, 0x01));
        let s = c.next_sample();
        let s = if s.status & ST_WATCHDOG != 0 { c.next_sample() } else { s };
        assert_eq!(s.status & (ST_WATCHDOG | ST_ARMED), ST_ARMED, "an armed Command clears the trip: {s:?}");
        let last = push_to_speed(&mut c, cpm);
        c.send(&command(last.seq, 0, 0x02));
        // Unarmed Commands keep the watchdog from tripping; they do not end braking.
        let mut ss = Vec::new();
        let t0 = Instant::now();
        while t0.elapsed() < Duration::from_millis(400) {
            let s = c.next_sample();
            ss.push(s);
            c.send(&command(s.seq, 0, 0x00));
        }
        assert!(ss.iter().all(|s| s.status & ST_WATCHDOG == 0), "the watchdog tripped under unarmed Commands");
        let (rise, _) = braking_span(last, &ss);
        overruns_around_braking(&ss, cpm);
        let stop_counts = ss.last().expect("samples").count - rise.count;
        eprintln!("brake Command: stop {:.3} mm", f64::from(stop_counts) / cpm * 1e3);
        assert!(stop_counts > 0 && f64::from(stop_counts) <= 0.002 * cpm, "stopped in {stop_counts} counts");

        let r = c.report();
        eprintln!("failsafe: bridge {r}");
        assert_eq!(r["failsafe_configured"], true);
        assert_eq!(u(&r, "failsafes_refused"), 3);
        // The episodes: the trip, the brake Command, and (the raw console falling silent at the
        // end) one more trip, with the cart at rest, which ends at its first sampling instant.
        let eps = r["braking_episodes"].as_array().unwrap_or_else(|| panic!("no braking episodes: {r}"));
        for start in ["watchdog", "brake-command"] {
            let ep = eps
                .iter()
                .find(|e| e["start"] == start && f(e, "v1_m_per_s") >= 0.05)
                .unwrap_or_else(|| panic!("no {start} braking from ≥ 0.05 m/s: {r}"));
            assert_eq!(ep["end"], "v-stop", "{ep}");
            let stop = f(ep, "stop_distance_m");
            assert!(stop > 0.0 && stop <= 0.002, "stop distance {stop} m: {ep}");
            assert!(f(ep, "duration_s") < 0.5, "{ep}");
        }
        // Any other episode (the trip when this console falls silent at the end, with the cart at
        // rest; a host stall mid-push, ended by the next armed Command) stopped within 2 mm too.
        for ep in eps {
            assert!(f(ep, "stop_distance_m").abs() <= 0.002, "{ep}");
        }
        assert_eq!(u(&r, "failsafe_trips"), eps.len() as u64, "{r}");
        // The trips: at start-up (no Command yet; nothing held, so 0 V), the push, the end.
        assert!(u(&r, "watchdog_trips") >= 2, "{r}");
        assert!(f(&r, "max_stop_distance_m") <= 0.002, "{r}");
    });
}

// ---- the console as `cartlab run` assembles it, against the C bridge ------------------------

/// A session built from the shipped UDP rig file as `cartlab run` builds it (the failsafe from
/// the rig's defaults and the profile's mass), against the C bridge started with `extra`; an
/// arm every 2 ms until armed. Returns the console's summary and the bridge's report.
fn session_against_c_bridge(console_s: f64, extra: &[&str]) -> (RunSummary, Value) {
    use cartlab::rig::LinkSpec;
    use cartlab::session::{SessionConfig, run_headless};
    let _rt = one_at_a_time();
    let bridge_addr = free_udp_port();
    let console_addr = free_udp_port();
    let mut rig = bridge_rig("rigs/ecp210-daq.toml");
    rig.link = Some(LinkSpec::Udp { bind: console_addr, peer: bridge_addr, sample_rate_hz: 1000 });
    let mut a = args(&["--udp", &bridge_addr.to_string(), "--peer", &console_addr.to_string(), "--start-on-rx"]);
    a.extend(args(extra));
    let bridge = CBridge::spawn(&a);
    let arm: String = (0..50).map(|i| format!("[[step]]\nat = {:.3}\narm = true\n", f64::from(i) * 0.002)).collect();
    let cfg = SessionConfig {
        duration_s: Some(console_s),
        script: Script::parse(Path::new("arm.toml"), &arm).expect("script"),
        ..SessionConfig::new(rig, cartlab::config::Profile::embedded_default().expect("profile"), 1000.0)
    };
    let (summary, _) = run_headless(&cfg, Arc::new(AtomicBool::new(false))).expect("the session runs");
    let report = bridge.report(Duration::from_secs(10));
    (summary, report)
}

fn confirmed(summary: &RunSummary) -> bool {
    summary.events.iter().any(|e| e.kind == cartlab::vocab::EventKind::Failsafe && e.message.contains("confirmed"))
}

/// Protocol 1.1 between the console and a bridge written from the document: the console's
/// Failsafe is confirmed, and when the link is cut mid-approach the C bridge's watchdog trips
/// and it brakes the cart to a stop within 2 mm, on its own.
#[test]
fn the_console_negotiates_the_failsafe_and_the_c_bridge_brakes_a_cut_link() {
    common::realtime::judged_against_host(
        "the_console_negotiates_the_failsafe_and_the_c_bridge_brakes_a_cut_link",
        || {
            let (summary, r) = session_against_c_bridge(0.6, &["--duration", "0.5", "--disconnect-after", "0.03"]);
            eprintln!("C bridge after a cut: {r}");
            assert!(confirmed(&summary), "{:?}", summary.events);
            assert_eq!(r["failsafe_configured"], Value::Bool(true), "{r}");
            assert_eq!(r["failsafe"]["brake_gain_q16"].as_i64(), Some(66_330), "the shipped rig's gain: {r}");
            let episodes = r["braking_episodes"].as_array().expect("episodes");
            let trip = episodes.iter().find(|e| e["start"] == "watchdog").expect("braking at the watchdog trip");
            let v = trip["v1_m_per_s"].as_f64().expect("v");
            let stop = trip["stop_distance_m"].as_f64().expect("stop distance");
            assert!(v >= 0.04, "the cut found the cart moving: {v} m/s");
            assert!(stop <= 0.002, "stopped within {stop} m");
        },
    );
}

/// The session ends while the cart moves armed: the console's last command carries the brake
/// flag, and the C bridge brakes on it (rigs/README.md, "Sequence numbers": the first unarmed
/// command after armed ones).
#[test]
fn the_console_ends_an_armed_session_with_a_brake_command_the_c_bridge_applies() {
    common::realtime::judged_against_host(
        "the_console_ends_an_armed_session_with_a_brake_command_the_c_bridge_applies",
        || {
            let (summary, r) = session_against_c_bridge(0.035, &["--duration", "0.6"]);
            assert!(confirmed(&summary), "{:?}", summary.events);
            let episodes = r["braking_episodes"].as_array().expect("episodes");
            let on_command = episodes.iter().find(|e| e["start"] == "brake-command");
            assert!(on_command.is_some(), "no braking on the console's stop: {r}");
            let stop = on_command.and_then(|e| e["stop_distance_m"].as_f64()).expect("stop distance");
            assert!(stop <= 0.002, "stopped within {stop} m: {r}");
        },
    );
}
