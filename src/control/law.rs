//! The decentralized per-robot control law (eq. 15, docs/DESIGN.md Sect. 6).
//!
//! Robot i's law sees only its own position `q_i`, its goal `q_i^d`, and the payload's attachment
//! points, centre of mass and twist. It returns the commanded velocity
//!
//! ```text
//! u = argmin |u* - u|^2,  u* = sat(K q_e),  q_e = q_i^d - q_i
//!     s.t.  (12)  (K q_e)^T u >= 0
//!           (13)  a_j^T u >= a_j^T c + min(0, (delta - eta_ij) / dt)    for the guarded j
//! ```
//!
//! where `a_j^T` is row j of `A_i^{-1}` and `c = dp_i/dt + dA_i/dt eta_i`, so that
//! `a_j^T (u - c) = d(eta_ij)/dt` ([`ConeKinematics`]). `sat` scales `K q_e` down to the speed
//! limit (the direction, hence (12), is unchanged).
//!
//! Which rows are guarded:
//! - paper mode (`cone_lookahead = false`): the rows with `eta_ij < delta`, bound `a_j^T c`:
//!   exactly (13), `d(eta_ij)/dt >= 0`.
//! - look-ahead mode (default): all three rows. Below delta the bound is the same (13); at or
//!   above delta it is `d(eta_ij)/dt >= (delta - eta_ij)/dt`, which lets eta fall to delta in one
//!   control step but not past it. As `dt -> 0` this is the paper's law; at the paper's 20 Hz it
//!   keeps a step of the discrete loop from jumping through the guard band.
//!
//! If the rows admit no velocity (possible only when the payload moves: with a payload at rest
//! `u = 0` is always admissible), the cone rows are evaluated for the payload at rest (`c = 0`,
//! the quasi-static law) and (12) is kept, so `u = 0` is admissible again; the status says
//! [`LawStatus::PayloadMotionIgnored`]. Dropping (12) instead lets the robots chase a payload
//! motion they cause themselves: in the 180 deg turn of `tests/control_law.rs` that doubled the
//! error over 37 s and ended outside the cones.
//!
//! With the payload at rest, `u = 0` is feasible and the optimum is the projection of `u*` onto
//! the feasible cone, so `u*^T u >= |u|^2`: (12) then holds with margin and never binds, and the
//! discrete Lyapunov step `V_K(q + u dt) - V_K(q) <= -dt |u|^2 (1 - dt max(k)/2)` with
//! `V_K = q_e^T K q_e / 2` is negative. (The paper's `V = q_e^T q_e / 2` is only monotone for
//! `K = k I`: `q_e^T K u >= 0` does not imply `q_e^T u >= 0` for a general diagonal K.)

use super::estimator::PayloadTwist;
use super::qp::{ActiveSet, MAX_CONSTRAINTS, Qp3, QpOutcome};
use super::{ControlError, check_dt, check_positive};
use crate::config::{ControlConfig, LimitsConfig};
use crate::mechanics::cone::{cone_matrix, others};
use crate::mechanics::{Payload, Pose, Vec3, check_points};
use nalgebra::Matrix3;
use serde::Serialize;

/// Smallest `|det A_i| / (|p_i - p_j| |p_i - p_k|)` (the sine of the payload plane's tilt from
/// vertical, roughly) for which the cone coordinates are computed.
const MIN_CONE_CONDITION: f64 = 1e-9;

/// The command counts as zero for the stall verdict when |u| <= this times |u*|.
pub const STALL_RATIO: f64 = 1e-6;

/// The payload as the law sees it: attachment points and centre of mass in W, and its twist.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PayloadState {
    /// Attachment points p_1, p_2, p_3 in W (m).
    pub attachments_m: [Vec3; 3],
    /// Centre of mass r in W (m).
    pub com_m: Vec3,
    /// Linear velocity of C and angular velocity, both in W.
    pub twist: PayloadTwist,
}

impl PayloadState {
    /// The state of `payload` at `pose` moving with `twist`.
    pub fn new(payload: &Payload, pose: &Pose, twist: PayloadTwist) -> PayloadState {
        PayloadState {
            attachments_m: payload.attachments_world(pose),
            com_m: pose.position_m,
            twist,
        }
    }

