//! Frames and their conversions: the only place that knows MAVLink's LOCAL_NED / BODY_FRD.
//!
//! All planning and control math works in the world frame W (x, y horizontal, z up) with
//! FLU bodies (x forward, y left, z up). MAVLink speaks NED (north, east, down) and FRD bodies
//! (forward, right, down). docs/DESIGN.md Sect. 1:
//! `v_ned = T v_w` with `T = [[0,1,0],[1,0,0],[0,0,-1]]` and
//! `R_ned_frd = T * R_w_flu * diag(1,-1,-1)`.
//!
//! Euler angles are Tait-Bryan Z-Y-X: `R = Rz(yaw) Ry(pitch) Rx(roll)`.
//!
//! Heading: a world yaw `psi` (from world +x, counter-clockwise seen from above) is the NED
//! heading `pi/2 - psi` (from north = world +y, clockwise): world yaw 0 is NED heading +90 deg
//! (east). The vehicles are told their own pose in this NED frame ([`odometry_ned_frd`]), so
//! their estimators' headings and the headings the ground station commands are the same angle.

use nalgebra::{Matrix3, Rotation3, UnitQuaternion, Vector3};

/// The world-to-NED axis permutation `T` (its own inverse).
pub fn t_ned_world() -> Matrix3<f64> {
    Matrix3::new(0.0, 1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, -1.0)
}

/// FLU <-> FRD body axis flip `diag(1, -1, -1)` (its own inverse).
pub fn flip_flu_frd() -> Matrix3<f64> {
    Matrix3::from_diagonal(&Vector3::new(1.0, -1.0, -1.0))
}

/// A world-frame (z up) vector expressed in local NED.
pub fn ned_from_world(v_w: &Vector3<f64>) -> Vector3<f64> {
    Vector3::new(v_w.y, v_w.x, -v_w.z)
}

/// A local NED vector expressed in the world frame (z up).
pub fn world_from_ned(v_ned: &Vector3<f64>) -> Vector3<f64> {
    Vector3::new(v_ned.y, v_ned.x, -v_ned.z)
}

/// Attitude conversion: a world-from-FLU-body rotation to the NED-from-FRD rotation MAVLink uses.
pub fn ned_frd_from_world_flu(world_from_flu: &Rotation3<f64>) -> Rotation3<f64> {
    let m = t_ned_world() * world_from_flu.matrix() * flip_flu_frd();
    Rotation3::from_matrix_unchecked(m)
}

/// Attitude conversion: a NED-from-FRD rotation (MAVLink) to world-from-FLU.
pub fn world_flu_from_ned_frd(ned_from_frd: &Rotation3<f64>) -> Rotation3<f64> {
    let m = t_ned_world() * ned_from_frd.matrix() * flip_flu_frd();
    Rotation3::from_matrix_unchecked(m)
}

/// The MAVLink quaternion `[w, x, y, z]` (NED from FRD) of a world-from-FLU attitude.
pub fn q_ned_frd(world_from_flu: &Rotation3<f64>) -> [f32; 4] {
    let q = UnitQuaternion::from_rotation_matrix(&ned_frd_from_world_flu(world_from_flu));
    // Keep w >= 0: the same attitude, one canonical sign.
    let s = if q.w < 0.0 { -1.0 } else { 1.0 };
    [
        (s * q.w) as f32,
        (s * q.i) as f32,
        (s * q.j) as f32,
        (s * q.k) as f32,
    ]
}

/// The world-from-FLU attitude of a MAVLink quaternion `[w, x, y, z]` (NED from FRD).
/// The quaternion is normalized first; `None` when it is zero or not finite.
pub fn world_flu_from_q_ned_frd(q: [f32; 4]) -> Option<Rotation3<f64>> {
    let v = nalgebra::Quaternion::new(q[0] as f64, q[1] as f64, q[2] as f64, q[3] as f64);
    let n = v.norm();
    if !n.is_finite() || n < 1e-6 {
        return None;
    }
    let ned_from_frd = UnitQuaternion::from_quaternion(v).to_rotation_matrix();
    Some(world_flu_from_ned_frd(&ned_from_frd))
}

