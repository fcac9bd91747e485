//! The actuator chain between the controller and the plant (spec §7–§8): the DAC
//! that turns a commanded force into integer counts, and the amplifier and motor that turn
//! counts back into the force on cart 0.
//!
//! Rounding rule (shared with the encoder): round to nearest, ties towards +∞, i.e.
//! `floor(x + 0.5)`. A non-finite command gives 0 counts (the safe output).

use super::PlantError;

/// DAC, amplifier and motor: force ↔ volts ↔ counts.
///
/// A `dac_bits`-bit bipolar DAC over `±v_max` has `2^(bits−1) / v_max` counts per volt
/// (16 bits over ±10 V: 3276.8 counts/V, 32 768 counts per 10 V) and codes
/// `−2^(bits−1) ..= 2^(bits−1) − 1`, so −10 V is representable but +10 V saturates one LSB
/// below.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DriveChain {
    /// Force per volt of DAC output [N/V] (amplifier, motor, pinion: ≈ 5.3–5.8 N/V).
    pub n_per_volt: f64,
    /// DAC resolution \[bits\], 1..=32.
    pub dac_bits: u32,
    /// DAC full scale \[V\].
    pub v_max: f64,
    /// Amplifier/motor force limit \[N\], applied after the DAC.
    pub force_limit_n: f64,
}

impl DriveChain {
    /// The prototype's actuator (spec §8): 16-bit ±10 V DAC, 5.5 N/V, and an
    /// amplifier limit at the DAC's full scale (55 N), above the controllers' |u| ≤ 50 N.
    pub fn ecp210() -> Self {
        Self { n_per_volt: 5.5, dac_bits: 16, v_max: 10.0, force_limit_n: 55.0 }
    }

    /// Checks that every field is usable, naming the first that is not.
    pub fn validate(&self) -> Result<(), PlantError> {
        if !(1..=32).contains(&self.dac_bits) {
            return Err(PlantError::DacBits(self.dac_bits));
        }
        for (field, value) in
            [("n_per_volt", self.n_per_volt), ("v_max", self.v_max), ("force_limit_n", self.force_limit_n)]
        {
            if !(value.is_finite() && value > 0.0) {
                return Err(PlantError::Value { field: field.into(), reason: "must be finite and > 0", value });
            }
        }
        Ok(())
    }

    /// `2^(bits−1)`, with `dac_bits` clamped to 1..=32 so that an invalid value cannot
    /// overflow.
    fn half_range(&self) -> i64 {
        1i64 << (self.dac_bits.clamp(1, 32) - 1)
    }

    /// DAC counts per volt.
    pub fn counts_per_volt(&self) -> f64 {
        self.half_range() as f64 / self.v_max
    }

    /// Force \[N\] → volts → DAC counts, rounded to nearest (ties up) and saturated to the
    /// DAC's code range.
    pub fn force_to_counts(&self, force_n: f64) -> i32 {
        let counts = (force_n / self.n_per_volt * self.counts_per_volt() + 0.5).floor();
        let half = self.half_range() as f64;
        // NaN survives clamp and `as` maps it to 0.
        counts.clamp(-half, half - 1.0) as i32
    }

    /// DAC counts → volts → force \[N\], clamped to the amplifier limit `±force_limit_n`.
    pub fn counts_to_force(&self, counts: i32) -> f64 {
        let force_n = counts as f64 / self.counts_per_volt() * self.n_per_volt;
        force_n.clamp(-self.force_limit_n, self.force_limit_n)
    }

    /// The force the plant actually receives for a commanded force: quantised, saturated.
    pub fn applied_force_n(&self, force_n: f64) -> f64 {
        self.counts_to_force(self.force_to_counts(force_n))
    }
}

/// One tick of compute delay: the counts computed at tick `k` reach the DAC at tick `k + 1`
/// (the real loop reads the encoder, solves, and writes the DAC at the next interrupt).
/// Starts at 0 counts (0 V).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct OneTickDelay {
    held: i32,
}

impl OneTickDelay {
    /// A delay holding 0 counts (0 V), so the first tick's output is 0 V.
    pub fn new() -> Self {
        Self::default()
    }

