//! The onboard position controller of HOLD and LAND, PX4 style, driving the identified model.
//!
//! Position P loop to a velocity setpoint (limited), velocity PID to an acceleration setpoint
//! (the integrator learns the cable's pull, which the vehicle does not measure), plus gravity,
//! to a world force `F = m (a_sp + g e3)`; then eq. (17) to roll, pitch and thrust (docs/DESIGN.md
//! Sect. 9): rotate F by -yaw, `roll = asin(-F'_y / |F|)`, `pitch = atan2(F'_x, F'_z)`, clamped to
//! alpha_max / beta_max with the vertical thrust kept, and finally the normalized inputs `v`.

use crate::physics::{Inputs, QuadModel, wrap_angle};
use nalgebra::{UnitQuaternion, Vector3};

/// What the vehicle knows about itself (a perfect onboard estimator: the true state).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VehicleEstimate {
    /// Position in the world frame (m).
    pub position_m: Vector3<f64>,
    /// Velocity in the world frame (m/s).
    pub velocity_m_s: Vector3<f64>,
    /// Attitude, world from FLU body.
    pub attitude: UnitQuaternion<f64>,
    /// Body rates, FLU (rad/s).
    pub rates_body_rad_s: Vector3<f64>,
    /// The floor carries weight (contact force > 0).
    pub on_floor: bool,
}

impl VehicleEstimate {
    /// Z-Y-X Euler angles (roll, pitch, yaw) (rad).
    pub fn euler(&self) -> (f64, f64, f64) {
        self.attitude.euler_angles()
    }
}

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
}

/// The vertical part of a position setpoint.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Vertical {
    /// Hold this height (m).
    Position(f64),
    /// Move at this vertical speed (m/s, up positive).
    Velocity(f64),
}

/// A HOLD or LAND setpoint.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PositionSetpoint {
    /// Horizontal position (x, y) in the world frame (m).
    pub xy_m: (f64, f64),
    /// Height or vertical speed.
    pub vertical: Vertical,
    /// Yaw (rad).
    pub yaw_rad: f64,
}

/// Roll, pitch, thrust and yaw-rate command of the identified model.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AttitudeCommand {
    /// Desired roll (rad).
    pub roll_rad: f64,
    /// Desired pitch (rad).
    pub pitch_rad: f64,
    /// Thrust along body z (N).
    pub thrust_n: f64,
    /// Yaw-rate command (rad/s).
    pub yaw_rate_rad_s: f64,
}

impl AttitudeCommand {
    /// The normalized inputs of the model, clamped.
    pub fn inputs(&self, m: &QuadModel) -> Inputs {
        Inputs {
            v1: self.roll_rad / m.alpha_max_rad,
            v2: self.pitch_rad / m.beta_max_rad,
            v3: self.yaw_rate_rad_s / m.gamma_inc_rad_s,
            v4: self.thrust_n / m.f_max_n,
        }
        .clamped()
    }
}

/// Eq. (17): roll, pitch and thrust that point the thrust along the world force `f_w` (N) at
/// yaw `yaw_rad`, with roll and pitch clamped to the model's alpha_max / beta_max (the vertical
/// component kept when clamping) and thrust to [0, f_max].
pub fn attitude_from_force(f_w: &Vector3<f64>, yaw_rad: f64, m: &QuadModel) -> (f64, f64, f64) {
    let (s, c) = yaw_rad.sin_cos();
    // F' = Rz(-yaw) F.
    let fx = c * f_w.x + s * f_w.y;
    let fy = -s * f_w.x + c * f_w.y;
    let fz = f_w.z.max(1e-6);
    let norm = (fx * fx + fy * fy + fz * fz).sqrt();
    let roll = (-fy / norm).clamp(-1.0, 1.0).asin();
    let pitch = fx.atan2(fz);
    let roll_c = roll.clamp(-m.alpha_max_rad, m.alpha_max_rad);
    let pitch_c = pitch.clamp(-m.beta_max_rad, m.beta_max_rad);
    let thrust = if roll_c != roll || pitch_c != pitch {
        fz / (roll_c.cos() * pitch_c.cos())
    } else {
        norm
    };
    (roll_c, pitch_c, thrust.clamp(0.0, m.f_max_n))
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

    /// One update of `dt_s`.
    pub fn update(
        &mut self,
        sp: &PositionSetpoint,
        est: &VehicleEstimate,
        gains: &PositionGains,
        model: &QuadModel,
        gravity_m_s2: f64,
        dt_s: f64,
    ) -> AttitudeCommand {
        let p = est.position_m;
        let v = est.velocity_m_s;
        let mut vel_sp = Vector3::new(
            gains.xy_p * (sp.xy_m.0 - p.x),
            gains.xy_p * (sp.xy_m.1 - p.y),
            0.0,
        );
        let xy = (vel_sp.x * vel_sp.x + vel_sp.y * vel_sp.y).sqrt();
        if xy > gains.max_xy_m_s {
            vel_sp.x *= gains.max_xy_m_s / xy;
            vel_sp.y *= gains.max_xy_m_s / xy;
        }
        vel_sp.z = match sp.vertical {
            Vertical::Position(z) => gains.z_p * (z - p.z),
            Vertical::Velocity(vz) => vz,
        }
        .clamp(-gains.max_down_m_s, gains.max_up_m_s);

        // Derivative on the measured acceleration (filtered velocity difference), as PX4.
        if let Some(last) = self.last_velocity_m_s {
            let raw = (v - last) / dt_s;
            let a = dt_s / (ACCEL_FILTER_S + dt_s);
            self.accel_filtered_m_s2 += (raw - self.accel_filtered_m_s2) * a;
        }
        self.last_velocity_m_s = Some(v);

        let err = vel_sp - v;
        let kp = Vector3::new(gains.vel_p.0, gains.vel_p.0, gains.vel_p.1);
        let ki = Vector3::new(gains.vel_i.0, gains.vel_i.0, gains.vel_i.1);
        let kd = Vector3::new(gains.vel_d.0, gains.vel_d.0, gains.vel_d.1);
        let lim = gains.integrator_limit_m_s2;
        self.integrator_m_s2 =
            (self.integrator_m_s2 + ki.component_mul(&err) * dt_s).map(|x| x.clamp(-lim, lim));
        let acc_sp = kp.component_mul(&err) + self.integrator_m_s2
            - kd.component_mul(&self.accel_filtered_m_s2);
        let mut force = (acc_sp + Vector3::new(0.0, 0.0, gravity_m_s2)) * model.mass_kg;
        // Keep a minimum of upward thrust (PX4 MPC_THR_MIN), so the vehicle never flips to
        // accelerate down faster than gravity.
        force.z = force.z.max(0.1 * model.mass_kg * gravity_m_s2);
        let (_, _, yaw) = est.euler();
        let (roll, pitch, thrust) = attitude_from_force(&force, yaw, model);
        AttitudeCommand {
            roll_rad: roll,
            pitch_rad: pitch,
            thrust_n: thrust,
            yaw_rate_rad_s: gains.yaw_p * wrap_angle(sp.yaw_rad - yaw),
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
}
