//! Point-model tracking on a quadrotor (paper Sect. 6.1): PID on position / velocity error to a
//! world force, with gravity and the cable load as feed-forward.
//!
//! The vehicle obeys `m q'' = -m g0 e3 + F + F_cable`, where `F_cable = -T_i (q_i - p_i)/|q_i - p_i|`
//! is the cable's pull toward its attachment point with the tension `T_i` the statics predict at
//! the current configuration ([`cable_forces_on_robots_n`]). The commanded force is
//!
//! ```text
//! F = kp e + ki integral(e dt) + kd (v_d - v)  +  m g0 e3 - F_cable,      e = q_ref - q
//! ```
//!
//! with the integral bounded so that `|ki integral| <= pid_integral_limit_n` and frozen while
//! the previous setpoint was clamped (anti-windup). [`VehicleController`] closes the loop from the
//! law's velocity command u: the reference position `q_ref` integrates u (kept within a leash of
//! the measured position), `v_d = u`, and the force goes through
//! [`super::setpoint::force_to_attitude`] to the inputs and the MAVLink setpoint, whose
//! normalized thrust comes from the vehicle's [`ThrustMap`] (uncalibrated until a hover
//! calibration replaces it with [`VehicleController::set_thrust_map`]).

use super::setpoint::{
    AttitudeCommand, AttitudeThrust, ControlInputs, InputMapping, MavAttitudeSetpoint,
    force_to_attitude,
};
use super::thrust::{ThrustCurve, ThrustMap};
use super::{ControlError, check_dt, check_positive};
use crate::config::{ControlConfig, GRAVITY_M_S2, VehicleConfig};
use crate::mechanics::{Vec3, check_points};
use serde::Serialize;

/// PID gains on the position error.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct PidGains {
    /// Proportional gain (N/m).
    pub kp_n_m: f64,
    /// Integral gain (N/(m s)).
    pub ki_n_m_s: f64,
    /// Gain on the velocity error (N s/m).
    pub kd_n_s_m: f64,
    /// Bound on the integral term's force magnitude (N).
    pub integral_limit_n: f64,
}

impl PidGains {
    /// The gains of a validated configuration.
    pub fn from_config(control: &ControlConfig) -> PidGains {
        PidGains {
            kp_n_m: control.pid_kp,
            ki_n_m_s: control.pid_ki,
            kd_n_s_m: control.pid_kd,
            integral_limit_n: control.pid_integral_limit_n,
        }
    }

    fn check(&self) -> Result<(), ControlError> {
        for (field, v) in [
            ("pid_kp", self.kp_n_m),
            ("pid_ki", self.ki_n_m_s),
            ("pid_kd", self.kd_n_s_m),
            ("pid_integral_limit_n", self.integral_limit_n),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(ControlError::Parameter {
                    field,
                    reason: format!("must be finite and not negative, got {v}"),
                });
            }
        }
        Ok(())
    }
}

/// A 3-axis position PID with a bounded integral.
#[derive(Debug, Clone, PartialEq)]
pub struct PositionPid {
    gains: PidGains,
    integral_m_s: Vec3,
}

impl PositionPid {
    /// A PID with zero integral.
    pub fn new(gains: PidGains) -> Result<PositionPid, ControlError> {
        gains.check()?;
        Ok(PositionPid {
            gains,
            integral_m_s: Vec3::zeros(),
        })
    }

    /// The gains.
    pub fn gains(&self) -> &PidGains {
        &self.gains
    }

    /// The integral term's current force `ki integral(e dt)` (N).
    pub fn integral_force_n(&self) -> Vec3 {
        self.gains.ki_n_m_s * self.integral_m_s
    }

    /// Clears the integral.
    pub fn reset(&mut self) {
        self.integral_m_s = Vec3::zeros();
    }

