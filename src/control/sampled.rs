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

use nalgebra::{Matrix3, Vector2};
use serde::Serialize;

use super::barrier::BarrierForm;

/// The most ticks a command may wait before it acts.
pub const MAX_DELAY_TICKS: usize = 4;

/// How the loop samples and when its commands act: the profile says whether the barrier
/// accounts for it (`[sampling] aware`, `brake_pole`); the session fills in the period, the
/// rig's delay and what the estimator can know.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct SamplingSpec {
    /// Use the discrete, delay-aware barrier rows (spec §9) instead of the continuous ones.
    pub aware: bool,
    /// Pole of the barrier's decay on the braking vertex [1/s] (spec §9, "the braking
    /// side"); `None`: the same as the barrier's `p2`.
    pub brake_pole: Option<f64>,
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
            period_s: 1e-3,
            delay_ticks: 0,
            velocity_lag_s: 0.0,
            position_error_m: 0.0,
        }
    }
}

/// The exact ZOH discretisation of `ÿ = w − a ẏ − ω² y` over one period:
/// `s⁺ = Φ s + Γ w` for `s = [y, ẏ]`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Hold {
    pub period_s: f64,
    pub a: f64,
    pub omega2: f64,
    pub phi: [[f64; 2]; 2],
    pub gamma: [f64; 2],
}

impl Hold {
    /// Discretises over `period_s` by the exponential of the augmented matrix
    /// `[[0, 1, 0], [−ω², −a, 1], [0, 0, 0]]·T` (its top right column is Γ).
    pub fn new(a: f64, omega2: f64, period_s: f64) -> Self {
        let m = Matrix3::new(0.0, 1.0, 0.0, -omega2, -a, 1.0, 0.0, 0.0, 0.0) * period_s;
        let e = m.exp();
        Self {
            period_s,
            a,
            omega2,
            phi: [[e[(0, 0)], e[(0, 1)]], [e[(1, 0)], e[(1, 1)]]],
            gamma: [e[(0, 2)], e[(1, 2)]],
        }
    }

    /// One period of held `w` from `s`.
    pub fn step(&self, s: [f64; 2], w: f64) -> [f64; 2] {
        [
            self.phi[0][0] * s[0] + self.phi[0][1] * s[1] + self.gamma[0] * w,
            self.phi[1][0] * s[0] + self.phi[1][1] * s[1] + self.gamma[1] * w,
        ]
    }

    /// `s⁺ = M s + N μ` in terms of the virtual input at the start of the hold,
    /// `μ = w − a ẏ − ω² y`: `M = Φ + Γ [ω², a]`, `N = Γ`.
    pub fn in_mu(&self) -> ([[f64; 2]; 2], [f64; 2]) {
        let g = self.gamma;
        let m = [
            [self.phi[0][0] + g[0] * self.omega2, self.phi[0][1] + g[0] * self.a],
            [self.phi[1][0] + g[1] * self.omega2, self.phi[1][1] + g[1] * self.a],
        ];
        (m, g)
    }

