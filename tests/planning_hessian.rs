//! Independent check of the stability Hessian (docs/DESIGN.md Sect. 7, `mechanics::stability`): moving
//! the payload by eps along a tangent direction Z z and projecting back onto the taut-cable
//! manifold (|q_i - p_i| = l_i, robots fixed) raises the potential energy m g0 z_C by
//! 0.5 eps^2 z^T H z. The projection uses a finite-difference Jacobian of the cable constraints
//! and the energy is measured from the geometry alone, so nothing here reuses the Hessian's
//! formulas.

use nalgebra::{Matrix3, SMatrix, Vector3, Vector6};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use skyhook::config::Config;
use skyhook::mechanics::stability::{perturb, stability};
use skyhook::mechanics::{InverseParams, Payload, Pose, Vec3, inverse::solve_inverse};

/// h_i = |q_i - p_i| - l_i (m) at a pose.
fn slack(payload: &Payload, pose: &Pose, robots: &[Vec3; 3]) -> Vector3<f64> {
    let p = payload.attachments_world(pose);
    let l = payload.cable_lengths_m();
    Vector3::from_fn(|i, _| (robots[i] - p[i]).norm() - l[i])
}

/// Central-difference Jacobian of `slack` in the (dr, phi) chart at `pose`.
fn fd_jacobian(payload: &Payload, pose: &Pose, robots: &[Vec3; 3]) -> SMatrix<f64, 3, 6> {
    let h = 1e-7;
    let mut j = SMatrix::<f64, 3, 6>::zeros();
    for k in 0..6 {
        let mut dx = Vector6::zeros();
        dx[k] = h;
        let plus = slack(payload, &perturb(pose, &dx), robots);
        let minus = slack(payload, &perturb(pose, &(-dx)), robots);
        j.set_column(k, &((plus - minus) / (2.0 * h)));
    }
    j
}

/// Gauss-Newton back onto the manifold along the constraint normals.
fn project(payload: &Payload, mut pose: Pose, robots: &[Vec3; 3]) -> Pose {
    for _ in 0..20 {
        let h = slack(payload, &pose, robots);
        if h.norm() < 1e-15 {
            break;
        }
        let g = fd_jacobian(payload, &pose, robots);
        let step = -(g.transpose() * (g * g.transpose()).try_inverse().unwrap() * h);
        pose = perturb(&pose, &step);
    }
    assert!(
        slack(payload, &pose, robots).norm() < 1e-13,
        "projection did not converge"
    );
    pose
}

struct Case {
    pose: Pose,
    params: [f64; 3],
}

fn cases() -> Vec<Case> {
    let mut out = Vec::new();
    // Level, the circle's tilted poses and a yawed one; several robot spreads.
    for (k, &(roll, pitch, yaw)) in [
        (0.0, 0.0, 0.0),
        (0.3, 0.0, 0.0),
        (0.0, 0.3, 0.0),
        (0.21, -0.21, 0.0),
        (0.1, 0.2, 1.2),
    ]
    .iter()
    .enumerate()
    {
        for params in [[-0.4, -0.3, -0.3], [-0.8, -0.6, -0.5], [-0.2, -0.5, -0.1]] {
            let x = 0.45 + 0.1 * k as f64;
            out.push(Case {
                pose: Pose::from_euler(Vec3::new(x, 0.2, 1.0), roll, pitch, yaw),
                params,
            });
        }
    }
    out
}

#[test]
fn hessian_matches_the_energy_rise_along_the_manifold() {
    let cfg = Config::default();
    let payload = Payload::from_config(&cfg.payload);
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let (mut checked, mut unique) = (0, 0);
    for case in cases() {
        let out = solve_inverse(
            &payload,
            &case.pose,
            &InverseParams::from_array(case.params),
        );
        let sol = *out.unwrap().solution().unwrap();
        let st = stability(&payload, &case.pose, &sol.robots_m, &sol.tensions_n);
        let u0 = payload.weight_n() * case.pose.position_m.z;
        // Random unit directions plus the softest mode.
        let mut dirs: Vec<Vector3<f64>> = (0..6)
            .map(|_| {
                Vector3::from_fn(|_, _| rng.random_range(-1.0..1.0))
                    .try_normalize(1e-6)
                    .unwrap_or(Vector3::x())
            })
            .collect();
        let eig = st.hessian.symmetric_eigen();
        dirs.push(eig.eigenvectors.column(eig.eigenvalues.imin()).into_owned());
        for z in &dirs {
            let quad = z.dot(&(st.hessian * z));
            for eps in [1e-2, 3e-3, 1e-3] {
                let x = st.tangent * (z * eps);
                let moved = project(&payload, perturb(&case.pose, &x), &sol.robots_m);
                let rise = payload.weight_n() * moved.position_m.z - u0;
                let predicted = 0.5 * eps * eps * quad;
                let rel = (rise - predicted).abs() / predicted.abs();
                assert!(
                    rel < 0.01,
                    "pose {:?} params {:?} z {z:?} eps {eps}: energy rise {rise:.6e} J vs \
                     0.5 eps^2 z'Hz = {predicted:.6e} J (rel. error {rel:.2e})",
                    case.pose.to_euler_pose(),
                    case.params
                );
                checked += 1;
            }
        }
        // Proposition 1: inside the cones the equilibrium is the SOCP's unique minimum.
        if sol.cone.unique() {
            unique += 1;
            assert!(st.eig_min() > 0.0, "{st:?}");
        }
    }
    assert!(
        checked >= 300 && unique >= 5,
        "{checked} checks, {unique} unique cases"
    );
}

#[test]
fn natural_frequencies_solve_the_generalized_eigenproblem() {
    let cfg = Config::default();
    let payload = Payload::from_config(&cfg.payload);
    for case in cases() {
        let sol = *solve_inverse(
            &payload,
            &case.pose,
            &InverseParams::from_array(case.params),
        )
        .unwrap()
        .solution()
        .unwrap();
        let st = stability(&payload, &case.pose, &sol.robots_m, &sol.tensions_n);
        // Z^T M Z with M = diag(m I, J_world), assembled here from the payload's data.
        let mut m = nalgebra::Matrix6::<f64>::zeros();
        m.fixed_view_mut::<3, 3>(0, 0)
            .copy_from(&(Matrix3::identity() * payload.mass_kg()));
        let r = case.pose.world_from_body.matrix();
        m.fixed_view_mut::<3, 3>(3, 3)
            .copy_from(&(r * payload.inertia_body() * r.transpose()));
        let mz = st.tangent.transpose() * m * st.tangent;
        for f in st.natural_frequencies_hz {
            assert!(f.is_finite() && f > 0.0, "{st:?}");
            let w2 = (2.0 * std::f64::consts::PI * f).powi(2);
            // det(H - w^2 Mz) = 0, relative to the scale of the matrices.
            let d = (st.hessian - mz * w2).determinant();
            let scale = st.hessian.norm().powi(3);
            assert!(
                d.abs() < 1e-9 * scale,
                "f = {f} Hz: det = {d:e} (scale {scale:e})"
            );
        }
        // Ascending order.
        let f = st.natural_frequencies_hz;
        assert!(f[0] <= f[1] && f[1] <= f[2], "{f:?}");
    }
}
