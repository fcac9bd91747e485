//! What every tick reports (spec §6). Plain `Copy` data with fixed-size arrays so a
//! report can be handed to taps without allocating.

use serde::Serialize;

use super::family::ControllerKind;
use super::qp::{QpStatus, SolverKind};
use crate::model::MAX_OUTPUTS;

/// Which condition a QP row encodes; `vertex` numbers the uncertainty vertex of a robust row.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case", tag = "kind")]
pub enum RowLabel {
    /// A CLF row: the CLF condition (17)/(23), or one vertex of its robust form.
    Clf {
        /// The `Δ2` vertex: bit `i` set for the `Δ2max` end on output `i` (for the cart 0 is the
        /// `Δ2min` end, 1 the `Δ2max` end); 0 for a nominal row.
        vertex: u8,
    },
    /// A barrier row: the continuous CBF condition (or a vertex of its robust form), or with
    /// the sampled barrier one of the two decay rows (spec §9.3).
    Barrier {
        /// The `Δ2` vertex as for `Clf`; a decay row's 0 is the `Δ2min` (braking) row, 1 the `Δ2max` one.
        vertex: u8,
    },
    /// The sampled barrier's stop row (spec §9.7): the hold ends where full braking still
    /// stops before the limit, for every plant inside the bounds.
    Stop {
        /// The output whose upper limit the row guards (0 for the cart).
        output: u8,
    },
    /// The input's upper bound `u ≤ u_max`, written in `μ` through (42).
    InputMax {
        /// Index of the input.
        input: u8,
    },
    /// The input's lower bound `u ≥ u_min`, written in `μ` through (42).
    InputMin {
        /// Index of the input.
        input: u8,
    },
    /// The acceleration limit `ÿ ≤ a_max`: nominal, or one vertex of its robust form.
    AccelMax {
        /// The output whose acceleration is limited.
        output: u8,
        /// The `Δ2` vertex as for `Clf` (0 for the nominal row).
        vertex: u8,
    },
    /// The acceleration limit `ÿ ≥ −a_max`: nominal, or one vertex of its robust form.
    AccelMin {
        /// The output whose acceleration is limited.
        output: u8,
        /// The `Δ2` vertex as for `Clf` (0 for the nominal row).
        vertex: u8,
    },
}

/// One control step's outcome and every quantity the operator or a test may want to see.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct TickReport {
    /// The controller whose QP this tick solved.
    pub controller: ControllerKind,
    /// The solver whose answer stands (`exact` when it re-solved a tick clarabel did not answer).
    pub solver: SolverKind,
    /// How the solve ended (`invalid-state`: nothing was solved and `u = 0`).
    pub status: QpStatus,
    /// The command fell back to the safest admissible input (infeasible or failed QP).
    pub fallback: bool,
    /// Number of outputs `m`: the entries of `mu`, `u_qp`, `u` and `round_toward` in use.
    pub n_outputs: usize,
    /// CLF value `V(η)`.
    pub v: f64,
    /// Barrier `h` (for the cart `x_max − x1`) \[m\].
    pub h: f64,
    /// `ḣ` [m/s].
    pub h_dot: f64,
    /// Reciprocal barrier `B = 1/h1`, when that form is in use.
    pub b_recip: Option<f64>,
    /// CLF slack δ.
    pub delta_slack: f64,
    /// Output-level virtual input μ (the commanded nominal `ÿ`) [m/s²].
    pub mu: [f64; MAX_OUTPUTS],
    /// Input from (42) before saturation \[N\].
    pub u_qp: [f64; MAX_OUTPUTS],
    /// Input after saturation to `[u_min, u_max]` \[N\].
    pub u: [f64; MAX_OUTPUTS],
    /// CLF virtual input `μ_v = L_G V μ`.
    pub mu_v: f64,
    /// Barrier virtual input `μ_b`, the nominal `ḧ` [m/s²].
    pub mu_b: f64,
    /// Nominal CLF condition `L_F V + L_G V μ + (c3/ε) V` (≤ δ when it holds).
    pub clf_condition: f64,
    /// Nominal barrier condition `μ_b + k1 ḣ + k0 h` (exponential) or its reciprocal
    /// counterpart (≥ 0 when it holds).
    pub barrier_condition: f64,
    /// Bit `i` set when row `i` is active (see [`crate::control::QpController::row_labels`]).
    pub active_rows: u128,
    /// Number of rows of this tick's QP.
    pub n_rows: usize,
    /// Solver effort: interior-point iterations, or active sets the exact solver tried (summed
    /// when the exact solver re-solved a clarabel tick).
    pub iterations: u32,
    /// Wall time of the QP solve \[µs\].
    pub solve_time_us: f64,
    /// Theorem-1 monitor `w(t) = ∫ max(δ, 0)/V dt` (spec §6).
    pub w_monitor: f64,
    /// Which way to round each input to the DAC's grid: −1 down, +1 up, 0 to the nearest.
    /// With a barrier row active the command sits on the robust condition, so it is rounded
    /// towards the side that brakes (spec §5).
    pub round_toward: [i8; MAX_OUTPUTS],
    /// With a cross-checking exact solver: the largest difference between its solution and
    /// clarabel's on this tick, in the scaled variables; infinite when one proves infeasible
    /// what the other solves; NaN when not checked or clarabel gave no answer.
    pub cross_check: f64,
}

impl TickReport {
    /// Whether row `i` was active.
    pub fn row_active(&self, i: usize) -> bool {
        i < 128 && self.active_rows & (1u128 << i) != 0
    }
}