    /// The feedback force (N) for position error `e` (m) and velocity error `e_v` (m/s) over a
    /// step of `dt_s` s. With `freeze_integral` the integral is not advanced (anti-windup).
    pub fn update(
        &mut self,
        position_error_m: &Vec3,
        velocity_error_m_s: &Vec3,
        dt_s: f64,
        freeze_integral: bool,
    ) -> Result<Vec3, ControlError> {
        check_dt(dt_s)?;
        check_points("position_error_m", &[*position_error_m])?;
        check_points("velocity_error_m_s", &[*velocity_error_m_s])?;
        let g = &self.gains;
        if !freeze_integral && g.ki_n_m_s > 0.0 {
            self.integral_m_s += position_error_m * dt_s;
            let f = g.ki_n_m_s * self.integral_m_s.norm();
            if f > g.integral_limit_n {
                self.integral_m_s *= g.integral_limit_n / f;
            }
        }
        Ok(g.kp_n_m * position_error_m
            + g.ki_n_m_s * self.integral_m_s
            + g.kd_n_s_m * velocity_error_m_s)
    }
}

/// The force each cable exerts on its robot (N, W): `-T_i (q_i - p_i) / |q_i - p_i|` for
/// tensions `tensions_n` (e.g. the statics' `lambda = -W^+ g` at this configuration, docs/DESIGN.md
/// Sect. 2); a negative tension (a cable that would have to push) counts as slack, zero force.
pub fn cable_forces_on_robots_n(
    attachments_m: &[Vec3; 3],
    robots_m: &[Vec3; 3],
    tensions_n: &[f64; 3],
) -> [Vec3; 3] {
    [0, 1, 2].map(|i| {
        let d = robots_m[i] - attachments_m[i];
        let n = d.norm();
        if n > 0.0 && tensions_n[i] > 0.0 {
            -tensions_n[i] * d / n
        } else {
            Vec3::zeros()
        }
    })
}

/// Feed-forward force (N, W) that holds a vehicle of mass `vehicle_mass_kg` still against
/// gravity and its cable: `m g0 e3 - F_cable`.
pub fn feed_forward_n(vehicle_mass_kg: f64, cable_force_n: &Vec3) -> Vec3 {
    Vec3::new(0.0, 0.0, vehicle_mass_kg * GRAVITY_M_S2) - cable_force_n
}

/// What one vehicle's setpoint controller needs at a step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VehicleState {
    /// Measured position in W (m).
    pub position_m: Vec3,
    /// Measured velocity in W (m/s).
    pub velocity_m_s: Vec3,
    /// The law's velocity command u (m/s).
    pub commanded_velocity_m_s: Vec3,
    /// The cable's force on this vehicle (N, W), e.g. from [`cable_forces_on_robots_n`].
    pub cable_force_n: Vec3,
    /// The yaw the attitude is expressed at (rad): the desired yaw for a full-quaternion
    /// setpoint (MAVLink), the current yaw for the paper's (v1..v4) inputs.
    pub yaw_rad: f64,
}

/// One vehicle's setpoint for a step.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct VehicleSetpoint {
    /// The reference position the PID tracked (m).
    pub reference_m: Vec3,
    /// Total commanded world force: feedback + feed-forward (N).
    pub force_w_n: Vec3,
    /// Roll, pitch, thrust of that force, with the clamps.
    pub attitude: AttitudeThrust,
    /// The inputs v of eq. (16) (yaw-rate input 0: yaw is held by the attitude).
    pub inputs: ControlInputs,
    /// The MAVLink setpoint.
    pub mav: MavAttitudeSetpoint,
}

impl VehicleSetpoint {
    /// This step's sample for the hover calibration ([`super::thrust::HoverThrustEstimator`]),
    /// at time `t_s` (s) with the measured vertical velocity `velocity_z_m_s` (m/s, W) and the
    /// cable's vertical force on the vehicle `cable_force_z_n` (N, W; 0 when slack).
    pub fn hover_sample(
        &self,
        t_s: f64,
        velocity_z_m_s: f64,
        cable_force_z_n: f64,
    ) -> super::thrust::HoverSample {
        super::thrust::HoverSample {
            t_s,
            thrust_normalized: f64::from(self.mav.thrust_normalized),
            thrust_axis_z: (self.attitude.world_from_body() * Vec3::z()).z,
            velocity_z_m_s,
            cable_force_z_n,
        }
    }
}

