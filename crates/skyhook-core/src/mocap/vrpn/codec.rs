//! The VRPN wire format: the version cookie, the message header, the system messages the
//! connection layer exchanges, `vrpn_Tracker Pos_Quat` and the UDP connection request.
//!
//! Read from the VRPN library (github.com/vrpn/vrpn, version 07.35):
//! - `vrpn_Connection.C`: `vrpn_MAGIC` ("vrpn: ver. 07.35", `vrpn_MAGICLEN` 16), the cookie of
//!   `vrpn_COOKIE_SIZE` = 16 + `vrpn_ALIGN` (8) = 24 bytes written by `write_vrpn_cookie` as
//!   `"%s  %c"` (magic, two spaces, the log mode as a digit) and zero-padded, read back by
//!   `finish_new_connection_setup` at `recvbuf[vrpn_MAGICLEN + 2]`; `check_vrpn_cookie`
//!   compares through the magic's last `.` (minor versions interoperate);
//! - `vrpn_Endpoint::marshall_message`: five big-endian 32-bit words (length, time sec, time
//!   usec, sender, type), a sequence number in the sixth word, the header padded to 24 bytes;
//!   the length counts the padded header and the unpadded payload; the payload is padded to a
//!   multiple of 8; `getOneTCPMessage` / `getOneUDPMessage` read them back the same way;
//! - `pack_sender_description` / `pack_type_description` (the id in the sender field, the
//!   body a 32-bit name length counting the NUL, then the name and its NUL), `handle_sender_message`
//!   (names at most `cName`, 100 bytes), `pack_udp_description` (the port in the sender field,
//!   the host as a NUL-terminated string), `pack_log_description` (the mode in the sender
//!   field, two lengths then two NUL-terminated names);
//! - `vrpn_udp_request_lob_packet`: the UDP connection request, `"%s %d"` (the client's host
//!   and the TCP port it listens on) and its NUL, to the server's port;
//! - `vrpn_Connection.h`: the system types (-1 sender, -2 type, -3 UDP, -4 log descriptions,
//!   -5 disconnect);
//! - `vrpn_Tracker.C`, `vrpn_Tracker::encode_to`: Pos_Quat is the sensor (32 bits), the sensor
//!   again as padding, then the position (3 x f64) and the quaternion (4 x f64, x y z w), all
//!   big-endian (`vrpn_buffer`, vrpn_Shared.C).

use thiserror::Error;

/// The version VRPN 07.35 announces (`vrpn_MAGIC`).
pub const MAGIC: &str = "vrpn: ver. 07.35";
/// The bytes of the magic that must match (through its last `.`): other minor versions
/// interoperate (`check_vrpn_cookie`).
pub const MAGIC_MAJOR: &str = "vrpn: ver. 07.";
/// Length of the magic (`vrpn_MAGICLEN`).
pub const MAGIC_LEN: usize = 16;
/// Length of the cookie on the wire (`vrpn_COOKIE_SIZE`).
pub const COOKIE_LEN: usize = 24;
/// Alignment of headers and payloads (`vrpn_ALIGN`, bytes).
pub const ALIGN: usize = 8;
/// The header on the wire, padded to [`ALIGN`] (bytes).
pub const HEADER_LEN: usize = 24;
/// The longest payload accepted (bytes): VRPN's TCP input buffer holds 64000 bytes
/// (`vrpn_CONNECTION_TCP_BUFLEN`); anything longer is a framing error.
pub const MAX_PAYLOAD: usize = 64_000;
/// The longest sender or type name, NUL included (`cName`, bytes).
pub const MAX_NAME: usize = 100;
/// The largest UDP datagram VRPN sends (`vrpn_CONNECTION_UDP_BUFLEN`, bytes).
pub const UDP_BUFLEN: usize = 1472;
/// The type of a tracker's pose report.
pub const POS_QUAT_TYPE: &str = "vrpn_Tracker Pos_Quat";
/// The type a client's `vrpn_BaseClass` pings its server with.
pub const PING_TYPE: &str = "vrpn_Base ping_message";
/// The type a server answers a ping with.
pub const PONG_TYPE: &str = "vrpn_Base pong_message";
/// Length of a Pos_Quat payload (bytes).
pub const POS_QUAT_LEN: usize = 64;

