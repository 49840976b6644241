//! NatNet's wire format: every message the station reads or the simulator sends, decoded from
//! and encoded to datagrams (little-endian throughout).
//!
//! A datagram is a header (`u16` message id, `u16` payload byte count) and a payload:
//!
//! | id | message | payload |
//! |---|---|---|
//! | 0 | NAT_CONNECT | optional ("Ping", or the SDK 4 sender block) |
//! | 1 | NAT_SERVERINFO | app name `[256]`, app version `[4]`, NatNet version `[4]`, (3.0+) clock frequency `u64`, (4.x) data port `u16`, is-multicast `u8`, group `[4]` |
//! | 4 | NAT_REQUEST_MODELDEF | empty |
//! | 5 | NAT_MODELDEF | `i32` count, then per dataset `i32` type, (4.1) `i32` byte size, the description |
//! | 7 | NAT_FRAMEOFDATA | see [`decode_frame`] |
//! | 10 | NAT_KEEPALIVE | empty |
//! | 100 | NAT_UNRECOGNIZED_REQUEST | empty |
//!
//! The frame layout (NatNet SDK NatNetClient.py `__unpack_mocap_data`; natnet crate
//! `src/frame.rs`): `i32` frame number; sections marker sets, legacy other markers, rigid
//! bodies (`i32` id, position `[f32; 3]` m, `[x, y, z, w]` `[f32; 4]`, `f32` mean marker error,
//! `u16` params with bit 0 tracking-valid), skeletons, (4.1) assets, labeled markers (`i32` id,
//! `[f32; 3]`, `f32` size, `u16` params, `f32` residual), force plates, devices; each section is
//! an `i32` count and, in 4.1 only, an `i32` byte size, then the entries. Then `u32` timecode,
//! `u32` subframe, `f64` timestamp (s), `u64` mid-exposure, data-received and transmit ticks,
//! (4.1) `u32` precision seconds and fraction, `u16` frame params, `i32` end of data (0).
//!
//! Decoding allocates nothing for a frame: rigid bodies go into a caller's reused [`Frame`];
//! the other sections are walked, checked against the packet's length, and counted.

use std::net::Ipv4Addr;

/// NAT_CONNECT: a client's hello on the command port.
pub const NAT_CONNECT: u16 = 0;
/// NAT_SERVERINFO: the server's answer to NAT_CONNECT.
pub const NAT_SERVERINFO: u16 = 1;
/// NAT_REQUEST_MODELDEF: a client asks for the model definitions.
pub const NAT_REQUEST_MODELDEF: u16 = 4;
/// NAT_MODELDEF: the model definitions (data descriptions).
pub const NAT_MODELDEF: u16 = 5;
/// NAT_FRAMEOFDATA: one frame of motion-capture data.
pub const NAT_FRAMEOFDATA: u16 = 7;
/// NAT_KEEPALIVE: a unicast client's keep-alive (and the server's, as Motive echoes them).
pub const NAT_KEEPALIVE: u16 = 10;
/// NAT_UNRECOGNIZED_REQUEST: the server's answer to a request it does not know.
pub const NAT_UNRECOGNIZED_REQUEST: u16 = 100;

/// Width of SERVERINFO's application-name field (bytes).
pub const APP_NAME_BYTES: usize = 256;
/// Wire size of one frame rigid body (bytes).
const RIGID_BODY_BYTES: usize = 38;
/// Wire size of one labeled marker (bytes).
const LABELED_MARKER_BYTES: usize = 26;
/// Largest payload the `u16` byte count can name.
pub const MAX_PAYLOAD_BYTES: usize = u16::MAX as usize;

/// Why a datagram was refused. [`NatNetError::kind`] is the short name counted by
/// [`crate::mocap::InputCounters::reject`].
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum NatNetError {
    /// The packet ends inside a field.
    #[error("{field} needs {needed} bytes at offset {offset}, {available} left")]
    Truncated {
        /// The field being read.
        field: &'static str,
        /// Its offset in the payload (bytes).
        offset: usize,
        /// Bytes it needs.
        needed: usize,
        /// Bytes left.
        available: usize,
    },
    /// A count that is negative or cannot fit in what is left of the packet.
    #[error("{field} count {count} cannot fit in the {available} bytes left")]
    CountOverrun {
        /// The counted section.
        field: &'static str,
        /// The count read.
        count: i64,
        /// Bytes left when it was read.
        available: usize,
    },
    /// A 4.1 section or dataset whose declared byte size differs from what its entries take.
    #[error("{field} declares {declared} bytes, its entries take {consumed}")]
    SizeMismatch {
        /// The section or dataset.
        field: &'static str,
        /// The declared byte size.
        declared: usize,
        /// The bytes its entries took.
        consumed: usize,
    },
    /// A message id this codec does not know.
    #[error("message id {id} is not a NatNet message this client reads")]
    UnknownMessage {
        /// The id in the header.
        id: u16,
    },
    /// A well-formed message of another kind than the decoder was asked for.
    #[error("expected message id {expected}, got {got}")]
    WrongMessage {
        /// The id wanted.
        expected: u16,
        /// The id in the header.
        got: u16,
    },
    /// A NatNet version whose frames are not decoded (3.0, 3.1, 4.0, 4.1 are).
    #[error("NatNet {0} is not decoded (3.0, 3.1, 4.0 and 4.1 are)")]
    BadVersion(NatNetVersion),
    /// A MODELDEF dataset kind that cannot be skipped before 4.1 (no byte size).
    #[error("MODELDEF dataset type {kind} cannot be skipped before NatNet 4.1")]
    UnsupportedDataset {
        /// The dataset type.
        kind: i32,
    },
    /// A string without its terminating NUL, or not UTF-8.
    #[error("{field} is not a NUL-terminated UTF-8 string")]
    BadString {
        /// The field.
        field: &'static str,
    },
    /// The frame's end-of-data marker is not 0, or bytes follow it.
    #[error("end of data: {detail}")]
    BadEnd {
        /// What was found.
        detail: &'static str,
    },
    /// A message too large for the header's `u16` byte count (encoding).
    #[error("payload of {bytes} bytes exceeds the header's 65535")]
    TooLarge {
        /// The payload's size.
        bytes: usize,
    },
    /// A value that cannot be encoded (a count over `i32`, a name with a NUL, too long).
    #[error("cannot encode {field}: {reason}")]
    Unencodable {
        /// The field.
        field: &'static str,
        /// Why.
        reason: &'static str,
    },
}

