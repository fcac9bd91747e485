//! The session engine: the only tick loop. Each tick turns one sample into one command —
//! backend → estimator → controller → safety layer → backend — and hands a copy of what
//! happened to the taps (recorder, UI, stats), none of which can delay it.
//!
//! Three pacings (`pacer`): host-paced real time against absolute deadlines (the
//! simulator), rig-paced (a bridge's samples drive the tick), and lock-step as fast as
//! possible (headless experiments). Operator intents arrive on a bounded channel
//! (`handle`) and are validated and applied between ticks (`apply`; `controllers` for the
//! live controllers, [`safety`] for arming); a refused intent changes nothing and is recorded
//! with its reason. The engine is built in one place, `crate::session`.
//!
//! - [`stats`]: loop statistics; [`script`]: timed intents; [`excite`]: the excitation
//!   session's moving set point; `sample_watch`: the console's watchdog over the samples;
//!   `disturbances`: a simulated case's scripted disturbances as events; `monitor`: the
//!   figures of the [`RunSummary`]. Time comes from a [`crate::clock::Clock`].

mod apply;
mod controllers;
mod disturbances;
pub mod excite;
mod handle;
pub mod intent;
mod monitor;
mod pacer;
pub mod safety;
mod sample_watch;
pub mod script;
pub mod stats;

use std::panic::{AssertUnwindSafe, catch_unwind};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{Receiver, sync_channel};
use std::time::{Duration, Instant};

use serde::Serialize;
use thiserror::Error;

use crate::backend::{Backend, BackendPacing, LinkError};
use crate::clock::Clock;
use crate::config::Profile;
use crate::control::ControlError;
use crate::estimator::Estimator;
use crate::host::{cpu_time_s, try_realtime_priority};
use crate::rig::Rig;
use crate::vocab::{
    Command, EventKind, EventRecord, LinkHealth, Notice, RecordMsg, SafetyState, Sample, Tap, TickRecord,
};
use controllers::LiveControllers;
pub use controllers::hold_gap_reason;
use disturbances::DisturbanceLog;
use excite::RunningExcitation;
pub use excite::{Excitation, ExcitationSignal, SignalKind};
pub use handle::{EngineHandle, SendError};
pub use intent::{Edits, Intent, IntentMsg, Param, Refusal, UnknownParam};
pub use monitor::RunSummary;
use monitor::SessionMonitor;
use pacer::Pacer;
use safety::Safety;
use sample_watch::{SampleWatch, Silence};
pub use script::Script;
use stats::{LoopStats, TapDrops};

/// How a host-paced backend is paced.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum LoopMode {
    /// Against absolute deadlines on the host clock.
    RealTime,
    /// As fast as possible; session time is tick × period.
    LockStep,
}

/// How the engine runs: its rate, its pacing, how long, its script and its scheduling.
#[derive(Debug, Clone)]
pub struct EngineOptions {
    /// Loop rate \[Hz\] (finite and > 0): one tick per period.
    pub rate_hz: f64,
    /// Pacing of a host-paced backend (a rig-paced bridge's samples drive the tick instead).
    pub mode: LoopMode,
    /// Stop after this much session time.
    pub duration_s: Option<f64>,
    /// Timed intents, each applied at the tick boundary nearest its time.
    pub script: Script,
    /// Try SCHED_FIFO for the loop thread (falls back quietly).
    pub realtime_priority: bool,
}

