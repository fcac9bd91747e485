//! Every unit conversion between the rig's integers and SI, in one place (console side):
//! encoder counts ↔ metres per channel, force ↔ DAC counts.

use serde::Serialize;

/// Most encoder channels a rig carries (one per cart): the vocabulary's, where the sample
/// that carries them is defined.
pub use crate::vocab::MAX_CHANNELS;

/// The console's view of the rig's scales, from the rig file.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Conversions {
    /// Encoder channels in use.
    pub channels: usize,
    /// Counts per metre of travel, per channel.
    pub counts_per_m: [f64; MAX_CHANNELS],
    /// +1 or −1 per channel: the sign that makes positive counts mean "away from the motor".
    pub sign: [f64; MAX_CHANNELS],
    /// DAC resolution \[bits\]; codes span `[−2^(bits−1), 2^(bits−1) − 1]`.
    pub dac_bits: u32,
    /// DAC full scale \[V\].
    pub dac_full_scale_v: f64,
    /// Motor force per volt at the DAC output [N/V].
    pub n_per_volt: f64,
    /// Largest force the console ever commands \[N\] (amplifier/motor limit).
    pub force_limit_n: f64,
}

impl Conversions {
    /// DAC codes per volt (16 bit, ±10 V: 3276.8).
    pub fn dac_counts_per_volt(&self) -> f64 {
        (1u64 << (self.dac_bits - 1)) as f64 / self.dac_full_scale_v
    }
    /// The lowest DAC code, `−2^(bits−1)` (full scale negative).
    pub fn dac_min(&self) -> i32 {
        (-(1i64 << (self.dac_bits - 1))) as i32
    }
    /// The highest DAC code, `2^(bits−1) − 1` (full scale positive).
    pub fn dac_max(&self) -> i32 {
        ((1i64 << (self.dac_bits - 1)) - 1) as i32
    }

    /// Encoder counts of channel `ch` → position \[m\].
    pub fn counts_to_m(&self, ch: usize, counts: i32) -> f64 {
        self.sign[ch] * counts as f64 / self.counts_per_m[ch]
    }

    /// Position \[m\] → the nearest encoder count of channel `ch`.
    pub fn m_to_counts(&self, ch: usize, x_m: f64) -> i32 {
        (self.sign[ch] * x_m * self.counts_per_m[ch]).round() as i32
    }

    /// Force \[N\] → DAC code: limited to ±`force_limit_n`, rounded to the nearest code and
    /// saturated to the DAC range. A non-finite force gives code 0 (no drive).
    pub fn force_to_dac(&self, force_n: f64) -> i32 {
        self.force_to_dac_toward(force_n, 0)
    }

    /// [`Conversions::force_to_dac`], rounded towards `direction` (−1: the next lower code,
    /// +1: the next higher, 0: the nearest). With a barrier row active the controller's
    /// force sits exactly on the robust condition; rounding to the nearest code would miss
    /// it by up to half an LSB, so the engine rounds towards the braking side (spec §5).
    pub fn force_to_dac_toward(&self, force_n: f64, direction: i8) -> i32 {
        if !force_n.is_finite() {
            return 0;
        }
        let f = force_n.clamp(-self.force_limit_n, self.force_limit_n);
        let exact = f / self.n_per_volt * self.dac_counts_per_volt();
        // A code already on the grid (to round-off) stays where it is.
        let near = exact.round();
        let code = match direction {
            d if d < 0 && exact < near - 1e-9 => near - 1.0,
            d if d > 0 && exact > near + 1e-9 => near + 1.0,
            _ => near,
        };
        let code = code.clamp(self.dac_min() as f64, self.dac_max() as f64) as i32;
        // Rounding away from zero may step one code past the force limit (−50 N is code
        // −29789.09: down is −29790, −50.0015 N); such a code steps back inside.
        if self.dac_to_force(code).abs() > self.force_limit_n * (1.0 + 1e-12) { code - code.signum() } else { code }
    }

