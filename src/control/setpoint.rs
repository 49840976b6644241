//! From a world force to what a quadrotor accepts (paper Sect. 6.1, eqs. 16-17; docs/DESIGN.md Sects. 1, 9).
//!
//! - [`force_to_attitude`]: the world force `F` and a yaw `gamma` give roll, pitch and thrust with
//!   `F = f_z Rz(gamma) Ry(pitch) Rx(roll) e3` (eq. 17). With `F' = Rz(-gamma) F`:
//!   `f_z = |F|`, `roll = asin(-F'_y / f_z)`, `pitch = atan2(F'_x, F'_z)`. Roll and pitch are
//!   clamped to alpha_max / beta_max; when they clamp the thrust is the projection `F . b3` on
//!   the body axis actually commanded (the least-squares force), then clamped to [0, f_max].
//!   Every clamp is reported in [`ClampFlags`].
//! - [`InputMapping`]: the identified input map of eq. (16),
//!   `[roll_d, pitch_d, yaw_rate_d, f_z] = [v1 alpha_max, v2 beta_max, v3 gamma_inc, v4 f_max]`
//!   with `v1, v2, v3 in [-1, 1]`, `v4 in [0, 1]`, both ways.
//! - [`MavAttitudeSetpoint`]: the `SET_ATTITUDE_TARGET` payload: the NED-from-FRD quaternion of
//!   the commanded world-from-FLU attitude ([`crate::frames::q_ned_frd`]), thrust normalized to
//!   0..1 through the vehicle's [`ThrustMap`] (PX4 sends it to the motors unscaled, so force is
//!   not `f_z / f_max` in general; that is the map's linear special case), and the type mask
//!   that ignores the body rates (bits 1|2|4), except the yaw rate when one is commanded.
//!
//! Heading: the yaw of [`force_to_attitude`] is a world yaw (from +x, counter-clockwise); the
//! quaternion carries it to the vehicle as the NED heading `pi/2 - yaw`, the frame of the
//! ODOMETRY the vehicle is sent (see [`crate::frames`]). World yaw 0 is NED heading +90 deg.

use super::thrust::ThrustMap;
use super::{ControlError, check_positive};
use crate::config::VehicleConfig;
use crate::frames::{frd_from_flu, q_ned_frd, rotation_from_euler};
use crate::mechanics::Vec3;
use nalgebra::Rotation3;
use serde::Serialize;

/// `ATTITUDE_TARGET_TYPEMASK_BODY_ROLL_RATE_IGNORE`.
pub const TYPE_MASK_IGNORE_ROLL_RATE: u8 = 1;
/// `ATTITUDE_TARGET_TYPEMASK_BODY_PITCH_RATE_IGNORE`.
pub const TYPE_MASK_IGNORE_PITCH_RATE: u8 = 2;
/// `ATTITUDE_TARGET_TYPEMASK_BODY_YAW_RATE_IGNORE`.
pub const TYPE_MASK_IGNORE_YAW_RATE: u8 = 4;
/// Ignore every body rate: attitude and thrust only.
pub const TYPE_MASK_ATTITUDE_ONLY: u8 =
    TYPE_MASK_IGNORE_ROLL_RATE | TYPE_MASK_IGNORE_PITCH_RATE | TYPE_MASK_IGNORE_YAW_RATE;

/// Which limits a conversion hit.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize)]
pub struct ClampFlags {
    /// |roll| was above alpha_max (or v1 outside [-1, 1]).
    pub roll: bool,
    /// |pitch| was above beta_max (or v2 outside [-1, 1]).
    pub pitch: bool,
    /// |yaw rate| was above gamma_inc (or v3 outside [-1, 1]).
    pub yaw_rate: bool,
    /// The thrust would have been negative (or v4 < 0): set to 0.
    pub thrust_low: bool,
    /// The thrust was above f_max (or v4 > 1): set to f_max.
    pub thrust_high: bool,
    /// The input held a NaN or infinite number: the output is level with zero thrust.
    pub non_finite: bool,
}

impl ClampFlags {
    /// True when any limit was hit.
    pub fn any(&self) -> bool {
        self.roll
            || self.pitch
            || self.yaw_rate
            || self.thrust_low
            || self.thrust_high
            || self.non_finite
    }
}