/// `R = Rz(yaw) Ry(pitch) Rx(roll)` (rad): the world-from-body rotation of Z-Y-X Euler angles.
pub fn rotation_from_euler(roll_rad: f64, pitch_rad: f64, yaw_rad: f64) -> Rotation3<f64> {
    Rotation3::from_euler_angles(roll_rad, pitch_rad, yaw_rad)
}

/// Z-Y-X Euler angles `(roll, pitch, yaw)` (rad) of a world-from-body rotation; pitch in
/// [-pi/2, pi/2], roll and yaw in (-pi, pi].
pub fn euler_from_rotation(world_from_body: &Rotation3<f64>) -> (f64, f64, f64) {
    world_from_body.euler_angles()
}

/// Body rates: world-frame FLU angular velocity components (p, q, r) to FRD (p, -q, -r).
pub fn frd_from_flu(v_flu: &Vector3<f64>) -> Vector3<f64> {
    Vector3::new(v_flu.x, -v_flu.y, -v_flu.z)
}

/// FRD body vector to FLU (the same flip).
pub fn flu_from_frd(v_frd: &Vector3<f64>) -> Vector3<f64> {
    frd_from_flu(v_frd)
}

/// A world-frame state as MAVLink's ODOMETRY carries it: `frame_id` LOCAL_NED for the pose,
/// `child_frame_id` BODY_FRD for the velocity.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OdometryNedFrd {
    /// Position in local NED (m).
    pub position_ned_m: Vector3<f64>,
    /// Attitude `[w, x, y, z]`, body FRD to local NED, w >= 0.
    pub q_ned_frd: [f32; 4],
    /// Velocity in the body's FRD axes (m/s).
    pub velocity_frd_m_s: Vector3<f64>,
}

/// The ODOMETRY form of a body at `position_w` (W, m) with attitude `world_from_flu` moving at
/// `velocity_w` (W, m/s): NED position, NED-from-FRD quaternion, FRD body velocity
/// `diag(1,-1,-1) R^T v_w`.
pub fn odometry_ned_frd(
    position_w: &Vector3<f64>,
    world_from_flu: &Rotation3<f64>,
    velocity_w: &Vector3<f64>,
) -> OdometryNedFrd {
    OdometryNedFrd {
        position_ned_m: ned_from_world(position_w),
        q_ned_frd: q_ned_frd(world_from_flu),
        velocity_frd_m_s: frd_from_flu(&(world_from_flu.inverse() * velocity_w)),
    }
}

/// The NED heading (rad, from north, clockwise seen from above, in (-pi, pi]) of a world yaw
/// (rad, from world +x, counter-clockwise): `pi/2 - yaw`.
pub fn ned_heading_from_world_yaw(yaw_rad: f64) -> f64 {
    wrap_pi(std::f64::consts::FRAC_PI_2 - yaw_rad)
}

/// The world yaw (rad, in (-pi, pi]) of a NED heading (rad): `pi/2 - heading`.
pub fn world_yaw_from_ned_heading(heading_rad: f64) -> f64 {
    wrap_pi(std::f64::consts::FRAC_PI_2 - heading_rad)
}

/// An angle (rad) wrapped to (-pi, pi].
pub fn wrap_pi(angle_rad: f64) -> f64 {
    use std::f64::consts::{PI, TAU};
    let a = (angle_rad + PI).rem_euclid(TAU) - PI;
    if a <= -PI { a + TAU } else { a }
}

