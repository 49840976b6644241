//! The simulator as OptiTrack Motive: a NatNet server on `mocap.natnet.server:command_port`.
//!
//! - NAT_CONNECT (any payload: empty as libmotioncapture and PacketClient send it, "Ping" as
//!   NatNetClient.py does) is answered with SERVERINFO: application "firmware-sim", the NatNet
//!   version of `mocap.natnet_version` (simulator config), a [`CLOCK_HZ`] clock and, for every
//!   version (Motive 3 sends it too; libmotioncapture requires it), the connection info: data
//!   port, multicast flag and group;
//! - NAT_REQUEST_MODELDEF with MODELDEF: one rigid body per [`ServedBodies`] name, id i + 1,
//!   parent -1, offset zero, no markers;
//! - NAT_KEEPALIVE keeps a unicast client alive (no answer, as Motive); other requests, known
//!   or not, get NAT_UNRECOGNIZED_REQUEST; datagrams without a whole header are counted and
//!   dropped;
//! - frames go to `multicast_group:data_port` (multicast, sent on the interface of
//!   `mocap.natnet.server`, TTL 0 when that is a loopback address so nothing leaves the
//!   machine) or to the command-socket address of each client heard from in the last
//!   [`CLIENT_TIMEOUT_S`] (unicast, as Motive does: see `skyhook_core::mocap::natnet::input`).
//!
//! A capture's body `i` is rigid body id i + 1, its pose converted with
//! [`mocap_from_world`] / [`mocap_q_from_world`] for the lab's up axis; an untracked body is
//! sent with its tracking-valid bit clear and the last pose zeroed. The frame's mid-exposure,
//! data-received timestamps are the capture time in [`CLOCK_HZ`] ticks, the transmit timestamp
//! the publishing time; the frame's `timestamp` is the capture time (s).

use super::{CaptureServer, ServedBodies, ServerCounters};
use crate::mocap::Capture;
use skyhook_core::config::{NatNetConfig, NatNetTransport};
use skyhook_core::mocap::natnet::NatNetVersion;
use skyhook_core::mocap::natnet::codec::{
    self, ConnectionInfo, FrameOut, FrameRigidBody, FrameTiming, Message, NatNetError,
    RigidBodyDescription, ServerInfo, TRACKING_VALID,
};
use skyhook_core::mocap::{mocap_from_world, mocap_q_from_world};
use socket2::{Domain, Protocol, Socket, Type};
use std::io::ErrorKind;
use std::net::{IpAddr, Ipv4Addr, SocketAddr, SocketAddrV4, UdpSocket};

/// Ticks per second of the frames' high-resolution timestamps (Motive's is the host's
/// performance counter, commonly 10 MHz).
pub const CLOCK_HZ: u64 = 10_000_000;
/// A unicast client not heard from for this long gets no more frames (s).
pub const CLIENT_TIMEOUT_S: f64 = 10.0;
/// Datagrams read per poll at most.
const MAX_PER_POLL: usize = 1024;

/// Why the server could not start; each names the lab config field at fault.
#[derive(Debug, thiserror::Error)]
pub enum NatNetServerError {
    /// A setting the server cannot serve.
    #[error("{field}: {reason}")]
    Config {
        /// The field.
        field: &'static str,
        /// Why.
        reason: String,
    },
    /// The operating system refused a socket.
    #[error("{field}: {action}: {source}")]
    Socket {
        /// The field whose value was used.
        field: &'static str,
        /// What was being done.
        action: &'static str,
        /// The operating system's error.
        source: std::io::Error,
    },
    /// The encoder refused the server's own messages (a body name with a NUL ...).
    #[error("encoding {what}: {source}")]
    Encode {
        /// Which message.
        what: &'static str,
        /// The codec's error.
        source: NatNetError,
    },
}

fn socket_error(
    field: &'static str,
    action: &'static str,
) -> impl FnOnce(std::io::Error) -> NatNetServerError {
    move |source| NatNetServerError::Socket {
        field,
        action,
        source,
    }
}

/// A client heard on the command port.
#[derive(Debug, Clone, Copy)]
struct Client {
    address: SocketAddr,
    last_heard_s: f64,
}

/// The NatNet server.
#[derive(Debug)]
pub struct NatNetServer {
    command: UdpSocket,
    transport: NatNetTransport,
    group: SocketAddr,
    version: NatNetVersion,
    bodies: ServedBodies,
    server_info: Vec<u8>,
    model_def: Vec<u8>,
    clients: Vec<Client>,
    counters: ServerCounters,
    frame: FrameOut,
    out: Vec<u8>,
    buf: Vec<u8>,
}

