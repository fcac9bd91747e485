//! The simulated *true* spring-cart plant of the rig (spec §7), as opposed to the
//! nominal model in [`crate::model`] that the controller believes.
//!
//! This module owns everything on the far side of the controller's I/O boundary:
//!
//! - the plant's physical parameters ([`PlantParams`], [`CartParams`]) and their validation
//!   ([`PlantError`]);
//! - the disturbances of the six cases of spec §7: table shaking ([`TableShake`]),
//!   scheduled pushes ([`Push`]) and seeded random pushes ([`RandomPushes`]);
//! - the chain of 1–3 carts integrated by fixed-step RK4 under a zero-order-held motor force,
//!   with stick–slip friction and hard end stops resolved between substeps, and the watch of
//!   cart 0 over each hold (its peak and time above a level, [`HoldWatch`]) ([`TruePlant`]);
//! - the actuator (DAC counts → volts → newtons, [`DriveChain`]) and the encoder
//!   (metres → counts, [`Encoder`]), through which alone the controller touches the plant;
//! - a small seeded generator ([`rng::Rng`]) so that every run is bit-identical for a seed.
//!
//! Everything here is deterministic: the same parameters, seeds and sequence of calls give
//! the same `f64` bits.

use serde::{Deserialize, Serialize};
use thiserror::Error;

mod actuator;
mod disturbance;
mod encoder;
pub mod rng;
mod true_plant;

pub use actuator::{DriveChain, OneTickDelay};
pub use encoder::{ECP210_COUNTS_PER_M, Encoder};
pub use true_plant::{HoldWatch, TruePlant};

/// The rig takes one to three carts in a chain (spec §7: cart 1 driven, cart 2
/// coupled by a spring; a third can be chained the same way).
pub const MAX_CARTS: usize = 3;

/// The slowest internal RK4 rate accepted: 10 kHz, the prototype's rate (spec §8),
/// ten times the fastest control loop.
pub const MIN_SUBSTEP_HZ: f64 = 10_000.0;
/// The fastest internal RK4 rate a rig may ask for \[Hz\].
pub const MAX_SUBSTEP_HZ: f64 = 1e6;
/// The shortest mean interval of random pushes \[s\].
pub const MIN_PUSH_INTERVAL_S: f64 = 1e-3;

/// Default internal RK4 rate \[Hz\] (spec §8).
pub const DEFAULT_SUBSTEP_HZ: f64 = 10_000.0;

/// Default static (breakaway) friction as a multiple of the Coulomb level, `Fs = 1.5·Fc`
/// when a cart's `static_n` is not given: a typical breakaway-to-sliding ratio for
/// lubricated metal contacts, and our choice (spec §7 gives no static level). Identify on a
/// real rig.
pub const DEFAULT_STATIC_OVER_COULOMB: f64 = 1.5;

/// Default travel of the hard end stops \[m\]: `|x_i| ≤ 5 cm` for every cart. The ECP 210
/// travels "a few cm either side of centre" (spec §7); 5 cm is our choice, 2 cm beyond the
/// shipped rigs' 3 cm software travel limit (`x_hard_m`), which it must exceed (the rig loader
/// checks).
pub const DEFAULT_END_STOP_M: f64 = 0.05;

fn default_end_stop_m() -> f64 {
    DEFAULT_END_STOP_M
}

/// One cart of the chain (spec §7).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CartParams {
    /// Moving mass of the empty cart \[kg\] (for cart 0 including the reflected motor and
    /// pinion inertia, ≈ 0.77 kg on the ECP 210).
    pub mass_kg: f64,
    /// Added brass weights \[kg\] (0.5 kg each, up to 2 kg).
    pub load_kg: f64,
    /// Viscous damping c_i [N·s/m].
    pub damping_n_s_per_m: f64,
    /// Coulomb (sliding) friction level Fc_i \[N\].
    pub coulomb_n: f64,
    /// Static (breakaway) friction level Fs_i ≥ Fc_i \[N\]: a cart at rest stays at rest
    /// while the other forces on it stay within ±Fs_i. Default
    /// [`DEFAULT_STATIC_OVER_COULOMB`]` · coulomb_n`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub static_n: Option<f64>,
    /// Spring from this cart to the base k_i [N/m] (0 if none).
    pub wall_spring_n_per_m: f64,
}

