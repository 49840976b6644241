//! Stability of an equilibrium (paper Sect. 5.1, docs/DESIGN.md Sect. 7): the reduced Hessian of the
//! potential energy on the taut-cable manifold and the natural frequencies.
//!
//! The pose is perturbed by x = (dr, phi) with `R = exp([phi]x) R0`. With d_i = R0 (P_i - C) and
//! v_i = q_i - p_i, the cable constraints h_i = (|q_i - p_i|^2 - l_i^2) / 2 have gradients
//! `[-v_i ; -(d_i x v_i)]` and Hessians `Jp_i^T Jp_i` (`Jp_i = [I, -[d_i]x]`) minus, in the rotation
//! block, `(v_i d_i^T + d_i v_i^T) / 2 - (v_i . d_i) I`. The potential U = m g0 e3 . r is linear,
//! so the Hessian of the Lagrangian is H_L = sum_i mu_i H_i with mu_i = T_i / l_i, and the
//! reduced Hessian is H = Z^T H_L Z, Z an orthonormal basis of the tangent space (the null space
//! of the 3x6 constraint Jacobian). The equilibrium is stable iff eig_min(H) > 0.
//!
//! `tests/planning_hessian.rs` checks H independently: 0.5 eps^2 z^T H z against the potential
//! energy rise after moving eps along Z z and projecting back onto the manifold (finite-difference
//! Jacobian, geometry only), and the natural frequencies against det(H - w^2 Z^T M Z) = 0.
//!
//! H is in mixed coordinates (m for dr, rad for phi), so eig_min(H), the paper's printed
//! D_frequency, depends on that choice of units; the natural frequencies do not. The planner ranks
//! by the lowest natural frequency (docs/DESIGN.md Sect. 7: D_frequency = -omega_min) and keeps
//! eig_min(H) > 0 as the stability filter; [`lowest_mode`] computes both for screening.

use super::{Payload, Pose, Vec3};
use nalgebra::{Matrix3, Matrix6, Matrix6x3, SMatrix, SymmetricEigen, Vector3, Vector6};

/// The reduced Hessian and what follows from it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Stability {
    /// H = Z^T H_L Z (J; mixed units of m and rad, as in the paper).
    pub hessian: Matrix3<f64>,
    /// Orthonormal tangent basis Z (6x3) in (dr, phi) coordinates.
    pub tangent: Matrix6x3<f64>,
    /// Eigenvalues of H, ascending.
    pub eigenvalues: [f64; 3],
    /// Natural frequencies (Hz) from the generalized eigenproblem (H, Z^T M Z), ascending;
    /// NaN for a mode with a negative eigenvalue (unstable).
    pub natural_frequencies_hz: [f64; 3],
    /// Mode shapes, one column per natural frequency in the same order: the pose displacement
    /// x = Z y = (dr (m), phi (rad)) of the mode, normalized to unit mass, x^T M x = 1 (kg m^2
    /// in these mixed units), with its largest component positive. NaN when Z^T M Z is not
    /// positive definite.
    pub mode_shapes: Matrix6x3<f64>,
}

impl Stability {
    /// Smallest eigenvalue of H; D_frequency = -eig_min.
    pub fn eig_min(&self) -> f64 {
        self.eigenvalues[0]
    }

    /// True when the equilibrium is a strict local minimum of the potential energy.
    pub fn stable(&self) -> bool {
        self.eig_min() > 0.0
    }

    /// The displacement x = (dr, phi) (m, rad) of mode `k` (0: the lowest frequency), see
    /// [`Stability::mode_shapes`].
    pub fn mode_shape(&self, k: usize) -> Vector6<f64> {
        self.mode_shapes.column(k).into_owned()
    }
}

/// The stability filter and the frequency metric's measure of one configuration, for
/// screening many ([`lowest_mode`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LowestMode {
    /// Smallest eigenvalue of H (J per unit of the (m, rad) coordinates); stable iff > 0.
    pub eig_min: f64,
    /// The lowest natural frequency (Hz); NaN when unstable.
    pub frequency_hz: f64,
}

fn skew(v: &Vec3) -> Matrix3<f64> {
    Matrix3::new(0.0, -v.z, v.y, v.z, 0.0, -v.x, -v.y, v.x, 0.0)
}