impl NatNetServer {
    /// Binds the command port at `natnet.server:natnet.command_port` (port 0: any, for
    /// tests) and serves `bodies` as a NatNet `version` server.
    pub fn bind(
        natnet: &NatNetConfig,
        version: NatNetVersion,
        bodies: ServedBodies,
    ) -> Result<Self, NatNetServerError> {
        version.layout().map_err(|e| NatNetServerError::Config {
            field: "mocap.natnet_version",
            reason: e.to_string(),
        })?;
        let ip = match natnet.server {
            IpAddr::V4(ip) if !ip.is_multicast() => ip,
            other => {
                return Err(NatNetServerError::Config {
                    field: "mocap.natnet.server",
                    reason: format!("{other} is not an IPv4 address to serve on"),
                });
            }
        };
        let command = open_command(ip, natnet.command_port, natnet.transport)?;
        let server_info = encode_server_info(natnet, version)?;
        let model_def = encode_model_def(&bodies, version)?;
        Ok(NatNetServer {
            command,
            transport: natnet.transport,
            group: SocketAddr::V4(SocketAddrV4::new(natnet.multicast_group, natnet.data_port)),
            version,
            bodies,
            server_info,
            model_def,
            clients: Vec::new(),
            counters: ServerCounters::default(),
            frame: FrameOut::default(),
            out: Vec::new(),
            buf: vec![0; 65_536],
        })
    }

    /// The command socket's address (the port the system chose for port 0).
    pub fn command_address(&self) -> std::io::Result<SocketAddr> {
        self.command.local_addr()
    }

    fn reply(&mut self, to: SocketAddr, datagram: &[u8]) {
        match self.command.send_to(datagram, to) {
            Ok(_) => self.counters.sent += 1,
            Err(_) => self.counters.send_errors += 1,
        }
    }

    fn heard(&mut self, from: SocketAddr, now_s: f64) {
        match self.clients.iter_mut().find(|c| c.address == from) {
            Some(c) => c.last_heard_s = now_s,
            None => self.clients.push(Client {
                address: from,
                last_heard_s: now_s,
            }),
        }
    }

    fn answer(&mut self, datagram_len: usize, from: SocketAddr, now_s: f64) {
        let message = codec::decode_message(&self.buf[..datagram_len]).map(|m| match m {
            Message::Connect(_) => Request::Connect,
            Message::RequestModelDef => Request::ModelDef,
            Message::KeepAlive => Request::KeepAlive,
            _ => Request::Other,
        });
        match message {
            Ok(Request::Connect) => {
                self.counters.clients += 1;
                self.heard(from, now_s);
                let d = std::mem::take(&mut self.server_info);
                self.reply(from, &d);
                self.server_info = d;
            }
            Ok(Request::ModelDef) => {
                self.heard(from, now_s);
                let d = std::mem::take(&mut self.model_def);
                self.reply(from, &d);
                self.model_def = d;
            }
            Ok(Request::KeepAlive) => self.heard(from, now_s),
            // A well-formed request of a kind not served (NAT_REQUEST_FRAMEOFDATA, commands):
            // NAT_UNRECOGNIZED_REQUEST, as Motive answers.
            Ok(Request::Other) | Err(NatNetError::UnknownMessage { .. }) => {
                let d = codec::empty_message(codec::NAT_UNRECOGNIZED_REQUEST);
                self.reply(from, &d);
            }
            Err(_) => self.counters.bad_requests += 1,
        }
    }

    /// Fills the reused frame with `capture`'s bodies in the served frame.
    fn fill_frame(&mut self, capture: &Capture, now_s: f64) {
        let up = self.bodies.up_axis;
        let f = &mut self.frame;
        f.frame_number = i32::try_from(capture.frame).unwrap_or(i32::MAX);
        f.rigid_bodies.clear();
        for (i, body) in capture.bodies.iter().enumerate() {
            let id = i32::try_from(i + 1).unwrap_or(i32::MAX);
            f.rigid_bodies.push(match body {
                Some(b) => {
                    let p = mocap_from_world(up, &b.position_m);
                    let q = mocap_q_from_world(up, &b.attitude.to_rotation_matrix());
                    FrameRigidBody {
                        id,
                        position_m: [p.x as f32, p.y as f32, p.z as f32],
                        q_xyzw: q.map(|v| v as f32),
                        mean_error_m: 0.0,
                        params: TRACKING_VALID,
                    }
                }
                None => FrameRigidBody {
                    id,
                    q_xyzw: [0.0, 0.0, 0.0, 1.0],
                    ..FrameRigidBody::default()
                },
            });
        }
        let ticks = |t_s: f64| (t_s.max(0.0) * CLOCK_HZ as f64).round() as u64;
        f.timing = FrameTiming {
            timestamp_s: capture.capture_s,
            mid_exposure_ticks: ticks(capture.capture_s),
            data_received_ticks: ticks(capture.capture_s),
            transmit_ticks: ticks(now_s),
            ..FrameTiming::default()
        };
    }

