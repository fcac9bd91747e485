//! The controller core against closed forms, KKT conditions, the exact oracle and the robust
//! guarantee of spec §4. Every check here fails if a sign, a bound or a scale is wrong.

// A test states what it expects with `expect`: its failure is the test's report (the crate forbids
// them outside tests, Cargo.toml `[lints]`).
#![allow(clippy::unwrap_used, clippy::expect_used)]
#![allow(clippy::needless_range_loop)]

mod common;

use cartlab::config::Profile;
use cartlab::control::care::{care_residual, solve_care};
use cartlab::control::{
    BarrierSpec, ConstantBound, ControllerKind, OutputBarrier, QpController, QpSettings, QpStatus, ResClf, SolverKind,
    TickReport, Uncertainty,
};
use cartlab::control::{BarrierValues, CartController, RowLabel, SamplingSpec};
use cartlab::model::{ControlAffineModel, OutputDynamics, Rk4, SpringCartModel};
use common::{Rng, profile};
use nalgebra::{DMatrix, DVector};

// ---------------------------------------------------------------- a second, non-cart model

/// A planar point mass with a position-dependent inertia matrix `M(p)` and linear drag:
/// `M(p) v̇ = u − c v`, outputs `y = p` (two outputs, state-dependent `A(x) = M(p)⁻¹`).
#[derive(Clone, Copy)]
struct PlanarMass {
    drag: f64,
}

impl PlanarMass {
    fn inertia(&self, p: &[f64]) -> DMatrix<f64> {
        DMatrix::from_row_slice(2, 2, &[2.0 + p[1].cos(), 0.3, 0.3, 1.5 + 0.5 * p[0].sin()])
    }
    fn inv_inertia(&self, p: &[f64]) -> DMatrix<f64> {
        self.inertia(p).try_inverse().expect("inertia is positive definite")
    }
}

impl ControlAffineModel for PlanarMass {
    fn n_states(&self) -> usize {
        4
    }
    fn n_outputs(&self) -> usize {
        2
    }
    fn drift(&self, x: &[f64], f: &mut [f64]) {
        let minv = self.inv_inertia(&x[..2]);
        f[0] = x[2];
        f[1] = x[3];
        for i in 0..2 {
            f[2 + i] = -(0..2).map(|j| minv[(i, j)] * self.drag * x[2 + j]).sum::<f64>();
        }
    }
    fn input_matrix(&self, x: &[f64], g: &mut DMatrix<f64>) {
        let minv = self.inv_inertia(&x[..2]);
        g.fill(0.0);
        g.view_mut((2, 0), (2, 2)).copy_from(&minv);
    }
    fn output(&self, x: &[f64], y: &mut [f64]) {
        y.copy_from_slice(&x[..2]);
    }
    fn output_dynamics(&self, x: &[f64], out: &mut OutputDynamics) {
        let minv = self.inv_inertia(&x[..2]);
        for i in 0..2 {
            out.y[i] = x[i];
            out.y_dot[i] = x[2 + i];
            out.b[i] = -(0..2).map(|j| minv[(i, j)] * self.drag * x[2 + j]).sum::<f64>();
        }
        out.a.copy_from(&minv);
    }
}

/// Keep the outputs inside a disc: `h = R² − ‖y − c‖²`.
#[derive(Clone, Copy)]
struct Disc {
    center: [f64; 2],
    radius: f64,
}

impl OutputBarrier for Disc {
    fn evaluate(&self, y: &[f64], y_dot: &[f64], grad: &mut [f64]) -> BarrierValues {
        let d = [y[0] - self.center[0], y[1] - self.center[1]];
        grad[0] = -2.0 * d[0];
        grad[1] = -2.0 * d[1];
        BarrierValues {
            h: self.radius * self.radius - d[0] * d[0] - d[1] * d[1],
            h_dot: grad[0] * y_dot[0] + grad[1] * y_dot[1],
            curvature: -2.0 * (y_dot[0] * y_dot[0] + y_dot[1] * y_dot[1]),
        }
    }
}

fn planar_settings(kind: ControllerKind, solver: SolverKind) -> QpSettings {
    let mut q = vec![0.0; 16];
    for i in 0..4 {
        q[i * 5] = 100.0;
    }
    QpSettings {
        kind,
        solver,
        y_d: vec![1.5, 0.4],
        q,
        epsilon: 0.5,
        barrier: BarrierSpec::Exponential { p1: 4.0, p2: 5.0 },
        slack_weight: 10.0,
        u_min: vec![-20.0, -20.0],
        u_max: vec![20.0, 20.0],
        a_max: 15.0,
        uncertainty: Uncertainty::symmetric(0.3, 0.3),
        sampling: SamplingSpec::default(),
        cross_check_every: 0,
    }
}

// ---------------------------------------------------------------- model consistency

