//! The travel/controller digest of a run of ticks: what `info` reports about every tick,
//! accumulated tick by tick. The writer emits one per flush as a metadata record
//! ([`DIGEST_METADATA`]) covering the ticks written since the previous one, so `info` on a
//! long recording merges a few thousand digests instead of decompressing millions of ticks;
//! `info` accumulates ticks no digest covers (the tail of a cut file, or a file without
//! digests) with this same code, so both paths give the same numbers.
//!
//! Rules, per tick:
//! - the travel figures are kept twice: over the armed ticks (the tick's safety state
//!   `armed`: the controller drove that hold), which are what a controller is judged by, and
//!   apart over every other tick (disarmed, e-stopped, watchdog), where the cart moves on its
//!   own;
//! - `x1` is `/sim/truth`'s `x1_peak_m` (the highest true x1 over the tick's hold, on the
//!   simulator's substeps) when the tick has a truth that records it, else the truth's
//!   `x_m[0]` (older recordings), else `/cart/state`'s;
//! - a violation is `x1 − x_max > ENCODER_COUNT_M` (more than one encoder count);
//! - it lasts the truth's `above_s` (the time x1 spent above x_max during the hold) where
//!   recorded, else the interval since the previous tick (the first tick: one nominal
//!   period).

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use crate::control::ControllerKind;

/// Name of the digest metadata record.
pub const DIGEST_METADATA: &str = "cartlab.digest";
/// Version 2 keeps the armed ticks' figures apart; a version-1 digest (every tick together)
/// is not used, and `info` decodes the ticks it covered instead.
const DIGEST_VERSION: &str = "2";
/// One encoder count of the rig \[m\]: an excursion past `x_max` by less is quantisation.
pub const ENCODER_COUNT_M: f64 = 1.0 / 226_628.9;

/// Ticks run by one controller.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ControllerTicks {
    /// Which controller ran these ticks.
    pub controller: ControllerKind,
    /// Ticks it ran in the run.
    pub ticks: u64,
    /// Session time of its first tick in the run \[s\].
    pub first_t_s: f64,
    /// Session time of its last tick in the run \[s\].
    pub last_t_s: f64,
}

/// The largest `x1` and where it was.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct MaxX1 {
    /// The largest `x1` \[m\]: a hold's true peak where recorded, else the tick's x1 (module doc).
    pub x1_m: f64,
    /// The tick it occurred at.
    pub tick: u64,
    /// Session time of that tick \[s\].
    pub t_s: f64,
    /// `x_max` of that tick.
    pub x_max_m: f64,
}

/// The travel figures of one kind of tick (armed, or not armed).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct TravelFigures {
    /// Ticks of this kind, with or without an `x1`.
    pub ticks: u64,
    /// Ticks whose `x1` came from the truth / from the estimate.
    pub x1_from_truth: u64,
    /// Ticks whose `x1` came from `/cart/state` (no truth recorded for them).
    pub x1_from_state: u64,
    /// The largest `x1` over these ticks; `None` when none had one.
    pub max_x1: Option<MaxX1>,
    /// Ticks whose `x1 − x_max` exceeds `ENCODER_COUNT_M` (one encoder count).
    pub violation_samples: u64,
    /// Total time of those violations \[s\]: per tick the truth's `above_s` where recorded, else the
    /// interval since the previous tick.
    pub violation_time_s: f64,
    /// Session time of the first violating tick \[s\]; `None` without a violation.
    pub first_violation_t_s: Option<f64>,
    /// Largest `x1 − x_max`.
    pub worst_excess_m: Option<f64>,
}

/// Digest of a run of ticks. Merging digests of consecutive runs gives the digest of the
/// whole.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct TickDigest {
    /// Ticks in the run, armed or not.
    pub ticks: u64,
    /// MCAP log time of the run's first tick \[ns\]; `None` for an empty run.
    pub first_log_time_ns: Option<u64>,
    /// MCAP log time of the run's last tick \[ns\]; `None` for an empty run.
    pub last_log_time_ns: Option<u64>,
    /// Time of the last tick, so the next run knows the interval to its first.
    pub last_t_s: Option<f64>,
    /// Ticks per controller, in the order the controllers first ran.
    pub controllers: Vec<ControllerTicks>,
    /// Lowest finite `x_max` in force over the run \[m\]; `None` when no tick recorded one.
    pub x_max_min_m: Option<f64>,
    /// Highest finite `x_max` in force over the run \[m\]; `None` when no tick recorded one.
    pub x_max_max_m: Option<f64>,
    /// Over the armed ticks.
    pub armed: TravelFigures,
    /// Over every tick not armed (disarmed, e-stopped, watchdog).
    pub disarmed: TravelFigures,
}

