//! MAVLink 2 codec: messages to bytes and datagrams to messages, with no transport.
//!
//! Both ends of every link use it: the ground station for its vehicle and motion-capture links,
//! the simulator for each vehicle's autopilot and for its motion-capture source. Bytes in, bytes
//! out, so the same code serves UDP sockets, an in-memory channel for lockstep tests and log
//! replay.
//!
//! - [`Encoder`] owns one sending identity: system id, component id, the MAVLink sequence counter
//!   (one per identity, wrapping at 255) and optional MAVLink 2 signing. It writes MAVLink 2 frames
//!   (payload trailing zeros truncated as the protocol asks) and can append several frames to one
//!   buffer, so one datagram may carry a burst.
//! - [`Decoder`] takes one datagram as received and returns every valid frame in it (MAVLink 2 or
//!   MAVLink 1) plus one [`DecodeError`] per rejected candidate: garbage between frames, truncated
//!   frames, bad checksums, message ids this dialect does not know, payloads that do not decode
//!   (e.g. an enum value this dialect lacks), bad or missing signatures. It never panics on any
//!   input and keeps running totals in [`DecodeStats`]. After a bad checksum or a truncated frame
//!   it resynchronizes on the next byte, so a valid frame hidden behind garbage is still found.
//!
//! Signing ([`SigningOptions`]) follows the MAVLink 2 signing spec through the `mavlink` crate:
//! outgoing frames carry a SHA-256/48 signature with the crate's timestamp (10 us units since
//! 2015, monotonic per link); incoming signed frames are verified, and unsigned ones are accepted
//! only when `allow_unsigned` is set. Without signing options the decoder accepts signed frames
//! without verifying them (it has no key) and marks them [`Frame::signed`].

use super::common::MavMessage;
use crate::config::Config;
use mavlink::{
    MAVLinkV2MessageRaw, MavHeader, MavlinkVersion, Message, SigningConfig, SigningData,
    calculate_crc,
};

/// MAVLink 1 start-of-frame marker.
const STX_V1: u8 = 0xFE;
/// MAVLink 2 start-of-frame marker.
const STX_V2: u8 = 0xFD;
/// MAVLink 2 incompatibility flag: the frame carries a signature.
const IFLAG_SIGNED: u8 = 0x01;
/// MAVLink 2 incompatibility flag: the system id is 32 bits wide.
const IFLAG_SYSID32: u8 = 0x02;
/// Length of the MAVLink 2 signature trailer (link id, 6-byte timestamp, 6-byte signature).
const SIGNATURE_LEN: usize = 13;
/// MAVLink 2 header after the marker: len, incompat, compat, seq, sysid, compid, msgid (3).
const V2_HEADER_LEN: usize = 9;
/// Extra header bytes of a 32-bit system id.
const V2_SYSID32_EXTRA: usize = 3;
/// MAVLink 1 header after the marker: len, seq, sysid, compid, msgid.
const V1_HEADER_LEN: usize = 5;
/// Checksum length.
const CRC_LEN: usize = 2;
/// Largest MAVLink payload (bytes).
pub const MAX_PAYLOAD_LEN: usize = 255;

/// MAVLink 2 signing parameters of one link.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SigningOptions {
    /// The 32-byte secret key shared by both ends.
    pub key: [u8; 32],
    /// Link id written into outgoing signatures (one per link and direction).
    pub link_id: u8,
    /// Sign outgoing frames.
    pub sign_outgoing: bool,
    /// Accept incoming frames that carry no signature (MAVLink 1 frames included).
    pub allow_unsigned: bool,
}

impl SigningOptions {
    fn data(&self) -> SigningData {
        SigningData::from_config(SigningConfig::new(
            self.key,
            self.link_id,
            self.sign_outgoing,
            self.allow_unsigned,
        ))
    }
}

/// Why a signing key did not parse.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum SigningKeyError {
    /// Not 64 hexadecimal digits after trimming whitespace.
    #[error("a signing key is 64 hexadecimal digits (32 bytes), got {0} characters")]
    Length(usize),
    /// A character is not a hexadecimal digit.
    #[error("character {index} ({found:?}) of the signing key is not a hexadecimal digit")]
    NotHex {
        /// 0-based position in the trimmed text.
        index: usize,
        /// The offending character.
        found: char,
    },
}

