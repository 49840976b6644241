//! The station process dies mid-flight and a new one lands the team it finds airborne (issue
//! 13 item 3, the station's part), in lockstep: a mission from the ground follows the line,
//! then the station is killed (not polled any more, what the vehicles send lost) while a
//! vision bridge keeps feeding the vehicles' estimators (the simulator's own vision feed,
//! `--vision self`, from that moment). PX4 flies its offboard-loss failsafe: after
//! COM_OF_LOSS_T, COM_OBL_RC_ACT 0 (Position, which without RC is Hold), still armed, the team
//! hovering with the payload off the floor. A new station core (fresh registry, no mission)
//! then hears the team airborne: the operator's land with no mission starts a recovery that
//! brings the team back to OFFBOARD, sets the payload down below where it hangs, releases,
//! lands around it and disarms.

#[path = "common/lockstep.rs"]
mod lockstep;

use firmware_sim::VisionSource;
use lockstep::{Lockstep, lab_sim, phases, plan_example};
use skyhook::config::Config;
use skyhook::gateway::flight::NotAirborne;
use skyhook::gateway::mission::MissionPhase::{self, *};
use skyhook::gateway::mission::MissionStatus;
use skyhook::gateway::outcome::{FailsafeReason, HoldReason, PreflightFailure};
use skyhook::gateway::team::{TeamCommand, TeamError};
use skyhook::link::px4::Px4Mode;
use skyhook::planning::Metric;

/// The recovery's phases, in order.
const RECOVERY: [MissionPhase; 7] = [
    Holding, Descend, SetDown, Release, Landing, Disarm, Completed,
];

/// A mission from the ground following the line, then its station killed and `hover_s` of
/// the vehicles on their own; returns the loop (no station polled yet) and the mission as the
/// dead station last showed it.
fn killed_while_following(name: &str, hover_s: f64) -> (Lockstep, MissionStatus) {
    let lab = Config::default();
    let plan = plan_example(&lab, "line", Metric::Distance);
    let dir = std::env::temp_dir().join(format!("skyhook-rec-{name}-{}", std::process::id()));
    let mut ls = Lockstep::from_ground(lab, lab_sim(), &dir.display().to_string())
        .expect("the lockstep loop starts");
    ls.connect(5.0).expect("the links come up");
    ls.station.start_mission("m".into(), plan).unwrap();
    ls.run(120.0, |l| l.station.mission_phase() != Some(Following));
    assert_eq!(ls.station.mission_phase(), Some(Following));
    ls.run(3.0, |_| true);
    let last = ls.station.mission().unwrap();
    // kill -9 of `skyhook serve`; the bridge, its own process, forwards vision on.
    ls.kill_station();
    ls.sim.set_vision_source(VisionSource::Mocap);
    ls.run(hover_s, |_| true);
    (ls, last)
}

/// The new station connected and holding every lab parameter of every vehicle (at most 10 s).
fn restarted(ls: &mut Lockstep) {
    ls.restart_station().unwrap();
    assert!(!ls.station.mission_active());
    ls.connect(5.0).expect("the links come up again");
}

