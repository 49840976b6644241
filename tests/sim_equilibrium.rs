//! Cross-check of two independent models: the simulator's physics (rigid payload on stiff
//! unilateral cables, settled by integration) against the closed-form inverse problem and the
//! direct SOCP of the mechanics module.
//!
//! For a payload pose and free parameters, the inverse problem gives robot positions; the
//! simulator holds its vehicles there and lets the payload settle on its own. The settled pose
//! must match the requested one within 1 mm and 0.05 deg, and the cable tensions the statics
//! within 0.2 % (measured: at most 0.37 mm, 0.004 deg, 0.022 %; the remainder is the cables'
//! stretch, 0.25 mm per newton).

use firmware_sim::physics::PayloadModel;
use firmware_sim::{Scenario, Sim, SimConfig};
use nalgebra::Vector3;
use skyhook::config::Config;
use skyhook::frames::rotation_angle_between;
use skyhook::mechanics::inverse::solve_inverse;
use skyhook::mechanics::{DirectSolver, InverseParams, InverseSolution, Payload, Pose};

const POSITION_TOL_M: f64 = 0.001;
const ANGLE_TOL_RAD: f64 = 0.05 * std::f64::consts::PI / 180.0;
const TENSION_TOL: f64 = 0.002;

/// The free parameters on a grid whose configuration has the largest cone margin with every
/// robot inside the workspace: a configuration with a unique equilibrium, chosen
/// deterministically.
fn best_params(lab: &Config, payload: &Payload, pose: &Pose) -> InverseParams {
    let mut best: Option<(f64, InverseParams)> = None;
    let steps = 24;
    for a in 0..=steps {
        for b in 0..=steps {
            for c in 0..=steps {
                let g = |k: usize| -0.6 + 1.2 * k as f64 / steps as f64;
                let params = InverseParams::from_array([g(a), g(b), g(c)]);
                let out = solve_inverse(payload, pose, &params).unwrap();
                let Some(s) = out.solution() else { continue };
                let inside = s
                    .robots_m
                    .iter()
                    .all(|q| lab.workspace.contains([q.x, q.y, q.z]) && q.z > 0.2);
                let max_t = s.tensions_n.iter().copied().fold(0.0, f64::max);
                if inside
                    && max_t < lab.limits.max_tension_n
                    && s.cone.margin > 0.0
                    && best.is_none_or(|(m, _)| s.cone.margin > m)
                {
                    best = Some((s.cone.margin, params));
                }
            }
        }
    }
    best.expect("a feasible configuration on the grid").1
}

/// The inverse solution for a case, with its parameters.
fn inverse_for(case: &Case) -> (Payload, InverseParams, InverseSolution) {
    let payload = Payload::from_config(&case.lab.payload);
    let params = best_params(&case.lab, &payload, &case.pose);
    let sol = *solve_inverse(&payload, &case.pose, &params)
        .unwrap()
        .solution()
        .unwrap();
    (payload, params, sol)
}

/// Position (m) and angle (rad) between the simulated payload and a pose.
fn pose_error(sim: &Sim, pose: &Pose) -> (f64, f64) {
    let body = sim.payload().unwrap().body;
    (
        (body.position_m - pose.position_m).norm(),
        rotation_angle_between(&body.attitude.to_rotation_matrix(), &pose.world_from_body),
    )
}

struct Case {
    name: &'static str,
    lab: Config,
    pose: Pose,
}

fn cases() -> Vec<Case> {
    let paper = Config::default();
    let mut odd = Config::default();
    odd.payload.centre_of_mass_m = Some([0.45, 0.25]);
    odd.payload.cable_lengths_m = [1.0, 1.2, 0.9];
    odd.payload.mass_kg = 0.3;
    vec![
        Case {
            name: "level, paper payload",
            lab: paper.clone(),
            pose: Pose::from_euler(Vector3::new(0.0, 0.0, 1.0), 0.0, 0.0, 0.0),
        },
        Case {
            name: "tilted and turned, paper payload",
            lab: paper.clone(),
            pose: Pose::from_euler(Vector3::new(0.3, -0.2, 1.1), 0.2, -0.15, 0.8),
        },
        Case {
            name: "the paper's circle at theta = 3 pi / 4",
            lab: paper,
            pose: {
                let th = 0.75 * std::f64::consts::PI;
                Pose::from_euler(
                    Vector3::new(0.5 * th.sin() + 0.45, 0.5 * th.cos(), 1.0),
                    0.3 * th.cos(),
                    0.3 * th.sin(),
                    0.0,
                )
            },
        },
        Case {
            name: "off-centre mass, unequal cables",
            lab: odd,
            pose: Pose::from_euler(Vector3::new(-0.4, 0.3, 1.0), -0.25, 0.1, -1.2),
        },
    ]
}

