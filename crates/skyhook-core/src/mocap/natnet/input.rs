//! [`NatNetInput`]: the sans-IO [`NatNetClient`] over non-blocking UDP sockets, as a
//! [`MocapInput`] the station and the vision bridge poll.
//!
//! Sockets:
//! - the command socket, bound to `local_interface` on a port the system chooses, sends
//!   NAT_CONNECT, MODELDEF requests and keep-alives to `server:command_port` and receives the
//!   answers. In unicast Motive sends the frames to this same socket (the address its
//!   NAT_CONNECT came from): the SDK's NatNetClient.py, as packaged in PyPI `natnet` 0.3.0
//!   (`nat_net_client.py`, `__create_data_socket`), binds its unicast data socket to port 0,
//!   which no server could address, and decodes frames from whichever socket they reach;
//! - in multicast, the data socket: bound to `multicast_group:data_port` with SO_REUSEADDR (so
//!   several clients on one machine share the port, as the SDK's do) and a member of the group
//!   on `local_interface`. It is bound to the group, not to the interface's address, because
//!   Linux delivers a multicast datagram only to sockets bound to the wildcard or to the
//!   group's address. With `local_interface` 0.0.0.0 the group is joined on the interface
//!   that routes to the server (loopback for a server on this machine), not on whichever the
//!   kernel would pick.
//!
//! Datagrams from any other address than the server's are ignored (counted). A bad datagram
//! is counted by kind, logged the first time, and dropped.

use super::client::{ClientEvent, NatNetClient, Request};
use crate::config::{NatNetConfig, NatNetTransport};
use crate::mocap::{CaptureReport, InputCounters, InputLog, MocapInput};
use socket2::{Domain, Protocol, Socket, Type};
use std::io::ErrorKind;
use std::net::{IpAddr, Ipv4Addr, SocketAddr, SocketAddrV4, UdpSocket};

/// The largest datagram read (bytes).
const MAX_DATAGRAM: usize = 65_536;
/// Datagrams read per socket per poll at most, so one poll cannot run on under a flood.
const MAX_PER_POLL: usize = 4096;

/// Why a [`NatNetInput`] could not start; each names the config field at fault.
#[derive(Debug, thiserror::Error)]
pub enum NatNetInputError {
    /// A setting that cannot work.
    #[error("{field}: {reason}")]
    Config {
        /// The field, e.g. `mocap.natnet.server`.
        field: &'static str,
        /// Why.
        reason: String,
    },
    /// The operating system refused a socket for a field's value.
    #[error("{field}: {action}: {source}")]
    Socket {
        /// The field whose value was used.
        field: &'static str,
        /// What was being done.
        action: &'static str,
        /// The operating system's error.
        source: std::io::Error,
    },
}

fn socket_error(
    field: &'static str,
    action: &'static str,
) -> impl FnOnce(std::io::Error) -> NatNetInputError {
    move |source| NatNetInputError::Socket {
        field,
        action,
        source,
    }
}

/// A NatNet client on UDP sockets.
#[derive(Debug)]
pub struct NatNetInput {
    client: NatNetClient,
    command: UdpSocket,
    data: Option<UdpSocket>,
    server: SocketAddr,
    counters: InputCounters,
    buf: Vec<u8>,
    requests: Vec<Request>,
}

impl NatNetInput {
    /// Opens the sockets for `config` (`[mocap.natnet]`); nothing is sent before the first
    /// [`MocapInput::poll`].
    pub fn new(config: &NatNetConfig) -> Result<Self, NatNetInputError> {
        let server_ip = match config.server {
            IpAddr::V4(ip) if !ip.is_unspecified() && !ip.is_multicast() => ip,
            other => {
                return Err(NatNetInputError::Config {
                    field: "mocap.natnet.server",
                    reason: format!("{other} is not a server's IPv4 address"),
                });
            }
        };
        if config.command_port == 0 {
            return Err(NatNetInputError::Config {
                field: "mocap.natnet.command_port",
                reason: "must be a port, not 0".into(),
            });
        }
        let command = open_command_socket(config.local_interface)?;
        let data = match config.transport {
            NatNetTransport::Multicast => {
                let interface = group_interface(config.local_interface, server_ip);
                Some(open_multicast_socket(config, interface)?)
            }
            NatNetTransport::Unicast => None,
        };
        Ok(NatNetInput {
            client: NatNetClient::new(config),
            command,
            data,
            server: SocketAddr::V4(SocketAddrV4::new(server_ip, config.command_port)),
            counters: InputCounters::default(),
            buf: vec![0; MAX_DATAGRAM],
            requests: Vec::new(),
        })
    }

    /// The local address of the command socket (where unicast frames arrive).
    pub fn command_address(&self) -> std::io::Result<SocketAddr> {
        self.command.local_addr()
    }

    /// The sans-IO client inside (its SERVERINFO and the names it knows).
    pub fn client(&self) -> &NatNetClient {
        &self.client
    }

    fn send_due(&mut self, now_s: f64, log: &mut Vec<InputLog>) {
        self.requests.clear();
        if let Some(ClientEvent::Lost { silent_s }) = self.client.poll(now_s, &mut self.requests) {
            self.counters.connected = false;
            log.push(InputLog::Disconnected {
                reason: format!("nothing from {} for {silent_s:.1} s", self.server),
            });
        }
        for r in &self.requests {
            if let Err(e) = self.command.send_to(&r.datagram(), self.server) {
                log.push(InputLog::Io {
                    detail: format!("sending {r:?} to {}: {e}", self.server),
                });
            }
        }
    }

