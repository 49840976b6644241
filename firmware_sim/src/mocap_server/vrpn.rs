//! [`VrpnServer`]: the simulator's VRPN tracker server (`firmware-sim --mocap vrpn`), one
//! tracker per body (the names of [`ServedBodies`], the pose in sensor 0), on TCP and UDP at
//! `mocap.vrpn.server` (VRPN's port is 3883).
//!
//! Clients reach it as the VRPN library's do (vrpn_Connection.C): a direct TCP connect
//! (`tcp://` names, and this repository's station), or the UDP connection request that a
//! `vrpn_Connection_IP` client lobs at the server's port by default (`vrpn_udp_request_lob_packet`:
//! `"host port"`), after which the server calls the client back over TCP at that port
//! (`connect_tcp_to`). Each session is a [`ServerSession`] (cookie, descriptions, pongs); a
//! client that offers a UDP port (its UDP description) gets the poses as datagrams from the
//! server's UDP socket, the others over TCP.
//!
//! Poses are the captures' bodies turned into the served frame with
//! [`mocap_from_world`] / [`mocap_q_from_world`] for the up axis; a body untracked in a
//! capture (a dropout) is not reported. The message time is the capture time on the
//! simulator's clock (s since start).

use super::{CaptureServer, ServedBodies, ServerCounters};
use crate::mocap::Capture;
use skyhook_core::mocap::vrpn::codec::{self, PosQuat, VrpnTime};
use skyhook_core::mocap::vrpn::{ServerEvent, ServerSession, SessionState};
use skyhook_core::mocap::{mocap_from_world, mocap_q_from_world};
use std::io::{ErrorKind, Read, Write};
use std::net::{IpAddr, SocketAddr, TcpListener, TcpStream, UdpSocket};
use std::time::Duration;

/// The longest the server waits to call a client back over TCP (s).
const CALLBACK_TIMEOUT_S: f64 = 0.2;
/// A client that lets this much pile up unread is dropped (bytes).
const MAX_BACKLOG: usize = 1 << 20;

/// One connected client.
#[derive(Debug)]
struct Client {
    tcp: TcpStream,
    peer: SocketAddr,
    session: ServerSession,
    tx: Vec<u8>,
    udp_to: Option<SocketAddr>,
    closed: bool,
}

/// The VRPN tracker server.
#[derive(Debug)]
pub struct VrpnServer {
    tcp: TcpListener,
    udp: UdpSocket,
    addr: SocketAddr,
    bodies: ServedBodies,
    clients: Vec<Client>,
    counters: ServerCounters,
    callbacks: u64,
    buf: Vec<u8>,
}

impl VrpnServer {
    /// Listens on `addr` over TCP and UDP (the same port; with port 0 the system picks a
    /// port free for both) for the trackers `bodies.names`.
    pub fn bind(addr: SocketAddr, bodies: ServedBodies) -> std::io::Result<VrpnServer> {
        let (tcp, udp) = bind_pair(addr)?;
        tcp.set_nonblocking(true)?;
        udp.set_nonblocking(true)?;
        let addr = tcp.local_addr()?;
        Ok(VrpnServer {
            tcp,
            udp,
            addr,
            bodies,
            clients: Vec::new(),
            counters: ServerCounters::default(),
            callbacks: 0,
            buf: vec![0; 65_536],
        })
    }

    /// The address clients connect to (TCP and UDP).
    pub fn local_addr(&self) -> SocketAddr {
        self.addr
    }

    /// Clients with a live session.
    pub fn sessions(&self) -> usize {
        self.clients
            .iter()
            .filter(|c| c.session.state() == SessionState::Connected)
            .count()
    }

    /// Clients called back over TCP after a UDP connection request.
    pub fn callbacks(&self) -> u64 {
        self.callbacks
    }

    /// Connected clients that receive the poses over UDP (they offered a port).
    pub fn udp_clients(&self) -> usize {
        self.clients.iter().filter(|c| c.udp_to.is_some()).count()
    }

