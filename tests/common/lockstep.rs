//! The lockstep harness of the tests: the library's [`skyhook::lockstep`] (shared with
//! `skyhook report`) plus the lab's simulator settings and a planning shortcut that panics.

#![allow(dead_code, unused_imports)]

pub use skyhook::lockstep::{Lockstep, STEP_S, start_of};

/// Test-only checks on a running [`Lockstep`].
pub trait LockstepChecks {
    /// Runs `seconds` and asserts that the payload stays above `min_payload_z_m` and that
    /// every vehicle stays within 0.15 m of where it was (a team that holds).
    fn assert_team_stays_put(&mut self, seconds: f64, min_payload_z_m: f64);
}

impl LockstepChecks for Lockstep {
    fn assert_team_stays_put(&mut self, seconds: f64, min_payload_z_m: f64) {
        let start: Vec<_> = (0..3)
            .map(|i| self.sim.vehicle(i).body.position_m)
            .collect();
        let mut lowest = f64::INFINITY;
        self.run(seconds, |l| {
            lowest = lowest.min(l.sim.payload().unwrap().body.position_m.z);
            true
        });
        assert!(lowest > min_payload_z_m, "payload dropped to {lowest} m");
        for (i, at) in start.iter().enumerate() {
            let moved = (self.sim.vehicle(i).body.position_m - at).norm();
            assert!(
                moved < 0.15,
                "vehicle {} drifted {moved} m while holding",
                i + 1
            );
        }
    }
}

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

/// The `line` example (distance plan) flown from its start on the simulator `sim` with the
/// default lab config, run until the mission follows the plan (at most 10 s). The mission's
/// tlog goes to a temporary directory named after `name`.
pub fn following_line(name: &str, sim: SimConfig) -> Lockstep {
    use skyhook::gateway::mission::MissionPhase;
    let config = Config::default();
    let plan = plan_example(&config, "line", Metric::Distance);
    let dir = std::env::temp_dir().join(format!("skyhook-{name}-{}", std::process::id()));
    let mut ls = Lockstep::new(config, sim, start_of(&plan), &dir.display().to_string())
        .expect("the lockstep loop starts");
    ls.connect(5.0).expect("the links come up");
    ls.station.start_mission(name.into(), plan).unwrap();
    ls.run(10.0, |l| {
        l.station.mission_phase() != Some(MissionPhase::Following)
    });
    assert_eq!(ls.station.mission_phase(), Some(MissionPhase::Following));
    ls
}

/// Runs until the command `id` ends (at most 5 s) and returns how.
pub fn outcome_of(
    ls: &mut Lockstep,
    id: skyhook::gateway::commands::CommandId,
) -> skyhook::gateway::commands::Finished {
    outcomes_of(ls, &[id]).remove(0)
}

/// Runs until every command of `ids` ended (at most 5 s) and returns how, in the order they
/// ended (the station hands each outcome out once, so they are taken together).
pub fn outcomes_of(
    ls: &mut Lockstep,
    ids: &[skyhook::gateway::commands::CommandId],
) -> Vec<skyhook::gateway::commands::Finished> {
    let mut found = Vec::new();
    ls.run(5.0, |l| {
        let done = l.station.take_command_outcomes();
        found.extend(done.into_iter().filter(|f| ids.contains(&f.id)));
        found.len() < ids.len()
    });
    assert_eq!(
        found.len(),
        ids.len(),
        "the commands ended within 5 s: {found:?}"
    );
    found
}

/// The phases mission `m` entered, in order.
pub fn phases(
    m: &skyhook::gateway::mission::MissionStatus,
) -> Vec<skyhook::gateway::mission::MissionPhase> {
    use skyhook::gateway::outcome::EventKind;
    m.events
        .iter()
        .filter_map(|e| match e.event {
            EventKind::PhaseChanged { to, .. } => Some(to),
            _ => None,
        })
        .collect()
}

/// Whether a mission's hold reason is vehicle `vehicle` (team index) having left OFFBOARD.
pub fn left_offboard(
    reason: &Option<skyhook::gateway::outcome::HoldReason>,
    vehicle: usize,
) -> bool {
    use skyhook::gateway::outcome::{FailsafeReason, HoldReason};
    matches!(
        reason,
        Some(HoldReason::Failsafe(FailsafeReason::LeftOffboard { vehicle: v, .. })) if *v == vehicle
    )
}

/// Runs until every vehicle is in `mode` (at most `within_s`), then asserts that each is.
pub fn assert_all_in_mode(ls: &mut Lockstep, mode: skyhook::link::px4::Px4Mode, within_s: f64) {
    let n = ls.station.config().network.vehicles.len();
    ls.run(within_s, |l| {
        (0..n).any(|i| l.sim.autopilot(i).status().mode != mode)
    });
    for i in 0..n {
        assert_eq!(ls.sim.autopilot(i).status().mode, mode, "vehicle {}", i + 1);
    }
}

/// Each vehicle's thrust prior in mission `m`: (team index, hover thrust, curve factor).
pub fn thrust_priors(m: &skyhook::gateway::mission::MissionStatus) -> Vec<(usize, f64, f64)> {
    m.events
        .iter()
        .filter_map(|e| match e.event {
            skyhook::gateway::outcome::EventKind::ThrustPrior {
                vehicle,
                hover_thrust,
                curve_factor,
            } => Some((vehicle, hover_thrust, curve_factor)),
            _ => None,
        })
        .collect()
}
