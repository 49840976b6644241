//! The sans-IO VRPN tracker client: the bytes of one TCP session (and of the UDP data channel
//! it offers the server) in, captures and the bytes to send out. The caller owns the sockets
//! and the clock.
//!
//! A session, as `vrpn_Endpoint_IP` runs one (vrpn_Connection.C: `setup_new_connection`,
//! `finish_new_connection_setup`): each side writes its cookie; once the server's cookie is
//! read and checked, the client describes its UDP port (when it has one:
//! `pack_udp_description`), its senders (one per tracker name) and the types it uses; the
//! server's sender and type descriptions fill the maps from the server's ids to names
//! (`handle_sender_message`, `handle_type_message`); every `vrpn_Tracker Pos_Quat` of sensor 0
//! from a named tracker becomes one [`CaptureReport`] (one body, frame 0, capture time the
//! message time).

use super::codec::{self, COOKIE_LEN, Message, POS_QUAT_TYPE, SystemMessage, VrpnError, VrpnTime};
use crate::mocap::{CaptureReport, RigidBodyReport};
use std::collections::HashMap;

/// Where a session is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ClientState {
    /// Our cookie sent, the server's not yet read.
    AwaitingCookie,
    /// The cookies exchanged: messages flow.
    Connected,
    /// The server sent its disconnect message, or the stream could not be framed: the
    /// caller drops the connection.
    Closed,
}

/// What a call on the client produced, one per message (and one for the cookie).
#[derive(Debug, Clone, PartialEq)]
pub enum ClientEvent {
    /// The server's cookie was read: the session is up.
    Connected {
        /// The server's version (its magic).
        version: String,
    },
    /// A pose of one of the named trackers.
    Capture(CaptureReport),
    /// A system message, handled.
    System,
    /// A message the client does not use: another type, another sender, another sensor,
    /// or an id the server has not described.
    Ignored,
    /// A message that could not be decoded; the session goes on (its framing was sound).
    Rejected(VrpnError),
    /// The server said it disconnects.
    Disconnect,
}

/// The UDP data channel the client offers: the server sends its unreliable messages there.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct UdpOffer {
    /// The host the server should send to (the client's address on the TCP connection).
    pub host: String,
    /// The UDP port the client receives on.
    pub port: u16,
}

/// The client's own type ids (the indices of [`CLIENT_TYPES`]).
const CLIENT_TYPES: [&str; 1] = [POS_QUAT_TYPE];

/// One session of a tracker client.
#[derive(Debug, Clone)]
pub struct VrpnClient {
    trackers: Vec<String>,
    udp: Option<UdpOffer>,
    state: ClientState,
    rx: Vec<u8>,
    senders: HashMap<i32, String>,
    types: HashMap<i32, String>,
    seq: u32,
    server_version: Option<String>,
}

impl VrpnClient {
    /// A client of the trackers `trackers` (names without `@host`), offering the UDP channel
    /// `udp` when given.
    pub fn new(trackers: &[String], udp: Option<UdpOffer>) -> VrpnClient {
        VrpnClient {
            trackers: trackers.to_vec(),
            udp,
            state: ClientState::AwaitingCookie,
            rx: Vec::new(),
            senders: HashMap::new(),
            types: HashMap::new(),
            seq: 0,
            server_version: None,
        }
    }

    /// Where the session is.
    pub fn state(&self) -> ClientState {
        self.state
    }

    /// The server's version, once its cookie was read.
    pub fn server_version(&self) -> Option<&str> {
        self.server_version.as_deref()
    }

    /// The server's name for its sender `id`, once described.
    pub fn sender_name(&self, id: i32) -> Option<&str> {
        self.senders.get(&id).map(String::as_str)
    }

    /// The first bytes to send on a new TCP connection: the cookie.
    pub fn start(&self, tx: &mut Vec<u8>) {
        tx.extend_from_slice(&codec::encode_cookie(0));
    }

    /// Takes bytes read from the TCP stream at `time` (the caller's clock, for the messages
    /// sent back); appends to `tx` what to send and to `events` what happened. An error is a
    /// stream that cannot be framed any further (a bad cookie, a bad length): the caller drops
    /// the connection. Undecodable messages inside a sound frame are events, not errors.
    pub fn on_tcp(
        &mut self,
        bytes: &[u8],
        time: VrpnTime,
        tx: &mut Vec<u8>,
        events: &mut Vec<ClientEvent>,
    ) -> Result<(), VrpnError> {
        if self.state == ClientState::Closed {
            return Ok(());
        }
        self.rx.extend_from_slice(bytes);
        let mut used = 0;
        let result = self.drain(&mut used, time, tx, events);
        self.rx.drain(..used);
        if result.is_err() {
            self.state = ClientState::Closed;
            self.rx.clear();
        }
        result
    }