/// The 3x6 constraint Jacobian (rows grad h_i^T).
pub fn constraint_jacobian(
    payload: &Payload,
    pose: &Pose,
    robots_m: &[Vec3; 3],
) -> SMatrix<f64, 3, 6> {
    let p = payload.attachments_world(pose);
    let mut g = SMatrix::<f64, 3, 6>::zeros();
    for i in 0..3 {
        let d = p[i] - pose.position_m;
        let v = robots_m[i] - p[i];
        let m = d.cross(&v);
        g.fixed_view_mut::<1, 3>(i, 0).copy_from(&(-v.transpose()));
        g.fixed_view_mut::<1, 3>(i, 3).copy_from(&(-m.transpose()));
    }
    g
}

/// Hessian of the Lagrangian, sum_i mu_i H_i, with mu_i = T_i / l_i.
pub fn lagrangian_hessian(
    payload: &Payload,
    pose: &Pose,
    robots_m: &[Vec3; 3],
    tensions_n: &[f64; 3],
) -> Matrix6<f64> {
    let p = payload.attachments_world(pose);
    let lengths = payload.cable_lengths_m();
    let mut hl = Matrix6::zeros();
    for i in 0..3 {
        let d = p[i] - pose.position_m;
        let v = robots_m[i] - p[i];
        let mu = tensions_n[i] / lengths[i];
        let sd = skew(&d);
        // Jp^T Jp with Jp = [I, -S]: [[I, -S], [S, -S^2]] since S^T = -S.
        let mut h = Matrix6::zeros();
        h.fixed_view_mut::<3, 3>(0, 0)
            .copy_from(&Matrix3::identity());
        h.fixed_view_mut::<3, 3>(0, 3).copy_from(&(-sd));
        h.fixed_view_mut::<3, 3>(3, 0).copy_from(&sd);
        let rot = -sd * sd - ((v * d.transpose() + d * v.transpose()) * 0.5)
            + Matrix3::identity() * v.dot(&d);
        h.fixed_view_mut::<3, 3>(3, 3).copy_from(&rot);
        hl += h * mu;
    }
    hl
}

/// An orthonormal basis of the null space of the 3x6 Jacobian `g` (full-rank rows), from the
/// Householder QR of g^T: the last three columns of the full Q.
pub fn tangent_basis(g: &SMatrix<f64, 3, 6>) -> Matrix6x3<f64> {
    let qr = g.transpose().qr();
    let mut qt = Matrix6::<f64>::identity();
    qr.q_tr_mul(&mut qt);
    // Rows 3..6 of Q^T are the orthogonal complement of range(g^T).
    qt.fixed_view::<3, 6>(3, 0).transpose()
}

/// The reduced Hessian H = Z^T H_L Z (symmetrized) and the tangent basis Z, for the payload at
/// `pose` hanging from robots at `robots_m` (m) with cable tensions `tensions_n` (N).
///
/// The tensions must be the equilibrium tensions of this configuration (e.g. the inverse
/// problem's, or `statics::equilibrium_tensions` with a ~0 residual): they are the Lagrange
/// multipliers mu_i = T_i / l_i, and with any other tensions the result is not a Hessian of the
/// energy on the manifold.
pub fn reduced_hessian(
    payload: &Payload,
    pose: &Pose,
    robots_m: &[Vec3; 3],
    tensions_n: &[f64; 3],
) -> (Matrix3<f64>, Matrix6x3<f64>) {
    let g = constraint_jacobian(payload, pose, robots_m);
    let z = tangent_basis(&g);
    let hl = lagrangian_hessian(payload, pose, robots_m, tensions_n);
    let h = z.transpose() * hl * z;
    ((h + h.transpose()) * 0.5, z)
}

/// eig_min(H) alone (J per unit of the (m, rad) coordinates), cheaper than [`stability`] for
/// screening many configurations. Same preconditions as [`reduced_hessian`].
pub fn eig_min(payload: &Payload, pose: &Pose, robots_m: &[Vec3; 3], tensions_n: &[f64; 3]) -> f64 {
    let (h, _) = reduced_hessian(payload, pose, robots_m, tensions_n);
    h.symmetric_eigenvalues().min()
}

