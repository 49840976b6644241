//! Mechanics against independent checks: golden data from a second implementation
//! (tests/data/gen_golden.py: scipy on the raw equilibrium equations and on Problem 3), round
//! trips inverse -> direct, statics residuals, the tension formula, and the non-rigid relaxation.

use proptest::prelude::*;
use serde_json::Value;
use skyhook::config::{Config, GRAVITY_M_S2};
use skyhook::mechanics::direct::{DirectMethod, DirectSolver, DirectStatus};
use skyhook::mechanics::inverse::{InverseOutcome, InverseParams, solve_inverse};
use skyhook::mechanics::statics::equilibrium_tensions;
use skyhook::mechanics::{EulerPose, Payload, Pose, Vec3};
use std::cell::RefCell;

fn golden() -> Value {
    let text = include_str!("data/mechanics_golden.json");
    serde_json::from_str(text).expect("golden data parses")
}

fn payload() -> Payload {
    Payload::from_config(&Config::default().payload)
}

fn points(v: &Value) -> [Vec3; 3] {
    let a = v.as_array().expect("three points");
    assert_eq!(a.len(), 3);
    [0, 1, 2].map(|i| {
        let p = a[i].as_array().expect("a point");
        Vec3::new(
            p[0].as_f64().unwrap(),
            p[1].as_f64().unwrap(),
            p[2].as_f64().unwrap(),
        )
    })
}

fn triple(v: &Value) -> [f64; 3] {
    let a = v.as_array().expect("three numbers");
    [0, 1, 2].map(|i| a[i].as_f64().unwrap())
}

fn pose(v: &Value) -> Pose {
    let p: EulerPose = serde_json::from_value(v.clone()).expect("a pose");
    p.to_pose()
}

#[test]
fn golden_inverse_cases_match_the_independent_solver() {
    let g = golden();
    let payload = payload();
    let cases = g["inverse"].as_array().unwrap();
    assert!(cases.len() >= 5);
    for (n, case) in cases.iter().enumerate() {
        let pose = pose(&case["pose"]);
        let params = InverseParams::from_array(triple(&case["params"]));
        let sol = match solve_inverse(&payload, &pose, &params).unwrap() {
            InverseOutcome::Solved(s) => s,
            other => panic!("case {n}: {other:?}"),
        };
        let exp = &case["expected"];
        let robots = points(&exp["robots"]);
        let attach = points(&exp["attachments"]);
        let tensions = triple(&exp["tensions"]);
        for i in 0..3 {
            assert!(
                (sol.robots_m[i] - robots[i]).norm() < 1e-9,
                "case {n} robot {i}: {} vs {}",
                sol.robots_m[i],
                robots[i]
            );
            assert!((sol.attachments_m[i] - attach[i]).norm() < 1e-12);
            assert!((sol.tensions_n[i] - tensions[i]).abs() < 1e-9, "case {n}");
        }
        assert!(sol.residual(&payload, &pose) < 1e-12);
    }
}

#[test]
fn golden_direct_cases_match_the_second_solver() {
    let g = golden();
    let payload = payload();
    let mut solver = DirectSolver::new(&payload);
    let cases = g["direct"].as_array().unwrap().iter().enumerate();
    // Both the default path (certified Newton when it can) and the pure SOCP.
    for ((n, case), socp) in cases.flat_map(|c| [(c, false), (c, true)]) {
        let robots = points(&case["robots"]);
        let rep = if socp {
            solver.solve_socp(&robots).unwrap()
        } else {
            solver.solve(&robots).unwrap()
        };
        assert_eq!(rep.status, DirectStatus::Solved, "case {n}");
        assert_eq!(rep.method == DirectMethod::Socp, socp, "case {n}");
        let eq = rep.equilibrium.unwrap();
        let exp = &case["expected"];
        let attach = points(&exp["attachments"]);
        let tensions = triple(&exp["tensions"]);
        for i in 0..3 {
            let d = (eq.attachments_m[i] - attach[i]).norm();
            assert!(d < 1e-6, "case {n} attachment {i}: off by {d} m");
            let dt = (eq.tensions_n[i] - tensions[i]).abs();
            assert!(dt < 1e-5, "case {n} tension {i}: off by {dt} N");
        }
        let p = eq.pose.unwrap();
        let want = pose(&exp["pose"]);
        assert!((p.position_m - want.position_m).norm() < 1e-6);
        assert!(
            skyhook::frames::rotation_angle_between(&p.world_from_body, &want.world_from_body)
                < 1e-6
        );
        assert!(eq.rigid() && eq.unique(), "case {n}: {eq:?}");
        assert!(eq.residual < 1e-6, "case {n}: residual {}", eq.residual);
    }
}

