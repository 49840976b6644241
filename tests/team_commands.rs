//! The operator's commands to the whole team on the real ground station and the real simulator
//! in lockstep (the path `POST /api/v1/team/*` takes on the gateway thread): a mission from the
//! ground holding in the air resumes, then lands on the operator's word, down to every vehicle
//! disarmed on the floor; land and resume are refused when nothing holds; the emergency stop
//! terminates every armed vehicle (PX4's TERMINATION: motors off, the team falls) and the
//! station streams nothing after it.

#[path = "common/lockstep.rs"]
mod lockstep;

use firmware_sim::SimConfig;
use firmware_sim::autopilot::NavState;
use lockstep::{Lockstep, following_line, lab_sim, outcomes_of, plan_example};
use skyhook::config::Config;
use skyhook::gateway::commands::CommandOutcome;
use skyhook::gateway::mission::MissionPhase;
use skyhook::gateway::outcome::HoldReason;
use skyhook::gateway::team::{TeamCommand, TeamError, TerminationStatus};
use skyhook::planning::Metric;

#[test]
fn land_and_resume_are_refused_when_nothing_holds_the_team() {
    let mut ls = following_line("team-refused", SimConfig::default());
    // A hover start never holds in the air: its endings are PX4's HOLD.
    assert_eq!(
        ls.station.team_command(TeamCommand::Resume),
        Err(TeamError::NotHolding {
            mission: "team-refused".into(),
            phase: MissionPhase::Following,
            command: TeamCommand::Resume,
        })
    );
    ls.station.abort_mission("team-refused").unwrap();
    ls.run(3.0, |l| l.station.mission_active());
    assert_eq!(
        ls.station.team_command(TeamCommand::Land),
        Err(TeamError::NoMission)
    );
}

#[test]
fn an_emergency_stop_terminates_every_vehicle_and_nothing_is_streamed_after_it() {
    let mut ls = following_line("team-terminate", SimConfig::default());
    let sent = ls.station.terminate();
    assert_eq!(sent.mission.as_deref(), Some("team-terminate"));
    let mut ids = Vec::new();
    for (k, (system_id, id)) in sent.vehicles.into_iter().enumerate() {
        assert_eq!(system_id, k as u8 + 1);
        ids.push(id.expect("every vehicle is connected and armed"));
    }
    let m = ls.station.mission().unwrap();
    assert_eq!(m.phase, MissionPhase::Aborted);
    assert_eq!(m.hold_reason, Some(HoldReason::Terminated));
    let outcomes = outcomes_of(&mut ls, &ids);
    assert_eq!(outcomes.len(), 3, "{outcomes:?}");
    for f in &outcomes {
        assert_eq!(f.outcome, CommandOutcome::Accepted, "{f:?}");
    }
    // The commander takes the new intention at its next cycle.
    ls.run(0.1, |_| true);
    for i in 0..3 {
        assert_eq!(
            ls.sim.autopilot(i).status().nav_state,
            NavState::Termination,
            "vehicle {}",
            i + 1
        );
    }
    // Motors off: the team falls to the floor and the retired mission sends nothing more
    // (a setpoint or a HOLD would contradict the stop; PX4 ignores both in termination).
    ls.run(4.0, |_| true);
    assert!(!ls.station.mission_active());
    let floor = ls.station.config().workspace.min_m[2];
    for i in 0..3 {
        let z = ls.sim.vehicle(i).body.position_m.z;
        assert!(z < floor + 0.05, "vehicle {} at {z} m", i + 1);
        assert_eq!(
            ls.sim.autopilot(i).status().nav_state,
            NavState::Termination
        );
    }
    assert_eq!(ls.station.mission().unwrap().phase, MissionPhase::Aborted);
    // A second stop, with no mission: sent again to each vehicle still armed, a disarmed one
    // (here every one: the simulator's land detector disarmed them on the floor) is skipped.
    let again = ls.station.terminate();
    assert_eq!(again.mission, None);
    assert_eq!(again.vehicles.len(), 3);
    for (i, (_, sent)) in again.vehicles.iter().enumerate() {
        let armed = ls.sim.autopilot(i).armed();
        println!("vehicle {}: armed {armed}, {sent:?}", i + 1);
        assert_eq!(sent.is_ok(), armed, "vehicle {}", i + 1);
        if !armed {
            assert_eq!(*sent, Err(TerminationStatus::Disarmed));
        }
    }
}

#[test]
fn a_ground_mission_holding_in_the_air_resumes_then_lands_on_the_operators_word() {
    let lab = Config::default();
    let plan = plan_example(&lab, "line", Metric::Distance);
    let dir = std::env::temp_dir().join(format!("skyhook-team-land-{}", std::process::id()));
    let mut ls = Lockstep::from_ground(lab, lab_sim(), &dir.display().to_string())
        .expect("the lockstep loop starts");
    ls.connect(5.0).expect("the links come up");
    ls.station.start_mission("team".into(), plan).unwrap();
    let following = |l: &mut Lockstep, s: f64| {
        l.run(s, |l| {
            l.station.mission_phase() != Some(MissionPhase::Following)
        });
        assert_eq!(l.station.mission_phase(), Some(MissionPhase::Following));
    };
    following(&mut ls, 150.0);
    ls.run(2.0, |_| true);

    // Abort in the air: the team holds, tied.
    ls.station.abort_mission("team").unwrap();
    ls.run(1.0, |_| true);
    assert_eq!(ls.station.mission_phase(), Some(MissionPhase::Holding));
    assert_eq!(
        ls.station.team_command(TeamCommand::Resume),
        Ok("team".into())
    );
    println!("resumed at {:.2} s", ls.sim.time_s());
    ls.run(0.5, |_| true);
    assert_eq!(ls.station.mission_phase(), Some(MissionPhase::Following));

    // Hold again, then set down and land.
    ls.run(2.0, |_| true);
    ls.station.abort_mission("team").unwrap();
    ls.run(1.0, |_| true);
    assert_eq!(ls.station.mission_phase(), Some(MissionPhase::Holding));
    assert_eq!(
        ls.station.team_command(TeamCommand::Land),
        Ok("team".into())
    );
    ls.run(120.0, |l| l.station.mission_active());
    let m = ls.station.mission().unwrap();
    for e in &m.events {
        println!("{:8.3} {}", e.t_s, e.event);
    }
    println!("ended at {:.2} s", ls.sim.time_s());
    assert_eq!(m.phase, MissionPhase::Aborted, "{:?}", m.hold_reason);
    assert_eq!(m.hold_reason, Some(HoldReason::Aborted));
    let floor = ls.station.config().workspace.min_m[2];
    for i in 0..3 {
        assert!(!ls.sim.autopilot(i).armed(), "vehicle {} armed", i + 1);
        let z = ls.sim.vehicle(i).body.position_m.z;
        assert!(z < floor + 0.02, "vehicle {} at {z} m", i + 1);
    }
    let z = ls.sim.payload().unwrap().body.position_m.z;
    assert!(z < floor + 0.02, "payload at {z} m");
}