impl CartParams {
    /// Total moving mass `m_i = mass_kg + load_kg` \[kg\].
    pub fn total_mass_kg(&self) -> f64 {
        self.mass_kg + self.load_kg
    }

    /// Static friction level Fs_i \[N\]: `static_n`, else [`DEFAULT_STATIC_OVER_COULOMB`]
    /// times the Coulomb level.
    pub fn static_friction_n(&self) -> f64 {
        self.static_n.unwrap_or(DEFAULT_STATIC_OVER_COULOMB * self.coulomb_n)
    }
}

/// Physical parameters of the true plant.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlantParams {
    /// 1..=3 carts; cart 0 is driven by the motor.
    pub carts: Vec<CartParams>,
    /// `carts.len() − 1` springs: entry `i` couples cart `i` and cart `i + 1` [N/m].
    pub coupling_n_per_m: Vec<f64>,
    /// Internal RK4 rate \[Hz\], at least [`MIN_SUBSTEP_HZ`].
    pub substep_hz: f64,
    /// Travel of the hard end stops \[m\]: every cart stays within `±end_stop_m`, stopped
    /// inelastically there (see [`TruePlant`]). Default [`DEFAULT_END_STOP_M`].
    #[serde(default = "default_end_stop_m")]
    pub end_stop_m: f64,
}

/// One sinusoidal component of the table acceleration: `a·sin(2π f t + φ)`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Sine {
    /// Amplitude a of the component \[m/s²\].
    pub amplitude_m_s2: f64,
    /// Frequency f \[Hz\] (0 with φ = π/2 for a constant acceleration).
    pub freq_hz: f64,
    /// Phase φ at t = 0 \[rad\]; π/2 (a cosine) gives the table zero mean velocity.
    pub phase_rad: f64,
}

/// Shaking the table (spec §7 cases 3 and 5): the base acceleration
/// `a_b(t) = Σ sines + n(t)`.
///
/// The noise `n` is seeded Gaussian white noise through a first-order low-pass of corner
/// `noise_bandwidth_hz`, i.e. an Ornstein–Uhlenbeck process with autocorrelation
/// `σ² exp(−2π f_c |τ|)`. It is discretised *exactly* on the RK4 substep grid of length `h`,
/// `n_{k+1} = a n_k + σ √(1 − a²) w_k` with `a = exp(−2π f_c h)`, `w_k ~ N(0, 1)`, and starts
/// from its stationary law, so its RMS is `noise_rms_m_s2` at every instant whatever the
/// substep. The sample is held over each substep.
///
/// With `noise_highpass_hz = f_h > 0` the noise then goes through a first-order high-pass of
/// corner `f_h` (the sample minus its low-pass, `ℓ_{k+1} = b ℓ_k + (1 − b) n_k`,
/// `b = exp(−2π f_h h)`, exact for the held sample, `ℓ_0 = 0`), which takes out its DC
/// content: a table shaken about a fixed place has none. Without it, the table's velocity
/// random-walks and a free cart drifts away relative to the table by centimetres in seconds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TableShake {
    /// The sinusoidal components of `a_b`, summed (may be empty).
    pub sines: Vec<Sine>,
    /// Steady-state RMS σ of the noise before the high-pass [m/s²] (0 for none).
    pub noise_rms_m_s2: f64,
    /// Corner frequency f_c of the noise's first-order low-pass \[Hz\].
    pub noise_bandwidth_hz: f64,
    /// Corner frequency f_h of the noise's first-order high-pass \[Hz\] (0: none).
    #[serde(default)]
    pub noise_highpass_hz: f64,
    /// Seed of the noise's generator: the same seed gives the same shaking, bit for bit.
    pub seed: u64,
}

