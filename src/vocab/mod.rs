//! The shared vocabulary of the house: what every producer and consumer of a session speaks.
//!
//! Samples and commands cross between the engine and a backend ([`io`]); the safety layer's
//! state, events and the bridge link's health are what the loop reports ([`events`],
//! [`link`]); a tick, an intent and the loop's statistics are what the engine hands its taps
//! ([`records`]), through the [`Tap`] trait ([`tap`]).
//!
//! This module sits at the bottom: it depends on `control` (the tick report, the controller
//! names) and on nothing above it. The engine, the backends, the simulator and the bridges
//! import it; the recorder only serialises it (`record`), and the console only draws it
//! (`tui`). Everything here is plain data; a tick record is `Copy` and crosses a bounded
//! channel without allocating.

pub mod events;
pub mod io;
pub mod json;
pub mod link;
pub mod origin;
pub mod records;
pub mod tap;

pub use events::{EventKind, EventRecord, Notice, SafetyState};
pub use io::{Command, MAX_CHANNELS, Sample};
pub use link::LinkHealth;
pub use origin::SessionOrigin;
pub use records::{IntentSource, ParamRecord, RecordMsg, StatsRecord, TickRecord, Truth};
pub use tap::{ChannelTap, Tap};
