//! The sans-IO simulator core: physics, autopilots, links and motion capture on one virtual
//! clock.
//!
//! [`Sim::step`] advances everything by `dt_s` of simulated time in fixed physics steps; bytes
//! that arrive on vehicle i's link go in through [`Sim::handle_datagram`]; everything the
//! vehicles and the motion-capture system send comes out of [`Sim::poll_outbound`], tagged with
//! its destination. The binary drives it from the wall clock with UDP sockets
//! ([`crate::runner`]); tests drive the same code faster than real time and exchange real
//! MAVLink bytes with it in memory.
//!
//! Order within one physics step at time t: scheduled faults, delivery of uplink datagrams due at
//! t (decoded and handed to the autopilot), delivery of the simulator's own vision samples due
//! at t (`--vision self`), the autopilot tick when due (estimator, modes, control, telemetry),
//! motion capture, noise processes, the physics step, collection of outgoing datagrams.

use crate::autopilot::{
    AttitudeCommand, Autopilot, AutopilotStart, GeoOrigin, NavState, VisionSample,
    attitude_from_force,
};
use crate::config::{Problem, SimConfig, SimConfigError, check_vehicle_model, field_path};
use crate::mocap::{Capture, Dropouts, MocapEmit, MocapSource};
use crate::noise::GaussMarkov;
use crate::physics::{
    Cable, PayloadBody, PayloadModel, Pulse, QuadModel, Quadrotor, RigidBody, SettleReport, World,
    WorldParams,
};
use crate::scenario::{
    PlacementError, Scenario, Start, VisionSource, ground_payload_pose, initial_payload_pose,
};
use nalgebra::{UnitQuaternion, Vector3};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use skyhook_core::config::{Config, ConfigError, GRAVITY_M_S2};
use skyhook_core::link::{
    DecodeError, DecodeStats, Decoder, Frame, SigningKeyFileError, SigningOptions, link_codec,
    signing_options,
};
use std::collections::VecDeque;
use std::fmt;

/// What is wrong with a scenario.
#[derive(Debug, Clone, PartialEq)]
pub enum ScenarioProblem {
    /// 1 to 254 vehicles are simulated.
    VehicleCount(usize),
    /// A coordinate is not a finite number.
    NotFinite,
    /// A vehicle outside the lab's workspace.
    OutsideWorkspace {
        /// Its position (m).
        position_m: [f64; 3],
        /// The workspace's lower corner (m).
        min_m: [f64; 3],
        /// Its upper corner (m).
        max_m: [f64; 3],
    },
    /// A vehicle too far from its attachment point for its cable (a ground start: too far
    /// for the cable to lie slack).
    OutOfReach {
        /// The cable's length (m).
        cable_m: f64,
    },
    /// A ground start's vehicle not on the floor.
    NotOnFloor {
        /// Its height (m).
        z_m: f64,
        /// The floor (m).
        floor_m: f64,
    },
}

impl fmt::Display for ScenarioProblem {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ScenarioProblem::VehicleCount(n) => write!(f, "1 to 254 vehicles, got {n}"),
            ScenarioProblem::NotFinite => write!(f, "must be finite"),
            ScenarioProblem::OutsideWorkspace {
                position_m: p,
                min_m,
                max_m,
            } => write!(
                f,
                "({:.3}, {:.3}, {:.3}) is outside the workspace {min_m:?} .. {max_m:?}",
                p[0], p[1], p[2]
            ),
            ScenarioProblem::OutOfReach { cable_m } => {
                write!(
                    f,
                    "too far from its attachment point for a {cable_m} m cable"
                )
            }
            ScenarioProblem::NotOnFloor { z_m, floor_m } => write!(
                f,
                "a ground start stands on the floor at z = {floor_m} m, got z = {z_m} m"
            ),
        }
    }
}

