//! The inverse problem (paper Sect. 2.2.2, docs/DESIGN.md Sect. 3) in closed form.
//!
//! Given a payload pose and the three free parameters (x1^, y1^, y2^) of the normalized cable
//! directions q_i^ = (x_i^, y_i^, 1) in B, the equilibrium fixes the other three, the robot
//! positions follow from the cable lengths, and the tensions are T_i = m g0 c w_i |q_i^|.

use super::cone::{ConeFrame, ConeReport};
use super::statics::equilibrium_residual;
use super::{InputError, Payload, Pose, Vec3, check_scalar};
use serde::{Deserialize, Serialize};

/// The free parameters of the inverse problem: normalized cable directions in B
/// (dimensionless: horizontal offset per unit height above the payload plane).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct InverseParams {
    /// x1^: robot 1's direction, x component.
    pub x1: f64,
    /// y1^: robot 1's direction, y component.
    pub y1: f64,
    /// y2^: robot 2's direction, y component.
    pub y2: f64,
}

impl InverseParams {
    /// From `[x1, y1, y2]`.
    pub fn from_array(a: [f64; 3]) -> InverseParams {
        InverseParams {
            x1: a[0],
            y1: a[1],
            y2: a[2],
        }
    }

    /// As `[x1, y1, y2]`.
    pub fn to_array(self) -> [f64; 3] {
        [self.x1, self.y1, self.y2]
    }
}

/// A configuration of the robots that holds the payload at the requested pose.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct InverseSolution {
    /// Robot positions q_i in W (m).
    pub robots_m: [Vec3; 3],
    /// Attachment points p_i in W (m).
    pub attachments_m: [Vec3; 3],
    /// Normalized cable directions q_i^ = (x_i^, y_i^, 1) in B.
    pub directions_body: [Vec3; 3],
    /// Cable tensions T_i (N).
    pub tensions_n: [f64; 3],
    /// Cone coordinates and margin at this configuration.
    pub cone: ConeReport,
}

/// The answer to an inverse problem: a configuration, or the reason none exists.
// Returned by value in the planner's per-sample loop: boxing the large variant would allocate
// per sample to save a few hundred bytes of stack.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum InverseOutcome {
    /// The closed form gave a configuration (check its feasibility separately).
    Solved(InverseSolution),
    /// The payload is upside down or on its side (up-vector z component `up_z` in B <= 0):
    /// cables that only pull cannot hold it there.
    UpsideDown {
        /// c = (R^T e3)_z.
        up_z: f64,
    },
}

impl InverseOutcome {
    /// The solution, if any.
    pub fn solution(&self) -> Option<&InverseSolution> {
        match self {
            InverseOutcome::Solved(s) => Some(s),
            InverseOutcome::UpsideDown { .. } => None,
        }
    }
}

/// Smallest c = (R^T e3)_z for which the closed form is computed.
const MIN_UP_Z: f64 = 1e-9;

/// Solves the inverse problem. Bad (non-finite) input is an error; an upside-down payload is
/// an [`InverseOutcome::UpsideDown`] answer.
pub fn solve_inverse(
    payload: &Payload,
    pose: &Pose,
    params: &InverseParams,
) -> Result<InverseOutcome, InputError> {
    super::check_points("pose.position", &[pose.position_m])?;
    if let Some(v) = pose
        .world_from_body
        .matrix()
        .iter()
        .find(|v| !v.is_finite())
    {
        return Err(InputError::NonFinite {
            field: "pose.rotation".into(),
            value: *v,
        });
    }
    check_scalar("params.x1", params.x1)?;
    check_scalar("params.y1", params.y1)?;
    check_scalar("params.y2", params.y2)?;
    Ok(inverse_unchecked(payload, pose, params))
}

