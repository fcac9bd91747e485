//! [`LiveServer`]: the live view of one session, from [`LiveServer::start`] (when the session
//! is built) to [`LiveServer::finish`] (after its engine has stopped).
//!
//! Threads, none of them the loop's: a tokio runtime of one worker (`cartlab-live-io`) runs
//! the SDK's WebSocket server and the relay; `cartlab-live` takes records from the tap's
//! queue, turns them into messages and hands them to the SDK, whose per-client queues never
//! block it. The SDK serves on `127.0.0.1:0`, only for the relay (`relay`).

use std::net::SocketAddr;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::mpsc::{Receiver, RecvTimeoutError};
use std::thread::JoinHandle;
use std::time::Duration;

use foxglove::WebSocketServer;
use foxglove::websocket::{ChannelView, Client, ServerListener};
use serde::Serialize;

use super::channels::Channels;
use super::recent::{LateChannels, SharedRecent};
use super::relay::{self, RelayCounts};
use super::tap::LiveTap;
use super::{LiveError, LiveOptions};
use crate::vocab::RecordMsg;

/// How long stopping waits for clients to be sent their close.
const SHUTDOWN_GRACE: Duration = Duration::from_secs(1);

/// What a live view did, for the session's closing lines.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct LiveSummary {
    /// The public address it served on.
    pub addr: SocketAddr,
    /// Viewers served: connections whose WebSocket handshake completed (those refused,
    /// evicted or timed out before it are the counts below, not clients).
    pub clients: u64,
    /// Connections closed because their client took nothing for the stall limit.
    pub clients_stalled: u64,
    /// Connections closed because their handshake did not complete in time, or evicted
    /// waiting for it by newer ones (`relay::MAX_PENDING` wait at once).
    pub handshakes_dropped: u64,
    /// Connections refused because `relay::MAX_CLIENTS` were past their handshake.
    pub clients_refused: u64,
    /// Records that could not be turned into messages (none are expected: they are the
    /// recording's types).
    pub unserialisable: u64,
}

/// Counts the clients' subscriptions (the tap offers the per-tick records only while there is
/// one), and sends a viewer that subscribes to params or events what it missed (`recent`).
struct Subscriptions {
    count: Arc<AtomicUsize>,
    recent: SharedRecent,
    late: LateChannels,
}

impl ServerListener for Subscriptions {
    /// Called after the SDK has subscribed the client's sink, so what is sent here reaches it.
    fn on_subscribe(&self, client: Client, channel: ChannelView) {
        self.count.fetch_add(1, Ordering::Relaxed);
        if let Some(sink) = client.sink_id() {
            let recent = self.recent.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
            recent.send_to(channel.topic(), sink, &self.late);
        }
    }
    /// Also called for each subscription of a client that disconnected.
    fn on_unsubscribe(&self, _client: Client, _channel: ChannelView) {
        let _ = self.count.fetch_update(Ordering::Relaxed, Ordering::Relaxed, |n| n.checked_sub(1));
    }
}

/// A running live view. Finish it with [`LiveServer::finish`]; dropping it finishes it too.
pub struct LiveServer {
    addr: SocketAddr,
    /// The SDK's server and channels hold it weakly: it lives as long as the live view.
    _context: Arc<foxglove::Context>,
    runtime: Option<tokio::runtime::Runtime>,
    server: Option<foxglove::WebSocketServerHandle>,
    publisher: Option<JoinHandle<u64>>,
    stop: Arc<AtomicBool>,
    counts: Arc<RelayCounts>,
}