    fn drain(
        &mut self,
        used: &mut usize,
        time: VrpnTime,
        tx: &mut Vec<u8>,
        events: &mut Vec<ClientEvent>,
    ) -> Result<(), VrpnError> {
        if self.state == ClientState::AwaitingCookie {
            if self.rx.len() < COOKIE_LEN {
                return Ok(());
            }
            let cookie = codec::decode_cookie(&self.rx[..COOKIE_LEN])?;
            *used = COOKIE_LEN;
            self.state = ClientState::Connected;
            self.server_version = Some(cookie.version.clone());
            self.describe_self(time, tx);
            events.push(ClientEvent::Connected {
                version: cookie.version,
            });
        }
        let rx = std::mem::take(&mut self.rx);
        let mut out = Ok(());
        while self.state == ClientState::Connected {
            match codec::decode_message(&rx[*used..]) {
                Ok(Some((msg, n))) => {
                    *used += n;
                    let e = self.handle(&msg);
                    events.push(e);
                }
                Ok(None) => break,
                Err(e) => {
                    out = Err(e);
                    break;
                }
            }
        }
        self.rx = rx;
        out
    }

    /// Takes one UDP datagram (one or more whole messages, `getOneUDPMessage`). A datagram
    /// that cannot be framed is dropped (the error returned, for the count); the session goes
    /// on, as TCP still frames.
    pub fn on_udp(
        &mut self,
        datagram: &[u8],
        events: &mut Vec<ClientEvent>,
    ) -> Result<(), VrpnError> {
        if self.state != ClientState::Connected {
            return Ok(());
        }
        let mut at = 0;
        while at < datagram.len() {
            let (msg, n) = codec::decode_datagram_message(&datagram[at..])?;
            at += n;
            let e = self.handle(&msg);
            events.push(e);
        }
        Ok(())
    }

    /// Our UDP port, senders and types, once the server's cookie is in.
    fn describe_self(&mut self, time: VrpnTime, tx: &mut Vec<u8>) {
        let mut msgs = Vec::new();
        if let Some(u) = &self.udp {
            msgs.push(SystemMessage::UdpDescription {
                port: u.port,
                host: u.host.clone(),
            });
        }
        for (i, name) in self.trackers.iter().enumerate() {
            msgs.push(SystemMessage::SenderDescription {
                id: i as i32,
                name: name.clone(),
            });
        }
        for (i, name) in CLIENT_TYPES.iter().enumerate() {
            msgs.push(SystemMessage::TypeDescription {
                id: i as i32,
                name: name.to_string(),
            });
        }
        for m in msgs {
            codec::encode_system(tx, time, &m, self.seq);
            self.seq = self.seq.wrapping_add(1);
        }
    }

    fn handle(&mut self, msg: &Message<'_>) -> ClientEvent {
        if msg.type_id < 0 {
            return self.handle_system(msg);
        }
        match self.types.get(&msg.type_id) {
            Some(t) if t == POS_QUAT_TYPE => self.handle_pos_quat(msg),
            _ => ClientEvent::Ignored,
        }
    }

    fn handle_system(&mut self, msg: &Message<'_>) -> ClientEvent {
        match codec::decode_system(msg) {
            Ok(Some(SystemMessage::SenderDescription { id, name })) => {
                self.senders.insert(id, name);
                ClientEvent::System
            }
            Ok(Some(SystemMessage::TypeDescription { id, name })) => {
                self.types.insert(id, name);
                ClientEvent::System
            }
            Ok(Some(SystemMessage::Disconnect)) => {
                self.state = ClientState::Closed;
                ClientEvent::Disconnect
            }
            // The server's UDP port and log wishes: this client sends it nothing unreliable
            // and keeps no log.
            Ok(Some(_)) => ClientEvent::System,
            Ok(None) => ClientEvent::Ignored,
            Err(e) => ClientEvent::Rejected(e),
        }
    }

