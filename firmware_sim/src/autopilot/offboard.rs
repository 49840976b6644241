//! The offboard monitor: the setpoints of SET_ATTITUDE_TARGET as PX4's mavlink_receiver takes
//! them (`handle_message_set_attitude_target`) and the offboard signal the commander judges
//! (HealthAndArmingChecks/checks/offboardCheck.cpp).
//!
//! - Every valid SET_ATTITUDE_TARGET addressed to the vehicle (or to system 0) is an offboard
//!   signal, in any mode: the signal is there while the newest is younger than
//!   `COM_OF_LOSS_T`. One fresh setpoint is all OFFBOARD needs.
//! - With an attitude (type_mask bit 7 clear): the quaternion is used as sent, roll and pitch
//!   rates are ignored, the yaw rate (bit 3 clear) is a feed-forward. The thrust is the
//!   normalized `thrust`, `-thrust_body[2]` with THRUST_BODY_SET, and 0 with THROTTLE_IGNORE.
//! - Without an attitude but with roll and pitch rates (bits 0 and 1 clear): a body-rate
//!   setpoint (the identified model flies it through an attitude that integrates the rates).
//! - The command link takes the newest setpoint at `link.command_rate_hz` and holds it.

use skyhook_core::frames::world_flu_from_q_ned_frd;
use skyhook_core::link::common::{AttitudeTargetTypemask, SET_ATTITUDE_TARGET_DATA};

/// An offboard setpoint as the autopilot flies it (world frame, z up).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum OffboardSetpoint {
    /// Attitude and collective thrust.
    Attitude {
        /// Desired roll (rad).
        roll_rad: f64,
        /// Desired pitch (rad).
        pitch_rad: f64,
        /// Desired yaw (rad, world frame).
        yaw_rad: f64,
        /// Yaw-rate feed-forward about world up (rad/s).
        yaw_rate_ff_rad_s: f64,
        /// Normalized collective thrust in [0, 1], unscaled to the motors.
        thrust: f64,
    },
    /// Body rates and collective thrust.
    Rates {
        /// Body roll rate, FLU (rad/s).
        roll_rate_rad_s: f64,
        /// Body pitch rate, FLU (rad/s).
        pitch_rate_rad_s: f64,
        /// Body yaw rate, FLU (rad/s).
        yaw_rate_rad_s: f64,
        /// Normalized collective thrust in [0, 1].
        thrust: f64,
    },
}

impl OffboardSetpoint {
    /// The normalized thrust.
    pub fn thrust(&self) -> f64 {
        match self {
            OffboardSetpoint::Attitude { thrust, .. } | OffboardSetpoint::Rates { thrust, .. } => {
                *thrust
            }
        }
    }
}

/// The setpoint of a SET_ATTITUDE_TARGET, or `None` when PX4 would publish nothing usable:
/// neither an attitude nor roll and pitch rates, or non-finite values.
pub fn parse_attitude_target(s: &SET_ATTITUDE_TARGET_DATA) -> Option<OffboardSetpoint> {
    type M = AttitudeTargetTypemask;
    let mask = s.type_mask;
    let attitude = !mask.contains(M::ATTITUDE_TARGET_TYPEMASK_ATTITUDE_IGNORE);
    let rates = !mask.contains(M::ATTITUDE_TARGET_TYPEMASK_BODY_ROLL_RATE_IGNORE)
        && !mask.contains(M::ATTITUDE_TARGET_TYPEMASK_BODY_PITCH_RATE_IGNORE);
    let thrust = if mask.contains(M::ATTITUDE_TARGET_TYPEMASK_THRUST_BODY_SET) {
        -f64::from(s.thrust_body[2])
    } else if mask.contains(M::ATTITUDE_TARGET_TYPEMASK_THROTTLE_IGNORE) {
        0.0
    } else {
        f64::from(s.thrust)
    };
    if !thrust.is_finite() {
        return None;
    }
    let thrust = thrust.clamp(0.0, 1.0);
    let yaw_rate_used = !mask.contains(M::ATTITUDE_TARGET_TYPEMASK_BODY_YAW_RATE_IGNORE);
    // FRD rates are about body forward, right, down: FLU is (x, -y, -z).
    let yaw_rate = if yaw_rate_used {
        -f64::from(s.body_yaw_rate)
    } else {
        0.0
    };
    if !yaw_rate.is_finite() {
        return None;
    }
    if attitude {
        let rot = world_flu_from_q_ned_frd(s.q)?;
        let (roll, pitch, yaw) = rot.euler_angles();
        Some(OffboardSetpoint::Attitude {
            roll_rad: roll,
            pitch_rad: pitch,
            yaw_rad: yaw,
            yaw_rate_ff_rad_s: yaw_rate,
            thrust,
        })
    } else if rates {
        let (p, q) = (f64::from(s.body_roll_rate), -f64::from(s.body_pitch_rate));
        if !(p.is_finite() && q.is_finite()) {
            return None;
        }
        Some(OffboardSetpoint::Rates {
            roll_rate_rad_s: p,
            pitch_rate_rad_s: q,
            yaw_rate_rad_s: yaw_rate,
            thrust,
        })
    } else {
        None
    }
}

