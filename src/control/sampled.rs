//! The sampling- and delay-aware form of the robust barrier (spec §9): the command computed
//! from sample k acts over `[t_k + dT, t_k + (d+1)T]`, held. This module owns the exact
//! zero-order-hold discretisation of an output's nominal dynamics, the decay rows that shape
//! the approach, the forces still in flight, and what a controller carries from tick to tick
//! ([`History`]). The enclosure of what the bounds allow and the stop row that carries the
//! guarantee are module `reach`'s (spec §9.2, §9.7).
//!
//! Everything here is numbers computed per tick in fixed-size arrays: the QP keeps its size
//! (two decay rows and one stop row in place of the continuous barrier's two), and nothing
//! allocates.
//!
//! One output `y` of relative degree two whose nominal dynamics under a held input are
//! linear (spec §9): `ÿ = w − a ẏ − ω² y`, with `w = A u` the held input per unit "mass"
//! (for the cart `a = c̃/m̃`, `ω² = k̃/m̃`, `w = u/m̃`). The virtual input of the tick is the
//! nominal acceleration at the instant the command starts to act, `μ = w − a ẏ_a − ω² y_a`,
//! so that the pre-control law (42) is evaluated at the *predicted* state `s_a`.

use nalgebra::Matrix3;
use serde::Serialize;

use super::reach::{BoxObserver, StateBox};

/// The most ticks a command may wait before it acts.
pub const MAX_DELAY_TICKS: usize = 4;

/// How the loop samples and when its commands act: the profile says whether the barrier
/// accounts for it (`[sampling] aware`, `brake_pole`); the session fills in the period, the
/// rig's delay and what the estimator can know.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, serde::Deserialize, schemars::JsonSchema)]
pub struct SamplingSpec {
    /// Use the discrete, delay-aware barrier rows (spec §9) instead of the continuous ones.
    pub aware: bool,
    /// Pole of the barrier's decay on the braking vertex \[1/s\] (spec §9.4, the braking
    /// vertex); `None`: the same as the barrier's `p2`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub brake_pole: Option<f64>,
    /// The fastest `h1` may fall towards the limit \[m/s²\] (spec §9.5): far from the limit
    /// the decay `κ h1` per period is capped at `approach · T`; `None`: no cap.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub approach: Option<f64>,
    /// The continuous barrier rows (spec §3, the controllers without the sampled form) run
    /// each pole at most `pole_period_max / T` (spec §9.8): poles chosen for 1 kHz do not
    /// chatter at 100 Hz. `None`: the profile's poles at every rate.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pole_period_max: Option<f64>,
    /// The sampled decay rows (spec §9.3) run the barrier's first pole `λ` at least
    /// `pole_period_min / T`: their resting margin falls with `λT` and stops falling near
    /// `λT ≈ 3`, so poles chosen for a 1 kHz approach do not hold the cart off at 100 Hz.
    /// `None`: `λ` as given.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pole_period_min: Option<f64>,
    /// Loop period T \[s\] (the session's).
    pub period_s: f64,
    /// Ticks between a sample and the instant its command acts (the rig's).
    pub delay_ticks: u32,
    /// Lag of the velocity estimate behind the true velocity \[s\] (half a period of the
    /// backward difference plus the low-pass's time constant).
    pub velocity_lag_s: f64,
    /// The most the measured position may differ from the truth \[m\]: half an encoder
    /// count (and, on a simulated rig with encoder noise, four of its standard deviations).
    pub position_error_m: f64,
    /// The farthest `|y|` the cart reaches while driven \[m\] (the rig's travel limit,
    /// `x_hard_m`): where the nominal spring `k̃` pushes hardest against braking (spec §9.7).
    #[serde(default = "default_travel_m")]
    pub travel_m: f64,
}

fn default_travel_m() -> f64 {
    0.03
}

impl Default for SamplingSpec {
    fn default() -> Self {
        Self {
            aware: false,
            brake_pole: None,
            approach: None,
            pole_period_max: None,
            pole_period_min: None,
            period_s: 1e-3,
            delay_ticks: 0,
            velocity_lag_s: 0.0,
            position_error_m: 0.0,
            travel_m: default_travel_m(),
        }
    }
}

