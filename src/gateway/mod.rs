//! The ground station proper: vehicle registry, commands with acknowledgement, clocks, motion
//! capture in and out (to the vehicles as external vision), the PX4 parameters and estimator
//! health preflight judges, stock ground stations attached beside it ([`gcs`]), and the mission
//! interface the operator API drives.

pub mod capture;
pub mod clock;
pub mod commands;
pub mod executor;
pub mod flight;
pub mod gcs;
pub mod health;
pub mod mission;
pub mod mocap;
pub mod operator;
pub mod outcome;
pub mod params;
pub mod registry;
pub mod runtime;
pub mod station;
pub mod team;
pub mod track;
pub mod vision;
