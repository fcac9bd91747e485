//! The drawing preview of a run of ticks: per [`BUCKET_S`] of session time, the smallest and
//! the largest value of every quantity a figure plots, in the order they occurred. The writer
//! emits one preview per flush as a metadata record ([`PREVIEW_METADATA`]) covering the ticks
//! written since the previous one, beside the tick digest (`super::digest`), so `cartlab plot`
//! draws a one-hour 1 kHz recording from ~36 000 buckets instead of decoding 3.6 M ticks.
//!
//! Why this is exact enough for a figure: a figure decimates per pixel column to the column's
//! minimum and maximum (`figure::decimate`). The minimum of a column is the minimum of the
//! minima of the buckets inside it, so as long as a column spans several buckets the preview
//! gives the same extremes, placed at most one bucket from where the full decode puts them —
//! a fraction of a column. `plot` uses the preview only when a column spans at least
//! [`MIN_BUCKETS_PER_COLUMN`] buckets, and only when the preview covers every tick the file
//! holds (a file cut before its last flush is decoded in full).
//!
//! A bucket also ends where the controller or the safety state changes, so the traces'
//! colours and the not-armed spans are exact to the tick; the first up-crossing of `x_max`
//! inside a bucket is kept at its own tick.
//!
//! Values are the recorded ones, as the full decode reads them: x1 is `/sim/truth`'s `x_m[0]`
//! where the tick has a truth, else `/cart/state`'s; the rest are `/control/tick`'s fields.
//! They are stored as `f32` (7 significant digits: far below a pixel).

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use super::types::topics::{StateMsg, TickMsg, TruthMsg};
use crate::control::ControllerKind;
use crate::vocab::SafetyState;

/// Name of the preview metadata record.
pub const PREVIEW_METADATA: &str = "cartlab.preview";
/// Width of a bucket in session time \[s\].
pub const BUCKET_S: f64 = 0.1;
/// Buckets a pixel column must span before a figure draws from the preview.
pub const MIN_BUCKETS_PER_COLUMN: f64 = 4.0;

/// The quantities of a bucket, in [`Bucket::q`]'s order.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Quantity {
    /// x1 \[m\]: the truth where recorded, else the estimate.
    X1,
    /// The set point x_d in force \[m\].
    XD,
    /// The barrier's limit x_max in force \[m\].
    XMax,
    /// δ, the CLF slack (spec §2).
    Delta,
    /// u sent \[N\].
    U,
    /// h = x_max − x1 as the controller saw it (spec §3).
    H,
    /// V(η) (spec §2).
    V,
    /// The Theorem 1 monitor (spec §6).
    W,
}

/// Number of [`Quantity`] values.
pub const QUANTITIES: usize = 8;

impl Quantity {
    /// Every quantity, in `Bucket::q`'s order.
    pub const ALL: [Quantity; QUANTITIES] = [
        Quantity::X1,
        Quantity::XD,
        Quantity::XMax,
        Quantity::Delta,
        Quantity::U,
        Quantity::H,
        Quantity::V,
        Quantity::W,
    ];
    /// Position of the quantity in `Quantity::ALL`, and so in `Bucket::q`.
    pub fn index(self) -> usize {
        self as usize
    }
}

/// Ticks of one slot of [`BUCKET_S`] under one controller and one safety state.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Bucket {
    /// Times of its first and last tick \[s\].
    pub t0: f64,
    /// Session time of its last tick \[s\].
    pub t1: f64,
    /// Ticks in it.
    pub n: u32,
    /// The controller that ran every tick of the bucket.
    pub controller: ControllerKind,
    /// The safety state of every tick of the bucket (a change starts a new bucket).
    pub safety: SafetyState,
    /// Per [`Quantity`]: its minimum and maximum in the order they occurred (`[first,
    /// second]`); `None` when no tick of the bucket had a finite value.
    pub q: [Option<[f32; 2]>; QUANTITIES],
    /// The first tick inside at which x1 went above x_max (it was at or below at the tick
    /// before, which may be in the previous bucket): its time and x1.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub crossing: Option<(f64, f32)>,
}