#[test]
fn settled_payload_matches_the_inverse_problem_and_the_statics() {
    let cfg = SimConfig::default();
    for case in cases() {
        let (payload, params, sol) = inverse_for(&case);
        assert!(sol.residual(&payload, &case.pose) < 1e-9);
        let robots: Vec<Vector3<f64>> = sol.robots_m.to_vec();
        let sim = Sim::new(&case.lab, &cfg, &Scenario::hover(robots.clone()))
            .unwrap_or_else(|e| panic!("{}: {e}", case.name));
        let (dp, da) = pose_error(&sim, &case.pose);
        let dt: Vec<f64> = (0..3)
            .map(|i| (sim.tensions_n()[i] - sol.tensions_n[i]).abs() / sol.tensions_n[i])
            .collect();
        println!(
            "{}: params {:?}, cone margin {:.3}, settled in {:.2} s: position error {:.3} mm, \
             angle error {:.4} deg, tension errors {:.3?} %",
            case.name,
            params.to_array(),
            sol.cone.margin,
            sim.settle_report().time_s,
            dp * 1e3,
            da.to_degrees(),
            dt.iter().map(|e| e * 100.0).collect::<Vec<_>>()
        );
        assert!(dp < POSITION_TOL_M, "{}: position error {dp} m", case.name);
        assert!(da < ANGLE_TOL_RAD, "{}: angle error {da} rad", case.name);
        for (i, e) in dt.iter().enumerate() {
            assert!(
                *e < TENSION_TOL,
                "{}: tension {i} off by {:.2} %",
                case.name,
                e * 100.0
            );
        }

        // The third model: the direct SOCP finds the same equilibrium for these robots.
        let mut solver = DirectSolver::new(&payload);
        let report = solver.solve(&sol.robots_m).unwrap();
        let eq = report.equilibrium.expect("the SOCP solves");
        let (dp, da) = pose_error(&sim, &eq.pose.expect("a rigid pose"));
        assert!(
            dp < POSITION_TOL_M && da < ANGLE_TOL_RAD,
            "SOCP: {dp} m, {da} rad"
        );
    }
}

#[test]
fn hovering_team_keeps_the_payload_at_the_inverse_pose() {
    // The same check with the vehicles flying (released into HOLD) for 20 s: their position
    // hold keeps the payload where the mechanics put it.
    let cfg = SimConfig::default();
    let case = &cases()[1];
    let (_, _, sol) = inverse_for(case);
    let mut sim = Sim::new(&case.lab, &cfg, &Scenario::hover(sol.robots_m.to_vec())).unwrap();
    sim.step(20.0);
    let (dp, da) = pose_error(&sim, &case.pose);
    println!(
        "after 20 s of HOLD: {:.3} mm, {:.4} deg",
        dp * 1e3,
        da.to_degrees()
    );
    assert!(
        dp < POSITION_TOL_M && da < ANGLE_TOL_RAD,
        "{dp} m, {da} rad"
    );
    for i in 0..3 {
        let e = (sim.tensions_n()[i] - sol.tensions_n[i]).abs() / sol.tensions_n[i];
        assert!(e < TENSION_TOL, "tension {i}: {:.2} %", e * 100.0);
    }
}

#[test]
fn both_models_compute_the_same_plate_inertia() {
    for cfg in cases().iter().map(|c| c.lab.payload.clone()) {
        let a = Payload::from_config(&cfg);
        let b = PayloadModel::from_config(&cfg);
        assert!((a.inertia_body() - b.inertia_body).abs().max() < 1e-12);
        for i in 0..3 {
            let ra = a.attachments_body()[i] - a.com_body();
            assert!((ra - b.attachments_from_com_m[i]).norm() < 1e-12);
        }
    }
}