/// The angle (rad) between two rotations: |log(a^T b)|.
pub fn rotation_angle_between(a: &Rotation3<f64>, b: &Rotation3<f64>) -> f64 {
    // Through the quaternion: well defined for slightly non-orthonormal inputs (acos of a trace
    // a rounding error above 1 would be NaN).
    let qa = UnitQuaternion::from_rotation_matrix(a);
    let qb = UnitQuaternion::from_rotation_matrix(b);
    qa.angle_to(&qb)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::FRAC_PI_2;

    fn ned_euler(world_from_flu: &Rotation3<f64>) -> (f64, f64, f64) {
        ned_frd_from_world_flu(world_from_flu).euler_angles()
    }

    #[test]
    fn level_facing_world_x_is_ned_yaw_90() {
        let q = q_ned_frd(&Rotation3::identity());
        let h = std::f32::consts::FRAC_1_SQRT_2;
        for (a, b) in q.iter().zip([h, 0.0, 0.0, h]) {
            assert!((a - b).abs() < 1e-6, "{q:?}");
        }
        let (r, p, y) = ned_euler(&Rotation3::identity());
        assert!(r.abs() < 1e-12 && p.abs() < 1e-12);
        assert!((y - FRAC_PI_2).abs() < 1e-12);
    }

    #[test]
    fn positive_world_roll_stays_positive_ned_roll() {
        let (r, p, _) = ned_euler(&rotation_from_euler(0.2, 0.0, 0.0));
        assert!((r - 0.2).abs() < 1e-12, "roll {r}");
        assert!(p.abs() < 1e-12);
    }

    #[test]
    fn positive_world_pitch_is_negative_ned_pitch() {
        let (r, p, _) = ned_euler(&rotation_from_euler(0.0, 0.2, 0.0));
        assert!(r.abs() < 1e-12);
        assert!((p + 0.2).abs() < 1e-12, "pitch {p}");
    }

    #[test]
    fn vectors_and_quaternions_round_trip() {
        let v = Vector3::new(1.0, -2.0, 3.0);
        assert_eq!(world_from_ned(&ned_from_world(&v)), v);
        assert_eq!(ned_from_world(&v), t_ned_world() * v);
        for (r, p, y) in [(0.1, -0.3, 2.0), (-1.0, 0.5, -3.0), (0.0, 0.0, 0.0)] {
            let rot = rotation_from_euler(r, p, y);
            let back = world_flu_from_q_ned_frd(q_ned_frd(&rot)).unwrap();
            let err = rotation_angle_between(&rot, &back);
            assert!(err < 1e-6, "round trip error {err} rad");
            let (r2, p2, y2) = euler_from_rotation(&rot);
            assert!((r - r2).abs() < 1e-12 && (p - p2).abs() < 1e-12 && (y - y2).abs() < 1e-12);
        }
        assert!(world_flu_from_q_ned_frd([0.0; 4]).is_none());
        assert!(world_flu_from_q_ned_frd([f32::NAN, 0.0, 0.0, 1.0]).is_none());
    }

    #[test]
    fn odometry_form_round_trips_and_headings_match_the_quaternion() {
        let rot = rotation_from_euler(0.1, -0.2, 0.8);
        let p = Vector3::new(0.4, -1.2, 0.9);
        let v = Vector3::new(0.3, 0.1, -0.2);
        let o = odometry_ned_frd(&p, &rot, &v);
        assert_eq!(o.position_ned_m, Vector3::new(-1.2, 0.4, -0.9));
        let back = world_flu_from_q_ned_frd(o.q_ned_frd).unwrap();
        assert!(rotation_angle_between(&back, &rot) < 1e-6);
        // The FRD body velocity, rotated back to the world, is the world velocity.
        let v_back = rot * flu_from_frd(&o.velocity_frd_m_s);
        assert!((v_back - v).norm() < 1e-12);
        // The commanded world yaw and the NED heading the vehicle is told are one angle.
        for yaw in [0.0, 0.8, -2.5, 3.1] {
            let (_, _, ned_yaw) =
                ned_frd_from_world_flu(&rotation_from_euler(0.0, 0.0, yaw)).euler_angles();
            let h = ned_heading_from_world_yaw(yaw);
            assert!(
                wrap_pi(h - ned_yaw).abs() < 1e-12,
                "{yaw}: {h} vs {ned_yaw}"
            );
            assert!(wrap_pi(world_yaw_from_ned_heading(h) - yaw).abs() < 1e-12);
        }
        assert!((ned_heading_from_world_yaw(0.0) - FRAC_PI_2).abs() < 1e-15);
        assert_eq!(wrap_pi(-std::f64::consts::PI), std::f64::consts::PI);
        assert!((wrap_pi(7.0) - (7.0 - std::f64::consts::TAU)).abs() < 1e-12);
    }

    #[test]
    fn thrust_axis_maps_to_minus_down() {
        // Body z (up, FLU) in world is the thrust direction; in NED it is -z_frd.
        let rot = rotation_from_euler(0.3, -0.2, 1.0);
        let thrust_w = rot * Vector3::z();
        let ned = ned_frd_from_world_flu(&rot);
        let thrust_ned = ned * Vector3::new(0.0, 0.0, -1.0);
        assert!((ned_from_world(&thrust_w) - thrust_ned).norm() < 1e-12);
    }
}