fn min_opt(a: Option<f64>, b: Option<f64>) -> Option<f64> {
    match (a, b) {
        (Some(a), Some(b)) => Some(a.min(b)),
        (a, None) => a,
        (None, b) => b,
    }
}
fn max_opt(a: Option<f64>, b: Option<f64>) -> Option<f64> {
    match (a, b) {
        (Some(a), Some(b)) => Some(a.max(b)),
        (a, None) => a,
        (None, b) => b,
    }
}

/// What the digest needs of one tick.
#[derive(Debug, Clone, Copy)]
pub struct TickFacts {
    /// The tick's number, as `/control/tick` records it.
    pub tick: u64,
    /// Session time of the tick \[s\].
    pub t_s: f64,
    /// MCAP log time of its `/control/tick` message \[ns\].
    pub log_time_ns: u64,
    /// The controller that ran the tick.
    pub controller: ControllerKind,
    /// `x_max` in force at the tick \[m\] (NaN: not recorded).
    pub x_max_m: f64,
    /// The safety state was `armed` (the controller drove the tick's hold).
    pub armed: bool,
    /// `x1` and whether it is the truth.
    pub x1: Option<(f64, bool)>,
    /// From the truth where recorded: the highest x1 over the tick's hold \[m\] and the time
    /// it spent above x_max during it \[s\] (NaN for either: not recorded).
    pub hold: Option<(f64, f64)>,
}

/// Accumulates ticks into a [`TickDigest`]; [`Accumulator::take`] starts the next run but
/// keeps the time of the last tick.
#[derive(Debug, Clone, Default)]
pub struct Accumulator {
    digest: TickDigest,
    prev_t_s: Option<f64>,
    nominal_period_s: f64,
}

impl Accumulator {
    /// `rate_hz`: the session's loop rate (the first tick's interval); non-finite or ≤ 0
    /// counts the first tick's interval as 0.
    pub fn new(rate_hz: f64, prev_t_s: Option<f64>) -> Self {
        let nominal_period_s = if rate_hz.is_finite() && rate_hz > 0.0 { 1.0 / rate_hz } else { 0.0 };
        Accumulator { digest: TickDigest::default(), prev_t_s, nominal_period_s }
    }

    /// Adds one tick: to its controller's count, the `x_max` range, and the armed or the not-armed figures.
    pub fn add(&mut self, f: &TickFacts) {
        let d = &mut self.digest;
        d.ticks += 1;
        d.first_log_time_ns = Some(d.first_log_time_ns.map_or(f.log_time_ns, |t| t.min(f.log_time_ns)));
        d.last_log_time_ns = Some(d.last_log_time_ns.map_or(f.log_time_ns, |t| t.max(f.log_time_ns)));
        d.last_t_s = Some(f.t_s);
        match d.controllers.iter_mut().find(|c| c.controller == f.controller) {
            Some(c) => {
                c.ticks += 1;
                c.first_t_s = c.first_t_s.min(f.t_s);
                c.last_t_s = c.last_t_s.max(f.t_s);
            }
            None => d.controllers.push(ControllerTicks {
                controller: f.controller,
                ticks: 1,
                first_t_s: f.t_s,
                last_t_s: f.t_s,
            }),
        }
        if f.x_max_m.is_finite() {
            d.x_max_min_m = min_opt(d.x_max_min_m, Some(f.x_max_m));
            d.x_max_max_m = max_opt(d.x_max_max_m, Some(f.x_max_m));
        }
        let dt = self.prev_t_s.map_or(self.nominal_period_s, |p| (f.t_s - p).max(0.0));
        self.prev_t_s = Some(f.t_s);
        let figures = if f.armed { &mut d.armed } else { &mut d.disarmed };
        figures.add(f, dt);
    }