/// Roll, pitch (about the yawed axes, Z-Y-X) and collective thrust for a world force.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct AttitudeThrust {
    /// Roll alpha (rad).
    pub roll_rad: f64,
    /// Pitch beta (rad).
    pub pitch_rad: f64,
    /// The yaw gamma the angles were computed for (rad).
    pub yaw_rad: f64,
    /// Collective thrust f_z along body z (N).
    pub thrust_n: f64,
    /// The limits that were hit.
    pub clamped: ClampFlags,
}

impl AttitudeThrust {
    /// The commanded attitude `Rz(yaw) Ry(pitch) Rx(roll)` (world from FLU body).
    pub fn world_from_body(&self) -> Rotation3<f64> {
        rotation_from_euler(self.roll_rad, self.pitch_rad, self.yaw_rad)
    }

    /// The force this command produces in W: `f_z R e3` (N).
    pub fn force_w_n(&self) -> Vec3 {
        self.world_from_body() * Vec3::new(0.0, 0.0, self.thrust_n)
    }
}

/// The identified input map of eq. (16) and the limits of eq. (17)'s solution.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct InputMapping {
    /// alpha_max: roll_d = v1 alpha_max (rad).
    pub alpha_max_rad: f64,
    /// beta_max: pitch_d = v2 beta_max (rad).
    pub beta_max_rad: f64,
    /// gamma_inc: yaw rate command = v3 gamma_inc (rad/s).
    pub gamma_inc_rad_s: f64,
    /// f_max: f_z = v4 f_max (N).
    pub f_max_n: f64,
}

/// The vehicle's four inputs `v = (v1..v4)`: v1, v2, v3 in [-1, 1], v4 in [0, 1].
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct ControlInputs {
    /// Roll input.
    pub v1: f64,
    /// Pitch input.
    pub v2: f64,
    /// Yaw-rate input.
    pub v3: f64,
    /// Thrust input.
    pub v4: f64,
}

/// The desired values of eq. (16).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct AttitudeCommand {
    /// Desired roll (rad).
    pub roll_rad: f64,
    /// Desired pitch (rad).
    pub pitch_rad: f64,
    /// Desired yaw rate (rad/s).
    pub yaw_rate_rad_s: f64,
    /// Desired thrust (N).
    pub thrust_n: f64,
}

impl InputMapping {
    /// A mapping with the given scales (all positive, angles below pi/2).
    pub fn new(
        alpha_max_rad: f64,
        beta_max_rad: f64,
        gamma_inc_rad_s: f64,
        f_max_n: f64,
    ) -> Result<InputMapping, ControlError> {
        check_positive("alpha_max_rad", alpha_max_rad)?;
        check_positive("beta_max_rad", beta_max_rad)?;
        check_positive("gamma_inc_rad_s", gamma_inc_rad_s)?;
        check_positive("f_max_n", f_max_n)?;
        for (field, v) in [
            ("alpha_max_rad", alpha_max_rad),
            ("beta_max_rad", beta_max_rad),
        ] {
            if v >= std::f64::consts::FRAC_PI_2 {
                return Err(ControlError::Parameter {
                    field,
                    reason: format!("must be below pi/2, got {v}"),
                });
            }
        }
        Ok(InputMapping {
            alpha_max_rad,
            beta_max_rad,
            gamma_inc_rad_s,
            f_max_n,
        })
    }

    /// The mapping of a validated vehicle configuration.
    pub fn from_config(vehicle: &VehicleConfig) -> InputMapping {
        InputMapping {
            alpha_max_rad: vehicle.alpha_max_rad,
            beta_max_rad: vehicle.beta_max_rad,
            gamma_inc_rad_s: vehicle.gamma_inc_rad_s,
            f_max_n: vehicle.f_max_n,
        }
    }

