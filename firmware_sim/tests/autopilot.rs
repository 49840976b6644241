//! The autopilot as a ground station sees it: real MAVLink bytes in, decoded MAVLink out, on
//! the simulator's virtual clock.

#[macro_use]
mod common;

use common::{Gs, hover, hover_with, mode_params};
use firmware_sim::autopilot::NavState;
use firmware_sim::config::{LinkCutConfig, OffboardLossAction};
use firmware_sim::{Destination, SimConfig};
use nalgebra::Vector3;
use skyhook_core::frames::{
    q_ned_frd, rotation_angle_between, rotation_from_euler, world_flu_from_q_ned_frd,
    world_from_ned,
};
use skyhook_core::link::codec::frame_message_id;
use skyhook_core::link::common::{
    self as mav, ATTITUDE_DATA, ATTITUDE_QUATERNION_DATA, AttitudeTargetTypemask,
    BATTERY_STATUS_DATA, COMMAND_ACK_DATA, COMMAND_LONG_DATA, ESTIMATOR_STATUS_DATA,
    EXTENDED_SYS_STATE_DATA, GLOBAL_POSITION_INT_DATA, GPS_RAW_INT_DATA, HEARTBEAT_DATA,
    HOME_POSITION_DATA, LOCAL_POSITION_NED_DATA, MavCmd, MavLandedState, MavModeFlag, MavParamType,
    MavProtocolCapability, MavResult, MavState, MavSysStatusSensor, ODOMETRY_DATA, SYS_STATUS_DATA,
};
use skyhook_core::link::mavlink::{Message, MessageData};
use skyhook_core::link::px4::Px4Mode;
use skyhook_core::link::{Encoder, MavMessage};

const NO_PARAMS: [f32; 7] = [0.0; 7];

fn mode_of(gs: &Gs, i: usize) -> Px4Mode {
    gs.sim.autopilot(i).status().mode
}

#[test]
fn starts_armed_in_hold_and_says_so_like_px4() {
    let mut gs = hover();
    gs.idle(1.5);
    for i in 0..3 {
        let hb = gs.last_heartbeat(i).expect("a heartbeat");
        assert_eq!(hb.custom_mode, Px4Mode::Hold.custom_mode());
        assert_eq!(hb.mavtype, mav::MavType::MAV_TYPE_QUADROTOR);
        assert_eq!(hb.autopilot, mav::MavAutopilot::MAV_AUTOPILOT_PX4);
        assert!(
            hb.base_mode
                .contains(MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED)
        );
        assert!(
            hb.base_mode
                .contains(MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED)
        );
        assert_eq!(hb.system_status, MavState::MAV_STATE_ACTIVE);
        let first = gs.rx(i).next().unwrap();
        assert_eq!(first.frame.header.system_id, (i + 1) as u32);
        assert_eq!(first.frame.header.component_id, 1);
    }
    assert_eq!(gs.decode_errors, 0);
}