    /// Velocity of attachment point m: `dp_m/dt = v_C + omega x (p_m - r)` (m/s).
    pub fn attachment_velocity(&self, m: usize) -> Vec3 {
        self.twist.velocity_m_s
            + self
                .twist
                .angular_velocity_rad_s
                .cross(&(self.attachments_m[m] - self.com_m))
    }
}

/// What robot i's law needs: its own state and goal, and the payload. Nothing of the other
/// robots.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RobotState {
    /// q_i in W (m).
    pub position_m: Vec3,
    /// q_i^d in W (m).
    pub desired_m: Vec3,
    /// The payload's pose and velocity.
    pub payload: PayloadState,
}

/// Robot i's cone coordinates and how they move: `eta = A^{-1}(q - p_i)` and
/// `d(eta)/dt = A^{-1} (u - c)` with `c = dp_i/dt + dA_i/dt eta`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ConeKinematics {
    /// A_i^{-1} (rows a_j^T).
    pub a_inv: Matrix3<f64>,
    /// eta_i (eta_i1, eta_i2 dimensionless; eta_i3 in m).
    pub eta: Vec3,
    /// c = dp_i/dt + dA_i/dt eta_i (m/s): the robot velocity that keeps eta constant.
    pub drift_m_s: Vec3,
}

impl ConeKinematics {
    /// The cone kinematics of robot `i` at `robot_m`; `None` when A_i is (nearly) singular, i.e.
    /// the payload plane is (nearly) vertical.
    pub fn new(payload: &PayloadState, robot_m: &Vec3, i: usize) -> Option<ConeKinematics> {
        let p = &payload.attachments_m;
        let a = cone_matrix(p, i);
        let scale = a.column(0).norm() * a.column(1).norm();
        // Written so that a NaN determinant is rejected too.
        if a.determinant()
            .abs()
            .partial_cmp(&(MIN_CONE_CONDITION * scale))
            != Some(std::cmp::Ordering::Greater)
        {
            return None;
        }
        let a_inv = a.try_inverse()?;
        let eta = a_inv * (robot_m - p[i]);
        let (j, k) = others(i);
        let dpi = payload.attachment_velocity(i);
        let a_dot = Matrix3::from_columns(&[
            dpi - payload.attachment_velocity(j),
            dpi - payload.attachment_velocity(k),
            Vec3::zeros(),
        ]);
        let drift_m_s = dpi + a_dot * eta;
        Some(ConeKinematics {
            a_inv,
            eta,
            drift_m_s,
        })
    }

    /// d(eta_i)/dt (1/s for the first two, m/s for the third) when the robot moves at `u` (m/s).
    pub fn eta_rate(&self, u: &Vec3) -> Vec3 {
        self.a_inv * (u - self.drift_m_s)
    }
}

/// The law's parameters.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct LawSettings {
    /// Diagonal of K in eq. (11) (1/s).
    pub gain_k: [f64; 3],
    /// Bound on |u*| (m/s); |u| stays below it whenever u = 0 is admissible.
    pub max_speed_m_s: f64,
    /// delta: the guard band of the cone coordinates.
    pub cone_delta: f64,
    /// Guard every cone row with the one-step look-ahead bound (see the module docs); `false`
    /// guards only the rows below delta, as the paper does.
    pub cone_lookahead: bool,
}

impl LawSettings {
    /// The settings of a validated configuration.
    pub fn from_config(control: &ControlConfig, limits: &LimitsConfig) -> LawSettings {
        LawSettings {
            gain_k: control.gain_k,
            max_speed_m_s: control.max_speed_m_s,
            cone_delta: limits.cone_delta,
            cone_lookahead: control.cone_lookahead,
        }
    }

