//! What a run did, as the operator reads it at the end: the session monitor keeps the
//! figures the loop does not need (worst x1 against x_max, intents applied and refused, the
//! event log) and [`RunSummary`] is what `cartlab run --headless` prints.

use serde::Serialize;

use crate::control::ControllerKind;
use crate::vocab::{EventRecord, LinkHealth};

/// What a run did (printed by `cartlab run --headless`).
#[derive(Debug, Clone, Serialize)]
pub struct RunSummary {
    /// The backend as it describes itself ("SIM case 2", "serial /dev/ttyACM0").
    pub backend: String,
    /// How the ticks were paced: `rig-paced`, `real-time` or `lock-step`.
    pub mode: String,
    /// Loop rate \[Hz\].
    pub rate_hz: f64,
    /// Ticks run: samples turned into commands.
    pub ticks: u64,
    /// Session time at the end \[s\].
    pub duration_s: f64,
    /// Median lateness of a wake-up against its deadline \[µs\] (host-paced real time; else 0).
    pub period_error_p50_us: f64,
    /// 99th percentile of the wake-ups' lateness against their deadlines \[µs\].
    pub period_error_p99_us: f64,
    /// Largest lateness of a wake-up against its deadline \[µs\].
    pub period_error_max_us: f64,
    /// Host-paced real-time ticks whose command went out after the next tick's deadline.
    pub missed_deadlines: u64,
    /// The control step: sample arrival → just before the send \[µs\].
    pub step_p50_us: f64,
    /// 99th percentile of the control step \[µs\].
    pub step_p99_us: f64,
    /// 99th percentile of the QP's solve time \[µs\].
    pub solve_p99_us: f64,
    /// Sample → just after the send (on the simulator, with its integration) \[µs\].
    pub latency_p99_us: f64,
    /// The controller in charge at the end.
    pub controller: ControllerKind,
    /// Largest x1 over the armed ticks \[m\] (`None`: never armed): where the backend knows
    /// the truth (the simulator), the true peak over each hold, seen on the plant's RK4
    /// substeps; else the estimate at each tick.
    pub max_x1_m: Option<f64>,
    /// Where `max_x1_m` comes from: `true` (the simulator's truth) or `estimated`.
    pub x1_source: &'static str,
    /// The x_max in force at the end \[m\].
    pub x_max_m: f64,
    /// Armed ticks whose x1 (the true peak over the hold, where known) exceeded the x_max
    /// then in force by more than one encoder count.
    pub violations: u64,
    /// Armed ticks whose QP had no solution (full braking).
    pub infeasible_ticks: u64,
    /// Ticks run armed.
    pub armed_ticks: u64,
    /// The same figures over the ticks not armed (disarmed, e-stopped, watchdog): the cart
    /// on its own, reported apart.
    pub disarmed_max_x1_m: Option<f64>,
    /// Ticks not armed whose x1 exceeded the x_max then in force by more than one encoder count.
    pub disarmed_violations: u64,
    /// Ticks not armed whose QP had no solution (the controller ran but drove nothing).
    pub disarmed_infeasible_ticks: u64,
    /// Intents applied, from every source (script, operator, command line).
    pub intents_applied: u64,
    /// Intents refused, each with its reason in the event log.
    pub intents_refused: u64,
    /// Script intents timed after the session's end, never run.
    pub script_steps_not_run: usize,
    /// The session's event log, in order.
    pub events: Vec<EventRecord>,
    /// Records the recorder's tap (and every other tap but the live view) dropped: its queue was full.
    pub tap_dropped: u64,
    /// Records the live view (`--foxglove`) dropped: its queue was full while watched.
    pub live_dropped: u64,
    /// The loop thread ran with real-time scheduling (SCHED_FIFO).
    pub realtime_scheduling: bool,
    /// Process CPU time over wall time [% of one core].
    pub cpu_percent: f64,
    /// The bridge link's health at the end (bridges only).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub link: Option<LinkHealth>,
}

/// x1 against x_max over one kind of tick (armed, or not armed).
#[derive(Debug, Default, Clone, Copy)]
pub(super) struct TravelCount {
    pub ticks: u64,
    pub max_x1: Option<f64>,
    pub violations: u64,
}

/// The running figures behind a [`RunSummary`].
#[derive(Default)]
pub(super) struct SessionMonitor {
    pub armed: TravelCount,
    pub disarmed: TravelCount,
    pub applied: u64,
    pub refused: u64,
    pub events: Vec<EventRecord>,
}

