//! Telemetry: the streamed messages, their schedule, and the messages sent on request.

use super::{Autopilot, VehicleEstimate};
use crate::config::TelemetryConfig;
use nalgebra::Vector3;
use skyhook_core::frames::{frd_from_flu, ned_from_world, q_ned_frd};
use skyhook_core::link::MavMessage;
use skyhook_core::link::common::{
    self, ATTITUDE_QUATERNION_DATA, AUTOPILOT_VERSION_DATA, EXTENDED_SYS_STATE_DATA,
    HEARTBEAT_DATA, HOME_POSITION_DATA, LOCAL_POSITION_NED_DATA, MavAutopilot, MavLandedState,
    MavModeFlag, MavProtocolCapability, MavSeverity, MavState, MavSysStatusSensor,
    MavSysStatusSensorExtended, MavType, MavVtolState, SYS_STATUS_DATA,
};
use skyhook_core::link::mavlink::MessageData;
use skyhook_core::link::px4::Px4Mode;

/// Mean Earth radius for the flat-earth projection of the lab (m).
const EARTH_RADIUS_M: f64 = 6_371_000.0;

/// The PX4 version AUTOPILOT_VERSION reports: 1.15.0, release (type 255).
const FLIGHT_SW_VERSION: u32 = (1 << 24) | (15 << 16) | 255;

/// One periodic stream.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Stream {
    id: u32,
    default_hz: f64,
    hz: f64,
    next_s: f64,
}

/// The schedule of every stream.
#[derive(Debug, Clone, PartialEq)]
pub(super) struct Streams {
    list: Vec<Stream>,
}

impl Streams {
    pub(super) fn new(t: &TelemetryConfig) -> Streams {
        let s = |id, hz| Stream {
            id,
            default_hz: hz,
            hz,
            next_s: 0.0,
        };
        Streams {
            list: vec![
                s(HEARTBEAT_DATA::ID, t.heartbeat_hz),
                s(SYS_STATUS_DATA::ID, t.sys_status_hz),
                s(ATTITUDE_QUATERNION_DATA::ID, t.attitude_quaternion_hz),
                s(LOCAL_POSITION_NED_DATA::ID, t.local_position_ned_hz),
                s(EXTENDED_SYS_STATE_DATA::ID, t.extended_sys_state_hz),
                s(HOME_POSITION_DATA::ID, t.home_position_hz),
            ],
        }
    }

    /// Ids of the streams due at `now_s`, rescheduled.
    pub(super) fn due(&mut self, now_s: f64) -> Vec<u32> {
        let mut out = Vec::new();
        for s in &mut self.list {
            if s.hz > 0.0 && now_s + 1e-9 >= s.next_s {
                out.push(s.id);
                let period = 1.0 / s.hz;
                s.next_s += period;
                if s.next_s <= now_s {
                    s.next_s = now_s + period;
                }
            }
        }
        out
    }

    /// MAV_CMD_SET_MESSAGE_INTERVAL: `interval_us` -1 disables, 0 restores the default, > 0
    /// sets the period (capped at `max_hz`). False when the id is not a stream.
    pub(super) fn set_interval(
        &mut self,
        id: u32,
        interval_us: f32,
        max_hz: f64,
        now_s: f64,
    ) -> bool {
        let Some(s) = self.list.iter_mut().find(|s| s.id == id) else {
            return false;
        };
        if !interval_us.is_finite() {
            return false;
        }
        s.hz = if interval_us < 0.0 {
            0.0
        } else if interval_us == 0.0 {
            s.default_hz
        } else {
            (1e6 / f64::from(interval_us)).min(max_hz)
        };
        s.next_s = now_s;
        true
    }

    /// MESSAGE_INTERVAL's interval for `id` (us): -1 disabled, 0 not a stream.
    pub(super) fn interval_us(&self, id: u32) -> i32 {
        match self.list.iter().find(|s| s.id == id) {
            None => 0,
            Some(s) if s.hz <= 0.0 => -1,
            Some(s) => (1e6 / s.hz).round() as i32,
        }
    }
}

/// A STATUSTEXT (text cut to its 50 characters).
pub(super) fn statustext(severity: MavSeverity, text: &str) -> MavMessage {
    MavMessage::STATUSTEXT(common::STATUSTEXT_DATA {
        severity,
        text: text.into(),
        id: 0,
        chunk_seq: 0,
    })
}

fn time_boot_ms(now_s: f64) -> u32 {
    (now_s.max(0.0) * 1000.0) as u32
}

impl Autopilot {
    /// The streamed or requested message `id`, if this autopilot produces it (PROTOCOL_VERSION
    /// is deprecated in the dialect but still requested by stock ground stations).
    #[allow(deprecated)]
    pub(super) fn stream_message(
        &self,
        id: u32,
        now_s: f64,
        est: &VehicleEstimate,
    ) -> Option<MavMessage> {
        Some(match id {
            HEARTBEAT_DATA::ID => self.heartbeat(),
            SYS_STATUS_DATA::ID => self.sys_status(),
            ATTITUDE_QUATERNION_DATA::ID => attitude_quaternion(now_s, est),
            LOCAL_POSITION_NED_DATA::ID => local_position_ned(now_s, est),
            EXTENDED_SYS_STATE_DATA::ID => self.extended_sys_state(now_s),
            HOME_POSITION_DATA::ID => self.home_position(now_s),
            AUTOPILOT_VERSION_DATA::ID => self.autopilot_version(),
            common::PROTOCOL_VERSION_DATA::ID => {
                MavMessage::PROTOCOL_VERSION(common::PROTOCOL_VERSION_DATA {
                    version: 200,
                    min_version: 100,
                    max_version: 200,
                    spec_version_hash: [0; 8],
                    library_version_hash: [0; 8],
                })
            }
            _ => return None,
        })
    }

