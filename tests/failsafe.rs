//! Failsafe braking end to end (protocol 1.1, rigs/README.md "Failsafe braking"): a session
//! assembled from the shipped UDP rig file as `cartlab run` assembles it negotiates the
//! failsafe with the emulator; a link cut while the armed cart moves trips the bridge's
//! watchdog and the bridge stops the cart on its own, within 2 mm. The same cut with the
//! failsafe disabled lets the cart coast, which is what the failsafe is for.
//!
//! Real time, one session at a time (a lock), on loopback UDP.

// A test states what it expects with `expect`: its failure is the test's report (the crate forbids
// them outside tests, Cargo.toml `[lints]`).
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use std::net::{SocketAddr, UdpSocket};
use std::path::Path;
use std::sync::atomic::AtomicBool;
use std::sync::{Arc, Mutex};

use cartlab::bridge::emulator::{Emulator, EmulatorOptions, EmulatorReport, Faults, UdpPort, spawn};
use cartlab::engine::{RunSummary, Script};
use cartlab::rig::{LinkSpec, Rig};
use cartlab::session::{SessionConfig, run_headless};
use cartlab::vocab::EventKind;

static REAL_TIME: Mutex<()> = Mutex::new(());

/// A free loopback port: bound, read and released (the console binds it again at once).
fn free_port() -> SocketAddr {
    UdpSocket::bind("127.0.0.1:0").and_then(|s| s.local_addr()).expect("a free port")
}

/// An operator who keeps the rig armed from the start: an arm every 2 ms (a no-op while
/// armed; refused until the bridge's first samples), so the approach starts within a few ms.
fn keep_armed(to_s: f64) -> String {
    (0..(to_s / 0.002) as usize).map(|i| format!("[[step]]\nat = {:.3}\narm = true\n", i as f64 * 0.002)).collect()
}

/// One session against the emulator of simulated `case`, the link cut at plant time
/// `cut_s`. `failsafe`: the rig's `[failsafe]` as shipped, or disabled.
fn cut_session(case: usize, cut_s: f64, failsafe: bool) -> (RunSummary, EmulatorReport) {
    let _rt = REAL_TIME.lock().unwrap_or_else(|p| p.into_inner());
    let mut rig = Rig::load(&common::repo_path("rigs/ecp210-daq.toml")).expect("shipped rig");
    if !failsafe {
        rig.failsafe = None;
    }
    let emulator_sock = UdpSocket::bind("127.0.0.1:0").expect("bind");
    let console = free_port();
    rig.link =
        Some(LinkSpec::Udp { bind: console, peer: emulator_sock.local_addr().expect("addr"), sample_rate_hz: 1000 });
    let duration_s = cut_s + 0.6;
    let opts = EmulatorOptions {
        duration_s: Some(duration_s),
        faults: Faults { disconnect_after_s: Some(cut_s), ..Faults::default() },
        ..EmulatorOptions::default()
    };
    let emulator = Emulator::new(&Rig::sim_case(case).expect("case"), opts, false).expect("emulator");
    let profile = common::profile("robust-cbf-clf-qp.toml");
    let cfg = SessionConfig {
        duration_s: Some(duration_s + 0.2),
        script: Script::parse(Path::new("keep-armed.toml"), &keep_armed(cut_s)).expect("script"),
        ..SessionConfig::new(rig, profile, 1000.0)
    };
    let stop = Arc::new(AtomicBool::new(false));
    let bridge = spawn(emulator, Box::new(UdpPort::new(emulator_sock, console)), Arc::new(AtomicBool::new(false)));
    let (summary, _) = run_headless(&cfg, stop).expect("the session runs");
    let report = bridge.join().expect("emulator thread").expect("emulator ran");
    (summary, report)
}

/// [`cut_session`] with the failsafe, again (up to three times) when the emulator's own
/// thread overran and braked more than once: a stall of the host's thread that stands in for
/// the bridge's microcontroller starves its watchdog of commands before the cut, an extra
/// braking episode a real bridge would not see. Every other assertion holds on the run kept.
fn cut_session_unstalled(case: usize, cut_s: f64) -> (RunSummary, EmulatorReport) {
    let mut run = cut_session(case, cut_s, true);
    for _ in 1..3 {
        if run.1.overruns == 0 || run.1.failsafe_trips <= 1 {
            break;
        }
        eprintln!(
            "case {case}, cut at {cut_s:.3} s: the emulator overran ({} braking episodes), again",
            run.1.failsafe_trips
        );
        run = cut_session(case, cut_s, true);
    }
    run
}

