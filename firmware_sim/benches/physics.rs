//! Throughput of the simulator, 3 vehicles + payload at 1 kHz (the default configuration).
//!
//! - `physics_1s`: physics alone, 1000 steps of the world (cables, payload, identified vehicles,
//!   floor) with the hover inputs held: one simulated second. Real-time factor = 1 s / median.
//! - `sim_1s`: the whole core for one simulated second: physics, three autopilots at 250 Hz
//!   (estimator, failsafe, land detector, HOLD controller) with PX4's onboard-link telemetry
//!   (about 275 MAVLink frames per vehicle), motion capture at 100 Hz (400 ODOMETRY frames) also
//!   feeding the estimators (`--vision self`).
//!
//! Run: `cargo bench -p firmware_sim --bench physics`.

use criterion::{Criterion, criterion_group, criterion_main};
use firmware_sim::{Scenario, Sim, SimConfig};
use skyhook_core::config::Config;
use std::hint::black_box;

fn hover_sim() -> Sim {
    let lab = Config::default();
    let cfg = SimConfig::default();
    let robots = Scenario::default_robots(&lab, 3);
    Sim::new(&lab, &cfg, &Scenario::hover(robots)).expect("default hover builds")
}

fn bench(c: &mut Criterion) {
    let sim = hover_sim();
    let world = sim.world().clone();
    let steps = (1.0 / world.dt_s()).round() as usize;
    c.bench_function("physics_1s", |b| {
        b.iter_batched_ref(
            || world.clone(),
            |w| {
                for _ in 0..steps {
                    w.step();
                }
                black_box(w.tensions_n()[0])
            },
            criterion::BatchSize::SmallInput,
        )
    });
    let mut sim = hover_sim();
    let mut out = Vec::new();
    c.bench_function("sim_1s", |b| {
        b.iter(|| {
            sim.step(1.0);
            sim.poll_outbound(&mut out);
            let n = out.len();
            out.clear();
            black_box(n)
        })
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
