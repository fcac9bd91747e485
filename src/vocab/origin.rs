//! The wall time of session time 0, shared by the engine and the taps that stamp messages with
//! it (the recorder's and the live view's log times, `start + t_s`). It starts as an estimate,
//! taken when the session is built, and becomes the loop's own when the engine starts its loop:
//! building the live view's server, the recorder and the controllers takes milliseconds (2.6 to
//! 43 ms measured), and log times taken from the estimate ran early by that much against the
//! wall clock.

use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{SystemTime, UNIX_EPOCH};

/// Session time 0 in Unix time \[ns\], one value behind every clone.
#[derive(Debug, Clone)]
pub struct SessionOrigin(Arc<AtomicU64>);

/// The wall clock now, Unix time \[ns\] (0 before 1970).
pub fn unix_now_ns() -> u64 {
    SystemTime::now().duration_since(UNIX_EPOCH).map_or(0, |d| d.as_nanos() as u64)
}

impl SessionOrigin {
    /// An origin at `estimate_unix_ns` until the loop starts.
    pub fn new(estimate_unix_ns: u64) -> Self {
        Self(Arc::new(AtomicU64::new(estimate_unix_ns)))
    }

    /// Session time 0 as known now \[ns\].
    pub fn unix_ns(&self) -> u64 {
        self.0.load(Ordering::Relaxed)
    }

    /// The loop starts now: session time 0 is this instant.
    pub fn start_now(&self) {
        self.0.store(unix_now_ns(), Ordering::Relaxed);
    }
}