/// A system message type of the connection layer (negative type ids, `vrpn_Connection.h`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(i32)]
pub enum SystemType {
    /// Names one of the peer's senders.
    SenderDescription = -1,
    /// Names one of the peer's message types.
    TypeDescription = -2,
    /// The UDP port (and host) the peer receives the unreliable channel on.
    UdpDescription = -3,
    /// The logging the peer asks for.
    LogDescription = -4,
    /// The peer is closing the connection.
    Disconnect = -5,
}

impl SystemType {
    /// The system type of a (negative) type id, `None` for one this codec does not know.
    pub fn from_id(id: i32) -> Option<SystemType> {
        match id {
            -1 => Some(SystemType::SenderDescription),
            -2 => Some(SystemType::TypeDescription),
            -3 => Some(SystemType::UdpDescription),
            -4 => Some(SystemType::LogDescription),
            -5 => Some(SystemType::Disconnect),
            _ => None,
        }
    }
}

/// Why bytes from a VRPN peer were refused.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum VrpnError {
    /// Fewer bytes than the structure needs.
    #[error("{what}: {have} bytes, {need} needed")]
    Truncated {
        /// What was being read.
        what: &'static str,
        /// Bytes needed.
        need: usize,
        /// Bytes there.
        have: usize,
    },
    /// The peer's cookie is not VRPN 07.x.
    #[error("version cookie: {got:?} is not {MAGIC_MAJOR}x")]
    BadCookie {
        /// What the peer sent (lossy text of the magic's bytes).
        got: String,
    },
    /// The cookie's log mode is not a digit 0..=3.
    #[error("version cookie: log mode byte {byte:#04x} is not '0'..='3'")]
    BadLogMode {
        /// The byte at `MAGIC_LEN + 2`.
        byte: u8,
    },
    /// A header's length field is shorter than the header or longer than [`MAX_PAYLOAD`].
    #[error("message header: length {len} outside {HEADER_LEN}..={max}", max = HEADER_LEN + MAX_PAYLOAD)]
    BadLength {
        /// The length field.
        len: u32,
    },
    /// A name (sender, type, host) is malformed.
    #[error("{what}: {reason}")]
    BadName {
        /// Which name.
        what: &'static str,
        /// What is wrong with it.
        reason: &'static str,
    },
    /// A payload has the wrong size for its type.
    #[error("{what}: payload of {len} bytes, {want} expected")]
    BadPayload {
        /// Which message.
        what: &'static str,
        /// The payload's length.
        len: usize,
        /// The length its type has.
        want: usize,
    },
    /// A pose with a non-finite number.
    #[error("Pos_Quat: non-finite {field}")]
    NonFinite {
        /// `position` or `quaternion`.
        field: &'static str,
    },
    /// A UDP connection request that is not `"host port"`.
    #[error("UDP connection request: {reason}")]
    BadUdpRequest {
        /// What is wrong with it.
        reason: &'static str,
    },
}

impl VrpnError {
    /// The short kind [`crate::mocap::InputCounters::reject`] counts this error under.
    pub fn kind(&self) -> &'static str {
        match self {
            VrpnError::Truncated { .. } => "truncated",
            VrpnError::BadCookie { .. } => "bad_cookie",
            VrpnError::BadLogMode { .. } => "bad_log_mode",
            VrpnError::BadLength { .. } => "bad_length",
            VrpnError::BadName { .. } => "bad_name",
            VrpnError::BadPayload { .. } => "bad_payload",
            VrpnError::NonFinite { .. } => "non_finite",
            VrpnError::BadUdpRequest { .. } => "bad_udp_request",
        }
    }
}

