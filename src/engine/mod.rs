//! The session engine: the only tick loop. Each tick turns one sample into one command —
//! backend → estimator → controller → safety layer → backend — and hands a copy of what
//! happened to the taps (recorder, UI, stats), none of which can delay it.
//!
//! Three pacings: host-paced real time against absolute deadlines (the simulator), rig-paced
//! (a bridge's samples drive the tick), and lock-step as fast as possible (headless
//! experiments). Operator intents arrive on a bounded channel and are validated and applied
//! between ticks; a refused intent changes nothing and is recorded with its reason.

pub mod clock;
pub mod intent;
pub mod safety;
pub mod script;
pub mod stats;

use std::panic::{AssertUnwindSafe, catch_unwind};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{Receiver, SyncSender, TrySendError, sync_channel};
use std::time::{Duration, Instant};

use serde::Serialize;
use thiserror::Error;

use crate::backend::{Backend, BackendPacing, Command, Sample};
use crate::config::Profile;
use crate::control::{CartController, ControlError, ControllerKind, QpSettings};
use crate::estimator::Estimator;
use crate::record::{
    EventKind, EventRecord, IntentSource, LinkHealth, ParamRecord, RecordMsg, SafetyState, TickRecord,
};
use crate::rig::Rig;
use clock::Clock;
pub use intent::{Intent, IntentMsg, Param};
use safety::Safety;
pub use script::Script;
use stats::LoopStats;

/// A consumer of the engine's records that must never block the loop.
pub trait Tap: Send {
    /// Offers a record; a tap that cannot take it now drops it and counts.
    fn offer(&self, msg: &RecordMsg);
    /// Records this tap has dropped so far.
    fn dropped(&self) -> u64;
}

/// A bounded channel as a tap (the console's UI, tests).
pub struct ChannelTap {
    tx: SyncSender<RecordMsg>,
    dropped: Arc<AtomicU64>,
}

impl ChannelTap {
    /// A tap and the receiving end, holding at most `capacity` records.
    pub fn new(capacity: usize) -> (Self, Receiver<RecordMsg>, Arc<AtomicU64>) {
        let (tx, rx) = sync_channel(capacity);
        let dropped = Arc::new(AtomicU64::new(0));
        (Self { tx, dropped: dropped.clone() }, rx, dropped)
    }
}

impl Tap for ChannelTap {
    fn offer(&self, msg: &RecordMsg) {
        if let Err(TrySendError::Full(_) | TrySendError::Disconnected(_)) = self.tx.try_send(msg.clone()) {
            self.dropped.fetch_add(1, Ordering::Relaxed);
        }
    }
    fn dropped(&self) -> u64 {
        self.dropped.load(Ordering::Relaxed)
    }
}

/// How a host-paced backend is paced.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum LoopMode {
    /// Against absolute deadlines on the host clock.
    RealTime,
    /// As fast as possible; session time is tick × period.
    LockStep,
}

#[derive(Debug, Clone)]
pub struct EngineOptions {
    pub rate_hz: f64,
    pub mode: LoopMode,
    /// Stop after this much session time.
    pub duration_s: Option<f64>,
    pub script: Script,
    /// Try SCHED_FIFO for the loop thread (falls back quietly).
    pub realtime_priority: bool,
}

