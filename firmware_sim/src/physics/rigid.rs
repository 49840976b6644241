//! A 6-DOF rigid body and its semi-implicit Euler step.

use nalgebra::{Matrix3, UnitQuaternion, Vector3};

/// State of a rigid body: the pose of its reference point (the centre of mass) and its twist.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RigidBody {
    /// World position of the centre of mass (m).
    pub position_m: Vector3<f64>,
    /// World velocity of the centre of mass (m/s).
    pub velocity_m_s: Vector3<f64>,
    /// Rotation from the body frame to the world frame (`world_from_body`).
    pub attitude: UnitQuaternion<f64>,
    /// Angular velocity in the body frame (rad/s).
    pub rates_body_rad_s: Vector3<f64>,
}

impl RigidBody {
    /// A body at rest.
    pub fn at_rest(position_m: Vector3<f64>, attitude: UnitQuaternion<f64>) -> RigidBody {
        RigidBody {
            position_m,
            velocity_m_s: Vector3::zeros(),
            attitude,
            rates_body_rad_s: Vector3::zeros(),
        }
    }

    /// World position of a point given in the body frame relative to the centre of mass (m).
    pub fn point_world(&self, offset_body_m: &Vector3<f64>) -> Vector3<f64> {
        self.position_m + self.attitude * offset_body_m
    }

    /// World velocity of a point given in the body frame relative to the centre of mass (m/s).
    pub fn point_velocity(&self, offset_body_m: &Vector3<f64>) -> Vector3<f64> {
        let omega_w = self.attitude * self.rates_body_rad_s;
        self.velocity_m_s + omega_w.cross(&(self.attitude * offset_body_m))
    }

    /// Angular velocity in the world frame (rad/s).
    pub fn rates_world_rad_s(&self) -> Vector3<f64> {
        self.attitude * self.rates_body_rad_s
    }

    /// One semi-implicit (symplectic) Euler step of `dt_s`: velocities first from the force
    /// (world, N) and the torque about the centre of mass (body, N m), then the pose from the
    /// new velocities. Euler's equations include the gyroscopic term `omega x J omega`.
    pub fn step(
        &mut self,
        mass_kg: f64,
        inertia_body: &Matrix3<f64>,
        inertia_body_inv: &Matrix3<f64>,
        force_world_n: &Vector3<f64>,
        torque_body_n_m: &Vector3<f64>,
        dt_s: f64,
    ) {
        self.velocity_m_s += force_world_n * (dt_s / mass_kg);
        let w = self.rates_body_rad_s;
        let w_dot = inertia_body_inv * (torque_body_n_m - w.cross(&(inertia_body * w)));
        self.rates_body_rad_s += w_dot * dt_s;
        self.position_m += self.velocity_m_s * dt_s;
        let dq = UnitQuaternion::from_scaled_axis(self.rates_body_rad_s * dt_s);
        self.attitude = UnitQuaternion::new_normalize((self.attitude * dq).into_inner());
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn free_rotation_conserves_angular_momentum_and_energy() {
        // An asymmetric body spinning about a skewed axis (no torque): the world angular
        // momentum and the kinetic energy must stay put up to the integrator's O(dt) drift.
        let j = Matrix3::from_diagonal(&Vector3::new(0.01, 0.02, 0.03));
        let j_inv = j.try_inverse().unwrap();
        let mut b = RigidBody::at_rest(Vector3::zeros(), UnitQuaternion::identity());
        b.rates_body_rad_s = Vector3::new(0.3, 2.0, 0.2);
        let momentum = |b: &RigidBody| b.attitude * (j * b.rates_body_rad_s);
        let energy = |b: &RigidBody| 0.5 * b.rates_body_rad_s.dot(&(j * b.rates_body_rad_s));
        let (l0, e0) = (momentum(&b), energy(&b));
        for _ in 0..10_000 {
            b.step(1.0, &j, &j_inv, &Vector3::zeros(), &Vector3::zeros(), 1e-4);
        }
        assert!((momentum(&b) - l0).norm() / l0.norm() < 2e-3);
        assert!((energy(&b) - e0).abs() / e0 < 2e-3);
        assert!((b.attitude.norm() - 1.0).abs() < 1e-12);
    }

    #[test]
    fn constant_force_gives_the_expected_motion() {
        let j = Matrix3::identity();
        let mut b = RigidBody::at_rest(Vector3::zeros(), UnitQuaternion::identity());
        let f = Vector3::new(0.0, 0.0, 2.0);
        let dt = 1e-3;
        for _ in 0..1000 {
            b.step(2.0, &j, &j, &f, &Vector3::zeros(), dt);
        }
        // a = 1 m/s^2 for 1 s: v = 1, x = 0.5 (+ dt/2 from the symplectic step).
        assert!((b.velocity_m_s.z - 1.0).abs() < 1e-12);
        assert!((b.position_m.z - 0.5).abs() < 1e-3);
    }

    #[test]
    fn point_velocity_is_the_rigid_field() {
        let mut b = RigidBody::at_rest(
            Vector3::new(1.0, 2.0, 3.0),
            UnitQuaternion::from_euler_angles(0.1, 0.2, 0.3),
        );
        b.velocity_m_s = Vector3::new(0.1, 0.0, -0.2);
        b.rates_body_rad_s = Vector3::new(0.5, -0.4, 0.3);
        let r = Vector3::new(0.3, -0.2, 0.1);
        // Finite difference of the point's position over a tiny step.
        let mut c = b;
        let j = Matrix3::identity();
        c.step(1.0, &j, &j, &Vector3::zeros(), &Vector3::zeros(), 1e-7);
        let fd = (c.point_world(&r) - b.point_world(&r)) / 1e-7;
        assert!((fd - b.point_velocity(&r)).norm() < 1e-5);
    }
}