/// The buckets of a run of ticks, in time order.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Preview {
    /// Whether x1 came from the simulator's truth (any tick).
    pub x1_truth: bool,
    /// The buckets, in time order, each at most `BUCKET_S` wide.
    pub buckets: Vec<Bucket>,
}

impl Preview {
    /// Ticks the buckets cover.
    pub fn ticks(&self) -> u64 {
        self.buckets.iter().map(|b| u64::from(b.n)).sum()
    }

    /// Appends `other`, a run after this one.
    pub fn merge(&mut self, mut other: Preview) {
        self.x1_truth |= other.x1_truth;
        self.buckets.append(&mut other.buckets);
    }

    /// The metadata record's map: the preview as JSON under `json`.
    pub fn to_metadata(&self) -> Result<BTreeMap<String, String>, serde_json::Error> {
        let mut m = BTreeMap::new();
        m.insert("version".into(), "1".into());
        m.insert("bucket_s".into(), BUCKET_S.to_string());
        m.insert("json".into(), serde_json::to_string(self)?);
        Ok(m)
    }

    /// `None` for another version or bucket width, or JSON that does not parse.
    pub fn from_metadata(m: &BTreeMap<String, String>) -> Option<Preview> {
        if m.get("version").map(String::as_str) != Some("1") || m.get("bucket_s")?.parse::<f64>().ok()? != BUCKET_S {
            return None;
        }
        serde_json::from_str(m.get("json")?).ok()
    }
}

/// Running extremes of one quantity in the open bucket.
#[derive(Debug, Clone, Copy, Default)]
struct Extremes {
    /// (value, tick index in the bucket) of the minimum and the maximum.
    lo: Option<(f64, u32)>,
    hi: Option<(f64, u32)>,
}

impl Extremes {
    fn add(&mut self, v: f64, i: u32) {
        if v.is_nan() {
            return;
        }
        // Strict comparisons: the first of equal extremes keeps its place, as in
        // `figure::decimate::min_max`.
        if self.lo.is_none_or(|(lo, _)| v < lo) {
            self.lo = Some((v, i));
        }
        if self.hi.is_none_or(|(hi, _)| v > hi) {
            self.hi = Some((v, i));
        }
    }

    fn pair(&self) -> Option<[f32; 2]> {
        let ((lo, i), (hi, j)) = (self.lo?, self.hi?);
        Some(if i <= j { [lo as f32, hi as f32] } else { [hi as f32, lo as f32] })
    }
}

#[derive(Debug, Clone)]
struct Open {
    slot: i64,
    t0: f64,
    t1: f64,
    n: u32,
    controller: ControllerKind,
    safety: SafetyState,
    q: [Extremes; QUANTITIES],
    crossing: Option<(f64, f32)>,
}

/// A tick's x1 (module doc) and whether it is the truth's.
fn x1_of(state: &StateMsg, truth: Option<&TruthMsg>) -> (f64, Option<f64>) {
    let from_truth = truth.and_then(|t| t.x_m.first().copied());
    (from_truth.or_else(|| state.x_m.first().copied()).unwrap_or(f64::NAN), from_truth)
}

/// Accumulates ticks into a [`Preview`] (the writer's thread; it allocates a bucket per
/// [`BUCKET_S`], never per tick).
#[derive(Debug, Clone, Default)]
pub struct PreviewAccumulator {
    done: Preview,
    open: Option<Open>,
    /// x1 and x_max of the previous tick, for up-crossings across buckets and flushes.
    prev: Option<(f64, f64)>,
}

impl PreviewAccumulator {
    /// Takes one tick as the tick before the next one added, without adding it: a preview of
    /// the ticks after those another preview covers then marks an up-crossing at its first tick.
    pub fn follow(&mut self, tick: &TickMsg, state: &StateMsg, truth: Option<&TruthMsg>) {
        self.prev = Some((x1_of(state, truth).0, tick.x_max_m));
    }

