//! Lockstep closed loop: the real ground station core and the real simulator core exchanging
//! real MAVLink bytes over in-memory transports, on one virtual clock, faster than real time.

#![allow(dead_code)]

use firmware_sim::{Destination, Outbound, Scenario, Sim, SimConfig};
use skyhook::config::Config;
use skyhook::gateway::clock::{Clock, ManualClock};
use skyhook::gateway::station::GroundStation;
use skyhook::link::transport::{MemoryTransport, Transport};
use skyhook::mechanics::Vec3;
use skyhook::planning::{Metric, Plan, PlanOptions, Planner, Trajectory};
use std::sync::Arc;

/// Physics and link step (s): the simulator's 1 kHz, and the ground station polls as often.
pub const STEP_S: f64 = 0.001;

/// The two cores and the wires between them.
pub struct Lockstep {
    /// The simulator.
    pub sim: Sim,
    /// The ground station.
    pub station: GroundStation,
    /// The shared virtual clock.
    pub clock: ManualClock,
    vehicle_wires: Vec<MemoryTransport>,
    mocap_wire: MemoryTransport,
    /// While true the motion-capture network is unplugged: its datagrams are dropped.
    pub mocap_cut: bool,
    out: Vec<Outbound>,
    buf: Vec<u8>,
}

/// The simulator with the paper-like realism of `config/sim-lab.toml`.
pub fn lab_sim() -> SimConfig {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/config/sim-lab.toml");
    SimConfig::load(path).expect("config/sim-lab.toml is valid")
}

/// Plans a built-in example with the default planner settings.
pub fn plan_example(config: &Config, name: &str, metric: Metric) -> Arc<Plan> {
    let traj = Trajectory::example(name).expect("a built-in example");
    let options = PlanOptions::from_config(&config.planner, metric);
    Arc::new(
        Planner::new(config)
            .plan(&traj, &options)
            .expect("the example plans"),
    )
}

/// The plan's first configuration, as simulator start positions.
pub fn start_of(plan: &Plan) -> Vec<Vec3> {
    plan.waypoints[0]
        .robots
        .iter()
        .map(|p| Vec3::from(*p))
        .collect()
}

impl Lockstep {
    /// Both cores, the simulator hovering at `robots`. The mission's tlog goes under a
    /// per-test temporary directory.
    pub fn new(mut lab: Config, sim_cfg: SimConfig, robots: Vec<Vec3>, tlog_dir: &str) -> Lockstep {
        lab.mission.tlog_dir = tlog_dir.to_string();
        let sim = Sim::new(&lab, &sim_cfg, &Scenario::hover(robots)).expect("the simulator starts");
        let (station, vehicle_wires, mocap_wire) =
            GroundStation::in_memory(Arc::new(lab)).expect("the ground station starts");
        Lockstep {
            sim,
            station,
            clock: ManualClock::new(1_765_000_000_000_000),
            vehicle_wires,
            mocap_wire,
            mocap_cut: false,
            out: Vec::new(),
            buf: Vec::new(),
        }
    }

    /// One step of [`STEP_S`]: the simulator advances and sends, the ground station polls and
    /// sends, the simulator receives.
    pub fn step(&mut self) {
        self.sim.step(STEP_S);
        self.clock.set(self.sim.time_s());
        self.sim.poll_outbound(&mut self.out);
        for o in self.out.drain(..) {
            let wire = match o.to {
                Destination::Vehicle(i) => &mut self.vehicle_wires[i],
                Destination::Mocap if self.mocap_cut => continue,
                Destination::Mocap => &mut self.mocap_wire,
            };
            wire.send(&o.bytes).expect("the station end is alive");
        }
        self.station.poll(self.clock.now_s(), self.clock.unix_us());
        for i in 0..self.vehicle_wires.len() {
            while self.vehicle_wires[i]
                .try_recv(&mut self.buf)
                .expect("alive")
            {
                self.sim.handle_datagram(i, &self.buf);
            }
        }
    }

    /// Steps for `seconds` of simulated time, calling `each` after every step; stops early
    /// when `each` returns false.
    pub fn run(&mut self, seconds: f64, mut each: impl FnMut(&mut Lockstep) -> bool) {
        let n = (seconds / STEP_S).round() as usize;
        for _ in 0..n {
            self.step();
            if !each(self) {
                break;
            }
        }
    }

    /// Runs `seconds` and asserts that the payload stays above `min_payload_z_m` and that
    /// every vehicle stays within 0.15 m of where it was (a team that holds).
    pub fn assert_team_stays_put(&mut self, seconds: f64, min_payload_z_m: f64) {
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

    /// Steps until every vehicle link is connected (or `timeout_s`).
    pub fn connect(&mut self, timeout_s: f64) {
        self.run(timeout_s, |l| !l.station.all_connected());
        assert!(self.station.all_connected(), "links did not come up");
    }
}
