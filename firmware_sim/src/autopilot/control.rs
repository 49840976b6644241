//! The onboard position controller and flight tasks of the modes that fly themselves, PX4 style
//! (mc_pos_control PositionControl, FlightTasks), driving the identified model.
//!
//! Position P loop to a velocity setpoint (limited), velocity PID to an acceleration setpoint
//! (the integrator learns the cable's pull, which the vehicle does not measure), plus gravity;
//! the thrust vector is that acceleration scaled by `MPC_THR_HOVER / g` (PX4's
//! `ControlMath::thrustToAttitude` with the hover thrust): a wrong hover thrust is an
//! integrator's job, as on PX4. Its direction gives roll and pitch at the estimated yaw by
//! eq. (17) (docs/DESIGN.md Sect. 9), clamped to alpha_max / beta_max with the vertical part kept.
//! Everything runs on the vehicle's estimate, never the truth.

use super::estimator::VehicleEstimate;
use crate::physics::{Inputs, QuadModel, inverse_thrust_curve, wrap_angle};
use nalgebra::{UnitQuaternion, Vector3};

/// Gains and limits of the position controller.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PositionGains {
    /// Horizontal position gain (1/s).
    pub xy_p: f64,
    /// Vertical position gain (1/s).
    pub z_p: f64,
    /// Velocity P gains (horizontal, vertical) (1/s).
    pub vel_p: (f64, f64),
    /// Velocity I gains (1/s^2).
    pub vel_i: (f64, f64),
    /// Velocity D gains (dimensionless).
    pub vel_d: (f64, f64),
    /// Horizontal speed limit (m/s).
    pub max_xy_m_s: f64,
    /// Climb limit (m/s).
    pub max_up_m_s: f64,
    /// Descent limit (m/s).
    pub max_down_m_s: f64,
    /// Integrator bound per axis (m/s^2).
    pub integrator_limit_m_s2: f64,
    /// Yaw gain (1/s).
    pub yaw_p: f64,
    /// Hover thrust (normalized, MPC_THR_HOVER).
    pub hover_thrust: f64,
    /// Minimum collective thrust of the position modes (normalized, MPC_THR_MIN).
    pub min_thrust: f64,
}

/// The horizontal part of a position setpoint.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Horizontal {
    /// Hold this position (x, y) in the local frame (m).
    Position(f64, f64),
    /// No horizontal control: level (ALTCTL and DESCEND without sticks).
    Free,
}

/// The vertical part of a position setpoint.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Vertical {
    /// Hold this height (m).
    Position(f64),
    /// Move at this vertical speed (m/s, up positive).
    Velocity(f64),
}

/// A position setpoint.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PositionSetpoint {
    /// Horizontal position or none.
    pub horizontal: Horizontal,
    /// Height or vertical speed.
    pub vertical: Vertical,
    /// Yaw (rad).
    pub yaw_rad: f64,
}

impl PositionSetpoint {
    /// Hold the estimate's position and heading.
    pub fn here(est: &VehicleEstimate) -> PositionSetpoint {
        PositionSetpoint {
            horizontal: Horizontal::Position(est.position_m.x, est.position_m.y),
            vertical: Vertical::Position(est.position_m.z),
            yaw_rad: est.euler().2,
        }
    }

    /// The vertical speed it commands at `est` with the vertical gain `z_p` (m/s, up).
    pub fn vertical_speed(&self, est: &VehicleEstimate, z_p: f64) -> f64 {
        match self.vertical {
            Vertical::Position(z) => z_p * (z - est.position_m.z),
            Vertical::Velocity(vz) => vz,
        }
    }
}

/// Roll, pitch, normalized collective thrust and yaw-rate command.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AttitudeCommand {
    /// Desired roll (rad).
    pub roll_rad: f64,
    /// Desired pitch (rad).
    pub pitch_rad: f64,
    /// Collective thrust (normalized, 0..1), before the motors' thrust model.
    pub thrust: f64,
    /// Yaw-rate command (rad/s).
    pub yaw_rate_rad_s: f64,
}

impl AttitudeCommand {
    /// Motors idle, level.
    pub const IDLE: AttitudeCommand = AttitudeCommand {
        roll_rad: 0.0,
        pitch_rad: 0.0,
        thrust: 0.0,
        yaw_rate_rad_s: 0.0,
    };

    /// The identified model's inputs: angles and yaw rate scaled by alpha_max, beta_max,
    /// gamma_inc; the thrust through PX4's thrust model compensation `THR_MDL_FAC` (the motor
    /// command `u` whose modelled thrust `k u^2 + (1 - k) u` is the collective thrust).
    pub fn inputs(&self, m: &QuadModel, thr_mdl_fac: f64) -> Inputs {
        Inputs {
            v1: self.roll_rad / m.alpha_max_rad,
            v2: self.pitch_rad / m.beta_max_rad,
            v3: self.yaw_rate_rad_s / m.gamma_inc_rad_s,
            v4: inverse_thrust_curve(thr_mdl_fac.clamp(0.0, 1.0), self.thrust),
        }
        .clamped()
    }
}

