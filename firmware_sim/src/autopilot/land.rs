//! PX4's multicopter land detector (src/modules/land_detector/MulticopterLandDetector.cpp), from
//! what the vehicle knows: its thrust command, its estimated velocity and rotation, the
//! accelerometer. Three states in a row, each held for `LNDMC_TRIG_TIME / 3` before the next:
//! ground contact (low thrust, no vertical or horizontal movement, and in a climb-rate mode a
//! commanded descent until landed), maybe landed (minimal thrust, no rotation, not in free
//! fall, ground contact), landed. Leaving any
//! state is immediate. Disarmed is landed.

use super::estimator::VehicleEstimate;

/// Vertical speed setpoint above which a climb-rate mode counts as descending (m/s; PX4's
/// `DESCENT_TRAJECTORY_VZ_THRESHOLD`, whose value the stored PX4 sources did not show: taken
/// below every landing speed PX4 flies, MPC_LAND_CRWL 0.3 m/s included).
pub const DESCENT_SPEED_M_S: f64 = 0.1;

/// Specific force under which the vehicle is in free fall (m/s^2).
const FREEFALL_M_S2: f64 = 2.0;

/// Free fall must last this long to count (s).
const FREEFALL_TRIGGER_S: f64 = 0.3;

/// PX4's systemlib Hysteresis with only a false-to-true delay: true after the condition has
/// held for the delay, false at once.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Hysteresis {
    state: bool,
    since_s: Option<f64>,
}

impl Hysteresis {
    fn new(state: bool) -> Hysteresis {
        Hysteresis {
            state,
            since_s: None,
        }
    }

    fn update(&mut self, now_s: f64, condition: bool, delay_s: f64) -> bool {
        if !condition {
            self.state = false;
            self.since_s = None;
        } else if !self.state {
            let since = *self.since_s.get_or_insert(now_s);
            if now_s - since >= delay_s - 1e-9 {
                self.state = true;
            }
        }
        self.state
    }
}

/// The detector's thresholds of the moment (the parameters in use).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LandParams {
    /// `LNDMC_TRIG_TIME` (s).
    pub trigger_time_s: f64,
    /// `LNDMC_Z_VEL_MAX` (m/s).
    pub max_vertical_speed_m_s: f64,
    /// `LNDMC_XY_VEL_MAX` (m/s).
    pub max_horizontal_speed_m_s: f64,
    /// `LNDMC_ROT_MAX` (rad/s).
    pub max_rotation_rad_s: f64,
    /// `MPC_THR_HOVER`.
    pub hover_thrust: f64,
    /// `MPC_THR_MIN`.
    pub min_thrust: f64,
    /// `MPC_MANTHR_MIN`.
    pub min_manual_thrust: f64,
}

/// What the vehicle commands, for the detector.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LandInputs {
    /// Armed.
    pub armed: bool,
    /// Collective thrust command (normalized, before the thrust model).
    pub thrust: f64,
    /// The mode controls the climb rate.
    pub climb_rate_mode: bool,
    /// A climb-rate mode commands a descent faster than [`DESCENT_SPEED_M_S`].
    pub commanded_descent: bool,
}

/// The detector's output.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LandState {
    /// Ground contact.
    pub ground_contact: bool,
    /// Maybe landed.
    pub maybe_landed: bool,
    /// Landed.
    pub landed: bool,
}

/// The land detector of one vehicle.
#[derive(Debug, Clone, PartialEq)]
pub struct LandDetector {
    ground_contact: Hysteresis,
    maybe_landed: Hysteresis,
    landed: Hysteresis,
    freefall: Hysteresis,
}

impl LandDetector {
    /// A detector that starts `landed` or flying.
    pub fn new(landed: bool) -> LandDetector {
        LandDetector {
            ground_contact: Hysteresis::new(landed),
            maybe_landed: Hysteresis::new(landed),
            landed: Hysteresis::new(landed),
            freefall: Hysteresis::new(false),
        }
    }

    /// The current state.
    pub fn state(&self) -> LandState {
        LandState {
            ground_contact: self.ground_contact.state,
            maybe_landed: self.maybe_landed.state,
            landed: self.landed.state,
        }
    }

    /// One detector update at `now_s`.
    pub fn update(
        &mut self,
        now_s: f64,
        est: &VehicleEstimate,
        input: &LandInputs,
        p: &LandParams,
    ) -> LandState {
        let third = p.trigger_time_s / 3.0;
        let free = self.freefall.update(
            now_s,
            est.specific_force_m_s2 < FREEFALL_M_S2,
            FREEFALL_TRIGGER_S,
        );
        let contact = self.ground_contact_now(est, input, p);
        self.ground_contact.update(now_s, contact, third);
        let maybe = self.maybe_landed_now(est, input, p, free);
        self.maybe_landed.update(now_s, maybe, third);
        let landed = !input.armed || self.maybe_landed.state;
        self.landed
            .update(now_s, landed, if input.armed { third } else { 0.0 });
        self.state()
    }