/// Why the engine could not be built, or its run ended in failure.
#[derive(Debug, Error)]
pub enum EngineError {
    /// A controller of the family could not be built from the profile.
    #[error(transparent)]
    Control(#[from] ControlError),
    /// The loop rate given \[Hz\], which is not a finite number > 0.
    #[error("the loop rate must be a finite number > 0 Hz, got {0}")]
    Rate(f64),
    /// The loop panicked (the panic's text); the backend was still sent its zero command.
    #[error("the control loop panicked: {0} (a zero command was sent)")]
    Panicked(String),
    /// The loop statistics' histograms could not be created.
    #[error("loop statistics: {0}")]
    Stats(#[from] hdrhistogram::CreationError),
    /// The backend could not start (a bridge's link down, an I/O error).
    #[error("starting the backend: {0}")]
    Start(#[from] LinkError),
}

/// The engine: owns the backend, the controllers, the safety layer and the taps.
pub struct Engine {
    backend: Box<dyn Backend>,
    clock: Box<dyn Clock>,
    rig: Rig,
    live: LiveControllers,
    estimator: Estimator,
    safety: Safety,
    stats: LoopStats,
    monitor: SessionMonitor,
    taps: Vec<Box<dyn Tap>>,
    intents: Receiver<IntentMsg>,
    stop: Arc<AtomicBool>,
    /// Session time 0 for the taps' log times, set when the loop starts (`share_origin`).
    origin: Option<crate::vocab::SessionOrigin>,
    opts: EngineOptions,
    script_pos: usize,
    tick: u64,
    t_s: f64,
    last_seq: u32,
    /// The last command sent was armed: the next unarmed one carries the brake flag.
    driving: bool,
    /// The last tick's estimated x1 \[m\], for judging live edits.
    x1_est_m: Option<f64>,
    /// A tap's failure (the recording's disk full) has been raised.
    tap_failed: bool,
    was_infeasible: bool,
    realtime: bool,
    excitation: Option<RunningExcitation>,
    /// The simulator's scripted disturbances, announced as they begin.
    disturbances: DisturbanceLog,
}

impl Engine {
    /// Builds every controller of the family up front (so a switch costs nothing at the
    /// tick) and returns the engine with its handle.
    pub(crate) fn new(
        backend: Box<dyn Backend>,
        clock: Box<dyn Clock>,
        rig: &Rig,
        profile: &Profile,
        opts: EngineOptions,
    ) -> Result<(Self, EngineHandle), EngineError> {
        if !(opts.rate_hz.is_finite() && opts.rate_hz > 0.0) {
            return Err(EngineError::Rate(opts.rate_hz));
        }
        let (tx, rx) = sync_channel(256);
        let stop = Arc::new(AtomicBool::new(false));
        let engine = Self {
            backend,
            clock,
            rig: rig.clone(),
            live: LiveControllers::new(profile)?,
            estimator: Estimator::new(rig.conv, rig.velocity_cutoff_hz),
            safety: Safety::default(),
            stats: LoopStats::new()?,
            monitor: SessionMonitor::default(),
            taps: Vec::new(),
            intents: rx,
            stop: stop.clone(),
            origin: None,
            opts,
            script_pos: 0,
            tick: 0,
            t_s: 0.0,
            last_seq: 0,
            x1_est_m: None,
            tap_failed: false,
            driving: false,
            was_infeasible: false,
            realtime: false,
            excitation: None,
            disturbances: DisturbanceLog::of(rig.sim.as_ref()),
        };
        Ok((engine, EngineHandle { tx, stop }))
    }

    /// Uses `stop` (e.g. the flag a signal handler raises) as the stop flag of the engine
    /// *and* of `handle`, so `handle.stop()` and the signal stop the same loop.
    pub fn share_stop_flag(&mut self, handle: &mut EngineHandle, stop: Arc<AtomicBool>) {
        self.stop = stop.clone();
        handle.stop = stop;
    }

    /// The session's origin the taps stamp messages with: the engine sets it to the wall
    /// time its loop starts (module `vocab::origin`).
    pub fn share_origin(&mut self, origin: crate::vocab::SessionOrigin) {
        self.origin = Some(origin);
    }

    /// Adds a tap (recorder, live view, console UI): it is offered a copy of every record and
    /// cannot delay the tick.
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
        self.monitor.events.push(e.clone());
        self.emit(RecordMsg::Event(e));
    }

    fn link_health(&mut self) -> Option<LinkHealth> {
        self.backend.diagnostics().map(|d| d.link_health())
    }

    /// Runs until the duration, the stop flag or a panic. The backend is stopped (a zero
    /// command) on every way out.
    pub fn run(mut self) -> Result<RunSummary, EngineError> {
        self.realtime = self.opts.realtime_priority && try_realtime_priority();
        let wall0 = Instant::now();
        let cpu0 = cpu_time_s();
        self.backend.start()?;
        // Session time 0 is now, for every tap's log times.
        if let Some(origin) = &self.origin {
            origin.start_now();
        }
        let outcome = catch_unwind(AssertUnwindSafe(|| self.run_loop()));
        // Whatever happened, the motor is left undriven: the backend's stop contract.
        let last_seq = self.last_seq;
        let brake = self.driving;
        let sent = catch_unwind(AssertUnwindSafe(|| self.backend.stop(last_seq, brake)));
        let message = match &outcome {
            Ok(()) => "session ended: zero command sent".to_string(),
            Err(p) => format!("control loop panicked ({}): zero command sent", panic_text(p)),
        };
        let kind = if outcome.is_ok() { EventKind::Shutdown } else { EventKind::Panic };
        self.event(kind, if matches!(sent, Ok(Ok(()))) { message } else { format!("{message} (the send failed)") });
        self.drain_backend_events();
        let link = self.link_health();
        let snapshot = self.stats.snapshot(self.tick, self.t_s, self.tap_drops(), link);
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
            controller: self.live.kind(),
            max_x1_m: self.monitor.armed.max_x1,
            x1_source: if self.backend.ground_truth().is_some() { "true" } else { "estimated" },
            x_max_m: self.live.x_max(),
            violations: self.monitor.armed.violations,
            infeasible_ticks: s.infeasible_ticks,
            armed_ticks: self.monitor.armed.ticks,
            disarmed_max_x1_m: self.monitor.disarmed.max_x1,
            disarmed_violations: self.monitor.disarmed.violations,
            disarmed_infeasible_ticks: s.disarmed_infeasible_ticks,
            intents_applied: self.monitor.applied,
            intents_refused: self.monitor.refused,
            script_steps_not_run: self.opts.script.steps.len().saturating_sub(self.script_pos),
            events: self.monitor.events.clone(),
            tap_dropped: self.tap_drops().recorder,
            live_dropped: self.tap_drops().live_view,
            realtime_scheduling: self.realtime,
            cpu_percent: if wall > 0.0 { 100.0 * (cpu_time_s() - cpu0) / wall } else { 0.0 },
            link,
        })
    }

