//! # skyhook-core
//!
//! What both ends of a vehicle link need, and nothing else: the ground station (`skyhook`) and the
//! software-in-the-loop simulator (`firmware_sim`) depend on this crate and not on each other, so
//! the simulator's physics stays an independent check of the station's mechanics (the compiler
//! keeps that wall) and the station can link the simulator in-process for lockstep runs.
//!
//! | module | what it holds |
//! |---|---|
//! | [`check`] | field checks whose errors name the field by the path of the expression ([`check!`], [`field_path!`]) |
//! | [`config`] | the lab's configuration, loaded from TOML and validated field by field |
//! | [`frames`] | world (z up) / NED and FLU / FRD conversions, Euler angles, quaternions |
//! | [`cli`] | parsing of command-line point lists, errors naming the argument |
//! | [`link`] | MAVLink 2 codec (signing), command frames, PX4 modes, transports (UDP, in-memory), tlogs |
//! | [`mocap`] | motion capture as labs send it: NatNet and VRPN codecs, clients and servers, the lab's up axis |
//!
//! No async runtime, no HTTP, no solver: this crate compiles in seconds.

pub mod check;
pub mod cli;
pub mod config;
pub mod frames;
pub mod link;
pub mod mocap;