/// A message time (`struct timeval` as VRPN sends it: 32-bit seconds and microseconds).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct VrpnTime {
    /// Whole seconds.
    pub sec: u32,
    /// Microseconds, 0..1_000_000 from a well-behaved sender.
    pub usec: u32,
}

impl VrpnTime {
    /// The time of `t_s` seconds (clamped to 0..=u32::MAX s, rounded to the microsecond).
    pub fn from_secs(t_s: f64) -> VrpnTime {
        let us = (t_s.max(0.0) * 1e6).round();
        let us = if us.is_finite() {
            us.min(u32::MAX as f64 * 1e6) as u64
        } else {
            0
        };
        VrpnTime {
            sec: (us / 1_000_000) as u32,
            usec: (us % 1_000_000) as u32,
        }
    }

    /// The time in seconds.
    pub fn as_secs(self) -> f64 {
        self.sec as f64 + self.usec as f64 * 1e-6
    }
}

/// One message as framed on the wire (payload borrowed, padding stripped).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Message<'a> {
    /// When the sender generated it, on the sender's clock.
    pub time: VrpnTime,
    /// The sender's id for the sending object (for system messages: their parameter).
    pub sender: i32,
    /// The sender's id for the message type (negative: a [`SystemType`]).
    pub type_id: i32,
    /// The payload, without padding.
    pub payload: &'a [u8],
}

/// `n` rounded up to a multiple of [`ALIGN`].
pub fn padded(n: usize) -> usize {
    n.div_ceil(ALIGN) * ALIGN
}

/// The cookie a side sends first, with `log_mode` (0: none; `vrpn_LOG_INCOMING` 1,
/// `vrpn_LOG_OUTGOING` 2) asked of the peer.
pub fn encode_cookie(log_mode: u8) -> [u8; COOKIE_LEN] {
    let mut c = [0u8; COOKIE_LEN];
    c[..MAGIC_LEN].copy_from_slice(MAGIC.as_bytes());
    c[MAGIC_LEN] = b' ';
    c[MAGIC_LEN + 1] = b' ';
    c[MAGIC_LEN + 2] = b'0' + log_mode.min(3);
    c
}

/// What a peer's cookie says.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Cookie {
    /// The peer's magic (e.g. `vrpn: ver. 07.35`).
    pub version: String,
    /// The log mode the peer asks for (0..=3).
    pub log_mode: u8,
}

/// Reads a peer's cookie from the first [`COOKIE_LEN`] bytes of `buf`.
pub fn decode_cookie(buf: &[u8]) -> Result<Cookie, VrpnError> {
    if buf.len() < COOKIE_LEN {
        return Err(VrpnError::Truncated {
            what: "version cookie",
            need: COOKIE_LEN,
            have: buf.len(),
        });
    }
    let magic = &buf[..MAGIC_LEN];
    let version = String::from_utf8_lossy(magic).into_owned();
    if !magic.starts_with(MAGIC_MAJOR.as_bytes()) {
        return Err(VrpnError::BadCookie { got: version });
    }
    let byte = buf[MAGIC_LEN + 2];
    if !(b'0'..=b'3').contains(&byte) {
        return Err(VrpnError::BadLogMode { byte });
    }
    Ok(Cookie {
        version,
        log_mode: byte - b'0',
    })
}

/// Appends one message (header, padded payload) to `out`. `seq` is the sequence number VRPN
/// puts after the header's five words (only sniffers read it). Payloads longer than
/// [`MAX_PAYLOAD`] are the caller's bug: the encoders here never make one.
pub fn encode_message(out: &mut Vec<u8>, msg: &Message<'_>, seq: u32) {
    let len = (HEADER_LEN + msg.payload.len()) as u32;
    for word in [
        len,
        msg.time.sec,
        msg.time.usec,
        msg.sender as u32,
        msg.type_id as u32,
        seq,
    ] {
        out.extend_from_slice(&word.to_be_bytes());
    }
    out.extend_from_slice(msg.payload);
    out.resize(out.len() + padded(msg.payload.len()) - msg.payload.len(), 0);
}

