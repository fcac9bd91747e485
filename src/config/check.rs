//! The range checks a configuration file's values go through, shared by the rig and the
//! profile parsers: each names the file and the key, and says the range it wanted. The
//! plausibility ranges themselves are the callers' (rigs/README.md, profiles/README.md).

use std::path::Path;

use super::ConfigError;

/// Checks values read from `file`.
#[derive(Debug, Clone, Copy)]
pub struct Checker<'a> {
    /// The configuration file the values came from, named in every error.
    pub file: &'a Path,
}

impl<'a> Checker<'a> {
    /// A checker whose errors name `file`.
    pub fn new(file: &'a Path) -> Self {
        Checker { file }
    }

    /// The error naming `key` and `reason`.
    pub fn err(&self, key: &str, reason: String) -> ConfigError {
        ConfigError::invalid(self.file, key, reason)
    }

    /// A finite number above 0.
    pub fn positive(&self, key: &str, v: f64) -> Result<f64, ConfigError> {
        if v.is_finite() && v > 0.0 {
            Ok(v)
        } else {
            Err(self.err(key, format!("must be a finite number > 0, got {v}")))
        }
    }

    /// A positive number from `lo` to `hi` (both > 0; in the message in scientific notation,
    /// as rig scales are).
    pub fn between(&self, key: &str, v: f64, lo: f64, hi: f64, unit: &str) -> Result<f64, ConfigError> {
        let v = self.positive(key, v)?;
        if (lo..=hi).contains(&v) {
            Ok(v)
        } else {
            Err(self.err(key, format!("must be {lo:e} to {hi:e} {unit}, got {v:e}")))
        }
    }

    /// A finite number from `lo` to `hi`, of either sign.
    pub fn within(&self, key: &str, v: f64, lo: f64, hi: f64, unit: &str) -> Result<f64, ConfigError> {
        if v.is_finite() && (lo..=hi).contains(&v) {
            Ok(v)
        } else {
            Err(self.err(key, format!("must be a finite number from {lo} to {hi} {unit}, got {v}")))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_check_names_the_file_the_key_and_the_range() {
        let c = Checker::new(Path::new("r.toml"));
        assert_eq!(c.positive("a", 2.0).ok(), Some(2.0));
        assert_eq!(
            c.positive("a", f64::NAN).unwrap_err().to_string(),
            "r.toml: `a`: must be a finite number > 0, got NaN"
        );
        assert_eq!(
            c.between("b", 1e-300, 1e2, 1e9, "counts/m").unwrap_err().to_string(),
            "r.toml: `b`: must be 1e2 to 1e9 counts/m, got 1e-300"
        );
        assert_eq!(c.between("b", 1e3, 1e2, 1e9, "counts/m").ok(), Some(1e3));
        assert_eq!(c.within("c", -0.5, -1.0, 1.0, "m").ok(), Some(-0.5));
        assert_eq!(
            c.within("c", 2.0, -1.0, 1.0, "m").unwrap_err().to_string(),
            "r.toml: `c`: must be a finite number from -1 to 1 m, got 2"
        );
    }
}