/// `A = L_g L_f y` and `b = L_f² y` from finite differences of `f`, `g` and `y`.
fn numeric_output_dynamics<M: ControlAffineModel>(model: &M, x: &[f64]) -> (DMatrix<f64>, DVector<f64>) {
    let n = model.n_states();
    let m = model.n_outputs();
    let eps = 1e-5;
    let shifted = |x: &[f64], dir: &[f64], s: f64| -> Vec<f64> { x.iter().zip(dir).map(|(a, b)| a + s * b).collect() };
    let drift = |x: &[f64]| {
        let mut f = vec![0.0; n];
        model.drift(x, &mut f);
        f
    };
    let lf_y = |x: &[f64]| -> Vec<f64> {
        let f = drift(x);
        let (mut yp, mut ym) = (vec![0.0; m], vec![0.0; m]);
        model.output(&shifted(x, &f, eps), &mut yp);
        model.output(&shifted(x, &f, -eps), &mut ym);
        yp.iter().zip(&ym).map(|(a, b)| (a - b) / (2.0 * eps)).collect()
    };
    let directional = |dir: &[f64]| -> Vec<f64> {
        let p = lf_y(&shifted(x, dir, eps));
        let q = lf_y(&shifted(x, dir, -eps));
        p.iter().zip(&q).map(|(a, b)| (a - b) / (2.0 * eps)).collect()
    };
    let b = DVector::from_vec(directional(&drift(x)));
    let mut g = DMatrix::zeros(n, m);
    model.input_matrix(x, &mut g);
    let mut a = DMatrix::zeros(m, m);
    for j in 0..m {
        let col: Vec<f64> = g.column(j).iter().copied().collect();
        for (i, v) in directional(&col).into_iter().enumerate() {
            a[(i, j)] = v;
        }
    }
    (a, b)
}

fn check_model_consistency<M: ControlAffineModel>(model: &M, states: &[Vec<f64>]) {
    let mut od = OutputDynamics::zeros(model.n_outputs());
    for x in states {
        model.output_dynamics(x, &mut od);
        let (a, b) = numeric_output_dynamics(model, x);
        assert!((&a - &od.a).abs().max() < 1e-5, "A mismatch at {x:?}: {a} vs {}", od.a);
        assert!((&b - &od.b).abs().max() < 1e-5, "b mismatch at {x:?}: {b} vs {}", od.b);
    }
}

#[test]
fn output_dynamics_match_lie_derivatives_of_f_g_y() {
    let cart = SpringCartModel { mass_kg: 0.77, damping_n_s_per_m: 2.1, stiffness_n_per_m: 300.0 };
    check_model_consistency(&cart, &[vec![0.01, -0.3], vec![-0.02, 0.7]]);
    let planar = PlanarMass { drag: 0.8 };
    check_model_consistency(&planar, &[vec![0.3, -0.2, 0.5, -1.0], vec![1.2, 2.0, -0.4, 0.1]]);
}

// ---------------------------------------------------------------- CARE

#[test]
fn care_matches_closed_form_for_one_output() {
    let mut rng = Rng::new(1);
    for _ in 0..200 {
        let q1 = 10f64.powf(rng.uniform(-2.0, 6.0));
        let q2 = 10f64.powf(rng.uniform(-2.0, 6.0));
        let q = DMatrix::from_row_slice(2, 2, &[q1, 0.0, 0.0, q2]);
        let p = solve_care(1, &q).expect("CARE solves");
        // spec §2: P = [[√q1·√(q2 + 2√q1), √q1], [√q1, √(q2 + 2√q1)]].
        let s = (q2 + 2.0 * q1.sqrt()).sqrt();
        let closed = DMatrix::from_row_slice(2, 2, &[q1.sqrt() * s, q1.sqrt(), q1.sqrt(), s]);
        let rel = (&p - &closed).abs().max() / closed.abs().max();
        assert!(rel < 1e-10, "q = ({q1}, {q2}): P = {p}, closed form {closed}");
    }
}

#[test]
fn care_residual_vanishes_for_random_weights_and_two_or_three_outputs() {
    let mut rng = Rng::new(2);
    for m in 1..=3 {
        for _ in 0..30 {
            let n = 2 * m;
            let l = DMatrix::from_fn(n, n, |_, _| rng.uniform(-3.0, 3.0));
            let q = &l * l.transpose() + DMatrix::identity(n, n) * 0.1;
            let p = solve_care(m, &q).expect("CARE solves");
            let res = care_residual(m, &q, &p).abs().max();
            assert!(res < 1e-8 * q.abs().max().max(1.0), "m = {m}: residual {res}");
            assert!((&p - p.transpose()).abs().max() < 1e-12 * p.abs().max());
            let eig = p.clone().symmetric_eigen().eigenvalues;
            assert!(eig.min() > 0.0, "P must be positive definite: {eig}");
            // The closed loop F − G Gᵀ P is Hurwitz (stabilising solution).
            let f = cartlab::control::care::transverse_f(m);
            let g = cartlab::control::care::transverse_g(m);
            let acl = f - &g * g.transpose() * &p;
            for ev in acl.complex_eigenvalues().iter() {
                assert!(ev.re < 0.0, "closed loop eigenvalue {ev} not stable");
            }
        }
    }
}

