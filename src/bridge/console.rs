//! The console's side of the bridge protocol (rigs/README.md, "Bridge wire protocol") as an
//! engine [`Backend`]: the bridge paces the loop, each accepted Sample is answered by exactly
//! one Command, Samples count only after a matching Hello, stale and duplicate Samples are
//! dropped, and the link's health is counted — frames, gaps, late samples, the bridge's own
//! Error reports, and the link's round trip from Ping/Pong.

use std::collections::VecDeque;
use std::time::{Duration, Instant};

use hdrhistogram::Histogram;

use super::codec::{CodecError, HelloMsg, Message, PingMsg, SeqTracker, error_code, msg_type};
use super::transport::{Transport, TransportError};
use crate::backend::{Backend, BackendPacing, Command, LinkError, Sample};
use crate::record::{EventKind, LinkHealth};
use crate::rig::Rig;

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
    expect: BridgeExpectations,
    /// The Hello in force (matching the rig file); Samples are used only while there is one.
    hello: Option<HelloMsg>,
    seen_hello: Option<HelloMsg>,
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
    pub fn new(link: Box<dyn Transport>, expect: BridgeExpectations) -> Self {
        let now = Instant::now();
        let rtt_us = Histogram::new_with_bounds(1, 10_000_000, 3).ok();
        let period = Duration::from_secs_f64(1.0 / f64::from(expect.sample_rate_hz.max(1)));
        Self {
            link,
            expect,
            hello: None,
            seen_hello: None,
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
        self.origin.elapsed().as_micros() as u64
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
                // bridge may start anywhere. A repeat of the Hello in force changes nothing.
                if self.hello != Some(h) {
                    self.seq.reset();
                }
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
        let now = Instant::now();
        if now < self.next_ping {
            return Ok(());
        }
        self.next_ping = now + PING_INTERVAL;
        self.nonce = self.nonce.wrapping_add(1);
        let ping = Message::Ping(PingMsg { nonce: self.nonce, console_t_us: self.now_us() });
        self.link.send(&ping).map_err(|e| self.link_failed(&e))
    }
}

impl Backend for BridgeBackend {
    fn describe(&self) -> String {
        self.link.describe()
    }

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
                    if !self.seq.accept(s.seq).is_accepted() {
                        continue;
                    }
                    let now = Instant::now();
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
        }
    }

    fn send(&mut self, cmd: &Command) -> Result<(), LinkError> {
        let msg = Message::from(*cmd);
        self.link.send(&msg).map_err(|e| self.link_failed(&e))
    }

    fn link_health(&self) -> Option<LinkHealth> {
        let d = self.link.decoder_stats();
        let q = |p: f64| match &self.rtt_us {
            Some(h) if !h.is_empty() => h.value_at_quantile(p) as f64,
            _ => 0.0,
        };
        Some(LinkHealth {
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
        })
    }

    fn take_event(&mut self) -> Option<(EventKind, String)> {
        self.events.pop_front()
    }
}