/// Eq. (17): roll and pitch that point the body z axis along `v_w` at yaw `yaw_rad`, with roll
/// and pitch clamped to `alpha_max` / `beta_max` (rad; the vertical component kept when
/// clamping), and the magnitude along the body z axis that keeps the vertical component.
pub fn attitude_from_vector(
    v_w: &Vector3<f64>,
    yaw_rad: f64,
    alpha_max_rad: f64,
    beta_max_rad: f64,
) -> (f64, f64, f64) {
    let (s, c) = yaw_rad.sin_cos();
    // V' = Rz(-yaw) V.
    let fx = c * v_w.x + s * v_w.y;
    let fy = -s * v_w.x + c * v_w.y;
    let fz = v_w.z.max(1e-6);
    let norm = (fx * fx + fy * fy + fz * fz).sqrt();
    let roll = (-fy / norm).clamp(-1.0, 1.0).asin();
    let pitch = fx.atan2(fz);
    let roll_c = roll.clamp(-alpha_max_rad, alpha_max_rad);
    let pitch_c = pitch.clamp(-beta_max_rad, beta_max_rad);
    let magnitude = if roll_c != roll || pitch_c != pitch {
        fz / (roll_c.cos() * pitch_c.cos())
    } else {
        norm
    };
    (roll_c, pitch_c, magnitude)
}

/// Eq. (17) for a force: roll, pitch and thrust (N, clamped to [0, f_max]) that point the
/// thrust along the world force `f_w` (N) at yaw `yaw_rad`.
pub fn attitude_from_force(f_w: &Vector3<f64>, yaw_rad: f64, m: &QuadModel) -> (f64, f64, f64) {
    let (roll, pitch, thrust) = attitude_from_vector(f_w, yaw_rad, m.alpha_max_rad, m.beta_max_rad);
    (roll, pitch, thrust.clamp(0.0, m.f_max_n))
}

/// The acceleration beyond gravity (m/s^2, world) a collective thrust `thrust` at `attitude`
/// stands for in the controller's map (`thrust g / MPC_THR_HOVER` along body z): what a
/// bumpless entry presets the integrator to.
pub fn accel_of_thrust(
    attitude: &UnitQuaternion<f64>,
    thrust: f64,
    hover_thrust: f64,
    gravity_m_s2: f64,
) -> Vector3<f64> {
    if thrust <= 0.0 || hover_thrust <= 0.0 {
        return Vector3::zeros();
    }
    attitude * Vector3::new(0.0, 0.0, thrust * gravity_m_s2 / hover_thrust)
        - Vector3::new(0.0, 0.0, gravity_m_s2)
}

/// PX4-like position controller with its integrator and derivative filter.
#[derive(Debug, Clone, PartialEq)]
pub struct PositionController {
    integrator_m_s2: Vector3<f64>,
    last_velocity_m_s: Option<Vector3<f64>>,
    accel_filtered_m_s2: Vector3<f64>,
}

/// Time constant of the acceleration estimate of the D term (s).
const ACCEL_FILTER_S: f64 = 0.02;

impl Default for PositionController {
    fn default() -> Self {
        Self::new()
    }
}

impl PositionController {
    /// A controller with empty integrators.
    pub fn new() -> PositionController {
        PositionController {
            integrator_m_s2: Vector3::zeros(),
            last_velocity_m_s: None,
            accel_filtered_m_s2: Vector3::zeros(),
        }
    }

    /// Presets the integrator (bumpless entry: the acceleration the vehicle was already
    /// producing beyond gravity, or a known steady load), clamped to `limit`.
    pub fn preset_integrator(&mut self, accel_m_s2: Vector3<f64>, limit: f64) {
        self.integrator_m_s2 = accel_m_s2.map(|a| a.clamp(-limit, limit));
        self.last_velocity_m_s = None;
        self.accel_filtered_m_s2 = Vector3::zeros();
    }

    /// Empties the integrators (idle on the ground).
    pub fn reset(&mut self) {
        *self = PositionController::new();
    }

