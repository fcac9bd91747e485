//! Configuration files: controller profiles (`profiles/*.toml`). Every error names the file,
//! the key and the reason.

mod error;
pub mod profile;

pub use error::{ConfigError, parse_toml};
pub use profile::Profile;
