//! What the uncertainty bounds let the output do (spec §9.2, §9.7): a guaranteed enclosure
//! of `[y, ẏ]` over a hold, the observer that keeps one from sample to sample, and the stop
//! set — the states from which full braking keeps `y ≤ y_max` for every plant inside the
//! bounds. This is the part of the sampled barrier that carries the robust guarantee; the
//! decay rows of `sampled` only shape the approach.
//!
//! The plant the bounds admit, on one output under a held `w` (spec §9.2):
//! `ÿ = (1 + Δ2(t)) (w − a ẏ − ω² y) + Δ1(t)`, `Δ2(t) ∈ [Δ2min, Δ2max]`, `|Δ1(t)| ≤ Δ1max`,
//! both free to change at any instant. Its enclosure is Müller's bounding system: the upper
//! velocity bound obeys `v̇⁺ = σ⁺(c⁺ − a v⁺) + Δ1max` with `σ⁺(z) = max((1+Δ2min) z,
//! (1+Δ2max) z)`, the lower one `v̇⁻ = σ⁻(c⁻ − a v⁻) − Δ1max` with `σ⁻` the min, and `c±`
//! bound the spring term over the hold. Each is a scalar autonomous ODE that switches
//! vertex at most once, so both are solved in closed form — no integration error, nothing
//! allocated.

/// A guaranteed interval enclosure of `s = [y, ẏ]`: `lo ≤ s ≤ hi` componentwise.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct StateBox {
    /// Lower corner `[y, ẏ]` \[m, m/s\].
    pub lo: [f64; 2],
    /// Upper corner `[y, ẏ]` \[m, m/s\].
    pub hi: [f64; 2],
}

impl StateBox {
    /// The box `center ± half` (componentwise).
    pub fn around(center: [f64; 2], half: [f64; 2]) -> Self {
        Self { lo: [center[0] - half[0], center[1] - half[1]], hi: [center[0] + half[0], center[1] + half[1]] }
    }

    /// The intersection, or `None` when it is empty (the two enclosures contradict: the
    /// truth cannot be in both, so an assumption behind one of them failed).
    pub fn intersect(&self, other: &StateBox) -> Option<StateBox> {
        let b = StateBox {
            lo: [self.lo[0].max(other.lo[0]), self.lo[1].max(other.lo[1])],
            hi: [self.hi[0].min(other.hi[0]), self.hi[1].min(other.hi[1])],
        };
        (b.lo[0] <= b.hi[0] && b.lo[1] <= b.hi[1]).then_some(b)
    }

    /// `s` moved into the box (componentwise).
    pub fn clip(&self, s: [f64; 2]) -> [f64; 2] {
        [s[0].clamp(self.lo[0], self.hi[0]), s[1].clamp(self.lo[1], self.hi[1])]
    }

    /// Whether all four bounds are finite numbers.
    pub fn is_finite(&self) -> bool {
        self.lo.iter().chain(&self.hi).all(|v| v.is_finite())
    }
}

/// The uncertain output law the bounds admit (spec §9.2), for one output.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct UncertainLaw {
    /// Nominal damping per unit mass `a = c̃/m̃` \[1/s\] (≥ 0).
    pub a: f64,
    /// Nominal stiffness per unit mass `ω² = k̃/m̃` \[1/s²\].
    pub omega2: f64,
    /// `1 + Δ2min` (> 0).
    pub k_lo: f64,
    /// `1 + Δ2max` (≥ `k_lo`).
    pub k_hi: f64,
    /// `Δ1max` \[m/s²\].
    pub d1: f64,
    /// The largest `|w|` the input bounds allow \[m/s²\]: the a priori enclosure uses it so that
    /// every bound here is monotone in `w` and in the box (spec §9.7's induction needs both).
    pub w_reach: f64,
}