#[test]
fn clf_values_match_their_definitions() {
    let q = DMatrix::from_row_slice(2, 2, &[1e4, 0.0, 0.0, 1e4]);
    let mut clf = ResClf::new(1, &q, 0.2).expect("CLF builds");
    let p = clf.p().clone();
    let eta = DVector::from_vec(vec![-0.013, 0.21]);
    let mut lg = [0.0];
    let vals = clf.evaluate(&eta, &mut lg);
    // P_ε = diag(1/ε, 1) P diag(1/ε, 1).
    let pe = DMatrix::from_row_slice(2, 2, &[p[(0, 0)] / 0.04, p[(0, 1)] / 0.2, p[(1, 0)] / 0.2, p[(1, 1)]]);
    let v = (eta.transpose() * &pe * &eta)[0];
    let f = DMatrix::from_row_slice(2, 2, &[0.0, 1.0, 0.0, 0.0]);
    let lfv = (eta.transpose() * (f.transpose() * &pe + &pe * &f) * &eta)[0];
    let lgv = 2.0 * (eta.transpose() * &pe * DVector::from_vec(vec![0.0, 1.0]))[0];
    assert!((vals.v - v).abs() < 1e-9 * v.abs());
    assert!((vals.lf_v - lfv).abs() < 1e-9 * lfv.abs());
    assert!((lg[0] - lgv).abs() < 1e-9 * lgv.abs());
    let eig = p.clone().symmetric_eigen().eigenvalues;
    assert!((clf.c3() - 1e4 / eig.max()).abs() < 1e-12);
}

// ---------------------------------------------------------------- sampling helpers

/// The robust profile with the continuous rows of spec §3–§4 and the gains the closed forms
/// below are written for (poles 60/60).
fn continuous_profile() -> Profile {
    Profile::load(&common::repo_path("tests/fixtures/continuous-poles-60.toml")).expect("fixture")
}

fn cart_controller(kind: ControllerKind, solver: SolverKind) -> CartController {
    continuous_profile().with_kind(kind).with_solver(solver).controller().expect("controller builds")
}

fn random_cart_state(rng: &mut Rng) -> [f64; 2] {
    [rng.uniform(-0.03, 0.013), rng.uniform(-0.6, 0.6)]
}

/// Largest virtual acceleration the input bounds can produce: the scale of μ.
fn mu_scale_cart() -> f64 {
    50.0 / 0.77
}

// ---------------------------------------------------------------- exact vs clarabel

fn agree(a: &TickReport, b: &TickReport, mu_scale: f64, slack_weight: f64, m: usize) -> Result<(), String> {
    if a.status != b.status {
        return Err(format!("status {:?} vs {:?}", a.status, b.status));
    }
    for i in 0..m {
        if (a.mu[i] - b.mu[i]).abs() > 1e-7 * mu_scale {
            return Err(format!("μ{i} {} vs {}", a.mu[i], b.mu[i]));
        }
    }
    // δ is compared relative to its own scale s_μ/√p, or to itself where it is larger (far
    // from the target δ reaches 1e3·s_μ).
    let delta_scale = (mu_scale / slack_weight.sqrt()).max(a.delta_slack.abs());
    if (a.delta_slack - b.delta_slack).abs() > 1e-7 * delta_scale {
        return Err(format!("δ {} vs {}", a.delta_slack, b.delta_slack));
    }
    Ok(())
}

#[test]
fn clarabel_agrees_with_exact_on_10k_random_states_for_every_controller() {
    for kind in ControllerKind::ALL {
        let mut exact = cart_controller(kind, SolverKind::Exact);
        let mut clar = cart_controller(kind, SolverKind::Clarabel);
        let mut rng = Rng::new(0xC0FFEE ^ kind as u64);
        let mut infeasible = 0;
        let mut failures = Vec::new();
        for _ in 0..10_000 {
            let x = random_cart_state(&mut rng);
            let a = exact.step(&x, 1e-3);
            let b = clar.step(&x, 1e-3);
            if a.status == QpStatus::Infeasible {
                infeasible += 1;
            }
            if let Err(e) = agree(&a, &b, mu_scale_cart(), 1.0, 1) {
                failures.push(format!("{kind} at {x:?}: {e}"));
            }
        }
        assert!(
            failures.is_empty(),
            "{} disagreements, first: {:?}",
            failures.len(),
            &failures[..failures.len().min(5)]
        );
        assert!(infeasible < 5_000, "{kind}: {infeasible} infeasible states — the sample is not informative");
    }
}

