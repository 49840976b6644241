//! Control benchmarks: the exact per-robot QP, the whole law step, force -> attitude.
//!
//! Run with `cargo bench --bench control`. The instances are fixed (seeded) so runs compare.

use criterion::{Criterion, criterion_group, criterion_main};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use skyhook::config::Config;
use skyhook::control::{
    ActiveSet, InputMapping, LawSettings, MavAttitudeSetpoint, PayloadState, PayloadTwist, Qp3,
    RobotLaw, RobotState, ThrustCurve, ThrustMap, force_to_attitude,
};
use skyhook::mechanics::cone::cone_matrix;
use skyhook::mechanics::{Payload, Pose, Vec3};
use std::hint::black_box;
use std::time::Duration;

#[path = "../tests/common/qp_instances.rs"]
mod qp_instances;
use qp_instances::{active_set_instance, infeasible_instance};

/// A four-row QP (as the law builds in look-ahead mode) whose optimum has `active` rows active.
fn four_rows(rng: &mut ChaCha8Rng, active: usize) -> Qp3 {
    loop {
        let inst = active_set_instance(rng, active);
        if inst.rows.len() == 4 {
            return inst.to_qp();
        }
    }
}

fn bench_qp(c: &mut Criterion) {
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let mut g = c.benchmark_group("qp");
    for active in 0..=3 {
        let qp = four_rows(&mut rng, active);
        assert_eq!(qp.solve().solution().unwrap().active.len(), active);
        g.bench_function(format!("active_{active}_of_4"), |b| {
            b.iter(|| black_box(black_box(&qp).solve()))
        });
    }
    // Every subset is tried before the verdict.
    let infeasible = loop {
        let qp = infeasible_instance(&mut rng).to_qp();
        if qp.len() == 4 {
            break qp;
        }
    };
    assert!(infeasible.solve().solution().is_none());
    g.bench_function("infeasible_4_rows", |b| {
        b.iter(|| black_box(black_box(&infeasible).solve()))
    });
    // The warm start the law uses: the previous active set is still optimal.
    let qp = four_rows(&mut rng, 2);
    let hint = qp.solve().solution().unwrap().active;
    g.bench_function("active_2_of_4_warm", |b| {
        b.iter(|| black_box(black_box(&qp).solve_with_hint(black_box(hint))))
    });
    // A mix over 1024 instances (active sets of size 0..3 equally), one solve per iteration.
    let mix: Vec<Qp3> = (0..1024).map(|k| four_rows(&mut rng, k % 4)).collect();
    let mut k = 0;
    g.bench_function("mixed_1024", |b| {
        b.iter(|| {
            k = (k + 1) & 1023;
            black_box(mix[k].solve_with_hint(ActiveSet::EMPTY))
        })
    });
    g.finish();
}

fn bench_law(c: &mut Criterion) {
    let cfg = Config::default();
    let payload = Payload::from_config(&cfg.payload);
    let pose = Pose::from_euler(Vec3::new(0.0, 0.0, 1.0), 0.1, -0.05, 0.3);
    let twist = PayloadTwist {
        velocity_m_s: Vec3::new(0.02, -0.01, 0.0),
        angular_velocity_rad_s: Vec3::new(0.0, 0.01, 0.05),
    };
    let state = PayloadState::new(&payload, &pose, twist);
    let p = state.attachments_m;
    let settings = LawSettings::from_config(&cfg.control, &cfg.limits);
    let mut g = c.benchmark_group("law");
    // Far inside the cone, heading outward: nothing binds.
    let free = RobotState {
        position_m: p[0] + cone_matrix(&p, 0) * Vec3::new(0.4, 0.4, 0.8),
        desired_m: p[0] + cone_matrix(&p, 0) * Vec3::new(0.5, 0.45, 0.85),
        payload: state,
    };
    // On the eta_01 guard, asked to cross the payload's middle: a cone row binds.
    let guarded = RobotState {
        position_m: p[0] + cone_matrix(&p, 0) * Vec3::new(0.03, 0.4, 0.8),
        desired_m: (p[0] + p[1] + p[2]) / 3.0 + Vec3::z(),
        payload: state,
    };
    for (name, input) in [("update_free", free), ("update_guarded", guarded)] {
        let mut law = RobotLaw::new(0, settings).unwrap();
        let cmd = law.update(&input, 0.05).unwrap();
        println!("{name}: status {:?}, active {:?}", cmd.status, cmd.active);
        g.bench_function(name, |b| {
            b.iter(|| black_box(law.update(black_box(&input), black_box(0.05)).unwrap()))
        });
    }
    g.finish();
}

fn bench_setpoint(c: &mut Criterion) {
    let cfg = Config::default();
    let mapping = InputMapping::from_config(&cfg.vehicle);
    let mut g = c.benchmark_group("setpoint");
    let f = Vec3::new(0.7, -0.4, 6.0);
    g.bench_function("force_to_attitude", |b| {
        b.iter(|| black_box(force_to_attitude(black_box(&f), black_box(0.4), &mapping)))
    });
    let steep = Vec3::new(8.0, -3.0, 2.0);
    assert!(force_to_attitude(&steep, 0.4, &mapping).clamped.any());
    g.bench_function("force_to_attitude_clamped", |b| {
        b.iter(|| {
            black_box(force_to_attitude(
                black_box(&steep),
                black_box(0.4),
                &mapping,
            ))
        })
    });
    let att = force_to_attitude(&f, 0.4, &mapping);
    let linear = ThrustMap::nominal(&cfg.vehicle);
    g.bench_function("mav_setpoint", |b| {
        b.iter(|| black_box(MavAttitudeSetpoint::from_attitude(black_box(&att), &linear)))
    });
    // PX4's curved thrust model: the inverse is a square root instead of a division.
    let curve = ThrustCurve::through(
        0.4,
        0.6,
        cfg.vehicle.mass_kg * skyhook::config::GRAVITY_M_S2,
    )
    .unwrap();
    let curved = ThrustMap::Uncalibrated { nominal: curve };
    g.bench_function("mav_setpoint_curved_thrust", |b| {
        b.iter(|| black_box(MavAttitudeSetpoint::from_attitude(black_box(&att), &curved)))
    });
    g.finish();
}

fn config() -> Criterion {
    Criterion::default()
        .warm_up_time(Duration::from_secs(1))
        .measurement_time(Duration::from_secs(3))
}

criterion_group! {
    name = benches;
    config = config();
    targets = bench_qp, bench_law, bench_setpoint
}
criterion_main!(benches);