    /// Moves what the backend has to say (a bridge's Hello or Error, a link down or up) into
    /// the event log.
    fn drain_backend_events(&mut self) {
        while let Some(Notice { kind, message }) = self.backend.diagnostics().and_then(|d| d.take_event()) {
            // A bridge alarm means the drive is cut or faulty on the rig's side: the console
            // stops driving too, so that the armed Command that clears it is a new arm
            // (rigs/README.md, "Arming and the watchdogs").
            let message = if kind == EventKind::BridgeAlarm && self.safety.drop_arm() {
                format!("{message}: disarmed, re-arm to drive")
            } else {
                message
            };
            self.event(kind, message);
        }
    }

    /// `/loop/stats` once a second of session time.
    fn maybe_emit_stats(&mut self, next_stats_s: &mut f64) {
        if self.t_s >= *next_stats_s {
            *next_stats_s = (self.t_s.floor() + 1.0).max(*next_stats_s + 1.0);
            let link = self.link_health();
            let snap = self.stats.snapshot(self.tick, self.t_s, self.tap_drops(), link);
            self.emit(RecordMsg::Stats(snap));
        }
    }

    /// A recording that stopped (a write failed) is an alarm at once: an experiment without
    /// its record is not what the operator thinks it is, so the rig is disarmed and the session
    /// goes on, unrecorded, until the operator decides. One atomic load per tap and tick.
    fn watch_taps(&mut self) {
        if self.tap_failed {
            return;
        }
        let Some(why) = self.taps.iter().find_map(|t| t.failure().map(str::to_owned)) else { return };
        self.tap_failed = true;
        let was_armed = self.safety.drop_arm();
        self.event(
            EventKind::RecorderFailed,
            format!(
                "recording failed: {why}: {}the session goes on unrecorded",
                if was_armed { "disarmed, " } else { "" }
            ),
        );
    }

    fn tap_drops(&self) -> TapDrops {
        let mut d = TapDrops::default();
        for t in &self.taps {
            if t.is_live_view() {
                d.live_view += t.dropped();
            } else {
                d.recorder += t.dropped();
            }
        }
        d
    }

    /// The zero command answering the last sample (watchdog, shutdown), with the brake flag
    /// if it ends armed driving (rigs/README.md, "Sequence numbers").
    fn send_zero(&mut self) {
        let cmd = if self.driving { Command::stop(self.last_seq) } else { Command::zero(self.last_seq) };
        self.driving = false;
        // A failed send is the link's to report (as a LinkDown event); the loop goes on.
        let _ = self.backend.send(&cmd);
    }