impl LiveServer {
    /// Listens on `opts.addr` and starts serving a session whose time 0 is `origin` (the
    /// recording's too, so log times agree: the loop's own start once it has begun); returns
    /// the server and the tap to add to the session's engine.
    pub fn start(
        opts: LiveOptions,
        server_name: &str,
        origin: crate::vocab::SessionOrigin,
    ) -> Result<(Self, LiveTap), LiveError> {
        let listener = relay::bind(opts.addr).map_err(|source| LiveError::Bind { addr: opts.addr, source })?;
        let addr = listener.local_addr().map_err(|source| LiveError::Bind { addr: opts.addr, source })?;
        let runtime = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(1)
            .max_blocking_threads(1)
            .thread_name("cartlab-live-io")
            .enable_all()
            .build()
            .map_err(|source| LiveError::Start { what: "the tokio runtime", source })?;
        // A context of its own: channels of two sessions in one process never mix.
        let ctx = foxglove::Context::new();
        let mut channels = Channels::new(&ctx, origin)?;
        let subscriptions = Arc::new(AtomicUsize::new(0));
        let (recent, late) = channels.late();
        let watch = Subscriptions { count: subscriptions.clone(), recent, late };
        let server = WebSocketServer::new()
            .name(server_name)
            .bind("127.0.0.1", 0)
            .context(&ctx)
            .message_backlog_size(opts.client_backlog)
            .listener(Arc::new(watch));
        // Started from inside our runtime, the SDK spawns its tasks on it (not a global one).
        let server = runtime.block_on(server.start())?;
        let upstream = SocketAddr::from(([127, 0, 0, 1], server.port()));
        let counts = Arc::new(RelayCounts::default());
        {
            let _inside = runtime.enter();
            let listener = tokio::net::TcpListener::from_std(listener)
                .map_err(|source| LiveError::Start { what: "the listener", source })?;
            let limits = relay::RelayLimits { stall: opts.stall_limit, handshake: opts.handshake_limit };
            runtime.spawn(relay::serve(listener, upstream, limits, counts.clone()));
        }
        let (tap, rx, _) = LiveTap::new(opts.queue_capacity, subscriptions);
        let stop = Arc::new(AtomicBool::new(false));
        let thread_stop = stop.clone();
        let publisher = std::thread::Builder::new()
            .name("cartlab-live".into())
            .spawn(move || publish(&mut channels, &rx, &thread_stop))
            .map_err(|source| LiveError::Start { what: "the publishing thread", source })?;
        let live = LiveServer {
            addr,
            _context: ctx,
            runtime: Some(runtime),
            server: Some(server),
            publisher: Some(publisher),
            stop,
            counts,
        };
        Ok((live, tap))
    }

    /// The address clients connect to (the port chosen, when it was 0).
    pub fn local_addr(&self) -> SocketAddr {
        self.addr
    }

    /// Publishes what is queued, closes every client and stops the threads.
    pub fn finish(mut self) -> LiveSummary {
        self.finish_inner()
    }

    fn finish_inner(&mut self) -> LiveSummary {
        self.stop.store(true, Ordering::Relaxed);
        let unserialisable = self.publisher.take().map(|t| t.join().unwrap_or(0)).unwrap_or(0);
        if let (Some(runtime), Some(server)) = (self.runtime.as_ref(), self.server.take()) {
            let closing = server.stop();
            // A client that does not read would hold this for ever: the grace bounds it, and
            // the runtime's shutdown below drops whatever is left.
            runtime.block_on(async {
                let _ = tokio::time::timeout(SHUTDOWN_GRACE, closing.wait()).await;
            });
        }
        if let Some(runtime) = self.runtime.take() {
            runtime.shutdown_timeout(SHUTDOWN_GRACE);
        }
        LiveSummary {
            addr: self.addr,
            clients: self.counts.clients.load(Ordering::Relaxed),
            clients_stalled: self.counts.stalled.load(Ordering::Relaxed),
            handshakes_dropped: self.counts.handshake_dropped.load(Ordering::Relaxed),
            clients_refused: self.counts.refused.load(Ordering::Relaxed),
            unserialisable,
        }
    }
}

impl Drop for LiveServer {
    fn drop(&mut self) {
        if self.runtime.is_some() {
            self.finish_inner();
        }
    }
}

/// The publishing thread: records from the tap's queue onto the channels, until the engine
/// has gone (the queue's sender dropped) or the server is finished. Returns the records that
/// did not serialise.
fn publish(channels: &mut Channels, rx: &Receiver<RecordMsg>, stop: &AtomicBool) -> u64 {
    let mut unserialisable = 0;
    loop {
        match rx.recv_timeout(Duration::from_millis(100)) {
            Ok(msg) => {
                if channels.publish(&msg).is_err() {
                    unserialisable += 1;
                }
            }
            Err(RecvTimeoutError::Timeout) => {}
            Err(RecvTimeoutError::Disconnected) => return unserialisable,
        }
        if stop.load(Ordering::Relaxed) {
            // What the engine queued before it stopped still goes out.
            for msg in rx.try_iter() {
                if channels.publish(&msg).is_err() {
                    unserialisable += 1;
                }
            }
            return unserialisable;
        }
    }
}