    /// Desired values -> inputs, `v = desired / scale`, clamped to the inputs' intervals.
    pub fn to_inputs(&self, cmd: &AttitudeCommand) -> (ControlInputs, ClampFlags) {
        let mut flags = ClampFlags::default();
        let v = ControlInputs {
            v1: cmd.roll_rad / self.alpha_max_rad,
            v2: cmd.pitch_rad / self.beta_max_rad,
            v3: cmd.yaw_rate_rad_s / self.gamma_inc_rad_s,
            v4: cmd.thrust_n / self.f_max_n,
        };
        (clamp_inputs(v, &mut flags), flags)
    }

    /// Inputs -> desired values (eq. 16), after clamping `v` to its intervals.
    pub fn from_inputs(&self, v: &ControlInputs) -> (AttitudeCommand, ClampFlags) {
        let mut flags = ClampFlags::default();
        let v = clamp_inputs(*v, &mut flags);
        let cmd = AttitudeCommand {
            roll_rad: v.v1 * self.alpha_max_rad,
            pitch_rad: v.v2 * self.beta_max_rad,
            yaw_rate_rad_s: v.v3 * self.gamma_inc_rad_s,
            thrust_n: v.v4 * self.f_max_n,
        };
        (cmd, flags)
    }
}

/// Clamps v1..v3 to [-1, 1] and v4 to [0, 1]; a NaN becomes 0 and sets `non_finite`.
fn clamp_inputs(v: ControlInputs, flags: &mut ClampFlags) -> ControlInputs {
    let mut sym = |x: f64, flag: &mut bool| {
        if x.is_nan() {
            flags.non_finite = true;
            0.0
        } else if x.abs() > 1.0 {
            *flag = true;
            x.clamp(-1.0, 1.0)
        } else {
            x
        }
    };
    let (mut r, mut p, mut y) = (false, false, false);
    let out = ControlInputs {
        v1: sym(v.v1, &mut r),
        v2: sym(v.v2, &mut p),
        v3: sym(v.v3, &mut y),
        v4: v.v4,
    };
    flags.roll |= r;
    flags.pitch |= p;
    flags.yaw_rate |= y;
    let v4 = if v.v4.is_nan() {
        flags.non_finite = true;
        0.0
    } else if v.v4 < 0.0 {
        flags.thrust_low = true;
        0.0
    } else if v.v4 > 1.0 {
        flags.thrust_high = true;
        1.0
    } else {
        v.v4
    };
    ControlInputs { v4, ..out }
}

/// Roll, pitch and thrust that produce the world force `force_w_n` (N) at yaw `yaw_rad` (eq. 17),
/// clamped to the mapping's alpha_max, beta_max and [0, f_max]. A NaN or infinite input gives
/// level attitude, zero thrust and `clamped.non_finite`.
pub fn force_to_attitude(force_w_n: &Vec3, yaw_rad: f64, limits: &InputMapping) -> AttitudeThrust {
    if !(force_w_n.iter().all(|x| x.is_finite()) && yaw_rad.is_finite()) {
        return AttitudeThrust {
            roll_rad: 0.0,
            pitch_rad: 0.0,
            yaw_rad: if yaw_rad.is_finite() { yaw_rad } else { 0.0 },
            thrust_n: 0.0,
            clamped: ClampFlags {
                non_finite: true,
                ..ClampFlags::default()
            },
        };
    }
    let (s, c) = yaw_rad.sin_cos();
    // F' = Rz(-yaw) F.
    let fx = c * force_w_n.x + s * force_w_n.y;
    let fy = -s * force_w_n.x + c * force_w_n.y;
    let fz = force_w_n.z;
    let norm = (fx * fx + fy * fy + fz * fz).sqrt();
    let mut clamped = ClampFlags::default();
    let (mut roll, mut pitch) = if norm > 0.0 {
        ((-fy / norm).clamp(-1.0, 1.0).asin(), fx.atan2(fz))
    } else {
        (0.0, 0.0)
    };
    let mut thrust = norm;
    if roll.abs() > limits.alpha_max_rad {
        roll = roll.clamp(-limits.alpha_max_rad, limits.alpha_max_rad);
        clamped.roll = true;
    }
    if pitch.abs() > limits.beta_max_rad {
        pitch = pitch.clamp(-limits.beta_max_rad, limits.beta_max_rad);
        clamped.pitch = true;
    }
    if clamped.roll || clamped.pitch {
        // Body z in the yawed frame: Ry(pitch) Rx(roll) e3.
        let (sr, cr) = roll.sin_cos();
        let (sp, cp) = pitch.sin_cos();
        thrust = fx * sp * cr - fy * sr + fz * cp * cr;
    }
    if thrust < 0.0 {
        thrust = 0.0;
        clamped.thrust_low = true;
    } else if thrust > limits.f_max_n {
        thrust = limits.f_max_n;
        clamped.thrust_high = true;
    }
    AttitudeThrust {
        roll_rad: roll,
        pitch_rad: pitch,
        yaw_rad,
        thrust_n: thrust,
        clamped,
    }
}