impl NatNetError {
    /// The short kind for counters and once-per-kind logs.
    pub fn kind(&self) -> &'static str {
        match self {
            NatNetError::Truncated { .. } => "truncated",
            NatNetError::CountOverrun { .. } => "count_overrun",
            NatNetError::SizeMismatch { .. } => "size_mismatch",
            NatNetError::UnknownMessage { .. } => "unknown_message",
            NatNetError::WrongMessage { .. } => "wrong_message",
            NatNetError::BadVersion(_) => "bad_version",
            NatNetError::UnsupportedDataset { .. } => "unsupported_dataset",
            NatNetError::BadString { .. } => "bad_string",
            NatNetError::BadEnd { .. } => "bad_end",
            NatNetError::TooLarge { .. } => "too_large",
            NatNetError::Unencodable { .. } => "unencodable",
        }
    }
}

/// A NatNet version `major.minor.build.revision`, as SERVERINFO carries it; in TOML a string
/// such as `"4.1"`.
#[derive(
    Debug,
    Clone,
    Copy,
    PartialEq,
    Eq,
    PartialOrd,
    Ord,
    Hash,
    Default,
    serde::Serialize,
    serde::Deserialize,
)]
#[serde(try_from = "String", into = "String")]
pub struct NatNetVersion(pub [u8; 4]);

impl TryFrom<String> for NatNetVersion {
    type Error = String;
    fn try_from(s: String) -> Result<Self, Self::Error> {
        s.parse()
    }
}

impl From<NatNetVersion> for String {
    fn from(v: NatNetVersion) -> String {
        format!("{}.{}", v.major(), v.minor())
    }
}

impl NatNetVersion {
    /// NatNet 3.0.
    pub const V3_0: NatNetVersion = NatNetVersion([3, 0, 0, 0]);
    /// NatNet 3.1.
    pub const V3_1: NatNetVersion = NatNetVersion([3, 1, 0, 0]);
    /// NatNet 4.0.
    pub const V4_0: NatNetVersion = NatNetVersion([4, 0, 0, 0]);
    /// NatNet 4.1.
    pub const V4_1: NatNetVersion = NatNetVersion([4, 1, 0, 0]);

    /// The major version.
    pub fn major(self) -> u8 {
        self.0[0]
    }

    /// The minor version.
    pub fn minor(self) -> u8 {
        self.0[1]
    }

    /// The frame and MODELDEF layout of this version, or [`NatNetError::BadVersion`].
    pub fn layout(self) -> Result<Layout, NatNetError> {
        match (self.major(), self.minor()) {
            (3, 0 | 1) => Ok(Layout::V3),
            (4, 0) => Ok(Layout::V4_0),
            (4, 1) => Ok(Layout::V4_1),
            _ => Err(NatNetError::BadVersion(self)),
        }
    }
}

impl std::fmt::Display for NatNetVersion {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let [a, b, c, d] = self.0;
        write!(f, "{a}.{b}.{c}.{d}")
    }
}

impl std::str::FromStr for NatNetVersion {
    type Err = String;
    /// `"4.1"` or `"4.1.0.0"`; only the layouts decoded (3.0, 3.1, 4.0, 4.1) are accepted.
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let mut out = [0u8; 4];
        let parts: Vec<&str> = s.split('.').collect();
        if parts.len() < 2 || parts.len() > 4 {
            return Err(format!("`{s}` is not a version like 4.1"));
        }
        for (slot, p) in out.iter_mut().zip(&parts) {
            *slot = p
                .parse()
                .map_err(|_| format!("`{p}` in `{s}` is not 0..=255"))?;
        }
        let v = NatNetVersion(out);
        v.layout().map_err(|e| e.to_string())?;
        Ok(v)
    }
}

/// The three frame layouts of the versions decoded.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Layout {
    /// NatNet 3.0 and 3.1: counts only; rigid-body descriptions with markers, no marker names.
    V3,
    /// NatNet 4.0: as 3.x, with marker names in rigid-body descriptions.
    V4_0,
    /// NatNet 4.1: a byte size after each section count and dataset type, assets, precision
    /// timestamps.
    V4_1,
}

impl Layout {
    fn sized(self) -> bool {
        self == Layout::V4_1
    }
}

// ---------------------------------------------------------------------------------------------
// Reading and writing primitives.

/// A bounds-checked little-endian cursor over a payload.
#[derive(Debug, Clone, Copy)]
struct Reader<'a> {
    buf: &'a [u8],
    pos: usize,
}

impl<'a> Reader<'a> {
    fn new(buf: &'a [u8]) -> Self {
        Reader { buf, pos: 0 }
    }

    fn remaining(&self) -> usize {
        self.buf.len() - self.pos
    }