/// The exact ZOH discretisation of `ÿ = w − a ẏ − ω² y` over one period:
/// `s⁺ = Φ s + Γ w` for `s = [y, ẏ]`. `Φ − I` is kept rather than `Φ`: the barrier's rows
/// subtract `h1` from `h1⁺`, which for a short period would cancel most digits of `Φ s`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Hold {
    /// The period `T` the hold is discretised over \[s\].
    pub period_s: f64,
    /// Nominal damping per unit mass `a = c̃/m̃` \[1/s\].
    pub a: f64,
    /// Nominal stiffness per unit mass `ω² = k̃/m̃` \[1/s²\].
    pub omega2: f64,
    /// `Φ − I`.
    pub phi_m_i: [[f64; 2]; 2],
    /// `Γ`: the change of `[y, ẏ]` over one period per unit of held `w` \[s², s\].
    pub gamma: [f64; 2],
}

impl Hold {
    /// Discretises over `period_s`: `exp(X) − I` of the augmented matrix
    /// `X = [[0, 1, 0], [−ω², −a, 1], [0, 0, 0]]·T` by its series (its top right column is Γ,
    /// its top left block Φ − I). The series converges for any `T`; it is summed until a
    /// term no longer changes the sum.
    pub fn new(a: f64, omega2: f64, period_s: f64) -> Self {
        let x = Matrix3::new(0.0, 1.0, 0.0, -omega2, -a, 1.0, 0.0, 0.0, 0.0) * period_s;
        let mut term = x;
        let mut sum = x;
        for k in 2..200 {
            term = term * x / k as f64;
            sum += term;
            if term.amax() <= f64::EPSILON * sum.amax() {
                break;
            }
        }
        Self {
            period_s,
            a,
            omega2,
            phi_m_i: [[sum[(0, 0)], sum[(0, 1)]], [sum[(1, 0)], sum[(1, 1)]]],
            gamma: [sum[(0, 2)], sum[(1, 2)]],
        }
    }

    /// `Φ`.
    pub fn phi(&self) -> [[f64; 2]; 2] {
        let d = self.phi_m_i;
        [[1.0 + d[0][0], d[0][1]], [d[1][0], 1.0 + d[1][1]]]
    }

    /// One period of held `w` from `s`.
    pub fn step(&self, s: [f64; 2], w: f64) -> [f64; 2] {
        let d = self.phi_m_i;
        [
            s[0] + d[0][0] * s[0] + d[0][1] * s[1] + self.gamma[0] * w,
            s[1] + d[1][0] * s[0] + d[1][1] * s[1] + self.gamma[1] * w,
        ]
    }

    /// `s⁺ − s = (M − I) s + N μ` in terms of the virtual input at the start of the hold,
    /// `μ = w − a ẏ − ω² y`: `M − I = (Φ − I) + Γ [ω², a]`, `N = Γ`.
    pub fn in_mu(&self) -> ([[f64; 2]; 2], [f64; 2]) {
        let (g, d) = (self.gamma, self.phi_m_i);
        let m_m_i = [
            [d[0][0] + g[0] * self.omega2, d[0][1] + g[0] * self.a],
            [d[1][0] + g[1] * self.omega2, d[1][1] + g[1] * self.a],
        ];
        (m_m_i, g)
    }
}

/// One row `coef · μ ≤ rhs` of the discrete barrier.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DiscreteRow {
    /// Coefficient of `μ`: a decay row's `c (1 + Δ2)` \[s\], the stop row's 1.
    pub coef: f64,
    /// Right-hand side: a decay row's bound on `h1` terms \[m/s\], the stop row's on `μ` \[m/s²\].
    pub rhs: f64,
}

/// The uncertainty the decay rows are robust to (spec §4): the vertices `Δ2min`, `Δ2max` and
/// the additive `Δ1max`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Bounds {
    /// `Δ1max` \[m/s²\].
    pub delta1_max: f64,
    /// `Δ2min` (dimensionless, > −1).
    pub delta2_min: f64,
    /// `Δ2max` (dimensionless).
    pub delta2_max: f64,
}

