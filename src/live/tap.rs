//! The live view's tap on the engine: what the loop thread does for it is one atomic load, and
//! while anyone is subscribed, a copy of the record into a bounded queue (as `ChannelTap` does):
//! never a wait, never a conversion; a full queue drops the record and counts it. Params
//! records and events (a handful a session) are queued whether or not anyone watches: the
//! live view keeps them for a viewer that joins later (module `recent`).

use std::sync::Arc;
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
use std::sync::mpsc::{Receiver, SyncSender, TrySendError, sync_channel};

use crate::vocab::{RecordMsg, Tap};

/// The engine's end of the live view's queue.
pub struct LiveTap {
    tx: SyncSender<RecordMsg>,
    /// Subscriptions held by the clients (the server's listener counts them).
    subscriptions: Arc<AtomicUsize>,
    dropped: Arc<AtomicU64>,
}

impl LiveTap {
    /// A tap whose queue holds `capacity` records (at least 1), offering only while
    /// `subscriptions` is above zero; the receiving end and the drop counter.
    pub fn new(capacity: usize, subscriptions: Arc<AtomicUsize>) -> (Self, Receiver<RecordMsg>, Arc<AtomicU64>) {
        let (tx, rx) = sync_channel(capacity.max(1));
        let dropped = Arc::new(AtomicU64::new(0));
        (Self { tx, subscriptions, dropped: dropped.clone() }, rx, dropped)
    }
}

impl Tap for LiveTap {
    fn offer(&self, msg: &RecordMsg) {
        // Nobody watching: no tick or stats record queued, nothing dropped, so a session with
        // a live view and no client runs as one without but for its few params and events.
        let kept_for_late_viewers = matches!(msg, RecordMsg::Param(_) | RecordMsg::Event(_));
        if !kept_for_late_viewers && self.subscriptions.load(Ordering::Relaxed) == 0 {
            return;
        }
        if let Err(TrySendError::Full(_) | TrySendError::Disconnected(_)) = self.tx.try_send(msg.clone()) {
            self.dropped.fetch_add(1, Ordering::Relaxed);
        }
    }
    fn dropped(&self) -> u64 {
        self.dropped.load(Ordering::Relaxed)
    }
    fn is_live_view(&self) -> bool {
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::vocab::{EventKind, EventRecord, StatsRecord};

    fn event(tick: u64) -> RecordMsg {
        RecordMsg::Event(EventRecord { tick, t_s: tick as f64, kind: EventKind::Armed, message: String::new() })
    }

    fn stats(tick: u64) -> RecordMsg {
        RecordMsg::Stats(StatsRecord {
            tick,
            t_s: 0.0,
            ticks: tick,
            period_error_p50_us: 0.0,
            period_error_p99_us: 0.0,
            period_error_max_us: 0.0,
            missed_deadlines: 0,
            latency_p50_us: 0.0,
            latency_p99_us: 0.0,
            solve_p99_us: 0.0,
            step_p50_us: 0.0,
            step_p99_us: 0.0,
            recorder_dropped: 0,
            live_dropped: 0,
            infeasible_ticks: 0,
            disarmed_infeasible_ticks: 0,
            link: None,
        })
    }

    #[test]
    fn offers_ticks_only_while_watched_events_always_and_counts_what_a_full_queue_drops() {
        let watching = Arc::new(AtomicUsize::new(0));
        let (tap, rx, dropped) = LiveTap::new(2, watching.clone());
        tap.offer(&stats(0));
        assert!(rx.try_recv().is_err(), "no stats record is queued while nobody is subscribed");
        tap.offer(&event(0));
        assert!(
            matches!(rx.try_recv(), Ok(RecordMsg::Event(e)) if e.tick == 0),
            "an event is queued unwatched, for a viewer that joins later"
        );
        assert_eq!(tap.dropped(), 0);
        watching.store(1, Ordering::Relaxed);
        for t in 1..=5 {
            tap.offer(&event(t));
        }
        assert_eq!(tap.dropped(), 3, "a queue of 2 takes 2 of 5");
        assert_eq!(dropped.load(Ordering::Relaxed), 3);
        let got: Vec<u64> = rx.try_iter().map(|m| if let RecordMsg::Event(e) = m { e.tick } else { 0 }).collect();
        assert_eq!(got, vec![1, 2], "the oldest are kept: the queue never blocks to make room");
        drop(rx);
        tap.offer(&event(6));
        assert_eq!(tap.dropped(), 4, "a server gone counts as dropped");
        assert!(tap.is_live_view());
    }
}
