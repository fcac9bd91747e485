//! The console's side of the bridge protocol (rigs/README.md, "Bridge wire protocol") as an
//! engine [`Backend`]: the bridge paces the loop, each accepted Sample is answered by exactly
//! one Command, Samples count only after a matching Hello, stale and duplicate Samples are
//! dropped, and the link's health is counted — frames, gaps, late samples, the bridge's own
//! Error reports, and the link's round trip from Ping/Pong.

use std::collections::VecDeque;
use std::time::{Duration, Instant};

use hdrhistogram::Histogram;

use super::protocol::{CodecError, HelloMsg, Message, PingMsg, SeqTracker, error_code, msg_type};
use super::transport::{Transport, TransportError};
use crate::backend::{Actuator, Backend, BackendPacing, Diagnostics, LinkError, SampleSource};
use crate::clock::{Clock, RealClock};
use crate::rig::Rig;
use crate::vocab::{Command, EventKind, LinkHealth, Sample};

/// What the console expects of the bridge, from its rig file.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BridgeExpectations {
    pub channels: u8,
    pub dac_bits: u8,
    pub sample_rate_hz: u32,
}

impl BridgeExpectations {
    pub fn of(rig: &Rig, sample_rate_hz: u32) -> Self {
        Self { channels: rig.conv.channels as u8, dac_bits: rig.conv.dac_bits as u8, sample_rate_hz }
    }

    /// Why this Hello's samples cannot be used, if they cannot.
    fn mismatch(&self, h: &HelloMsg) -> Option<String> {
        if h.channels != self.channels {
            return Some(format!("{} encoder channels; the rig file has {}", h.channels, self.channels));
        }
        if h.dac_bits != self.dac_bits {
            return Some(format!("a {}-bit DAC; the rig file has {} bits", h.dac_bits, self.dac_bits));
        }
        if h.sample_rate_hz != self.sample_rate_hz {
            return Some(format!("samples at {} Hz; the rig file says {} Hz", h.sample_rate_hz, self.sample_rate_hz));
        }
        None
    }
}

/// How often the link's round trip is probed.
const PING_INTERVAL: Duration = Duration::from_millis(100);

/// A serial or UDP bridge as an engine backend.
pub struct BridgeBackend {
    link: Box<dyn Transport>,
    /// Arrival times, the Ping schedule and the round trip are read from it.
    clock: Box<dyn Clock>,
    expect: BridgeExpectations,
    /// The Hello in force (matching the rig file); Samples are used only while there is one.
    hello: Option<HelloMsg>,
    seen_hello: Option<HelloMsg>,
    /// A Hello came: the next Sample may restart the count.
    resync: bool,
    version_reported: bool,
    seq: SeqTracker,
    origin: Instant,
    next_ping: Instant,
    nonce: u32,
    /// Ping → Pong [µs]; `None` only if hdrhistogram refused its bounds (it does not).
    rtt_us: Option<Histogram<u64>>,
    last_arrival: Option<Instant>,
    late_threshold: Duration,
    was_up: bool,
    health: LinkHealth,
    events: VecDeque<(EventKind, String)>,
}

impl BridgeBackend {
    /// The backend on the host's clock.
    pub fn new(link: Box<dyn Transport>, expect: BridgeExpectations) -> Self {
        Self::with_clock(link, expect, Box::new(RealClock))
    }

    /// The backend on `clock` (a manual clock in the tests of its logic).
    pub fn with_clock(link: Box<dyn Transport>, expect: BridgeExpectations, clock: Box<dyn Clock>) -> Self {
        let now = clock.now();
        let rtt_us = Histogram::new_with_bounds(1, 10_000_000, 3).ok();
        let period = Duration::from_secs_f64(1.0 / f64::from(expect.sample_rate_hz.max(1)));
        Self {
            link,
            clock,
            expect,
            hello: None,
            seen_hello: None,
            resync: false,
            version_reported: false,
            seq: SeqTracker::new(),
            origin: now,
            next_ping: now,
            nonce: 0,
            rtt_us,
            last_arrival: None,
            late_threshold: period.mul_f64(1.5),
            was_up: true,
            health: LinkHealth { up: true, ..LinkHealth::default() },
            events: VecDeque::with_capacity(16),
        }
    }

