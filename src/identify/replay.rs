//! The replay check before a profile is written (spec §10.4, "Replay"): the written profile's
//! controller in closed loop with the identified model plus the recorded residual — the
//! recording's own disturbance, `ÿ = (u − c̃ ẏ − k̃ y)/m̃ + r(t)` with `r = ẍ̂ − μ` at every scored
//! tick and 0 at the others — pressed against its `x_max` (`x_d` a centimetre beyond it, the
//! use that leaves the barrier the least room), through the recorded rig's encoder and DAC,
//! its velocity estimator, loop period and command delay. A profile that lets this cart cross
//! `x_max` by more than one encoder count is not written: its bounds do not hold the data they
//! came from.

use super::data::Series;
use super::{ErrorTerms, ModelFit, Segmented};
use crate::config::Profile;
use crate::estimator::Estimator;
use crate::model::{Rk4, SpringCartModel};
use crate::rig::Rig;
use crate::session::profile_on_rig;

/// `x_d` this far beyond `x_max` while replaying \[m\]: pressed, as a cart held at its limit.
const PRESS_M: f64 = 0.01;
/// RK4 substeps per hold (the plant is linear and the force held: exact to well below a count).
const SUBSTEPS: usize = 10;

/// The recorded disturbance: `r` at each tick of the grid from the first (0 where unscored),
/// and the identified model it is the residual of.
#[derive(Debug, Clone, PartialEq)]
pub struct Disturbance {
    /// Residual acceleration per tick \[m/s²\].
    pub r_m_s2: Vec<f64>,
    /// Session time of the first \[s\].
    pub first_t_s: f64,
    /// The identified model the residual is of (mass, damping and stiffness as written).
    pub model: SpringCartModel,
}

/// What the replay saw.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReplayOutcome {
    /// The highest true position \[m\] and the session time it was reached at \[s\].
    pub max_x1_m: f64,
    /// When.
    pub at_t_s: f64,
    /// The profile's `x_max` \[m\].
    pub x_max_m: f64,
    /// One encoder count \[m\]: the crossing tolerance.
    pub count_m: f64,
    /// Ticks whose QP had no solution (full braking).
    pub infeasible: usize,
}

impl ReplayOutcome {
    /// Whether the cart crossed `x_max` by more than one count.
    pub fn crossed(&self) -> bool {
        self.max_x1_m > self.x_max_m + self.count_m
    }
}

/// Replays `profile` on `rig` at `period_s` with `delay` ticks of command delay against the
/// identified model and its residual, `disturbance`; `None` when the profile's controller
/// cannot be built.
pub fn replay(
    profile: &Profile,
    rig: &Rig,
    period_s: f64,
    delay: usize,
    disturbance: &Disturbance,
) -> Option<ReplayOutcome> {
    // As a session runs it (the rig's sampling: period, lag, position error, travel), with the
    // recording's own command delay (a simulated rig's may have been set in code, not in its file).
    let rate_hz = 1.0 / period_s;
    let on_rig = profile_on_rig(rig, profile, rate_hz);
    let sampling = on_rig.settings.sampling;
    let mut p = on_rig.sampled_at(rate_hz, delay as u32, sampling.velocity_lag_s, sampling.position_error_m);
    if let Some(y_d) = p.settings.y_d.first_mut() {
        *y_d = p.x_max + PRESS_M;
    }
    let mut ctl = p.controller().ok()?;
    let mut est = Estimator::new(rig.conv, rig.velocity_cutoff_hz);
    // The identified model is the plant; the residual enters as the force m̃ r it stands for.
    let plant = disturbance.model;
    let mut rk4 = Rk4::new(&plant);
    let h = period_s / SUBSTEPS as f64;
    let mut x = [0.0f64, 0.0];
    let mut queue = vec![0.0f64; delay];
    let count_m = 1.0 / rig.conv.counts_per_m[0];
    let mut out =
        ReplayOutcome { max_x1_m: 0.0, at_t_s: disturbance.first_t_s, x_max_m: p.x_max, count_m, infeasible: 0 };
    for (i, &r) in disturbance.r_m_s2.iter().enumerate() {
        let counts = rig.conv.m_to_counts(0, x[0]);
        let e = est.update(&[counts], if i == 0 { 0.0 } else { period_s });
        let report = ctl.step(&[e.x_m[0], e.v_m_s[0]], period_s);
        out.infeasible += usize::from(report.fallback);
        let dac = rig.conv.force_to_dac_toward(report.u[0], report.round_toward[0]);
        let sent = rig.conv.dac_to_force(dac);
        ctl.commanded(sent);
        queue.push(sent);
        let u = queue.remove(0);
        let force = [u + plant.mass_kg * r];
        for _ in 0..SUBSTEPS {
            rk4.step(&mut x, &force, h);
            if x[0] > out.max_x1_m {
                out.max_x1_m = x[0];
                out.at_t_s = disturbance.first_t_s + i as f64 * period_s;
            }
        }
    }
    Some(out)
}

/// The residual of every scored tick on the series' grid, 0 elsewhere: the recording's own
/// disturbance under the identified model, for [`replay`].
pub(super) fn recorded(s: &Series, seg: &Segmented, terms: &ErrorTerms, model: &ModelFit) -> Disturbance {
    let mut r_m_s2 = vec![0.0; s.len()];
    for ((k, _), res) in seg.ticks.iter().zip(&terms.residuals) {
        r_m_s2[*k] = res.r_m_s2;
    }
    Disturbance {
        r_m_s2,
        first_t_s: s.first_t_s,
        model: SpringCartModel {
            mass_kg: model.mass,
            damping_n_s_per_m: model.damping,
            stiffness_n_per_m: model.stiffness,
        },
    }
}