    fn take(&mut self, n: usize, field: &'static str) -> Result<&'a [u8], NatNetError> {
        if n > self.remaining() {
            return Err(NatNetError::Truncated {
                field,
                offset: self.pos,
                needed: n,
                available: self.remaining(),
            });
        }
        let s = &self.buf[self.pos..self.pos + n];
        self.pos += n;
        Ok(s)
    }

    fn array<const N: usize>(&mut self, field: &'static str) -> Result<[u8; N], NatNetError> {
        let mut a = [0u8; N];
        a.copy_from_slice(self.take(N, field)?);
        Ok(a)
    }

    fn u8(&mut self, field: &'static str) -> Result<u8, NatNetError> {
        Ok(self.array::<1>(field)?[0])
    }

    fn u16(&mut self, field: &'static str) -> Result<u16, NatNetError> {
        Ok(u16::from_le_bytes(self.array(field)?))
    }

    fn i32(&mut self, field: &'static str) -> Result<i32, NatNetError> {
        Ok(i32::from_le_bytes(self.array(field)?))
    }

    fn u32(&mut self, field: &'static str) -> Result<u32, NatNetError> {
        Ok(u32::from_le_bytes(self.array(field)?))
    }

    fn u64(&mut self, field: &'static str) -> Result<u64, NatNetError> {
        Ok(u64::from_le_bytes(self.array(field)?))
    }

    fn f32(&mut self, field: &'static str) -> Result<f32, NatNetError> {
        Ok(f32::from_le_bytes(self.array(field)?))
    }

    fn f64(&mut self, field: &'static str) -> Result<f64, NatNetError> {
        Ok(f64::from_le_bytes(self.array(field)?))
    }

    fn vec3(&mut self, field: &'static str) -> Result<[f32; 3], NatNetError> {
        Ok([self.f32(field)?, self.f32(field)?, self.f32(field)?])
    }

    /// A count of entries of at least `min_entry` bytes each that must fit in what is left.
    fn count(&mut self, field: &'static str, min_entry: usize) -> Result<usize, NatNetError> {
        let n = self.i32(field)?;
        let available = self.remaining();
        match usize::try_from(n) {
            Ok(n) if n.saturating_mul(min_entry) <= available => Ok(n),
            _ => Err(NatNetError::CountOverrun {
                field,
                count: i64::from(n),
                available,
            }),
        }
    }

    /// A 4.1 byte size that must fit in what is left.
    fn size(&mut self, field: &'static str) -> Result<usize, NatNetError> {
        let n = self.i32(field)?;
        let available = self.remaining();
        match usize::try_from(n) {
            Ok(n) if n <= available => Ok(n),
            _ => Err(NatNetError::Truncated {
                field,
                offset: self.pos,
                needed: n.max(0) as usize,
                available,
            }),
        }
    }

    /// A NUL-terminated string (the NUL consumed).
    fn cstr(&mut self, field: &'static str) -> Result<&'a str, NatNetError> {
        let rest = &self.buf[self.pos..];
        let end = rest
            .iter()
            .position(|&b| b == 0)
            .ok_or(NatNetError::BadString { field })?;
        let s = std::str::from_utf8(&rest[..end]).map_err(|_| NatNetError::BadString { field })?;
        self.pos += end + 1;
        Ok(s)
    }

    /// Skips a NUL-terminated string.
    fn skip_cstr(&mut self, field: &'static str) -> Result<(), NatNetError> {
        let rest = &self.buf[self.pos..];
        let end = rest
            .iter()
            .position(|&b| b == 0)
            .ok_or(NatNetError::BadString { field })?;
        self.pos += end + 1;
        Ok(())
    }
}

/// Appends little-endian fields to a buffer.
trait Put {
    fn put_u16(&mut self, v: u16);
    fn put_i32(&mut self, v: i32);
    fn put_u32(&mut self, v: u32);
    fn put_u64(&mut self, v: u64);
    fn put_f32(&mut self, v: f32);
    fn put_f64(&mut self, v: f64);
}

impl Put for Vec<u8> {
    fn put_u16(&mut self, v: u16) {
        self.extend_from_slice(&v.to_le_bytes());
    }
    fn put_i32(&mut self, v: i32) {
        self.extend_from_slice(&v.to_le_bytes());
    }
    fn put_u32(&mut self, v: u32) {
        self.extend_from_slice(&v.to_le_bytes());
    }
    fn put_u64(&mut self, v: u64) {
        self.extend_from_slice(&v.to_le_bytes());
    }
    fn put_f32(&mut self, v: f32) {
        self.extend_from_slice(&v.to_le_bytes());
    }
    fn put_f64(&mut self, v: f64) {
        self.extend_from_slice(&v.to_le_bytes());
    }
}

fn put_count(out: &mut Vec<u8>, n: usize, field: &'static str) -> Result<(), NatNetError> {
    let n = i32::try_from(n).map_err(|_| NatNetError::Unencodable {
        field,
        reason: "count over i32",
    })?;
    out.put_i32(n);
    Ok(())
}

fn put_cstr(out: &mut Vec<u8>, s: &str, field: &'static str) -> Result<(), NatNetError> {
    if s.as_bytes().contains(&0) {
        return Err(NatNetError::Unencodable {
            field,
            reason: "contains a NUL",
        });
    }
    out.extend_from_slice(s.as_bytes());
    out.push(0);
    Ok(())
}

fn put_vec3(out: &mut Vec<u8>, v: [f32; 3]) {
    for x in v {
        out.put_f32(x);
    }
}

/// Writes a section: its count, in 4.1 a byte size filled in after the entries, the entries.
fn put_section<T>(
    out: &mut Vec<u8>,
    layout: Layout,
    items: &[T],
    field: &'static str,
    mut entry: impl FnMut(&mut Vec<u8>, &T) -> Result<(), NatNetError>,
) -> Result<(), NatNetError> {
    put_count(out, items.len(), field)?;
    let size_at = out.len();
    if layout.sized() {
        out.put_i32(0);
    }
    let start = out.len();
    for item in items {
        entry(out, item)?;
    }
    if layout.sized() {
        let size = i32::try_from(out.len() - start).map_err(|_| NatNetError::Unencodable {
            field,
            reason: "size over i32",
        })?;
        out[size_at..size_at + 4].copy_from_slice(&size.to_le_bytes());
    }
    Ok(())
}

// ---------------------------------------------------------------------------------------------
// Header.

/// Splits a datagram into its message id and payload. The header's byte count is not trusted
/// for the payload's extent (the SDK samples ignore it too; the datagram's length rules), but a
/// count larger than the datagram is [`NatNetError::Truncated`].
pub fn split_header(datagram: &[u8]) -> Result<(u16, &[u8]), NatNetError> {
    let mut r = Reader::new(datagram);
    let id = r.u16("header message id")?;
    let declared = usize::from(r.u16("header byte count")?);
    let payload = &datagram[4..];
    if declared > payload.len() {
        return Err(NatNetError::Truncated {
            field: "payload (header byte count)",
            offset: 4,
            needed: declared,
            available: payload.len(),
        });
    }
    Ok((id, payload))
}

/// A datagram of message `id` with `payload`.
pub fn encode_message(id: u16, payload: &[u8], out: &mut Vec<u8>) -> Result<(), NatNetError> {
    let n = u16::try_from(payload.len()).map_err(|_| NatNetError::TooLarge {
        bytes: payload.len(),
    })?;
    out.clear();
    out.put_u16(id);
    out.put_u16(n);
    out.extend_from_slice(payload);
    Ok(())
}

/// Rewrites the header of `out`, whose payload starts at byte 4, after an encoder wrote it.
fn finish_header(out: &mut [u8], id: u16) -> Result<(), NatNetError> {
    let n = out.len() - 4;
    let n = u16::try_from(n).map_err(|_| NatNetError::TooLarge { bytes: n })?;
    out[0..2].copy_from_slice(&id.to_le_bytes());
    out[2..4].copy_from_slice(&n.to_le_bytes());
    Ok(())
}

/// A request without payload (NAT_REQUEST_MODELDEF, NAT_KEEPALIVE, NAT_UNRECOGNIZED_REQUEST,
/// the bare NAT_CONNECT libmotioncapture and PacketClient send).
pub fn empty_message(id: u16) -> [u8; 4] {
    let [a, b] = id.to_le_bytes();
    [a, b, 0, 0]
}

/// The NAT_CONNECT this station sends: "Ping" and its NUL, as the SDK's NatNetClient.py does.
pub fn connect_request() -> Vec<u8> {
    let mut out = Vec::with_capacity(9);
    // Cannot fail: 5 bytes.
    let _ = encode_message(NAT_CONNECT, b"Ping\0", &mut out);
    out
}

// ---------------------------------------------------------------------------------------------
// SERVERINFO.

/// Where and how the server streams frames (SERVERINFO's connection info, NatNet 4.x).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ConnectionInfo {
    /// The UDP data port frames are sent to.
    pub data_port: u16,
    /// True for multicast, false for unicast.
    pub multicast: bool,
    /// The multicast group (meaningful with `multicast`).
    pub multicast_group: Ipv4Addr,
}

/// A decoded NAT_SERVERINFO.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ServerInfo {
    /// The server application's name (e.g. "Motive").
    pub app_name: String,
    /// The application's version.
    pub app_version: [u8; 4],
    /// The NatNet version of the stream.
    pub natnet_version: NatNetVersion,
    /// Ticks per second of the frames' high-resolution timestamps (NatNet 3.0+), when sent.
    pub clock_frequency_hz: Option<u64>,
    /// The data channel (NatNet 4.x), when sent.
    pub connection: Option<ConnectionInfo>,
}