/// What the bounds allow over one hold: the enclosure at its end, the highest the upper
/// position bound reaches inside it, and the range of the true acceleration over it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Reach {
    /// The enclosure of `[y, ẏ]` at the end of the hold.
    pub end: StateBox,
    /// `max_t y⁺(t)` over the hold \[m\]: the true `y` never exceeds it.
    pub peak_y: f64,
    /// `[min, max]` of the true `ÿ` over the hold \[m/s²\].
    pub accel: [f64; 2],
}

/// `(1 − e^(−x))/x`, stable near 0.
fn phi1(x: f64) -> f64 {
    if x.abs() < 1e-4 { 1.0 - x / 2.0 + x * x / 6.0 - x * x * x / 24.0 } else { -(-x).exp_m1() / x }
}

/// `(x − 1 + e^(−x))/x²`, stable near 0 (its series to x⁷ below 0.1: error under 1e-13).
fn phi2(x: f64) -> f64 {
    if x.abs() < 0.1 {
        let mut term = 0.5;
        let mut sum = 0.5;
        for n in 3..10 {
            term *= -x / n as f64;
            sum += term;
        }
        sum
    } else {
        (x + (-x).exp_m1()) / (x * x)
    }
}

/// One vertex piece of a bounding flow: `v̇ = k (c − a v) + dd` from `v0` for `t`, with
/// `s0 = k (c − a v0) + dd` its initial acceleration. Returns `(Δv, Δy − v0 t)`.
fn piece(s0: f64, k: f64, a: f64, t: f64) -> (f64, f64) {
    let r = a * k * t;
    (s0 * t * phi1(r), s0 * t * t * phi2(r))
}

/// The end of one bounding flow and the extreme of its position inside the hold.
#[derive(Debug, Clone, Copy)]
struct Flow {
    v: f64,
    /// `y(t) − y0` at the end.
    dy: f64,
    /// `max_t (y(t) − y0)` for the upper flow, `min_t` for the lower one.
    dy_extreme: f64,
}

impl UncertainLaw {
    /// `σ⁺(z)`: the largest true `(1 + Δ2) z`.
    pub fn sigma_hi(&self, z: f64) -> f64 {
        if z >= 0.0 { self.k_hi * z } else { self.k_lo * z }
    }

    /// `σ⁻(z)`: the smallest true `(1 + Δ2) z`.
    pub fn sigma_lo(&self, z: f64) -> f64 {
        if z >= 0.0 { self.k_lo * z } else { self.k_hi * z }
    }

    /// The a priori bound on `|ẏ|` over a hold of length `t` from `b` (spec §9.2): with
    /// `V̄ = V0 + t Ā` and `Ā = k_hi (w_reach + a V̄ + |ω²| (Y0 + t V̄)) + Δ1max`, solved for
    /// `V̄` (a continuity argument makes it an enclosure while the denominator is positive;
    /// the settings keep it above 1/2).
    fn speed_bound(&self, b: &StateBox, t: f64) -> f64 {
        let v0 = b.lo[1].abs().max(b.hi[1].abs());
        let y0 = b.lo[0].abs().max(b.hi[0].abs());
        let w2 = self.omega2.abs();
        let den = 1.0 - t * self.k_hi * self.a - t * t * self.k_hi * w2;
        if den <= 0.0 {
            return f64::INFINITY;
        }
        (v0 + t * (self.k_hi * (self.w_reach + w2 * y0) + self.d1)) / den
    }

    /// `[min, max]` of `ω² y` over a hold of length `t` from `b`.
    fn spring_range(&self, b: &StateBox, t: f64) -> (f64, f64) {
        if self.omega2 == 0.0 {
            return (0.0, 0.0);
        }
        let reach = t * self.speed_bound(b, t);
        let (e1, e2) = (self.omega2 * (b.lo[0] - reach), self.omega2 * (b.hi[0] + reach));
        (e1.min(e2), e1.max(e2))
    }

