//! Carrying frames: a serial byte stream (`serialport`) or UDP datagrams (`std::net`), the
//! same on the console's side and on the emulator's. A transport turns bytes into decoded
//! messages (or the reason they are not one) and counts what it saw; the protocol rules —
//! Hello, sequence numbers, the watchdog — live above it (`backend`, `emulator`).
//!
//! Neither transport allocates once built: reads go into a fixed buffer and the codec holds
//! its own fixed frame buffer. Deadlines are read on the transport's [`Clock`] (the host's
//! unless a test gives it a manual one); the kernel's wait is for the time left until then.

use std::io::{self, Write};
use std::net::{SocketAddr, UdpSocket};
use std::os::fd::{AsRawFd, RawFd};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use serialport::{SerialPort, TTYPort};
use thiserror::Error;

use super::protocol::{CodecError, DecoderStats, FrameDecoder, MAX_FRAME_LEN, Message, decode_datagram, encode_frame};
use crate::clock::{Clock, RealClock};

/// A transport that cannot carry anything right now.
#[derive(Debug, Error)]
pub enum TransportError {
    /// The port or socket failed; for a serial port, it is reopened later.
    // `cause`, not `source`: the reason is part of this message, so an error chain
    // printed with `{:#}` does not repeat it.
    #[error("{what}: {cause}")]
    Io {
        /// What failed, as the message names it: the link's label (`serial /dev/ttyACM0`, `udp 0.0.0.0:9000 ↔ …`).
        what: String,
        /// The operating system's error.
        cause: io::Error,
    },
    /// Down, waiting to reopen.
    #[error("{0}: link down, waiting for it to come back")]
    Down(String),
    /// A message that could not be encoded into a frame (a field out of range).
    #[error(transparent)]
    Encode(#[from] CodecError),
}

/// What one `recv` produced.
pub type Received = Option<Result<Message, CodecError>>;

/// Frames in and out.
pub trait Transport: Send {
    /// Waits until `deadline` for the next frame and returns it decoded, or the reason it is
    /// not a message (already counted); `Ok(None)` if nothing came by then.
    fn recv(&mut self, deadline: Instant) -> Result<Received, TransportError>;
    /// Sends raw bytes: one frame, or anything at all when injecting faults (one datagram
    /// over UDP).
    fn send_bytes(&mut self, bytes: &[u8]) -> Result<(), TransportError>;
    /// Encodes and sends one message.
    fn send(&mut self, msg: &Message) -> Result<(), TransportError> {
        let mut frame = [0u8; MAX_FRAME_LEN];
        let n = encode_frame(msg, &mut frame)?;
        self.send_bytes(&frame[..n])
    }
    /// Everything decoded or rejected so far.
    fn decoder_stats(&self) -> DecoderStats;
    /// Frames not sent because the line could not take them at once (nobody reading).
    fn tx_dropped(&self) -> u64 {
        0
    }
    /// Datagrams from addresses other than the peer's (UDP only).
    fn foreign_datagrams(&self) -> u64 {
        0
    }
    /// Whether the link is up now.
    fn is_up(&self) -> bool {
        true
    }
    /// Times the link has come back after going down.
    fn reconnects(&self) -> u64 {
        0
    }
    /// "serial /dev/ttyACM0", "udp 0.0.0.0:9000 ↔ 10.0.0.2:9001".
    fn describe(&self) -> String;
}

// ---- serial -------------------------------------------------------------------------------------

/// A byte stream of frames over an open tty (a real serial port, or either end of a
/// pseudo-terminal pair).
pub struct StreamTransport {
    port: TTYPort,
    decoder: FrameDecoder,
    buf: [u8; 256],
    /// Bytes of `buf` not yet fed to the decoder.
    pos: usize,
    len: usize,
    tx_dropped: u64,
    label: String,
    clock: Box<dyn Clock>,
}

impl StreamTransport {
    /// Frames over the open tty `port`, named `label` in errors and in `describe`, on the host's clock.
    pub fn new(port: TTYPort, label: impl Into<String>) -> Self {
        Self {
            port,
            decoder: FrameDecoder::new(),
            buf: [0; 256],
            pos: 0,
            len: 0,
            tx_dropped: 0,
            label: label.into(),
            clock: Box::new(RealClock),
        }
    }

    /// Reads its deadlines on `clock`.
    pub fn with_clock(mut self, clock: Box<dyn Clock>) -> Self {
        self.clock = clock;
        self
    }