/// Why a simulator could not be built.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    /// A field of the lab configuration is invalid.
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// A field of the simulator configuration is invalid.
    #[error(transparent)]
    SimConfig(#[from] SimConfigError),
    /// The scenario is not physically possible.
    #[error("scenario `{field}`: {problem}")]
    Scenario {
        /// What is wrong, e.g. `robots[1]`.
        field: String,
        /// Why.
        problem: ScenarioProblem,
    },
    /// The signing key file (`network.signing_key_file`) is unreadable or malformed.
    #[error(transparent)]
    SigningKey(#[from] SigningKeyFileError),
    /// The payload did not come to rest within `physics.settle_timeout_s`.
    #[error(
        "the payload did not settle within {time_s} s (speed {speed_m_s:.2e} m/s, angular speed \
         {angular_speed_rad_s:.2e} rad/s): is the configuration an equilibrium the cables can hold?"
    )]
    NotSettled {
        /// Simulated settling time (s).
        time_s: f64,
        /// Final payload speed (m/s).
        speed_m_s: f64,
        /// Final payload angular speed (rad/s).
        angular_speed_rad_s: f64,
    },
}

fn robot_error(i: usize, problem: ScenarioProblem) -> SimError {
    SimError::Scenario {
        field: format!("robots[{i}]"),
        problem,
    }
}

/// Where an outgoing datagram goes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Destination {
    /// Out of vehicle i's link: to its ground-station address (and the GCS address if one is
    /// configured).
    Vehicle(usize),
    /// To the motion-capture address.
    Mocap,
}

/// One outgoing datagram.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Outbound {
    /// Destination.
    pub to: Destination,
    /// The bytes (one MAVLink 2 frame).
    pub bytes: Vec<u8>,
}

#[derive(Debug)]
struct Link {
    system_id: u8,
    decoder: Decoder,
    uplink: VecDeque<(f64, Vec<u8>)>,
    /// Both directions cut.
    cut: bool,
    /// Only the uplink (ground station to vehicle) cut: the vehicle is still heard.
    uplink_cut: bool,
    loss: f64,
}

#[derive(Debug, Clone, Copy)]
struct CutEvent {
    at_s: f64,
    vehicle: usize,
    cut: bool,
}

/// The simulator.
#[derive(Debug)]
pub struct Sim {
    cfg: SimConfig,
    world: World,
    autopilots: Vec<Autopilot>,
    links: Vec<Link>,
    mocap: MocapSource,
    vision: VisionSource,
    self_vision: VecDeque<(f64, usize, VisionSample)>,
    cut_events: Vec<CutEvent>,
    rng: ChaCha8Rng,
    wind: [GaussMarkov; 2],
    thrust_noise: Vec<GaussMarkov>,
    outbound: Vec<Outbound>,
    captures: Vec<Capture>,
    target_s: f64,
    next_autopilot_s: f64,
    autopilot_period_s: f64,
    settle: SettleReport,
    frames: Vec<Frame>,
    errors: Vec<DecodeError>,
}

/// How each vehicle starts: the hover that carries its cable (acceleration preset of its
/// integrator, m/s^2, and collective thrust), or resting on the floor.
#[derive(Debug, Clone, Copy, PartialEq)]
enum VehicleStart {
    Hovering {
        preset_m_s2: Vector3<f64>,
        thrust: f64,
    },
    Resting,
}

impl Sim {
    /// Builds the world of `scenario` for the lab `lab` and the knobs `cfg`, lets the payload
    /// settle (see [`crate::scenario`]) and starts the clock at 0.
    ///
    /// Vehicle i's MAVLink identity is `lab.network.vehicles[i]`'s system and component id
    /// (system id i + 1, component 1 for vehicles beyond that list); its motion-capture
    /// component is its system id. With `network.signing_key_file` set, every vehicle link
    /// signs what it sends and ignores unsigned frames (signing link id = vehicle index), as the
    /// ground station does.
    pub fn new(lab: &Config, cfg: &SimConfig, scenario: &Scenario) -> Result<Sim, SimError> {
        let n = validate_inputs(lab, cfg, scenario)?;
        let models = vehicle_models(lab, cfg, scenario, n)?;
        let mut world = build_world(lab, cfg, scenario, models)?;
        let settle = settle_payload(&mut world, cfg)?;
        let starts = match scenario.start {
            Start::Hover => trim_hover(&mut world, scenario),
            Start::Ground => rest_on_floor(&mut world, scenario),
        };
        world.reset_clock();
        schedule_pulses(&mut world, cfg, &PayloadModel::from_config(&lab.payload));
        let signing = signing_options(lab)?;
        let (autopilots, links) =
            build_vehicles(lab, cfg, scenario, &world, &starts, signing.as_ref());
        let mocap = build_mocap(lab, cfg, &links, world.payload.is_some());
        let tn = &cfg.thrust_noise;
        let w = &cfg.wind;
        Ok(Sim {
            cfg: cfg.clone(),
            world,
            autopilots,
            links,
            mocap,
            vision: scenario.vision,
            self_vision: VecDeque::new(),
            cut_events: schedule_link_cuts(cfg),
            rng: ChaCha8Rng::seed_from_u64(cfg.seed),
            wind: [
                GaussMarkov::new(w.gust_sigma_m_s, w.gust_time_constant_s),
                GaussMarkov::new(w.gust_sigma_m_s, w.gust_time_constant_s),
            ],
            thrust_noise: vec![GaussMarkov::new(tn.sigma_n, tn.time_constant_s); n],
            outbound: Vec::new(),
            captures: Vec::new(),
            target_s: 0.0,
            next_autopilot_s: 0.0,
            autopilot_period_s: 1.0 / cfg.autopilot.rate_hz,
            settle,
            frames: Vec::new(),
            errors: Vec::new(),
        })
    }

