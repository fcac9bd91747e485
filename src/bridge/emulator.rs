//! A bridge in software (`cartlab emulate`): the simulated plant of a `backend = "sim"` rig
//! behind the wire protocol, sampling at its own rate on its own clock, with the bridge-side
//! watchdog of rigs/README.md ("Arming and the watchdogs"), the failsafe braking of protocol
//! 1.1 ("Failsafe braking", [`Braking`]) and fault injection, so that the console's serial and
//! UDP backends can be exercised here without hardware.
//!
//! CPU: between two sampling instants it sleeps in `ppoll` on its link until the next instant
//! or the next frame due out; nothing spins (about 3 % of a core at 1 kHz on this VM).
//!
//! Timing. Sample `k` is latched every `T` on the host clock and carries `t_us = k·T` (the
//! plant's time). A Command applied at host time `t` changes the plant's force from that
//! instant: the period's integration is split there, so the link's round trip acts on the
//! plant as it would on the cart. If the emulator is preempted for more than a period, its
//! schedule slips (counted as an overrun) and the plant pauses with it.
//!
//! Faults act on what the bridge *sends* (bridge → console), in this order: `drop` (the frame
//! is not sent), `corrupt` (one byte of the frame, not its delimiter, is changed to another
//! non-zero byte: one bad frame), `delay`/`jitter` (sent that much later, in order), and
//! `garbage` (after a frame, a run of random non-zero bytes and a delimiter on a serial line,
//! or a random datagram over UDP: one bad frame). Every injected fault is counted in the
//! [`EmulatorReport`], so a test can check the console's counters against it.

use std::collections::VecDeque;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use hdrhistogram::Histogram;
use serde::Serialize;

pub use super::emulator_error::EmulatorError;
pub use super::emulator_port::{EmulatorPort, PtyPort, UdpPort};
pub use super::emulator_report::EmulatorReport;
use super::failsafe::Braking;
use super::protocol::{
    CommandMsg, ErrorMsg, FailsafeMsg, HelloMsg, MAX_FRAME_LEN, Message, PongMsg, SampleMsg, command_is_current,
    encode_frame, error_code, status,
};
use super::transport::Transport;
use crate::plant::rng::Rng;
use crate::rig::Rig;
use crate::sim::SimRig;

/// Faults injected on the bridge → console direction.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct Faults {
    /// Probability that a frame is not sent.
    pub drop: f64,
    /// Probability that one byte of a frame is corrupted.
    pub corrupt: f64,
    /// Probability that garbage follows a frame.
    pub garbage: f64,
    /// Every frame is sent this much later \[ms\].
    pub delay_ms: f64,
    /// … plus a uniform random 0 to `jitter_ms` \[ms\] (frames stay in order).
    pub jitter_ms: f64,
    /// The link is cut (pty closed, UDP silent both ways) at this plant time \[s\].
    pub disconnect_after_s: Option<f64>,
    /// … and restored at this plant time \[s\] (a new pty, the same UDP socket).
    pub reconnect_after_s: Option<f64>,
    /// The bridge restarts at this plant time \[s\], its link kept (a brown-out, a reset
    /// button): unarmed, no Failsafe held, a Hello at once (rigs/README.md, "Failsafe braking").
    pub restart_after_s: Option<f64>,
}

/// How an emulated bridge runs (`cartlab emulate`'s flags): what its Hello reports, its watchdog, how long it runs
/// and the faults it injects.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct EmulatorOptions {
    /// Sampling rate of the emulated bridge \[Hz\] (reported in the Hello): one Sample per period of its clock.
    pub sample_rate_hz: u32,
    /// The identity the Hello reports (`bridge_id`).
    pub bridge_id: u32,
    /// Bridge-side watchdog \[µs\] (reported in the Hello).
    pub watchdog_us: u32,
    /// Stop after this much plant time \[s\].
    pub duration_s: Option<f64>,
    /// Seed of the fault injection.
    pub seed: u64,
    /// Faults injected on what the bridge sends, and the link cut, its return and the restart at set plant times.
    pub faults: Faults,
}

