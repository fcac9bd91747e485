//! The live view's channels: the recording's seven topics with the recording's schemas and
//! encodings (`record::topic::Topic`, `record::writer::{SCHEMA_ENCODING, MESSAGE_ENCODING}`),
//! and its well-known ones (`record::wellknown`): [`LOG_TOPIC`] in `foxglove.Log` and the 3D
//! scene. A record becomes its messages here, on the server's
//! publishing thread: the same conversion the recorder makes (`tick_messages`), the same log
//! times (`log_time_ns` from the session's start), so a live plot and a recording's agree.

use std::sync::Arc;

use foxglove::{ChannelBuilder, Context, PartialMetadata, RawChannel, Schema};
use serde::Serialize;

use super::LiveError;
use super::recent::{LateChannels, SharedRecent};
use crate::record::topic::{Topic, log_time_ns, tick_messages};
use crate::record::wellknown::log::{LOG_SCHEMA_NAME, LogMsg};
use crate::record::wellknown::scene::{self, SceneFrames};
use crate::record::wellknown::{LOG_TOPIC, SCENE_TOPIC, TRANSFORMS_TOPIC};
use crate::record::writer::{MESSAGE_ENCODING, SCHEMA_ENCODING};
use crate::vocab::{RecordMsg, SessionOrigin, TickRecord};

/// The channels of one session, in a context of their own.
pub struct Channels {
    topics: Vec<Arc<RawChannel>>,
    log: Arc<RawChannel>,
    /// `/scene` and `/tf`, and their decimation.
    scene: Arc<RawChannel>,
    transforms: Arc<RawChannel>,
    frames: SceneFrames,
    /// Session time 0 (the recording's too), read at each message: the loop's own once it
    /// has started.
    origin: SessionOrigin,
    /// What a viewer that subscribes late is sent (module `recent`): every params record
    /// and event is kept there, watched or not.
    recent: SharedRecent,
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
        let well_known = |topic: &str, schema: Option<Schema>| {
            let mut channel = ChannelBuilder::new(topic).context(ctx).message_encoding(scene::message_encoding());
            if let Some(schema) = schema {
                channel = channel.schema(schema);
            }
            channel.build_raw()
        };
        let scene = well_known(SCENE_TOPIC, scene::scene_schema())?;
        let transforms = well_known(TRANSFORMS_TOPIC, scene::transforms_schema())?;
        Ok(Self {
            topics,
            log,
            scene,
            transforms,
            frames: SceneFrames::new(),
            origin,
            recent: SharedRecent::default(),
            buf: Vec::with_capacity(4096),
        })
    }

    /// What the subscribe callback needs to catch a late viewer up: the kept messages and
    /// the channels they go out on.
    pub fn late(&self) -> (SharedRecent, LateChannels) {
        let late = LateChannels {
            params: self.topics[Topic::Params.index()].clone(),
            events: self.topics[Topic::Events.index()].clone(),
            log: self.log.clone(),
        };
        (self.recent.clone(), late)
    }

    fn subscribed(&self, topic: Topic) -> bool {
        self.topics[topic.index()].has_sinks()
    }

    /// Publishes `msg` on every channel it belongs to that someone is subscribed to. A message
    /// that does not serialise is not sent (the error says which); the rest still are.
    pub fn publish(&mut self, msg: &RecordMsg) -> Result<(), serde_json::Error> {
        match msg {
            RecordMsg::Tick(r) => {
                self.publish_scene(r);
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
            RecordMsg::Param(p) => self.send_kept(Topic::Params, p.t_s, p),
            RecordMsg::Event(e) => {
                let sent = self.send_kept(Topic::Events, e.t_s, e);
                let log_time = log_time_ns(self.origin.unix_ns(), e.t_s);
                self.buf.clear();
                serde_json::to_writer(&mut self.buf, &LogMsg::of(e, log_time))?;
                let mut recent = self.recent.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
                recent.keep_log(&self.buf, log_time);
                self.log.log_with_meta(&self.buf, PartialMetadata::with_log_time(log_time));
                sent
            }
            RecordMsg::Stats(s) => self.send(Topic::Stats, s.t_s, s),
        }
    }

    /// The tick's 3D scene when it opens a new slot of the scene's rate and anyone watches it
    /// (a slot is a stretch of session time: the live scene's ticks are the recording's).
    fn publish_scene(&mut self, r: &TickRecord) {
        let log_time = log_time_ns(self.origin.unix_ns(), r.t_s);
        let watched = self.scene.has_sinks() || self.transforms.has_sinks();
        if let Some((scene, transforms)) = self.frames.on_tick(r, log_time)
            && watched
        {
            self.scene.log_with_meta(scene, PartialMetadata::with_log_time(log_time));
            self.transforms.log_with_meta(transforms, PartialMetadata::with_log_time(log_time));
        }
    }

    fn send<T: Serialize>(&mut self, topic: Topic, t_s: f64, msg: &T) -> Result<(), serde_json::Error> {
        let channel = &self.topics[topic.index()];
        if !channel.has_sinks() {
            return Ok(());
        }
        Self::log_json(channel, &mut self.buf, log_time_ns(self.origin.unix_ns(), t_s), msg)
    }

    /// Like `send`, and kept for late viewers (a params record or an event) whether or not
    /// anyone is subscribed. The kept copy and the message go out under one lock, so a viewer
    /// whose subscribe callback runs meanwhile gets it once, from one or the other (but for
    /// the microseconds between the SDK subscribing its sink and calling the callback, when it
    /// can get both).
    fn send_kept<T: Serialize>(&mut self, topic: Topic, t_s: f64, msg: &T) -> Result<(), serde_json::Error> {
        let log_time = log_time_ns(self.origin.unix_ns(), t_s);
        self.buf.clear();
        serde_json::to_writer(&mut self.buf, msg)?;
        let mut recent = self.recent.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
        if topic == Topic::Params {
            recent.keep_params(&self.buf, log_time);
        } else {
            recent.keep_event(&self.buf, log_time);
        }
        self.topics[topic.index()].log_with_meta(&self.buf, PartialMetadata::with_log_time(log_time));
        Ok(())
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