    /// Simulated time since the start (s).
    pub fn time_s(&self) -> f64 {
        self.world.time_s()
    }

    /// Number of vehicles.
    pub fn vehicle_count(&self) -> usize {
        self.world.vehicles.len()
    }

    /// Vehicle i's MAVLink system id (its `network.vehicles[i].system_id`).
    pub fn system_id(&self, i: usize) -> u8 {
        self.links[i].system_id
    }

    /// The settling phase of the start.
    pub fn settle_report(&self) -> SettleReport {
        self.settle
    }

    /// Where the vehicles' vision comes from.
    pub fn vision_source(&self) -> VisionSource {
        self.vision
    }

    /// Switches where the vehicles' vision comes from, from the next motion-capture frame on
    /// (a vision bridge taking over from the ground station, or the other way round). The
    /// estimators keep what they have (an EKF origin set over the link stays set); vision
    /// already captured for `--vision self` is still delivered after its latency.
    pub fn set_vision_source(&mut self, source: VisionSource) {
        self.vision = source;
    }

    /// The physical world (true state).
    pub fn world(&self) -> &World {
        &self.world
    }

    /// The physical world, mutable (tests: pin a vehicle, move it).
    pub fn world_mut(&mut self) -> &mut World {
        &mut self.world
    }

    /// Vehicle i's true state.
    pub fn vehicle(&self, i: usize) -> &Quadrotor {
        &self.world.vehicles[i]
    }

    /// The payload's true state, if any.
    pub fn payload(&self) -> Option<&PayloadBody> {
        self.world.payload.as_ref()
    }

    /// Cable tensions of the last step (N).
    pub fn tensions_n(&self) -> &[f64] {
        self.world.tensions_n()
    }

    /// Vehicle i's autopilot.
    pub fn autopilot(&self, i: usize) -> &Autopilot {
        &self.autopilots[i]
    }

    /// Decoder totals of vehicle i's link.
    pub fn decode_stats(&self, i: usize) -> DecodeStats {
        *self.links[i].decoder.stats()
    }

    /// Cuts or restores vehicle i's link (both directions) from now on.
    pub fn set_link_cut(&mut self, i: usize, cut: bool) {
        if let Some(l) = self.links.get_mut(i) {
            l.cut = cut;
            if cut {
                l.uplink.clear();
            }
        }
    }

    /// Cuts or restores only vehicle i's uplink (ground station to vehicle) from now on: an
    /// asymmetric radio fault. The vehicle keeps sending (its heartbeats are heard) but hears
    /// nothing, so its offboard signal times out while its link still looks alive.
    pub fn set_uplink_cut(&mut self, i: usize, cut: bool) {
        if let Some(l) = self.links.get_mut(i) {
            l.uplink_cut = cut;
            if cut {
                l.uplink.clear();
            }
        }
    }

    /// Sets vehicle i's packet loss probability (both directions, clamped to 0..1).
    pub fn set_packet_loss(&mut self, i: usize, p: f64) {
        if let Some(l) = self.links.get_mut(i) {
            l.loss = if p.is_finite() {
                p.clamp(0.0, 1.0)
            } else {
                0.0
            };
        }
    }

