//! The sans-IO VRPN tracker server session: one client's TCP bytes in, the cookie, the
//! descriptions, the answers to pings and the trackers' poses out (over TCP, or as UDP
//! datagrams once the client offered its UDP port). The simulator (`firmware-sim --mocap
//! vrpn`) owns the sockets.
//!
//! As a `vrpn_Connection_IP` server runs a session (vrpn_Connection.C): both sides write their
//! cookie; after the client's, the server describes its senders (one tracker per body, sensor
//! 0) and types; a client's UDP description (`handle_UDP_message` / `connect_udp_to`) moves
//! the unreliable messages, Pos_Quat among them (`vrpn_Tracker` sends them
//! `vrpn_CONNECTION_LOW_LATENCY`), to UDP; a client's `vrpn_Base ping_message` is answered
//! with an empty `vrpn_Base pong_message` from the same object (vrpn_BaseClass.C), so that
//! the real library's clients do not warn of a silent server.

use super::codec::{
    self, COOKIE_LEN, Message, PING_TYPE, PONG_TYPE, POS_QUAT_TYPE, PosQuat, SystemMessage,
    UDP_BUFLEN, VrpnError, VrpnTime,
};
use std::collections::HashMap;

/// The server's type ids: indices into this list.
const SERVER_TYPES: [&str; 2] = [POS_QUAT_TYPE, PONG_TYPE];
const POS_QUAT_ID: i32 = 0;
const PONG_ID: i32 = 1;

/// Where a server session is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SessionState {
    /// Our cookie sent, the client's not yet read.
    AwaitingCookie,
    /// Messages flow.
    Connected,
    /// The client disconnected or its stream could not be framed.
    Closed,
}

/// What a client's bytes did.
#[derive(Debug, Clone, PartialEq)]
pub enum ServerEvent {
    /// The client's cookie was read.
    Connected {
        /// The client's version.
        version: String,
    },
    /// The client receives unreliable messages on UDP at `host`:`port` from now on.
    UdpOffered {
        /// The client's host (address or name).
        host: String,
        /// The client's UDP port.
        port: u16,
    },
    /// A ping answered.
    Ping,
    /// A description or another system message, handled.
    System,
    /// A message the server has no use for.
    Ignored,
    /// A message inside a sound frame that could not be decoded.
    Rejected(VrpnError),
    /// The client said it disconnects.
    Disconnect,
}

/// One client's session with the tracker server.
#[derive(Debug, Clone)]
pub struct ServerSession {
    trackers: Vec<String>,
    state: SessionState,
    rx: Vec<u8>,
    client_senders: HashMap<i32, String>,
    client_types: HashMap<i32, String>,
    udp: Option<(String, u16)>,
    tcp_seq: u32,
    udp_seq: u32,
}

impl ServerSession {
    /// A session serving the trackers `trackers` (sender id i is tracker i).
    pub fn new(trackers: &[String]) -> ServerSession {
        ServerSession {
            trackers: trackers.to_vec(),
            state: SessionState::AwaitingCookie,
            rx: Vec::new(),
            client_senders: HashMap::new(),
            client_types: HashMap::new(),
            udp: None,
            tcp_seq: 0,
            udp_seq: 0,
        }
    }

    /// Where the session is.
    pub fn state(&self) -> SessionState {
        self.state
    }

    /// The UDP channel the client offered, if any.
    pub fn udp_offer(&self) -> Option<(&str, u16)> {
        self.udp.as_ref().map(|(h, p)| (h.as_str(), *p))
    }

    /// The first bytes to send on a new connection: the cookie.
    pub fn start(&self, tx: &mut Vec<u8>) {
        tx.extend_from_slice(&codec::encode_cookie(0));
    }