/// Velocity command -> vehicle setpoint for one vehicle (PID + feed-forward + eq. 17).
#[derive(Debug, Clone, PartialEq)]
pub struct VehicleController {
    pid: PositionPid,
    mapping: InputMapping,
    thrust_map: ThrustMap,
    mass_kg: f64,
    leash_m: f64,
    reference_m: Option<Vec3>,
    saturated: bool,
}

impl VehicleController {
    /// A controller; the reference starts at the first measured position. Its thrust map is
    /// [`ThrustMap::Uncalibrated`], linear with `mapping.f_max_n` at full thrust, until
    /// [`VehicleController::set_thrust_map`].
    pub fn new(
        gains: PidGains,
        mapping: InputMapping,
        mass_kg: f64,
        leash_m: f64,
    ) -> Result<VehicleController, ControlError> {
        check_positive("mass_kg", mass_kg)?;
        check_positive("reference_leash_m", leash_m)?;
        let nominal = ThrustCurve::linear(mapping.f_max_n)?;
        Ok(VehicleController {
            pid: PositionPid::new(gains)?,
            mapping,
            thrust_map: ThrustMap::Uncalibrated { nominal },
            mass_kg,
            leash_m,
            reference_m: None,
            saturated: false,
        })
    }

    /// The controller of a validated configuration.
    pub fn from_config(
        control: &ControlConfig,
        vehicle: &VehicleConfig,
    ) -> Result<VehicleController, ControlError> {
        VehicleController::new(
            PidGains::from_config(control),
            InputMapping::from_config(vehicle),
            vehicle.mass_kg,
            control.reference_leash_m,
        )
    }

    /// The map from force to normalized thrust in use.
    pub fn thrust_map(&self) -> &ThrustMap {
        &self.thrust_map
    }

    /// Uses `map` from the next step on (e.g. the hover calibration's estimate). The integral
    /// is kept: with a better map it unwinds toward zero by itself.
    pub fn set_thrust_map(&mut self, map: ThrustMap) {
        self.thrust_map = map;
    }

    /// The PID's integral force (N, W): in a settled hover, what the thrust map gets wrong.
    pub fn integral_force_n(&self) -> Vec3 {
        self.pid.integral_force_n()
    }

    /// Forgets the reference and the integral (e.g. after a failsafe hold).
    pub fn reset(&mut self) {
        self.reference_m = None;
        self.saturated = false;
        self.pid.reset();
    }