#[derive(Debug, Error)]
pub enum EngineError {
    #[error(transparent)]
    Control(#[from] ControlError),
    #[error("the loop rate must be a finite number > 0 Hz, got {0}")]
    Rate(f64),
    #[error("the control loop panicked: {0} (a zero command was sent)")]
    Panicked(String),
    #[error("loop statistics: {0}")]
    Stats(String),
    #[error("simulated rig: {0}")]
    Sim(#[from] crate::plant::PlantError),
}

/// Sends intents to a running engine and asks it to stop. Cheap to clone; never blocks.
#[derive(Clone)]
pub struct EngineHandle {
    tx: SyncSender<IntentMsg>,
    stop: Arc<AtomicBool>,
}

impl EngineHandle {
    /// Queues an intent for the next tick boundary; refused at once if the queue is full.
    pub fn send(&self, intent: Intent, source: IntentSource) -> Result<(), String> {
        self.tx.try_send(IntentMsg { intent, source }).map_err(|e| match e {
            TrySendError::Full(_) => "the engine is busy: intent not queued".to_string(),
            TrySendError::Disconnected(_) => "the engine has stopped".to_string(),
        })
    }
    pub fn stop(&self) {
        self.stop.store(true, Ordering::SeqCst);
    }
    pub fn stop_flag(&self) -> Arc<AtomicBool> {
        self.stop.clone()
    }
}

impl Engine {
    /// Uses `stop` (e.g. the flag a signal handler raises) as the stop flag of the engine
    /// *and* of `handle`, so `handle.stop()` and the signal stop the same loop.
    pub fn share_stop_flag(&mut self, handle: &mut EngineHandle, stop: Arc<AtomicBool>) {
        self.stop = stop.clone();
        handle.stop = stop;
    }
}

/// What a run did (printed by `cartlab run --headless`).
#[derive(Debug, Clone, Serialize)]
pub struct RunSummary {
    pub backend: String,
    pub mode: String,
    pub rate_hz: f64,
    pub ticks: u64,
    pub duration_s: f64,
    pub period_error_p50_us: f64,
    pub period_error_p99_us: f64,
    pub period_error_max_us: f64,
    pub missed_deadlines: u64,
    pub step_p50_us: f64,
    pub step_p99_us: f64,
    pub solve_p99_us: f64,
    pub latency_p99_us: f64,
    pub controller: ControllerKind,
    /// Largest x1 (true where the backend knows it, else estimated) [m].
    pub max_x1_m: f64,
    pub x1_source: &'static str,
    pub x_max_m: f64,
    /// Ticks where x1 exceeded the x_max then in force by more than one encoder count.
    pub violations: u64,
    pub infeasible_ticks: u64,
    pub intents_applied: u64,
    pub intents_refused: u64,
    pub events: Vec<EventRecord>,
    pub tap_dropped: u64,
    pub realtime_scheduling: bool,
    /// Process CPU time over wall time [% of one core].
    pub cpu_percent: f64,
    /// The bridge link's health at the end (bridges only).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub link: Option<LinkHealth>,
}

/// The engine: owns the backend, the controllers, the safety layer and the taps.
pub struct Engine {
    backend: Box<dyn Backend>,
    clock: Box<dyn Clock>,
    rig: Rig,
    settings: QpSettings,
    x_max: f64,
    controllers: Vec<CartController>,
    stale: Vec<bool>,
    active: usize,
    estimator: Estimator,
    safety: Safety,
    stats: LoopStats,
    taps: Vec<Box<dyn Tap>>,
    intents: Receiver<IntentMsg>,
    stop: Arc<AtomicBool>,
    opts: EngineOptions,
    script_pos: usize,
    tick: u64,
    t_s: f64,
    last_seq: u32,
    max_x1: f64,
    violations: u64,
    applied: u64,
    refused: u64,
    events: Vec<EventRecord>,
    was_infeasible: bool,
    realtime: bool,
}

fn kind_index(kind: ControllerKind) -> usize {
    ControllerKind::ALL.iter().position(|k| *k == kind).unwrap_or(0)
}

impl Engine {
    /// Builds every controller of the family up front (so a switch costs nothing at the
    /// tick) and returns the engine with its handle.
    pub fn new(
        backend: Box<dyn Backend>,
        clock: Box<dyn Clock>,
        rig: &Rig,
        profile: &Profile,
        opts: EngineOptions,
    ) -> Result<(Self, EngineHandle), EngineError> {
        if !(opts.rate_hz.is_finite() && opts.rate_hz > 0.0) {
            return Err(EngineError::Rate(opts.rate_hz));
        }
        let controllers =
            ControllerKind::ALL.iter().map(|k| profile.with_kind(*k).controller()).collect::<Result<Vec<_>, _>>()?;
        let (tx, rx) = sync_channel(256);
        let stop = Arc::new(AtomicBool::new(false));
        let engine = Self {
            backend,
            clock,
            rig: rig.clone(),
            settings: profile.settings.clone(),
            x_max: profile.x_max,
            stale: vec![false; controllers.len()],
            controllers,
            active: kind_index(profile.settings.kind),
            estimator: Estimator::new(rig.conv, rig.velocity_cutoff_hz),
            safety: Safety::default(),
            stats: LoopStats::new().map_err(|e| EngineError::Stats(e.to_string()))?,
            taps: Vec::new(),
            intents: rx,
            stop: stop.clone(),
            opts,
            script_pos: 0,
            tick: 0,
            t_s: 0.0,
            last_seq: 0,
            max_x1: f64::MIN,
            violations: 0,
            applied: 0,
            refused: 0,
            events: Vec::new(),
            was_infeasible: false,
            realtime: false,
        };
        Ok((engine, EngineHandle { tx, stop }))
    }

    pub fn add_tap(&mut self, tap: Box<dyn Tap>) {
        self.taps.push(tap);
    }

    fn emit(&self, msg: RecordMsg) {
        for tap in &self.taps {
            tap.offer(&msg);
        }
    }

    fn event(&mut self, kind: EventKind, message: String) {
        let e = EventRecord { tick: self.tick, t_s: self.t_s, kind, message };
        self.events.push(e.clone());
        self.emit(RecordMsg::Event(e));
    }

    /// Runs until the duration, the stop flag or a panic. A zero command is sent on every
    /// way out.
    pub fn run(mut self) -> Result<RunSummary, EngineError> {
        self.realtime = self.opts.realtime_priority && try_realtime_priority();
        let wall0 = Instant::now();
        let cpu0 = cpu_time_s();
        let outcome = catch_unwind(AssertUnwindSafe(|| self.run_loop()));
        // Whatever happened, the motor is left undriven (issue: safety layer).
        let zero = Command { seq: self.last_seq, dac: 0, armed: false };
        let sent = catch_unwind(AssertUnwindSafe(|| self.backend.send(&zero)));
        let message = match &outcome {
            Ok(()) => "session ended: zero command sent".to_string(),
            Err(p) => format!("control loop panicked ({}): zero command sent", panic_text(p)),
        };
        let kind = if outcome.is_ok() { EventKind::Shutdown } else { EventKind::Panic };
        self.event(kind, if matches!(sent, Ok(Ok(()))) { message } else { format!("{message} (the send failed)") });
        self.drain_backend_events();
        let snapshot = self.stats.snapshot(self.t_s, self.tap_dropped(), self.backend.link_health());
        self.emit(RecordMsg::Stats(snapshot));
        if let Err(p) = outcome {
            return Err(EngineError::Panicked(panic_text(&p)));
        }
        let wall = wall0.elapsed().as_secs_f64();
        let s = snapshot;
        Ok(RunSummary {
            backend: self.backend.describe(),
            mode: match (self.backend.pacing(), self.opts.mode) {
                (BackendPacing::Rig, _) => "rig-paced".into(),
                (_, LoopMode::RealTime) => "real-time".into(),
                (_, LoopMode::LockStep) => "lock-step".into(),
            },
            rate_hz: self.opts.rate_hz,
            ticks: s.ticks,
            duration_s: self.t_s,
            period_error_p50_us: s.period_error_p50_us,
            period_error_p99_us: s.period_error_p99_us,
            period_error_max_us: s.period_error_max_us,
            missed_deadlines: s.missed_deadlines,
            step_p50_us: s.step_p50_us,
            step_p99_us: s.step_p99_us,
            solve_p99_us: s.solve_p99_us,
            latency_p99_us: s.latency_p99_us,
            controller: ControllerKind::ALL[self.active],
            max_x1_m: self.max_x1,
            x1_source: if self.backend.truth().is_some() { "true" } else { "estimated" },
            x_max_m: self.x_max,
            violations: self.violations,
            infeasible_ticks: s.infeasible_ticks,
            intents_applied: self.applied,
            intents_refused: self.refused,
            events: self.events.clone(),
            tap_dropped: self.tap_dropped(),
            realtime_scheduling: self.realtime,
            cpu_percent: if wall > 0.0 { 100.0 * (cpu_time_s() - cpu0) / wall } else { 0.0 },
            link: self.backend.link_health(),
        })
    }

    /// Moves what the backend has to say (a bridge's Hello or Error, a link down or up) into
    /// the event log.
    fn drain_backend_events(&mut self) {
        while let Some((kind, message)) = self.backend.take_event() {
            self.event(kind, message);
        }
    }

    /// `/loop/stats` once a second of session time.
    fn maybe_emit_stats(&mut self, next_stats_s: &mut f64) {
        if self.t_s >= *next_stats_s {
            *next_stats_s = (self.t_s.floor() + 1.0).max(*next_stats_s + 1.0);
            let snap = self.stats.snapshot(self.t_s, self.tap_dropped(), self.backend.link_health());
            self.emit(RecordMsg::Stats(snap));
        }
    }

    fn tap_dropped(&self) -> u64 {
        self.taps.iter().map(|t| t.dropped()).sum()
    }

    fn run_loop(&mut self) {
        let period = Duration::from_secs_f64(1.0 / self.opts.rate_hz);
        let period_s = period.as_secs_f64();
        let rig_paced = self.backend.pacing() == BackendPacing::Rig;
        let start = self.clock.now();
        let mut next_stats_s = 1.0;
        let mut last_sample: Option<(Sample, Instant)> = None;
        let mut missing = 0u32;
        let mut deadline = start;
        loop {
            if self.stop.load(Ordering::Relaxed) {
                break;
            }
            // Host-paced, the session time of the tick about to run is tick × period; rig-paced
            // it is the rig's clock, known once its sample arrives.
            let t_next = if rig_paced { self.t_s } else { self.tick as f64 * period_s };
            if let Some(d) = self.opts.duration_s
                && t_next >= d - 1e-9
            {
                break;
            }
            self.t_s = t_next;
            self.apply_pending_intents();

            // Pacing.
            let mut period_error_us = None;
            let recv_deadline = if rig_paced {
                deadline += period;
                deadline
            } else {
                deadline = start + period.mul_f64(self.tick as f64);
                if self.opts.mode == LoopMode::RealTime {
                    self.clock.sleep_until(deadline);
                    period_error_us = Some(self.clock.now().saturating_duration_since(deadline).as_secs_f64() * 1e6);
                }
                deadline
            };
            let sample = self.backend.recv(recv_deadline);
            let received = self.clock.now();
            self.drain_backend_events();
            // Rig-paced, session time is host time since the start: it keeps advancing through a
            // dead link, so scripts, plots and the watchdog share one clock. The estimator's dt
            // is the bridge's own clock (`t_us` differences), below.
            if rig_paced {
                self.t_s = received.saturating_duration_since(start).as_secs_f64();
            }
            let sample = match sample {
                Ok(Some(s)) => s,
                Ok(None) | Err(_) => {
                    // No sample this period (rig-paced), or a link that is down (the backend
                    // reports that as an event). The clock moves on to the deadline so a test
                    // clock advances like the real one.
                    self.clock.sleep_until(recv_deadline);
                    if rig_paced {
                        // A link that is down fails at once; the period it misses ends now.
                        self.t_s = self.clock.now().saturating_duration_since(start).as_secs_f64();
                    }
                    missing += 1;
                    if missing >= self.rig.watchdog_periods && self.safety.state() != SafetyState::Watchdog {
                        self.safety.trip_watchdog();
                        self.estimator.reset();
                        let _ = self.backend.send(&Command { seq: self.last_seq, dac: 0, armed: false });
                        self.event(EventKind::WatchdogTrip, format!("no sample for {missing} periods: zero command"));
                    } else if self.safety.state() == SafetyState::Watchdog {
                        let _ = self.backend.send(&Command { seq: self.last_seq, dac: 0, armed: false });
                    }
                    // Loop health keeps coming while the link is dead: it is when the operator
                    // most needs to see it (the console's header reads it from here).
                    self.maybe_emit_stats(&mut next_stats_s);
                    continue;
                }
            };
            if self.safety.state() == SafetyState::Watchdog {
                self.safety.clear_watchdog();
                self.event(EventKind::WatchdogClear, "samples are back: disarmed, re-arm to drive".into());
            }
            missing = 0;
            if rig_paced {
                deadline = received;
            }
            let dt = match (&last_sample, rig_paced) {
                (Some((prev, _)), true) => (sample.t_us.saturating_sub(prev.t_us)) as f64 * 1e-6,
                (Some(_), false) => period_s,
                (None, _) => 0.0,
            };
            self.process(sample, dt.max(0.0), received, period_error_us);
            last_sample = Some((sample, received));
            self.tick += 1;
            if !rig_paced {
                // A tick whose command went out after the next deadline missed it.
                if self.opts.mode == LoopMode::RealTime && self.clock.now() > deadline + period {
                    self.stats.missed_deadlines += 1;
                }
            }
            self.maybe_emit_stats(&mut next_stats_s);
        }
    }

    /// One tick: estimate, control, safety, send, record.
    fn process(&mut self, sample: Sample, dt: f64, received: Instant, period_error_us: Option<f64>) {
        let channels = (sample.channels as usize).min(self.rig.conv.channels);
        let est = self.estimator.update(&sample.counts[..channels], dt);
        let ctl = &mut self.controllers[self.active];
        let report = ctl.step(&[est.x_m[0], est.v_m_s[0]], if dt > 0.0 { dt } else { 1.0 / self.opts.rate_hz });

        // Safety layer, independent of the QP.
        let verdict = self.safety.judge(est.x_m[0], est.v_m_s[0], report.u[0], self.rig.x_hard_m);
        if let Some((kind, message)) = verdict.event {
            self.event(kind, message);
        }
        let dac = if verdict.drive { self.rig.conv.force_to_dac(report.u[0]) } else { 0 };
        let cmd = Command { seq: sample.seq, dac, armed: verdict.drive };
        let _ = self.backend.send(&cmd);
        self.last_seq = sample.seq;
        let sent = self.clock.now();
        let latency_us = sent.saturating_duration_since(received).as_secs_f64() * 1e6;
        self.stats.record_tick(period_error_us, latency_us, report.solve_time_us, latency_us);
        if report.fallback {
            self.stats.infeasible_ticks += 1;
            if !self.was_infeasible {
                self.event(EventKind::Infeasible, format!("QP {:?}: full braking", report.status));
            }
        }
        self.was_infeasible = report.fallback;

        let truth = self.backend.truth();
        let x1 = truth.map(|t| t.x_m[0]).unwrap_or(est.x_m[0]);
        self.max_x1 = self.max_x1.max(x1);
        if x1 > self.x_max + 1.0 / self.rig.conv.counts_per_m[0] {
            self.violations += 1;
        }
        let record = TickRecord {
            tick: self.tick,
            t_s: self.t_s,
            sample_seq: sample.seq,
            sample_t_us: sample.t_us,
            counts: sample.counts,
            channels: sample.channels,
            status: sample.status,
            x_m: est.x_m,
            v_m_s: est.v_m_s,
            truth,
            x_d_m: self.settings.y_d[0],
            x_max_m: self.x_max,
            report,
            dac,
            u_sent_n: self.rig.conv.dac_to_force(dac),
            safety: self.safety.state(),
            latency_us,
            period_error_us: period_error_us.unwrap_or(0.0),
        };
        self.emit(RecordMsg::Tick(record));
    }

    fn apply_pending_intents(&mut self) {
        while let Some(&(at, intent)) = self.opts.script.steps.get(self.script_pos) {
            if at > self.t_s + 0.5 / self.opts.rate_hz {
                break;
            }
            self.script_pos += 1;
            self.apply(IntentMsg { intent, source: IntentSource::Script });
        }
        while let Ok(msg) = self.intents.try_recv() {
            self.apply(msg);
        }
    }

    /// Validates and applies one intent at the tick boundary; records it either way.
    fn apply(&mut self, msg: IntentMsg) {
        let result = self.try_apply(msg.intent);
        let (applied, reason) = match result {
            Ok(Some((kind, message))) => {
                self.event(kind, message);
                (true, None)
            }
            Ok(None) => (true, None),
            Err(reason) => {
                self.event(EventKind::Refused, format!("{}: {reason}", msg.intent));
                (false, Some(reason))
            }
        };
        if applied {
            self.applied += 1;
        } else {
            self.refused += 1;
        }
        let record = ParamRecord {
            tick: self.tick,
            t_s: self.t_s,
            source: msg.source,
            intent: msg.intent.to_string(),
            applied,
            reason,
            controller: ControllerKind::ALL[self.active],
            x_d_m: self.settings.y_d[0],
            x_max_m: self.x_max,
            delta1_max: self.settings.uncertainty.delta1_max,
            delta2_max: self.settings.uncertainty.delta2_max,
        };
        self.emit(RecordMsg::Param(record));
    }

    fn try_apply(&mut self, intent: Intent) -> Result<Option<(EventKind, String)>, String> {
        match intent {
            Intent::Arm | Intent::Disarm | Intent::EStop | Intent::Reset => {
                let out = self.safety.request(intent)?;
                if intent == Intent::Reset {
                    for c in &mut self.controllers {
                        c.reset_monitor();
                    }
                }
                Ok(out)
            }
            Intent::SelectController(kind) => {
                let i = kind_index(kind);
                if self.stale[i] {
                    let mut s = self.settings.clone();
                    s.kind = kind;
                    self.controllers[i].reconfigure(s).map_err(|e| e.to_string())?;
                    self.controllers[i].barrier_mut().limit = self.x_max;
                    self.stale[i] = false;
                }
                let from = ControllerKind::ALL[self.active];
                self.active = i;
                self.settings.kind = kind;
                Ok(Some((EventKind::ControllerChanged, format!("{from} → {kind}"))))
            }
            Intent::Set(param, value) => {
                let mut s = self.settings.clone();
                let mut x_max = self.x_max;
                param.set(&mut s, &mut x_max, value)?;
                s.validate(1).map_err(|e| e.to_string())?;
                self.controllers[self.active].reconfigure(s.clone()).map_err(|e| e.to_string())?;
                self.controllers[self.active].barrier_mut().limit = x_max;
                for (i, stale) in self.stale.iter_mut().enumerate() {
                    *stale = i != self.active;
                }
                self.settings = s;
                self.x_max = x_max;
                Ok(None)
            }
        }
    }
}

fn panic_text(p: &Box<dyn std::any::Any + Send>) -> String {
    p.downcast_ref::<&str>()
        .map(|s| s.to_string())
        .or_else(|| p.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "unknown panic".into())
}

/// SCHED_FIFO for the calling thread where permitted; `false` (and nothing changed) where not.
pub fn try_realtime_priority() -> bool {
    #[cfg(target_os = "linux")]
    {
        let param = libc::sched_param { sched_priority: 50 };
        // SAFETY: plain syscall on the calling thread with a valid parameter struct.
        unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) == 0 }
    }
    #[cfg(not(target_os = "linux"))]
    {
        false
    }
}

/// User + system CPU time of the process [s].
fn cpu_time_s() -> f64 {
    // SAFETY: getrusage fills the struct we own.
    unsafe {
        let mut u: libc::rusage = std::mem::zeroed();
        if libc::getrusage(libc::RUSAGE_SELF, &mut u) != 0 {
            return 0.0;
        }
        let t = |tv: libc::timeval| tv.tv_sec as f64 + tv.tv_usec as f64 * 1e-6;
        t(u.ru_utime) + t(u.ru_stime)
    }
}

/// Builds the engine for a simulated rig (`--sim`).
pub fn sim_engine(
    rig: &Rig,
    profile: &Profile,
    opts: EngineOptions,
    clock: Box<dyn Clock>,
) -> Result<(Engine, EngineHandle), EngineError> {
    let label = format!("SIM {}", rig.name);
    let backend = crate::sim::SimBackend::new(rig, opts.rate_hz, label)?;
    Engine::new(Box::new(backend), clock, rig, profile, opts)
}
