//! Relative-degree-two control barrier functions on the outputs (spec §3).
//!
//! A barrier here is a function of the outputs, `h = h(y)`, so that
//! `ḣ = ∇h ẏ` and `ḧ = ∇h ÿ + ẏᵀ ∇²h ẏ`: the input reaches `ḧ` only through the output
//! accelerations `ÿ`, which is what lets the robust rows map the output-level uncertainty
//! `ÿ = μ + Δ1 + Δ2 μ` (eq. (44)) *exactly* onto the barrier (spec §4).

/// Value and derivatives of a barrier at one state.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct BarrierValues {
    /// `h(y)`.
    pub h: f64,
    /// `ḣ = ∇h ẏ`.
    pub h_dot: f64,
    /// `ẏᵀ ∇²h ẏ`, the part of `ḧ` that does not depend on the input.
    pub curvature: f64,
}

/// A safe set `{h(y) ≥ 0}` described on the outputs.
pub trait OutputBarrier {
    /// Evaluates `h`, `ḣ`, the curvature term, and writes `∇h` (length m) into `grad`.
    fn evaluate(&self, y: &[f64], y_dot: &[f64], grad: &mut [f64]) -> BarrierValues;
    /// `Some((output, limit))` if the barrier is `h = limit − y_output`: the one shape the
    /// sampled-data rows are written for (spec §9.3).
    fn upper_limit(&self) -> Option<(usize, f64)> {
        None
    }
}

/// The cart's barrier `h = x_max − y_k` (spec §3): keep output `k` below `limit`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct UpperLimit {
    /// Index of the limited output (0 for the cart's `x1`).
    pub output: usize,
    /// `x_max` \[m\].
    pub limit: f64,
}

impl OutputBarrier for UpperLimit {
    fn evaluate(&self, y: &[f64], y_dot: &[f64], grad: &mut [f64]) -> BarrierValues {
        grad.fill(0.0);
        grad[self.output] = -1.0;
        BarrierValues { h: self.limit - y[self.output], h_dot: -y_dot[self.output], curvature: 0.0 }
    }
    fn upper_limit(&self) -> Option<(usize, f64)> {
        Some((self.output, self.limit))
    }
}

/// Which barrier condition turns `h` into a QP row (spec §3).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum BarrierForm {
    /// Exponential CBF: `ḧ + k1 ḣ + k0 h ≥ 0`, `k0 = p1 p2`, `k1 = p1 + p2`.
    Exponential {
        /// `k0 = p1 p2`, the gain on `h` \[1/s²\].
        k0: f64,
        /// `k1 = p1 + p2`, the gain on `ḣ` \[1/s\].
        k1: f64,
    },
    /// Reciprocal CBF (30) on `h1 = ḣ + λ h`: `B = 1/h1`, `Ḃ ≤ γ / B` ⇔ `ḣ1 ≥ −γ h1³`.
    Reciprocal {
        /// `λ` of the shifted barrier `h1 = ḣ + λ h` \[1/s\] (`barrier.lambda`).
        lambda: f64,
        /// `γ`, the gain on `h1³` in the allowed rate of approach \[s/m²\] (`barrier.gamma`).
        gamma: f64,
    },
}

impl BarrierForm {
    /// Exponential CBF from its two (positive, real) poles.
    pub fn exponential_from_poles(p1: f64, p2: f64) -> Self {
        BarrierForm::Exponential { k0: p1 * p2, k1: p1 + p2 }
    }

    /// The lower bound `ḧ ≥ −bound` the form demands, i.e. `bound` such that the condition
    /// reads `ḧ + bound ≥ 0`; also returns `B` for the reciprocal form.
    pub fn hdd_bound(&self, b: &BarrierValues) -> (f64, Option<f64>) {
        match *self {
            // spec §3: ḧ + k1 ḣ + k0 h ≥ 0.
            BarrierForm::Exponential { k0, k1 } => (k1 * b.h_dot + k0 * b.h, None),
            // spec §3, eq. (30): Ḃ = −ḣ1/h1² ≤ γ h1  ⇔  ḧ + λ ḣ + γ h1³ ≥ 0.
            BarrierForm::Reciprocal { lambda, gamma } => {
                let h1 = b.h_dot + lambda * b.h;
                (lambda * b.h_dot + gamma * h1 * h1 * h1, Some(1.0 / h1))
            }
        }
    }
}
