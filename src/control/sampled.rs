//! The sampling- and delay-aware form of the robust barrier (spec §9): the command computed
//! from sample k acts over `[t_k + dT, t_k + (d+1)T]`, held. This module owns the exact
//! zero-order-hold discretisation of an output's nominal dynamics, the prediction of the
//! output to the instant the command acts (through the commands still pending), the bound on
//! that prediction's error, and the discrete robust barrier rows that replace the
//! continuous ones.
//!
//! Everything here is numbers computed per tick in fixed-size arrays: the QP keeps its size
//! (two barrier rows and two hold rows per output instead of two barrier rows), and nothing
//! allocates.
//!
//! One output `y` of relative degree two whose nominal dynamics under a held input are
//! linear (spec §9): `ÿ = w − a ẏ − ω² y`, with `w = A u` the held input per unit "mass"
//! (for the cart `a = c̃/m̃`, `ω² = k̃/m̃`, `w = u/m̃`). The virtual input of the tick is the
//! nominal acceleration at the instant the command starts to act, `μ = w − a ẏ_a − ω² y_a`,
//! so that the pre-control law (42) is evaluated at the *predicted* state `s_a`.

use nalgebra::Matrix3;
use serde::Serialize;

/// The most ticks a command may wait before it acts.
pub const MAX_DELAY_TICKS: usize = 4;

/// How the loop samples and when its commands act: the profile says whether the barrier
/// accounts for it (`[sampling] aware`, `brake_pole`); the session fills in the period, the
/// rig's delay and what the estimator can know.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, serde::Deserialize, schemars::JsonSchema)]
pub struct SamplingSpec {
    /// Use the discrete, delay-aware barrier rows (spec §9) instead of the continuous ones.
    pub aware: bool,
    /// Pole of the barrier's decay on the braking vertex [1/s] (spec §9, "the braking
    /// side"); `None`: the same as the barrier's `p2`.
    pub brake_pole: Option<f64>,
    /// The fastest `h1` may fall towards the limit [m/s²] (spec §9.5): far from the limit
    /// the decay `κ h1` per period is capped at `approach · T`; `None`: no cap.
    pub approach: Option<f64>,
    /// Loop period T \[s\] (the session's).
    pub period_s: f64,
    /// Ticks between a sample and the instant its command acts (the rig's).
    pub delay_ticks: u32,
    /// Lag of the velocity estimate behind the true velocity \[s\] (half a period of the
    /// backward difference plus the low-pass's time constant).
    pub velocity_lag_s: f64,
    /// Half an encoder count \[m\]: the position's quantisation error.
    pub position_error_m: f64,
}

impl Default for SamplingSpec {
    fn default() -> Self {
        Self {
            aware: false,
            brake_pole: None,
            approach: None,
            period_s: 1e-3,
            delay_ticks: 0,
            velocity_lag_s: 0.0,
            position_error_m: 0.0,
        }
    }
}

/// The exact ZOH discretisation of `ÿ = w − a ẏ − ω² y` over one period:
/// `s⁺ = Φ s + Γ w` for `s = [y, ẏ]`. `Φ − I` is kept rather than `Φ`: the barrier's rows
/// subtract `h1` from `h1⁺`, which for a short period would cancel most digits of `Φ s`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Hold {
    pub period_s: f64,
    pub a: f64,
    pub omega2: f64,
    /// `Φ − I`.
    pub phi_m_i: [[f64; 2]; 2],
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

    /// Propagates an error box `|e| ≤ (e_y, e_v)` one period under a worst-case
    /// acceleration deviation `|d| ≤ dev` held over it: `|Φ| e + Γ dev` (Γ ≥ 0 for a damped
    /// output, spec §9).
    pub fn grow(&self, e: [f64; 2], dev: f64) -> [f64; 2] {
        let p = self.phi();
        [
            p[0][0].abs() * e[0] + p[0][1].abs() * e[1] + self.gamma[0].abs() * dev,
            p[1][0].abs() * e[0] + p[1][1].abs() * e[1] + self.gamma[1].abs() * dev,
        ]
    }
}

/// The uncertainty of the output dynamics (spec §4): `ÿ = (1 + Δ2) μ(t) + Δ1(t)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Bounds {
    pub delta1_max: f64,
    pub delta2_min: f64,
    pub delta2_max: f64,
}

impl Bounds {
    /// Largest `|Δ2|`.
    pub fn delta2_abs(&self) -> f64 {
        self.delta2_min.abs().max(self.delta2_max.abs())
    }

    /// Largest deviation of the true from the nominal acceleration over a hold whose virtual
    /// input is `mu`, with `a·|Δ2|·T·accel` for the damping's own drift over the hold.
    pub fn deviation(&self, mu: f64, hold: &Hold, accel_bound: f64) -> f64 {
        self.delta1_max + self.delta2_abs() * (mu.abs() + hold.a * hold.period_s * accel_bound)
    }
}

/// The output at the instant the next command acts, and the bound on its error.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Prediction {
    /// `[y, ẏ]` predicted with the nominal model through the pending commands.
    pub s: [f64; 2],
    /// `|s_true − s| ≤ err` componentwise.
    pub err: [f64; 2],
}

