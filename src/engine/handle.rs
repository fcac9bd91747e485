//! The other threads' handle on a running engine: queue an intent for the next tick
//! boundary, or ask the loop to stop. Never blocks.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{SyncSender, TrySendError};

use thiserror::Error;

use super::intent::{Intent, IntentMsg};
use crate::vocab::IntentSource;

/// Why an intent could not be queued (it was not refused by the engine: it never got there).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Error)]
pub enum SendError {
    /// The engine's intent queue (256 deep) is full: it has not taken the last ones yet.
    #[error("the engine is busy: intent not queued")]
    Busy,
    /// The engine is gone: its loop has ended, and nothing takes intents any more.
    #[error("the engine has stopped")]
    Stopped,
}

/// Sends intents to a running engine and asks it to stop. Cheap to clone; never blocks.
#[derive(Clone)]
pub struct EngineHandle {
    pub(super) tx: SyncSender<IntentMsg>,
    pub(super) stop: Arc<AtomicBool>,
}

impl EngineHandle {
    /// Queues an intent for the next tick boundary; refused at once if the queue is full.
    pub fn send(&self, intent: Intent, source: IntentSource) -> Result<(), SendError> {
        self.tx.try_send(IntentMsg { intent, source }).map_err(|e| match e {
            TrySendError::Full(_) => SendError::Busy,
            TrySendError::Disconnected(_) => SendError::Stopped,
        })
    }
    /// Asks the loop to stop at its next tick boundary; the backend then gets its zero command.
    pub fn stop(&self) {
        self.stop.store(true, Ordering::SeqCst);
    }
}
