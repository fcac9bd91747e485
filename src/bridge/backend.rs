//! The console's side of the bridge protocol (rigs/README.md, "Bridge wire protocol") as an
//! engine [`Backend`]: the bridge paces the loop, each accepted Sample is answered by exactly
//! one Command, Samples count only after a matching Hello, stale and duplicate Samples are
//! dropped, and the link's health is counted — frames, gaps, late samples, the bridge's own
//! Error reports, and the link's round trip from Ping/Pong. With a protocol 1.1 bridge it also
//! negotiates the failsafe braking (a Failsafe after each accepted Hello until the bridge echoes
//! it) and turns the status bits into events: alarms (bits 0–2), braking (bit 5).

use std::collections::VecDeque;
use std::time::{Duration, Instant};

use hdrhistogram::Histogram;

use super::protocol::{
    CodecError, FailsafeMsg, HelloMsg, Message, PingMsg, SampleMsg, SeqTracker, error_code, msg_type, status,
};
use super::transport::{Transport, TransportError};
use crate::backend::{Actuator, Backend, BackendPacing, Diagnostics, LinkError, SampleSource};
use crate::clock::{Clock, RealClock};
use crate::rig::Rig;
use crate::vocab::{Command, EventKind, LinkHealth, Notice, Sample};

/// What the console expects of the bridge, from its rig file.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BridgeExpectations {
    /// Encoder channels the Hello must report: the rig's `[encoder]` channels, one per cart.
    pub channels: u8,
    /// DAC resolution the Hello must report \[bits\] (`[dac] bits`).
    pub dac_bits: u8,
    /// Sampling rate the Hello must report \[Hz\], the loop's rate (`sample_rate_hz` of `[serial]` or `[udp]`).
    pub sample_rate_hz: u32,
    /// The console's watchdog N (`[safety] watchdog_periods`), to check the bridge's against.
    pub watchdog_periods: u32,
    /// Metres per count of channel 0, sign included, for the braking events.
    pub m_per_count: f64,
    /// Protocol 1.1: the Failsafe to negotiate (`None`: none, a 1.0 link).
    pub failsafe: Option<FailsafeMsg>,
    /// Arming waits until the bridge has confirmed that Failsafe since it (re)started
    /// (`[failsafe] required`).
    pub failsafe_required: bool,
}

impl BridgeExpectations {
    /// From the rig file, without a failsafe ([`BridgeExpectations::with_failsafe`] adds it).
    pub fn of(rig: &Rig, sample_rate_hz: u32) -> Self {
        Self {
            channels: rig.conv.channels as u8,
            dac_bits: rig.conv.dac_bits as u8,
            sample_rate_hz,
            watchdog_periods: rig.watchdog_periods,
            m_per_count: rig.conv.counts_to_m(0, 1),
            failsafe: None,
            failsafe_required: rig.failsafe.is_some_and(|f| f.required),
        }
    }

    /// The Failsafe to negotiate (the rig's `[failsafe] required` stays as the rig says).
    pub fn with_failsafe(self, failsafe: Option<FailsafeMsg>) -> Self {
        Self { failsafe, ..self }
    }

