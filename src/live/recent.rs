//! What a viewer that connects late is sent when it subscribes: the parameters in force (the
//! last `/control/params` record) and the session's recent events (`/events`, and the same on
//! `/events/log`), each at its own log time, to that viewer alone. Without it a viewer that
//! joined after the last edit saw no parameters at all, and no event before it came. The live
//! view's publishing thread keeps them (module `channels`); the SDK's subscribe callback sends
//! them (module `server`), after the SDK has subscribed the viewer's sink.

use std::collections::VecDeque;
use std::sync::{Arc, Mutex};

use foxglove::{PartialMetadata, RawChannel, SinkId};

/// Events kept for a late viewer (the newest; an hour at one a minute, far more than a
/// session's handful).
pub const RECENT_EVENTS: usize = 100;

/// The messages kept, serialised, with their log times \[ns\].
#[derive(Debug, Default)]
pub struct Recent {
    params: Option<(Vec<u8>, u64)>,
    events: VecDeque<(Vec<u8>, u64)>,
    logs: VecDeque<(Vec<u8>, u64)>,
}

/// [`Recent`] shared by the publishing thread and the subscribe callback.
pub type SharedRecent = Arc<Mutex<Recent>>;

/// The channels the late viewer is sent on.
#[derive(Clone)]
pub struct LateChannels {
    /// `/control/params`.
    pub params: Arc<RawChannel>,
    /// `/events`.
    pub events: Arc<RawChannel>,
    /// `/events/log` (`foxglove.Log`).
    pub log: Arc<RawChannel>,
}

impl Recent {
    /// The newest parameter record's JSON, at `log_time_ns`.
    pub fn keep_params(&mut self, json: &[u8], log_time_ns: u64) {
        self.params = Some((json.to_vec(), log_time_ns));
    }

    /// An event's JSON on `/events`, at `log_time_ns`.
    pub fn keep_event(&mut self, json: &[u8], log_time_ns: u64) {
        push_capped(&mut self.events, json, log_time_ns);
    }

    /// The same event's `foxglove.Log` JSON.
    pub fn keep_log(&mut self, json: &[u8], log_time_ns: u64) {
        push_capped(&mut self.logs, json, log_time_ns);
    }

    /// Sends what is kept for `topic` to the viewer whose sink is `sink`, on `channels`.
    pub fn send_to(&self, topic: &str, sink: SinkId, channels: &LateChannels) {
        let (channel, kept): (&RawChannel, Vec<&(Vec<u8>, u64)>) = if topic == channels.params.topic() {
            (&channels.params, self.params.iter().collect())
        } else if topic == channels.events.topic() {
            (&channels.events, self.events.iter().collect())
        } else if topic == channels.log.topic() {
            (&channels.log, self.logs.iter().collect())
        } else {
            return;
        };
        for (json, log_time) in kept {
            channel.log_with_meta_to_sink(json, PartialMetadata::with_log_time(*log_time), Some(sink));
        }
    }
}

fn push_capped(q: &mut VecDeque<(Vec<u8>, u64)>, json: &[u8], log_time_ns: u64) {
    if q.len() == RECENT_EVENTS {
        q.pop_front();
    }
    q.push_back((json.to_vec(), log_time_ns));
}
