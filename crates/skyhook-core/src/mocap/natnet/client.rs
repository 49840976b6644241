//! The NatNet client without sockets: what to send to the server's command port and when, and
//! what each datagram received means. [`super::NatNetInput`] puts sockets around it.
//!
//! Transitions (times on the owner's clock, s):
//! - not connected: NAT_CONNECT now and every `keepalive_s` until a SERVERINFO answers; the
//!   SERVERINFO sets the stream's NatNet version and the clock frequency;
//! - connected: NAT_REQUEST_MODELDEF at once and every `modeldef_retry_s` until a MODELDEF
//!   answers, and again (at that period at most) when a frame names an id MODELDEF did not;
//!   in unicast a NAT_KEEPALIVE every `keepalive_s` (Motive drops silent unicast clients);
//! - nothing from the server for [`SILENCE_PERIODS`] × `keepalive_s` (at least
//!   [`MIN_SILENCE_S`]): disconnected, back to NAT_CONNECT.
//!
//! Frames before SERVERINFO cannot be decoded (their layout depends on the version) and are
//! ignored.

use super::codec::{
    self, Frame, Message, ModelDef, NAT_KEEPALIVE, NAT_REQUEST_MODELDEF, NatNetError,
    NatNetVersion, ServerInfo,
};
use crate::config::{NatNetConfig, NatNetTransport};
use crate::mocap::{CaptureReport, RigidBodyReport};
use std::collections::HashMap;

/// Keep-alive periods of silence after which the server counts as lost.
pub const SILENCE_PERIODS: f64 = 5.0;
/// The shortest silence after which the server counts as lost (s).
pub const MIN_SILENCE_S: f64 = 2.0;

/// A request the client wants sent to the server's command port.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Request {
    /// NAT_CONNECT.
    Connect,
    /// NAT_REQUEST_MODELDEF.
    RequestModelDef,
    /// NAT_KEEPALIVE.
    KeepAlive,
}

impl Request {
    /// The datagram to send.
    pub fn datagram(self) -> Vec<u8> {
        match self {
            Request::Connect => codec::connect_request(),
            Request::RequestModelDef => codec::empty_message(NAT_REQUEST_MODELDEF).to_vec(),
            Request::KeepAlive => codec::empty_message(NAT_KEEPALIVE).to_vec(),
        }
    }
}

/// What a datagram (or the passing of time) meant.
#[derive(Debug, Clone, PartialEq)]
pub enum ClientEvent {
    /// SERVERINFO answered: the server as it described itself.
    Connected(ServerInfo),
    /// The server went silent; the client is connecting again.
    Lost {
        /// Seconds since the last datagram.
        silent_s: f64,
    },
    /// MODELDEF answered, naming this many rigid bodies.
    ModelDef {
        /// Rigid bodies named.
        bodies: usize,
    },
    /// A frame decoded into a capture.
    Capture(CaptureReport),
    /// A datagram of a kind the client does not use (keep-alive echoes, frames before
    /// SERVERINFO, requests of other clients).
    Ignored,
}

/// The sans-IO NatNet client.
#[derive(Debug, Clone)]
pub struct NatNetClient {
    transport: NatNetTransport,
    keepalive_s: f64,
    modeldef_retry_s: f64,
    server: Option<ServerInfo>,
    names: HashMap<i32, String>,
    last_connect_s: Option<f64>,
    last_keepalive_s: f64,
    last_modeldef_s: Option<f64>,
    modeldef_wanted: bool,
    last_heard_s: f64,
    frame: Frame,
}

impl NatNetClient {
    /// A client for `config` (its transport and periods), not yet connected.
    pub fn new(config: &NatNetConfig) -> Self {
        NatNetClient {
            transport: config.transport,
            keepalive_s: config.keepalive_s,
            modeldef_retry_s: config.modeldef_retry_s,
            server: None,
            names: HashMap::new(),
            last_connect_s: None,
            last_keepalive_s: f64::NEG_INFINITY,
            last_modeldef_s: None,
            modeldef_wanted: false,
            last_heard_s: 0.0,
            frame: Frame::default(),
        }
    }

    /// The server's SERVERINFO once it answered.
    pub fn server(&self) -> Option<&ServerInfo> {
        self.server.as_ref()
    }

    /// The name MODELDEF gave streaming id `id`.
    pub fn name_of(&self, id: i32) -> Option<&str> {
        self.names.get(&id).map(String::as_str)
    }

    /// What is due at `now_s`: appends the requests to send to `requests`; returns
    /// [`ClientEvent::Lost`] when the server has gone silent.
    pub fn poll(&mut self, now_s: f64, requests: &mut Vec<Request>) -> Option<ClientEvent> {
        let lost = self.check_silence(now_s);
        if self.server.is_none() {
            self.due_connect(now_s, requests);
            return lost;
        }
        self.due_modeldef(now_s, requests);
        self.due_keepalive(now_s, requests);
        lost
    }