/// Decodes a NAT_SERVERINFO payload. The clock frequency and the connection info are read when
/// their bytes are there (older servers stop after the version).
pub fn decode_server_info(payload: &[u8]) -> Result<ServerInfo, NatNetError> {
    let mut r = Reader::new(payload);
    let name = r.take(APP_NAME_BYTES, "SERVERINFO app name")?;
    let end = name.iter().position(|&b| b == 0).unwrap_or(name.len());
    let app_name = String::from_utf8_lossy(&name[..end]).into_owned();
    let app_version = r.array("SERVERINFO app version")?;
    let natnet_version = NatNetVersion(r.array("SERVERINFO NatNet version")?);
    let clock_frequency_hz = if r.remaining() >= 8 {
        Some(r.u64("SERVERINFO clock frequency")?)
    } else {
        None
    };
    let connection = if r.remaining() >= 7 {
        Some(ConnectionInfo {
            data_port: r.u16("SERVERINFO data port")?,
            multicast: r.u8("SERVERINFO is-multicast")? != 0,
            multicast_group: Ipv4Addr::from(r.array::<4>("SERVERINFO multicast group")?),
        })
    } else {
        None
    };
    Ok(ServerInfo {
        app_name,
        app_version,
        natnet_version,
        clock_frequency_hz,
        connection,
    })
}

/// Encodes a NAT_SERVERINFO datagram. The frequency is written when present (with NatNet 3+),
/// the connection info when present (it needs the frequency before it: pass both for 4.x).
pub fn encode_server_info(info: &ServerInfo, out: &mut Vec<u8>) -> Result<(), NatNetError> {
    let name = info.app_name.as_bytes();
    if name.len() >= APP_NAME_BYTES || name.contains(&0) {
        return Err(NatNetError::Unencodable {
            field: "SERVERINFO app name",
            reason: "255 bytes at most, no NUL",
        });
    }
    out.clear();
    out.extend_from_slice(&[0; 4]);
    out.extend_from_slice(name);
    out.resize(4 + APP_NAME_BYTES, 0);
    out.extend_from_slice(&info.app_version);
    out.extend_from_slice(&info.natnet_version.0);
    if let Some(f) = info.clock_frequency_hz {
        out.put_u64(f);
        if let Some(c) = info.connection {
            out.put_u16(c.data_port);
            out.push(u8::from(c.multicast));
            out.extend_from_slice(&c.multicast_group.octets());
        }
    } else if info.connection.is_some() {
        return Err(NatNetError::Unencodable {
            field: "SERVERINFO connection info",
            reason: "needs the clock frequency before it",
        });
    }
    finish_header(out, NAT_SERVERINFO)
}

