//! A lab's start, from the ground: `--scenario ground` as PX4 would have it. Vehicles disarmed
//! in HOLD on the floor, the payload on the floor, no position until VISION ODOMETRY arrives
//! on each vehicle's link, no global position until SET_GPS_GLOBAL_ORIGIN, PX4's arming checks,
//! land detector, auto-disarm, thrust curve and parameters. Real MAVLink bytes in memory, on
//! the simulator's virtual clock.

#[macro_use]
mod common;

use common::{Gs, ground, ground_with, mode_params};
use firmware_sim::SimConfig;
use firmware_sim::autopilot::NavState;
use skyhook_core::config::GRAVITY_M_S2;
use skyhook_core::frames::q_ned_frd;
use skyhook_core::link::MavMessage;
use skyhook_core::link::common::{
    self as mav, AttitudeTargetTypemask, MavCmd, MavEstimatorType, MavLandedState, MavParamType,
    MavResult,
};
use skyhook_core::link::px4::Px4Mode;

const VISION: MavEstimatorType = MavEstimatorType::MAV_ESTIMATOR_TYPE_VISION;
const MOCAP: MavEstimatorType = MavEstimatorType::MAV_ESTIMATOR_TYPE_MOCAP;
const FORCE: f32 = 21196.0;

fn landed_state(gs: &Gs, i: usize) -> MavLandedState {
    sent!(gs, i, EXTENDED_SYS_STATE)
        .pop()
        .expect("EXTENDED_SYS_STATE")
        .landed_state
}

fn nav(gs: &Gs, i: usize) -> NavState {
    gs.sim.autopilot(i).status().nav_state
}

/// A level attitude setpoint at world yaw 0 and normalized thrust `thrust` for vehicle i.
fn thrust_setpoint(gs: &Gs, i: usize, thrust: f32) -> MavMessage {
    MavMessage::SET_ATTITUDE_TARGET(mav::SET_ATTITUDE_TARGET_DATA {
        q: q_ned_frd(&nalgebra::Rotation3::identity()),
        thrust,
        target_system: gs.sim.system_id(i),
        target_component: 1,
        type_mask: AttitudeTargetTypemask::ATTITUDE_TARGET_TYPEMASK_BODY_ROLL_RATE_IGNORE
            | AttitudeTargetTypemask::ATTITUDE_TARGET_TYPEMASK_BODY_PITCH_RATE_IGNORE
            | AttitudeTargetTypemask::ATTITUDE_TARGET_TYPEMASK_BODY_YAW_RATE_IGNORE,
        ..Default::default()
    })
}

#[test]
fn the_team_starts_disarmed_in_hold_on_the_floor_with_slack_cables_and_no_position() {
    let mut gs = ground();
    gs.idle(2.0);
    let floor = 0.0;
    let p = gs.sim.payload().unwrap();
    assert!(
        (p.body.position_m.z - floor).abs() < 0.002,
        "payload on the floor"
    );
    assert!(
        p.floor_force_n > 0.9 * 0.25 * GRAVITY_M_S2,
        "the floor carries it"
    );
    assert_eq!(gs.sim.tensions_n(), &[0.0, 0.0, 0.0], "cables slack");
    for i in 0..3 {
        let v = gs.sim.vehicle(i);
        assert!(v.body.position_m.z.abs() < 0.005 && v.floor_force_n > 0.0);
        assert!(!v.motors_on);
        let st = gs.sim.autopilot(i).status();
        assert!(!st.armed && st.landed);
        assert_eq!(st.mode, Px4Mode::Hold);
        assert!(!st.local_position_valid && !st.global_position_valid);
        assert_eq!(
            landed_state(&gs, i),
            MavLandedState::MAV_LANDED_STATE_ON_GROUND
        );
        let hb = gs.last_heartbeat(i).unwrap();
        assert_eq!(hb.custom_mode, Px4Mode::Hold.custom_mode());
        assert_eq!(hb.system_status, mav::MavState::MAV_STATE_STANDBY);
        // No position, no home, no origin: PX4 sends none of these.
        assert!(sent!(gs, i, LOCAL_POSITION_NED).is_empty());
        assert!(sent!(gs, i, GLOBAL_POSITION_INT).is_empty());
        assert!(sent!(gs, i, HOME_POSITION).is_empty());
        assert!(sent!(gs, i, ODOMETRY).is_empty());
        assert!(!sent!(gs, i, ATTITUDE).is_empty());
        let est = sent!(gs, i, ESTIMATOR_STATUS).pop().unwrap();
        assert!(
            !est.flags
                .contains(mav::EstimatorStatusFlags::ESTIMATOR_POS_HORIZ_REL)
        );
    }
    assert_eq!(
        gs.request_message(0, 242),
        Some(MavResult::MAV_RESULT_DENIED),
        "no home to send yet"
    );
}

