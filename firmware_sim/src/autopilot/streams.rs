//! Telemetry as PX4's onboard link sends it: the messages the vehicle knows, their schedule
//! (mavlink_main.cpp `configure_streams_to_default`, MAVLINK_MODE_ONBOARD), SET/GET
//! MESSAGE_INTERVAL and REQUEST_MESSAGE (mavlink_receiver.cpp `set_message_interval`,
//! `get_message_interval`, `handle_request_message_command`), and each message's contents.
//!
//! A message is sent only when the vehicle has it, as PX4's streams do: LOCAL_POSITION_NED and
//! ODOMETRY with a valid local position (LOCAL_POSITION_NED.hpp), GLOBAL_POSITION_INT with a
//! global one, HOME_POSITION once a home is set, GPS_GLOBAL_ORIGIN once an origin is.

use super::Autopilot;
use super::control::Task;
use super::modes::NavState;
use crate::config::TelemetryConfig;
use crate::physics::RigidBody;
use skyhook_core::frames::{frd_from_flu, ned_frd_from_world_flu, ned_from_world, q_ned_frd};
use skyhook_core::link::MavMessage;
use skyhook_core::link::common::{
    self, MavAutopilot, MavBatteryChargeState, MavBatteryFault, MavBatteryFunction, MavBatteryMode,
    MavBatteryType, MavEstimatorType, MavLandedState, MavModeFlag, MavProtocolCapability,
    MavSeverity, MavState, MavSysStatusSensor, MavSysStatusSensorExtended, MavType, MavVtolState,
};
use skyhook_core::link::mavlink::MessageData;

/// The PX4 version AUTOPILOT_VERSION reports: 1.15.0, release (type 255).
const FLIGHT_SW_VERSION: u32 = (1 << 24) | (15 << 16) | 255;

/// Battery voltage reported (mV): a 3-cell pack at rest.
const BATTERY_MV: u16 = 12_150;

/// The messages this vehicle can send.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Message {
    /// HEARTBEAT.
    Heartbeat,
    /// SYS_STATUS.
    SysStatus,
    /// EXTENDED_SYS_STATE.
    ExtendedSysState,
    /// ATTITUDE.
    Attitude,
    /// ATTITUDE_QUATERNION.
    AttitudeQuaternion,
    /// LOCAL_POSITION_NED.
    LocalPositionNed,
    /// GLOBAL_POSITION_INT.
    GlobalPositionInt,
    /// ODOMETRY (the vehicle's own estimate).
    Odometry,
    /// BATTERY_STATUS.
    BatteryStatus,
    /// HOME_POSITION.
    HomePosition,
    /// ESTIMATOR_STATUS.
    EstimatorStatus,
    /// GPS_GLOBAL_ORIGIN.
    GpsGlobalOrigin,
    /// AUTOPILOT_VERSION.
    AutopilotVersion,
    /// PROTOCOL_VERSION.
    ProtocolVersion,
}

impl Message {
    /// Every message, in stream order.
    pub const ALL: [Message; 14] = [
        Message::Heartbeat,
        Message::SysStatus,
        Message::ExtendedSysState,
        Message::Attitude,
        Message::AttitudeQuaternion,
        Message::LocalPositionNed,
        Message::GlobalPositionInt,
        Message::Odometry,
        Message::BatteryStatus,
        Message::HomePosition,
        Message::EstimatorStatus,
        Message::GpsGlobalOrigin,
        Message::AutopilotVersion,
        Message::ProtocolVersion,
    ];

    /// The MAVLink message id.
    #[allow(deprecated)]
    pub fn id(self) -> u32 {
        match self {
            Message::Heartbeat => common::HEARTBEAT_DATA::ID,
            Message::SysStatus => common::SYS_STATUS_DATA::ID,
            Message::ExtendedSysState => common::EXTENDED_SYS_STATE_DATA::ID,
            Message::Attitude => common::ATTITUDE_DATA::ID,
            Message::AttitudeQuaternion => common::ATTITUDE_QUATERNION_DATA::ID,
            Message::LocalPositionNed => common::LOCAL_POSITION_NED_DATA::ID,
            Message::GlobalPositionInt => common::GLOBAL_POSITION_INT_DATA::ID,
            Message::Odometry => common::ODOMETRY_DATA::ID,
            Message::BatteryStatus => common::BATTERY_STATUS_DATA::ID,
            Message::HomePosition => common::HOME_POSITION_DATA::ID,
            Message::EstimatorStatus => common::ESTIMATOR_STATUS_DATA::ID,
            Message::GpsGlobalOrigin => common::GPS_GLOBAL_ORIGIN_DATA::ID,
            Message::AutopilotVersion => common::AUTOPILOT_VERSION_DATA::ID,
            Message::ProtocolVersion => common::PROTOCOL_VERSION_DATA::ID,
        }
    }

