//! The consumers of the engine's records (recorder, console, tests): the [`Tap`] trait and
//! a bounded channel as a tap.

use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::{Receiver, SyncSender, TrySendError, sync_channel};

use super::records::RecordMsg;

/// A consumer of the engine's records that must never block the loop.
pub trait Tap: Send {
    /// Offers a record; a tap that cannot take it now drops it and counts.
    fn offer(&self, msg: &RecordMsg);
    /// Records this tap has dropped so far.
    fn dropped(&self) -> u64;
    /// Why this tap stopped taking records for good (a recording whose disk is full), once it
    /// has: the engine raises an alarm at once. Read every tick, so it must not block.
    fn failure(&self) -> Option<&str> {
        None
    }
    /// A live viewer's tap (the Foxglove server, `crate::live`): its drops are counted apart
    /// from the recording's (`StatsRecord::live_dropped`), and it never fails the session.
    fn is_live_view(&self) -> bool {
        false
    }
}

/// A bounded channel as a tap (the console's UI, tests).
pub struct ChannelTap {
    tx: SyncSender<RecordMsg>,
    dropped: Arc<AtomicU64>,
}

impl ChannelTap {
    /// A tap and the receiving end, holding at most `capacity` records.
    pub fn new(capacity: usize) -> (Self, Receiver<RecordMsg>, Arc<AtomicU64>) {
        let (tx, rx) = sync_channel(capacity);
        let dropped = Arc::new(AtomicU64::new(0));
        (Self { tx, dropped: dropped.clone() }, rx, dropped)
    }
}

impl Tap for ChannelTap {
    fn offer(&self, msg: &RecordMsg) {
        if let Err(TrySendError::Full(_) | TrySendError::Disconnected(_)) = self.tx.try_send(msg.clone()) {
            self.dropped.fetch_add(1, Ordering::Relaxed);
        }
    }
    fn dropped(&self) -> u64 {
        self.dropped.load(Ordering::Relaxed)
    }
}
