//! The rigid payload: a plate with three attachment points, its mass and inertia.
//!
//! Frame B as in docs/DESIGN.md Sect. 1: P1 = 0, P2 = (x2p, 0, 0), P3 = (x3p, y3p, 0); the rigid body's
//! reference point is the centre of mass C, so attachment points are kept as offsets `P_i - C`
//! in B. The inertia is the configured one or, by default, that of a uniform thin triangular
//! plate computed here from the second moment of the triangle (independently of the mechanics
//! module, so the two are a cross-check).

use nalgebra::{Matrix3, Vector3};
use skyhook_core::config::PayloadConfig;

/// Mass properties and geometry of the payload.
#[derive(Debug, Clone, PartialEq)]
pub struct PayloadModel {
    /// Mass (kg).
    pub mass_kg: f64,
    /// Inertia about C in B axes (kg m^2).
    pub inertia_body: Matrix3<f64>,
    /// Its inverse.
    pub inertia_body_inv: Matrix3<f64>,
    /// Attachment points P_i - C in B (m).
    pub attachments_from_com_m: [Vector3<f64>; 3],
    /// The centre of mass C in B (m).
    pub com_body_m: Vector3<f64>,
    /// Cable free lengths l_i (m).
    pub cable_lengths_m: [f64; 3],
}

impl PayloadModel {
    /// The payload of a validated configuration.
    pub fn from_config(cfg: &PayloadConfig) -> PayloadModel {
        let corners = [
            Vector3::zeros(),
            Vector3::new(cfg.x2p_m, 0.0, 0.0),
            Vector3::new(cfg.x3p_m, cfg.y3p_m, 0.0),
        ];
        let [xc, yc] = cfg.centre_of_mass();
        let com = Vector3::new(xc, yc, 0.0);
        let inertia_body = match cfg.inertia_kg_m2 {
            Some(j) => Matrix3::from_fn(|r, c| j[r][c]),
            None => triangle_plate_inertia(&corners, &com, cfg.mass_kg),
        };
        // A validated configuration's inertia is positive definite: a configured one is checked
        // for it, and the thin plate of a non-collinear triangle (y3p != 0) with positive mass
        // has principal moments S_yy, S_xx, S_xx + S_yy > 0. So it inverts.
        let inertia_body_inv = inertia_body
            .try_inverse()
            .expect("validated positive definite");
        PayloadModel {
            mass_kg: cfg.mass_kg,
            inertia_body,
            inertia_body_inv,
            attachments_from_com_m: corners.map(|p| p - com),
            com_body_m: com,
            cable_lengths_m: cfg.cable_lengths_m,
        }
    }
}

/// Inertia (kg m^2) about the point `about` of a uniform thin triangular plate of mass `m` with
/// corners `v` (any frame): from the plate's second moment about the origin,
/// `S_O = m/12 (sum v_i v_i^T + s s^T)` with `s = sum v_i`, shifted to `about` with the centroid
/// `g = s/3` as `S = S_O - m (a g^T + g a^T) + m a a^T`, then `J = tr(S) I - S`.
pub fn triangle_plate_inertia(v: &[Vector3<f64>; 3], about: &Vector3<f64>, m: f64) -> Matrix3<f64> {
    let s = v[0] + v[1] + v[2];
    let mut second = s * s.transpose();
    for vi in v {
        second += vi * vi.transpose();
    }
    second *= m / 12.0;
    let g = s / 3.0;
    let a = about;
    let shifted = second - m * (a * g.transpose() + g * a.transpose()) + m * a * a.transpose();
    Matrix3::identity() * shifted.trace() - shifted
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn plate_inertia_matches_numerical_integration() {
        // Integrate over the triangle with a fine barycentric grid (midpoint rule).
        let v = [
            Vector3::new(0.0, 0.0, 0.0),
            Vector3::new(1.0, 0.0, 0.0),
            Vector3::new(0.5, 0.87, 0.0),
        ];
        let about = Vector3::new(0.45, 0.3, 0.0);
        let m = 0.25;
        let n = 300;
        let mut j = Matrix3::zeros();
        let mut count = 0usize;
        let mut add = |u: f64, w: f64| {
            let p = v[0] + (v[1] - v[0]) * (u / n as f64) + (v[2] - v[0]) * (w / n as f64);
            let d = p - about;
            j += Matrix3::identity() * d.norm_squared() - d * d.transpose();
            count += 1;
        };
        for a in 0..n {
            for b in 0..(n - a) {
                // Centroids of the two sub-triangles of each grid cell inside the triangle.
                add(a as f64 + 1.0 / 3.0, b as f64 + 1.0 / 3.0);
                if a + b + 1 < n {
                    add(a as f64 + 2.0 / 3.0, b as f64 + 2.0 / 3.0);
                }
            }
        }
        j *= m / count as f64;
        let exact = triangle_plate_inertia(&v, &about, m);
        assert!((j - exact).abs().max() < 1e-5, "{j} vs {exact}");
        // A plate: Izz = Ixx + Iyy.
        assert!((exact[(2, 2)] - exact[(0, 0)] - exact[(1, 1)]).abs() < 1e-12);
    }

    #[test]
    fn attachments_are_relative_to_the_centre_of_mass() {
        let p = PayloadModel::from_config(&PayloadConfig::default());
        let sum: Vector3<f64> = p.attachments_from_com_m.iter().sum();
        // The default centre of mass is the centroid.
        assert!(sum.norm() < 1e-12);
        assert!(p.inertia_body.symmetric_eigenvalues().min() > 0.0);
    }
}