    /// The message with MAVLink id `id`, if this vehicle knows it.
    pub fn from_id(id: u32) -> Option<Message> {
        Message::ALL.into_iter().find(|m| m.id() == id)
    }

    fn default_hz(self, t: &TelemetryConfig) -> f64 {
        match self {
            Message::Heartbeat => t.heartbeat_hz,
            Message::SysStatus => t.sys_status_hz,
            Message::ExtendedSysState => t.extended_sys_state_hz,
            Message::Attitude => t.attitude_hz,
            Message::AttitudeQuaternion => t.attitude_quaternion_hz,
            Message::LocalPositionNed => t.local_position_ned_hz,
            Message::GlobalPositionInt => t.global_position_int_hz,
            Message::Odometry => t.odometry_hz,
            Message::BatteryStatus => t.battery_status_hz,
            Message::HomePosition => t.home_position_hz,
            Message::EstimatorStatus => t.estimator_status_hz,
            Message::GpsGlobalOrigin | Message::AutopilotVersion | Message::ProtocolVersion => 0.0,
        }
    }
}

/// One periodic stream.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Stream {
    message: Message,
    default_hz: f64,
    hz: f64,
    next_s: f64,
}

/// Why SET_MESSAGE_INTERVAL was refused (answered MAV_RESULT_FAILED, as PX4).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum IntervalRefusal {
    /// HEARTBEAT's rate is fixed.
    Heartbeat,
    /// A message this vehicle does not know.
    Unknown,
    /// The interval is not a number.
    NotFinite,
}

/// The schedule of every stream.
#[derive(Debug, Clone, PartialEq)]
pub struct Streams {
    list: Vec<Stream>,
}

impl Streams {
    /// The default streams of the onboard link.
    pub fn new(t: &TelemetryConfig) -> Streams {
        Streams {
            list: Message::ALL
                .into_iter()
                .map(|m| Stream {
                    message: m,
                    default_hz: m.default_hz(t),
                    hz: m.default_hz(t),
                    next_s: 0.0,
                })
                .collect(),
        }
    }

    /// The streams due at `now_s`, rescheduled.
    pub fn due(&mut self, now_s: f64) -> Vec<Message> {
        let mut out = Vec::new();
        for s in &mut self.list {
            if s.hz > 0.0 && now_s + 1e-9 >= s.next_s {
                out.push(s.message);
                let period = 1.0 / s.hz;
                s.next_s += period;
                if s.next_s <= now_s {
                    s.next_s = now_s + period;
                }
            }
        }
        out
    }

    /// MAV_CMD_SET_MESSAGE_INTERVAL for message `id`: `interval_us` < 0 stops the stream, 0
    /// restores its default, > 0 sets the period (at most `max_hz`, the autopilot's loop).
    pub fn set_interval(
        &mut self,
        id: u32,
        interval_us: f32,
        max_hz: f64,
        now_s: f64,
    ) -> Result<(), IntervalRefusal> {
        let message = Message::from_id(id).ok_or(IntervalRefusal::Unknown)?;
        if message == Message::Heartbeat {
            return Err(IntervalRefusal::Heartbeat);
        }
        if !interval_us.is_finite() {
            return Err(IntervalRefusal::NotFinite);
        }
        let s = self
            .list
            .iter_mut()
            .find(|s| s.message == message)
            .ok_or(IntervalRefusal::Unknown)?;
        s.hz = if interval_us < -1e-5 {
            0.0
        } else if interval_us > 1e-5 {
            (1e6 / f64::from(interval_us)).min(max_hz)
        } else {
            s.default_hz
        };
        s.next_s = now_s;
        Ok(())
    }

    /// MESSAGE_INTERVAL's interval for message `id` (us): the running stream's period, 0 when
    /// it does not stream (PX4 reports 0 for both unknown and stopped streams).
    pub fn interval_us(&self, id: u32) -> i32 {
        self.list
            .iter()
            .find(|s| s.message.id() == id && s.hz > 0.0)
            .map_or(0, |s| (1e6 / s.hz).round() as i32)
    }
}

