//! VRPN (Motive, Vicon Tracker serve it on TCP 3883): the codec, the sans-IO tracker client
//! and server session, and the station's TCP input.
//!
//! | module | what it holds |
//! |---|---|
//! | [`codec`] | the cookie, the message header, the system messages, `vrpn_Tracker Pos_Quat`, the UDP connection request; [`VrpnError`] |
//! | [`client`] | [`VrpnClient`]: one session of a tracker client, bytes in, captures out |
//! | [`server`] | [`ServerSession`]: one client's session with a tracker server (the simulator's) |
//! | [`input`] | [`VrpnInput`]: the client over std::net, a [`crate::mocap::MocapInput`] |
//! | [`fuzz`] | the fuzz harness of the decoder and both sessions (`examples/fuzz_vrpn.rs`) |
//!
//! Every layout detail is cited from the VRPN library's sources in [`codec`]'s docs. The
//! station's client is checked against the simulator's server in-process, and the
//! simulator's server against the real VRPN library (PyPI `motioncapture`, which links it:
//! firmware_sim/tests/vrpn_peers.rs).
//!
//! Each body is one tracker named like it (`<mocap_body>@<server>` to VRPN tools), its pose
//! in sensor 0; each Pos_Quat is one [`crate::mocap::CaptureReport`] of one body whose
//! capture time is the message time (s, the server's clock) and whose frame is 0.

pub mod client;
pub mod codec;
pub mod fuzz;
pub mod input;
pub mod server;

pub use client::{ClientEvent, ClientState, UdpOffer, VrpnClient};
pub use codec::{PosQuat, VrpnError, VrpnTime};
pub use input::VrpnInput;
pub use server::{ServerEvent, ServerSession, SessionState};