    fn io(&self, source: io::Error) -> TransportError {
        TransportError::Io { what: self.label.clone(), cause: source }
    }

    /// The next complete run among bytes already read.
    fn next_buffered(&mut self) -> Received {
        while self.pos < self.len {
            let b = self.buf[self.pos];
            self.pos += 1;
            if let Some(r) = self.decoder.feed(b) {
                return Some(r);
            }
        }
        None
    }
}

impl Transport for StreamTransport {
    fn recv(&mut self, deadline: Instant) -> Result<Received, TransportError> {
        let mut polled = false;
        loop {
            if let Some(r) = self.next_buffered() {
                return Ok(Some(r));
            }
            // Bytes that never make a frame (noise at the wrong baud rate: no 0x00 ever) must
            // not hold the loop past its deadline, or the watchdog would never run. One poll
            // always happens, so a deadline already past still reads what is there.
            if polled && self.clock.now() >= deadline {
                return Ok(None);
            }
            polled = true;
            // Our own ppoll and read rather than the port's `Read`: that one reports a hang-up
            // (the other end closed) before reading the bytes still waiting, which would lose
            // the last frames a bridge sent.
            let timeout = deadline.saturating_duration_since(self.clock.now());
            if !wait_readable(self.port.as_raw_fd(), timeout).map_err(|e| self.io(e))? {
                return Ok(None);
            }
            // SAFETY: reading into our own buffer, at most its length, from the port's open fd.
            let n = unsafe { libc::read(self.port.as_raw_fd(), self.buf.as_mut_ptr().cast(), self.buf.len()) };
            match n {
                0 => return Err(self.io(io::Error::new(io::ErrorKind::UnexpectedEof, "the other end closed"))),
                n if n > 0 => {
                    self.pos = 0;
                    self.len = n as usize;
                }
                _ => {
                    let e = io::Error::last_os_error();
                    if !matches!(e.kind(), io::ErrorKind::Interrupted | io::ErrorKind::WouldBlock) {
                        return Err(self.io(e));
                    }
                }
            }
        }
    }

    fn send_bytes(&mut self, bytes: &[u8]) -> Result<(), TransportError> {
        // Never wait for the line: a UART drains at its baud rate, so a full output buffer
        // means nobody is reading (a pty whose other end is not open). The frame is lost and
        // counted, as it would be on a wire; the loop goes on.
        self.port.set_timeout(Duration::ZERO).map_err(|e| self.io(e.into()))?;
        match self.port.write_all(bytes) {
            Ok(()) => Ok(()),
            Err(e) if matches!(e.kind(), io::ErrorKind::TimedOut | io::ErrorKind::WouldBlock) => {
                self.tx_dropped += 1;
                Ok(())
            }
            Err(e) => Err(self.io(e)),
        }
    }

    fn tx_dropped(&self) -> u64 {
        self.tx_dropped
    }

    fn decoder_stats(&self) -> DecoderStats {
        *self.decoder.stats()
    }

    fn describe(&self) -> String {
        self.label.clone()
    }
}

/// The console's serial link: a [`StreamTransport`] on a port named by path that is reopened
/// when it disappears and comes back (a USB bridge unplugged, an emulator restarted), without
/// restarting the console. While it is down, `recv` and `send` fail at once with
/// [`TransportError::Down`] and the engine sits in its watchdog state.
pub struct SerialLink {
    path: PathBuf,
    baud: u32,
    stream: Option<StreamTransport>,
    /// Counters carried over from the streams of earlier connections.
    past: DecoderStats,
    past_tx_dropped: u64,
    last_attempt: Option<Instant>,
    reconnects: u64,
    label: String,
    clock: Box<dyn Clock>,
}

/// How often a vanished port is looked for again.
const REOPEN_INTERVAL: Duration = Duration::from_millis(200);

impl SerialLink {
    /// Opens `path` at `baud` (8N1, no flow control) and flushes whatever was waiting in it.
    pub fn open(path: &Path, baud: u32) -> Result<Self, TransportError> {
        let label = format!("serial {}", path.display());
        let stream = Self::open_stream(path, baud, &label, &RealClock)?;
        Ok(Self {
            path: path.to_path_buf(),
            baud,
            stream: Some(stream),
            past: DecoderStats::default(),
            past_tx_dropped: 0,
            last_attempt: None,
            reconnects: 0,
            label,
            clock: Box::new(RealClock),
        })
    }