    /// Takes bytes read from the client at `time` (the server's clock); appends what to send
    /// to `tx` and what happened to `events`. An error: the stream cannot be framed, drop the
    /// client.
    pub fn on_tcp(
        &mut self,
        bytes: &[u8],
        time: VrpnTime,
        tx: &mut Vec<u8>,
        events: &mut Vec<ServerEvent>,
    ) -> Result<(), VrpnError> {
        if self.state == SessionState::Closed {
            return Ok(());
        }
        self.rx.extend_from_slice(bytes);
        let rx = std::mem::take(&mut self.rx);
        let mut used = 0;
        let result = self.drain(&rx, &mut used, time, tx, events);
        self.rx = rx;
        self.rx.drain(..used);
        if result.is_err() {
            self.state = SessionState::Closed;
            self.rx.clear();
        }
        result
    }

    fn drain(
        &mut self,
        rx: &[u8],
        used: &mut usize,
        time: VrpnTime,
        tx: &mut Vec<u8>,
        events: &mut Vec<ServerEvent>,
    ) -> Result<(), VrpnError> {
        if self.state == SessionState::AwaitingCookie {
            if rx.len() < COOKIE_LEN {
                return Ok(());
            }
            let cookie = codec::decode_cookie(&rx[..COOKIE_LEN])?;
            *used = COOKIE_LEN;
            self.state = SessionState::Connected;
            self.describe_self(time, tx);
            events.push(ServerEvent::Connected {
                version: cookie.version,
            });
        }
        while self.state == SessionState::Connected {
            let Some((msg, n)) = codec::decode_message(&rx[*used..])? else {
                break;
            };
            *used += n;
            let e = self.handle(&msg, time, tx);
            events.push(e);
        }
        Ok(())
    }

    fn send_tcp(&mut self, tx: &mut Vec<u8>, msg: &Message<'_>) {
        codec::encode_message(tx, msg, self.tcp_seq);
        self.tcp_seq = self.tcp_seq.wrapping_add(1);
    }

    fn describe_self(&mut self, time: VrpnTime, tx: &mut Vec<u8>) {
        let senders =
            self.trackers
                .iter()
                .enumerate()
                .map(|(i, n)| SystemMessage::SenderDescription {
                    id: i as i32,
                    name: n.clone(),
                });
        let types = SERVER_TYPES
            .iter()
            .enumerate()
            .map(|(i, n)| SystemMessage::TypeDescription {
                id: i as i32,
                name: n.to_string(),
            });
        let msgs: Vec<_> = senders.chain(types).collect();
        for m in msgs {
            codec::encode_system(tx, time, &m, self.tcp_seq);
            self.tcp_seq = self.tcp_seq.wrapping_add(1);
        }
    }

    fn handle(&mut self, msg: &Message<'_>, time: VrpnTime, tx: &mut Vec<u8>) -> ServerEvent {
        if msg.type_id >= 0 {
            return self.handle_user(msg, time, tx);
        }
        match codec::decode_system(msg) {
            Ok(Some(SystemMessage::SenderDescription { id, name })) => {
                self.client_senders.insert(id, name);
                ServerEvent::System
            }
            Ok(Some(SystemMessage::TypeDescription { id, name })) => {
                self.client_types.insert(id, name);
                ServerEvent::System
            }
            Ok(Some(SystemMessage::UdpDescription { port, host })) => {
                self.udp = Some((host.clone(), port));
                ServerEvent::UdpOffered { host, port }
            }
            Ok(Some(SystemMessage::Disconnect)) => {
                self.state = SessionState::Closed;
                ServerEvent::Disconnect
            }
            Ok(Some(SystemMessage::LogDescription { .. })) => ServerEvent::System,
            Ok(None) => ServerEvent::Ignored,
            Err(e) => ServerEvent::Rejected(e),
        }
    }

    /// A ping from the client's object named like one of our trackers: a pong from ours.
    fn handle_user(&mut self, msg: &Message<'_>, time: VrpnTime, tx: &mut Vec<u8>) -> ServerEvent {
        let is_ping = self
            .client_types
            .get(&msg.type_id)
            .is_some_and(|t| t == PING_TYPE);
        let ours = self
            .client_senders
            .get(&msg.sender)
            .and_then(|n| self.trackers.iter().position(|t| t == n));
        match (is_ping, ours) {
            (true, Some(i)) => {
                let pong = Message {
                    time,
                    sender: i as i32,
                    type_id: PONG_ID,
                    payload: &[],
                };
                self.send_tcp(tx, &pong);
                ServerEvent::Ping
            }
            _ => ServerEvent::Ignored,
        }
    }

