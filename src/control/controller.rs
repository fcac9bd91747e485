//! The QP controller: assembles the rows of the chosen controller from the model, the RES-CLF,
//! the barrier and the uncertainty bounds, scales them, solves, and turns μ back into `u`
//! through the pre-control law (42).

use std::time::Instant;

use nalgebra::{DMatrix, DVector};
use serde::Serialize;
use thiserror::Error;

use super::barrier::{BarrierForm, OutputBarrier};
use super::care::{CareError, check_positive_definite};
use super::clf::ResClf;
use super::family::{ConstraintRows, ControllerKind};
use super::qp::{MAX_ROWS, MAX_VARS, QpBuildError, QpSolver, QpStatus, ScaledQp, SolverKind, build_solver};
use super::report::{RowLabel, TickReport};
use super::robust::{ConstantBound, Robustness, Uncertainty};
use crate::model::{ControlAffineModel, MAX_OUTPUTS, OutputDynamics};

/// Everything that shapes a controller's QP. All of it can change between ticks through
/// [`QpController::reconfigure`].
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct QpSettings {
    pub kind: ControllerKind,
    pub solver: SolverKind,
    /// Output targets `y_d` (for the cart `x_d` [m]).
    pub y_d: Vec<f64>,
    /// CLF weight `Q` (`2m × 2m`, symmetric positive definite), row-major.
    pub q: Vec<f64>,
    /// RES-CLF `ε` (control-spec §2).
    pub epsilon: f64,
    pub barrier: BarrierSpec,
    /// Slack weight `p` in `μᵀμ + p δ²`.
    pub slack_weight: f64,
    /// Input bounds [N].
    pub u_min: Vec<f64>,
    pub u_max: Vec<f64>,
    /// Limit on each output's true acceleration `|ÿ_i| ≤ a_max` [m/s²] (constrained kinds).
    pub a_max: f64,
    pub uncertainty: Uncertainty,
}

/// Serializable mirror of [`BarrierForm`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(rename_all = "kebab-case", tag = "form")]
pub enum BarrierSpec {
    Exponential { p1: f64, p2: f64 },
    Reciprocal { lambda: f64, gamma: f64 },
}

impl BarrierSpec {
    pub fn form(&self) -> BarrierForm {
        match *self {
            BarrierSpec::Exponential { p1, p2 } => BarrierForm::exponential_from_poles(p1, p2),
            BarrierSpec::Reciprocal { lambda, gamma } => BarrierForm::Reciprocal { lambda, gamma },
        }
    }
}

/// A setting that cannot be used, named by its profile key.
#[derive(Debug, Clone, PartialEq, Error)]
#[error("{key}: {reason}")]
pub struct SettingsError {
    pub key: &'static str,
    pub reason: String,
}

fn bad(key: &'static str, reason: impl Into<String>) -> SettingsError {
    SettingsError { key, reason: reason.into() }
}

fn finite(key: &'static str, v: f64) -> Result<f64, SettingsError> {
    if v.is_finite() { Ok(v) } else { Err(bad(key, format!("must be a finite number, got {v}"))) }
}

fn positive(key: &'static str, v: f64) -> Result<f64, SettingsError> {
    if finite(key, v)? > 0.0 { Ok(v) } else { Err(bad(key, format!("must be > 0, got {v}"))) }
}

