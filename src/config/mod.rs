//! Configuration files: controller profiles (`profiles/*.toml`). Every error names the file,
//! the key and the reason.

pub mod check;
mod error;
pub mod profile;

pub use check::Checker;
pub use error::{ConfigError, MAX_CONFIG_BYTES, parse_toml, read_config};
pub use profile::{Profile, X_MAX_ABOVE_START_MIN_M, x_max_below_start};
