//! The controller's sampled-data stop set (spec §9.7), apart from the step: whether a model,
//! barrier and settings admit the stop row at all (the checks its induction rests on), the
//! uncertain law and full braking it is computed with, and the two questions asked of a
//! running controller — the hold gap an `x_max` leaves, and whether the cart as last sampled
//! can still be stopped (a live edit, an arming).

use super::QpController;
use crate::control::barrier::OutputBarrier;
use crate::control::reach::{StopSet, UncertainLaw, brake_decel, rest_gap, stop_excess};
use crate::control::robust::Robustness;
use crate::control::sampled::{Bounds, Hold};
use crate::control::settings::{QpSettings, SettingsError};
use crate::model::{ControlAffineModel, OutputDynamics};

/// The hold of the output the barrier limits (spec §9.1), when the model has a linear law
/// under a held input; an error only when the sampled-data rows are asked for and cannot be
/// written, or when the bounds leave no state from which the cart can be stopped (spec §9.7).
pub(super) fn sampled_hold<M: ControlAffineModel, B: OutputBarrier>(
    model: &M,
    barrier: &B,
    settings: &QpSettings,
) -> Result<Option<(usize, Hold)>, SettingsError> {
    let wanted = settings.sampled_barrier();
    let refuse = |key: &'static str, reason: String| Err(SettingsError { key, reason });
    let period = settings.sampling.period_s;
    let law = match (model.n_outputs(), barrier.upper_limit()) {
        (1, Some((output, _))) if period.is_finite() && period > 0.0 => {
            model.held_output_law(output).map(|l| (output, l))
        }
        _ => None,
    };
    let Some((output, (a, omega2))) = law else {
        if !wanted {
            return Ok(None);
        }
        let why = if model.n_outputs() != 1 {
            "the sampled-data rows are written for a model with one output"
        } else if barrier.upper_limit().is_none() {
            "the sampled-data rows are written for an upper limit on one output"
        } else {
            "the model has no linear output law under a held input (spec §9.1)"
        };
        return refuse("sampling.aware", why.into());
    };
    let hold = Hold::new(a, omega2, period);
    if !wanted {
        return Ok(Some((output, hold)));
    }
    // spec §9.7: the assumptions the stop row's induction rests on, checked where they can fail.
    if a < 0.0 {
        return refuse(
            "model.damping",
            format!(
                "the sampled barrier needs a non-negative nominal damping (got c̃/m̃ = {a:.3} 1/s): negative damping would make braking weaker the faster the cart goes"
            ),
        );
    }
    let law = cart_law(&hold, settings, model_gain(model, output));
    if 1.0 - period * law.k_hi * a - period * period * law.k_hi * omega2.abs() < 0.5 {
        return refuse(
            "loop_rate_hz",
            "the loop is too slow for the nominal damping and stiffness (T·(1+Δ2max)·(c̃ + k̃T)/m̃ must stay below 1/2); run faster".to_string(),
        );
    }
    let gain = model_gain(model, output);
    let w_brake = brake_w(settings, gain);
    let u = &settings.uncertainty;
    let Some(_) = brake_decel(&law, w_brake, settings.sampling.travel_m) else {
        let reach = (1.0 + u.delta2_min) * (-w_brake - omega2.abs() * settings.sampling.travel_m);
        return refuse(
            "robust.delta1_max",
            format!(
                "full braking (u_min = {} N) decelerates the slowest cart the bounds allow (1 + Δ2min = {:.3}) by only {reach:.2} m/s², \
                 not more than Δ1max = {} m/s²: no state is safe for every plant inside the bounds (spec §9.7); \
                 lower robust.delta1_max, raise robust.delta2_min or limits.u_min's magnitude",
                settings.u_min[0],
                1.0 + u.delta2_min,
                u.delta1_max
            ),
        );
    };
    let hold_push = (1.0 + u.delta2_min) * gain * settings.u_max[0];
    if hold_push <= u.delta1_max {
        return refuse(
            "limits.u_max",
            format!(
                "u_max = {} N gives the slowest cart the bounds allow only {hold_push:.2} m/s², not more than Δ1max = {} m/s²: \
                 a steady pull inside the bounds would drag the armed cart away to the travel limit (spec §9.7)",
                settings.u_max[0], u.delta1_max
            ),
        );
    }
    Ok(Some((output, hold)))
}

/// `A` of output `k` (the cart's `1/m̃`): how the held input reaches the output's acceleration.
pub(super) fn model_gain<M: ControlAffineModel>(model: &M, k: usize) -> f64 {
    let mut od = OutputDynamics::zeros(model.n_outputs());
    let x = vec![0.0; model.n_states()];
    model.output_dynamics(&x, &mut od);
    od.a[(k, k)]
}

/// The uncertain law of spec §9.2 for the hold's output: the barrier's bounds (the mapped Δ or
/// the constant override), the input's reach for the a priori enclosure.
pub(super) fn cart_law(hold: &Hold, settings: &QpSettings, gain: f64) -> UncertainLaw {
    let b = barrier_bounds(settings);
    let w_reach = gain.abs() * settings.u_min[0].abs().max(settings.u_max[0].abs());
    UncertainLaw {
        a: hold.a,
        omega2: hold.omega2,
        k_lo: 1.0 + b.delta2_min,
        k_hi: 1.0 + b.delta2_max,
        d1: b.delta1_max,
        w_reach,
    }
}

