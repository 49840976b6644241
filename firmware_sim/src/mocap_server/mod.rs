//! Motion capture served in the lab's own protocols (`firmware-sim --mocap natnet|vrpn`): the
//! simulator's captures, released after the configured latency by [`crate::Sim::poll_captures`],
//! sent to clients as OptiTrack Motive (NatNet) or a VRPN server (Motive, Vicon Tracker) would.
//!
//! | module | what it holds |
//! |---|---|
//! | this one | [`CaptureServer`] (what the runner drives), [`ServedBodies`] (names and frame), [`ServerCounters`] |
//! | `natnet` | the NatNet server: SERVERINFO for NAT_CONNECT, MODELDEF with the body names, frames by multicast or unicast |
//! | `vrpn` | the VRPN server: one tracker per body, TCP sessions, the UDP connection request and its TCP callback |
//!
//! The codecs are the station's own (`skyhook_core::mocap`), but each half is checked against
//! independent peers (docs/MOCAP.md), so that neither passes only because it shares the other's
//! reading of the protocol.

pub mod natnet;
pub mod vrpn;

pub use vrpn::VrpnServer;

use crate::mocap::Capture;
use skyhook_core::mocap::UpAxis;

/// The bodies a server reports and the frame it reports them in.
#[derive(Debug, Clone, PartialEq)]
pub struct ServedBodies {
    /// One name per body, in the captures' order (the robots, then the payload): Motive's asset
    /// names, VRPN's tracker names (before `@`).
    pub names: Vec<String>,
    /// The up axis of the served frame (the lab's `mocap.up_axis`).
    pub up_axis: UpAxis,
}

/// What a server counted since it started.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ServerCounters {
    /// Clients that connected (NatNet: NAT_CONNECT answered; VRPN: sessions past the cookie).
    pub clients: u64,
    /// Captures published.
    pub captures: u64,
    /// Packets or messages sent.
    pub sent: u64,
    /// Sends that failed.
    pub send_errors: u64,
    /// Requests received that the server could not decode (counted, dropped).
    pub bad_requests: u64,
}

/// A motion-capture server the real-time runner drives from its loop, never blocking.
pub trait CaptureServer: Send {
    /// Accepts clients and answers their requests at `now_s` (the simulator's clock, s).
    fn poll(&mut self, now_s: f64);
    /// Sends one capture to every client.
    fn publish(&mut self, capture: &Capture, now_s: f64);
    /// The counters so far.
    fn counters(&self) -> ServerCounters;
    /// One line saying where the server listens, for the simulator's banner.
    fn describe(&self) -> String;
}