impl Default for EmulatorOptions {
    fn default() -> Self {
        Self {
            sample_rate_hz: 1000,
            bridge_id: 0xCA27_0210,
            // (N + 2) periods at 1 kHz for the console's shipped N = 3 (rigs/README.md, "The two
            // watchdogs together"), as `cartlab emulate` defaults to.
            watchdog_us: 5000,
            duration_s: None,
            seed: 1,
            faults: Faults::default(),
        }
    }
}

/// Speed below which a cart counts as stopped for [`EmulatorReport::stop_distance_m`] when no
/// Failsafe says otherwise \[m/s\].
const STOPPED_M_S: f64 = 0.005;

/// A frame waiting for its (delayed) send time.
#[derive(Clone, Copy)]
struct Outgoing {
    at: Instant,
    bytes: [u8; 64],
    len: usize,
    /// The seq of the Sample this frame carries, if it does.
    sample_seq: Option<u32>,
}

/// The emulated bridge.
pub struct Emulator {
    sim: SimRig,
    sign: [f64; crate::rig::convert::MAX_CHANNELS],
    dac_min: i32,
    dac_max: i32,
    channels: u8,
    dac_bits: u8,
    /// Counts per metre of channel 0 (sign dropped: for speeds).
    counts_per_m: f64,
    opts: EmulatorOptions,
    rng: Rng,
    report: EmulatorReport,
    rtt_us: Option<Histogram<u64>>,
    serial: bool,
}

/// Recent samples' send times, for the round trip of their Commands.
const RTT_SLOTS: usize = 16;

