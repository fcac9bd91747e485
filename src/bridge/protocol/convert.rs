//! Conversions between the messages and the engine backend's types ([`backend::Sample`],
//! [`backend::Command`]).

use super::message::{CommandMsg, Message, SampleMsg};
use crate::backend;

impl From<backend::Sample> for SampleMsg {
    /// Counts beyond `channels` are not sent, so they are zeroed here.
    fn from(s: backend::Sample) -> Self {
        let mut counts = s.counts;
        for (ch, c) in counts.iter_mut().enumerate() {
            if ch >= s.channels as usize {
                *c = 0;
            }
        }
        Self { seq: s.seq, t_us: s.t_us, status: s.status, channels: s.channels, counts }
    }
}

impl From<SampleMsg> for backend::Sample {
    fn from(s: SampleMsg) -> Self {
        Self { seq: s.seq, t_us: s.t_us, counts: s.counts, channels: s.channels, status: s.status }
    }
}

impl From<backend::Command> for CommandMsg {
    fn from(c: backend::Command) -> Self {
        Self { seq: c.seq, dac: c.dac, armed: c.armed, brake: c.brake && !c.armed }
    }
}

impl From<CommandMsg> for backend::Command {
    fn from(c: CommandMsg) -> Self {
        Self { seq: c.seq, dac: c.dac, armed: c.armed, brake: c.brake }
    }
}

impl From<backend::Sample> for Message {
    fn from(s: backend::Sample) -> Self {
        Self::Sample(s.into())
    }
}

impl From<backend::Command> for Message {
    fn from(c: backend::Command) -> Self {
        Self::Command(c.into())
    }
}