/// Characters of one STATUSTEXT.
const STATUSTEXT_LEN: usize = 50;

/// The STATUSTEXTs of `text`: one when it fits 50 characters, else PX4's chunks of 50 sharing
/// a non-zero `id` (here `chunk_id`) with rising `chunk_seq`, the last one shorter (an empty
/// one when the text is a multiple of 50), as MAVLink 2's STATUSTEXT splitting has it.
pub(super) fn statustexts(severity: MavSeverity, text: &str, chunk_id: u16) -> Vec<MavMessage> {
    let bytes = text.as_bytes();
    let one = |text: &[u8], id: u16, chunk_seq: u8| {
        MavMessage::STATUSTEXT(common::STATUSTEXT_DATA {
            severity,
            text: String::from_utf8_lossy(text).as_ref().into(),
            id,
            chunk_seq,
        })
    };
    if bytes.len() <= STATUSTEXT_LEN {
        return vec![one(bytes, 0, 0)];
    }
    let mut out: Vec<MavMessage> = bytes
        .chunks(STATUSTEXT_LEN)
        .enumerate()
        .map(|(k, c)| one(c, chunk_id, k.min(255) as u8))
        .collect();
    if bytes.len().is_multiple_of(STATUSTEXT_LEN) {
        out.push(one(&[], chunk_id, (out.len()).min(255) as u8));
    }
    out
}

fn time_boot_ms(now_s: f64) -> u32 {
    (now_s.max(0.0) * 1000.0) as u32
}

fn deg_e7(deg: f64) -> i32 {
    (deg * 1e7).round() as i32
}

impl Autopilot {
    /// `message` as the vehicle would send it now, or `None` when it has nothing to say.
    #[allow(deprecated)]
    pub(super) fn message(&self, message: Message, now_s: f64) -> Option<MavMessage> {
        Some(match message {
            Message::Heartbeat => self.heartbeat(),
            Message::SysStatus => self.sys_status(now_s),
            Message::ExtendedSysState => self.extended_sys_state(),
            Message::Attitude => self.attitude(now_s),
            Message::AttitudeQuaternion => self.attitude_quaternion(now_s),
            Message::LocalPositionNed => self.local_position_ned(now_s)?,
            Message::GlobalPositionInt => self.global_position_int(now_s)?,
            Message::Odometry => self.odometry(now_s)?,
            Message::BatteryStatus => battery_status(),
            Message::HomePosition => self.home_position(now_s)?,
            Message::EstimatorStatus => self.estimator_status(now_s),
            Message::GpsGlobalOrigin => self.gps_global_origin(now_s)?,
            Message::AutopilotVersion => self.autopilot_version(),
            Message::ProtocolVersion => {
                MavMessage::PROTOCOL_VERSION(common::PROTOCOL_VERSION_DATA {
                    version: 200,
                    min_version: 100,
                    max_version: 200,
                    spec_version_hash: [0; 8],
                    library_version_hash: [0; 8],
                })
            }
        })
    }

    pub(super) fn heartbeat(&self) -> MavMessage {
        type F = MavModeFlag;
        let nav = self.nav_state;
        let mut base = F::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED;
        if self.modes.armed() {
            base |= F::MAV_MODE_FLAG_SAFETY_ARMED;
        }
        if !matches!(nav, NavState::Termination | NavState::Acro) {
            base |= F::MAV_MODE_FLAG_STABILIZE_ENABLED;
        }
        if matches!(
            nav,
            NavState::Manual | NavState::Altitude | NavState::Position | NavState::Stabilized
        ) {
            base |= F::MAV_MODE_FLAG_MANUAL_INPUT_ENABLED;
        }
        if nav.is_auto() {
            base |= F::MAV_MODE_FLAG_AUTO_ENABLED | F::MAV_MODE_FLAG_GUIDED_ENABLED;
        }
        let system_status = if nav == NavState::Termination {
            MavState::MAV_STATE_FLIGHT_TERMINATION
        } else if self.failsafe.active() {
            MavState::MAV_STATE_CRITICAL
        } else if self.modes.armed() {
            MavState::MAV_STATE_ACTIVE
        } else {
            MavState::MAV_STATE_STANDBY
        };
        MavMessage::HEARTBEAT(common::HEARTBEAT_DATA {
            custom_mode: nav.custom_mode(),
            mavtype: MavType::MAV_TYPE_QUADROTOR,
            autopilot: MavAutopilot::MAV_AUTOPILOT_PX4,
            base_mode: base,
            system_status,
            mavlink_version: 3,
        })
    }

