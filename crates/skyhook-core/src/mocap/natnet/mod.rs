//! OptiTrack Motive's NatNet protocol: the codec, the sans-IO client and the UDP input.
//!
//! | module | what it holds |
//! |---|---|
//! | [`codec`] | message header, SERVERINFO, MODELDEF, FRAMEOFDATA (3.0, 3.1, 4.0, 4.1) decoders and encoders, [`codec::NatNetError`] |
//! | [`client`] | [`NatNetClient`]: what to send when (NAT_CONNECT, MODELDEF requests, keep-alives) and what each datagram means, no sockets |
//! | [`input`] | [`NatNetInput`]: the client over non-blocking UDP sockets, a [`super::MocapInput`] |
//!
//! Layouts follow the NatNet SDK's samples (NatNetClient.py, PacketClient.cpp), read through the
//! PyPI `natnet` 0.3.0 package (`natnet/data_frame.py`, `data_descriptions.py`), the crates.io
//! `natnet` 0.1.0 crate (`src/frame.rs`, `src/serverinfo.rs`, `src/modeldef.rs`) and
//! libmotioncapture's optitrack backend (`src/optitrack.cpp`), which all agree on the fields
//! used here; the tests check this codec against the crate and the Python clients.

pub mod client;
pub mod codec;
pub mod input;

pub use client::{ClientEvent, NatNetClient};
pub use codec::{NatNetError, NatNetVersion};
pub use input::{NatNetInput, NatNetInputError};
