//! The ground station flying the simulator in lockstep on the virtual clock, over real MAVLink
//! bytes: the paper's circle end to end with the lab's realism (noise, latency, the 20 Hz
//! link, gusts), the team failsafe when a vehicle's link is cut, command outcomes and the
//! mission's tlog.
//!
//! Bounds (the paper's Table 1 is robot 0.10 m, CoM 0.08 m, 4 deg RMS): the circle must fly
//! with robot RMS < 0.05 m, CoM RMS < 0.04 m, orientation RMS < 3 deg and a positive cone
//! margin at every control step. Measured with `config/sim-lab.toml`: 0.014 m, 0.018 m, 2.0 deg.

#[path = "common/lockstep.rs"]
mod lockstep;

use lockstep::{Lockstep, LockstepChecks, lab_sim, plan_example, start_of};
use skyhook::config::Config;
use skyhook::gateway::commands::{CommandOutcome, CommandRequest};
use skyhook::gateway::mission::MissionPhase;
use skyhook::gateway::outcome::{FailsafeReason, HoldReason};
use skyhook::link::common::{MavCmd, MavMessage};
use skyhook::link::px4::Px4Mode;
use skyhook::link::tlog::read_tlog_file;
use skyhook::planning::Metric;

fn tlog_dir(name: &str) -> String {
    let d = std::env::temp_dir().join(format!("skyhook-{name}-{}", std::process::id()));
    d.display().to_string()
}