    /// The upper flow `v̇ = σ⁺(c − a v) + Δ1max` from `v0` for `t`.
    fn flow_hi(&self, v0: f64, c: f64, t: f64) -> Flow {
        let (a, d1) = (self.a, self.d1);
        let z0 = c - a * v0;
        if z0 > 0.0 {
            // The Δ2max vertex while c − a v > 0; the acceleration stays positive, so z falls
            // and may reach 0 (at t_s), where the Δ2min vertex takes over (spec §9.2).
            let s0 = self.k_hi * z0 + d1;
            let ts = if a > 0.0 && d1 > 0.0 { (self.k_hi * z0 / d1).ln_1p() / (a * self.k_hi) } else { f64::INFINITY };
            if ts < t {
                let (dv1, dyx1) = piece(s0, self.k_hi, a, ts);
                let v1 = v0 + dv1;
                let (dv2, dyx2) = piece(self.k_lo * (c - a * v1).min(0.0) + d1, self.k_lo, a, t - ts);
                let dy = v0 * ts + dyx1 + v1 * (t - ts) + dyx2;
                // Increasing throughout: the highest position is at the end (or the start).
                return Flow { v: v1 + dv2, dy, dy_extreme: dy.max(0.0) };
            }
            let (dv, dyx) = piece(s0, self.k_hi, a, t);
            let dy = v0 * t + dyx;
            return Flow { v: v0 + dv, dy, dy_extreme: dy.max(0.0) };
        }
        // The Δ2min vertex throughout: the flow tends to c/a + Δ1max/(a k_lo) and never
        // crosses z = 0, so its acceleration keeps one sign.
        let s0 = self.k_lo * z0 + d1;
        let (dv, dyx) = piece(s0, self.k_lo, a, t);
        let (v, dy) = (v0 + dv, v0 * t + dyx);
        let dy_extreme = if s0 < 0.0 && v0 > 0.0 && v < 0.0 {
            // Decelerating through ẏ = 0 inside the hold: the peak is there.
            let r = a * self.k_lo;
            let t0 = if r > 0.0 { -(r * v0 / s0).ln_1p() / r } else { -v0 / s0 };
            let t0 = t0.clamp(0.0, t);
            v0 * t0 + piece(s0, self.k_lo, a, t0).1
        } else {
            dy.max(0.0)
        };
        Flow { v, dy, dy_extreme }
    }

    /// The lower flow `v̇ = σ⁻(c − a v) − Δ1max` from `v0` for `t` (the mirror of
    /// [`UncertainLaw::flow_hi`]; its extreme is the lowest position, bounded soundly rather
    /// than exactly: it only feeds the a priori and acceleration ranges).
    fn flow_lo(&self, v0: f64, c: f64, t: f64) -> Flow {
        let (a, d1) = (self.a, self.d1);
        let z0 = c - a * v0;
        let (v, dy) = if z0 < 0.0 {
            let s0 = self.k_hi * z0 - d1;
            let ts = if a > 0.0 && d1 > 0.0 { (self.k_hi * -z0 / d1).ln_1p() / (a * self.k_hi) } else { f64::INFINITY };
            if ts < t {
                let (dv1, dyx1) = piece(s0, self.k_hi, a, ts);
                let v1 = v0 + dv1;
                let (dv2, dyx2) = piece(self.k_lo * (c - a * v1).max(0.0) - d1, self.k_lo, a, t - ts);
                (v1 + dv2, v0 * ts + dyx1 + v1 * (t - ts) + dyx2)
            } else {
                let (dv, dyx) = piece(s0, self.k_hi, a, t);
                (v0 + dv, v0 * t + dyx)
            }
        } else {
            let (dv, dyx) = piece(self.k_lo * z0 - d1, self.k_lo, a, t);
            (v0 + dv, v0 * t + dyx)
        };
        // The lower velocity is monotone in time: the position never dips below the start by
        // more than t times its most negative end.
        Flow { v, dy, dy_extreme: (t * v0.min(v).min(0.0)).min(dy) }
    }