fn be_u32(b: &[u8], at: usize) -> u32 {
    u32::from_be_bytes([b[at], b[at + 1], b[at + 2], b[at + 3]])
}

fn be_f64(b: &[u8], at: usize) -> f64 {
    let mut w = [0u8; 8];
    w.copy_from_slice(&b[at..at + 8]);
    f64::from_be_bytes(w)
}

/// Reads the message at the start of `buf`: `Ok(None)` when `buf` does not yet hold all of it
/// (a TCP stream), else the message and the bytes it took (padding included). A length field
/// outside [`HEADER_LEN`]`..=HEADER_LEN + MAX_PAYLOAD` is an error: the stream cannot be
/// framed past it.
pub fn decode_message(buf: &[u8]) -> Result<Option<(Message<'_>, usize)>, VrpnError> {
    if buf.len() < HEADER_LEN {
        return Ok(None);
    }
    let len = be_u32(buf, 0);
    if (len as usize) < HEADER_LEN || len as usize > HEADER_LEN + MAX_PAYLOAD {
        return Err(VrpnError::BadLength { len });
    }
    let payload_len = len as usize - HEADER_LEN;
    let total = HEADER_LEN + padded(payload_len);
    if buf.len() < total {
        return Ok(None);
    }
    let msg = Message {
        time: VrpnTime {
            sec: be_u32(buf, 4),
            usec: be_u32(buf, 8),
        },
        sender: be_u32(buf, 12) as i32,
        type_id: be_u32(buf, 16) as i32,
        payload: &buf[HEADER_LEN..HEADER_LEN + payload_len],
    };
    Ok(Some((msg, total)))
}

/// Reads the message at the start of a datagram's remaining bytes, which must hold all of it
/// (`getOneUDPMessage`).
pub fn decode_datagram_message(buf: &[u8]) -> Result<(Message<'_>, usize), VrpnError> {
    match decode_message(buf)? {
        Some(m) => Ok(m),
        None => {
            let need = if buf.len() < HEADER_LEN {
                HEADER_LEN
            } else {
                HEADER_LEN + padded(be_u32(buf, 0) as usize - HEADER_LEN)
            };
            Err(VrpnError::Truncated {
                what: "UDP message",
                need,
                have: buf.len(),
            })
        }
    }
}

/// A decoded system message.
#[derive(Debug, Clone, PartialEq)]
pub enum SystemMessage {
    /// The peer's sender `id` is called `name`.
    SenderDescription {
        /// The peer's id.
        id: i32,
        /// Its name.
        name: String,
    },
    /// The peer's type `id` is called `name`.
    TypeDescription {
        /// The peer's id.
        id: i32,
        /// Its name.
        name: String,
    },
    /// Send the unreliable channel to `host`:`port` over UDP.
    UdpDescription {
        /// The peer's UDP port.
        port: u16,
        /// The peer's host (an address or a name).
        host: String,
    },
    /// The logging the peer asks for (`mode`) and the files it names.
    LogDescription {
        /// Log mode bits.
        mode: i32,
        /// Incoming log file name.
        in_name: String,
        /// Outgoing log file name.
        out_name: String,
    },
    /// The peer closes.
    Disconnect,
}

/// A NUL-terminated name of `len` bytes before the NUL, at the start of `b`.
fn name_at(b: &[u8], len: usize, what: &'static str) -> Result<String, VrpnError> {
    if len >= MAX_NAME {
        return Err(VrpnError::BadName {
            what,
            reason: "longer than 99 bytes",
        });
    }
    if b.len() < len {
        return Err(VrpnError::Truncated {
            what,
            need: len,
            have: b.len(),
        });
    }
    let s = &b[..len];
    if s.contains(&0) {
        return Err(VrpnError::BadName {
            what,
            reason: "NUL inside the name",
        });
    }
    String::from_utf8(s.to_vec()).map_err(|_| VrpnError::BadName {
        what,
        reason: "not UTF-8",
    })
}

