//! Aborts and faults of a mission from the ground, in lockstep (the real ground station and the
//! real simulator's `--scenario ground` on one virtual clock, over real MAVLink bytes, with the
//! lab's realism; the vehicles' estimators fuse the vision the ground station forwards on
//! their own links). Issue 11: "Aborts per phase: on the floor disarm; lifting or setting
//! down: set the payload down, then land; flying: `holding`, then the operator's choice:
//! resume, or set down and land", and the team hold is the gateway's own for as long as the
//! team is airborne, whatever the fault.
//!
//! Each test asserts the typed reason, the phases in order, and the physical outcome from the
//! simulator's truth (payload height, every vehicle disarmed on the floor).

#[path = "common/lockstep.rs"]
mod lockstep;

use lockstep::{Lockstep, lab_sim, left_offboard, phases, plan_example};
use skyhook::config::Config;
use skyhook::gateway::mission::{MissionPhase, MissionStatus};
use skyhook::gateway::mocap::Body;
use skyhook::gateway::outcome::{FailsafeReason, HoldReason};
use skyhook::gateway::team::TeamCommand::{Land, Resume};
use skyhook::gateway::team::TeamError;
use skyhook::link::px4::Px4Mode;
use skyhook::planning::{Metric, Plan};
use std::sync::Arc;

use MissionPhase::*;

/// The phases of a mission from the ground up to the following.
const TO_FOLLOWING: [MissionPhase; 7] =
    [Preflight, Arming, Takeoff, Tension, Lift, Climb, Following];

/// The phases from a set-down to the floor, without the final one.
const SET_DOWN_AND_LAND: [MissionPhase; 4] = [SetDown, Release, Landing, Disarm];

/// The mission's id in every test.
const ID: &str = "m";

/// A mission from the ground flying the `example` plan (distance metric), started.
fn from_ground(name: &str, example: &str) -> (Lockstep, Arc<Plan>) {
    let lab = Config::default();
    let plan = plan_example(&lab, example, Metric::Distance);
    let dir = std::env::temp_dir().join(format!("skyhook-gf-{name}-{}", std::process::id()));
    let mut ls = Lockstep::from_ground(lab, lab_sim(), &dir.display().to_string())
        .expect("the lockstep loop starts");
    ls.connect(5.0).expect("the links come up");
    ls.station.start_mission(ID.into(), plan.clone()).unwrap();
    (ls, plan)
}

/// Runs until the mission is in `phase` (at most `seconds`), then asserts it is.
fn run_to(ls: &mut Lockstep, phase: MissionPhase, seconds: f64) {
    ls.run(seconds, |l| l.station.mission_phase() != Some(phase));
    let m = ls.station.mission().unwrap();
    assert_eq!(m.phase, phase, "{:?}: {:#?}", m.hold_reason, m.events);
}

/// Runs until the mission no longer drives the vehicles (at most 300 s), returning its status.
fn run_to_end(ls: &mut Lockstep) -> MissionStatus {
    ls.run(300.0, |l| l.station.mission_active());
    assert!(!ls.station.mission_active(), "still flying");
    ls.station.mission().unwrap()
}

/// The phases of a mission from the ground: up to the following (`TO_FOLLOWING[..upto]`),
/// then `middle`, then set down and landed, ending in `last`.
fn flown(upto: usize, middle: &[MissionPhase], last: MissionPhase) -> Vec<MissionPhase> {
    let tail = SET_DOWN_AND_LAND.iter().chain([&last]);
    TO_FOLLOWING[..upto]
        .iter()
        .chain(middle)
        .chain(tail)
        .copied()
        .collect()
}

/// Runs the mission to its end and asserts that it ended in `last` with `reason`, through
/// `want`, with every vehicle disarmed on the floor and the payload on it.
fn assert_ended(
    ls: &mut Lockstep,
    last: MissionPhase,
    reason: impl Fn(&Option<HoldReason>) -> bool,
    want: Vec<MissionPhase>,
) {
    let m = run_to_end(ls);
    assert_eq!(m.phase, last, "{:?}", m.hold_reason);
    assert!(reason(&m.hold_reason), "{:?}", m.hold_reason);
    assert_eq!(phases(&m), want);
    assert_all_down(ls);
}

/// The mission's reason is the operator's abort.
fn aborted(reason: &Option<HoldReason>) -> bool {
    reason == &Some(HoldReason::Aborted)
}

/// Every vehicle disarmed on the floor, and the payload resting on it (simulator truth).
fn assert_all_down(ls: &Lockstep) {
    for i in 0..3 {
        assert!(!ls.sim.autopilot(i).armed(), "vehicle {} armed", i + 1);
        let z = ls.sim.vehicle(i).body.position_m.z;
        assert!(z < 0.02, "vehicle {} at {z} m", i + 1);
    }
    let z = ls.sim.payload().unwrap().body.position_m.z;
    assert!(z < 0.01, "payload at {z} m");
}

