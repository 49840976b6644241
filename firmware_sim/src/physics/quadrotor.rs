//! The identified quadrotor model of the paper's Sect. 6.1 (AscTec Hummingbird).
//!
//! The vehicle takes four inputs `v = (v1, v2, v3, v4)`, `v1..v3` in [-1, 1], `v4` in [0, 1]:
//! desired roll `v1 alpha_max`, desired pitch `v2 beta_max`, a yaw-rate command `v3 gamma_inc`
//! and a thrust along the body z axis (eq. 16). The paper identifies `f_z = v4 f_max`; PX4
//! passes its normalized thrust to the motors unscaled, and a motor's static thrust follows
//! PX4's `THR_MDL_FAC` model, so here `f_z = f_max (k v4^2 + (1 - k) v4)` with the curve factor
//! `k` of [`QuadModel::thrust_curve`] (0: the paper's linear model). Its onboard attitude loop is
//! `tau = -K_v omega - K_p (angle - angle_d)` per axis (body frame, Z-Y-X Euler angles, body
//! rates). The yaw input is an increment, as `gamma_inc` says: the onboard yaw setpoint moves at
//! `v3 gamma_inc` (rad/s) and the same PD law tracks it, so a constant `v3` yields a steady yaw
//! rate of `v3 gamma_inc` and both yaw gains of the identification are used.
//!
//! The cable attaches at the centre of mass (the paper's point model), so it exerts no torque.

use super::rigid::RigidBody;
use nalgebra::{Matrix3, Vector3};
use skyhook_core::config::VehicleConfig;

/// Wraps an angle to (-pi, pi] (rad).
pub fn wrap_angle(a: f64) -> f64 {
    let two_pi = std::f64::consts::TAU;
    let mut r = a % two_pi;
    if r > std::f64::consts::PI {
        r -= two_pi;
    } else if r <= -std::f64::consts::PI {
        r += two_pi;
    }
    r
}

/// PX4's `THR_MDL_FAC` thrust model: relative thrust `k u^2 + (1 - k) u` of the relative
/// command `u` in [0, 1] (PX4 mixer documentation; `k` in [0, 1]).
pub fn thrust_curve(k: f64, u: f64) -> f64 {
    let u = u.clamp(0.0, 1.0);
    k * u * u + (1.0 - k) * u
}

/// The command `u` in [0, 1] of relative thrust `t` under [`thrust_curve`] (its inverse; `t`
/// clamped to [0, 1]).
pub fn inverse_thrust_curve(k: f64, t: f64) -> f64 {
    let t = if t.is_finite() {
        t.clamp(0.0, 1.0)
    } else {
        0.0
    };
    if k <= 1e-9 {
        return t;
    }
    // k u^2 + (1 - k) u - t = 0, the root in [0, 1].
    let b = 1.0 - k;
    ((-b + (b * b + 4.0 * k * t).sqrt()) / (2.0 * k)).clamp(0.0, 1.0)
}

/// The four normalized inputs of the identified model.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Inputs {
    /// Roll command v1 in [-1, 1]: roll_d = v1 alpha_max.
    pub v1: f64,
    /// Pitch command v2 in [-1, 1]: pitch_d = v2 beta_max.
    pub v2: f64,
    /// Yaw-rate command v3 in [-1, 1]: yaw setpoint rate = v3 gamma_inc.
    pub v3: f64,
    /// Thrust command v4 in [0, 1]: f_z = f_max (k v4^2 + (1 - k) v4).
    pub v4: f64,
}

impl Inputs {
    /// The inputs clamped to their intervals; NaN becomes 0.
    pub fn clamped(self) -> Inputs {
        let c = |x: f64, lo: f64| if x.is_nan() { 0.0 } else { x.clamp(lo, 1.0) };
        Inputs {
            v1: c(self.v1, -1.0),
            v2: c(self.v2, -1.0),
            v3: c(self.v3, -1.0),
            v4: c(self.v4, 0.0),
        }
    }
}

/// Parameters of the identified model (from the lab's `vehicle` section).
#[derive(Debug, Clone, PartialEq)]
pub struct QuadModel {
    /// Mass (kg).
    pub mass_kg: f64,
    /// Body inertia about the centre of mass (kg m^2), diagonal.
    pub inertia: Matrix3<f64>,
    /// Its inverse (1/(kg m^2)).
    pub inertia_inv: Matrix3<f64>,
    /// alpha_max: roll per unit v1 (rad).
    pub alpha_max_rad: f64,
    /// beta_max: pitch per unit v2 (rad).
    pub beta_max_rad: f64,
    /// gamma_inc: yaw setpoint rate per unit v3 (rad/s).
    pub gamma_inc_rad_s: f64,
    /// f_max: thrust at v4 = 1 (N).
    pub f_max_n: f64,
    /// Thrust curve factor k in [0, 1] (PX4 `THR_MDL_FAC`'s model): 0 is linear.
    pub thrust_curve: f64,
    /// K_p (roll, pitch, yaw) (N m/rad).
    pub kp: Vector3<f64>,
    /// K_v (roll, pitch, yaw) (N m s/rad).
    pub kv: Vector3<f64>,
}

