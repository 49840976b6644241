//! Lossy vehicle links, flown in lockstep: the paper's circle with the lab's realism
//! (`config/sim-lab.toml`) and the simulator's `[faults] packet_loss` on every vehicle link in
//! both directions.
//!
//! Bounds: at 0, 5, 10, 20 and 30% loss the circle completes with no vehicle ever lost (liveness
//! comes from every valid frame, so the 50 Hz telemetry keeps a link alive through lost
//! heartbeats), the loss the station measures from sequence gaps is the loss configured (the
//! fault is really there), and at 20% the payload's CoM RMS error is at most twice the lossless
//! run's, for the lab's seed and for four more. The tables these print are in
//! docs/RELIABILITY.md; the ten-seed table with and without `network.setpoint_repeats` is the
//! ignored test (`cargo test --release -p skyhook --test loss_sweep -- --ignored --nocapture`).

#[path = "common/lockstep.rs"]
mod lockstep;

use lockstep::{Lockstep, lab_sim, plan_example, start_of};
use skyhook::config::Config;
use skyhook::gateway::commands::CommandOutcome;
use skyhook::gateway::mission::{MissionMetrics, MissionPhase};
use skyhook::gateway::station::StationLog;
use skyhook::planning::{Metric, Plan};
use std::sync::Arc;

/// One mission through lossy links.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Case {
    /// Loss probability per datagram, each direction.
    loss: f64,
    /// The simulator's seed (noise, gusts, losses).
    seed: u64,
    /// `network.setpoint_repeats`.
    repeats: u32,
}

/// What one mission did.
struct Flight {
    case: Case,
    phase: MissionPhase,
    reason: Option<String>,
    metrics: MissionMetrics,
    /// Downlink loss the station measured from sequence gaps, per vehicle (%).
    measured_loss_percent: Vec<f64>,
    /// Log entries reporting a lost vehicle.
    lost_links: Vec<StationLog>,
    /// Commands confirmed by the heartbeat after their ACKs were lost.
    confirmed_by_heartbeat: usize,
    /// Commands that timed out.
    timed_out: usize,
}

impl Flight {
    fn completed(&self) -> bool {
        self.phase == MissionPhase::Completed
    }

    fn row(&self) -> String {
        let mm = &self.metrics;
        let measured: Vec<String> = self
            .measured_loss_percent
            .iter()
            .map(|p| format!("{p:.1}"))
            .collect();
        format!(
            "| {:.0}% | {} | {} | {:.4} | {:.4} | {:.2} | {} | {} | {} | {} |",
            100.0 * self.case.loss,
            self.case.seed,
            self.case.repeats,
            mm.robot_rms_m,
            mm.payload_com_rms_m,
            mm.payload_orientation_rms_deg,
            if self.completed() {
                "yes".to_string()
            } else {
                format!("no: {:?}", self.reason.as_deref().unwrap_or("?"))
            },
            measured.join(" / "),
            self.confirmed_by_heartbeat,
            self.timed_out
        )
    }
}

const HEADER: &str = "| loss (each way) | seed | setpoint repeats | robot RMS (m) | \
     payload CoM RMS (m) | orientation RMS (deg) | completed | measured downlink loss (%) | \
     confirmed by heartbeat | timed out |\n|---|---|---|---|---|---|---|---|---|---|";

fn fly(case: Case, plan: &Arc<Plan>) -> Flight {
    let mut lab = Config::default();
    lab.network.setpoint_repeats = case.repeats;
    let mut sim = lab_sim();
    sim.seed = case.seed;
    sim.faults.packet_loss = vec![case.loss; lab.network.vehicles.len()];
    let dir = std::env::temp_dir().join(format!(
        "skyhook-loss-{}-{}-{}-{}",
        (case.loss * 100.0).round(),
        case.seed,
        case.repeats,
        std::process::id()
    ));
    let mut ls = Lockstep::new(lab, sim, start_of(plan), &dir.display().to_string())
        .expect("the lockstep loop starts");
    ls.connect(10.0).expect("the links come up");
    ls.station
        .start_mission(format!("loss-{}", case.loss), plan.clone())
        .unwrap();
    let mut log = Vec::new();
    let mut outcomes = Vec::new();
    ls.run(400.0, |l| {
        log.extend(l.station.take_log());
        outcomes.extend(l.station.take_command_outcomes());
        l.station.mission_active()
    });
    log.extend(ls.station.take_log());
    outcomes.extend(ls.station.take_command_outcomes());
    let m = ls.station.mission().expect("a mission");
    std::fs::remove_dir_all(&dir).ok();
    Flight {
        case,
        phase: m.phase,
        reason: m.hold_reason.map(|r| r.to_string()),
        metrics: m.metrics,
        measured_loss_percent: ls
            .station
            .vehicles()
            .iter()
            .map(|v| v.loss_percent)
            .collect(),
        lost_links: log
            .into_iter()
            .filter(|l| matches!(l, StationLog::VehicleLost { .. }))
            .collect(),
        confirmed_by_heartbeat: outcomes
            .iter()
            .filter(|f| f.outcome == CommandOutcome::ConfirmedByHeartbeat)
            .count(),
        timed_out: outcomes
            .iter()
            .filter(|f| matches!(f.outcome, CommandOutcome::TimedOut { .. }))
            .count(),
    }
}