impl Emulator {
    /// The bridge in front of `rig`'s simulated plant. `serial` selects how garbage is sent
    /// (bytes in the stream, or a datagram).
    pub fn new(rig: &Rig, opts: EmulatorOptions, serial: bool) -> Result<Self, EmulatorError> {
        if rig.sim.is_none() {
            return Err(EmulatorError::NotSimulated(rig.source.display().to_string()));
        }
        let f = &opts.faults;
        for (name, p) in [("--drop", f.drop), ("--corrupt", f.corrupt), ("--garbage", f.garbage)] {
            if !(0.0..=1.0).contains(&p) {
                return Err(EmulatorError::Options(format!("{name}: a probability from 0 to 1, got {p}")));
            }
        }
        for (name, v) in [("--delay-ms", f.delay_ms), ("--jitter-ms", f.jitter_ms)] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(EmulatorError::Options(format!("{name}: a finite number ≥ 0, got {v}")));
            }
        }
        if opts.sample_rate_hz == 0 || opts.watchdog_us == 0 {
            return Err(EmulatorError::Options("the sample rate and the watchdog must be ≥ 1".into()));
        }
        Ok(Self {
            sim: SimRig::new(rig)?,
            sign: rig.conv.sign,
            dac_min: rig.conv.dac_min(),
            dac_max: rig.conv.dac_max(),
            channels: rig.conv.channels as u8,
            dac_bits: rig.conv.dac_bits as u8,
            counts_per_m: rig.conv.counts_per_m[0],
            rng: Rng::seed_from_u64(opts.seed),
            opts,
            report: EmulatorReport::default(),
            rtt_us: Histogram::new_with_bounds(1, 60_000_000, 3).ok(),
            serial,
        })
    }

    /// The Hello this bridge sends.
    pub fn hello(&self) -> HelloMsg {
        HelloMsg {
            bridge_id: self.opts.bridge_id,
            sample_rate_hz: self.opts.sample_rate_hz,
            channels: self.channels,
            dac_bits: self.dac_bits,
            watchdog_us: self.opts.watchdog_us,
        }
    }

    /// Runs until the duration or `stop`, and reports.
    pub fn run(mut self, port: &mut dyn EmulatorPort, stop: &AtomicBool) -> Result<EmulatorReport, EmulatorError> {
        // Like the engine: sampling on time matters more than anything else on this thread.
        crate::host::try_realtime_priority();
        let timing = Timing::of(&self.opts);
        let t0 = Instant::now();
        let mut line = Line { link: Some(port.connect()?), out: VecDeque::with_capacity(256), next_hello: t0 };
        let mut state = BridgeState::new(t0);
        let mut k: u64 = 0;
        // The current sampling instant (host clock).
        let mut t_k = t0;
        loop {
            let plant_t = k as f64 * timing.period_s;
            if stop.load(Ordering::Relaxed) || self.opts.duration_s.is_some_and(|d| plant_t >= d - 1e-9) {
                break;
            }
            self.inject_faults(plant_t, &mut line, &mut state, port)?;
            let now = Instant::now();
            if now > t_k + timing.period {
                // Preempted for more than a period (a busy host): the emulated world pauses
                // with the emulator — the plant has not moved either — and the schedule slips
                // rather than bursting samples to catch up, which would hand the console a
                // closed loop with a delay no bridge has.
                self.report.overruns += 1;
                t_k = now;
            }
            // The watchdog runs on the bridge's own clock, linked or not.
            self.check_watchdog(&mut state, now, timing.watchdog, plant_t, line.link.is_some(), &mut line.out);
            // Command arrivals are timed from the latching instant, not from the schedule: a
            // wake-up that comes late moves the whole period with it, so a late wake-up does
            // not look like a slow link to the plant.
            let latched = Instant::now();
            self.latch_and_send(&mut state, &mut line, plant_t, latched, now);
            let t_next = t_k + timing.period;
            self.serve_period(&mut state, &mut line, timing, plant_t, latched, t_next);
            k += 1;
            t_k = t_next;
        }
        self.report.tx_dropped += line.link.as_ref().map_or(0, |l| l.tx_dropped());
        drop(line);
        port.disconnect();
        self.report.duration_s = k as f64 * timing.period_s;
        if let Some(h) = &self.rtt_us
            && !h.is_empty()
        {
            self.report.rtt_p50_us = h.value_at_quantile(0.5) as f64;
            self.report.rtt_p99_us = h.value_at_quantile(0.99) as f64;
            self.report.rtt_max_us = h.max() as f64;
            self.report.rtt_count = h.len();
        }
        Ok(self.report)
    }

    /// The faults due at plant time `plant_t`: the link's cut and return, and a restart (the
    /// bridge forgets its Failsafe, its arming and its trip, and says Hello again).
    fn inject_faults(
        &mut self,
        plant_t: f64,
        line: &mut Line,
        state: &mut BridgeState,
        port: &mut dyn EmulatorPort,
    ) -> Result<(), EmulatorError> {
        if line.link.is_some() && self.opts.faults.disconnect_after_s.is_some_and(|t| plant_t >= t) {
            self.report.tx_dropped += line.link.as_ref().map_or(0, |l| l.tx_dropped());
            line.link = None;
            line.out.clear();
            port.disconnect();
            self.report.disconnects += 1;
        }
        if line.link.is_none()
            && self.report.disconnects > self.report.reconnects
            && self.opts.faults.reconnect_after_s.is_some_and(|t| plant_t >= t)
        {
            line.link = Some(port.connect()?);
            self.report.reconnects += 1;
            line.next_hello = Instant::now();
            // One disconnect, one reconnect: do not cut again.
            self.opts.faults.disconnect_after_s = None;
        }
        if self.opts.faults.restart_after_s.is_some_and(|t| plant_t >= t) {
            self.opts.faults.restart_after_s = None;
            self.report.restarts += 1;
            state.failsafe = None;
            state.braking = None;
            state.armed = false;
            state.tripped = false;
            state.code = 0;
            state.last_applied_seq = None;
            line.next_hello = Instant::now();
        }
        Ok(())
    }

    /// Latches sample k at `latched`, runs the braking law on it (rigs/README.md, "Failsafe
    /// braking": at every sampling instant), and sends it with its status (and a Hello when one
    /// is due while unarmed).
    fn latch_and_send(
        &mut self,
        state: &mut BridgeState,
        line: &mut Line,
        plant_t: f64,
        latched: Instant,
        now: Instant,
    ) {
        let mut sample = self.sim.sample(&self.sign);
        sample.t_us = (plant_t * 1e6).round() as u64;
        state.prev_counts = std::mem::replace(&mut state.counts, sample.counts[0]);
        if let Some(b) = &mut state.braking {
            let now_us = latched.saturating_duration_since(state.t0).as_micros() as u64;
            if !b.step(now_us, state.counts, state.prev_counts) {
                state.braking = None;
            }
        }
        let armed = state.armed && !state.tripped && state.braking.is_none();
        sample.status = (if state.tripped { status::WATCHDOG } else { 0 })
            | (if armed { status::ARMED } else { 0 })
            | (if state.failsafe.is_some() { status::FAILSAFE_READY } else { 0 })
            | (if state.braking.is_some() { status::BRAKING } else { 0 });
        self.report.samples_latched += 1;
        state.latest_seq = sample.seq;
        if line.link.is_none() {
            self.report.samples_while_disconnected += 1;
            return;
        }
        if now >= line.next_hello && !state.armed {
            line.next_hello = now + Duration::from_secs(1);
            self.report.hellos += 1;
            self.queue(&mut line.out, &Message::Hello(self.hello()), now, None);
        }
        let sent = self.queue(&mut line.out, &Message::Sample(SampleMsg::from(sample)), now, Some(sample.seq));
        state.sent_at[sample.seq as usize % RTT_SLOTS] = (sample.seq, sent);
    }

    /// Until the next sampling instant `t_next`: sends what is due, takes what the console
    /// sends, and integrates the plant, split wherever the output changes (a Command applied,
    /// a trip inside the period).
    fn serve_period(
        &mut self,
        state: &mut BridgeState,
        line: &mut Line,
        timing: Timing,
        plant_t: f64,
        latched: Instant,
        t_next: Instant,
    ) {
        let period_s = timing.period_s;
        let mut seg_s = 0.0;
        loop {
            let now = Instant::now();
            if let Some(l) = line.link.as_deref_mut() {
                self.flush_due(l, &mut line.out, state);
            }
            if now >= t_next {
                break;
            }
            let wake = line.out.front().map_or(t_next, |o| o.at.min(t_next));
            let got = match line.link.as_deref_mut() {
                Some(l) => match l.recv(wake) {
                    Ok(g) => g,
                    // The console went away (its end of a pty closed): carry on alone.
                    Err(_) => {
                        std::thread::sleep(wake.saturating_duration_since(Instant::now()));
                        None
                    }
                },
                None => {
                    std::thread::sleep(wake.saturating_duration_since(Instant::now()));
                    None
                }
            };
            let arrived = Instant::now();
            let old = self.output(state);
            match got {
                None => {}
                Some(Err(_)) => self.report.bad_frames_received += 1,
                Some(Ok(msg)) => self.on_message(state, &mut line.out, msg, arrived),
            }
            // A trip inside the period cuts the output at once.
            self.check_watchdog(state, arrived, timing.watchdog, plant_t, line.link.is_some(), &mut line.out);
            let new = self.output(state);
            if new != old {
                let at = (arrived.saturating_duration_since(latched).as_secs_f64()).clamp(seg_s, period_s);
                self.hold(state, old, at - seg_s);
                seg_s = at;
            }
        }
        self.hold(state, self.output(state), period_s - seg_s);
    }

    /// One message from the console, as it arrived.
    fn on_message(&mut self, state: &mut BridgeState, out: &mut VecDeque<Outgoing>, msg: Message, arrived: Instant) {
        match msg {
            Message::Command(c) => self.on_command(state, c, arrived),
            Message::Failsafe(f) => self.on_failsafe(state, f, arrived, out),
            Message::Ping(p) => {
                let pong = PongMsg {
                    nonce: p.nonce,
                    console_t_us: p.console_t_us,
                    bridge_t_us: arrived.saturating_duration_since(state.t0).as_micros() as u64,
                };
                self.report.pongs += 1;
                self.queue(out, &Message::Pong(pong), arrived, None);
                // rigs/README.md: while not armed, a Ping is also answered with a Hello, so a
                // console that joins learns who the bridge is at once.
                if !state.armed {
                    self.report.hellos += 1;
                    self.queue(out, &Message::Hello(self.hello()), arrived, None);
                }
            }
            _ => self.report.bad_frames_received += 1,
        }
    }

    /// The DAC code on the output now: the last applied Command's while armed, else 0 V.
    fn output(&self, s: &BridgeState) -> i32 {
        match &s.braking {
            Some(b) => b.code(),
            None if s.armed && !s.tripped => s.code,
            None => 0,
        }
    }

    /// rigs/README.md, "Sequence numbers": apply an armed Command only if current and no older
    /// than the last applied; an unarmed one whatever its seq (stopping is always current).
    fn on_command(&mut self, s: &mut BridgeState, c: CommandMsg, arrived: Instant) {
        let newer = s.last_applied_seq.is_none_or(|last| c.seq.wrapping_sub(last) < 1 << 31);
        if c.armed && !(command_is_current(s.latest_seq, c.seq) && newer) {
            self.report.commands_stale += 1;
            return;
        }
        // The round trip of the first Command answering a sample.
        let slot = &mut s.sent_at[c.seq as usize % RTT_SLOTS];
        if let (seq, Some(sent)) = *slot
            && seq == c.seq
        {
            let us = arrived.saturating_duration_since(sent).as_micros() as u64;
            if let Some(h) = &mut self.rtt_us {
                let _ = h.record(us.max(1));
            }
            slot.1 = None;
        }
        self.report.commands_applied += 1;
        s.last_applied = arrived;
        // The "no older" mark is the last armed Command's: unarmed ones, applied whatever
        // their seq, would otherwise make a bridge restarted under a console refuse every
        // armed Command after a zero command with a seq from before the restart.
        if c.armed {
            s.last_applied_seq = Some(c.seq);
        }
        s.code = c.dac.clamp(self.dac_min, self.dac_max);
        // An unarmed Command keeps the timer alive but does not clear a trip; an armed one
        // clears it and ends braking (the operator re-armed).
        if c.armed {
            s.tripped = false;
            s.braking = None;
        } else if c.brake {
            if s.failsafe.is_none() {
                self.report.brake_flags_unconfigured += 1;
            }
            self.begin_braking(s, arrived);
        }
        s.armed = c.armed;
    }

    /// A trip or a brake Command: braking if a Failsafe is held (and not braking already),
    /// else the cart coasts; either way the stop distance is measured from here.
    fn begin_braking(&mut self, s: &mut BridgeState, now: Instant) {
        if s.braking.is_some() {
            return;
        }
        let x1 = self.sim.plant().positions_m()[0];
        self.report.x1_at_trip_m = Some(x1);
        self.report.v1_at_trip_m_s = Some(self.sim.plant().velocities_m_s()[0]);
        self.report.max_x1_after_trip_m = Some(x1);
        self.report.stop_distance_m = None;
        s.after_trip = Some(x1);
        if let Some(cfg) = s.failsafe {
            let now_us = now.saturating_duration_since(s.t0).as_micros() as u64;
            s.braking = Braking::start(cfg, self.opts.sample_rate_hz, now_us, s.counts, s.prev_counts);
            if s.braking.is_some() {
                self.report.failsafe_trips += 1;
            }
        }
    }

    /// Protocol 1.1: a Failsafe is held and echoed, or refused with Error 0x0006 naming the
    /// offset of the first field the bridge cannot honour (a zero gain, a limit of 0 or beyond
    /// the DAC, a zero time limit), keeping what it had.
    fn on_failsafe(&mut self, s: &mut BridgeState, f: FailsafeMsg, now: Instant, out: &mut VecDeque<Outgoing>) {
        let refused = if f.brake_gain_q16 == 0 {
            Some(2)
        } else if f.brake_limit_dac == 0 || i64::from(f.brake_limit_dac) > i64::from(self.dac_max) {
            Some(6)
        } else if f.brake_max_us == 0 {
            Some(14)
        } else {
            None
        };
        if let Some(offset) = refused {
            let e = Message::Error(ErrorMsg { code: error_code::FAILSAFE_REFUSED, detail: offset });
            self.queue(out, &e, now, None);
            return;
        }
        s.failsafe = Some(f);
        self.report.failsafe_configured = true;
        self.queue(out, &Message::FailsafeAck(f), now, None);
    }

    /// Holds `dac` for `dt_s` and follows the cart after a trip: its highest x1 and where it
    /// first stops.
    fn hold(&mut self, s: &BridgeState, dac: i32, dt_s: f64) {
        self.sim.hold(dac, dt_s);
        let Some(x_trip) = s.after_trip else { return };
        let peak = self.sim.plant().hold_watch().peak_x0_m;
        let m = self.report.max_x1_after_trip_m.get_or_insert(peak);
        *m = m.max(peak);
        let stop_m_s = s.failsafe.map_or(STOPPED_M_S, |f| f64::from(f.v_stop_counts_per_s) / self.counts_per_m);
        if self.report.stop_distance_m.is_none() && self.sim.plant().velocities_m_s()[0].abs() <= stop_m_s {
            self.report.stop_distance_m = Some((self.sim.plant().positions_m()[0] - x_trip).abs());
        }
    }

    fn check_watchdog(
        &mut self,
        s: &mut BridgeState,
        now: Instant,
        watchdog: Duration,
        plant_t: f64,
        linked: bool,
        out: &mut VecDeque<Outgoing>,
    ) {
        if s.tripped || now.saturating_duration_since(s.last_applied) <= watchdog {
            return;
        }
        s.tripped = true;
        s.armed = false;
        self.report.watchdog_trips += 1;
        self.report.last_trip_s = Some(plant_t);
        self.begin_braking(s, now);
        if linked {
            let since = now.saturating_duration_since(s.last_applied).as_micros().min(u128::from(u32::MAX)) as u32;
            let e = Message::Error(ErrorMsg { code: error_code::WATCHDOG, detail: since });
            self.queue(out, &e, now, None);
        }
    }

    /// Applies drop and corruption to one outgoing frame and queues it (with garbage after it)
    /// at its delayed send time. Returns the time it will be sent, `None` if dropped.
    fn queue(
        &mut self,
        out: &mut VecDeque<Outgoing>,
        msg: &Message,
        now: Instant,
        sample_seq: Option<u32>,
    ) -> Option<Instant> {
        let f = self.opts.faults;
        let is_sample = sample_seq.is_some();
        let mut o = Outgoing { at: now, bytes: [0; 64], len: 0, sample_seq };
        o.len = encode_frame(msg, &mut o.bytes[..MAX_FRAME_LEN]).ok()?;
        if f.drop > 0.0 && self.rng.next_f64() < f.drop {
            if is_sample {
                self.report.samples_dropped += 1;
            } else {
                self.report.other_dropped += 1;
            }
            return None;
        }
        if f.corrupt > 0.0 && self.rng.next_f64() < f.corrupt {
            let i = (self.rng.next_u64() % (o.len as u64 - 1)) as usize;
            // XOR with a non-zero value that does not make a 0x00 (which would split the frame).
            loop {
                let v = (self.rng.next_u64() & 0xFF) as u8;
                if v != 0 && o.bytes[i] ^ v != 0 {
                    o.bytes[i] ^= v;
                    break;
                }
            }
            if is_sample {
                self.report.samples_corrupted += 1;
            } else {
                self.report.other_corrupted += 1;
            }
        }
        let delay_ms = f.delay_ms + f.jitter_ms * self.rng.next_f64();
        let mut at = now + Duration::from_secs_f64(delay_ms * 1e-3);
        // In order: a serial line cannot overtake itself, and the sequence rules are tested
        // with drops rather than reordering.
        if let Some(last) = out.back() {
            at = at.max(last.at);
        }
        o.at = at;
        out.push_back(o);
        if f.garbage > 0.0 && self.rng.next_f64() < f.garbage {
            let mut g = Outgoing { at, bytes: [0; 64], len: 1 + (self.rng.next_u64() % 40) as usize, sample_seq: None };
            for b in &mut g.bytes[..g.len] {
                *b = if self.serial {
                    1 + (self.rng.next_u64() % 255) as u8
                } else {
                    (self.rng.next_u64() & 0xFF) as u8
                };
            }
            if self.serial {
                // One run, ended by its own delimiter: exactly one bad frame for the console.
                g.bytes[g.len] = 0;
                g.len += 1;
            } else if g.len <= MAX_FRAME_LEN && g.bytes[g.len - 1] == 0 {
                // A random datagram ending in 0x00 could in principle be a frame; make sure not.
                g.bytes[g.len - 1] = 0x5A;
            }
            self.report.garbage_runs += 1;
            out.push_back(g);
        }
        Some(at)
    }

    fn flush_due(&mut self, link: &mut dyn Transport, out: &mut VecDeque<Outgoing>, state: &mut BridgeState) {
        while out.front().is_some_and(|o| o.at <= Instant::now()) {
            let Some(o) = out.pop_front() else { break };
            // A console that is not there (UDP) or gone (pty) loses frames; that is the link.
            let _ = link.send_bytes(&o.bytes[..o.len]);
            if let Some(seq) = o.sample_seq {
                self.report.samples_sent += 1;
                // The round trip runs from when the frame actually left.
                let slot = &mut state.sent_at[seq as usize % RTT_SLOTS];
                if slot.0 == seq && slot.1.is_some() {
                    slot.1 = Some(Instant::now());
                }
            }
        }
    }
}

