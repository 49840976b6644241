//! The ground station proper: vehicle registry, commands with acknowledgement, clocks, and the
//! mission interface the operator API drives.

pub mod clock;
pub mod commands;
pub mod executor;
pub mod mission;
pub mod mocap;
pub mod outcome;
pub mod registry;
pub mod runtime;
pub mod station;