    /// What the bounds allow over a hold of length `t` of `w` from anywhere in `b`.
    pub fn reach(&self, b: &StateBox, w: f64, t: f64) -> Reach {
        let (spring_lo, spring_hi) = self.spring_range(b, t);
        // The upper flow takes the spring term at its smallest, the lower one at its largest.
        let (c_hi, c_lo) = (w - spring_lo, w - spring_hi);
        let up = self.flow_hi(b.hi[1], c_hi, t);
        let dn = self.flow_lo(b.lo[1], c_lo, t);
        let end = StateBox { lo: [b.lo[0] + dn.dy, dn.v], hi: [b.hi[0] + up.dy, up.v] };
        // The true acceleration at the slowest and fastest velocity the hold can see.
        let (v_min, v_max) = (b.lo[1].min(dn.v), b.hi[1].max(up.v));
        let accel = [self.sigma_lo(c_lo - self.a * v_max) - self.d1, self.sigma_hi(c_hi - self.a * v_min) + self.d1];
        Reach { end, peak_y: b.hi[0] + up.dy_extreme, accel }
    }

    /// `[min, max]` of `ÿ` over a period of length `t` ending at a state with `|y| ≤ y_abs`,
    /// `|ẏ| ≤ v_abs` at its end, under `w` — with nothing known of the state before: the
    /// measurement update's fallback after a reset (spec §9.2).
    pub fn accel_range_blind(&self, w: f64, y_abs: f64, v_abs: f64, t: f64) -> [f64; 2] {
        let b = StateBox { lo: [-y_abs, -v_abs], hi: [y_abs, v_abs] };
        let v = self.speed_bound(&b, t);
        let y = y_abs + t * v;
        let z_hi = w + self.a * v + self.omega2.abs() * y;
        let z_lo = w - self.a * v - self.omega2.abs() * y;
        [self.sigma_lo(z_lo) - self.d1, self.sigma_hi(z_hi) + self.d1]
    }
}

/// The stop set of one upper limit (spec §9.7): `S = {y + max(ẏ, 0)² / (2 a_b) ≤ y_max}`, with
/// `a_b` the deceleration full braking guarantees for every plant inside the bounds.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StopSet {
    /// The upper limit `y_max` the cart must stop below (for the cart `x_max`) \[m\].
    pub limit: f64,
    /// `a_b` \[m/s²\] (> 0 for a usable set).
    pub brake_decel: f64,
}

impl StopSet {
    /// Whether every state of `b` is in the set (its upper corner decides: the set is a lower
    /// set in both coordinates).
    pub fn contains(&self, b: &StateBox) -> bool {
        self.excess(b) <= 0.0
    }

    /// How far the upper corner's stopping point lies beyond the limit \[m\] (≤ 0 inside).
    pub fn excess(&self, b: &StateBox) -> f64 {
        let v = b.hi[1].max(0.0);
        b.hi[0] + v * v / (2.0 * self.brake_decel) - self.limit
    }
}

/// The guaranteed braking deceleration (spec §9.7): under `w_brake` held, while the upper
/// velocity bound is positive `v̇⁺ ≤ σ⁺(c_b) + Δ1max = −a_b` with `c_b = w_brake + |ω²| y_travel`
/// (the spring's worst push anywhere in the travel). `None` when the bounds' worst plant cannot
/// be slowed at all.
pub fn brake_decel(law: &UncertainLaw, w_brake: f64, travel_m: f64) -> Option<f64> {
    let c_b = w_brake + law.omega2.abs() * travel_m;
    let a_b = -(law.sigma_hi(c_b) + law.d1);
    (c_b < 0.0 && a_b > 0.0 && a_b.is_finite()).then_some(a_b)
}

