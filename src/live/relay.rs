//! The live view's public socket. The SDK's server already keeps a slow client from slowing the
//! others (each client has its own bounded queue, and one that falls behind loses its oldest
//! messages), but it never closes a client that stopped reading: its connection, its queue and
//! the kernel's buffers stay for the session. So clients do not reach the SDK directly: each
//! connection on the public address is relayed, byte for byte, to the SDK's server on a
//! loopback port of its own, and the relay closes a connection (with a reset, so the kernel
//! lets go of what it buffered) once its client has taken no bytes for the stall limit. The
//! SDK then sees the connection end and forgets the client, as for one that left.

use std::io;
use std::net::SocketAddr;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Duration;

use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::{TcpListener, TcpStream};

/// Bytes the relay moves towards a client per write; a client that cannot take this much in
/// the stall limit is stalled.
const CHUNK_BYTES: usize = 64 * 1024;
/// The kernel's send buffer towards a client (Linux doubles it). Without a cap it grows to
/// megabytes: seconds of a 1 kHz session held for a client that stopped reading, and as many
/// seconds before a stall shows. A quarter of a second of the full stream at 1 MB/s, still
/// 5 MB/s over a 50 ms round trip.
const CLIENT_SEND_BUFFER_BYTES: usize = 256 * 1024;

/// What the relay saw, for the session's summary.
#[derive(Debug, Default)]
pub struct RelayCounts {
    /// Connections accepted.
    pub clients: AtomicU64,
    /// Connections closed because their client took nothing for the stall limit.
    pub stalled: AtomicU64,
}

/// Accepts clients on `listener` and relays each to the SDK's server at `upstream`, until the
/// runtime is shut down (which drops every connection).
pub async fn serve(listener: TcpListener, upstream: SocketAddr, stall_limit: Duration, counts: Arc<RelayCounts>) {
    loop {
        let Ok((client, _)) = listener.accept().await else {
            // A full file table or the like: wait rather than spin, then accept again.
            tokio::time::sleep(Duration::from_millis(100)).await;
            continue;
        };
        counts.clients.fetch_add(1, Ordering::Relaxed);
        let counts = counts.clone();
        tokio::spawn(async move {
            if let Err(Stalled) = relay(client, upstream, stall_limit).await {
                counts.stalled.fetch_add(1, Ordering::Relaxed);
            }
        });
    }
}

/// The client took nothing for the stall limit.
#[derive(Debug)]
struct Stalled;

/// One connection: client → server as it comes (subscriptions, the handshake), server →
/// client under the stall limit. Ends when either side closes, or on a stall.
async fn relay(client: TcpStream, upstream: SocketAddr, stall_limit: Duration) -> Result<(), Stalled> {
    let Ok(server) = TcpStream::connect(upstream).await else { return Ok(()) };
    // Messages are small and live: Nagle's delay would only add latency.
    let _ = client.set_nodelay(true);
    let _ = server.set_nodelay(true);
    let _ = socket2::SockRef::from(&client).set_send_buffer_size(CLIENT_SEND_BUFFER_BYTES);
    let (mut client_rx, mut client_tx) = client.into_split();
    let (mut server_rx, mut server_tx) = server.into_split();
    let inbound = tokio::io::copy(&mut client_rx, &mut server_tx);
    let outbound = async {
        let mut buf = vec![0u8; CHUNK_BYTES];
        loop {
            let n = match server_rx.read(&mut buf).await {
                Ok(0) | Err(_) => return Ok::<(), Stalled>(()),
                Ok(n) => n,
            };
            match tokio::time::timeout(stall_limit, client_tx.write_all(&buf[..n])).await {
                Ok(Ok(())) => {}
                Ok(Err(_)) => return Ok(()),
                Err(_) => return Err(Stalled),
            }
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

/// The listener of the public address, bound now (so a taken port is an error before the
/// session starts), for the runtime to take over.
pub fn bind(addr: SocketAddr) -> io::Result<std::net::TcpListener> {
    let listener = std::net::TcpListener::bind(addr)?;
    listener.set_nonblocking(true)?;
    Ok(listener)
}