    fn check_silence(&mut self, now_s: f64) -> Option<ClientEvent> {
        let limit_s = (SILENCE_PERIODS * self.keepalive_s).max(MIN_SILENCE_S);
        let silent_s = now_s - self.last_heard_s;
        if self.server.is_some() && silent_s > limit_s {
            self.server = None;
            self.last_connect_s = None;
            return Some(ClientEvent::Lost { silent_s });
        }
        None
    }

    fn due_connect(&mut self, now_s: f64, requests: &mut Vec<Request>) {
        if self
            .last_connect_s
            .is_none_or(|t| now_s - t >= self.keepalive_s)
        {
            self.last_connect_s = Some(now_s);
            requests.push(Request::Connect);
        }
    }

    fn due_modeldef(&mut self, now_s: f64, requests: &mut Vec<Request>) {
        if self.modeldef_wanted
            && self
                .last_modeldef_s
                .is_none_or(|t| now_s - t >= self.modeldef_retry_s)
        {
            self.last_modeldef_s = Some(now_s);
            requests.push(Request::RequestModelDef);
        }
    }

    fn due_keepalive(&mut self, now_s: f64, requests: &mut Vec<Request>) {
        if self.transport == NatNetTransport::Unicast
            && now_s - self.last_keepalive_s >= self.keepalive_s
        {
            self.last_keepalive_s = now_s;
            requests.push(Request::KeepAlive);
        }
    }

    /// Takes one datagram from the server received at `now_s`. An error is bad input, to be
    /// counted and dropped; the client's state is unchanged by it.
    pub fn on_datagram(&mut self, datagram: &[u8], now_s: f64) -> Result<ClientEvent, NatNetError> {
        let message = codec::decode_message(datagram)?;
        self.last_heard_s = now_s;
        match message {
            Message::ServerInfo(info) => Ok(self.on_server_info(info, now_s)),
            Message::ModelDef(payload) => self.on_model_def(payload),
            Message::Frame(payload) => self.on_frame(payload),
            Message::KeepAlive
            | Message::Unrecognized
            | Message::Connect(_)
            | Message::RequestModelDef => Ok(ClientEvent::Ignored),
        }
    }

    fn on_server_info(&mut self, info: ServerInfo, now_s: f64) -> ClientEvent {
        self.modeldef_wanted = true;
        self.last_modeldef_s = None;
        self.last_keepalive_s = now_s;
        self.server = Some(info.clone());
        ClientEvent::Connected(info)
    }

    fn version(&self) -> Option<NatNetVersion> {
        self.server.as_ref().map(|s| s.natnet_version)
    }

    fn on_model_def(&mut self, payload: &[u8]) -> Result<ClientEvent, NatNetError> {
        let Some(version) = self.version() else {
            return Ok(ClientEvent::Ignored);
        };
        let ModelDef { rigid_bodies, .. } = codec::decode_model_def(payload, version)?;
        self.modeldef_wanted = false;
        let bodies = rigid_bodies.len();
        for d in rigid_bodies {
            self.names.insert(d.id, d.name);
        }
        Ok(ClientEvent::ModelDef { bodies })
    }

    fn on_frame(&mut self, payload: &[u8]) -> Result<ClientEvent, NatNetError> {
        let Some(version) = self.version() else {
            return Ok(ClientEvent::Ignored);
        };
        codec::decode_frame(payload, version, &mut self.frame)?;
        Ok(ClientEvent::Capture(self.report()))
    }

    /// The decoded frame as a capture, names filled in; an unnamed id asks for MODELDEF.
    fn report(&mut self) -> CaptureReport {
        let f = &self.frame;
        let mut bodies = Vec::with_capacity(f.rigid_bodies.len());
        let mut unknown = false;
        for b in &f.rigid_bodies {
            let name = match self.names.get(&b.id) {
                Some(n) => n.clone(),
                None => {
                    unknown = true;
                    String::new()
                }
            };
            bodies.push(RigidBodyReport {
                name,
                id: b.id,
                position_m: b.position_m.map(f64::from),
                q_xyzw: b.q_xyzw.map(f64::from),
                tracked: b.tracking_valid(),
            });
        }
        if unknown {
            self.modeldef_wanted = true;
        }
        CaptureReport {
            frame: u64::try_from(f.frame_number).unwrap_or(0),
            capture_s: self.capture_s(),
            bodies,
        }
    }

    /// Mid-exposure ticks over the clock frequency, or the frame's timestamp without one.
    fn capture_s(&self) -> f64 {
        let t = &self.frame.timing;
        match self.server.as_ref().and_then(|s| s.clock_frequency_hz) {
            Some(hz) if hz > 0 => t.mid_exposure_ticks as f64 / hz as f64,
            _ => t.timestamp_s,
        }
    }
}

#[cfg(test)]
mod tests;