    fn ground_contact_now(
        &self,
        est: &VehicleEstimate,
        input: &LandInputs,
        p: &LandParams,
    ) -> bool {
        if !input.armed {
            return true;
        }
        let mut vz_max = p.max_vertical_speed_m_s;
        if self.maybe_landed.state {
            vz_max *= 2.5;
        }
        // The vertical speed is always estimated (barometer or vision).
        let vertical_movement = est.velocity_m_s.z.abs() > vz_max;
        let horizontal_movement =
            est.local_position_valid && est.velocity_m_s.xy().norm() > p.max_horizontal_speed_m_s;
        // Low thrust: 60 % of the range between minimum and hover (a hover thrust estimate is
        // available in flight, MPC_USE_HTE).
        let low_thrust = input.thrust <= p.min_thrust + (p.hover_thrust - p.min_thrust) * 0.6;
        let mut contact = low_thrust;
        if input.climb_rate_mode && !self.maybe_landed.state && !self.landed.state {
            contact &= input.commanded_descent;
        }
        contact && !horizontal_movement && !vertical_movement
    }

    fn maybe_landed_now(
        &self,
        est: &VehicleEstimate,
        input: &LandInputs,
        p: &LandParams,
        freefall: bool,
    ) -> bool {
        if !input.armed {
            return true;
        }
        let min_thrust = if input.climb_rate_mode {
            p.min_thrust + (p.hover_thrust - p.min_thrust) * 0.1
        } else {
            p.min_manual_thrust + 0.01
        };
        if input.thrust > min_thrust || freefall {
            return false;
        }
        let mut rot_max = p.max_rotation_rad_s;
        if self.maybe_landed.state {
            rot_max *= 2.5;
        }
        if est.rates_body_rad_s.xy().norm() > rot_max {
            return false;
        }
        // The vertical speed is always estimated here (barometer or vision), so ground contact
        // decides; PX4 without one would wait 8 s of minimal thrust instead.
        self.ground_contact.state
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::physics::RigidBody;
    use nalgebra::{UnitQuaternion, Vector3};

    fn params() -> LandParams {
        LandParams {
            trigger_time_s: 1.0,
            max_vertical_speed_m_s: 0.5,
            max_horizontal_speed_m_s: 1.5,
            max_rotation_rad_s: 20f64.to_radians(),
            hover_thrust: 0.5,
            min_thrust: 0.08,
            min_manual_thrust: 0.08,
        }
    }

    fn still() -> VehicleEstimate {
        VehicleEstimate::at_rest(
            &RigidBody::at_rest(Vector3::zeros(), UnitQuaternion::identity()),
            true,
        )
    }

    #[test]
    fn disarmed_is_landed_and_thrust_takes_off_at_once() {
        let mut d = LandDetector::new(false);
        let p = params();
        let idle = LandInputs {
            armed: false,
            thrust: 0.0,
            climb_rate_mode: true,
            commanded_descent: false,
        };
        assert!(
            d.update(0.0, &still(), &idle, &p).landed,
            "disarmed: landed at once"
        );
        // After a while disarmed every state holds, so arming at idle stays landed.
        for k in 1..400 {
            d.update(k as f64 * 0.004, &still(), &idle, &p);
        }
        let armed_idle = LandInputs {
            armed: true,
            ..idle
        };
        assert!(
            d.update(1.6, &still(), &armed_idle, &p).landed,
            "stays landed at idle"
        );
        let thrust = LandInputs {
            thrust: 0.5,
            climb_rate_mode: false,
            ..armed_idle
        };
        assert!(
            !d.update(1.61, &still(), &thrust, &p).landed,
            "takeoff at once"
        );
    }

    #[test]
    fn landing_takes_the_trigger_time_through_three_states() {
        let mut d = LandDetector::new(false);
        let p = params();
        let low = LandInputs {
            armed: true,
            thrust: 0.05,
            climb_rate_mode: true,
            commanded_descent: true,
        };
        let mut t = 0.0;
        let mut landed_at = None;
        while t < 2.0 {
            if d.update(t, &still(), &low, &p).landed && landed_at.is_none() {
                landed_at = Some(t);
            }
            t += 0.004;
        }
        let at = landed_at.expect("landed");
        assert!((0.9..1.1).contains(&at), "landed after {at} s");
        // Without a commanded descent a climb-rate mode does not find ground contact.
        let mut d = LandDetector::new(false);
        let hold = LandInputs {
            commanded_descent: false,
            ..low
        };
        for k in 0..500 {
            assert!(
                !d.update(k as f64 * 0.004, &still(), &hold, &p)
                    .ground_contact
            );
        }
    }
}
