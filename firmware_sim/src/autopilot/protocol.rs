//! Incoming MAVLink, as PX4's mavlink_receiver and commander handle it: commands (with PX4's
//! result codes and STATUSTEXTs), mode changes, setpoints, vision odometry, the EKF origin,
//! parameters, ping, FTP, the mission list.
//!
//! Stock ground stations still use messages and commands the dialect marks deprecated (PING,
//! SET_MODE, REQUEST_AUTOPILOT_CAPABILITIES, GET_HOME_POSITION, ...), and PX4 still answers
//! them, so this module does too.
#![allow(deprecated)]

use super::Autopilot;
use super::estimator::{GeoOrigin, VisionSample};
use super::modes::{ModeRequest, NavState};
use super::params::{Param, ParamKind, SetRefusal, decode_wire_value, model_with};
use super::streams::Message;
use crate::config::check_vehicle_model;
use skyhook_core::frames::{world_flu_from_q_ned_frd, world_from_ned};
use skyhook_core::link::common::{
    self, COMMAND_ACK_DATA, COMMAND_INT_DATA, COMMAND_LONG_DATA, MavCmd, MavEstimatorType,
    MavFrame, MavParamError, MavParamType, MavResult, MavSeverity, MavType,
};
use skyhook_core::link::mavlink::MessageData;
use skyhook_core::link::{DecodeError, Frame, MavMessage};

/// PX4's magic param2 of MAV_CMD_COMPONENT_ARM_DISARM that forces the action.
const FORCE_MAGIC: i64 = 21196;
/// Offset of `command` (u16) in both COMMAND_LONG and COMMAND_INT payloads.
const COMMAND_OFFSET: usize = 28;
/// MAV_COMP_ID_MISSIONPLANNER: refused mode changes from it get a STATUSTEXT.
const MISSION_PLANNER: u8 = 190;
/// The name of PX4's parameter-set hash (mavlink_parameters.cpp).
const HASH_CHECK: &str = "_HASH_CHECK";

/// MAVLink FTP opcodes and error codes used here.
const FTP_TERMINATE_SESSION: u8 = 1;
const FTP_RESET_SESSIONS: u8 = 2;
const FTP_ACK: u8 = 128;
const FTP_NAK: u8 = 129;
const FTP_ERR_UNKNOWN_COMMAND: u8 = 7;

/// The sender of a frame, where replies are addressed.
#[derive(Debug, Clone, Copy)]
pub(super) struct Sender {
    pub(super) system_id: u8,
    pub(super) component_id: u8,
}

impl Autopilot {
    /// mavlink_receiver `evaluate_target_ok`: the two capability requests also take system 0,
    /// every other command needs this system and this component or 0.
    fn command_target_ok(&self, cmd: MavCmd, system: u8, component: u8) -> bool {
        match cmd {
            MavCmd::MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES
            | MavCmd::MAV_CMD_REQUEST_PROTOCOL_VERSION => system == 0 || system == self.system_id,
            _ => system == self.system_id && (component == self.component_id || component == 0),
        }
    }

    /// This system (or 0) and this component (or 0).
    fn addressed_or_broadcast(&self, system: u8, component: u8) -> bool {
        (system == self.system_id || system == 0)
            && (component == self.component_id || component == 0)
    }

    /// Exactly this system, and this component or 0 (the parameter protocol).
    fn addressed_exactly(&self, system: u8, component: u8) -> bool {
        system == self.system_id && (component == self.component_id || component == 0)
    }

    pub(super) fn ack(&mut self, command: MavCmd, result: MavResult, to: Sender) {
        let msg = MavMessage::COMMAND_ACK(common::COMMAND_ACK_DATA {
            command,
            result,
            progress: 0,
            result_param2: 0,
            target_system: to.system_id,
            target_component: to.component_id,
        });
        self.send(&msg);
    }
}