    /// Adds one tick's recorded messages.
    pub fn add(&mut self, tick: &TickMsg, state: &StateMsg, truth: Option<&TruthMsg>) {
        let (x1, from_truth) = x1_of(state, truth);
        self.done.x1_truth |= from_truth.is_some();
        let t = tick.t_s;
        let slot = (t / BUCKET_S).floor() as i64;
        let same = self
            .open
            .as_ref()
            .is_some_and(|o| o.slot == slot && o.controller == tick.controller && o.safety == tick.safety);
        if !same {
            self.close();
            self.open = Some(Open {
                slot,
                t0: t,
                t1: t,
                n: 0,
                controller: tick.controller,
                safety: tick.safety,
                q: [Extremes::default(); QUANTITIES],
                crossing: None,
            });
        }
        let Some(o) = self.open.as_mut() else { return };
        let values = [x1, tick.x_d_m, tick.x_max_m, tick.delta_slack, tick.u_sent_n, tick.h, tick.v, tick.w_monitor];
        for (e, v) in o.q.iter_mut().zip(values) {
            e.add(v, o.n);
        }
        // NaN compares false: a missing value neither starts nor ends an excursion.
        if o.crossing.is_none() && self.prev.is_some_and(|(x, m)| x <= m) && x1 > tick.x_max_m {
            o.crossing = Some((t, x1 as f32));
        }
        self.prev = Some((x1, tick.x_max_m));
        o.t1 = t;
        o.n += 1;
    }

    fn close(&mut self) {
        if let Some(o) = self.open.take() {
            self.done.buckets.push(Bucket {
                t0: o.t0,
                t1: o.t1,
                n: o.n,
                controller: o.controller,
                safety: o.safety,
                q: o.q.map(|e| e.pair()),
                crossing: o.crossing,
            });
        }
    }

    /// Ticks added since the last [`PreviewAccumulator::take`].
    pub fn ticks(&self) -> u64 {
        self.done.ticks() + self.open.as_ref().map_or(0, |o| u64::from(o.n))
    }