#[test]
fn clarabel_agrees_with_exact_for_the_two_output_model() {
    let model = PlanarMass { drag: 0.8 };
    let disc = Disc { center: [0.0, 0.0], radius: 1.0 };
    let mut rng = Rng::new(77);
    for kind in ControllerKind::ALL {
        let mut exact = QpController::new(model, disc, planar_settings(kind, SolverKind::Exact)).expect("builds");
        let mut clar = QpController::new(model, disc, planar_settings(kind, SolverKind::Clarabel)).expect("builds");
        for _ in 0..2_000 {
            let x = [rng.uniform(-1.1, 1.1), rng.uniform(-1.1, 1.1), rng.uniform(-1.0, 1.0), rng.uniform(-1.0, 1.0)];
            let a = exact.step(&x, 1e-2);
            let b = clar.step(&x, 1e-2);
            // μ scale: the largest ‖M⁻¹‖ row sum times the input bound
            let minv = model.inv_inertia(&x[..2]);
            let s = (0..2).map(|i| (minv[(i, 0)].abs() + minv[(i, 1)].abs()) * 20.0).fold(0.0, f64::max);
            agree(&a, &b, s, 10.0, 2).unwrap_or_else(|e| panic!("{kind} at {x:?}: {e}"));
        }
    }
}

// ---------------------------------------------------------------- KKT on the unscaled problem

/// Checks `(μ, δ)` is optimal for `min μᵀμ + p δ²  s.t.  G z ≤ g` in the *unscaled* rows:
/// primal feasible, and `∇f + Σ λ_i G_i = 0` with `λ ≥ 0` on the active rows.
fn check_kkt<M: ControlAffineModel, B: OutputBarrier>(ctl: &QpController<M, B>, r: &TickReport, mu_scale: f64) {
    let m = r.n_outputs;
    let n = m + 1;
    let p = ctl.settings().slack_weight;
    let mut z = vec![0.0; n];
    z[..m].copy_from_slice(&r.mu[..m]);
    z[m] = r.delta_slack;
    let grad: Vec<f64> = (0..n).map(|j| if j < m { 2.0 * z[j] } else { 2.0 * p * z[j] }).collect();
    let mut active = Vec::new();
    for i in 0..r.n_rows {
        let (row, rhs) = ctl.unscaled_row(i);
        let norm = row
            .iter()
            .enumerate()
            .map(|(j, c)| (c * if j < m { mu_scale } else { mu_scale / p.sqrt() }).powi(2))
            .sum::<f64>()
            .sqrt();
        let resid = row.iter().zip(&z).map(|(a, b)| a * b).sum::<f64>() - rhs;
        assert!(resid <= 1e-7 * norm.max(1e-12), "row {i} violated by {resid} (norm {norm})");
        if resid.abs() <= 1e-6 * norm {
            active.push(row.to_vec());
        }
    }
    // Smallest ‖∇f + G_Sᵀ λ‖ over λ ≥ 0 supported on ≤ n active rows (enumerated).
    let gnorm = grad.iter().map(|v| v * v).sum::<f64>().sqrt();
    let mut best = gnorm;
    let k = active.len();
    for mask in 1u32..(1 << k) {
        if mask.count_ones() as usize > n {
            continue;
        }
        let rows: Vec<&Vec<f64>> = (0..k).filter(|i| mask & (1 << i) != 0).map(|i| &active[i]).collect();
        let gs = DMatrix::from_fn(n, rows.len(), |j, c| rows[c][j]);
        let rhs = -DVector::from_vec(grad.clone());
        let Ok(lambda) = gs.clone().svd(true, true).solve(&rhs, 1e-12) else { continue };
        if lambda.iter().any(|l| *l < -1e-9 * gnorm.max(1.0)) {
            continue;
        }
        best = best.min((&gs * &lambda - &rhs).norm());
    }
    assert!(best <= 1e-6 * gnorm.max(mu_scale), "stationarity residual {best} (‖∇f‖ = {gnorm}) report {r:?}");
}

#[test]
fn solutions_satisfy_kkt_of_the_unscaled_qp() {
    for kind in ControllerKind::ALL {
        for solver in SolverKind::ALL {
            let mut ctl = cart_controller(kind, solver);
            let mut rng = Rng::new(5);
            let mut checked = 0;
            for _ in 0..2_000 {
                let x = random_cart_state(&mut rng);
                let r = ctl.step(&x, 1e-3);
                if r.status == QpStatus::Solved {
                    check_kkt(&ctl, &r, mu_scale_cart());
                    checked += 1;
                }
            }
            assert!(checked > 1_000, "{kind}/{solver:?}: only {checked} solved");
        }
    }
}