    fn check(&self) -> Result<(), ControlError> {
        const GAIN: [&str; 3] = ["gain_k[0]", "gain_k[1]", "gain_k[2]"];
        for (k, name) in GAIN.iter().enumerate() {
            check_positive(name, self.gain_k[k])?;
        }
        check_positive("max_speed_m_s", self.max_speed_m_s)?;
        if !(self.cone_delta.is_finite() && self.cone_delta >= 0.0) {
            return Err(ControlError::Parameter {
                field: "cone_delta",
                reason: format!("must be finite and not negative, got {}", self.cone_delta),
            });
        }
        Ok(())
    }
}

/// Which constraints certify the optimum (are active with a positive multiplier or tight).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize)]
pub struct ActiveConstraints {
    /// The monotone error decrease (12).
    pub monotone: bool,
    /// The cone guard of eta_i1, eta_i2, eta_i3.
    pub cone: [bool; 3],
}

impl ActiveConstraints {
    /// True when nothing is active (u = u*).
    pub fn is_empty(&self) -> bool {
        !self.monotone && !self.cone.iter().any(|&c| c)
    }
}

/// How the law reached its command.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum LawStatus {
    /// u = u*: no constraint active.
    Free,
    /// Some constraint is active; u is the closest admissible velocity to u*.
    Constrained,
    /// The closest admissible velocity is zero (|u| <= [`STALL_RATIO`] |u*|) although u* is not:
    /// the robot's error cannot decrease without leaving its cone at this payload state. When all
    /// three robots stall with the payload at rest the team is in the paper's invariant set.
    Stalled,
    /// (12) and the cone rows had no common point, which takes a moving payload; the cone rows
    /// were then evaluated for the payload at rest (the quasi-static law), where u = 0 is always
    /// admissible.
    PayloadMotionIgnored,
    /// Not even the quasi-static rows had a common point (cannot happen in exact arithmetic,
    /// u = 0 satisfies them): u = 0.
    Infeasible,
    /// A_i is singular (payload plane vertical): no cone coordinates, u = 0.
    SingularCone,
}

/// The law's output for one step.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct RobotCommand {
    /// Commanded velocity u = dq_i/dt in W (m/s).
    pub velocity_m_s: Vec3,
    /// u* = sat(K q_e), the unconstrained velocity of eq. (11) (m/s).
    pub goal_velocity_m_s: Vec3,
    /// eta_i at this step (NaN when A_i is singular).
    pub eta: Vec3,
    /// Predicted d(eta_i)/dt at u (NaN when A_i is singular).
    pub eta_rate: Vec3,
    /// The active constraints.
    pub active: ActiveConstraints,
    /// True when the constraints admit only u = 0 (every direction would break (12) or a cone
    /// guard).
    pub only_zero_admissible: bool,
    /// How the command was reached.
    pub status: LawStatus,
}

/// Row roles in the QP.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Row {
    Monotone,
    Cone(usize),
}

/// Robot i's law. Holds only the previous active set (to warm-start the QP).
#[derive(Debug, Clone, PartialEq)]
pub struct RobotLaw {
    robot: usize,
    settings: LawSettings,
    gain: Vec3,
    previous: ActiveConstraints,
}

impl RobotLaw {
    /// The law of robot `robot` (0, 1 or 2).
    pub fn new(robot: usize, settings: LawSettings) -> Result<RobotLaw, ControlError> {
        if robot > 2 {
            return Err(ControlError::Parameter {
                field: "robot",
                reason: format!("must be 0, 1 or 2, got {robot}"),
            });
        }
        settings.check()?;
        Ok(RobotLaw {
            robot,
            settings,
            gain: Vec3::from(settings.gain_k),
            previous: ActiveConstraints::default(),
        })
    }

    /// The robot index.
    pub fn robot(&self) -> usize {
        self.robot
    }

    /// The settings.
    pub fn settings(&self) -> &LawSettings {
        &self.settings
    }