/// How far deciding `w` overshoots what the stop row allows (spec §9.7), from the enclosure
/// `b` at the sample with the commands `pending` still to act (oldest first), each taken as
/// `max(pending_j, w)`: as if the decision had been in flight already, so that a decision the
/// row admits stays admissible when repeated next tick. The larger of the holds' peak above
/// the limit and the last hold's stopping point beyond it \[m\]; ≤ 0 when admissible.
/// Non-decreasing in `w` (every upper flow is, and the a priori enclosure does not depend on
/// `w`), and for `w` at or below every pending command it is the plain condition on the
/// commands as sent.
pub fn stop_excess(law: &UncertainLaw, b: &StateBox, pending: &[f64], set: &StopSet, w: f64, t: f64) -> f64 {
    let mut bx = *b;
    let mut peak = f64::MIN;
    for &wj in pending {
        let r = law.reach(&bx, wj.max(w), t);
        peak = peak.max(r.peak_y);
        bx = r.end;
    }
    let r = law.reach(&bx, w, t);
    (peak.max(r.peak_y) - set.limit).max(set.excess(&r.end))
}

/// The stop row's threshold (spec §9.7): the largest `w` in `[w_brake, w_max]` that
/// [`stop_excess`] admits, or `None` when even `w_brake` is not (the induction's premise
/// failed). Regula falsi with the Illinois step on the continuous, non-decreasing excess,
/// always returning the admissible end of its bracket, to 1e-9 m/s².
pub fn stop_threshold(
    law: &UncertainLaw,
    b: &StateBox,
    pending: &[f64],
    set: &StopSet,
    (w_brake, w_max): (f64, f64),
    t: f64,
) -> Option<f64> {
    let g = |w: f64| stop_excess(law, b, pending, set, w, t);
    let (mut lo, mut g_lo) = (w_brake, g(w_brake));
    if g_lo.is_nan() || g_lo > 0.0 {
        return None;
    }
    let (mut hi, mut g_hi) = (w_max, g(w_max));
    if g_hi <= 0.0 {
        return Some(w_max);
    }
    let mut side = 0i8;
    for _ in 0..100 {
        if hi - lo <= 1e-9 {
            break;
        }
        // The secant point, kept off the bracket's ends; a bisection when it would stall.
        let mut mid = lo - g_lo * (hi - lo) / (g_hi - g_lo);
        if !(mid > lo && mid < hi) {
            mid = 0.5 * (lo + hi);
        }
        let g_mid = g(mid);
        if g_mid <= 0.0 {
            lo = mid;
            g_lo = g_mid;
            if side == -1 {
                g_hi *= 0.5;
            }
            side = -1;
        } else {
            hi = mid;
            g_hi = g_mid;
            if side == 1 {
                g_lo *= 0.5;
            }
            side = 1;
        }
    }
    Some(lo)
}

/// The least gap at which a cart standing still under a held `w_hold` is safe for every plant
/// inside the bounds (spec §9.7): from the box a sample at rest leaves (`y` within `e_pos`, `ẏ`
/// within what the last period's mean and its acceleration range allow), `delay + 1` holds of
/// `w_hold`, then the stop set. With `w_hold = 0` it is the least resting gap `g*`: no
/// controller with this information rests closer. With the push that holds the slowest cart
/// against the worst steady pull, `Δ1max/(1 + Δ2min)`, it is the hold gap. `None` when full
/// braking cannot stop the slowest cart (`a_b ≤ 0`).
pub fn rest_gap(
    law: &UncertainLaw,
    e_pos: f64,
    period_s: f64,
    delay: usize,
    w_hold: f64,
    (w_brake, travel_m): (f64, f64),
) -> Option<f64> {
    let a_b = brake_decel(law, w_brake, travel_m)?;
    // The period before the sample: at rest under the same command.
    let before = StateBox { lo: [-e_pos, 0.0], hi: [e_pos, 0.0] };
    let accel = law.reach(&before, w_hold, period_s).accel;
    let q = 2.0 * e_pos / period_s;
    let mut b = StateBox { lo: [-e_pos, -q + 0.5 * accel[0] * period_s], hi: [e_pos, q + 0.5 * accel[1] * period_s] };
    let mut peak = b.hi[0];
    for _ in 0..=delay {
        let r = law.reach(&b, w_hold, period_s);
        peak = peak.max(r.peak_y);
        b = r.end;
    }
    let set = StopSet { limit: 0.0, brake_decel: a_b };
    Some(peak.max(set.excess(&b)))
}

