//! One motion-capture body out of the cameras' sight mid-flight, in lockstep with the lab's
//! realism (the real ground station and simulator on the virtual clock). The policy, by how
//! long the body is missing against `mocap.timeout_s` (0.25 s):
//! - shorter (0.1 s): coast. The executor flies on the body's last sample and the velocity
//!   estimate; the mission completes with its errors as without the dropout.
//! - longer (0.3 s, 1 s): hold. After `mocap.timeout_s` without the body the team failsafe
//!   names it and every vehicle holds on its own estimator; the team stays held when the body
//!   comes back (no automatic resume: the operator decides). Setting the payload down instead
//!   comes with the ground-to-ground executor.
//!
//! The vehicles here estimate their position from the simulator's own motion capture
//! (`--vision self`). With the ground station forwarding vision (PX4's way indoors), a robot
//! unseen for longer than EKF2's 0.4 s vision timeout also loses its own local position, and
//! PX4's HOLD falls back to its failsafe chain: the hold above is then only as good as the
//! other vehicles' and the payload's tie to it.

#[path = "common/lockstep.rs"]
mod lockstep;

use lockstep::{Lockstep, LockstepChecks, assert_all_in_mode, following_line, lab_sim};
use skyhook::gateway::mission::{MissionMetrics, MissionPhase};
use skyhook::gateway::mocap::Body;
use skyhook::gateway::outcome::{EventKind, FailsafeReason, HoldReason};
use skyhook::link::px4::Px4Mode;

/// The line flown from its start with the lab's realism, following for 3 s.
fn following(name: &str) -> Lockstep {
    let mut ls = following_line(&format!("mocap-{name}"), lab_sim());
    ls.run(3.0, |_| true);
    assert_eq!(ls.station.mission_phase(), Some(MissionPhase::Following));
    ls
}

/// Hides `body` from the cameras for `seconds`, and checks that the station went without it
/// (its newest sample is as old as the dropout, less one capture period).
fn hide(ls: &mut Lockstep, body: Body, seconds: f64) {
    let lab = ls.station.config().clone();
    ls.mocap_hidden = vec![match body {
        Body::Robot(i) => lab.network.vehicles[i].system_id,
        Body::Payload => lab.mocap.payload_component_id,
    }];
    ls.run(seconds, |_| true);
    ls.mocap_hidden.clear();
    let unseen = seconds - 1.0 / lab.mocap.rate_hz - 1e-6;
    let stale = ls.station.mocap().stale_bodies(ls.sim.time_s(), unseen);
    assert_eq!(stale, vec![body], "after hiding {body} for {seconds} s");
}

/// Flies on to the end of the mission (at most 120 s) and returns its metrics.
fn finish(ls: &mut Lockstep) -> MissionMetrics {
    ls.run(120.0, |l| {
        l.station
            .mission_phase()
            .is_some_and(|p| p == MissionPhase::Following)
    });
    let m = ls.station.mission().unwrap();
    assert_eq!(m.phase, MissionPhase::Completed, "{:?}", m.hold_reason);
    m.metrics
}

#[test]
fn a_body_missing_for_a_tenth_of_a_second_is_coasted_through() {
    let baseline = finish(&mut following("coast-none"));
    for (name, body) in [
        ("coast-robot", Body::Robot(1)),
        ("coast-payload", Body::Payload),
    ] {
        let mut ls = following(name);
        hide(&mut ls, body, 0.1);
        assert_eq!(ls.station.mission_phase(), Some(MissionPhase::Following));
        let m = finish(&mut ls);
        println!(
            "{name}: robot {:.6} m, payload {:.6} m (without the dropout {:.6} m, {:.6} m)",
            m.robot_rms_m, m.payload_com_rms_m, baseline.robot_rms_m, baseline.payload_com_rms_m
        );
        for (what, got, want) in [
            ("robot", m.robot_rms_m, baseline.robot_rms_m),
            ("payload", m.payload_com_rms_m, baseline.payload_com_rms_m),
        ] {
            assert!(
                got <= 1.1 * want + 1e-3,
                "{name}: {what} RMS {got} m against {want} m without the dropout"
            );
        }
    }
}

/// Hides robot 2 for `seconds` and checks the failsafe names it at the timeout and the team
/// holds, also once the body is back.
fn holds_after(name: &str, seconds: f64) {
    let mut ls = following(name);
    let cut = ls.sim.time_s();
    hide(&mut ls, Body::Robot(1), seconds);
    ls.run(1.0, |l| {
        l.station.mission_phase() == Some(MissionPhase::Following)
    });
    let m = ls.station.mission().unwrap();
    assert_eq!(m.phase, MissionPhase::Failsafe, "{m:#?}");
    assert_eq!(
        m.hold_reason,
        Some(HoldReason::Failsafe(FailsafeReason::MotionCaptureLost {
            bodies: vec![Body::Robot(1)]
        }))
    );
    let lab = ls.station.config().clone();
    let failsafe_at = m
        .events
        .iter()
        .find(|e| {
            matches!(
                e.event,
                EventKind::PhaseChanged {
                    to: MissionPhase::Failsafe,
                    ..
                }
            )
        })
        .unwrap()
        .t_s;
    // The body's last sample is at most one capture period (plus its latency) old at the cut.
    let waited = failsafe_at - cut;
    let (timeout, period) = (lab.mocap.timeout_s, 1.0 / lab.mocap.rate_hz);
    assert!(
        waited >= timeout - period - 0.02 && waited <= timeout + 2.0 / lab.control.rate_hz,
        "failsafe {waited} s after robot 2 went missing (mocap.timeout_s {timeout} s)"
    );
    // Every vehicle holds, and stays held with the body back in sight.
    assert_all_in_mode(&mut ls, Px4Mode::Hold, 1.0);
    ls.assert_team_stays_put(3.0, 0.5);
    assert_eq!(ls.station.mission_phase(), Some(MissionPhase::Failsafe));
}

#[test]
fn a_body_missing_past_the_timeout_holds_the_team() {
    holds_after("hold-0.3", 0.3);
}

#[test]
fn a_body_missing_for_a_second_holds_the_team_and_it_stays_held() {
    holds_after("hold-1", 1.0);
}