// ---------------------------------------------------------------------------------------------
// MODELDEF.

/// Dataset type of a marker set description.
const DATASET_MARKER_SET: i32 = 0;
/// Dataset type of a rigid body description.
const DATASET_RIGID_BODY: i32 = 1;
/// Dataset type of a skeleton description.
const DATASET_SKELETON: i32 = 2;

/// One marker of a rigid body's description (NatNet 3.0+).
#[derive(Debug, Clone, PartialEq)]
pub struct MarkerDescription {
    /// Position in the body's frame (m).
    pub position_m: [f32; 3],
    /// The active marker's required label (0 for passive markers).
    pub active_label: i32,
    /// The marker's name (NatNet 4.0+; empty before).
    pub name: String,
}

/// A rigid body's description in MODELDEF.
#[derive(Debug, Clone, PartialEq)]
pub struct RigidBodyDescription {
    /// The name the operator gave the body in Motive.
    pub name: String,
    /// The streaming id frames carry.
    pub id: i32,
    /// The parent's id (-1: none).
    pub parent_id: i32,
    /// Offset from the parent (m).
    pub offset_m: [f32; 3],
    /// The body's markers.
    pub markers: Vec<MarkerDescription>,
}

/// A decoded NAT_MODELDEF: the rigid bodies (other datasets are walked and counted).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ModelDef {
    /// The rigid body descriptions, in the message's order.
    pub rigid_bodies: Vec<RigidBodyDescription>,
    /// Datasets of other kinds that were skipped.
    pub skipped: usize,
}

fn read_rigid_body_description(
    r: &mut Reader<'_>,
    layout: Layout,
) -> Result<RigidBodyDescription, NatNetError> {
    let name = r.cstr("rigid body description name")?.to_owned();
    let id = r.i32("rigid body description id")?;
    let parent_id = r.i32("rigid body description parent id")?;
    let offset_m = r.vec3("rigid body description offset")?;
    let n = r.count("rigid body description markers", 16)?;
    let mut markers = Vec::with_capacity(n);
    for _ in 0..n {
        markers.push(MarkerDescription {
            position_m: r.vec3("marker description position")?,
            active_label: 0,
            name: String::new(),
        });
    }
    for m in &mut markers {
        m.active_label = r.i32("marker description active label")?;
    }
    if layout != Layout::V3 {
        for m in &mut markers {
            m.name = r.cstr("marker description name")?.to_owned();
        }
    }
    Ok(RigidBodyDescription {
        name,
        id,
        parent_id,
        offset_m,
        markers,
    })
}

fn skip_marker_set_description(r: &mut Reader<'_>) -> Result<(), NatNetError> {
    r.skip_cstr("marker set description name")?;
    let n = r.count("marker set description markers", 1)?;
    for _ in 0..n {
        r.skip_cstr("marker set description marker name")?;
    }
    Ok(())
}

fn skip_skeleton_description(r: &mut Reader<'_>, layout: Layout) -> Result<(), NatNetError> {
    r.skip_cstr("skeleton description name")?;
    r.i32("skeleton description id")?;
    let n = r.count("skeleton description bones", 21)?;
    for _ in 0..n {
        read_rigid_body_description(r, layout)?;
    }
    Ok(())
}

/// Decodes a NAT_MODELDEF payload of a `version` server.
pub fn decode_model_def(payload: &[u8], version: NatNetVersion) -> Result<ModelDef, NatNetError> {
    let layout = version.layout()?;
    let mut r = Reader::new(payload);
    let n = r.count("MODELDEF datasets", 4)?;
    let mut out = ModelDef::default();
    for _ in 0..n {
        let kind = r.i32("MODELDEF dataset type")?;
        if layout.sized() {
            let size = r.size("MODELDEF dataset size")?;
            let mut body = Reader::new(r.take(size, "MODELDEF dataset")?);
            if kind == DATASET_RIGID_BODY {
                out.rigid_bodies
                    .push(read_rigid_body_description(&mut body, layout)?);
                if body.remaining() != 0 {
                    return Err(NatNetError::SizeMismatch {
                        field: "MODELDEF rigid body dataset",
                        declared: size,
                        consumed: size - body.remaining(),
                    });
                }
            } else {
                out.skipped += 1;
            }
            continue;
        }
        match kind {
            DATASET_RIGID_BODY => out
                .rigid_bodies
                .push(read_rigid_body_description(&mut r, layout)?),
            DATASET_MARKER_SET => {
                skip_marker_set_description(&mut r)?;
                out.skipped += 1;
            }
            DATASET_SKELETON => {
                skip_skeleton_description(&mut r, layout)?;
                out.skipped += 1;
            }
            kind => return Err(NatNetError::UnsupportedDataset { kind }),
        }
    }
    Ok(out)
}

fn put_rigid_body_description(
    out: &mut Vec<u8>,
    d: &RigidBodyDescription,
    layout: Layout,
) -> Result<(), NatNetError> {
    put_cstr(out, &d.name, "rigid body description name")?;
    out.put_i32(d.id);
    out.put_i32(d.parent_id);
    put_vec3(out, d.offset_m);
    put_count(out, d.markers.len(), "rigid body description markers")?;
    for m in &d.markers {
        put_vec3(out, m.position_m);
    }
    for m in &d.markers {
        out.put_i32(m.active_label);
    }
    if layout != Layout::V3 {
        for m in &d.markers {
            put_cstr(out, &m.name, "marker description name")?;
        }
    }
    Ok(())
}