#[test]
fn relaxed_clf_alone_matches_its_closed_form() {
    // With only the CLF row active: min μ² + p δ² s.t. a μ − δ ≤ −c gives
    // μ = −a c / (a² + 1/p), δ = c / (p a² + 1) for c > 0 (and μ = δ = 0 for c ≤ 0).
    let mut ctl = cart_controller(ControllerKind::ClfQpConstrained, SolverKind::Exact);
    let mut clf = ctl.clf().clone();
    let p = ctl.settings().slack_weight;
    let mut rng = Rng::new(9);
    let mut checked = 0;
    for _ in 0..2_000 {
        let x = [rng.uniform(0.0, 0.04), rng.uniform(-0.05, 0.05)];
        let r = ctl.step(&x, 1e-3);
        let eta = DVector::from_vec(vec![x[0] - 0.02, x[1]]);
        let mut lg = [0.0];
        let vals = clf.evaluate(&eta, &mut lg);
        let a = lg[0];
        let c = vals.lf_v + clf.rate() * vals.v;
        let (mu, delta) = if c > 0.0 { (-a * c / (a * a + 1.0 / p), c / (p * a * a + 1.0)) } else { (0.0, 0.0) };
        // Skip states where the input bounds bind.
        let u = 0.77 * mu + 2.1 * x[1];
        if u.abs() >= 50.0 {
            continue;
        }
        assert!((r.mu[0] - mu).abs() <= 1e-9 * (1.0 + mu.abs()), "μ {} vs closed form {mu} at {x:?}", r.mu[0]);
        assert!((r.delta_slack - delta).abs() <= 1e-9 * (1.0 + delta.abs()), "δ {} vs {delta}", r.delta_slack);
        checked += 1;
    }
    assert!(checked > 1_000);
}

#[test]
fn cbf_row_alone_gives_the_barrier_boundary_input() {
    // Pure barrier conflict (x_d beyond x_max): once the CBF is active, μ = k1 ḣ + k0 h.
    let mut ctl = cart_controller(ControllerKind::CbfClfQp, SolverKind::Exact);
    let x = [0.0099, 0.01];
    let r = ctl.step(&x, 1e-3);
    let (h, hd) = (0.01 - x[0], -x[1]);
    let expected = 120.0 * hd + 3600.0 * h;
    assert!(r.mu[0] <= expected + 1e-9);
    assert!((r.mu[0] - expected).abs() < 1e-9, "μ {} expected {expected}", r.mu[0]);
    assert!(r.delta_slack > 0.0, "CLF and CBF conflict, so δ > 0");
    assert!(
        ctl.row_labels()
            .iter()
            .enumerate()
            .any(|(i, l)| r.row_active(i) && matches!(l, cartlab::control::RowLabel::Barrier { .. }))
    );
}

// ---------------------------------------------------------------- robust guarantee

/// Checks the *true* CLF and barrier conditions for the true `(Δ1, Δ2)`:
/// `ÿ = μ + Δ1 + Δ2 μ` (eq. (44)).
fn true_conditions(ctl: &CartController, r: &TickReport, x: &[f64], d1: f64, d2: f64) -> (f64, f64) {
    let mut clf = ctl.clf().clone();
    let eta = DVector::from_vec(vec![x[0] - ctl.settings().y_d[0], x[1]]);
    let mut lg = [0.0];
    let vals = clf.evaluate(&eta, &mut lg);
    let ydd = r.mu[0] + d1 + d2 * r.mu[0];
    let clf_margin = r.delta_slack - (vals.lf_v + lg[0] * ydd + clf.rate() * vals.v);
    let (k0, k1) = (3600.0, 120.0);
    let h = ctl.barrier().limit - x[0];
    let barrier_margin = -ydd + k1 * (-x[1]) + k0 * h;
    (clf_margin, barrier_margin)
}

fn sample_delta(rng: &mut Rng, d1max: f64, d2max: f64) -> (f64, f64) {
    // a third of the draws on vertices, the rest inside
    match rng.below(3) {
        0 => (if rng.below(2) == 0 { d1max } else { -d1max }, if rng.below(2) == 0 { d2max } else { -d2max }),
        _ => (rng.uniform(-d1max, d1max), rng.uniform(-d2max, d2max)),
    }
}

