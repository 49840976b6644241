//! Incoming MAVLink: commands, setpoints, parameters, ping, FTP, mission list.
//!
//! Stock ground stations still use messages and commands the dialect marks deprecated (PING,
//! SET_MODE, REQUEST_AUTOPILOT_CAPABILITIES, GET_HOME_POSITION, ...), and PX4 still answers
//! them, so this module does too.
#![allow(deprecated)]

use super::params::{Param, ParamKind, decode_wire_value};
use super::{AttitudeSetpoint, Autopilot, VehicleEstimate, YawSetpoint};
use crate::config::check_vehicle_model;
use skyhook_core::frames::world_flu_from_q_ned_frd;
use skyhook_core::link::common::{
    self, AUTOPILOT_VERSION_DATA, AttitudeTargetTypemask, COMMAND_ACK_DATA, COMMAND_INT_DATA,
    COMMAND_LONG_DATA, HOME_POSITION_DATA, MESSAGE_INTERVAL_DATA, MavCmd, MavParamType, MavResult,
    MavSeverity, PROTOCOL_VERSION_DATA,
};
use skyhook_core::link::mavlink::{Message, MessageData};
use skyhook_core::link::px4::Px4Mode;
use skyhook_core::link::{DecodeError, Frame, MavMessage};

/// PX4's magic param2 of MAV_CMD_COMPONENT_ARM_DISARM that forces the action.
const FORCE_MAGIC: f32 = 21196.0;
/// Offset of `command` (u16) in both COMMAND_LONG and COMMAND_INT payloads.
const COMMAND_OFFSET: usize = 28;

/// MAVLink FTP opcodes and error codes used here.
const FTP_TERMINATE_SESSION: u8 = 1;
const FTP_RESET_SESSIONS: u8 = 2;
const FTP_ACK: u8 = 128;
const FTP_NAK: u8 = 129;
const FTP_ERR_UNKNOWN_COMMAND: u8 = 7;

/// The sender of a frame, where replies are addressed.
#[derive(Debug, Clone, Copy)]
struct Sender {
    system_id: u8,
    component_id: u8,
}

impl Autopilot {
    /// True when a message addressed to (`system`, `component`) is for this autopilot.
    fn addressed(&self, system: u8, component: u8) -> bool {
        system == self.system_id && (component == self.component_id || component == 0)
    }

    /// Like [`Autopilot::addressed`], also accepting the broadcast system id 0.
    fn addressed_or_broadcast(&self, system: u8, component: u8) -> bool {
        (system == self.system_id || system == 0)
            && (component == self.component_id || component == 0)
    }