/// Parses a 32-byte signing key written as 64 hexadecimal digits (surrounding whitespace is
/// ignored), as `network.signing_key_file` holds it.
pub fn parse_signing_key_hex(text: &str) -> Result<[u8; 32], SigningKeyError> {
    let t = text.trim();
    let chars: Vec<char> = t.chars().collect();
    if chars.len() != 64 {
        return Err(SigningKeyError::Length(chars.len()));
    }
    let mut key = [0u8; 32];
    for (k, byte) in key.iter_mut().enumerate() {
        let mut v = 0u8;
        for j in 0..2 {
            let index = 2 * k + j;
            let found = chars[index];
            let d = found
                .to_digit(16)
                .ok_or(SigningKeyError::NotHex { index, found })?;
            v = v * 16 + d as u8;
        }
        *byte = v;
    }
    Ok(key)
}

/// Why the signing key file named by `network.signing_key_file` could not be used.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("network.signing_key_file ({path}): {reason}")]
pub struct SigningKeyFileError {
    /// The configured path.
    pub path: String,
    /// What is wrong: the file cannot be read, or its key does not parse.
    pub reason: String,
}

/// The signing options of a lab configuration: `None` when `network.signing_key_file` is not
/// set, otherwise its key with signing of outgoing frames on and unsigned incoming frames
/// rejected (link id 0: each link sets its own). Both ends of a vehicle link use it: the ground
/// station and the simulator.
pub fn signing_options(config: &Config) -> Result<Option<SigningOptions>, SigningKeyFileError> {
    let Some(path) = &config.network.signing_key_file else {
        return Ok(None);
    };
    let err = |reason: String| SigningKeyFileError {
        path: path.clone(),
        reason,
    };
    let text = std::fs::read_to_string(path).map_err(|e| err(e.to_string()))?;
    let key = parse_signing_key_hex(&text).map_err(|e| err(e.to_string()))?;
    Ok(Some(SigningOptions {
        key,
        link_id: 0,
        sign_outgoing: true,
        allow_unsigned: false,
    }))
}

/// The encoder (sending as `system_id`, `component_id`) and the decoder of one link, both
/// signing and verifying with `signing` on link `link_id` when it is given (unsigned
/// otherwise). Both ends of a vehicle link build theirs here, with the vehicle index as link id.
pub fn link_codec(
    system_id: u8,
    component_id: u8,
    signing: Option<&SigningOptions>,
    link_id: u8,
) -> (Encoder, Decoder) {
    let encoder = Encoder::new(system_id, component_id);
    match signing {
        Some(s) => {
            let s = SigningOptions {
                link_id,
                ..s.clone()
            };
            (encoder.with_signing(&s), Decoder::with_signing(&s))
        }
        None => (encoder, Decoder::new()),
    }
}

/// Why a raw payload could not be framed.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum EncodeError {
    /// The message id is not in the dialect, so its CRC_EXTRA is unknown.
    #[error("message id {0} is not in the common dialect")]
    UnknownMessage(u32),
    /// The payload is longer than MAVLink allows.
    #[error("payload of {0} bytes exceeds the MAVLink maximum of 255")]
    PayloadTooLong(usize),
}

/// Turns messages into MAVLink 2 frames for one sending identity.
pub struct Encoder {
    system_id: u8,
    component_id: u8,
    sequence: u8,
    signing: Option<SigningData>,
}

impl std::fmt::Debug for Encoder {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Encoder")
            .field("system_id", &self.system_id)
            .field("component_id", &self.component_id)
            .field("sequence", &self.sequence)
            .field("signing", &self.signing.is_some())
            .finish()
    }
}

impl Encoder {
    /// An unsigned encoder for `(system_id, component_id)`, sequence starting at 0.
    pub fn new(system_id: u8, component_id: u8) -> Encoder {
        Encoder {
            system_id,
            component_id,
            sequence: 0,
            signing: None,
        }
    }

    /// The same encoder signing its frames (when `options.sign_outgoing`).
    pub fn with_signing(mut self, options: &SigningOptions) -> Encoder {
        self.signing = Some(options.data());
        self
    }

    /// The sender's system id.
    pub fn system_id(&self) -> u8 {
        self.system_id
    }

    /// The sender's component id.
    pub fn component_id(&self) -> u8 {
        self.component_id
    }

    /// The sequence number the next frame will carry.
    pub fn sequence(&self) -> u8 {
        self.sequence
    }

    fn next_header(&mut self) -> MavHeader {
        let header = MavHeader {
            system_id: u32::from(self.system_id),
            component_id: self.component_id,
            sequence: self.sequence,
        };
        self.sequence = self.sequence.wrapping_add(1);
        header
    }

    /// One MAVLink 2 frame holding `message`.
    pub fn encode(&mut self, message: &MavMessage) -> Vec<u8> {
        let mut out = Vec::with_capacity(64);
        self.encode_into(message, &mut out);
        out
    }

