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
use super::reach::{StateBox, StopSet, UncertainLaw, brake_decel, stop_threshold};
use super::report::{RowLabel, TickReport};
use super::rows::{RowInputs, Rows};
use super::sampled::{DiscreteRow, History, Hold, decay_rows};
use super::settings::{BarrierSpec, QpSettings, SettingsError};
use crate::model::{ControlAffineModel, MAX_OUTPUTS, OutputDynamics};

mod stop_set;
use stop_set::{barrier_bounds, brake_w, cart_law, sampled_hold};

/// Why a controller could not be built or reconfigured.
#[derive(Debug, Error)]
pub enum ControlError {
    /// A setting failed validation (named by its profile key).
    #[error(transparent)]
    Settings(#[from] SettingsError),
    /// The CARE has no usable solution for the CLF weight `clf.q`.
    #[error("clf.q: {0}")]
    Care(#[from] CareError),
    /// The QP solver could not be built for the QP's shape.
    #[error(transparent)]
    Solver(#[from] QpBuildError),
    /// The model has no outputs or more than `MAX_OUTPUTS`; carries its output count.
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
    /// The hold of the output the barrier limits (spec §9.1): the observer runs on it every
    /// tick, and the sampled-data rows when the settings ask for them.
    hold: Option<(usize, Hold)>,
    /// The forces sent most recently and the observer's enclosure (spec §9.2).
    history: History,
    /// Answers a QP clarabel could not, or proves it infeasible (spec §5).
    exact: ExactQp,
    /// Clarabel beside the exact solver, every `cross_check_every`-th tick.
    checker: Option<Box<dyn QpSolver>>,
    ticks: u64,
}

fn cross_checker(settings: &QpSettings, n: usize) -> Result<Option<Box<dyn QpSolver>>, QpBuildError> {
    if settings.cross_check_every == 0 || settings.solver != SolverKind::Exact {
        return Ok(None);
    }
    build_solver(SolverKind::Clarabel, n, settings.row_count(n - 1)).map(Some)
}

impl<M: ControlAffineModel, B: OutputBarrier> QpController<M, B> {
    /// Builds the controller for `model` and `barrier` once `settings` validate for the model's
    /// outputs: solves the CARE for `Q` and `ε` and builds the solver for the QP's row count.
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
            history: History::default(),
            exact: ExactQp::default(),
            checker,
            ticks: 0,
            form: settings.barrier.form_at(settings.sampling.period_s, settings.sampling.pole_period_max),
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

    /// The settings in force: the last ones `new` or `QpController::reconfigure` accepted.
    pub fn settings(&self) -> &QpSettings {
        &self.settings
    }
    /// The nominal model the output dynamics and the pre-control law (42) come from.
    pub fn model(&self) -> &M {
        &self.model
    }
    /// The barrier the rows keep non-negative (for the cart `h = x_max − x1`).
    pub fn barrier(&self) -> &B {
        &self.barrier
    }
    /// Changes the barrier's parameters (e.g. `x_max`): takes effect at the next step.
    pub fn barrier_mut(&mut self) -> &mut B {
        &mut self.barrier
    }
    /// The RES-CLF built from the settings' `Q` and `ε`.
    pub fn clf(&self) -> &ResClf {
        &self.clf
    }
    /// Number of outputs `m` (1 for the cart); the QP has `m + 1` variables `[μ, δ]`.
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
        self.form = settings.barrier.form_at(settings.sampling.period_s, settings.sampling.pole_period_max);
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

    /// The force the last step actually sent (spec §9.2), in place of the one it asked for: the
    /// engine reports it after the safety layer and the DAC, so the prediction uses what acts.
    pub fn commanded(&mut self, u_sent: f64) {
        self.history.sent.correct_last(u_sent);
    }

    /// The forces sent and the observer's enclosure (a controller switched in takes the ones
    /// in force, spec §9.2).
    pub fn history(&self) -> History {
        self.history
    }

    /// Takes over the forces sent, the enclosure and the residual of the controller this one
    /// replaces, so that it starts from the ones in force (spec §9.2).
    pub fn adopt_history(&mut self, history: History) {
        self.history = history;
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
    /// report. Allocation-free. The stages follow the spec: the output dynamics (§1); the
    /// observer and, for the sampled barrier, the prediction and its rows (§9); the CLF and the
    /// barrier at the (predicted) state (§2–§3); the rows (§4–§5, module `rows`); the solve with
    /// its fallback (§5); the command, its braking direction and DAC rounding (§5); the report
    /// and the Theorem-1 monitor (§6).
    pub fn step(&mut self, x: &[f64], dt: f64) -> TickReport {
        let m = self.m;
        let mut report = self.empty_report();
        if !self.output_dynamics_at(x) {
            report.status = QpStatus::InvalidState;
            // Nothing is driven on such a tick: the history of sent forces says so, and the
            // enclosure starts again from the next good sample.
            self.history.sent.push(0.0);
            self.history.observer.reset();
            self.history.residual.reset();
            return report;
        }
        let discrete = self.observe(dt);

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
        let sol = self.solve_with_fallback(&mut report);

        // The command (spec §5): the QP's μ through (42), or full braking when no μ meets the
        // rows; then, with a barrier row active or braking, rounded to the DAC towards the side
        // that raises ḧ so that the command sent still meets the condition.
        let raises_hdd = self.braking_direction(&grad);
        let (mu, u, delta) = if sol.status == QpStatus::Solved {
            self.command_from(&sol, scale)
        } else {
            report.fallback = true;
            self.full_braking(&raises_hdd)
        };
        let barrier_active = (0..self.rows.count).any(|r| {
            report.row_active(r) && matches!(self.rows.labels[r], RowLabel::Barrier { .. } | RowLabel::Stop { .. })
        });
        if barrier_active || report.fallback {
            report.round_toward = raises_hdd;
        }

        // The report (spec §6).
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
        self.history.sent.push(report.u[self.hold.map_or(0, |(k, _)| k)]);
        report.w_monitor = self.advance_monitor(report.delta_slack, clf.v, dt);
        report
    }

    /// A report of nothing yet solved (the step fills it in).
    fn empty_report(&self) -> TickReport {
        TickReport {
            controller: self.settings.kind,
            solver: self.solver.kind(),
            status: QpStatus::Solved,
            fallback: false,
            n_outputs: self.m,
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
        }
    }

    /// The output dynamics `y, ẏ, A, b` at `x` and `A⁻¹` (spec §1); `false` for a state the
    /// controller cannot use (wrong length, non-finite, singular `A`).
    fn output_dynamics_at(&mut self, x: &[f64]) -> bool {
        if x.len() != self.model.n_states() || x.iter().any(|v| !v.is_finite()) {
            return false;
        }
        self.model.output_dynamics(x, &mut self.od);
        self.a_inv.copy_from(&self.od.a);
        self.a_inv.try_inverse_mut() && self.a_inv.iter().chain(self.od.b.iter()).all(|v| v.is_finite())
    }

    /// The observer (spec §9.2) folds in every sample, whatever the controller, so that one
    /// switched in finds an enclosure that is up to date; with the sampled barrier, the
    /// prediction to the instant the command acts and its rows.
    fn observe(&mut self, dt: f64) -> Option<(usize, [DiscreteRow; 3])> {
        let (k, hold) = self.hold?;
        let spec = self.settings.sampling;
        let gain = self.od.a[(k, k)];
        let law = cart_law(&hold, &self.settings, gain);
        let (y, v_est) = (self.od.y[k], self.od.y_dot[k]);
        let w_before = gain * self.history.sent.acting_before(spec.delay_ticks as usize);
        let at_sample =
            self.history.observer.update(&law, [y, v_est], spec.position_error_m, dt, w_before, spec.period_s);
        let v_mean = if dt > 0.0 { (at_sample.lo[1] + at_sample.hi[1]) * 0.5 } else { v_est };
        let residual_limit = law.d1 + (law.k_hi - 1.0).abs().max((law.k_lo - 1.0).abs()) * law.w_reach;
        self.history.residual.update(y, dt, w_before - hold.a * v_mean - hold.omega2 * y, residual_limit);
        self.settings.sampled_barrier().then(|| (k, self.sampled_rows(k, &hold, &law, at_sample, y, v_est, w_before)))
    }

    /// Solves the scaled QP (spec §5): the configured solver, and the exact one for any tick it
    /// does not answer — it finds the optimum of any feasible QP or proves there is none, so a
    /// tick only brakes on a QP proven infeasible. Every `cross_check_every`-th tick clarabel
    /// solves it beside the exact solver. Fills the report's solver, status, rows and timing.
    fn solve_with_fallback(&mut self, report: &mut TickReport) -> QpSolution {
        let t0 = Instant::now();
        let mut sol = self.solver.solve(&self.qp);
        if sol.status != QpStatus::Solved && self.solver.kind() != SolverKind::Exact {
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
                    (0..=self.m).map(|i| (sol.z[i] - other.z[i]).abs()).fold(0.0, f64::max)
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
        sol
    }

    /// For each input, the sign of `∂ḧ/∂u_i = Σ_j ∇h_j A_ji` (spec §5): the way that raises
    /// `ḧ`, i.e. brakes (−1, +1, or 0 when the input does not reach the barrier).
    fn braking_direction(&self, grad: &[f64; MAX_OUTPUTS]) -> [i8; MAX_OUTPUTS] {
        let m = self.m;
        let mut dir = [0i8; MAX_OUTPUTS];
        for (i, d) in dir.iter_mut().enumerate().take(m) {
            let dhdd_du: f64 = (0..m).map(|j| grad[j] * self.od.a[(j, i)]).sum();
            *d = if dhdd_du < 0.0 {
                -1
            } else if dhdd_du > 0.0 {
                1
            } else {
                0
            };
        }
        dir
    }

    /// The QP's answer as `(μ, u, δ)`: unscaled, and `u` through the pre-control law (42),
    /// `u = A⁻¹ (μ − b)`.
    fn command_from(&self, sol: &QpSolution, scale: VarScale) -> ([f64; MAX_OUTPUTS], [f64; MAX_OUTPUTS], f64) {
        let m = self.m;
        let mut mu = [0.0; MAX_OUTPUTS];
        let mut u = [0.0; MAX_OUTPUTS];
        for i in 0..m {
            mu[i] = sol.z[i] * scale.mu;
        }
        let delta = if self.settings.kind.has_slack() { sol.z[m] * scale.delta } else { 0.0 };
        for i in 0..m {
            u[i] = (0..m).map(|j| self.a_inv[(i, j)] * (mu[j] - self.od.b[j])).sum();
        }
        (mu, u, delta)
    }

    /// Full braking (spec §5): each input at the bound that raises `ḧ = ∇h (b + A u)` (for the
    /// cart `u_min`, away from `x_max`), `μ = b + A u` recomputed, `δ = 0`.
    fn full_braking(&self, raises_hdd: &[i8; MAX_OUTPUTS]) -> ([f64; MAX_OUTPUTS], [f64; MAX_OUTPUTS], f64) {
        let m = self.m;
        let mut mu = [0.0; MAX_OUTPUTS];
        let mut u = [0.0; MAX_OUTPUTS];
        for i in 0..m {
            u[i] = match raises_hdd[i] {
                -1 => self.settings.u_min[i],
                1 => self.settings.u_max[i],
                _ => 0.0f64.clamp(self.settings.u_min[i], self.settings.u_max[i]),
            };
        }
        for j in 0..m {
            mu[j] = self.od.b[j] + (0..m).map(|i| self.od.a[(j, i)] * u[i]).sum::<f64>();
        }
        (mu, u, 0.0)
    }

    /// The Theorem-1 monitor (spec §6): `w += dt · max(δ, 0)/V`; returns the new `w`.
    fn advance_monitor(&mut self, delta: f64, v: f64, dt: f64) -> f64 {
        let d = delta.max(0.0);
        if d > 0.0 && v > 1e-300 && dt.is_finite() && dt > 0.0 {
            self.w_monitor += dt * d / v;
        }
        self.w_monitor
    }

    /// The sampled-data rows (spec §9.3, §9.7) from the enclosure at the sample: carried through
    /// the commands in flight to the instant this tick's command acts, where everything — CLF,
    /// barrier, the pre-control law — is evaluated. Writes the predicted centre into the output
    /// dynamics; returns `[decay at Δ2min, decay at Δ2max, stop]`.
    #[allow(clippy::too_many_arguments)]
    fn sampled_rows(
        &mut self,
        k: usize,
        hold: &Hold,
        law: &UncertainLaw,
        at_sample: StateBox,
        y: f64,
        v_est: f64,
        w_before: f64,
    ) -> [DiscreteRow; 3] {
        let spec = self.settings.sampling;
        let d = spec.delay_ticks as usize;
        let gain = self.od.a[(k, k)];
        // The centre: the estimate, its lag undone by the nominal acceleration of the period
        // just ended (spec §9.2), carried through the pending commands by the nominal model,
        // and kept inside the enclosure.
        let r = self.history.residual.estimate;
        let acc_before = w_before - hold.a * v_est - hold.omega2 * y + r;
        let mut s = [y, v_est + spec.velocity_lag_s * acc_before];
        let mut b = at_sample;
        let mut pending = [0.0; super::sampled::MAX_DELAY_TICKS];
        for (j, &u) in self.history.sent.in_flight(d).iter().enumerate() {
            // The residual acts as a constant extra acceleration over each pending hold.
            let t = spec.period_s;
            let next = hold.step(s, gain * u);
            s = [next[0] + 0.5 * r * t * t, next[1] + r * t];
            b = law.reach(&b, gain * u, t).end;
            pending[j] = gain * u;
        }
        let pending = &pending[..d.min(super::sampled::MAX_DELAY_TICKS)];
        let s = b.clip(s);
        self.od.y[k] = s[0];
        self.od.y_dot[k] = s[1];
        self.od.b[k] = -hold.a * s[1] - hold.omega2 * s[0];
        let mu_of = |w: f64| w - hold.a * s[1] - hold.omega2 * s[0];
        let limit = self.barrier.upper_limit().map_or(f64::INFINITY, |(_, l)| l);
        let w_brake = brake_w(&self.settings, gain);
        let w_max = gain * self.settings.u_max[0];
        // The stop row (spec §9.7): μ at most the largest held input whose hold, from anywhere
        // in the enclosure and for every plant inside the bounds, stays below the limit and
        // ends where full braking still stops in time. When even braking is not (the
        // induction's premise failed), a row no input meets: the QP is infeasible and brakes.
        let stop_rhs = match brake_decel(law, w_brake, spec.travel_m) {
            Some(a_b) => {
                let set = StopSet { limit, brake_decel: a_b };
                match stop_threshold(law, &at_sample, pending, &set, (w_brake, w_max.max(w_brake)), spec.period_s) {
                    Some(w) => mu_of(w),
                    None => mu_of(gain * self.settings.u_min[0]) - 1.0,
                }
            }
            None => mu_of(gain * self.settings.u_min[0]) - 1.0,
        };
        // λ at least `pole_period_min / T` (spec §9.3: the resting margin falls with λT).
        let lambda_at = |l: f64| spec.pole_period_min.map_or(l, |c| l.max(c / spec.period_s));
        let (lambda, p2) = match self.settings.barrier {
            BarrierSpec::Exponential { p1, p2 } => (lambda_at(p1), p2),
            BarrierSpec::Reciprocal { lambda, gamma } => {
                let lambda = lambda_at(lambda);
                let h1 = -s[1] + lambda * (limit - s[0]);
                (lambda, gamma * h1 * h1)
            }
        };
        let bounds = barrier_bounds(&self.settings);
        let [d_lo, d_hi] = decay_rows(hold, s, &b, limit, (lambda, p2), &spec, &bounds, mu_of(w_brake));
        [d_lo, d_hi, DiscreteRow { coef: 1.0, rhs: stop_rhs }]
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
        // At rest on a target well below the limit nothing binds: the nearest code. (A fresh
        // controller: 3 cm in one tick would contradict the enclosure and restart it wide.)
        let mut s = c.settings().clone();
        s.y_d[0] = -0.02;
        let mut c = QpController::new(*c.model(), *c.barrier(), s).expect("builds");
        let r = c.step(&[-0.02, 0.0], 1e-3);
        assert_eq!(r.round_toward[0], 0, "far from the limit: nearest");
    }
}
