//! Failsafe braking (protocol 1.1, rigs/README.md "Failsafe braking"): the Failsafe a console
//! sends, worked out from the rig's `[failsafe]` in SI, and the braking law a bridge runs after
//! a trip, on its own encoder and DAC ([`Braking`], used by the emulator).
//!
//! A zero command is not a brake: a loaded cart at 0 V coasts until friction stops it (112 mm
//! once against x_max = 10 mm). The bridge brakes with a damper `u = −b·ẋ1` whose velocity is a
//! one-period difference of its own counts, so the cart stops whether or not the console is
//! still there.

use super::protocol::FailsafeMsg;
use crate::rig::FailsafeSpec;
use crate::rig::convert::Conversions;

/// Why a rig's failsafe cannot be sent as it stands.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FailsafeError {
    /// b·T/m̃ ≥ 1: the one-period difference makes the damper ring, then go unstable at 2.
    #[error(
        "failsafe.brake_gain_n_s_per_m = {b} N·s/m gives b·T/m̃ = {ratio:.2} at {rate_hz} Hz with the profile's nominal mass {mass_kg} kg: must be below 1 (the braking would ring or diverge); use at most {limit:.0}"
    )]
    Unstable {
        /// The braking gain b, the rig's `brake_gain_n_s_per_m` or its default \[N·s/m\].
        b: f64,
        /// b·T/m̃, with T the bridge's sampling period and m̃ the nominal mass.
        ratio: f64,
        /// The bridge's sampling rate 1/T \[Hz\].
        rate_hz: u32,
        /// The profile's nominal mass m̃ \[kg\].
        mass_kg: f64,
        /// The gain at which b·T/m̃ reaches 1, m̃/T \[N·s/m\]: b must stay below it.
        limit: f64,
    },
    /// A field that does not fit the wire (a gain below one Q16.16 step or beyond i32).
    #[error("failsafe: {0}")]
    Range(String),
}

/// The braking gain a rig gets when its file names none: half the stability limit's half,
/// b = 0.5·m̃/T (no ringing; rigs/README.md, "Choosing b").
pub fn default_brake_gain(mass_kg: f64, rate_hz: u32) -> f64 {
    0.5 * mass_kg * f64::from(rate_hz)
}

/// The Failsafe message for `spec`, in the bridge's units: the gain in DAC codes per count/s
/// (Q16.16, with the encoder's sign so that the code opposes the motion), the force limit as a
/// DAC code, the stop speed in counts/s, the time limit in µs. `mass_kg` is the profile's
/// nominal mass and `rate_hz` the bridge's rate.
pub fn failsafe_msg(
    spec: &FailsafeSpec,
    conv: &Conversions,
    rate_hz: u32,
    mass_kg: f64,
) -> Result<FailsafeMsg, FailsafeError> {
    let b = spec.brake_gain_n_s_per_m.unwrap_or_else(|| default_brake_gain(mass_kg, rate_hz));
    let ratio = b / (f64::from(rate_hz) * mass_kg);
    if ratio.is_nan() || ratio >= 1.0 {
        let limit = mass_kg * f64::from(rate_hz);
        return Err(FailsafeError::Unstable { b, ratio, rate_hz, mass_kg, limit });
    }
    // Force [N] per DAC code; counts → m of channel 0 (the driven cart) with its sign.
    let codes_per_n = conv.dac_counts_per_volt() / conv.n_per_volt;
    let counts_per_m = conv.counts_per_m[0];
    let gain = b * codes_per_n * conv.sign[0] / counts_per_m * 65536.0;
    let gain_q16 = gain.round();
    if gain_q16 == 0.0 || gain_q16.abs() > f64::from(i32::MAX) {
        return Err(FailsafeError::Range(format!(
            "a gain of {gain:.3e} DAC codes per count/s × 65536 does not fit Q16.16 (b = {b} N·s/m)"
        )));
    }
    let limit = conv.force_to_dac(spec.brake_force_n).unsigned_abs().max(1);
    let v_stop = (spec.v_stop_m_per_s * counts_per_m).round().max(0.0);
    let max_us = (spec.brake_max_s * 1e6).round();
    Ok(FailsafeMsg {
        brake_gain_q16: gain_q16 as i32,
        brake_limit_dac: limit,
        v_stop_counts_per_s: v_stop.min(f64::from(u32::MAX)) as u32,
        brake_max_us: max_us.clamp(1.0, f64::from(u32::MAX)) as u32,
    })
}

/// The bridge's braking law, step by step on its own integers (rigs/README.md, "Failsafe
/// braking"): `v = (c − c₋₁) · rate`, end once |v| ≤ v_stop or after `brake_max_us`, else
/// `dac = −(gain · v) / 65536` truncated toward zero and clipped.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Braking {
    cfg: FailsafeMsg,
    sample_rate_hz: u32,
    /// Bridge time at which this episode began \[µs\].
    began_us: u64,
    code: i32,
}

