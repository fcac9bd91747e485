//! Controller settings (spec §2–§5): what shapes a controller's QP, the profile's
//! barrier form, and the checks every setting passes before a controller uses it. Owns
//! [`QpSettings`], [`BarrierSpec`], [`SettingsError`] and the QP's row count for given
//! settings (the capacity check needs it); nothing here builds rows or solves.

use nalgebra::DMatrix;
use serde::Serialize;
use thiserror::Error;

use super::barrier::BarrierForm;
use super::care::{CareError, check_positive_definite};
use super::family::{ConstraintRows, ControllerKind};
use super::qp::{MAX_ROWS, SolverKind};
use super::robust::{ConstantBound, Robustness, Uncertainty};
use super::sampled::{MAX_DELAY_TICKS, SamplingSpec};

/// Everything that shapes a controller's QP. All of it can change between ticks through
/// [`QpController::reconfigure`](super::QpController::reconfigure).
#[derive(Debug, Clone, PartialEq, Serialize, serde::Deserialize, schemars::JsonSchema)]
pub struct QpSettings {
    /// Which controller of the family, i.e. which rows the QP carries (profile key `controller`).
    pub kind: ControllerKind,
    /// Which QP solver answers each tick (profile key `solver`).
    pub solver: SolverKind,
    /// Output targets `y_d` (for the cart `x_d` \[m\]).
    pub y_d: Vec<f64>,
    /// CLF weight `Q` (`2m × 2m`, symmetric positive definite), row-major.
    pub q: Vec<f64>,
    /// RES-CLF `ε` (spec §2).
    pub epsilon: f64,
    /// The barrier form and its poles, or its `λ` and `γ` (profile table `[barrier]`).
    pub barrier: BarrierSpec,
    /// Slack weight `p` in `μᵀμ + p δ²`.
    pub slack_weight: f64,
    /// Input bounds \[N\].
    pub u_min: Vec<f64>,
    /// Upper input bounds, one per input (`limits.u_max`) \[N\].
    pub u_max: Vec<f64>,
    /// Limit on each output's true acceleration `|ÿ_i| ≤ a_max` [m/s²] (constrained kinds).
    pub a_max: f64,
    /// The bounds `Δ1max`, `Δ2min`, `Δ2max` and overrides the robust rows use (profile table `[robust]`).
    pub uncertainty: Uncertainty,
    /// The sampled-data form of the robust barrier and what it needs to know of the loop
    /// (spec §9).
    pub sampling: SamplingSpec,
    /// With the exact solver: every this many ticks clarabel solves the same QP too and the
    /// largest disagreement is reported (`TickReport::cross_check`); 0: never.
    pub cross_check_every: u32,
}

/// Serializable mirror of [`BarrierForm`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, serde::Deserialize, schemars::JsonSchema)]
#[serde(rename_all = "kebab-case", tag = "form")]
pub enum BarrierSpec {
    /// Exponential CBF from its two poles (`barrier.form = "exponential"`, `barrier.poles`).
    Exponential {
        /// First pole `p1` \[1/s\]; also the `λ` of the sampled decay rows.
        p1: f64,
        /// Second pole `p2` \[1/s\].
        p2: f64,
    },
    /// Reciprocal CBF on `h1 = ḣ + λ h` (`barrier.lambda`, `barrier.gamma`).
    Reciprocal {
        /// `λ` of `h1` \[1/s\].
        lambda: f64,
        /// Gain `γ` on `h1³` \[s/m²\].
        gamma: f64,
    },
}

impl BarrierSpec {
    /// The barrier condition with the poles as written (`k0 = p1 p2`, `k1 = p1 + p2`), whatever the rate.
    pub fn form(&self) -> BarrierForm {
        match *self {
            BarrierSpec::Exponential { p1, p2 } => BarrierForm::exponential_from_poles(p1, p2),
            BarrierSpec::Reciprocal { lambda, gamma } => BarrierForm::Reciprocal { lambda, gamma },
        }
    }

