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
//! t (decoded and handed to the autopilot), the autopilot tick when due (inputs, telemetry),
//! motion capture, noise processes, the physics step, collection of outgoing datagrams.

use crate::autopilot::{AttitudeCommand, Autopilot, VehicleEstimate, attitude_from_force};
use crate::config::SimConfig;
use crate::mocap::MocapSource;
use crate::noise::GaussMarkov;
use crate::physics::{
    Cable, PayloadBody, PayloadModel, Pulse, QuadModel, Quadrotor, RigidBody, SettleReport, World,
    WorldParams,
};
use crate::scenario::{Scenario, Start, initial_payload_pose};
use nalgebra::{UnitQuaternion, Vector3};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use skyhook_core::config::{Config, ConfigError};
use skyhook_core::link::px4::Px4Mode;
use skyhook_core::link::{
    DecodeError, DecodeStats, Decoder, Frame, SigningKeyFileError, link_codec, signing_options,
};
use std::collections::VecDeque;

/// Why a simulator could not be built.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    /// A configuration field is invalid.
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// The scenario is not physically possible.
    #[error("scenario `{field}`: {reason}")]
    Scenario {
        /// What is wrong, e.g. `robots[1]`.
        field: String,
        /// Why.
        reason: String,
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
    cut: bool,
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
    cut_events: Vec<CutEvent>,
    rng: ChaCha8Rng,
    wind: [GaussMarkov; 2],
    thrust_noise: Vec<GaussMarkov>,
    outbound: Vec<Outbound>,
    target_s: f64,
    next_autopilot_s: f64,
    autopilot_period_s: f64,
    settle: SettleReport,
    frames: Vec<Frame>,
    errors: Vec<DecodeError>,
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
        lab.validate()?;
        cfg.validate()?;
        let n = scenario.robots_m.len();
        if n == 0 || n > 254 {
            return Err(SimError::Scenario {
                field: "robots".into(),
                reason: format!("1 to 254 vehicles, got {n}"),
            });
        }
        cfg.validate_against(lab, n)?;
        let ws = &lab.workspace;
        for (i, q) in scenario.robots_m.iter().enumerate() {
            let p = [q.x, q.y, q.z];
            if p.iter().any(|v| !v.is_finite()) || !ws.contains(p) {
                return Err(SimError::Scenario {
                    field: format!("robots[{i}]"),
                    reason: format!(
                        "({:.3}, {:.3}, {:.3}) is outside the workspace {:?} .. {:?}",
                        q.x, q.y, q.z, ws.min_m, ws.max_m
                    ),
                });
            }
        }
        if !scenario.yaw_rad.is_finite() {
            return Err(SimError::Scenario {
                field: "yaw".into(),
                reason: "must be finite".into(),
            });
        }
        match scenario.start {
            Start::Hover => {}
        }

        let dt = cfg.dt_s();
        let floor = ws.min_m[2];
        let model = QuadModel::from_config(&lab.vehicle);
        let yaw = UnitQuaternion::from_euler_angles(0.0, 0.0, scenario.yaw_rad);
        let vehicles: Vec<Quadrotor> = scenario
            .robots_m
            .iter()
            .map(|q| Quadrotor::new(model.clone(), RigidBody::at_rest(*q, yaw)))
            .collect();
        let payload_model = PayloadModel::from_config(&lab.payload);
        // One cable per vehicle up to the payload's three attachment points (the count the
        // configuration was validated for).
        let cables_n = n.min(3);
        let (payload, cables) = if scenario.payload {
            let body = initial_payload_pose(&payload_model, &scenario.robots_m[..cables_n])
                .map_err(|i| SimError::Scenario {
                    field: format!("robots[{i}]"),
                    reason: format!(
                        "too far from its attachment point for a {} m cable",
                        payload_model.cable_lengths_m[i]
                    ),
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
            (
                Some(PayloadBody {
                    model: payload_model.clone(),
                    body,
                    floor_force_n: 0.0,
                }),
                cables,
            )
        } else {
            (None, Vec::new())
        };
        let params = WorldParams::new(&cfg.physics, floor, lab.vehicle.mass_kg);
        let mut world = World::new(vehicles, payload, cables, params, dt);

        // Settle the payload under pinned vehicles.
        let mean_l = payload_model.cable_lengths_m.iter().sum::<f64>() / 3.0;
        let omega_ref = (world.params.gravity_m_s2 / mean_l).sqrt();
        let j_max = payload_model.inertia_body.symmetric_eigenvalues().max();
        let damping = (
            2.0 * payload_model.mass_kg * omega_ref,
            2.0 * j_max * omega_ref,
        );
        let settle = world.settle(damping, cfg.physics.settle_timeout_s);
        if !settle.converged {
            return Err(SimError::NotSettled {
                time_s: settle.time_s,
                speed_m_s: settle.speed_m_s,
                angular_speed_rad_s: settle.angular_speed_rad_s,
            });
        }

        // Hover that carries each cable's pull.
        let cable_forces = world.cable_forces_on_vehicles();
        let g = world.params.gravity_m_s2;
        let mut presets = Vec::with_capacity(n);
        for (v, fc) in world.vehicles.iter_mut().zip(&cable_forces) {
            let m = &v.model;
            let (f, preset) = if scenario.preset_hover {
                (Vector3::new(0.0, 0.0, m.mass_kg * g) - fc, -fc / m.mass_kg)
            } else {
                (Vector3::new(0.0, 0.0, m.mass_kg * g), Vector3::zeros())
            };
            let (roll, pitch, thrust) = attitude_from_force(&f, scenario.yaw_rad, m);
            v.body.attitude = UnitQuaternion::from_euler_angles(roll, pitch, scenario.yaw_rad);
            v.yaw_setpoint_rad = scenario.yaw_rad;
            v.motors_on = true;
            v.set_inputs(
                AttitudeCommand {
                    roll_rad: roll,
                    pitch_rad: pitch,
                    thrust_n: thrust,
                    yaw_rate_rad_s: 0.0,
                }
                .inputs(m),
            );
            v.pinned = false;
            presets.push(preset);
        }
        world.reset_clock();
        for d in &cfg.disturbances {
            let offset = match d.point_m {
                Some([x, y]) => Vector3::new(x, y, 0.0) - payload_model.com_body_m,
                None => Vector3::zeros(),
            };
            world.add_pulse(Pulse {
                start_s: d.at_s,
                end_s: d.at_s + d.duration_s,
                force_n: Vector3::from(d.force_n),
                offset_body_m: offset,
            });
        }

        let signing = signing_options(lab)?;
        let mut autopilots = Vec::with_capacity(n);
        let mut links = Vec::with_capacity(n);
        for (i, preset) in presets.into_iter().enumerate() {
            let (system_id, component_id) = vehicle_identity(lab, i);
            let (encoder, decoder) = link_codec(system_id, component_id, signing.as_ref(), i as u8);
            let est = estimate(&world, i);
            let mut ap = Autopilot::new(i, encoder, lab, cfg, cables_n, &est, true, Px4Mode::Hold);
            ap.preset_integrator(preset);
            autopilots.push(ap);
            links.push(Link {
                system_id,
                decoder,
                uplink: VecDeque::new(),
                cut: false,
                loss: cfg.faults.packet_loss.get(i).copied().unwrap_or(0.0),
            });
        }
        // The ground station tracks robot i as the component equal to its system id.
        let mut components: Vec<u8> = links.iter().map(|l| l.system_id).collect();
        if world.payload.is_some() {
            components.push(lab.mocap.payload_component_id);
        }
        let mocap = MocapSource::new(
            lab.mocap.system_id,
            &components,
            lab.mocap.rate_hz,
            cfg.mocap.latency_s,
            cfg.mocap.noise_position_m,
            cfg.mocap.noise_attitude_rad,
        );
        let mut cut_events = Vec::new();
        for c in &cfg.faults.link_cuts {
            cut_events.push(CutEvent {
                at_s: c.at_s,
                vehicle: c.vehicle,
                cut: true,
            });
            if let Some(u) = c.until_s {
                cut_events.push(CutEvent {
                    at_s: u,
                    vehicle: c.vehicle,
                    cut: false,
                });
            }
        }
        cut_events.sort_by(|a, b| b.at_s.total_cmp(&a.at_s));
        let tn = &cfg.thrust_noise;
        let w = &cfg.wind;
        Ok(Sim {
            cfg: cfg.clone(),
            world,
            autopilots,
            links,
            mocap,
            cut_events,
            rng: ChaCha8Rng::seed_from_u64(cfg.seed),
            wind: [
                GaussMarkov::new(w.gust_sigma_m_s, w.gust_time_constant_s),
                GaussMarkov::new(w.gust_sigma_m_s, w.gust_time_constant_s),
            ],
            thrust_noise: vec![GaussMarkov::new(tn.sigma_n, tn.time_constant_s); n],
            outbound: Vec::new(),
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
        if link.cut {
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
        while let Some(e) = self.cut_events.last() {
            if e.at_s > t + 1e-12 {
                break;
            }
            let e = *e;
            self.cut_events.pop();
            self.set_link_cut(e.vehicle, e.cut);
        }
        self.deliver(t);
        if t + 1e-9 >= self.next_autopilot_s {
            self.next_autopilot_s += self.autopilot_period_s;
            for i in 0..self.autopilots.len() {
                let est = estimate(&self.world, i);
                let ap = &mut self.autopilots[i];
                let inputs = ap.update(t, self.autopilot_period_s, &est);
                let v = &mut self.world.vehicles[i];
                if let Some(m) = ap.take_model_change() {
                    v.model = m;
                }
                v.motors_on = ap.armed();
                v.set_inputs(inputs);
                ap.poll_telemetry(t, &est);
            }
        }
        if self.mocap.due(t) {
            let mut bodies: Vec<RigidBody> = self.world.vehicles.iter().map(|v| v.body).collect();
            if let Some(p) = &self.world.payload {
                bodies.push(p.body);
            }
            self.mocap.capture(t, &bodies, &mut self.rng);
        }
        let outbound = &mut self.outbound;
        self.mocap.release(t, |bytes| {
            outbound.push(Outbound {
                to: Destination::Mocap,
                bytes,
            })
        });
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
        self.world.step();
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
                let est = estimate(&self.world, i);
                let ap = &mut self.autopilots[i];
                for e in &self.errors {
                    ap.handle_decode_error(e);
                }
                for f in &self.frames {
                    ap.handle_frame(t, f, &est);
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

/// Vehicle i's MAVLink (system id, component id): `lab.network.vehicles[i]`'s, or (i + 1, 1)
/// for vehicles beyond that list.
fn vehicle_identity(lab: &Config, i: usize) -> (u8, u8) {
    match lab.network.vehicles.get(i) {
        Some(v) => (v.system_id, v.component_id),
        None => ((i + 1).min(254) as u8, 1),
    }
}

/// What vehicle i's autopilot knows: its true state.
fn estimate(world: &World, i: usize) -> VehicleEstimate {
    let v = &world.vehicles[i];
    VehicleEstimate {
        position_m: v.body.position_m,
        velocity_m_s: v.body.velocity_m_s,
        attitude: v.body.attitude,
        rates_body_rad_s: v.body.rates_body_rad_s,
        on_floor: v.floor_force_n > 0.0,
    }
}