/// A COMMAND_LONG or COMMAND_INT as its command, its seven parameters and its target (system,
/// component). COMMAND_INT's x and y are degrees * 1e7 (params 5 and 6 / 1e7, both NaN when
/// both are INT32_MAX), as PX4's MavlinkReceiver::handle_message_command_int
/// (src/modules/mavlink/mavlink_receiver.cpp).
fn received_command(msg: &MavMessage) -> Option<(MavCmd, [f32; 7], (u8, u8))> {
    match msg {
        MavMessage::COMMAND_LONG(c) => Some((
            c.command,
            [
                c.param1, c.param2, c.param3, c.param4, c.param5, c.param6, c.param7,
            ],
            (c.target_system, c.target_component),
        )),
        MavMessage::COMMAND_INT(c) => Some((
            c.command,
            {
                let (x, y) = if c.x == i32::MAX && c.y == i32::MAX {
                    (f32::NAN, f32::NAN)
                } else {
                    ((f64::from(c.x) / 1e7) as f32, (f64::from(c.y) / 1e7) as f32)
                };
                [c.param1, c.param2, c.param3, c.param4, x, y, c.z]
            },
            (c.target_system, c.target_component),
        )),
        _ => None,
    }
}

/// Dispatches one frame received at `now_s`.
pub(super) fn handle_frame(ap: &mut Autopilot, now_s: f64, frame: &Frame) {
    let from = Sender {
        system_id: frame.header.system_id.min(255) as u8,
        component_id: frame.header.component_id,
    };
    if let Some((cmd, p, target)) = received_command(&frame.message) {
        command(ap, now_s, cmd, p, target, from);
        return;
    }
    match &frame.message {
        MavMessage::PING(p) => ping(ap, p, from),
        MavMessage::HEARTBEAT(h) if h.mavtype == MavType::MAV_TYPE_GCS => {
            ap.link.last_gcs_heartbeat_s = Some(now_s);
        }
        // Handled as DO_SET_MODE by the commander, for this system or all.
        MavMessage::SET_MODE(m) if m.target_system == ap.system_id || m.target_system == 0 => {
            let px4 = skyhook_core::link::px4::Px4Mode::from_custom_mode(m.custom_mode);
            let (main, sub) = px4.main_sub();
            let result = set_mode(ap, now_s, m.base_mode.bits(), main, sub, from);
            ap.ack(MavCmd::MAV_CMD_DO_SET_MODE, result, from);
        }
        MavMessage::SET_ATTITUDE_TARGET(s)
            if ap.addressed_or_broadcast(s.target_system, s.target_component) =>
        {
            ap.offboard.on_attitude_target(now_s, s);
        }
        MavMessage::ODOMETRY(o) => odometry(ap, now_s, o),
        MavMessage::SET_GPS_GLOBAL_ORIGIN(o) => {
            if o.target_system == ap.system_id {
                ap.estimator.set_origin(GeoOrigin {
                    lat_deg: f64::from(o.latitude) * 1e-7,
                    lon_deg: f64::from(o.longitude) * 1e-7,
                    alt_m: f64::from(o.altitude) * 1e-3,
                });
            }
            // PX4 answers with GPS_GLOBAL_ORIGIN whatever the target, once it has one.
            if let Some(msg) = ap.message(Message::GpsGlobalOrigin, now_s) {
                ap.send(&msg);
            }
        }
        MavMessage::PARAM_REQUEST_LIST(r)
            if ap.addressed_exactly(r.target_system, r.target_component) =>
        {
            send_hash_check(ap);
            for &p in Param::ALL {
                send_param(ap, p);
            }
        }
        MavMessage::PARAM_REQUEST_READ(r)
            if ap.addressed_exactly(r.target_system, r.target_component) =>
        {
            param_read(ap, r, from);
        }
        MavMessage::PARAM_SET(s) if ap.addressed_exactly(s.target_system, s.target_component) => {
            param_set(ap, s, from);
        }
        MavMessage::FILE_TRANSFER_PROTOCOL(f)
            if ap.addressed_or_broadcast(f.target_system, f.target_component) =>
        {
            ftp_reply(ap, &f.payload, from);
        }
        MavMessage::MISSION_REQUEST_LIST(r)
            if ap.addressed_or_broadcast(r.target_system, r.target_component) =>
        {
            let reply = MavMessage::MISSION_COUNT(common::MISSION_COUNT_DATA {
                count: 0,
                target_system: from.system_id,
                target_component: from.component_id,
                mission_type: r.mission_type,
                opaque_id: 0,
            });
            ap.send(&reply);
        }
        _ => {}
    }
}

