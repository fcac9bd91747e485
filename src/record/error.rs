//! The one error type of the recording module: every failure names the file it concerns.

use std::path::PathBuf;

use thiserror::Error;

#[derive(Debug, Error)]
pub enum RecordError {
    /// A recording or export never overwrites a file.
    #[error("{path} already exists; refusing to overwrite it")]
    Exists { path: PathBuf },

    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },

    /// The mcap crate refused to write or parse a record.
    #[error("mcap: {0}")]
    Mcap(String),

    /// The writer thread panicked or could not be started; the recording may lack its
    /// last second and its summary.
    #[error("recorder thread: {0}")]
    Thread(String),

    /// Not an MCAP file at all (no leading magic).
    #[error("{path} is not an MCAP file (no MCAP magic at its start)")]
    NotMcap { path: PathBuf },

    /// A message that does not parse as its topic's JSON.
    #[error("{path}: a {topic} message at log time {log_time_ns} ns does not decode: {reason}")]
    Decode { path: PathBuf, topic: String, log_time_ns: u64, reason: String },

    /// A topic name that is not one of `types::topics`.
    #[error(
        "unknown topic {0:?} (known: /cart/sample, /cart/state, /sim/truth, /control/tick, /control/params, /events, /loop/stats)"
    )]
    UnknownTopic(String),

    /// A CSV export asked for something the recording cannot give.
    #[error("export to {path}: {reason}")]
    Export { path: PathBuf, reason: String },
}

impl RecordError {
    pub(crate) fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        RecordError::Io { path: path.into(), source }
    }

    pub(crate) fn mcap(e: mcap::McapError) -> Self {
        RecordError::Mcap(e.to_string())
    }
}