#[test]
fn given_an_origin_hold_refuses_to_arm_without_vision_and_with_mocap_odometry_only() {
    let mut gs = ground();
    for i in 0..3 {
        gs.send_origin(i);
    }
    gs.idle(0.5);
    // No odometry at all, forced or not: TEMPORARILY_REJECTED with PX4's reason.
    for magic in [0.0, FORCE] {
        gs.clear();
        assert_eq!(
            gs.arm(0, magic),
            Some(MavResult::MAV_RESULT_TEMPORARILY_REJECTED)
        );
        assert_eq!(
            gs.statustexts(0),
            vec![
                "Preflight Fail: No valid local position estimate".to_string(),
                "Arming denied: Resolve system health failures first".to_string(),
            ]
        );
    }
    // A second of 50 Hz MOCAP-typed odometry: PX4 publishes it as mocap odometry, which EKF2
    // does not fuse.
    gs.stream_odometry(1.0, 50.0, MOCAP);
    assert_eq!(
        gs.arm(0, 0.0),
        Some(MavResult::MAV_RESULT_TEMPORARILY_REJECTED)
    );
    let stats = gs.sim.autopilot(0).vision_stats();
    assert!(
        stats.mocap_ignored >= 49 && stats.received == 0,
        "{stats:?}"
    );
    assert!(!gs.sim.autopilot(0).status().local_position_valid);
    // A second of 50 Hz VISION odometry: armed.
    gs.stream_odometry(1.0, 50.0, VISION);
    for i in 0..3 {
        let st = gs.sim.autopilot(i).status();
        assert!(st.local_position_valid && st.global_position_valid);
        gs.clear();
        assert_eq!(
            gs.arm(i, 0.0),
            Some(MavResult::MAV_RESULT_ACCEPTED),
            "vehicle {i}"
        );
        gs.assert_said(i, "Armed by external command");
    }
}

#[test]
fn without_an_origin_hold_has_no_global_position_and_refuses_to_arm() {
    let mut gs = ground();
    gs.stream_odometry(1.0, 50.0, VISION);
    assert!(gs.sim.autopilot(0).status().local_position_valid);
    gs.clear();
    assert_eq!(
        gs.arm(0, FORCE),
        Some(MavResult::MAV_RESULT_TEMPORARILY_REJECTED)
    );
    gs.assert_said(0, "Preflight Fail: No valid global position estimate");
    assert!(sent!(gs, 0, GLOBAL_POSITION_INT).is_empty());
    assert!(!sent!(gs, 0, LOCAL_POSITION_NED).is_empty());
    // The origin: GPS_GLOBAL_ORIGIN echoed, a global position and home follow.
    gs.clear();
    gs.send_origin(0);
    gs.stream_odometry(0.5, 50.0, VISION);
    let origin = sent!(gs, 0, GPS_GLOBAL_ORIGIN)
        .pop()
        .expect("GPS_GLOBAL_ORIGIN");
    assert_eq!((origin.latitude, origin.altitude), (399_522_000, 20_000));
    let g = sent!(gs, 0, GLOBAL_POSITION_INT)
        .pop()
        .expect("GLOBAL_POSITION_INT");
    assert!((g.lat - 399_522_000).abs() < 200);
    assert_eq!(
        gs.request_message(0, 242),
        Some(MavResult::MAV_RESULT_ACCEPTED),
        "a home on the ground, where the vehicle first had a position"
    );
    let home = sent!(gs, 0, HOME_POSITION).pop().unwrap();
    let p = gs.sim.vehicle(0).body.position_m;
    assert!((f64::from(home.x) - p.y).abs() < 0.01 && (f64::from(home.y) - p.x).abs() < 0.01);
    assert_eq!(gs.arm(0, 0.0), Some(MavResult::MAV_RESULT_ACCEPTED));
}