/// How much of `u_min` the stop row counts on (spec §9.7): the DAC rounds a clamped command to a
/// code up to one LSB inside the clamp (0.003 % of a 16-bit DAC's full scale).
const BRAKE_SHARE: f64 = 1.0 - 1e-4;

/// The held `w` of full braking.
pub(super) fn brake_w(settings: &QpSettings, gain: f64) -> f64 {
    gain * settings.u_min[0] * BRAKE_SHARE
}

/// The bounds of the uncertainty the barrier is robust to (spec §4): the mapped Δ bounds, or
/// the barrier's constant override.
pub(super) fn barrier_bounds(settings: &QpSettings) -> Bounds {
    let u = &settings.uncertainty;
    match Robustness::for_condition(u, u.cbf_override) {
        Robustness::Constant(b) => Bounds { delta1_max: b.d1_max, delta2_min: b.d2_min, delta2_max: b.d2_max },
        _ => Bounds { delta1_max: u.delta1_max, delta2_min: u.delta2_min, delta2_max: u.delta2_max },
    }
}

impl<M: ControlAffineModel, B: OutputBarrier> QpController<M, B> {
    /// The hold gap under `settings` (spec §9.7): how far below `x_max` the slowest cart the
    /// bounds allow, pulled away steadily at `Δ1max`, can at best be held at rest — the push
    /// that holds it, `Δ1max/(1 + Δ2min)`, is admissible only that far out. `None` for
    /// controllers without the sampled barrier (no such promise) or bounds no braking meets.
    pub fn hold_gap(&self, settings: &QpSettings) -> Option<f64> {
        self.gap_under(settings, |law| law.d1 / law.k_lo)
    }

    /// The least resting gap `g*` under `settings` (spec §9.7): no controller safe for these
    /// bounds, with this information, rests a standing cart closer to `x_max`. `None` as for
    /// [`Self::hold_gap`].
    pub fn rest_gap(&self, settings: &QpSettings) -> Option<f64> {
        self.gap_under(settings, |_| 0.0)
    }

    /// `control::reach::rest_gap` for this controller's output under `settings`, with the held
    /// push `w_hold(law)`.
    fn gap_under(&self, settings: &QpSettings, w_hold: impl Fn(&UncertainLaw) -> f64) -> Option<f64> {
        let (k, h) = self.hold?;
        if !settings.sampled_barrier() {
            return None;
        }
        let spec = settings.sampling;
        let hold = Hold::new(h.a, h.omega2, spec.period_s);
        let gain = model_gain(&self.model, k);
        let law = cart_law(&hold, settings, gain);
        rest_gap(
            &law,
            spec.position_error_m,
            spec.period_s,
            spec.delay_ticks as usize,
            w_hold(&law),
            (brake_w(settings, gain), spec.travel_m),
        )
    }

    /// Whether the cart, as the last sample left it, could still be stopped before `limit`
    /// under `settings` (spec §9.7): the enclosure carried through every command already
    /// sent, then one hold of full braking, must stay below the limit and end in the stop set.
    /// `Err` says why not, in the operator's units. Only the sampled barrier makes this
    /// promise; for any other controller, and before the first sample, it is `Ok`.
    pub fn check_stoppable(&self, settings: &QpSettings, limit: f64) -> Result<(), String> {
        let (Some((k, h)), Some(b)) = (self.hold, self.history.observer.state()) else { return Ok(()) };
        if !settings.sampled_barrier() {
            return Ok(());
        }
        let spec = settings.sampling;
        let hold = Hold::new(h.a, h.omega2, spec.period_s);
        let gain = model_gain(&self.model, k);
        let law = cart_law(&hold, settings, gain);
        let w_brake = brake_w(settings, gain);
        let Some(a_b) = brake_decel(&law, w_brake, spec.travel_m) else {
            return Err("no state is safe under these bounds (spec §9.7)".into());
        };
        let set = StopSet { limit, brake_decel: a_b };
        // From the last sample: the force acting now, then those the next sample will find in
        // flight (the d + 1 newest).
        let d = spec.delay_ticks as usize;
        let mut acting = [0.0; crate::control::sampled::MAX_DELAY_TICKS + 1];
        let newest = self.history.sent.newest(d + 1);
        for (a, u) in acting.iter_mut().zip(newest) {
            *a = gain * u;
        }
        let worst = stop_excess(&law, &b, &acting[..newest.len()], &set, w_brake, spec.period_s).max(b.hi[0] - limit);
        if worst <= 0.0 {
            return Ok(());
        }
        let ms = (d + 1) as f64 * spec.period_s * 1e3;
        Err(format!(
            "the cart at {:.2} mm moving up to {:.3} m/s cannot stop before {:.2} mm: with {ms:.0} ms of commands already sent \
             and braking guaranteed at {a_b:.1} m/s² it may reach {:.2} mm",
            0.5 * (b.lo[0] + b.hi[0]) * 1e3,
            b.hi[1],
            limit * 1e3,
            (limit + worst) * 1e3
        ))
    }
}