    /// Propagates an error box `|e| ≤ (e_y, e_v)` one period under a worst-case
    /// acceleration deviation `|d| ≤ dev` held over it: `|Φ| e + Γ dev` (Γ ≥ 0 for a damped
    /// output, spec §9).
    pub fn grow(&self, e: [f64; 2], dev: f64) -> [f64; 2] {
        let p = self.phi;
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

/// Predicts `[y, ẏ]` from the estimate `s0` through the pending held inputs `pending_w`
/// (oldest first: the one acting now first), and bounds the error: the estimate's own
/// (`err0`), then each hold's worst-case acceleration deviation.
pub fn predict(
    hold: &Hold,
    s0: [f64; 2],
    err0: [f64; 2],
    pending_w: &[f64],
    bounds: &Bounds,
    accel_bound: f64,
) -> Prediction {
    let mut s = s0;
    let mut err = err0;
    for &w in pending_w {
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
///   with `κ = 1 − e^(−p2 T)` on the `Δ2max` vertex and `κ_b = 1 − e^(−p_b T)` on the
///   `Δ2min` (braking) vertex;
/// - two **hold** rows, `h⁺ ≥ 0` over the same vertices and box, which with `λT ≤ 1` keep
///   `y ≤ limit` at every instant of the hold, not only at its ends.
///
/// Returns `[decay at Δ2max, decay at Δ2min, hold at Δ2max, hold at Δ2min]`. For the
/// reciprocal form the decay rows use `λ` and the continuous rate `γ h1²` as `p2`.
pub fn barrier_rows(
    hold: &Hold,
    pred: &Prediction,
    limit: f64,
    form: &BarrierForm,
    brake_pole: Option<f64>,
    bounds: &Bounds,
) -> [DiscreteRow; 4] {
    let t = hold.period_s;
    let (lambda, p2) = match *form {
        BarrierForm::Exponential { k0, k1 } => lambda_p2(k0, k1),
        BarrierForm::Reciprocal { lambda, gamma } => {
            let h1 = -pred.s[1] + lambda * (limit - pred.s[0]);
            (lambda, gamma * h1 * h1)
        }
    };
    let kappa = 1.0 - (-p2 * t).exp();
    let kappa_b = 1.0 - (-brake_pole.unwrap_or(p2) * t).exp();
    let (m, n) = hold.in_mu();
    let s = pred.s;
    let free = [m[0][0] * s[0] + m[0][1] * s[1], m[1][0] * s[0] + m[1][1] * s[1]];
    let h1_now = -s[1] + lambda * (limit - s[0]);
    // h1⁺ = −v⁺ + λ(limit − y⁺): its μ coefficient and the part free of μ.
    let c = n[1] + lambda * n[0];
    let h1_free = -free[1] + lambda * (limit - free[0]);
    // The acceleration deviation enters like μ (through Γ = N), worst case +Δ1max.
    let d1 = bounds.delta1_max;
    let decay = |k: f64, d2: f64| {
        // h1⁺ − (1 − k) h1 is linear in the state error e: its coefficients, bounded over the box.
        let ce_y = -(m[1][0] + lambda * m[0][0]) + (1.0 - k) * lambda;
        let ce_v = -(m[1][1] + lambda * m[0][1]) + (1.0 - k);
        let margin = ce_y.abs() * pred.err[0] + ce_v.abs() * pred.err[1];
        DiscreteRow { coef: c * (1.0 + d2), rhs: h1_free - (1.0 - k) * h1_now - c * d1 - margin }
    };
    let hold_row = |d2: f64| {
        let margin = m[0][0].abs() * pred.err[0] + m[0][1].abs() * pred.err[1];
        DiscreteRow { coef: n[0] * (1.0 + d2), rhs: limit - free[0] - n[0] * d1 - margin }
    };
    [
        decay(kappa, bounds.delta2_max),
        decay(kappa_b, bounds.delta2_min),
        hold_row(bounds.delta2_max),
        hold_row(bounds.delta2_min),
    ]
}

/// The poles `(λ, p2)` of `s² + k1 s + k0` (λ the larger), for the discrete form of an
/// exponential barrier `ḧ + k1 ḣ + k0 h ≥ 0` (spec §3): `k1 = λ + p2`, `k0 = λ p2`.
pub fn lambda_p2(k0: f64, k1: f64) -> (f64, f64) {
    let disc = (k1 * k1 / 4.0 - k0).max(0.0).sqrt();
    (k1 / 2.0 + disc, k1 / 2.0 - disc)
}

/// A fixed ring of the held inputs still pending (those computed but not yet acting or
/// acting now), oldest first.
#[derive(Debug, Clone, Copy, Default)]
pub struct Pending {
    w: [f64; MAX_DELAY_TICKS + 1],
    len: usize,
}

impl Pending {
    /// The inputs acting from now until the next command acts (at most `delay` of them).
    pub fn as_slice(&self) -> &[f64] {
        &self.w[..self.len]
    }

    /// Appends the input just sent, keeping the newest `delay`.
    pub fn push(&mut self, w: f64, delay: usize) {
        let delay = delay.min(MAX_DELAY_TICKS);
        if delay == 0 {
            self.len = 0;
            return;
        }
        if self.len == delay {
            self.w.copy_within(1..self.len, 0);
            self.len -= 1;
        }
        self.w[self.len] = w;
        self.len += 1;
    }

    /// Replaces the newest entry (the engine's correction: what was actually sent).
    pub fn correct_last(&mut self, w: f64) {
        if self.len > 0 {
            self.w[self.len - 1] = w;
        }
    }

    pub fn clear(&mut self) {
        self.len = 0;
    }
}

/// `[y, ẏ]` as a vector (tests).
pub fn vec2(s: [f64; 2]) -> Vector2<f64> {
    Vector2::new(s[0], s[1])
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
        assert!((h.phi[1][1] - phi).abs() < 1e-14);
        assert!((h.gamma[1] - gamma).abs() < 1e-14);
        assert!((h.gamma[0] - zeta).abs() < 1e-14);
        let (m, n) = h.in_mu();
        // In μ: v⁺ = v + γ μ, x⁺ = x + T v + ζ μ.
        assert!((m[1][1] - 1.0).abs() < 1e-14 && (m[0][1] - t).abs() < 1e-14 && (n[0] - zeta).abs() < 1e-14);
    }

    #[test]
    fn the_pending_ring_keeps_the_newest_delay_inputs() {
        let mut p = Pending::default();
        for w in [1.0, 2.0, 3.0] {
            p.push(w, 2);
        }
        assert_eq!(p.as_slice(), &[2.0, 3.0]);
        p.correct_last(0.0);
        assert_eq!(p.as_slice(), &[2.0, 0.0]);
        p.push(9.0, 0);
        assert!(p.as_slice().is_empty());
    }

    #[test]
    fn lambda_and_p2_are_the_barriers_poles() {
        let (l, p) = lambda_p2(60.0 * 40.0, 100.0);
        assert!((l - 60.0).abs() < 1e-12 && (p - 40.0).abs() < 1e-12);
    }
}