#[test]
fn fusion_starts_only_on_samples_under_200_ms_apart_and_stops_after_a_400_ms_gap() {
    let mut gs = ground();
    // 4 Hz: every sample 250 ms after the previous one, never fused.
    gs.stream_odometry(2.0, 4.0, VISION);
    assert!(!gs.sim.autopilot(0).fusion().horizontal_position);
    assert!(!gs.sim.autopilot(0).status().local_position_valid);
    // 10 Hz: fused.
    gs.stream_odometry(0.5, 10.0, VISION);
    assert!(gs.sim.autopilot(0).fusion().horizontal_position);
    // The last sample came 100 ms before the end of that stream. 350 ms of silence: still
    // fusing; past 400 ms: stopped, dead reckoning for EKF2_NOAID_TOUT.
    gs.run(0.25, 0.001, |_| {});
    assert!(gs.sim.autopilot(0).fusion().horizontal_position);
    gs.run(0.1, 0.001, |_| {});
    assert!(!gs.sim.autopilot(0).fusion().horizontal_position);
    assert!(
        gs.sim.autopilot(0).status().local_position_valid,
        "dead reckoning"
    );
    gs.idle(5.0);
    assert!(
        !gs.sim.autopilot(0).status().local_position_valid,
        "EKF2_NOAID_TOUT = 5 s"
    );
}

#[test]
fn ekf2_ev_ctrl_gates_the_fusion_and_the_lab_parameters_read_with_px4_types() {
    let mut gs = ground();
    let values = gs.param_list(0);
    let param = |name: &str| {
        values
            .iter()
            .find(|p| p.param_id.to_str().unwrap() == name)
            .unwrap_or_else(|| panic!("{name}"))
            .clone()
    };
    let int = MavParamType::MAV_PARAM_TYPE_INT32;
    let real = MavParamType::MAV_PARAM_TYPE_REAL32;
    for (name, ty, bits) in [
        ("EKF2_EV_CTRL", int, 15u32),
        ("EKF2_HGT_REF", int, 3),
        ("COM_OBL_RC_ACT", int, 5),
        ("COM_RC_IN_MODE", int, 4),
    ] {
        let p = param(name);
        assert_eq!(
            (p.param_type, p.param_value.to_bits()),
            (ty, bits),
            "{name}"
        );
    }
    assert_eq!(param("COM_OF_LOSS_T").param_type, real);
    assert_eq!(param("COM_OF_LOSS_T").param_value, 1.0);
    assert_eq!(param("MPC_THR_HOVER").param_type, real);
    // MPC_THR_HOVER differs per vehicle in the ground scenario.
    let hover: Vec<f32> = (0..3)
        .map(|i| {
            gs.clear();
            gs.send(
                i,
                &MavMessage::PARAM_REQUEST_READ(mav::PARAM_REQUEST_READ_DATA {
                    param_index: -1,
                    target_system: gs.sim.system_id(i),
                    target_component: 1,
                    param_id: "MPC_THR_HOVER".into(),
                }),
            );
            gs.idle(0.02);
            sent!(gs, i, PARAM_VALUE)[0].param_value
        })
        .collect();
    assert_eq!(hover, vec![0.42, 0.46, 0.50]);
    // EKF2_EV_CTRL = 0 (PX4's default): vision arrives, nothing is fused.
    gs.set_int_param(0, "EKF2_EV_CTRL", 0);
    gs.stream_odometry(1.0, 50.0, VISION);
    assert!(!gs.sim.autopilot(0).status().local_position_valid);
    assert!(gs.sim.autopilot(1).status().local_position_valid);
    gs.set_int_param(0, "EKF2_EV_CTRL", 15);
    gs.stream_odometry(0.1, 50.0, VISION);
    assert!(gs.sim.autopilot(0).status().local_position_valid);
}