/// Encodes a NAT_MODELDEF datagram with `bodies` (rigid bodies only) for a `version` stream.
pub fn encode_model_def(
    bodies: &[RigidBodyDescription],
    version: NatNetVersion,
    out: &mut Vec<u8>,
) -> Result<(), NatNetError> {
    let layout = version.layout()?;
    out.clear();
    out.extend_from_slice(&[0; 4]);
    put_count(out, bodies.len(), "MODELDEF datasets")?;
    for b in bodies {
        out.put_i32(DATASET_RIGID_BODY);
        let size_at = out.len();
        if layout.sized() {
            out.put_i32(0);
        }
        let start = out.len();
        put_rigid_body_description(out, b, layout)?;
        if layout.sized() {
            let size = (out.len() - start) as i32;
            out[size_at..size_at + 4].copy_from_slice(&size.to_le_bytes());
        }
    }
    finish_header(out, NAT_MODELDEF)
}

// ---------------------------------------------------------------------------------------------
// FRAMEOFDATA.

/// One rigid body of a frame, in the server's frame.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct FrameRigidBody {
    /// The streaming id (MODELDEF names it).
    pub id: i32,
    /// Position (m).
    pub position_m: [f32; 3],
    /// Orientation `[x, y, z, w]`.
    pub q_xyzw: [f32; 4],
    /// Mean marker error (m).
    pub mean_error_m: f32,
    /// Parameters; bit 0 ([`TRACKING_VALID`]) set when the body was tracked in this frame.
    pub params: u16,
}

/// The tracking-valid bit of a rigid body's params.
pub const TRACKING_VALID: u16 = 0x01;

impl FrameRigidBody {
    /// True when the server tracked the body in this frame.
    pub fn tracking_valid(&self) -> bool {
        self.params & TRACKING_VALID != 0
    }
}

/// The timing fields at the end of a frame.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct FrameTiming {
    /// SMPTE timecode.
    pub timecode: u32,
    /// Timecode subframe.
    pub timecode_subframe: u32,
    /// The frame's timestamp on the server's clock (s).
    pub timestamp_s: f64,
    /// Mid-exposure time of the cameras (ticks of SERVERINFO's clock frequency).
    pub mid_exposure_ticks: u64,
    /// When the camera data reached the server (ticks).
    pub data_received_ticks: u64,
    /// When the frame was sent (ticks).
    pub transmit_ticks: u64,
    /// Precision timestamp, whole seconds (4.1).
    pub precision_s: u32,
    /// Precision timestamp, fraction (4.1).
    pub precision_fraction: u32,
}

/// How many entries the sections that are walked, not kept, held.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct SectionCounts {
    /// Marker sets.
    pub marker_sets: usize,
    /// Legacy other (unlabeled) markers.
    pub other_markers: usize,
    /// Skeletons.
    pub skeletons: usize,
    /// Assets (4.1).
    pub assets: usize,
    /// Labeled markers.
    pub labeled_markers: usize,
    /// Force plates.
    pub force_plates: usize,
    /// Devices.
    pub devices: usize,
}

/// A decoded frame; reuse one across calls to [`decode_frame`] so decoding allocates nothing.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Frame {
    /// The frame number.
    pub frame_number: i32,
    /// The rigid bodies.
    pub rigid_bodies: Vec<FrameRigidBody>,
    /// The counts of the other sections.
    pub counts: SectionCounts,
    /// The timing.
    pub timing: FrameTiming,
    /// Frame params (bit 0 recording, bit 1 tracked models changed).
    pub params: u16,
}

fn read_frame_rigid_body(r: &mut Reader<'_>) -> Result<FrameRigidBody, NatNetError> {
    Ok(FrameRigidBody {
        id: r.i32("rigid body id")?,
        position_m: r.vec3("rigid body position")?,
        q_xyzw: [
            r.f32("rigid body orientation")?,
            r.f32("rigid body orientation")?,
            r.f32("rigid body orientation")?,
            r.f32("rigid body orientation")?,
        ],
        mean_error_m: r.f32("rigid body mean error")?,
        params: r.u16("rigid body params")?,
    })
}

/// Walks one section: its count, the 4.1 size, and `entry` per entry; returns the count.
fn walk_section<'a>(
    r: &mut Reader<'a>,
    layout: Layout,
    field: &'static str,
    min_entry: usize,
    mut entry: impl FnMut(&mut Reader<'a>) -> Result<(), NatNetError>,
) -> Result<usize, NatNetError> {
    if !layout.sized() {
        let n = r.count(field, min_entry)?;
        for _ in 0..n {
            entry(r)?;
        }
        return Ok(n);
    }
    let n = r.i32(field)?;
    let size = r.size(field)?;
    let mut body = Reader::new(r.take(size, field)?);
    let n = match usize::try_from(n) {
        Ok(n) if n.saturating_mul(min_entry) <= size => n,
        _ => {
            return Err(NatNetError::CountOverrun {
                field,
                count: i64::from(n),
                available: size,
            });
        }
    };
    for _ in 0..n {
        entry(&mut body)?;
    }
    if body.remaining() != 0 {
        return Err(NatNetError::SizeMismatch {
            field,
            declared: size,
            consumed: size - body.remaining(),
        });
    }
    Ok(n)
}

fn skip_marker_set(r: &mut Reader<'_>) -> Result<(), NatNetError> {
    r.skip_cstr("marker set name")?;
    let n = r.count("marker set markers", 12)?;
    r.take(n * 12, "marker set markers")?;
    Ok(())
}