impl QpSettings {
    /// Checks every invariant the controller relies on, for `m` outputs. The keys are the
    /// profile's (`profiles/README.md`), so the same check serves files and live edits.
    pub fn validate(&self, m: usize) -> Result<(), SettingsError> {
        if self.y_d.len() != m {
            return Err(bad("targets.x_d", format!("needs {m} value(s)")));
        }
        for &y in &self.y_d {
            finite("targets.x_d", y)?;
        }
        if self.q.len() != 4 * m * m {
            return Err(bad("clf.q", format!("must be {n}×{n}", n = 2 * m)));
        }
        for &q in &self.q {
            finite("clf.q", q)?;
        }
        match check_positive_definite(&self.q_matrix(m)) {
            Ok(()) => {}
            Err(CareError::BadShape { .. }) => return Err(bad("clf.q", "must be symmetric")),
            Err(_) => return Err(bad("clf.q", "must be positive definite")),
        }
        positive("clf.epsilon", self.epsilon)?;
        match self.barrier {
            BarrierSpec::Exponential { p1, p2 } => {
                positive("barrier.poles", p1)?;
                positive("barrier.poles", p2)?;
            }
            BarrierSpec::Reciprocal { lambda, gamma } => {
                positive("barrier.lambda", lambda)?;
                positive("barrier.gamma", gamma)?;
            }
        }
        positive("qp.slack_weight", self.slack_weight)?;
        if self.u_min.len() != m || self.u_max.len() != m {
            return Err(bad("limits.u_min", format!("needs {m} value(s)")));
        }
        for (&lo, &hi) in self.u_min.iter().zip(&self.u_max) {
            finite("limits.u_min", lo)?;
            finite("limits.u_max", hi)?;
            if lo >= hi {
                return Err(bad("limits.u_min", format!("u_min ({lo}) must be below u_max ({hi})")));
            }
        }
        positive("limits.a_max", self.a_max)?;
        let u = &self.uncertainty;
        if finite("robust.delta1_max", u.delta1_max)? < 0.0 {
            return Err(bad("robust.delta1_max", "must be ≥ 0"));
        }
        check_delta2("robust.delta2_max", "robust.delta2_min", u.delta2_min, u.delta2_max)?;
        for (key1, key2, key2min, ov) in [
            ("robust.clf_override.d1_max", "robust.clf_override.d2_max", "robust.clf_override.d2_min", u.clf_override),
            ("robust.cbf_override.d1_max", "robust.cbf_override.d2_max", "robust.cbf_override.d2_min", u.cbf_override),
            (
                "robust.constraint_override.d1_max",
                "robust.constraint_override.d2_max",
                "robust.constraint_override.d2_min",
                u.constraint_override,
            ),
        ] {
            if let Some(c) = ov {
                if finite(key1, c.d1_max)? < 0.0 {
                    return Err(bad(key1, "must be ≥ 0"));
                }
                check_delta2(key2, key2min, c.d2_min, c.d2_max)?;
            }
        }
        let rows = row_count(self, m);
        if rows > MAX_ROWS {
            return Err(bad("controller", format!("needs {rows} QP rows, more than {MAX_ROWS}")));
        }
        Ok(())
    }

    pub fn q_matrix(&self, m: usize) -> DMatrix<f64> {
        DMatrix::from_row_slice(2 * m, 2 * m, &self.q)
    }
}

fn check_delta2(key_max: &'static str, key_min: &'static str, lo: f64, hi: f64) -> Result<(), SettingsError> {
    finite(key_max, hi)?;
    finite(key_min, lo)?;
    if (lo + hi).abs() < 1e-15 && hi < 0.0 {
        return Err(bad(key_max, format!("must be ≥ 0 (got {hi}): it bounds |Δ2|")));
    }
    // control-spec §4: 1 + Δ2 must stay positive, else the sign of the control direction is
    // unknown and no robust row can be written.
    if lo <= -1.0 {
        if (lo + hi).abs() < 1e-15 {
            return Err(bad(
                key_max,
                format!("must be < 1 (got {hi}): with |Δ2| ≥ 1 the control direction is unknown"),
            ));
        }
        return Err(bad(key_min, format!("must be > −1 (got {lo}): the control direction would be unknown")));
    }
    if lo > hi {
        return Err(bad(key_min, format!("must not exceed the upper bound ({lo} > {hi})")));
    }
    Ok(())
}

/// Rows of a controller's QP for `m` outputs (fixed for given settings).
fn row_count(s: &QpSettings, m: usize) -> usize {
    let u = &s.uncertainty;
    let robust = |ov: Option<ConstantBound>| Robustness::for_condition(u, ov);
    let mut rows = if s.kind.is_robust() { robust(u.clf_override).rows(m) } else { 1 };
    if s.kind.has_barrier() {
        rows += if s.kind.is_robust() { robust(u.cbf_override).rows(m) } else { 1 };
    }
    if s.kind.has_input_bounds() {
        rows += 2 * m;
    }
    rows += match s.kind.constraint_rows() {
        ConstraintRows::None => 0,
        ConstraintRows::Nominal => 2 * m,
        ConstraintRows::Robust => 2 * m * robust(u.constraint_override).rows(m),
    };
    rows
}