    fn push_event(&mut self, kind: EventKind, message: String) {
        // Bounded: a bridge flooding Errors must not grow memory between two engine polls.
        if self.events.len() < 64 {
            self.events.push_back((kind, message));
        }
    }

    fn now_us(&self) -> u64 {
        self.clock.now().saturating_duration_since(self.origin).as_micros() as u64
    }

    /// Notes a transport failure once per outage; the engine's watchdog does the rest.
    fn link_failed(&mut self, e: &TransportError) -> LinkError {
        if self.was_up {
            self.was_up = false;
            self.health.disconnects += 1;
            self.push_event(EventKind::LinkDown, format!("{e}: zero command, waiting for the link"));
        }
        LinkError::Down(e.to_string())
    }

    /// A reopened link may lead to another bridge, or a restarted one: wait for its Hello.
    fn link_back(&mut self) {
        if !self.was_up && self.link.is_up() {
            self.was_up = true;
            self.hello = None;
            self.seen_hello = None;
            self.health.hello = false;
            self.seq.reset();
            self.last_arrival = None;
            self.push_event(
                EventKind::LinkUp,
                format!("{} is back: waiting for the bridge's Hello", self.link.describe()),
            );
        }
    }

    fn on_hello(&mut self, h: HelloMsg) {
        // Bridges repeat their Hello once a second while unarmed: log each new one once.
        let new = self.seen_hello != Some(h);
        self.seen_hello = Some(h);
        match self.expect.mismatch(&h) {
            Some(reason) => {
                if new {
                    let msg = format!("bridge {:#010x} ignored: it reports {reason}", h.bridge_id);
                    self.push_event(EventKind::BridgeHello, msg);
                }
                self.hello = None;
            }
            None => {
                if new {
                    let msg = format!(
                        "bridge {:#010x}: {} Hz, {} channel(s), {}-bit DAC, watchdog {} µs",
                        h.bridge_id, h.sample_rate_hz, h.channels, h.dac_bits, h.watchdog_us
                    );
                    self.push_event(EventKind::BridgeHello, msg);
                }
                // A Hello restarts the count (rigs/README.md, "Sequence numbers"): a restarted
                // bridge may start anywhere, and one restarted with the same settings sends the
                // same Hello. So the next Sample is taken whatever its seq if it would otherwise
                // be stale or a duplicate; a bridge that did not restart goes on counting, its
                // gaps still counted.
                self.resync = true;
                self.hello = Some(h);
            }
        }
        self.health.hello = self.hello.is_some();
    }

    fn on_decode_error(&mut self, e: CodecError) {
        // A Hello of another version is the one decode error the operator must read.
        if let CodecError::Version { msg_type: msg_type::HELLO, .. } = e
            && !self.version_reported
        {
            self.version_reported = true;
            self.push_event(EventKind::BridgeHello, e.to_string());
        }
    }

    fn maybe_ping(&mut self) -> Result<(), LinkError> {
        let now = self.clock.now();
        if now < self.next_ping {
            return Ok(());
        }
        self.next_ping = now + PING_INTERVAL;
        self.nonce = self.nonce.wrapping_add(1);
        let ping = Message::Ping(PingMsg { nonce: self.nonce, console_t_us: self.now_us() });
        self.link.send(&ping).map_err(|e| self.link_failed(&e))
    }
}

impl SampleSource for BridgeBackend {
    fn pacing(&self) -> BackendPacing {
        BackendPacing::Rig
    }