/// A description's body: the name length counting its NUL, then the name.
fn decode_description(payload: &[u8], what: &'static str) -> Result<String, VrpnError> {
    if payload.len() < 4 {
        return Err(VrpnError::Truncated {
            what,
            need: 4,
            have: payload.len(),
        });
    }
    let n = be_u32(payload, 0) as usize;
    if n == 0 {
        return Err(VrpnError::BadName {
            what,
            reason: "length 0 (the NUL is counted)",
        });
    }
    name_at(&payload[4..], n - 1, what)
}

/// Text up to the first NUL (or the end), for the UDP description's host.
fn c_string(b: &[u8], what: &'static str) -> Result<String, VrpnError> {
    let end = b.iter().position(|&c| c == 0).unwrap_or(b.len());
    name_at(b, end, what)
}

/// Decodes a message whose type id is negative. `Ok(None)` for a system type this codec does
/// not know (counted as ignored by the callers).
pub fn decode_system(msg: &Message<'_>) -> Result<Option<SystemMessage>, VrpnError> {
    let Some(t) = SystemType::from_id(msg.type_id) else {
        return Ok(None);
    };
    let p = msg.payload;
    Ok(Some(match t {
        SystemType::SenderDescription => SystemMessage::SenderDescription {
            id: msg.sender,
            name: decode_description(p, "sender description")?,
        },
        SystemType::TypeDescription => SystemMessage::TypeDescription {
            id: msg.sender,
            name: decode_description(p, "type description")?,
        },
        SystemType::UdpDescription => {
            let port = u16::try_from(msg.sender).map_err(|_| VrpnError::BadName {
                what: "UDP description",
                reason: "port outside 0..=65535",
            })?;
            SystemMessage::UdpDescription {
                port,
                host: c_string(p, "UDP description host")?,
            }
        }
        SystemType::LogDescription => decode_log_description(msg.sender, p)?,
        SystemType::Disconnect => SystemMessage::Disconnect,
    }))
}

fn decode_log_description(mode: i32, p: &[u8]) -> Result<SystemMessage, VrpnError> {
    let what = "log description";
    if p.len() < 8 {
        return Err(VrpnError::Truncated {
            what,
            need: 8,
            have: p.len(),
        });
    }
    let (a, b) = (be_u32(p, 0) as usize, be_u32(p, 4) as usize);
    let in_name = name_at(&p[8..], a, what)?;
    let rest = &p[8 + a..];
    if rest.first() != Some(&0) {
        return Err(VrpnError::BadName {
            what,
            reason: "incoming log name not NUL-terminated",
        });
    }
    let out_name = name_at(&rest[1..], b, what)?;
    Ok(SystemMessage::LogDescription {
        mode,
        in_name,
        out_name,
    })
}

/// The body of a sender or type description of `name` (which must be shorter than
/// [`MAX_NAME`]; longer names are cut).
fn description_body(name: &str) -> Vec<u8> {
    let name = &name.as_bytes()[..name.len().min(MAX_NAME - 1)];
    let mut body = Vec::with_capacity(5 + name.len());
    body.extend_from_slice(&(name.len() as u32 + 1).to_be_bytes());
    body.extend_from_slice(name);
    body.push(0);
    body
}