/// A ping request (target 0/0) is answered, addressed to its sender.
fn ping(ap: &mut Autopilot, p: &common::PING_DATA, from: Sender) {
    if p.target_system == 0 && p.target_component == 0 {
        let reply = MavMessage::PING(common::PING_DATA {
            time_usec: p.time_usec,
            seq: p.seq,
            target_system: from.system_id,
            target_component: from.component_id,
        });
        ap.send(&reply);
    }
}

/// ODOMETRY on the vehicle's link (mavlink_receiver `handle_message_odometry`): LOCAL_NED or
/// LOCAL_FRD only; VISION, VIO and UNKNOWN are external vision for EKF2, MOCAP is published
/// as mocap odometry, which EKF2 does not fuse. Velocity only with child frame BODY_FRD.
fn odometry(ap: &mut Autopilot, now_s: f64, o: &common::ODOMETRY_DATA) {
    if !matches!(
        o.frame_id,
        MavFrame::MAV_FRAME_LOCAL_NED | MavFrame::MAV_FRAME_LOCAL_FRD
    ) {
        ap.estimator.count_bad_frame();
        return;
    }
    match o.estimator_type {
        MavEstimatorType::MAV_ESTIMATOR_TYPE_VISION
        | MavEstimatorType::MAV_ESTIMATOR_TYPE_VIO
        | MavEstimatorType::MAV_ESTIMATOR_TYPE_UNKNOWN => {}
        MavEstimatorType::MAV_ESTIMATOR_TYPE_MOCAP => {
            ap.estimator.count_mocap();
            return;
        }
        _ => {
            ap.estimator.count_bad_frame();
            return;
        }
    }
    let Some(rot) = world_flu_from_q_ned_frd(o.q) else {
        ap.estimator.count_bad_frame();
        return;
    };
    let position = world_from_ned(&nalgebra::Vector3::new(
        f64::from(o.x),
        f64::from(o.y),
        f64::from(o.z),
    ));
    let velocity = (o.child_frame_id == MavFrame::MAV_FRAME_BODY_FRD).then(|| {
        let v_frd = nalgebra::Vector3::new(f64::from(o.vx), f64::from(o.vy), f64::from(o.vz));
        let ned_from_frd = skyhook_core::frames::ned_frd_from_world_flu(&rot);
        world_from_ned(&(ned_from_frd * v_frd))
    });
    let sample = VisionSample {
        position_m: position,
        attitude: nalgebra::UnitQuaternion::from_rotation_matrix(&rot),
        velocity_m_s: velocity.filter(|v| v.iter().all(|x| x.is_finite())),
    };
    ap.on_vision(now_s, &sample);
}