/// A `SET_ATTITUDE_TARGET`-ready setpoint (docs/DESIGN.md Sects. 1, 9; MAVLink frames only here).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct MavAttitudeSetpoint {
    /// Attitude quaternion `[w, x, y, z]`, body FRD to local NED, w >= 0.
    pub q_ned_frd: [f32; 4],
    /// Body rates (roll, pitch, yaw) in FRD (rad/s); only those not masked are used.
    pub body_rates_frd_rad_s: [f32; 3],
    /// Collective thrust normalized to 0..1, through the vehicle's thrust map.
    pub thrust_normalized: f32,
    /// `ATTITUDE_TARGET_TYPEMASK` bits: 1|2|4 ignore the body rates.
    pub type_mask: u8,
}

impl MavAttitudeSetpoint {
    /// The setpoint of an attitude and thrust for a vehicle whose normalized thrust produces
    /// force as `thrust_map` says; body rates ignored.
    pub fn from_attitude(att: &AttitudeThrust, thrust_map: &ThrustMap) -> MavAttitudeSetpoint {
        let thrust = thrust_map.normalized(att.thrust_n);
        MavAttitudeSetpoint {
            q_ned_frd: q_ned_frd(&att.world_from_body()),
            body_rates_frd_rad_s: [0.0; 3],
            thrust_normalized: if thrust.is_nan() { 0.0 } else { thrust as f32 },
            type_mask: TYPE_MASK_ATTITUDE_ONLY,
        }
    }

    /// Also commands a yaw rate, given about the world-up body z (FLU, rad/s, positive
    /// counter-clockwise seen from above); sent as the FRD yaw rate (its negative).
    pub fn with_yaw_rate(mut self, yaw_rate_flu_rad_s: f64) -> MavAttitudeSetpoint {
        let frd = frd_from_flu(&Vec3::new(0.0, 0.0, yaw_rate_flu_rad_s));
        self.body_rates_frd_rad_s[2] = frd.z as f32;
        self.type_mask &= !TYPE_MASK_IGNORE_YAW_RATE;
        self
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::{GRAVITY_M_S2, VehicleConfig};
    use crate::frames::{ned_from_world, world_flu_from_q_ned_frd};

    fn mapping() -> InputMapping {
        InputMapping::from_config(&VehicleConfig::default())
    }

    /// The linear map of the default vehicle: thrust = f / f_max.
    fn linear() -> ThrustMap {
        ThrustMap::nominal(&VehicleConfig::default())
    }

    /// The NED-from-FRD rotation of a MAVLink quaternion [w, x, y, z].
    fn ned_from_frd(q: [f32; 4]) -> nalgebra::UnitQuaternion<f64> {
        let [w, x, y, z] = q.map(f64::from);
        nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(w, x, y, z))
    }

    #[test]
    fn hover_is_level_and_ned_yaw_90() {
        let m = mapping();
        let w = 0.5 * GRAVITY_M_S2;
        let att = force_to_attitude(&Vec3::new(0.0, 0.0, w), 0.0, &m);
        assert_eq!((att.roll_rad, att.pitch_rad), (0.0, 0.0));
        assert!((att.thrust_n - w).abs() < 1e-12);
        assert!(!att.clamped.any());
        let sp = MavAttitudeSetpoint::from_attitude(&att, &linear());
        let h = std::f32::consts::FRAC_1_SQRT_2;
        for (a, b) in sp.q_ned_frd.iter().zip([h, 0.0, 0.0, h]) {
            assert!((a - b).abs() < 1e-6, "{:?}", sp.q_ned_frd);
        }
        assert!((sp.thrust_normalized as f64 - w / m.f_max_n).abs() < 1e-6);
        assert_eq!(sp.type_mask, 7);
    }