/// [`solve_inverse`] without the input checks, for already validated input. For many
/// parameters at one pose, [`InverseAtPose`] does the pose-dependent work once.
pub fn inverse_unchecked(payload: &Payload, pose: &Pose, params: &InverseParams) -> InverseOutcome {
    InverseAtPose::new(payload, pose).solve(params)
}

/// The inverse problem at one payload pose, with everything that does not depend on the free
/// parameters (the up vector in B, the attachment points, the cone frame) computed once.
#[derive(Debug, Clone)]
pub struct InverseAtPose<'a> {
    payload: &'a Payload,
    pose: Pose,
    up_body: Vec3,
    attachments_m: [Vec3; 3],
    cone: ConeFrame,
}

impl<'a> InverseAtPose<'a> {
    /// Prepares the inverse problem of `payload` at `pose` (finite, validated input).
    pub fn new(payload: &'a Payload, pose: &Pose) -> InverseAtPose<'a> {
        let attachments_m = payload.attachments_world(pose);
        InverseAtPose {
            payload,
            pose: *pose,
            up_body: pose.up_in_body(),
            attachments_m,
            cone: ConeFrame::new(&attachments_m),
        }
    }

    /// The configuration for free parameters `params` (docs/DESIGN.md Sect. 3).
    pub fn solve(&self, params: &InverseParams) -> InverseOutcome {
        let payload = self.payload;
        let e = self.up_body;
        let (a, b, c) = (e.x, e.y, e.z);
        if c.is_nan() || c <= MIN_UP_Z {
            return InverseOutcome::UpsideDown { up_z: c };
        }
        let [w1, w2, w3] = *payload.weights();
        let pb = payload.attachments_body();
        let (x2p, x3p, y3p) = (pb[1].x, pb[2].x, pb[2].y);
        let com = payload.com_body();
        let (xc, yc) = (com.x, com.y);
        let InverseParams { x1, y1, y2 } = *params;

        let y3 = (b / c - w1 * y1 - w2 * y2) / w3;
        let x3 = (c * w2 * x2p * y2 + c * w3 * x3p * y3 - (xc * b - yc * a)) / (c * w3 * y3p);
        let x2 = (a / c - w1 * x1 - w3 * x3) / w2;

        let directions_body = [
            Vec3::new(x1, y1, 1.0),
            Vec3::new(x2, y2, 1.0),
            Vec3::new(x3, y3, 1.0),
        ];
        let lengths = payload.cable_lengths_m();
        let weight = payload.weight_n();
        let w = payload.weights();
        let mut robots_m = [Vec3::zeros(); 3];
        let mut tensions_n = [0.0; 3];
        for i in 0..3 {
            let dir = directions_body[i];
            let n = dir.norm();
            // q_i = p_i + R (l_i q_i^ / |q_i^|): the cable leaves P_i along the direction.
            robots_m[i] =
                self.attachments_m[i] + self.pose.world_from_body * (dir * (lengths[i] / n));
            tensions_n[i] = weight * c * w[i] * n;
        }
        let cone = self.cone.report(&robots_m);
        InverseOutcome::Solved(InverseSolution {
            robots_m,
            attachments_m: self.attachments_m,
            directions_body,
            tensions_n,
            cone,
        })
    }
}

impl InverseSolution {
    /// The statics residual |W T + g| of this configuration (docs/DESIGN.md Sect. 2): ~1e-12.
    pub fn residual(&self, payload: &Payload, pose: &Pose) -> f64 {
        equilibrium_residual(
            &self.attachments_m,
            &self.robots_m,
            &pose.position_m,
            payload.weight_n(),
            &self.tensions_n,
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::PayloadConfig;
    use crate::mechanics::statics::equilibrium_tensions;

    #[test]
    fn level_pose_with_symmetric_params_balances() {
        let payload = Payload::from_config(&PayloadConfig::default());
        let pose = Pose::from_euler(Vec3::new(0.45, 0.5, 1.0), 0.0, 0.0, 0.0);
        let params = InverseParams::from_array([-0.3, -0.2, -0.2]);
        let sol = *solve_inverse(&payload, &pose, &params)
            .unwrap()
            .solution()
            .unwrap();
        assert!(sol.residual(&payload, &pose) < 1e-12);
        // The pseudo-inverse finds the same tensions.
        let t = equilibrium_tensions(
            &sol.attachments_m,
            &sol.robots_m,
            &pose.position_m,
            payload.weight_n(),
        );
        for i in 0..3 {
            assert!((t.tensions_n[i] - sol.tensions_n[i]).abs() < 1e-12);
            let l = (sol.robots_m[i] - sol.attachments_m[i]).norm();
            assert!((l - 1.0).abs() < 1e-12);
        }
    }

    #[test]
    fn a_scalene_payload_off_its_centroid_balances_on_cables_of_their_own_lengths() {
        // No side of length 1, the centre of mass off the centroid, cables of three lengths
        // and a tilted pose: every term of the closed form counts.
        let payload = Payload::from_config(&PayloadConfig {
            x2p_m: 1.3,
            x3p_m: 0.4,
            y3p_m: 0.9,
            mass_kg: 0.3,
            centre_of_mass_m: Some([0.5, 0.35]),
            cable_lengths_m: [0.8, 1.0, 1.3],
            ..PayloadConfig::default()
        });
        let pose = Pose::from_euler(Vec3::new(0.2, -0.1, 1.1), 0.15, -0.1, 0.4);
        let params = InverseParams::from_array([-0.35, -0.25, 0.3]);
        let sol = *solve_inverse(&payload, &pose, &params)
            .unwrap()
            .solution()
            .unwrap();
        assert!(sol.residual(&payload, &pose) < 1e-12, "{sol:?}");
        for i in 0..3 {
            let l = (sol.robots_m[i] - sol.attachments_m[i]).norm();
            assert!(
                (l - payload.cable_lengths_m()[i]).abs() < 1e-12,
                "cable {i}: {l}"
            );
            assert!(sol.tensions_n[i] > 0.0);
        }
        // The residual is |W (lambda' - lambda)| for wrong tensions lambda': with cable 2
        // pulling 0.1 N more, at least 0.1 N (its wrench's force part is a unit vector).
        let mut wrong = sol;
        wrong.tensions_n[1] += 0.1;
        let r = wrong.residual(&payload, &pose);
        assert!((0.1 - 1e-12..0.2).contains(&r), "{r}");
        // The free parameters are robot 1's direction and robot 2's y, as given.
        let d = sol.directions_body;
        assert_eq!((d[0].x, d[0].y, d[1].y), (-0.35, -0.25, 0.3));
    }

    #[test]
    fn the_params_array_is_x1_y1_y2() {
        let params = InverseParams::from_array([-0.4, 0.25, 1.5]);
        assert_eq!((params.x1, params.y1, params.y2), (-0.4, 0.25, 1.5));
        assert_eq!(params.to_array(), [-0.4, 0.25, 1.5]);
    }

    #[test]
    fn upside_down_is_an_answer_and_nan_an_error() {
        let payload = Payload::from_config(&PayloadConfig::default());
        let params = InverseParams::from_array([0.0, 0.0, 0.0]);
        let flipped = Pose::from_euler(Vec3::new(0.0, 0.0, 1.0), 3.0, 0.0, 0.0);
        assert!(matches!(
            solve_inverse(&payload, &flipped, &params),
            Ok(InverseOutcome::UpsideDown { .. })
        ));
        let bad = InverseParams::from_array([f64::NAN, 0.0, 0.0]);
        let pose = Pose::from_euler(Vec3::new(0.0, 0.0, 1.0), 0.0, 0.0, 0.0);
        let err = solve_inverse(&payload, &pose, &bad).unwrap_err();
        assert!(err.to_string().contains("params.x1"), "{err}");
    }
}