    /// SYS_STATUS: sensors present and healthy; vision position healthy while fused; the
    /// pre-arm check healthy when the current mode could arm; control bits as the mode uses
    /// them.
    fn sys_status(&self, now_s: f64) -> MavMessage {
        type S = MavSysStatusSensor;
        let sensors = S::MAV_SYS_STATUS_SENSOR_3D_GYRO
            | S::MAV_SYS_STATUS_SENSOR_3D_ACCEL
            | S::MAV_SYS_STATUS_SENSOR_3D_MAG
            | S::MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
            | S::MAV_SYS_STATUS_SENSOR_VISION_POSITION
            | S::MAV_SYS_STATUS_AHRS
            | S::MAV_SYS_STATUS_SENSOR_BATTERY
            | S::MAV_SYS_STATUS_PREARM_CHECK;
        let attitude_ctl = S::MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL
            | S::MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION;
        let position_ctl = S::MAV_SYS_STATUS_SENSOR_YAW_POSITION
            | S::MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL
            | S::MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL;
        let present =
            sensors | attitude_ctl | position_ctl | S::MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS;
        let mut enabled = sensors;
        if self.modes.armed() {
            enabled |= attitude_ctl | S::MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS;
            if self.nav_state.controls_climb_rate() {
                enabled |= position_ctl;
            }
        }
        let mut health = present;
        if !self.estimator.fusion().horizontal_position {
            health.remove(S::MAV_SYS_STATUS_SENSOR_VISION_POSITION);
        }
        let cond = self.conditions(now_s);
        if self.modes.arm_check(self.nav_state, &cond).is_err() {
            health.remove(S::MAV_SYS_STATUS_PREARM_CHECK);
        }
        MavMessage::SYS_STATUS(common::SYS_STATUS_DATA {
            onboard_control_sensors_present: present,
            onboard_control_sensors_enabled: enabled,
            onboard_control_sensors_health: health,
            load: 250,
            voltage_battery: BATTERY_MV,
            current_battery: -1,
            drop_rate_comm: 0,
            errors_comm: self.link.errors_comm.min(u64::from(u16::MAX)) as u16,
            errors_count1: 0,
            errors_count2: 0,
            errors_count3: 0,
            errors_count4: 0,
            battery_remaining: 100,
            onboard_control_sensors_present_extended: MavSysStatusSensorExtended::empty(),
            onboard_control_sensors_enabled_extended: MavSysStatusSensorExtended::empty(),
            onboard_control_sensors_health_extended: MavSysStatusSensorExtended::empty(),
        })
    }

    /// EXTENDED_SYS_STATE as EXTENDED_SYS_STATE.hpp: ON_GROUND when the land detector says
    /// landed, else IN_AIR, TAKEOFF or LANDING while an auto mode flies a takeoff or a landing.
    fn extended_sys_state(&self) -> MavMessage {
        let landed_state = if self.land.state().landed {
            MavLandedState::MAV_LANDED_STATE_ON_GROUND
        } else {
            match self.flight.task {
                Task::Takeoff(_) => MavLandedState::MAV_LANDED_STATE_TAKEOFF,
                Task::Land(_)
                | Task::Return {
                    phase: super::control::ReturnPhase::Land,
                    ..
                } => MavLandedState::MAV_LANDED_STATE_LANDING,
                _ => MavLandedState::MAV_LANDED_STATE_IN_AIR,
            }
        };
        MavMessage::EXTENDED_SYS_STATE(common::EXTENDED_SYS_STATE_DATA {
            vtol_state: MavVtolState::MAV_VTOL_STATE_UNDEFINED,
            landed_state,
        })
    }

    fn attitude(&self, now_s: f64) -> MavMessage {
        let est = self.estimator.estimate();
        let ned = ned_frd_from_world_flu(&est.attitude.to_rotation_matrix());
        let (roll, pitch, yaw) = ned.euler_angles();
        let w = frd_from_flu(&est.rates_body_rad_s);
        MavMessage::ATTITUDE(common::ATTITUDE_DATA {
            time_boot_ms: time_boot_ms(now_s),
            roll: roll as f32,
            pitch: pitch as f32,
            yaw: yaw as f32,
            rollspeed: w.x as f32,
            pitchspeed: w.y as f32,
            yawspeed: w.z as f32,
        })
    }