    /// Appends one MAVLink 2 frame holding `message` to `out`; returns its length (bytes).
    pub fn encode_into(&mut self, message: &MavMessage, out: &mut Vec<u8>) -> usize {
        let header = self.next_header();
        // Writing into a Vec cannot fail, and a MAVLink 2 frame can hold every message id and
        // an 8-bit system id, so the only error cases of the crate cannot occur here.
        mavlink::write_v2_msg_signed(out, header, message, self.signing.as_ref())
            .expect("a MAVLink 2 frame always fits in a Vec")
    }

    /// Appends a MAVLink 2 frame with a raw payload (for messages the dialect's types cannot
    /// hold, e.g. a COMMAND_ACK naming a command id the dialect lacks). Trailing zero bytes of
    /// the payload are truncated as MAVLink 2 requires. Returns the frame length (bytes).
    pub fn encode_raw_into(
        &mut self,
        message_id: u32,
        payload: &[u8],
        out: &mut Vec<u8>,
    ) -> Result<usize, EncodeError> {
        if !is_known_message(message_id) {
            return Err(EncodeError::UnknownMessage(message_id));
        }
        if payload.len() > MAX_PAYLOAD_LEN {
            return Err(EncodeError::PayloadTooLong(payload.len()));
        }
        let mut len = payload.len();
        while len > 1 && payload[len - 1] == 0 {
            len -= 1;
        }
        let header = self.next_header();
        let signed = self.signing.is_some();
        let mut raw = MAVLinkV2MessageRaw::new();
        let buf = raw.as_mut_slice();
        let id = message_id.to_le_bytes();
        buf[..1 + V2_HEADER_LEN].copy_from_slice(&[
            STX_V2,
            len as u8,
            if signed { IFLAG_SIGNED } else { 0 },
            0,
            header.sequence,
            self.system_id,
            self.component_id,
            id[0],
            id[1],
            id[2],
        ]);
        let body_end = 1 + V2_HEADER_LEN + len;
        buf[1 + V2_HEADER_LEN..body_end].copy_from_slice(&payload[..len]);
        let crc = calculate_crc(&buf[1..body_end], MavMessage::extra_crc(message_id));
        buf[body_end..body_end + CRC_LEN].copy_from_slice(&crc.to_le_bytes());
        if let Some(s) = &self.signing {
            s.sign_message(&mut raw);
        }
        let bytes = raw.raw_bytes();
        out.extend_from_slice(bytes);
        Ok(bytes.len())
    }
}

/// One decoded frame.
#[derive(Debug, Clone, PartialEq)]
pub struct Frame {
    /// Sender identity and sequence number.
    pub header: MavHeader,
    /// The message.
    pub message: MavMessage,
    /// MAVLink 1 or 2.
    pub version: MavlinkVersion,
    /// The frame carried a MAVLink 2 signature (verified when the decoder has signing options).
    pub signed: bool,
    /// Where the frame's bytes are in the datagram it came in (for logging the raw frame).
    pub span: std::ops::Range<usize>,
}

/// A rejected candidate frame. Decoding goes on after every error.
#[derive(Debug, Clone, PartialEq)]
pub enum DecodeError {
    /// Bytes that are not part of any frame were skipped.
    Garbage {
        /// How many bytes.
        bytes: usize,
    },
    /// A frame marker whose frame does not fit in the rest of the datagram.
    Truncated {
        /// Bytes the frame needs (header first, then the whole frame).
        needed: usize,
        /// Bytes left in the datagram.
        available: usize,
    },
    /// The checksum does not match.
    BadCrc {
        /// Message id in the header.
        message_id: u32,
    },
    /// A message id the dialect does not know (its checksum cannot be checked).
    UnknownMessage {
        /// Sender system id.
        system_id: u32,
        /// Sender component id.
        component_id: u8,
        /// The unknown id.
        message_id: u32,
    },
    /// The checksum matched but the payload does not decode (an enum value the dialect lacks,
    /// an over-long payload). The raw payload is kept as received: MAVLink 2 drops trailing zero
    /// bytes, so read bytes past its end as zero.
    BadPayload {
        /// Sender identity.
        header: MavHeader,
        /// Message id.
        message_id: u32,
        /// Payload bytes as received.
        payload: Vec<u8>,
        /// The parser's reason.
        reason: String,
    },
    /// A MAVLink 2 incompatibility flag this implementation does not understand.
    UnsupportedFlags {
        /// The incompatibility flags byte.
        flags: u8,
    },
    /// A signed frame whose signature or timestamp did not verify.
    BadSignature {
        /// Sender system id.
        system_id: u32,
        /// Message id.
        message_id: u32,
    },
    /// An unsigned frame on a link that requires signatures.
    Unsigned {
        /// Sender system id.
        system_id: u32,
        /// Message id.
        message_id: u32,
    },
}