fn skip_rigid_bodies(r: &mut Reader<'_>, field: &'static str) -> Result<(), NatNetError> {
    let n = r.count(field, RIGID_BODY_BYTES)?;
    r.take(n * RIGID_BODY_BYTES, field)?;
    Ok(())
}

fn skip_skeleton(r: &mut Reader<'_>) -> Result<(), NatNetError> {
    r.i32("skeleton id")?;
    skip_rigid_bodies(r, "skeleton bones")
}

fn skip_asset(r: &mut Reader<'_>) -> Result<(), NatNetError> {
    r.i32("asset id")?;
    skip_rigid_bodies(r, "asset rigid bodies")?;
    let n = r.count("asset markers", LABELED_MARKER_BYTES)?;
    r.take(n * LABELED_MARKER_BYTES, "asset markers")?;
    Ok(())
}

fn skip_channels(r: &mut Reader<'_>, field: &'static str) -> Result<(), NatNetError> {
    r.i32(field)?;
    let channels = r.count(field, 4)?;
    for _ in 0..channels {
        let n = r.count(field, 4)?;
        r.take(n * 4, field)?;
    }
    Ok(())
}

fn read_timing(r: &mut Reader<'_>, layout: Layout) -> Result<FrameTiming, NatNetError> {
    let mut t = FrameTiming {
        timecode: r.u32("timecode")?,
        timecode_subframe: r.u32("timecode subframe")?,
        timestamp_s: r.f64("timestamp")?,
        mid_exposure_ticks: r.u64("mid-exposure timestamp")?,
        data_received_ticks: r.u64("data-received timestamp")?,
        transmit_ticks: r.u64("transmit timestamp")?,
        ..FrameTiming::default()
    };
    if layout.sized() {
        t.precision_s = r.u32("precision timestamp")?;
        t.precision_fraction = r.u32("precision timestamp fraction")?;
    }
    Ok(t)
}

/// Decodes a NAT_FRAMEOFDATA payload of a `version` stream into `frame` (its rigid bodies'
/// storage reused). Bytes after the end-of-data marker are tolerated (Motive pads some
/// frames); a non-zero marker is [`NatNetError::BadEnd`].
pub fn decode_frame(
    payload: &[u8],
    version: NatNetVersion,
    frame: &mut Frame,
) -> Result<(), NatNetError> {
    let layout = version.layout()?;
    let mut r = Reader::new(payload);
    frame.rigid_bodies.clear();
    frame.frame_number = r.i32("frame number")?;
    let c = &mut frame.counts;
    c.marker_sets = walk_section(&mut r, layout, "marker sets", 5, skip_marker_set)?;
    c.other_markers = walk_section(&mut r, layout, "other markers", 12, |r| {
        r.take(12, "other marker").map(drop)
    })?;
    let bodies = &mut frame.rigid_bodies;
    walk_section(&mut r, layout, "rigid bodies", RIGID_BODY_BYTES, |r| {
        bodies.push(read_frame_rigid_body(r)?);
        Ok(())
    })?;
    c.skeletons = walk_section(&mut r, layout, "skeletons", 8, skip_skeleton)?;
    c.assets = if layout.sized() {
        walk_section(&mut r, layout, "assets", 12, skip_asset)?
    } else {
        0
    };
    c.labeled_markers = walk_section(
        &mut r,
        layout,
        "labeled markers",
        LABELED_MARKER_BYTES,
        |r| r.take(LABELED_MARKER_BYTES, "labeled marker").map(drop),
    )?;
    c.force_plates = walk_section(&mut r, layout, "force plates", 8, |r| {
        skip_channels(r, "force plate channels")
    })?;
    c.devices = walk_section(&mut r, layout, "devices", 8, |r| {
        skip_channels(r, "device channels")
    })?;
    frame.timing = read_timing(&mut r, layout)?;
    frame.params = r.u16("frame params")?;
    if r.i32("end of data")? != 0 {
        return Err(NatNetError::BadEnd {
            detail: "the end-of-data marker is not 0",
        });
    }
    Ok(())
}

/// One labeled marker, for encoding.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct LabeledMarker {
    /// Marker id (asset id in the high word, member in the low).
    pub id: i32,
    /// Position (m).
    pub position_m: [f32; 3],
    /// Marker diameter (m).
    pub size_m: f32,
    /// Parameters (bit 0 occluded ...).
    pub params: u16,
    /// Residual (m).
    pub residual_m: f32,
}

/// A frame's content for the encoder; everything but the rigid bodies and timing is optional
/// content a real Motive stream may carry (the simulator sends none of it; tests do).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct FrameOut {
    /// The frame number.
    pub frame_number: i32,
    /// Marker sets: name and marker positions (m).
    pub marker_sets: Vec<(String, Vec<[f32; 3]>)>,
    /// Legacy other markers (m).
    pub other_markers: Vec<[f32; 3]>,
    /// The rigid bodies.
    pub rigid_bodies: Vec<FrameRigidBody>,
    /// Skeletons: id and bones.
    pub skeletons: Vec<(i32, Vec<FrameRigidBody>)>,
    /// Assets (4.1 only): id, rigid bodies, markers.
    pub assets: Vec<(i32, Vec<FrameRigidBody>, Vec<LabeledMarker>)>,
    /// Labeled markers.
    pub labeled_markers: Vec<LabeledMarker>,
    /// Force plates: id and channels of samples.
    pub force_plates: Vec<(i32, Vec<Vec<f32>>)>,
    /// Devices: id and channels of samples.
    pub devices: Vec<(i32, Vec<Vec<f32>>)>,
    /// The timing.
    pub timing: FrameTiming,
    /// Frame params.
    pub params: u16,
}

fn put_frame_rigid_body(out: &mut Vec<u8>, b: &FrameRigidBody) {
    out.put_i32(b.id);
    put_vec3(out, b.position_m);
    for q in b.q_xyzw {
        out.put_f32(q);
    }
    out.put_f32(b.mean_error_m);
    out.put_u16(b.params);
}