/// A frame that passed its checksum but did not decode (e.g. a COMMAND_LONG whose command id
/// the dialect lacks, which still gets its UNSUPPORTED ack, or FAILED when misaddressed).
pub(super) fn handle_undecodable(ap: &mut Autopilot, error: &DecodeError) {
    let DecodeError::BadPayload {
        header,
        message_id,
        payload,
        ..
    } = error
    else {
        return;
    };
    if *message_id != COMMAND_LONG_DATA::ID && *message_id != COMMAND_INT_DATA::ID {
        return;
    }
    // MAVLink 2 truncates trailing zeros: read missing bytes as zero.
    let byte = |i: usize| payload.get(i).copied().unwrap_or(0);
    let command = u16::from_le_bytes([byte(COMMAND_OFFSET), byte(COMMAND_OFFSET + 1)]);
    let (target_system, target_component) = (byte(COMMAND_OFFSET + 2), byte(COMMAND_OFFSET + 3));
    let ours = target_system == ap.system_id
        && (target_component == ap.component_id || target_component == 0);
    let result = if ours {
        MavResult::MAV_RESULT_UNSUPPORTED
    } else {
        MavResult::MAV_RESULT_FAILED
    };
    let c = command.to_le_bytes();
    let ack = [
        c[0],
        c[1],
        result as u8,
        0,
        0,
        0,
        0,
        0,
        header.system_id.min(255) as u8,
        header.component_id,
    ];
    let mut out = Vec::new();
    if ap
        .encoder
        .encode_raw_into(COMMAND_ACK_DATA::ID, &ack, &mut out)
        .is_ok()
    {
        ap.link.outbox.push(out);
    }
}

/// Executes a command and acknowledges it; a command for another target gets FAILED.
fn command(
    ap: &mut Autopilot,
    now_s: f64,
    cmd: MavCmd,
    p: [f32; 7],
    target: (u8, u8),
    from: Sender,
) {
    use MavResult::*;
    if !ap.command_target_ok(cmd, target.0, target.1) {
        ap.ack(cmd, MAV_RESULT_FAILED, from);
        return;
    }
    let result = match cmd {
        MavCmd::MAV_CMD_COMPONENT_ARM_DISARM => arm_disarm(ap, now_s, p[0], p[1]),
        MavCmd::MAV_CMD_DO_SET_MODE => {
            let byte = |v: f32| v.round().clamp(0.0, 255.0) as u8;
            if p[..3].iter().all(|v| v.is_finite()) {
                set_mode(ap, now_s, byte(p[0]), byte(p[1]), byte(p[2]), from)
            } else {
                MAV_RESULT_DENIED
            }
        }
        MavCmd::MAV_CMD_NAV_LAND => request_mode(ap, now_s, NavState::Land, from),
        MavCmd::MAV_CMD_NAV_TAKEOFF => takeoff(ap, now_s, p[6], from),
        MavCmd::MAV_CMD_NAV_RETURN_TO_LAUNCH => request_mode(ap, now_s, NavState::Return, from),
        MavCmd::MAV_CMD_DO_FLIGHTTERMINATION => flight_termination(ap, now_s, p[0], from),
        MavCmd::MAV_CMD_REQUEST_MESSAGE => {
            let id = p[0].round();
            if (0.0..65_536.0).contains(&id) {
                request_message(ap, now_s, id as u32)
            } else {
                MAV_RESULT_DENIED
            }
        }
        MavCmd::MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES => {
            request_message(ap, now_s, Message::AutopilotVersion.id())
        }
        MavCmd::MAV_CMD_GET_HOME_POSITION => request_message(ap, now_s, Message::HomePosition.id()),
        MavCmd::MAV_CMD_REQUEST_PROTOCOL_VERSION => {
            request_message(ap, now_s, Message::ProtocolVersion.id())
        }
        MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL => {
            let id = p[0].round();
            let ok = (0.0..65_536.0).contains(&id)
                && ap
                    .streams
                    .set_interval(id as u32, p[1], ap.vehicle.rate_hz, now_s)
                    .is_ok();
            if ok {
                MAV_RESULT_ACCEPTED
            } else {
                MAV_RESULT_FAILED
            }
        }
        MavCmd::MAV_CMD_GET_MESSAGE_INTERVAL => {
            let id = p[0].round();
            if (0.0..65_536.0).contains(&id) {
                let msg = MavMessage::MESSAGE_INTERVAL(common::MESSAGE_INTERVAL_DATA {
                    interval_us: ap.streams.interval_us(id as u32),
                    message_id: id as u16,
                });
                ap.send(&msg);
            }
            MAV_RESULT_ACCEPTED
        }
        _ => MAV_RESULT_UNSUPPORTED,
    };
    ap.ack(cmd, result, from);
}