/// Flies every case, two at a time (the machine's cores), in the order given.
fn fly_all(cases: &[Case]) -> Vec<Flight> {
    let plan = plan_example(&Config::default(), "circle", Metric::Distance);
    let mut flights = Vec::with_capacity(cases.len());
    for pair in cases.chunks(2) {
        let plan = &plan;
        flights.extend(std::thread::scope(|s| {
            let handles: Vec<_> = pair
                .iter()
                .map(|&case| s.spawn(move || fly(case, plan)))
                .collect();
            handles
                .into_iter()
                .map(|h| h.join().unwrap())
                .collect::<Vec<_>>()
        }));
    }
    println!("{HEADER}");
    for f in &flights {
        println!("{}", f.row());
    }
    flights
}

/// The lab's own seed (`config/sim-lab.toml`).
const LAB_SEED: u64 = 7;

#[test]
fn the_loss20_file_is_the_lab_with_twenty_percent_loss() {
    let mut want = lab_sim();
    want.faults.packet_loss = vec![0.2; 3];
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/config/sim-lab-loss20.toml");
    let loss20 = firmware_sim::SimConfig::load(path).expect("config/sim-lab-loss20.toml is valid");
    assert_eq!(loss20, want);
}

#[test]
fn the_circle_completes_through_lossy_links() {
    let repeats = Config::default().network.setpoint_repeats;
    let cases: Vec<Case> = [0.0, 0.05, 0.10, 0.20, 0.30]
        .iter()
        .map(|&loss| Case {
            loss,
            seed: LAB_SEED,
            repeats,
        })
        .collect();
    let flights = fly_all(&cases);
    for f in &flights {
        let pct = 100.0 * f.case.loss;
        assert!(f.completed(), "{pct}% loss: {:?} ({:?})", f.phase, f.reason);
        assert!(f.lost_links.is_empty(), "{pct}% loss: {:?}", f.lost_links);
        // The station sees the configured loss (thousands of telemetry frames per vehicle, so
        // the estimate is within a point or two).
        for (i, m) in f.measured_loss_percent.iter().enumerate() {
            assert!(
                (m - pct).abs() < 2.0,
                "{pct}% loss configured, {m:.1}% measured on vehicle {}",
                i + 1
            );
        }
        // Every level flies within the closed-loop test's bound on robot error.
        assert!(
            f.metrics.robot_rms_m < 0.05,
            "{pct}% loss: robot RMS {}",
            f.metrics.robot_rms_m
        );
    }
    let lossless = flights[0].metrics.payload_com_rms_m;
    let twenty = &flights[3];
    assert_eq!(twenty.case.loss, 0.20);
    assert!(
        twenty.metrics.payload_com_rms_m <= 2.0 * lossless,
        "20% loss: payload CoM RMS {} m, lossless {lossless} m",
        twenty.metrics.payload_com_rms_m
    );
}

#[test]
fn twenty_percent_loss_holds_for_other_seeds_too() {
    let repeats = Config::default().network.setpoint_repeats;
    let cases: Vec<Case> = (1..=4)
        .flat_map(|seed| {
            [0.0, 0.2].map(|loss| Case {
                loss,
                seed,
                repeats,
            })
        })
        .collect();
    let flights = fly_all(&cases);
    for pair in flights.chunks(2) {
        let (lossless, lossy) = (&pair[0], &pair[1]);
        let seed = lossy.case.seed;
        assert!(lossless.completed() && lossy.completed(), "seed {seed}");
        assert!(
            lossy.lost_links.is_empty(),
            "seed {seed}: {:?}",
            lossy.lost_links
        );
        assert!(
            lossy.metrics.payload_com_rms_m <= 2.0 * lossless.metrics.payload_com_rms_m,
            "seed {seed}: payload CoM RMS {} m at 20%, {} m lossless",
            lossy.metrics.payload_com_rms_m,
            lossless.metrics.payload_com_rms_m
        );
    }
}

/// Ten seeds at 0, 20 and 30% loss, with and without a copy of each setpoint: without it a lost
/// setpoint leaves the vehicle flying the previous one for a whole 20 Hz period, and the payload's
/// swing grows until the cone-margin failsafe holds the team. (About a minute of flights.)
#[test]
#[ignore]
fn ten_seeds_with_and_without_setpoint_repeats() {
    let cases: Vec<Case> = [1, 0]
        .iter()
        .flat_map(|&repeats| {
            [0.0, 0.2, 0.3].iter().flat_map(move |&loss| {
                (1..=10).map(move |seed| Case {
                    loss,
                    seed,
                    repeats,
                })
            })
        })
        .collect();
    let flights = fly_all(&cases);
    println!("\n| loss | setpoint repeats | completed (of 10) | worst payload CoM RMS (m) |");
    println!("|---|---|---|---|");
    for group in flights.chunks(10) {
        let done = group.iter().filter(|f| f.completed()).count();
        let worst = group
            .iter()
            .map(|f| f.metrics.payload_com_rms_m)
            .fold(0.0, f64::max);
        let c = group[0].case;
        println!(
            "| {:.0}% | {} | {done} | {worst:.4} |",
            100.0 * c.loss,
            c.repeats
        );
        if c.repeats > 0 {
            assert_eq!(done, 10, "{:.0}% loss with repeats", 100.0 * c.loss);
        }
    }
}