impl std::fmt::Display for DecodeError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            DecodeError::Garbage { bytes } => write!(f, "{bytes} bytes outside any frame"),
            DecodeError::Truncated { needed, available } => {
                write!(f, "truncated frame: needs {needed} bytes, {available} left")
            }
            DecodeError::BadCrc { message_id } => {
                write!(f, "bad checksum (message id {message_id})")
            }
            DecodeError::UnknownMessage {
                system_id,
                component_id,
                message_id,
            } => write!(
                f,
                "unknown message id {message_id} from {system_id}/{component_id}"
            ),
            DecodeError::BadPayload {
                message_id, reason, ..
            } => write!(f, "message id {message_id} does not decode: {reason}"),
            DecodeError::UnsupportedFlags { flags } => {
                write!(f, "unsupported incompatibility flags 0x{flags:02x}")
            }
            DecodeError::BadSignature {
                system_id,
                message_id,
            } => write!(
                f,
                "bad signature (message id {message_id} from system {system_id})"
            ),
            DecodeError::Unsigned {
                system_id,
                message_id,
            } => write!(
                f,
                "unsigned frame on a signed link (message id {message_id} from system {system_id})"
            ),
        }
    }
}

impl std::error::Error for DecodeError {}

/// Running totals of a [`Decoder`].
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct DecodeStats {
    /// Datagrams decoded.
    pub datagrams: u64,
    /// Frames returned.
    pub frames: u64,
    /// Bytes skipped outside frames.
    pub garbage_bytes: u64,
    /// Truncated candidates.
    pub truncated: u64,
    /// Candidates with a bad checksum.
    pub bad_crc: u64,
    /// Frames with a message id the dialect does not know.
    pub unknown_message: u64,
    /// Frames whose payload did not decode.
    pub bad_payload: u64,
    /// Frames with unsupported incompatibility flags.
    pub unsupported_flags: u64,
    /// Frames rejected by signing (bad signature or unsigned on a signed link).
    pub rejected_signing: u64,
}

impl DecodeStats {
    /// Every rejected candidate (garbage runs count by bytes, so they are left out).
    pub fn rejected_frames(&self) -> u64 {
        self.truncated
            + self.bad_crc
            + self.unknown_message
            + self.bad_payload
            + self.unsupported_flags
            + self.rejected_signing
    }
}

/// What one datagram held.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Decoded {
    /// Valid frames, in order.
    pub frames: Vec<Frame>,
    /// Rejected candidates, in order.
    pub errors: Vec<DecodeError>,
}

/// Turns datagrams into frames; see the module documentation.
#[derive(Default)]
pub struct Decoder {
    signing: Option<SigningData>,
    allow_unsigned: bool,
    stats: DecodeStats,
}

impl std::fmt::Debug for Decoder {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Decoder")
            .field("signing", &self.signing.is_some())
            .field("stats", &self.stats)
            .finish()
    }
}

/// The outcome of one candidate frame at a marker (a short-lived value: not worth boxing).
#[allow(clippy::large_enum_variant)]
enum Candidate {
    /// A frame of `len` bytes.
    Frame(Frame, usize),
    /// Rejected; skip `len` bytes (1 to resynchronize, the frame length to skip it whole).
    Rejected(DecodeError, usize),
}

/// True when the common dialect defines `message_id`.
pub fn is_known_message(message_id: u32) -> bool {
    MavMessage::all_ids().binary_search(&message_id).is_ok()
}

impl Decoder {
    /// A decoder without signing: accepts unsigned and (unverified) signed frames.
    pub fn new() -> Decoder {
        Decoder::default()
    }

    /// A decoder that verifies signatures with `options`.
    pub fn with_signing(options: &SigningOptions) -> Decoder {
        Decoder {
            signing: Some(options.data()),
            allow_unsigned: options.allow_unsigned,
            stats: DecodeStats::default(),
        }
    }

    /// Running totals since creation.
    pub fn stats(&self) -> &DecodeStats {
        &self.stats
    }

    /// Decodes one datagram.
    pub fn decode(&mut self, datagram: &[u8]) -> Decoded {
        let mut out = Decoded::default();
        self.decode_into(datagram, &mut out.frames, &mut out.errors);
        out
    }

