//! The paper's Fig. 6 and Fig. 5 flown in lockstep (the library's harness, as `skyhook report`
//! flies them).
//!
//! Fig. 6: rotate120 with the lab's realism (`config/sim-lab.toml`): the nine cone coordinates
//! of the measured robots' equilibrium at every control step stay > 0, the payload's yaw ends
//! within 3 deg of 120 deg, no failsafe. Measured: smallest eta 0.067, final yaw error 0.08 deg.
//!
//! Fig. 5: `line` planned with each metric, realism off, the same 0.05 N s impulse (+x, through
//! the centre of mass) at the middle of the line; for each plan the peak deviation of the
//! payload's centre of mass from its reference at the same progress, its settling time, and no
//! failsafe. Measured: distance plan peak 0.025 m, settling 0.30 s; frequency plan peak 0.018 m,
//! inside the 2 cm band throughout (settling 0).

#[path = "common/lockstep.rs"]
mod lockstep;

use lockstep::{lab_sim, plan_example};
use skyhook::config::Config;
use skyhook::gateway::mission::MissionPhase;
use skyhook::planning::Metric;
use skyhook::report::{self, Fig5, Fig6, Quiet};

fn scratch(name: &str) -> String {
    let d = std::env::temp_dir().join(format!("skyhook-fig-{name}-{}", std::process::id()));
    d.display().to_string()
}

#[test]
fn fig6_rotate120_keeps_every_cone_coordinate_positive_with_the_labs_realism() {
    let config = Config::default();
    let plan = plan_example(&config, "rotate120", Metric::Distance);
    let dir = scratch("fig6");
    let flight = report::fly_fig6(&config, &lab_sim(), plan, &dir, &Quiet).unwrap();
    let fig = Fig6::of(&flight);
    println!("{fig:#?}");
    assert_eq!(
        flight.status.phase,
        MissionPhase::Completed,
        "{:?}",
        fig.failsafe_reason
    );
    assert!(!fig.failsafe);
    // One sample per control step (20 Hz) while following, each with all nine coordinates.
    let expected = flight.status.metrics.duration_s * 20.0;
    assert!(
        (fig.control_steps as f64 - expected).abs() <= 2.0,
        "{} control steps recorded for {expected} expected",
        fig.control_steps
    );
    assert_eq!(fig.steps_without_equilibrium, 0);
    assert!(flight.samples.iter().all(|s| s.eta.is_some()));
    assert!(
        fig.min_eta > 0.0,
        "smallest cone coordinate {}",
        fig.min_eta
    );
    assert!(
        fig.final_yaw_error_deg < 3.0,
        "final yaw {} deg",
        fig.final_yaw_deg
    );
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn fig5_the_same_impulse_on_both_plans_of_the_line() {
    let config = Config::default();
    let dir = scratch("fig5");
    let fly = |metric| {
        let plan = plan_example(&config, "line", metric);
        report::fly_fig5(&config, plan, report::DEFAULT_IMPULSE_N_S, &dir, &Quiet).unwrap()
    };
    let (d, f) = (fly(Metric::Distance), fly(Metric::Frequency));
    let fig = Fig5::new(report::DEFAULT_IMPULSE_N_S, &d, &f, &config).unwrap();
    println!("{fig:#?}");
    for (name, flight, p) in [
        ("distance", &d, &fig.distance),
        ("frequency", &f, &fig.frequency),
    ] {
        assert_eq!(flight.status.phase, MissionPhase::Completed, "{name}");
        assert!(!p.failsafe, "{name}: {:?}", p.failsafe_reason);
        // The impulse fired at the middle of the line.
        let at = p.impulse_at_s.expect("the impulse fired");
        let s = flight.samples.iter().find(|s| s.t_s == at).unwrap();
        let middle = (flight.plan.waypoints.len() - 1) as f64 / 2.0;
        assert!(
            s.progress_s >= middle && s.progress_s < middle + 0.1,
            "{name}: {}",
            s.progress_s
        );
        // 0.05 N s on 0.25 kg is 0.2 m/s: a swing of a few cm at about 1 Hz, seen in the
        // deviation and bounded by the free pendulum's v / omega.
        let swing = 0.2 / (2.0 * std::f64::consts::PI * p.natural_frequencies_at_impulse_hz[0]);
        assert!(
            p.peak_deviation_m > p.pre_impulse_mean_m + 0.01,
            "{name}: {p:?}"
        );
        assert!(
            p.peak_deviation_m < p.pre_impulse_mean_m + 1.5 * swing,
            "{name}: {p:?}"
        );
        assert!(p.settling_time_s.is_some(), "{name} never settled");
    }
    // The stiffer plan swings less.
    assert!(fig.frequency.min_natural_frequency_hz > fig.distance.min_natural_frequency_hz);
    assert!(fig.frequency.peak_deviation_m < fig.distance.peak_deviation_m);
    assert!(fig.faster.is_some(), "{}", fig.finding);
    std::fs::remove_dir_all(&dir).ok();
}
