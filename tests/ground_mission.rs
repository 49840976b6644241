//! Missions from the floor to the floor in lockstep: the simulator's `--scenario ground`
//! (vehicles disarmed on the floor, payload resting, cables slack, PX4's arming and mode
//! rules, non-linear thrust with a different hover thrust per vehicle) and the ground
//! station's `mission.start = "ground"`, on one virtual clock over real MAVLink bytes.
//!
//! Bounds (issue 11): the phases in order, every vehicle disarmed at the end, the payload set
//! down within 0.1 m (horizontally) of the last waypoint, Table 1 errors of the following
//! phase within 1.5x those of the same plan flown from the hover start.

#[path = "common/lockstep.rs"]
mod lockstep;

use lockstep::{Lockstep, lab_sim, phases, plan_example, start_of, thrust_priors};
use skyhook::config::Config;
use skyhook::gateway::mission::{MissionMetrics, MissionPhase, MissionStatus};
use skyhook::gateway::outcome::EventKind;
use skyhook::planning::{Metric, Plan};
use std::sync::Arc;

fn tlog_dir(name: &str) -> String {
    let d = std::env::temp_dir().join(format!("skyhook-{name}-{}", std::process::id()));
    d.display().to_string()
}

/// Flies `plan` until the mission is over (at most `seconds`), returning its status.
fn fly(mut ls: Lockstep, plan: Arc<Plan>, seconds: f64) -> (Lockstep, MissionStatus) {
    ls.connect(5.0).expect("the links come up");
    ls.station.start_mission("m".into(), plan).unwrap();
    let mut last = None;
    ls.run(seconds, |l| {
        let p = l.station.mission_phase();
        if p != last {
            let at = l.sim.payload().unwrap().body.position_m;
            let q: Vec<_> = (0..3).map(|i| l.sim.vehicle(i).body.position_m).collect();
            println!(
                "{:8.3} {p:?}: payload at {at:.3?} robots {q:.3?}",
                l.sim.time_s()
            );
            last = p;
        }
        l.station.mission_active()
    });
    let m = ls.station.mission().unwrap();
    for e in &m.events {
        if !matches!(e.event, EventKind::Command(_)) {
            println!("{:8.3} {}", e.t_s, e.event);
        }
    }
    println!("{:#?}", m.metrics);
    (ls, m)
}

fn assert_within_1_5x(ground: &MissionMetrics, hover: &MissionMetrics) {
    for (name, g, h) in [
        ("robot", ground.robot_rms_m, hover.robot_rms_m),
        ("CoM", ground.payload_com_rms_m, hover.payload_com_rms_m),
        (
            "orientation",
            ground.payload_orientation_rms_deg,
            hover.payload_orientation_rms_deg,
        ),
    ] {
        println!("{name}: ground {g:.4}, hover {h:.4} ({:.2}x)", g / h);
        assert!(
            g <= 1.5 * h,
            "{name} RMS {g} from the ground, {h} from hover"
        );
    }
}

#[test]
fn flies_the_circle_from_the_floor_to_the_floor() {
    let lab = Config::default();
    let plan = plan_example(&lab, "circle", Metric::Distance);
    let hover = Lockstep::new(
        lab.clone(),
        lab_sim(),
        start_of(&plan),
        &tlog_dir("g-hover"),
    )
    .expect("the lockstep loop starts");
    let (_, from_hover) = fly(hover, plan.clone(), 400.0);
    assert_eq!(from_hover.phase, MissionPhase::Completed);

    let ground = Lockstep::from_ground(lab, lab_sim(), &tlog_dir("g-ground")).unwrap();
    let (ls, m) = fly(ground, plan.clone(), 600.0);
    assert_eq!(m.phase, MissionPhase::Completed, "{:?}", m.hold_reason);
    use MissionPhase::*;
    assert_eq!(
        phases(&m),
        [
            Preflight, Arming, Takeoff, Tension, Lift, Climb, Following, Descend, SetDown, Release,
            Landing, Disarm, Completed
        ]
    );
    // Every vehicle's thrust map before calibration from its own parameters: the simulator's
    // MPC_THR_HOVER, and the motors' curve (THR_MDL_FAC = 0: nothing compensated).
    let priors = thrust_priors(&m);
    assert_eq!(priors.len(), 3, "{priors:?}");
    for &(i, h, k) in &priors {
        let truth = firmware_sim::scenario::GROUND_HOVER_THRUST[i];
        assert!((h - truth).abs() < 1e-6, "vehicle {i}: {h} vs {truth}");
        assert!((k - firmware_sim::scenario::GROUND_THRUST_CURVE).abs() < 1e-12);
    }
    // Every vehicle's hover thrust estimated in takeoff, near the simulator's own.
    let hover_thrusts: Vec<f64> = m
        .events
        .iter()
        .filter_map(|e| match e.event {
            EventKind::ThrustCalibrated { hover_thrust, .. } => Some(hover_thrust),
            _ => None,
        })
        .collect();
    assert_eq!(hover_thrusts.len(), 3, "{hover_thrusts:?}");
    for (i, h) in hover_thrusts.iter().enumerate() {
        let truth = firmware_sim::scenario::GROUND_HOVER_THRUST[i];
        assert!((h - truth).abs() < 0.02, "vehicle {i}: {h} vs {truth}");
    }
    for i in 0..3 {
        assert!(!ls.sim.autopilot(i).armed(), "vehicle {} armed", i + 1);
        let z = ls.sim.vehicle(i).body.position_m.z;
        assert!(z < 0.02, "vehicle {} at {z} m", i + 1);
    }
    let last = plan.waypoints.last().unwrap().pose.to_pose().position_m;
    let at = ls.sim.payload().unwrap().body.position_m;
    let error = ((at.x - last.x).powi(2) + (at.y - last.y).powi(2)).sqrt();
    println!("payload set down at {at:?}, {error:.3} m from the last waypoint");
    assert!(error < 0.1, "set down {error} m from the last waypoint");
    assert!(at.z < 0.01, "payload at {} m", at.z);
    assert!(
        m.metrics.samples > 1000,
        "{} following samples",
        m.metrics.samples
    );
    assert_within_1_5x(&m.metrics, &from_hover.metrics);
}
