//! # firmware_sim
//!
//! Software-in-the-loop quadrotors, cables and payload that speak MAVLink like PX4 SITL: the
//! vehicles the skyhook ground station flies in tests and in the demo.
//!
//! It is a physically independent model of the paper's system (Fink, Michael, Kim, Kumar, ISRR
//! 2009): from the root crate it uses only the shared lab configuration ([`skyhook_core::config`]),
//! the frame conversions ([`skyhook_core::frames`]) and the MAVLink codec ([`skyhook_core::link`]), never
//! the mechanics, planner or controller, so agreement between this simulator and the closed-form
//! mechanics is a real cross-check.
//!
//! | module | what it holds |
//! |---|---|
//! | [`config`] | [`SimConfig`]: physics rate, cable model, autopilot parameters, telemetry rates, realism knobs, fault and disturbance schedules |
//! | [`physics`] | rigid bodies, the identified quadrotor model (Sect. 6.1), unilateral cables, payload plate, floor, one fixed step |
//! | [`autopilot`] | the PX4-like autopilot, as strict as PX4: parameters, modes and failsafes, offboard monitor, estimator (external vision), land detector, position control, streams |
//! | [`mocap`] | the motion-capture source (system 250, ODOMETRY per body) with noise and latency |
//! | [`mocap_server`] | motion capture served as NatNet or VRPN (`--mocap natnet|vrpn`) to the lab's own clients |
//! | [`noise`] | Gaussian and Gauss-Markov processes of the realism knobs |
//! | [`scenario`] | the hover and ground starts: placement, where vision comes from, the motors' thrust curves |
//! | [`sim`] | [`Sim`]: the sans-IO core on a virtual clock (`step`, `handle_datagram`, `poll_outbound`) |
//! | [`runner`] | real time with UDP sockets, one per vehicle, explicit addressing |
//!
//! The binary `firmware-sim` wraps [`runner::run_realtime`]; tests drive [`Sim`] directly.

#![warn(missing_docs)]

pub mod autopilot;
pub mod config;
pub mod mocap;
pub mod mocap_server;
pub mod noise;
pub mod physics;
pub mod runner;
pub mod scenario;
pub mod sim;

pub use config::SimConfig;
pub use scenario::{Scenario, Start, VisionSource};
pub use sim::{Destination, Outbound, ScenarioProblem, Sim, SimError};