    /// The time of the tick before the next one added (its violation interval).
    pub fn set_prev_t_s(&mut self, prev_t_s: Option<f64>) {
        self.prev_t_s = prev_t_s;
    }

    /// The digest of the ticks added since the last `Accumulator::take`, left in place.
    pub fn digest(&self) -> &TickDigest {
        &self.digest
    }

    /// The digest so far; the next starts empty, continuing from the last tick's time.
    pub fn take(&mut self) -> TickDigest {
        std::mem::take(&mut self.digest)
    }
}

impl TravelFigures {
    /// One tick, `dt` after the previous one.
    fn add(&mut self, f: &TickFacts, dt: f64) {
        self.ticks += 1;
        let Some((x1, truth)) = f.x1.filter(|(x, _)| !x.is_nan()) else { return };
        let (peak, above_s) = f.hold.filter(|_| truth).unwrap_or((f64::NAN, f64::NAN));
        let (x1, interval_s) =
            if peak.is_nan() { (x1, dt) } else { (peak, if above_s.is_nan() { dt } else { above_s }) };
        if truth {
            self.x1_from_truth += 1;
        } else {
            self.x1_from_state += 1;
        }
        if self.max_x1.is_none_or(|m| x1 > m.x1_m) {
            self.max_x1 = Some(MaxX1 { x1_m: x1, tick: f.tick, t_s: f.t_s, x_max_m: f.x_max_m });
        }
        let excess = x1 - f.x_max_m;
        if excess.is_nan() {
            return;
        }
        self.worst_excess_m = max_opt(self.worst_excess_m, Some(excess));
        if excess > ENCODER_COUNT_M {
            self.violation_samples += 1;
            self.violation_time_s += interval_s;
            self.first_violation_t_s = min_opt(self.first_violation_t_s, Some(f.t_s));
        }
    }

    /// Adds `other` (a later run's) into these.
    fn merge(&mut self, other: &TravelFigures) {
        self.ticks += other.ticks;
        self.x1_from_truth += other.x1_from_truth;
        self.x1_from_state += other.x1_from_state;
        if let Some(m) = other.max_x1
            && self.max_x1.is_none_or(|s| m.x1_m > s.x1_m)
        {
            self.max_x1 = Some(m);
        }
        self.violation_samples += other.violation_samples;
        self.violation_time_s += other.violation_time_s;
        self.first_violation_t_s = min_opt(self.first_violation_t_s, other.first_violation_t_s);
        self.worst_excess_m = max_opt(self.worst_excess_m, other.worst_excess_m);
    }
}

impl TickDigest {
    /// Adds `other` (a run after this one) into this digest.
    pub fn merge(&mut self, other: &TickDigest) {
        self.ticks += other.ticks;
        self.first_log_time_ns = match (self.first_log_time_ns, other.first_log_time_ns) {
            (Some(a), Some(b)) => Some(a.min(b)),
            (a, b) => a.or(b),
        };
        let later = match (self.last_log_time_ns, other.last_log_time_ns) {
            (Some(a), Some(b)) => b >= a,
            (None, _) => true,
            (Some(_), None) => false,
        };
        if later {
            self.last_log_time_ns = other.last_log_time_ns.or(self.last_log_time_ns);
            self.last_t_s = other.last_t_s.or(self.last_t_s);
        }
        for c in &other.controllers {
            match self.controllers.iter_mut().find(|s| s.controller == c.controller) {
                Some(s) => {
                    s.ticks += c.ticks;
                    s.first_t_s = s.first_t_s.min(c.first_t_s);
                    s.last_t_s = s.last_t_s.max(c.last_t_s);
                }
                None => self.controllers.push(c.clone()),
            }
        }
        self.x_max_min_m = min_opt(self.x_max_min_m, other.x_max_min_m);
        self.x_max_max_m = max_opt(self.x_max_max_m, other.x_max_max_m);
        self.armed.merge(&other.armed);
        self.disarmed.merge(&other.disarmed);
    }

    /// The metadata record's map: the digest as JSON under `json`.
    pub fn to_metadata(&self) -> Result<BTreeMap<String, String>, serde_json::Error> {
        let mut m = BTreeMap::new();
        m.insert("version".into(), DIGEST_VERSION.into());
        m.insert("json".into(), serde_json::to_string(self)?);
        Ok(m)
    }