    /// Decodes one datagram, appending to `frames` and `errors`; returns the number of frames
    /// appended.
    pub fn decode_into(
        &mut self,
        datagram: &[u8],
        frames: &mut Vec<Frame>,
        errors: &mut Vec<DecodeError>,
    ) -> usize {
        self.stats.datagrams += 1;
        let before = frames.len();
        let mut pos = 0;
        let mut garbage = 0usize;
        while pos < datagram.len() {
            let b = datagram[pos];
            if b != STX_V1 && b != STX_V2 {
                garbage += 1;
                pos += 1;
                continue;
            }
            self.flush_garbage(&mut garbage, errors);
            match self.candidate(&datagram[pos..]) {
                Candidate::Frame(mut frame, len) => {
                    frame.span = pos..pos + len;
                    self.stats.frames += 1;
                    frames.push(frame);
                    pos += len;
                }
                Candidate::Rejected(error, skip) => {
                    self.count(&error);
                    errors.push(error);
                    pos += skip.max(1);
                }
            }
        }
        self.flush_garbage(&mut garbage, errors);
        frames.len() - before
    }

    fn flush_garbage(&mut self, garbage: &mut usize, errors: &mut Vec<DecodeError>) {
        if *garbage > 0 {
            self.stats.garbage_bytes += *garbage as u64;
            errors.push(DecodeError::Garbage { bytes: *garbage });
            *garbage = 0;
        }
    }

    fn count(&mut self, error: &DecodeError) {
        let s = &mut self.stats;
        match error {
            DecodeError::Garbage { .. } => {}
            DecodeError::Truncated { .. } => s.truncated += 1,
            DecodeError::BadCrc { .. } => s.bad_crc += 1,
            DecodeError::UnknownMessage { .. } => s.unknown_message += 1,
            DecodeError::BadPayload { .. } => s.bad_payload += 1,
            DecodeError::UnsupportedFlags { .. } => s.unsupported_flags += 1,
            DecodeError::BadSignature { .. } | DecodeError::Unsigned { .. } => {
                s.rejected_signing += 1;
            }
        }
    }

    /// Examines the candidate frame at the start of `data` (which begins with a marker).
    fn candidate(&self, data: &[u8]) -> Candidate {
        match layout(data).expect("decode_into only calls this at a frame marker") {
            Ok(l) => self.check_and_parse(data, &l),
            Err(error) => Candidate::Rejected(error, 1),
        }
    }

    /// Message id, checksum, signature and payload of a candidate whose layout fits.
    fn check_and_parse(&self, data: &[u8], l: &Layout) -> Candidate {
        let reject = |error| Candidate::Rejected(error, l.frame_len);
        if !is_known_message(l.message_id) {
            return reject(DecodeError::UnknownMessage {
                system_id: l.header.system_id,
                component_id: l.header.component_id,
                message_id: l.message_id,
            });
        }
        let body_end = 1 + l.header_len + l.payload_len;
        let expected = u16::from_le_bytes([data[body_end], data[body_end + 1]]);
        if calculate_crc(&data[1..body_end], MavMessage::extra_crc(l.message_id)) != expected {
            // Resynchronize on the next byte: a real frame may hide behind a false marker.
            return Candidate::Rejected(
                DecodeError::BadCrc {
                    message_id: l.message_id,
                },
                1,
            );
        }
        if let Some(signing) = &self.signing {
            let verified = match l.version {
                MavlinkVersion::V2 => {
                    let mut raw = MAVLinkV2MessageRaw::new();
                    raw.as_mut_slice()[..l.frame_len].copy_from_slice(&data[..l.frame_len]);
                    signing.verify_signature(&raw)
                }
                // MAVLink 1 cannot be signed: accepted only where unsigned frames are.
                MavlinkVersion::V1 => self.allow_unsigned,
            };
            if !verified {
                let (system_id, message_id) = (l.header.system_id, l.message_id);
                return reject(if l.signed {
                    DecodeError::BadSignature {
                        system_id,
                        message_id,
                    }
                } else {
                    DecodeError::Unsigned {
                        system_id,
                        message_id,
                    }
                });
            }
        }
        let payload = &data[1 + l.header_len..body_end];
        match MavMessage::parse(l.version, l.message_id, payload) {
            Ok(message) => Candidate::Frame(
                Frame {
                    header: l.header,
                    message,
                    version: l.version,
                    signed: l.signed,
                    span: 0..l.frame_len,
                },
                l.frame_len,
            ),
            Err(e) => reject(DecodeError::BadPayload {
                header: l.header,
                message_id: l.message_id,
                payload: payload.to_vec(),
                reason: e.to_string(),
            }),
        }
    }
}

/// Where the parts of a candidate frame are, read from its header.
struct Layout {
    version: MavlinkVersion,
    /// Header length after the marker (bytes).
    header_len: usize,
    payload_len: usize,
    /// The whole frame, signature included (bytes).
    frame_len: usize,
    header: MavHeader,
    message_id: u32,
    signed: bool,
}

