//! The physical world: quadrotors, cables, payload, floor, wind, pulses, one fixed step.
//!
//! Pure and deterministic: the noise processes live in the simulator, which writes their current
//! values (wind velocity, thrust noise) into the world before each step. The integrator is
//! semi-implicit (symplectic) Euler at `physics.rate_hz` (1 kHz by default). Its stability for
//! the stiff cables is checked when the configuration is validated
//! ([`crate::config::SimConfig::validate_against`]): the highest natural frequency of the cable
//! network is bounded by the trace of its mass-normalized stiffness matrix,
//! `omega^2 <= k sum_i (1/m_vehicle + 1/m_payload + max_u (r_i x u)^T J^-1 (r_i x u))`
//! (about 456000 rad^2/s^2, i.e. 675 rad/s, for the paper's payload with 4000 N/m cables), and
//! the step is stable while `omega^2 dt (dt + 2 c/k) < 4`; the default 1 kHz / 4000 N/m /
//! 4 N s/m gives 1.37, and anything above 2 is rejected. The floor contact uses half the cable
//! stiffness, so the same bound covers it.

pub mod cable;
pub mod payload;
pub mod quadrotor;
pub mod rigid;

pub use cable::Cable;
pub use payload::PayloadModel;
pub use quadrotor::{Inputs, QuadModel, Quadrotor, inverse_thrust_curve, thrust_curve, wrap_angle};
pub use rigid::RigidBody;

use nalgebra::Vector3;
use skyhook_core::config::GRAVITY_M_S2;

/// The payload's model and state.
#[derive(Debug, Clone, PartialEq)]
pub struct PayloadBody {
    /// Mass properties and geometry.
    pub model: PayloadModel,
    /// Rigid-body state; the reference point is the centre of mass, the frame is B.
    pub body: RigidBody,
    /// Total normal force of the floor in the last step (N).
    pub floor_force_n: f64,
}

impl PayloadBody {
    /// World positions of the attachment points P1, P2, P3 (m).
    pub fn attachments_world(&self) -> [Vector3<f64>; 3] {
        self.model
            .attachments_from_com_m
            .map(|r| self.body.point_world(&r))
    }
}

/// Mechanical constants of the world around the bodies.
#[derive(Debug, Clone, PartialEq)]
pub struct WorldParams {
    /// Gravity (m/s^2).
    pub gravity_m_s2: f64,
    /// Height of the floor (m).
    pub floor_z_m: f64,
    /// Linear drag of a vehicle (N s/m).
    pub vehicle_drag_n_s_m: f64,
    /// Linear drag of the payload (N s/m).
    pub payload_drag_n_s_m: f64,
    /// Rotational drag of the payload (N m s/rad).
    pub payload_angular_drag_n_m_s: f64,
    /// Floor stiffness under a vehicle or a payload corner (N/m).
    pub floor_stiffness_n_m: f64,
    /// Floor damping under a payload corner (N s/m).
    pub payload_floor_damping_n_s_m: f64,
    /// Floor damping under a vehicle (N s/m).
    pub vehicle_floor_damping_n_s_m: f64,
    /// Coefficient of friction on the floor.
    pub floor_friction: f64,
    /// Viscous slip coefficient of a vehicle on the floor (N s/m), capped by friction.
    pub vehicle_slip_n_s_m: f64,
    /// Viscous slip coefficient of a payload corner on the floor (N s/m), capped by friction.
    pub payload_slip_n_s_m: f64,
    /// Stiffness of a vehicle's legs against tilting on the floor (N m/rad).
    pub leg_stiffness_n_m_rad: f64,
    /// Damping of a vehicle's legs on the floor (N m s/rad).
    pub leg_damping_n_m_s: f64,
}

