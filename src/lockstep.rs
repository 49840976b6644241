//! Lockstep closed loop: the real ground station core ([`GroundStation`]) and the real simulator
//! core ([`firmware_sim::Sim`]) exchanging real MAVLink bytes over in-memory transports, on one
//! virtual clock, faster than real time. No UDP, no wall clock: `skyhook report` and the
//! closed-loop tests fly through this.
//!
//! One [`Lockstep::step`] is [`STEP_S`] of simulated time: the simulator advances and sends,
//! the ground station polls (it runs its control step when due) and sends, the simulator
//! receives.

use crate::config::Config;
use crate::gateway::clock::{Clock, ManualClock};
use crate::gateway::station::{GroundStation, StationError};
use crate::link::transport::{MemoryTransport, Transport};
use crate::mechanics::Vec3;
use crate::planning::{Metric, Plan, PlanError, PlanOptions, Planner, Trajectory};
use firmware_sim::{Destination, Outbound, Scenario, Sim, SimConfig, SimError};
use std::sync::Arc;

/// Physics and link step (s): the simulator's 1 kHz, and the ground station polls as often.
pub const STEP_S: f64 = 0.001;

/// The virtual clock's Unix epoch at simulated time 0 (us): 2025-12-06, any fixed value works.
const EPOCH_UNIX_US: u64 = 1_765_000_000_000_000;

/// Why a lockstep loop could not start or connect.
#[derive(Debug, thiserror::Error)]
pub enum LockstepError {
    /// The simulator refused its configuration or scenario.
    #[error("simulator: {0}")]
    Sim(#[from] SimError),
    /// The ground station could not start.
    #[error("ground station: {0}")]
    Station(#[from] StationError),
    /// The vehicle links did not come up in time.
    #[error("the vehicle links did not come up within {timeout_s} s")]
    NotConnected {
        /// How long was waited (simulated s).
        timeout_s: f64,
    },
}

/// One datagram the ground station sent to a vehicle, as the simulator received it.
#[derive(Debug, Clone, PartialEq)]
pub struct Uplink {
    /// Simulated time of delivery (s).
    pub t_s: f64,
    /// Team index of the vehicle whose link carried it.
    pub vehicle: usize,
    /// The datagram.
    pub bytes: Vec<u8>,
}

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
    /// Motion-capture bodies (by their component id) the cameras lose sight of: their
    /// ODOMETRY datagrams are dropped, the other bodies' still arrive.
    pub mocap_hidden: Vec<u8>,
    /// MAVLink message ids the vehicles never receive from the ground station (e.g. 48,
    /// SET_GPS_GLOBAL_ORIGIN: a lab whose vehicles never get an EKF origin).
    pub uplink_dropped: Vec<u32>,
    /// Every datagram from the ground station to a vehicle, once [`Lockstep::record_uplink`]
    /// turned recording on (`None`: off).
    pub uplink: Option<Vec<Uplink>>,
    /// The ground station's process is dead ([`Lockstep::kill_station`]): it is not polled,
    /// and what the simulator sends it is lost, until [`Lockstep::restart_station`].
    station_dead: bool,
    wire_errors: u64,
    out: Vec<Outbound>,
    buf: Vec<u8>,
}

impl std::fmt::Debug for Lockstep {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Lockstep")
            .field("time_s", &self.sim.time_s())
            .field("station", &self.station)
            .finish_non_exhaustive()
    }
}

/// Plans a built-in example (`circle`, `line`, `rotate120`) with the configuration's planner
/// settings and `metric`.
pub fn plan_example(config: &Config, name: &str, metric: Metric) -> Result<Arc<Plan>, PlanError> {
    let traj = Trajectory::example(name)?;
    let options = PlanOptions::from_config(&config.planner, metric);
    Ok(Arc::new(Planner::new(config).plan(&traj, &options)?))
}

/// The plan's first configuration, as simulator start positions (W, m).
pub fn start_of(plan: &Plan) -> Vec<Vec3> {
    plan.waypoints
        .first()
        .map(|w| w.robots.iter().map(|p| Vec3::from(*p)).collect())
        .unwrap_or_default()
}

/// Whether `datagram` is a motion-capture frame of a body in `hidden`. Each datagram is one
/// MAVLink 2 frame (magic 0xFD), whose component id is the header's seventh byte.
fn hides(hidden: &[u8], datagram: &[u8]) -> bool {
    match datagram {
        [0xFD, _, _, _, _, _, component, ..] => hidden.contains(component),
        _ => false,
    }
}

/// The message id of a datagram holding one MAVLink 2 frame (magic 0xFD; the id is the
/// header's bytes 7..10, little-endian).
fn message_id(datagram: &[u8]) -> Option<u32> {
    match datagram {
        [0xFD, _, _, _, _, _, _, a, b, c, ..] => Some(u32::from_le_bytes([*a, *b, *c, 0])),
        _ => None,
    }
}