#[test]
fn robust_controllers_satisfy_the_true_conditions_and_the_nominal_one_does_not() {
    let (d1max, d2max) = (4.0, 0.75);
    for kind in [ControllerKind::RobustCbfClfQp, ControllerKind::RobustCbfClfQpRobustConstraints] {
        let mut ctl = cart_controller(kind, SolverKind::Exact);
        let mut rng = Rng::new(11);
        let mut checked = 0;
        for _ in 0..20_000 {
            let x = random_cart_state(&mut rng);
            let r = ctl.step(&x, 1e-3);
            if r.status != QpStatus::Solved {
                continue;
            }
            for _ in 0..8 {
                let (d1, d2) = sample_delta(&mut rng, d1max, d2max);
                let (clf_m, bar_m) = true_conditions(&ctl, &r, &x, d1, d2);
                let tol = 1e-7 * (1.0 + r.v.abs() + r.delta_slack.abs());
                assert!(clf_m >= -tol, "{kind}: true CLF violated by {clf_m} at {x:?}, Δ = ({d1}, {d2})");
                assert!(bar_m >= -1e-7, "{kind}: true barrier violated by {bar_m} at {x:?}, Δ = ({d1}, {d2})");
                if kind == ControllerKind::RobustCbfClfQpRobustConstraints {
                    let ydd = r.mu[0] + d1 + d2 * r.mu[0];
                    assert!(ydd.abs() <= 60.0 + 1e-7, "true |ẍ| = {ydd} above a_max");
                }
            }
            checked += 1;
        }
        assert!(checked > 5_000, "{kind}: only {checked} feasible states");
    }

    // The nominal CBF-CLF-QP: the true barrier condition fails for some Δ in the same box.
    let mut ctl = cart_controller(ControllerKind::CbfClfQp, SolverKind::Exact);
    let mut rng = Rng::new(12);
    let mut violations = 0;
    for _ in 0..5_000 {
        let x = random_cart_state(&mut rng);
        let r = ctl.step(&x, 1e-3);
        if r.status != QpStatus::Solved {
            continue;
        }
        let (d1, d2) = sample_delta(&mut rng, d1max, d2max);
        let (_, bar_m) = true_conditions(&ctl, &r, &x, d1, d2);
        if bar_m < -1e-3 {
            violations += 1;
        }
    }
    assert!(violations > 100, "nominal CBF-CLF-QP should violate the true barrier condition, got {violations}");
}

#[test]
fn constant_overrides_replace_the_mapped_bounds() {
    // With the paper's constant Δb override the barrier rows read (1 ± Δb2) μ ≤ k1ḣ + k0h − Δb1.
    let mut p = continuous_profile();
    p.settings.uncertainty.cbf_override = Some(ConstantBound { d1_max: 10.0, d2_min: -0.5, d2_max: 0.5 });
    let mut ctl = p.controller().expect("builds");
    let x = [0.005, 0.02];
    let r = ctl.step(&x, 1e-3);
    let bound = 120.0 * (-x[1]) + 3600.0 * (0.01 - x[0]) - 10.0;
    // μ > 0 here, so the binding vertex is 1 + 0.5.
    assert!((r.mu[0] - bound / 1.5).abs() < 1e-9, "μ {} vs {}", r.mu[0], bound / 1.5);
}

#[test]
fn asymmetric_delta2_interval_uses_its_own_vertices() {
    let mut p = continuous_profile();
    p.settings.uncertainty = Uncertainty { delta2_min: -0.75, delta2_max: 0.1, ..Uncertainty::symmetric(4.0, 0.75) };
    let mut ctl = p.controller().expect("builds");
    let x = [0.005, 0.02];
    let r = ctl.step(&x, 1e-3);
    let bound = 120.0 * (-x[1]) + 3600.0 * (0.01 - x[0]) - 4.0;
    assert!((r.mu[0] - bound / 1.1).abs() < 1e-9, "μ {} vs {}", r.mu[0], bound / 1.1);
}

// ---------------------------------------------------------------- infeasibility

#[test]
fn infeasible_qp_brakes_fully_and_is_flagged() {
    for kind in [ControllerKind::CbfClfQp, ControllerKind::RobustCbfClfQp] {
        for solver in SolverKind::ALL {
            let mut ctl = cart_controller(kind, solver);
            // 1 mm below x_max at 1 m/s: braking needs ~ −89 N, the bound is −50 N.
            let r = ctl.step(&[0.009, 1.0], 1e-3);
            assert_eq!(r.status, QpStatus::Infeasible, "{kind}/{solver:?}");
            assert!(r.fallback);
            assert_eq!(r.u[0], -50.0, "full braking away from x_max");
            // And a feasible state right after is solved normally.
            let r = ctl.step(&[0.0, 0.0], 1e-3);
            assert_eq!(r.status, QpStatus::Solved);
            assert!(!r.fallback);
        }
    }
}

#[test]
fn non_finite_state_is_a_status_with_zero_command() {
    let mut ctl = cart_controller(ControllerKind::RobustCbfClfQp, SolverKind::Clarabel);
    let r = ctl.step(&[f64::NAN, 0.0], 1e-3);
    assert_eq!(r.status, QpStatus::InvalidState);
    assert_eq!(r.u[0], 0.0);
}

// ---------------------------------------------------------------- closed loops

