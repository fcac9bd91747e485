//! The live view's channels: the recording's seven topics with the recording's schemas and
//! encodings (`record::topic::Topic`, `record::writer::{SCHEMA_ENCODING, MESSAGE_ENCODING}`),
//! and [`LOG_TOPIC`] in `foxglove.Log`. A record becomes its messages here, on the server's
//! publishing thread: the same conversion the recorder makes (`tick_messages`), the same log
//! times (`log_time_ns` from the session's start), so a live plot and a recording's agree.

use std::sync::Arc;

use foxglove::{ChannelBuilder, Context, PartialMetadata, RawChannel, Schema};
use serde::Serialize;

use super::LiveError;
use super::log::{LOG_SCHEMA_NAME, LogMsg};
use crate::record::topic::{Topic, log_time_ns, tick_messages};
use crate::record::writer::{MESSAGE_ENCODING, SCHEMA_ENCODING};
use crate::vocab::{RecordMsg, SessionOrigin};

/// Every event again, as `foxglove.Log`.
pub const LOG_TOPIC: &str = "/events/log";

/// The channels of one session, in a context of their own.
pub struct Channels {
    topics: Vec<Arc<RawChannel>>,
    log: Arc<RawChannel>,
    /// Session time 0 (the recording's too), read at each message: the loop's own once it
    /// has started.
    origin: SessionOrigin,
    /// One message's JSON, reused.
    buf: Vec<u8>,
}

impl Channels {
    /// Creates the channels in `ctx`; `origin` is the session's time 0 (its recording's).
    pub fn new(ctx: &Arc<Context>, origin: SessionOrigin) -> Result<Self, LiveError> {
        let topics = Topic::ALL
            .iter()
            .map(|&t| {
                let json = t.schema_json().map_err(|e| LiveError::Schema { topic: t.name(), cause: e.to_string() })?;
                let schema = Schema::new(t.schema_name(), SCHEMA_ENCODING, json);
                Ok(ChannelBuilder::new(t.name())
                    .context(ctx)
                    .message_encoding(MESSAGE_ENCODING)
                    .schema(schema)
                    .build_raw()?)
            })
            .collect::<Result<Vec<_>, LiveError>>()?;
        let log_schema =
            LogMsg::schema_json().map_err(|e| LiveError::Schema { topic: LOG_TOPIC, cause: e.to_string() })?;
        let log = ChannelBuilder::new(LOG_TOPIC)
            .context(ctx)
            .message_encoding(MESSAGE_ENCODING)
            .schema(Schema::new(LOG_SCHEMA_NAME, SCHEMA_ENCODING, log_schema))
            .build_raw()?;
        Ok(Self { topics, log, origin, buf: Vec::with_capacity(4096) })
    }

    fn subscribed(&self, topic: Topic) -> bool {
        self.topics[topic.index()].has_sinks()
    }

    /// Publishes `msg` on every channel it belongs to that someone is subscribed to. A message
    /// that does not serialise is not sent (the error says which); the rest still are.
    pub fn publish(&mut self, msg: &RecordMsg) -> Result<(), serde_json::Error> {
        match msg {
            RecordMsg::Tick(r) => {
                let tick_topics = [Topic::Sample, Topic::State, Topic::Truth, Topic::Tick];
                if !tick_topics.into_iter().any(|t| self.subscribed(t)) {
                    return Ok(());
                }
                let m = tick_messages(r);
                let mut outcome = self.send(Topic::Sample, r.t_s, &m.sample);
                outcome = outcome.and(self.send(Topic::State, r.t_s, &m.state));
                if let Some(truth) = &m.truth {
                    outcome = outcome.and(self.send(Topic::Truth, r.t_s, truth));
                }
                outcome.and(self.send(Topic::Tick, r.t_s, &m.tick))
            }
            RecordMsg::Param(p) => self.send(Topic::Params, p.t_s, p),
            RecordMsg::Event(e) => {
                let sent = self.send(Topic::Events, e.t_s, e);
                if self.log.has_sinks() {
                    let log_time = log_time_ns(self.origin.unix_ns(), e.t_s);
                    Self::log_json(&self.log, &mut self.buf, log_time, &LogMsg::of(e, log_time))?;
                }
                sent
            }
            RecordMsg::Stats(s) => self.send(Topic::Stats, s.t_s, s),
        }
    }

    fn send<T: Serialize>(&mut self, topic: Topic, t_s: f64, msg: &T) -> Result<(), serde_json::Error> {
        let channel = &self.topics[topic.index()];
        if !channel.has_sinks() {
            return Ok(());
        }
        Self::log_json(channel, &mut self.buf, log_time_ns(self.origin.unix_ns(), t_s), msg)
    }

    fn log_json<T: Serialize>(
        channel: &RawChannel,
        buf: &mut Vec<u8>,
        log_time_ns: u64,
        msg: &T,
    ) -> Result<(), serde_json::Error> {
        buf.clear();
        serde_json::to_writer(&mut *buf, msg)?;
        channel.log_with_meta(buf, PartialMetadata::with_log_time(log_time_ns));
        Ok(())
    }
}