    fn recv(&mut self, deadline: Instant) -> Result<Option<Sample>, LinkError> {
        self.maybe_ping()?;
        loop {
            let got = match self.link.recv(deadline) {
                Ok(g) => g,
                Err(e) => return Err(self.link_failed(&e)),
            };
            self.link_back();
            let msg = match got {
                None => return Ok(None),
                Some(Err(e)) => {
                    self.on_decode_error(e);
                    if self.clock.now() >= deadline {
                        return Ok(None);
                    }
                    continue;
                }
                Some(Ok(m)) => m,
            };
            match msg {
                Message::Hello(h) => self.on_hello(h),
                Message::Sample(s) => {
                    if self.hello.is_none() {
                        self.health.samples_before_hello += 1;
                        continue;
                    }
                    if std::mem::take(&mut self.resync) && !self.seq.classify(s.seq).is_accepted() {
                        self.seq.reset();
                    }
                    if !self.seq.accept(s.seq).is_accepted() {
                        continue;
                    }
                    let now = self.clock.now();
                    if self.last_arrival.is_some_and(|t| now.duration_since(t) > self.late_threshold) {
                        self.health.late_samples += 1;
                    }
                    self.last_arrival = Some(now);
                    return Ok(Some(s.into()));
                }
                Message::Pong(p) => {
                    let rtt = self.now_us().saturating_sub(p.console_t_us).max(1);
                    if let Some(h) = &mut self.rtt_us {
                        let _ = h.record(rtt);
                    }
                    self.health.pongs += 1;
                }
                Message::Error(e) => {
                    self.health.bridge_errors += 1;
                    // The watchdog report is the one worth a line; the rest are counted.
                    if e.code == error_code::WATCHDOG {
                        self.push_event(
                            EventKind::BridgeError,
                            format!("bridge watchdog tripped ({} µs without a command)", e.detail),
                        );
                    }
                }
                // Messages meant for a bridge: counted as the wrong thing on this link.
                Message::Command(_) | Message::Ping(_) => self.health.decode_errors += 1,
            }
            // A bridge flooding anything but Samples must not hold the loop past its deadline:
            // the engine's watchdog runs between two calls.
            if self.clock.now() >= deadline {
                return Ok(None);
            }
        }
    }
}

impl Actuator for BridgeBackend {
    fn send(&mut self, cmd: &Command) -> Result<(), LinkError> {
        let msg = Message::from(*cmd);
        self.link.send(&msg).map_err(|e| self.link_failed(&e))
    }
}

impl Backend for BridgeBackend {
    fn describe(&self) -> String {
        self.link.describe()
    }
    fn diagnostics(&mut self) -> Option<&mut dyn Diagnostics> {
        Some(self)
    }
}

impl Diagnostics for BridgeBackend {
    fn link_health(&self) -> LinkHealth {
        let d = self.link.decoder_stats();
        let q = |p: f64| match &self.rtt_us {
            Some(h) if !h.is_empty() => h.value_at_quantile(p) as f64,
            _ => 0.0,
        };
        LinkHealth {
            up: self.link.is_up(),
            frames_ok: d.frames_ok,
            crc_errors: d.crc_errors,
            framing_errors: d.framing_errors,
            decode_errors: d.decode_errors + self.health.decode_errors,
            overlong: d.overlong,
            foreign_datagrams: self.link.foreign_datagrams(),
            samples: self.seq.accepted,
            missed_samples: self.seq.missed,
            stale_samples: self.seq.duplicates + self.seq.stale,
            reconnects: self.link.reconnects(),
            tx_dropped: self.link.tx_dropped(),
            rtt_p50_us: q(0.5),
            rtt_p99_us: q(0.99),
            ..self.health
        }
    }

    fn take_event(&mut self) -> Option<(EventKind, String)> {
        self.events.pop_front()
    }
}

#[cfg(test)]
mod tests {
    use std::collections::VecDeque;

    use super::*;
    use crate::bridge::protocol::{CodecError, CommandMsg, DecoderStats, PongMsg, SampleMsg};
    use crate::bridge::transport::Received;
    use crate::clock::ManualClock;

    /// A transport that plays a script: each `recv` returns the next item (`Err` = the link
    /// failing), then nothing.
    struct Scripted {
        items: VecDeque<Result<Received, ()>>,
        up: bool,
        sent: std::sync::Arc<std::sync::Mutex<Vec<Message>>>,
    }

    impl Transport for Scripted {
        fn recv(&mut self, _deadline: Instant) -> Result<Received, TransportError> {
            match self.items.pop_front() {
                Some(Ok(r)) => {
                    self.up = true;
                    Ok(r)
                }
                Some(Err(())) => {
                    self.up = false;
                    Err(TransportError::Down("scripted".into()))
                }
                None => Ok(None),
            }
        }
        fn send_bytes(&mut self, _bytes: &[u8]) -> Result<(), TransportError> {
            Ok(())
        }
        fn send(&mut self, msg: &Message) -> Result<(), TransportError> {
            self.sent.lock().map_err(|_| TransportError::Down("poisoned".into()))?.push(*msg);
            Ok(())
        }
        fn decoder_stats(&self) -> DecoderStats {
            DecoderStats::default()
        }
        fn is_up(&self) -> bool {
            self.up
        }
        fn describe(&self) -> String {
            "scripted".into()
        }
    }