impl QuadModel {
    /// The model of a validated vehicle configuration.
    pub fn from_config(v: &VehicleConfig) -> QuadModel {
        let j = Vector3::from(v.inertia_kg_m2);
        QuadModel {
            mass_kg: v.mass_kg,
            inertia: Matrix3::from_diagonal(&j),
            inertia_inv: Matrix3::from_diagonal(&j.map(|x| 1.0 / x)),
            alpha_max_rad: v.alpha_max_rad,
            beta_max_rad: v.beta_max_rad,
            gamma_inc_rad_s: v.gamma_inc_rad_s,
            f_max_n: v.f_max_n,
            thrust_curve: 0.0,
            kp: Vector3::from(v.attitude_kp),
            kv: Vector3::from(v.attitude_kv),
        }
    }

    /// The onboard attitude loop: body torque (N m) for the current Euler angles (rad), body
    /// rates (rad/s), inputs and onboard yaw setpoint (rad).
    pub fn attitude_torque(
        &self,
        euler_rad: (f64, f64, f64),
        rates_body_rad_s: &Vector3<f64>,
        inputs: &Inputs,
        yaw_setpoint_rad: f64,
    ) -> Vector3<f64> {
        let (roll, pitch, yaw) = euler_rad;
        let err = Vector3::new(
            roll - inputs.v1 * self.alpha_max_rad,
            pitch - inputs.v2 * self.beta_max_rad,
            wrap_angle(yaw - yaw_setpoint_rad),
        );
        -self.kv.component_mul(rates_body_rad_s) - self.kp.component_mul(&err)
    }

    /// This model with the thrust curve factor `k` and the hover command `hover_thrust` of the
    /// vehicle alone: `f_max` becomes `m g / curve(hover_thrust)`.
    pub fn with_thrust_curve(mut self, k: f64, hover_thrust: f64, gravity_m_s2: f64) -> QuadModel {
        self.thrust_curve = k;
        self.f_max_n = self.mass_kg * gravity_m_s2 / thrust_curve(k, hover_thrust);
        self
    }

    /// Commanded thrust f_z = f_max curve(v4) (N).
    pub fn thrust_n(&self, inputs: &Inputs) -> f64 {
        self.f_max_n * thrust_curve(self.thrust_curve, inputs.v4)
    }

    /// The command v4 in [0, 1] that makes `thrust_n` newtons (clamped to what the motors can).
    pub fn command_for_thrust(&self, thrust_n: f64) -> f64 {
        inverse_thrust_curve(self.thrust_curve, thrust_n / self.f_max_n)
    }

    /// The command at which the vehicle alone hovers (its true MPC_THR_HOVER).
    pub fn hover_command(&self, gravity_m_s2: f64) -> f64 {
        self.command_for_thrust(self.mass_kg * gravity_m_s2)
    }
}

/// One simulated vehicle.
#[derive(Debug, Clone, PartialEq)]
pub struct Quadrotor {
    /// The identified model.
    pub model: QuadModel,
    /// Rigid-body state (FLU body frame).
    pub body: RigidBody,
    /// Inputs currently applied (clamped).
    pub inputs: Inputs,
    /// Motors spinning (armed). Off: no thrust, no attitude torque.
    pub motors_on: bool,
    /// The onboard yaw setpoint the yaw increment integrates (rad).
    pub yaw_setpoint_rad: f64,
    /// Held in place by the simulator (settling phase, tests): forces are computed, the state
    /// does not move.
    pub pinned: bool,
    /// Additive thrust disturbance along body z (N), set by the simulator's noise process.
    pub thrust_noise_n: f64,
    /// Normal force of the floor on the vehicle in the last step (N); positive on the ground.
    pub floor_force_n: f64,
}