    fn ack(&mut self, command: MavCmd, result: MavResult, to: Sender) {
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

/// Dispatches one frame.
pub(super) fn handle_frame(ap: &mut Autopilot, now_s: f64, frame: &Frame, est: &VehicleEstimate) {
    let from = Sender {
        system_id: frame.header.system_id.min(255) as u8,
        component_id: frame.header.component_id,
    };
    let msg = &frame.message;
    if let MavMessage::PING(p) = msg {
        // A ping request (target 0/0) is answered, addressed to its sender.
        if p.target_system == 0 && p.target_component == 0 {
            let reply = MavMessage::PING(common::PING_DATA {
                time_usec: p.time_usec,
                seq: p.seq,
                target_system: from.system_id,
                target_component: from.component_id,
            });
            ap.send(&reply);
        }
        return;
    }
    // Commands and mode changes must name this system; the other requests may be broadcast.
    if let Some(system) = msg.target_system_id() {
        let component = msg.target_component_id().unwrap_or(0);
        let strict = matches!(
            msg,
            MavMessage::COMMAND_LONG(_) | MavMessage::COMMAND_INT(_) | MavMessage::SET_MODE(_)
        );
        let ours = if strict {
            ap.addressed(system, component)
        } else {
            ap.addressed_or_broadcast(system, component)
        };
        if !ours {
            return;
        }
    }
    match msg {
        MavMessage::COMMAND_LONG(c) => {
            let p = [
                c.param1, c.param2, c.param3, c.param4, c.param5, c.param6, c.param7,
            ];
            command(ap, now_s, c.command, p, from, est);
        }
        MavMessage::COMMAND_INT(c) => {
            let p = [
                c.param1, c.param2, c.param3, c.param4, c.x as f32, c.y as f32, c.z,
            ];
            command(ap, now_s, c.command, p, from, est);
        }
        MavMessage::SET_MODE(m) => {
            // Legacy mode change: handled as DO_SET_MODE (and acknowledged as such, as PX4).
            let (main, sub) = Px4Mode::from_custom_mode(m.custom_mode).main_sub();
            let p1 = f32::from(m.base_mode.bits());
            let result = set_mode(ap, now_s, p1, f32::from(main), f32::from(sub), est);
            ap.ack(MavCmd::MAV_CMD_DO_SET_MODE, result, from);
        }
        MavMessage::SET_ATTITUDE_TARGET(s) => {
            match attitude_setpoint(s, ap.pending.map_or(0.0, |p| p.thrust)) {
                Some(sp) => ap.accept_setpoint(now_s, sp),
                None => ap.ignored_setpoints += 1,
            }
        }
        MavMessage::PARAM_REQUEST_LIST(_) => {
            for p in Param::ALL {
                send_param(ap, p);
            }
        }
        MavMessage::PARAM_REQUEST_READ(r) => {
            let p = if r.param_index >= 0 {
                Param::ALL.get(r.param_index as usize).copied()
            } else {
                r.param_id.to_str().ok().and_then(Param::by_name)
            };
            if let Some(p) = p {
                send_param(ap, p);
            }
        }
        MavMessage::PARAM_SET(s) => {
            let Some(p) = s.param_id.to_str().ok().and_then(Param::by_name) else {
                return;
            };
            let is_int = !matches!(
                s.param_type,
                MavParamType::MAV_PARAM_TYPE_REAL32 | MavParamType::MAV_PARAM_TYPE_REAL64
            );
            // Integers travel byte-wise; a float sent for an integer parameter is its value.
            let value = decode_wire_value(s.param_value, is_int);
            if let Err(reason) = set_param(ap, p, value) {
                ap.statustext(MavSeverity::MAV_SEVERITY_WARNING, &reason);
            }
            send_param(ap, p);
        }
        MavMessage::FILE_TRANSFER_PROTOCOL(f) => ftp_reply(ap, &f.payload, from),
        MavMessage::MISSION_REQUEST_LIST(r) => {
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

/// A frame that passed its checksum but did not decode: a command with an id the dialect lacks
/// still gets MAV_RESULT_UNSUPPORTED, encoded raw.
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
    if !ap.addressed(target_system, target_component) {
        return;
    }
    let c = command.to_le_bytes();
    let ack = [
        c[0],
        c[1],
        MavResult::MAV_RESULT_UNSUPPORTED as u8,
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
        ap.outbox.push(out);
    }
}

/// Executes a command addressed to this autopilot and acknowledges it.
fn command(
    ap: &mut Autopilot,
    now_s: f64,
    cmd: MavCmd,
    p: [f32; 7],
    from: Sender,
    est: &VehicleEstimate,
) {
    use MavResult::*;
    let result = match cmd {
        MavCmd::MAV_CMD_COMPONENT_ARM_DISARM => arm_disarm(ap, now_s, p[0], p[1], est),
        MavCmd::MAV_CMD_DO_SET_MODE => set_mode(ap, now_s, p[0], p[1], p[2], est),
        MavCmd::MAV_CMD_NAV_LAND => {
            let [a, b, c] = Px4Mode::Land.set_mode_params();
            set_mode(ap, now_s, a, b, c, est)
        }
        MavCmd::MAV_CMD_REQUEST_MESSAGE => {
            let id = p[0].round();
            if id == MESSAGE_INTERVAL_DATA::ID as f32 {
                message_interval_reply(ap, p[1])
            } else if (0.0..16_777_216.0).contains(&id) {
                request_message(ap, now_s, id as u32, est)
            } else {
                MAV_RESULT_DENIED
            }
        }
        MavCmd::MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES => {
            request_message(ap, now_s, AUTOPILOT_VERSION_DATA::ID, est)
        }
        MavCmd::MAV_CMD_GET_HOME_POSITION => {
            request_message(ap, now_s, HOME_POSITION_DATA::ID, est)
        }
        MavCmd::MAV_CMD_REQUEST_PROTOCOL_VERSION => {
            request_message(ap, now_s, PROTOCOL_VERSION_DATA::ID, est)
        }
        MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL => {
            // Streams are polled once per autopilot tick: no faster than its rate. The interval
            // actually used is reported in a MESSAGE_INTERVAL.
            let id = p[0].round();
            let ok = (0.0..16_777_216.0).contains(&id)
                && ap.streams.set_interval(id as u32, p[1], ap.rate_hz, now_s);
            if ok {
                message_interval_reply(ap, p[0])
            } else {
                MAV_RESULT_FAILED
            }
        }
        MavCmd::MAV_CMD_GET_MESSAGE_INTERVAL => message_interval_reply(ap, p[0]),
        _ => MAV_RESULT_UNSUPPORTED,
    };
    ap.ack(cmd, result, from);
}

fn message_interval_reply(ap: &mut Autopilot, id: f32) -> MavResult {
    let id = id.round();
    if !(0.0..65_536.0).contains(&id) {
        return MavResult::MAV_RESULT_DENIED;
    }
    let msg = MavMessage::MESSAGE_INTERVAL(common::MESSAGE_INTERVAL_DATA {
        interval_us: ap.streams.interval_us(id as u32),
        message_id: id as u16,
    });
    ap.send(&msg);
    MavResult::MAV_RESULT_ACCEPTED
}

/// MAV_CMD_REQUEST_MESSAGE: sends the message once; DENIED for messages not produced here
/// (PX4 answers the same for a message it has no stream for).
fn request_message(ap: &mut Autopilot, now_s: f64, id: u32, est: &VehicleEstimate) -> MavResult {
    match ap.stream_message(id, now_s, est) {
        Some(msg) => {
            ap.send(&msg);
            MavResult::MAV_RESULT_ACCEPTED
        }
        None => MavResult::MAV_RESULT_DENIED,
    }
}

fn arm_disarm(
    ap: &mut Autopilot,
    now_s: f64,
    action: f32,
    magic: f32,
    est: &VehicleEstimate,
) -> MavResult {
    use MavResult::*;
    let forced = magic.round() == FORCE_MAGIC;
    let action = action.round();
    if action == 1.0 {
        if ap.armed {
            return MAV_RESULT_ACCEPTED;
        }
        let allowed = if ap.mode == Px4Mode::Hold {
            true
        } else if ap.mode == Px4Mode::Offboard {
            ap.offboard_stream_established(now_s)
        } else {
            false
        };
        if allowed || forced {
            ap.set_armed(true, est);
            ap.statustext(MavSeverity::MAV_SEVERITY_INFO, "Armed by external command");
            MAV_RESULT_ACCEPTED
        } else {
            ap.statustext(
                MavSeverity::MAV_SEVERITY_CRITICAL,
                &format!("Arming denied: not possible in {}", ap.mode.name()),
            );
            MAV_RESULT_TEMPORARILY_REJECTED
        }
    } else if action == 0.0 {
        if !ap.armed {
            return MAV_RESULT_ACCEPTED;
        }
        if ap.landed(now_s) || forced {
            ap.set_armed(false, est);
            ap.statustext(
                MavSeverity::MAV_SEVERITY_INFO,
                "Disarmed by external command",
            );
            MAV_RESULT_ACCEPTED
        } else {
            ap.statustext(
                MavSeverity::MAV_SEVERITY_CRITICAL,
                "Disarming denied! Not landed",
            );
            MAV_RESULT_TEMPORARILY_REJECTED
        }
    } else {
        MAV_RESULT_DENIED
    }
}

/// MAV_CMD_DO_SET_MODE (param1 base mode with CUSTOM_MODE_ENABLED, param2 main, param3 sub).
fn set_mode(
    ap: &mut Autopilot,
    now_s: f64,
    p1: f32,
    p2: f32,
    p3: f32,
    est: &VehicleEstimate,
) -> MavResult {
    use MavResult::*;
    let Some(mode) = Px4Mode::from_set_mode_params(p1, p2, p3) else {
        return MAV_RESULT_DENIED;
    };
    if mode == Px4Mode::Offboard {
        if !ap.offboard_stream_established(now_s) {
            ap.statustext(
                MavSeverity::MAV_SEVERITY_CRITICAL,
                "Switching to Offboard is currently not possible",
            );
            return MAV_RESULT_TEMPORARILY_REJECTED;
        }
    } else if mode != Px4Mode::Hold && mode != Px4Mode::Land {
        ap.statustext(
            MavSeverity::MAV_SEVERITY_WARNING,
            &format!("Mode {} is not flown by the simulator", mode.name()),
        );
        return MAV_RESULT_DENIED;
    }
    ap.failsafe = false;
    if mode != ap.mode {
        ap.enter_mode(mode, est);
    }
    MAV_RESULT_ACCEPTED
}

/// The autopilot's view of a SET_ATTITUDE_TARGET, or `None` when the identified model cannot
/// follow it (attitude ignored: rate-only control) or it is malformed. `previous_thrust` is
/// kept when the thrust is marked ignored.
fn attitude_setpoint(
    s: &common::SET_ATTITUDE_TARGET_DATA,
    previous_thrust: f64,
) -> Option<AttitudeSetpoint> {
    type M = AttitudeTargetTypemask;
    let mask = s.type_mask;
    if mask.contains(M::ATTITUDE_TARGET_TYPEMASK_ATTITUDE_IGNORE) {
        return None;
    }
    let rot = world_flu_from_q_ned_frd(s.q)?;
    let (roll, pitch, yaw) = rot.euler_angles();
    let thrust = if mask.contains(M::ATTITUDE_TARGET_TYPEMASK_THRUST_BODY_SET) {
        -f64::from(s.thrust_body[2])
    } else if mask.contains(M::ATTITUDE_TARGET_TYPEMASK_THROTTLE_IGNORE) {
        previous_thrust
    } else {
        f64::from(s.thrust)
    };
    if !thrust.is_finite() {
        return None;
    }
    let yaw = if mask.contains(M::ATTITUDE_TARGET_TYPEMASK_BODY_YAW_RATE_IGNORE) {
        YawSetpoint::Angle(yaw)
    } else {
        let r = f64::from(s.body_yaw_rate);
        if !r.is_finite() {
            return None;
        }
        // FRD yaw rate is about body down: world (z up) yaw rate is its negative.
        YawSetpoint::Rate(-r)
    };
    Some(AttitudeSetpoint {
        roll_rad: roll,
        pitch_rad: pitch,
        yaw,
        thrust: thrust.clamp(0.0, 1.0),
    })
}

fn send_param(ap: &mut Autopilot, p: Param) {
    let d = p.desc();
    let msg = MavMessage::PARAM_VALUE(common::PARAM_VALUE_DATA {
        param_value: ap.params.wire_value(p),
        param_count: Param::ALL.len() as u16,
        param_index: p.index() as u16,
        param_id: d.name.into(),
        param_type: match d.kind {
            ParamKind::Real => MavParamType::MAV_PARAM_TYPE_REAL32,
            ParamKind::Int => MavParamType::MAV_PARAM_TYPE_INT32,
        },
    });
    ap.send(&msg);
}

/// Checks and applies a parameter value; identified-model values rebuild the model and must
/// keep the vehicle flyable and the integrator stable ([`check_vehicle_model`]).
fn set_param(ap: &mut Autopilot, p: Param, value: f64) -> Result<(), String> {
    ap.params.check(p, value)?;
    let mut m = ap.model.clone();
    match p {
        Param::SimAlphaMax => m.alpha_max_rad = value,
        Param::SimBetaMax => m.beta_max_rad = value,
        Param::SimGammaInc => m.gamma_inc_rad_s = value,
        Param::SimFMax => m.f_max_n = value,
        Param::SimAttKpR => m.kp.x = value,
        Param::SimAttKpP => m.kp.y = value,
        Param::SimAttKpY => m.kp.z = value,
        Param::SimAttKvR => m.kv.x = value,
        Param::SimAttKvP => m.kv.y = value,
        Param::SimAttKvY => m.kv.z = value,
        _ => {}
    }
    let yaw_p = if p == Param::McYawP {
        value
    } else {
        ap.params.get(Param::McYawP)
    };
    // The configuration's rule, so PARAM_SET refuses exactly what the configuration refuses.
    check_vehicle_model(&m, yaw_p, ap.payload_mass_kg, ap.cables, ap.physics_dt_s)
        .map_err(|(_, reason)| format!("{}: {reason}", p.desc().name))?;
    ap.params.set_unchecked(p, value);
    if p.is_model() {
        ap.model = m;
        ap.model_dirty = true;
    }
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
