//! The payload model (docs/DESIGN.md Sect. 1): attachment points in the body frame B, the centre of
//! mass and its barycentric weights, the pose (R, r) and the attachment points in world.

use super::{EDGES, InputError, Vec3, check_scalar};
use crate::config::{GRAVITY_M_S2, PayloadConfig};
use crate::frames::{euler_from_rotation, rotation_from_euler};
use nalgebra::{Matrix3, Rotation3};
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

/// A rigid triangular payload hanging from three cables.
///
/// Frame B: origin at P1, x toward P2, z along (P2 - P1) x (P3 - P1).
#[derive(Debug, Clone, PartialEq)]
pub struct Payload {
    attach_b: [Vec3; 3],
    com_b: Vec3,
    weights: [f64; 3],
    mass_kg: f64,
    cable_lengths_m: [f64; 3],
    edge_lengths_m: [f64; 3],
    inertia_b: Matrix3<f64>,
}

/// A payload pose: `world_from_body` rotates B-directions into W, `position_m` is the world
/// position of the centre of mass C (m).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pose {
    /// World position of the centre of mass (m).
    pub position_m: Vec3,
    /// Rotation from body B to world W.
    pub world_from_body: Rotation3<f64>,
}

/// A pose as people and JSON write it: position of C in W (m) and Z-Y-X Euler angles (rad).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct EulerPose {
    /// Centre of mass (x, y, z) in W (m).
    pub position: [f64; 3],
    /// Roll alpha about body x (rad).
    pub roll: f64,
    /// Pitch beta about body y (rad).
    pub pitch: f64,
    /// Yaw gamma about world z (rad).
    pub yaw: f64,
}

impl Pose {
    /// A pose from the position of C (m) and Z-Y-X Euler angles (rad).
    pub fn from_euler(position_m: Vec3, roll_rad: f64, pitch_rad: f64, yaw_rad: f64) -> Pose {
        Pose {
            position_m,
            world_from_body: rotation_from_euler(roll_rad, pitch_rad, yaw_rad),
        }
    }

    /// Z-Y-X Euler angles (roll, pitch, yaw) in rad.
    pub fn euler(&self) -> (f64, f64, f64) {
        euler_from_rotation(&self.world_from_body)
    }

    /// The world "up" e3 seen in B: `e = R^T e3 = (a, b, c)`; c > 0 when the payload is upright.
    pub fn up_in_body(&self) -> Vec3 {
        self.world_from_body.inverse() * Vec3::z()
    }

    /// The JSON form.
    pub fn to_euler_pose(&self) -> EulerPose {
        let (roll, pitch, yaw) = self.euler();
        EulerPose {
            position: [self.position_m.x, self.position_m.y, self.position_m.z],
            roll,
            pitch,
            yaw,
        }
    }
}

impl EulerPose {
    /// Checks every number is finite, naming the field under `prefix` (e.g. `pose.roll`).
    pub fn check(&self, prefix: &str) -> Result<(), InputError> {
        for (k, axis) in ["x", "y", "z"].iter().enumerate() {
            check_scalar(&format!("{prefix}.position.{axis}"), self.position[k])?;
        }
        check_scalar(&format!("{prefix}.roll"), self.roll)?;
        check_scalar(&format!("{prefix}.pitch"), self.pitch)?;
        check_scalar(&format!("{prefix}.yaw"), self.yaw)?;
        Ok(())
    }

    /// The pose it describes.
    pub fn to_pose(&self) -> Pose {
        Pose::from_euler(Vec3::from(self.position), self.roll, self.pitch, self.yaw)
    }
}

impl Payload {
    /// The payload described by a validated [`PayloadConfig`].
    pub fn from_config(cfg: &PayloadConfig) -> Payload {
        let attach_b = [
            Vec3::zeros(),
            Vec3::new(cfg.x2p_m, 0.0, 0.0),
            Vec3::new(cfg.x3p_m, cfg.y3p_m, 0.0),
        ];
        let [xc, yc] = cfg.centre_of_mass();
        let com_b = Vec3::new(xc, yc, 0.0);
        let weights = cfg.barycentric_weights();
        let edge_lengths_m = EDGES.map(|(i, j)| (attach_b[i] - attach_b[j]).norm());
        let inertia_b = match cfg.inertia_kg_m2 {
            Some(j) => Matrix3::from_fn(|r, c| j[r][c]),
            None => plate_inertia(&attach_b, &com_b, cfg.mass_kg),
        };
        Payload {
            attach_b,
            com_b,
            weights,
            mass_kg: cfg.mass_kg,
            cable_lengths_m: cfg.cable_lengths_m,
            edge_lengths_m,
            inertia_b,
        }
    }