    fn add_client(&mut self, tcp: TcpStream, peer: SocketAddr) {
        if tcp.set_nonblocking(true).is_err() || tcp.set_nodelay(true).is_err() {
            self.counters.send_errors += 1;
            return;
        }
        let session = ServerSession::new(&self.bodies.names);
        let mut tx = Vec::new();
        session.start(&mut tx);
        self.clients.push(Client {
            tcp,
            peer,
            session,
            tx,
            udp_to: None,
            closed: false,
        });
    }

    fn accept(&mut self) {
        loop {
            match self.tcp.accept() {
                Ok((s, peer)) => self.add_client(s, peer),
                Err(e) if e.kind() == ErrorKind::Interrupted => {}
                Err(_) => break,
            }
        }
    }

    /// UDP connection requests: call each requester back over TCP.
    fn answer_requests(&mut self) {
        loop {
            let (n, from) = match self.udp.recv_from(&mut self.buf) {
                Ok(r) => r,
                Err(e) if e.kind() == ErrorKind::Interrupted => continue,
                Err(_) => break,
            };
            let Ok((host, port)) = codec::decode_udp_request(&self.buf[..n]) else {
                self.counters.bad_requests += 1;
                continue;
            };
            let to = SocketAddr::new(resolve(&host, from.ip()), port);
            match TcpStream::connect_timeout(&to, Duration::from_secs_f64(CALLBACK_TIMEOUT_S)) {
                Ok(s) => {
                    self.callbacks += 1;
                    self.add_client(s, to);
                }
                Err(_) => self.counters.send_errors += 1,
            }
        }
    }

    fn serve_client(c: &mut Client, buf: &mut [u8], now_s: f64, counters: &mut ServerCounters) {
        let time = VrpnTime::from_secs(now_s);
        let mut events = Vec::new();
        loop {
            match c.tcp.read(buf) {
                Ok(0) => {
                    c.closed = true;
                    break;
                }
                Ok(n) => {
                    if c.session
                        .on_tcp(&buf[..n], time, &mut c.tx, &mut events)
                        .is_err()
                    {
                        counters.bad_requests += 1;
                        c.closed = true;
                        break;
                    }
                }
                Err(e) if e.kind() == ErrorKind::WouldBlock => break,
                Err(e) if e.kind() == ErrorKind::Interrupted => {}
                Err(_) => {
                    c.closed = true;
                    break;
                }
            }
        }
        for e in events {
            match e {
                ServerEvent::Connected { .. } => counters.clients += 1,
                ServerEvent::UdpOffered { host, port } => {
                    c.udp_to = Some(SocketAddr::new(resolve(&host, c.peer.ip()), port));
                }
                ServerEvent::Rejected(_) => counters.bad_requests += 1,
                ServerEvent::Disconnect => c.closed = true,
                ServerEvent::Ping | ServerEvent::System | ServerEvent::Ignored => {}
            }
        }
    }

    fn flush_all(&mut self) {
        for c in &mut self.clients {
            if flush(c).is_err() || c.tx.len() > MAX_BACKLOG {
                self.counters.send_errors += 1;
                c.closed = true;
            }
        }
        self.clients.retain(|c| !c.closed);
    }
}

/// The client's host as an address; a name (or nothing usable) is taken to be the address
/// the request or connection came from.
fn resolve(host: &str, fallback: IpAddr) -> IpAddr {
    host.parse().unwrap_or(fallback)
}

/// TCP and UDP on one port.
fn bind_pair(addr: SocketAddr) -> std::io::Result<(TcpListener, UdpSocket)> {
    let mut last = None;
    for _ in 0..16 {
        let tcp = TcpListener::bind(addr)?;
        let port = tcp.local_addr()?.port();
        match UdpSocket::bind(SocketAddr::new(addr.ip(), port)) {
            Ok(udp) => return Ok((tcp, udp)),
            // Only a system-chosen port may be tried again.
            Err(e) if addr.port() == 0 => last = Some(e),
            Err(e) => return Err(e),
        }
    }
    Err(last.unwrap_or_else(|| std::io::Error::other("no port free for TCP and UDP")))
}