impl WorldParams {
    /// The world of a validated configuration: drag from `physics`, the floor at `floor_z_m`
    /// with half the cable stiffness, a vehicle's floor contact damped at half critical.
    pub fn new(
        physics: &crate::config::PhysicsConfig,
        floor_z_m: f64,
        vehicle_mass_kg: f64,
    ) -> Self {
        let k = 0.5 * physics.cable_stiffness_n_m;
        WorldParams {
            gravity_m_s2: GRAVITY_M_S2,
            floor_z_m,
            vehicle_drag_n_s_m: physics.vehicle_drag_n_s_m,
            payload_drag_n_s_m: physics.payload_drag_n_s_m,
            payload_angular_drag_n_m_s: physics.payload_angular_drag_n_m_s,
            floor_stiffness_n_m: k,
            payload_floor_damping_n_s_m: physics.cable_damping_n_s_m,
            vehicle_floor_damping_n_s_m: (k * vehicle_mass_kg).sqrt(),
            floor_friction: 0.8,
            vehicle_slip_n_s_m: 20.0 * vehicle_mass_kg,
            payload_slip_n_s_m: 2.0,
            leg_stiffness_n_m_rad: 0.5,
            leg_damping_n_m_s: 0.05,
        }
    }
}

/// A force pulse on the payload.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pulse {
    /// Start (s of world time).
    pub start_s: f64,
    /// End (s).
    pub end_s: f64,
    /// Force in the world frame (N).
    pub force_n: Vector3<f64>,
    /// Point of application relative to the centre of mass, in B (m).
    pub offset_body_m: Vector3<f64>,
}

/// The result of a settling phase.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SettleReport {
    /// Simulated time it took (s).
    pub time_s: f64,
    /// Whether the payload came to rest before the timeout.
    pub converged: bool,
    /// Payload speed at the end (m/s).
    pub speed_m_s: f64,
    /// Payload angular speed at the end (rad/s).
    pub angular_speed_rad_s: f64,
}

/// Payload speed under which it counts as at rest during settling (m/s).
pub const SETTLE_SPEED_M_S: f64 = 1e-6;
/// Payload angular speed under which it counts as at rest during settling (rad/s).
pub const SETTLE_ANGULAR_SPEED_RAD_S: f64 = 1e-5;
/// How long the payload must stay at rest to end the settling phase (s).
pub const SETTLE_HOLD_S: f64 = 0.5;

/// Everything that moves, and one fixed step.
#[derive(Debug, Clone)]
pub struct World {
    /// The vehicles, in vehicle order.
    pub vehicles: Vec<Quadrotor>,
    /// The payload, if any.
    pub payload: Option<PayloadBody>,
    /// The cables (vehicle i to attachment i).
    pub cables: Vec<Cable>,
    /// Mechanical constants.
    pub params: WorldParams,
    /// Wind velocity (world, m/s), written by the simulator's wind process.
    pub wind_m_s: Vector3<f64>,
    /// Extra payload damping (linear N s/m, angular N m s/rad) during settling.
    pub payload_extra_damping: Option<(f64, f64)>,
    pulses: Vec<Pulse>,
    tensions_n: Vec<f64>,
    vehicle_forces: Vec<Vector3<f64>>,
    dt_s: f64,
    steps: u64,
    time_offset_s: f64,
}

impl World {
    /// A world stepping at `dt_s` (s).
    pub fn new(
        vehicles: Vec<Quadrotor>,
        payload: Option<PayloadBody>,
        cables: Vec<Cable>,
        params: WorldParams,
        dt_s: f64,
    ) -> World {
        let n = vehicles.len();
        let c = cables.len();
        World {
            vehicles,
            payload,
            cables,
            params,
            wind_m_s: Vector3::zeros(),
            payload_extra_damping: None,
            pulses: Vec::new(),
            tensions_n: vec![0.0; c],
            vehicle_forces: vec![Vector3::zeros(); n],
            dt_s,
            steps: 0,
            time_offset_s: 0.0,
        }
    }

    /// The step (s).
    pub fn dt_s(&self) -> f64 {
        self.dt_s
    }

    /// World time (s): steps times the step, from the last clock reset.
    pub fn time_s(&self) -> f64 {
        self.steps as f64 * self.dt_s - self.time_offset_s
    }

    /// Restarts the clock at 0 (after the settling phase).
    pub fn reset_clock(&mut self) {
        self.time_offset_s = self.steps as f64 * self.dt_s;
    }

