use std::path::PathBuf;

use serde::de::DeserializeOwned;
use thiserror::Error;

/// A configuration file that cannot be used.
#[derive(Debug, Error)]
pub enum ConfigError {
    /// The OS's reason is in the message, not chained as a source: printed once.
    #[error("{file}: cannot read: {cause}")]
    Io {
        /// The file that could not be read.
        file: PathBuf,
        /// The OS's error (not found, permission denied…).
        cause: std::io::Error,
    },
    /// The file was read but a value in it is refused: a bad key, type, range or syntax.
    #[error("{file}: `{key}`: {reason}")]
    Invalid {
        /// The file the value is in.
        file: PathBuf,
        /// The offending key (dotted, e.g. `model.mass`), or `line N`, `(file)`, `(top level)`.
        key: String,
        /// What is wrong with it, and the range or form wanted.
        reason: String,
    },
}

impl ConfigError {
    /// The `Invalid` error for `key` of `file`, with `reason`.
    pub fn invalid(file: impl Into<PathBuf>, key: impl Into<String>, reason: impl Into<String>) -> Self {
        ConfigError::Invalid { file: file.into(), key: key.into(), reason: reason.into() }
    }

    /// The offending key, for tests and the console.
    pub fn key(&self) -> Option<&str> {
        match self {
            ConfigError::Invalid { key, .. } => Some(key),
            ConfigError::Io { .. } => None,
        }
    }
}

/// The largest configuration file read \[bytes\]: a profile, rig or script is a few KiB; a
/// bigger file is a mistake (a recording given as a profile), refused before it is read.
pub const MAX_CONFIG_BYTES: u64 = 1 << 20;

/// Reads a configuration file as text: only a regular file (a FIFO or a device would block
/// the console for ever, a directory is a mistake), at most [`MAX_CONFIG_BYTES`], and UTF-8,
/// a bad byte named by its line and column.
pub fn read_config(path: &std::path::Path) -> Result<String, ConfigError> {
    let io = |cause| ConfigError::Io { file: path.to_path_buf(), cause };
    let meta = std::fs::metadata(path).map_err(io)?;
    if !meta.is_file() {
        let what = if meta.is_dir() { "a directory" } else { "not a regular file (a FIFO, a socket or a device)" };
        return Err(ConfigError::invalid(
            path,
            "(file)",
            format!("is {what}: refused, a configuration is a regular file"),
        ));
    }
    if meta.len() > MAX_CONFIG_BYTES {
        return Err(ConfigError::invalid(
            path,
            "(file)",
            format!("is {} bytes, more than any configuration ({MAX_CONFIG_BYTES} at most)", meta.len()),
        ));
    }
    let bytes = std::fs::read(path).map_err(io)?;
    String::from_utf8(bytes).map_err(|e| {
        let good = &e.as_bytes()[..e.utf8_error().valid_up_to()];
        let line = good.iter().filter(|b| **b == b'\n').count() + 1;
        let column = good.iter().rev().take_while(|b| **b != b'\n').count() + 1;
        ConfigError::invalid(
            path,
            format!("line {line}"),
            format!("is not valid UTF-8 (a bad byte at column {column})"),
        )
    })
}

/// Parses TOML into `T`, naming the key of any type error, unknown field or syntax error.
pub fn parse_toml<T: DeserializeOwned>(file: &std::path::Path, text: &str) -> Result<T, ConfigError> {
    let de = toml::Deserializer::parse(text).map_err(|e| syntax_error(file, text, &e))?;
    serde_path_to_error::deserialize(de).map_err(|e| {
        let path = e.path().to_string();
        let inner = e.into_inner();
        let message = inner.message().to_string();
        // serde reports a missing key against its parent table; name the key itself.
        let top = path == "." || path.is_empty();
        let key = match message.strip_prefix("missing field `").and_then(|rest| rest.split('`').next()) {
            Some(field) if top => field.to_string(),
            Some(field) => format!("{path}.{field}"),
            None if top => "(top level)".to_string(),
            None => path,
        };
        ConfigError::invalid(file, key, message)
    })
}

fn syntax_error(file: &std::path::Path, text: &str, e: &toml::de::Error) -> ConfigError {
    let line = e.span().map(|s| text.as_bytes()[..s.start.min(text.len())].iter().filter(|b| **b == b'\n').count() + 1);
    let key = match line {
        Some(l) => format!("line {l}"),
        None => "(syntax)".to_string(),
    };
    // toml says "duplicate key" without the key: it is the text its span covers.
    let message = e.message().trim().to_string();
    let named = e
        .span()
        .and_then(|s| text.get(s))
        .map(|k| k.trim().trim_matches('"'))
        .filter(|k| message.starts_with("duplicate key") && !k.is_empty() && !k.contains('\n'));
    match named {
        Some(k) => ConfigError::invalid(file, format!("{key}: {k}"), format!("duplicate key `{k}`")),
        None => ConfigError::invalid(file, key, message),
    }
}