impl Lockstep {
    /// Both cores, the simulator (settings `sim_cfg`) hovering at `robots`; the mission's tlog
    /// goes under `tlog_dir`.
    pub fn new(
        lab: Config,
        sim_cfg: SimConfig,
        robots: Vec<Vec3>,
        tlog_dir: &str,
    ) -> Result<Lockstep, LockstepError> {
        Lockstep::with_scenario(lab, sim_cfg, &Scenario::hover(robots), tlog_dir)
    }

    /// Both cores, the simulator starting from the ground (`firmware-sim --scenario ground`
    /// with its default layout: vehicles disarmed on the floor around the resting payload) and
    /// the ground station flying missions from the ground (`mission.start = "ground"`).
    pub fn from_ground(
        mut lab: Config,
        sim_cfg: SimConfig,
        tlog_dir: &str,
    ) -> Result<Lockstep, LockstepError> {
        lab.mission.start = crate::config::MissionStart::Ground;
        let robots = Scenario::default_ground_robots(&lab, 3);
        Lockstep::with_scenario(lab, sim_cfg, &Scenario::ground(robots), tlog_dir)
    }

    /// Both cores, the simulator starting as `scenario` says.
    pub fn with_scenario(
        mut lab: Config,
        sim_cfg: SimConfig,
        scenario: &Scenario,
        tlog_dir: &str,
    ) -> Result<Lockstep, LockstepError> {
        lab.mission.tlog_dir = tlog_dir.to_string();
        let sim = Sim::new(&lab, &sim_cfg, scenario)?;
        let (station, vehicle_wires, mocap_wire) = GroundStation::in_memory(Arc::new(lab))?;
        Ok(Lockstep {
            sim,
            station,
            clock: ManualClock::new(EPOCH_UNIX_US),
            vehicle_wires,
            mocap_wire,
            mocap_cut: false,
            mocap_hidden: Vec::new(),
            uplink_dropped: Vec::new(),
            uplink: None,
            station_dead: false,
            wire_errors: 0,
            out: Vec::new(),
            buf: Vec::new(),
        })
    }

    /// One step of [`STEP_S`]: the simulator advances and sends, the ground station polls and
    /// sends, the simulator receives.
    pub fn step(&mut self) {
        self.sim.step(STEP_S);
        self.clock.set(self.sim.time_s());
        self.sim.poll_outbound(&mut self.out);
        if self.station_dead {
            // Nobody listens on the station's sockets: the datagrams are lost.
            self.out.clear();
            return;
        }
        for o in self.out.drain(..) {
            let wire = match o.to {
                Destination::Vehicle(i) => self.vehicle_wires.get_mut(i),
                Destination::Mocap if self.mocap_cut => continue,
                Destination::Mocap if hides(&self.mocap_hidden, &o.bytes) => continue,
                Destination::Mocap => Some(&mut self.mocap_wire),
            };
            // Both ends of every wire live as long as `self`, so a send cannot find the peer
            // closed; counted rather than trusted.
            if wire.is_none_or(|w| w.send(&o.bytes).is_err()) {
                self.wire_errors += 1;
            }
        }
        self.station.poll(self.clock.now_s(), self.clock.unix_us());
        for i in 0..self.vehicle_wires.len() {
            while let Ok(true) = self.vehicle_wires[i].try_recv(&mut self.buf) {
                if message_id(&self.buf).is_some_and(|id| self.uplink_dropped.contains(&id)) {
                    continue;
                }
                if let Some(u) = &mut self.uplink {
                    u.push(Uplink {
                        t_s: self.sim.time_s(),
                        vehicle: i,
                        bytes: self.buf.clone(),
                    });
                }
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

    /// Steps until every vehicle link is connected, at most `timeout_s` of simulated time.
    pub fn connect(&mut self, timeout_s: f64) -> Result<(), LockstepError> {
        self.run(timeout_s, |l| !l.station.all_connected());
        if self.station.all_connected() {
            Ok(())
        } else {
            Err(LockstepError::NotConnected { timeout_s })
        }
    }

    /// Kills the ground station's process (kill -9): from now on it sends nothing and hears
    /// nothing, its mission and registry gone with it; the simulator goes on (its vehicles
    /// fly their own failsafes). [`Lockstep::restart_station`] starts a new one.
    pub fn kill_station(&mut self) {
        self.station_dead = true;
    }

    /// A new ground station process on the same simulator (a restart after
    /// [`Lockstep::kill_station`], or of a living one): a fresh core with the same
    /// configuration, new links and an empty registry, no mission; the old one is dropped.
    pub fn restart_station(&mut self) -> Result<(), LockstepError> {
        let config = Arc::new(self.station.config().clone());
        let (station, vehicle_wires, mocap_wire) = GroundStation::in_memory(config)?;
        self.station = station;
        self.vehicle_wires = vehicle_wires;
        self.mocap_wire = mocap_wire;
        self.station_dead = false;
        Ok(())
    }

    /// Records every datagram the ground station sends to a vehicle from now on, in
    /// [`Lockstep::uplink`].
    pub fn record_uplink(&mut self) {
        self.uplink.get_or_insert_with(Vec::new);
    }

    /// Datagrams the in-memory wires could not carry (0 unless something is badly wrong).
    pub fn wire_errors(&self) -> u64 {
        self.wire_errors
    }
}