    pub(super) fn heartbeat(&self) -> MavMessage {
        let mut base = MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED;
        if self.armed {
            base |= MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED;
        }
        if self.mode == Px4Mode::Hold
            || self.mode == Px4Mode::Land
            || self.mode == Px4Mode::Offboard
        {
            base |= MavModeFlag::MAV_MODE_FLAG_AUTO_ENABLED
                | MavModeFlag::MAV_MODE_FLAG_GUIDED_ENABLED
                | MavModeFlag::MAV_MODE_FLAG_STABILIZE_ENABLED;
        }
        let system_status = if self.failsafe {
            MavState::MAV_STATE_CRITICAL
        } else if self.armed {
            MavState::MAV_STATE_ACTIVE
        } else {
            MavState::MAV_STATE_STANDBY
        };
        MavMessage::HEARTBEAT(common::HEARTBEAT_DATA {
            custom_mode: self.mode.custom_mode(),
            mavtype: MavType::MAV_TYPE_QUADROTOR,
            autopilot: MavAutopilot::MAV_AUTOPILOT_PX4,
            base_mode: base,
            system_status,
            mavlink_version: 3,
        })
    }

    /// SYS_STATUS as a healthy PX4 with motion capture (vision position) reports it: sensors
    /// present, enabled and healthy; control bits enabled as the mode uses them.
    fn sys_status(&self) -> MavMessage {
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
        if self.armed {
            enabled |= attitude_ctl | S::MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS;
            if self.mode != Px4Mode::Offboard {
                enabled |= position_ctl;
            }
        }
        MavMessage::SYS_STATUS(common::SYS_STATUS_DATA {
            onboard_control_sensors_present: present,
            onboard_control_sensors_enabled: enabled,
            onboard_control_sensors_health: present,
            load: 250,
            voltage_battery: 12_150,
            current_battery: -1,
            drop_rate_comm: 0,
            errors_comm: self.errors_comm.min(u64::from(u16::MAX)) as u16,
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

    fn extended_sys_state(&self, now_s: f64) -> MavMessage {
        let landed_state = if self.landed(now_s) {
            MavLandedState::MAV_LANDED_STATE_ON_GROUND
        } else if self.armed && self.mode == Px4Mode::Land {
            MavLandedState::MAV_LANDED_STATE_LANDING
        } else {
            MavLandedState::MAV_LANDED_STATE_IN_AIR
        };
        MavMessage::EXTENDED_SYS_STATE(common::EXTENDED_SYS_STATE_DATA {
            vtol_state: MavVtolState::MAV_VTOL_STATE_UNDEFINED,
            landed_state,
        })
    }

    /// Geodetic position (lat, lon in 1e-7 deg, alt in mm) of a world point, by a flat-earth
    /// projection around the configured origin (the floor of the lab is at the origin altitude).
    fn geodetic(&self, p_w: &Vector3<f64>) -> (i32, i32, i32) {
        let (lat0, lon0, alt0) = self.origin;
        let north = p_w.y;
        let east = p_w.x;
        let lat = lat0 + (north / EARTH_RADIUS_M).to_degrees();
        let lon = lon0 + (east / (EARTH_RADIUS_M * lat0.to_radians().cos())).to_degrees();
        let alt = alt0 + (p_w.z - self.floor_z_m);
        (
            (lat * 1e7).round() as i32,
            (lon * 1e7).round() as i32,
            (alt * 1e3).round() as i32,
        )
    }

    fn home_position(&self, now_s: f64) -> MavMessage {
        let (latitude, longitude, altitude) = self.geodetic(&self.home_m);
        let ned = ned_from_world(&self.home_m);
        MavMessage::HOME_POSITION(common::HOME_POSITION_DATA {
            latitude,
            longitude,
            altitude,
            x: ned.x as f32,
            y: ned.y as f32,
            z: ned.z as f32,
            q: [1.0, 0.0, 0.0, 0.0],
            approach_x: 0.0,
            approach_y: 0.0,
            approach_z: 0.0,
            time_usec: (now_s.max(0.0) * 1e6) as u64,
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

fn attitude_quaternion(now_s: f64, est: &VehicleEstimate) -> MavMessage {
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

fn local_position_ned(now_s: f64, est: &VehicleEstimate) -> MavMessage {
    let p = ned_from_world(&est.position_m);
    let v = ned_from_world(&est.velocity_m_s);
    MavMessage::LOCAL_POSITION_NED(common::LOCAL_POSITION_NED_DATA {
        time_boot_ms: time_boot_ms(now_s),
        x: p.x as f32,
        y: p.y as f32,
        z: p.z as f32,
        vx: v.x as f32,
        vy: v.y as f32,
        vz: v.z as f32,
    })
}