/// The two **decay** rows of one upper limit `y ≤ limit` (spec §9.3): `h1 = ḣ + λh` at the
/// end of the hold, `h1⁺ ≥ (1 − κ) h1`, for each vertex of Δ2 with `Δ1max` added and for every
/// state of the enclosure `b` at the hold's start, with `κ = 1 − e^(−p2 T)` (capped by
/// `approach`) on the `Δ2max` vertex and `κ_b = 1 − e^(−p_b T)` on the `Δ2min` (braking)
/// vertex. They shape the approach; the stop row (module `reach`, spec §9.7) keeps the cart
/// safe. So that they can never make the QP infeasible, each is relaxed to admit `mu_brake`,
/// the virtual input of full braking (spec §9.7: braking is always admissible).
///
/// `s` is the centre the rows are written about (the predicted estimate, inside `b`);
/// `(lambda, p2)` the `λ` of `h1` and the decay rate (for an exponential barrier its two
/// poles, the first as `λ`; for the reciprocal form its `λ` and the continuous rate `γ h1²`).
/// Returns `[decay at Δ2min, decay at Δ2max]` (the vertex order of the continuous rows).
#[allow(clippy::too_many_arguments)]
pub fn decay_rows(
    hold: &Hold,
    s: [f64; 2],
    b: &StateBox,
    limit: f64,
    (lambda, p2): (f64, f64),
    spec: &SamplingSpec,
    bounds: &Bounds,
    mu_brake: f64,
) -> [DiscreteRow; 2] {
    let t = hold.period_s;
    let (mi, n) = hold.in_mu();
    // The change over the hold free of μ: (M − I) s.
    let dy = mi[0][0] * s[0] + mi[0][1] * s[1];
    let dv = mi[1][0] * s[0] + mi[1][1] * s[1];
    let h_now = limit - s[0];
    let h1_now = -s[1] + lambda * h_now;
    let kappa = -(-p2 * t).exp_m1();
    let kappa_b = -(-spec.brake_pole.unwrap_or(p2) * t).exp_m1();
    // h1⁺ = −v⁺ + λ(limit − y⁺): its μ coefficient is −c, and h1⁺ − h1 free of μ is −Δv − λΔy.
    let c = n[1] + lambda * n[0];
    let dh1_free = -dv - lambda * dy;
    let decay = |k: f64, d2: f64| {
        // h1⁺ − (1 − k) h1 = k h1 + (h1⁺ − h1) is linear in the state's offset e from s: its
        // least value over the box, e ∈ [b.lo − s, b.hi − s].
        let ce = [-(mi[1][0] + lambda * mi[0][0]) - k * lambda, -(mi[1][1] + lambda * mi[0][1]) - k];
        let margin: f64 = (0..2).map(|j| (-ce[j] * (b.hi[j] - s[j])).max(-ce[j] * (b.lo[j] - s[j]))).sum();
        let coef = c * (1.0 + d2);
        let rhs = k * h1_now + dh1_free - c * bounds.delta1_max - margin;
        DiscreteRow { coef, rhs: rhs.max(coef * mu_brake) }
    };
    let mut pushing = decay(kappa, bounds.delta2_max);
    if let Some(a) = spec.approach
        && h1_now > 0.0
    {
        // Far from the limit the push towards it may be capped: h1 falls by at most
        // `approach · T` per period (spec §9.5). The cap never reaches below the push that holds
        // the slowest cart against the worst steady pull, `Δ1max/(1 + Δ2min)`, nor below braking.
        let capped = decay((a * t / h1_now).min(kappa), bounds.delta2_max);
        let hold = bounds.delta1_max / (1.0 + bounds.delta2_min);
        pushing.rhs = pushing.rhs.min(capped.rhs.max(pushing.coef * hold));
    }
    // The continuous rows' vertex order (spec §4): Δ2min first.
    [decay(kappa_b, bounds.delta2_min), pushing]
}

/// The forces sent most recently (newest last), zero before the first: the inputs still in
/// flight when a sample arrives and the one that acted over the period before it.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct SentForces {
    u: [f64; MAX_DELAY_TICKS + 1],
}

impl SentForces {
    /// The `delay` forces still to act after this sample (oldest first).
    pub fn in_flight(&self, delay: usize) -> &[f64] {
        let d = delay.min(MAX_DELAY_TICKS);
        &self.u[MAX_DELAY_TICKS + 1 - d..]
    }

    /// The `n` newest forces (oldest first): after a step, what acts from its sample on
    /// until the next sample's own command starts.
    pub fn newest(&self, n: usize) -> &[f64] {
        &self.u[MAX_DELAY_TICKS + 1 - n.min(MAX_DELAY_TICKS + 1)..]
    }

    /// The force that acted over the period just ended.
    pub fn acting_before(&self, delay: usize) -> f64 {
        self.u[MAX_DELAY_TICKS - delay.min(MAX_DELAY_TICKS)]
    }

    /// Appends the force just computed.
    pub fn push(&mut self, u: f64) {
        self.u.copy_within(1.., 0);
        self.u[MAX_DELAY_TICKS] = u;
    }