fn layout(data: &[u8]) -> Option<Result<Layout, DecodeError>> {
    match *data.first()? {
        STX_V2 => Some(layout_v2(data)),
        STX_V1 => Some(layout_v1(data)),
        _ => None,
    }
}

/// Length (bytes, signature included) of the MAVLink frame starting at `data[0]`, read from its
/// header; it may exceed `data.len()` when the frame is cut short (for a cut header: the header's
/// length). `None` when `data` does not start with a frame marker or its flags are unsupported.
pub fn frame_length(data: &[u8]) -> Option<usize> {
    match layout(data)? {
        Ok(l) => Some(l.frame_len),
        Err(DecodeError::Truncated { needed, .. }) => Some(needed),
        Err(_) => None,
    }
}

/// Message id of the complete MAVLink frame starting at `data[0]`, read from its header.
pub fn frame_message_id(data: &[u8]) -> Option<u32> {
    layout(data)?.ok().map(|l| l.message_id)
}

fn truncated(needed: usize, data: &[u8]) -> DecodeError {
    DecodeError::Truncated {
        needed,
        available: data.len(),
    }
}

/// The layout of a MAVLink 2 candidate, or why it cannot be one.
fn layout_v2(data: &[u8]) -> Result<Layout, DecodeError> {
    if data.len() < 1 + V2_HEADER_LEN {
        return Err(truncated(1 + V2_HEADER_LEN, data));
    }
    let flags = data[2];
    if flags & !(IFLAG_SIGNED | IFLAG_SYSID32) != 0 {
        return Err(DecodeError::UnsupportedFlags { flags });
    }
    let sysid32 = flags & IFLAG_SYSID32 != 0;
    let signed = flags & IFLAG_SIGNED != 0;
    let header_len = V2_HEADER_LEN + if sysid32 { V2_SYSID32_EXTRA } else { 0 };
    let payload_len = usize::from(data[1]);
    let frame_len = 1 + header_len + payload_len + CRC_LEN + if signed { SIGNATURE_LEN } else { 0 };
    if data.len() < frame_len {
        return Err(truncated(frame_len, data));
    }
    let (system_id, component_id, id_at) = if sysid32 {
        (
            u32::from_le_bytes([data[5], data[6], data[7], data[8]]),
            data[9],
            10,
        )
    } else {
        (u32::from(data[5]), data[6], 7)
    };
    Ok(Layout {
        version: MavlinkVersion::V2,
        header_len,
        payload_len,
        frame_len,
        header: MavHeader {
            system_id,
            component_id,
            sequence: data[4],
        },
        message_id: u32::from_le_bytes([data[id_at], data[id_at + 1], data[id_at + 2], 0]),
        signed,
    })
}