    #[test]
    fn sideways_forces_tilt_the_right_way() {
        let m = mapping();
        // Force toward world -y (right of a vehicle facing +x): positive roll, in W and in NED.
        let att = force_to_attitude(&Vec3::new(0.0, -1.0, 5.0), 0.0, &m);
        assert!(att.roll_rad > 0.0 && att.pitch_rad.abs() < 1e-15);
        let sp = MavAttitudeSetpoint::from_attitude(&att, &linear());
        let ned = ned_from_frd(sp.q_ned_frd);
        let (r, p, _) = ned.euler_angles();
        assert!((r - att.roll_rad).abs() < 1e-6 && p.abs() < 1e-6, "{r} {p}");
        // Force toward world +x: positive world pitch (nose down about +y left), negative NED.
        let att = force_to_attitude(&Vec3::new(1.0, 0.0, 5.0), 0.0, &m);
        assert!(att.pitch_rad > 0.0 && att.roll_rad.abs() < 1e-15);
        let ned = ned_from_frd(MavAttitudeSetpoint::from_attitude(&att, &linear()).q_ned_frd);
        let (_, p, _) = ned.euler_angles();
        assert!((p + att.pitch_rad).abs() < 1e-6, "{p}");
        // The NED thrust axis (-z FRD) is the world force direction.
        let f = Vec3::new(0.7, -0.4, 4.0);
        let att = force_to_attitude(&f, 0.9, &m);
        let sp = MavAttitudeSetpoint::from_attitude(&att, &linear());
        let ned = ned_from_frd(sp.q_ned_frd);
        let axis = ned * Vec3::new(0.0, 0.0, -1.0);
        assert!((axis - ned_from_world(&f.normalize())).norm() < 1e-6);
    }