fn put_labeled_marker(out: &mut Vec<u8>, m: &LabeledMarker) {
    out.put_i32(m.id);
    put_vec3(out, m.position_m);
    out.put_f32(m.size_m);
    out.put_u16(m.params);
    out.put_f32(m.residual_m);
}

fn put_bodies(
    out: &mut Vec<u8>,
    b: &[FrameRigidBody],
    field: &'static str,
) -> Result<(), NatNetError> {
    put_count(out, b.len(), field)?;
    b.iter().for_each(|b| put_frame_rigid_body(out, b));
    Ok(())
}

fn put_channels(
    out: &mut Vec<u8>,
    (id, channels): &(i32, Vec<Vec<f32>>),
    field: &'static str,
) -> Result<(), NatNetError> {
    out.put_i32(*id);
    put_count(out, channels.len(), field)?;
    for c in channels {
        put_count(out, c.len(), field)?;
        c.iter().for_each(|v| out.put_f32(*v));
    }
    Ok(())
}

fn put_timing(out: &mut Vec<u8>, t: &FrameTiming, layout: Layout) {
    out.put_u32(t.timecode);
    out.put_u32(t.timecode_subframe);
    out.put_f64(t.timestamp_s);
    out.put_u64(t.mid_exposure_ticks);
    out.put_u64(t.data_received_ticks);
    out.put_u64(t.transmit_ticks);
    if layout.sized() {
        out.put_u32(t.precision_s);
        out.put_u32(t.precision_fraction);
    }
}

/// Encodes a NAT_FRAMEOFDATA datagram for a `version` stream into `out` (cleared first).
/// Assets before 4.1 are refused ([`NatNetError::Unencodable`]).
pub fn encode_frame(
    f: &FrameOut,
    version: NatNetVersion,
    out: &mut Vec<u8>,
) -> Result<(), NatNetError> {
    let layout = version.layout()?;
    if !layout.sized() && !f.assets.is_empty() {
        return Err(NatNetError::Unencodable {
            field: "assets",
            reason: "only NatNet 4.1 carries assets",
        });
    }
    out.clear();
    out.extend_from_slice(&[0; 4]);
    out.put_i32(f.frame_number);
    put_section(
        out,
        layout,
        &f.marker_sets,
        "marker sets",
        |o, (name, m)| {
            put_cstr(o, name, "marker set name")?;
            put_count(o, m.len(), "marker set markers")?;
            m.iter().for_each(|p| put_vec3(o, *p));
            Ok(())
        },
    )?;
    put_section(out, layout, &f.other_markers, "other markers", |o, p| {
        put_vec3(o, *p);
        Ok(())
    })?;
    put_section(out, layout, &f.rigid_bodies, "rigid bodies", |o, b| {
        put_frame_rigid_body(o, b);
        Ok(())
    })?;
    put_section(out, layout, &f.skeletons, "skeletons", |o, (id, bones)| {
        o.put_i32(*id);
        put_bodies(o, bones, "skeleton bones")
    })?;
    if layout.sized() {
        put_section(out, layout, &f.assets, "assets", |o, (id, b, m)| {
            o.put_i32(*id);
            put_bodies(o, b, "asset rigid bodies")?;
            put_count(o, m.len(), "asset markers")?;
            m.iter().for_each(|m| put_labeled_marker(o, m));
            Ok(())
        })?;
    }
    put_section(
        out,
        layout,
        &f.labeled_markers,
        "labeled markers",
        |o, m| {
            put_labeled_marker(o, m);
            Ok(())
        },
    )?;
    put_section(out, layout, &f.force_plates, "force plates", |o, p| {
        put_channels(o, p, "force plate channels")
    })?;
    put_section(out, layout, &f.devices, "devices", |o, d| {
        put_channels(o, d, "device channels")
    })?;
    put_timing(out, &f.timing, layout);
    out.put_u16(f.params);
    out.put_i32(0);
    finish_header(out, NAT_FRAMEOFDATA)
}

// ---------------------------------------------------------------------------------------------
// Any message.

/// A decoded datagram of the kinds a client receives or a server is sent.
#[derive(Debug, Clone, PartialEq)]
pub enum Message<'a> {
    /// NAT_CONNECT with its (unparsed) payload.
    Connect(&'a [u8]),
    /// NAT_SERVERINFO.
    ServerInfo(ServerInfo),
    /// NAT_REQUEST_MODELDEF.
    RequestModelDef,
    /// NAT_MODELDEF, still encoded (its layout needs the stream's version).
    ModelDef(&'a [u8]),
    /// NAT_FRAMEOFDATA, still encoded (its layout needs the stream's version).
    Frame(&'a [u8]),
    /// NAT_KEEPALIVE.
    KeepAlive,
    /// NAT_UNRECOGNIZED_REQUEST.
    Unrecognized,
}

/// Classifies a datagram by its header, decoding SERVERINFO (which needs no version).
pub fn decode_message(datagram: &[u8]) -> Result<Message<'_>, NatNetError> {
    let (id, payload) = split_header(datagram)?;
    Ok(match id {
        NAT_CONNECT => Message::Connect(payload),
        NAT_SERVERINFO => Message::ServerInfo(decode_server_info(payload)?),
        NAT_REQUEST_MODELDEF => Message::RequestModelDef,
        NAT_MODELDEF => Message::ModelDef(payload),
        NAT_FRAMEOFDATA => Message::Frame(payload),
        NAT_KEEPALIVE => Message::KeepAlive,
        NAT_UNRECOGNIZED_REQUEST => Message::Unrecognized,
        id => return Err(NatNetError::UnknownMessage { id }),
    })
}

#[cfg(test)]
mod tests;