    /// One control step of `dt_s` seconds.
    pub fn update(&mut self, input: &RobotState, dt_s: f64) -> Result<RobotCommand, ControlError> {
        check_dt(dt_s)?;
        check_points("robot.position_m", &[input.position_m])?;
        check_points("robot.desired_m", &[input.desired_m])?;
        let pl = &input.payload;
        check_points("payload.attachments_m", &pl.attachments_m)?;
        check_points("payload.com_m", &[pl.com_m])?;
        check_points("payload.velocity_m_s", &[pl.twist.velocity_m_s])?;
        check_points(
            "payload.angular_velocity_rad_s",
            &[pl.twist.angular_velocity_rad_s],
        )?;

        let q_e = input.desired_m - input.position_m;
        let kq = self.gain.component_mul(&q_e);
        let speed = kq.norm();
        let target = if speed > self.settings.max_speed_m_s {
            kq * (self.settings.max_speed_m_s / speed)
        } else {
            kq
        };

        let Some(cone) = ConeKinematics::new(pl, &input.position_m, self.robot) else {
            self.previous = ActiveConstraints::default();
            return Ok(RobotCommand {
                velocity_m_s: Vec3::zeros(),
                goal_velocity_m_s: target,
                eta: Vec3::repeat(f64::NAN),
                eta_rate: Vec3::repeat(f64::NAN),
                active: ActiveConstraints::default(),
                only_zero_admissible: false,
                status: LawStatus::SingularCone,
            });
        };

        let (qp, rows) = self.build(&target, &kq, &cone, dt_s, true);
        let hint = self.hint(&rows);
        let mut status = None;
        let mut outcome = qp.solve_with_hint(hint);
        let mut only_zero = qp.admits_only_zero();
        let mut used_rows = rows;
        if outcome == QpOutcome::Infeasible {
            let (relaxed, relaxed_rows) = self.build(&target, &kq, &cone, dt_s, false);
            outcome = relaxed.solve_with_hint(self.hint(&relaxed_rows));
            only_zero = relaxed.admits_only_zero();
            used_rows = relaxed_rows;
            status = Some(LawStatus::PayloadMotionIgnored);
        }
        let Some(sol) = outcome.solution().copied() else {
            self.previous = ActiveConstraints::default();
            return Ok(RobotCommand {
                velocity_m_s: Vec3::zeros(),
                goal_velocity_m_s: target,
                eta: cone.eta,
                eta_rate: cone.eta_rate(&Vec3::zeros()),
                active: ActiveConstraints::default(),
                only_zero_admissible: false,
                status: LawStatus::Infeasible,
            });
        };
        let mut active = ActiveConstraints::default();
        for k in sol.active.iter() {
            match used_rows[k] {
                Some(Row::Monotone) => active.monotone = true,
                Some(Row::Cone(j)) => active.cone[j] = true,
                None => {}
            }
        }
        self.previous = active;
        let u = sol.u;
        let status = status.unwrap_or(if active.is_empty() {
            LawStatus::Free
        } else if target.norm() > 0.0 && u.norm() <= STALL_RATIO * target.norm() {
            LawStatus::Stalled
        } else {
            LawStatus::Constrained
        });
        Ok(RobotCommand {
            velocity_m_s: u,
            goal_velocity_m_s: target,
            eta: cone.eta,
            eta_rate: cone.eta_rate(&u),
            active,
            only_zero_admissible: only_zero,
            status,
        })
    }

    /// The QP of this step and the role of each row.
    fn build(
        &self,
        target: &Vec3,
        kq: &Vec3,
        cone: &ConeKinematics,
        dt_s: f64,
        with_drift: bool,
    ) -> (Qp3, [Option<Row>; MAX_CONSTRAINTS]) {
        // Inputs were checked finite, so pushes cannot fail; a failure would be a logic error
        // and is mapped to "no row" rather than a panic.
        let mut qp = Qp3::new(*target).unwrap_or_else(|_| empty_qp());
        let mut rows = [None; MAX_CONSTRAINTS];
        if let Ok(k) = qp.push(*kq, 0.0) {
            rows[k] = Some(Row::Monotone);
        }
        let delta = self.settings.cone_delta;
        for j in 0..3 {
            let eta = cone.eta[j];
            let guarded = self.settings.cone_lookahead || eta < delta;
            if !guarded {
                continue;
            }
            let a = cone.a_inv.row(j).transpose();
            let allowance = ((delta - eta) / dt_s).min(0.0);
            let drift = if with_drift {
                a.dot(&cone.drift_m_s)
            } else {
                0.0
            };
            if let Ok(k) = qp.push(a, drift + allowance) {
                rows[k] = Some(Row::Cone(j));
            }
        }
        (qp, rows)
    }