    /// DAC code → the force it asks of the motor \[N\].
    pub fn dac_to_force(&self, code: i32) -> f64 {
        code as f64 / self.dac_counts_per_volt() * self.n_per_volt
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ecp210() -> Conversions {
        Conversions {
            channels: 2,
            counts_per_m: [16_000.0 / 0.0706, 16_000.0 / 0.0706, 1.0],
            sign: [1.0, -1.0, 1.0],
            dac_bits: 16,
            dac_full_scale_v: 10.0,
            n_per_volt: 5.5,
            force_limit_n: 50.0,
        }
    }

    #[test]
    fn rounding_toward_safety_never_overshoots_the_force() {
        let c = ecp210();
        let lsb = c.dac_to_force(1);
        for k in 0..1000 {
            let f = -40.0 + 0.0813 * k as f64;
            let down = c.force_to_dac_toward(f, -1);
            let up = c.force_to_dac_toward(f, 1);
            assert!(c.dac_to_force(down) <= f + 1e-12 && f - c.dac_to_force(down) < lsb, "{f}: {down}");
            assert!(c.dac_to_force(up) >= f - 1e-12 && c.dac_to_force(up) - f < lsb, "{f}: {up}");
            assert!((c.force_to_dac_toward(f, 0) - c.force_to_dac(f)).abs() == 0);
        }
        // A force already on a code stays on it whichever way.
        assert_eq!(c.force_to_dac_toward(c.dac_to_force(123), -1), 123);
        assert_eq!(c.force_to_dac_toward(c.dac_to_force(123), 1), 123);
    }

    #[test]
    fn full_braking_rounds_to_the_last_code_inside_the_force_limit() {
        // The finding: the fallback's −50 N rounded down to code −29790, −50.0015 N, one code
        // past the clamp. Now the last code inside it, and the same at +50 N rounded up.
        let c = ecp210();
        let down = c.force_to_dac_toward(-c.force_limit_n, -1);
        let up = c.force_to_dac_toward(c.force_limit_n, 1);
        assert_eq!((down, up), (-29789, 29789));
        assert!(c.dac_to_force(down) >= -c.force_limit_n && c.dac_to_force(down - 1) < -c.force_limit_n);
        assert!(c.dac_to_force(up) <= c.force_limit_n);
        assert_eq!(c.force_to_dac_toward(-1e9, -1), -29789);
    }

    #[test]
    fn counts_and_metres_round_trip_both_ways() {
        let c = ecp210();
        for counts in [-40_000, -1, 0, 1, 2266, 16_000, 40_000] {
            for ch in 0..2 {
                assert_eq!(c.m_to_counts(ch, c.counts_to_m(ch, counts)), counts);
            }
        }
        // 16 000 counts per 7.06 cm, and channel 1 counts the other way.
        assert!((c.counts_to_m(0, 16_000) - 0.0706).abs() < 1e-15);
        assert!((c.counts_to_m(1, 16_000) + 0.0706).abs() < 1e-15);
        for x in [-0.02, -4.41e-6, 0.0, 0.01, 0.0249] {
            let back = c.counts_to_m(0, c.m_to_counts(0, x));
            assert!((back - x).abs() <= 0.5 / c.counts_per_m[0] + 1e-18, "{x} → {back}");
        }
    }

    #[test]
    fn force_and_dac_round_trip_both_ways() {
        let c = ecp210();
        assert!((c.dac_counts_per_volt() - 3276.8).abs() < 1e-12);
        for code in [-20_000, -1, 0, 1, 1000, 29_789] {
            assert_eq!(c.force_to_dac(c.dac_to_force(code)), code);
        }
        for f in [-49.9, -1.0, 0.0, 0.0008, 12.345, 49.99] {
            let back = c.dac_to_force(c.force_to_dac(f));
            assert!((back - f).abs() <= 0.5 * c.n_per_volt / c.dac_counts_per_volt() + 1e-12, "{f} → {back}");
        }
        // limited at ±50 N (= 9.09 V, code ±29 789), not at the DAC's ±10 V
        assert_eq!(c.force_to_dac(80.0), c.force_to_dac(50.0));
        assert_eq!(c.force_to_dac(50.0), 29_789);
        assert_eq!(c.force_to_dac(-80.0), -29_789);
        assert_eq!(c.force_to_dac(f64::NAN), 0);
        let wide = Conversions { force_limit_n: 1e9, ..c };
        assert_eq!(wide.force_to_dac(1e6), 32_767);
        assert_eq!(wide.force_to_dac(-1e6), -32_768);
    }
}