#[test]
fn flies_the_circle_end_to_end_with_the_labs_realism() {
    let lab = Config::default();
    let plan = plan_example(&lab, "circle", Metric::Distance);
    let dir = tlog_dir("circle");
    let mut ls =
        Lockstep::new(lab, lab_sim(), start_of(&plan), &dir).expect("the lockstep loop starts");
    ls.connect(5.0).expect("the links come up");
    ls.station
        .start_mission("circle-1".into(), plan.clone())
        .unwrap();
    // The cone margin the executor measured at each control step (it publishes one per step).
    let mut margins = Vec::new();
    let mut last_t = -1.0;
    ls.run(400.0, |l| {
        let t = l.station.telemetry();
        if let (Some(m), Some(mission)) = (t.payload.cone_margin, &t.mission)
            && mission.phase == MissionPhase::Following
            && t.time_s - last_t >= 0.05 - 1e-9
        {
            margins.push(m);
            last_t = t.time_s;
        }
        l.station.mission_active()
    });
    let m = ls.station.mission().unwrap();
    for e in &m.events {
        println!("{:8.3} {}", e.t_s, e.event);
    }
    println!("{:#?}", m.metrics);
    assert_eq!(m.phase, MissionPhase::Completed, "{:?}", m.hold_reason);
    assert!(
        (m.progress_s - 32.0).abs() < 1e-6,
        "progress {}",
        m.progress_s
    );
    let mm = &m.metrics;
    assert!(
        margins.len() > 2000,
        "{} control steps sampled",
        margins.len()
    );
    let min_margin = margins.iter().copied().fold(f64::INFINITY, f64::min);
    assert!(min_margin > 0.0, "cone margin {min_margin}");
    assert!(mm.min_cone_margin.unwrap() > 0.0);
    assert!(mm.robot_rms_m < 0.05, "robot RMS {}", mm.robot_rms_m);
    assert!(
        mm.payload_com_rms_m < 0.04,
        "CoM RMS {}",
        mm.payload_com_rms_m
    );
    assert!(
        mm.payload_orientation_rms_deg < 3.0,
        "orientation RMS {}",
        mm.payload_orientation_rms_deg
    );
    assert!(mm.max_tension_n < ls.station.config().limits.max_tension_n * 1.2);
    for hz in &mm.setpoint_hz {
        assert!((hz - 20.0).abs() < 0.5, "setpoint rate {hz}");
    }
    // The vehicles hold at the end.
    for i in 0..3 {
        assert_eq!(
            ls.sim.autopilot(i).status().mode,
            Px4Mode::Hold,
            "vehicle {i}"
        );
    }

    // The tlog parses frame by frame, every timestamp and checksum valid, and holds both
    // directions of traffic.
    let path = m.tlog.expect("a tlog");
    let records = read_tlog_file(&path, 0).expect("the tlog parses");
    assert!(records.len() > 10_000, "{} records", records.len());
    let station_id = u32::from(ls.station.config().network.gcs_system_id);
    let sent_setpoints = records
        .iter()
        .filter(|r| {
            matches!(r.message, MavMessage::SET_ATTITUDE_TARGET(_)) && r.system_id == station_id
        })
        .count();
    let heard_heartbeats = records
        .iter()
        .filter(|r| matches!(r.message, MavMessage::HEARTBEAT(_)) && r.system_id != station_id)
        .count();
    let mocap = records.iter().filter(|r| r.system_id == 250).count();
    assert!(
        sent_setpoints > 3 * 2000,
        "{sent_setpoints} setpoints logged"
    );
    assert!(
        heard_heartbeats > 3 * 100,
        "{heard_heartbeats} vehicle heartbeats logged"
    );
    assert!(
        mocap > 4 * 100 * 100,
        "{mocap} motion-capture frames logged"
    );
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn a_cut_link_makes_the_whole_team_hold_and_the_payload_stays_up() {
    let lab = Config::default();
    let plan = plan_example(&lab, "circle", Metric::Distance);
    let dir = tlog_dir("cut");
    let mut ls =
        Lockstep::new(lab, lab_sim(), start_of(&plan), &dir).expect("the lockstep loop starts");
    ls.connect(5.0).expect("the links come up");
    ls.station.start_mission("cut-1".into(), plan).unwrap();
    // Fly 20 s, then cut vehicle 2's link (both directions).
    ls.run(20.0, |_| true);
    assert_eq!(ls.station.mission_phase(), Some(MissionPhase::Following));
    let cut_at = ls.sim.time_s();
    ls.sim.set_link_cut(1, true);
    // Until the failsafe fires.
    ls.run(10.0, |l| {
        l.station.mission_phase() == Some(MissionPhase::Following)
    });
    let m = ls.station.mission().unwrap();
    assert_eq!(m.phase, MissionPhase::Failsafe);
    assert_eq!(
        m.hold_reason,
        Some(HoldReason::Failsafe(FailsafeReason::VehicleLost {
            vehicle: 1
        }))
    );
    let detected_at = ls.sim.time_s();
    let timeout = ls.station.config().network.heartbeat_timeout_s;
    assert!(
        detected_at - cut_at <= timeout + 1.1,
        "detected {} s after the cut",
        detected_at - cut_at
    );
    // Within 0.5 s of detection every vehicle holds: the two reachable ones on command, the cut
    // one by its own offboard-loss failsafe (COM_OF_LOSS_T after its last setpoint).
    ls.run(0.5, |_| true);
    for i in 0..3 {
        let st = ls.sim.autopilot(i).status();
        assert_eq!(
            st.mode,
            Px4Mode::Hold,
            "vehicle {} is in {:?}",
            i + 1,
            st.mode
        );
    }
    // The payload stays up and the team stays put for the next 10 s.
    ls.assert_team_stays_put(10.0, 0.8);
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn denied_and_unanswered_commands_are_reported_after_their_retries() {
    let lab = Config::default();
    let plan = plan_example(&lab, "circle", Metric::Distance);
    let dir = tlog_dir("cmd");
    let mut ls =
        Lockstep::new(lab, lab_sim(), start_of(&plan), &dir).expect("the lockstep loop starts");
    ls.connect(5.0).expect("the links come up");
    // OFFBOARD without a setpoint stream: PX4 refuses it.
    let offboard = CommandRequest::set_mode(Px4Mode::Offboard, 1, 1);
    ls.station.command(0, offboard).unwrap();
    // Arming a vehicle whose link is cut: never answered.
    ls.sim.set_link_cut(2, true);
    let arm = CommandRequest::arm(3, 1);
    ls.station.command(2, arm).unwrap();
    let mut outcomes = Vec::new();
    ls.run(5.0, |l| {
        outcomes.extend(l.station.take_command_outcomes());
        outcomes.len() < 2
    });
    let net = &ls.station.config().network;
    let denied = outcomes
        .iter()
        .find(|f| f.request.command == MavCmd::MAV_CMD_DO_SET_MODE)
        .expect("the mode change was answered");
    assert!(
        matches!(denied.outcome, CommandOutcome::Denied { .. }),
        "{:?}",
        denied.outcome
    );
    let timed_out = outcomes
        .iter()
        .find(|f| f.request.command == MavCmd::MAV_CMD_COMPONENT_ARM_DISARM)
        .expect("the arm command ended");
    assert_eq!(
        timed_out.outcome,
        CommandOutcome::TimedOut {
            attempts: net.command_retries + 1
        }
    );
    let expected = net.command_timeout_s * f64::from(net.command_retries + 1);
    assert!(
        (timed_out.at_s - expected).abs() < 0.1,
        "gave up at {} s",
        timed_out.at_s
    );
    std::fs::remove_dir_all(&dir).ok();
}

/// Flies `traj` in lockstep and returns the completed mission's time following the plan (s).
fn follow_time_s(traj: &skyhook::planning::Trajectory, name: &str) -> f64 {
    let lab = Config::default();
    let options = skyhook::planning::PlanOptions::from_config(&lab.planner, Metric::Distance);
    let plan = std::sync::Arc::new(skyhook::planning::plan(&lab, traj, &options).unwrap());
    let dir = tlog_dir(name);
    let mut ls =
        Lockstep::new(lab, lab_sim(), start_of(&plan), &dir).expect("the lockstep loop starts");
    ls.connect(5.0).expect("the links come up");
    ls.station.start_mission(name.into(), plan).unwrap();
    ls.run(200.0, |l| l.station.mission_active());
    let m = ls.station.mission().unwrap();
    assert_eq!(m.phase, MissionPhase::Completed, "{:?}", m.hold_reason);
    assert!(m.metrics.robot_rms_m < 0.05, "{}", m.metrics.robot_rms_m);
    std::fs::remove_dir_all(&dir).ok();
    m.metrics.duration_s
}

#[test]
fn a_timed_trajectory_is_flown_at_its_timing() {
    // `line` (11 waypoints, 0.2 m apart) untimed goes at control.path_speed_wp_s = 0.25 wp/s
    // (40 s of path); with a time every 1.5 s it asks for 15 s. Both add the approach to the
    // last waypoint (the law lags its goal). Measured: 44.0 s and 20.7 s.
    let untimed = skyhook::planning::Trajectory::example("line").unwrap();
    let mut timed = untimed.clone();
    for (k, w) in timed.waypoints.iter_mut().enumerate() {
        w.time_s = Some(1.5 * k as f64);
    }
    let slow = follow_time_s(&untimed, "untimed");
    let fast = follow_time_s(&timed, "timed");
    println!("untimed {slow:.1} s, timed {fast:.1} s");
    assert!(fast >= 15.0, "faster ({fast} s) than the trajectory asks");
    assert!(slow - fast > 20.0, "untimed {slow} s, timed {fast} s");
}
