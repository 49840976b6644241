//! The operator's commands to one vehicle on the real ground station and the real simulator in
//! lockstep (the path `POST /api/v1/vehicles/{system_id}/command` takes on the gateway thread):
//! the interlock refuses to split a flying team, a forced HOLD reaches the vehicle and is
//! acknowledged by it, and the executor answers the vehicle leaving OFFBOARD with the team
//! failsafe (never by taking the operator's command for one of its own).

#[path = "common/lockstep.rs"]
mod lockstep;

use firmware_sim::SimConfig;
use lockstep::{Lockstep, assert_all_in_mode, following_line, left_offboard, outcome_of};
use skyhook::gateway::commands::CommandOutcome;
use skyhook::gateway::mission::MissionPhase;
use skyhook::gateway::operator::{Airborne, OperatorCommand, OperatorError};
use skyhook::link::px4::Px4Mode;

fn flying(name: &str) -> Lockstep {
    following_line(&format!("op-{name}"), SimConfig::default())
}

#[test]
fn a_flying_team_is_not_split_without_force() {
    let mut ls = flying("interlock");
    for command in [
        OperatorCommand::Hold,
        OperatorCommand::Land,
        OperatorCommand::Disarm,
    ] {
        assert_eq!(
            ls.station.operator_command(2, command, false),
            Err(OperatorError::Interlock {
                system_id: 2,
                command,
                why: Airborne::MissionActive,
            })
        );
    }
    assert!(matches!(
        ls.station.operator_command(7, OperatorCommand::Arm, true),
        Err(OperatorError::UnknownVehicle { system_id: 7 })
    ));
    // Nothing was sent: the team flies on.
    ls.run(2.0, |_| true);
    assert_eq!(ls.station.mission_phase(), Some(MissionPhase::Following));
    for i in 0..3 {
        assert_eq!(ls.sim.autopilot(i).status().mode, Px4Mode::Offboard);
    }
}

#[test]
fn a_forced_hold_reaches_the_vehicle_and_the_team_fails_safe() {
    let mut ls = flying("forced");
    let id = ls
        .station
        .operator_command(2, OperatorCommand::Hold, true)
        .expect("sent past the interlock");
    let done = outcome_of(&mut ls, id);
    assert_eq!(done.outcome, CommandOutcome::Accepted);
    assert_eq!(done.request.target_system, 2);
    // The commander applies the new intention at its next cycle.
    ls.run(0.1, |_| true);
    assert_eq!(ls.sim.autopilot(1).status().mode, Px4Mode::Hold);
    // The executor learns of it from the vehicle's heartbeat, as of any vehicle leaving
    // OFFBOARD, and holds the whole team.
    ls.run(2.0, |l| {
        l.station.mission_phase() == Some(MissionPhase::Following)
    });
    let m = ls.station.mission().unwrap();
    assert_eq!(m.phase, MissionPhase::Failsafe, "{m:#?}");
    assert!(left_offboard(&m.hold_reason, 1), "{:?}", m.hold_reason);
    assert_all_in_mode(&mut ls, Px4Mode::Hold, 1.5);
}

#[test]
fn the_same_command_twice_waits_for_the_first() {
    let mut ls = flying("busy");
    // Cut the link so that the first arm stays unanswered while the second is asked.
    ls.sim.set_link_cut(0, true);
    let first = ls.station.operator_command(1, OperatorCommand::Arm, false);
    assert!(first.is_ok(), "{first:?}");
    assert_eq!(
        ls.station.operator_command(1, OperatorCommand::Arm, false),
        Err(OperatorError::Busy {
            system_id: 1,
            command: OperatorCommand::Arm,
        })
    );
}
