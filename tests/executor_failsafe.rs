//! Every team failsafe of the mission executor, reached in lockstep (the real ground station and
//! the real simulator on the virtual clock, over in-memory MAVLink) and induced from outside the
//! executor: a failsafe threshold in the config, a short radio dropout, the motion-capture
//! network unplugged, a vehicle whose heartbeat is too slow. Each test checks the reason, when
//! the failsafe fired against its persistence or timeout, and that the whole team holds.

#[path = "common/lockstep.rs"]
mod lockstep;

use firmware_sim::SimConfig;
use lockstep::{Lockstep, LockstepChecks, assert_all_in_mode, plan_example, start_of};
use skyhook::config::Config;
use skyhook::gateway::mission::{MissionPhase, MissionStatus};
use skyhook::gateway::outcome::{EventKind, FailsafeReason, HoldReason};
use skyhook::link::px4::Px4Mode;
use skyhook::planning::Metric;

/// Longest wait from a fault to its failsafe beyond the fault's own time: one control step of
/// the 20 Hz executor plus one step of rounding (s).
fn control_slack_s(lab: &Config) -> f64 {
    2.0 / lab.control.rate_hz + 1e-6
}

/// The one place that reads a failsafe reason: the mission is in `Failsafe` and its typed
/// reason matches `want`.
fn assert_reason(m: &MissionStatus, want: impl Fn(&FailsafeReason) -> bool) {
    assert_eq!(m.phase, MissionPhase::Failsafe, "{m:#?}");
    match &m.hold_reason {
        Some(HoldReason::Failsafe(r)) => assert!(want(r), "unexpected reason {r:?}"),
        other => panic!("not a failsafe reason: {other:?}"),
    }
}

/// When the mission entered `phase` (s on the gateway clock).
fn entered(m: &MissionStatus, phase: MissionPhase) -> f64 {
    m.events
        .iter()
        .find(|e| matches!(&e.event, EventKind::PhaseChanged { to, .. } if *to == phase))
        .unwrap_or_else(|| panic!("never entered {phase:?}: {:#?}", m.events))
        .t_s
}

/// A mission flying the `line` example from its start, on the ideal simulator modified by
/// `sim`, with the ground station's config modified by `lab`.
fn flight(name: &str, lab: impl FnOnce(&mut Config), sim: impl FnOnce(&mut SimConfig)) -> Lockstep {
    let mut config = Config::default();
    lab(&mut config);
    let mut sim_cfg = SimConfig::default();
    sim(&mut sim_cfg);
    let plan = plan_example(&config, "line", Metric::Distance);
    let dir = std::env::temp_dir().join(format!("skyhook-fs-{name}-{}", std::process::id()));
    let mut ls = Lockstep::new(config, sim_cfg, start_of(&plan), &dir.display().to_string())
        .expect("the lockstep loop starts");
    ls.connect(5.0).expect("the links come up");
    ls.station.start_mission(name.into(), plan).unwrap();
    ls
}

/// Runs until the mission leaves `phase` (at most `seconds`).
fn run_while(ls: &mut Lockstep, phase: MissionPhase, seconds: f64) {
    ls.run(seconds, |l| l.station.mission_phase() == Some(phase));
}

/// Runs through `phases` in turn (at most 5 s each).
fn run_through(ls: &mut Lockstep, phases: &[MissionPhase]) {
    for &phase in phases {
        run_while(ls, phase, 5.0);
    }
}

/// The phases before following.
const TO_FOLLOWING: [MissionPhase; 3] = [
    MissionPhase::Preflight,
    MissionPhase::Streaming,
    MissionPhase::EnteringOffboard,
];

/// After a failsafe: within `within_s` every vehicle is in HOLD, and the team then stays put
/// (each vehicle within 0.15 m over 3 s) with the payload up.
fn assert_team_holds(ls: &mut Lockstep, within_s: f64) {
    assert_all_in_mode(ls, Px4Mode::Hold, within_s);
    ls.assert_team_stays_put(3.0, 0.5);
    assert_eq!(ls.station.mission_phase(), Some(MissionPhase::Failsafe));
}

