//! [`VrpnInput`]: the station's VRPN tracker client over std::net sockets, a [`MocapInput`]
//! polled from the owner's loop without blocking (one TCP session to `mocap.vrpn.server`, the
//! UDP data channel when `mocap.vrpn.udp`), reconnecting every `mocap.vrpn.reconnect_s` while
//! the server refuses or after it closed. The protocol is [`super::client::VrpnClient`]'s.
//!
//! The connection itself is made with `TcpStream::connect_timeout` bounded by
//! [`CONNECT_TIMEOUT_S`]: std has no non-blocking connect, and a lab's server answers (or
//! refuses) within a millisecond on its LAN; an unreachable host costs that bound once per
//! `reconnect_s`.

use super::client::{ClientEvent, ClientState, UdpOffer, VrpnClient};
use super::codec::{UDP_BUFLEN, VrpnError, VrpnTime};
use crate::config::VrpnConfig;
use crate::mocap::{CaptureReport, InputCounters, InputLog, MocapInput};
use std::io::{ErrorKind, Read, Write};
use std::net::{SocketAddr, TcpStream, UdpSocket};
use std::time::Duration;

/// The longest a connection attempt may block the owner's loop (s).
pub const CONNECT_TIMEOUT_S: f64 = 0.05;

/// One live TCP session (and its UDP channel).
#[derive(Debug)]
struct Session {
    tcp: TcpStream,
    udp: Option<UdpSocket>,
    client: VrpnClient,
    tx: Vec<u8>,
}

/// The station's VRPN input: one tracker per body name, sensor 0.
#[derive(Debug)]
pub struct VrpnInput {
    server: SocketAddr,
    udp: bool,
    reconnect_s: f64,
    trackers: Vec<String>,
    session: Option<Session>,
    next_connect_s: f64,
    last_failure: Option<String>,
    counters: InputCounters,
    buf: Vec<u8>,
    events: Vec<ClientEvent>,
}

impl VrpnInput {
    /// An input of the trackers `trackers` (the bodies' names, without `@host`) from the
    /// server `cfg.server`. Nothing is opened until the first [`MocapInput::poll`].
    pub fn new(cfg: &VrpnConfig, trackers: &[String]) -> VrpnInput {
        VrpnInput {
            server: cfg.server,
            udp: cfg.udp,
            reconnect_s: cfg.reconnect_s.max(0.0),
            trackers: trackers.to_vec(),
            session: None,
            next_connect_s: f64::NEG_INFINITY,
            last_failure: None,
            counters: InputCounters::default(),
            buf: vec![0; 65_536],
            events: Vec::new(),
        }
    }

    /// True while a session is past the cookie exchange and its UDP channel is open.
    pub fn udp_open(&self) -> bool {
        self.session.as_ref().is_some_and(|s| s.udp.is_some())
    }

    fn connect(&mut self, now_s: f64, log: &mut Vec<InputLog>) {
        match open_session(self.server, self.udp, &self.trackers) {
            Ok(s) => {
                self.session = Some(s);
                self.last_failure = None;
            }
            Err(e) => self.fail(now_s, format!("connecting to {}: {e}", self.server), log),
        }
    }

    /// A lost or refused connection: logged when the reason changes, retried later.
    fn fail(&mut self, now_s: f64, reason: String, log: &mut Vec<InputLog>) {
        self.session = None;
        self.counters.connected = false;
        self.next_connect_s = now_s + self.reconnect_s;
        if self.last_failure.as_deref() != Some(reason.as_str()) {
            log.push(InputLog::Disconnected {
                reason: reason.clone(),
            });
            self.last_failure = Some(reason);
        }
    }

