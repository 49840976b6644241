//! Cone constraints (Proposition 1, eqs. 9-10, docs/DESIGN.md Sect. 5).
//!
//! For robot i, `A_i = [p_i - p_j, p_i - p_k, e3]` (j < k, both != i) and
//! `eta_i = A_i^{-1} (q_i - p_i)`. The equilibrium found by the SOCP is the unique pose of the
//! rigid payload when every eta_ij > 0; min_ij eta_ij is the cone margin.

use super::Vec3;
use nalgebra::Matrix3;
use serde::Serialize;

/// The other two attachment indices (j, k), j < k, for robot i.
pub const fn others(i: usize) -> (usize, usize) {
    match i {
        0 => (1, 2),
        1 => (0, 2),
        _ => (0, 1),
    }
}

/// Cone coordinates of all three robots.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ConeReport {
    /// `eta[i]` = (eta_i1, eta_i2, eta_i3): coefficients of q_i - p_i on p_i - p_j, p_i - p_k
    /// (dimensionless) and e3 (m). NaN when A_i is singular (payload plane vertical).
    pub eta: [[f64; 3]; 3],
    /// min_ij eta_ij; NaN when some A_i is singular.
    pub margin: f64,
}

impl ConeReport {
    /// True when Proposition 1 guarantees a unique payload pose (every eta_ij > 0).
    pub fn unique(&self) -> bool {
        self.margin > 0.0
    }

    /// Robot i's smallest cone coordinate.
    pub fn robot_margin(&self, i: usize) -> f64 {
        let e = self.eta[i];
        if e.iter().any(|x| x.is_nan()) {
            f64::NAN
        } else {
            e[0].min(e[1]).min(e[2])
        }
    }
}

/// `A_i = [p_i - p_j, p_i - p_k, e3]`.
pub fn cone_matrix(attachments: &[Vec3; 3], i: usize) -> Matrix3<f64> {
    let (j, k) = others(i);
    let p = attachments;
    Matrix3::from_columns(&[p[i] - p[j], p[i] - p[k], Vec3::z()])
}

/// The cone matrices' inverses A_i^{-1} for one placement of the attachment points, computed
/// once and reused for many robot positions (the planner checks thousands per payload pose).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ConeFrame {
    attachments: [Vec3; 3],
    inverses: [Option<Matrix3<f64>>; 3],
}

impl ConeFrame {
    /// The frame of attachment points `attachments` (W, m).
    pub fn new(attachments: &[Vec3; 3]) -> ConeFrame {
        ConeFrame {
            attachments: *attachments,
            inverses: [0, 1, 2].map(|i| cone_matrix(attachments, i).try_inverse()),
        }
    }

    /// Cone coordinates of every robot and the margin.
    pub fn report(&self, robots: &[Vec3; 3]) -> ConeReport {
        let mut eta = [[f64::NAN; 3]; 3];
        let mut margin = f64::INFINITY;
        for i in 0..3 {
            let e = self.inverses[i]
                .map(|inv| inv * (robots[i] - self.attachments[i]))
                .filter(|e| e.iter().all(|x| x.is_finite()));
            match e {
                Some(e) => {
                    eta[i] = [e.x, e.y, e.z];
                    margin = margin.min(e.min());
                }
                None => margin = f64::NAN,
            }
        }
        ConeReport { eta, margin }
    }
}

/// Cone coordinates of every robot and the margin.
pub fn cone_report(attachments: &[Vec3; 3], robots: &[Vec3; 3]) -> ConeReport {
    ConeFrame::new(attachments).report(robots)
}

#[cfg(test)]
mod tests {

    #[test]
    fn uniqueness_needs_every_cone_coordinate_strictly_positive() {
        // Proposition 1 holds inside the cones: a robot on a cone's boundary plane (a margin
        // of exactly 0) guarantees nothing, nor does a singular A_i (NaN).
        let at = |margin: f64| ConeReport {
            eta: [[margin, 1.0, 1.0], [1.0; 3], [1.0; 3]],
            margin,
        };
        assert!(!at(0.0).unique());
        assert!(!at(-0.0).unique());
        assert!(!at(-1e-12).unique());
        assert!(!at(f64::NAN).unique());
        assert!(at(1e-12).unique());
    }

    use super::*;

    #[test]
    fn eta_reconstructs_the_cable_vector() {
        let p = [
            Vec3::new(0.0, 0.0, 1.0),
            Vec3::new(1.0, 0.1, 1.1),
            Vec3::new(0.5, 0.87, 0.9),
        ];
        let q = [
            Vec3::new(-0.3, -0.2, 1.9),
            Vec3::new(1.4, -0.2, 2.0),
            Vec3::new(0.5, 1.3, 1.8),
        ];
        let r = cone_report(&p, &q);
        for i in 0..3 {
            let a = cone_matrix(&p, i);
            let e = Vec3::from(r.eta[i]);
            assert!((a * e + p[i] - q[i]).norm() < 1e-12);
        }
        assert!(r.unique(), "{r:?}");
        // A robot straight above the centroid is outside its cone.
        let c = (p[0] + p[1] + p[2]) / 3.0 + Vec3::z();
        let r2 = cone_report(&p, &[c, q[1], q[2]]);
        assert!(!r2.unique());
        assert!(r2.robot_margin(0) < 0.0);
    }

    #[test]
    fn vertical_payload_is_singular() {
        let p = [
            Vec3::zeros(),
            Vec3::new(0.0, 0.0, 1.0),
            Vec3::new(1.0, 0.0, 0.5),
        ];
        let q = p.map(|x| x + Vec3::new(0.0, 1.0, 0.0));
        let r = cone_report(&p, &q);
        assert!(r.margin.is_nan());
        assert!(!r.unique());
    }
}