    /// The continuous form at a loop of period `period_s` (spec §9.8): each pole (`λ` of the
    /// reciprocal form) at most `pole_period_max / T`.
    pub fn form_at(&self, period_s: f64, pole_period_max: Option<f64>) -> BarrierForm {
        let Some(c) = pole_period_max.filter(|_| period_s > 0.0) else { return self.form() };
        let cap = |p: f64| p.min(c / period_s);
        match *self {
            BarrierSpec::Exponential { p1, p2 } => BarrierForm::exponential_from_poles(cap(p1), cap(p2)),
            BarrierSpec::Reciprocal { lambda, gamma } => BarrierForm::Reciprocal { lambda: cap(lambda), gamma },
        }
    }
}

/// A setting that cannot be used, named by its profile key.
#[derive(Debug, Clone, PartialEq, Error)]
#[error("{key}: {reason}")]
pub struct SettingsError {
    /// The profile key of the offending setting (e.g. `robust.delta2_max`).
    pub key: &'static str,
    /// Why the value cannot be used, worded for the operator.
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

/// Plausibility ranges (profiles/README.md): generous for any spring-cart session, but a
/// value beyond them is a typo or an attack (`u_max = 1e308` made the solver fail from tick 0;
/// poles of 10⁶ 1/s let the cart run 717 ticks past x_max).
pub mod ranges {
    /// |Q| entries.
    pub const Q: f64 = 1e12;
    /// ε of the CLF \[s\] (spec §2: `E = diag(I/ε, I)` scales a position error to a velocity).
    pub const EPSILON: f64 = 1e3;
    /// Barrier poles, λ, the braking pole \[1/s\].
    pub const POLE_PER_S: f64 = 1e4;
    /// γ of the reciprocal barrier (its own units: a gain on 1/B).
    pub const GAMMA: f64 = 1e9;
    /// The slack weight.
    pub const SLACK_WEIGHT: f64 = 1e12;
    /// |u_min|, |u_max| \[N\].
    pub const FORCE_N: f64 = 1e3;
    /// a_max and the approach cap \[m/s²\].
    pub const ACCEL_M_S2: f64 = 1e4;
    /// Δ1max \[m/s²\].
    pub const DELTA1_M_S2: f64 = 1e3;
}

/// Positive and at most `hi` (`unit` for the message).
fn positive_upto(key: &'static str, v: f64, hi: f64, unit: &str) -> Result<f64, SettingsError> {
    positive(key, v)?;
    if v > hi { Err(bad(key, format!("must be at most {hi:e}{}, got {v:e}", with_unit(unit)))) } else { Ok(v) }
}

/// Finite and within ±`hi`.
fn within(key: &'static str, v: f64, hi: f64, unit: &str) -> Result<f64, SettingsError> {
    if finite(key, v)?.abs() > hi {
        Err(bad(key, format!("must be within ±{hi:e}{}, got {v:e}", with_unit(unit))))
    } else {
        Ok(v)
    }
}

fn with_unit(unit: &str) -> String {
    if unit.is_empty() { String::new() } else { format!(" {unit}") }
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
            within("clf.q", q, ranges::Q, "")?;
        }
        match check_positive_definite(&self.q_matrix(m)) {
            Ok(()) => {}
            Err(CareError::BadShape { .. }) => return Err(bad("clf.q", "must be symmetric")),
            Err(_) => return Err(bad("clf.q", "must be positive definite")),
        }
        positive_upto("clf.epsilon", self.epsilon, ranges::EPSILON, "s")?;
        match self.barrier {
            BarrierSpec::Exponential { p1, p2 } => {
                positive_upto("barrier.poles", p1, ranges::POLE_PER_S, "1/s")?;
                positive_upto("barrier.poles", p2, ranges::POLE_PER_S, "1/s")?;
            }
            BarrierSpec::Reciprocal { lambda, gamma } => {
                positive_upto("barrier.lambda", lambda, ranges::POLE_PER_S, "1/s")?;
                positive_upto("barrier.gamma", gamma, ranges::GAMMA, "")?;
            }
        }
        positive_upto("qp.slack_weight", self.slack_weight, ranges::SLACK_WEIGHT, "")?;
        if self.u_min.len() != m || self.u_max.len() != m {
            return Err(bad("limits.u_min", format!("needs {m} value(s)")));
        }
        for (&lo, &hi) in self.u_min.iter().zip(&self.u_max) {
            within("limits.u_min", lo, ranges::FORCE_N, "N")?;
            within("limits.u_max", hi, ranges::FORCE_N, "N")?;
            if lo >= hi {
                return Err(bad("limits.u_min", format!("u_min ({lo}) must be below u_max ({hi})")));
            }
        }
        positive_upto("limits.a_max", self.a_max, ranges::ACCEL_M_S2, "m/s²")?;
        let u = &self.uncertainty;
        if within("robust.delta1_max", u.delta1_max, ranges::DELTA1_M_S2, "m/s²")? < 0.0 {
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
        self.validate_sampling()?;
        let rows = self.row_count(m);
        if rows > MAX_ROWS {
            return Err(bad("controller", format!("needs {rows} QP rows, more than {MAX_ROWS}")));
        }
        Ok(())
    }