    fn send_frame(&mut self, now_s: f64) {
        let mut sent = 0;
        let mut errors = 0;
        match self.transport {
            NatNetTransport::Multicast => match self.command.send_to(&self.out, self.group) {
                Ok(_) => sent += 1,
                Err(_) => errors += 1,
            },
            NatNetTransport::Unicast => {
                self.clients
                    .retain(|c| now_s - c.last_heard_s <= CLIENT_TIMEOUT_S);
                for c in &self.clients {
                    match self.command.send_to(&self.out, c.address) {
                        Ok(_) => sent += 1,
                        Err(_) => errors += 1,
                    }
                }
            }
        }
        self.counters.sent += sent;
        self.counters.send_errors += errors;
    }
}

/// What a client asked for.
enum Request {
    Connect,
    ModelDef,
    KeepAlive,
    Other,
}

impl CaptureServer for NatNetServer {
    fn poll(&mut self, now_s: f64) {
        for _ in 0..MAX_PER_POLL {
            match self.command.recv_from(&mut self.buf) {
                Ok((n, from)) => self.answer(n, from, now_s),
                Err(e) if e.kind() == ErrorKind::WouldBlock => return,
                // An ICMP error of an earlier send (a client gone): carry on.
                Err(e) if e.kind() == ErrorKind::ConnectionRefused => {}
                Err(_) => return,
            }
        }
    }

    fn publish(&mut self, capture: &Capture, now_s: f64) {
        self.fill_frame(capture, now_s);
        if codec::encode_frame(&self.frame, self.version, &mut self.out).is_err() {
            self.counters.send_errors += 1;
            return;
        }
        self.counters.captures += 1;
        self.send_frame(now_s);
    }

    fn counters(&self) -> ServerCounters {
        self.counters
    }

    fn describe(&self) -> String {
        let at = self
            .command
            .local_addr()
            .map(|a| a.to_string())
            .unwrap_or_else(|_| "?".into());
        let to = match self.transport {
            NatNetTransport::Multicast => format!("multicast to {}", self.group),
            NatNetTransport::Unicast => "unicast to each client".into(),
        };
        format!(
            "NatNet {} on {at} ({} bodies: {}; frames {to})",
            self.version,
            self.bodies.names.len(),
            self.bodies.names.join(", ")
        )
    }
}

/// The command socket, also the frames' sender; for multicast on `ip`'s interface.
fn open_command(
    ip: Ipv4Addr,
    port: u16,
    transport: NatNetTransport,
) -> Result<UdpSocket, NatNetServerError> {
    const FIELD: &str = "mocap.natnet.command_port";
    let s = Socket::new(Domain::IPV4, Type::DGRAM, Some(Protocol::UDP))
        .map_err(socket_error(FIELD, "opening the command socket"))?;
    s.bind(&SocketAddrV4::new(ip, port).into())
        .map_err(socket_error(FIELD, "binding the command port"))?;
    if transport == NatNetTransport::Multicast {
        const IF: &str = "mocap.natnet.server";
        if !ip.is_unspecified() {
            s.set_multicast_if_v4(&ip)
                .map_err(socket_error(IF, "choosing the multicast interface"))?;
        }
        s.set_multicast_ttl_v4(if ip.is_loopback() { 0 } else { 1 })
            .map_err(socket_error(IF, "setting the multicast TTL"))?;
        s.set_multicast_loop_v4(true)
            .map_err(socket_error(IF, "looping multicast back to this host"))?;
    }
    s.set_nonblocking(true).map_err(socket_error(
        FIELD,
        "making the command socket non-blocking",
    ))?;
    Ok(s.into())
}

fn encode_server_info(
    natnet: &NatNetConfig,
    version: NatNetVersion,
) -> Result<Vec<u8>, NatNetServerError> {
    let info = ServerInfo {
        app_name: "firmware-sim".into(),
        app_version: [0, 1, 0, 0],
        natnet_version: version,
        clock_frequency_hz: Some(CLOCK_HZ),
        connection: Some(ConnectionInfo {
            data_port: natnet.data_port,
            multicast: natnet.transport == NatNetTransport::Multicast,
            multicast_group: natnet.multicast_group,
        }),
    };
    let mut out = Vec::new();
    codec::encode_server_info(&info, &mut out).map_err(|source| NatNetServerError::Encode {
        what: "SERVERINFO",
        source,
    })?;
    Ok(out)
}

fn encode_model_def(
    bodies: &ServedBodies,
    version: NatNetVersion,
) -> Result<Vec<u8>, NatNetServerError> {
    let descriptions: Vec<RigidBodyDescription> = bodies
        .names
        .iter()
        .enumerate()
        .map(|(i, name)| RigidBodyDescription {
            name: name.clone(),
            id: i32::try_from(i + 1).unwrap_or(i32::MAX),
            parent_id: -1,
            offset_m: [0.0; 3],
            markers: Vec::new(),
        })
        .collect();
    let mut out = Vec::new();
    codec::encode_model_def(&descriptions, version, &mut out).map_err(|source| {
        NatNetServerError::Encode {
            what: "MODELDEF",
            source,
        }
    })?;
    Ok(out)
}
