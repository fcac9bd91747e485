//! The live view: a session streamed, while it runs, over the Foxglove WebSocket protocol, so
//! that people away from the operator's terminal (a supervisor in the next room, the author of
//! the controller) watch it in Foxglove on their own screen (`cartlab run --foxglove [ADDR]`).
//!
//! It serves the recording's seven topics with the recording's JSON schemas
//! (`record::topic::Topic`: the same names, the same schema records, the same message
//! bytes and log times as an MCAP file of the session), and the recording's well-known
//! channels (`record::wellknown`): every event a second time on [`LOG_TOPIC`] in
//! `foxglove.Log`, for the Log panel, and the 3D scene on `/scene` and `/tf`.
//!
//! - [`tap`]: [`LiveTap`], the engine's tap: a bounded queue that drops and counts
//!   (`/loop/stats` `live_dropped`), and offers per-tick records only while someone is
//!   subscribed (params and events always, for late viewers);
//! - [`channels`]: the channel set, and a record turned into its messages (on the server's
//!   thread, never the loop's);
//! - [`recent`]: the params in force and the recent events, sent to a viewer that subscribes
//!   late;
//! - [`relay`]: the public socket: each client's bytes pass a guard that disconnects a client
//!   that has taken nothing for [`LiveOptions::stall_limit`], closes a connection whose
//!   handshake has not completed in [`LiveOptions::handshake_limit`] and bounds how many wait
//!   for one and how many are relayed;
//! - [`server`]: [`LiveServer`], started and stopped with the session: the SDK's WebSocket
//!   server and the relay on a tokio runtime of their own, and the thread that publishes.
//!
//! **Read-only.** The server advertises no capability: no client publishing, no parameters,
//! no services. What a client sends besides its subscriptions is refused by the SDK and never
//! reaches the engine; the live view holds no handle to the engine at all, only the tap's
//! receiving end.

pub mod channels;
pub mod recent;
pub mod relay;
pub mod server;
pub mod subprotocol;
pub mod tap;

use std::net::SocketAddr;
use std::time::Duration;

use thiserror::Error;

pub use crate::record::wellknown::LOG_TOPIC;
pub use crate::record::wellknown::log::{LogLevel, LogMsg};
pub use server::{LiveServer, LiveSummary};
pub use tap::LiveTap;

/// Where `--foxglove` serves without an address: Foxglove's own default, on this host only.
pub const DEFAULT_ADDR: SocketAddr = SocketAddr::new(std::net::IpAddr::V4(std::net::Ipv4Addr::LOCALHOST), 8765);

/// Why the live view could not start: the session asked for it does not start either.
#[derive(Debug, Error)]
pub enum LiveError {
    /// The public address cannot be listened on (in use, not this host's).
    #[error("live view: cannot listen on {addr}: {source}")]
    Bind {
        /// The address asked for (`--foxglove ADDR`, the rig's `live.foxglove`).
        addr: SocketAddr,
        /// The OS's error.
        #[source]
        source: std::io::Error,
    },
    /// The runtime or a thread of the live view could not be started.
    #[error("live view: starting {what}: {source}")]
    Start {
        /// What was being started: the tokio runtime, the listener or the publishing thread.
        what: &'static str,
        /// The OS's error.
        #[source]
        source: std::io::Error,
    },
    /// The Foxglove SDK refused a channel or the server.
    #[error("live view: foxglove: {0}")]
    Foxglove(#[from] foxglove::FoxgloveError),
    /// A topic's schema did not serialise (it is the recording's: this would fail there too).
    #[error("live view: the schema of {topic} does not serialise: {cause}")]
    Schema {
        /// The topic whose schema failed (`/control/tick`, …).
        topic: &'static str,
        /// The serialiser's message.
        cause: String,
    },
}

/// Tuning of a [`LiveServer`]; [`LiveOptions::at`] takes the defaults.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LiveOptions {
    /// The public address (`--foxglove ADDR`, the rig's `live.foxglove`).
    pub addr: SocketAddr,
    /// Records the tap's queue holds before it drops and counts.
    pub queue_capacity: usize,
    /// Messages the SDK queues per client; a client that falls further behind loses its
    /// oldest messages (and only it does).
    pub client_backlog: usize,
    /// A client that takes no bytes for this long is disconnected.
    pub stall_limit: Duration,
    /// A connection whose WebSocket handshake has not completed in this long is closed
    /// (`relay`: with at most `relay::MAX_PENDING` waiting and `relay::MAX_CLIENTS` relayed).
    pub handshake_limit: Duration,
}

/// About 2 s of records at 1 kHz: the server thread turns a tick into JSON in a few µs, so a
/// full queue means a stalled host, not a busy one.
pub const DEFAULT_QUEUE: usize = 2048;
/// A second of a 1 kHz session's messages (four per tick) per client.
pub const DEFAULT_CLIENT_BACKLOG: usize = 4096;
/// Longer than a viewer's GC pause or a Wi-Fi hiccup, short enough that a hung viewer does
/// not hold a connection (and its kernel buffers) for the session.
pub const DEFAULT_STALL_LIMIT: Duration = Duration::from_secs(2);
/// A viewer's handshake takes milliseconds, a slow link's a second: a connection still
/// silent after this never meant to view.
pub const DEFAULT_HANDSHAKE_LIMIT: Duration = Duration::from_secs(3);

impl LiveOptions {
    /// The options serving at `addr`, every limit at its default (`DEFAULT_QUEUE`, …).
    pub fn at(addr: SocketAddr) -> Self {
        Self {
            addr,
            queue_capacity: DEFAULT_QUEUE,
            client_backlog: DEFAULT_CLIENT_BACKLOG,
            stall_limit: DEFAULT_STALL_LIMIT,
            handshake_limit: DEFAULT_HANDSHAKE_LIMIT,
        }
    }
}