fn flush(c: &mut Client) -> Result<(), ()> {
    while !c.tx.is_empty() {
        match c.tcp.write(&c.tx) {
            Ok(0) => return Err(()),
            Ok(n) => {
                c.tx.drain(..n);
            }
            Err(e) if e.kind() == ErrorKind::WouldBlock => break,
            Err(e) if e.kind() == ErrorKind::Interrupted => {}
            Err(_) => return Err(()),
        }
    }
    Ok(())
}

/// The poses of a capture in the served frame: (tracker index, Pos_Quat) per tracked body.
fn poses(capture: &Capture, bodies: &ServedBodies) -> Vec<(usize, PosQuat)> {
    capture
        .bodies
        .iter()
        .enumerate()
        .take(bodies.names.len())
        .filter_map(|(i, b)| {
            let b = b.as_ref()?;
            let p = mocap_from_world(bodies.up_axis, &b.position_m);
            let q = mocap_q_from_world(bodies.up_axis, &b.attitude.to_rotation_matrix());
            Some((
                i,
                PosQuat {
                    sensor: 0,
                    position_m: [p.x, p.y, p.z],
                    q_xyzw: q,
                },
            ))
        })
        .collect()
}

impl CaptureServer for VrpnServer {
    fn poll(&mut self, now_s: f64) {
        self.accept();
        self.answer_requests();
        for c in &mut self.clients {
            Self::serve_client(c, &mut self.buf, now_s, &mut self.counters);
        }
        self.flush_all();
    }

    fn publish(&mut self, capture: &Capture, _now_s: f64) {
        let time = VrpnTime::from_secs(capture.capture_s);
        let poses = poses(capture, &self.bodies);
        self.counters.captures += 1;
        for c in &mut self.clients {
            let mut datagrams = Vec::new();
            for (i, pq) in &poses {
                c.session.pos_quat(*i, time, pq, &mut c.tx, &mut datagrams);
            }
            if c.session.state() == SessionState::Connected {
                self.counters.sent += poses.len() as u64;
            }
            let Some(to) = c.udp_to else { continue };
            for d in datagrams {
                if self.udp.send_to(&d, to).is_err() {
                    self.counters.send_errors += 1;
                }
            }
        }
        self.flush_all();
    }

    fn counters(&self) -> ServerCounters {
        self.counters
    }

    fn describe(&self) -> String {
        format!(
            "VRPN at {} (TCP and UDP connection requests), trackers {}",
            self.addr,
            self.bodies.names.join(", ")
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::physics::RigidBody;
    use nalgebra::{UnitQuaternion, Vector3};
    use skyhook_core::mocap::UpAxis;

    #[test]
    fn dropouts_are_not_reported_and_poses_are_in_the_served_frame() {
        let bodies = ServedBodies {
            names: vec!["a".into(), "b".into()],
            up_axis: UpAxis::Y,
        };
        let b = RigidBody::at_rest(Vector3::new(1.0, 2.0, 3.0), UnitQuaternion::identity());
        let c = Capture {
            frame: 1,
            capture_s: 0.5,
            bodies: vec![None, Some(b)],
        };
        let p = poses(&c, &bodies);
        assert_eq!(p.len(), 1);
        assert_eq!(p[0].0, 1);
        // W (1, 2, 3) in Motive's y-up frame: x = 1, y = up = 3, z = -W's y = -2.
        assert_eq!(p[0].1.position_m, [1.0, 3.0, -2.0]);
    }

    #[test]
    fn a_garbled_request_is_counted() {
        let bodies = ServedBodies {
            names: vec!["a".into()],
            up_axis: UpAxis::Z,
        };
        let mut s = VrpnServer::bind("127.0.0.1:0".parse().unwrap(), bodies).unwrap();
        let u = UdpSocket::bind("127.0.0.1:0").unwrap();
        u.send_to(b"not a request", s.local_addr()).unwrap();
        for _ in 0..200 {
            s.poll(0.0);
            if s.counters().bad_requests == 1 {
                return;
            }
            std::thread::sleep(Duration::from_millis(1));
        }
        panic!("the bad request was not counted: {:?}", s.counters());
    }
}
