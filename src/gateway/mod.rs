//! The ground station proper: vehicle registry, commands with acknowledgement, clocks, motion
//! capture in and out (to the vehicles as external vision), and the mission interface the
//! operator API drives.

pub mod clock;
pub mod commands;
pub mod executor;
pub mod flight;
pub mod mission;
pub mod mocap;
pub mod operator;
pub mod outcome;
pub mod registry;
pub mod runtime;
pub mod station;
pub mod team;
pub mod track;
pub mod vision;
