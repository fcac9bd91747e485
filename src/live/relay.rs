//! The live view's public socket. The SDK's server already keeps a slow client from slowing the
//! others (each client has its own bounded queue, and one that falls behind loses its oldest
//! messages), but it never closes a client that stopped reading: its connection, its queue and
//! the kernel's buffers stay for the session. So clients do not reach the SDK directly: each
//! connection on the public address is relayed, byte for byte, to the SDK's server on a
//! loopback port of its own, and the relay closes a connection (with a reset, so the kernel
//! lets go of what it buffered) once its client has taken no bytes for the stall limit. The
//! SDK then sees the connection end and forgets the client, as for one that left.
//!
//! Two more guards keep idle sockets from starving real viewers (issue 27: 400 connections
//! that never sent a handshake made every later viewer fail): a connection whose WebSocket
//! handshake has not completed (the SDK's first bytes back) within the handshake limit is
//! closed, and at most [`MAX_PENDING`] may wait for theirs at once — a new one evicts the
//! oldest, since a real viewer completes its handshake in milliseconds; and at most
//! [`MAX_CLIENTS`] viewers are relayed past their handshake, a further connection refused at
//! once. Each is
//! counted in the session's `live_view` summary.

use std::collections::VecDeque;
use std::io;
use std::net::SocketAddr;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::{TcpListener, TcpStream};

use super::subprotocol;

/// Bytes the relay moves towards a client per write; a client that cannot take this much in
/// the stall limit is stalled.
const CHUNK_BYTES: usize = 64 * 1024;
/// The kernel's send buffer towards a client (Linux doubles it). Without a cap it grows to
/// megabytes: seconds of a 1 kHz session held for a client that stopped reading, and as many
/// seconds before a stall shows. A quarter of a second of the full stream at 1 MB/s, still
/// 5 MB/s over a 50 ms round trip.
const CLIENT_SEND_BUFFER_BYTES: usize = 256 * 1024;

/// Connections past their handshake at once (viewers); a further one is refused.
pub const MAX_CLIENTS: u64 = 64;
/// Connections waiting for their handshake at once; a further one evicts the oldest.
pub const MAX_PENDING: usize = 16;

/// What the relay saw, for the session's summary.
#[derive(Debug, Default)]
pub struct RelayCounts {
    /// Viewers: connections whose WebSocket handshake completed (a refused, evicted or
    /// timed-out connection is counted apart, below).
    pub clients: AtomicU64,
    /// Connections closed because their client took nothing for the stall limit.
    pub stalled: AtomicU64,
    /// Connections closed because their handshake did not complete in time, or evicted
    /// waiting for it by a newer one.
    pub handshake_dropped: AtomicU64,
    /// Connections refused because [`MAX_CLIENTS`] were past their handshake.
    pub refused: AtomicU64,
    /// Connections past their handshake now.
    open: AtomicU64,
}

/// The limits of [`serve`].
#[derive(Debug, Clone, Copy)]
pub struct RelayLimits {
    /// A client that takes no bytes for this long is disconnected.
    pub stall: Duration,
    /// A connection whose handshake has not completed in this long is closed.
    pub handshake: Duration,
}

/// Connections waiting for their handshake, oldest first, each with the handle that ends it.
type Pending = Arc<Mutex<VecDeque<(u64, tokio::task::AbortHandle)>>>;

