//! The backend contract (`src/backend.rs`), checked once for every implementor: after
//! `start`, a sample and an armed command, `stop` leaves the motor undriven — the simulator
//! (with and without its one-tick compute delay) and the bridge backend over a real
//! pseudo-terminal and over loopback UDP, read on the wire by the peer's own transport.

// A test states what it expects with `expect`: its failure is the test's report (the crate forbids
// them outside tests, Cargo.toml `[lints]`).
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::net::UdpSocket;
use std::time::{Duration, Instant};

use cartlab::backend::{Actuator, Backend, BackendPacing, Command, SampleSource};
use cartlab::bridge::backend::{BridgeBackend, BridgeExpectations};
use cartlab::bridge::protocol::{HelloMsg, Message, SampleMsg};
use cartlab::bridge::transport::{DatagramTransport, StreamTransport, Transport};
use cartlab::rig::Rig;
use cartlab::sim::SimBackend;
use serialport::TTYPort;

/// Drives `backend` like the engine does for `ticks` ticks (armed, `dac`), then stops it.
/// Returns the seq of the last sample answered.
fn drive_then_stop(backend: &mut dyn Backend, ticks: usize, dac: i32) -> u32 {
    backend.start().expect("start");
    let mut last = None;
    for _ in 0..ticks {
        let deadline = Instant::now() + Duration::from_millis(500);
        let s = backend.recv(deadline).expect("recv").expect("a sample");
        backend.send(&Command { seq: s.seq, dac, armed: true, brake: false }).expect("send");
        last = Some(s.seq);
    }
    let last = last.expect("drove at least one tick");
    backend.stop(last, true).expect("stop");
    last
}

#[test]
fn the_simulator_is_undriven_after_stop_with_or_without_its_compute_delay() {
    for delay in [0, 1] {
        let mut rig = Rig::sim_case(1).expect("case 1");
        rig.sim.as_mut().expect("simulated").compute_delay_ticks = delay;
        let mut sim = SimBackend::new(&rig, 1000.0, "SIM contract").expect("sim");
        assert_eq!(sim.pacing(), BackendPacing::Host);
        drive_then_stop(&mut sim, 5, 3000);
        assert_eq!(sim.sim().applied_dac(), 0, "compute delay {delay}: the motor is still driven after stop");
        // And it was driven before: the check above can fail.
        let mut sim = SimBackend::new(&rig, 1000.0, "SIM contract").expect("sim");
        sim.start().expect("start");
        for _ in 0..3 {
            let s = sim.recv(Instant::now()).expect("recv").expect("sample");
            sim.send(&Command { seq: s.seq, dac: 3000, armed: true, brake: false }).expect("send");
        }
        assert_eq!(sim.sim().applied_dac(), 3000);
    }
}

const EXPECT: BridgeExpectations = BridgeExpectations {
    channels: 1,
    dac_bits: 16,
    sample_rate_hz: 1000,
    watchdog_periods: 3,
    m_per_count: 1e-5,
    failsafe: None,
    failsafe_required: true,
};

/// The bridge's side: a Hello and `n` Samples, queued on the link before the console reads.
fn play_bridge(peer: &mut dyn Transport, n: u32) {
    let hello =
        Message::Hello(HelloMsg { bridge_id: 7, sample_rate_hz: 1000, channels: 1, dac_bits: 16, watchdog_us: 3000 });
    peer.send(&hello).expect("hello");
    for seq in 0..n {
        let s = SampleMsg {
            seq: 100 + seq,
            t_us: u64::from(seq) * 1000,
            status: 0,
            channels: 1,
            counts: [seq as i32, 0, 0],
        };
        peer.send(&Message::Sample(s)).expect("sample");
    }
}

/// Every Command the console sent, until the link has been quiet for 100 ms.
fn commands_until_quiet(peer: &mut dyn Transport) -> Vec<Command> {
    let mut out = Vec::new();
    loop {
        match peer.recv(Instant::now() + Duration::from_millis(100)).expect("peer recv") {
            Some(Ok(Message::Command(c))) => out.push(Command::from(c)),
            Some(_) => {}
            None => return out,
        }
    }
}

fn check_bridge(console: Box<dyn Transport>, mut peer: Box<dyn Transport>) {
    let mut backend = BridgeBackend::new(console, EXPECT);
    assert_eq!(backend.pacing(), BackendPacing::Rig);
    play_bridge(peer.as_mut(), 4);
    let last = drive_then_stop(&mut backend, 4, 2500);
    let commands = commands_until_quiet(peer.as_mut());
    assert_eq!(commands.len(), 5, "four answers and the stop: {commands:?}");
    assert!(commands[..4].iter().all(|c| c.armed && c.dac == 2500), "driven first: {commands:?}");
    let stop = commands.last().expect("the stop command");
    // A bridge that has not confirmed a Failsafe (this one sent none) gets no brake flag.
    assert_eq!(*stop, Command::zero(last), "the last thing on the wire is the zero command");
}

#[test]
fn the_serial_bridge_backend_is_undriven_after_stop() {
    let (a, b) = TTYPort::pair().expect("pty pair");
    check_bridge(Box::new(StreamTransport::new(a, "console")), Box::new(StreamTransport::new(b, "bridge")));
}

#[test]
fn the_udp_bridge_backend_is_undriven_after_stop() {
    let console = UdpSocket::bind("127.0.0.1:0").expect("bind");
    let bridge = UdpSocket::bind("127.0.0.1:0").expect("bind");
    let (ca, ba) = (console.local_addr().expect("addr"), bridge.local_addr().expect("addr"));
    check_bridge(
        Box::new(DatagramTransport::new(console, ba).expect("console transport")),
        Box::new(DatagramTransport::new(bridge, ca).expect("bridge transport")),
    );
}