/// The layout of a MAVLink 1 candidate, or why it cannot be one.
fn layout_v1(data: &[u8]) -> Result<Layout, DecodeError> {
    if data.len() < 1 + V1_HEADER_LEN {
        return Err(truncated(1 + V1_HEADER_LEN, data));
    }
    let payload_len = usize::from(data[1]);
    let frame_len = 1 + V1_HEADER_LEN + payload_len + CRC_LEN;
    if data.len() < frame_len {
        return Err(truncated(frame_len, data));
    }
    Ok(Layout {
        version: MavlinkVersion::V1,
        header_len: V1_HEADER_LEN,
        payload_len,
        frame_len,
        header: MavHeader {
            system_id: u32::from(data[3]),
            component_id: data[4],
            sequence: data[2],
        },
        message_id: u32::from(data[5]),
        signed: false,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::link::common::{self, MavAutopilot, MavModeFlag, MavState, MavType};

    fn heartbeat(custom_mode: u32) -> MavMessage {
        MavMessage::HEARTBEAT(common::HEARTBEAT_DATA {
            custom_mode,
            mavtype: MavType::MAV_TYPE_QUADROTOR,
            autopilot: MavAutopilot::MAV_AUTOPILOT_PX4,
            base_mode: MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
            system_status: MavState::MAV_STATE_STANDBY,
            mavlink_version: 3,
        })
    }

    fn command_long(command: common::MavCmd) -> MavMessage {
        MavMessage::COMMAND_LONG(common::COMMAND_LONG_DATA {
            param1: 1.0,
            param2: 6.0,
            command,
            target_system: 1,
            target_component: 1,
            ..Default::default()
        })
    }

    #[test]
    fn round_trip_several_frames_in_one_datagram() {
        let mut enc = Encoder::new(7, 1);
        let mut datagram = Vec::new();
        let a = heartbeat(6 << 16);
        let b = command_long(common::MavCmd::MAV_CMD_DO_SET_MODE);
        enc.encode_into(&a, &mut datagram);
        enc.encode_into(&b, &mut datagram);
        assert_eq!(enc.sequence(), 2);
        let mut dec = Decoder::new();
        let out = dec.decode(&datagram);
        assert!(out.errors.is_empty(), "{:?}", out.errors);
        assert_eq!(out.frames.len(), 2);
        assert_eq!(out.frames[0].message, a);
        assert_eq!(out.frames[1].message, b);
        assert_eq!(out.frames[0].header.system_id, 7);
        assert_eq!(out.frames[0].header.component_id, 1);
        assert_eq!(out.frames[0].header.sequence, 0);
        assert_eq!(out.frames[1].header.sequence, 1);
        assert_eq!(out.frames[0].version, MavlinkVersion::V2);
        assert_eq!(dec.stats().frames, 2);
        // Spans locate each frame's bytes in the datagram.
        assert_eq!(out.frames[0].span.start, 0);
        assert_eq!(out.frames[0].span.end, out.frames[1].span.start);
        assert_eq!(out.frames[1].span.end, datagram.len());
        let again = Decoder::new().decode(&datagram[out.frames[1].span.clone()]);
        assert_eq!(again.frames[0].message, b);
    }

    #[test]
    fn sequence_wraps() {
        let mut enc = Encoder::new(1, 1);
        for _ in 0..256 {
            enc.encode(&heartbeat(0));
        }
        assert_eq!(enc.sequence(), 0);
    }

    #[test]
    fn garbage_bad_crc_and_truncation_are_counted_and_survived() {
        let mut enc = Encoder::new(1, 1);
        let good = enc.encode(&heartbeat(1));
        let mut bad = enc.encode(&heartbeat(2));
        let last = bad.len() - 1;
        bad[last] ^= 0xFF;
        let mut datagram = vec![0x00, 0x11, 0x22];
        datagram.extend_from_slice(&bad);
        datagram.extend_from_slice(&good);
        datagram.extend_from_slice(&good[..good.len() - 3]);
        let mut dec = Decoder::new();
        let out = dec.decode(&datagram);
        assert_eq!(out.frames.len(), 1);
        assert_eq!(out.frames[0].message, heartbeat(1));
        assert!(matches!(out.errors[0], DecodeError::Garbage { bytes: 3 }));
        assert!(
            out.errors
                .iter()
                .any(|e| matches!(e, DecodeError::BadCrc { message_id: 0 }))
        );
        assert!(
            out.errors
                .iter()
                .any(|e| matches!(e, DecodeError::Truncated { .. }))
        );
        assert_eq!(dec.stats().bad_crc, 1);
        assert!(dec.stats().truncated >= 1);
    }

    #[test]
    fn arbitrary_bytes_never_panic() {
        // A deterministic byte soup full of markers and plausible headers.
        let mut x: u32 = 12345;
        let mut dec = Decoder::new();
        for len in 0..600 {
            let mut v = Vec::with_capacity(len);
            for _ in 0..len {
                x = x.wrapping_mul(1_103_515_245).wrapping_add(12345);
                let b = (x >> 16) as u8;
                v.push(match b % 7 {
                    0 => STX_V2,
                    1 => STX_V1,
                    _ => b,
                });
            }
            let _ = dec.decode(&v);
        }
        assert_eq!(dec.stats().datagrams, 600);
    }

    #[test]
    fn unknown_message_and_bad_enum_are_reported() {
        // A frame with message id 60000 (not in common) and a valid checksum for some CRC_EXTRA.
        let mut frame = vec![STX_V2, 1, 0, 0, 0, 9, 1, 0x60, 0xEA, 0x00, 0x42];
        let crc = calculate_crc(&frame[1..], 0);
        frame.extend_from_slice(&crc.to_le_bytes());
        let mut dec = Decoder::new();
        let out = dec.decode(&frame);
        assert!(out.frames.is_empty());
        assert_eq!(
            out.errors,
            vec![DecodeError::UnknownMessage {
                system_id: 9,
                component_id: 1,
                message_id: 60000
            }]
        );
        // COMMAND_LONG with a command id the dialect lacks: decodes to BadPayload, raw kept.
        let mut payload = vec![0u8; 33];
        payload[28..30].copy_from_slice(&65000u16.to_le_bytes());
        payload[30] = 1;
        payload[31] = 1;
        let mut enc = Encoder::new(255, 190);
        let bytes = {
            let mut b = Vec::new();
            enc.encode_raw_into(76, &payload, &mut b).unwrap();
            b
        };
        let out = dec.decode(&bytes);
        assert!(out.frames.is_empty());
        match &out.errors[..] {
            [
                DecodeError::BadPayload {
                    message_id: 76,
                    payload: p,
                    header,
                    ..
                },
            ] => {
                assert_eq!(u16::from_le_bytes([p[28], p[29]]), 65000);
                assert_eq!(header.system_id, 255);
            }
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn raw_encoding_matches_typed_encoding() {
        let msg = command_long(common::MavCmd::MAV_CMD_COMPONENT_ARM_DISARM);
        let typed = Encoder::new(3, 1).encode(&msg);
        let mut payload = [0u8; 255];
        let n = msg.ser(MavlinkVersion::V2, &mut payload);
        let mut raw = Vec::new();
        Encoder::new(3, 1)
            .encode_raw_into(76, &payload[..n], &mut raw)
            .unwrap();
        assert_eq!(typed, raw);
        assert_eq!(
            Encoder::new(1, 1).encode_raw_into(60000, &[1], &mut raw),
            Err(EncodeError::UnknownMessage(60000))
        );
    }

    #[test]
    fn mavlink1_frames_decode() {
        let msg = heartbeat(3 << 24 | 4 << 16);
        let mut bytes = Vec::new();
        let header = MavHeader {
            system_id: 2,
            component_id: 1,
            sequence: 9,
        };
        mavlink::write_v1_msg(&mut bytes, header, &msg).unwrap();
        let out = Decoder::new().decode(&bytes);
        assert_eq!(out.frames.len(), 1);
        assert_eq!(out.frames[0].version, MavlinkVersion::V1);
        assert_eq!(out.frames[0].header, header);
        assert_eq!(out.frames[0].message, msg);
    }

    #[test]
    fn signing_round_trip_and_rejection() {
        let key = parse_signing_key_hex(&"ab".repeat(32)).unwrap();
        let opts = SigningOptions {
            key,
            link_id: 1,
            sign_outgoing: true,
            allow_unsigned: false,
        };
        let mut enc = Encoder::new(1, 1).with_signing(&opts);
        let mut dec = Decoder::with_signing(&opts);
        let signed = enc.encode(&heartbeat(5));
        let out = dec.decode(&signed);
        assert_eq!(out.frames.len(), 1, "{:?}", out.errors);
        assert!(out.frames[0].signed);
        // Replay of the same timestamp is rejected.
        let out = dec.decode(&signed);
        assert!(matches!(out.errors[..], [DecodeError::BadSignature { .. }]));
        // Unsigned frames are rejected on a signed link.
        let unsigned = Encoder::new(1, 1).encode(&heartbeat(5));
        let out = dec.decode(&unsigned);
        assert!(matches!(out.errors[..], [DecodeError::Unsigned { .. }]));
        // A wrong key does not verify.
        let other = SigningOptions {
            key: [7; 32],
            ..opts.clone()
        };
        let forged = Encoder::new(1, 1)
            .with_signing(&other)
            .encode(&heartbeat(5));
        let out = Decoder::with_signing(&opts).decode(&forged);
        assert!(matches!(out.errors[..], [DecodeError::BadSignature { .. }]));
        // A decoder without a key accepts the signed frame unverified.
        let out = Decoder::new().decode(&signed);
        assert!(out.frames[0].signed);
        assert_eq!(dec.stats().rejected_signing, 2);
    }

    #[test]
    fn signing_key_parsing_names_the_problem() {
        assert_eq!(
            parse_signing_key_hex("abc"),
            Err(SigningKeyError::Length(3))
        );
        let mut s = "00".repeat(32);
        s.replace_range(5..6, "g");
        assert_eq!(
            parse_signing_key_hex(&s),
            Err(SigningKeyError::NotHex {
                index: 5,
                found: 'g'
            })
        );
        let k = parse_signing_key_hex(&format!("  {}\n", "0f".repeat(32))).unwrap();
        assert_eq!(k, [0x0f; 32]);
    }

    #[test]
    fn signing_options_come_from_the_key_file_or_name_it() {
        let mut config = Config::default();
        assert_eq!(signing_options(&config), Ok(None));
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("signing.key");
        config.network.signing_key_file = Some(path.display().to_string());
        let e = signing_options(&config).unwrap_err();
        assert_eq!(e.path, path.display().to_string());
        assert!(
            e.to_string().starts_with("network.signing_key_file ("),
            "{e}"
        );
        std::fs::write(&path, "0f0f\n").unwrap();
        let e = signing_options(&config).unwrap_err();
        assert_eq!(e.reason, SigningKeyError::Length(4).to_string());
        std::fs::write(&path, "0f".repeat(32)).unwrap();
        let s = signing_options(&config).unwrap().unwrap();
        assert_eq!(s.key, [0x0f; 32]);
        assert!(s.sign_outgoing && !s.allow_unsigned);
    }
}