    fn attitude_quaternion(&self, now_s: f64) -> MavMessage {
        let est = self.estimator.estimate();
        let q = q_ned_frd(&est.attitude.to_rotation_matrix());
        let w = frd_from_flu(&est.rates_body_rad_s);
        MavMessage::ATTITUDE_QUATERNION(common::ATTITUDE_QUATERNION_DATA {
            time_boot_ms: time_boot_ms(now_s),
            q1: q[0],
            q2: q[1],
            q3: q[2],
            q4: q[3],
            rollspeed: w.x as f32,
            pitchspeed: w.y as f32,
            yawspeed: w.z as f32,
            repr_offset_q: [0.0; 4],
        })
    }

    fn local_position_ned(&self, now_s: f64) -> Option<MavMessage> {
        let est = self.estimator.estimate();
        if !est.local_position_valid {
            return None;
        }
        let p = ned_from_world(&est.position_m);
        let v = ned_from_world(&est.velocity_m_s);
        Some(MavMessage::LOCAL_POSITION_NED(
            common::LOCAL_POSITION_NED_DATA {
                time_boot_ms: time_boot_ms(now_s),
                x: p.x as f32,
                y: p.y as f32,
                z: p.z as f32,
                vx: v.x as f32,
                vy: v.y as f32,
                vz: v.z as f32,
            },
        ))
    }

    fn global_position_int(&self, now_s: f64) -> Option<MavMessage> {
        let est = self.estimator.estimate();
        let origin = self.estimator.origin()?;
        if !est.global_position_valid {
            return None;
        }
        let (lat, lon, alt) = origin.geodetic(&est.position_m);
        let home_z = self.flight.home_m.map_or(0.0, |h| h.z);
        let v = ned_from_world(&est.velocity_m_s) * 100.0;
        let yaw_ned = ned_frd_from_world_flu(&est.attitude.to_rotation_matrix())
            .euler_angles()
            .2;
        let hdg = (yaw_ned.to_degrees().rem_euclid(360.0) * 100.0).round() as u16 % 36_000;
        Some(MavMessage::GLOBAL_POSITION_INT(
            common::GLOBAL_POSITION_INT_DATA {
                time_boot_ms: time_boot_ms(now_s),
                lat: deg_e7(lat),
                lon: deg_e7(lon),
                alt: (alt * 1e3).round() as i32,
                relative_alt: ((est.position_m.z - home_z) * 1e3).round() as i32,
                vx: v.x.round() as i16,
                vy: v.y.round() as i16,
                vz: v.z.round() as i16,
                hdg,
            },
        ))
    }

    fn odometry(&self, now_s: f64) -> Option<MavMessage> {
        let est = self.estimator.estimate();
        if !est.local_position_valid {
            return None;
        }
        let body = RigidBody {
            position_m: est.position_m,
            velocity_m_s: est.velocity_m_s,
            attitude: est.attitude,
            rates_body_rad_s: est.rates_body_rad_s,
        };
        Some(MavMessage::ODOMETRY(crate::mocap::odometry_data(
            now_s,
            &body,
            MavEstimatorType::MAV_ESTIMATOR_TYPE_AUTOPILOT,
        )))
    }

    fn home_position(&self, now_s: f64) -> Option<MavMessage> {
        let home = self.flight.home_m?;
        let origin = self.estimator.origin()?;
        let (lat, lon, alt) = origin.geodetic(&home);
        let ned = ned_from_world(&home);
        Some(MavMessage::HOME_POSITION(common::HOME_POSITION_DATA {
            latitude: deg_e7(lat),
            longitude: deg_e7(lon),
            altitude: (alt * 1e3).round() as i32,
            x: ned.x as f32,
            y: ned.y as f32,
            z: ned.z as f32,
            q: [1.0, 0.0, 0.0, 0.0],
            approach_x: 0.0,
            approach_y: 0.0,
            approach_z: 0.0,
            time_usec: (now_s.max(0.0) * 1e6) as u64,
        }))
    }

