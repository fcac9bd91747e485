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
use super::qp::{
    ExactQp, QpBuildError, QpSolution, QpSolveError, QpSolver, QpStatus, ScaledQp, SolverKind, build_solver,
};
use super::report::{RowLabel, TickReport};
use super::robust::Robustness;
use super::rows::{RowInputs, Rows};
use super::sampled::{Bounds, DiscreteRow, Hold, SentForces, barrier_rows, predict};
use super::settings::{BarrierSpec, QpSettings, SettingsError};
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
    /// The sampled-data barrier's hold, for the output it limits (spec §9).
    hold: Option<(usize, Hold)>,
    /// The forces sent most recently (spec §9.2).
    sent: SentForces,
    /// Answers a QP clarabel could not, or proves it infeasible (spec §5).
    exact: ExactQp,
    /// Clarabel beside the exact solver, every `cross_check_every`-th tick.
    checker: Option<Box<dyn QpSolver>>,
    ticks: u64,
}

/// The hold of the sampled-data barrier for these settings (spec §9), or why it cannot be
/// written for this model and barrier.
fn sampled_hold<M: ControlAffineModel, B: OutputBarrier>(
    model: &M,
    barrier: &B,
    settings: &QpSettings,
) -> Result<Option<(usize, Hold)>, SettingsError> {
    if !settings.sampled_barrier() {
        return Ok(None);
    }
    let refuse = |reason: &str| SettingsError { key: "sampling.aware", reason: reason.into() };
    if model.n_outputs() != 1 {
        // The rows are written for one output (spec §9): the hold ignores any coupling.
        return Err(refuse("the sampled-data rows are written for a model with one output"));
    }
    let (output, _) = barrier
        .upper_limit()
        .ok_or_else(|| refuse("the sampled-data rows are written for an upper limit on one output"))?;
    let (a, omega2) = model
        .held_output_law(output)
        .ok_or_else(|| refuse("the model has no linear output law under a held input (spec §9.1)"))?;
    Ok(Some((output, Hold::new(a, omega2, settings.sampling.period_s))))
}

