//! Estimator health from ESTIMATOR_STATUS: the flags a vehicle reports ([`EstimatorReport`],
//! kept in the registry) and the ground-start preflight's judgement of them
//! ([`judge_estimator`]).
//!
//! PX4 streams ESTIMATOR_STATUS at 1 Hz on an onboard link with `flags` = EKF2's
//! `solution_status_flags` (src/modules/mavlink/streams/ESTIMATOR_STATUS.hpp), set in
//! `Ekf::get_ekf_soln_status` (src/modules/ekf2/EKF/ekf_helper.cpp): ATTITUDE when the
//! attitude is valid, POS_HORIZ_REL when the local horizontal position is (indoors: vision
//! position fused), POS_VERT_ABS while vertical aiding is active (vision height), ACCEL_ERROR
//! on bad vertical accelerometer data or clipping, GPS_GLITCH on GNSS innovation failures.
//! CONST_POS_MODE is no fault on the floor: PX4 sets it whenever the vehicle is at rest
//! (`vehicle_at_rest`), vision or not, so it is not judged. Pure: no I/O, no clock.

use crate::gateway::outcome::PreflightFailure;
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};
use std::fmt;

/// One flag of ESTIMATOR_STATUS (MAVLink's `ESTIMATOR_STATUS_FLAGS`). JSON: snake_case.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum EstimatorFlag {
    /// ESTIMATOR_ATTITUDE (1): the attitude estimate is good.
    Attitude,
    /// ESTIMATOR_VELOCITY_HORIZ (2).
    VelocityHoriz,
    /// ESTIMATOR_VELOCITY_VERT (4).
    VelocityVert,
    /// ESTIMATOR_POS_HORIZ_REL (8): the relative horizontal position estimate is good.
    PosHorizRel,
    /// ESTIMATOR_POS_HORIZ_ABS (16).
    PosHorizAbs,
    /// ESTIMATOR_POS_VERT_ABS (32): the vertical position estimate is good.
    PosVertAbs,
    /// ESTIMATOR_POS_VERT_AGL (64).
    PosVertAgl,
    /// ESTIMATOR_CONST_POS_MODE (128).
    ConstPosMode,
    /// ESTIMATOR_PRED_POS_HORIZ_REL (256).
    PredPosHorizRel,
    /// ESTIMATOR_PRED_POS_HORIZ_ABS (512).
    PredPosHorizAbs,
    /// ESTIMATOR_GPS_GLITCH (1024): a GNSS glitch.
    GpsGlitch,
    /// ESTIMATOR_ACCEL_ERROR (2048): bad accelerometer data.
    AccelError,
}

impl EstimatorFlag {
    /// The flags preflight requires: attitude, horizontal position (relative), vertical
    /// position.
    pub const REQUIRED: [EstimatorFlag; 3] = [
        EstimatorFlag::Attitude,
        EstimatorFlag::PosHorizRel,
        EstimatorFlag::PosVertAbs,
    ];

    /// The flags preflight refuses: the estimator's own fault reports.
    pub const FAULTS: [EstimatorFlag; 2] = [EstimatorFlag::AccelError, EstimatorFlag::GpsGlitch];

    /// The flag's bit in ESTIMATOR_STATUS.flags.
    pub fn bit(self) -> u16 {
        1 << (self as u16)
    }

    /// MAVLink's name of the flag.
    pub fn mavlink_name(self) -> &'static str {
        match self {
            EstimatorFlag::Attitude => "ESTIMATOR_ATTITUDE",
            EstimatorFlag::VelocityHoriz => "ESTIMATOR_VELOCITY_HORIZ",
            EstimatorFlag::VelocityVert => "ESTIMATOR_VELOCITY_VERT",
            EstimatorFlag::PosHorizRel => "ESTIMATOR_POS_HORIZ_REL",
            EstimatorFlag::PosHorizAbs => "ESTIMATOR_POS_HORIZ_ABS",
            EstimatorFlag::PosVertAbs => "ESTIMATOR_POS_VERT_ABS",
            EstimatorFlag::PosVertAgl => "ESTIMATOR_POS_VERT_AGL",
            EstimatorFlag::ConstPosMode => "ESTIMATOR_CONST_POS_MODE",
            EstimatorFlag::PredPosHorizRel => "ESTIMATOR_PRED_POS_HORIZ_REL",
            EstimatorFlag::PredPosHorizAbs => "ESTIMATOR_PRED_POS_HORIZ_ABS",
            EstimatorFlag::GpsGlitch => "ESTIMATOR_GPS_GLITCH",
            EstimatorFlag::AccelError => "ESTIMATOR_ACCEL_ERROR",
        }
    }
}

impl fmt::Display for EstimatorFlag {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.mavlink_name())
    }
}

/// The last ESTIMATOR_STATUS of a vehicle.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct EstimatorReport {
    /// ESTIMATOR_STATUS.flags as sent.
    pub flags: u16,
    /// When it arrived (s, gateway clock).
    pub at_s: f64,
}

impl EstimatorReport {
    /// True when `flag` is set.
    pub fn has(&self, flag: EstimatorFlag) -> bool {
        self.flags & flag.bit() != 0
    }
}

/// The estimator's judgement for one vehicle.
#[derive(Debug, Clone, PartialEq)]
pub enum EstimatorVerdict {
    /// Every required flag, no fault.
    Healthy,
    /// Not healthy (yet): preflight waits for it until its timeout.
    Unhealthy(PreflightFailure),
}