#[test]
fn a_cone_margin_below_the_failsafe_threshold_holds_the_team_after_its_persistence() {
    // The threshold is set above any cone margin the flight keeps (the measured margins stay
    // below 1 here), so the alarm is on from the first control step of following. This holds
    // whether the executor judges the margin at the measured payload pose or at the equilibrium
    // of the measured robot positions (issue 12): both stay well below 1.
    let threshold = 1.0;
    let persistence = 0.6;
    let mut ls = flight(
        "cone",
        |c| {
            c.failsafe.min_cone_margin = threshold;
            c.failsafe.persistence_s = persistence;
        },
        |_| {},
    );
    run_through(&mut ls, &TO_FOLLOWING);
    let mut shown = Vec::new();
    ls.run(5.0, |l| {
        shown.extend(l.station.telemetry().payload.cone_margin);
        l.station.mission_phase() == Some(MissionPhase::Following)
    });
    let m = ls.station.mission().unwrap();
    assert_reason(&m, |r| matches!(r, FailsafeReason::ConeMargin { .. }));
    let (following, failsafe) = (
        entered(&m, MissionPhase::Following),
        entered(&m, MissionPhase::Failsafe),
    );
    let waited = failsafe - following;
    let slack = control_slack_s(ls.station.config());
    assert!(
        waited >= persistence && waited <= persistence + slack,
        "failsafe {waited} s after following began (persistence {persistence} s)"
    );
    let largest = shown.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    assert!(largest < threshold && largest > 0.0, "shown {largest}");
    assert_team_holds(&mut ls, 1.0);
}

#[test]
fn an_estimated_tension_above_the_failsafe_limit_holds_the_team_after_its_persistence() {
    // failsafe.tension_factor 0.3 puts the limit (0.59 N) below what every cable carries in
    // hover (a third of the payload's 2.45 N weight at least on the most loaded one).
    let persistence = 0.4;
    let mut ls = flight(
        "tension",
        |c| {
            c.failsafe.tension_factor = 0.3;
            c.failsafe.persistence_s = persistence;
        },
        |_| {},
    );
    run_through(&mut ls, &TO_FOLLOWING);
    run_while(&mut ls, MissionPhase::Following, 5.0);
    let m = ls.station.mission().unwrap();
    assert_reason(&m, |r| matches!(r, FailsafeReason::Tension { .. }));
    let waited = entered(&m, MissionPhase::Failsafe) - entered(&m, MissionPhase::Following);
    let slack = control_slack_s(ls.station.config());
    assert!(
        waited >= persistence && waited <= persistence + slack,
        "failsafe {waited} s after following began (persistence {persistence} s)"
    );
    assert_team_holds(&mut ls, 1.0);
}

/// Flies `seconds` of following (the mission must still be following then).
fn follow_for(ls: &mut Lockstep, seconds: f64) {
    run_through(ls, &TO_FOLLOWING);
    ls.run(seconds, |_| true);
    assert_eq!(ls.station.mission_phase(), Some(MissionPhase::Following));
}

#[test]
fn motion_capture_going_stale_holds_the_team_after_its_timeout() {
    let mut ls = flight("mocap", |_| {}, |_| {});
    follow_for(&mut ls, 3.0);
    // The motion-capture network is unplugged.
    let cut = ls.sim.time_s();
    ls.mocap_cut = true;
    run_while(&mut ls, MissionPhase::Following, 3.0);
    let m = ls.station.mission().unwrap();
    assert_reason(&m, |r| {
        matches!(r, FailsafeReason::MotionCaptureLost { .. })
    });
    let lab = ls.station.config().clone();
    // The last sample before the cut is at most one capture period old.
    let waited = entered(&m, MissionPhase::Failsafe) - cut;
    let (timeout, period) = (lab.mocap.timeout_s, 1.0 / lab.mocap.rate_hz);
    assert!(
        waited >= timeout - period && waited <= timeout + control_slack_s(&lab),
        "failsafe {waited} s after the cut (mocap.timeout_s {timeout})"
    );
    // The vehicles still hear the ground station: they hold on its command.
    assert_team_holds(&mut ls, 0.5);
}

