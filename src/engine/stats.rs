//! Loop statistics (hdrhistogram): period error, sample→command latency, solve and step
//! time, missed deadlines. Histograms are sized once; recording a value allocates nothing.
//!
//! The *step* is the control step alone: from the sample's arrival to just before its
//! command is sent (estimate, controller, safety layer). The *latency* runs on to just after
//! the send, so on the simulator it also holds the plant's integration over the period.

use hdrhistogram::Histogram;

use crate::vocab::{LinkHealth, StatsRecord};

/// What the taps dropped so far: the recording's (and the console's) and the live view's.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct TapDrops {
    /// Records dropped by the recorder's tap and every other tap but the live view (the console's).
    pub recorder: u64,
    /// Records dropped by the live view (`--foxglove`).
    pub live_view: u64,
}

/// The loop's running statistics: histograms of period error, latency, solve and step time, and
/// the tick counts.
pub struct LoopStats {
    period_error_ns: Histogram<u64>,
    latency_ns: Histogram<u64>,
    solve_ns: Histogram<u64>,
    step_ns: Histogram<u64>,
    /// Ticks recorded.
    pub ticks: u64,
    /// Host-paced real-time ticks whose command went out after the next tick's deadline.
    pub missed_deadlines: u64,
    /// Armed ticks whose QP had no solution (full braking).
    pub infeasible_ticks: u64,
    /// The same while not armed: the controller runs but drives nothing.
    pub disarmed_infeasible_ticks: u64,
}

fn histogram() -> Result<Histogram<u64>, hdrhistogram::CreationError> {
    // 1 ns .. 60 s at 3 significant digits; fixed size, so `record` never grows it.
    Histogram::new_with_bounds(1, 60_000_000_000, 3)
}

impl LoopStats {
    /// Empty statistics, their histograms allocated once (1 ns to 60 s, 3 significant digits).
    pub fn new() -> Result<Self, hdrhistogram::CreationError> {
        Ok(Self {
            period_error_ns: histogram()?,
            latency_ns: histogram()?,
            solve_ns: histogram()?,
            step_ns: histogram()?,
            ticks: 0,
            missed_deadlines: 0,
            infeasible_ticks: 0,
            disarmed_infeasible_ticks: 0,
        })
    }
}

fn rec(h: &mut Histogram<u64>, us: f64) {
    let ns = (us.max(0.0) * 1e3) as u64;
    h.saturating_record(ns.max(1));
}

fn us(h: &Histogram<u64>, q: f64) -> f64 {
    if h.is_empty() { 0.0 } else { h.value_at_quantile(q) as f64 / 1e3 }
}

impl LoopStats {
    /// Counts one tick and records its times \[µs\]: the period error (host-paced real time only),
    /// the latency, the QP's solve and the control step.
    pub fn record_tick(&mut self, period_error_us: Option<f64>, latency_us: f64, solve_us: f64, step_us: f64) {
        self.ticks += 1;
        if let Some(e) = period_error_us {
            rec(&mut self.period_error_ns, e);
        }
        rec(&mut self.latency_ns, latency_us);
        rec(&mut self.solve_ns, solve_us);
        rec(&mut self.step_ns, step_us);
    }

    /// The `/loop/stats` record at session time `t_s` \[s\]: the percentiles so far, the counts, the
    /// taps' drops and the link's health.
    pub fn snapshot(&self, tick: u64, t_s: f64, dropped: TapDrops, link: Option<LinkHealth>) -> StatsRecord {
        StatsRecord {
            tick,
            t_s,
            ticks: self.ticks,
            period_error_p50_us: us(&self.period_error_ns, 0.5),
            period_error_p99_us: us(&self.period_error_ns, 0.99),
            period_error_max_us: if self.period_error_ns.is_empty() {
                0.0
            } else {
                self.period_error_ns.max() as f64 / 1e3
            },
            missed_deadlines: self.missed_deadlines,
            latency_p50_us: us(&self.latency_ns, 0.5),
            latency_p99_us: us(&self.latency_ns, 0.99),
            solve_p99_us: us(&self.solve_ns, 0.99),
            step_p50_us: us(&self.step_ns, 0.5),
            step_p99_us: us(&self.step_ns, 0.99),
            recorder_dropped: dropped.recorder,
            live_dropped: dropped.live_view,
            infeasible_ticks: self.infeasible_ticks,
            disarmed_infeasible_ticks: self.disarmed_infeasible_ticks,
            link,
        }
    }
}