    /// Replaces the newest entry with what was actually sent (after the safety layer and the
    /// DAC).
    pub fn correct_last(&mut self, u: f64) {
        self.u[MAX_DELAY_TICKS] = u;
    }
}

/// The acceleration the nominal model misses, estimated from the positions (spec §9.2): the
/// second difference of the last three positions against the nominal acceleration of the two
/// periods it spans, low-passed with a 20 ms time constant. It only moves the centre the rows
/// are written about (so that a cart slower than the model is not predicted to answer a push
/// still in flight in full, spec §9.2); the enclosure and the stop row do not use it.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct ResidualObserver {
    /// The last two positions (older first) and the nominal acceleration of the period
    /// between them.
    y: [f64; 2],
    acc_nominal: f64,
    samples: u8,
    /// The estimate \[m/s²\].
    pub estimate: f64,
}

/// The residual observer's time constant \[s\].
pub const RESIDUAL_TAU_S: f64 = 0.02;

impl ResidualObserver {
    /// Folds in the position `y` sampled `dt` after the previous one, with `acc_nominal` the
    /// nominal acceleration over the period just ended; `limit` bounds the estimate (the
    /// largest residual the bounds allow).
    pub fn update(&mut self, y: f64, dt: f64, acc_nominal: f64, limit: f64) {
        if dt.is_nan() || dt <= 0.0 {
            *self = Self::default();
        }
        if self.samples >= 2 {
            let measured = (y - 2.0 * self.y[1] + self.y[0]) / (dt * dt);
            let r = measured - 0.5 * (acc_nominal + self.acc_nominal);
            let beta = -(-dt / RESIDUAL_TAU_S).exp_m1();
            self.estimate = (self.estimate + beta * (r - self.estimate)).clamp(-limit, limit);
        }
        self.y = [self.y[1], y];
        self.acc_nominal = acc_nominal;
        self.samples = self.samples.saturating_add(1);
    }

    /// Forgets the positions and the estimate (a tick with no usable state).
    pub fn reset(&mut self) {
        *self = Self::default();
    }
}

/// What a controller carries from tick to tick for the sampled barrier, and hands to the one
/// switched in (spec §9.2): the forces sent, the observer's enclosure and the residual.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct History {
    /// The forces sent most recently: those still in flight and the one that acted last.
    pub sent: SentForces,
    /// The enclosure of `[y, ẏ]` at the last sample.
    pub observer: BoxObserver,
    /// The acceleration the nominal model misses (it moves the centre only).
    pub residual: ResidualObserver,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_hold_of_a_damped_output_has_the_closed_form() {
        // k̃ = 0: φ = e^(−aT), γ = (1 − φ)/a, ζ = (T − γ)/a (spec §9).
        let (a, t) = (2.1 / 0.77, 0.01);
        let h = Hold::new(a, 0.0, t);
        let phi = (-a * t).exp();
        let gamma = (1.0 - phi) / a;
        let zeta = (t - gamma) / a;
        assert!((h.phi()[1][1] - phi).abs() < 1e-14);
        assert!((h.gamma[1] - gamma).abs() < 1e-14);
        assert!((h.gamma[0] - zeta).abs() < 1e-14);
        let (mi, n) = h.in_mu();
        // In μ: v⁺ = v + γ μ, x⁺ = x + T v + ζ μ.
        assert!(mi[1][1].abs() < 1e-14 && (mi[0][1] - t).abs() < 1e-14 && (n[0] - zeta).abs() < 1e-14);
        // And it agrees with nalgebra's matrix exponential.
        let e = (Matrix3::new(0.0, 1.0, 0.0, -4.0, -a, 1.0, 0.0, 0.0, 0.0) * 0.2).exp();
        let h = Hold::new(a, 4.0, 0.2);
        assert!((h.phi()[0][1] - e[(0, 1)]).abs() < 1e-13 && (h.gamma[0] - e[(0, 2)]).abs() < 1e-13);
    }

    #[test]
    fn the_sent_forces_say_what_is_in_flight_and_what_acted_before() {
        let mut p = SentForces::default();
        for u in [1.0, 2.0, 3.0] {
            p.push(u);
        }
        assert_eq!(p.in_flight(2), &[2.0, 3.0]);
        assert_eq!(p.acting_before(2), 1.0);
        assert_eq!(p.in_flight(0), &[] as &[f64]);
        assert_eq!(p.acting_before(0), 3.0);
        p.correct_last(0.0);
        assert_eq!(p.in_flight(1), &[0.0]);
    }
}