#[test]
fn double_integrator_cart_settles_at_x_max_without_crossing() {
    // Exact double integrator: no damping, no spring; model = plant.
    for (kind, form) in [
        (ControllerKind::CbfClfQp, BarrierSpec::Exponential { p1: 60.0, p2: 60.0 }),
        (ControllerKind::CbfClfQp, BarrierSpec::Reciprocal { lambda: 30.0, gamma: 1e7 }),
        (ControllerKind::RobustCbfClfQp, BarrierSpec::Exponential { p1: 60.0, p2: 60.0 }),
    ] {
        let mut p = profile("robust-cbf-clf-qp.toml").with_kind(kind);
        p.model = SpringCartModel { mass_kg: 1.0, damping_n_s_per_m: 0.0, stiffness_n_per_m: 0.0 };
        p.settings.barrier = form;
        p.settings.uncertainty = Uncertainty::symmetric(0.0, 0.5);
        let mut ctl = p.controller().expect("builds");
        let mut rk4 = Rk4::new(&p.model);
        let mut x = [0.0, 0.0];
        let mut max_x = f64::MIN;
        for k in 0..4000 {
            let r = ctl.step(&x, 1e-3);
            assert!(!r.fallback, "{kind} {form:?} tick {k} at {x:?}: {r:?}");
            rk4.step(&mut x, &r.u[..1], 1e-3);
            max_x = max_x.max(x[0]);
        }
        assert!(max_x <= 0.01 + 1e-9, "{kind} {form:?}: crossed x_max ({max_x})");
        assert!((x[0] - 0.01).abs() < 1e-4, "{kind} {form:?}: settled at {} not x_max", x[0]);
        assert!(x[1].abs() < 1e-3);
    }
}

#[test]
fn two_output_model_stays_in_its_disc() {
    let model = PlanarMass { drag: 0.8 };
    let disc = Disc { center: [0.0, 0.0], radius: 1.0 };
    let mut ctl =
        QpController::new(model, disc, planar_settings(ControllerKind::CbfClfQp, SolverKind::Exact)).expect("builds");
    let mut rk4 = Rk4::new(&model);
    let mut x = [0.0, 0.0, 0.0, 0.0];
    let mut min_h = f64::MAX;
    for _ in 0..1500 {
        let r = ctl.step(&x, 1e-2);
        assert!(!r.fallback, "{r:?}");
        rk4.step(&mut x, &r.u[..2], 1e-2);
        min_h = min_h.min(1.0 - x[0] * x[0] - x[1] * x[1]);
    }
    // y_d = (1.5, 0.4) lies outside the disc: the output ends on the circle, closest point.
    assert!(min_h >= -1e-6, "left the disc: h = {min_h}");
    let norm = (x[0] * x[0] + x[1] * x[1]).sqrt();
    assert!((norm - 1.0).abs() < 1e-3, "ended at radius {norm}");
    let dir = (1.5f64).atan2(0.4);
    assert!((x[0].atan2(x[1]) - dir).abs() < 1e-2, "not at the closest boundary point: {x:?}");
}

#[test]
fn theorem1_monitor_integrates_slack_over_v() {
    // w(t) = ∫ max(δ, 0)/V dt (spec §6), recomputed here from the reports.
    let run = |name: &str, kind: ControllerKind| {
        let p = profile(name).with_kind(kind);
        let mut ctl = p.controller().expect("builds");
        let mut rk4 = Rk4::new(&p.model);
        let mut x = [0.0, 0.0];
        let (mut w_ref, mut w_at) = (0.0, Vec::new());
        for k in 0..6000 {
            let r = ctl.step(&x, 1e-3);
            if r.delta_slack > 0.0 {
                w_ref += 1e-3 * r.delta_slack / r.v;
            }
            assert!((r.w_monitor - w_ref).abs() <= 1e-9 * (1.0 + w_ref), "tick {k}: w {} vs {w_ref}", r.w_monitor);
            rk4.step(&mut x, &r.u[..1], 1e-3);
            if k % 1000 == 999 {
                w_at.push(r.w_monitor);
            }
        }
        w_at
    };
    // x_d = 2 cm beyond x_max = 1 cm: the cart rests on the barrier with δ/V constant, so w
    // grows linearly, without bound: no exponential-stability certificate holds.
    let w = run("cbf-clf-qp.toml", ControllerKind::CbfClfQp);
    let inc: Vec<f64> = w.windows(2).map(|p| p[1] - p[0]).collect();
    assert!(inc[1..].iter().all(|d| (d - inc[4]).abs() < 1e-3 * inc[4]) && inc[4] > 0.1, "linear growth: {inc:?}");
    // CLF-QP (17) has no slack: w stays exactly zero.
    assert!(run("cbf-clf-qp.toml", ControllerKind::ClfQp).iter().all(|w| *w == 0.0));
}