    /// Applies a force `force_n` (world, N) to the payload at `offset_body_m` from its centre
    /// of mass (B, m) for `duration_s` from now (an impulse of `force_n * duration_s`).
    pub fn apply_payload_pulse(
        &mut self,
        force_n: Vector3<f64>,
        offset_body_m: Vector3<f64>,
        duration_s: f64,
    ) {
        let now = self.time_s();
        self.world.add_pulse(Pulse {
            start_s: now,
            end_s: now + duration_s,
            force_n,
            offset_body_m,
        });
    }

    /// Bytes that arrived on vehicle `i`'s link (from the ground station or a GCS). Lost or
    /// delayed per the link settings; an index out of range is ignored.
    pub fn handle_datagram(&mut self, i: usize, bytes: &[u8]) {
        let now = self.time_s();
        let latency = self.cfg.link.command_latency_s;
        let command_loss = self.cfg.link.command_loss;
        let Some(link) = self.links.get_mut(i) else {
            return;
        };
        if link.cut || link.uplink_cut {
            return;
        }
        let keep = (1.0 - command_loss) * (1.0 - link.loss);
        if keep < 1.0 && self.rng.random::<f64>() >= keep {
            return;
        }
        link.uplink.push_back((now + latency, bytes.to_vec()));
    }

    /// Moves every datagram sent since the last call to `out`.
    pub fn poll_outbound(&mut self, out: &mut Vec<Outbound>) {
        out.append(&mut self.outbound);
    }

    /// Switches motion capture from MAVLink ODOMETRY to captures for a server of the lab's own
    /// protocol (`--mocap natnet|vrpn`): from now on no ODOMETRY goes to
    /// [`Destination::Mocap`]; each capture, released after the latency, waits for
    /// [`Sim::poll_captures`].
    pub fn serve_mocap_captures(&mut self) {
        self.mocap.set_emit(MocapEmit::Captures);
    }

    /// Moves the captures released so far to `out` (after [`Sim::serve_mocap_captures`]).
    pub fn poll_captures(&mut self, out: &mut Vec<Capture>) {
        out.append(&mut self.captures);
    }

    /// Advances the simulation by `dt_s` (s) in physics steps; a remainder shorter than one step
    /// carries over to the next call. Non-positive or non-finite values do nothing.
    pub fn step(&mut self, dt_s: f64) {
        if !(dt_s > 0.0 && dt_s.is_finite()) {
            return;
        }
        self.target_s += dt_s;
        let h = self.world.dt_s();
        while self.world.time_s() + 0.5 * h <= self.target_s {
            self.tick();
        }
    }

    fn tick(&mut self) {
        let t = self.world.time_s();
        self.apply_cut_events(t);
        self.deliver(t);
        self.deliver_self_vision(t);
        if t + 1e-9 >= self.next_autopilot_s {
            self.next_autopilot_s += self.autopilot_period_s;
            self.autopilot_tick(t);
        }
        self.capture_mocap(t);
        self.step_noise();
        self.world.step();
        self.collect_outbound();
    }

    fn apply_cut_events(&mut self, t: f64) {
        while let Some(e) = self.cut_events.last() {
            if e.at_s > t + 1e-12 {
                break;
            }
            let e = *e;
            self.cut_events.pop();
            self.set_link_cut(e.vehicle, e.cut);
        }
    }

    fn autopilot_tick(&mut self, t: f64) {
        for (ap, v) in self
            .autopilots
            .iter_mut()
            .zip(self.world.vehicles.iter_mut())
        {
            let inputs = ap.update(t, self.autopilot_period_s, &v.body);
            if let Some(m) = ap.take_model_change() {
                v.model = m;
            }
            v.motors_on = ap.motors_on();
            v.set_inputs(inputs);
            ap.poll_telemetry(t);
        }
    }