    /// The velocity setpoint of `sp` at `est` (m/s, limited).
    fn velocity_setpoint(
        sp: &PositionSetpoint,
        est: &VehicleEstimate,
        g: &PositionGains,
    ) -> Vector3<f64> {
        let p = est.position_m;
        let mut vel_sp = match sp.horizontal {
            Horizontal::Position(x, y) => Vector3::new(g.xy_p * (x - p.x), g.xy_p * (y - p.y), 0.0),
            Horizontal::Free => Vector3::zeros(),
        };
        let xy = vel_sp.xy().norm();
        if xy > g.max_xy_m_s {
            vel_sp.x *= g.max_xy_m_s / xy;
            vel_sp.y *= g.max_xy_m_s / xy;
        }
        vel_sp.z = sp
            .vertical_speed(est, g.z_p)
            .clamp(-g.max_down_m_s, g.max_up_m_s);
        vel_sp
    }

    /// One update of `dt_s`: the attitude and collective thrust for `sp` at `est`, with the
    /// model's tilt limits.
    pub fn update(
        &mut self,
        sp: &PositionSetpoint,
        est: &VehicleEstimate,
        gains: &PositionGains,
        model: &QuadModel,
        gravity_m_s2: f64,
        dt_s: f64,
    ) -> AttitudeCommand {
        let v = est.velocity_m_s;
        let vel_sp = Self::velocity_setpoint(sp, est, gains);
        // Derivative on the measured acceleration (filtered velocity difference), as PX4.
        if let Some(last) = self.last_velocity_m_s {
            let raw = (v - last) / dt_s;
            let a = dt_s / (ACCEL_FILTER_S + dt_s);
            self.accel_filtered_m_s2 += (raw - self.accel_filtered_m_s2) * a;
        }
        self.last_velocity_m_s = Some(v);

        let free_xy = matches!(sp.horizontal, Horizontal::Free);
        let mut err = vel_sp - v;
        if free_xy {
            err.x = 0.0;
            err.y = 0.0;
            self.integrator_m_s2.x = 0.0;
            self.integrator_m_s2.y = 0.0;
        }
        let kp = Vector3::new(gains.vel_p.0, gains.vel_p.0, gains.vel_p.1);
        let ki = Vector3::new(gains.vel_i.0, gains.vel_i.0, gains.vel_i.1);
        let kd = Vector3::new(gains.vel_d.0, gains.vel_d.0, gains.vel_d.1);
        let lim = gains.integrator_limit_m_s2;
        self.integrator_m_s2 =
            (self.integrator_m_s2 + ki.component_mul(&err) * dt_s).map(|x| x.clamp(-lim, lim));
        let mut acc_sp = kp.component_mul(&err) + self.integrator_m_s2
            - kd.component_mul(&self.accel_filtered_m_s2);
        if free_xy {
            acc_sp.x = 0.0;
            acc_sp.y = 0.0;
        }
        let mut total = acc_sp + Vector3::new(0.0, 0.0, gravity_m_s2);
        // Never point the thrust down (PX4 keeps MPC_THR_MIN of collective thrust).
        let min_total = gains.min_thrust * gravity_m_s2 / gains.hover_thrust.max(1e-3);
        total.z = total.z.max(min_total);
        let (_, _, yaw) = est.euler();
        let (roll, pitch, magnitude) =
            attitude_from_vector(&total, yaw, model.alpha_max_rad, model.beta_max_rad);
        AttitudeCommand {
            roll_rad: roll,
            pitch_rad: pitch,
            thrust: (magnitude * gains.hover_thrust / gravity_m_s2).clamp(0.0, 1.0),
            yaw_rate_rad_s: gains.yaw_p * wrap_angle(sp.yaw_rad - yaw),
        }
    }
}

/// The phase of a Return.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ReturnPhase {
    /// Climbing to the return altitude above where the Return started.
    Climb,
    /// Flying to above home at the return altitude.
    Cruise,
    /// Landing at home.
    Land,
}

/// What the vehicle flies in its current mode.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Task {
    /// Motors at idle (disarmed, landed, not taken off, or touching down).
    Idle,
    /// Motors stopped for good (TERMINATION).
    Off,
    /// Hold a position (HOLD, POSCTL without sticks, the end of TAKEOFF).
    Hold(PositionSetpoint),
    /// Hold a height, level (ALTCTL without sticks).
    Altitude(PositionSetpoint),
    /// Level at hover thrust (STABILIZED, MANUAL, ACRO without sticks).
    Level {
        /// Yaw held (rad).
        yaw_rad: f64,
    },
    /// Climb to a height above home, holding x, y (AUTO.TAKEOFF).
    Takeoff(PositionSetpoint),
    /// Descend at MPC_LAND_SPEED holding x, y (AUTO.LAND).
    Land(PositionSetpoint),
    /// Level descent on the height estimate alone (DESCEND).
    Descend(PositionSetpoint),
    /// Return home (AUTO.RTL).
    Return {
        /// Phase.
        phase: ReturnPhase,
        /// Home (m, local frame).
        home_m: Vector3<f64>,
        /// Return height (m).
        z_m: f64,
        /// Yaw held (rad).
        yaw_rad: f64,
    },
    /// The offboard setpoint; for body rates, the integrated attitude (roll, pitch) target.
    Offboard {
        /// Attitude target of a body-rate setpoint (rad), from the attitude at entry.
        rate_target: Option<(f64, f64)>,
    },
}