    /// Reads, decodes and answers what the session's sockets hold; `Some(reason)` when the
    /// session ended.
    fn service(
        &mut self,
        now_s: f64,
        out: &mut Vec<CaptureReport>,
        log: &mut Vec<InputLog>,
    ) -> Option<String> {
        let s = self.session.as_mut()?;
        let time = VrpnTime::from_secs(now_s);
        let mut end = flush(s).err();
        while end.is_none() {
            match s.tcp.read(&mut self.buf) {
                Ok(0) => end = Some("the server closed the connection".to_string()),
                Ok(n) => {
                    let r = s
                        .client
                        .on_tcp(&self.buf[..n], time, &mut s.tx, &mut self.events);
                    if let Err(e) = r {
                        reject(&mut self.counters, &e, log);
                        end = Some(format!("framing error ({e})"));
                    }
                }
                Err(e) if e.kind() == ErrorKind::WouldBlock => break,
                Err(e) if e.kind() == ErrorKind::Interrupted => {}
                Err(e) => end = Some(format!("reading from the server: {e}")),
            }
        }
        if let Some(udp) = &s.udp {
            read_udp(
                udp,
                &mut s.client,
                &mut self.buf,
                &mut self.events,
                &mut self.counters,
                log,
            );
        }
        if end.is_none() && s.client.state() == ClientState::Closed {
            end = Some("the server said it disconnects".to_string());
        }
        if end.is_none() {
            end = flush(s).err();
        }
        let events = std::mem::take(&mut self.events);
        for e in events {
            self.count(e, out, log);
        }
        end
    }

    fn count(&mut self, e: ClientEvent, out: &mut Vec<CaptureReport>, log: &mut Vec<InputLog>) {
        let c = &mut self.counters;
        match e {
            ClientEvent::Connected { version } => {
                c.connected = true;
                c.connects += 1;
                log.push(InputLog::Connected {
                    server: format!("VRPN server {} ({version})", self.server),
                });
                return;
            }
            ClientEvent::Capture(cap) => {
                c.captures += 1;
                out.push(cap);
            }
            ClientEvent::Ignored => c.ignored += 1,
            ClientEvent::Rejected(e) => reject(c, &e, log),
            ClientEvent::System | ClientEvent::Disconnect => {}
        }
        c.packets += 1;
    }
}

/// Counts `e` under its kind, logging the first of each kind.
fn reject(c: &mut InputCounters, e: &VrpnError, log: &mut Vec<InputLog>) {
    if c.reject(e.kind()) {
        log.push(InputLog::Rejected {
            kind: e.kind(),
            detail: e.to_string(),
        });
    }
}

/// Every datagram the UDP channel holds, each to the client; a datagram that cannot be framed
/// is counted and dropped.
fn read_udp(
    udp: &UdpSocket,
    client: &mut VrpnClient,
    buf: &mut [u8],
    events: &mut Vec<ClientEvent>,
    counters: &mut InputCounters,
    log: &mut Vec<InputLog>,
) {
    loop {
        match udp.recv(&mut buf[..UDP_BUFLEN.max(2048)]) {
            Ok(n) => {
                if let Err(e) = client.on_udp(&buf[..n], events) {
                    counters.packets += 1;
                    reject(counters, &e, log);
                }
            }
            Err(e) if e.kind() == ErrorKind::WouldBlock => break,
            Err(e) if e.kind() == ErrorKind::Interrupted => {}
            Err(e) => {
                log.push(InputLog::Io {
                    detail: format!("reading the VRPN UDP channel: {e}"),
                });
                break;
            }
        }
    }
}

/// Connects, opens the UDP channel when wanted and sends the cookie.
fn open_session(server: SocketAddr, udp: bool, trackers: &[String]) -> std::io::Result<Session> {
    let tcp = TcpStream::connect_timeout(&server, Duration::from_secs_f64(CONNECT_TIMEOUT_S))?;
    tcp.set_nodelay(true)?;
    tcp.set_nonblocking(true)?;
    let (udp, offer) = if udp {
        let local = tcp.local_addr()?.ip();
        let sock = UdpSocket::bind((local, 0))?;
        sock.set_nonblocking(true)?;
        let offer = UdpOffer {
            host: local.to_string(),
            port: sock.local_addr()?.port(),
        };
        (Some(sock), Some(offer))
    } else {
        (None, None)
    };
    let client = VrpnClient::new(trackers, offer);
    let mut tx = Vec::new();
    client.start(&mut tx);
    Ok(Session {
        tcp,
        udp,
        client,
        tx,
    })
}

