//! MAVLink links: datagram transports (UDP with explicit addressing, in-memory for lockstep
//! tests) and PX4's mode encoding. Everything here is transport-level; what the messages mean
//! to the mission is the gateway's business.

pub mod px4;
pub mod transport;

pub use mavlink;