impl Task {
    /// The vertical speed of a commanded descent, if the task commands one (m/s, up
    /// positive), for the land detector.
    pub fn commanded_vertical_speed(&self, est: &VehicleEstimate, z_p: f64) -> Option<f64> {
        match self {
            Task::Hold(sp)
            | Task::Altitude(sp)
            | Task::Takeoff(sp)
            | Task::Land(sp)
            | Task::Descend(sp) => Some(sp.vertical_speed(est, z_p)),
            Task::Return { phase, z_m, .. } => Some(match phase {
                ReturnPhase::Climb | ReturnPhase::Cruise => z_p * (z_m - est.position_m.z),
                ReturnPhase::Land => f64::NEG_INFINITY,
            }),
            Task::Idle | Task::Off | Task::Level { .. } | Task::Offboard { .. } => None,
        }
    }

    /// The task wants to leave the ground (PX4's takeoff trigger: a setpoint 0.2 m above).
    pub fn wants_takeoff(&self, est: &VehicleEstimate, z_p: f64) -> bool {
        match self {
            Task::Takeoff(_) => true,
            Task::Return {
                phase: ReturnPhase::Climb,
                ..
            } => true,
            _ => self
                .commanded_vertical_speed(est, z_p)
                .is_some_and(|vz| vz > 0.2 * z_p),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use skyhook_core::config::VehicleConfig;

    #[test]
    fn attitude_from_force_points_the_thrust_along_the_force() {
        let m = QuadModel::from_config(&VehicleConfig::default());
        for (f, yaw) in [
            (Vector3::new(0.5, -0.3, 5.0), 0.0),
            (Vector3::new(-0.4, 0.8, 6.0), 1.2),
            (Vector3::new(0.0, 0.0, 4.9), -2.0),
        ] {
            let (roll, pitch, thrust) = attitude_from_force(&f, yaw, &m);
            let r = UnitQuaternion::from_euler_angles(roll, pitch, yaw);
            let produced = r * Vector3::new(0.0, 0.0, thrust);
            assert!((produced - f).norm() < 1e-9, "{produced} vs {f}");
        }
        // Clamped: the tilt saturates and the vertical component is kept.
        let f = Vector3::new(20.0, 0.0, 5.0);
        let (roll, pitch, thrust) = attitude_from_force(&f, 0.0, &m);
        assert_eq!(roll, 0.0);
        assert_eq!(pitch, m.beta_max_rad);
        let produced =
            UnitQuaternion::from_euler_angles(roll, pitch, 0.0) * Vector3::new(0.0, 0.0, thrust);
        assert!((produced.z - 5.0).abs() < 1e-9);
    }

    #[test]
    fn the_thrust_is_scaled_by_the_hover_thrust_not_by_f_max() {
        let m = QuadModel::from_config(&VehicleConfig::default());
        let g = 9.80665;
        let gains = PositionGains {
            xy_p: 1.0,
            z_p: 1.0,
            vel_p: (1.0, 1.0),
            vel_i: (0.0, 0.0),
            vel_d: (0.0, 0.0),
            max_xy_m_s: 1.0,
            max_up_m_s: 1.0,
            max_down_m_s: 1.0,
            integrator_limit_m_s2: 5.0,
            yaw_p: 0.8,
            hover_thrust: 0.6,
            min_thrust: 0.08,
        };
        let body = crate::physics::RigidBody::at_rest(
            Vector3::new(0.0, 0.0, 1.0),
            UnitQuaternion::identity(),
        );
        let est = VehicleEstimate::at_rest(&body, true);
        let mut c = PositionController::new();
        let cmd = c.update(&PositionSetpoint::here(&est), &est, &gains, &m, g, 0.004);
        assert!(
            (cmd.thrust - 0.6).abs() < 1e-9,
            "at rest on target: MPC_THR_HOVER"
        );
        // The integrator preset from a thrust reproduces that thrust.
        let a = accel_of_thrust(&est.attitude, 0.7, 0.6, g);
        c.preset_integrator(a, 5.0);
        let cmd = c.update(&PositionSetpoint::here(&est), &est, &gains, &m, g, 0.004);
        assert!((cmd.thrust - 0.7).abs() < 1e-9, "{}", cmd.thrust);
        // THR_MDL_FAC compensation: a factor-k motor command for the collective thrust.
        let u = cmd.inputs(&m, 0.3).v4;
        assert!((0.3 * u * u + 0.7 * u - 0.7).abs() < 1e-9);
    }
}