/// Accepts clients on `listener` and relays each to the SDK's server at `upstream`, until the
/// runtime is shut down (which drops every connection).
pub async fn serve(listener: TcpListener, upstream: SocketAddr, limits: RelayLimits, counts: Arc<RelayCounts>) {
    let pending: Pending = Arc::default();
    for id in 0u64.. {
        let Ok((client, _)) = listener.accept().await else {
            // A full file table or the like: wait rather than spin, then accept again.
            tokio::time::sleep(Duration::from_millis(100)).await;
            continue;
        };
        if counts.open.load(Ordering::Relaxed) >= MAX_CLIENTS {
            counts.refused.fetch_add(1, Ordering::Relaxed);
            let _ = client.set_zero_linger();
            continue;
        }
        let task_counts = counts.clone();
        let task_pending = pending.clone();
        // The list is held from before the task exists until it is on it: a task that ends or
        // completes its handshake at once then takes itself off after, never before, it was put
        // on (a stale entry would later evict a viewer that is watching).
        let Ok(mut waiting) = pending.lock() else { continue };
        let task = tokio::spawn(async move {
            let relayed = Relayed { counts: task_counts.clone(), on: AtomicBool::new(false) };
            let handshaken = || {
                forget(&task_pending, id);
                relayed.begin();
            };
            match relay(client, upstream, limits, handshaken).await {
                Ok(()) => {}
                Err(Closed::Stalled) => {
                    task_counts.stalled.fetch_add(1, Ordering::Relaxed);
                }
                Err(Closed::NoHandshake) => {
                    task_counts.handshake_dropped.fetch_add(1, Ordering::Relaxed);
                }
            }
            forget(&task_pending, id);
        });
        waiting.push_back((id, task.abort_handle()));
        while waiting.len() > MAX_PENDING {
            if let Some((_, oldest)) = waiting.pop_front() {
                // Aborting drops its sockets (and its `Relayed`): the SDK sees the end.
                oldest.abort();
                counts.handshake_dropped.fetch_add(1, Ordering::Relaxed);
            }
        }
    }
}

/// Takes connection `id` off the waiting list (its handshake completed, or it ended).
fn forget(pending: &Pending, id: u64) {
    if let Ok(mut waiting) = pending.lock() {
        waiting.retain(|(i, _)| *i != id);
    }
}

/// One connection past its handshake, counted in `open` from then until it ends (its task
/// finished or aborted).
struct Relayed {
    counts: Arc<RelayCounts>,
    on: AtomicBool,
}

impl Relayed {
    fn begin(&self) {
        if !self.on.swap(true, Ordering::Relaxed) {
            self.counts.open.fetch_add(1, Ordering::Relaxed);
            self.counts.clients.fetch_add(1, Ordering::Relaxed);
        }
    }
}

impl Drop for Relayed {
    fn drop(&mut self) {
        if self.on.load(Ordering::Relaxed) {
            self.counts.open.fetch_sub(1, Ordering::Relaxed);
        }
    }
}

/// Why the relay closed a connection itself.
#[derive(Debug)]
enum Closed {
    /// The client took nothing for the stall limit.
    Stalled,
    /// The handshake did not complete in time.
    NoHandshake,
}

