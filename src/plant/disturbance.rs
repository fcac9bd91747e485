//! Run-time state of the disturbances (spec §7): the table-acceleration generator
//! and the lazily drawn random-push schedule. Their parameters and their documentation live
//! in [`super::TableShake`] and [`super::RandomPushes`].

use std::f64::consts::TAU;

use super::rng::Rng;
use super::{RandomPushes, TableShake};

/// Table acceleration `a_b(t) = Σ sines(t) + n(t) − ℓ(t)` with `n` an exactly discretised
/// first-order low-passed white noise and `ℓ` its low-pass at the high-pass corner (0 without
/// one), both held over each substep.
#[derive(Debug, Clone)]
pub(super) struct TableState {
    shake: TableShake,
    rng: Rng,
    /// The noise sample held over the current substep [m/s²].
    noise_m_s2: f64,
    /// Its low-pass at `noise_highpass_hz`, subtracted from it [m/s²].
    noise_lowpass_m_s2: f64,
}

/// Coefficients of one substep of the table noise (see [`TableState::noise_step_coefficients`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct NoiseStep {
    /// `(a, σ√(1 − a²))` of the Ornstein–Uhlenbeck update.
    pub(super) ou: (f64, f64),
    /// `b = exp(−2π f_h h)` of the high-pass's low-pass (1: no high-pass).
    pub(super) highpass_b: f64,
}

impl TableState {
    pub(super) fn new(shake: TableShake) -> Self {
        let mut rng = Rng::seed_from_u64(shake.seed);
        // Start from the stationary law N(0, σ²) so the RMS is σ from t = 0, not only after
        // the filter has settled.
        let noise_m_s2 = if shake.noise_rms_m_s2 > 0.0 { shake.noise_rms_m_s2 * rng.standard_normal() } else { 0.0 };
        Self { shake, rng, noise_m_s2, noise_lowpass_m_s2: 0.0 }
    }

    /// `Σ a·sin(2π f t + φ)` plus the held (high-passed) noise sample.
    pub(super) fn accel_m_s2(&self, t: f64) -> f64 {
        let sines: f64 =
            self.shake.sines.iter().map(|s| s.amplitude_m_s2 * (TAU * s.freq_hz * t + s.phase_rad).sin()).sum();
        sines + (self.noise_m_s2 - self.noise_lowpass_m_s2)
    }

    /// Coefficients of the exact one-substep update for a substep `h_s`.
    pub(super) fn noise_step_coefficients(&self, h_s: f64) -> NoiseStep {
        let x = TAU * self.shake.noise_bandwidth_hz * h_s;
        let a = (-x).exp();
        // 1 − a² = −expm1(−2x), accurate even when a is close to 1.
        let b = self.shake.noise_rms_m_s2 * (-(-2.0 * x).exp_m1()).sqrt();
        NoiseStep { ou: (a, b), highpass_b: (-TAU * self.shake.noise_highpass_hz * h_s).exp() }
    }

    /// Moves the noise on by one substep with the coefficients of
    /// [`Self::noise_step_coefficients`].
    pub(super) fn step_noise(&mut self, c: NoiseStep) {
        if self.shake.noise_rms_m_s2 > 0.0 {
            if self.shake.noise_highpass_hz > 0.0 {
                let b = c.highpass_b;
                self.noise_lowpass_m_s2 = b * self.noise_lowpass_m_s2 + (1.0 - b) * self.noise_m_s2;
            }
            let (a, b) = c.ou;
            self.noise_m_s2 = a * self.noise_m_s2 + b * self.rng.standard_normal();
        }
    }
}

/// The random-push schedule, drawn in time order. Holds the pulse that started last and the
/// next start, which is all that is needed because a new pulse cuts the previous one short.
#[derive(Debug, Clone)]
pub(super) struct RandomPushState {
    pub(super) cart: usize,
    mean_interval_s: f64,
    max_force_n: f64,
    duration_s: f64,
    rng: Rng,
    current_start_s: f64,
    current_force_n: f64,
    next_start_s: f64,
    next_force_n: f64,
}

impl RandomPushState {
    pub(super) fn new(r: &RandomPushes) -> Self {
        let mut s = Self {
            cart: r.cart,
            mean_interval_s: r.mean_interval_s,
            max_force_n: r.max_force_n,
            duration_s: r.duration_s,
            rng: Rng::seed_from_u64(r.seed),
            current_start_s: f64::NEG_INFINITY,
            current_force_n: 0.0,
            next_start_s: 0.0,
            next_force_n: 0.0,
        };
        // The Poisson process starts at t = 0: the first pulse after one exponential wait.
        s.next_start_s = s.rng.exponential(s.mean_interval_s);
        s.next_force_n = s.max_force_n * s.rng.symmetric_unit();
        s
    }

    /// Force of the schedule at time `t` \[N\]. Times must not go backwards by more than the
    /// pulse currently running (the integrator only moves forward).
    pub(super) fn force_n(&mut self, t: f64) -> f64 {
        while t >= self.next_start_s {
            self.current_start_s = self.next_start_s;
            self.current_force_n = self.next_force_n;
            self.next_start_s += self.rng.exponential(self.mean_interval_s);
            self.next_force_n = self.max_force_n * self.rng.symmetric_unit();
        }
        let end_s = (self.current_start_s + self.duration_s).min(self.next_start_s);
        if self.current_start_s <= t && t < end_s { self.current_force_n } else { 0.0 }
    }