    #[test]
    fn random_forces_round_trip() {
        use rand::{RngExt, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let m = mapping();
        for _ in 0..10_000 {
            let f = Vec3::new(
                rng.random_range(-2.0..2.0),
                rng.random_range(-2.0..2.0),
                rng.random_range(0.5..9.0),
            );
            let yaw = rng.random_range(-3.2..3.2);
            let att = force_to_attitude(&f, yaw, &m);
            if att.clamped.any() {
                // Clamped: within the limits, and the thrust is the projection on body z.
                assert!(att.roll_rad.abs() <= m.alpha_max_rad);
                assert!(att.pitch_rad.abs() <= m.beta_max_rad);
                let b3 = att.world_from_body() * Vec3::z();
                assert!((att.thrust_n - f.dot(&b3).clamp(0.0, m.f_max_n)).abs() < 1e-12);
                continue;
            }
            assert!((att.force_w_n() - f).norm() < 1e-12, "{f} {att:?}");
            // Through the MAVLink quaternion and back.
            let sp = MavAttitudeSetpoint::from_attitude(&att, &linear());
            let back = world_flu_from_q_ned_frd(sp.q_ned_frd).unwrap();
            let f_back = back * Vec3::z() * (sp.thrust_normalized as f64 * m.f_max_n);
            assert!((f_back - f).norm() < 1e-5 * f.norm(), "{f} {f_back}");
            // Through the inputs v and back.
            let cmd = AttitudeCommand {
                roll_rad: att.roll_rad,
                pitch_rad: att.pitch_rad,
                yaw_rate_rad_s: rng.random_range(-1.0..1.0),
                thrust_n: att.thrust_n,
            };
            let (v, flags) = m.to_inputs(&cmd);
            assert!(!flags.any());
            let (cmd2, flags) = m.from_inputs(&v);
            assert!(!flags.any());
            assert!((cmd2.roll_rad - cmd.roll_rad).abs() < 1e-15);
            assert!((cmd2.pitch_rad - cmd.pitch_rad).abs() < 1e-15);
            assert!((cmd2.yaw_rate_rad_s - cmd.yaw_rate_rad_s).abs() < 1e-15);
            assert!((cmd2.thrust_n - cmd.thrust_n).abs() < 1e-14);
        }
    }

    #[test]
    fn clamps_are_reported() {
        let m = mapping();
        let att = force_to_attitude(&Vec3::new(10.0, 0.0, 1.0), 0.0, &m);
        assert!(att.clamped.pitch && !att.clamped.roll);
        assert_eq!(att.pitch_rad, m.beta_max_rad);
        let att = force_to_attitude(&Vec3::new(0.0, 0.0, 100.0), 0.0, &m);
        assert!(att.clamped.thrust_high && att.thrust_n == m.f_max_n);
        let att = force_to_attitude(&Vec3::new(0.0, 0.0, -3.0), 0.0, &m);
        assert!(att.clamped.thrust_low && att.thrust_n == 0.0);
        let att = force_to_attitude(&Vec3::new(f64::NAN, 0.0, 3.0), 0.0, &m);
        assert!(att.clamped.non_finite && att.thrust_n == 0.0);
        assert!(!force_to_attitude(&Vec3::zeros(), 0.0, &m).clamped.any());
        // Any one flag alone makes `any`.
        let none = ClampFlags::default();
        for one in [
            ClampFlags { roll: true, ..none },
            ClampFlags {
                pitch: true,
                ..none
            },
            ClampFlags {
                yaw_rate: true,
                ..none
            },
            ClampFlags {
                thrust_low: true,
                ..none
            },
            ClampFlags {
                thrust_high: true,
                ..none
            },
            ClampFlags {
                non_finite: true,
                ..none
            },
        ] {
            assert!(one.any(), "{one:?}");
        }
        assert!(!none.any());
        let (v, f) = m.to_inputs(&AttitudeCommand {
            roll_rad: -1.0,
            pitch_rad: 0.1,
            yaw_rate_rad_s: 5.0,
            thrust_n: 20.0,
        });
        assert!(f.roll && f.yaw_rate && f.thrust_high && !f.pitch);
        assert_eq!((v.v1, v.v3, v.v4), (-1.0, 1.0, 1.0));
        let (cmd, f) = m.from_inputs(&ControlInputs {
            v1: 0.5,
            v2: f64::NAN,
            v3: 0.0,
            v4: -0.2,
        });
        assert!(f.non_finite && f.thrust_low);
        assert_eq!((cmd.pitch_rad, cmd.thrust_n), (0.0, 0.0));
        assert!((cmd.roll_rad - 0.25).abs() < 1e-15);
        assert!(InputMapping::new(2.0, 0.5, 1.0, 10.0).is_err());
        assert!(InputMapping::new(0.5, 0.5, 0.0, 10.0).is_err());
    }

    #[test]
    fn tilts_clamp_to_their_limit_on_either_side_and_not_at_it() {
        let m = mapping();
        // Strong sideways forces of both signs: roll = asin(-F'_y / |F|), pitch = atan2(F'_x, F'_z).
        for sign in [1.0, -1.0] {
            let att = force_to_attitude(&Vec3::new(0.0, -10.0 * sign, 1.0), 0.0, &m);
            assert!(att.clamped.roll && !att.clamped.pitch, "{att:?}");
            assert_eq!(att.roll_rad, sign * m.alpha_max_rad);
            let att = force_to_attitude(&Vec3::new(10.0 * sign, 0.0, 1.0), 0.0, &m);
            assert!(att.clamped.pitch && !att.clamped.roll, "{att:?}");
            assert_eq!(att.pitch_rad, sign * m.beta_max_rad);
        }
        // A tilt exactly at the limit is inside it: no clamp, and the thrust stays |F|.
        let force = Vec3::new(1.0, -1.5, 9.0);
        let free = force_to_attitude(&force, 0.3, &m);
        assert!(!free.clamped.any() && free.roll_rad > 0.0 && free.pitch_rad > 0.0);
        let at = InputMapping::new(free.roll_rad, free.pitch_rad, 1.0, m.f_max_n).unwrap();
        assert_eq!(force_to_attitude(&force, 0.3, &at), free);
        let full = force_to_attitude(&Vec3::new(0.0, 0.0, m.f_max_n), 0.3, &m);
        assert!(
            !full.clamped.any() && full.thrust_n == m.f_max_n,
            "{full:?}"
        );
        // No force: level, no thrust (not NaN).
        let zero = force_to_attitude(&Vec3::zeros(), 0.3, &m);
        assert_eq!(
            (zero.roll_rad, zero.pitch_rad, zero.thrust_n),
            (0.0, 0.0, 0.0)
        );
    }

    #[test]
    fn each_input_is_its_value_over_its_own_scale() {
        // Four different scales, none 1, so that a swapped scale or `*` for `/` shows.
        let m = InputMapping::new(0.4, 0.25, 2.0, 16.0).unwrap();
        let cmd = AttitudeCommand {
            roll_rad: 0.1,
            pitch_rad: -0.2,
            yaw_rate_rad_s: 0.5,
            thrust_n: 4.0,
        };
        let (v, f) = m.to_inputs(&cmd);
        assert!(!f.any(), "{f:?}");
        let expected = [0.25, -0.8, 0.25, 0.25];
        for (got, want) in [v.v1, v.v2, v.v3, v.v4].iter().zip(expected) {
            assert!((got - want).abs() < 1e-15, "{v:?}");
        }
        let (back, f) = m.from_inputs(&v);
        assert!(!f.any(), "{f:?}");
        let values = |c: &AttitudeCommand| [c.roll_rad, c.pitch_rad, c.yaw_rate_rad_s, c.thrust_n];
        for (got, want) in values(&back).iter().zip(values(&cmd)) {
            assert!((got - want).abs() < 1e-15, "{back:?}");
        }
        // The intervals are closed: +-1 and 0..1 are inside, no flag.
        let edge = ControlInputs {
            v1: 1.0,
            v2: -1.0,
            v3: 1.0,
            v4: 1.0,
        };
        let (cmd, f) = m.from_inputs(&edge);
        assert!(!f.any(), "{f:?}");
        assert_eq!((cmd.roll_rad, cmd.pitch_rad), (0.4, -0.25));
        let (_, f) = m.from_inputs(&ControlInputs { v4: 0.0, ..edge });
        assert!(!f.any(), "{f:?}");
        // Each axis reports its own clamp.
        let (cmd, f) = m.from_inputs(&ControlInputs { v2: -1.5, ..edge });
        assert_eq!(
            f,
            ClampFlags {
                pitch: true,
                ..ClampFlags::default()
            }
        );
        assert_eq!(cmd.pitch_rad, -0.25);
    }

    #[test]
    fn thrust_goes_through_the_vehicles_map() {
        let m = mapping();
        let att = force_to_attitude(&Vec3::new(0.3, -0.2, 6.0), 0.4, &m);
        let curve = crate::control::thrust::ThrustCurve::new(0.6, 9.0).unwrap();
        let map = ThrustMap::Calibrated {
            curve,
            hover_thrust: curve.normalized(0.5 * GRAVITY_M_S2),
            windows: 3,
        };
        let sp = MavAttitudeSetpoint::from_attitude(&att, &map);
        // The vehicle's own curve turns the sent thrust back into the commanded force.
        let produced = curve.force_n(sp.thrust_normalized as f64);
        assert!(
            (produced - att.thrust_n).abs() < 1e-5 * att.thrust_n,
            "{produced}"
        );
        // Not f / f_max.
        let lin = MavAttitudeSetpoint::from_attitude(&att, &linear());
        assert!((sp.thrust_normalized - lin.thrust_normalized).abs() > 0.05);
        // The attitude does not depend on the map.
        assert_eq!(sp.q_ned_frd, lin.q_ned_frd);
    }

    #[test]
    fn yaw_rate_is_sent_in_frd() {
        let m = mapping();
        let att = force_to_attitude(&Vec3::new(0.0, 0.0, 5.0), 0.0, &m);
        let sp = MavAttitudeSetpoint::from_attitude(&att, &linear()).with_yaw_rate(0.3);
        assert_eq!(sp.type_mask, 3);
        assert!((sp.body_rates_frd_rad_s[2] + 0.3).abs() < 1e-7);
    }
}