/// The offboard signal and the setpoint the command link delivers.
#[derive(Debug, Clone, PartialEq)]
pub struct OffboardMonitor {
    last_signal_s: Option<f64>,
    pending: Option<OffboardSetpoint>,
    applied: Option<OffboardSetpoint>,
    command_rate_hz: f64,
    next_sample_s: f64,
    ignored: u64,
}

impl OffboardMonitor {
    /// A monitor whose command link delivers at `command_rate_hz` (0: on arrival).
    pub fn new(command_rate_hz: f64) -> OffboardMonitor {
        OffboardMonitor {
            last_signal_s: None,
            pending: None,
            applied: None,
            command_rate_hz,
            next_sample_s: 0.0,
            ignored: 0,
        }
    }

    /// A SET_ATTITUDE_TARGET for this vehicle arrived at `now_s`.
    pub fn on_attitude_target(&mut self, now_s: f64, s: &SET_ATTITUDE_TARGET_DATA) {
        match parse_attitude_target(s) {
            Some(sp) => {
                self.last_signal_s = Some(now_s);
                self.pending = Some(sp);
            }
            None => self.ignored += 1,
        }
    }

    /// The offboard signal is there at `now_s`: a setpoint younger than `loss_timeout_s`
    /// (COM_OF_LOSS_T).
    pub fn signal(&self, now_s: f64, loss_timeout_s: f64) -> bool {
        self.last_signal_s
            .is_some_and(|t| now_s < t + loss_timeout_s)
    }

    /// When the newest valid setpoint arrived (s).
    pub fn last_signal_s(&self) -> Option<f64> {
        self.last_signal_s
    }

    /// Setpoints PX4 would not use (neither attitude nor rates, or non-finite).
    pub fn ignored(&self) -> u64 {
        self.ignored
    }

    /// Samples the command link at `now_s` and returns the setpoint in effect.
    pub fn sample(&mut self, now_s: f64) -> Option<OffboardSetpoint> {
        if self.command_rate_hz > 0.0 {
            if now_s + 1e-12 >= self.next_sample_s {
                self.applied = self.pending;
                let period = 1.0 / self.command_rate_hz;
                self.next_sample_s += period;
                if self.next_sample_s <= now_s {
                    self.next_sample_s = now_s + period;
                }
            }
        } else {
            self.applied = self.pending;
        }
        self.applied
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn target(mask: AttitudeTargetTypemask) -> SET_ATTITUDE_TARGET_DATA {
        SET_ATTITUDE_TARGET_DATA {
            q: [1.0, 0.0, 0.0, 0.0],
            thrust: 0.6,
            type_mask: mask,
            body_roll_rate: 0.1,
            body_pitch_rate: 0.2,
            body_yaw_rate: 0.3,
            ..Default::default()
        }
    }

    #[test]
    fn thrust_and_rates_are_read_as_px4_reads_them() {
        type M = AttitudeTargetTypemask;
        let sp =
            parse_attitude_target(&target(M::ATTITUDE_TARGET_TYPEMASK_THROTTLE_IGNORE)).unwrap();
        assert_eq!(
            sp.thrust(),
            0.0,
            "THROTTLE_IGNORE: no thrust, not the previous one"
        );
        let OffboardSetpoint::Attitude {
            yaw_rad,
            yaw_rate_ff_rad_s,
            ..
        } = parse_attitude_target(&target(M::empty())).unwrap()
        else {
            panic!()
        };
        // NED identity is world yaw +90 deg; the FRD yaw rate 0.3 is -0.3 about world up.
        assert!((yaw_rad - std::f64::consts::FRAC_PI_2).abs() < 1e-9);
        assert!((yaw_rate_ff_rad_s + 0.3).abs() < 1e-6);
        let rates = parse_attitude_target(&target(M::ATTITUDE_TARGET_TYPEMASK_ATTITUDE_IGNORE));
        assert!(matches!(rates, Some(OffboardSetpoint::Rates { .. })));
        let nothing = parse_attitude_target(&target(
            M::ATTITUDE_TARGET_TYPEMASK_ATTITUDE_IGNORE
                | M::ATTITUDE_TARGET_TYPEMASK_BODY_ROLL_RATE_IGNORE,
        ));
        assert_eq!(nothing, None);
    }

    #[test]
    fn one_fresh_setpoint_is_a_signal_for_com_of_loss_t() {
        let mut m = OffboardMonitor::new(0.0);
        assert!(!m.signal(0.0, 1.0));
        m.on_attitude_target(2.0, &target(AttitudeTargetTypemask::empty()));
        assert!(m.signal(2.0, 1.0));
        assert!(m.signal(2.99, 1.0));
        assert!(!m.signal(3.0, 1.0));
    }
}