#[test]
fn outside_the_cones_a_rigid_equilibrium_exists_but_the_relaxation_reports_it_is_not_unique() {
    let g = golden();
    let payload = payload();
    let mut solver = DirectSolver::new(&payload);
    let cases = g["outside_cone"].as_array().unwrap();
    assert!(!cases.is_empty());
    for (n, case) in cases.iter().enumerate() {
        let robots = points(&case["robots"]);
        let exp = &case["expected"];
        assert!(exp["cone_margin"].as_f64().unwrap() < 0.0);
        let rep = solver.solve(&robots).unwrap();
        assert_eq!(rep.status, DirectStatus::Solved);
        assert_eq!(
            rep.method,
            DirectMethod::Socp,
            "no certificate outside the cones"
        );
        let eq = rep.equilibrium.unwrap();
        // The relaxation found a point at most as high as the rigid equilibrium of the second
        // solver (it is a relaxation), and it does not claim uniqueness.
        let rigid_z = pose(&exp["pose"]).position_m.z;
        let w = payload.weights();
        let z = (0..3).map(|i| w[i] * eq.attachments_m[i].z).sum::<f64>();
        assert!(z <= rigid_z + 1e-6, "case {n}: {z} above {rigid_z}");
        assert!(!eq.unique(), "case {n}: {eq:?}");
        assert!(!eq.cone.unique() || !eq.rigid());
    }
}

#[test]
fn outside_the_cones_the_relaxation_is_not_rigid_and_says_so() {
    let g = golden();
    let payload = payload();
    let mut solver = DirectSolver::new(&payload);
    for case in g["non_rigid"].as_array().unwrap() {
        let robots = points(&case["robots"]);
        let rep = solver.solve(&robots).unwrap();
        assert_eq!(rep.status, DirectStatus::Solved);
        let eq = rep.equilibrium.unwrap();
        let min_err = case["expected"]["min_rigidity_error"].as_f64().unwrap();
        assert!(
            eq.rigidity_error_m > min_err,
            "rigidity error {} should exceed {min_err}",
            eq.rigidity_error_m
        );
        assert!(!eq.rigid());
        assert!(!eq.unique());
        assert!(!eq.cone.unique(), "{:?}", eq.cone);
    }
}

#[test]
fn solver_is_reusable_across_status_changes() {
    // Infeasible, then solved, then infeasible again: the kept solver must not carry state over.
    let payload = payload();
    let mut solver = DirectSolver::new(&payload);
    let far = [
        Vec3::new(0.0, 0.0, 2.0),
        Vec3::new(9.0, 0.0, 2.0),
        Vec3::new(4.0, 7.0, 2.0),
    ];
    let pose = Pose::from_euler(Vec3::new(0.45, 0.5, 1.0), 0.1, 0.1, 0.5);
    let sol = *solve_inverse(
        &payload,
        &pose,
        &InverseParams::from_array([-0.4, -0.3, -0.3]),
    )
    .unwrap()
    .solution()
    .unwrap();
    for _ in 0..3 {
        assert_eq!(solver.solve(&far).unwrap().status, DirectStatus::Infeasible);
        let rep = solver.solve_socp(&sol.robots_m).unwrap();
        assert_eq!(rep.status, DirectStatus::Solved);
        let eq = rep.equilibrium.unwrap();
        assert!((eq.attachments_m[0] - sol.attachments_m[0]).norm() < 1e-5);
    }
}

