//! When a tick runs. Host-paced real time sleeps to absolute deadlines `start + tick·T`
//! (so lateness never accumulates); lock-step does not wait at all; rig-paced waits for the
//! bridge's sample until one period after the last one arrived.

use std::time::{Duration, Instant};

use super::LoopMode;
use crate::clock::Clock;

pub(super) struct Pacer {
    period: Duration,
    start: Instant,
    deadline: Instant,
    rig_paced: bool,
    mode: LoopMode,
}

/// What the pacer decided for one tick.
pub(super) struct Slot {
    /// Wait for the sample until then (rig-paced); the tick's deadline (host-paced).
    pub recv_deadline: Instant,
    /// Lateness of the wake-up against the deadline [µs] (host-paced real time only).
    pub period_error_us: Option<f64>,
    /// The loop woke this much after its deadline, at least `stall_after` late (a stopped
    /// process, a host that held the thread): the deadlines were moved on instead of running
    /// the missed ticks back to back.
    pub stalled: Option<Duration>,
}

impl Pacer {
    pub fn new(rate_hz: f64, start: Instant, rig_paced: bool, mode: LoopMode) -> Self {
        Self { period: Duration::from_secs_f64(1.0 / rate_hz), start, deadline: start, rig_paced, mode }
    }

    pub fn period(&self) -> Duration {
        self.period
    }

    pub fn period_s(&self) -> f64 {
        self.period.as_secs_f64()
    }

    /// Session time of the tick about to run: tick × period host-paced; rig-paced it is the
    /// rig's, known once its sample arrives, so the last one (`t_s`) stands until then.
    pub fn session_time(&self, tick: u64, t_s: f64) -> f64 {
        if self.rig_paced { t_s } else { tick as f64 * self.period_s() }
    }

    /// Host time since the session started [s].
    pub fn since_start(&self, t: Instant) -> f64 {
        t.saturating_duration_since(self.start).as_secs_f64()
    }

    /// Waits for tick `tick`'s slot (host-paced real time) or computes its deadline.
    pub fn wait(&mut self, tick: u64, clock: &dyn Clock, stall_after: Duration) -> Slot {
        if self.rig_paced {
            self.deadline += self.period;
            return Slot { recv_deadline: self.deadline, period_error_us: None, stalled: None };
        }
        self.deadline = self.start + self.period.mul_f64(tick as f64);
        let mut period_error_us = None;
        let mut stalled = None;
        if self.mode == LoopMode::RealTime {
            clock.sleep_until(self.deadline);
            let late = clock.now().saturating_duration_since(self.deadline);
            if late >= stall_after {
                // Catching up would replay the stall as a burst of ticks computed from stale
                // samples: the schedule restarts from now instead.
                self.start += late;
                self.deadline += late;
                stalled = Some(late);
            } else {
                period_error_us = Some(late.as_secs_f64() * 1e6);
            }
        }
        Slot { recv_deadline: self.deadline, period_error_us, stalled }
    }

    /// A sample arrived at `received`: rig-paced, the next one is due a period after it.
    pub fn sample_arrived(&mut self, received: Instant) {
        if self.rig_paced {
            self.deadline = received;
        }
    }

    /// A host-paced real-time tick whose command went out after the next deadline missed it.
    pub fn missed_deadline(&self, now: Instant) -> bool {
        !self.rig_paced && self.mode == LoopMode::RealTime && now > self.deadline + self.period
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::clock::ManualClock;

    #[test]
    fn a_stall_moves_the_schedule_on_instead_of_bursting() {
        let clock = ManualClock::default();
        let mut p = Pacer::new(1000.0, clock.now(), false, LoopMode::RealTime);
        let stall = Duration::from_millis(10);
        for tick in 0..5 {
            let s = p.wait(tick, &clock, stall);
            assert!(s.stalled.is_none());
        }
        // The process is stopped for 1.5 s before tick 5.
        clock.advance(Duration::from_millis(1500));
        let s = p.wait(5, &clock, stall);
        let late = s.stalled.expect("a stall is reported");
        assert!((late.as_secs_f64() - 1.5).abs() < 0.002, "{late:?}");
        // The next ticks are a period apart again: no burst of 1500 catch-up ticks.
        let before = clock.now();
        for tick in 6..10 {
            assert!(p.wait(tick, &clock, stall).stalled.is_none());
        }
        assert_eq!(clock.now().duration_since(before), Duration::from_millis(4));
    }
}