#[test]
fn a_link_cut_mid_approach_is_braked_to_a_stop_within_2_mm_by_the_bridge() {
    common::realtime::judged_against_host(
        "a_link_cut_mid_approach_is_braked_to_a_stop_within_2_mm_by_the_bridge",
        || {
            let x_max = 0.01;
            let mut moving = 0;
            // Case 1 (the unloaded cart) moves fastest early in the approach, case 2 (loaded) is the
            // heaviest to stop.
            for (case, cut_s) in
                [(1, 0.01), (1, 0.015), (1, 0.02), (1, 0.03), (2, 0.01), (2, 0.015), (2, 0.02), (2, 0.03)]
            {
                let (summary, r) = cut_session_unstalled(case, cut_s);
                let v = r.v1_at_trip_m_s.expect("the bridge's watchdog tripped");
                let stop = r.stop_distance_m.expect("the cart stopped");
                let max_after = r.max_x1_after_trip_m.expect("followed after the trip");
                eprintln!(
                    "case {case}, cut at {cut_s:.3} s: trip at x1 {:.2} mm, v1 {v:.3} m/s; stop distance {:.2} mm, max x1 after {:.2} mm; braking episodes {}",
                    r.x1_at_trip_m.unwrap_or(f64::NAN) * 1e3,
                    stop * 1e3,
                    max_after * 1e3,
                    r.failsafe_trips
                );
                // The console asked for the failsafe and the bridge confirmed it before the cut.
                assert!(r.failsafe_configured, "{r:?}");
                let confirmed =
                    summary.events.iter().any(|e| e.kind == EventKind::Failsafe && e.message.contains("confirmed"));
                assert!(confirmed, "{:?}", summary.events);
                if v.abs() < 0.05 {
                    continue;
                }
                assert_eq!(r.failsafe_trips, 1, "one trip, one braking episode: {r:?}");
                moving += 1;
                assert!(stop <= 0.002, "cut at {cut_s} s, v1 {v:.3} m/s: stopped after {:.2} mm", stop * 1e3);
                assert!(
                    max_after <= x_max + 0.002,
                    "cut at {cut_s} s: x1 reached {:.2} mm after the trip",
                    max_after * 1e3
                );
            }
            assert!(moving >= 4, "only {moving} cuts found the cart moving at ≥ 0.05 m/s");
        },
    );
}

#[test]
fn without_the_failsafe_the_same_cut_lets_the_cart_coast() {
    common::realtime::judged_against_host("without_the_failsafe_the_same_cut_lets_the_cart_coast", || {
        let (summary, r) = cut_session(2, 0.025, false);
        let v = r.v1_at_trip_m_s.expect("tripped");
        eprintln!(
            "no failsafe, case 2, cut at 0.025 s: v1 {v:.3} m/s at the trip; stop distance {:?} mm; max x1 after {:.2} mm",
            r.stop_distance_m.map(|d| d * 1e3),
            r.max_x1_after_trip_m.unwrap_or(f64::NAN) * 1e3
        );
        assert!(!r.failsafe_configured && r.failsafe_trips == 0, "{r:?}");
        assert!(summary.events.iter().all(|e| e.kind != EventKind::Failsafe), "no failsafe was offered");
        assert!(v.abs() >= 0.05, "the cut found the cart moving ({v} m/s)");
        // A zero command is not a brake: the loaded cart goes on well past 2 mm (or is still moving).
        assert!(r.stop_distance_m.is_none_or(|d| d > 0.004), "{r:?}");
    });
}

/// A braking gain the one-period difference would make ring (b·T/m̃ ≥ 1, rigs/README.md
/// "Choosing b") refuses the session before any link is opened, naming the key and the limit.
#[test]
fn a_braking_gain_too_high_for_the_bridge_rate_refuses_the_session() {
    let mut rig = Rig::load(&common::repo_path("rigs/ecp210-daq.toml")).expect("shipped rig");
    rig.link = Some(LinkSpec::Udp { bind: free_port(), peer: free_port(), sample_rate_hz: 100 });
    if let Some(f) = &mut rig.failsafe {
        f.brake_gain_n_s_per_m = Some(500.0);
    }
    let cfg = SessionConfig::new(rig, common::profile("robust-cbf-clf-qp.toml"), 100.0);
    let err = cfg.build(None).err().expect("refused").to_string();
    assert!(err.contains("failsafe.brake_gain_n_s_per_m = 500") && err.contains("use at most 77"), "{err}");
}

