//! The sequence-number rules: how the console classifies the seq of each incoming Sample
//! ([`SeqClass`], [`SeqTracker`]) and which Commands the bridge applies
//! ([`command_is_current`]).

/// Where an incoming Sample's seq stands relative to the last one accepted.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SeqClass {
    /// The next one (or the first one since start or reset).
    New,
    /// Newer, with this many samples missed in between (≥ 1).
    Gap(u32),
    /// The same seq again.
    Duplicate,
    /// Older than the last accepted one: 1 to 2^31 behind it, modulo 2^32 (a wrapping
    /// difference of 2^31 or more).
    Stale,
}

impl SeqClass {
    /// Whether the console uses the sample (`New` or `Gap`); duplicates and stale samples are
    /// dropped.
    pub fn is_accepted(self) -> bool {
        matches!(self, Self::New | Self::Gap(_))
    }

    /// Classifies `seq` against the last accepted `last`, with wrap-around: `seq` is newer when
    /// it is 1 to 2^31 − 1 ahead of `last` modulo 2^32.
    pub fn of(last: u32, seq: u32) -> Self {
        match seq.wrapping_sub(last) {
            0 => Self::Duplicate,
            1 => Self::New,
            d if d < 1 << 31 => Self::Gap(d - 1),
            _ => Self::Stale,
        }
    }
}

/// The console's view of the bridge's sample numbers: classifies each incoming seq against
/// the last accepted one and counts. Reset it when the bridge restarts (a Hello), since a
/// restarted bridge counts from wherever it starts and its samples could look stale.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct SeqTracker {
    last: Option<u32>,
    /// Samples accepted (New or Gap).
    pub accepted: u64,
    /// Samples missed, the sum of every Gap.
    pub missed: u64,
    /// Duplicates dropped.
    pub duplicates: u64,
    /// Stale samples dropped.
    pub stale: u64,
}

impl SeqTracker {
    /// A tracker with no seq accepted yet (the first Sample is `New`) and every counter at zero.
    pub const fn new() -> Self {
        Self { last: None, accepted: 0, missed: 0, duplicates: 0, stale: 0 }
    }

    /// The last accepted seq.
    pub fn last(&self) -> Option<u32> {
        self.last
    }

    /// Where `seq` stands, without recording it.
    pub fn classify(&self, seq: u32) -> SeqClass {
        match self.last {
            None => SeqClass::New,
            Some(last) => SeqClass::of(last, seq),
        }
    }

    /// Classifies `seq`, counts it, and makes it the last accepted one if it is accepted.
    pub fn accept(&mut self, seq: u32) -> SeqClass {
        let class = self.classify(seq);
        match class {
            SeqClass::New => {}
            SeqClass::Gap(n) => self.missed += u64::from(n),
            SeqClass::Duplicate => self.duplicates += 1,
            SeqClass::Stale => self.stale += 1,
        }
        if class.is_accepted() {
            self.last = Some(seq);
            self.accepted += 1;
        }
        class
    }

    /// Forgets the last seq (the next one is `New`); the counters stay.
    pub fn reset(&mut self) {
        self.last = None;
    }
}

/// The bridge's rule: a Command is applied only if it answers the latest Sample sent or the
/// one before it (`command_seq` is `latest_sample_seq` or `latest_sample_seq − 1`, wrapping).
pub fn command_is_current(latest_sample_seq: u32, command_seq: u32) -> bool {
    latest_sample_seq.wrapping_sub(command_seq) <= 1
}