#[test]
fn the_heading_is_the_estimators_the_vision_frame_not_the_truth() {
    let mut gs = ground();
    // The ground station's frame is 0.2 rad off in yaw: the vehicle's heading follows it.
    let n = gs.sim.vehicle_count();
    gs.run(1.0, 0.02, |gs| {
        for i in 0..n {
            let MavMessage::ODOMETRY(mut o) = gs.odometry_of(i, VISION) else {
                unreachable!()
            };
            let q = nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
                f64::from(o.q[0]),
                f64::from(o.q[1]),
                f64::from(o.q[2]),
                f64::from(o.q[3]),
            ));
            // About NED down: +0.2 rad in NED is -0.2 rad about world up.
            let turned = nalgebra::UnitQuaternion::from_euler_angles(0.0, 0.0, 0.2) * q;
            let c = turned.coords;
            o.q = [c.w as f32, c.x as f32, c.y as f32, c.z as f32];
            gs.send(i, &MavMessage::ODOMETRY(o));
        }
    });
    let truth = gs.sim.vehicle(0).body.attitude.euler_angles().2;
    let est = gs.sim.autopilot(0).estimate().euler().2;
    assert!(
        (est - (truth - 0.2)).abs() < 1e-3,
        "estimate {est}, truth {truth}"
    );
    let att = sent!(gs, 0, ATTITUDE).pop().unwrap();
    let truth_ned = std::f64::consts::FRAC_PI_2 - truth;
    assert!(
        (f64::from(att.yaw) - (truth_ned + 0.2)).abs() < 1e-3,
        "ATTITUDE reports it"
    );
}

#[test]
fn any_mode_change_is_accepted_while_disarmed_and_refused_armed_when_it_cannot_run() {
    let mut gs = ground();
    for mode in [
        Px4Mode::Land,
        Px4Mode::Offboard,
        Px4Mode::Position,
        Px4Mode::Takeoff,
        Px4Mode::Hold,
    ] {
        assert_eq!(
            gs.command_ack(0, MavCmd::MAV_CMD_DO_SET_MODE, mode_params(mode)),
            Some(MavResult::MAV_RESULT_ACCEPTED),
            "{mode:?} while disarmed"
        );
    }
    gs.localize();
    assert_eq!(gs.arm(0, 0.0), Some(MavResult::MAV_RESULT_ACCEPTED));
    // Armed without an offboard signal: OFFBOARD cannot run.
    gs.clear();
    assert_eq!(
        gs.command_ack(
            0,
            MavCmd::MAV_CMD_DO_SET_MODE,
            mode_params(Px4Mode::Offboard)
        ),
        Some(MavResult::MAV_RESULT_TEMPORARILY_REJECTED)
    );
    gs.assert_said(0, "Switching to Offboard is currently not available");
}

#[test]
fn com_disarm_prflt_disarms_ten_seconds_after_arming_without_a_takeoff() {
    let mut gs = ground();
    gs.localize();
    assert_eq!(gs.arm(0, 0.0), Some(MavResult::MAV_RESULT_ACCEPTED));
    let armed_at = gs.sim.time_s();
    let mut disarmed_at = None;
    gs.run(11.0, 0.02, |gs| {
        gs.send_odometry(VISION);
        if !gs.sim.autopilot(0).armed() && disarmed_at.is_none() {
            disarmed_at = Some(gs.sim.time_s());
        }
    });
    let after = disarmed_at.expect("disarmed") - armed_at;
    assert!(
        (after - 10.0).abs() < 0.1,
        "disarmed {after} s after arming"
    );
    gs.assert_said(0, "Disarmed by auto preflight disarming");
    assert!(
        gs.sim.vehicle(0).body.position_m.z.abs() < 0.01,
        "it never left the floor"
    );
}

/// Vehicle 0 off the floor in OFFBOARD with vision, origin and level thrust `thrust`: OFFBOARD
/// chosen while disarmed, then armed (PX4's order for an offboard takeoff).
fn offboard_takeoff(gs: &mut Gs, thrust: f32, seconds: f64) {
    gs.localize();
    assert_eq!(
        gs.command_ack(
            0,
            MavCmd::MAV_CMD_DO_SET_MODE,
            mode_params(Px4Mode::Offboard)
        ),
        Some(MavResult::MAV_RESULT_ACCEPTED)
    );
    // Arming in OFFBOARD needs the offboard signal.
    assert_eq!(
        gs.arm(0, 0.0),
        Some(MavResult::MAV_RESULT_TEMPORARILY_REJECTED)
    );
    let sp = thrust_setpoint(gs, 0, 0.0);
    gs.send(0, &sp);
    assert_eq!(gs.arm(0, 0.0), Some(MavResult::MAV_RESULT_ACCEPTED));
    gs.run(seconds, 0.02, |gs| {
        gs.send_odometry(VISION);
        let sp = thrust_setpoint(gs, 0, thrust);
        gs.send(0, &sp);
    });
}