// ---------------------------------------------------------------- the sampled-data barrier (spec §9)

/// The shipped robust profile told a loop period and delay (what a session does).
fn sampled_profile(period_s: f64, delay: u32) -> Profile {
    let p = Profile::embedded_default().expect("profile");
    assert!(p.settings.sampling.aware, "the shipped robust profile is sampling-aware");
    p.sampled_at(1.0 / period_s, delay, 0.0, 0.0)
}

/// The sampled form with its plain rows only: one pole for both vertices, no approach cap
/// (spec §9.3's reduction is stated for these).
fn plain_sampled(period_s: f64, delay: u32) -> Profile {
    let mut p = sampled_profile(period_s, delay);
    p.settings.sampling.brake_pole = None;
    p.settings.sampling.approach = None;
    // λ as given: the reduction is of the rows with the profile's poles (spec §9.3).
    p.settings.sampling.pole_period_min = None;
    p
}

/// The continuous robust ECBF rows (spec §3–§4) for the same profile and state.
fn continuous_barrier_rows(p: &Profile, x: &[f64]) -> Vec<(f64, f64)> {
    let mut q = p.clone();
    q.settings.sampling.aware = false;
    let mut c = q.controller().expect("builds");
    c.step(x, 1e-3);
    (0..c.row_labels().len())
        .filter(|&i| matches!(c.row_labels()[i], RowLabel::Barrier { .. }))
        .map(|i| {
            let (g, r) = c.unscaled_row(i);
            (g[0], r)
        })
        .collect()
}

#[test]
fn the_sampled_barrier_reduces_to_the_continuous_rows_as_the_period_vanishes() {
    // spec §9.3: for T → 0, d = 0 the decay row divided by T (its μ coefficient → 1 + Δ2)
    // is the robust ECBF row (1 + Δ2) μ ≤ k1 ḣ + k0 h − Δ1max, with k1 = λ + p2, k0 = λ p2.
    for x in [[0.0, 0.0], [0.004, 0.05], [0.0095, -0.02], [-0.01, 0.3]] {
        let cont = continuous_barrier_rows(&Profile::embedded_default().expect("profile"), &x);
        // The rows differ from the limit by O(p2 T) relative: T = 1e-12 puts that below 1e-9.
        let t = 1e-12;
        let p = plain_sampled(t, 0);
        let mut c = p.controller().expect("builds");
        // Two samples a period apart on the same motion: the enclosure of spec §9.2 is then a
        // point (no quantisation here), as the reduction assumes.
        c.step(&[x[0] - x[1] * t, x[1]], t);
        c.step(&x, t);
        let decay: Vec<(f64, f64)> = (0..c.row_labels().len())
            .filter(|&i| matches!(c.row_labels()[i], RowLabel::Barrier { vertex: 0 | 1 }))
            .map(|i| c.unscaled_row(i))
            .map(|(g, r)| (g[0], r))
            .collect();
        assert_eq!(decay.len(), 2);
        assert_eq!(cont.len(), 2);
        // Continuous rows: −(1+Δ2)·(−μ) form; compare normalised by the μ coefficient.
        for ((gd, rd), (gc, rc)) in decay.iter().zip(&cont) {
            let (nd, nc) = (rd / gd, rc / gc);
            // The velocity from two positions 1e-12 s apart carries their round-off (an ulp
            // of 9.5 mm over 2e-14 m: 1e-4 of the velocity), which the enclosure's centre
            // passes on through k1 = 240 s⁻¹: agreement to 1e-4, not 1e-9.
            assert!((nd - nc).abs() <= 1e-4 * (1.0 + nc.abs()), "x = {x:?}: {nd} vs {nc}");
        }
    }
}

#[test]
fn the_sampled_barrier_brakes_for_the_command_still_in_flight() {
    // With a one-tick delay the command already sent towards the limit is in the prediction:
    // the same state allows less push when a push is still in flight.
    let p = sampled_profile(0.01, 1);
    let x = [0.006, 0.0];
    let mut idle = p.controller().expect("builds");
    let calm = idle.step(&x, 0.01);
    let mut pushed = p.controller().expect("builds");
    pushed.step(&x, 0.01);
    pushed.commanded(40.0);
    let after_push = pushed.step(&x, 0.01);
    let mut idle2 = p.controller().expect("builds");
    idle2.step(&x, 0.01);
    idle2.commanded(0.0);
    let after_idle = idle2.step(&x, 0.01);
    assert!(calm.mu[0].is_finite());
    assert!(after_push.mu[0] < after_idle.mu[0] - 1.0, "{} vs {}", after_push.mu[0], after_idle.mu[0]);
    // And the pre-control law is evaluated at the predicted state: u = m̃ μ + c̃ v_pred.
    assert!(after_push.h < after_idle.h, "the prediction moved the cart towards x_max");
}