/// MAV_CMD_REQUEST_MESSAGE: the message once, ACCEPTED; DENIED when the vehicle does not know
/// it or has nothing to send (no home yet, no origin yet, ...).
fn request_message(ap: &mut Autopilot, now_s: f64, id: u32) -> MavResult {
    match Message::from_id(id).and_then(|m| ap.message(m, now_s)) {
        Some(msg) => {
            ap.send(&msg);
            MavResult::MAV_RESULT_ACCEPTED
        }
        None => MavResult::MAV_RESULT_DENIED,
    }
}

/// MAV_CMD_COMPONENT_ARM_DISARM as Commander handles it: from MAVLink the checks always run
/// (a forced arm does not skip them); a forced disarm does not need the land detector.
fn arm_disarm(ap: &mut Autopilot, now_s: f64, action: f32, magic: f32) -> MavResult {
    use MavResult::*;
    let forced = magic.is_finite() && magic.round() as i64 == FORCE_MAGIC;
    let action = if action.is_finite() {
        Some(action.round() as i64)
    } else {
        None
    };
    match action {
        Some(1) => {
            if ap.modes.armed() {
                return MAV_RESULT_ACCEPTED;
            }
            let cond = ap.conditions(now_s);
            match ap.modes.arm_check(ap.nav_state, &cond) {
                Ok(()) => {
                    ap.arm(now_s);
                    MAV_RESULT_ACCEPTED
                }
                Err(refusal) => {
                    ap.statustext(
                        MavSeverity::MAV_SEVERITY_CRITICAL,
                        &format!("Preflight Fail: {}", refusal.message()),
                    );
                    ap.statustext(
                        MavSeverity::MAV_SEVERITY_CRITICAL,
                        "Arming denied: Resolve system health failures first",
                    );
                    MAV_RESULT_TEMPORARILY_REJECTED
                }
            }
        }
        Some(0) => {
            if !ap.modes.armed() {
                return MAV_RESULT_ACCEPTED;
            }
            let land = ap.land.state();
            if forced || land.landed || land.maybe_landed {
                ap.disarm("external command");
                MAV_RESULT_ACCEPTED
            } else {
                ap.statustext(
                    MavSeverity::MAV_SEVERITY_CRITICAL,
                    "Disarming denied: not landed",
                );
                MAV_RESULT_TEMPORARILY_REJECTED
            }
        }
        _ => {
            ap.statustext(
                MavSeverity::MAV_SEVERITY_CRITICAL,
                &format!(
                    "Unsupported ARM_DISARM param: {:.3}",
                    action.map_or(f64::NAN, |a| a as f64)
                ),
            );
            MAV_RESULT_UNSUPPORTED
        }
    }
}

/// MAV_CMD_DO_SET_MODE (base mode, main mode, sub mode), as Commander decodes it.
fn set_mode(
    ap: &mut Autopilot,
    now_s: f64,
    base: u8,
    main: u8,
    sub: u8,
    from: Sender,
) -> MavResult {
    match NavState::from_set_mode(base, main, sub) {
        ModeRequest::Mode(nav) => request_mode(ap, now_s, nav, from),
        ModeRequest::Nothing => MavResult::MAV_RESULT_ACCEPTED,
        ModeRequest::UnsupportedAuto => {
            ap.statustext(MavSeverity::MAV_SEVERITY_CRITICAL, "Unsupported auto mode");
            MavResult::MAV_RESULT_TEMPORARILY_REJECTED
        }
    }
}

