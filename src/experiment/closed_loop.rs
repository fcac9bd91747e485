//! A headless closed loop of a profile's controller on a simulated rig, lock-step as fast as
//! the machine goes: sample → estimator → controller → DAC code → plant. Produces the
//! figures of one Fig. 7 row and, optionally, every tick for a recording.

use std::time::Instant;

use serde::Serialize;
use thiserror::Error;

use crate::config::Profile;
use crate::control::{ControlError, ControllerKind, TickReport};
use crate::estimator::Estimator;
use crate::plant::PlantError;
use crate::rig::Rig;
use crate::sim::SimRig;

#[derive(Debug, Error)]
pub enum RunError {
    #[error("controller: {0}")]
    Control(#[from] ControlError),
    #[error("simulated plant: {0}")]
    Plant(#[from] PlantError),
    #[error("rig `{0}` is not a simulated rig")]
    NotSimulated(String),
}

/// What one tick looked like, for recordings.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct TickRow {
    pub t_s: f64,
    pub x1_true_m: f64,
    pub v1_true_m_s: f64,
    pub x1_est_m: f64,
    pub v1_est_m_s: f64,
    pub dac: i32,
    pub report: TickReport,
}

/// The figures of one run (a row of `cartlab experiment fig7`).
#[derive(Debug, Clone, Serialize)]
pub struct RunMetrics {
    pub rig: String,
    pub controller: ControllerKind,
    pub rate_hz: f64,
    pub duration_s: f64,
    pub x_max_m: f64,
    /// Largest *true* x1 [m].
    pub max_x1_m: f64,
    /// Time the true x1 spent above x_max [s].
    pub time_above_s: f64,
    /// Mean true x1 over the last 2 s [m].
    pub mean_x1_last2s_m: f64,
    pub max_abs_u_n: f64,
    pub mean_delta: f64,
    pub infeasible_ticks: usize,
    pub step_p99_us: f64,
    /// The true x1 exceeded x_max by more than one encoder count at some tick.
    pub violated: bool,
}

/// Runs `profile` on the simulated `rig` for `duration_s` at `rate_hz`, from rest at 0.
pub fn run(
    rig: &Rig,
    profile: &Profile,
    rate_hz: f64,
    duration_s: f64,
    mut on_tick: impl FnMut(&TickRow),
) -> Result<RunMetrics, RunError> {
    if rig.sim.is_none() {
        return Err(RunError::NotSimulated(rig.name.clone()));
    }
    let mut sim = SimRig::new(rig)?;
    let mut est = Estimator::new(rig.conv, rig.velocity_cutoff_hz);
    let mut ctl = profile.controller()?;
    let dt = 1.0 / rate_hz;
    let ticks = (duration_s * rate_hz).round() as usize;
    let one_count_m = 1.0 / rig.conv.counts_per_m[0];
    let last2_from = ticks.saturating_sub((2.0 * rate_hz).round() as usize);
    let mut m = RunMetrics {
        rig: rig.name.clone(),
        controller: profile.settings.kind,
        rate_hz,
        duration_s,
        x_max_m: profile.x_max,
        max_x1_m: f64::MIN,
        time_above_s: 0.0,
        mean_x1_last2s_m: 0.0,
        max_abs_u_n: 0.0,
        mean_delta: 0.0,
        infeasible_ticks: 0,
        step_p99_us: 0.0,
        violated: false,
    };
    let mut step_us = Vec::with_capacity(ticks);
    let mut sum_last2 = 0.0;
    for k in 0..ticks {
        let sample = sim.sample(&rig.conv.sign);
        let t0 = Instant::now();
        let e = est.update(&sample.counts[..sample.channels as usize], if k == 0 { 0.0 } else { dt });
        let r = ctl.step(&[e.x_m[0], e.v_m_s[0]], dt);
        let dac = rig.conv.force_to_dac(r.u[0]);
        step_us.push(t0.elapsed().as_secs_f64() * 1e6);
        sim.apply(dac, dt);

        let x1 = sim.plant().positions_m()[0];
        m.max_x1_m = m.max_x1_m.max(x1);
        if x1 > profile.x_max {
            m.time_above_s += dt;
        }
        // control-spec §7 verdict: the *true* x1 above x_max by more than one count.
        if x1 > profile.x_max + one_count_m {
            m.violated = true;
        }
        if k >= last2_from {
            sum_last2 += x1;
        }
        m.max_abs_u_n = m.max_abs_u_n.max(r.u[0].abs());
        m.mean_delta += r.delta_slack;
        m.infeasible_ticks += usize::from(r.fallback);
        on_tick(&TickRow {
            t_s: (k + 1) as f64 * dt,
            x1_true_m: x1,
            v1_true_m_s: sim.plant().velocities_m_s()[0],
            x1_est_m: e.x_m[0],
            v1_est_m_s: e.v_m_s[0],
            dac,
            report: r,
        });
    }
    m.mean_delta /= ticks.max(1) as f64;
    m.mean_x1_last2s_m = sum_last2 / (ticks - last2_from).max(1) as f64;
    step_us.sort_by(f64::total_cmp);
    m.step_p99_us = step_us.get(((step_us.len().max(1) - 1) as f64 * 0.99).round() as usize).copied().unwrap_or(0.0);
    Ok(m)
}