#[test]
fn a_vehicle_leaving_offboard_holds_the_team_at_its_next_heartbeat() {
    let mut ls = flight("left", |_| {}, |_| {});
    follow_for(&mut ls, 3.0);
    // Vehicle 2 stops hearing the ground station (an asymmetric radio fault: its own frames
    // still arrive). After COM_OF_LOSS_T (1 s) without setpoints PX4 leaves OFFBOARD for HOLD;
    // its heartbeats keep coming, so the link never counts as lost. The ground station must
    // notice the mode, not the link. (A fault in both directions would not do: PX4's mode
    // fallback clears with the signal, so the vehicle is back in OFFBOARD before a heartbeat
    // in HOLD could be heard.)
    let cut = ls.sim.time_s();
    ls.sim.set_uplink_cut(1, true);
    let mut left_at = None;
    ls.run(2.0, |l| {
        if left_at.is_none() && l.sim.autopilot(1).status().mode != Px4Mode::Offboard {
            left_at = Some(l.sim.time_s());
        }
        left_at.is_none()
    });
    let left_at = left_at.expect("vehicle 2 left OFFBOARD without the ground station");
    assert_eq!(ls.sim.autopilot(1).status().mode, Px4Mode::Hold);
    assert!(
        left_at - cut >= 1.0,
        "left OFFBOARD {} s after the cut",
        left_at - cut
    );
    assert_eq!(ls.station.mission_phase(), Some(MissionPhase::Following));
    run_while(&mut ls, MissionPhase::Following, 3.0);
    let m = ls.station.mission().unwrap();
    assert_reason(&m, |r| {
        matches!(r, FailsafeReason::LeftOffboard { vehicle: 1, .. })
    });
    // No persistence: the first heartbeat after the change (1 Hz) carries the mode.
    let lab = ls.station.config().clone();
    let waited = entered(&m, MissionPhase::Failsafe) - left_at;
    assert!(
        waited <= 1.0 + control_slack_s(&lab),
        "failsafe {waited} s after vehicle 2 left OFFBOARD"
    );
    assert!(ls.station.all_connected(), "the link was never lost");
    // The uplink back while the HOLD command is still retried: vehicle 2 must stay in HOLD
    // (the command makes HOLD its own intention) rather than return to OFFBOARD.
    ls.sim.set_uplink_cut(1, false);
    assert_team_holds(&mut ls, 1.0);
}

#[test]
fn a_vehicle_not_in_offboard_in_time_holds_the_team_at_the_timeout() {
    // Vehicle 3's radio drops out just before OFFBOARD is requested, for 2.5 s: longer than
    // the command's retries (network.command_timeout_s 0.5 s x 4 attempts), shorter than
    // network.heartbeat_timeout_s (3 s). It never hears the request; the other two switch.
    // With mission.offboard_timeout_s = 1 s the timeout is the first thing to notice.
    let timeout = 1.0;
    let mut ls = flight(
        "timeout",
        |c| c.mission.offboard_timeout_s = timeout,
        |_| {},
    );
    run_while(&mut ls, MissionPhase::Preflight, 5.0);
    let lab = ls.station.config().clone();
    let streaming = entered(&ls.station.mission().unwrap(), MissionPhase::Streaming);
    let request_due = streaming + lab.mission.stream_before_offboard_s;
    ls.run(5.0, |l| l.sim.time_s() < request_due - 0.1);
    let cut = ls.sim.time_s();
    ls.sim.set_link_cut(2, true);
    run_while(&mut ls, MissionPhase::Streaming, 1.0);
    run_while(&mut ls, MissionPhase::EnteringOffboard, 2.0);
    let m = ls.station.mission().unwrap();
    assert_reason(
        &m,
        |r| matches!(r, FailsafeReason::OffboardTimeout { vehicles } if vehicles == &[2]),
    );
    let waited = entered(&m, MissionPhase::Failsafe) - entered(&m, MissionPhase::EnteringOffboard);
    assert!(
        waited > timeout && waited <= timeout + control_slack_s(&lab),
        "failsafe {waited} s after OFFBOARD was requested (timeout {timeout} s)"
    );
    assert_eq!(ls.sim.autopilot(2).status().mode, Px4Mode::Hold);
    for i in 0..2 {
        assert_eq!(
            ls.sim.autopilot(i).status().mode,
            Px4Mode::Offboard,
            "vehicle {}",
            i + 1
        );
    }
    // The link comes back before it counts as lost; the two in OFFBOARD hold on command.
    ls.run(cut + 2.5 - ls.sim.time_s(), |_| true);
    ls.sim.set_link_cut(2, false);
    assert!(ls.station.all_connected(), "the link was never lost");
    assert_team_holds(&mut ls, 1.0);
}