/// A rectangular force pulse on one cart ("pushing cart 2", spec §7 case 6), active
/// on `start_s ≤ t < start_s + duration_s`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Push {
    /// Index of the pushed cart, from 0: cart 0 is the driven one, `1` the paper's cart 2.
    pub cart: usize,
    /// Plant time at which the pulse starts \[s\].
    pub start_s: f64,
    /// Length of the pulse \[s\].
    pub duration_s: f64,
    /// Force on the cart while the pulse is on \[N\], positive away from the motor (towards x_max).
    pub force_n: f64,
}

/// A seeded random schedule of pushes on one cart.
///
/// Pulse start times form a Poisson process from `t = 0` (exponential inter-arrival times of
/// mean `mean_interval_s`); each pulse has a force uniform in `[−max_force_n, max_force_n)`
/// and lasts `duration_s`, except that a pulse still running when the next one starts is
/// cut short by it (one hand pushes one way at a time). The schedule is drawn lazily as time
/// advances, in order, so it depends only on the seed.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RandomPushes {
    /// Index of the pushed cart, from 0 (cart 0 is the driven one).
    pub cart: usize,
    /// Mean time between pulse starts \[s\], at least [`MIN_PUSH_INTERVAL_S`].
    pub mean_interval_s: f64,
    /// Largest force of a pulse \[N\]: each is uniform in `[−max_force_n, max_force_n)`.
    pub max_force_n: f64,
    /// Length of each pulse \[s\], unless the next one starts first.
    pub duration_s: f64,
    /// Seed of the schedule's generator: the same seed draws the same pushes.
    pub seed: u64,
}

/// Everything that acts on the plant besides the motor.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Disturbances {
    /// Table shaking, the base acceleration `a_b(t)` (spec §7 cases 3 and 5); `None`: the table stays still.
    #[serde(default)]
    pub table: Option<TableShake>,
    /// Scheduled force pulses on the carts ("pushing cart 2", spec §7 case 6); overlapping ones add.
    #[serde(default)]
    pub pushes: Vec<Push>,
    /// A seeded random schedule of pushes on one cart; `None`: none.
    #[serde(default)]
    pub random_pushes: Option<RandomPushes>,
}

/// Invalid plant, disturbance, actuator or encoder parameters. Every variant names the
/// offending field.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum PlantError {
    /// A simulated backend asked of a rig with no `[sim]` section (a bridge rig).
    #[error("the rig has no [sim] section: it drives a bridge, not the simulator")]
    NotSimulated,
    /// No cart, or more than [`MAX_CARTS`]: the number of carts given.
    #[error("carts: the rig has 1..={MAX_CARTS} carts, got {0}")]
    CartCount(usize),
    /// `coupling_n_per_m` does not hold one spring per pair of neighbouring carts.
    #[error("coupling_n_per_m: {carts} cart(s) need {expected} coupling spring(s), got {got}")]
    CouplingCount {
        /// Carts in the plant.
        carts: usize,
        /// Springs needed, one fewer than the carts.
        expected: usize,
        /// Springs given.
        got: usize,
    },
    /// The internal RK4 rate is below [`MIN_SUBSTEP_HZ`] or not finite: the rate given \[Hz\].
    #[error("substep_hz: the internal RK4 rate must be at least {MIN_SUBSTEP_HZ} Hz, got {0}")]
    SubstepTooSlow(f64),
    /// A number outside its valid range (not finite, not positive, …).
    #[error("{field}: {reason}, got {value}")]
    Value {
        /// The field's path, counted from 0 (`carts[1].mass_kg`, `table.noise_bandwidth_hz`).
        field: String,
        /// What the value must be (`must be finite and > 0`).
        reason: &'static str,
        /// The value given, in the field's unit.
        value: f64,
    },
    /// A disturbance names a cart index the plant does not have.
    #[error("{field}: no cart index {cart}: carts are numbered from 0, so this plant's are 0 to {last}", last = carts.saturating_sub(1))]
    NoSuchCart {
        /// The field's path (`pushes[0].cart`, `random_pushes.cart`).
        field: String,
        /// The cart index given.
        cart: usize,
        /// Carts in the plant.
        carts: usize,
    },
    /// A cart's dynamics are too fast for RK4 at `substep_hz`: its rough rate exceeds 2·`substep_hz`.
    #[error(
        "carts[{cart}]: dynamics of rate ≈ {rate_per_s:.0} s⁻¹ are too stiff for RK4 at \
         substep_hz = {substep_hz}; raise substep_hz"
    )]
    TooStiff {
        /// Index of the cart, from 0.
        cart: usize,
        /// Its rough spectral radius `c_i/m_i + √((k_i + 2 (k_left + k_right)) / m_i)` \[1/s\].
        rate_per_s: f64,
        /// The internal RK4 rate it was checked against \[Hz\].
        substep_hz: f64,
    },
    /// The actuator's DAC resolution is outside 1..=32: the number of bits given.
    #[error("dac_bits: must be in 1..=32, got {0}")]
    DacBits(u32),
}