/// The bridge's clock: its sampling period and its watchdog.
#[derive(Debug, Clone, Copy)]
struct Timing {
    period: Duration,
    period_s: f64,
    watchdog: Duration,
}

impl Timing {
    fn of(opts: &EmulatorOptions) -> Self {
        let period = Duration::from_secs_f64(1.0 / f64::from(opts.sample_rate_hz));
        Timing { period, period_s: period.as_secs_f64(), watchdog: Duration::from_micros(u64::from(opts.watchdog_us)) }
    }
}

/// The link to the console (none while cut) and what waits to go out on it.
struct Line {
    link: Option<Box<dyn Transport>>,
    out: VecDeque<Outgoing>,
    /// When the next Hello is due while unarmed.
    next_hello: Instant,
}

struct BridgeState {
    /// The bridge clock's origin.
    t0: Instant,
    /// Protocol 1.1: the console's Failsafe, once received.
    failsafe: Option<FailsafeMsg>,
    braking: Option<Braking>,
    /// The last two latched counts of channel 0.
    counts: i32,
    prev_counts: i32,
    /// True x1 at the trip the stop distance is measured from.
    after_trip: Option<f64>,
    code: i32,
    armed: bool,
    tripped: bool,
    last_applied: Instant,
    last_applied_seq: Option<u32>,
    latest_seq: u32,
    /// (seq, when its Sample frame was written).
    sent_at: [(u32, Option<Instant>); RTT_SLOTS],
}

impl BridgeState {
    /// A bridge just started at `t0`: unarmed, no Failsafe, nothing applied.
    fn new(t0: Instant) -> Self {
        BridgeState {
            t0,
            failsafe: None,
            braking: None,
            counts: 0,
            prev_counts: 0,
            after_trip: None,
            code: 0,
            armed: false,
            tripped: false,
            last_applied: t0,
            last_applied_seq: None,
            latest_seq: 0,
            sent_at: [(u32::MAX, None); RTT_SLOTS],
        }
    }
}

/// Runs an emulator on its own thread (tests, and `cartlab emulate` in-process helpers).
pub fn spawn(
    emulator: Emulator,
    mut port: Box<dyn EmulatorPort>,
    stop: Arc<AtomicBool>,
) -> std::thread::JoinHandle<Result<EmulatorReport, EmulatorError>> {
    std::thread::spawn(move || emulator.run(port.as_mut(), &stop))
}