    /// Whether this controller uses the sampled-data barrier rows (spec §9): asked for, and a
    /// robust controller with a barrier (the paper's nominal controllers keep their rows).
    pub fn sampled_barrier(&self) -> bool {
        self.sampling.aware && self.kind.is_robust() && self.kind.has_barrier()
    }

    fn validate_sampling(&self) -> Result<(), SettingsError> {
        let s = &self.sampling;
        if let Some(p) = s.brake_pole {
            positive_upto("sampling.brake_pole", p, 10.0 * ranges::POLE_PER_S, "1/s")?;
        }
        if let Some(a) = s.approach {
            positive_upto("sampling.approach", a, ranges::ACCEL_M_S2, "m/s²")?;
        }
        if let Some(c) = s.pole_period_max {
            positive_upto("sampling.pole_period_max", c, 10.0, "")?;
        }
        if let Some(c) = s.pole_period_min {
            positive_upto("sampling.pole_period_min", c, 10.0, "")?;
        }
        if !self.sampled_barrier() {
            return Ok(());
        }
        positive("loop_rate_hz", s.period_s)?;
        if s.delay_ticks as usize > MAX_DELAY_TICKS {
            return Err(bad(
                "sampling.delay_ticks",
                format!("must be at most {MAX_DELAY_TICKS}, got {}", s.delay_ticks),
            ));
        }
        // Negative margins would relax the rows they are meant to tighten.
        if finite("sampling.velocity_lag_s", s.velocity_lag_s)? < 0.0 {
            return Err(bad("sampling.velocity_lag_s", "must be ≥ 0"));
        }
        if finite("sampling.position_error_m", s.position_error_m)? < 0.0 {
            return Err(bad("sampling.position_error_m", "must be ≥ 0"));
        }
        Ok(())
    }

    /// The CLF weight `Q` as a `2m × 2m` matrix, from the row-major `q`.
    pub fn q_matrix(&self, m: usize) -> DMatrix<f64> {
        DMatrix::from_row_slice(2 * m, 2 * m, &self.q)
    }

    /// Rows of a controller's QP for `m` outputs (fixed for given settings). The row builder
    /// (module `rows`) writes exactly these rows; the solver is built for this many.
    pub(super) fn row_count(&self, m: usize) -> usize {
        let u = &self.uncertainty;
        let robust = |ov: Option<ConstantBound>| Robustness::for_condition(u, ov);
        let mut rows = if self.kind.is_robust() { robust(u.clf_override).rows(m) } else { 1 };
        if self.sampled_barrier() {
            // Two decay rows and the stop row (spec §9.3, §9.7).
            rows += 3;
        } else if self.kind.has_barrier() {
            rows += if self.kind.is_robust() { robust(u.cbf_override).rows(m) } else { 1 };
        }
        if self.kind.has_input_bounds() {
            rows += 2 * m;
        }
        rows += match self.kind.constraint_rows() {
            ConstraintRows::None => 0,
            ConstraintRows::Nominal => 2 * m,
            ConstraintRows::Robust => 2 * m * robust(u.constraint_override).rows(m),
        };
        rows
    }
}

fn check_delta2(key_max: &'static str, key_min: &'static str, lo: f64, hi: f64) -> Result<(), SettingsError> {
    finite(key_max, hi)?;
    finite(key_min, lo)?;
    if (lo + hi).abs() < 1e-15 && hi < 0.0 {
        return Err(bad(key_max, format!("must be ≥ 0 (got {hi}): it bounds |Δ2|")));
    }
    // spec §4: 1 + Δ2 must stay positive, else the sign of the control direction is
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