    const EXPECT: BridgeExpectations = BridgeExpectations { channels: 1, dac_bits: 16, sample_rate_hz: 1000 };

    fn hello(channels: u8) -> Result<Received, ()> {
        Ok(Some(Ok(Message::Hello(HelloMsg {
            bridge_id: 7,
            sample_rate_hz: 1000,
            channels,
            dac_bits: 16,
            watchdog_us: 3000,
        }))))
    }

    fn sample(seq: u32) -> Result<Received, ()> {
        Ok(Some(Ok(Message::Sample(SampleMsg {
            seq,
            t_us: u64::from(seq) * 1000,
            status: 0,
            channels: 1,
            counts: [seq as i32, 0, 0],
        }))))
    }

    /// The backend on a manual clock: its logic is tested without the host's timing.
    fn backend_on(items: Vec<Result<Received, ()>>, clock: &ManualClock) -> BridgeBackend {
        let link = Scripted { items: items.into(), up: true, sent: Default::default() };
        BridgeBackend::with_clock(Box::new(link), EXPECT, Box::new(clock.clone()))
    }

    fn backend(items: Vec<Result<Received, ()>>) -> BridgeBackend {
        backend_on(items, &ManualClock::default())
    }

    /// Every sample `recv` hands the engine, until the script runs dry (the deadline is far
    /// enough for a script; a real link would wait for it).
    fn samples(b: &mut BridgeBackend) -> Vec<u32> {
        let mut out = Vec::new();
        for _ in 0..64 {
            match b.recv(Instant::now() + Duration::from_secs(5)) {
                Ok(Some(s)) => out.push(s.seq),
                Ok(None) => break,
                Err(_) => {}
            }
        }
        out
    }

    fn events(b: &mut BridgeBackend) -> Vec<(EventKind, String)> {
        std::iter::from_fn(|| b.take_event()).collect()
    }

    #[test]
    fn samples_count_only_after_a_matching_hello_and_stale_ones_are_dropped() {
        let mut b = backend(vec![sample(1), hello(1), sample(5), sample(6), sample(6), sample(4), sample(9)]);
        assert_eq!(samples(&mut b), vec![5, 6, 9]);
        let h = b.link_health();
        assert_eq!((h.samples_before_hello, h.stale_samples, h.missed_samples, h.samples), (1, 2, 2, 3));
        let ev = events(&mut b);
        assert_eq!(ev.len(), 1, "{ev:?}");
        assert!(ev[0].1.contains("1000 Hz, 1 channel(s), 16-bit DAC"), "{ev:?}");
    }

    #[test]
    fn a_bridge_restarted_with_the_same_hello_is_followed_but_repeats_do_not_hide_gaps() {
        // Running at 100.., a repeated Hello, a gap (103 lost); then a restart from 0 with the
        // same Hello: accepted at once rather than dropped as 2^32 − 104 behind.
        let script = vec![hello(1), sample(100), sample(101), sample(102), hello(1), sample(104), hello(1), sample(0)];
        let mut b = backend(script.into_iter().chain([sample(1), sample(1)]).collect());
        assert_eq!(samples(&mut b), vec![100, 101, 102, 104, 0, 1]);
        let h = b.link_health();
        assert_eq!((h.missed_samples, h.stale_samples), (1, 1), "the gap across a repeated Hello, the duplicate 1");
    }

    #[test]
    fn a_sample_more_than_one_and_a_half_periods_after_the_last_is_late() {
        // On the manual clock: 1.0 and 1.5 periods are on time, 1.6 is late (rigs/README.md).
        let clock = ManualClock::default();
        let mut b = backend_on(vec![hello(1), sample(1), sample(2), sample(3), sample(4)], &clock);
        let far = |c: &ManualClock| c.now() + Duration::from_secs(5);
        assert_eq!(b.recv(far(&clock)).ok().flatten().map(|s| s.seq), Some(1));
        for (gap_us, seq) in [(1000, 2), (1500, 3), (1600, 4)] {
            clock.advance(Duration::from_micros(gap_us));
            assert_eq!(b.recv(far(&clock)).ok().flatten().map(|s| s.seq), Some(seq));
        }
        assert_eq!(b.link_health().late_samples, 1);
    }

