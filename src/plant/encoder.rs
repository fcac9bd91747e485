//! The position encoder of cart 0 (spec §7): metres → integer counts, with optional
//! seeded noise.
//!
//! Rounding rule (shared with the DAC): round to nearest, ties towards +∞, i.e.
//! `floor(x + 0.5)`. Noise, when enabled, is added to the ideal count value *before*
//! rounding, as a jitter of the sensed position would be, so a cart sitting near a
//! half-count boundary flickers between the two neighbouring counts.

use super::PlantError;
use super::rng::Rng;

/// ECP 210 encoder: 16 000 counts per 7.06 cm ≈ 226 629 counts/m (4.41 µm per count).
pub const ECP210_COUNTS_PER_M: f64 = 16_000.0 / 0.0706;

/// A quantising (and optionally noisy) linear encoder.
#[derive(Debug, Clone)]
pub struct Encoder {
    /// Resolution [counts/m].
    pub counts_per_m: f64,
    /// RMS of the Gaussian noise added before rounding \[counts\] (0 for none).
    pub noise_counts_rms: f64,
    rng: Rng,
}

impl Default for Encoder {
    /// The ECP 210 resolution, noiseless.
    fn default() -> Self {
        Self::new(ECP210_COUNTS_PER_M, 0.0, 0)
    }
}

impl Encoder {
    /// An encoder whose noise stream is fixed by `seed`.
    pub fn new(counts_per_m: f64, noise_counts_rms: f64, seed: u64) -> Self {
        Self { counts_per_m, noise_counts_rms, rng: Rng::seed_from_u64(seed) }
    }

    /// Checks the fields, naming the first that is unusable.
    pub fn validate(&self) -> Result<(), PlantError> {
        if !(self.counts_per_m.is_finite() && self.counts_per_m > 0.0) {
            return Err(PlantError::Value {
                field: "counts_per_m".into(),
                reason: "must be finite and > 0",
                value: self.counts_per_m,
            });
        }
        if !(self.noise_counts_rms.is_finite() && self.noise_counts_rms >= 0.0) {
            return Err(PlantError::Value {
                field: "noise_counts_rms".into(),
                reason: "must be finite and ≥ 0",
                value: self.noise_counts_rms,
            });
        }
        Ok(())
    }

    /// Reading for a position \[m\]: `floor(position·counts_per_m + noise + 0.5)`. Draws from
    /// the noise stream only when `noise_counts_rms > 0`, so a noiseless encoder is a pure
    /// function. Saturates at the `i64` range; NaN reads 0.
    pub fn read(&mut self, position_m: f64) -> i64 {
        let mut counts = position_m * self.counts_per_m;
        if self.noise_counts_rms > 0.0 {
            counts += self.noise_counts_rms * self.rng.standard_normal();
        }
        (counts + 0.5).floor() as i64
    }

    /// Position \[m\] of a count value.
    pub fn counts_to_m(&self, counts: i64) -> f64 {
        counts as f64 / self.counts_per_m
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ecp210_resolution() {
        let e = Encoder::default();
        assert!((e.counts_per_m - 226_628.9).abs() < 0.1);
        assert!((e.counts_to_m(1) - 4.4125e-6).abs() < 1e-9);
        assert_eq!(e.validate(), Ok(()));
    }

    #[test]
    fn quantisation_at_multiples_and_half_counts() {
        // A power-of-two resolution makes k/counts_per_m exact, so the boundaries are exact.
        let mut e = Encoder::new(1024.0, 0.0, 0);
        let count = 1.0 / 1024.0;
        assert_eq!(e.read(0.0), 0);
        assert_eq!(e.read(-0.0), 0);
        assert_eq!(e.read(7.0 * count), 7);
        assert_eq!(e.read(-7.0 * count), -7);
        // Half-count boundaries: ties go up.
        assert_eq!(e.read(0.5 * count), 1);
        assert_eq!(e.read(-0.5 * count), 0);
        assert_eq!(e.read(6.5 * count), 7);
        assert_eq!(e.read(-6.5 * count), -6);
        // Just either side of a boundary.
        assert_eq!(e.read(6.4999 * count), 6);
        assert_eq!(e.read(-6.5001 * count), -7);
        assert_eq!(e.read(f64::NAN), 0);
        assert_eq!(e.counts_to_m(7), 7.0 * count);
    }

    #[test]
    fn round_trip_at_the_rig_resolution() {
        let mut e = Encoder::default();
        for k in [-100_000i64, -2266, -1, 0, 1, 2266, 4532, 100_000] {
            assert_eq!(e.read(e.counts_to_m(k)), k);
        }
        // 1 cm is 2266.29 counts.
        assert_eq!(e.read(0.01), 2266);
        let reading = e.read(0.01);
        let err = (e.counts_to_m(reading) - 0.01).abs();
        assert!(err <= 0.5 / e.counts_per_m);
    }

    #[test]
    fn noise_is_seeded_and_has_the_stated_rms() {
        let read_all = |seed| {
            let mut e = Encoder::new(1000.0, 2.0, seed);
            (0..20_000).map(|_| e.read(0.0)).collect::<Vec<_>>()
        };
        let a = read_all(5);
        assert_eq!(a, read_all(5));
        assert_ne!(a, read_all(6));
        // Rounding adds a uniform error of variance 1/12 count².
        let var = a.iter().map(|&c| (c * c) as f64).sum::<f64>() / a.len() as f64;
        let expected = 4.0 + 1.0 / 12.0;
        assert!((var / expected - 1.0).abs() < 0.05, "var {var}");
        assert!(Encoder::new(1000.0, -1.0, 0).validate().is_err());
    }
}