    /// Motion capture: ODOMETRY to the ground station; with `--vision self` each vehicle's own
    /// measurement also goes to its estimator after the capture latency.
    fn capture_mocap(&mut self, t: f64) {
        if self.mocap.due(t) {
            let mut bodies: Vec<RigidBody> = self.world.vehicles.iter().map(|v| v.body).collect();
            if let Some(p) = &self.world.payload {
                bodies.push(p.body);
            }
            let measured = self.mocap.capture(t, &bodies, &mut self.rng);
            if self.vision == VisionSource::Mocap {
                let release = t + self.mocap.latency_s();
                for (i, b) in measured.iter().take(self.autopilots.len()).enumerate() {
                    let sample = VisionSample {
                        position_m: b.position_m,
                        attitude: b.attitude,
                        velocity_m_s: Some(b.velocity_m_s),
                    };
                    self.self_vision.push_back((release, i, sample));
                }
            }
        }
        self.mocap.release_captures(t, &mut self.captures);
        let outbound = &mut self.outbound;
        self.mocap.release(t, |bytes| {
            outbound.push(Outbound {
                to: Destination::Mocap,
                bytes,
            })
        });
    }

    fn deliver_self_vision(&mut self, t: f64) {
        while let Some((due, i, sample)) = self.self_vision.front().copied() {
            if due > t + 1e-9 {
                break;
            }
            self.self_vision.pop_front();
            self.autopilots[i].vision_sample(t, &sample);
        }
    }

    fn step_noise(&mut self) {
        let h = self.world.dt_s();
        if self.wind[0].active() {
            let gx = self.wind[0].step(h, &mut self.rng);
            let gy = self.wind[1].step(h, &mut self.rng);
            self.world.wind_m_s = Vector3::from(self.cfg.wind.mean_m_s) + Vector3::new(gx, gy, 0.0);
        } else {
            self.world.wind_m_s = Vector3::from(self.cfg.wind.mean_m_s);
        }
        for (v, n) in self
            .world
            .vehicles
            .iter_mut()
            .zip(self.thrust_noise.iter_mut())
        {
            if n.active() {
                v.thrust_noise_n = n.step(h, &mut self.rng);
            }
        }
    }

    fn collect_outbound(&mut self) {
        for (ap, link) in self.autopilots.iter_mut().zip(self.links.iter()) {
            let i = ap.index();
            let (cut, loss) = (link.cut, link.loss);
            let rng = &mut self.rng;
            let outbound = &mut self.outbound;
            ap.drain_outbox(|bytes| {
                if cut || (loss > 0.0 && rng.random::<f64>() < loss) {
                    return;
                }
                outbound.push(Outbound {
                    to: Destination::Vehicle(i),
                    bytes,
                });
            });
        }
    }

    /// Delivers every uplink datagram due at `t` to its autopilot.
    fn deliver(&mut self, t: f64) {
        for i in 0..self.links.len() {
            loop {
                let link = &mut self.links[i];
                match link.uplink.front() {
                    Some((due, _)) if *due <= t + 1e-12 => {}
                    _ => break,
                }
                let Some((_, bytes)) = link.uplink.pop_front() else {
                    break;
                };
                self.frames.clear();
                self.errors.clear();
                link.decoder
                    .decode_into(&bytes, &mut self.frames, &mut self.errors);
                let ap = &mut self.autopilots[i];
                for e in &self.errors {
                    ap.handle_decode_error(e);
                }
                for f in &self.frames {
                    ap.handle_frame(t, f);
                }
            }
        }
    }

    /// One line of status: time, armed/mode per vehicle (labelled by system id), payload height,
    /// minimum tension.
    pub fn status_line(&self) -> String {
        use std::fmt::Write;
        let mut s = format!("t={:8.1} s", self.time_s());
        for (i, ap) in self.autopilots.iter().enumerate() {
            let st = ap.status();
            let _ = write!(
                s,
                " | {} {} {}",
                self.links[i].system_id,
                if st.armed { "ARMED" } else { "DISARMED" },
                st.mode.name()
            );
            if self.links[i].cut {
                s.push_str(" (link cut)");
            } else if self.links[i].uplink_cut {
                s.push_str(" (uplink cut)");
            }
        }
        if let Some(p) = self.payload() {
            let min_t = self
                .tensions_n()
                .iter()
                .copied()
                .fold(f64::INFINITY, f64::min);
            let _ = write!(
                s,
                " | payload z={:.3} m | min T={:.3} N",
                p.body.position_m.z, min_t
            );
        }
        s
    }
}