/// Appends a system message to `out` (sequence number `seq`).
pub fn encode_system(out: &mut Vec<u8>, time: VrpnTime, msg: &SystemMessage, seq: u32) {
    let (sender, t, body) = match msg {
        SystemMessage::SenderDescription { id, name } => {
            (*id, SystemType::SenderDescription, description_body(name))
        }
        SystemMessage::TypeDescription { id, name } => {
            (*id, SystemType::TypeDescription, description_body(name))
        }
        SystemMessage::UdpDescription { port, host } => {
            let mut b = host.as_bytes()[..host.len().min(MAX_NAME - 1)].to_vec();
            b.push(0);
            (*port as i32, SystemType::UdpDescription, b)
        }
        SystemMessage::LogDescription {
            mode,
            in_name,
            out_name,
        } => {
            let mut b = Vec::new();
            b.extend_from_slice(&(in_name.len() as u32).to_be_bytes());
            b.extend_from_slice(&(out_name.len() as u32).to_be_bytes());
            b.extend_from_slice(in_name.as_bytes());
            b.push(0);
            b.extend_from_slice(out_name.as_bytes());
            b.push(0);
            (*mode, SystemType::LogDescription, b)
        }
        SystemMessage::Disconnect => (0, SystemType::Disconnect, Vec::new()),
    };
    let m = Message {
        time,
        sender,
        type_id: t as i32,
        payload: &body,
    };
    encode_message(out, &m, seq);
}

/// A tracker's pose report (`vrpn_Tracker Pos_Quat`), in the server's frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PosQuat {
    /// The sensor number (a rigid body server reports the body as sensor 0).
    pub sensor: i32,
    /// Position (m).
    pub position_m: [f64; 3],
    /// Orientation, the server's frame from the body's, `[x, y, z, w]`.
    pub q_xyzw: [f64; 4],
}

/// Decodes a Pos_Quat payload; a non-finite number is refused.
pub fn decode_pos_quat(p: &[u8]) -> Result<PosQuat, VrpnError> {
    if p.len() != POS_QUAT_LEN {
        return Err(VrpnError::BadPayload {
            what: "Pos_Quat",
            len: p.len(),
            want: POS_QUAT_LEN,
        });
    }
    let position_m = [be_f64(p, 8), be_f64(p, 16), be_f64(p, 24)];
    let q_xyzw = [be_f64(p, 32), be_f64(p, 40), be_f64(p, 48), be_f64(p, 56)];
    if !position_m.iter().all(|v| v.is_finite()) {
        return Err(VrpnError::NonFinite { field: "position" });
    }
    if !q_xyzw.iter().all(|v| v.is_finite()) {
        return Err(VrpnError::NonFinite {
            field: "quaternion",
        });
    }
    Ok(PosQuat {
        sensor: be_u32(p, 0) as i32,
        position_m,
        q_xyzw,
    })
}

/// The 64-byte payload of a Pos_Quat (`vrpn_Tracker::encode_to`).
pub fn encode_pos_quat(pq: &PosQuat) -> [u8; POS_QUAT_LEN] {
    let mut b = [0u8; POS_QUAT_LEN];
    b[0..4].copy_from_slice(&pq.sensor.to_be_bytes());
    b[4..8].copy_from_slice(&pq.sensor.to_be_bytes());
    for (i, v) in pq.position_m.iter().chain(pq.q_xyzw.iter()).enumerate() {
        b[8 + 8 * i..16 + 8 * i].copy_from_slice(&v.to_be_bytes());
    }
    b
}

/// The UDP connection request a client lobs at the server's port: call me back over TCP at
/// `host`:`tcp_port`.
pub fn encode_udp_request(host: &str, tcp_port: u16) -> Vec<u8> {
    let mut b = format!("{host} {tcp_port}").into_bytes();
    b.push(0);
    b
}

