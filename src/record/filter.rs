//! Which topics a reader decodes ([`TopicFilter`]).

use super::error::RecordError;
use super::topic::Topic;

/// Which topics a reader decodes. Message counts are reported for every topic regardless.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TopicFilter {
    bits: u8,
}

impl TopicFilter {
    /// Every one of the seven topics.
    pub fn all() -> Self {
        TopicFilter { bits: 0x7f }
    }
    /// No topic: a reader then decodes nothing and only counts messages.
    pub fn none() -> Self {
        TopicFilter { bits: 0 }
    }
    /// Exactly the topics listed.
    pub fn only(topics: &[Topic]) -> Self {
        topics.iter().fold(Self::none(), |f, &t| f.with(t))
    }
    /// From topic names; an unknown name is an error.
    pub fn from_names<S: AsRef<str>>(names: &[S]) -> Result<Self, RecordError> {
        let mut f = Self::none();
        for n in names {
            f = f.with(n.as_ref().parse()?);
        }
        Ok(f)
    }
    /// This filter with `topic` added.
    pub fn with(self, topic: Topic) -> Self {
        TopicFilter { bits: self.bits | (1 << topic.index()) }
    }
    /// Whether `topic` is decoded.
    pub fn contains(&self, topic: Topic) -> bool {
        self.bits & (1 << topic.index()) != 0
    }
    /// Whether no topic is decoded.
    pub fn is_empty(&self) -> bool {
        self.bits == 0
    }
    /// The topics decoded, in channel order (`Topic::ALL`).
    pub fn topics(&self) -> impl Iterator<Item = Topic> + '_ {
        Topic::ALL.into_iter().filter(|t| self.contains(*t))
    }
}