    /// One step of `dt_s` s.
    pub fn update(
        &mut self,
        state: &VehicleState,
        dt_s: f64,
    ) -> Result<VehicleSetpoint, ControlError> {
        check_dt(dt_s)?;
        check_points("vehicle.position_m", &[state.position_m])?;
        check_points("vehicle.velocity_m_s", &[state.velocity_m_s])?;
        check_points(
            "vehicle.commanded_velocity_m_s",
            &[state.commanded_velocity_m_s],
        )?;
        check_points("vehicle.cable_force_n", &[state.cable_force_n])?;
        crate::mechanics::check_scalar("vehicle.yaw_rad", state.yaw_rad)?;
        let q = state.position_m;
        let u = state.commanded_velocity_m_s;
        let mut reference = self.reference_m.unwrap_or(q) + u * dt_s;
        let off = reference - q;
        if off.norm() > self.leash_m {
            reference = q + off * (self.leash_m / off.norm());
        }
        self.reference_m = Some(reference);
        let feedback = self.pid.update(
            &(reference - q),
            &(u - state.velocity_m_s),
            dt_s,
            self.saturated,
        )?;
        let force = feedback + feed_forward_n(self.mass_kg, &state.cable_force_n);
        let attitude = force_to_attitude(&force, state.yaw_rad, &self.mapping);
        self.saturated = attitude.clamped.any();
        let (inputs, _) = self.mapping.to_inputs(&AttitudeCommand {
            roll_rad: attitude.roll_rad,
            pitch_rad: attitude.pitch_rad,
            yaw_rate_rad_s: 0.0,
            thrust_n: attitude.thrust_n,
        });
        Ok(VehicleSetpoint {
            reference_m: reference,
            force_w_n: force,
            attitude,
            inputs,
            mav: MavAttitudeSetpoint::from_attitude(&attitude, &self.thrust_map),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::Config;
    use crate::control::test_support::held_at;
    use crate::mechanics::statics::equilibrium_tensions;
    use crate::mechanics::{Payload, Pose};

    #[test]
    fn a_negative_or_infinite_gain_is_refused_naming_it() {
        let good = PidGains {
            kp_n_m: 1.0,
            ki_n_m_s: 0.5,
            kd_n_s_m: 0.5,
            integral_limit_n: 1.0,
        };
        assert!(PositionPid::new(good).is_ok());
        for (bad, field) in [
            (
                PidGains {
                    kp_n_m: -1.0,
                    ..good
                },
                "pid_kp",
            ),
            (
                PidGains {
                    ki_n_m_s: f64::INFINITY,
                    ..good
                },
                "pid_ki",
            ),
            (
                PidGains {
                    kd_n_s_m: f64::NAN,
                    ..good
                },
                "pid_kd",
            ),
        ] {
            let err = PositionPid::new(bad).unwrap_err();
            assert!(err.to_string().contains(field), "{err}");
        }
    }

    #[test]
    fn reset_clears_the_integral() {
        let gains = PidGains {
            kp_n_m: 0.0,
            ki_n_m_s: 1.0,
            kd_n_s_m: 0.0,
            integral_limit_n: 10.0,
        };
        let mut pid = PositionPid::new(gains).unwrap();
        let e = Vec3::new(0.5, 0.0, 0.0);
        let f = pid.update(&e, &Vec3::zeros(), 1.0, false).unwrap();
        assert!((f.x - 0.5).abs() < 1e-12, "{f:?}");
        pid.reset();
        let f = pid
            .update(&Vec3::zeros(), &Vec3::zeros(), 1.0, false)
            .unwrap();
        assert_eq!(f, Vec3::zeros());
    }

    #[test]
    fn slack_cables_and_a_robot_on_its_attachment_point_pull_nothing() {
        let p = [Vec3::zeros(), Vec3::x(), Vec3::y()];
        let q = [Vec3::z() * 2.0, Vec3::x(), Vec3::y() + Vec3::z()];
        let f = cable_forces_on_robots_n(&p, &q, &[2.0, 2.0, -1.0]);
        // Robot 0, 2 m above its attachment point: pulled down along its cable by its tension.
        assert!((f[0] - Vec3::new(0.0, 0.0, -2.0)).norm() < 1e-12, "{f:?}");
        // Robot 1 sits on its attachment point: no direction, no force (not NaN).
        assert_eq!(f[1], Vec3::zeros());
        // Robot 2: a cable that would have to push is slack.
        assert_eq!(f[2], Vec3::zeros());
    }

    #[test]
    fn the_integral_is_bounded_and_frozen() {
        let gains = PidGains {
            kp_n_m: 2.0,
            ki_n_m_s: 1.0,
            kd_n_s_m: 0.5,
            integral_limit_n: 0.3,
        };
        let mut pid = PositionPid::new(gains).unwrap();
        let e = Vec3::new(1.0, 0.0, 0.0);
        let f = pid
            .update(&e, &Vec3::new(0.0, 2.0, 0.0), 0.1, false)
            .unwrap();
        assert!((f - Vec3::new(2.0 + 0.1, 1.0, 0.0)).norm() < 1e-12, "{f}");
        for _ in 0..100 {
            pid.update(&e, &Vec3::zeros(), 0.1, false).unwrap();
        }
        assert!((pid.integral_force_n().norm() - 0.3).abs() < 1e-12);
        let before = pid.integral_force_n();
        pid.update(&-e, &Vec3::zeros(), 0.1, true).unwrap();
        assert_eq!(pid.integral_force_n(), before);
        assert!(pid.update(&e, &Vec3::zeros(), -0.1, false).is_err());
        let mut bad = gains;
        bad.ki_n_m_s = f64::NAN;
        assert!(PositionPid::new(bad).is_err());
    }

    #[test]
    fn hover_feed_forward_balances_gravity_and_cables() {
        let cfg = Config::default();
        let payload = Payload::from_config(&cfg.payload);
        let pose = Pose::from_euler(Vec3::new(0.0, 0.0, 1.0), 0.1, -0.05, 0.4);
        let sol = held_at(&payload, &pose);
        let statics = equilibrium_tensions(
            &sol.attachments_m,
            &sol.robots_m,
            &pose.position_m,
            payload.weight_n(),
        );
        let cables =
            cable_forces_on_robots_n(&sol.attachments_m, &sol.robots_m, &statics.tensions_n);
        // The cables together hold the payload: their pulls on the robots sum to its weight, down.
        let total: Vec3 = cables.iter().sum();
        assert!(
            (total + Vec3::new(0.0, 0.0, payload.weight_n())).norm() < 1e-9,
            "{total}"
        );
        for (c, t) in cables.iter().zip(&sol.tensions_n) {
            assert!((c.norm() - t).abs() < 1e-9);
        }
        // A vehicle at rest on its reference gets exactly the feed-forward.
        let mut ctl = VehicleController::from_config(&cfg.control, &cfg.vehicle).unwrap();
        let st = VehicleState {
            position_m: sol.robots_m[0],
            velocity_m_s: Vec3::zeros(),
            commanded_velocity_m_s: Vec3::zeros(),
            cable_force_n: cables[0],
            yaw_rad: 0.0,
        };
        let sp = ctl.update(&st, 0.05).unwrap();
        let ff = feed_forward_n(cfg.vehicle.mass_kg, &cables[0]);
        assert!((sp.force_w_n - ff).norm() < 1e-12);
        assert!((sp.attitude.force_w_n() - ff).norm() < 1e-9);
        assert!(!sp.attitude.clamped.any());
        assert!((sp.inputs.v4 - ff.norm() / cfg.vehicle.f_max_n).abs() < 1e-12);
    }

    #[test]
    fn the_feed_forward_is_the_weight_minus_the_cable_force() {
        // A cable pulling the vehicle down and sideways: the feed-forward lifts the weight
        // and cancels the cable's pull (numbers exact in binary).
        let ff = feed_forward_n(0.5, &Vec3::new(0.25, -0.5, -1.0));
        assert_eq!(ff, Vec3::new(-0.25, 0.5, 0.5 * GRAVITY_M_S2 + 1.0));
        assert_eq!(
            feed_forward_n(0.5, &Vec3::zeros()),
            Vec3::new(0.0, 0.0, 0.5 * GRAVITY_M_S2)
        );
    }

    #[test]
    fn a_hover_calibration_replaces_what_the_integrator_was_making_up_for() {
        use crate::control::thrust::{HoverCalibration, HoverThrustEstimator, ThrustCurve};
        let cfg = Config::default();
        let m = cfg.vehicle.mass_kg;
        // This vehicle's own curve: its hover thrust is 0.62, not m g / f_max = 0.49.
        let truth = ThrustCurve::through(0.35, 0.62, m * GRAVITY_M_S2).unwrap();
        let mut ctl = VehicleController::from_config(&cfg.control, &cfg.vehicle).unwrap();
        assert!(!ctl.thrust_map().is_calibrated());
        let mut est = HoverThrustEstimator::new(HoverCalibration::new(m, 0.35)).unwrap();
        // A point mass flown at the control rate, the physics at 1 kHz, hovering at 1 m.
        let (dt, mut p, mut v) = (0.05, Vec3::new(0.0, 0.0, 1.0), Vec3::zeros());
        let mut fly =
            |ctl: &mut VehicleController, seconds: f64, t0: f64, est: &mut HoverThrustEstimator| {
                let mut last = None;
                for k in 0..(seconds / dt) as usize {
                    let state = VehicleState {
                        position_m: p,
                        velocity_m_s: v,
                        commanded_velocity_m_s: Vec3::zeros(),
                        cable_force_n: Vec3::zeros(),
                        yaw_rad: 0.0,
                    };
                    let sp = ctl.update(&state, dt).unwrap();
                    est.add(sp.hover_sample(t0 + k as f64 * dt, v.z, 0.0));
                    let b3 = sp.attitude.world_from_body() * Vec3::z();
                    let f = truth.force_n(sp.mav.thrust_normalized as f64);
                    for _ in 0..50 {
                        let a = b3 * f / m - Vec3::new(0.0, 0.0, GRAVITY_M_S2);
                        v += a * 0.001;
                        p += v * 0.001;
                    }
                    last = Some(sp);
                }
                last.unwrap()
            };
        fly(&mut ctl, 40.0, 0.0, &mut est);
        // The integrator holds the difference between the nominal map and the truth.
        assert!(ctl.integral_force_n().z > 0.5, "{}", ctl.integral_force_n());
        let map = est.estimate().expect("the slack hover has settled");
        ctl.set_thrust_map(map);
        let sp = fly(&mut ctl, 60.0, 40.0, &mut est);
        // With the learned map the integral unwinds and the commanded force is produced.
        assert!(
            ctl.integral_force_n().norm() < 0.05,
            "{}",
            ctl.integral_force_n()
        );
        let produced = truth.force_n(sp.mav.thrust_normalized as f64);
        assert!(
            (produced - sp.attitude.thrust_n).abs() < 0.01 * sp.attitude.thrust_n,
            "{produced} vs {}",
            sp.attitude.thrust_n
        );
    }

    #[test]
    fn reset_makes_the_controller_as_new() {
        let cfg = Config::default();
        let fresh = VehicleController::from_config(&cfg.control, &cfg.vehicle).unwrap();
        let mut ctl = fresh.clone();
        let away = VehicleState {
            position_m: Vec3::new(0.0, 0.0, 1.0),
            velocity_m_s: Vec3::new(0.1, 0.0, 0.0),
            commanded_velocity_m_s: Vec3::new(0.5, 0.2, 0.0),
            cable_force_n: Vec3::zeros(),
            yaw_rad: 0.0,
        };
        // A reference ahead of the vehicle, an integral wound up, maybe saturated.
        for _ in 0..50 {
            ctl.update(&away, 0.05).unwrap();
        }
        assert_ne!(ctl, fresh);
        ctl.reset();
        assert_eq!(ctl, fresh);
        let here = VehicleState {
            position_m: Vec3::new(1.0, -1.0, 0.5),
            commanded_velocity_m_s: Vec3::zeros(),
            ..away
        };
        assert_eq!(
            ctl.update(&here, 0.05).unwrap(),
            fresh.clone().update(&here, 0.05).unwrap()
        );
    }

    #[test]
    fn the_reference_follows_the_command_on_a_leash() {
        let cfg = Config::default();
        let mut ctl = VehicleController::from_config(&cfg.control, &cfg.vehicle).unwrap();
        let mut st = VehicleState {
            position_m: Vec3::new(0.0, 0.0, 1.0),
            velocity_m_s: Vec3::zeros(),
            commanded_velocity_m_s: Vec3::new(0.5, 0.0, 0.0),
            cable_force_n: Vec3::zeros(),
            yaw_rad: 0.0,
        };
        let sp = ctl.update(&st, 0.05).unwrap();
        assert!((sp.reference_m - Vec3::new(0.025, 0.0, 1.0)).norm() < 1e-12);
        // Pushes forward (positive pitch toward +x).
        assert!(sp.attitude.pitch_rad > 0.0);
        // The vehicle does not move: the reference stops at the leash.
        for _ in 0..100 {
            ctl.update(&st, 0.05).unwrap();
        }
        let sp = ctl.update(&st, 0.05).unwrap();
        // On the leash, not inside it: the clamp scales the offset to exactly its length.
        let leash = cfg.control.reference_leash_m;
        let distance = (sp.reference_m - st.position_m).norm();
        assert!((distance - leash).abs() < 1e-12, "{distance} vs {leash}");
        st.yaw_rad = f64::NAN;
        let err = ctl.update(&st, 0.05).unwrap_err();
        assert!(err.to_string().contains("vehicle.yaw_rad"), "{err}");
    }
}