    /// Cable tensions of the last step (N), in cable order.
    pub fn tensions_n(&self) -> &[f64] {
        &self.tensions_n
    }

    /// Schedules a force pulse on the payload.
    pub fn add_pulse(&mut self, pulse: Pulse) {
        self.pulses.push(pulse);
    }

    /// The cable force each vehicle feels (world, N) at the current state.
    pub fn cable_forces_on_vehicles(&self) -> Vec<Vector3<f64>> {
        let mut f = vec![Vector3::zeros(); self.vehicles.len()];
        if let Some(p) = &self.payload {
            for c in &self.cables {
                let r = p.model.attachments_from_com_m[c.attachment];
                let v = &self.vehicles[c.vehicle].body;
                let (t, u) = c.tension(
                    &v.position_m,
                    &v.velocity_m_s,
                    &p.body.point_world(&r),
                    &p.body.point_velocity(&r),
                );
                if let Some(u) = u {
                    f[c.vehicle] -= u * t;
                }
            }
        }
        f
    }

    /// One step of `dt_s`.
    pub fn step(&mut self) {
        let dt = self.dt_s;
        let now = self.time_s();
        let p = &self.params;
        let g = Vector3::new(0.0, 0.0, -p.gravity_m_s2);

        for (v, f) in self.vehicles.iter().zip(self.vehicle_forces.iter_mut()) {
            *f = g * v.model.mass_kg + (self.wind_m_s - v.body.velocity_m_s) * p.vehicle_drag_n_s_m;
        }

        let mut payload_force = Vector3::zeros();
        let mut payload_torque_w = Vector3::zeros();
        if let Some(pl) = &mut self.payload {
            let b = &pl.body;
            payload_force =
                g * pl.model.mass_kg + (self.wind_m_s - b.velocity_m_s) * p.payload_drag_n_s_m;
            payload_torque_w = -b.rates_world_rad_s() * p.payload_angular_drag_n_m_s;
            if let Some((lin, ang)) = self.payload_extra_damping {
                payload_force -= b.velocity_m_s * lin;
                payload_torque_w -= b.rates_world_rad_s() * ang;
            }
            for (k, c) in self.cables.iter().enumerate() {
                let r = pl.model.attachments_from_com_m[c.attachment];
                let arm = b.attitude * r;
                let v = &self.vehicles[c.vehicle].body;
                let (t, u) = c.tension(
                    &v.position_m,
                    &v.velocity_m_s,
                    &(b.position_m + arm),
                    &b.point_velocity(&r),
                );
                self.tensions_n[k] = t;
                if let Some(u) = u {
                    let f = u * t;
                    payload_force += f;
                    payload_torque_w += arm.cross(&f);
                    self.vehicle_forces[c.vehicle] -= f;
                }
            }
            // Floor under the three corners.
            let mut normal = 0.0;
            for r in &pl.model.attachments_from_com_m {
                let arm = b.attitude * r;
                let z = b.position_m.z + arm.z;
                let pen = p.floor_z_m - z;
                if pen > 0.0 {
                    let vel = b.point_velocity(r);
                    let f = floor_force(
                        pen,
                        &vel,
                        p.floor_stiffness_n_m,
                        p.payload_floor_damping_n_s_m,
                        p.payload_slip_n_s_m,
                        p.floor_friction,
                    );
                    normal += f.z;
                    payload_force += f;
                    payload_torque_w += arm.cross(&f);
                }
            }
            pl.floor_force_n = normal;
            for pulse in &self.pulses {
                if now >= pulse.start_s && now < pulse.end_s {
                    let arm = b.attitude * pulse.offset_body_m;
                    payload_force += pulse.force_n;
                    payload_torque_w += arm.cross(&pulse.force_n);
                }
            }
        }

        for (v, f) in self.vehicles.iter_mut().zip(self.vehicle_forces.iter()) {
            let (thrust, mut torque) = v.actuation();
            let mut force = f + thrust;
            let pen = p.floor_z_m - v.body.position_m.z;
            v.floor_force_n = 0.0;
            if pen > 0.0 {
                let ff = floor_force(
                    pen,
                    &v.body.velocity_m_s,
                    p.floor_stiffness_n_m,
                    p.vehicle_floor_damping_n_s_m,
                    p.vehicle_slip_n_s_m,
                    p.floor_friction,
                );
                v.floor_force_n = ff.z;
                force += ff;
                // The legs level a vehicle that rests on them.
                let share = (ff.z / (v.model.mass_kg * p.gravity_m_s2)).min(1.0);
                let (roll, pitch, _) = v.body.attitude.euler_angles();
                torque -= (Vector3::new(roll, pitch, 0.0) * p.leg_stiffness_n_m_rad
                    + v.body.rates_body_rad_s * p.leg_damping_n_m_s)
                    * share;
            }
            if v.pinned {
                v.body.velocity_m_s = Vector3::zeros();
                v.body.rates_body_rad_s = Vector3::zeros();
            } else {
                v.body.step(
                    v.model.mass_kg,
                    &v.model.inertia,
                    &v.model.inertia_inv,
                    &force,
                    &torque,
                    dt,
                );
            }
            v.advance_yaw_setpoint(dt);
        }

        if let Some(pl) = &mut self.payload {
            let torque_b = pl.body.attitude.inverse() * payload_torque_w;
            pl.body.step(
                pl.model.mass_kg,
                &pl.model.inertia_body,
                &pl.model.inertia_body_inv,
                &payload_force,
                &torque_b,
                dt,
            );
        }
        self.pulses.retain(|pulse| pulse.end_s > now);
        self.steps += 1;
    }