/// Step 1: the lab, the simulator configuration and the scenario on their own and together.
/// Returns the number of vehicles.
fn validate_inputs(lab: &Config, cfg: &SimConfig, scenario: &Scenario) -> Result<usize, SimError> {
    lab.validate()?;
    cfg.validate()?;
    let n = scenario.robots_m.len();
    if n == 0 || n > 254 {
        return Err(SimError::Scenario {
            field: "robots".into(),
            problem: ScenarioProblem::VehicleCount(n),
        });
    }
    cfg.validate_against(lab, n)?;
    let ws = &lab.workspace;
    let floor = ws.min_m[2];
    for (i, q) in scenario.robots_m.iter().enumerate() {
        let p = [q.x, q.y, q.z];
        if p.iter().any(|v| !v.is_finite()) {
            return Err(robot_error(i, ScenarioProblem::NotFinite));
        }
        if !ws.contains(p) {
            return Err(robot_error(
                i,
                ScenarioProblem::OutsideWorkspace {
                    position_m: p,
                    min_m: ws.min_m,
                    max_m: ws.max_m,
                },
            ));
        }
        if scenario.start == Start::Ground && (q.z - floor).abs() > 1e-6 {
            return Err(robot_error(
                i,
                ScenarioProblem::NotOnFloor {
                    z_m: q.z,
                    floor_m: floor,
                },
            ));
        }
    }
    if !scenario.yaw_rad.is_finite() {
        return Err(SimError::Scenario {
            field: "yaw".into(),
            problem: ScenarioProblem::NotFinite,
        });
    }
    Ok(n)
}

/// Step 2: each vehicle's model with its motors' thrust curve and hover thrust (the
/// configuration's `thrust` section over the scenario's profile), each checked by the
/// vehicle-model rule.
fn vehicle_models(
    lab: &Config,
    cfg: &SimConfig,
    scenario: &Scenario,
    n: usize,
) -> Result<Vec<QuadModel>, SimError> {
    let base = QuadModel::from_config(&lab.vehicle);
    let k = cfg
        .thrust
        .curve_factor
        .unwrap_or(scenario.thrust.curve_factor);
    let hover = cfg
        .thrust
        .hover_thrust
        .as_ref()
        .or(scenario.thrust.hover_thrust.as_ref());
    let cables = if scenario.payload { n.min(3) } else { 0 };
    (0..n)
        .map(|i| {
            let given = hover.and_then(|h| h.get(i)).copied();
            let model = match given {
                Some(h) => base.clone().with_thrust_curve(k, h, GRAVITY_M_S2),
                None => QuadModel {
                    thrust_curve: k,
                    ..base.clone()
                },
            };
            check_vehicle_model(
                &model,
                cfg.autopilot.yaw_p,
                lab.payload.mass_kg,
                cables,
                cfg.dt_s(),
            )
            .map_err(|p| {
                let field = match given {
                    Some(_) => format!("{}[{i}]", field_path!(SimConfig.thrust.hover_thrust)),
                    None => p.field(),
                };
                SimError::SimConfig(SimConfigError::invalid(field, Problem::VehicleModel(p)))
            })?;
            Ok(model)
        })
        .collect()
}

/// Step 3: the vehicles where the scenario puts them and the payload placed below them
/// (hover) or on the floor among them (ground), with one cable per vehicle up to the three
/// attachment points.
fn build_world(
    lab: &Config,
    cfg: &SimConfig,
    scenario: &Scenario,
    models: Vec<QuadModel>,
) -> Result<World, SimError> {
    let floor = lab.workspace.min_m[2];
    let params = WorldParams::new(&cfg.physics, floor, lab.vehicle.mass_kg);
    let yaw = UnitQuaternion::from_euler_angles(0.0, 0.0, scenario.yaw_rad);
    let vehicles: Vec<Quadrotor> = scenario
        .robots_m
        .iter()
        .zip(models)
        .map(|(q, model)| {
            let mut p = *q;
            if scenario.start == Start::Ground {
                // Standing on its legs: the floor's spring carries its weight.
                p.z = floor - model.mass_kg * params.gravity_m_s2 / params.floor_stiffness_n_m;
            }
            Quadrotor::new(model, RigidBody::at_rest(p, yaw))
        })
        .collect();
    let payload_model = PayloadModel::from_config(&lab.payload);
    let cables_n = scenario.robots_m.len().min(3);
    let (payload, cables) = if scenario.payload {
        let robots = &scenario.robots_m[..cables_n];
        let body = match scenario.start {
            Start::Hover => initial_payload_pose(&payload_model, robots),
            Start::Ground => ground_payload_pose(&payload_model, robots, floor),
        }
        .map_err(|PlacementError::OutOfReach(i)| {
            robot_error(
                i,
                ScenarioProblem::OutOfReach {
                    cable_m: payload_model.cable_lengths_m[i],
                },
            )
        })?;
        let cables = (0..cables_n)
            .map(|i| Cable {
                vehicle: i,
                attachment: i,
                length_m: payload_model.cable_lengths_m[i],
                stiffness_n_m: cfg.physics.cable_stiffness_n_m,
                damping_n_s_m: cfg.physics.cable_damping_n_s_m,
            })
            .collect();
        let payload = PayloadBody {
            model: payload_model,
            body,
            floor_force_n: 0.0,
        };
        (Some(payload), cables)
    } else {
        (None, Vec::new())
    };
    Ok(World::new(vehicles, payload, cables, params, cfg.dt_s()))
}