#[test]
fn an_offboard_takeoff_is_detected_and_ends_preflight_disarming() {
    let mut gs = ground_with(SimConfig::default());
    gs.clear();
    // Enough to lift the vehicle and its (slack) cable off the floor.
    offboard_takeoff(&mut gs, 0.5, 3.0);
    let st = gs.sim.autopilot(0).status();
    assert!(st.armed, "taken off: COM_DISARM_PRFLT no longer applies");
    assert!(!st.landed);
    assert_eq!(st.mode, Px4Mode::Offboard);
    assert!(gs.sim.vehicle(0).body.position_m.z > 0.5);
    gs.assert_said(0, "Takeoff detected");
    assert_eq!(
        landed_state(&gs, 0),
        MavLandedState::MAV_LANDED_STATE_IN_AIR
    );
}

#[test]
fn normalized_thrust_is_not_force_over_f_max_the_hover_thrust_is_the_vehicles() {
    // No payload: each vehicle alone on its motors' curve.
    let lab = skyhook_core::config::Config::default();
    let robots = firmware_sim::Scenario::default_ground_robots(&lab, 3);
    let mut scenario = firmware_sim::Scenario::ground(robots);
    scenario.payload = false;
    let mut gs = Gs::new(firmware_sim::Sim::new(&lab, &SimConfig::default(), &scenario).unwrap());
    let m = gs.sim.vehicle(2).model.clone();
    let assumed = (m.mass_kg * GRAVITY_M_S2 / m.f_max_n) as f32;
    assert!(assumed < 0.45, "{assumed}");
    // The linear assumption's thrust (f / f_max) does not lift vehicle 2 (hover 0.50)...
    {
        let gs = &mut gs;
        gs.localize();
        gs.command_ack(
            2,
            MavCmd::MAV_CMD_DO_SET_MODE,
            mode_params(Px4Mode::Offboard),
        );
        let sp = thrust_setpoint(gs, 2, assumed);
        gs.send(2, &sp);
        assert_eq!(gs.arm(2, 0.0), Some(MavResult::MAV_RESULT_ACCEPTED));
        gs.run(3.0, 0.02, |gs| {
            gs.send_odometry(VISION);
            let sp = thrust_setpoint(gs, 2, assumed);
            gs.send(2, &sp);
        });
        assert!(
            gs.sim.vehicle(2).body.position_m.z < 0.01,
            "thrust {assumed} = f/f_max stays on the floor"
        );
        // ... its MPC_THR_HOVER (0.50) a little more than hovers it.
        gs.run(2.0, 0.02, |gs| {
            gs.send_odometry(VISION);
            let sp = thrust_setpoint(gs, 2, 0.52);
            gs.send(2, &sp);
        });
        let v = gs.sim.vehicle(2).body;
        assert!(
            v.position_m.z > 0.05 && v.velocity_m_s.z > 0.0,
            "{:?}",
            v.position_m
        );
    }
}

#[test]
fn auto_takeoff_reports_takeoff_then_holds_in_the_air_and_land_comes_down_and_disarms() {
    let mut gs = ground();
    gs.localize();
    // Vehicle 1 alone: detach it from the payload by moving its cable away.
    gs.sim.world_mut().cables.retain(|c| c.vehicle != 1);
    assert_eq!(
        gs.command_ack(
            1,
            MavCmd::MAV_CMD_NAV_TAKEOFF,
            [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, f32::NAN]
        ),
        Some(MavResult::MAV_RESULT_ACCEPTED)
    );
    assert_eq!(gs.arm(1, 0.0), Some(MavResult::MAV_RESULT_ACCEPTED));
    let mut states = Vec::new();
    gs.run(8.0, 0.02, |gs| {
        gs.send_odometry(VISION);
        if let Some(s) = sent!(gs, 1, EXTENDED_SYS_STATE).pop() {
            states.push(s.landed_state);
        }
    });
    states.dedup();
    assert!(
        states.contains(&MavLandedState::MAV_LANDED_STATE_TAKEOFF),
        "{states:?}"
    );
    assert_eq!(
        nav(&gs, 1),
        NavState::Hold,
        "the navigator holds after the takeoff"
    );
    let z = gs.sim.vehicle(1).body.position_m.z;
    assert!((z - 2.5).abs() < 0.15, "MIS_TAKEOFF_ALT above home: {z} m");
    assert_eq!(
        landed_state(&gs, 1),
        MavLandedState::MAV_LANDED_STATE_IN_AIR
    );
    // LAND: LANDING, then ON_GROUND, then disarmed by COM_DISARM_LAND.
    assert_eq!(
        gs.command_ack(1, MavCmd::MAV_CMD_NAV_LAND, [0.0; 7]),
        Some(MavResult::MAV_RESULT_ACCEPTED)
    );
    let mut seen_landing = false;
    gs.run(22.0, 0.02, |gs| {
        gs.send_odometry(VISION);
        seen_landing |= sent!(gs, 1, EXTENDED_SYS_STATE)
            .last()
            .map(|s| s.landed_state)
            == Some(MavLandedState::MAV_LANDED_STATE_LANDING);
    });
    assert!(seen_landing);
    let st = gs.sim.autopilot(1).status();
    assert!(!st.armed && st.landed, "{st:?}");
    gs.assert_said(1, "Disarmed by landing");
}