    fn gps_global_origin(&self, now_s: f64) -> Option<MavMessage> {
        let o = self.estimator.origin()?;
        Some(MavMessage::GPS_GLOBAL_ORIGIN(
            common::GPS_GLOBAL_ORIGIN_DATA {
                latitude: deg_e7(o.lat_deg),
                longitude: deg_e7(o.lon_deg),
                altitude: (o.alt_m * 1e3).round() as i32,
                time_usec: (now_s.max(0.0) * 1e6) as u64,
            },
        ))
    }

    /// ESTIMATOR_STATUS: which solutions EKF2 has, and its accuracy.
    fn estimator_status(&self, now_s: f64) -> MavMessage {
        use common::EstimatorStatusFlags as E;
        let est = self.estimator.estimate();
        let fusion = self.estimator.fusion();
        let mut flags =
            E::ESTIMATOR_ATTITUDE | E::ESTIMATOR_VELOCITY_VERT | E::ESTIMATOR_POS_VERT_ABS;
        if est.local_position_valid {
            flags |= E::ESTIMATOR_VELOCITY_HORIZ
                | E::ESTIMATOR_POS_HORIZ_REL
                | E::ESTIMATOR_PRED_POS_HORIZ_REL;
        }
        if est.global_position_valid {
            flags |= E::ESTIMATOR_POS_HORIZ_ABS | E::ESTIMATOR_PRED_POS_HORIZ_ABS;
        }
        if !fusion.horizontal_position && !est.local_position_valid {
            flags |= E::ESTIMATOR_CONST_POS_MODE;
        }
        let accuracy = if fusion.horizontal_position {
            0.01
        } else {
            f32::NAN
        };
        MavMessage::ESTIMATOR_STATUS(common::ESTIMATOR_STATUS_DATA {
            time_usec: (now_s.max(0.0) * 1e6) as u64,
            vel_ratio: 0.1,
            pos_horiz_ratio: if fusion.horizontal_position { 0.1 } else { 0.0 },
            pos_vert_ratio: 0.1,
            mag_ratio: 0.1,
            hagl_ratio: 0.0,
            tas_ratio: 0.0,
            pos_horiz_accuracy: accuracy,
            pos_vert_accuracy: 0.05,
            flags,
        })
    }

    fn autopilot_version(&self) -> MavMessage {
        type C = MavProtocolCapability;
        #[allow(deprecated)]
        let capabilities = C::MAV_PROTOCOL_CAPABILITY_MAVLINK2
            | C::MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
            | C::MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
            | C::MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET
            | C::MAV_PROTOCOL_CAPABILITY_COMMAND_INT
            | C::MAV_PROTOCOL_CAPABILITY_MISSION_INT;
        let mut custom = [0u8; 8];
        custom[..7].copy_from_slice(b"skyhook");
        MavMessage::AUTOPILOT_VERSION(common::AUTOPILOT_VERSION_DATA {
            capabilities,
            uid: 0x534b_5948_0000_0000 | u64::from(self.system_id),
            flight_sw_version: FLIGHT_SW_VERSION,
            middleware_sw_version: FLIGHT_SW_VERSION,
            os_sw_version: 0,
            board_version: 0,
            vendor_id: 0,
            product_id: 0,
            flight_custom_version: custom,
            middleware_custom_version: [0; 8],
            os_custom_version: [0; 8],
            uid2: [0; 18],
        })
    }
}

/// BATTERY_STATUS of a full 3-cell pack (the simulator does not drain it).
fn battery_status() -> MavMessage {
    let mut voltages = [u16::MAX; 10];
    voltages[0] = BATTERY_MV;
    MavMessage::BATTERY_STATUS(common::BATTERY_STATUS_DATA {
        current_consumed: -1,
        energy_consumed: -1,
        temperature: i16::MAX,
        voltages,
        current_battery: -1,
        id: 0,
        battery_function: MavBatteryFunction::MAV_BATTERY_FUNCTION_ALL,
        mavtype: MavBatteryType::MAV_BATTERY_TYPE_LIPO,
        battery_remaining: 100,
        time_remaining: 0,
        charge_state: MavBatteryChargeState::MAV_BATTERY_CHARGE_STATE_OK,
        voltages_ext: [0; 4],
        mode: MavBatteryMode::MAV_BATTERY_MODE_UNKNOWN,
        fault_bitmask: MavBatteryFault::empty(),
    })
}
