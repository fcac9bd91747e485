//! The QP controller (spec §1–§6): holds the model, barrier, RES-CLF and solver built
//! from [`QpSettings`], and per step evaluates them at the state, has the rows written
//! (module `rows`), scales them, solves, and turns μ back into `u` through the pre-control law
//! (42). Owns construction, reconfiguration, the step and its fallback, the variable scaling
//! and the Theorem-1 monitor.

use std::time::Instant;

use nalgebra::{DMatrix, DVector};
use thiserror::Error;

use super::barrier::{BarrierForm, OutputBarrier};
use super::care::CareError;
use super::clf::ResClf;
use super::qp::{QpBuildError, QpSolveError, QpSolver, QpStatus, ScaledQp, build_solver};
use super::report::{RowLabel, TickReport};
use super::rows::{RowInputs, Rows};
use super::settings::{QpSettings, SettingsError};
use crate::model::{ControlAffineModel, MAX_OUTPUTS, OutputDynamics};

/// Why a controller could not be built or reconfigured.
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
        let solver = build_solver(settings.solver, m + 1, settings.row_count(m))?;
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
        let rows = settings.row_count(self.m);
        let solver = if rows != self.settings.row_count(self.m) || settings.solver != self.settings.solver {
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

    /// Why the solver last ended [`QpStatus::SolverFailed`] before it could run (clarabel
    /// refusing the tick's data update, a QP of the wrong shape): the report carries the
    /// status, this its cause. `None` when the last solve ran. A step that ends
    /// [`QpStatus::InvalidState`] solves nothing and leaves this as it was.
    pub fn solver_error(&self) -> Option<&QpSolveError> {
        self.solver.last_error()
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

        // Transverse state η = [y − y_d; ẏ] and the RES-CLF (spec §2).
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

        let at = RowInputs {
            a_inv: &self.a_inv,
            b: &self.od.b,
            lg_v: &lg_v[..m],
            v: clf.v,
            lf_v: clf.lf_v,
            rate,
            grad: &grad[..m],
            curvature: bar.curvature,
            hdd_bound,
        };
        self.rows.assemble(&self.settings, &at);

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
            // spec §5: the safest admissible input maximises ḧ = ∇h (b + A u):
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

        // Theorem 1 monitor (spec §6): w = ∫ max(δ, 0)/V dt.
        let d = report.delta_slack.max(0.0);
        if d > 0.0 && clf.v > 1e-300 && dt.is_finite() && dt > 0.0 {
            self.w_monitor += dt * d / clf.v;
        }
        report.w_monitor = self.w_monitor;
        report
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