    /// Start and force of the pulse that started last.
    #[cfg(test)]
    pub(super) fn current(&self) -> (f64, f64) {
        (self.current_start_s, self.current_force_n)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::plant::Sine;

    #[test]
    fn noise_has_the_stated_rms_and_correlation() {
        let sigma = 0.7;
        let fc = 50.0;
        let mut t = TableState::new(TableShake {
            sines: vec![],
            noise_rms_m_s2: sigma,
            noise_bandwidth_hz: fc,
            noise_highpass_hz: 0.0,
            seed: 3,
        });
        let h = 1e-4;
        let coeffs = t.noise_step_coefficients(h);
        // Samples every 1 ms for 200 s; the correlation time 1/(2π f_c) ≈ 3 ms gives ~6·10⁴
        // independent samples, so the RMS is known to ≈ 0.3 %.
        let (mut s2, mut lag1, mut prev) = (0.0, 0.0, t.accel_m_s2(0.0));
        let n = 200_000;
        for _ in 0..n {
            for _ in 0..10 {
                t.step_noise(coeffs);
            }
            let x = t.accel_m_s2(0.0);
            s2 += x * x;
            lag1 += x * prev;
            prev = x;
        }
        let rms = (s2 / n as f64).sqrt();
        assert!((rms / sigma - 1.0).abs() < 0.02, "rms {rms}");
        // First-order low-pass: ρ(τ) = exp(−2π f_c τ), 0.730 at τ = 1 ms.
        let rho = lag1 / s2;
        let expected = (-TAU * fc * 1e-3).exp();
        assert!((rho - expected).abs() < 0.02, "ρ {rho} vs {expected}");
    }

    #[test]
    fn noise_statistics_do_not_depend_on_the_substep() {
        // The exact discretisation composes: two half steps are one full step in law.
        let t = TableState::new(TableShake {
            sines: vec![],
            noise_rms_m_s2: 1.0,
            noise_bandwidth_hz: 30.0,
            noise_highpass_hz: 0.0,
            seed: 1,
        });
        let (a1, b1) = t.noise_step_coefficients(2e-4).ou;
        let (a2, b2) = t.noise_step_coefficients(1e-4).ou;
        assert!((a2 * a2 - a1).abs() < 1e-15);
        assert!((a2 * a2 * b2 * b2 + b2 * b2 - b1 * b1).abs() < 1e-15);
        // Stationary variance b²/(1 − a²) = σ².
        assert!((b1 * b1 / (1.0 - a1 * a1) - 1.0).abs() < 1e-9);
    }

    #[test]
    fn sines_are_evaluated_exactly() {
        let t = TableState::new(TableShake {
            sines: vec![
                Sine { amplitude_m_s2: 2.0, freq_hz: 3.0, phase_rad: 0.0 },
                Sine { amplitude_m_s2: 0.5, freq_hz: 0.0, phase_rad: std::f64::consts::FRAC_PI_2 },
            ],
            noise_rms_m_s2: 0.0,
            noise_bandwidth_hz: 0.0,
            noise_highpass_hz: 0.0,
            seed: 0,
        });
        let time = 0.0123;
        let expected = 2.0 * (TAU * 3.0 * time).sin() + 0.5;
        assert_eq!(t.accel_m_s2(time), expected);
    }

    #[test]
    fn random_pushes_follow_the_schedule_law() {
        let mean = 0.5;
        let max = 4.0;
        let mut r = RandomPushState::new(&RandomPushes {
            cart: 1,
            mean_interval_s: mean,
            max_force_n: max,
            duration_s: 0.1,
            seed: 11,
        });
        let (mut starts, mut last_start, mut fsum, mut fmax) = (0usize, f64::NEG_INFINITY, 0.0, 0.0f64);
        let dt = 1e-3;
        let horizon = 2000.0;
        let mut active_s = 0.0;
        for k in 0..(horizon / dt) as usize {
            let t = k as f64 * dt;
            if r.force_n(t) != 0.0 {
                active_s += dt;
            }
            let (s, f) = r.current();
            if s != last_start {
                starts += 1;
                last_start = s;
                fsum += f;
                fmax = fmax.max(f.abs());
            }
        }
        // Poisson starts: about horizon/mean = 4000 of them, σ ≈ 1.6 %; allow 3σ.
        let rate = starts as f64 / horizon;
        assert!((rate * mean - 1.0).abs() < 0.05, "rate {rate}");
        // Forces uniform in ±max: bounded, mean ≈ 0.
        assert!(fmax <= max && fmax > 0.95 * max);
        assert!((fsum / starts as f64).abs() < 0.1 * max);
        // Duty cycle with cut-short pulses: E[min(d, T)]/mean = 1 − exp(−d/mean) ≈ 0.181.
        let duty = active_s / horizon;
        let expected = 1.0 - (-0.1f64 / mean).exp();
        assert!((duty - expected).abs() < 0.01, "duty {duty} vs {expected}");
    }
}
