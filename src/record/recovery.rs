//! What a reader could read of a recording: [`Recovery`] (complete or cut short, which
//! chunks were damaged and what they held) and [`DamagedChunk`], as `info`, `export` and
//! `review` report them.

use serde::Serialize;

/// How much of the file could be read.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Recovery {
    /// Data end, a summary whose CRC checks, the footer and the end magic are all there.
    /// Says nothing about the chunks: see `damaged_chunks`.
    pub complete: bool,
    /// Messages in the complete records of the file (all topics, decoded or not), counted from
    /// the message indexes; those of damaged chunks included (`damaged_messages`).
    pub messages_recovered: u64,
    /// Latest log time among them.
    pub last_log_time_ns: Option<u64>,
    /// Size of the file read \[bytes\].
    pub bytes_total: u64,
    /// Bytes after the last complete record (0 for a complete file).
    pub bytes_unread_tail: u64,
    /// Chunks skipped as damaged (CRC, decompression, framing, sizes). `info` verifies every
    /// chunk; `read_recording` and `export` the chunks of the topics they read.
    pub damaged_chunks: u64,
    /// Session time the damaged chunks covered (the union of their spans) \[s\].
    pub damaged_s: f64,
    /// Messages of the damaged chunks (from their message indexes; 0 where they had none).
    pub damaged_messages: u64,
    /// The damaged chunks, in file order.
    pub damaged: Vec<DamagedChunk>,
    /// What was found, for a human.
    pub note: String,
}

impl Recovery {
    /// `"damaged: 1 chunk, 0.25 s lost (250 messages)"`, or `None` when no chunk is damaged.
    pub fn damage_summary(&self) -> Option<String> {
        (self.damaged_chunks > 0).then(|| {
            format!(
                "damaged: {} chunk{}, {:.2} s lost ({} messages)",
                self.damaged_chunks,
                if self.damaged_chunks == 1 { "" } else { "s" },
                self.damaged_s,
                self.damaged_messages
            )
        })
    }
}

/// A chunk skipped because it is damaged.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct DamagedChunk {
    /// Offset of the chunk record in the file.
    pub at_byte: u64,
    /// Topics its message indexes name (empty when it had none).
    pub topics: Vec<String>,
    /// Messages its message indexes count.
    pub messages: u64,
    /// Session time of its first and last message \[s\] (from its message indexes, else its
    /// header when that is plausible).
    pub first_t_s: Option<f64>,
    /// Session time of its last message \[s\], from the same source as `first_t_s`.
    pub last_t_s: Option<f64>,
    /// Why it was skipped.
    pub reason: String,
}

impl DamagedChunk {
    /// `"skipped a damaged chunk at byte 264 (/cart/state; t = 1.20 … 2.41 s): CRC mismatch …"`.
    pub fn note(&self) -> String {
        let topics = if self.topics.is_empty() { "topics unknown".to_string() } else { self.topics.join(", ") };
        let time = match (self.first_t_s, self.last_t_s) {
            (Some(a), Some(b)) => format!("; t = {a:.2} … {b:.2} s"),
            _ => String::new(),
        };
        format!("skipped a damaged chunk at byte {} ({topics}{time}): {}", self.at_byte, self.reason)
    }
}