    /// Reads what one socket holds; `true` for the command socket.
    fn read_socket(
        &mut self,
        command: bool,
        now_s: f64,
        out: &mut Vec<CaptureReport>,
        log: &mut Vec<InputLog>,
    ) {
        for _ in 0..MAX_PER_POLL {
            let socket = if command {
                &self.command
            } else {
                match &self.data {
                    Some(s) => s,
                    None => return,
                }
            };
            let (n, from) = match socket.recv_from(&mut self.buf) {
                Ok(x) => x,
                Err(e) if e.kind() == ErrorKind::WouldBlock => return,
                // ICMP port unreachable of an earlier send: the server is not up yet.
                Err(e) if e.kind() == ErrorKind::ConnectionRefused => continue,
                Err(e) => {
                    log.push(InputLog::Io {
                        detail: format!("receiving: {e}"),
                    });
                    return;
                }
            };
            self.counters.packets += 1;
            if command && from != self.server {
                self.counters.ignored += 1;
                continue;
            }
            self.take(n, now_s, out, log);
        }
    }

    /// Hands the datagram in `buf[..n]` to the client and books the outcome.
    fn take(
        &mut self,
        n: usize,
        now_s: f64,
        out: &mut Vec<CaptureReport>,
        log: &mut Vec<InputLog>,
    ) {
        match self.client.on_datagram(&self.buf[..n], now_s) {
            Ok(ClientEvent::Capture(c)) => {
                self.counters.captures += 1;
                out.push(c);
            }
            Ok(ClientEvent::Connected(info)) => {
                self.counters.connects += 1;
                self.counters.connected = true;
                log.push(InputLog::Connected {
                    server: format!(
                        "{} {} (NatNet {}) at {}",
                        info.app_name,
                        info.app_version.map(|b| b.to_string()).join("."),
                        info.natnet_version,
                        self.server
                    ),
                });
            }
            Ok(ClientEvent::ModelDef { .. }) => {}
            Ok(ClientEvent::Ignored | ClientEvent::Lost { .. }) => self.counters.ignored += 1,
            Err(e) => {
                if self.counters.reject(e.kind()) {
                    log.push(InputLog::Rejected {
                        kind: e.kind(),
                        detail: e.to_string(),
                    });
                }
            }
        }
    }
}

impl MocapInput for NatNetInput {
    fn poll(&mut self, now_s: f64, out: &mut Vec<CaptureReport>, log: &mut Vec<InputLog>) {
        self.read_socket(true, now_s, out, log);
        self.read_socket(false, now_s, out, log);
        self.send_due(now_s, log);
    }

    fn counters(&self) -> &InputCounters {
        &self.counters
    }
}

fn open_command_socket(interface: Ipv4Addr) -> Result<UdpSocket, NatNetInputError> {
    const FIELD: &str = "mocap.natnet.local_interface";
    let s = UdpSocket::bind(SocketAddrV4::new(interface, 0))
        .map_err(socket_error(FIELD, "binding the command socket"))?;
    s.set_nonblocking(true).map_err(socket_error(
        FIELD,
        "making the command socket non-blocking",
    ))?;
    Ok(s)
}

/// The interface to join the group on: `local_interface`, or with 0.0.0.0 ("any") the one the
/// system routes the server's address through, which is where the server's frames arrive
/// (the loopback interface for a server on this machine). Joining on 0.0.0.0 itself would let
/// the kernel pick the default route's interface, which never sees a local server's frames.
fn group_interface(local_interface: Ipv4Addr, server: Ipv4Addr) -> Ipv4Addr {
    if !local_interface.is_unspecified() {
        return local_interface;
    }
    if server.is_loopback() {
        return Ipv4Addr::LOCALHOST;
    }
    let routed = UdpSocket::bind(SocketAddrV4::new(Ipv4Addr::UNSPECIFIED, 0))
        .and_then(|s| {
            s.connect(SocketAddrV4::new(server, 9))?;
            s.local_addr()
        })
        .ok();
    match routed {
        Some(SocketAddr::V4(a)) => *a.ip(),
        _ => local_interface,
    }
}

fn open_multicast_socket(
    config: &NatNetConfig,
    interface: Ipv4Addr,
) -> Result<UdpSocket, NatNetInputError> {
    const PORT: &str = "mocap.natnet.data_port";
    const GROUP: &str = "mocap.natnet.multicast_group";
    if !config.multicast_group.is_multicast() {
        return Err(NatNetInputError::Config {
            field: GROUP,
            reason: format!("{} is not a multicast address", config.multicast_group),
        });
    }
    let s = Socket::new(Domain::IPV4, Type::DGRAM, Some(Protocol::UDP))
        .map_err(socket_error(PORT, "opening the data socket"))?;
    s.set_reuse_address(true)
        .map_err(socket_error(PORT, "setting SO_REUSEADDR"))?;
    let at = SocketAddrV4::new(config.multicast_group, config.data_port);
    s.bind(&at.into())
        .map_err(socket_error(PORT, "binding the data port"))?;
    s.join_multicast_v4(&config.multicast_group, &interface)
        .map_err(socket_error(
            "mocap.natnet.local_interface",
            "joining the multicast group",
        ))?;
    s.set_nonblocking(true)
        .map_err(socket_error(PORT, "making the data socket non-blocking"))?;
    Ok(s.into())
}