/// A session armed throughout (the operator keeps asking) against an emulator that restarts at
/// `restart_s` with its link kept, then has its link cut at `cut_s`, at `rate_hz`.
fn restart_then_cut_session(rate_hz: u32, restart_s: f64, cut_s: f64) -> (RunSummary, EmulatorReport) {
    let _rt = REAL_TIME.lock().unwrap_or_else(|p| p.into_inner());
    let mut rig = Rig::load(&common::repo_path("rigs/ecp210-daq.toml")).expect("shipped rig");
    let emulator_sock = UdpSocket::bind("127.0.0.1:0").expect("bind");
    let console = free_port();
    rig.link =
        Some(LinkSpec::Udp { bind: console, peer: emulator_sock.local_addr().expect("addr"), sample_rate_hz: rate_hz });
    let duration_s = cut_s + 0.6;
    let opts = EmulatorOptions {
        sample_rate_hz: rate_hz,
        duration_s: Some(duration_s),
        faults: Faults { restart_after_s: Some(restart_s), disconnect_after_s: Some(cut_s), ..Faults::default() },
        ..EmulatorOptions::default()
    };
    let emulator = Emulator::new(&Rig::sim_case(2).expect("case"), opts, false).expect("emulator");
    let cfg = SessionConfig {
        duration_s: Some(duration_s + 0.2),
        script: Script::parse(Path::new("keep-armed.toml"), &keep_armed(cut_s)).expect("script"),
        ..SessionConfig::new(rig, common::profile("robust-cbf-clf-qp.toml"), f64::from(rate_hz))
    };
    let bridge = spawn(emulator, Box::new(UdpPort::new(emulator_sock, console)), Arc::new(AtomicBool::new(false)));
    let (summary, _) = run_headless(&cfg, Arc::new(AtomicBool::new(false))).expect("the session runs");
    let report = bridge.join().expect("emulator thread").expect("emulator ran");
    (summary, report)
}

#[test]
fn a_bridge_restart_while_armed_is_followed_by_a_new_failsafe_before_the_next_arm() {
    common::realtime::judged_against_host(
        "a_bridge_restart_while_armed_is_followed_by_a_new_failsafe_before_the_next_arm",
        || {
            // The finding: after a short restart under armed commands the console kept
            // `failsafe_ready`, never sent the Failsafe again and sent brake-flagged commands to a bridge
            // with no configuration; a later cut let the cart coast. Now, at 200 Hz and 1 kHz: the
            // restart clears the confirmation, the Failsafe goes again, arming waits for the new echo,
            // no brake flag reaches the unconfigured bridge, and the cut after it is braked.
            for rate in [1000, 200] {
                let (summary, r) = restart_then_cut_session(rate, 0.6, 1.4);
                let ev = &summary.events;
                let tag = format!("{rate} Hz");
                assert_eq!(r.restarts, 1, "{tag}: {r:?}");
                assert_eq!(r.brake_flags_unconfigured, 0, "{tag}: brake flags to a bridge without a Failsafe: {r:?}");
                let lost = ev
                    .iter()
                    .find(|e| e.kind == EventKind::Failsafe && e.message.contains("not confirmed, sent again"))
                    .unwrap_or_else(|| panic!("{tag}: the lost failsafe is said: {ev:?}"));
                let reconfirmed = ev
                    .iter()
                    .find(|e| {
                        e.kind == EventKind::Failsafe
                            && e.message.starts_with("failsafe braking confirmed")
                            && e.t_s > lost.t_s
                    })
                    .unwrap_or_else(|| panic!("{tag}: confirmed again after the restart: {ev:?}"));
                let rearmed = ev
                    .iter()
                    .find(|e| e.kind == EventKind::Armed && e.t_s > lost.t_s)
                    .unwrap_or_else(|| panic!("{tag}: re-armed after the restart: {ev:?}"));
                assert!(
                    rearmed.t_s >= reconfirmed.t_s,
                    "{tag}: re-armed at {} s before the new echo at {} s",
                    rearmed.t_s,
                    reconfirmed.t_s
                );
                // The cut after the restart trips the bridge, which holds its new configuration then
                // (the cart, resting against x_max, is stopped within the braking law's first step).
                assert!(r.failsafe_configured && r.watchdog_trips >= 1, "{tag}: {r:?}");
                assert!(r.stop_distance_m.is_some_and(|d| d <= 0.002), "{tag}: {r:?}");
            }
        },
    );
}