/// eig_min(H) and, when it is positive, the lowest natural frequency, without eigenvectors:
/// what the planner needs of every sample in Q_M. Same preconditions as [`reduced_hessian`].
pub fn lowest_mode(
    payload: &Payload,
    pose: &Pose,
    robots_m: &[Vec3; 3],
    tensions_n: &[f64; 3],
) -> LowestMode {
    let (h, z) = reduced_hessian(payload, pose, robots_m, tensions_n);
    let eig_min = h.symmetric_eigenvalues().min();
    let frequency_hz = if eig_min > 0.0 {
        mass_normalized(&h, &reduced_mass(payload, pose, &z))
            .map_or(f64::NAN, |(a, _)| hz(a.symmetric_eigenvalues().min()))
    } else {
        f64::NAN
    };
    LowestMode {
        eig_min,
        frequency_hz,
    }
}

/// Z^T M Z with M = diag(m I, J_world): the payload's mass and inertia on the tangent space.
fn reduced_mass(payload: &Payload, pose: &Pose, z: &Matrix6x3<f64>) -> Matrix3<f64> {
    let mut mass = Matrix6::zeros();
    mass.fixed_view_mut::<3, 3>(0, 0)
        .copy_from(&(Matrix3::identity() * payload.mass_kg()));
    mass.fixed_view_mut::<3, 3>(3, 3)
        .copy_from(&payload.inertia_world(pose));
    z.transpose() * mass * z
}

/// The generalized eigenproblem H y = w^2 Mz y as the symmetric A = L^-1 H L^-T with
/// Mz = L L^T: (A, L^-1). `None` when Mz is not positive definite (it is for a positive mass
/// and inertia).
fn mass_normalized(h: &Matrix3<f64>, mz: &Matrix3<f64>) -> Option<(Matrix3<f64>, Matrix3<f64>)> {
    let l_inv = mz.cholesky()?.l().try_inverse()?;
    let a = l_inv * h * l_inv.transpose();
    Some(((a + a.transpose()) * 0.5, l_inv))
}

/// f = sqrt(w^2) / 2 pi (Hz); NaN for w^2 < 0.
fn hz(w2: f64) -> f64 {
    if w2 >= 0.0 {
        w2.sqrt() / (2.0 * std::f64::consts::PI)
    } else {
        f64::NAN
    }
}

/// Stability of the equilibrium with the payload at `pose`, robots at `robots_m` and cable
/// tensions `tensions_n` (N) (the equilibrium tensions, e.g. from the inverse problem: see
/// [`reduced_hessian`]).
pub fn stability(
    payload: &Payload,
    pose: &Pose,
    robots_m: &[Vec3; 3],
    tensions_n: &[f64; 3],
) -> Stability {
    let (h, z) = reduced_hessian(payload, pose, robots_m, tensions_n);
    let eigenvalues = sorted(SymmetricEigen::new(h).eigenvalues.into());

    // Generalized eigenproblem H y = w^2 Mz y with Mz = Z^T M Z = L L^T: the eigenvalues w^2
    // are those of A = L^-1 H L^-T, and an eigenvector u of A gives y = L^-T u, x = Z y.
    let mut natural_frequencies_hz = [f64::NAN; 3];
    let mut mode_shapes = Matrix6x3::from_element(f64::NAN);
    if let Some((a, l_inv)) = mass_normalized(&h, &reduced_mass(payload, pose, &z)) {
        let eig = SymmetricEigen::new(a);
        let mut order = [0, 1, 2];
        order.sort_by(|&i, &j| eig.eigenvalues[i].total_cmp(&eig.eigenvalues[j]));
        for (k, &i) in order.iter().enumerate() {
            natural_frequencies_hz[k] = hz(eig.eigenvalues[i]);
            // u has unit length, so y^T Mz y = u^T u = 1 and x^T M x = 1.
            let u: Vector3<f64> = eig.eigenvectors.column(i).into_owned();
            let x = z * (l_inv.transpose() * u);
            let largest = x
                .iter()
                .copied()
                .fold(0.0, |m: f64, v| if v.abs() > m.abs() { v } else { m });
            let sign = if largest < 0.0 { -1.0 } else { 1.0 };
            mode_shapes.set_column(k, &(x * sign));
        }
    }
    Stability {
        hessian: h,
        tangent: z,
        eigenvalues,
        natural_frequencies_hz,
        mode_shapes,
    }
}

fn sorted(mut v: [f64; 3]) -> [f64; 3] {
    v.sort_by(|a, b| a.total_cmp(b));
    v
}