    /// Attachment points P_i in B (m).
    pub fn attachments_body(&self) -> &[Vec3; 3] {
        &self.attach_b
    }

    /// Centre of mass C in B (m).
    pub fn com_body(&self) -> &Vec3 {
        &self.com_b
    }

    /// Barycentric weights (w1, w2, w3) of C: `C = sum w_i P_i`, all positive.
    pub fn weights(&self) -> &[f64; 3] {
        &self.weights
    }

    /// Mass (kg).
    pub fn mass_kg(&self) -> f64 {
        self.mass_kg
    }

    /// Weight m g0 (N).
    pub fn weight_n(&self) -> f64 {
        self.mass_kg * GRAVITY_M_S2
    }

    /// Cable free lengths l_i (m).
    pub fn cable_lengths_m(&self) -> &[f64; 3] {
        &self.cable_lengths_m
    }

    /// Edge lengths r_12, r_23, r_31 (m), in [`EDGES`] order.
    pub fn edge_lengths_m(&self) -> &[f64; 3] {
        &self.edge_lengths_m
    }

    /// Inertia about C in B (kg m^2).
    pub fn inertia_body(&self) -> &Matrix3<f64> {
        &self.inertia_b
    }

    /// Inertia about C in W for a pose (kg m^2): `R J R^T`.
    pub fn inertia_world(&self, pose: &Pose) -> Matrix3<f64> {
        let r = pose.world_from_body.matrix();
        r * self.inertia_b * r.transpose()
    }

    /// Attachment points in world: `p_i = r + R (P_i - C)` (m).
    pub fn attachments_world(&self, pose: &Pose) -> [Vec3; 3] {
        self.attach_b
            .map(|pb| pose.position_m + pose.world_from_body * (pb - self.com_b))
    }

    /// The pose whose frame B is spanned by three world points: x along p2 - p1, z along the
    /// normal (p2 - p1) x (p3 - p1), and C = sum w_i p_i (exact for a rigid triangle, the
    /// weighted centre for a shrunken one). `None` when the points are (nearly) collinear.
    pub fn pose_from_attachments(&self, p: &[Vec3; 3]) -> Option<Pose> {
        let ex = p[1] - p[0];
        let n = ex.cross(&(p[2] - p[0]));
        let (ex_len, n_len) = (ex.norm(), n.norm());
        if ex_len < 1e-9 || n_len < 1e-9 * ex_len.max(1.0) {
            return None;
        }
        let x = ex / ex_len;
        let z = n / n_len;
        let y = z.cross(&x);
        let m = Matrix3::from_columns(&[x, y, z]);
        let world_from_body = Rotation3::from_matrix_unchecked(m);
        let position_m = self.weights[0] * p[0] + self.weights[1] * p[1] + self.weights[2] * p[2];
        Some(Pose {
            position_m,
            world_from_body,
        })
    }

    /// The pose of the payload hanging straight below robots at `robots` (W, m): each
    /// attachment point its cable's length below its robot. `None` when those points are
    /// collinear (see [`Payload::pose_from_attachments`]).
    pub fn hanging_below(&self, robots: &[Vec3; 3]) -> Option<Pose> {
        let l = &self.cable_lengths_m;
        self.pose_from_attachments(&[0, 1, 2].map(|i| robots[i] - Vec3::z() * l[i]))
    }

    /// Largest deviation of the triangle's edge lengths from the rigid ones (m).
    pub fn rigidity_error_m(&self, p: &[Vec3; 3]) -> f64 {
        EDGES
            .iter()
            .zip(self.edge_lengths_m.iter())
            .map(|(&(i, j), &r)| ((p[i] - p[j]).norm() - r).abs())
            .fold(0.0, f64::max)
    }
}