impl Braking {
    /// Starts an episode at `now_us`, from the last two latched counts of channel 0.
    pub fn start(cfg: FailsafeMsg, sample_rate_hz: u32, now_us: u64, counts: i32, previous: i32) -> Option<Self> {
        let mut b = Self { cfg, sample_rate_hz, began_us: now_us, code: 0 };
        b.step(now_us, counts, previous).then_some(b)
    }

    /// One sampling instant: returns whether braking goes on (its code in [`Braking::code`]).
    pub fn step(&mut self, now_us: u64, counts: i32, previous: i32) -> bool {
        let v = (i64::from(counts) - i64::from(previous)) * i64::from(self.sample_rate_hz);
        if v.unsigned_abs() <= u64::from(self.cfg.v_stop_counts_per_s)
            || now_us.saturating_sub(self.began_us) >= u64::from(self.cfg.brake_max_us)
        {
            self.code = 0;
            return false;
        }
        let raw = -(i64::from(self.cfg.brake_gain_q16) * v) / 65536;
        let lim = i64::from(self.cfg.brake_limit_dac);
        self.code = raw.clamp(-lim, lim) as i32;
        true
    }

    /// The DAC code while braking.
    pub fn code(&self) -> i32 {
        self.code
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn conv(sign: f64) -> Conversions {
        Conversions {
            channels: 1,
            counts_per_m: [226_628.9, 1.0, 1.0],
            sign: [sign, 1.0, 1.0],
            dac_bits: 16,
            dac_full_scale_v: 10.0,
            n_per_volt: 5.5,
            force_limit_n: 50.0,
        }
    }

    fn spec(b: Option<f64>) -> FailsafeSpec {
        FailsafeSpec {
            brake_gain_n_s_per_m: b,
            brake_force_n: 50.0,
            v_stop_m_per_s: 0.005,
            brake_max_s: 0.5,
            required: true,
        }
    }

    #[test]
    fn the_message_in_bridge_units_gives_back_the_damper_in_si() {
        let c = conv(1.0);
        let m = failsafe_msg(&spec(Some(385.0)), &c, 1000, 0.77).expect("valid");
        // A cart at +0.1 m/s: v in counts/s, and the code the bridge computes, as a force.
        let v_counts = 0.1 * c.counts_per_m[0];
        let code = -(f64::from(m.brake_gain_q16) * v_counts) / 65536.0;
        let force = c.dac_to_force(code.round() as i32);
        assert!((force - (-38.5)).abs() < 0.01, "{force} N, expected −b·v = −38.5 N");
        assert_eq!(m.brake_limit_dac, c.force_to_dac(50.0) as u32);
        assert_eq!(m.v_stop_counts_per_s, 1133);
        assert_eq!(m.brake_max_us, 500_000);
        // An encoder counting against +x flips the gain: the code still opposes the motion.
        let flipped = failsafe_msg(&spec(Some(385.0)), &conv(-1.0), 1000, 0.77).expect("valid");
        assert_eq!(flipped.brake_gain_q16, -m.brake_gain_q16);
    }

    #[test]
    fn the_default_gain_is_half_the_no_ringing_limit_and_an_unstable_one_is_refused() {
        let c = conv(1.0);
        let d = failsafe_msg(&spec(None), &c, 1000, 0.77).expect("default");
        let explicit = failsafe_msg(&spec(Some(385.0)), &c, 1000, 0.77).expect("385");
        assert_eq!(d, explicit);
        let e = failsafe_msg(&spec(Some(500.0)), &c, 100, 0.77).expect_err("b·T/m = 6.5");
        assert!(e.to_string().contains("b·T/m̃ = 6.49") && e.to_string().contains("at most 77"), "{e}");
    }

    #[test]
    fn braking_opposes_the_motion_clips_and_ends_slow_or_late() {
        let cfg =
            FailsafeMsg { brake_gain_q16: 8192, brake_limit_dac: 500, v_stop_counts_per_s: 2000, brake_max_us: 10_000 };
        // 1 count a period at 1 kHz is 1000 counts/s, below v_stop: nothing to brake.
        assert!(Braking::start(cfg, 1000, 0, 10, 9).is_none());
        // 3 counts a period: −(8192 · 3000) / 65536 = −375 codes, against the motion.
        let mut b = Braking::start(cfg, 1000, 0, 13, 10).expect("moving");
        assert_eq!(b.code(), -375);
        // Backwards and faster: +, clipped to the limit.
        assert!(b.step(1000, 0, 10));
        assert_eq!(b.code(), 500);
        // Truncated toward zero: at 100 Hz, 21 counts a period is 2100 counts/s → −262.5 → −262.
        let mut slow = Braking::start(cfg, 100, 0, 21, 0).expect("2100 counts/s");
        assert_eq!(slow.code(), -262);
        // Ends below v_stop, and at brake_max_us whatever the speed.
        assert!(!slow.step(10_000, 21, 21));
        assert_eq!(slow.code(), 0);
        let mut late = Braking::start(cfg, 1000, 0, 13, 10).expect("moving");
        assert!(late.step(9_999, 16, 13));
        assert!(!late.step(10_000, 19, 16), "brake_max_us passed");
    }
}