    /// Reads its deadlines and reopen schedule on `clock`.
    pub fn with_clock(mut self, clock: Box<dyn Clock>) -> Self {
        self.stream = self.stream.map(|s| s.with_clock(clock.clone_box()));
        self.clock = clock;
        self
    }

    fn open_stream(path: &Path, baud: u32, label: &str, clock: &dyn Clock) -> Result<StreamTransport, TransportError> {
        let io = |source: io::Error| TransportError::Io { what: label.to_string(), cause: source };
        let port = serialport::new(path.to_string_lossy(), baud)
            .data_bits(serialport::DataBits::Eight)
            .parity(serialport::Parity::None)
            .stop_bits(serialport::StopBits::One)
            .flow_control(serialport::FlowControl::None)
            .timeout(Duration::ZERO)
            .open_native()
            .map_err(|e| io(e.into()))?;
        // Bytes queued before we opened are from another session (or none): start clean. A
        // pty refuses the flush on some kernels, which is harmless.
        let _ = port.clear(serialport::ClearBuffer::Input);
        Ok(StreamTransport::new(port, label).with_clock(clock.clone_box()))
    }

    /// Reopens the port if it is down and it is time to look again; `Ok` when up.
    fn ensure_up(&mut self) -> Result<&mut StreamTransport, TransportError> {
        if self.stream.is_none() {
            let now = self.clock.now();
            if self.last_attempt.is_none_or(|t| now.duration_since(t) >= REOPEN_INTERVAL) {
                self.last_attempt = Some(now);
                if let Ok(s) = Self::open_stream(&self.path, self.baud, &self.label, self.clock.as_ref()) {
                    self.stream = Some(s);
                    self.reconnects += 1;
                }
            }
        }
        self.stream.as_mut().ok_or_else(|| TransportError::Down(self.label.clone()))
    }

    /// Drops a failed stream, keeping its counters.
    fn fail(&mut self, e: TransportError) -> TransportError {
        if let Some(s) = self.stream.take() {
            let d = s.decoder_stats();
            self.past = add_stats(&self.past, &d);
            self.past_tx_dropped += s.tx_dropped();
        }
        self.last_attempt = Some(self.clock.now());
        e
    }
}

fn add_stats(a: &DecoderStats, b: &DecoderStats) -> DecoderStats {
    DecoderStats {
        frames_ok: a.frames_ok + b.frames_ok,
        crc_errors: a.crc_errors + b.crc_errors,
        framing_errors: a.framing_errors + b.framing_errors,
        decode_errors: a.decode_errors + b.decode_errors,
        overlong: a.overlong + b.overlong,
        bytes_discarded: a.bytes_discarded + b.bytes_discarded,
    }
}

impl Transport for SerialLink {
    fn recv(&mut self, deadline: Instant) -> Result<Received, TransportError> {
        let r = self.ensure_up()?.recv(deadline);
        r.map_err(|e| self.fail(e))
    }

    fn send_bytes(&mut self, bytes: &[u8]) -> Result<(), TransportError> {
        let r = self.ensure_up()?.send_bytes(bytes);
        r.map_err(|e| self.fail(e))
    }

    fn decoder_stats(&self) -> DecoderStats {
        match &self.stream {
            Some(s) => add_stats(&self.past, &s.decoder_stats()),
            None => self.past,
        }
    }

    fn is_up(&self) -> bool {
        self.stream.is_some()
    }

    fn tx_dropped(&self) -> u64 {
        self.past_tx_dropped + self.stream.as_ref().map_or(0, |s| s.tx_dropped())
    }

    fn reconnects(&self) -> u64 {
        self.reconnects
    }