    /// Holds every vehicle in place and lets the payload come to rest with extra damping
    /// (linear `damping.0` N s/m, angular `damping.1` N m s/rad), for at most `timeout_s` of
    /// simulated time. The payload is at rest when its speed and angular speed stay below
    /// [`SETTLE_SPEED_M_S`] and [`SETTLE_ANGULAR_SPEED_RAD_S`] for [`SETTLE_HOLD_S`]. The
    /// vehicles stay pinned and the extra damping is removed afterwards.
    pub fn settle(&mut self, damping: (f64, f64), timeout_s: f64) -> SettleReport {
        for v in &mut self.vehicles {
            v.pinned = true;
        }
        self.payload_extra_damping = Some(damping);
        let start = self.time_s();
        let mut quiet_since: Option<f64> = None;
        let mut report = SettleReport {
            time_s: 0.0,
            converged: self.payload.is_none(),
            speed_m_s: 0.0,
            angular_speed_rad_s: 0.0,
        };
        if self.payload.is_some() {
            loop {
                self.step();
                let t = self.time_s();
                let Some(pl) = &self.payload else { break };
                let (s, w) = (pl.body.velocity_m_s.norm(), pl.body.rates_body_rad_s.norm());
                report.speed_m_s = s;
                report.angular_speed_rad_s = w;
                if s < SETTLE_SPEED_M_S && w < SETTLE_ANGULAR_SPEED_RAD_S {
                    let since = *quiet_since.get_or_insert(t);
                    if t - since >= SETTLE_HOLD_S {
                        report.converged = true;
                        break;
                    }
                } else {
                    quiet_since = None;
                }
                if t - start >= timeout_s {
                    break;
                }
            }
        }
        report.time_s = self.time_s() - start;
        self.payload_extra_damping = None;
        report
    }
}

/// Floor reaction at a contact point (world, N): a unilateral spring-damper normal force and a
/// viscous slip force capped by Coulomb friction.
fn floor_force(
    penetration_m: f64,
    velocity_m_s: &Vector3<f64>,
    stiffness: f64,
    damping: f64,
    slip: f64,
    friction: f64,
) -> Vector3<f64> {
    let normal = (stiffness * penetration_m - damping * velocity_m_s.z).max(0.0);
    let vt = Vector3::new(velocity_m_s.x, velocity_m_s.y, 0.0);
    let speed = vt.norm();
    let mut f = Vector3::new(0.0, 0.0, normal);
    if speed > 1e-12 {
        let coeff = slip.min(friction * normal / speed);
        f -= vt * coeff;
    }
    f
}