/// Runs `seconds` while the team holds, asserting at every step that the vehicles `offboard`
/// stay in OFFBOARD and armed, every cable stays taut and the payload above `min_z_m`; and that
/// the mission is still holding at the end. Returns the lowest payload height (m).
fn assert_held_tied(ls: &mut Lockstep, seconds: f64, offboard: &[usize], min_z_m: f64) -> f64 {
    let mut lowest = f64::INFINITY;
    let mut slackest = f64::INFINITY;
    let mut out_of_offboard = None;
    ls.run(seconds, |l| {
        lowest = lowest.min(l.sim.payload().unwrap().body.position_m.z);
        slackest = l.sim.tensions_n().iter().copied().fold(slackest, f64::min);
        for &i in offboard {
            let s = l.sim.autopilot(i).status();
            if s.mode != Px4Mode::Offboard || !s.armed {
                out_of_offboard.get_or_insert((i, s.mode, l.sim.time_s()));
            }
        }
        true
    });
    assert_eq!(out_of_offboard, None, "a held vehicle left OFFBOARD");
    assert!(lowest > min_z_m, "payload down to {lowest} m while holding");
    assert!(
        slackest > 0.1,
        "a cable went slack ({slackest} N) while holding"
    );
    assert_eq!(ls.station.mission_phase(), Some(Holding));
    lowest
}

#[test]
fn an_abort_while_lifting_sets_the_payload_down_then_lands_and_disarms() {
    let (mut ls, _) = from_ground("abort-lift", "line");
    run_to(&mut ls, Lift, 60.0);
    // Part way up: the payload leaves the floor about a second into the lift.
    ls.run(2.0, |_| true);
    assert_eq!(ls.station.mission_phase(), Some(Lift));
    let lifted = ls.sim.payload().unwrap().body.position_m.z;
    println!(
        "aborted at {:.2} s, payload at {lifted:.3} m",
        ls.sim.time_s()
    );
    ls.station.abort_mission(ID).unwrap();
    ls.run(0.1, |_| true);
    assert_eq!(ls.station.mission_phase(), Some(SetDown));
    assert_ended(&mut ls, Aborted, aborted, flown(5, &[], Aborted));
}

/// A mission from the ground flying `example`, aborted once it has followed for 3 s and its
/// progress is `past_wp` waypoints or more, then held for 3 s (the payload hanging, every
/// vehicle in OFFBOARD on the gateway's setpoints).
fn aborted_while_following(name: &str, example: &str, past_wp: f64) -> (Lockstep, Arc<Plan>) {
    let (mut ls, plan) = from_ground(name, example);
    run_to(&mut ls, Following, 90.0);
    ls.run(3.0, |_| true);
    ls.run(60.0, |l| l.station.mission().unwrap().progress_s < past_wp);
    let progress_wp = ls.station.mission().unwrap().progress_s;
    assert!(progress_wp >= past_wp, "at {progress_wp} waypoints");
    ls.station.abort_mission(ID).unwrap();
    ls.run(0.1, |_| true);
    let m = ls.station.mission().unwrap();
    assert_eq!(m.phase, Holding);
    assert_eq!(m.hold_reason, Some(HoldReason::Aborted));
    assert!(ls.station.mission_active(), "a hold is not final");
    assert_held_tied(&mut ls, 3.0, &[0, 1, 2], 0.5);
    (ls, plan)
}

#[test]
fn an_abort_while_following_holds_then_the_operators_land_sets_down_and_lands() {
    let (mut ls, _) = aborted_while_following("abort-land", "line", 0.0);
    assert_eq!(ls.station.team_command(Land), Ok(ID.to_string()));
    let want = flown(7, &[Holding, Descend], Aborted);
    assert_ended(&mut ls, Aborted, aborted, want);
}