/// One connection: the client's upgrade request read whole within the handshake limit and
/// passed on offering the SDK's subprotocol (module `subprotocol`: a legacy client's request
/// renamed), then client → server as it comes (subscriptions); server → client under the
/// stall limit, the SDK's answer to the upgrade within the handshake limit (`handshaken` is
/// called then; renamed back for a legacy client). Ends when either side closes, or on a stall
/// or a handshake that never completes.
async fn relay(
    mut client: TcpStream,
    upstream: SocketAddr,
    limits: RelayLimits,
    handshaken: impl FnOnce(),
) -> Result<(), Closed> {
    let request = match tokio::time::timeout(limits.handshake, read_head(&mut client)).await {
        Ok(Some(r)) => r,
        // Closed, or no HTTP head: nothing to relay.
        Ok(None) => return Ok(()),
        Err(_) => return Err(Closed::NoHandshake),
    };
    let (head, rest) = request.split_at(request.len() - request.rest);
    let renamed = subprotocol::offer_to_sdk(head);
    let legacy = renamed.is_some();
    let Ok(mut server) = TcpStream::connect(upstream).await else { return Ok(()) };
    if server.write_all(renamed.as_deref().unwrap_or(head)).await.is_err() || server.write_all(rest).await.is_err() {
        return Ok(());
    }
    // Messages are small and live: Nagle's delay would only add latency.
    let _ = client.set_nodelay(true);
    let _ = server.set_nodelay(true);
    let _ = socket2::SockRef::from(&client).set_send_buffer_size(CLIENT_SEND_BUFFER_BYTES);
    let (mut client_rx, mut client_tx) = client.into_split();
    let (mut server_rx, mut server_tx) = server.into_split();
    let inbound = tokio::io::copy(&mut client_rx, &mut server_tx);
    let outbound = async {
        let mut buf = vec![0u8; CHUNK_BYTES];
        // The SDK answers a complete upgrade request at once: nothing back within the limit is
        // a server that never will.
        let answer = match tokio::time::timeout(limits.handshake, read_answer(&mut server_rx, &mut buf, legacy)).await {
            Ok(Some(a)) => a,
            Ok(None) => return Ok::<(), Closed>(()),
            Err(_) => return Err(Closed::NoHandshake),
        };
        handshaken();
        let mut next: &[u8] = &answer;
        loop {
            match tokio::time::timeout(limits.stall, client_tx.write_all(next)).await {
                Ok(Ok(())) => {}
                Ok(Err(_)) => return Ok(()),
                Err(_) => return Err(Closed::Stalled),
            }
            let n = match server_rx.read(&mut buf).await {
                Ok(0) | Err(_) => return Ok(()),
                Ok(n) => n,
            };
            next = &buf[..n];
        }
    };
    let outcome = tokio::select! {
        _ = inbound => Ok(()),
        r = outbound => r,
    };
    if outcome.is_err() {
        // A reset rather than a FIN: the data queued for a client that does not read would
        // otherwise keep the connection half-open until the kernel gives up on it.
        let _ = AsRef::<TcpStream>::as_ref(&client_tx).set_zero_linger();
    }
    outcome
}

/// Bytes read up to and past the end of an HTTP head: the last `rest` of them follow it.
struct Head {
    bytes: Vec<u8>,
    rest: usize,
}

impl std::ops::Deref for Head {
    type Target = [u8];
    fn deref(&self) -> &[u8] {
        &self.bytes
    }
}

/// Reads from `from` until an HTTP head is whole; `None` if the stream ends first or the head
/// grows past `subprotocol::MAX_HEAD_BYTES`.
async fn read_head<R: tokio::io::AsyncRead + Unpin>(from: &mut R) -> Option<Head> {
    let mut bytes = Vec::with_capacity(1024);
    let mut buf = [0u8; 2048];
    loop {
        if let Some(end) = subprotocol::head_end(&bytes) {
            let rest = bytes.len() - end;
            return Some(Head { bytes, rest });
        }
        if bytes.len() > subprotocol::MAX_HEAD_BYTES {
            return None;
        }
        match from.read(&mut buf).await {
            Ok(0) | Err(_) => return None,
            Ok(n) => bytes.extend_from_slice(&buf[..n]),
        }
    }
}

/// The SDK's first bytes, its answer to the upgrade: as they come (one read into `buf`), or for
/// a legacy client the whole head renamed back (module `subprotocol`) and whatever followed it.
async fn read_answer<R: tokio::io::AsyncRead + Unpin>(from: &mut R, buf: &mut [u8], legacy: bool) -> Option<Vec<u8>> {
    if !legacy {
        return match from.read(buf).await {
            Ok(0) | Err(_) => None,
            Ok(n) => Some(buf[..n].to_vec()),
        };
    }
    let answer = read_head(from).await?;
    let (head, rest) = answer.split_at(answer.len() - answer.rest);
    let mut out = subprotocol::answer_legacy(head);
    out.extend_from_slice(rest);
    Some(out)
}

/// The listener of the public address, bound now (so a taken port is an error before the
/// session starts), for the runtime to take over.
pub fn bind(addr: SocketAddr) -> io::Result<std::net::TcpListener> {
    let listener = std::net::TcpListener::bind(addr)?;
    listener.set_nonblocking(true)?;
    Ok(listener)
}
