//! The console's watchdog over the samples (rigs/README.md, "Arming and the watchdogs"): N
//! missing samples are ridden through; a rig-paced loop trips once none has come for N + 1.5
//! periods (the N + 1-th sample late by more than half a period), a host-paced one at the
//! N + 1-th empty period. It remembers that it tripped until a sample comes, rather than
//! reading the safety state: an e-stop stays latched through a trip, and the loop must still
//! know it tripped (else it would trip again at once, every pass, with a zero deadline).

use std::time::{Duration, Instant};

/// What a period without a sample means.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Silence {
    /// Within the N tolerated.
    RiddenThrough,
    /// The watchdog trips now.
    Trips,
    /// Tripped before, and still no sample.
    StillTripped,
}

#[derive(Debug, Clone)]
pub(super) struct SampleWatch {
    rig_paced: bool,
    /// N, the missing samples ridden through.
    pub tolerated: u32,
    silence_limit: Duration,
    pub last_arrival: Instant,
    missing: u32,
    tripped: bool,
}

impl SampleWatch {
    /// A watch over a loop of `period` riding through `tolerated` missing samples, started at
    /// `now`.
    pub fn new(rig_paced: bool, period: Duration, tolerated: u32, now: Instant) -> Self {
        let silence_limit = period.mul_f64(f64::from(tolerated) + 1.5);
        SampleWatch { rig_paced, tolerated, silence_limit, last_arrival: now, missing: 0, tripped: false }
    }

    /// How long to wait for this period's sample: the slot's own deadline, or for a rig-paced
    /// loop not yet tripped, the watchdog's if sooner (never in the past).
    pub fn recv_deadline(&self, slot_deadline: Instant, now: Instant) -> Instant {
        if self.rig_paced && !self.tripped {
            slot_deadline.min((self.last_arrival + self.silence_limit).max(now))
        } else {
            slot_deadline
        }
    }

    /// A period that ended at `now` with no sample.
    pub fn missed(&mut self, now: Instant) -> Silence {
        self.missing += 1;
        let trips =
            if self.rig_paced { now >= self.last_arrival + self.silence_limit } else { self.missing > self.tolerated };
        if trips && !self.tripped {
            self.tripped = true;
            Silence::Trips
        } else if self.tripped {
            Silence::StillTripped
        } else {
            Silence::RiddenThrough
        }
    }

    /// A sample arrived at `received`; `true` if it ends a trip.
    pub fn arrived(&mut self, received: Instant) -> bool {
        self.missing = 0;
        self.last_arrival = received;
        std::mem::take(&mut self.tripped)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_rig_paced_watch_trips_after_n_and_a_half_silent_periods_and_once() {
        let t0 = Instant::now();
        let ms = Duration::from_millis;
        let mut w = SampleWatch::new(true, ms(1), 3, t0);
        assert_eq!(w.recv_deadline(t0 + ms(10), t0), t0 + Duration::from_micros(4500), "the watchdog's is sooner");
        assert_eq!(w.missed(t0 + ms(4)), Silence::RiddenThrough);
        assert_eq!(w.missed(t0 + Duration::from_micros(4500)), Silence::Trips);
        assert_eq!(w.missed(t0 + ms(6)), Silence::StillTripped);
        assert_eq!(w.recv_deadline(t0 + ms(10), t0 + ms(6)), t0 + ms(10), "tripped: the slot's own");
        assert!(w.arrived(t0 + ms(7)), "the sample ends the trip");
        assert!(!w.arrived(t0 + ms(8)));
    }

    #[test]
    fn a_host_paced_watch_trips_at_the_n_plus_first_empty_period() {
        let t0 = Instant::now();
        let mut w = SampleWatch::new(false, Duration::from_millis(1), 2, t0);
        assert_eq!(w.missed(t0), Silence::RiddenThrough);
        assert_eq!(w.missed(t0), Silence::RiddenThrough);
        assert_eq!(w.missed(t0), Silence::Trips);
    }
}