fn finite(value: f64, field: impl FnOnce() -> String) -> Result<(), PlantError> {
    if value.is_finite() { Ok(()) } else { Err(PlantError::Value { field: field(), reason: "must be finite", value }) }
}

fn positive(value: f64, field: impl FnOnce() -> String) -> Result<(), PlantError> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(PlantError::Value { field: field(), reason: "must be finite and > 0", value })
    }
}

fn non_negative(value: f64, field: impl FnOnce() -> String) -> Result<(), PlantError> {
    if value.is_finite() && value >= 0.0 {
        Ok(())
    } else {
        Err(PlantError::Value { field: field(), reason: "must be finite and ≥ 0", value })
    }
}

fn cart_index(cart: usize, carts: usize, field: impl FnOnce() -> String) -> Result<(), PlantError> {
    if cart < carts { Ok(()) } else { Err(PlantError::NoSuchCart { field: field(), cart, carts }) }
}

/// RK4's stability interval on the negative real axis is about 2.785/h and on the imaginary
/// axis 2.828/h; keep every cart's rough spectral radius well inside.
const RK4_STABLE_RATE_TIMES_H: f64 = 2.0;

impl PlantParams {
    /// Checks the parameters with the internal RK4 rate at least [`MIN_SUBSTEP_HZ`].
    pub fn validate(&self) -> Result<(), PlantError> {
        self.validate_with_min_substep(MIN_SUBSTEP_HZ)
    }