    /// The tick loop: intents, the wait for the period's sample, then either a tick or the
    /// watchdog's verdict on the silence, until the duration or a stop.
    fn run_loop(&mut self) {
        let rig_paced = self.backend.pacing() == BackendPacing::Rig;
        let mut pacer = Pacer::new(self.opts.rate_hz, self.clock.now(), rig_paced, self.opts.mode);
        // A wake-up as late as the watchdog and at least 50 ms is a stall, not a shared host's
        // jitter (this VM's steal reaches tens of ms; a stopped process, seconds).
        let stall_after = pacer.period().mul_f64(f64::from(self.rig.watchdog_periods)).max(Duration::from_millis(50));
        let period_s = pacer.period_s();
        let mut next_stats_s = 1.0;
        let mut last_sample: Option<Sample> = None;
        let mut watch = SampleWatch::new(rig_paced, pacer.period(), self.rig.watchdog_periods, self.clock.now());
        loop {
            if self.stop.load(Ordering::Relaxed) {
                break;
            }
            let t_next = pacer.session_time(self.tick, self.t_s);
            if let Some(d) = self.opts.duration_s
                && t_next >= d - 1e-9
            {
                break;
            }
            self.t_s = t_next;
            self.watch_taps();
            self.apply_pending_intents();
            while let Some(text) = self.disturbances.take_due(self.t_s, 0.5 / self.opts.rate_hz) {
                self.event(EventKind::Push, text);
            }

            let slot = pacer.wait(self.tick, self.clock.as_ref(), stall_after);
            if let Some(late) = slot.stalled {
                self.on_stall(late);
            }
            let recv_deadline = watch.recv_deadline(slot.recv_deadline, self.clock.now());
            let sample = self.backend.recv(recv_deadline);
            let received = self.clock.now();
            self.drain_backend_events();
            // Rig-paced, session time is host time since the start: it keeps advancing through a
            // dead link, so scripts, plots and the watchdog share one clock. The estimator's dt
            // is the bridge's own clock (`t_us` differences), below.
            if rig_paced {
                self.t_s = pacer.since_start(received);
            }
            let Ok(Some(sample)) = sample else {
                // No sample this period (rig-paced), or a link that is down (the backend
                // reports that as an event). The clock moves on to the deadline so a test
                // clock advances like the real one.
                self.clock.sleep_until(recv_deadline);
                let now = self.clock.now();
                if rig_paced {
                    // A link that is down fails at once; the period it misses ends now.
                    self.t_s = pacer.since_start(now);
                }
                self.on_silence(&mut watch, now, period_s);
                // Loop health keeps coming while the link is dead: it is when the operator
                // most needs to see it (the console's header reads it from here).
                self.maybe_emit_stats(&mut next_stats_s);
                continue;
            };
            if watch.arrived(received) {
                self.on_samples_back();
            }
            pacer.sample_arrived(received);
            let dt = match (&last_sample, rig_paced) {
                // A bridge clock that did not advance (the backend flags it): the nominal period.
                (Some(prev), true) if sample.t_us <= prev.t_us => period_s,
                (Some(prev), true) => (sample.t_us - prev.t_us) as f64 * 1e-6,
                (Some(_), false) => period_s,
                (None, _) => 0.0,
            };
            self.process(sample, dt.max(0.0), received, slot.period_error_us);
            last_sample = Some(sample);
            self.tick += 1;
            if pacer.missed_deadline(self.clock.now()) {
                self.stats.missed_deadlines += 1;
            }
            self.maybe_emit_stats(&mut next_stats_s);
        }
    }

    /// The loop was held up for `late` (a stopped process, a host stall): disarmed, no
    /// catch-up ticks.
    fn on_stall(&mut self, late: Duration) {
        let was_armed = self.safety.drop_arm();
        self.estimator.reset();
        self.event(
            EventKind::Stall,
            format!(
                "the loop was held up for {:.3} s (a stopped process or a host stall): {}no catch-up ticks",
                late.as_secs_f64(),
                if was_armed { "disarmed, re-arm to drive; " } else { "" }
            ),
        );
    }

    /// A period with no sample, ended at `now`: ridden through, or the watchdog trips (zero
    /// command, said once) and keeps the zero command going while the silence lasts.
    fn on_silence(&mut self, watch: &mut SampleWatch, now: Instant, period_s: f64) {
        match watch.missed(now) {
            Silence::RiddenThrough => {}
            Silence::Trips => {
                self.safety.trip_watchdog();
                self.estimator.reset();
                self.send_zero();
                let silent_ms = now.saturating_duration_since(watch.last_arrival).as_secs_f64() * 1e3;
                self.event(
                    EventKind::WatchdogTrip,
                    format!(
                        "no sample for {silent_ms:.1} ms ({} missing tolerated at {:.0} Hz): zero command",
                        watch.tolerated,
                        1.0 / period_s
                    ),
                );
            }
            Silence::StillTripped => self.send_zero(),
        }
    }

