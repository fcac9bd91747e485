//! The rows of a controller's QP (spec §2–§5): the CLF, barrier, input-bound and
//! acceleration rows `G z ≤ g` in the unscaled variables `z = [μ, δ]`, robustified over the
//! uncertainty vertices where the controller asks for it, each with its [`RowLabel`]. Owns the
//! fixed-capacity row buffer and what goes into it; scaling and solving are the controller's.

use nalgebra::{DMatrix, DVector};

use super::family::ConstraintRows;
use super::qp::{MAX_ROWS, MAX_VARS};
use super::report::RowLabel;
use super::robust::Robustness;
use super::sampled::DiscreteRow;
use super::settings::QpSettings;
use crate::model::MAX_OUTPUTS;

/// What one state contributes to the rows: the output dynamics through (42) and the CLF and
/// barrier terms, all evaluated at that state.
pub(super) struct RowInputs<'a> {
    /// `A⁻¹` of the output dynamics `ÿ = b + A u`.
    pub a_inv: &'a DMatrix<f64>,
    /// `b` of the output dynamics.
    pub b: &'a DVector<f64>,
    /// `L_G V` (one entry per output).
    pub lg_v: &'a [f64],
    /// `V(η)`.
    pub v: f64,
    /// `L_F V`.
    pub lf_v: f64,
    /// The RES-CLF rate `c3/ε`.
    pub rate: f64,
    /// `∇h` (one entry per output).
    pub grad: &'a [f64],
    /// `ẏᵀ∇²h ẏ`.
    pub curvature: f64,
    /// The barrier form's bound on `−μ_b`.
    pub hdd_bound: f64,
    /// The sampled-data barrier's rows on output `k` in place of the continuous ones: two decay
    /// rows (spec §9.3) and the stop row (spec §9.7).
    pub discrete: Option<(usize, [DiscreteRow; 3])>,
}

/// Unscaled rows `G z ≤ g` in `z = [μ, δ]`, with labels.
pub(super) struct Rows {
    n: usize,
    pub count: usize,
    pub g: [[f64; MAX_VARS]; MAX_ROWS],
    pub rhs: [f64; MAX_ROWS],
    pub labels: [RowLabel; MAX_ROWS],
}

impl Rows {
    pub fn new(n: usize) -> Box<Self> {
        Box::new(Self {
            n,
            count: 0,
            g: [[0.0; MAX_VARS]; MAX_ROWS],
            rhs: [0.0; MAX_ROWS],
            labels: [RowLabel::Clf { vertex: 0 }; MAX_ROWS],
        })
    }

    fn push(&mut self, mu_coef: &[f64], delta_coef: f64, rhs: f64, label: RowLabel) {
        let i = self.count;
        let row = &mut self.g[i];
        row[..mu_coef.len()].copy_from_slice(mu_coef);
        row[self.n - 1] = delta_coef;
        self.rhs[i] = rhs;
        self.labels[i] = label;
        self.count += 1;
    }

    /// Pushes `σ · v_true + e δ ≤ r` for `v = cᵀ μ + c0`, robustified (module `robust`).
    #[allow(clippy::too_many_arguments)]
    fn push_condition(
        &mut self,
        c: &[f64],
        c0: f64,
        sigma: f64,
        delta_coef: f64,
        r: f64,
        robustness: Robustness,
        label: impl Fn(u8) -> RowLabel,
    ) {
        let m = c.len();
        let mut coef = [0.0; MAX_OUTPUTS];
        match robustness {
            Robustness::Nominal => {
                for i in 0..m {
                    coef[i] = sigma * c[i];
                }
                self.push(&coef[..m], delta_coef, r - sigma * c0, label(0));
            }
            // spec §4: worst case of the affine uncertainty over the box vertices.
            Robustness::Mapped { delta1_max, delta2_min, delta2_max } => {
                let c_l1: f64 = c.iter().map(|v| v.abs()).sum();
                for vertex in 0..(1usize << m) {
                    for i in 0..m {
                        let d = if vertex & (1 << i) != 0 { delta2_max } else { delta2_min };
                        coef[i] = sigma * c[i] * (1.0 + d);
                    }
                    self.push(&coef[..m], delta_coef, r - sigma * c0 - c_l1 * delta1_max, label(vertex as u8));
                }
            }
            Robustness::Constant(b) => {
                for (vertex, d) in [b.d2_min, b.d2_max].into_iter().enumerate() {
                    for i in 0..m {
                        coef[i] = sigma * (1.0 + d) * c[i];
                    }
                    self.push(&coef[..m], delta_coef, r - sigma * (1.0 + d) * c0 - b.d1_max, label(vertex as u8));
                }
            }
        }
    }