impl Quadrotor {
    /// A vehicle at rest at `body`'s pose, motors off, yaw setpoint at its yaw.
    pub fn new(model: QuadModel, body: RigidBody) -> Quadrotor {
        let (_, _, yaw) = body.attitude.euler_angles();
        Quadrotor {
            model,
            body,
            inputs: Inputs::default(),
            motors_on: false,
            yaw_setpoint_rad: yaw,
            pinned: false,
            thrust_noise_n: 0.0,
            floor_force_n: 0.0,
        }
    }

    /// Applies new inputs (clamped to their intervals).
    pub fn set_inputs(&mut self, inputs: Inputs) {
        self.inputs = inputs.clamped();
    }

    /// Thrust force in the world frame (N) and attitude torque in the body frame (N m) for the
    /// current state; zero with the motors off.
    pub fn actuation(&self) -> (Vector3<f64>, Vector3<f64>) {
        if !self.motors_on {
            return (Vector3::zeros(), Vector3::zeros());
        }
        let thrust = (self.model.thrust_n(&self.inputs) + self.thrust_noise_n).max(0.0);
        let force = self.body.attitude * Vector3::new(0.0, 0.0, thrust);
        let torque = self.model.attitude_torque(
            self.body.attitude.euler_angles(),
            &self.body.rates_body_rad_s,
            &self.inputs,
            self.yaw_setpoint_rad,
        );
        (force, torque)
    }

    /// Advances the onboard yaw setpoint by one step (rad): it integrates `v3 gamma_inc` with
    /// the motors on and follows the actual yaw with them off.
    pub fn advance_yaw_setpoint(&mut self, dt_s: f64) {
        if self.motors_on {
            self.yaw_setpoint_rad = wrap_angle(
                self.yaw_setpoint_rad + self.inputs.v3 * self.model.gamma_inc_rad_s * dt_s,
            );
        } else {
            self.yaw_setpoint_rad = self.body.attitude.euler_angles().2;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wrap_stays_in_range() {
        for a in [-10.0, -3.2, -1.0, 0.0, 1.0, 3.2, 10.0, std::f64::consts::PI] {
            let w = wrap_angle(a);
            assert!(w > -std::f64::consts::PI - 1e-12 && w <= std::f64::consts::PI + 1e-12);
            let turns = (a - w) / std::f64::consts::TAU;
            assert!((turns - turns.round()).abs() < 1e-9, "{a} -> {w}");
        }
    }

    #[test]
    fn inputs_clamp_and_reject_nan() {
        let v = Inputs {
            v1: 2.0,
            v2: -3.0,
            v3: f64::NAN,
            v4: -0.5,
        }
        .clamped();
        assert_eq!((v.v1, v.v2, v.v3, v.v4), (1.0, -1.0, 0.0, 0.0));
    }

    #[test]
    fn the_thrust_curve_inverts_and_sets_f_max_from_the_hover_command() {
        for k in [0.0, 0.3, 1.0] {
            for u in [0.0, 0.2, 0.5, 0.9, 1.0] {
                let t = thrust_curve(k, u);
                assert!((inverse_thrust_curve(k, t) - u).abs() < 1e-9, "k {k} u {u}");
            }
            assert_eq!(thrust_curve(k, 1.0), 1.0);
        }
        let m = QuadModel::from_config(&VehicleConfig::default());
        let g = 9.80665;
        assert!(
            (m.hover_command(g) - m.mass_kg * g / m.f_max_n).abs() < 1e-12,
            "linear"
        );
        let curved = m.clone().with_thrust_curve(0.3, 0.46, g);
        assert!((curved.hover_command(g) - 0.46).abs() < 1e-9);
        // Not f / f_max: half the command is less than half the thrust.
        let half = Inputs {
            v4: 0.5,
            ..Inputs::default()
        };
        assert!(curved.thrust_n(&half) < 0.5 * curved.f_max_n);
    }

    #[test]
    fn attitude_torque_is_the_identified_pd_law() {
        let m = QuadModel::from_config(&VehicleConfig::default());
        let inputs = Inputs {
            v1: 0.5,
            v2: -0.2,
            v3: 0.0,
            v4: 0.5,
        };
        let rates = Vector3::new(0.1, -0.2, 0.3);
        let tau = m.attitude_torque((0.05, 0.02, 0.4), &rates, &inputs, 0.3);
        let expect_x = -m.kv.x * 0.1 - m.kp.x * (0.05 - 0.5 * m.alpha_max_rad);
        let expect_y = -m.kv.y * -0.2 - m.kp.y * (0.02 + 0.2 * m.beta_max_rad);
        let expect_z = -m.kv.z * 0.3 - m.kp.z * 0.1;
        assert!((tau - Vector3::new(expect_x, expect_y, expect_z)).norm() < 1e-12);
    }
}