#[test]
fn an_abort_while_following_holds_then_the_operators_resume_completes_the_circle() {
    // Held well into the circle: the resume goes on from there ("the path following, from
    // the closest point"), and the progress never goes back to the start.
    let (mut ls, plan) = aborted_while_following("abort-resume", "circle", 3.0);
    let held_wp = ls.station.mission().unwrap().progress_s;
    assert_eq!(ls.station.team_command(Resume), Ok(ID.to_string()));
    let mut least_wp = f64::INFINITY;
    ls.run(2.0, |l| {
        let m = l.station.mission().unwrap();
        if m.phase == Following {
            least_wp = least_wp.min(m.progress_s);
        }
        true
    });
    assert!(
        least_wp.is_finite(),
        "not following again 2 s after the resume"
    );
    println!("held at {held_wp:.2} waypoints, following again from {least_wp:.2}");
    assert!(
        least_wp >= held_wp - 0.05,
        "held at {held_wp} waypoints, resumed from {least_wp}"
    );
    let want = flown(7, &[Holding, Following, Descend], Completed);
    assert_ended(&mut ls, Completed, Option::is_none, want);
    // The whole circle: set down at its last waypoint.
    let last = plan.waypoints.last().unwrap().pose.to_pose().position_m;
    let at = ls.sim.payload().unwrap().body.position_m;
    let error = ((at.x - last.x).powi(2) + (at.y - last.y).powi(2)).sqrt();
    println!("set down {error:.3} m from the last waypoint");
    assert!(error < 0.1, "set down {error} m from the last waypoint");
}

#[test]
fn an_uplink_cut_while_following_holds_the_team_tied_until_the_operator_lands_it() {
    let (mut ls, _) = from_ground("uplink", "line");
    run_to(&mut ls, Following, 90.0);
    ls.run(3.0, |_| true);
    // Vehicle 2 stops hearing the ground station (setpoints and vision alike): it leaves
    // OFFBOARD for its offboard-loss action after COM_OF_LOSS_T (1 s), and its heartbeat says
    // so. Its estimator dead-reckons without vision for EKF2_NOAID_TOUT (5 s), then PX4 lands
    // it: the uplink comes back before that.
    let cut = ls.sim.time_s();
    ls.sim.set_uplink_cut(1, true);
    ls.run(3.0, |l| l.station.mission_phase() == Some(Following));
    let m = ls.station.mission().unwrap();
    assert_eq!(m.phase, Holding, "not the final failsafe: {m:#?}");
    assert!(left_offboard(&m.hold_reason, 1), "{:?}", m.hold_reason);
    let held_at = ls.sim.time_s();
    println!("holding {:.2} s after the cut", held_at - cut);
    assert!(
        held_at - cut >= 1.0,
        "held {} s after the cut",
        held_at - cut
    );
    assert!(ls.station.all_connected(), "the link never counts as lost");
    assert_ne!(ls.sim.autopilot(1).status().mode, Px4Mode::Offboard);
    // The other two are held in OFFBOARD by the gateway's setpoints, tied, the payload up.
    let lowest = assert_held_tied(&mut ls, 2.5, &[0, 2], 0.5);
    println!("payload at {lowest:.3} m or more while held");
    // The uplink back: still holding, no automatic resume, and vehicle 2 stays out of
    // OFFBOARD (the gateway streams it nothing that would pull its fallback back into it).
    ls.sim.set_uplink_cut(1, false);
    ls.run(2.0, |_| true);
    assert_eq!(ls.station.mission_phase(), Some(Holding));
    assert_ne!(ls.sim.autopilot(1).status().mode, Px4Mode::Offboard);
    assert_eq!(ls.station.team_command(Land), Ok(ID.to_string()));
    let want = flown(7, &[Holding, Descend], Failsafe);
    assert_ended(&mut ls, Failsafe, |r| left_offboard(r, 1), want);
}

#[test]
fn a_robot_unseen_while_following_holds_and_the_resume_waits_for_motion_capture() {
    let (mut ls, _) = from_ground("mocap", "line");
    run_to(&mut ls, Following, 90.0);
    ls.run(3.0, |_| true);
    let lab = ls.station.config().clone();
    // Robot 2 out of the cameras' sight: the gateway neither measures it nor forwards its
    // vision, so it is held on its last measured pose.
    ls.mocap_hidden = vec![lab.network.vehicles[1].system_id];
    ls.run(1.0, |l| l.station.mission_phase() == Some(Following));
    let m = ls.station.mission().unwrap();
    assert_eq!(m.phase, Holding, "{m:#?}");
    let lost = FailsafeReason::MotionCaptureLost {
        bodies: vec![Body::Robot(1)],
    };
    assert_eq!(m.hold_reason, Some(HoldReason::Failsafe(lost.clone())));
    ls.run(0.2, |_| true);
    for command in [Resume, Land] {
        let refused = TeamError::CannotFly {
            mission: ID.into(),
            command,
            reason: lost.clone(),
        };
        assert_eq!(ls.station.team_command(command), Err(refused));
    }
    ls.run(0.5, |_| true);
    // Back in sight: still holding until the operator resumes.
    ls.mocap_hidden.clear();
    assert_held_tied(&mut ls, 2.0, &[0, 1, 2], 0.5);
    assert_eq!(ls.station.team_command(Resume), Ok(ID.to_string()));
    let want = flown(7, &[Holding, Following, Descend], Completed);
    assert_ended(&mut ls, Completed, Option::is_none, want);
}