thread_local! {
    static SOLVER: RefCell<DirectSolver> = RefCell::new(DirectSolver::new(&payload()));
}

/// Robots holding `pose` with the triangle's edges compressed by `compression_n` (N; edge
/// (0, 1), (0, 2), (1, 2)): paper eq. (8) read backwards. At attachment point i the cable pulls
/// `T_i u_i = w_i m g e3 + sum_j f_ij (p_i - p_j) / r_ij` (node i carries its share of the weight
/// and pushes on the two edges at it), so the cone coordinates are
/// `eta_i = (l_i / T_i) (f_ij / r_ij, f_ik / r_ik, w_i m g)`: positive by construction whenever
/// every f_ij > 0, and the node forces balance gravity by construction. Returns the robots, the
/// tensions (N) and eta.
fn held_by_compressed_edges(
    payload: &Payload,
    pose: &Pose,
    compression_n: [f64; 3],
) -> ([Vec3; 3], [f64; 3], [[f64; 3]; 3]) {
    let p = payload.attachments_world(pose);
    let force = |i: usize, j: usize| {
        let k = match (i.min(j), i.max(j)) {
            (0, 1) => 0,
            (0, 2) => 1,
            _ => 2,
        };
        compression_n[k] / (p[i] - p[j]).norm()
    };
    let mut robots = [Vec3::zeros(); 3];
    let mut tensions = [0.0; 3];
    let mut eta = [[0.0; 3]; 3];
    for i in 0..3 {
        let (j, k) = match i {
            0 => (1, 2),
            1 => (0, 2),
            _ => (0, 1),
        };
        let share = payload.weights()[i] * payload.weight_n();
        let pull = share * Vec3::z() + force(i, j) * (p[i] - p[j]) + force(i, k) * (p[i] - p[k]);
        tensions[i] = pull.norm();
        let l = payload.cable_lengths_m()[i];
        robots[i] = p[i] + pull * (l / tensions[i]);
        let scale = l / tensions[i];
        eta[i] = [force(i, j) * scale, force(i, k) * scale, share * scale];
    }
    (robots, tensions, eta)
}

/// The inverse problem's free parameters (x1^, y1^, y2^) of robots holding `pose`: the cable
/// directions in B normalized to a unit z component.
fn free_parameters(pose: &Pose, attachments: &[Vec3; 3], robots: &[Vec3; 3]) -> [f64; 3] {
    let body = |i: usize| pose.world_from_body.inverse() * (robots[i] - attachments[i]);
    let (d1, d2) = (body(0), body(1));
    [d1.x / d1.z, d1.y / d1.z, d2.y / d2.z]
}

