//! Planner benchmarks (issue 12 floor: `circle` with 2000 samples per pose < 50 ms, both metrics:
//! screening with every candidate's lowest natural frequency, and the bounded-step search).
//! Run: `cargo bench --bench planning`.
//!
//! Each metric is measured on rayon's global pool (all cores) and on a one-thread pool, to show
//! what the parallel screen buys.

use criterion::{Criterion, criterion_group, criterion_main};
use skyhook::config::Config;
use skyhook::planning::{Metric, PlanOptions, Planner, Trajectory};
use std::hint::black_box;

fn bench_circle(c: &mut Criterion) {
    let config = Config::default();
    let planner = Planner::new(&config);
    let circle = Trajectory::example("circle").expect("built-in example");
    let one_thread = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .expect("a one-thread pool");
    let mut group = c.benchmark_group("plan_circle_2000");
    group.sample_size(20);
    for metric in Metric::ALL {
        let options = PlanOptions {
            metric,
            samples: 2000,
            seed: 1,
        };
        group.bench_function(format!("{}/all_cores", metric.name()), |b| {
            b.iter(|| {
                planner
                    .plan(black_box(&circle), &options)
                    .expect("feasible")
            })
        });
        group.bench_function(format!("{}/one_thread", metric.name()), |b| {
            b.iter(|| {
                one_thread.install(|| {
                    planner
                        .plan(black_box(&circle), &options)
                        .expect("feasible")
                })
            })
        });
    }
    group.finish();
}

criterion_group!(benches, bench_circle);
criterion_main!(benches);
