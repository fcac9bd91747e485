//! Where an emulated bridge's link comes from ([`EmulatorPort`]): a pseudo-terminal the
//! console opens as a serial port ([`PtyPort`]) or a UDP socket ([`UdpPort`]); asked again
//! after a cut when the emulator reconnects.

use std::path::{Path, PathBuf};

use serialport::{SerialPort, TTYPort};

use super::emulator_error::EmulatorError;
use super::transport::{DatagramTransport, StreamTransport, Transport, TransportError};

/// Where the emulator's link comes from; asked again after a cut when it reconnects.
pub trait EmulatorPort: Send {
    /// A new link to the console, as a transport: at start, and again after each cut.
    fn connect(&mut self) -> Result<Box<dyn Transport>, EmulatorError>;
    /// The cut: whatever the other side holds stops working.
    fn disconnect(&mut self) {}
    /// What to tell the operator ("pty /dev/pts/4 (link /tmp/cart0)").
    fn describe(&self) -> String;
}

/// A pseudo-terminal: the emulator holds the master, the console opens the slave's path.
/// With `link`, a symlink at that path always points at the current slave, so the console can
/// reopen the same path after a reconnect.
pub struct PtyPort {
    link: Option<PathBuf>,
    /// The slave end is held open so that the pty lives until the console opens it.
    slave: Option<TTYPort>,
    slave_path: Option<PathBuf>,
    /// Called with the slave's path each time a pty is made.
    on_path: Option<PathCallback>,
}

/// Told the slave's path each time a pty is made.
type PathCallback = Box<dyn FnMut(&Path) + Send>;

impl PtyPort {
    /// A pty port that makes its first pty at `connect`; with `link`, that path is kept pointing at the slave.
    pub fn new(link: Option<PathBuf>) -> Self {
        Self { link, slave: None, slave_path: None, on_path: None }
    }
    /// Calls `f` with the slave's path whenever a pty is made (first connect and reconnects).
    pub fn on_path(mut self, f: impl FnMut(&Path) + Send + 'static) -> Self {
        self.on_path = Some(Box::new(f));
        self
    }
    /// The path of the latest pty's slave, the one the console opens (`None` before the first `connect`).
    pub fn slave_path(&self) -> Option<&Path> {
        self.slave_path.as_deref()
    }
    fn remove_link(&self) {
        if let Some(link) = &self.link
            && link.symlink_metadata().is_ok_and(|m| m.file_type().is_symlink())
        {
            let _ = std::fs::remove_file(link);
        }
    }
}

impl EmulatorPort for PtyPort {
    fn connect(&mut self) -> Result<Box<dyn Transport>, EmulatorError> {
        let (master, slave) = TTYPort::pair().map_err(|e| EmulatorError::Pty(e.to_string()))?;
        let path = slave.name().map(PathBuf::from).ok_or_else(|| EmulatorError::Pty("the slave has no name".into()))?;
        if let Some(link) = &self.link {
            if link.exists() && !link.symlink_metadata().is_ok_and(|m| m.file_type().is_symlink()) {
                return Err(EmulatorError::Pty(format!(
                    "{} exists and is not a symlink: not replaced",
                    link.display()
                )));
            }
            self.remove_link();
            std::os::unix::fs::symlink(&path, link)
                .map_err(|e| EmulatorError::Pty(format!("symlink {}: {e}", link.display())))?;
        }
        if let Some(f) = &mut self.on_path {
            f(&path);
        }
        self.slave = Some(slave);
        self.slave_path = Some(path.clone());
        Ok(Box::new(StreamTransport::new(master, format!("pty {}", path.display()))))
    }

    fn disconnect(&mut self) {
        // The master goes with the transport; the slave here too, so the console's end
        // hangs up.
        self.slave = None;
        self.remove_link();
    }

    fn describe(&self) -> String {
        match (&self.slave_path, &self.link) {
            (Some(p), Some(l)) => format!("pty {} (link {})", p.display(), l.display()),
            (Some(p), None) => format!("pty {}", p.display()),
            _ => "pty".into(),
        }
    }
}

impl Drop for PtyPort {
    fn drop(&mut self) {
        self.remove_link();
    }
}

/// UDP: one bound socket, the console at `peer`.
pub struct UdpPort {
    socket: std::net::UdpSocket,
    peer: std::net::SocketAddr,
}

impl UdpPort {
    /// Binds a socket at `bind`, to talk to the console at `peer`.
    pub fn bind(bind: std::net::SocketAddr, peer: std::net::SocketAddr) -> Result<Self, EmulatorError> {
        let socket = std::net::UdpSocket::bind(bind)
            .map_err(|source| TransportError::Io { what: format!("udp bind {bind}"), cause: source })?;
        Ok(Self::new(socket, peer))
    }
    /// A socket bound already (its port known before the emulator starts).
    pub fn new(socket: std::net::UdpSocket, peer: std::net::SocketAddr) -> Self {
        Self { socket, peer }
    }
    /// The address the socket is bound to (where the console sends its Commands and Pings).
    pub fn local_addr(&self) -> std::io::Result<std::net::SocketAddr> {
        self.socket.local_addr()
    }
}

impl EmulatorPort for UdpPort {
    fn connect(&mut self) -> Result<Box<dyn Transport>, EmulatorError> {
        let io = |source| TransportError::Io { what: "udp".into(), cause: source };
        // Whatever arrived while cut was never received: drop it.
        self.socket.set_nonblocking(true).map_err(io)?;
        let mut buf = [0u8; 512];
        while self.socket.recv_from(&mut buf).is_ok() {}
        let s = self.socket.try_clone().map_err(io)?;
        Ok(Box::new(DatagramTransport::new(s, self.peer)?))
    }
    fn describe(&self) -> String {
        let local = self.socket.local_addr().map(|a| a.to_string()).unwrap_or_default();
        format!("udp {local} → console {}", self.peer)
    }
}