/// The round trip's checks for one configuration inside the cones: the closed-form inverse
/// finds the same robots, and both direct paths (certified Newton, SOCP + polish) put the
/// payload back at `pose` with the constructed tensions and cone coordinates.
fn check_round_trip(
    payload: &Payload,
    pose: &Pose,
    compression_n: [f64; 3],
) -> Result<(), TestCaseError> {
    let (robots, tensions, eta) = held_by_compressed_edges(payload, pose, compression_n);
    let p = payload.attachments_world(pose);
    let margin = eta.iter().flatten().copied().fold(f64::INFINITY, f64::min);
    // The cone module's coordinates are the construction's (not its own definition).
    let cone = skyhook::mechanics::cone::cone_report(&p, &robots);
    for i in 0..3 {
        for j in 0..3 {
            prop_assert!(
                (cone.eta[i][j] - eta[i][j]).abs() < 1e-9,
                "eta {:?} vs {:?}",
                cone.eta,
                eta
            );
        }
    }
    let params = InverseParams::from_array(free_parameters(pose, &p, &robots));
    let sol = match solve_inverse(payload, pose, &params).unwrap() {
        InverseOutcome::Solved(s) => s,
        InverseOutcome::UpsideDown { .. } => return Err(TestCaseError::fail("upright poses only")),
    };
    prop_assert!(sol.residual(payload, pose) < 1e-9);
    for i in 0..3 {
        prop_assert!((sol.robots_m[i] - robots[i]).norm() < 1e-9, "robot {}", i);
        prop_assert!(
            (sol.tensions_n[i] - tensions[i]).abs() < 1e-9,
            "tension {}",
            i
        );
    }
    for socp in [false, true] {
        let rep = SOLVER
            .with(|s| {
                let mut s = s.borrow_mut();
                if socp {
                    s.solve_socp(&robots)
                } else {
                    s.solve(&robots)
                }
            })
            .unwrap();
        prop_assert_eq!(&rep.status, &DirectStatus::Solved);
        prop_assert_eq!(rep.method == DirectMethod::Socp, socp);
        let eq = rep.equilibrium.unwrap();
        // Exact to the polish's precision, not the interior point's (~1e-5 m).
        prop_assert!(
            eq.polished,
            "{:?}: not polished, rigidity error {} (margin {})",
            rep.method,
            eq.rigidity_error_m,
            margin
        );
        for i in 0..3 {
            let d = (eq.attachments_m[i] - p[i]).norm();
            prop_assert!(
                d < 1e-8,
                "{:?}: attachment {} off by {} m (margin {})",
                rep.method,
                i,
                d,
                margin
            );
            prop_assert!((eq.tensions_n[i] - tensions[i]).abs() < 1e-8 * (1.0 + tensions[i]));
        }
        prop_assert!(
            eq.rigidity_error_m < 1e-8,
            "rigidity error {}",
            eq.rigidity_error_m
        );
        prop_assert!(
            (eq.cone.margin - margin).abs() < 1e-6,
            "margin {} vs {}",
            eq.cone.margin,
            margin
        );
        prop_assert!(eq.unique());
    }
    Ok(())
}

#[test]
fn socp_at_the_issues_cone_boundary_case_is_polished_to_the_exact_pose() {
    // The counterexample the round-trip property found (cone margin 0.00101): Clarabel's triangle
    // was 1.155e-5 m from rigid, above RIGIDITY_TOL_M, and was not polished. Near the boundary an
    // edge's internal force nearly vanishes, so the interior point leaves it slack; the polish
    // with the certificate of optimality (KKT ~ 0, tensions > 0, eta > 0) now makes it exact.
    let payload = payload();
    let pose = Pose::from_euler(
        Vec3::new(0.0, 0.0, 0.5),
        -0.20215130430887734,
        -0.17100481781800922,
        0.0,
    );
    let params =
        InverseParams::from_array([-1.0503645021258459, -0.2062349090048195, -0.806158057679567]);
    let sol = *solve_inverse(&payload, &pose, &params)
        .unwrap()
        .solution()
        .unwrap();
    assert!(
        (sol.cone.margin - 0.00101).abs() < 1e-5,
        "{}",
        sol.cone.margin
    );
    let mut solver = DirectSolver::new(&payload);
    let rep = solver.solve_socp(&sol.robots_m).unwrap();
    assert_eq!(rep.status, DirectStatus::Solved);
    let eq = rep.equilibrium.unwrap();
    assert!(eq.polished, "{eq:?}");
    assert!(eq.rigidity_error_m < 1e-12, "{}", eq.rigidity_error_m);
    for i in 0..3 {
        assert!((eq.attachments_m[i] - sol.attachments_m[i]).norm() < 1e-9);
        assert!((eq.tensions_n[i] - sol.tensions_n[i]).abs() < 1e-9);
    }
    assert!((eq.cone.margin - sol.cone.margin).abs() < 1e-9);
    // The same case through the round trip's own construction and checks.
    check_round_trip(
        &payload,
        &pose,
        compressions_of(&payload, &pose, &sol.robots_m),
    )
    .unwrap();
}