impl SessionMonitor {
    /// One tick's x1 (the true peak over its hold where known) against the `x_max` in
    /// force; a violation is more than one encoder count above it (spec §7's verdict).
    /// Armed ticks judge the controller; the others are counted apart.
    pub fn observe_x1(&mut self, x1: f64, x_max: f64, one_count_m: f64, armed: bool) {
        let c = if armed { &mut self.armed } else { &mut self.disarmed };
        c.ticks += 1;
        c.max_x1 = Some(c.max_x1.map_or(x1, |m| m.max(x1)));
        if x1 > x_max + one_count_m {
            c.violations += 1;
        }
    }

    pub fn intent(&mut self, applied: bool) {
        if applied {
            self.applied += 1;
        } else {
            self.refused += 1;
        }
    }
}

/// Metres as the operator reads them (mm), or "never armed".
fn mm_or(x1_m: Option<f64>, none: &str) -> String {
    x1_m.map_or_else(|| none.to_string(), |x| format!("{:.3} mm", x * 1e3))
}

impl RunSummary {
    /// The travel verdict over the armed ticks, and the disarmed figures apart.
    fn travel_lines(&self) -> String {
        let mut out = format!(
            "armed          {} of {} ticks: max x1 {} ({}) vs x_max {:.3} mm, violations {} ticks, infeasible {}\n",
            self.armed_ticks,
            self.ticks,
            mm_or(self.max_x1_m, "— (never armed)"),
            self.x1_source,
            self.x_max_m * 1e3,
            self.violations,
            self.infeasible_ticks
        );
        if self.armed_ticks < self.ticks {
            out += &format!(
                "not armed      {} ticks (the cart on its own): max x1 {}, above x_max {} ticks, infeasible {}\n",
                self.ticks - self.armed_ticks,
                mm_or(self.disarmed_max_x1_m, "—"),
                self.disarmed_violations,
                self.disarmed_infeasible_ticks
            );
        }
        out
    }

    /// The loop's health in one line: deadlines, period error against the period, and what
    /// the taps dropped.
    fn health_line(&self) -> String {
        format!(
            "health         missed deadlines {}, period error p99 {:.1} µs ({:.1} % of the period), \
             recorder dropped {}, live view dropped {}\n",
            self.missed_deadlines,
            self.period_error_p99_us,
            self.period_error_p99_us * self.rate_hz * 1e-4,
            self.tap_dropped,
            self.live_dropped
        )
    }

    /// What the console prints when it closes: the verdict and the health the operator
    /// checks before leaving the rig.
    pub fn closing_lines(&self) -> String {
        self.travel_lines() + &self.health_line()
    }

    /// The headless summary (`cartlab run --headless` without `--json`).
    pub fn text(&self) -> String {
        let mut out = format!(
            "backend        {} ({}, {:.0} Hz, real-time scheduling: {})\n\
             ticks          {} in {:.2} s\n\
             period error   p50 {:.1} µs  p99 {:.1} µs  max {:.1} µs  missed deadlines {}\n\
             control step   p50 {:.1} µs  p99 {:.1} µs  (solve p99 {:.1} µs)\n\
             controller     {}\n",
            self.backend,
            self.mode,
            self.rate_hz,
            self.realtime_scheduling,
            self.ticks,
            self.duration_s,
            self.period_error_p50_us,
            self.period_error_p99_us,
            self.period_error_max_us,
            self.missed_deadlines,
            self.step_p50_us,
            self.step_p99_us,
            self.solve_p99_us,
            self.controller,
        );
        out += &self.travel_lines();
        out += &format!(
            "intents        applied {} refused {}   cpu {:.1} %   recorder dropped {}, live view dropped {}\n",
            self.intents_applied, self.intents_refused, self.cpu_percent, self.tap_dropped, self.live_dropped
        );
        if let Some(l) = &self.link {
            out += &format!(
                "link           {} samples, {} missed, {} stale, {} late; bad frames {} (crc {}, framing {}, decode {}, \
                 overlong {}); foreign {}; bridge errors {}; down {}× up {}×; ping rtt p50 {:.0} µs p99 {:.0} µs\n",
                l.samples,
                l.missed_samples,
                l.stale_samples,
                l.late_samples,
                l.bad_frames(),
                l.crc_errors,
                l.framing_errors,
                l.decode_errors,
                l.overlong,
                l.foreign_datagrams,
                l.bridge_errors,
                l.disconnects,
                l.reconnects,
                l.rtt_p50_us,
                l.rtt_p99_us
            );
        }
        if self.script_steps_not_run > 0 {
            out += &format!(
                "script         {} intent(s) timed after the session's end were not run\n",
                self.script_steps_not_run
            );
        }
        for e in &self.events {
            out += &format!("event          {:>8.3} s  {:?}: {}\n", e.t_s, e.kind, e.message);
        }
        out
    }
}