    fn describe(&self) -> String {
        self.label.clone()
    }
}

/// Waits until `fd` is readable or `timeout` passes (`Ok(false)`). `ppoll` takes a
/// nanosecond timeout; `SO_RCVTIMEO` would not do: Linux rounds it up to whole jiffies (up to
/// 4 ms), longer than the watchdog.
fn wait_readable(fd: RawFd, timeout: Duration) -> io::Result<bool> {
    let ts = libc::timespec {
        tv_sec: timeout.as_secs().min(i64::MAX as u64) as libc::time_t,
        tv_nsec: libc::c_long::from(timeout.subsec_nanos() as i32),
    };
    let mut pfd = libc::pollfd { fd, events: libc::POLLIN, revents: 0 };
    // SAFETY: one valid pollfd we own, a valid timespec, no signal mask.
    let n = unsafe { libc::ppoll(&mut pfd, 1, &ts, std::ptr::null()) };
    match n {
        0 => Ok(false),
        n if n > 0 => Ok(true),
        _ => {
            let e = io::Error::last_os_error();
            // A signal (a shutdown among them): nothing to read, so that the caller looks at
            // its stop flag. Reporting "readable" here sent a blocking read into a line with
            // nothing on it, where SIGTERM then never ended the emulator.
            if e.kind() == io::ErrorKind::Interrupted { Ok(false) } else { Err(e) }
        }
    }
}

// ---- UDP ----------------------------------------------------------------------------------------

/// One frame per datagram to and from one peer. Datagrams from any other address are dropped
/// and counted (rigs/README.md, "Carriage").
pub struct DatagramTransport {
    socket: UdpSocket,
    peer: SocketAddr,
    stats: DecoderStats,
    foreign: u64,
    /// Larger than any frame, so an oversized datagram is seen as such rather than cut to fit.
    buf: [u8; 512],
    label: String,
    clock: Box<dyn Clock>,
}

impl DatagramTransport {
    /// Binds `bind` and talks to `peer`.
    pub fn bind(bind: SocketAddr, peer: SocketAddr) -> Result<Self, TransportError> {
        let label = format!("udp {bind} ↔ {peer}");
        let socket =
            UdpSocket::bind(bind).map_err(|source| TransportError::Io { what: label.clone(), cause: source })?;
        Self::new(socket, peer)
    }

    /// Uses a bound socket (made non-blocking: waiting is `ppoll`'s job).
    pub fn new(socket: UdpSocket, peer: SocketAddr) -> Result<Self, TransportError> {
        let local = socket.local_addr().map(|a| a.to_string()).unwrap_or_else(|_| "?".into());
        socket
            .set_nonblocking(true)
            .map_err(|source| TransportError::Io { what: format!("udp {local}"), cause: source })?;
        Ok(Self {
            socket,
            peer,
            stats: DecoderStats::default(),
            foreign: 0,
            buf: [0; 512],
            label: format!("udp {local} ↔ {peer}"),
            clock: Box::new(RealClock),
        })
    }

    /// Reads its deadlines on `clock`.
    pub fn with_clock(mut self, clock: Box<dyn Clock>) -> Self {
        self.clock = clock;
        self
    }

    /// The address the socket is bound to, its port resolved (the one the peer sends to).
    pub fn local_addr(&self) -> io::Result<SocketAddr> {
        self.socket.local_addr()
    }

    fn io(&self, source: io::Error) -> TransportError {
        TransportError::Io { what: self.label.clone(), cause: source }
    }
}

impl Transport for DatagramTransport {
    fn recv(&mut self, deadline: Instant) -> Result<Received, TransportError> {
        loop {
            match self.socket.recv_from(&mut self.buf) {
                Ok((n, from)) => {
                    if from != self.peer {
                        self.foreign += 1;
                        // A stranger flooding the port must not hold the loop past its deadline.
                        if self.clock.now() >= deadline {
                            return Ok(None);
                        }
                        continue;
                    }
                    let datagram = &self.buf[..n];
                    let r = decode_datagram(datagram);
                    // Every byte but a final delimiter (rigs/README.md, "Counters").
                    self.stats.record(&r, n - usize::from(datagram.last() == Some(&0)));
                    return Ok(Some(r));
                }
                Err(e) if e.kind() == io::ErrorKind::WouldBlock => {
                    let timeout = deadline.saturating_duration_since(self.clock.now());
                    if !wait_readable(self.socket.as_raw_fd(), timeout).map_err(|e| self.io(e))? {
                        return Ok(None);
                    }
                }
                Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
                // An ICMP "port unreachable" from an earlier send (the peer not listening yet)
                // surfaces here on Linux; it is not a broken socket.
                Err(e) if e.kind() == io::ErrorKind::ConnectionRefused => {}
                Err(e) => return Err(self.io(e)),
            }
        }
    }

    fn send_bytes(&mut self, bytes: &[u8]) -> Result<(), TransportError> {
        match self.socket.send_to(bytes, self.peer) {
            Ok(_) => Ok(()),
            // Nobody listening at the peer yet: the datagram is lost, as on any network.
            Err(e) if e.kind() == io::ErrorKind::ConnectionRefused => Ok(()),
            Err(e) => Err(self.io(e)),
        }
    }

    fn decoder_stats(&self) -> DecoderStats {
        self.stats
    }

    fn foreign_datagrams(&self) -> u64 {
        self.foreign
    }

    fn describe(&self) -> String {
        self.label.clone()
    }
}