    #[test]
    fn a_flood_of_bad_frames_does_not_hold_recv_past_its_deadline() {
        let bad = || Ok(Some(Err(CodecError::Crc { received: 1, computed: 2 })));
        let clock = ManualClock::default();
        let mut b = backend_on((0..1000).map(|_| bad()).collect(), &clock);
        // A deadline that is now on the backend's own clock.
        assert!(matches!(b.recv(clock.now()), Ok(None)));
        // One frame taken, not the thousand: the engine gets its turn at once.
        let mut rest = 0;
        while let Ok(Some(Err(_))) = b.link.recv(Instant::now()) {
            rest += 1;
        }
        assert_eq!(rest, 999);
    }

    #[test]
    fn a_hello_that_does_not_match_the_rig_is_refused_with_its_reason_once() {
        let mut b = backend(vec![hello(2), sample(1), hello(2), sample(2)]);
        assert!(samples(&mut b).is_empty());
        let ev = events(&mut b);
        assert_eq!(ev.len(), 1, "logged once, not at every repeat: {ev:?}");
        assert!(ev[0].1.contains("2 encoder channels; the rig file has 1"), "{ev:?}");
        assert!(!b.link_health().hello);
    }

    #[test]
    fn a_hello_of_another_version_names_both_versions() {
        let v2 = Ok(Some(Err(CodecError::Version { msg_type: msg_type::HELLO, got: 2 })));
        let mut b = backend(vec![v2, sample(1)]);
        assert!(samples(&mut b).is_empty());
        let ev = events(&mut b);
        assert!(ev.iter().any(|(_, m)| m == "Hello of protocol version 2; this console speaks version 1"), "{ev:?}");
    }

    #[test]
    fn a_link_that_drops_is_reported_once_and_needs_a_new_hello_when_back() {
        let mut b = backend(vec![hello(1), sample(1), Err(()), Err(()), sample(2), hello(1), sample(3)]);
        assert_eq!(samples(&mut b), vec![1, 3], "sample 2 came before the new Hello");
        let kinds: Vec<EventKind> = events(&mut b).into_iter().map(|(k, _)| k).collect();
        assert_eq!(kinds, vec![EventKind::BridgeHello, EventKind::LinkDown, EventKind::LinkUp, EventKind::BridgeHello]);
        let h = b.link_health();
        assert_eq!(h.disconnects, 1);
    }

    #[test]
    fn pongs_give_the_round_trip_and_each_command_echoes_its_sample() {
        let sent = std::sync::Arc::new(std::sync::Mutex::new(Vec::new()));
        let script = vec![hello(1), sample(41)];
        let mut b =
            BridgeBackend::new(Box::new(Scripted { items: script.into(), up: true, sent: sent.clone() }), EXPECT);
        assert_eq!(samples(&mut b), vec![41]);
        std::thread::sleep(Duration::from_millis(2));
        let t = b.now_us();
        let pong = Message::Pong(PongMsg { nonce: 1, console_t_us: t - 1500, bridge_t_us: 0 });
        b.link = Box::new(Scripted { items: vec![Ok(Some(Ok(pong)))].into(), up: true, sent: sent.clone() });
        let _ = samples(&mut b);
        let h = b.link_health();
        assert_eq!(h.pongs, 1);
        assert!((1500.0..1700.0).contains(&h.rtt_p50_us), "rtt {}", h.rtt_p50_us);
        b.send(&Command { seq: 41, dac: -7, armed: true }).expect("send");
        let sent = sent.lock().expect("lock");
        // A Ping went out first (the console pings as soon as it reads), then the Command.
        assert!(matches!(sent.first(), Some(Message::Ping(_))), "{sent:?}");
        assert_eq!(sent.last(), Some(&Message::Command(CommandMsg { seq: 41, dac: -7, armed: true })));
    }
}