    /// The shortest bridge watchdog that rides through what the console does: N lost samples
    /// are N periods without a Command, plus the round trip (rigs/README.md).
    fn shortest_bridge_watchdog_us(&self) -> u64 {
        ((u64::from(self.watchdog_periods) + 2) * 1_000_000).div_ceil(u64::from(self.sample_rate_hz.max(1)))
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

/// Failsafes left without a FailsafeAck after which the console stops offering one for this
/// link-up and says the bridge seems to speak 1.0 (a 1.0 bridge is not asked at every Hello).
const FAILSAFE_PATIENCE: u32 = 3;

/// The failsafe negotiation with the bridge (rigs/README.md, "Failsafe braking").
#[derive(Debug, Clone, Copy, PartialEq, Default)]
struct FailsafeLink {
    /// The bridge echoed our Failsafe and has not lost it since (status bit 4).
    confirmed: bool,
    /// Failsafes sent since the last confirmation.
    unanswered: u32,
    /// "no failsafe" has been logged for this link.
    reported_missing: bool,
    /// Braking began between these two x1 \[m\]: the last Sample without bit 5 and the first
    /// with it (the trip lies between two sampling instants).
    braking_from_m: Option<(f64, f64)>,
    /// x1 of the previous Sample \[m\].
    prev_x1_m: Option<f64>,
    /// The confirmation was lost and the Failsafe is still to be sent again.
    lost_pending: bool,
    /// The bridge answered Error 0x0006: it cannot honour the field at this offset.
    refused_at: Option<u32>,
    /// A Sample with bit 4 has come since the confirmation: from then on a Sample without it
    /// means the configuration is gone (Samples already in flight when the echo came may lack it).
    ready_seen: bool,
}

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
    /// The status byte of the last Sample used since the Hello (`None`: none yet).
    last_status: Option<u8>,
    /// The detail of the bridge's last watchdog Error \[µs\], for the alarm's reason.
    bridge_watchdog_detail: Option<u32>,
    failsafe: FailsafeLink,
    wrong_channels: u64,
    /// `t_us` of the last Sample used since the Hello, and whether the clock is in a fault.
    last_t_us: Option<u64>,
    clock_fault: bool,
    clock_faults: u64,
    /// The last Command sent was armed: a watchdog trip of the bridge is then an alarm.
    driving: bool,
    was_up: bool,
    health: LinkHealth,
    events: VecDeque<Notice>,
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
            last_status: None,
            bridge_watchdog_detail: None,
            failsafe: FailsafeLink::default(),
            wrong_channels: 0,
            last_t_us: None,
            clock_fault: false,
            clock_faults: 0,
            driving: false,
            was_up: true,
            health: LinkHealth { up: true, ..LinkHealth::default() },
            events: VecDeque::with_capacity(16),
        }
    }

    fn push_event(&mut self, kind: EventKind, message: String) {
        // Bounded: a bridge flooding Errors must not grow memory between two engine polls. An
        // alarm is never dropped (the engine disarms on it), and alarms come only on edges.
        if self.events.len() < 64 || kind == EventKind::BridgeAlarm {
            self.events.push_back(Notice { kind, message });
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
            self.last_status = None;
            self.last_t_us = None;
            self.failsafe = FailsafeLink::default();
            self.push_event(
                EventKind::LinkUp,
                format!("{} is back: waiting for the bridge's Hello", self.link.describe()),
            );
        }
    }

    fn on_hello(&mut self, h: HelloMsg) -> Result<(), LinkError> {
        // A bridge sends Hellos only while not armed: one that was armed under our armed
        // commands and now says Hello has restarted (its encoder zero and its failsafe are
        // gone). The console must not drive it on: an alarm, which disarms.
        if self.driving && self.last_status.is_some_and(|st| st & status::ARMED != 0) {
            self.push_event(
                EventKind::BridgeAlarm,
                format!("bridge alarm: a Hello from bridge {:#010x} while driving (it restarted?)", h.bridge_id),
            );
            self.last_status = None;
            // A restarted bridge has lost its failsafe configuration: it is not confirmed until
            // the bridge echoes it again (the brake flag waits for that, `send`).
            self.lose_failsafe("the bridge restarted");
        }
        // Bridges repeat their Hello once a second while unarmed: log each new one once.
        let new = self.seen_hello != Some(h);
        self.seen_hello = Some(h);
        match self.expect.mismatch(&h) {
            Some(reason) => {
                if new {
                    let msg = format!("bridge {:#010x} ignored: it reports {reason}", h.bridge_id);
                    self.push_event(EventKind::BridgeHello, msg);
                }
                // A later Hello that does not match revokes the link (rigs/README.md), and with
                // it the failsafe: whatever answers next must confirm it again.
                self.hello = None;
                self.failsafe = FailsafeLink::default();
            }
            None => {
                if new {
                    let shortest = self.expect.shortest_bridge_watchdog_us();
                    let warning = if u64::from(h.watchdog_us) < shortest {
                        format!(
                            "; shorter than the {shortest} µs that {} missing samples need: the bridge trips on gaps the console rides through",
                            self.expect.watchdog_periods
                        )
                    } else {
                        String::new()
                    };
                    let msg = format!(
                        "bridge {:#010x}: {} Hz, {} channel(s), {}-bit DAC, watchdog {} µs{warning}",
                        h.bridge_id, h.sample_rate_hz, h.channels, h.dac_bits, h.watchdog_us
                    );
                    self.push_event(EventKind::BridgeHello, msg);
                }
                if self.hello.is_none() {
                    // Bits already set on the first Sample under this Hello count as rising.
                    self.last_status = None;
                }
                // A restarted bridge restarts its clock too.
                self.last_t_us = None;
                // A Hello restarts the count (rigs/README.md, "Sequence numbers"): a restarted
                // bridge may start anywhere, and one restarted with the same settings sends the
                // same Hello. So the next Sample is taken whatever its seq if it would otherwise
                // be stale or a duplicate; a bridge that did not restart goes on counting, its
                // gaps still counted.
                self.resync = true;
                self.hello = Some(h);
                self.offer_failsafe()?;
            }
        }
        self.health.hello = self.hello.is_some();
        Ok(())
    }

    /// Protocol 1.1: asks for the failsafe braking until the bridge confirms it, at most
    /// [`FAILSAFE_PATIENCE`] times per link-up (a 1.0 bridge is not asked at every Hello for
    /// ever), and not again once the bridge has refused it; then says once why there is none.
    /// A restart (`lose_failsafe`) or the link coming back starts the count again.
    fn offer_failsafe(&mut self) -> Result<(), LinkError> {
        let Some(f) = self.expect.failsafe else { return Ok(()) };
        if self.failsafe.confirmed {
            return Ok(());
        }
        let gave_up = self.failsafe.refused_at.is_some() || self.failsafe.unanswered >= FAILSAFE_PATIENCE;
        if gave_up {
            if !self.failsafe.reported_missing {
                self.failsafe.reported_missing = true;
                let why = match self.failsafe.refused_at {
                    Some(at) => format!("the bridge refused the Failsafe (its field at offset {at})"),
                    None => format!("the bridge did not confirm {FAILSAFE_PATIENCE} Failsafes (a 1.0 bridge?)"),
                };
                self.push_event(
                    EventKind::Failsafe,
                    format!("no failsafe braking: {why}: a trip leaves the cart to coast"),
                );
            }
            return Ok(());
        }
        self.failsafe.unanswered = self.failsafe.unanswered.saturating_add(1);
        self.failsafe.lost_pending = false;
        self.link.send(&Message::Failsafe(f)).map_err(|e| self.link_failed(&e))
    }

    /// The failsafe is no longer confirmed (a restart, bit 4 gone): said once, and sent again
    /// with the next Sample's handling.
    fn lose_failsafe(&mut self, why: &str) {
        if self.expect.failsafe.is_none() || !self.failsafe.confirmed {
            return;
        }
        self.failsafe.confirmed = false;
        self.failsafe.ready_seen = false;
        self.failsafe.unanswered = 0;
        self.failsafe.reported_missing = false;
        self.failsafe.lost_pending = true;
        self.push_event(EventKind::Failsafe, format!("{why}: failsafe braking not confirmed, sent again"));
    }

    fn on_failsafe_ack(&mut self, echo: FailsafeMsg) {
        let Some(sent) = self.expect.failsafe else { return };
        if echo == sent {
            if !self.failsafe.confirmed {
                self.failsafe.confirmed = true;
                self.failsafe.unanswered = 0;
                self.push_event(
                    EventKind::Failsafe,
                    format!(
                        "failsafe braking confirmed: gain {} (Q16.16 codes per count/s), limit {} codes, stop below {} counts/s or after {} µs",
                        sent.brake_gain_q16, sent.brake_limit_dac, sent.v_stop_counts_per_s, sent.brake_max_us
                    ),
                );
            }
        } else {
            self.failsafe.confirmed = false;
            let fields = |f: &FailsafeMsg| {
                format!(
                    "gain {} (Q16.16), limit {} codes, stop below {} counts/s or after {} µs",
                    f.brake_gain_q16, f.brake_limit_dac, f.v_stop_counts_per_s, f.brake_max_us
                )
            };
            self.push_event(
                EventKind::Failsafe,
                format!("the bridge echoed {} for the {} sent: failsafe not used", fields(&echo), fields(&sent)),
            );
        }
    }

    /// rigs/README.md, "Sequence numbers and timing": `t_us` must advance. A bridge clock that
    /// goes backwards or stops gives the estimator no time step: counted, and an alarm (the
    /// console disarms) once per episode; the engine uses the nominal period meanwhile.
    fn check_clock(&mut self, s: &SampleMsg) {
        let prev = self.last_t_us.replace(s.t_us);
        let Some(prev) = prev else { return };
        if s.t_us > prev {
            self.clock_fault = false;
            return;
        }
        self.clock_faults += 1;
        if !self.clock_fault {
            self.clock_fault = true;
            let what =
                if s.t_us == prev { "did not advance".to_string() } else { format!("went back {} µs", prev - s.t_us) };
            self.push_event(
                EventKind::BridgeAlarm,
                format!("bridge clock fault: t_us {what} (sample {}, t_us {} after {prev})", s.seq, s.t_us),
            );
        }
    }

    /// The status bits' rising edges as events (rigs/README.md, "What the console does with the
    /// status bits"); a lost failsafe configuration is asked for again.
    fn on_status(&mut self, s: &SampleMsg) -> Result<(), LinkError> {
        let prev = self.last_status.unwrap_or(0);
        self.last_status = Some(s.status);
        let rose = s.status & !prev;
        let fell = prev & !s.status;
        let x1_m = f64::from(s.counts[0]) * self.expect.m_per_count;
        if rose & status::AMP_FAULT != 0 {
            self.push_event(EventKind::BridgeAlarm, "bridge alarm: amplifier fault (status bit 0)".into());
        }
        if rose & status::LIMIT_SWITCH != 0 {
            self.push_event(EventKind::BridgeAlarm, "bridge alarm: limit switch (status bit 1)".into());
        }
        // A bridge trips at start-up, before any console talks to it: only a trip while the
        // console drives is an alarm.
        // The detail belongs to this rise, whoever it alarms: a start-up trip's must not be
        // reported for a later one.
        let detail = if rose & status::WATCHDOG != 0 { self.bridge_watchdog_detail.take() } else { None };
        if rose & status::WATCHDOG != 0 && self.driving {
            let why = match detail {
                Some(us) => format!("{us} µs without a command"),
                None => "no command within its watchdog period".into(),
            };
            self.push_event(EventKind::BridgeAlarm, format!("bridge alarm: its watchdog tripped ({why})"));
        }
        // Braking began between the last Sample without bit 5 and the first with it: the stop
        // distance is given as the range those two bound (rigs/README.md, the status bits),
        // the larger first — the first braking Sample alone under-reports by up to a period.
        let before = self.failsafe.prev_x1_m.replace(x1_m).unwrap_or(x1_m);
        if rose & status::BRAKING != 0 {
            self.failsafe.braking_from_m = Some((before, x1_m));
            self.push_event(
                EventKind::BridgeBraking,
                format!(
                    "bridge braking: x1 = {:.2} mm at its first braking Sample, {:.2} mm at the one before",
                    x1_m * 1e3,
                    before * 1e3
                ),
            );
        }
        if fell & status::BRAKING != 0 {
            let (before, first) = self.failsafe.braking_from_m.take().unwrap_or((x1_m, x1_m));
            self.push_event(
                EventKind::BridgeBraking,
                format!(
                    "bridge stopped the cart at x1 = {:.2} mm: stop distance at most {:.2} mm (at least {:.2} mm)",
                    x1_m * 1e3,
                    (x1_m - before).abs() * 1e3,
                    (x1_m - first).abs() * 1e3
                ),
            );
        }
        // A confirmed failsafe lives in the bridge's status bit 4: any Sample without it — the
        // bit falling, or the first Sample after a restart whose Hello reset the status we
        // compare with — means the configuration is gone. Ask again at once; if it happened
        // under our armed commands, the console must not drive on.
        if self.failsafe.confirmed && s.status & status::FAILSAFE_READY != 0 {
            self.failsafe.ready_seen = true;
        }
        if self.failsafe.confirmed && self.failsafe.ready_seen && s.status & status::FAILSAFE_READY == 0 {
            if self.driving && fell & status::FAILSAFE_READY != 0 {
                self.push_event(
                    EventKind::BridgeAlarm,
                    "bridge alarm: it lost its failsafe configuration while driving (it restarted?)".into(),
                );
            }
            self.lose_failsafe("the bridge lost its failsafe configuration");
        }
        if self.failsafe.lost_pending {
            self.failsafe.lost_pending = false;
            self.offer_failsafe()?;
        }
        Ok(())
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
                Message::Hello(h) => self.on_hello(h)?,
                Message::Sample(s) => {
                    // A Sample dropped here must not hold the loop past its deadline either (a
                    // flood of them would keep the engine's watchdog from running).
                    let Some(hello) = self.hello else {
                        self.health.samples_before_hello += 1;
                        if self.clock.now() >= deadline {
                            return Ok(None);
                        }
                        continue;
                    };
                    let dropped = if s.channels != hello.channels {
                        self.wrong_channels += 1;
                        true
                    } else {
                        if std::mem::take(&mut self.resync) && !self.seq.classify(s.seq).is_accepted() {
                            self.seq.reset();
                        }
                        !self.seq.accept(s.seq).is_accepted()
                    };
                    if dropped {
                        if self.clock.now() >= deadline {
                            return Ok(None);
                        }
                        continue;
                    }
                    self.on_status(&s)?;
                    self.check_clock(&s);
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
                        self.bridge_watchdog_detail = Some(e.detail);
                        self.push_event(
                            EventKind::BridgeError,
                            format!("bridge watchdog tripped ({} µs without a command)", e.detail),
                        );
                    } else if e.code == error_code::FAILSAFE_REFUSED {
                        self.failsafe.refused_at = Some(e.detail);
                        self.push_event(
                            EventKind::Failsafe,
                            format!("the bridge refused the Failsafe (field at offset {})", e.detail),
                        );
                    }
                }
                Message::FailsafeAck(f) => self.on_failsafe_ack(f),
                // Messages meant for a bridge: counted as the wrong thing on this link.
                Message::Command(_) | Message::Ping(_) | Message::Failsafe(_) => self.health.decode_errors += 1,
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
        // The brake flag goes only to a bridge that holds our Failsafe: a 1.0 bridge would
        // reject the Command, and a zero command must always get through.
        let cmd = Command { brake: cmd.brake && self.failsafe.confirmed, ..*cmd };
        self.driving = cmd.armed;
        let msg = Message::from(cmd);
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
    fn arm_blocker(&self) -> Option<String> {
        (self.expect.failsafe.is_some() && self.expect.failsafe_required && !self.failsafe.confirmed).then(|| {
            "the bridge has not confirmed its failsafe braking since it (re)started: waiting for its FailsafeAck \
             (rig file: [failsafe] required)"
                .into()
        })
    }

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
            stale_samples: self.seq.stale,
            duplicate_samples: self.seq.duplicates,
            wrong_channels: self.wrong_channels,
            clock_faults: self.clock_faults,
            bytes_discarded: d.bytes_discarded,
            failsafe_ready: self.failsafe.confirmed,
            braking: self.last_status.is_some_and(|s| s & status::BRAKING != 0),
            reconnects: self.link.reconnects(),
            tx_dropped: self.link.tx_dropped(),
            rtt_p50_us: q(0.5),
            rtt_p99_us: q(0.99),
            ..self.health
        }
    }

    fn take_event(&mut self) -> Option<Notice> {
        self.events.pop_front()
    }
}

#[cfg(test)]
#[path = "backend_tests.rs"]
mod tests;