/// Step 4: the payload comes to rest under pinned vehicles with extra damping.
fn settle_payload(world: &mut World, cfg: &SimConfig) -> Result<SettleReport, SimError> {
    let (mass, j_max, mean_l) = match &world.payload {
        Some(p) => (
            p.model.mass_kg,
            p.model.inertia_body.symmetric_eigenvalues().max(),
            p.model.cable_lengths_m.iter().sum::<f64>() / 3.0,
        ),
        None => (1.0, 1.0, 1.0),
    };
    let omega_ref = (world.params.gravity_m_s2 / mean_l).sqrt();
    let damping = (2.0 * mass * omega_ref, 2.0 * j_max * omega_ref);
    let settle = world.settle(damping, cfg.physics.settle_timeout_s);
    if settle.converged {
        Ok(settle)
    } else {
        Err(SimError::NotSettled {
            time_s: settle.time_s,
            speed_m_s: settle.speed_m_s,
            angular_speed_rad_s: settle.angular_speed_rad_s,
        })
    }
}

/// Step 5 of a hover start: each vehicle in the hover that carries its cable's measured pull
/// (eq. 17 for `m g e3 - F_cable`, the motor command through its thrust curve), released.
fn trim_hover(world: &mut World, scenario: &Scenario) -> Vec<VehicleStart> {
    let cable_forces = world.cable_forces_on_vehicles();
    let g = world.params.gravity_m_s2;
    let yaw = scenario.yaw_rad;
    world
        .vehicles
        .iter_mut()
        .zip(&cable_forces)
        .map(|(v, fc)| {
            let m = &v.model;
            let (f, preset) = if scenario.preset_hover {
                (Vector3::new(0.0, 0.0, m.mass_kg * g) - fc, -fc / m.mass_kg)
            } else {
                (Vector3::new(0.0, 0.0, m.mass_kg * g), Vector3::zeros())
            };
            let (roll, pitch, thrust_n) = attitude_from_force(&f, yaw, m);
            let command = m.command_for_thrust(thrust_n);
            v.body.attitude = UnitQuaternion::from_euler_angles(roll, pitch, yaw);
            v.yaw_setpoint_rad = yaw;
            v.motors_on = true;
            v.set_inputs(
                AttitudeCommand {
                    roll_rad: roll,
                    pitch_rad: pitch,
                    thrust: command,
                    yaw_rate_rad_s: 0.0,
                }
                .inputs(m, 0.0),
            );
            v.pinned = false;
            VehicleStart::Hovering {
                preset_m_s2: preset,
                thrust: command,
            }
        })
        .collect()
}

/// Step 5 of a ground start: motors off, standing, released.
fn rest_on_floor(world: &mut World, scenario: &Scenario) -> Vec<VehicleStart> {
    world
        .vehicles
        .iter_mut()
        .map(|v| {
            v.motors_on = false;
            v.yaw_setpoint_rad = scenario.yaw_rad;
            v.pinned = false;
            VehicleStart::Resting
        })
        .collect()
}

/// Step 6: the configured force pulses on the payload.
fn schedule_pulses(world: &mut World, cfg: &SimConfig, payload: &PayloadModel) {
    for d in &cfg.disturbances {
        let offset = match d.point_m {
            Some([x, y]) => Vector3::new(x, y, 0.0) - payload.com_body_m,
            None => Vector3::zeros(),
        };
        world.add_pulse(Pulse {
            start_s: d.at_s,
            end_s: d.at_s + d.duration_s,
            force_n: Vector3::from(d.force_n),
            offset_body_m: offset,
        });
    }
}