#[test]
fn a_restarted_station_adopts_the_airborne_team_and_lands_it() {
    let (mut ls, last) = killed_while_following("land", 6.0);
    assert_eq!(last.phase, Following);
    // PX4's reaction: offboard lost, COM_OBL_RC_ACT 0 = Position, without RC Hold; still
    // armed, hovering on the bridge's vision, the payload hanging.
    let payload = ls.sim.payload().unwrap().body.position_m;
    assert!(payload.z > 0.5, "payload at {} m", payload.z);
    let hovering: Vec<_> = (0..3).map(|i| ls.sim.vehicle(i).body.position_m).collect();
    for i in 0..3 {
        let s = ls.sim.autopilot(i).status();
        assert!(s.armed, "vehicle {} disarmed", i + 1);
        assert_eq!(s.mode, Px4Mode::Hold, "vehicle {}", i + 1);
    }
    ls.run(3.0, |_| true);
    for (i, at) in hovering.iter().enumerate() {
        let moved = (ls.sim.vehicle(i).body.position_m - at).norm();
        assert!(moved < 0.15, "vehicle {} drifted {moved} m in Hold", i + 1);
    }

    restarted(&mut ls);
    // No mission: land is not taken by one, resume has nothing to resume.
    assert_eq!(
        ls.station.team_command(TeamCommand::Land),
        Err(TeamError::NoMission)
    );
    assert_eq!(
        ls.station.team_command(TeamCommand::Resume),
        Err(TeamError::NoMission)
    );
    // The parameters are read again first: until then the team cannot be flown.
    match ls.station.recover("too-early".into()) {
        Err(TeamError::AirborneNotReady(PreflightFailure::ParameterUnread { .. })) => {}
        other => panic!("{other:?}"),
    }
    assert!(!ls.station.mission_active());
    let mut answer = Err(TeamError::Unavailable);
    ls.run(10.0, |l| {
        answer = l.station.recover("r".into());
        answer.is_err()
    });
    assert_eq!(answer, Ok(()));
    assert_eq!(ls.station.mission_phase(), Some(Holding));
    let hung = ls.sim.payload().unwrap().body.position_m;
    // Nobody pulled: the payload never dragged sideways from below where it hung, and the
    // cables while it hangs (holding, descend) within lambda_max but for the swing of the
    // handover (10 %; the simulator's unilateral cables snap to peaks of twice the static
    // load at a touch-down in any mission from the ground, so the set-down is not judged).
    let (mut dragged, mut hanging_peak) = (0.0_f64, 0.0_f64);
    ls.run(300.0, |l| {
        let p = l.sim.payload().unwrap().body.position_m;
        dragged = dragged.max(((p.x - hung.x).powi(2) + (p.y - hung.y).powi(2)).sqrt());
        if matches!(l.station.mission_phase(), Some(Holding | Descend)) {
            let t = l.sim.tensions_n().iter().copied().fold(0.0, f64::max);
            hanging_peak = hanging_peak.max(t);
        }
        l.station.mission_active()
    });
    let m = ls.station.mission().unwrap();
    assert_eq!(m.id, "r");
    assert_eq!(phases(&m), RECOVERY, "{:?}", m.hold_reason);
    assert_eq!(m.hold_reason, Some(HoldReason::Recovery));
    assert_eq!(m.waypoints, 0, "a recovery has no plan");
    assert!(m.tlog.is_some());
    for i in 0..3 {
        assert!(!ls.sim.autopilot(i).armed(), "vehicle {} armed", i + 1);
        let z = ls.sim.vehicle(i).body.position_m.z;
        assert!(z < 0.02, "vehicle {} at {z} m", i + 1);
    }
    let down = ls.sim.payload().unwrap().body.position_m;
    assert!(down.z < 0.01, "payload at {} m", down.z);
    let shift = ((down.x - hung.x).powi(2) + (down.y - hung.y).powi(2)).sqrt();
    assert!(
        shift < 0.05,
        "payload set down {shift} m from where it hung"
    );
    assert!(dragged < 0.05, "payload dragged {dragged} m sideways");
    let limit = ls.station.config().limits.max_tension_n;
    eprintln!(
        "recovery: set down {shift:.4} m from where it hung, dragged at most {dragged:.4} m, \
         peak tension hanging {hanging_peak:.3} N"
    );
    assert!(
        hanging_peak < 1.1 * limit,
        "a cable pulled {hanging_peak} N (lambda_max {limit} N)"
    );
    // Landed and disarmed: nothing airborne to land any more.
    match ls.station.recover("again".into()) {
        Err(TeamError::NotAirborne(NotAirborne::Disarmed { vehicles })) => {
            assert_eq!(vehicles, vec![0, 1, 2])
        }
        other => panic!("{other:?}"),
    }
}

#[test]
fn a_restarted_station_refuses_to_adopt_a_team_it_cannot_see() {
    let (mut ls, _) = killed_while_following("unseen", 3.0);
    restarted(&mut ls);
    ls.run(5.0, |_| true);
    // Motion capture unplugged: stale for the new station, the team holds in PX4's Hold.
    ls.mocap_cut = true;
    let timeout_s = ls.station.config().mocap.timeout_s;
    ls.run(timeout_s + 0.1, |_| true);
    match ls.station.recover("blind".into()) {
        Err(TeamError::AirborneCannotFly {
            reason: FailsafeReason::MotionCaptureLost { bodies },
        }) => assert_eq!(bodies.len(), 4),
        other => panic!("{other:?}"),
    }
    assert!(!ls.station.mission_active());
    // Back: taken.
    ls.mocap_cut = false;
    ls.run(0.5, |_| true);
    assert_eq!(ls.station.recover("seen".into()), Ok(()));
    assert_eq!(ls.station.mission_phase(), Some(Holding));
}
