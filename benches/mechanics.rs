//! Mechanics benchmarks: the direct problem (default path, pure SOCP, warm start), the closed-form
//! inverse, statics, stability.
//! Run: `cargo bench --bench mechanics`.

use criterion::{Criterion, criterion_group, criterion_main};
use skyhook::config::Config;
use skyhook::mechanics::feasibility::{Limits, VehicleLimits, check_q_m};
use skyhook::mechanics::inverse::{InverseAtPose, InverseParams, inverse_unchecked};
use skyhook::mechanics::stability::{lowest_mode, stability};
use skyhook::mechanics::statics::equilibrium_tensions;
use skyhook::mechanics::{DirectSolver, Payload, Pose, Vec3};
use std::hint::black_box;

fn bench(c: &mut Criterion) {
    let payload = Payload::from_config(&Config::default().payload);
    let pose = Pose::from_euler(Vec3::new(0.45, 0.5, 1.0), 0.2, -0.1, 0.3);
    let params = InverseParams::from_array([-0.4, -0.3, -0.3]);
    let sol = *inverse_unchecked(&payload, &pose, &params)
        .solution()
        .unwrap();

    let mut solver = DirectSolver::new(&payload);
    c.bench_function("direct_solve_cold", |b| {
        b.iter(|| solver.solve(black_box(&sol.robots_m)).unwrap())
    });
    c.bench_function("direct_socp_clarabel", |b| {
        b.iter(|| solver.solve_socp(black_box(&sol.robots_m)).unwrap())
    });
    let guess = Pose::from_euler(Vec3::new(0.46, 0.49, 1.0), 0.21, -0.11, 0.31);
    c.bench_function("direct_warm_start_certified", |b| {
        b.iter(|| {
            solver
                .solve_warm(black_box(&sol.robots_m), black_box(&guess))
                .unwrap()
        })
    });
    c.bench_function("inverse_closed_form_with_cone", |b| {
        b.iter(|| inverse_unchecked(black_box(&payload), black_box(&pose), black_box(&params)))
    });
    // The planner's per-sample work: the inverse at a fixed pose, the Q_M checks, then for the
    // samples in Q_M eig_min(H) and the lowest natural frequency.
    let at_pose = InverseAtPose::new(&payload, &pose);
    c.bench_function("planner_sample_inverse_at_pose", |b| {
        b.iter(|| at_pose.solve(black_box(&params)))
    });
    let cfg = Config::default();
    let limits = Limits {
        limits: &cfg.limits,
        workspace: &cfg.workspace,
    };
    let vehicle = VehicleLimits::from_config(&cfg.limits, &cfg.vehicle);
    let mut violations = Vec::new();
    c.bench_function("planner_sample_check_q_m", |b| {
        b.iter(|| {
            check_q_m(
                black_box(&sol.robots_m),
                &sol.attachments_m,
                &sol.tensions_n,
                &sol.cone,
                limits,
                &vehicle,
                &mut violations,
            );
            violations.len()
        })
    });
    c.bench_function("planner_sample_lowest_mode", |b| {
        b.iter(|| lowest_mode(&payload, black_box(&pose), &sol.robots_m, &sol.tensions_n))
    });
    c.bench_function("statics_pseudo_inverse", |b| {
        b.iter(|| {
            equilibrium_tensions(
                black_box(&sol.attachments_m),
                black_box(&sol.robots_m),
                black_box(&pose.position_m),
                payload.weight_n(),
            )
        })
    });
    c.bench_function("stability_reduced_hessian", |b| {
        b.iter(|| stability(&payload, black_box(&pose), &sol.robots_m, &sol.tensions_n))
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