    /// The digest back from its metadata record's map; `None` for another version (a version-1 digest) or bad JSON.
    pub fn from_metadata(m: &BTreeMap<String, String>) -> Option<TickDigest> {
        if m.get("version").map(String::as_str) != Some(DIGEST_VERSION) {
            return None;
        }
        serde_json::from_str(m.get("json")?).ok()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn facts(tick: u64, x1: f64) -> TickFacts {
        TickFacts {
            tick,
            t_s: tick as f64 * 1e-3,
            log_time_ns: tick * 1_000_000,
            controller: if tick < 5 { ControllerKind::CbfClfQp } else { ControllerKind::ClfQp },
            x_max_m: 0.01,
            armed: true,
            x1: Some((x1, true)),
            hold: None,
        }
    }

    #[test]
    fn merged_runs_equal_one_run() {
        let xs: Vec<f64> = (0..10).map(|k| if k == 3 || k == 7 { 0.0101 } else { 0.001 * k as f64 }).collect();
        let mut whole = Accumulator::new(1000.0, None);
        for (k, &x) in xs.iter().enumerate() {
            whole.add(&facts(k as u64, x));
        }
        let mut part = Accumulator::new(1000.0, None);
        let mut merged = TickDigest::default();
        for (k, &x) in xs.iter().enumerate() {
            part.add(&facts(k as u64, x));
            if k == 3 || k == 6 {
                merged.merge(&part.take());
            }
        }
        merged.merge(&part.take());
        let w = whole.take();
        assert_eq!(merged.ticks, 10);
        assert_eq!(merged.armed.violation_samples, 2);
        assert_eq!(merged.controllers.len(), 2);
        assert_eq!(merged.armed.max_x1.map(|m| m.tick), Some(3), "the first of two equal maxima");
        assert_eq!(merged, w);
        let back = TickDigest::from_metadata(&w.to_metadata().unwrap()).unwrap();
        assert_eq!(back, w);
    }

    #[test]
    fn a_recorded_hold_peak_counts_and_its_time_above_is_the_duration() {
        let mut acc = Accumulator::new(1000.0, None);
        // Tick end below x_max, hold peak 3 counts above it for 0.25 ms.
        let mut f = facts(1, 0.0099);
        f.hold = Some((0.01 + 3.0 * ENCODER_COUNT_M, 0.25e-3));
        acc.add(&f);
        // Without a hold (an older recording), the tick's x1 and interval, as before.
        acc.add(&facts(2, 0.01 + 2.0 * ENCODER_COUNT_M));
        // A hold on an estimate is not a truth's: ignored.
        let mut g = facts(3, 0.0099);
        g.x1 = Some((0.0099, false));
        g.hold = Some((0.02, 1e-3));
        acc.add(&g);
        let d = acc.take();
        assert_eq!(d.armed.violation_samples, 2);
        assert!((d.armed.violation_time_s - 1.25e-3).abs() < 1e-15, "{}", d.armed.violation_time_s);
        assert_eq!(d.armed.max_x1.map(|m| (m.tick, m.x1_m)), Some((1, 0.01 + 3.0 * ENCODER_COUNT_M)));
    }

    #[test]
    fn disarmed_ticks_are_counted_apart() {
        let mut acc = Accumulator::new(1000.0, None);
        for (k, (x1, armed)) in
            [(0.02, false), (0.0101, false), (0.009, true), (0.0102, true), (0.0095, true)].into_iter().enumerate()
        {
            acc.add(&TickFacts { armed, ..facts(k as u64, x1) });
        }
        let d = acc.take();
        assert_eq!((d.ticks, d.armed.ticks, d.disarmed.ticks), (5, 3, 2));
        assert_eq!((d.armed.violation_samples, d.disarmed.violation_samples), (1, 2));
        assert_eq!(d.armed.max_x1.map(|m| (m.tick, m.x1_m)), Some((3, 0.0102)));
        assert_eq!(d.disarmed.max_x1.map(|m| m.x1_m), Some(0.02));
        assert_eq!(d.armed.first_violation_t_s, Some(3e-3));
    }
}