    /// The preview of the ticks since the last take (the open bucket closed: a flush ends
    /// it); the next starts empty but remembers the last tick for crossings.
    pub fn take(&mut self) -> Preview {
        self.close();
        let x1_truth = self.done.x1_truth;
        std::mem::replace(&mut self.done, Preview { x1_truth, buckets: Vec::new() })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::QpStatus;

    pub(crate) fn tick_msg(k: u64, t_s: f64, x_max: f64, u: f64, controller: ControllerKind) -> TickMsg {
        TickMsg {
            tick: k,
            t_s,
            controller,
            solver: None,
            status: QpStatus::Solved,
            fallback: false,
            x_d_m: 0.02,
            x_max_m: x_max,
            v: 0.5,
            h: 0.001,
            h_dot: 0.0,
            b_recip: None,
            delta_slack: 0.1,
            mu: 0.0,
            u_qp_n: u,
            u_n: u,
            u_sent_n: u,
            dac: 0,
            mu_v: 0.0,
            mu_b: 0.0,
            clf_condition: 0.0,
            barrier_condition: 0.0,
            active_rows: String::new(),
            iterations: 0,
            solve_time_us: 0.0,
            w_monitor: 0.0,
            safety: SafetyState::Armed,
            latency_us: 0.0,
            period_error_us: 0.0,
        }
    }

    fn state(k: u64, t_s: f64, x: f64) -> StateMsg {
        StateMsg { tick: k, t_s, x_m: vec![x], v_m_s: vec![0.0] }
    }

    #[test]
    fn a_preview_that_follows_another_marks_a_crossing_at_its_first_tick() {
        // The tick before (covered by another preview) at x_max, the first one after above it.
        let rob = ControllerKind::RobustCbfClfQp;
        let (before, first) =
            ((tick_msg(9, 0.009, 0.01, 0.0, rob), state(9, 0.009, 0.01)), tick_msg(10, 0.01, 0.01, 0.0, rob));
        let mut followed = PreviewAccumulator::default();
        followed.follow(&before.0, &before.1, None);
        followed.add(&first, &state(10, 0.01, 0.0101), None);
        let p = followed.take();
        assert_eq!(p.ticks(), 1, "the tick it follows is not added");
        assert_eq!(p.buckets[0].crossing, Some((0.01, 0.0101f32)));
        // Without it, nothing says x1 was at or below x_max the tick before.
        let mut alone = PreviewAccumulator::default();
        alone.add(&first, &state(10, 0.01, 0.0101), None);
        assert_eq!(alone.take().buckets[0].crossing, None);
        // Following a tick already above: no new crossing.
        let mut above = PreviewAccumulator::default();
        above.follow(&before.0, &state(9, 0.009, 0.0102), None);
        above.add(&first, &state(10, 0.01, 0.0101), None);
        assert_eq!(above.take().buckets[0].crossing, None);
    }

    #[test]
    fn buckets_keep_extremes_in_order_and_split_on_a_controller_change() {
        let mut acc = PreviewAccumulator::default();
        // 1 kHz for 0.25 s: u is a ramp down then a one-tick spike; the controller changes at
        // 0.15 s; x1 crosses x_max = 0.01 at tick 120 only.
        for k in 0..250u64 {
            let t = k as f64 * 1e-3;
            let u = if k == 42 { 9.0 } else { -(k as f64) * 0.01 };
            let c = if t < 0.15 { ControllerKind::CbfClfQp } else { ControllerKind::RobustCbfClfQp };
            let x = if (120..125).contains(&k) { 0.011 } else { 0.009 };
            acc.add(&tick_msg(k, t, 0.01, u, c), &state(k, t, x), None);
        }
        let p = acc.take();
        assert_eq!(p.ticks(), 250);
        assert!(!p.x1_truth);
        // Slots [0, 0.1), [0.1, 0.15) nominal, [0.15, 0.2) robust, [0.2, 0.25).
        let spans: Vec<(u32, ControllerKind)> = p.buckets.iter().map(|b| (b.n, b.controller)).collect();
        assert_eq!(
            spans,
            vec![
                (100, ControllerKind::CbfClfQp),
                (50, ControllerKind::CbfClfQp),
                (50, ControllerKind::RobustCbfClfQp),
                (50, ControllerKind::RobustCbfClfQp)
            ]
        );
        let u = Quantity::U.index();
        // The spike (tick 42) came before the minimum (tick 99): [max, min].
        assert_eq!(p.buckets[0].q[u], Some([9.0, -0.99]));
        // A plain ramp down: [max first, min last].
        assert_eq!(p.buckets[1].q[u], Some([-1.0, (-1.49f64) as f32]));
        assert_eq!(p.buckets[1].crossing, Some((0.12, 0.011)));
        assert!(p.buckets.iter().enumerate().all(|(i, b)| (i == 1) == b.crossing.is_some()));
        assert_eq!((p.buckets[2].t0, p.buckets[2].t1), (0.15, 0.199));
    }

    #[test]
    fn a_flush_splits_a_bucket_and_crossings_span_the_split() {
        let mut acc = PreviewAccumulator::default();
        let c = ControllerKind::RobustCbfClfQp;
        for k in 0..50u64 {
            acc.add(&tick_msg(k, k as f64 * 1e-3, 0.01, 0.0, c), &state(k, 0.0, 0.009), None);
        }
        let first = acc.take();
        acc.add(&tick_msg(50, 0.05, 0.01, 0.0, c), &state(50, 0.05, 0.02), None);
        let mut whole = first.clone();
        whole.merge(acc.take());
        assert_eq!(whole.buckets.len(), 2);
        assert_eq!(whole.ticks(), 51);
        assert_eq!(whole.buckets[1].crossing, Some((0.05, 0.02)), "the previous tick was in the last flush");
        let back = Preview::from_metadata(&whole.to_metadata().unwrap()).unwrap();
        assert_eq!(back, whole);
        // NaN values are stored as absent and read back as such.
        let mut acc = PreviewAccumulator::default();
        let mut m = tick_msg(0, 0.0, 0.01, f64::NAN, c);
        m.delta_slack = f64::NAN;
        acc.add(&m, &state(0, 0.0, 0.0), None);
        let p = acc.take();
        assert_eq!(p.buckets[0].q[Quantity::U.index()], None);
        assert_eq!(Preview::from_metadata(&p.to_metadata().unwrap()).unwrap(), p);
    }
}
