//! The MAVLink link layer shared by the ground station and the simulator (docs/DESIGN.md Sect. 10).
//!
//! - [`codec`]: MAVLink 2 frames to and from bytes, transport-free: an [`Encoder`] per sending
//!   identity (system id, component id, sequence counter, optional signing) and a [`Decoder`]
//!   that turns one datagram (several frames, or garbage) into messages and counted errors.
//! - [`transport`]: non-blocking datagram transports: UDP with explicit addressing, and an
//!   in-memory pair for lockstep tests.
//! - [`tlog`]: per-mission telemetry logs in QGroundControl's format, and a checking reader.
//! - [`px4`]: PX4's flight-mode encoding in HEARTBEAT `custom_mode` and DO_SET_MODE parameters.
//! - [`command`]: COMMAND_LONG requests (arm, disarm, set mode, land) both ends build.
//!
//! The `mavlink` crate is re-exported so every crate of the workspace uses the same version and
//! dialect: `skyhook_core::link::mavlink::dialects::common`, aliased as [`common`].

pub mod codec;
pub mod command;
pub mod px4;
pub mod tlog;
pub mod transport;

pub use codec::{
    DecodeError, DecodeStats, Decoded, Decoder, EncodeError, Encoder, Frame, SigningKeyError,
    SigningKeyFileError, SigningOptions, link_codec, parse_signing_key_hex, signing_options,
};
pub use mavlink;
/// The `common` MAVLink dialect (the only one the project speaks).
pub use mavlink::dialects::common;
/// A message of the `common` dialect.
pub use mavlink::dialects::common::MavMessage;