/// The observer of the enclosure (spec §9.2): the box at the last sample, carried to the
/// next sample through the force that acted, intersected with what the new position says.
/// Both contain the truth while the plant is inside the bounds, so their intersection does,
/// and the box at each sample lies inside the one the previous sample predicted for it — the
/// nesting the stop row's induction needs (spec §9.7).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct BoxObserver {
    state: Option<StateBox>,
    last_y: Option<f64>,
    /// Samples whose measurement contradicted the enclosure carried over (a plant outside the
    /// bounds, a position error beyond the stated one, or a jump of the encoder): the box
    /// restarted from the measurement alone.
    pub contradictions: u64,
}

impl BoxObserver {
    /// The enclosure at the last sample (`None` before the first or after a reset).
    pub fn state(&self) -> Option<StateBox> {
        self.state
    }

    /// Forgets everything (a tick with no usable state).
    pub fn reset(&mut self) {
        self.state = None;
        self.last_y = None;
    }

    /// Folds in the sample `[y, ẏ_est]`: the position measured within `±e_pos`, `dt` after the
    /// previous sample, with `w_before` held over that period. The estimator's velocity is used
    /// only at the first sample, which has no difference yet: the box then spans it and a
    /// standing cart (two half-counts over the loop's period `period_s`).
    pub fn update(
        &mut self,
        law: &UncertainLaw,
        [y, v_est]: [f64; 2],
        e_pos: f64,
        dt: f64,
        w_before: f64,
        period_s: f64,
    ) -> StateBox {
        let pos = [y - e_pos, y + e_pos];
        let b = match (self.state, self.last_y) {
            (Some(prev), Some(y_prev)) if dt > 0.0 => {
                let r = law.reach(&prev, w_before, dt);
                let mut meas = Self::difference_box(pos, y, y_prev, e_pos, dt, r.accel);
                // Round-off of positions and of the closed forms is no contradiction: a few ulps
                // of the position, 1e-12 m/s of velocity.
                let tol = [4.0 * f64::EPSILON * y.abs() + 1e-18, 1e-12];
                for j in 0..2 {
                    meas.lo[j] -= tol[j];
                    meas.hi[j] += tol[j];
                }
                match r.end.intersect(&meas) {
                    Some(b) => b,
                    None => {
                        self.contradictions += 1;
                        Self::blind(law, pos, y, y_prev, e_pos, dt, w_before)
                    }
                }
            }
            (_, Some(y_prev)) if dt > 0.0 => Self::blind(law, pos, y, y_prev, e_pos, dt, w_before),
            _ => {
                let v = 2.0 * e_pos / period_s;
                StateBox { lo: [pos[0], (v_est - v).min(-v)], hi: [pos[1], (v_est + v).max(v)] }
            }
        };
        self.state = Some(b);
        self.last_y = Some(y);
        b
    }

    /// The velocity the last period's mean says, given the range of the acceleration over it:
    /// `ẏ(t_k) = Δy/T + ∫ ÿ(s)(s − t_{k−1}) ds / T`, so `Δy/T + [ÿmin, ÿmax] T/2`, and
    /// `±2 e_pos/T` for the two measured ends.
    fn difference_box(pos: [f64; 2], y: f64, y_prev: f64, e_pos: f64, dt: f64, accel: [f64; 2]) -> StateBox {
        let mean = (y - y_prev) / dt;
        let q = 2.0 * e_pos / dt;
        StateBox { lo: [pos[0], mean - q + 0.5 * accel[0] * dt], hi: [pos[1], mean + q + 0.5 * accel[1] * dt] }
    }

