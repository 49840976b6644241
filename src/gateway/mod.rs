//! The ground station proper: vehicle registry, commands with acknowledgement, clocks.

pub mod clock;
pub mod commands;
pub mod registry;