    pub(crate) fn validate_with_min_substep(&self, min_substep_hz: f64) -> Result<(), PlantError> {
        let n = self.carts.len();
        if !(1..=MAX_CARTS).contains(&n) {
            return Err(PlantError::CartCount(n));
        }
        if self.coupling_n_per_m.len() != n - 1 {
            return Err(PlantError::CouplingCount { carts: n, expected: n - 1, got: self.coupling_n_per_m.len() });
        }
        for (i, c) in self.carts.iter().enumerate() {
            positive(c.mass_kg, || format!("carts[{i}].mass_kg"))?;
            non_negative(c.load_kg, || format!("carts[{i}].load_kg"))?;
            non_negative(c.damping_n_s_per_m, || format!("carts[{i}].damping_n_s_per_m"))?;
            non_negative(c.coulomb_n, || format!("carts[{i}].coulomb_n"))?;
            let fs = c.static_friction_n();
            if !(fs.is_finite() && fs >= c.coulomb_n) {
                return Err(PlantError::Value {
                    field: format!("carts[{i}].static_n"),
                    reason: "must be finite and ≥ coulomb_n (breakaway is not below sliding)",
                    value: fs,
                });
            }
            non_negative(c.wall_spring_n_per_m, || format!("carts[{i}].wall_spring_n_per_m"))?;
        }
        for (i, &k) in self.coupling_n_per_m.iter().enumerate() {
            non_negative(k, || format!("coupling_n_per_m[{i}]"))?;
        }
        positive(self.end_stop_m, || "end_stop_m".into())?;
        if !(self.substep_hz.is_finite() && self.substep_hz >= min_substep_hz) {
            return Err(PlantError::SubstepTooSlow(self.substep_hz));
        }
        // 10¹² substeps a second sat inside one tick for ever.
        if self.substep_hz > MAX_SUBSTEP_HZ {
            return Err(PlantError::Value {
                field: "substep_hz".into(),
                reason: "must be at most 1e6 Hz (a microsecond step; more only burns the CPU)",
                value: self.substep_hz,
            });
        }
        // Rough per-cart spectral radius: the viscous damping rate plus the natural frequency
        // bound from Gershgorin on the stiffness matrix. Friction adds nothing: it is
        // constant over each substep (see `TruePlant`).
        for (i, c) in self.carts.iter().enumerate() {
            let m = c.total_mass_kg();
            let left = if i > 0 { self.coupling_n_per_m[i - 1] } else { 0.0 };
            let right = self.coupling_n_per_m.get(i).copied().unwrap_or(0.0);
            let k = c.wall_spring_n_per_m + 2.0 * (left + right);
            let rate_per_s = c.damping_n_s_per_m / m + (k / m).sqrt();
            if rate_per_s > RK4_STABLE_RATE_TIMES_H * self.substep_hz {
                return Err(PlantError::TooStiff { cart: i, rate_per_s, substep_hz: self.substep_hz });
            }
        }
        Ok(())
    }
}