    /// Writes the unscaled rows of the controller `s` selects at the state behind `at`
    /// ([`QpSettings::row_count`] of them).
    pub fn assemble(&mut self, s: &QpSettings, at: &RowInputs) {
        let m = self.n - 1;
        let kind = s.kind;
        let unc = s.uncertainty;
        self.count = 0;
        let zero = [0.0; MAX_OUTPUTS];

        // CLF (23): L_F V + L_G V μ + (c3/ε) V ≤ δ; robust form (53)–(58).
        let clf_rob =
            if kind.is_robust() { Robustness::for_condition(&unc, unc.clf_override) } else { Robustness::Nominal };
        let e = if kind.has_slack() { -1.0 } else { 0.0 };
        self.push_condition(at.lg_v, 0.0, 1.0, e, -at.lf_v - at.rate * at.v, clf_rob, |vertex| RowLabel::Clf {
            vertex,
        });

        // Barrier: μ_b + bound ≥ 0 with μ_b = ∇h μ + ẏᵀ∇²hẏ, i.e. −μ_b ≤ bound (§3); robust
        // form (67)–(73).
        if let Some((k, rows)) = at.discrete {
            // spec §9.3, §9.7: decay rows (vertices 0, 1: Δ2min, Δ2max), then the stop row.
            for (i, row) in rows.iter().enumerate() {
                let mut coef = zero;
                coef[k] = row.coef;
                let label =
                    if i < 2 { RowLabel::Barrier { vertex: i as u8 } } else { RowLabel::Stop { output: k as u8 } };
                self.push(&coef[..m], 0.0, row.rhs, label);
            }
        } else if kind.has_barrier() {
            let rob =
                if kind.is_robust() { Robustness::for_condition(&unc, unc.cbf_override) } else { Robustness::Nominal };
            self.push_condition(at.grad, at.curvature, -1.0, 0.0, at.hdd_bound, rob, |vertex| RowLabel::Barrier {
                vertex,
            });
        }

        // Input bounds through (42), model-independent (Remark 8): never robustified.
        if kind.has_input_bounds() {
            for i in 0..m {
                let mut coef = [0.0; MAX_OUTPUTS];
                let mut a_inv_b = 0.0;
                for j in 0..m {
                    coef[j] = at.a_inv[(i, j)];
                    a_inv_b += at.a_inv[(i, j)] * at.b[j];
                }
                self.push(&coef[..m], 0.0, s.u_max[i] + a_inv_b, RowLabel::InputMax { input: i as u8 });
                for c in coef.iter_mut() {
                    *c = -*c;
                }
                self.push(&coef[..m], 0.0, -s.u_min[i] - a_inv_b, RowLabel::InputMin { input: i as u8 });
            }
        }

        // Model constraint: |ÿ_i| ≤ a_max on the *true* acceleration, (74)–(84).
        let accel = match kind.constraint_rows() {
            ConstraintRows::None => None,
            ConstraintRows::Nominal => Some(Robustness::Nominal),
            ConstraintRows::Robust => Some(Robustness::for_condition(&unc, unc.constraint_override)),
        };
        if let Some(rob) = accel {
            for i in 0..m {
                let mut c = zero;
                c[i] = 1.0;
                let o = i as u8;
                self.push_condition(&c[..m], 0.0, 1.0, 0.0, s.a_max, rob, |vertex| RowLabel::AccelMax {
                    output: o,
                    vertex,
                });
                self.push_condition(&c[..m], 0.0, -1.0, 0.0, s.a_max, rob, |vertex| RowLabel::AccelMin {
                    output: o,
                    vertex,
                });
            }
        }
    }
}