fn cross_checker(settings: &QpSettings, n: usize) -> Result<Option<Box<dyn QpSolver>>, QpBuildError> {
    if settings.cross_check_every == 0 || settings.solver != SolverKind::Exact {
        return Ok(None);
    }
    build_solver(SolverKind::Clarabel, n, settings.row_count(n - 1)).map(Some)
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
        let hold = sampled_hold(&model, &barrier, &settings)?;
        let checker = cross_checker(&settings, m + 1)?;
        Ok(Self {
            hold,
            sent: SentForces::default(),
            exact: ExactQp::default(),
            checker,
            ticks: 0,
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
        let hold = sampled_hold(&self.model, &self.barrier, &settings)?;
        let checker = if settings.cross_check_every != self.settings.cross_check_every
            || settings.solver != self.settings.solver
            || rows != self.settings.row_count(self.m)
        {
            Some(cross_checker(&settings, self.m + 1)?)
        } else {
            None
        };
        self.hold = hold;
        if let Some(checker) = checker {
            self.checker = checker;
        }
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

    /// Moves output `i`'s target `y_d` for the next step, with nothing re-validated or rebuilt:
    /// for a set point that moves every tick (an excitation, `engine::excite`). No allocation;
    /// an `i` beyond the outputs changes nothing.
    pub fn set_target(&mut self, i: usize, y_d: f64) {
        if let Some(t) = self.settings.y_d.get_mut(i) {
            *t = y_d;
        }
    }

    /// Restarts the Theorem-1 monitor.
    pub fn reset_monitor(&mut self) {
        self.w_monitor = 0.0;
    }

    /// The forces the last steps actually sent (spec §9.2): the engine reports each one after
    /// the safety layer and the DAC, so the prediction uses what acts, not what was asked.
    pub fn commanded(&mut self, u_sent: f64) {
        self.sent.correct_last(u_sent);
    }

    /// The history of sent forces (a controller switched in takes the one in force).
    pub fn sent_forces(&self) -> SentForces {
        self.sent
    }

    pub fn adopt_sent_forces(&mut self, sent: SentForces) {
        self.sent = sent;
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
            round_toward: [0; MAX_OUTPUTS],
            cross_check: f64::NAN,
        };
        if x.len() != self.model.n_states() || x.iter().any(|v| !v.is_finite()) {
            report.status = QpStatus::InvalidState;
            // Nothing is driven on such a tick: the history of sent forces says so.
            self.sent.push(0.0);
            return report;
        }
        self.model.output_dynamics(x, &mut self.od);
        self.a_inv.copy_from(&self.od.a);
        let invertible = self.a_inv.try_inverse_mut();
        if !invertible || self.a_inv.iter().chain(self.od.b.iter()).any(|v| !v.is_finite()) {
            report.status = QpStatus::InvalidState;
            // Nothing is driven on such a tick: the history of sent forces says so.
            self.sent.push(0.0);
            return report;
        }

        // The sampled-data form (spec §9.2): carry the estimate to the instant this tick's
        // command starts to act, and evaluate everything — CLF, barrier, the pre-control
        // law — there.
        let mut discrete: Option<(usize, [DiscreteRow; 4])> = None;
        if let Some((k, hold)) = self.hold {
            let spec = self.settings.sampling;
            let d = spec.delay_ticks as usize;
            let bounds = self.barrier_bounds();
            let accel_bound = self.input_reach() + bounds.delta1_max;
            let gain = self.od.a[(k, k)];
            let (y, v_est) = (self.od.y[k], self.od.y_dot[k]);
            // The estimated velocity lags the truth by `velocity_lag_s`; the nominal
            // acceleration over the period just ended undoes most of that lag, the rest is
            // in the error box.
            let acc_before = gain * self.sent.acting_before(d) - hold.a * v_est - hold.omega2 * y;
            let lag = spec.velocity_lag_s;
            // What the correction cannot know: the deviation from the nominal acceleration
            // over the lag; the low-pass's memory of older, different forces (beyond the
            // backward difference's half period); and the quantised positions' difference,
            // up to two half-counts over one period.
            let lpf_lag = (lag - 0.5 * spec.period_s).max(0.0);
            let before = self.sent.acting_before(d);
            let spread = self.sent.older_than(d).iter().map(|u| (gain * (u - before)).abs()).fold(0.0, f64::max);
            let err0 = [
                spec.position_error_m,
                lag * bounds.deviation(acc_before, &hold, accel_bound)
                    + lpf_lag * spread
                    + 2.0 * spec.position_error_m / spec.period_s,
            ];
            let s0 = [y, v_est + lag * acc_before];
            let pred = predict(&hold, s0, err0, self.sent.in_flight(d), gain, &bounds, accel_bound);
            self.od.y[k] = pred.s[0];
            self.od.y_dot[k] = pred.s[1];
            self.od.b[k] = -hold.a * pred.s[1] - hold.omega2 * pred.s[0];
            let limit = self.barrier.upper_limit().map_or(f64::INFINITY, |(_, l)| l);
            let (lambda, p2) = match self.settings.barrier {
                BarrierSpec::Exponential { p1, p2 } => (p1, p2),
                BarrierSpec::Reciprocal { lambda, gamma } => {
                    let h1 = -pred.s[1] + lambda * (limit - pred.s[0]);
                    (lambda, gamma * h1 * h1)
                }
            };
            discrete = Some((k, barrier_rows(&hold, &pred, limit, (lambda, p2), &spec, &bounds, accel_bound)));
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
            discrete,
        };
        self.rows.assemble(&self.settings, &at);

        let scale = self.scale_rows();
        let t0 = Instant::now();
        let mut sol = self.solver.solve(&self.qp);
        if sol.status != QpStatus::Solved && self.solver.kind() != SolverKind::Exact {
            // Never brake on a failure the exact solver can answer: it finds the optimum of
            // any feasible QP or proves there is none, and only then does the tick brake
            // (spec §5).
            let exact = self.exact.solve(&self.qp);
            report.solver = SolverKind::Exact;
            sol = QpSolution { iterations: sol.iterations + exact.iterations, ..exact };
        }
        report.solve_time_us = t0.elapsed().as_secs_f64() * 1e6;
        self.ticks += 1;
        if let Some(checker) = &mut self.checker
            && self.ticks.is_multiple_of(u64::from(self.settings.cross_check_every))
        {
            let other = checker.solve(&self.qp);
            report.cross_check = match (sol.status, other.status) {
                (QpStatus::Solved, QpStatus::Solved) => {
                    (0..=m).map(|i| (sol.z[i] - other.z[i]).abs()).fold(0.0, f64::max)
                }
                // Clarabel giving up is not a disagreement (the live path answers it with
                // the exact solver): nothing to compare.
                (_, QpStatus::SolverFailed) => f64::NAN,
                (a, b) if a == b => 0.0,
                // One solves what the other proves infeasible.
                _ => f64::INFINITY,
            };
        }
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
        // With a barrier row active (or braking) round each input to the DAC towards the
        // side that raises ḧ, so the command sent still meets the condition.
        let barrier_active = (0..self.rows.count)
            .any(|r| report.row_active(r) && matches!(self.rows.labels[r], RowLabel::Barrier { .. }));
        if barrier_active || report.fallback {
            for i in 0..m {
                let dhdd_du: f64 = (0..m).map(|j| grad[j] * self.od.a[(j, i)]).sum();
                report.round_toward[i] = if dhdd_du < 0.0 {
                    -1
                } else if dhdd_du > 0.0 {
                    1
                } else {
                    0
                };
            }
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

        // What this step asks to send, until the engine says what it sent (spec §9.2).
        self.sent.push(report.u[self.hold.map_or(0, |(k, _)| k)]);

        // Theorem 1 monitor (spec §6): w = ∫ max(δ, 0)/V dt.
        let d = report.delta_slack.max(0.0);
        if d > 0.0 && clf.v > 1e-300 && dt.is_finite() && dt > 0.0 {
            self.w_monitor += dt * d / clf.v;
        }
        report.w_monitor = self.w_monitor;
        report
    }

    /// The bounds of the uncertainty the barrier is robust to (spec §4): the mapped Δ bounds,
    /// or the barrier's constant override.
    fn barrier_bounds(&self) -> Bounds {
        let u = &self.settings.uncertainty;
        match Robustness::for_condition(u, u.cbf_override) {
            Robustness::Constant(b) => Bounds { delta1_max: b.d1_max, delta2_min: b.d2_min, delta2_max: b.d2_max },
            _ => Bounds { delta1_max: u.delta1_max, delta2_min: u.delta2_min, delta2_max: u.delta2_max },
        }
    }

    /// `s_μ`: the largest virtual acceleration the input bounds can produce.
    fn input_reach(&self) -> f64 {
        let m = self.m;
        let mut s_mu: f64 = 0.0;
        for i in 0..m {
            let reach: f64 = (0..m)
                .map(|j| self.od.a[(i, j)].abs() * self.settings.u_min[j].abs().max(self.settings.u_max[j].abs()))
                .sum();
            s_mu = s_mu.max(reach);
        }
        if s_mu.is_finite() && s_mu > 1e-9 { s_mu } else { 1.0 }
    }

    /// Scales the rows into `self.qp` (module `qp` docs) and returns the variable scales.
    fn scale_rows(&mut self) -> VarScale {
        let m = self.m;
        let n = m + 1;
        let s_mu = self.input_reach();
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::barrier::UpperLimit;
    use crate::control::qp::QpSolution;
    use crate::model::SpringCartModel;

    /// A solver that always fails, standing for clarabel on a tick it cannot answer.
    struct Failing;
    impl QpSolver for Failing {
        fn kind(&self) -> SolverKind {
            SolverKind::Clarabel
        }
        fn solve(&mut self, _qp: &ScaledQp) -> QpSolution {
            QpSolution { status: QpStatus::SolverFailed, ..QpSolution::default() }
        }
    }

    fn controller() -> QpController<SpringCartModel, UpperLimit> {
        let profile = crate::config::Profile::embedded_default().expect("profile");
        let mut s = profile.settings.clone();
        s.solver = SolverKind::Clarabel;
        QpController::new(profile.model, UpperLimit { output: 0, limit: profile.x_max }, s).expect("builds")
    }

    #[test]
    fn a_solver_failure_on_a_feasible_qp_is_answered_by_the_exact_solver_not_by_braking() {
        let mut good = controller();
        let expected = good.step(&[0.003, 0.01], 1e-3);
        assert_eq!(expected.status, QpStatus::Solved);
        let mut c = controller();
        c.solver = Box::new(Failing);
        let r = c.step(&[0.003, 0.01], 1e-3);
        assert_eq!(r.status, QpStatus::Solved, "the exact solver answers");
        assert_eq!(r.solver, SolverKind::Exact, "the report says who answered");
        assert!(!r.fallback, "no braking on a feasible QP");
        assert!((r.u[0] - expected.u[0]).abs() < 1e-6 * 50.0, "{} vs {}", r.u[0], expected.u[0]);
    }

    #[test]
    fn a_proven_infeasible_qp_brakes() {
        // Beyond x_max and moving towards it faster than the input can stop: no μ meets the
        // barrier; the exact solver proves it and the tick brakes at u_min.
        let mut c = controller();
        c.solver = Box::new(Failing);
        let r = c.step(&[0.0099, 2.0], 1e-3);
        assert_eq!(r.status, QpStatus::Infeasible);
        assert!(r.fallback);
        assert_eq!(r.u[0], c.settings().u_min[0]);
        assert_eq!(r.round_toward[0], -1, "braking rounds down");
    }

    #[test]
    fn an_active_barrier_rounds_the_command_towards_braking() {
        let mut c = controller();
        // Resting against the limit: the barrier binds.
        let r = c.step(&[0.0095, 0.0], 1e-3);
        let barrier_active =
            (0..c.row_labels().len()).any(|i| r.row_active(i) && matches!(c.row_labels()[i], RowLabel::Barrier { .. }));
        assert!(barrier_active, "the barrier binds at 0.5 mm from x_max");
        assert_eq!(r.round_toward[0], -1);
        // At rest on a target well below the limit nothing binds: the nearest code.
        let mut s = c.settings().clone();
        s.y_d[0] = -0.02;
        c.reconfigure(s).expect("reconfigures");
        let r = c.step(&[-0.02, 0.0], 1e-3);
        assert_eq!(r.round_toward[0], 0, "far from the limit: nearest");
    }
}