/// Writes what the session has to send, as far as the socket takes it.
fn flush(s: &mut Session) -> Result<(), String> {
    while !s.tx.is_empty() {
        match s.tcp.write(&s.tx) {
            Ok(0) => return Err("the server closed the connection".to_string()),
            Ok(n) => {
                s.tx.drain(..n);
            }
            Err(e) if e.kind() == ErrorKind::WouldBlock => break,
            Err(e) if e.kind() == ErrorKind::Interrupted => {}
            Err(e) => return Err(format!("writing to the server: {e}")),
        }
    }
    Ok(())
}

impl MocapInput for VrpnInput {
    fn poll(&mut self, now_s: f64, out: &mut Vec<CaptureReport>, log: &mut Vec<InputLog>) {
        if self.session.is_none() {
            if now_s < self.next_connect_s {
                return;
            }
            self.connect(now_s, log);
        }
        if let Some(reason) = self.service(now_s, out, log) {
            self.fail(now_s, reason, log);
        }
    }

    fn counters(&self) -> &InputCounters {
        &self.counters
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mocap::vrpn::codec::{self, PosQuat, VrpnTime};
    use crate::mocap::vrpn::server::ServerSession;
    use std::net::TcpListener;

    fn cfg(server: SocketAddr, udp: bool) -> VrpnConfig {
        VrpnConfig {
            server,
            udp,
            reconnect_s: 0.5,
        }
    }

    /// Polls `input` (clock `t`, stepped 1 ms) until `done` or 2000 polls.
    fn poll_until(
        input: &mut VrpnInput,
        t: &mut f64,
        out: &mut Vec<CaptureReport>,
        log: &mut Vec<InputLog>,
        mut done: impl FnMut(&VrpnInput, &[CaptureReport]) -> bool,
    ) -> bool {
        for _ in 0..2000 {
            input.poll(*t, out, log);
            if done(input, out) {
                return true;
            }
            *t += 0.001;
            std::thread::sleep(Duration::from_millis(1));
        }
        false
    }

    #[test]
    fn a_refused_connection_is_retried_after_reconnect_s() {
        // A port nobody listens on: bind, learn it, close.
        let addr = TcpListener::bind("127.0.0.1:0")
            .unwrap()
            .local_addr()
            .unwrap();
        let mut input = VrpnInput::new(&cfg(addr, false), &["robot1".to_string()]);
        let (mut out, mut log) = (Vec::new(), Vec::new());
        input.poll(0.0, &mut out, &mut log);
        assert!(matches!(log.as_slice(), [InputLog::Disconnected { .. }]));
        assert!(!input.counters().connected);
        // Now a server listens; before reconnect_s nothing is tried.
        let listener = TcpListener::bind(addr).unwrap();
        listener.set_nonblocking(true).unwrap();
        input.poll(0.4, &mut out, &mut log);
        assert!(listener.accept().is_err(), "retried before reconnect_s");
        input.poll(0.6, &mut out, &mut log);
        std::thread::sleep(Duration::from_millis(20));
        assert!(listener.accept().is_ok(), "not retried after reconnect_s");
    }

    /// A one-client server made of the sans-IO session, on a thread: cookie, descriptions,
    /// then `then` with the socket.
    fn serve_once(
        listener: TcpListener,
        then: impl FnOnce(&mut TcpStream, &mut ServerSession) + Send + 'static,
    ) -> std::thread::JoinHandle<()> {
        std::thread::spawn(move || {
            let (mut sock, _) = listener.accept().unwrap();
            let mut s = ServerSession::new(&["robot1".to_string()]);
            let mut tx = Vec::new();
            s.start(&mut tx);
            sock.write_all(&tx).unwrap();
            let mut buf = [0u8; 4096];
            let mut ev = Vec::new();
            while s.state() != codec_state_connected() {
                let n = sock.read(&mut buf).unwrap();
                tx.clear();
                s.on_tcp(&buf[..n], VrpnTime::default(), &mut tx, &mut ev)
                    .unwrap();
                sock.write_all(&tx).unwrap();
            }
            then(&mut sock, &mut s);
        })
    }

    fn codec_state_connected() -> crate::mocap::vrpn::server::SessionState {
        crate::mocap::vrpn::server::SessionState::Connected
    }

    fn send_pose(sock: &mut TcpStream, s: &mut ServerSession, x: f64) {
        let (mut tx, mut udp) = (Vec::new(), Vec::new());
        let pq = PosQuat {
            sensor: 0,
            position_m: [x, 0.0, 1.0],
            q_xyzw: [0.0, 0.0, 0.0, 1.0],
        };
        s.pos_quat(0, VrpnTime::from_secs(x), &pq, &mut tx, &mut udp);
        sock.write_all(&tx).unwrap();
    }

    #[test]
    fn poses_arrive_and_a_closing_server_is_reconnected() {
        let listener = TcpListener::bind("127.0.0.1:0").unwrap();
        let addr = listener.local_addr().unwrap();
        let relisten = listener.try_clone().unwrap();
        let server = serve_once(listener, |sock, s| {
            send_pose(sock, s, 1.25);
            // Then close.
        });
        let mut input = VrpnInput::new(&cfg(addr, false), &["robot1".to_string()]);
        let (mut out, mut log) = (Vec::new(), Vec::new());
        let mut t = 0.0;
        assert!(poll_until(
            &mut input,
            &mut t,
            &mut out,
            &mut log,
            |_, o| !o.is_empty()
        ));
        assert_eq!(out[0].bodies[0].position_m[0], 1.25);
        assert_eq!(out[0].capture_s, 1.25);
        server.join().unwrap();
        assert!(poll_until(
            &mut input,
            &mut t,
            &mut out,
            &mut log,
            |i, _| !i.counters().connected
        ));
        assert!(
            log.iter()
                .any(|l| matches!(l, InputLog::Disconnected { .. }))
        );
        // A second session on the same listener after reconnect_s.
        let server = serve_once(relisten, |sock, s| send_pose(sock, s, 2.5));
        assert!(poll_until(
            &mut input,
            &mut t,
            &mut out,
            &mut log,
            |_, o| o.len() == 2
        ));
        assert_eq!(input.counters().connects, 2);
        assert_eq!(out[1].bodies[0].position_m[0], 2.5);
        server.join().unwrap();
    }

    #[test]
    fn a_framing_error_is_counted_and_the_connection_dropped() {
        let listener = TcpListener::bind("127.0.0.1:0").unwrap();
        let addr = listener.local_addr().unwrap();
        let server = serve_once(listener, |sock, _| {
            // A header whose length is shorter than a header.
            let mut bad = vec![0u8; 24];
            bad[3] = 3;
            sock.write_all(&bad).unwrap();
            std::thread::sleep(Duration::from_millis(200));
        });
        let mut input = VrpnInput::new(&cfg(addr, false), &["robot1".to_string()]);
        let (mut out, mut log) = (Vec::new(), Vec::new());
        let mut t = 0.0;
        assert!(poll_until(
            &mut input,
            &mut t,
            &mut out,
            &mut log,
            |i, _| { i.counters().rejected.get("bad_length") == Some(&1) }
        ));
        assert!(!input.counters().connected);
        assert!(log.iter().any(|l| matches!(
            l,
            InputLog::Rejected {
                kind: "bad_length",
                ..
            }
        )));
        server.join().unwrap();
    }

    #[test]
    fn a_bad_cookie_is_counted() {
        let listener = TcpListener::bind("127.0.0.1:0").unwrap();
        let addr = listener.local_addr().unwrap();
        let server = std::thread::spawn(move || {
            let (mut sock, _) = listener.accept().unwrap();
            sock.write_all(b"SSH-2.0-OpenSSH_9.6\r\n\0\0\0").unwrap();
            std::thread::sleep(Duration::from_millis(200));
        });
        let mut input = VrpnInput::new(&cfg(addr, true), &["robot1".to_string()]);
        let (mut out, mut log) = (Vec::new(), Vec::new());
        let mut t = 0.0;
        assert!(poll_until(
            &mut input,
            &mut t,
            &mut out,
            &mut log,
            |i, _| { i.counters().rejected.contains_key("bad_cookie") }
        ));
        assert_eq!(input.counters().connects, 0);
        server.join().unwrap();
        let _ = codec::MAGIC;
    }
}