    /// The box from the last two positions alone, with the acceleration bounded knowing only
    /// where the cart is (after a reset or a contradiction).
    #[allow(clippy::too_many_arguments)]
    fn blind(law: &UncertainLaw, pos: [f64; 2], y: f64, y_prev: f64, e_pos: f64, dt: f64, w: f64) -> StateBox {
        let mut v_abs = ((y - y_prev) / dt).abs() + 2.0 * e_pos / dt;
        let mut accel = [0.0; 2];
        // Twice: the first pass's speed misses the acceleration's own share.
        for _ in 0..2 {
            accel = law.accel_range_blind(w, y.abs() + e_pos, v_abs, dt);
            v_abs = ((y - y_prev) / dt).abs() + 2.0 * e_pos / dt + 0.5 * dt * accel[0].abs().max(accel[1].abs());
        }
        Self::difference_box(pos, y, y_prev, e_pos, dt, accel)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn law() -> UncertainLaw {
        UncertainLaw { a: 2.1 / 0.77, omega2: 0.0, k_lo: 0.25, k_hi: 1.75, d1: 4.0, w_reach: 50.0 / 0.77 }
    }

    /// The exact end of `v̇ = k (c − a v) + dd` by a fine RK4 (the closed form's reference).
    fn rk4(v0: f64, k: impl Fn(f64) -> f64, c: f64, a: f64, dd: f64, t: f64) -> (f64, f64, f64) {
        let n = 20_000;
        let h = t / n as f64;
        let f = |v: f64| k(c - a * v) + dd;
        let (mut v, mut y, mut peak) = (v0, 0.0f64, 0.0f64);
        for _ in 0..n {
            let (k1, k2) = (f(v), f(v + 0.5 * h * f(v)));
            let k3 = f(v + 0.5 * h * k2);
            let k4 = f(v + h * k3);
            let vn = v + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4);
            y += 0.5 * h * (v + vn);
            v = vn;
            peak = peak.max(y);
        }
        (v, y, peak)
    }

    #[test]
    fn the_bounding_flows_match_their_odes_through_the_vertex_switch() {
        let l = law();
        // Pushing (switches from the Δ2max vertex to Δ2min inside a long hold), braking,
        // braking through ẏ = 0, and no damping at all.
        for (v0, c, t) in
            [(0.1, 30.0, 0.01), (0.2, 0.05, 2.0), (0.3, -60.0, 0.01), (0.05, -60.0, 0.01), (-0.2, 5.0, 0.3)]
        {
            let hi = l.flow_hi(v0, c, t);
            let (v, y, peak) = rk4(v0, |z| l.sigma_hi(z), c, l.a, l.d1, t);
            // RK4 on v with the trapezoid for y: relative error below 1e-9 over these holds.
            let tol = |x: f64| 1e-9 * (1.0 + x.abs());
            assert!((hi.v - v).abs() < tol(v) && (hi.dy - y).abs() < tol(y), "{v0} {c} {t}: {hi:?} vs {v} {y}");
            assert!((hi.dy_extreme - peak).abs() < tol(peak), "{v0} {c} {t}: peak {} vs {peak}", hi.dy_extreme);
            let lo = l.flow_lo(v0, c, t);
            let (v, y, _) = rk4(v0, |z| l.sigma_lo(z), c, l.a, -l.d1, t);
            assert!((lo.v - v).abs() < tol(v) && (lo.dy - y).abs() < tol(y), "{v0} {c} {t}: {lo:?} vs {v} {y}");
        }
        let still = UncertainLaw { a: 0.0, ..law() };
        let f = still.flow_hi(0.1, 10.0, 0.01);
        assert!((f.v - (0.1 + (1.75 * 10.0 + 4.0) * 0.01)).abs() < 1e-14);
    }

