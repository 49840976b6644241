//! The lockstep harness of the tests: the library's [`skyhook::lockstep`] (shared with
//! `skyhook report`) plus the lab's simulator settings and a planning shortcut that panics.

#![allow(dead_code, unused_imports)]

pub use skyhook::lockstep::{Lockstep, STEP_S, start_of};

use firmware_sim::SimConfig;
use skyhook::config::Config;
use skyhook::planning::{Metric, Plan};
use std::sync::Arc;

/// The simulator with the paper-like realism of `config/sim-lab.toml`.
pub fn lab_sim() -> SimConfig {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/config/sim-lab.toml");
    SimConfig::load(path).expect("config/sim-lab.toml is valid")
}

/// Plans a built-in example with the default planner settings.
pub fn plan_example(config: &Config, name: &str, metric: Metric) -> Arc<Plan> {
    skyhook::lockstep::plan_example(config, name, metric).expect("the example plans")
}