/// Inertia about `com` of a uniform thin triangular plate with corners `v` and mass `m`
/// (kg m^2): `J = m (tr(S) I - S)` with S the plate's second moment about `com`,
/// `S = (1/12) sum d_i d_i^T + (g - com)(g - com)^T`, d_i = v_i - g, g the centroid.
fn plate_inertia(v: &[Vec3; 3], com: &Vec3, m: f64) -> Matrix3<f64> {
    let g = (v[0] + v[1] + v[2]) / 3.0;
    let mut s = Matrix3::zeros();
    for vi in v {
        let d = vi - g;
        s += d * d.transpose() / 12.0;
    }
    let o = g - com;
    s += o * o.transpose();
    m * (Matrix3::identity() * s.trace() - s)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn payload() -> Payload {
        Payload::from_config(&PayloadConfig::default())
    }

    #[test]
    fn attachments_and_pose_round_trip() {
        let pl = payload();
        let pose = Pose::from_euler(Vec3::new(0.3, -0.2, 1.1), 0.2, -0.3, 2.5);
        let p = pl.attachments_world(&pose);
        let back = pl.pose_from_attachments(&p).unwrap();
        assert!((back.position_m - pose.position_m).norm() < 1e-12);
        assert!(
            crate::frames::rotation_angle_between(&back.world_from_body, &pose.world_from_body)
                < 1e-12
        );
        assert!(pl.rigidity_error_m(&p) < 1e-12);
        let c = pl.weights()[0] * p[0] + pl.weights()[1] * p[1] + pl.weights()[2] * p[2];
        assert!((c - pose.position_m).norm() < 1e-12);
    }

    #[test]
    fn collinear_points_have_no_pose() {
        let pl = payload();
        let p = [Vec3::zeros(), Vec3::x(), 2.0 * Vec3::x()];
        assert!(pl.pose_from_attachments(&p).is_none());
    }

    #[test]
    fn the_payload_hangs_each_cable_length_straight_below_its_robot() {
        let pl = Payload::from_config(&PayloadConfig {
            cable_lengths_m: [0.8, 1.0, 1.3],
            ..PayloadConfig::default()
        });
        let pose = Pose::from_euler(Vec3::new(0.3, -0.2, 1.1), 0.2, -0.3, 2.5);
        let p = pl.attachments_world(&pose);
        // The robots written down independently of the code under test: P_i + l_i e3.
        let robots = [
            p[0] + 0.8 * Vec3::z(),
            p[1] + Vec3::z(),
            p[2] + 1.3 * Vec3::z(),
        ];
        let back = pl.hanging_below(&robots).unwrap();
        assert!((back.position_m - pose.position_m).norm() < 1e-12);
        assert!(
            crate::frames::rotation_angle_between(&back.world_from_body, &pose.world_from_body)
                < 1e-12
        );
        // Robots whose hanging points fall on a line hold no pose.
        let in_line = [
            0.8 * Vec3::z(),
            Vec3::x() + Vec3::z(),
            2.0 * Vec3::x() + 1.3 * Vec3::z(),
        ];
        assert!(pl.hanging_below(&in_line).is_none());
    }

    #[test]
    fn degenerate_triangles_are_judged_at_their_bounds() {
        // A baseline p2 - p1 shorter than 1 nm has no direction, however far p3 is; exactly
        // 1 nm has one.
        let pl = payload();
        let far = Vec3::new(0.0, 10.0, 0.0);
        assert!(
            pl.pose_from_attachments(&[Vec3::zeros(), Vec3::new(5e-10, 0.0, 0.0), far])
                .is_none()
        );
        assert!(
            pl.pose_from_attachments(&[Vec3::zeros(), Vec3::new(1e-9, 0.0, 0.0), far])
                .is_some()
        );
        // The normal's length against 1e-9 times the baseline (at least 1 m): p3 5e-10 m off a
        // 10 m baseline is collinear, 1e-9 m off a 1 m baseline is not.
        let long = Vec3::new(10.0, 0.0, 0.0);
        assert!(
            pl.pose_from_attachments(&[Vec3::zeros(), long, Vec3::new(0.0, 5e-10, 0.0)])
                .is_none()
        );
        assert!(
            pl.pose_from_attachments(&[Vec3::zeros(), long, Vec3::new(0.0, 2e-9, 0.0)])
                .is_some()
        );
        assert!(
            pl.pose_from_attachments(&[Vec3::zeros(), Vec3::x(), Vec3::new(0.0, 1e-9, 0.0)])
                .is_some()
        );
    }

    #[test]
    fn plate_inertia_of_the_paper_payload() {
        let pl = payload();
        let j = pl.inertia_body();
        // A flat plate: Izz = Ixx + Iyy, all positive, symmetric.
        assert!((j[(2, 2)] - j[(0, 0)] - j[(1, 1)]).abs() < 1e-12);
        assert!(j.symmetric_eigenvalues().min() > 0.0);
        // Equilateral-ish triangle of side ~1 m, 0.25 kg: m a^2 / 24 per in-plane axis.
        assert!((j[(0, 0)] - 0.25 / 24.0).abs() < 2e-3, "{j}");
    }
}
