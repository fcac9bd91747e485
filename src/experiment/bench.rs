//! `cartlab bench`: the cost of one control step for every controller × solver, measured over
//! the states of a closed-loop trajectory (spec §5; issue: clarabel p99 ≤ 50 µs,
//! exact p99 ≤ 2 µs on the 2-core CI machine).

use std::time::Instant;

use serde::Serialize;

use crate::config::Profile;
use crate::control::{ControlError, ControllerKind, SolverKind};
use crate::model::Rk4;

/// Figures for one controller × solver.
#[derive(Debug, Clone, Serialize)]
pub struct BenchRow {
    /// The QP of the controller family that was timed (spec §5).
    pub controller: ControllerKind,
    /// The QP solver that answered each step (clarabel or the exact active-set solver).
    pub solver: SolverKind,
    /// Trajectory states timed, one control step each.
    pub states: usize,
    /// Median wall time of one control step (`QpController::step`) \[µs\].
    pub median_us: f64,
    /// 99th-percentile wall time of one control step \[µs\] (the figure the CI bounds).
    pub p99_us: f64,
    /// Slowest control step of the timed pass \[µs\].
    pub max_us: f64,
    /// Solver iterations per step, averaged over the timed states.
    pub mean_iterations: f64,
    /// Timed steps whose QP was proven infeasible and took the full-braking fallback.
    pub infeasible: usize,
}

/// What `cartlab bench` measured: one row per controller × solver, on one profile's gains.
#[derive(Debug, Clone, Serialize)]
pub struct BenchReport {
    /// Where the benchmarked profile came from (its file path, or the embedded name).
    pub profile: String,
    /// One row per controller × solver, each controller's solvers together.
    pub rows: Vec<BenchRow>,
}

/// States of a closed loop on the nominal cart that keeps moving, each with the force that then
/// acted: the target `x_d` jumps between +2 cm (beyond `x_max`, so the CBF binds) and −2 cm
/// every second, so the states cover tracking, braking onto the barrier and resting on it. The
/// timed controller is told each force (`commanded`), as the engine tells it, so that its
/// observer (spec §9.2) follows the motion it is timed on.
pub fn trajectory(
    profile: &Profile,
    kind: ControllerKind,
    states: usize,
) -> Result<Vec<([f64; 2], f64)>, ControlError> {
    let mut ctl = profile.with_kind(kind).with_solver(SolverKind::Exact).controller()?;
    let mut settings = ctl.settings().clone();
    let mut rk4 = Rk4::new(&profile.model);
    let dt = 1.0 / profile.loop_rate_hz;
    let mut x = [0.0, 0.0];
    let mut out = Vec::with_capacity(states);
    for k in 0..states {
        let target = if ((k as f64 * dt) as usize).is_multiple_of(2) { 0.02 } else { -0.02 };
        if settings.y_d[0] != target {
            settings.y_d[0] = target;
            ctl.reconfigure(settings.clone())?;
        }
        let r = ctl.step(&x, dt);
        out.push((x, r.u[0]));
        rk4.step(&mut x, &r.u[..1], dt);
    }
    Ok(out)
}

fn percentile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let idx = ((sorted.len() - 1) as f64 * q).round() as usize;
    sorted[idx]
}

/// Times `states` control steps per controller × solver after `warmup` untimed ones.
pub fn run(
    profile: &Profile,
    kinds: &[ControllerKind],
    states: usize,
    warmup: usize,
) -> Result<BenchReport, ControlError> {
    let mut rows = Vec::new();
    let dt = 1.0 / profile.loop_rate_hz;
    for &kind in kinds {
        let traj = trajectory(profile, kind, states)?;
        for solver in SolverKind::ALL {
            let mut ctl = profile.with_kind(kind).with_solver(solver).controller()?;
            for (x, u) in traj.iter().cycle().take(warmup) {
                std::hint::black_box(ctl.step(x, dt));
                ctl.commanded(*u);
            }
            ctl.reset_monitor();
            // The warm-up ended mid-trajectory; the timed pass starts from its first state, so
            // the observer starts afresh rather than read the jump as a contradiction.
            ctl.adopt_history(Default::default());
            let mut times = Vec::with_capacity(traj.len());
            let (mut iterations, mut infeasible) = (0u64, 0usize);
            for (x, u) in &traj {
                let t0 = Instant::now();
                let r = ctl.step(std::hint::black_box(x), dt);
                let elapsed = t0.elapsed();
                std::hint::black_box(&r);
                ctl.commanded(*u);
                times.push(elapsed.as_secs_f64() * 1e6);
                iterations += u64::from(r.iterations);
                infeasible += usize::from(r.fallback);
            }
            times.sort_by(f64::total_cmp);
            rows.push(BenchRow {
                controller: kind,
                solver,
                states: traj.len(),
                median_us: percentile(&times, 0.5),
                p99_us: percentile(&times, 0.99),
                max_us: times.last().copied().unwrap_or(f64::NAN),
                mean_iterations: iterations as f64 / traj.len().max(1) as f64,
                infeasible,
            });
        }
    }
    Ok(BenchReport { profile: profile.source.display().to_string(), rows })
}

impl BenchReport {
    /// The human-readable table.
    pub fn table(&self) -> String {
        let mut s = format!(
            "control step over closed-loop states, profile {}\n{:<38} {:<9} {:>7} {:>9} {:>9} {:>9} {:>8} {:>6}\n",
            self.profile, "controller", "solver", "states", "median µs", "p99 µs", "max µs", "mean it", "infeas"
        );
        for r in &self.rows {
            s += &format!(
                "{:<38} {:<9} {:>7} {:>9.2} {:>9.2} {:>9.2} {:>8.2} {:>6}\n",
                r.controller.name(),
                r.solver.name(),
                r.states,
                r.median_us,
                r.p99_us,
                r.max_us,
                r.mean_iterations,
                r.infeasible
            );
        }
        s
    }
}