/// Step 7: every vehicle's link (identity, signing, impairments) and autopilot, starting as
/// the scenario says: hovering armed in HOLD with home below it, or disarmed in HOLD on the
/// floor with nothing known; with `--vision self` the lab's origin is set from the start.
fn build_vehicles(
    lab: &Config,
    cfg: &SimConfig,
    scenario: &Scenario,
    world: &World,
    starts: &[VehicleStart],
    signing: Option<&SigningOptions>,
) -> (Vec<Autopilot>, Vec<Link>) {
    let a = &cfg.autopilot;
    let origin = (scenario.vision == VisionSource::Mocap).then_some(GeoOrigin {
        lat_deg: a.origin_lat_deg,
        lon_deg: a.origin_lon_deg,
        alt_m: a.origin_alt_m,
    });
    let cables = world.cables.len();
    let floor = world.params.floor_z_m;
    let mut autopilots = Vec::with_capacity(starts.len());
    let mut links = Vec::with_capacity(starts.len());
    for (i, (start, v)) in starts.iter().zip(&world.vehicles).enumerate() {
        let (system_id, component_id) = vehicle_identity(lab, i);
        let (encoder, decoder) = link_codec(system_id, component_id, signing, i as u8);
        let hovering = matches!(start, VehicleStart::Hovering { .. });
        let ap_start = AutopilotStart {
            armed: hovering,
            mode: NavState::Hold,
            truth: v.body,
            landed: !hovering,
            origin,
            vision: scenario.vision,
            home_m: hovering.then(|| Vector3::new(v.body.position_m.x, v.body.position_m.y, floor)),
        };
        let mut ap = Autopilot::new(i, encoder, lab, cfg, v.model.clone(), cables, &ap_start);
        if let VehicleStart::Hovering {
            preset_m_s2,
            thrust,
        } = *start
        {
            ap.preset_integrator(preset_m_s2);
            ap.set_current_thrust(thrust);
        }
        autopilots.push(ap);
        links.push(Link {
            system_id,
            decoder,
            uplink: VecDeque::new(),
            cut: false,
            uplink_cut: false,
            loss: cfg.faults.packet_loss.get(i).copied().unwrap_or(0.0),
        });
    }
    (autopilots, links)
}

/// Step 8: the motion-capture source, tracking robot i as the component equal to its system id
/// and the payload as `mocap.payload_component_id`.
fn build_mocap(lab: &Config, cfg: &SimConfig, links: &[Link], payload: bool) -> MocapSource {
    let mut components: Vec<u8> = links.iter().map(|l| l.system_id).collect();
    if payload {
        components.push(lab.mocap.payload_component_id);
    }
    MocapSource::new(
        lab.mocap.system_id,
        &components,
        lab.mocap.rate_hz,
        cfg.mocap.latency_s,
        cfg.mocap.noise_position_m,
        cfg.mocap.noise_attitude_rad,
    )
    .with_dropouts(Dropouts {
        rate_hz: cfg.mocap.dropout_rate_hz,
        duration_s: cfg.mocap.dropout_s,
    })
}

/// Step 9: the scheduled link cuts and restorations, last first.
fn schedule_link_cuts(cfg: &SimConfig) -> Vec<CutEvent> {
    let mut events = Vec::new();
    for c in &cfg.faults.link_cuts {
        events.push(CutEvent {
            at_s: c.at_s,
            vehicle: c.vehicle,
            cut: true,
        });
        if let Some(u) = c.until_s {
            events.push(CutEvent {
                at_s: u,
                vehicle: c.vehicle,
                cut: false,
            });
        }
    }
    events.sort_by(|a, b| b.at_s.total_cmp(&a.at_s));
    events
}

/// Vehicle i's MAVLink (system id, component id): `lab.network.vehicles[i]`'s, or (i + 1, 1)
/// for vehicles beyond that list.
fn vehicle_identity(lab: &Config, i: usize) -> (u8, u8) {
    match lab.network.vehicles.get(i) {
        Some(v) => (v.system_id, v.component_id),
        None => ((i + 1).min(254) as u8, 1),
    }
}