#[test]
fn offboard_loss_without_a_global_position_falls_back_to_land_and_without_vision_to_descend() {
    let mut gs = ground();
    // Vision but no origin: HOLD cannot run, nor can Return; OFFBOARD needs neither.
    gs.stream_odometry(1.0, 50.0, VISION);
    gs.sim.world_mut().cables.retain(|c| c.vehicle != 0);
    assert_eq!(
        gs.command_ack(
            0,
            MavCmd::MAV_CMD_DO_SET_MODE,
            mode_params(Px4Mode::Offboard)
        ),
        Some(MavResult::MAV_RESULT_ACCEPTED)
    );
    let sp = thrust_setpoint(&gs, 0, 0.0);
    gs.send(0, &sp);
    assert_eq!(gs.arm(0, 0.0), Some(MavResult::MAV_RESULT_ACCEPTED));
    // Up at 0.45 (hover 0.42) for 2 s, then 0.42 for 1 s.
    let mut t = 0.0;
    gs.run(3.0, 0.02, |gs| {
        gs.send_odometry(VISION);
        let sp = thrust_setpoint(gs, 0, if t < 2.0 { 0.45 } else { 0.42 });
        gs.send(0, &sp);
        t += 0.02;
    });
    assert!(gs.sim.vehicle(0).body.position_m.z > 1.0);
    // Setpoints and vision stop (COM_OBL_RC_ACT = Hold): Hold and Return need a global
    // position; the dead-reckoned local one still lets Land run.
    gs.idle(1.1);
    assert_eq!(nav(&gs, 0), NavState::Land);
    assert!(gs.sim.autopilot(0).status().failsafe);
    // Past EKF2_NOAID_TOUT without vision, Land cannot run either: Descend.
    gs.idle(4.5);
    assert_eq!(nav(&gs, 0), NavState::Descend);
    assert_eq!(
        gs.sim.autopilot(0).status().mode,
        Px4Mode::Land,
        "PX4 shows DESCEND as AUTO.LAND"
    );
}

#[test]
fn datalink_loss_holds_com_fail_act_t_then_lands() {
    let mut cfg = SimConfig::default();
    cfg.autopilot.nav_dll_act = firmware_sim::config::LinkLossAction::Land;
    cfg.autopilot.com_dl_loss_t_s = 2;
    let mut gs = common::hover_with(cfg);
    let mut last_heartbeat = 0.0;
    gs.run(1.0, 0.2, |gs| {
        for i in 0..3 {
            gs.send_heartbeat(i);
        }
        last_heartbeat = gs.sim.time_s();
    });
    gs.clear();
    let mut entered_hold = None;
    let mut entered_land = None;
    gs.run(10.0, 0.01, |gs| {
        let st = gs.sim.autopilot(0).status();
        if st.failsafe && entered_hold.is_none() {
            entered_hold = Some(gs.sim.time_s());
        }
        if st.nav_state == NavState::Land && entered_land.is_none() {
            entered_land = Some(gs.sim.time_s());
        }
    });
    let hold = entered_hold.expect("failsafe") - last_heartbeat;
    let land = entered_land.expect("Land") - last_heartbeat;
    assert!(
        (hold - 2.0).abs() < 0.1,
        "failsafe {hold} s after the last heartbeat"
    );
    assert!(
        (land - hold - 5.0).abs() < 0.1,
        "Land {} s after the hold",
        land - hold
    );
    gs.assert_said(0, "Failsafe activated: entering Hold for 5 seconds");
}