#[test]
fn telemetry_streams_at_px4s_onboard_rates_and_set_message_interval_changes_them() {
    let mut gs = hover();
    gs.idle(2.0);
    let count = |gs: &Gs, id: u32, from: f64| {
        gs.rx(0)
            .filter(|r| r.t > from && r.frame.message.message_id() == id)
            .count()
    };
    // PX4's onboard link (mavlink_main.cpp, MAVLINK_MODE_ONBOARD), 2 s of it.
    for (id, per_2s, name) in [
        (HEARTBEAT_DATA::ID, 2, "HEARTBEAT"),
        (ATTITUDE_DATA::ID, 200, "ATTITUDE"),
        (ATTITUDE_QUATERNION_DATA::ID, 100, "ATTITUDE_QUATERNION"),
        (LOCAL_POSITION_NED_DATA::ID, 60, "LOCAL_POSITION_NED"),
        (GLOBAL_POSITION_INT_DATA::ID, 100, "GLOBAL_POSITION_INT"),
        (ODOMETRY_DATA::ID, 60, "ODOMETRY"),
        (SYS_STATUS_DATA::ID, 10, "SYS_STATUS"),
        (EXTENDED_SYS_STATE_DATA::ID, 10, "EXTENDED_SYS_STATE"),
        (BATTERY_STATUS_DATA::ID, 1, "BATTERY_STATUS"),
        (HOME_POSITION_DATA::ID, 1, "HOME_POSITION"),
        (ESTIMATOR_STATUS_DATA::ID, 2, "ESTIMATOR_STATUS"),
    ] {
        let n = count(&gs, id, 0.0);
        assert!(
            n.abs_diff(per_2s) <= 1 + per_2s / 50,
            "{n} {name} in 2 s, PX4 sends {per_2s}"
        );
    }
    // SET_MESSAGE_INTERVAL answers with an ACK only; GET answers MESSAGE_INTERVAL.
    let set = |gs: &mut Gs, id: u32, interval_us: f32| {
        let p = [id as f32, interval_us, 0.0, 0.0, 0.0, 0.0, 0.0];
        gs.clear();
        let ack = gs.command_ack(0, MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL, p);
        assert!(
            sent!(gs, 0, MESSAGE_INTERVAL).is_empty(),
            "no MESSAGE_INTERVAL to a SET"
        );
        ack
    };
    let get = |gs: &mut Gs, id: u32| {
        gs.clear();
        let p = [id as f32, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0];
        #[allow(deprecated)]
        let ack = gs.command_ack(0, MavCmd::MAV_CMD_GET_MESSAGE_INTERVAL, p);
        assert_eq!(ack, Some(MavResult::MAV_RESULT_ACCEPTED));
        sent!(gs, 0, MESSAGE_INTERVAL)
            .into_iter()
            .find(|m| u32::from(m.message_id) == id)
            .map(|m| m.interval_us)
    };
    let att_id = ATTITUDE_DATA::ID;
    let pos_id = LOCAL_POSITION_NED_DATA::ID;
    use MavResult::*;
    // 10 Hz ATTITUDE, LOCAL_POSITION_NED off, HEARTBEAT and unknown messages refused.
    assert_eq!(set(&mut gs, att_id, 100_000.0), Some(MAV_RESULT_ACCEPTED));
    assert_eq!(get(&mut gs, att_id), Some(100_000));
    assert_eq!(set(&mut gs, pos_id, -1.0), Some(MAV_RESULT_ACCEPTED));
    assert_eq!(
        get(&mut gs, pos_id),
        Some(0),
        "PX4 reports 0 for a stopped stream"
    );
    assert_eq!(
        set(&mut gs, HEARTBEAT_DATA::ID, 100_000.0),
        Some(MAV_RESULT_FAILED)
    );
    assert_eq!(
        set(&mut gs, GPS_RAW_INT_DATA::ID, 100_000.0),
        Some(MAV_RESULT_FAILED),
        "GPS_RAW_INT is not a message of this vehicle"
    );
    let t0 = gs.sim.time_s();
    gs.idle(2.0);
    let att = count(&gs, att_id, t0);
    assert!((19..=21).contains(&att), "{att}");
    assert_eq!(count(&gs, pos_id, t0), 0);
    // Back to the default, and faster than the autopilot loop polls: capped at its rate.
    assert_eq!(set(&mut gs, pos_id, 0.0), Some(MAV_RESULT_ACCEPTED));
    assert_eq!(get(&mut gs, pos_id), Some(33_333));
    let rate_hz = SimConfig::default().autopilot.rate_hz;
    assert_eq!(set(&mut gs, att_id, 1_000.0), Some(MAV_RESULT_ACCEPTED));
    assert_eq!(get(&mut gs, att_id), Some((1e6 / rate_hz).round() as i32));
    let t0 = gs.sim.time_s();
    gs.idle(1.0);
    let att = count(&gs, att_id, t0) as f64;
    assert!((att - rate_hz).abs() <= 2.0, "{att} in 1 s");
    // REQUEST_MESSAGE of a message that does not stream: sent once.
    gs.clear();
    assert_eq!(
        gs.command_ack(
            0,
            MavCmd::MAV_CMD_REQUEST_MESSAGE,
            [49.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
        ),
        Some(MAV_RESULT_ACCEPTED)
    );
    assert_eq!(sent!(gs, 0, GPS_GLOBAL_ORIGIN).len(), 1);
}

#[test]
fn telemetry_reports_the_true_state_in_ned_frd() {
    let mut gs = hover();
    gs.idle(0.5);
    let v = gs.sim.vehicle(1).body;
    let (mut pos, mut att) = (None, None);
    for r in gs.rx(1) {
        match &r.frame.message {
            MavMessage::LOCAL_POSITION_NED(p) => pos = Some(p.clone()),
            MavMessage::ATTITUDE_QUATERNION(q) => att = Some(q.clone()),
            _ => {}
        }
    }
    let p = pos.unwrap();
    let w = world_from_ned(&Vector3::new(p.x as f64, p.y as f64, p.z as f64));
    assert!((w - v.position_m).norm() < 1e-3);
    let q = att.unwrap();
    let r = world_flu_from_q_ned_frd([q.q1, q.q2, q.q3, q.q4]).unwrap();
    assert!(rotation_angle_between(&r, &v.attitude.to_rotation_matrix()) < 1e-3);
}

#[test]
fn offboard_needs_one_setpoint_newer_than_com_of_loss_t() {
    let mut gs = hover();
    gs.idle(0.5);
    let offboard = |gs: &mut Gs| {
        gs.command_ack(
            0,
            MavCmd::MAV_CMD_DO_SET_MODE,
            mode_params(Px4Mode::Offboard),
        )
    };
    // PX4's answer to a refused mode change, and its STATUSTEXT to a mission planner.
    assert_eq!(
        offboard(&mut gs),
        Some(MavResult::MAV_RESULT_TEMPORARILY_REJECTED)
    );
    assert_eq!(mode_of(&gs, 0), Px4Mode::Hold);
    gs.assert_said(0, "Switching to Offboard is currently not available");
    // One setpoint, older than COM_OF_LOSS_T (1 s) by the time of the request: refused.
    let sp = gs.hover_setpoint(0);
    gs.send(0, &sp);
    gs.idle(1.1);
    assert_eq!(
        offboard(&mut gs),
        Some(MavResult::MAV_RESULT_TEMPORARILY_REJECTED)
    );
    // One fresh setpoint: accepted, no stream needed.
    let sp = gs.hover_setpoint(0);
    gs.send(0, &sp);
    gs.idle(0.05);
    assert_eq!(offboard(&mut gs), Some(MavResult::MAV_RESULT_ACCEPTED));
    gs.idle(0.02);
    assert_eq!(mode_of(&gs, 0), Px4Mode::Offboard);
}

#[test]
fn offboard_is_accepted_with_a_stream_and_reported_in_the_heartbeat() {
    let mut gs = hover();
    gs.stream(1.2, 20.0);
    gs.command(
        0,
        MavCmd::MAV_CMD_DO_SET_MODE,
        mode_params(Px4Mode::Offboard),
    );
    gs.stream(0.2, 20.0);
    assert_eq!(
        gs.acks(0).last().map(|a| a.result),
        Some(MavResult::MAV_RESULT_ACCEPTED)
    );
    assert_eq!(mode_of(&gs, 0), Px4Mode::Offboard);
    // The mode change is announced by a heartbeat at once, not only at the next 1 Hz one.
    assert_eq!(
        gs.last_heartbeat(0).unwrap().custom_mode,
        Px4Mode::Offboard.custom_mode()
    );
    // The other vehicles were not asked.
    assert_eq!(mode_of(&gs, 1), Px4Mode::Hold);
}

/// OFFBOARD on vehicle 0 with a 20 Hz stream, then silence: returns the time of the last
/// setpoint and the time the autopilot left OFFBOARD.
fn offboard_then_silence(gs: &mut Gs) -> (f64, f64) {
    gs.stream(1.2, 20.0);
    gs.command(
        0,
        MavCmd::MAV_CMD_DO_SET_MODE,
        mode_params(Px4Mode::Offboard),
    );
    gs.stream(1.0, 20.0);
    assert_eq!(mode_of(gs, 0), Px4Mode::Offboard);
    let last = gs.sim.time_s() - 0.05;
    gs.clear();
    let mut left = None;
    for _ in 0..3000 {
        gs.sim.step(1e-3);
        gs.pump();
        if left.is_none() && mode_of(gs, 0) != Px4Mode::Offboard {
            left = Some(gs.sim.time_s());
        }
    }
    (last, left.expect("left OFFBOARD"))
}

#[test]
fn offboard_loss_switches_to_hold_within_com_of_loss_t_plus_one_control_period() {
    let mut gs = hover();
    let (last, left) = offboard_then_silence(&mut gs);
    let loss_t = SimConfig::default().autopilot.com_of_loss_t_s;
    let control_period = 1.0 / 20.0;
    let dt = left - last;
    assert!(
        dt >= loss_t && dt <= loss_t + control_period,
        "left after {dt} s"
    );
    assert_eq!(mode_of(&gs, 0), Px4Mode::Hold);
    // Reported: heartbeat with HOLD and CRITICAL status, and PX4's STATUSTEXT.
    let hb = gs.last_heartbeat(0).unwrap();
    assert_eq!(hb.custom_mode, Px4Mode::Hold.custom_mode());
    assert_eq!(hb.system_status, MavState::MAV_STATE_CRITICAL);
    let first_hold_hb = gs
        .rx(0)
        .find(|r| matches!(&r.frame.message, MavMessage::HEARTBEAT(h) if h.custom_mode == Px4Mode::Hold.custom_mode()))
        .unwrap()
        .t;
    assert!(first_hold_hb - last <= loss_t + control_period);
    gs.assert_said(0, "Failsafe activated");
    // It holds where it was: still flying, still carrying.
    gs.idle(3.0);
    assert!(gs.sim.autopilot(0).armed());
    assert!(gs.sim.tensions_n()[0] > 0.3);
    // The user takes over with a mode change: the failsafe ends.
    assert_eq!(
        gs.command_ack(0, MavCmd::MAV_CMD_DO_SET_MODE, mode_params(Px4Mode::Hold)),
        Some(MavResult::MAV_RESULT_ACCEPTED)
    );
    gs.idle(1.1);
    assert_eq!(
        gs.last_heartbeat(0).unwrap().system_status,
        MavState::MAV_STATE_ACTIVE
    );
}

#[test]
fn offboard_resumes_when_the_setpoints_return_as_the_failsafe_clears_with_its_condition() {
    let mut gs = hover();
    offboard_then_silence(&mut gs);
    assert_eq!(mode_of(&gs, 0), Px4Mode::Hold);
    assert!(gs.sim.autopilot(0).status().failsafe);
    assert_eq!(gs.sim.autopilot(0).status().intention, NavState::Offboard);
    gs.stream(0.2, 20.0);
    assert_eq!(mode_of(&gs, 0), Px4Mode::Offboard);
    assert!(!gs.sim.autopilot(0).status().failsafe);
}

#[test]
fn offboard_loss_action_and_timeout_follow_their_parameters() {
    let mut gs = hover();
    let set = |gs: &mut Gs, name: &str, value: f32, ty: MavParamType| {
        let msg = MavMessage::PARAM_SET(mav::PARAM_SET_DATA {
            param_value: value,
            target_system: 1,
            target_component: 1,
            param_id: name.into(),
            param_type: ty,
        });
        gs.send(0, &msg);
        gs.idle(0.05);
    };
    set(
        &mut gs,
        "COM_OF_LOSS_T",
        0.5,
        MavParamType::MAV_PARAM_TYPE_REAL32,
    );
    // PX4 byte-wise encoding of an INT32 parameter.
    set(
        &mut gs,
        "COM_OBL_RC_ACT",
        f32::from_bits(4),
        MavParamType::MAV_PARAM_TYPE_INT32,
    );
    let values: Vec<_> = sent!(gs, 0, PARAM_VALUE);
    assert_eq!(
        values.len(),
        2,
        "each PARAM_SET is answered by a PARAM_VALUE"
    );
    assert_eq!(values[0].param_value, 0.5);
    assert_eq!(values[1].param_value.to_bits(), 4);
    let (last, left) = offboard_then_silence(&mut gs);
    assert!(left - last >= 0.5 && left - last <= 0.55, "{}", left - last);
    assert_eq!(mode_of(&gs, 0), Px4Mode::Land);
}

#[test]
fn offboard_loss_action_land_from_the_config() {
    let mut cfg = SimConfig::default();
    cfg.autopilot.offboard_loss_action = OffboardLossAction::Land;
    let mut gs = hover_with(cfg);
    offboard_then_silence(&mut gs);
    assert_eq!(mode_of(&gs, 0), Px4Mode::Land);
    assert_eq!(gs.sim.autopilot(0).status().nav_state, NavState::Land);
    gs.assert_said(0, "Failsafe activated");
}

#[test]
fn every_command_long_and_command_int_addressed_to_the_vehicle_is_acknowledged() {
    let mut gs = hover();
    gs.idle(0.2);
    use MavResult::*;
    // PX4's answers (Commander::handle_command, mavlink_receiver handle_message_command_both).
    let cases: Vec<(MavCmd, [f32; 7], MavResult)> = vec![
        // Already armed: ACCEPTED.
        (
            MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
            [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            MAV_RESULT_ACCEPTED,
        ),
        (
            MavCmd::MAV_CMD_DO_SET_MODE,
            mode_params(Px4Mode::Hold),
            MAV_RESULT_ACCEPTED,
        ),
        // Without the custom-mode flag and no base flag PX4 knows: accepted, nothing changes.
        (
            MavCmd::MAV_CMD_DO_SET_MODE,
            [0.0, 6.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            MAV_RESULT_ACCEPTED,
        ),
        // An unknown main mode: accepted without a change; an unknown AUTO sub mode: refused.
        (
            MavCmd::MAV_CMD_DO_SET_MODE,
            [1.0, 42.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            MAV_RESULT_ACCEPTED,
        ),
        (
            MavCmd::MAV_CMD_DO_SET_MODE,
            [1.0, 4.0, 1.0, 0.0, 0.0, 0.0, 0.0],
            MAV_RESULT_TEMPORARILY_REJECTED,
        ),
        // AUTO.MISSION needs a mission: refused while armed.
        (
            MavCmd::MAV_CMD_DO_SET_MODE,
            [1.0, 4.0, 4.0, 0.0, 0.0, 0.0, 0.0],
            MAV_RESULT_TEMPORARILY_REJECTED,
        ),
        (
            MavCmd::MAV_CMD_REQUEST_MESSAGE,
            [148.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            MAV_RESULT_ACCEPTED,
        ),
        (
            MavCmd::MAV_CMD_REQUEST_MESSAGE,
            [242.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            MAV_RESULT_ACCEPTED,
        ),
        (
            MavCmd::MAV_CMD_REQUEST_MESSAGE,
            [24.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            MAV_RESULT_DENIED,
        ),
        (
            MavCmd::MAV_CMD_REQUEST_MESSAGE,
            [f32::NAN, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            MAV_RESULT_DENIED,
        ),
        (
            MavCmd::MAV_CMD_DO_SET_SERVO,
            [1.0, 1500.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            MAV_RESULT_UNSUPPORTED,
        ),
        (
            MavCmd::MAV_CMD_PREFLIGHT_CALIBRATION,
            NO_PARAMS,
            MAV_RESULT_UNSUPPORTED,
        ),
        (
            MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
            [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            MAV_RESULT_TEMPORARILY_REJECTED,
        ),
        // An arming action that is neither 0 nor 1.
        (
            MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
            [7.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            MAV_RESULT_UNSUPPORTED,
        ),
        (
            MavCmd::MAV_CMD_DO_FLIGHTTERMINATION,
            [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            MAV_RESULT_DENIED,
        ),
    ];
    for (cmd, p, expect) in &cases {
        assert_eq!(gs.command_ack(0, *cmd, *p), Some(*expect), "{cmd:?} {p:?}");
    }
    assert_eq!(mode_of(&gs, 0), Px4Mode::Hold);
    gs.assert_said(0, "Unsupported ARM_DISARM param: 7.000");
    gs.assert_said(0, "Unsupported auto mode");
    // Every ACK is addressed back to the sender.
    let acks = gs.acks(0);
    assert_eq!(acks.len(), cases.len());
    assert!(
        acks.iter()
            .all(|a| a.target_system == 255 && a.target_component == 190)
    );

    // COMMAND_INT gets the same treatment.
    let msg = MavMessage::COMMAND_INT(mav::COMMAND_INT_DATA {
        param1: 148.0,
        command: MavCmd::MAV_CMD_REQUEST_MESSAGE,
        target_system: 1,
        target_component: 1,
        ..Default::default()
    });
    gs.clear();
    gs.send(0, &msg);
    gs.idle(0.05);
    assert_eq!(gs.acks(0).len(), 1);
    assert!(
        gs.rx(0)
            .any(|r| matches!(r.frame.message, MavMessage::AUTOPILOT_VERSION(_)))
    );

    // A command id the common dialect does not even define is acknowledged too (this
    // ground station's decoder cannot type that ACK: it counts it as an undecodable payload;
    // its contents are checked byte by byte in the next test).
    gs.clear();
    let before = gs.decode_errors;
    let mut payload = vec![0u8; 33];
    payload[28..30].copy_from_slice(&42_424u16.to_le_bytes());
    payload[30] = 1;
    payload[31] = 1;
    let mut raw = Vec::new();
    Encoder::new(255, 190)
        .encode_raw_into(COMMAND_LONG_DATA::ID, &payload, &mut raw)
        .unwrap();
    gs.send_raw(0, &raw);
    gs.idle(0.05);
    assert_eq!(gs.decode_errors, before + 1);

    // Commands for another system or component: FAILED, as PX4's evaluate_target_ok.
    gs.clear();
    let msg = MavMessage::COMMAND_LONG(mav::COMMAND_LONG_DATA {
        command: MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
        param1: 1.0,
        target_system: 2,
        target_component: 1,
        ..Default::default()
    });
    gs.send(0, &msg);
    let msg = MavMessage::COMMAND_LONG(mav::COMMAND_LONG_DATA {
        command: MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
        param1: 1.0,
        target_system: 1,
        target_component: 100,
        ..Default::default()
    });
    gs.send(0, &msg);
    gs.idle(0.1);
    let acks = gs.acks(0);
    assert_eq!(acks.len(), 2);
    assert!(
        acks.iter()
            .all(|a| a.result == MavResult::MAV_RESULT_FAILED)
    );
    assert!(gs.sim.autopilot(0).armed());
}

#[test]
fn unknown_command_ids_get_an_unsupported_ack_on_the_wire() {
    // Decode that raw ACK by hand: command id, result, target.
    let mut gs = hover();
    let mut payload = vec![0u8; 33];
    payload[28..30].copy_from_slice(&42_424u16.to_le_bytes());
    payload[30] = 1;
    payload[31] = 1;
    let mut raw = Vec::new();
    Encoder::new(255, 190)
        .encode_raw_into(COMMAND_LONG_DATA::ID, &payload, &mut raw)
        .unwrap();
    gs.sim.handle_datagram(0, &raw);
    gs.sim.step(0.002);
    let mut out = Vec::new();
    gs.sim.poll_outbound(&mut out);
    let ack = out
        .iter()
        .filter(|o| o.to == Destination::Vehicle(0))
        .find(|o| frame_message_id(&o.bytes) == Some(COMMAND_ACK_DATA::ID))
        .expect("a COMMAND_ACK frame");
    let p = &ack.bytes[10..ack.bytes.len() - 2];
    let byte = |i: usize| p.get(i).copied().unwrap_or(0);
    assert_eq!(u16::from_le_bytes([byte(0), byte(1)]), 42_424);
    assert_eq!(byte(2), MavResult::MAV_RESULT_UNSUPPORTED as u8);
    assert_eq!(byte(8), 255);
    assert_eq!(byte(9), 190);
}

#[test]
fn malformed_and_unknown_input_is_ignored_without_a_panic() {
    let mut gs = hover();
    let mut enc = Encoder::new(255, 190);
    let good = enc.encode(&gs.hover_setpoint(0));
    let mut x: u32 = 99;
    let mut rnd = || {
        x = x.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
        (x >> 24) as u8
    };
    let mut junk: Vec<Vec<u8>> = vec![
        vec![],
        vec![0xFD],
        vec![0xFE, 0xFF],
        good[..good.len() - 1].to_vec(),
        {
            let mut b = good.clone();
            b[12] ^= 0x5A;
            b
        },
        // A valid-looking frame of an unknown message id.
        vec![0xFD, 2, 0, 0, 0, 255, 190, 0x10, 0x27, 0x00, 1, 2, 0, 0],
        vec![0xFD, 1, 0xF0, 0, 0, 255, 190, 0, 0, 0, 0, 0, 0],
    ];
    for len in [5usize, 40, 300, 1500, 9000] {
        junk.push((0..len).map(|_| rnd()).collect());
    }
    // MAVLink messages the vehicle has no use for.
    let ignored = [
        MavMessage::HEARTBEAT(mav::HEARTBEAT_DATA::default()),
        MavMessage::ATTITUDE(mav::ATTITUDE_DATA::default()),
        MavMessage::SET_ATTITUDE_TARGET(mav::SET_ATTITUDE_TARGET_DATA {
            q: [0.0; 4],
            target_system: 1,
            ..Default::default()
        }),
        MavMessage::SET_ATTITUDE_TARGET(mav::SET_ATTITUDE_TARGET_DATA {
            q: [1.0, 0.0, 0.0, 0.0],
            thrust: f32::NAN,
            target_system: 1,
            type_mask: AttitudeTargetTypemask::ATTITUDE_TARGET_TYPEMASK_BODY_YAW_RATE_IGNORE,
            ..Default::default()
        }),
    ];
    for m in &ignored {
        junk.push(enc.encode(m));
    }
    let before = gs.sim.autopilot(0).status();
    for j in &junk {
        for i in 0..3 {
            gs.send_raw(i, j);
        }
        gs.idle(0.02);
    }
    gs.send_raw(7, &good);
    gs.idle(1.2);
    let after = gs.sim.autopilot(0).status();
    assert_eq!(before.mode, after.mode);
    assert!(after.armed);
    assert_eq!(
        after.last_setpoint_s, None,
        "no malformed setpoint was taken"
    );
    assert!(gs.sim.autopilot(0).ignored_setpoints() >= 2);
    let stats = gs.sim.decode_stats(0);
    assert!(stats.bad_crc >= 1 && stats.truncated >= 1 && stats.unknown_message >= 1);
    // Still alive and telling: SYS_STATUS counts the link's errors.
    let errors = sent!(gs, 0, SYS_STATUS)
        .pop()
        .map(|v| v.errors_comm)
        .unwrap();
    assert!(errors >= 3, "errors_comm {errors}");
    assert!(
        gs.last_heartbeat(0)
            .unwrap()
            .base_mode
            .contains(MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED)
    );
}

#[test]
fn parameters_list_read_and_set_with_validation() {
    let mut gs = hover();
    let mut values = gs.param_list(1);
    // PX4 sends its _HASH_CHECK first (index 65535), then every parameter.
    let hash = values.remove(0);
    assert_eq!(hash.param_id.to_str().unwrap(), "_HASH_CHECK");
    assert_eq!(hash.param_index, u16::MAX);
    let n = values[0].param_count as usize;
    assert_eq!(values.len(), n);
    assert!(n >= 40);
    let names: Vec<String> = values
        .iter()
        .map(|p| p.param_id.to_str().unwrap().to_string())
        .collect();
    for expected in [
        "COM_OF_LOSS_T",
        "COM_OBL_RC_ACT",
        "MPC_XY_P",
        "SIM_F_MAX",
        "SIM_ATT_KP_R",
        "MAV_SYS_ID",
        "EKF2_EV_CTRL",
        "EKF2_HGT_REF",
        "COM_RC_IN_MODE",
        "MPC_THR_HOVER",
        "COM_DISARM_PRFLT",
        "COM_FAIL_ACT_T",
    ] {
        assert!(names.iter().any(|n| n == expected), "{expected} missing");
    }
    for (k, p) in values.iter().enumerate() {
        assert_eq!(p.param_index as usize, k);
    }
    let sys_id = values
        .iter()
        .find(|p| p.param_id.to_str().unwrap() == "MAV_SYS_ID")
        .unwrap();
    assert_eq!(sys_id.param_type, MavParamType::MAV_PARAM_TYPE_INT32);
    assert_eq!(sys_id.param_value.to_bits(), 2);

    let read = |gs: &mut Gs, name: &str, index: i16| {
        gs.clear();
        gs.send(
            1,
            &MavMessage::PARAM_REQUEST_READ(mav::PARAM_REQUEST_READ_DATA {
                param_index: index,
                target_system: 2,
                target_component: 1,
                param_id: name.into(),
            }),
        );
        gs.idle(0.02);
        sent!(gs, 1, PARAM_VALUE).into_iter().next()
    };
    let by_name = read(&mut gs, "SIM_F_MAX", -1).unwrap();
    assert_eq!(by_name.param_value, 10.0);
    let by_index = read(&mut gs, "", by_name.param_index as i16).unwrap();
    assert_eq!(by_index.param_id.to_str().unwrap(), "SIM_F_MAX");
    assert!(read(&mut gs, "NO_SUCH_PARAM", -1).is_none());
    let error = sent!(gs, 1, PARAM_ERROR).pop().expect("a PARAM_ERROR");
    assert_eq!(
        error.error,
        mav::MavParamError::MAV_PARAM_ERROR_DOES_NOT_EXIST
    );
    assert_eq!(error.param_id.to_str().unwrap(), "NO_SUCH_PARAM");

    let set = |gs: &mut Gs, name: &str, value: f32| {
        gs.clear();
        gs.send(
            1,
            &MavMessage::PARAM_SET(mav::PARAM_SET_DATA {
                param_value: value,
                target_system: 2,
                target_component: 1,
                param_id: name.into(),
                param_type: MavParamType::MAV_PARAM_TYPE_REAL32,
            }),
        );
        gs.idle(0.05);
        sent!(gs, 1, PARAM_VALUE)
            .into_iter()
            .map(|v| v.param_value)
            .next()
    };
    let set = |gs: &mut Gs, name: &str, value: f32| set(gs, name, value).expect("PARAM_VALUE");
    // PX4 has no range check: a value is stored and echoed.
    assert_eq!(set(&mut gs, "COM_OF_LOSS_T", 0.25), 0.25);
    assert_eq!(set(&mut gs, "COM_OF_LOSS_T", 1.0), 1.0);
    // What the simulator's physics cannot take comes back unchanged with a STATUSTEXT.
    assert_eq!(set(&mut gs, "COM_OF_LOSS_T", f32::NAN), 1.0);
    assert!(
        gs.statustexts(1)
            .iter()
            .any(|t| t.contains("COM_OF_LOSS_T"))
    );
    assert_eq!(
        set(&mut gs, "MC_YAW_P", 9.0),
        0.8,
        "would destabilize the yaw loop"
    );
    assert_eq!(
        set(&mut gs, "SIM_F_MAX", 2.0),
        10.0,
        "cannot lift the vehicle"
    );
    // The vehicle-model rules are the configuration's (`check_vehicle_model`): attitude loops
    // stable at the physics rate, the yaw gain below K_v,z / I_zz, thrust for the vehicle and
    // its share of the payload. Each refusal says why in one whole STATUSTEXT.
    for (name, value, why) in [
        ("MC_YAW_P", 9.0, "MC_YAW_P: yaw_p must be < Kv,z/Izz = 5.00"),
        (
            "SIM_ATT_KV_Y",
            0.003,
            "SIM_ATT_KV_Y: yaw_p must be < Kv,z/Izz = 0.50",
        ),
        (
            "SIM_ATT_KV_R",
            100.0,
            "SIM_ATT_KV_R: roll loop unstable at this rate",
        ),
        (
            "SIM_F_MAX",
            2.0,
            "SIM_F_MAX: f_max must be > 5.72 N to hover",
        ),
        // Lifts the vehicle alone (m g = 4.90 N), not with its third of the payload.
        (
            "SIM_F_MAX",
            5.0,
            "SIM_F_MAX: f_max must be > 5.72 N to hover",
        ),
    ] {
        let before = read(&mut gs, name, -1).unwrap().param_value;
        assert_eq!(set(&mut gs, name, value), before, "{name} = {value}");
        assert_eq!(gs.statustexts(1), vec![why.to_string()], "{name} = {value}");
    }
    // A value declared with the wrong type is dropped without a reply (MAV_SYS_ID is INT32).
    gs.clear();
    gs.send(
        1,
        &MavMessage::PARAM_SET(mav::PARAM_SET_DATA {
            param_value: 9.0,
            target_system: 2,
            target_component: 1,
            param_id: "MAV_SYS_ID".into(),
            param_type: MavParamType::MAV_PARAM_TYPE_REAL32,
        }),
    );
    gs.idle(0.05);
    assert!(sent!(gs, 1, PARAM_VALUE).is_empty());
    // A boot parameter is stored and echoed, and acts only at the next boot.
    gs.send(
        1,
        &MavMessage::PARAM_SET(mav::PARAM_SET_DATA {
            param_value: f32::from_bits(9),
            target_system: 2,
            target_component: 1,
            param_id: "MAV_SYS_ID".into(),
            param_type: MavParamType::MAV_PARAM_TYPE_INT32,
        }),
    );
    gs.idle(1.1);
    assert_eq!(sent!(gs, 1, PARAM_VALUE)[0].param_value.to_bits(), 9);
    assert_eq!(gs.rx(1).last().unwrap().frame.header.system_id, 2);
    // Accepted values change behaviour: a weaker motor model needs more thrust command.
    let v4 = gs.sim.vehicle(1).inputs.v4;
    assert_eq!(set(&mut gs, "SIM_F_MAX", 8.0), 8.0);
    assert_eq!(gs.sim.vehicle(1).model.f_max_n, 8.0);
    // MPC_THR_HOVER stays: the HOLD controller's integrator finds the new thrust.
    gs.idle(10.0);
    let v4_new = gs.sim.vehicle(1).inputs.v4;
    assert!((v4_new - v4 * 10.0 / 8.0).abs() < 0.01, "{v4} -> {v4_new}");
}

#[test]
fn stock_ground_station_requests_are_answered() {
    let mut gs = hover();
    // AUTOPILOT_VERSION with PX4's capabilities.
    assert_eq!(
        gs.command_ack(
            2,
            MavCmd::MAV_CMD_REQUEST_MESSAGE,
            [148.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
        ),
        Some(MavResult::MAV_RESULT_ACCEPTED)
    );
    let version = sent!(gs, 2, AUTOPILOT_VERSION).into_iter().next().unwrap();
    type C = MavProtocolCapability;
    for c in [
        C::MAV_PROTOCOL_CAPABILITY_MAVLINK2,
        C::MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET,
        C::MAV_PROTOCOL_CAPABILITY_COMMAND_INT,
        C::MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE,
    ] {
        assert!(version.capabilities.contains(c), "{c:?}");
    }
    assert!(
        !version
            .capabilities
            .contains(C::MAV_PROTOCOL_CAPABILITY_FTP)
    );
    // HOME_POSITION below the start position, in local NED.
    gs.clear();
    assert_eq!(
        gs.command_ack(
            2,
            MavCmd::MAV_CMD_REQUEST_MESSAGE,
            [242.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
        ),
        Some(MavResult::MAV_RESULT_ACCEPTED)
    );
    let home = sent!(gs, 2, HOME_POSITION).into_iter().next().unwrap();
    let start = gs.sim.vehicle(2).body.position_m;
    assert!((home.x as f64 - start.y).abs() < 0.01 && (home.y as f64 - start.x).abs() < 0.01);
    assert_eq!(home.z, 0.0);
    assert!((home.latitude as f64 * 1e-7 - 39.9522).abs() < 1e-4);
    // PING request -> reply addressed to the sender.
    gs.clear();
    #[allow(deprecated)]
    let ping = MavMessage::PING(mav::PING_DATA {
        time_usec: 123_456,
        seq: 7,
        target_system: 0,
        target_component: 0,
    });
    gs.send(2, &ping);
    gs.idle(0.02);
    #[allow(deprecated)]
    let reply = sent!(gs, 2, PING).into_iter().next().unwrap();
    #[allow(deprecated)]
    {
        assert_eq!((reply.time_usec, reply.seq), (123_456, 7));
        assert_eq!((reply.target_system, reply.target_component), (255, 190));
    }
    // MAVLink FTP: NAK (opcode 129) with kErrUnknownCommand; ResetSessions is ACKed.
    let ftp = |gs: &mut Gs, opcode: u8| {
        gs.clear();
        let mut payload = [0u8; 251];
        payload[0..2].copy_from_slice(&41u16.to_le_bytes());
        payload[3] = opcode;
        gs.send(
            2,
            &MavMessage::FILE_TRANSFER_PROTOCOL(mav::FILE_TRANSFER_PROTOCOL_DATA {
                target_network: 0,
                target_system: 3,
                target_component: 1,
                payload,
            }),
        );
        gs.idle(0.02);
        sent!(gs, 2, FILE_TRANSFER_PROTOCOL)
            .into_iter()
            .next()
            .unwrap()
    };
    let nak = ftp(&mut gs, 4); // OpenFileRO
    assert_eq!(nak.payload[3], 129);
    assert_eq!(nak.payload[5], 4);
    assert_eq!(nak.payload[4], 1);
    assert_eq!(nak.payload[12], 7);
    assert_eq!(u16::from_le_bytes([nak.payload[0], nak.payload[1]]), 42);
    assert_eq!((nak.target_system, nak.target_component), (255, 190));
    assert_eq!(ftp(&mut gs, 2).payload[3], 128);
    // MISSION_REQUEST_LIST -> an empty mission.
    gs.clear();
    gs.send(
        2,
        &MavMessage::MISSION_REQUEST_LIST(mav::MISSION_REQUEST_LIST_DATA {
            target_system: 3,
            target_component: 1,
            mission_type: mav::MavMissionType::MAV_MISSION_TYPE_FENCE,
        }),
    );
    gs.idle(0.02);
    let count = sent!(gs, 2, MISSION_COUNT).into_iter().next().unwrap();
    assert_eq!(count.count, 0);
    assert_eq!(
        count.mission_type,
        mav::MavMissionType::MAV_MISSION_TYPE_FENCE
    );
    // SYS_STATUS: every present sensor healthy, as a healthy PX4.
    gs.idle(1.1);
    let s = sent!(gs, 2, SYS_STATUS).pop().unwrap();
    type S = MavSysStatusSensor;
    for b in [
        S::MAV_SYS_STATUS_SENSOR_3D_GYRO,
        S::MAV_SYS_STATUS_SENSOR_3D_ACCEL,
        S::MAV_SYS_STATUS_SENSOR_3D_MAG,
        S::MAV_SYS_STATUS_PREARM_CHECK,
        S::MAV_SYS_STATUS_AHRS,
        S::MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS,
    ] {
        assert!(s.onboard_control_sensors_present.contains(b), "{b:?}");
    }
    assert_eq!(
        s.onboard_control_sensors_health,
        s.onboard_control_sensors_present
    );
    assert!(
        s.onboard_control_sensors_enabled
            .contains(S::MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL)
    );
}

#[test]
fn attitude_setpoints_fly_through_the_identified_model() {
    let mut gs = hover();
    gs.stream(1.2, 20.0);
    gs.command(
        1,
        MavCmd::MAV_CMD_DO_SET_MODE,
        mode_params(Px4Mode::Offboard),
    );
    gs.stream(0.1, 20.0);
    assert_eq!(mode_of(&gs, 1), Px4Mode::Offboard);
    // Roll 0.1 rad, pitch -0.05 rad (world frame), through the NED/FRD quaternion.
    let thrust = gs.sim.vehicle(1).inputs.v4 as f32;
    let setpoint = |roll: f64, pitch: f64, yaw: f64| {
        MavMessage::SET_ATTITUDE_TARGET(mav::SET_ATTITUDE_TARGET_DATA {
            q: q_ned_frd(&rotation_from_euler(roll, pitch, yaw)),
            thrust,
            target_system: 2,
            target_component: 1,
            type_mask: AttitudeTargetTypemask::ATTITUDE_TARGET_TYPEMASK_BODY_ROLL_RATE_IGNORE
                | AttitudeTargetTypemask::ATTITUDE_TARGET_TYPEMASK_BODY_PITCH_RATE_IGNORE
                | AttitudeTargetTypemask::ATTITUDE_TARGET_TYPEMASK_BODY_YAW_RATE_IGNORE,
            ..Default::default()
        })
    };
    let fly = |gs: &mut Gs, sp: &MavMessage, secs: f64| {
        gs.run(secs, 0.05, |gs| {
            gs.send(1, sp);
            for i in [0, 2] {
                let h = gs.hover_setpoint(i);
                gs.send(i, &h);
            }
        });
    };
    fly(&mut gs, &setpoint(0.1, -0.05, 0.0), 0.8);
    let (roll, pitch, _) = gs.sim.vehicle(1).body.attitude.euler_angles();
    assert!((roll - 0.1).abs() < 0.005, "roll {roll}");
    assert!((pitch + 0.05).abs() < 0.005, "pitch {pitch}");
    let v = gs.sim.vehicle(1).inputs;
    assert!((v.v4 - f64::from(thrust)).abs() < 1e-6);
    assert!((v.v1 * 0.5 - 0.1).abs() < 1e-6, "v1 = roll_d / alpha_max");
    // Level, yaw 0.3 rad: held through the yaw-rate input.
    fly(&mut gs, &setpoint(0.0, 0.0, 0.3), 5.0);
    let (_, _, yaw) = gs.sim.vehicle(1).body.attitude.euler_angles();
    assert!((yaw - 0.3).abs() < 0.01, "yaw {yaw}");
    // With an attitude, the body yaw rate (type_mask bit 2 clear) is only a feed-forward
    // (PX4: yaw_sp_move_rate): the yaw still goes to the quaternion's.
    let with_rate = |roll_pitch_ignored: bool| {
        let mut mask = AttitudeTargetTypemask::ATTITUDE_TARGET_TYPEMASK_BODY_ROLL_RATE_IGNORE
            | AttitudeTargetTypemask::ATTITUDE_TARGET_TYPEMASK_BODY_PITCH_RATE_IGNORE;
        if !roll_pitch_ignored {
            mask = AttitudeTargetTypemask::ATTITUDE_TARGET_TYPEMASK_ATTITUDE_IGNORE;
        }
        MavMessage::SET_ATTITUDE_TARGET(mav::SET_ATTITUDE_TARGET_DATA {
            q: q_ned_frd(&rotation_from_euler(0.0, 0.0, 0.0)),
            body_yaw_rate: -0.4,
            thrust,
            target_system: 2,
            target_component: 1,
            type_mask: mask,
            ..Default::default()
        })
    };
    fly(&mut gs, &with_rate(true), 5.0);
    let (_, _, yaw) = gs.sim.vehicle(1).body.attitude.euler_angles();
    let yaw_p = SimConfig::default().autopilot.yaw_p;
    let r = gs.sim.vehicle(1).body.rates_world_rad_s().z;
    assert!(r.abs() < 0.01, "no turn: the angle loop holds ({r} rad/s)");
    assert!(
        (yaw - 0.4 / yaw_p).abs() < 0.02,
        "yaw {yaw}: the angle plus the feed-forward over MC_YAW_P"
    );
    // Body rates without an attitude (bit 7 set): FRD yaw rate -0.4 rad/s is +0.4 about up.
    fly(&mut gs, &with_rate(false), 3.0);
    let r = gs.sim.vehicle(1).body.rates_world_rad_s().z;
    assert!((r - 0.4).abs() < 0.05, "yaw rate {r}");
}

#[test]
fn throttle_ignore_means_no_thrust_not_the_previous_one() {
    let mut gs = hover();
    gs.stream(0.2, 20.0);
    assert_eq!(
        gs.command_ack(
            1,
            MavCmd::MAV_CMD_DO_SET_MODE,
            mode_params(Px4Mode::Offboard)
        ),
        Some(MavResult::MAV_RESULT_ACCEPTED)
    );
    let mut sp = gs.hover_setpoint(1);
    if let MavMessage::SET_ATTITUDE_TARGET(s) = &mut sp {
        s.type_mask |= AttitudeTargetTypemask::ATTITUDE_TARGET_TYPEMASK_THROTTLE_IGNORE;
    }
    gs.run(0.2, 0.02, |gs| {
        gs.send(1, &sp);
        for i in [0, 2] {
            let h = gs.hover_setpoint(i);
            gs.send(i, &h);
        }
    });
    assert_eq!(mode_of(&gs, 1), Px4Mode::Offboard);
    assert_eq!(gs.sim.vehicle(1).inputs.v4, 0.0);
}

#[test]
fn arming_rules_and_forced_disarm() {
    let mut gs = hover();
    // Disarm in the air is refused, unless forced; then the vehicle falls.
    assert_eq!(
        gs.command_ack(0, MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, [0.0; 7]),
        Some(MavResult::MAV_RESULT_TEMPORARILY_REJECTED)
    );
    gs.assert_said(0, "Disarming denied: not landed");
    let z0 = gs.sim.vehicle(0).body.position_m.z;
    assert_eq!(
        gs.command_ack(
            0,
            MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
            [0.0, 21196.0, 0.0, 0.0, 0.0, 0.0, 0.0]
        ),
        Some(MavResult::MAV_RESULT_ACCEPTED)
    );
    gs.idle(0.3);
    assert!(!gs.sim.vehicle(0).motors_on);
    assert!(gs.sim.vehicle(0).body.position_m.z < z0 - 0.2);
    assert!(
        !gs.last_heartbeat(0)
            .unwrap()
            .base_mode
            .contains(MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED)
    );
    // Disarmed, any mode change is accepted; arming in LAND is refused, forced or not (PX4
    // runs the checks for every MAVLink arm).
    assert_eq!(
        gs.command_ack(0, MavCmd::MAV_CMD_DO_SET_MODE, mode_params(Px4Mode::Land)),
        Some(MavResult::MAV_RESULT_ACCEPTED)
    );
    for magic in [0.0, 21196.0] {
        gs.clear();
        assert_eq!(
            gs.command_ack(
                0,
                MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
                [1.0, magic, 0.0, 0.0, 0.0, 0.0, 0.0]
            ),
            Some(MavResult::MAV_RESULT_TEMPORARILY_REJECTED)
        );
        assert_eq!(
            gs.statustexts(0),
            vec![
                "Preflight Fail: Mode not suitable for arming".to_string(),
                "Arming denied: Resolve system health failures first".to_string()
            ]
        );
    }
}

#[test]
fn land_brings_the_team_down_and_disarms_on_the_floor() {
    let mut gs = hover();
    for i in 0..3 {
        assert_eq!(
            gs.command_ack(i, MavCmd::MAV_CMD_NAV_LAND, NO_PARAMS),
            Some(MavResult::MAV_RESULT_ACCEPTED)
        );
    }
    gs.idle(1.0);
    let landing = sent!(gs, 0, EXTENDED_SYS_STATE)
        .pop()
        .map(|v| v.landed_state)
        .unwrap();
    assert_eq!(landing, MavLandedState::MAV_LANDED_STATE_LANDING);
    // 2 m at 0.3 m/s, the controller unwinding to low thrust on the floor, PX4's land
    // detector (LNDMC_TRIG_TIME in three steps) and COM_DISARM_LAND = 2 s.
    gs.idle(19.0);
    for i in 0..3 {
        let st = gs.sim.autopilot(i).status();
        assert!(!st.armed, "vehicle {i} disarmed");
        assert!(st.landed);
        assert!(gs.sim.vehicle(i).body.position_m.z.abs() < 0.01);
    }
    let texts = gs.statustexts(0);
    assert!(texts.contains(&"Landing detected".to_string()), "{texts:?}");
    assert!(
        texts.contains(&"Disarmed by landing".to_string()),
        "{texts:?}"
    );
    // Disarmed, the intended mode returns to the last one that does not prevent arming.
    assert_eq!(mode_of(&gs, 0), Px4Mode::Hold);
    // The payload rests on the floor, every cable slack.
    let p = gs.sim.payload().unwrap();
    assert!(p.body.position_m.z.abs() < 0.01);
    assert_eq!(gs.sim.tensions_n(), &[0.0, 0.0, 0.0]);
    let landed = sent!(gs, 0, EXTENDED_SYS_STATE)
        .pop()
        .map(|v| v.landed_state)
        .unwrap();
    assert_eq!(landed, MavLandedState::MAV_LANDED_STATE_ON_GROUND);
    // On the ground a plain disarm/arm is fine.
    assert_eq!(
        gs.command_ack(0, MavCmd::MAV_CMD_DO_SET_MODE, mode_params(Px4Mode::Hold)),
        Some(MavResult::MAV_RESULT_ACCEPTED)
    );
    assert_eq!(
        gs.command_ack(
            0,
            MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
            [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
        ),
        Some(MavResult::MAV_RESULT_ACCEPTED)
    );
    assert_eq!(
        gs.command_ack(0, MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, [0.0; 7]),
        Some(MavResult::MAV_RESULT_ACCEPTED)
    );
}

#[test]
fn a_cut_link_goes_silent_and_deaf_and_offboard_loss_follows() {
    let mut cfg = SimConfig::default();
    cfg.faults.link_cuts.push(LinkCutConfig {
        vehicle: 2,
        at_s: 3.0,
        until_s: Some(6.0),
    });
    let mut gs = hover_with(cfg);
    gs.stream(1.2, 20.0);
    for i in 0..3 {
        gs.command(
            i,
            MavCmd::MAV_CMD_DO_SET_MODE,
            mode_params(Px4Mode::Offboard),
        );
    }
    gs.stream(1.0, 20.0);
    assert!((0..3).all(|i| mode_of(&gs, i) == Px4Mode::Offboard));
    gs.clear();
    gs.stream(2.0, 20.0); // t = 2.2 .. 4.2: the cut starts at 3.0
    let after_cut = |gs: &Gs, i: usize| gs.rx(i).filter(|r| r.t > 3.01).count();
    assert_eq!(after_cut(&gs, 2), 0, "vehicle 2 is silent");
    assert!(after_cut(&gs, 1) > 30, "the others are not");
    assert_eq!(
        mode_of(&gs, 2),
        Px4Mode::Hold,
        "its setpoints stopped arriving at 3.0"
    );
    assert_eq!(mode_of(&gs, 1), Px4Mode::Offboard);
    gs.stream(2.0, 20.0); // past 6.0: restored
    assert!(gs.rx(2).any(|r| r.t > 6.0));
    // Scripted cut through the API.
    gs.sim.set_link_cut(0, true);
    gs.clear();
    gs.stream(1.5, 20.0);
    assert_eq!(gs.rx(0).count(), 0);
    assert_eq!(mode_of(&gs, 0), Px4Mode::Hold);
}

#[test]
fn packet_loss_drops_about_the_configured_share() {
    let mut cfg = SimConfig::default();
    cfg.faults.packet_loss = vec![0.0, 0.3];
    let mut gs = hover_with(cfg);
    gs.idle(10.0);
    let n0 = gs.rx(0).count() as f64;
    let n1 = gs.rx(1).count() as f64;
    let kept = n1 / n0;
    assert!((kept - 0.7).abs() < 0.05, "kept {kept}");
}

#[test]
fn command_link_rate_and_latency_delay_setpoints() {
    let mut cfg = SimConfig::default();
    cfg.link.command_latency_s = 0.1;
    cfg.link.command_rate_hz = 20.0;
    let mut gs = hover_with(cfg);
    gs.stream(1.3, 50.0);
    gs.command(
        0,
        MavCmd::MAV_CMD_DO_SET_MODE,
        mode_params(Px4Mode::Offboard),
    );
    gs.stream(0.3, 50.0);
    assert_eq!(mode_of(&gs, 0), Px4Mode::Offboard);
    // A thrust step: applied no earlier than the latency, at the next 20 Hz link sample.
    let base = gs.sim.vehicle(0).inputs.v4;
    let mut sp = gs.hover_setpoint(0);
    if let MavMessage::SET_ATTITUDE_TARGET(s) = &mut sp {
        s.thrust = (base + 0.05) as f32;
    }
    let t_send = gs.sim.time_s();
    let mut t_applied = None;
    for _ in 0..400 {
        gs.send(0, &sp);
        gs.sim.step(1e-3);
        if t_applied.is_none() && (gs.sim.vehicle(0).inputs.v4 - (base + 0.05)).abs() < 1e-6 {
            t_applied = Some(gs.sim.time_s());
        }
    }
    let delay = t_applied.unwrap() - t_send;
    assert!(
        (0.1..=0.1 + 0.05 + 0.005).contains(&delay),
        "applied after {delay} s"
    );
}

#[test]
fn motion_capture_streams_every_body_at_100_hz() {
    let mut gs = hover();
    gs.idle(1.0);
    let mocap: Vec<_> = gs
        .log
        .iter()
        .filter(|r| r.from == Destination::Mocap)
        .collect();
    for comp in [1u8, 2, 3, 100] {
        let n = mocap
            .iter()
            .filter(|r| r.frame.header.component_id == comp && r.frame.header.system_id == 250)
            .count();
        assert!((99..=101).contains(&n), "component {comp}: {n}");
    }
    let last = mocap
        .iter()
        .rev()
        .find_map(|r| match &r.frame.message {
            MavMessage::ODOMETRY(o) if r.frame.header.component_id == 100 => Some(o.clone()),
            _ => None,
        })
        .unwrap();
    let p = gs.sim.payload().unwrap().body;
    let w = world_from_ned(&Vector3::new(last.x as f64, last.y as f64, last.z as f64));
    assert!((w - p.position_m).norm() < 1e-4);
    let r = world_flu_from_q_ned_frd(last.q).unwrap();
    let a = rotation_angle_between(&r, &p.attitude.to_rotation_matrix());
    assert!(a < 1e-4, "{a} {:?} {:?}", last.q, p.attitude);
    assert_eq!(last.frame_id, mav::MavFrame::MAV_FRAME_LOCAL_NED);
    assert_eq!(last.child_frame_id, mav::MavFrame::MAV_FRAME_BODY_FRD);
}

#[test]
fn motion_capture_noise_and_latency_are_applied() {
    let mut cfg = SimConfig::default();
    cfg.mocap.noise_position_m = 0.002;
    cfg.mocap.latency_s = 0.02;
    let mut gs = hover_with(cfg);
    gs.idle(2.0);
    let truth = gs.sim.payload().unwrap().body.position_m;
    let samples: Vec<_> = gs
        .log
        .iter()
        .filter(|r| r.from == Destination::Mocap && r.frame.header.component_id == 100)
        .filter_map(|r| match &r.frame.message {
            MavMessage::ODOMETRY(o) => Some((r.t, o.clone())),
            _ => None,
        })
        .collect();
    let errs: Vec<f64> = samples
        .iter()
        .map(|(_, o)| world_from_ned(&Vector3::new(o.x as f64, o.y as f64, o.z as f64)).x - truth.x)
        .collect();
    let sd = (errs.iter().map(|e| e * e).sum::<f64>() / errs.len() as f64).sqrt();
    assert!((sd - 0.002).abs() < 0.0005, "noise sd {sd}");
    for (t, o) in &samples {
        let capture = o.time_usec as f64 * 1e-6;
        assert!(t - capture >= 0.02 - 1e-6, "sent {t} for capture {capture}");
    }
    assert!((samples[0].1.pose_covariance[0] - 4e-6).abs() < 1e-9);
}