/// Judges vehicle `vehicle`'s last report at `now_s` (s): a report older than `max_age_s`
/// (s) counts as none (PX4 streams one a second).
pub fn judge_estimator(
    vehicle: usize,
    report: Option<&EstimatorReport>,
    now_s: f64,
    max_age_s: f64,
) -> EstimatorVerdict {
    let Some(r) = report.filter(|r| now_s - r.at_s <= max_age_s) else {
        return EstimatorVerdict::Unhealthy(PreflightFailure::NoEstimatorStatus { vehicle });
    };
    let missing: Vec<EstimatorFlag> = EstimatorFlag::REQUIRED
        .into_iter()
        .filter(|f| !r.has(*f))
        .collect();
    let faults: Vec<EstimatorFlag> = EstimatorFlag::FAULTS
        .into_iter()
        .filter(|f| r.has(*f))
        .collect();
    if missing.is_empty() && faults.is_empty() {
        EstimatorVerdict::Healthy
    } else {
        EstimatorVerdict::Unhealthy(PreflightFailure::EstimatorUnhealthy {
            vehicle,
            missing,
            faults,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use mavlink::dialects::common::EstimatorStatusFlags as E;

    #[test]
    fn bits_are_mavlinks() {
        for (flag, mav) in [
            (EstimatorFlag::Attitude, E::ESTIMATOR_ATTITUDE),
            (EstimatorFlag::VelocityHoriz, E::ESTIMATOR_VELOCITY_HORIZ),
            (EstimatorFlag::VelocityVert, E::ESTIMATOR_VELOCITY_VERT),
            (EstimatorFlag::PosHorizRel, E::ESTIMATOR_POS_HORIZ_REL),
            (EstimatorFlag::PosHorizAbs, E::ESTIMATOR_POS_HORIZ_ABS),
            (EstimatorFlag::PosVertAbs, E::ESTIMATOR_POS_VERT_ABS),
            (EstimatorFlag::PosVertAgl, E::ESTIMATOR_POS_VERT_AGL),
            (EstimatorFlag::ConstPosMode, E::ESTIMATOR_CONST_POS_MODE),
            (
                EstimatorFlag::PredPosHorizRel,
                E::ESTIMATOR_PRED_POS_HORIZ_REL,
            ),
            (
                EstimatorFlag::PredPosHorizAbs,
                E::ESTIMATOR_PRED_POS_HORIZ_ABS,
            ),
            (EstimatorFlag::GpsGlitch, E::ESTIMATOR_GPS_GLITCH),
            (EstimatorFlag::AccelError, E::ESTIMATOR_ACCEL_ERROR),
        ] {
            assert_eq!(flag.bit(), mav.bits(), "{flag}");
        }
    }

    fn report(flags: E) -> EstimatorReport {
        EstimatorReport {
            flags: flags.bits(),
            at_s: 10.0,
        }
    }

    #[test]
    fn healthy_needs_attitude_and_both_positions_and_no_fault() {
        let good = E::ESTIMATOR_ATTITUDE
            | E::ESTIMATOR_POS_HORIZ_REL
            | E::ESTIMATOR_POS_VERT_ABS
            | E::ESTIMATOR_VELOCITY_VERT;
        assert_eq!(
            judge_estimator(0, Some(&report(good)), 10.5, 3.0),
            EstimatorVerdict::Healthy
        );
        // At rest PX4 reports CONST_POS_MODE with vision: not a fault.
        assert_eq!(
            judge_estimator(
                0,
                Some(&report(good | E::ESTIMATOR_CONST_POS_MODE)),
                10.5,
                3.0
            ),
            EstimatorVerdict::Healthy
        );
        // No vision: no horizontal position.
        let no_vision = E::ESTIMATOR_ATTITUDE | E::ESTIMATOR_POS_VERT_ABS;
        assert_eq!(
            judge_estimator(1, Some(&report(no_vision)), 10.5, 3.0),
            EstimatorVerdict::Unhealthy(PreflightFailure::EstimatorUnhealthy {
                vehicle: 1,
                missing: vec![EstimatorFlag::PosHorizRel],
                faults: vec![],
            })
        );
        assert_eq!(
            judge_estimator(2, Some(&report(E::empty())), 10.5, 3.0),
            EstimatorVerdict::Unhealthy(PreflightFailure::EstimatorUnhealthy {
                vehicle: 2,
                missing: EstimatorFlag::REQUIRED.to_vec(),
                faults: vec![],
            })
        );
        assert_eq!(
            judge_estimator(0, Some(&report(good | E::ESTIMATOR_ACCEL_ERROR)), 10.5, 3.0),
            EstimatorVerdict::Unhealthy(PreflightFailure::EstimatorUnhealthy {
                vehicle: 0,
                missing: vec![],
                faults: vec![EstimatorFlag::AccelError],
            })
        );
    }

    #[test]
    fn no_report_or_an_old_one_is_no_status() {
        let none = EstimatorVerdict::Unhealthy(PreflightFailure::NoEstimatorStatus { vehicle: 2 });
        assert_eq!(judge_estimator(2, None, 10.0, 3.0), none);
        let good = E::ESTIMATOR_ATTITUDE | E::ESTIMATOR_POS_HORIZ_REL | E::ESTIMATOR_POS_VERT_ABS;
        assert_eq!(judge_estimator(2, Some(&report(good)), 13.01, 3.0), none);
        assert_eq!(
            judge_estimator(2, Some(&report(good)), 13.0, 3.0),
            EstimatorVerdict::Healthy
        );
    }
}
