//! A massless cable that only pulls: a unilateral stiff spring-damper.
//!
//! With `d = q - p` from the payload's attachment point to the vehicle and stretch
//! `s = |d| - l`, the tension is `T = max(0, k s + c ds/dt)` while `s > 0` and 0 otherwise: the
//! cable is slack when not stretched, the damper acts only while taut, and the damper never makes
//! the cable push. Equal and opposite forces `T u` (on the payload, toward the vehicle) and
//! `-T u` (on the vehicle) with `u = d / |d|`. This is the regularized form of the paper's
//! complementarity condition (1): tension and slack are never both positive, and the stretch at a
//! tension T is T/k (0.25 mm at 1 N with the default 4000 N/m).

use nalgebra::Vector3;

/// One cable between vehicle `vehicle` and payload attachment point `attachment`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Cable {
    /// Index of the vehicle at the upper end.
    pub vehicle: usize,
    /// Index of the payload attachment point (P1, P2, P3 = 0, 1, 2).
    pub attachment: usize,
    /// Free length l (m).
    pub length_m: f64,
    /// Axial stiffness k while stretched (N/m).
    pub stiffness_n_m: f64,
    /// Axial damping c while taut (N s/m).
    pub damping_n_s_m: f64,
}

impl Cable {
    /// Tension (N) and unit direction from the attachment point to the vehicle, for the two end
    /// positions (m) and velocities (m/s). The direction is `None` when the ends coincide.
    pub fn tension(
        &self,
        vehicle_m: &Vector3<f64>,
        vehicle_m_s: &Vector3<f64>,
        attachment_m: &Vector3<f64>,
        attachment_m_s: &Vector3<f64>,
    ) -> (f64, Option<Vector3<f64>>) {
        let d = vehicle_m - attachment_m;
        let len = d.norm();
        if len < 1e-12 {
            return (0.0, None);
        }
        let u = d / len;
        let stretch = len - self.length_m;
        if stretch <= 0.0 {
            return (0.0, Some(u));
        }
        let rate = u.dot(&(vehicle_m_s - attachment_m_s));
        let t = (self.stiffness_n_m * stretch + self.damping_n_s_m * rate).max(0.0);
        (t, Some(u))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cable() -> Cable {
        Cable {
            vehicle: 0,
            attachment: 0,
            length_m: 1.0,
            stiffness_n_m: 1000.0,
            damping_n_s_m: 10.0,
        }
    }

    #[test]
    fn pulls_only_when_stretched() {
        let c = cable();
        let z = Vector3::zeros();
        let (t, u) = c.tension(&Vector3::new(0.0, 0.0, 1.01), &z, &z, &z);
        assert!((t - 10.0).abs() < 1e-9);
        assert!((u.unwrap() - Vector3::z()).norm() < 1e-12);
        let (t, _) = c.tension(&Vector3::new(0.0, 0.0, 0.99), &z, &z, &z);
        assert_eq!(t, 0.0);
        // Damping adds while stretching ...
        let (t, _) = c.tension(&Vector3::new(0.0, 0.0, 1.01), &Vector3::z(), &z, &z);
        assert!((t - 20.0).abs() < 1e-9);
        // ... but never pushes while the ends close in fast.
        let (t, _) = c.tension(
            &Vector3::new(0.0, 0.0, 1.001),
            &(-Vector3::z() * 5.0),
            &z,
            &z,
        );
        assert_eq!(t, 0.0);
        // Slack while moving apart: no damping force either.
        let (t, _) = c.tension(&Vector3::new(0.0, 0.0, 0.5), &(Vector3::z() * 5.0), &z, &z);
        assert_eq!(t, 0.0);
    }
}