    /// The first sample after a trip: the watchdog clears to disarmed (an e-stop stays
    /// latched); the console never re-arms by itself.
    fn on_samples_back(&mut self) {
        let latched = self.safety.state() == SafetyState::EStop;
        self.safety.clear_watchdog();
        let msg = if latched {
            "samples are back: the e-stop stays latched"
        } else {
            "samples are back: disarmed, re-arm to drive"
        };
        self.event(EventKind::WatchdogClear, msg.into());
    }

    /// One tick: estimate, control, safety, send, record.
    fn process(&mut self, sample: Sample, dt: f64, received: Instant, period_error_us: Option<f64>) {
        self.move_excitation();
        let channels = (sample.channels as usize).min(self.rig.conv.channels);
        let est = self.estimator.update(&sample.counts[..channels], dt);
        self.x1_est_m = Some(est.x_m[0]);
        let report = self
            .live
            .active_mut()
            .step(&[est.x_m[0], est.v_m_s[0]], if dt > 0.0 { dt } else { 1.0 / self.opts.rate_hz });

        // Safety layer, independent of the QP.
        let verdict = self.safety.judge(est.x_m[0], est.v_m_s[0], report.u[0], self.rig.x_hard_m);
        if let Some(Notice { kind, message }) = verdict.event {
            self.event(kind, message);
        }
        // An excitation moves x_d only while the controller drives the cart: the travel limit,
        // a watchdog or an alarm that stops the drive ends it, as a disarm does (spec §10.1).
        if !verdict.drive && self.excitation.is_some() {
            self.end_excitation("stopped: the cart is no longer driven");
        }
        let dac =
            if verdict.drive { self.rig.conv.force_to_dac_toward(report.u[0], report.round_toward[0]) } else { 0 };
        self.live.commanded(self.rig.conv.dac_to_force(dac));
        // The first unarmed command after armed ones asks the rig to brake, whatever ended the
        // driving (a disarm, an e-stop, the travel limit, a bridge alarm).
        let cmd = Command { seq: sample.seq, dac, armed: verdict.drive, brake: self.driving && !verdict.drive };
        self.driving = verdict.drive;
        // A simulator measures the true x1 over the hold this command starts against the
        // x_max in force.
        let x_max = self.live.x_max();
        if let Some(g) = self.backend.ground_truth_mut() {
            g.watch_level(x_max);
        }
        // The control step ends here: `send` may be the simulator advancing its plant.
        let stepped = self.clock.now();
        let _ = self.backend.send(&cmd);
        self.last_seq = sample.seq;
        let sent = self.clock.now();
        let latency_us = sent.saturating_duration_since(received).as_secs_f64() * 1e6;
        let step_us = stepped.saturating_duration_since(received).as_secs_f64() * 1e6;
        self.stats.record_tick(period_error_us, latency_us, report.solve_time_us, step_us);
        // Counted over armed ticks, where the braking is driven; the disarmed ones apart
        // (issue 26: a disarmed cart sliding past x_max is no verdict on the controller).
        let armed = self.safety.state() == SafetyState::Armed;
        if report.fallback && armed {
            self.stats.infeasible_ticks += 1;
            if !self.was_infeasible {
                // A solver that failed says why (clarabel refusing the tick's data, a QP of
                // the wrong shape): the operator sees the cause, not only the status.
                let cause = match self.live.active().solver_error() {
                    Some(e) if report.status == crate::control::QpStatus::SolverFailed => format!(" ({e})"),
                    _ => String::new(),
                };
                self.event(EventKind::Infeasible, format!("QP {:?}{cause}: full braking", report.status));
            }
        } else if report.fallback {
            self.stats.disarmed_infeasible_ticks += 1;
        }
        self.was_infeasible = report.fallback && armed;

        let truth = self.backend.ground_truth().map(|g| g.truth());
        // The true peak over the hold where the backend knows it, else the estimate.
        let x1 = truth.map(|t| t.x1_peak_m).unwrap_or(est.x_m[0]);
        self.monitor.observe_x1(x1, x_max, 1.0 / self.rig.conv.counts_per_m[0], armed);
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
            x_d_m: self.live.x_d(),
            x_max_m: self.live.x_max(),
            report,
            dac,
            u_sent_n: self.rig.conv.dac_to_force(dac),
            safety: self.safety.state(),
            latency_us,
            period_error_us: period_error_us.unwrap_or(0.0),
        };
        self.emit(RecordMsg::Tick(record));
    }
}

fn panic_text(p: &Box<dyn std::any::Any + Send>) -> String {
    p.downcast_ref::<&str>()
        .map(|s| s.to_string())
        .or_else(|| p.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "unknown panic".into())
}
