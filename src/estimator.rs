//! State estimation from encoder counts — the same code on the rig and in the simulator.
//!
//! Position is the count times the rig's scale. Velocity is the backward difference of the
//! position through a first-order low-pass (spec §8's prototype: 200 Hz):
//! `v_k = v_{k−1} + α (Δx/Δt − v_{k−1})` with `α = 1 − exp(−2π f_c Δt)`, the exact
//! discretisation of the continuous filter for a held input. The raw difference of a
//! quantised position is ±1 count/Δt of noise (4.4 mm/s at 1 kHz); the filter trades that
//! for a lag of about `1/(2π f_c)` (0.8 ms). An α-β filter would also estimate acceleration,
//! which nothing here needs.

use crate::rig::convert::{Conversions, MAX_CHANNELS};

/// Per-channel position and filtered velocity.
#[derive(Debug, Clone)]
pub struct Estimator {
    conv: Conversions,
    cutoff_hz: f64,
    x: [f64; MAX_CHANNELS],
    v: [f64; MAX_CHANNELS],
    primed: bool,
}

/// Estimated state of every channel.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct CartEstimate {
    /// Position per channel: the signed count over `counts_per_m` \[m\] (0 for channels not in use).
    pub x_m: [f64; MAX_CHANNELS],
    /// Low-passed backward-difference velocity per channel \[m/s\] (0 until a second sample).
    pub v_m_s: [f64; MAX_CHANNELS],
}

impl Estimator {
    /// An estimator for the rig's scales `conv`, its velocity low-pass cut off at `f_c` \[Hz\]
    /// (`estimator.velocity_cutoff_hz`).
    pub fn new(conv: Conversions, velocity_cutoff_hz: f64) -> Self {
        Self { conv, cutoff_hz: velocity_cutoff_hz, x: [0.0; MAX_CHANNELS], v: [0.0; MAX_CHANNELS], primed: false }
    }

    /// Forgets the history (after a reset or a link outage).
    pub fn reset(&mut self) {
        self.primed = false;
        self.v = [0.0; MAX_CHANNELS];
    }

    /// Folds in one sample of counts taken `dt_s` after the previous one.
    pub fn update(&mut self, counts: &[i32], dt_s: f64) -> CartEstimate {
        let alpha = if dt_s > 0.0 { 1.0 - (-2.0 * std::f64::consts::PI * self.cutoff_hz * dt_s).exp() } else { 0.0 };
        for ch in 0..self.conv.channels.min(counts.len()) {
            let x = self.conv.counts_to_m(ch, counts[ch]);
            if self.primed && dt_s > 0.0 {
                let raw = (x - self.x[ch]) / dt_s;
                self.v[ch] += alpha * (raw - self.v[ch]);
            }
            self.x[ch] = x;
        }
        self.primed = true;
        CartEstimate { x_m: self.x, v_m_s: self.v }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn conv() -> Conversions {
        Conversions {
            channels: 1,
            counts_per_m: [16_000.0 / 0.0706; MAX_CHANNELS],
            sign: [1.0; MAX_CHANNELS],
            dac_bits: 16,
            dac_full_scale_v: 10.0,
            n_per_volt: 5.5,
            force_limit_n: 50.0,
        }
    }

    #[test]
    fn velocity_error_is_bounded_on_a_known_trajectory() {
        // x = A sin(ωt), 5 mm at 2 Hz, sampled at 1 kHz through the real quantisation.
        let c = conv();
        let mut est = Estimator::new(c, 200.0);
        let (a, w, dt) = (0.005, 2.0 * std::f64::consts::PI * 2.0, 1e-3);
        let mut worst: f64 = 0.0;
        for k in 0..3000 {
            let t = k as f64 * dt;
            let e = est.update(&[c.m_to_counts(0, a * (w * t).sin())], dt);
            if k > 50 {
                // exact velocity, compared with the filter's lag (~1/(2π·200) s) accounted for
                let v = a * w * (w * t).cos();
                worst = worst.max((e.v_m_s[0] - v).abs());
            }
            assert!((e.x_m[0] - a * (w * t).sin()).abs() <= 0.5 / c.counts_per_m[0] + 1e-15);
        }
        // peak speed 63 mm/s: lag error ≈ a ω² (τ + Δt/2) ≈ 0.9 mm/s, quantisation ≈ 1.6 mm/s
        assert!(worst < 4e-3, "velocity error {worst} m/s");
        assert!(worst > 1e-5, "an estimate that matches exactly means the test is not measuring");
    }

    #[test]
    fn constant_speed_converges_and_rest_reads_zero() {
        let c = conv();
        let mut est = Estimator::new(c, 200.0);
        let mut e = CartEstimate::default();
        for k in 0..500 {
            e = est.update(&[c.m_to_counts(0, 0.1 * k as f64 * 1e-3)], 1e-3);
        }
        assert!((e.v_m_s[0] - 0.1).abs() < 2e-3, "{}", e.v_m_s[0]);
        for _ in 0..500 {
            e = est.update(&[1234], 1e-3);
        }
        assert!(e.v_m_s[0].abs() < 1e-9);
    }
}