/// Reads a UDP connection request: the host and the TCP port to call back.
pub fn decode_udp_request(d: &[u8]) -> Result<(String, u16), VrpnError> {
    let bad = |reason| VrpnError::BadUdpRequest { reason };
    let end = d.iter().position(|&c| c == 0).unwrap_or(d.len());
    let text = std::str::from_utf8(&d[..end]).map_err(|_| bad("not text"))?;
    let mut parts = text.split_ascii_whitespace();
    let (Some(host), Some(port), None) = (parts.next(), parts.next(), parts.next()) else {
        return Err(bad("not \"host port\""));
    };
    if host.len() >= MAX_NAME {
        return Err(bad("host longer than 99 bytes"));
    }
    let port: u16 = port.parse().map_err(|_| bad("port not 1..=65535"))?;
    if port == 0 {
        return Err(bad("port not 1..=65535"));
    }
    Ok((host.to_string(), port))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_cookie_is_the_libraries_24_bytes() {
        let c = encode_cookie(0);
        assert_eq!(&c[..19], b"vrpn: ver. 07.35  0");
        assert!(c[19..].iter().all(|&b| b == 0));
        let back = decode_cookie(&c).unwrap();
        assert_eq!(back.version, MAGIC);
        assert_eq!(back.log_mode, 0);
        // Another minor version interoperates.
        let mut other = c;
        other[15] = b'4';
        assert!(decode_cookie(&other).is_ok());
        let mut major = c;
        major[11] = b'0';
        major[12] = b'8';
        assert_eq!(decode_cookie(&major).unwrap_err().kind(), "bad_cookie");
        let mut mode = c;
        mode[18] = b'7';
        assert_eq!(decode_cookie(&mode).unwrap_err().kind(), "bad_log_mode");
        assert_eq!(decode_cookie(&c[..23]).unwrap_err().kind(), "truncated");
    }

    #[test]
    fn a_message_is_a_padded_header_and_a_padded_payload() {
        let mut out = Vec::new();
        let m = Message {
            time: VrpnTime { sec: 7, usec: 250 },
            sender: 3,
            type_id: -2,
            payload: b"abcde",
        };
        encode_message(&mut out, &m, 9);
        assert_eq!(out.len(), 24 + 8);
        assert_eq!(
            be_u32(&out, 0),
            29,
            "length counts the padded header, not the payload's pad"
        );
        assert_eq!(be_u32(&out, 20), 9);
        let (back, used) = decode_message(&out).unwrap().unwrap();
        assert_eq!(used, 32);
        assert_eq!(back, m);
        // Partial: not yet.
        assert!(decode_message(&out[..31]).unwrap().is_none());
        assert_eq!(
            decode_datagram_message(&out[..31]).unwrap_err().kind(),
            "truncated"
        );
    }

    #[test]
    fn lengths_outside_the_header_and_buffer_are_framing_errors() {
        let mut out = Vec::new();
        encode_message(
            &mut out,
            &Message {
                time: VrpnTime::default(),
                sender: 0,
                type_id: 0,
                payload: &[],
            },
            0,
        );
        out[0..4].copy_from_slice(&23u32.to_be_bytes());
        assert_eq!(decode_message(&out).unwrap_err().kind(), "bad_length");
        out[0..4].copy_from_slice(&u32::MAX.to_be_bytes());
        assert_eq!(decode_message(&out).unwrap_err().kind(), "bad_length");
    }

    #[test]
    fn system_messages_round_trip() {
        let t = VrpnTime { sec: 1, usec: 2 };
        for m in [
            SystemMessage::SenderDescription {
                id: 4,
                name: "robot1".into(),
            },
            SystemMessage::TypeDescription {
                id: 0,
                name: POS_QUAT_TYPE.into(),
            },
            SystemMessage::UdpDescription {
                port: 40000,
                host: "127.0.0.1".into(),
            },
            SystemMessage::LogDescription {
                mode: 1,
                in_name: "in.vrpn".into(),
                out_name: "".into(),
            },
            SystemMessage::Disconnect,
        ] {
            let mut out = Vec::new();
            encode_system(&mut out, t, &m, 0);
            let (msg, used) = decode_message(&out).unwrap().unwrap();
            assert_eq!(used, out.len());
            assert_eq!(decode_system(&msg).unwrap(), Some(m));
        }
    }

    #[test]
    fn a_sender_description_is_the_librarys_bytes() {
        let mut out = Vec::new();
        let m = SystemMessage::SenderDescription {
            id: 2,
            name: "Tracker0".into(),
        };
        encode_system(&mut out, VrpnTime::default(), &m, 0);
        // Length 24 + 4 + 9 = 37; sender 2; type -1; body 9 then "Tracker0\0", padded to 16.
        assert_eq!(be_u32(&out, 0), 37);
        assert_eq!(be_u32(&out, 12), 2);
        assert_eq!(be_u32(&out, 16) as i32, -1);
        assert_eq!(be_u32(&out, 24), 9);
        assert_eq!(&out[28..37], b"Tracker0\0");
        assert_eq!(out.len(), 24 + 16);
    }

    #[test]
    fn malformed_descriptions_are_refused() {
        let msg = |payload: &'static [u8]| Message {
            time: VrpnTime::default(),
            sender: 0,
            type_id: -1,
            payload,
        };
        assert_eq!(
            decode_system(&msg(b"\0\0")).unwrap_err().kind(),
            "truncated"
        );
        assert_eq!(
            decode_system(&msg(b"\0\0\0\x09abc")).unwrap_err().kind(),
            "truncated"
        );
        assert_eq!(
            decode_system(&msg(b"\0\0\0\0")).unwrap_err().kind(),
            "bad_name"
        );
        assert_eq!(
            decode_system(&msg(b"\0\0\x01\0abc")).unwrap_err().kind(),
            "bad_name"
        );
        assert_eq!(
            decode_system(&msg(b"\0\0\0\x03a\0b")).unwrap_err().kind(),
            "bad_name"
        );
        let udp = Message {
            sender: 70000,
            type_id: -3,
            ..msg(b"h\0")
        };
        assert_eq!(decode_system(&udp).unwrap_err().kind(), "bad_name");
        let unknown = Message {
            type_id: -8,
            ..msg(b"")
        };
        assert_eq!(decode_system(&unknown).unwrap(), None);
    }

    #[test]
    fn pos_quat_round_trips_and_matches_the_layout() {
        let pq = PosQuat {
            sensor: 0,
            position_m: [1.0, -2.0, 0.5],
            q_xyzw: [0.0, 0.0, 0.5f64.sqrt(), 0.5f64.sqrt()],
        };
        let b = encode_pos_quat(&pq);
        assert_eq!(&b[8..16], &1.0f64.to_be_bytes());
        assert_eq!(&b[56..64], &0.5f64.sqrt().to_be_bytes());
        assert_eq!(decode_pos_quat(&b).unwrap(), pq);
        assert_eq!(decode_pos_quat(&b[..63]).unwrap_err().kind(), "bad_payload");
        let mut nan = b;
        nan[16..24].copy_from_slice(&f64::NAN.to_be_bytes());
        assert_eq!(decode_pos_quat(&nan).unwrap_err().kind(), "non_finite");
    }

    #[test]
    fn the_udp_request_is_host_space_port() {
        let d = encode_udp_request("127.0.0.1", 41234);
        assert_eq!(d, b"127.0.0.1 41234\0");
        assert_eq!(
            decode_udp_request(&d).unwrap(),
            ("127.0.0.1".to_string(), 41234)
        );
        for bad in [
            &b"127.0.0.1\0"[..],
            b"h 0\0",
            b"h 70000",
            b"h 1 2",
            b"\xff 1",
        ] {
            assert_eq!(
                decode_udp_request(bad).unwrap_err().kind(),
                "bad_udp_request"
            );
        }
    }

    #[test]
    fn times_round_to_the_microsecond() {
        let t = VrpnTime::from_secs(12.345_678_4);
        assert_eq!(
            t,
            VrpnTime {
                sec: 12,
                usec: 345_678
            }
        );
        assert!((t.as_secs() - 12.345_678).abs() < 1e-9);
        assert_eq!(VrpnTime::from_secs(-1.0), VrpnTime::default());
        assert_eq!(VrpnTime::from_secs(f64::NAN), VrpnTime::default());
    }
}
