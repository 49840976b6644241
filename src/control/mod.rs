//! Control of the team (paper Sects. 4, 5.2 and 6.1; docs/DESIGN.md Sects. 6, 8, 9).
//!
//! Pure library code: no I/O, no clock, no async. Every `update` takes the time step `dt_s` (s)
//! from its caller, so the gateway and the simulator drive the same code at any speed.
//!
//! # The per-robot law (eqs. 10-15), with (14) written correctly
//! Robot i sits at `q_i`, wants `q_i^d`, and hangs from attachment point `p_i` of a payload whose
//! other attachments are `p_j, p_k` (j < k). With `A_i = [p_i - p_j, p_i - p_k, e3]` the cone
//! coordinates are `eta_i = A_i^{-1} (q_i - p_i)` (eq. 10) and the pose is unique while every
//! `eta_ij > 0` (Proposition 1). The law picks the robot velocity `u = dq_i/dt` as
//!
//! ```text
//! u = argmin |K q_e - u|^2                       q_e = q_i^d - q_i, K = diag(k) > 0   (15)
//!     s.t.  q_e^T K u >= 0                                                            (12)
//!           d(eta_ij)/dt >= 0   for eta_ij < delta                                    (13)
//! d(eta_i)/dt = A_i^{-1} (u - dp_i/dt - dA_i/dt eta_i),  dA_i/dt = [dp_i - dp_j, dp_i - dp_k, 0]
//! dp_m/dt     = v_C + omega x (p_m - r)
//! ```
//!
//! (13) is a row of `A_i^{-1}(...)`, not a component of `dq_i` as the paper's (14) prints it. The
//! QP has three unknowns and at most four rows; [`qp`] solves it exactly by active-set
//! enumeration. [`law::RobotLaw`] builds and solves it from robot i's own position and goal and
//! the payload's pose and velocity only (decentralized); [`estimator`] gives that velocity from
//! timestamped motion-capture poses.
//!
//! # Coordinated path following (Sect. 5.2)
//! [`path::PathFollower`] interpolates the planned configurations `q^k` in R^9, finds the closest
//! point `s*`, looks ahead by `ds = v_path dt` and sweeps forward past infeasible goals.
//!
//! # Vehicle setpoints (Sect. 6.1, eqs. 16-17)
//! [`pid`] turns position / velocity errors into a world force with gravity and cable-load
//! feed-forward; [`setpoint`] turns that force into roll, pitch and thrust (eq. 17), into the
//! identified inputs `v = (v1..v4)` (eq. 16), and into a MAVLink `SET_ATTITUDE_TARGET`-ready
//! NED/FRD quaternion with normalized thrust through the vehicle's [`thrust::ThrustMap`]
//! (PX4's thrust is not force: the map is learned per vehicle in hover).

pub mod estimator;
pub mod law;
pub mod path;
pub mod pid;
pub mod qp;
pub mod setpoint;
pub mod thrust;

pub use estimator::{PayloadTwist, SampleOutcome, VelocityEstimator};
pub use law::{
    ActiveConstraints, ConeKinematics, LawSettings, LawStatus, PayloadState, RobotCommand,
    RobotLaw, RobotState,
};
pub use path::{PathFollower, PathTarget};
pub use pid::{PidGains, PositionPid, VehicleController, VehicleSetpoint, VehicleState};
pub use qp::{ActiveSet, Qp3, QpError, QpOutcome, QpSolution};
pub use setpoint::{
    AttitudeThrust, ClampFlags, ControlInputs, InputMapping, MavAttitudeSetpoint, force_to_attitude,
};
pub use thrust::{
    HoverCalibration, HoverSample, HoverThrustEstimator, ThrustCurve, ThrustMap, seen_curve_factor,
};

use crate::mechanics::InputError;

/// Bad input to a control object (as opposed to a physical situation such as a stalled robot,
/// which is a status in the command).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ControlError {
    /// A NaN or infinite position, velocity or gain, named by field.
    #[error(transparent)]
    Input(#[from] InputError),
    /// The time step is not a positive finite number of seconds.
    #[error("`dt_s` must be positive and finite, got {dt_s}")]
    TimeStep {
        /// The offending time step (s).
        dt_s: f64,
    },
    /// A parameter is outside its range.
    #[error("`{field}`: {reason}")]
    Parameter {
        /// Which parameter, e.g. `robot` or `gain_k[1]`.
        field: &'static str,
        /// What is wrong with it.
        reason: String,
    },
    /// A path needs at least one waypoint.
    #[error("a path needs at least one waypoint")]
    EmptyPath,
}

/// Checks a time step (s): positive and finite.
pub(crate) fn check_dt(dt_s: f64) -> Result<(), ControlError> {
    if dt_s.is_finite() && dt_s > 0.0 {
        Ok(())
    } else {
        Err(ControlError::TimeStep { dt_s })
    }
}

/// Checks that a parameter is positive and finite.
pub(crate) fn check_positive(field: &'static str, value: f64) -> Result<(), ControlError> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(ControlError::Parameter {
            field,
            reason: format!("must be positive and finite, got {value}"),
        })
    }
}

/// Shared fixtures of the control unit tests.
#[cfg(test)]
pub(crate) mod test_support {
    use crate::mechanics::inverse::{InverseParams, InverseSolution, solve_inverse};
    use crate::mechanics::{Payload, Pose};

    /// The robots that hold `payload` at `pose` with the free parameters (-0.4, -0.3, -0.3),
    /// well inside their cones.
    pub fn held_at(payload: &Payload, pose: &Pose) -> InverseSolution {
        *solve_inverse(
            payload,
            pose,
            &InverseParams::from_array([-0.4, -0.3, -0.3]),
        )
        .unwrap()
        .solution()
        .unwrap()
    }
}
