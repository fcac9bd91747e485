//! Recording sessions to MCAP and reading them back: the writer tap (its own thread, never
//! blocking the loop), the reader with recovery of truncated files, `info` and CSV export.
//!
//! - [`types`]: the data the engine hands the recorder and the message of every topic;
//! - [`topic`]: the topic set, schemas, and a tick → its per-topic messages;
//! - [`writer`]: [`Recorder`] and [`RecorderTap`];
//! - [`reader`]: [`read_recording`], complete or truncated;
//! - [`file`](mod@file): [`RecordingFile`], one index read in several passes or streamed;
//! - [`digest`]: the per-flush tick digests the writer adds for a fast `info`;
//! - [`preview`]: the per-flush min/max buckets the writer adds for a fast `plot`;
//! - [`info`](mod@info): the summary `cartlab info` prints;
//! - [`export`]: CSV per topic, or merged at tick rate.

mod chunk;
pub mod digest;
pub mod error;
pub mod export;
pub mod file;
mod filter;
mod flatten;
pub mod info;
mod mmap;
pub mod preview;
pub mod reader;
mod recovery;
pub mod schema;
pub mod topic;
pub mod types;
pub mod units;
pub mod wellknown;
pub mod writer;

pub use error::RecordError;
pub use export::export_csv;
pub use file::{RecordingFile, RecordingIndex};
pub use info::{InfoOptions, InfoReport, info, info_with};
pub use reader::{Recording, Recovery, TopicCount, TopicFilter, read_recording};
pub use topic::{TickMessages, Topic, active_rows_string, parse_active_rows, tick_messages};
pub use types::*;
pub use writer::{Recorder, RecorderOptions, RecorderTap, RecordingSummary};