    /// Sends tracker `tracker`'s pose `pq` stamped `time`: appended to the last datagram of
    /// `udp` (a new one when it would pass [`UDP_BUFLEN`]) once the client offered UDP, else to
    /// `tx`. Nothing before the cookies are exchanged or for an unknown tracker.
    pub fn pos_quat(
        &mut self,
        tracker: usize,
        time: VrpnTime,
        pq: &PosQuat,
        tx: &mut Vec<u8>,
        udp: &mut Vec<Vec<u8>>,
    ) {
        if self.state != SessionState::Connected || tracker >= self.trackers.len() {
            return;
        }
        let payload = codec::encode_pos_quat(pq);
        let msg = Message {
            time,
            sender: tracker as i32,
            type_id: POS_QUAT_ID,
            payload: &payload,
        };
        if self.udp.is_none() {
            self.send_tcp(tx, &msg);
            return;
        }
        let size = codec::HEADER_LEN + codec::padded(payload.len());
        match udp.last_mut() {
            Some(d) if d.len() + size <= UDP_BUFLEN => codec::encode_message(d, &msg, self.udp_seq),
            _ => {
                let mut d = Vec::with_capacity(UDP_BUFLEN);
                codec::encode_message(&mut d, &msg, self.udp_seq);
                udp.push(d);
            }
        }
        self.udp_seq = self.udp_seq.wrapping_add(1);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mocap::vrpn::client::{ClientEvent, UdpOffer, VrpnClient};

    fn names(v: &[&str]) -> Vec<String> {
        v.iter().map(|s| s.to_string()).collect()
    }

    /// Runs bytes both ways until neither side has anything to say.
    fn pump(
        c: &mut VrpnClient,
        s: &mut ServerSession,
        c_tx: &mut Vec<u8>,
        s_tx: &mut Vec<u8>,
    ) -> (Vec<ClientEvent>, Vec<ServerEvent>) {
        let (mut ce, mut se) = (Vec::new(), Vec::new());
        while !c_tx.is_empty() || !s_tx.is_empty() {
            let to_s = std::mem::take(c_tx);
            s.on_tcp(&to_s, VrpnTime::default(), s_tx, &mut se).unwrap();
            let to_c = std::mem::take(s_tx);
            c.on_tcp(&to_c, VrpnTime::default(), c_tx, &mut ce).unwrap();
        }
        (ce, se)
    }

    fn pq(x: f64) -> PosQuat {
        PosQuat {
            sensor: 0,
            position_m: [x, 0.0, 1.0],
            q_xyzw: [0.0, 0.0, 0.0, 1.0],
        }
    }

    #[test]
    fn our_client_and_server_agree_over_tcp() {
        let trackers = names(&["robot1", "payload"]);
        let mut s = ServerSession::new(&trackers);
        let mut c = VrpnClient::new(&names(&["payload"]), None);
        let (mut c_tx, mut s_tx) = (Vec::new(), Vec::new());
        c.start(&mut c_tx);
        s.start(&mut s_tx);
        let (ce, se) = pump(&mut c, &mut s, &mut c_tx, &mut s_tx);
        assert!(ce.contains(&ClientEvent::Connected {
            version: codec::MAGIC.into()
        }));
        assert!(se.contains(&ServerEvent::Connected {
            version: codec::MAGIC.into()
        }));
        assert_eq!(s.state(), SessionState::Connected);
        let mut udp = Vec::new();
        let t = VrpnTime { sec: 2, usec: 10 };
        s.pos_quat(0, t, &pq(1.0), &mut s_tx, &mut udp);
        s.pos_quat(1, t, &pq(2.0), &mut s_tx, &mut udp);
        s.pos_quat(2, t, &pq(3.0), &mut s_tx, &mut udp); // no such tracker
        assert!(udp.is_empty());
        let (ce, _) = pump(&mut c, &mut s, &mut c_tx, &mut s_tx);
        let caps: Vec<_> = ce
            .iter()
            .filter_map(|e| match e {
                ClientEvent::Capture(c) => Some(c),
                _ => None,
            })
            .collect();
        assert_eq!(caps.len(), 1);
        assert_eq!(caps[0].bodies[0].name, "payload");
        assert_eq!(caps[0].bodies[0].position_m[0], 2.0);
        assert_eq!(caps[0].capture_s, t.as_secs());
    }

    #[test]
    fn an_offered_udp_port_moves_the_poses_to_datagrams() {
        let trackers: Vec<String> = (0..20).map(|i| format!("b{i}")).collect();
        let mut s = ServerSession::new(&trackers);
        let offer = UdpOffer {
            host: "127.0.0.1".into(),
            port: 4321,
        };
        let mut c = VrpnClient::new(&trackers, Some(offer));
        let (mut c_tx, mut s_tx) = (Vec::new(), Vec::new());
        c.start(&mut c_tx);
        s.start(&mut s_tx);
        let (_, se) = pump(&mut c, &mut s, &mut c_tx, &mut s_tx);
        assert!(se.contains(&ServerEvent::UdpOffered {
            host: "127.0.0.1".into(),
            port: 4321
        }));
        let mut udp = Vec::new();
        for i in 0..20 {
            s.pos_quat(i, VrpnTime::default(), &pq(i as f64), &mut s_tx, &mut udp);
        }
        assert!(s_tx.is_empty());
        // 20 messages of 88 bytes: 16 in the first datagram (1408 <= 1472), 4 in the second.
        assert_eq!(udp.len(), 2);
        assert!(udp.iter().all(|d| d.len() <= UDP_BUFLEN));
        let mut ev = Vec::new();
        for d in &udp {
            c.on_udp(d, &mut ev).unwrap();
        }
        assert_eq!(
            ev.iter()
                .filter(|e| matches!(e, ClientEvent::Capture(_)))
                .count(),
            20
        );
    }

    #[test]
    fn a_ping_from_a_tracker_gets_a_pong() {
        let mut s = ServerSession::new(&names(&["robot1"]));
        let mut tx = Vec::new();
        let mut ev = Vec::new();
        let mut c = codec::encode_cookie(0).to_vec();
        codec::encode_system(
            &mut c,
            VrpnTime::default(),
            &SystemMessage::SenderDescription {
                id: 3,
                name: "robot1".into(),
            },
            0,
        );
        codec::encode_system(
            &mut c,
            VrpnTime::default(),
            &SystemMessage::TypeDescription {
                id: 7,
                name: PING_TYPE.into(),
            },
            0,
        );
        codec::encode_message(
            &mut c,
            &Message {
                time: VrpnTime::default(),
                sender: 3,
                type_id: 7,
                payload: &[],
            },
            0,
        );
        s.on_tcp(&c, VrpnTime { sec: 9, usec: 0 }, &mut tx, &mut ev)
            .unwrap();
        assert_eq!(ev.last(), Some(&ServerEvent::Ping));
        // The last message sent: the pong, from sender 0, type 1, empty.
        let mut at = 0;
        let mut last = None;
        while let Some((m, n)) = codec::decode_message(&tx[at..]).unwrap() {
            last = Some((m.sender, m.type_id, m.payload.len()));
            at += n;
        }
        assert_eq!(last, Some((0, PONG_ID, 0)));
    }

    #[test]
    fn a_clients_bad_cookie_closes_the_session() {
        let mut s = ServerSession::new(&names(&["robot1"]));
        let (mut tx, mut ev) = (Vec::new(), Vec::new());
        let err = s
            .on_tcp(
                b"GET / HTTP/1.1\r\nHost: x\r\n\r\n",
                VrpnTime::default(),
                &mut tx,
                &mut ev,
            )
            .unwrap_err();
        assert_eq!(err.kind(), "bad_cookie");
        assert_eq!(s.state(), SessionState::Closed);
        let mut udp = Vec::new();
        s.pos_quat(0, VrpnTime::default(), &pq(0.0), &mut tx, &mut udp);
        assert!(tx.is_empty() && udp.is_empty());
    }
}
