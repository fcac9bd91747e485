//! Robust rows: the uncertainty bounds on the output dynamics and their exact mapping onto
//! each virtual input (spec §4, paper Section IV).
//!
//! On the true plant the pre-control law (42) gives `ÿ = μ + Δ1 + Δ2 μ` (eq. (44)). The
//! operator bounds `|Δ1_i| ≤ Δ1max` (m/s²) and `Δ2 = diag(d_i)` with
//! `d_i ∈ [Δ2min, Δ2max]`, `Δ2min > −1` (symmetric by default: `Δ2min = −Δ2max`, so
//! `Δ2max < 1`). For one output (the cart) that is exactly eq. (44); for several outputs the
//! diagonal structure is what keeps the mapping exact and linear.
//!
//! A condition on a virtual input `v = cᵀ μ + c0` of the form `σ · v_true + e δ ≤ r` becomes,
//! because it is affine in the uncertainty, its worst case over the box's vertices:
//!
//! * **mapped** (default): `v_true = cᵀ (μ + Δ1 + Δ2 μ) + c0`, so for every vertex
//!   `d ∈ {Δ2min, Δ2max}^m` the row `σ (Σ_i c_i (1 + d_i) μ_i + c0) + e δ ≤ r − ‖c‖₁ Δ1max`
//!   (2 rows for the cart: `1 + Δ2min` and `1 + Δ2max`; `1 − Δ2max` for the first when symmetric);
//! * **constant** (the paper's per-constraint constants Δv, Δb, Δc, an override):
//!   `v_true = v + Δ1 + Δ2 v` with `|Δ1| ≤ d1`, `Δ2 ∈ [d2min, d2max]`, giving the two rows
//!   `σ (1 + d) v + e δ ≤ r − d1`.

use serde::Serialize;

/// Constant bounds on one virtual input's uncertainty (the paper's Δv / Δb / Δc, §4).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, serde::Deserialize, schemars::JsonSchema)]
pub struct ConstantBound {
    /// Bound on the additive term (same unit as the virtual input).
    pub d1_max: f64,
    /// Lower end of the multiplicative term (> −1).
    pub d2_min: f64,
    /// Upper end of the multiplicative term.
    pub d2_max: f64,
}

/// The uncertainty the robust controllers must tolerate.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, serde::Deserialize, schemars::JsonSchema)]
pub struct Uncertainty {
    /// `Δ1max` [m/s²] per output.
    pub delta1_max: f64,
    /// Lower end of `Δ2` (dimensionless, > −1).
    pub delta2_min: f64,
    /// Upper end of `Δ2` (dimensionless).
    pub delta2_max: f64,
    /// Override for the CLF virtual input `μ_v = L_G V μ` (paper's Δv1max, Δv2max).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub clf_override: Option<ConstantBound>,
    /// Override for the barrier virtual input `μ_b` (paper's Δb1max, Δb2max).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cbf_override: Option<ConstantBound>,
    /// Override for the model constraint virtual inputs `μ_c` (paper's Δc1max, Δc2max).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub constraint_override: Option<ConstantBound>,
}

impl Uncertainty {
    /// Symmetric `|Δ2| ≤ Δ2max`, no overrides.
    pub fn symmetric(delta1_max: f64, delta2_max: f64) -> Self {
        Self {
            delta1_max,
            delta2_min: -delta2_max,
            delta2_max,
            clf_override: None,
            cbf_override: None,
            constraint_override: None,
        }
    }

    /// No uncertainty (the nominal model is exact).
    pub fn none() -> Self {
        Self::symmetric(0.0, 0.0)
    }
}

/// How one condition is robustified.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Robustness {
    /// The nominal row only.
    Nominal,
    /// Exact mapping of `(Δ1max, [Δ2min, Δ2max])` onto the virtual input.
    Mapped {
        /// `Δ1max` \[m/s²\].
        delta1_max: f64,
        /// `Δ2min` (dimensionless, > −1).
        delta2_min: f64,
        /// `Δ2max` (dimensionless).
        delta2_max: f64,
    },
    /// Constant per-constraint bounds.
    Constant(ConstantBound),
}

impl Robustness {
    /// The robustness of a condition given the global bounds and its optional override.
    pub fn for_condition(u: &Uncertainty, override_: Option<ConstantBound>) -> Self {
        match override_ {
            Some(c) => Robustness::Constant(c),
            None => Robustness::Mapped { delta1_max: u.delta1_max, delta2_min: u.delta2_min, delta2_max: u.delta2_max },
        }
    }

    /// Rows one condition expands to for `m` outputs.
    pub fn rows(&self, m: usize) -> usize {
        match self {
            Robustness::Nominal => 1,
            Robustness::Mapped { .. } => 1 << m,
            Robustness::Constant(_) => 2,
        }
    }
}