    #[test]
    fn the_reach_encloses_every_plant_that_switches_its_vertex_at_random() {
        // Plants inside the bounds with Δ1, Δ2 redrawn every 50 µs: every one ends inside the
        // enclosure and never passes its peak (spec §9.2).
        let l = UncertainLaw { omega2: 300.0, ..law() };
        let b = StateBox { lo: [0.001, 0.05], hi: [0.0012, 0.08] };
        let mut seed = 7u64;
        let mut rnd = || {
            seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (seed >> 11) as f64 / (1u64 << 53) as f64
        };
        for &w in &[40.0, 0.0, -64.0] {
            let r = l.reach(&b, w, 0.01);
            for _ in 0..200 {
                let (mut y, mut v) = (b.lo[0] + rnd() * (b.hi[0] - b.lo[0]), b.lo[1] + rnd() * (b.hi[1] - b.lo[1]));
                let h = 1e-6;
                let (mut d1, mut k) = (0.0, 1.0);
                for i in 0..10_000 {
                    if i % 50 == 0 {
                        d1 = if rnd() < 0.5 { -4.0 } else { 4.0 } * rnd().sqrt();
                        k = if rnd() < 0.5 { 0.25 } else { 1.75 };
                    }
                    let acc = k * (w - l.a * v - l.omega2 * y) + d1;
                    assert!(acc >= r.accel[0] - 1e-9 && acc <= r.accel[1] + 1e-9, "{acc} outside {:?}", r.accel);
                    y += h * v + 0.5 * h * h * acc;
                    v += h * acc;
                    assert!(y <= r.peak_y + 1e-12, "w {w}: y {y} above the peak {}", r.peak_y);
                }
                assert!(y >= r.end.lo[0] - 1e-12 && y <= r.end.hi[0] + 1e-12, "w {w}: y {y} outside {:?}", r.end);
                assert!(v >= r.end.lo[1] - 1e-9 && v <= r.end.hi[1] + 1e-9, "w {w}: v {v} outside {:?}", r.end);
            }
        }
    }

    #[test]
    fn the_worst_plant_reaches_the_enclosure_corner() {
        // The upper corner is attained: Δ1 = +Δ1max and the vertex that pushes hardest, from
        // the box's upper corner. So the enclosure is tight, not merely safe.
        let l = law();
        let b = StateBox { lo: [0.0, 0.0], hi: [0.001, 0.1] };
        let r = l.reach(&b, 20.0, 0.01);
        let (v, y, _) = rk4(0.1, |z| l.sigma_hi(z), 20.0, l.a, 4.0, 0.01);
        assert!((r.end.hi[1] - v).abs() < 1e-9 && (r.end.hi[0] - 0.001 - y).abs() < 1e-10);
    }

    #[test]
    fn braking_from_the_stop_set_stays_in_it() {
        // spec §9.7: from the boundary of S, a hold of full braking ends inside S and never
        // passes the limit, for every speed.
        let l = law();
        let w_b = -50.0 / 0.77;
        let a_b = brake_decel(&l, w_b, 0.03).expect("brakes");
        assert!((a_b - (0.25 * 50.0 / 0.77 - 4.0)).abs() < 1e-12, "{a_b}");
        let set = StopSet { limit: 0.01, brake_decel: a_b };
        for v in [0.0, 0.01, 0.05, 0.2, 0.6, 1.5] {
            let y = 0.01 - v * v / (2.0 * a_b);
            let b = StateBox { lo: [y - 1e-4, v - 0.05], hi: [y, v] };
            assert!(set.excess(&b).abs() < 1e-15);
            for t in [1e-3, 1e-2, 0.1] {
                let r = l.reach(&b, w_b, t);
                assert!(r.peak_y <= 0.01 + 1e-15, "v {v} t {t}: peak {}", r.peak_y);
                assert!(set.excess(&r.end) <= 1e-15, "v {v} t {t}: excess {}", set.excess(&r.end));
            }
        }
        // A plant the bounds cannot brake: Δ1max above what the slowest cart can oppose.
        assert_eq!(brake_decel(&UncertainLaw { d1: 17.0, ..l }, w_b, 0.03), None);
    }
}
