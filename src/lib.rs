//! # skyhook
//!
//! A ground station for teams of quadrotors that carry one rigid payload on cables: the system of
//! Fink, Michael, Kim and Kumar, "Planning and Control for Cooperative Manipulation and
//! Transportation with Aerial Robots" (ISRR 2009), as a MAVLink gateway.
//!
//! [`config`], [`frames`], [`cli`] and [`link`] are re-exported from the `skyhook-core` crate, which
//! the simulator shares; nothing else of this crate reaches it.
//!
//! Layers point one way: [`mechanics`] <- [`control`], [`planning`] <- gateway <- api. The math modules
//! are pure (no I/O, no clock, no async). Conventions (frames, units, the corrected control
//! constraint) follow `docs/DESIGN.md`; [`frames`] is the only place that knows MAVLink's NED/FRD.
//!
//! | module | what it holds |
//! |---|---|
//! | [`config`] | the lab's configuration, loaded from TOML and validated field by field |
//! | [`frames`] | world (z up) / NED and FLU / FRD conversions, Euler angles, quaternions |
//! | [`mechanics`] | payload model, statics, inverse and direct problems, cone constraints, stability |
//! | [`planning`] | payload trajectories, the sampling planner (distance / frequency), plan reports |
//! | [`control`] | per-robot QP law (eq. 15), payload velocity, path following, PID, force -> setpoints |
//! | [`solve`] | the mechanics as stateless calls with JSON reports (CLI and API share them) |
//! | [`cli`] | parsing of command-line point lists |
//! | [`link`] | MAVLink 2 codec (bytes in, bytes out, signing), command frames, transports (UDP, in-memory), PX4 mode encoding and tlogs |
//! | [`gateway`] | vehicle registry, commands with acknowledgement, motion capture, the mission executor, the ground station core and its UDP runner |
//! | [`jobs`] | plans as jobs: the state machine of a planning job (queued, running, done, failed, cancelled) and its typed error |
//! | [`store`] | SQLite persistence of trajectories, plan jobs, plans and missions (WAL, synchronous FULL) |
//! | [`bridge`] | the vision bridge (`skyhook bridge`): motion capture to the vehicles from a process of its own, relayed to the station; its lock and process for `serve` |
//! | [`api`] | the operator HTTP + websocket API (axum), OpenAPI document, dashboard |
//! | [`demo`] | `skyhook demo`: simulator process + gateway + API, flies an example, prints Table 1 |
//! | [`lockstep`] | the ground station and the simulator in one process on one virtual clock, over in-memory MAVLink |
//! | [`report`] | `skyhook report`: the paper's experiments (Table 1, Fig. 5, Fig. 6, the frequency check) flown in lockstep, as JSON and HTML |

pub use skyhook_core::{cli, config, frames, link, mocap};

pub mod api;
pub mod audit;
pub mod bridge;
pub mod control;
pub mod demo;
pub mod gateway;
pub mod jobs;
pub mod lockstep;
pub mod mechanics;
pub mod planning;
pub mod report;
pub mod solve;
pub mod store;