/// A user mode change (UserModeIntention::change), refused with TEMPORARILY_REJECTED and, for
/// a mission planner, Commander's printRejectMode STATUSTEXT at most once a second.
fn request_mode(ap: &mut Autopilot, now_s: f64, nav: NavState, from: Sender) -> MavResult {
    let cond = ap.conditions(now_s);
    match ap.modes.request(nav, ap.nav_state, &cond) {
        Ok(()) => {
            ap.link.intention_updated = true;
            MavResult::MAV_RESULT_ACCEPTED
        }
        Err(_) => {
            let quiet = ap
                .link
                .last_reject_print_s
                .is_some_and(|t| now_s - t <= 1.0);
            if from.component_id == MISSION_PLANNER && !quiet {
                ap.link.last_reject_print_s = Some(now_s);
                ap.statustext(
                    MavSeverity::MAV_SEVERITY_CRITICAL,
                    &format!("Switching to {} is currently not available", nav.name()),
                );
            }
            MavResult::MAV_RESULT_TEMPORARILY_REJECTED
        }
    }
}

/// MAV_CMD_NAV_TAKEOFF: AUTO.TAKEOFF to param7 (AMSL, with an origin) or MIS_TAKEOFF_ALT above
/// home.
fn takeoff(ap: &mut Autopilot, now_s: f64, altitude_amsl_m: f32, from: Sender) -> MavResult {
    let result = request_mode(ap, now_s, NavState::Takeoff, from);
    if result == MavResult::MAV_RESULT_ACCEPTED {
        ap.flight.takeoff_target_z_m = match ap.estimator.origin() {
            Some(o) if altitude_amsl_m.is_finite() => Some(f64::from(altitude_amsl_m) - o.alt_m),
            _ => None,
        };
    }
    result
}

/// MAV_CMD_DO_FLIGHTTERMINATION: param1 > 0.5 terminates an armed vehicle; else DENIED.
fn flight_termination(ap: &mut Autopilot, now_s: f64, p1: f32, from: Sender) -> MavResult {
    if p1 > 0.5 && ap.modes.armed() {
        request_mode(ap, now_s, NavState::Termination, from)
    } else {
        MavResult::MAV_RESULT_DENIED
    }
}

fn send_param(ap: &mut Autopilot, p: Param) {
    let msg = MavMessage::PARAM_VALUE(common::PARAM_VALUE_DATA {
        param_value: ap.params.wire_value(p),
        param_count: Param::ALL.len() as u16,
        param_index: p.index() as u16,
        param_id: p.name().into(),
        param_type: match p.kind() {
            ParamKind::Real => MavParamType::MAV_PARAM_TYPE_REAL32,
            ParamKind::Int => MavParamType::MAV_PARAM_TYPE_INT32,
        },
    });
    ap.send(&msg);
}

/// The `_HASH_CHECK` pseudo-parameter PX4 sends before the list: a hash of every name and
/// value, so a ground station can tell its cached copy is current.
fn send_hash_check(ap: &mut Autopilot) {
    let mut h: u32 = 0x811c_9dc5;
    for &p in Param::ALL {
        let bits = ap.params.wire_value(p).to_bits().to_le_bytes();
        for b in p.name().bytes().chain(bits) {
            h = (h ^ u32::from(b)).wrapping_mul(0x0100_0193);
        }
    }
    let msg = MavMessage::PARAM_VALUE(common::PARAM_VALUE_DATA {
        param_value: f32::from_bits(h),
        param_count: Param::ALL.len() as u16,
        param_index: u16::MAX,
        param_id: HASH_CHECK.into(),
        param_type: MavParamType::MAV_PARAM_TYPE_UINT32,
    });
    ap.send(&msg);
}

fn param_error(ap: &mut Autopilot, name: &str, index: i16, error: MavParamError, to: Sender) {
    let msg = MavMessage::PARAM_ERROR(common::PARAM_ERROR_DATA {
        param_index: index,
        target_system: to.system_id,
        target_component: to.component_id,
        param_id: name.into(),
        error,
    });
    ap.send(&msg);
}