    /// The previous active set in this step's row numbering.
    fn hint(&self, rows: &[Option<Row>; MAX_CONSTRAINTS]) -> ActiveSet {
        let mut bits = 0u8;
        for (k, row) in rows.iter().enumerate() {
            let on = match row {
                Some(Row::Monotone) => self.previous.monotone,
                Some(Row::Cone(j)) => self.previous.cone[*j],
                None => false,
            };
            if on {
                bits |= 1 << k;
            }
        }
        ActiveSet::from_bits(bits)
    }
}

fn empty_qp() -> Qp3 {
    Qp3::new(Vec3::zeros()).expect("zero is finite")
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::Config;
    use crate::control::test_support::held_at;

    fn settings() -> LawSettings {
        let c = Config::default();
        LawSettings::from_config(&c.control, &c.limits)
    }

    #[test]
    fn a_cone_band_must_be_finite_and_not_negative() {
        for bad in [-0.01, f64::INFINITY, f64::NAN] {
            let s = LawSettings {
                cone_delta: bad,
                ..settings()
            };
            match RobotLaw::new(0, s) {
                Err(ControlError::Parameter { field, .. }) => assert_eq!(field, "cone_delta"),
                other => panic!("cone_delta {bad}: {other:?}"),
            }
        }
        let zero = LawSettings {
            cone_delta: 0.0,
            ..settings()
        };
        assert!(RobotLaw::new(0, zero).is_ok());
    }

    #[test]
    fn a_law_knows_its_robot() {
        for i in 0..3 {
            assert_eq!(RobotLaw::new(i, settings()).unwrap().robot(), i);
        }
    }

    fn moving_payload() -> (Payload, PayloadState) {
        let payload = Payload::from_config(&Config::default().payload);
        let pose = Pose::from_euler(Vec3::new(0.3, -0.2, 1.1), 0.15, -0.1, 0.7);
        let twist = PayloadTwist {
            velocity_m_s: Vec3::new(0.3, -0.2, 0.1),
            angular_velocity_rad_s: Vec3::new(0.4, -0.3, 0.8),
        };
        let state = PayloadState::new(&payload, &pose, twist);
        (payload, state)
    }

    #[test]
    fn eta_rate_matches_finite_differences() {
        let (payload, state) = moving_payload();
        let pose = Pose::from_euler(Vec3::new(0.3, -0.2, 1.1), 0.15, -0.1, 0.7);
        let robot = Vec3::new(-0.4, -0.6, 2.0);
        let u = Vec3::new(0.2, 0.5, -0.3);
        // Move the whole system along its velocities for +-h and difference eta.
        let eta_at = |h: f64| {
            let w = state.twist.angular_velocity_rad_s;
            let p = Pose {
                position_m: pose.position_m + h * state.twist.velocity_m_s,
                world_from_body: nalgebra::Rotation3::new(w * h) * pose.world_from_body,
            };
            let st = PayloadState::new(&payload, &p, state.twist);
            let mut out = [Vec3::zeros(); 3];
            for (i, o) in out.iter_mut().enumerate() {
                *o = ConeKinematics::new(&st, &(robot + h * u), i).unwrap().eta;
            }
            out
        };
        let h = 1e-6;
        let (plus, minus) = (eta_at(h), eta_at(-h));
        for i in 0..3 {
            let fd = (plus[i] - minus[i]) / (2.0 * h);
            let ck = ConeKinematics::new(&state, &robot, i).unwrap();
            let analytic = ck.eta_rate(&u);
            assert!(
                (fd - analytic).norm() < 1e-7,
                "robot {i}: fd {fd} vs {analytic}"
            );
            // And the drift velocity keeps eta still.
            assert!(ck.eta_rate(&ck.drift_m_s).norm() < 1e-12);
        }
    }

    #[test]
    fn free_when_far_from_the_cone_boundary() {
        let cfg = Config::default();
        let payload = Payload::from_config(&cfg.payload);
        let pose = Pose::from_euler(Vec3::new(0.0, 0.0, 1.0), 0.0, 0.0, 0.0);
        let sol = held_at(&payload, &pose);
        let state = PayloadState::new(&payload, &pose, PayloadTwist::default());
        let mut law = RobotLaw::new(0, settings()).unwrap();
        let q = sol.robots_m[0];
        let cmd = law
            .update(
                &RobotState {
                    position_m: q,
                    desired_m: q + Vec3::new(-0.1, -0.05, 0.1),
                    payload: state,
                },
                0.05,
            )
            .unwrap();
        assert_eq!(cmd.status, LawStatus::Free);
        assert!((cmd.velocity_m_s - Vec3::new(-0.1, -0.05, 0.1)).norm() < 1e-15);
        assert!(cmd.active.is_empty());
        assert!(!cmd.only_zero_admissible);
        assert!(cmd.eta.min() > 0.0);
    }

    #[test]
    fn guards_the_cone_and_rejects_bad_input() {
        let cfg = Config::default();
        let payload = Payload::from_config(&cfg.payload);
        let pose = Pose::from_euler(Vec3::new(0.0, 0.0, 1.0), 0.0, 0.0, 0.0);
        let state = PayloadState::new(&payload, &pose, PayloadTwist::default());
        let p = state.attachments_m;
        // Robot 0 just inside its cone on the eta_01 = delta/2 face, asked to go straight
        // through the payload's middle.
        let a = cone_matrix(&p, 0);
        let q = p[0] + a * Vec3::new(0.025, 0.4, 0.8);
        for lookahead in [false, true] {
            let mut s = settings();
            s.cone_lookahead = lookahead;
            let mut law = RobotLaw::new(0, s).unwrap();
            let centre = (p[0] + p[1] + p[2]) / 3.0 + Vec3::z();
            let input = RobotState {
                position_m: q,
                desired_m: centre,
                payload: state,
            };
            let cmd = law.update(&input, 0.05).unwrap();
            assert_eq!(cmd.status, LawStatus::Constrained, "{cmd:?}");
            assert!(cmd.active.cone[0], "{cmd:?}");
            assert!(cmd.eta_rate[0] >= -1e-12, "{cmd:?}");
            // (12) holds: the error does not grow.
            assert!((centre - q).dot(&cmd.velocity_m_s) >= 0.0);
        }
        let mut law = RobotLaw::new(0, settings()).unwrap();
        let bad = RobotState {
            position_m: Vec3::new(0.0, f64::NAN, 0.0),
            desired_m: q,
            payload: state,
        };
        let err = law.update(&bad, 0.05).unwrap_err();
        assert!(err.to_string().contains("robot.position_m[0].y"), "{err}");
        let ok = RobotState {
            position_m: q,
            ..bad
        };
        assert!(matches!(
            law.update(&ok, 0.0),
            Err(ControlError::TimeStep { .. })
        ));
        assert!(RobotLaw::new(3, settings()).is_err());
        let mut s = settings();
        s.gain_k[1] = -1.0;
        assert!(RobotLaw::new(0, s).is_err());
    }

    #[test]
    fn a_vertical_payload_is_a_status() {
        let payload = Payload::from_config(&Config::default().payload);
        let pose = Pose::from_euler(
            Vec3::new(0.0, 0.0, 1.0),
            std::f64::consts::FRAC_PI_2,
            0.0,
            0.0,
        );
        let state = PayloadState::new(&payload, &pose, PayloadTwist::default());
        let mut law = RobotLaw::new(1, settings()).unwrap();
        let cmd = law
            .update(
                &RobotState {
                    position_m: Vec3::new(0.0, 0.0, 2.0),
                    desired_m: Vec3::new(1.0, 0.0, 2.0),
                    payload: state,
                },
                0.05,
            )
            .unwrap();
        assert_eq!(cmd.status, LawStatus::SingularCone);
        assert_eq!(cmd.velocity_m_s, Vec3::zeros());
    }
}