    /// Stores this tick's counts and returns the previous tick's.
    pub fn push(&mut self, counts: i32) -> i32 {
        std::mem::replace(&mut self.held, counts)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A unit-gain actuator so that forces are volts.
    fn volts() -> DriveChain {
        DriveChain { n_per_volt: 1.0, dac_bits: 16, v_max: 10.0, force_limit_n: 1e9 }
    }

    #[test]
    fn sixteen_bits_over_ten_volts() {
        let a = volts();
        assert_eq!(a.counts_per_volt(), 3276.8);
        assert_eq!(a.force_to_counts(0.0), 0);
        assert_eq!(a.force_to_counts(-0.0), 0);
        // −10 V is the lowest code; +10 V would be 32 768 and saturates to the highest.
        assert_eq!(a.force_to_counts(-10.0), -32768);
        assert_eq!(a.force_to_counts(10.0), 32767);
        assert_eq!(a.force_to_counts(25.0), 32767);
        assert_eq!(a.force_to_counts(-25.0), -32768);
        assert_eq!(a.force_to_counts(f64::INFINITY), 32767);
        assert_eq!(a.force_to_counts(f64::NEG_INFINITY), -32768);
        assert_eq!(a.force_to_counts(f64::NAN), 0);
        // One LSB is 1/3276.8 V = 2^−15 · 10 V.
        let lsb = 10.0 / 32768.0;
        assert_eq!(a.force_to_counts(lsb), 1);
        assert_eq!(a.force_to_counts(-lsb), -1);
        assert_eq!(a.force_to_counts(32767.0 * lsb), 32767);
        // Half an LSB: ties go up.
        assert_eq!(a.force_to_counts(0.5 * lsb), 1);
        assert_eq!(a.force_to_counts(-0.5 * lsb), 0);
        assert_eq!(a.force_to_counts(1.5 * lsb), 2);
        assert_eq!(a.force_to_counts(-1.5 * lsb), -1);
        assert_eq!(a.force_to_counts(0.49 * lsb), 0);
        assert_eq!(a.force_to_counts(-0.51 * lsb), -1);
    }

    #[test]
    fn counts_to_force_and_the_amplifier_limit() {
        let a = DriveChain::ecp210();
        assert_eq!(a.validate(), Ok(()));
        assert_eq!(a.counts_to_force(0), 0.0);
        assert_eq!(a.counts_to_force(-32768), -55.0);
        assert_eq!(a.counts_to_force(3277), 3277.0 / 3276.8 * 5.5);
        // 50 N is 9.0909 V, 29789.09 counts → 29789.
        assert_eq!(a.force_to_counts(50.0), 29789);
        assert!((a.applied_force_n(50.0) - 50.0).abs() <= 0.5 * 5.5 / 3276.8);
        let limited = DriveChain { force_limit_n: 20.0, ..a };
        assert_eq!(limited.counts_to_force(32767), 20.0);
        assert_eq!(limited.counts_to_force(-32768), -20.0);
        assert_eq!(limited.applied_force_n(10.0), a.applied_force_n(10.0));
    }

    #[test]
    fn other_resolutions() {
        let a = DriveChain { dac_bits: 12, ..volts() };
        assert_eq!(a.counts_per_volt(), 204.8);
        assert_eq!(a.force_to_counts(10.0), 2047);
        assert_eq!(a.force_to_counts(-10.0), -2048);
        let a = DriveChain { dac_bits: 32, ..volts() };
        assert_eq!(a.force_to_counts(10.0), i32::MAX);
        assert_eq!(a.force_to_counts(-10.0), i32::MIN);
        assert_eq!(DriveChain { dac_bits: 0, ..volts() }.validate(), Err(PlantError::DacBits(0)));
        assert_eq!(DriveChain { dac_bits: 33, ..volts() }.validate(), Err(PlantError::DacBits(33)));
        let bad = DriveChain { v_max: 0.0, ..volts() }.validate();
        assert!(matches!(bad, Err(PlantError::Value { field, .. }) if field == "v_max"));
    }

    #[test]
    fn one_tick_delay() {
        let mut d = OneTickDelay::new();
        assert_eq!(d.push(5), 0);
        assert_eq!(d.push(-7), 5);
        assert_eq!(d.push(9), -7);
    }
}