impl Disturbances {
    /// Checks the disturbances against a plant of `carts` carts.
    pub fn validate(&self, carts: usize) -> Result<(), PlantError> {
        if let Some(t) = &self.table {
            for (i, s) in t.sines.iter().enumerate() {
                finite(s.amplitude_m_s2, || format!("table.sines[{i}].amplitude_m_s2"))?;
                non_negative(s.freq_hz, || format!("table.sines[{i}].freq_hz"))?;
                finite(s.phase_rad, || format!("table.sines[{i}].phase_rad"))?;
            }
            non_negative(t.noise_rms_m_s2, || "table.noise_rms_m_s2".into())?;
            if t.noise_rms_m_s2 > 0.0 {
                positive(t.noise_bandwidth_hz, || "table.noise_bandwidth_hz".into())?;
            } else {
                non_negative(t.noise_bandwidth_hz, || "table.noise_bandwidth_hz".into())?;
            }
            non_negative(t.noise_highpass_hz, || "table.noise_highpass_hz".into())?;
        }
        for (i, p) in self.pushes.iter().enumerate() {
            cart_index(p.cart, carts, || format!("pushes[{i}].cart"))?;
            finite(p.start_s, || format!("pushes[{i}].start_s"))?;
            non_negative(p.duration_s, || format!("pushes[{i}].duration_s"))?;
            finite(p.force_n, || format!("pushes[{i}].force_n"))?;
        }
        if let Some(r) = &self.random_pushes {
            cart_index(r.cart, carts, || "random_pushes.cart".into())?;
            positive(r.mean_interval_s, || "random_pushes.mean_interval_s".into())?;
            // A push every picosecond drew pushes for ever inside one tick.
            if r.mean_interval_s < MIN_PUSH_INTERVAL_S {
                return Err(PlantError::Value {
                    field: "random_pushes.mean_interval_s".into(),
                    reason: "must be at least 1e-3 s (a hand pushes a few times a second at most)",
                    value: r.mean_interval_s,
                });
            }
            non_negative(r.max_force_n, || "random_pushes.max_force_n".into())?;
            non_negative(r.duration_s, || "random_pushes.duration_s".into())?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cart() -> CartParams {
        CartParams {
            mass_kg: 0.77,
            load_kg: 0.0,
            damping_n_s_per_m: 2.0,
            coulomb_n: 0.3,
            static_n: None,
            wall_spring_n_per_m: 0.0,
        }
    }

    fn params(n: usize) -> PlantParams {
        PlantParams {
            carts: vec![cart(); n],
            coupling_n_per_m: vec![400.0; n.saturating_sub(1)],
            substep_hz: DEFAULT_SUBSTEP_HZ,
            end_stop_m: DEFAULT_END_STOP_M,
        }
    }

    fn field_of(e: PlantError) -> String {
        match e {
            PlantError::Value { field, .. } | PlantError::NoSuchCart { field, .. } => field,
            other => other.to_string(),
        }
    }

    #[test]
    fn valid_parameters_pass() {
        for n in 1..=3 {
            assert_eq!(params(n).validate(), Ok(()));
        }
    }

    #[test]
    fn invalid_parameters_name_their_field() {
        assert_eq!(params(0).validate(), Err(PlantError::CartCount(0)));
        assert_eq!(params(4).validate(), Err(PlantError::CartCount(4)));

        let mut p = params(2);
        p.coupling_n_per_m.clear();
        assert!(matches!(p.validate(), Err(PlantError::CouplingCount { expected: 1, got: 0, .. })));

        let mut p = params(2);
        p.carts[1].mass_kg = 0.0;
        assert_eq!(field_of(p.validate().unwrap_err()), "carts[1].mass_kg");

        let mut p = params(2);
        p.carts[0].damping_n_s_per_m = f64::NAN;
        assert_eq!(field_of(p.validate().unwrap_err()), "carts[0].damping_n_s_per_m");

        let mut p = params(3);
        p.coupling_n_per_m[1] = f64::INFINITY;
        assert_eq!(field_of(p.validate().unwrap_err()), "coupling_n_per_m[1]");

        let mut p = params(1);
        p.substep_hz = 9_999.0;
        assert_eq!(p.validate(), Err(PlantError::SubstepTooSlow(9_999.0)));

        let mut p = params(2);
        p.carts[1].static_n = Some(0.2);
        assert_eq!(field_of(p.validate().unwrap_err()), "carts[1].static_n", "below coulomb_n");
        assert_eq!(params(1).carts[0].static_friction_n(), 1.5 * 0.3, "the documented default");

        let mut p = params(1);
        p.end_stop_m = 0.0;
        assert_eq!(field_of(p.validate().unwrap_err()), "end_stop_m");

        // A 10⁹ N/m wall spring on 0.77 kg is a rate of 3.6·10⁴ s⁻¹: RK4 at 10 kHz would blow up.
        let mut p = params(1);
        p.carts[0].wall_spring_n_per_m = 1e9;
        assert!(matches!(p.validate(), Err(PlantError::TooStiff { cart: 0, .. })));
    }

    #[test]
    fn invalid_disturbances_name_their_field() {
        let d = Disturbances {
            pushes: vec![Push { cart: 2, start_s: 1.0, duration_s: 0.2, force_n: 4.0 }],
            ..Default::default()
        };
        assert_eq!(field_of(d.validate(2).unwrap_err()), "pushes[0].cart");
        assert_eq!(d.validate(3), Ok(()));

        let d = Disturbances {
            table: Some(TableShake {
                sines: vec![],
                noise_rms_m_s2: 0.5,
                noise_bandwidth_hz: 0.0,
                noise_highpass_hz: 0.0,
                seed: 1,
            }),
            ..Default::default()
        };
        assert_eq!(field_of(d.validate(1).unwrap_err()), "table.noise_bandwidth_hz");

        let d = Disturbances {
            random_pushes: Some(RandomPushes {
                cart: 0,
                mean_interval_s: 0.0,
                max_force_n: 5.0,
                duration_s: 0.2,
                seed: 1,
            }),
            ..Default::default()
        };
        assert_eq!(field_of(d.validate(1).unwrap_err()), "random_pushes.mean_interval_s");
    }
}