    fn handle_pos_quat(&self, msg: &Message<'_>) -> ClientEvent {
        let Some(name) = self.senders.get(&msg.sender) else {
            return ClientEvent::Ignored;
        };
        if !self.trackers.iter().any(|t| t == name) {
            return ClientEvent::Ignored;
        }
        let pq = match codec::decode_pos_quat(msg.payload) {
            Ok(pq) => pq,
            Err(e) => return ClientEvent::Rejected(e),
        };
        if pq.sensor != 0 {
            return ClientEvent::Ignored;
        }
        ClientEvent::Capture(CaptureReport {
            frame: 0,
            capture_s: msg.time.as_secs(),
            bodies: vec![RigidBodyReport {
                name: name.clone(),
                id: pq.sensor,
                position_m: pq.position_m,
                q_xyzw: pq.q_xyzw,
                tracked: true,
            }],
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mocap::vrpn::codec::{PosQuat, encode_pos_quat};

    fn names(v: &[&str]) -> Vec<String> {
        v.iter().map(|s| s.to_string()).collect()
    }

    fn sys(out: &mut Vec<u8>, m: SystemMessage) {
        codec::encode_system(out, VrpnTime::default(), &m, 0);
    }

    fn pos_quat(out: &mut Vec<u8>, sender: i32, type_id: i32, sensor: i32, t: VrpnTime, x: f64) {
        let p = encode_pos_quat(&PosQuat {
            sensor,
            position_m: [x, 2.0, 3.0],
            q_xyzw: [0.0, 0.0, 0.0, 1.0],
        });
        codec::encode_message(
            out,
            &Message {
                time: t,
                sender,
                type_id,
                payload: &p,
            },
            0,
        );
    }

    /// The server's side up to its descriptions: cookie, senders 0 "other" and 1 "robot1",
    /// type 5 Pos_Quat.
    fn server_hello() -> Vec<u8> {
        let mut s = codec::encode_cookie(0).to_vec();
        sys(
            &mut s,
            SystemMessage::SenderDescription {
                id: 0,
                name: "other".into(),
            },
        );
        sys(
            &mut s,
            SystemMessage::SenderDescription {
                id: 1,
                name: "robot1".into(),
            },
        );
        sys(
            &mut s,
            SystemMessage::TypeDescription {
                id: 5,
                name: POS_QUAT_TYPE.into(),
            },
        );
        s
    }

    #[test]
    fn start_sends_the_cookie_and_the_cookie_brings_our_descriptions() {
        let mut c = VrpnClient::new(
            &names(&["robot1"]),
            Some(UdpOffer {
                host: "127.0.0.1".into(),
                port: 5000,
            }),
        );
        let mut tx = Vec::new();
        c.start(&mut tx);
        assert_eq!(tx, codec::encode_cookie(0));
        tx.clear();
        let mut ev = Vec::new();
        c.on_tcp(
            &codec::encode_cookie(0)[..10],
            VrpnTime::default(),
            &mut tx,
            &mut ev,
        )
        .unwrap();
        assert!(ev.is_empty() && tx.is_empty());
        assert_eq!(c.state(), ClientState::AwaitingCookie);
        c.on_tcp(
            &codec::encode_cookie(0)[10..],
            VrpnTime::default(),
            &mut tx,
            &mut ev,
        )
        .unwrap();
        assert_eq!(c.state(), ClientState::Connected);
        assert_eq!(
            ev,
            vec![ClientEvent::Connected {
                version: codec::MAGIC.into()
            }]
        );
        // UDP description, then the sender, then the type.
        let mut sent = Vec::new();
        let mut at = 0;
        while let Some((m, n)) = codec::decode_message(&tx[at..]).unwrap() {
            sent.push(codec::decode_system(&m).unwrap().unwrap());
            at += n;
        }
        assert_eq!(
            sent,
            vec![
                SystemMessage::UdpDescription {
                    port: 5000,
                    host: "127.0.0.1".into()
                },
                SystemMessage::SenderDescription {
                    id: 0,
                    name: "robot1".into()
                },
                SystemMessage::TypeDescription {
                    id: 0,
                    name: POS_QUAT_TYPE.into()
                },
            ]
        );
    }

    #[test]
    fn pos_quat_of_a_named_tracker_is_a_capture_at_the_message_time() {
        let mut c = VrpnClient::new(&names(&["robot1"]), None);
        let mut s = server_hello();
        let t = VrpnTime {
            sec: 3,
            usec: 500_000,
        };
        pos_quat(&mut s, 1, 5, 0, t, 1.5);
        pos_quat(&mut s, 0, 5, 0, t, 9.0); // "other": not asked for
        pos_quat(&mut s, 1, 5, 1, t, 9.0); // sensor 1
        pos_quat(&mut s, 1, 6, 0, t, 9.0); // undescribed type
        pos_quat(&mut s, 7, 5, 0, t, 9.0); // undescribed sender
        let (mut tx, mut ev) = (Vec::new(), Vec::new());
        // Byte by byte: framing across reads.
        for b in s.chunks(1) {
            c.on_tcp(b, VrpnTime::default(), &mut tx, &mut ev).unwrap();
        }
        let caps: Vec<_> = ev
            .iter()
            .filter_map(|e| match e {
                ClientEvent::Capture(c) => Some(c.clone()),
                _ => None,
            })
            .collect();
        assert_eq!(caps.len(), 1);
        assert_eq!(caps[0].capture_s, 3.5);
        assert_eq!(caps[0].bodies[0].name, "robot1");
        assert_eq!(caps[0].bodies[0].position_m, [1.5, 2.0, 3.0]);
        assert_eq!(ev.iter().filter(|e| **e == ClientEvent::Ignored).count(), 4);
        assert_eq!(c.sender_name(1), Some("robot1"));
    }

    #[test]
    fn udp_datagrams_carry_whole_messages() {
        let mut c = VrpnClient::new(&names(&["robot1"]), None);
        let (mut tx, mut ev) = (Vec::new(), Vec::new());
        // Before the session: nothing.
        let mut d = Vec::new();
        pos_quat(&mut d, 1, 5, 0, VrpnTime::default(), 1.0);
        c.on_udp(&d, &mut ev).unwrap();
        assert!(ev.is_empty());
        c.on_tcp(&server_hello(), VrpnTime::default(), &mut tx, &mut ev)
            .unwrap();
        ev.clear();
        pos_quat(&mut d, 1, 5, 0, VrpnTime::default(), 2.0);
        c.on_udp(&d, &mut ev).unwrap();
        assert_eq!(ev.len(), 2);
        assert!(ev.iter().all(|e| matches!(e, ClientEvent::Capture(_))));
        let err = c.on_udp(&d[..d.len() - 1], &mut ev).unwrap_err();
        assert_eq!(err.kind(), "truncated");
        assert_eq!(
            c.state(),
            ClientState::Connected,
            "a bad datagram does not end the session"
        );
    }

    #[test]
    fn a_bad_cookie_or_length_closes_the_session() {
        let mut c = VrpnClient::new(&names(&["robot1"]), None);
        let (mut tx, mut ev) = (Vec::new(), Vec::new());
        let err = c
            .on_tcp(&[b'x'; 24], VrpnTime::default(), &mut tx, &mut ev)
            .unwrap_err();
        assert_eq!(err.kind(), "bad_cookie");
        assert_eq!(c.state(), ClientState::Closed);

        let mut c = VrpnClient::new(&names(&["robot1"]), None);
        let mut s = server_hello();
        let mut bad = Vec::new();
        pos_quat(&mut bad, 1, 5, 0, VrpnTime::default(), 1.0);
        bad[0..4].copy_from_slice(&10u32.to_be_bytes());
        s.extend_from_slice(&bad);
        let err = c
            .on_tcp(&s, VrpnTime::default(), &mut tx, &mut ev)
            .unwrap_err();
        assert_eq!(err.kind(), "bad_length");
        assert_eq!(c.state(), ClientState::Closed);
    }

    #[test]
    fn a_bad_payload_is_rejected_and_the_session_goes_on() {
        let mut c = VrpnClient::new(&names(&["robot1"]), None);
        let mut s = server_hello();
        codec::encode_message(
            &mut s,
            &Message {
                time: VrpnTime::default(),
                sender: 1,
                type_id: 5,
                payload: &[0; 60],
            },
            0,
        );
        pos_quat(&mut s, 1, 5, 0, VrpnTime::default(), 1.0);
        let (mut tx, mut ev) = (Vec::new(), Vec::new());
        c.on_tcp(&s, VrpnTime::default(), &mut tx, &mut ev).unwrap();
        assert!(
            ev.iter()
                .any(|e| matches!(e, ClientEvent::Rejected(e) if e.kind() == "bad_payload"))
        );
        assert!(matches!(ev.last(), Some(ClientEvent::Capture(_))));
    }

    #[test]
    fn the_servers_disconnect_closes() {
        let mut c = VrpnClient::new(&names(&["robot1"]), None);
        let mut s = server_hello();
        sys(&mut s, SystemMessage::Disconnect);
        pos_quat(&mut s, 1, 5, 0, VrpnTime::default(), 1.0);
        let (mut tx, mut ev) = (Vec::new(), Vec::new());
        c.on_tcp(&s, VrpnTime::default(), &mut tx, &mut ev).unwrap();
        assert_eq!(ev.last(), Some(&ClientEvent::Disconnect));
        assert_eq!(c.state(), ClientState::Closed);
    }
}
