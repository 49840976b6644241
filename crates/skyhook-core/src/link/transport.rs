//! Datagram transports under a MAVLink link: UDP with explicit addressing, and an in-memory
//! channel for lockstep tests. Like rust-mavlink's `MavConnection`, the link above sees one
//! interface whatever carries the bytes.
//!
//! Every transport is non-blocking: the owner polls it from its own loop (the gateway's thread,
//! the simulator's step) and decides about timing itself.

use std::collections::VecDeque;
use std::io;
use std::net::{SocketAddr, UdpSocket};
use std::sync::{Arc, Mutex};

/// Largest datagram accepted (bytes); a MAVLink 2 frame is at most 280.
pub const MAX_DATAGRAM: usize = 2048;

/// Why a transport could not send or receive.
#[derive(Debug, thiserror::Error)]
pub enum TransportError {
    /// The operating system refused (bind, send, receive).
    #[error("{context}: {source}")]
    Io {
        /// What was being done, e.g. `bind 127.0.0.1:14540`.
        context: String,
        /// The operating system's error.
        source: io::Error,
    },
    /// The other end of an in-memory link is gone.
    #[error("in-memory link closed")]
    Closed,
}

/// A non-blocking datagram transport to one peer.
pub trait Transport: Send {
    /// Sends one datagram to the peer.
    fn send(&mut self, datagram: &[u8]) -> Result<(), TransportError>;
    /// Receives one pending datagram into `buf` (replacing its contents); `Ok(false)` when none
    /// is pending.
    fn try_recv(&mut self, buf: &mut Vec<u8>) -> Result<bool, TransportError>;
    /// Datagrams dropped because they came from someone other than the peer.
    fn foreign_datagrams(&self) -> u64 {
        0
    }
}

/// A non-blocking UDP socket bound to `local`.
fn bind_nonblocking(local: SocketAddr) -> Result<UdpSocket, TransportError> {
    let socket = UdpSocket::bind(local).map_err(|source| TransportError::Io {
        context: format!("bind {local}"),
        source,
    })?;
    socket
        .set_nonblocking(true)
        .map_err(|source| TransportError::Io {
            context: format!("set {local} non-blocking"),
            source,
        })?;
    Ok(socket)
}

/// UDP bound to a local address, talking to one fixed remote address. Datagrams from any other
/// source are dropped and counted: this link never answers "whoever sent last".
#[derive(Debug)]
pub struct UdpTransport {
    socket: UdpSocket,
    remote: SocketAddr,
    foreign: u64,
}

impl UdpTransport {
    /// Binds `local` and addresses every datagram to `remote`.
    pub fn bind(local: SocketAddr, remote: SocketAddr) -> Result<UdpTransport, TransportError> {
        Ok(UdpTransport {
            socket: bind_nonblocking(local)?,
            remote,
            foreign: 0,
        })
    }

    /// The bound local address (useful when binding port 0).
    pub fn local_addr(&self) -> Option<SocketAddr> {
        self.socket.local_addr().ok()
    }

    /// The peer's address.
    pub fn remote(&self) -> SocketAddr {
        self.remote
    }
}

impl Transport for UdpTransport {
    fn send(&mut self, datagram: &[u8]) -> Result<(), TransportError> {
        match self.socket.send_to(datagram, self.remote) {
            Ok(_) => Ok(()),
            // Nobody listening yet (ICMP port unreachable) or a full buffer: UDP semantics,
            // the datagram is lost, the link carries on.
            Err(e)
                if matches!(
                    e.kind(),
                    io::ErrorKind::ConnectionRefused | io::ErrorKind::WouldBlock
                ) =>
            {
                Ok(())
            }
            Err(source) => Err(TransportError::Io {
                context: format!("send to {}", self.remote),
                source,
            }),
        }
    }

    fn try_recv(&mut self, buf: &mut Vec<u8>) -> Result<bool, TransportError> {
        buf.resize(MAX_DATAGRAM, 0);
        loop {
            match self.socket.recv_from(buf) {
                Ok((n, from)) => {
                    if from != self.remote {
                        self.foreign += 1;
                        continue;
                    }
                    buf.truncate(n);
                    return Ok(true);
                }
                Err(e) if e.kind() == io::ErrorKind::WouldBlock => {
                    buf.clear();
                    return Ok(false);
                }
                // A previous send hit a closed port; not an error of this receive.
                Err(e) if e.kind() == io::ErrorKind::ConnectionRefused => continue,
                Err(source) => {
                    buf.clear();
                    return Err(TransportError::Io {
                        context: "receive".to_string(),
                        source,
                    });
                }
            }
        }
    }

    fn foreign_datagrams(&self) -> u64 {
        self.foreign
    }
}

/// A receive-only UDP socket that accepts datagrams from any sender: for sources whose address
/// is not known in advance (motion capture), where the frames' own system id identifies them.
/// Sending on it is an error.
#[derive(Debug)]
pub struct UdpListener {
    socket: UdpSocket,
}