/// The pose displaced by x = (dr, phi): position + dr, rotation `exp([phi]x) R0`.
pub fn perturb(pose: &Pose, x: &Vector6<f64>) -> Pose {
    let dr = Vec3::new(x[0], x[1], x[2]);
    let phi = Vec3::new(x[3], x[4], x[5]);
    Pose {
        position_m: pose.position_m + dr,
        world_from_body: nalgebra::Rotation3::new(phi) * pose.world_from_body,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::PayloadConfig;
    use crate::mechanics::test_fixtures::solved;

    #[test]
    fn a_level_plate_on_three_vertical_cables_swings_as_a_pendulum_and_a_trifilar() {
        // Closed forms, independent of the Hessian's construction: on parallel vertical cables
        // of length l with T_i = w_i m g0, a translation is a simple pendulum (w^2 = g0 / l, twice)
        // and the yaw about the centre of mass a trifilar pendulum,
        // w^2 = m g0 sum_i w_i r_i^2 / (l Izz), r_i the distance of P_i from C.
        let l = 0.7;
        let payload = Payload::from_config(&PayloadConfig {
            cable_lengths_m: [l; 3],
            ..PayloadConfig::default()
        });
        let pose = Pose::from_euler(Vec3::new(0.2, -0.1, 1.0), 0.0, 0.0, 0.3);
        let p = payload.attachments_world(&pose);
        let robots = p.map(|pi| pi + Vec3::z() * l);
        let w = payload.weights();
        let tensions = w.map(|wi| wi * payload.weight_n());
        let s = stability(&payload, &pose, &robots, &tensions);
        let g0 = crate::config::GRAVITY_M_S2;
        let pendulum = (g0 / l).sqrt() / std::f64::consts::TAU;
        let izz = payload.inertia_world(&pose)[(2, 2)];
        let spin: f64 = (0..3)
            .map(|i| w[i] * (p[i] - pose.position_m).norm_squared())
            .sum();
        let trifilar = (payload.weight_n() * spin / (l * izz)).sqrt() / std::f64::consts::TAU;
        let mut expected = [pendulum, pendulum, trifilar];
        expected.sort_by(f64::total_cmp);
        for k in 0..3 {
            let f = s.natural_frequencies_hz[k];
            assert!(
                (f - expected[k]).abs() < 1e-9,
                "{:?} vs {expected:?}",
                s.natural_frequencies_hz
            );
        }
        let low = lowest_mode(&payload, &pose, &robots, &tensions);
        assert!((low.frequency_hz - expected[0]).abs() < 1e-9);
    }

    #[test]
    fn crossed_cables_hold_the_payload_in_an_unstable_equilibrium() {
        // Every cable pulls (positive tensions) but the robots stand far outside the cones,
        // crossed: one direction on the manifold lowers the energy. The soft mode has no
        // frequency; the other two still swing.
        let payload = Payload::from_config(&PayloadConfig::default());
        let pose = Pose::from_euler(Vec3::new(0.0, 0.0, 1.0), 0.0, 0.0, 0.0);
        let sol = solved(&payload, &pose, [-2.0, 0.0, 2.0]);
        assert!(sol.tensions_n.iter().all(|t| *t > 1.0), "{sol:?}");
        assert!(!sol.cone.unique());
        let s = stability(&payload, &pose, &sol.robots_m, &sol.tensions_n);
        assert!(s.eig_min() < -0.1, "{s:?}");
        assert!(!s.stable());
        assert!(s.natural_frequencies_hz[0].is_nan(), "{s:?}");
        assert!(s.natural_frequencies_hz[1..].iter().all(|f| *f > 0.5));
        let low = lowest_mode(&payload, &pose, &sol.robots_m, &sol.tensions_n);
        assert_eq!(low.eig_min, s.eig_min());
        assert!(low.frequency_hz.is_nan());
        // The unstable direction is still a mode of the mass metric: x^T H_L x < 0 along it.
        let x = s.mode_shape(0);
        let hl = lagrangian_hessian(&payload, &pose, &sol.robots_m, &sol.tensions_n);
        assert!((x.transpose() * hl * x)[0] < 0.0);
    }

    #[test]
    fn stable_means_a_strict_minimum() {
        let payload = Payload::from_config(&PayloadConfig::default());
        let pose = Pose::from_euler(Vec3::new(0.0, 0.0, 1.0), 0.0, 0.0, 0.0);
        let sol = solved(&payload, &pose, [-0.4, -0.3, -0.3]);
        let s = stability(&payload, &pose, &sol.robots_m, &sol.tensions_n);
        assert!(s.stable());
        // A zero eigenvalue is a neutral direction, not a minimum.
        let neutral = Stability {
            eigenvalues: [0.0, s.eigenvalues[1], s.eigenvalues[2]],
            ..s
        };
        assert!(!neutral.stable());
        // Slack cables restore nothing: H = 0, so eig_min = 0 and the screen gives no frequency.
        let slack = lowest_mode(&payload, &pose, &sol.robots_m, &[0.0; 3]);
        assert_eq!(slack.eig_min, 0.0);
        assert!(slack.frequency_hz.is_nan(), "{slack:?}");
    }

    #[test]
    fn each_mode_shape_has_its_largest_component_positive() {
        // The eigensolver's sign is arbitrary; the documented shape is not: over several poses
        // and spreads (18 modes), the component of largest magnitude is positive.
        let payload = Payload::from_config(&PayloadConfig::default());
        for (roll, pitch, yaw) in [(0.0, 0.0, 0.0), (0.3, 0.0, 0.4), (-0.2, 0.25, 1.2)] {
            let pose = Pose::from_euler(Vec3::new(0.3, -0.2, 1.0), roll, pitch, yaw);
            for params in [[-0.4, -0.3, -0.3], [-0.8, -0.6, -0.5]] {
                let sol = solved(&payload, &pose, params);
                let s = stability(&payload, &pose, &sol.robots_m, &sol.tensions_n);
                for k in 0..3 {
                    let x = s.mode_shape(k);
                    let largest = x
                        .iter()
                        .copied()
                        .max_by(|a, b| a.abs().total_cmp(&b.abs()))
                        .unwrap();
                    assert!(largest > 0.0, "mode {k} of {pose:?}: {x:?}");
                }
            }
        }
    }

    #[test]
    fn tangent_basis_is_orthonormal_and_tangent() {
        let payload = Payload::from_config(&PayloadConfig::default());
        let pose = Pose::from_euler(Vec3::new(0.45, 0.5, 1.0), 0.2, 0.1, 0.0);
        let sol = solved(&payload, &pose, [-0.4, -0.3, -0.3]);
        let g = constraint_jacobian(&payload, &pose, &sol.robots_m);
        let z = tangent_basis(&g);
        assert!((g * z).norm() < 1e-12);
        assert!((z.transpose() * z - Matrix3::identity()).norm() < 1e-12);
        // The multipliers balance gravity: grad U + G^T mu = 0.
        let mu = Vec3::from_fn(|i, _| sol.tensions_n[i] / payload.cable_lengths_m()[i]);
        let grad_u = Vector6::new(0.0, 0.0, payload.weight_n(), 0.0, 0.0, 0.0);
        assert!((grad_u + g.transpose() * mu).norm() < 1e-12);
        let s = stability(&payload, &pose, &sol.robots_m, &sol.tensions_n);
        assert!(s.stable(), "{s:?}");
        let fast = eig_min(&payload, &pose, &sol.robots_m, &sol.tensions_n);
        assert!((fast - s.eig_min()).abs() < 1e-12 * s.eig_min().abs().max(1.0));
        assert!(
            s.natural_frequencies_hz
                .iter()
                .all(|f| f.is_finite() && *f > 0.0)
        );
        let low = lowest_mode(&payload, &pose, &sol.robots_m, &sol.tensions_n);
        assert_eq!(low.eig_min, fast);
        assert!((low.frequency_hz - s.natural_frequencies_hz[0]).abs() < 1e-12);
        // Each mode shape is tangent, unit in the mass metric, and solves H y = w^2 Mz y.
        let mz = reduced_mass(&payload, &pose, &z);
        for k in 0..3 {
            let x = s.mode_shape(k);
            assert!((g * x).norm() < 1e-12, "mode {k} leaves the manifold");
            let y = z.transpose() * x;
            assert!(((y.transpose() * mz * y)[0] - 1.0).abs() < 1e-12);
            let w2 = (2.0 * std::f64::consts::PI * s.natural_frequencies_hz[k]).powi(2);
            assert!(
                (s.hessian * y - mz * y * w2).norm() < 1e-9 * w2.max(1.0),
                "mode {k}"
            );
        }
    }
}
