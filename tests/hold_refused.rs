//! Every vehicle refuses HOLD, and the team still holds, tied together (issue 11): a lab whose
//! vehicles never get an EKF origin (the ground station's SET_GPS_GLOBAL_ORIGIN never arrives),
//! so PX4 (>= 1.14) has no global position and answers HOLD with TEMPORARILY_REJECTED. The
//! mission flies from the floor all the same (OFFBOARD with attitude setpoints needs attitude
//! and a fresh setpoint only). A team failsafe in the air puts the team in `holding`, the
//! gateway's own hold: it streams hold setpoints in OFFBOARD, whatever HOLD would answer.

#[path = "common/lockstep.rs"]
mod lockstep;

use lockstep::{Lockstep, LockstepChecks, lab_sim, outcome_of, plan_example};
use mavlink::dialects::common::MavResult;
use skyhook::config::Config;
use skyhook::gateway::commands::CommandOutcome;
use skyhook::gateway::mission::MissionPhase;
use skyhook::gateway::operator::OperatorCommand;
use skyhook::link::px4::Px4Mode;
use skyhook::planning::Metric;

/// SET_GPS_GLOBAL_ORIGIN's message id.
const SET_GPS_GLOBAL_ORIGIN: u32 = 48;

#[test]
fn every_vehicle_refusing_hold_leaves_the_team_held_by_the_gateway() {
    let mut lab = Config::default();
    // Above any cone margin a flight keeps: the failsafe fires once the payload hangs.
    lab.failsafe.min_cone_margin = 1.0;
    let plan = plan_example(&lab, "line", Metric::Distance);
    let dir = std::env::temp_dir().join(format!("skyhook-hold-refused-{}", std::process::id()));
    let mut ls = Lockstep::from_ground(lab, lab_sim(), &dir.display().to_string())
        .expect("the lockstep loop starts");
    ls.uplink_dropped = vec![SET_GPS_GLOBAL_ORIGIN];
    ls.connect(5.0).expect("the links come up");
    ls.station.start_mission("refused".into(), plan).unwrap();
    ls.run(120.0, |l| {
        l.station.mission_phase() != Some(MissionPhase::Holding)
    });
    let m = ls.station.mission().unwrap();
    assert_eq!(m.phase, MissionPhase::Holding, "{m:#?}");
    println!(
        "holding since {:.2} s: {:?}",
        ls.sim.time_s(),
        m.hold_reason
    );
    let z = ls.sim.payload().unwrap().body.position_m.z;
    assert!(z > 0.2, "the payload hangs when the team holds ({z} m)");

    // HOLD is refused by every vehicle (no global position): PX4's own answer.
    for system_id in 1..=3u8 {
        let id = ls
            .station
            .operator_command(system_id, OperatorCommand::Hold, true)
            .expect("sent past the interlock");
        assert_eq!(
            outcome_of(&mut ls, id).outcome,
            CommandOutcome::Denied {
                result: MavResult::MAV_RESULT_TEMPORARILY_REJECTED as u8
            },
            "vehicle {system_id}"
        );
    }
    // The team stays tied and put, every vehicle still in OFFBOARD on the gateway's setpoints.
    ls.assert_team_stays_put(5.0, 0.2);
    for i in 0..3 {
        assert_eq!(
            ls.sim.autopilot(i).status().mode,
            Px4Mode::Offboard,
            "vehicle {}",
            i + 1
        );
        assert!(ls.sim.autopilot(i).status().armed, "vehicle {}", i + 1);
    }
    assert!(
        ls.sim.tensions_n().iter().all(|&t| t > 0.1),
        "every cable taut: {:?}",
        ls.sim.tensions_n()
    );
    assert_eq!(ls.station.mission_phase(), Some(MissionPhase::Holding));
}