impl UdpListener {
    /// Binds `local`.
    pub fn bind(local: SocketAddr) -> Result<UdpListener, TransportError> {
        Ok(UdpListener {
            socket: bind_nonblocking(local)?,
        })
    }

    /// The bound local address.
    pub fn local_addr(&self) -> Option<SocketAddr> {
        self.socket.local_addr().ok()
    }
}

impl Transport for UdpListener {
    fn send(&mut self, _datagram: &[u8]) -> Result<(), TransportError> {
        Err(TransportError::Io {
            context: "send on a receive-only socket".into(),
            source: io::Error::from(io::ErrorKind::Unsupported),
        })
    }

    fn try_recv(&mut self, buf: &mut Vec<u8>) -> Result<bool, TransportError> {
        buf.resize(MAX_DATAGRAM, 0);
        match self.socket.recv_from(buf) {
            Ok((n, _)) => {
                buf.truncate(n);
                Ok(true)
            }
            Err(e) if e.kind() == io::ErrorKind::WouldBlock => {
                buf.clear();
                Ok(false)
            }
            Err(source) => {
                buf.clear();
                Err(TransportError::Io {
                    context: "receive".to_string(),
                    source,
                })
            }
        }
    }
}

type Queue = Arc<Mutex<VecDeque<Vec<u8>>>>;

/// One end of an in-memory datagram link (see [`memory_pair`]).
#[derive(Debug)]
pub struct MemoryTransport {
    outbox: Queue,
    inbox: Queue,
}

/// Two connected in-memory transports: what one sends, the other receives, in order.
pub fn memory_pair() -> (MemoryTransport, MemoryTransport) {
    let a: Queue = Arc::default();
    let b: Queue = Arc::default();
    (
        MemoryTransport {
            outbox: a.clone(),
            inbox: b.clone(),
        },
        MemoryTransport {
            outbox: b,
            inbox: a,
        },
    )
}

impl MemoryTransport {
    /// Datagrams waiting to be received at this end.
    pub fn pending(&self) -> usize {
        self.inbox.lock().map(|q| q.len()).unwrap_or(0)
    }
}

impl Transport for MemoryTransport {
    fn send(&mut self, datagram: &[u8]) -> Result<(), TransportError> {
        if Arc::strong_count(&self.outbox) < 2 {
            return Err(TransportError::Closed);
        }
        self.outbox
            .lock()
            .map_err(|_| TransportError::Closed)?
            .push_back(datagram.to_vec());
        Ok(())
    }

    fn try_recv(&mut self, buf: &mut Vec<u8>) -> Result<bool, TransportError> {
        let next = self
            .inbox
            .lock()
            .map_err(|_| TransportError::Closed)?
            .pop_front();
        match next {
            Some(d) => {
                *buf = d;
                Ok(true)
            }
            None => {
                buf.clear();
                Ok(false)
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn memory_pair_carries_datagrams_both_ways_in_order() {
        let (mut a, mut b) = memory_pair();
        a.send(b"one").unwrap();
        a.send(b"two").unwrap();
        b.send(b"back").unwrap();
        let mut buf = Vec::new();
        assert!(b.try_recv(&mut buf).unwrap());
        assert_eq!(buf, b"one");
        assert!(b.try_recv(&mut buf).unwrap());
        assert_eq!(buf, b"two");
        assert!(!b.try_recv(&mut buf).unwrap());
        assert!(a.try_recv(&mut buf).unwrap());
        assert_eq!(buf, b"back");
        drop(b);
        assert!(matches!(a.send(b"x"), Err(TransportError::Closed)));
    }

    #[test]
    fn udp_drops_datagrams_from_strangers() {
        let any: SocketAddr = "127.0.0.1:0".parse().unwrap();
        let peer = UdpSocket::bind(any).unwrap();
        let stranger = UdpSocket::bind(any).unwrap();
        let mut t = UdpTransport::bind(any, peer.local_addr().unwrap()).unwrap();
        let me = t.local_addr().unwrap();
        stranger.send_to(b"spoof", me).unwrap();
        peer.send_to(b"hello", me).unwrap();
        t.send(b"to peer").unwrap();
        let mut buf = Vec::new();
        let deadline = std::time::Instant::now() + std::time::Duration::from_secs(2);
        while !t.try_recv(&mut buf).unwrap() {
            assert!(std::time::Instant::now() < deadline, "no datagram arrived");
            std::thread::sleep(std::time::Duration::from_millis(1));
        }
        assert_eq!(buf, b"hello");
        assert_eq!(t.foreign_datagrams(), 1);
        let mut got = [0u8; 16];
        peer.set_read_timeout(Some(std::time::Duration::from_secs(2)))
            .unwrap();
        let (n, from) = peer.recv_from(&mut got).unwrap();
        assert_eq!(&got[..n], b"to peer");
        assert_eq!(from, me);
    }
}