/// Predicts `[y, ẏ]` from the estimate `s0` through the forces in flight (oldest first: the
/// one acting now first), each acting as `w = gain · u`, and bounds the error: the
/// estimate's own (`err0`), then each hold's worst-case acceleration deviation.
pub fn predict(
    hold: &Hold,
    s0: [f64; 2],
    err0: [f64; 2],
    in_flight: &[f64],
    gain: f64,
    bounds: &Bounds,
    accel_bound: f64,
) -> Prediction {
    let mut s = s0;
    let mut err = err0;
    for &u in in_flight {
        let w = gain * u;
        let mu = w - hold.a * s[1] - hold.omega2 * s[0];
        err = hold.grow(err, bounds.deviation(mu, hold, accel_bound));
        s = hold.step(s, w);
    }
    Prediction { s, err }
}

/// One row `coef · μ ≤ rhs` of the discrete barrier.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DiscreteRow {
    pub coef: f64,
    pub rhs: f64,
}

/// The discrete robust barrier rows of one upper limit `y ≤ limit` (spec §9):
///
/// - two **decay** rows on `h1 = ḣ + λh` (`h = limit − y`) at the end of the hold,
///   `h1⁺ ≥ (1 − κ) h1` for every vertex of Δ and every state in the prediction's error box,
///   with `κ = 1 − e^(−p2 T)` (capped by `approach`) on the `Δ2max` vertex and
///   `κ_b = 1 − e^(−p_b T)` on the `Δ2min` (braking) vertex;
/// - two **hold** rows, `h⁺ ≥ 0` over the same vertices and box, which with `λT ≤ 1` keep
///   `y ≤ limit` at every instant of the hold, not only at its ends.
///
/// `accel_bound` bounds |ÿ| over the hold (for the damping's drift, [`Bounds::deviation`]).
/// `(lambda, p2)` are the `λ` of `h1` and the decay rate (for an exponential barrier its two
/// poles, the first as `λ`; for the reciprocal form its `λ` and the continuous rate `γ h1²`).
/// Returns `[decay at Δ2min, decay at Δ2max, hold at Δ2min, hold at Δ2max]` (the vertex
/// order of the continuous rows).
pub fn barrier_rows(
    hold: &Hold,
    pred: &Prediction,
    limit: f64,
    (lambda, p2): (f64, f64),
    spec: &SamplingSpec,
    bounds: &Bounds,
    accel_bound: f64,
) -> [DiscreteRow; 4] {
    let t = hold.period_s;
    let (mi, n) = hold.in_mu();
    let s = pred.s;
    // The change over the hold free of μ: (M − I) s.
    let dy = mi[0][0] * s[0] + mi[0][1] * s[1];
    let dv = mi[1][0] * s[0] + mi[1][1] * s[1];
    let h_now = limit - s[0];
    let h1_now = -s[1] + lambda * h_now;
    let mut kappa = -(-p2 * t).exp_m1();
    if let Some(a) = spec.approach
        && h1_now > 0.0
    {
        // Any κ in (0, 1] keeps h1 ≥ 0; far from the limit a smaller one caps how fast the
        // cart may be sent towards it (spec §9.5).
        kappa = kappa.min(a * t / h1_now);
    }
    let kappa_b = -(-spec.brake_pole.unwrap_or(p2) * t).exp_m1();
    // h1⁺ = −v⁺ + λ(limit − y⁺): its μ coefficient is −c, and h1⁺ − h1 free of μ is
    // −Δv − λΔy.
    let c = n[1] + lambda * n[0];
    let dh1_free = -dv - lambda * dy;
    // The acceleration deviation enters like μ (through Γ = N): worst case +Δ1max, plus the
    // drift of the true damping (1 + Δ2)·a against the nominal one over the hold; the part
    // proportional to |μ| is the vertex's own (1 + Δ2) factor.
    let d1 = bounds.deviation(0.0, hold, accel_bound);
    let decay = |k: f64, d2: f64| {
        // h1⁺ − (1 − k) h1 = k h1 + (h1⁺ − h1) is linear in the state error e: its
        // coefficients, bounded over the box.
        let ce_y = -(mi[1][0] + lambda * mi[0][0]) - k * lambda;
        let ce_v = -(mi[1][1] + lambda * mi[0][1]) - k;
        let margin = ce_y.abs() * pred.err[0] + ce_v.abs() * pred.err[1];
        DiscreteRow { coef: c * (1.0 + d2), rhs: k * h1_now + dh1_free - c * d1 - margin }
    };
    let hold_row = |d2: f64| {
        let margin = (1.0 + mi[0][0]).abs() * pred.err[0] + mi[0][1].abs() * pred.err[1];
        DiscreteRow { coef: n[0] * (1.0 + d2), rhs: h_now - dy - n[0] * d1 - margin }
    };
    // The continuous rows' vertex order (spec §4): Δ2min first.
    [
        decay(kappa_b, bounds.delta2_min),
        decay(kappa, bounds.delta2_max),
        hold_row(bounds.delta2_min),
        hold_row(bounds.delta2_max),
    ]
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

    /// The forces sent before [`SentForces::acting_before`] (oldest first): what the
    /// velocity filter still remembers.
    pub fn older_than(&self, delay: usize) -> &[f64] {
        &self.u[..MAX_DELAY_TICKS - delay.min(MAX_DELAY_TICKS)]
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