#[derive(Debug, Error)]
pub enum ControlError {
    #[error(transparent)]
    Settings(#[from] SettingsError),
    #[error("clf.q: {0}")]
    Care(#[from] CareError),
    #[error(transparent)]
    Solver(#[from] QpBuildError),
    #[error("the model has {0} outputs; at most {MAX_OUTPUTS} are supported")]
    TooManyOutputs(usize),
}

/// Unscaled rows `G z ≤ g` in `z = [μ, δ]`, with labels.
struct Rows {
    n: usize,
    count: usize,
    g: [[f64; MAX_VARS]; MAX_ROWS],
    rhs: [f64; MAX_ROWS],
    labels: [RowLabel; MAX_ROWS],
}

impl Rows {
    fn new(n: usize) -> Box<Self> {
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
            // control-spec §4: worst case of the affine uncertainty over the box vertices.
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
}

/// A CLF/CBF-QP controller for any [`ControlAffineModel`] and [`OutputBarrier`].
pub struct QpController<M: ControlAffineModel, B: OutputBarrier> {
    model: M,
    barrier: B,
    settings: QpSettings,
    form: BarrierForm,
    clf: ResClf,
    solver: Box<dyn QpSolver>,
    m: usize,
    // workspace, allocated once
    od: OutputDynamics,
    eta: DVector<f64>,
    a_inv: DMatrix<f64>,
    rows: Box<Rows>,
    qp: ScaledQp,
    w_monitor: f64,
}

impl<M: ControlAffineModel, B: OutputBarrier> QpController<M, B> {
    pub fn new(model: M, barrier: B, settings: QpSettings) -> Result<Self, ControlError> {
        let m = model.n_outputs();
        if m == 0 || m > MAX_OUTPUTS {
            return Err(ControlError::TooManyOutputs(m));
        }
        settings.validate(m)?;
        let clf = ResClf::new(m, &settings.q_matrix(m), settings.epsilon)?;
        let solver = build_solver(settings.solver, m + 1, row_count(&settings, m))?;
        Ok(Self {
            form: settings.barrier.form(),
            model,
            barrier,
            settings,
            clf,
            solver,
            m,
            od: OutputDynamics::zeros(m),
            eta: DVector::zeros(2 * m),
            a_inv: DMatrix::zeros(m, m),
            rows: Rows::new(m + 1),
            qp: ScaledQp::new(m + 1),
            w_monitor: 0.0,
        })
    }

    pub fn settings(&self) -> &QpSettings {
        &self.settings
    }
    pub fn model(&self) -> &M {
        &self.model
    }
    pub fn barrier(&self) -> &B {
        &self.barrier
    }
    /// Changes the barrier's parameters (e.g. `x_max`): takes effect at the next step.
    pub fn barrier_mut(&mut self) -> &mut B {
        &mut self.barrier
    }
    pub fn clf(&self) -> &ResClf {
        &self.clf
    }
    pub fn n_outputs(&self) -> usize {
        self.m
    }

    /// Applies new settings; on error nothing changes. Rebuilds only what the change needs:
    /// the CARE when `Q` or `ε` changed, the solver when the QP's shape or solver changed.
    pub fn reconfigure(&mut self, settings: QpSettings) -> Result<(), ControlError> {
        settings.validate(self.m)?;
        let clf = if settings.q != self.settings.q || settings.epsilon != self.settings.epsilon {
            Some(ResClf::new(self.m, &settings.q_matrix(self.m), settings.epsilon)?)
        } else {
            None
        };
        let rows = row_count(&settings, self.m);
        let solver = if rows != row_count(&self.settings, self.m) || settings.solver != self.settings.solver {
            Some(build_solver(settings.solver, self.m + 1, rows)?)
        } else {
            None
        };
        if let Some(clf) = clf {
            self.clf = clf;
        }
        if let Some(solver) = solver {
            self.solver = solver;
        }
        self.form = settings.barrier.form();
        self.settings = settings;
        Ok(())
    }

    /// Restarts the Theorem-1 monitor.
    pub fn reset_monitor(&mut self) {
        self.w_monitor = 0.0;
    }

    /// Labels of the rows of the last step's QP.
    pub fn row_labels(&self) -> &[RowLabel] {
        &self.rows.labels[..self.rows.count]
    }

    /// One control step at (estimated) state `x`, `dt` seconds after the previous one.
    /// Never fails: an infeasible or failed QP and a non-finite state are statuses in the
    /// report. Allocation-free.
    pub fn step(&mut self, x: &[f64], dt: f64) -> TickReport {
        let m = self.m;
        let mut report = TickReport {
            controller: self.settings.kind,
            solver: self.solver.kind(),
            status: QpStatus::Solved,
            fallback: false,
            n_outputs: m,
            v: f64::NAN,
            h: f64::NAN,
            h_dot: f64::NAN,
            b_recip: None,
            delta_slack: 0.0,
            mu: [0.0; MAX_OUTPUTS],
            u_qp: [0.0; MAX_OUTPUTS],
            u: [0.0; MAX_OUTPUTS],
            mu_v: 0.0,
            mu_b: 0.0,
            clf_condition: 0.0,
            barrier_condition: 0.0,
            active_rows: 0,
            n_rows: 0,
            iterations: 0,
            solve_time_us: 0.0,
            w_monitor: self.w_monitor,
        };
        if x.len() != self.model.n_states() || x.iter().any(|v| !v.is_finite()) {
            report.status = QpStatus::InvalidState;
            return report;
        }
        self.model.output_dynamics(x, &mut self.od);
        self.a_inv.copy_from(&self.od.a);
        let invertible = self.a_inv.try_inverse_mut();
        if !invertible || self.a_inv.iter().chain(self.od.b.iter()).any(|v| !v.is_finite()) {
            report.status = QpStatus::InvalidState;
            return report;
        }

        // Transverse state η = [y − y_d; ẏ] and the RES-CLF (control-spec §2).
        for i in 0..m {
            self.eta[i] = self.od.y[i] - self.settings.y_d[i];
            self.eta[m + i] = self.od.y_dot[i];
        }
        let mut lg_v = [0.0; MAX_OUTPUTS];
        let clf = self.clf.evaluate(&self.eta, &mut lg_v[..m]);
        let rate = self.clf.rate();

        let mut grad = [0.0; MAX_OUTPUTS];
        let bar = self.barrier.evaluate(self.od.y.as_slice(), self.od.y_dot.as_slice(), &mut grad[..m]);
        let (hdd_bound, b_recip) = self.form.hdd_bound(&bar);

        self.assemble(&lg_v[..m], clf.v, clf.lf_v, rate, &grad[..m], bar.curvature, hdd_bound);

        let scale = self.scale_rows();
        let t0 = Instant::now();
        let sol = self.solver.solve(&self.qp);
        report.solve_time_us = t0.elapsed().as_secs_f64() * 1e6;
        report.iterations = sol.iterations;
        report.status = sol.status;
        report.active_rows = sol.active;
        report.n_rows = self.rows.count;

        let mut mu = [0.0; MAX_OUTPUTS];
        let mut u = [0.0; MAX_OUTPUTS];
        let delta;
        if sol.status == QpStatus::Solved {
            for i in 0..m {
                mu[i] = sol.z[i] * scale.mu;
            }
            delta = if self.settings.kind.has_slack() { sol.z[m] * scale.delta } else { 0.0 };
            // Pre-control law (42): u = A⁻¹ (μ − b).
            for i in 0..m {
                u[i] = (0..m).map(|j| self.a_inv[(i, j)] * (mu[j] - self.od.b[j])).sum();
            }
        } else {
            // control-spec §5: the safest admissible input maximises ḧ = ∇h (b + A u):
            // each input at the bound that pushes ḧ up (full braking away from x_max).
            report.fallback = true;
            for i in 0..m {
                let dhdd_du: f64 = (0..m).map(|j| grad[j] * self.od.a[(j, i)]).sum();
                u[i] = if dhdd_du < 0.0 {
                    self.settings.u_min[i]
                } else if dhdd_du > 0.0 {
                    self.settings.u_max[i]
                } else {
                    0.0f64.clamp(self.settings.u_min[i], self.settings.u_max[i])
                };
            }
            for j in 0..m {
                mu[j] = self.od.b[j] + (0..m).map(|i| self.od.a[(j, i)] * u[i]).sum::<f64>();
            }
            delta = 0.0;
        }
        let mu_v: f64 = (0..m).map(|i| lg_v[i] * mu[i]).sum();
        let mu_b: f64 = (0..m).map(|i| grad[i] * mu[i]).sum::<f64>() + bar.curvature;
        report.clf_condition = clf.lf_v + mu_v + rate * clf.v;
        // On a fallback tick δ reports the CLF violation the command implies.
        report.delta_slack = if report.fallback { report.clf_condition.max(0.0) } else { delta };
        report.mu = mu;
        report.u_qp = u;
        for i in 0..m {
            report.u[i] = u[i].clamp(self.settings.u_min[i], self.settings.u_max[i]);
        }
        report.v = clf.v;
        report.h = bar.h;
        report.h_dot = bar.h_dot;
        report.b_recip = b_recip;
        report.mu_v = mu_v;
        report.mu_b = mu_b;
        report.barrier_condition = mu_b + hdd_bound;

        // Theorem 1 monitor (control-spec §6): w = ∫ max(δ, 0)/V dt.
        let d = report.delta_slack.max(0.0);
        if d > 0.0 && clf.v > 1e-300 && dt.is_finite() && dt > 0.0 {
            self.w_monitor += dt * d / clf.v;
        }
        report.w_monitor = self.w_monitor;
        report
    }

    /// Writes the unscaled rows of the chosen controller.
    #[allow(clippy::too_many_arguments)]
    fn assemble(&mut self, lg_v: &[f64], v: f64, lf_v: f64, rate: f64, grad: &[f64], curvature: f64, hdd_bound: f64) {
        let m = self.m;
        let kind = self.settings.kind;
        let unc = self.settings.uncertainty;
        let rows = &mut self.rows;
        rows.count = 0;
        let zero = [0.0; MAX_OUTPUTS];

        // CLF (23): L_F V + L_G V μ + (c3/ε) V ≤ δ; robust form (53)–(58).
        let clf_rob =
            if kind.is_robust() { Robustness::for_condition(&unc, unc.clf_override) } else { Robustness::Nominal };
        let e = if kind.has_slack() { -1.0 } else { 0.0 };
        rows.push_condition(lg_v, 0.0, 1.0, e, -lf_v - rate * v, clf_rob, |vertex| RowLabel::Clf { vertex });

        // Barrier: μ_b + bound ≥ 0 with μ_b = ∇h μ + ẏᵀ∇²hẏ, i.e. −μ_b ≤ bound (§3); robust
        // form (67)–(73).
        if kind.has_barrier() {
            let rob =
                if kind.is_robust() { Robustness::for_condition(&unc, unc.cbf_override) } else { Robustness::Nominal };
            rows.push_condition(grad, curvature, -1.0, 0.0, hdd_bound, rob, |vertex| RowLabel::Barrier { vertex });
        }

        // Input bounds through (42), model-independent (Remark 8): never robustified.
        if kind.has_input_bounds() {
            for i in 0..m {
                let mut coef = [0.0; MAX_OUTPUTS];
                let mut a_inv_b = 0.0;
                for j in 0..m {
                    coef[j] = self.a_inv[(i, j)];
                    a_inv_b += self.a_inv[(i, j)] * self.od.b[j];
                }
                rows.push(&coef[..m], 0.0, self.settings.u_max[i] + a_inv_b, RowLabel::InputMax { input: i as u8 });
                for c in coef.iter_mut() {
                    *c = -*c;
                }
                rows.push(&coef[..m], 0.0, -self.settings.u_min[i] - a_inv_b, RowLabel::InputMin { input: i as u8 });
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
                rows.push_condition(&c[..m], 0.0, 1.0, 0.0, self.settings.a_max, rob, |vertex| RowLabel::AccelMax {
                    output: o,
                    vertex,
                });
                rows.push_condition(&c[..m], 0.0, -1.0, 0.0, self.settings.a_max, rob, |vertex| RowLabel::AccelMin {
                    output: o,
                    vertex,
                });
            }
        }
    }

    /// Scales the rows into `self.qp` (module `qp` docs) and returns the variable scales.
    fn scale_rows(&mut self) -> VarScale {
        let m = self.m;
        let n = m + 1;
        // s_μ: the largest virtual acceleration the input bounds can produce.
        let mut s_mu: f64 = 0.0;
        for i in 0..m {
            let reach: f64 = (0..m)
                .map(|j| self.od.a[(i, j)].abs() * self.settings.u_min[j].abs().max(self.settings.u_max[j].abs()))
                .sum();
            s_mu = s_mu.max(reach);
        }
        if !(s_mu.is_finite() && s_mu > 1e-9) {
            s_mu = 1.0;
        }
        let scale = VarScale { mu: s_mu, delta: s_mu / self.settings.slack_weight.sqrt() };
        self.qp.rows = self.rows.count;
        for r in 0..self.rows.count {
            let src = &self.rows.g[r];
            let mut norm2 = 0.0;
            for j in 0..n {
                let d = if j < m { scale.mu } else { scale.delta };
                let v = src[j] * d;
                self.qp.g[r * n + j] = v;
                norm2 += v * v;
            }
            let norm = norm2.sqrt();
            let inv = if norm > 1e-300 { 1.0 / norm } else { 1.0 };
            for j in 0..n {
                self.qp.g[r * n + j] *= inv;
            }
            self.qp.rhs[r] = self.rows.rhs[r] * inv;
        }
        scale
    }

    /// The current QP in the scaled variables (tests and diagnostics).
    pub fn scaled_qp(&self) -> &ScaledQp {
        &self.qp
    }

    /// The current rows in the unscaled variables `z = [μ, δ]`: (coefficients, rhs).
    pub fn unscaled_row(&self, i: usize) -> (&[f64], f64) {
        (&self.rows.g[i][..self.m + 1], self.rows.rhs[i])
    }
}

#[derive(Debug, Clone, Copy)]
struct VarScale {
    mu: f64,
    delta: f64,
}
