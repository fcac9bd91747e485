use std::path::PathBuf;

use serde::de::DeserializeOwned;
use thiserror::Error;

/// A configuration file that cannot be used.
#[derive(Debug, Error)]
pub enum ConfigError {
    #[error("{file}: cannot read: {source}")]
    Io {
        file: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{file}: `{key}`: {reason}")]
    Invalid { file: PathBuf, key: String, reason: String },
}

impl ConfigError {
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
    ConfigError::invalid(file, key, e.message().to_string())
}
