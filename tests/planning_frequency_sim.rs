//! The planner's natural frequencies checked by physics (issue 12, item 2), through the check
//! `skyhook report` publishes ([`frequency_check`]): the simulator's world (rigid payload on
//! stiff, lightly damped unilateral cables at 1 kHz: an independent model) with the robots
//! pinned kinematically at a planned configuration, cables and payload free; the payload
//! settles, is displaced 1 cm along the lowest mode (the mode shape of the generalized
//! eigenproblem of (H, Z^T M Z), a pose displacement) and released, and the frequency of the
//! mode's coordinate is measured from its zero crossings over at least 10 periods.
//!
//! Measured (2000 samples, seed 1), predicted / measured over 12 periods: line distance pose 0
//! 1.3356 / 1.3320 Hz (-0.26 %); line frequency pose 0 1.4744 / 1.4691 Hz (-0.36 %); circle
//! distance pose 8 0.7324 / 0.7320 Hz (-0.05 %); circle frequency pose 8 0.8575 / 0.8568 Hz
//! (-0.09 %).

use skyhook::config::Config;
use skyhook::mechanics::Vec3;
use skyhook::planning::{Metric, PlanOptions, Trajectory, plan};
use skyhook::report::frequency_check;

#[test]
fn the_lowest_natural_frequency_is_the_one_the_physics_rings_at() {
    let lab = Config::default();
    for (example, metric, pose) in [
        ("line", Metric::Distance, 0),
        ("line", Metric::Frequency, 0),
        ("circle", Metric::Distance, 8),
        ("circle", Metric::Frequency, 8),
    ] {
        let options = PlanOptions {
            metric,
            samples: 2000,
            seed: 1,
        };
        let t = Trajectory::example(example).unwrap();
        let w = plan(&lab, &t, &options).unwrap().waypoints[pose].clone();
        let name = format!("{example} {} pose {pose}", metric.name());
        let fc = frequency_check(&lab, w.robots.map(Vec3::from)).unwrap();
        println!(
            "{name}: predicted {:.4} Hz, measured {:.4} Hz ({:+.2} %) over {} periods",
            fc.predicted_hz,
            fc.measured_hz,
            100.0 * (fc.measured_hz / fc.predicted_hz - 1.0),
            fc.periods
        );
        // The check's prediction (the direct problem's equilibrium of these robots) is the
        // plan's lowest natural frequency.
        let planned = w.natural_frequencies_hz[0];
        assert!(
            (fc.predicted_hz - planned).abs() < 1e-4 * planned,
            "{name}: {} vs planned {planned} Hz",
            fc.predicted_hz
        );
        assert!(fc.periods >= 10, "{name}: {} periods", fc.periods);
        assert!(
            fc.relative_error < 0.05,
            "{name}: predicted {} Hz, measured {} Hz",
            fc.predicted_hz,
            fc.measured_hz
        );
    }
}