fn param_read(ap: &mut Autopilot, r: &common::PARAM_REQUEST_READ_DATA, from: Sender) {
    let name = r.param_id.to_str().unwrap_or("");
    let p = if r.param_index >= 0 {
        Param::ALL.get(r.param_index as usize).copied()
    } else {
        Param::by_name(name)
    };
    match p {
        Some(p) => send_param(ap, p),
        None => param_error(
            ap,
            name,
            r.param_index,
            MavParamError::MAV_PARAM_ERROR_DOES_NOT_EXIST,
            from,
        ),
    }
}

fn param_set(ap: &mut Autopilot, s: &common::PARAM_SET_DATA, from: Sender) {
    let name = s.param_id.to_str().unwrap_or("");
    let Some(p) = Param::by_name(name) else {
        param_error(
            ap,
            name,
            -1,
            MavParamError::MAV_PARAM_ERROR_DOES_NOT_EXIST,
            from,
        );
        return;
    };
    let declared = match s.param_type {
        MavParamType::MAV_PARAM_TYPE_REAL32 => Some(ParamKind::Real),
        MavParamType::MAV_PARAM_TYPE_INT32 => Some(ParamKind::Int),
        _ => None,
    };
    if declared != Some(p.kind()) {
        // PX4: "param types mismatch", the set is dropped.
        return;
    }
    let value = decode_wire_value(s.param_value, p.kind() == ParamKind::Int);
    match set_param(ap, p, value) {
        Ok(()) => {}
        Err(SetRefusal::NotFinite) => ap.statustext(
            MavSeverity::MAV_SEVERITY_WARNING,
            &format!("{}: {value} is not a number", p.name()),
        ),
        Err(SetRefusal::Model(problem)) => ap.statustext(
            MavSeverity::MAV_SEVERITY_WARNING,
            &format!("{}: {problem}", p.name()),
        ),
    }
    send_param(ap, p);
}

/// Checks and applies a parameter value: finite, and identified-model values (and MC_YAW_P)
/// keep the vehicle flyable and the integrator stable ([`check_vehicle_model`]).
fn set_param(ap: &mut Autopilot, p: Param, value: f64) -> Result<(), SetRefusal> {
    if !value.is_finite() {
        return Err(SetRefusal::NotFinite);
    }
    if p.is_model() || p == Param::McYawP {
        let m = model_with(&ap.vehicle.model, p, value);
        let yaw_p = if p == Param::McYawP {
            value
        } else {
            ap.params.get(Param::McYawP)
        };
        let v = &ap.vehicle;
        check_vehicle_model(&m, yaw_p, v.payload_mass_kg, v.cables, v.physics_dt_s)
            .map_err(SetRefusal::Model)?;
        if p.is_model() {
            ap.vehicle.model = m;
            ap.vehicle.model_dirty = true;
        }
    }
    ap.params.set(p, value);
    Ok(())
}

/// MAVLink FTP is not implemented: every request gets a NAK with kErrUnknownCommand, except
/// ResetSessions / TerminateSession (nothing to reset), which get an ACK so clients that reset
/// after a NAK do not loop. Replies (ACK/NAK) are never answered.
fn ftp_reply(ap: &mut Autopilot, request: &[u8; 251], to: Sender) {
    let opcode = request[3];
    if opcode == FTP_ACK || opcode == FTP_NAK {
        return;
    }
    let seq = u16::from_le_bytes([request[0], request[1]]).wrapping_add(1);
    let mut payload = [0u8; 251];
    payload[0..2].copy_from_slice(&seq.to_le_bytes());
    payload[2] = request[2];
    payload[5] = opcode;
    if opcode == FTP_RESET_SESSIONS || opcode == FTP_TERMINATE_SESSION {
        payload[3] = FTP_ACK;
    } else {
        payload[3] = FTP_NAK;
        payload[4] = 1;
        payload[12] = FTP_ERR_UNKNOWN_COMMAND;
    }
    let msg = MavMessage::FILE_TRANSFER_PROTOCOL(common::FILE_TRANSFER_PROTOCOL_DATA {
        target_network: 0,
        target_system: to.system_id,
        target_component: to.component_id,
        payload,
    });
    ap.send(&msg);
}