/// The edge compressions (N) of robots holding `pose` (inverse of
/// [`held_by_compressed_edges`]): from eta_i = (l_i / T_i)(f_ij / r_ij, f_ik / r_ik, .) of robot
/// 0 (edges (0,1), (0,2)) and robot 1 (edge (1,2)).
fn compressions_of(payload: &Payload, pose: &Pose, robots: &[Vec3; 3]) -> [f64; 3] {
    let p = payload.attachments_world(pose);
    let cone = skyhook::mechanics::cone::cone_report(&p, robots);
    let t = equilibrium_tensions(&p, robots, &pose.position_m, payload.weight_n()).tensions_n;
    let l = payload.cable_lengths_m();
    let r = |i: usize, j: usize| (p[i] - p[j]).norm();
    [
        cone.eta[0][0] * t[0] / l[0] * r(0, 1),
        cone.eta[0][1] * t[0] / l[0] * r(0, 2),
        cone.eta[1][1] * t[1] / l[1] * r(1, 2),
    ]
}

/// The round trip's sampler: fixed seed (runs repeat, CI cannot fail at random), no failure
/// files (the regression cases are named tests above).
fn round_trip_config() -> ProptestConfig {
    ProptestConfig {
        cases: 400,
        rng_algorithm: proptest::test_runner::RngAlgorithm::ChaCha,
        rng_seed: proptest::test_runner::RngSeed::Fixed(15),
        failure_persistence: None,
        ..ProptestConfig::default()
    }
}

proptest! {
    #![proptest_config(round_trip_config())]

    /// inverse -> direct recovers the pose exactly, sampled inside the cones by construction
    /// (edge compressions log-uniform from 3e-4 to 2 payload weights: cone margins from ~1e-4 to
    /// ~1, no rejections).
    #[test]
    fn inverse_then_direct_recovers_the_pose(
        x in -1.0f64..1.0, y in -1.0f64..1.0, z in 0.5f64..1.5,
        roll in -0.4f64..0.4, pitch in -0.4f64..0.4, yaw in -std::f64::consts::PI..std::f64::consts::PI,
        log_f in prop::array::uniform3(-3.5f64..0.3),
    ) {
        let payload = payload();
        let pose = Pose::from_euler(Vec3::new(x, y, z), roll, pitch, yaw);
        let compression = log_f.map(|e| 10f64.powf(e) * payload.weight_n());
        check_round_trip(&payload, &pose, compression)?;
    }
}

proptest! {
    #![proptest_config(round_trip_config())]

    /// Statics residual < 1e-9 and T_i = m g c w_i |q_i^| on every inverse solution, and the
    /// pseudo-inverse finds the same tensions.
    #[test]
    fn inverse_solutions_are_equilibria(
        roll in -0.6f64..0.6, pitch in -0.6f64..0.6, yaw in -3.2f64..3.2,
        x1 in -2.0f64..2.0, y1 in -2.0f64..2.0, y2 in -2.0f64..2.0,
    ) {
        let payload = payload();
        let pose = Pose::from_euler(Vec3::new(0.3, -0.2, 1.0), roll, pitch, yaw);
        let sol = *solve_inverse(&payload, &pose, &InverseParams::from_array([x1, y1, y2]))
            .unwrap()
            .solution()
            .unwrap();
        prop_assert!(sol.residual(&payload, &pose) < 1e-9);
        let c = pose.up_in_body().z;
        let mg = Config::default().payload.mass_kg * GRAVITY_M_S2;
        for i in 0..3 {
            let expected = mg * c * payload.weights()[i] * sol.directions_body[i].norm();
            prop_assert!((sol.tensions_n[i] - expected).abs() < 1e-12);
            let len = (sol.robots_m[i] - sol.attachments_m[i]).norm();
            prop_assert!((len - payload.cable_lengths_m()[i]).abs() < 1e-12);
        }
        let t = equilibrium_tensions(&sol.attachments_m, &sol.robots_m, &pose.position_m, payload.weight_n());
        for i in 0..3 {
            prop_assert!((t.tensions_n[i] - sol.tensions_n[i]).abs() < 1e-9);
        }
        prop_assert!(t.residual < 1e-9);
    }
}
