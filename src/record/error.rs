//! The errors of the recording module. [`RecordError`] is the one that leaves it: every
//! failure names the file it concerns. The others say what went wrong with one message,
//! one summary or one row, and are kept, typed, inside it.
//!
//! A typed error whose text is part of its parent's message is held in a `cause` field,
//! not as the `source`: the CLI prints the chain with `{:#}`, which would repeat it.

use std::fmt;
use std::path::PathBuf;

use thiserror::Error;

/// An error of recording, reading, `info` or export, naming the file it concerns.
#[derive(Debug, Error)]
pub enum RecordError {
    /// A recording or export never overwrites a file.
    #[error("{path} already exists; refusing to overwrite it")]
    Exists {
        /// The file that already exists, left as it was.
        path: PathBuf,
    },

    /// Any other failure of an output file (`crate::output::OutputError`): an export interrupted
    /// by a shutdown signal, its file discarded.
    #[error(transparent)]
    Output(crate::output::OutputError),
    /// Opening, reading, mapping or writing a file failed.
    #[error("{path}: {source}")]
    Io {
        /// The file concerned.
        path: PathBuf,
        /// The operating system's error.
        #[source]
        source: std::io::Error,
    },

    /// The mcap crate refused to write or parse a record.
    #[error("mcap: {0}")]
    Mcap(mcap::McapError),

    /// Something written into the file (a message, a schema, a digest) is not JSON.
    #[error("mcap: {what}: {cause}")]
    Serialise {
        /// What was being serialised.
        what: Serialised,
        /// serde_json's error.
        cause: serde_json::Error,
    },

    /// The writer thread panicked or could not be started; the recording may lack its
    /// last second and its summary.
    #[error("recorder thread: {0}")]
    Thread(String),

    /// Not an MCAP file at all (no leading magic).
    #[error("{path} is not an MCAP file (no MCAP magic at its start)")]
    NotMcap {
        /// The file read.
        path: PathBuf,
    },

    /// A message that does not parse as its topic's JSON.
    #[error("{path}: a {topic} message at log time {log_time_ns} ns does not decode: {cause}")]
    Decode {
        /// The recording read.
        path: PathBuf,
        /// The message's topic, e.g. `/control/tick`.
        topic: &'static str,
        /// The message's MCAP log time \[ns\].
        log_time_ns: u64,
        /// Why it does not decode.
        cause: MessageError,
    },

    /// A topic name that is not one of `types::topics`.
    #[error(
        "unknown topic {0:?} (known: /cart/sample, /cart/state, /sim/truth, /control/tick, /control/params, /events, /loop/stats)"
    )]
    UnknownTopic(String),

    /// A CSV export asked for something the recording cannot give.
    #[error("export to {path}: {reason}")]
    Export {
        /// The export's output: the merged CSV, or the per-topic CSV being written.
        path: PathBuf,
        /// What the recording cannot give, for a human.
        reason: String,
    },

    /// A message that does not flatten into CSV cells.
    #[error("export to {path}: {cause}")]
    Flatten {
        /// The CSV file being written (the recording's path when reading a topic's columns failed).
        path: PathBuf,
        /// The value that does not flatten, and why.
        cause: FlattenError,
    },
}

impl RecordError {
    /// An output's error in this module's terms (an existing file is [`RecordError::Exists`]).
    pub(crate) fn from_output(e: crate::output::OutputError) -> Self {
        match e {
            crate::output::OutputError::Exists { path } => RecordError::Exists { path },
            crate::output::OutputError::Io { path, source } => RecordError::Io { path, source },
            other => RecordError::Output(other),
        }
    }

    pub(crate) fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        RecordError::Io { path: path.into(), source }
    }

    pub(crate) fn mcap(e: mcap::McapError) -> Self {
        RecordError::Mcap(e)
    }
}

/// What [`RecordError::Serialise`] failed to serialise.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Serialised {
    /// A message of this topic (its name).
    Message(&'static str),
    /// The schema of this topic (its name).
    Schema(&'static str),
    /// The tick digest of a flush (metadata record `cartlab.digest`).
    Digest,
    /// The drawing preview of a flush (metadata record `cartlab.preview`).
    Preview,
}

impl fmt::Display for Serialised {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Serialised::Message(t) => write!(f, "{t} message does not serialise"),
            Serialised::Schema(t) => write!(f, "schema of {t}"),
            Serialised::Digest => f.write_str("the tick digest does not serialise"),
            Serialised::Preview => f.write_str("the drawing preview does not serialise"),
        }
    }
}

/// These bytes are not this topic's message.
#[derive(Debug, Error)]
pub enum MessageError {
    /// Not the topic's JSON.
    #[error(transparent)]
    Json(#[from] serde_json::Error),
    /// A message record too short to hold its channel, sequence and times.
    #[error("a message record shorter than its header")]
    ShortRecord,
}

/// The summary section of a file, or a record in it, does not check out.
#[derive(Debug, Error)]
pub enum SummaryError {
    /// mcap's reader refused it: a bad CRC, a record cut short or unparseable.
    #[error(transparent)]
    Mcap(#[from] mcap::McapError),
    /// The summary section ends without a footer record.
    #[error("no footer")]
    NoFooter,
    /// A record whose string or map lengths run past its end (refused before parsing).
    #[error("a record (opcode 0x{opcode:02x}) whose lengths run past its end")]
    Lengths {
        /// The record's MCAP opcode.
        opcode: u8,
    },
}

/// A value that does not flatten into CSV cells ("`x_m`: cannot flatten a map into CSV").
#[derive(Debug, Error)]
#[error("{0}")]
pub struct FlattenError(pub(crate) String);

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn messages_keep_their_text_and_the_chain_does_not_repeat_it() {
        let json = serde_json::from_slice::<u64>(b"x").unwrap_err();
        let text = json.to_string();
        let e = RecordError::Decode {
            path: "r.mcap".into(),
            topic: "/control/tick",
            log_time_ns: 7,
            cause: MessageError::from(json),
        };
        let want = format!("r.mcap: a /control/tick message at log time 7 ns does not decode: {text}");
        assert_eq!(e.to_string(), want);
        assert_eq!(format!("{:#}", anyhow::Error::from(e)), want);
        assert_eq!(SummaryError::NoFooter.to_string(), "no footer");
        assert_eq!(Serialised::Message("/control/tick").to_string(), "/control/tick message does not serialise");
        assert_eq!(Serialised::Schema("/events").to_string(), "schema of /events");
    }
}