#[test]
fn every_offboard_loss_action_and_its_fallbacks() {
    use firmware_sim::config::OffboardLossAction as A;
    // (COM_OBL_RC_ACT, COM_RC_IN_MODE, the mode flown after the loss)
    let cases = [
        (A::Position, 4, NavState::Position),
        // No manual control (RC configured but absent): NAV_RCL_ACT, Return.
        (A::Position, 3, NavState::Return),
        (A::Altitude, 4, NavState::Altitude),
        (A::Stabilized, 4, NavState::Stabilized),
        (A::Stabilized, 3, NavState::Return),
        (A::Return, 4, NavState::Return),
        (A::Land, 4, NavState::Land),
        (A::Hold, 4, NavState::Hold),
        (A::Terminate, 4, NavState::Termination),
    ];
    for (action, rc_in_mode, expected) in cases {
        let mut cfg = SimConfig::default();
        cfg.autopilot.offboard_loss_action = action;
        cfg.autopilot.com_rc_in_mode =
            firmware_sim::config::RcInMode::from_px4_value(rc_in_mode).unwrap();
        let mut gs = common::hover_with(cfg);
        gs.stream(0.2, 20.0);
        gs.command(
            0,
            MavCmd::MAV_CMD_DO_SET_MODE,
            mode_params(Px4Mode::Offboard),
        );
        gs.stream(0.5, 20.0);
        assert_eq!(nav(&gs, 0), NavState::Offboard);
        gs.idle(1.2);
        assert_eq!(
            nav(&gs, 0),
            expected,
            "{action:?} with COM_RC_IN_MODE {rc_in_mode}"
        );
        if expected == NavState::Termination {
            assert!(!gs.sim.vehicle(0).motors_on, "terminated: motors off");
            assert_eq!(
                gs.last_heartbeat(0).unwrap().system_status,
                mav::MavState::MAV_STATE_FLIGHT_TERMINATION
            );
        }
    }
    // Disarm: at once, wherever the vehicle is.
    let mut cfg = SimConfig::default();
    cfg.autopilot.offboard_loss_action = A::Disarm;
    let mut gs = common::hover_with(cfg);
    gs.stream(0.2, 20.0);
    gs.command(
        0,
        MavCmd::MAV_CMD_DO_SET_MODE,
        mode_params(Px4Mode::Offboard),
    );
    gs.stream(0.5, 20.0);
    gs.idle(1.2);
    assert!(!gs.sim.autopilot(0).armed());
    gs.assert_said(0, "Disarmed by failsafe");
    let z: Vec<f64> = (0..3)
        .map(|i| gs.sim.vehicle(i).body.position_m.z)
        .collect();
    assert!(z[0] < z[1] - 0.05, "vehicle 0 falls: {z:?}");
}

#[test]
fn vision_self_feeds_the_estimators_from_the_simulators_motion_capture() {
    let lab = skyhook_core::config::Config::default();
    let robots = firmware_sim::Scenario::default_ground_robots(&lab, 3);
    let mut scenario = firmware_sim::Scenario::ground(robots);
    scenario.vision = firmware_sim::VisionSource::Mocap;
    let mut gs = Gs::new(firmware_sim::Sim::new(&lab, &SimConfig::default(), &scenario).unwrap());
    // Nothing sent by the ground station: the position, the lab's origin and home are there.
    gs.idle(0.5);
    let st = gs.sim.autopilot(0).status();
    assert!(st.local_position_valid && st.global_position_valid);
    assert!(gs.sim.autopilot(0).home_m().is_some());
    assert_eq!(gs.arm(0, 0.0), Some(MavResult::MAV_RESULT_ACCEPTED));
    // The hover start's default is the same source; a hover start told to wait for the link
    // has no position, so its HOLD cannot run: PX4's chain ends in DESCEND.
    let robots = firmware_sim::Scenario::default_robots(&lab, 3);
    let mut hover = firmware_sim::Scenario::hover(robots);
    assert_eq!(hover.vision, firmware_sim::VisionSource::Mocap);
    hover.vision = firmware_sim::VisionSource::Link;
    let mut gs = Gs::new(firmware_sim::Sim::new(&lab, &SimConfig::default(), &hover).unwrap());
    gs.idle(0.1);
    assert_eq!(nav(&gs, 0), NavState::Descend);
}
