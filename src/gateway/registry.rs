//! The vehicle registry: what the ground station knows about each vehicle, from its MAVLink
//! traffic alone (link state, armed, mode, battery, attitude, local position, packet loss).
//! Values are converted to the world frame (z up) here, at the link boundary. The PX4
//! parameters a lab checks ([`crate::gateway::params`]) and the estimator's last
//! ESTIMATOR_STATUS ([`crate::gateway::health`]) are kept here too, as the vehicle reported them.
//!
//! Liveness: a link comes up with the vehicle's first heartbeat (it carries the armed flag and
//! the mode, which nothing may be decided without) and then stays up as long as any valid frame
//! of the vehicle keeps arriving: it is lost after `network.heartbeat_timeout_s` of silence,
//! not of missing heartbeats. On a lossy link the 50 Hz telemetry keeps a vehicle alive that
//! would lose three 1 Hz heartbeats in a row every few minutes at 20% loss.

use crate::frames::{world_flu_from_q_ned_frd, world_from_ned};
use crate::gateway::commands::HeartbeatReport;
use crate::gateway::health::EstimatorReport;
use crate::gateway::params::VehicleParams;
use crate::link::px4::Px4Mode;
use crate::mechanics::Vec3;
use mavlink::MavHeader;
use mavlink::dialects::common::{MavLandedState, MavMessage};
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

/// The state of a vehicle's link.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum LinkState {
    /// No heartbeat yet.
    Waiting,
    /// Up: a heartbeat came, and frames have kept arriving since.
    Connected,
    /// Nothing heard for longer than the timeout; the next heartbeat brings the link back.
    Lost,
}

impl std::fmt::Display for LinkState {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            LinkState::Waiting => "waiting",
            LinkState::Connected => "connected",
            LinkState::Lost => "lost",
        })
    }
}

/// Whether a vehicle is on the ground or flying, as it reports it in EXTENDED_SYS_STATE.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum LandedState {
    /// The autopilot does not know.
    Undefined,
    /// On the ground.
    OnGround,
    /// Flying.
    InAir,
    /// Taking off.
    Takeoff,
    /// Landing.
    Landing,
}

impl LandedState {
    /// The state of MAVLink's `MAV_LANDED_STATE`.
    pub fn from_mav(state: MavLandedState) -> LandedState {
        match state {
            MavLandedState::MAV_LANDED_STATE_UNDEFINED => LandedState::Undefined,
            MavLandedState::MAV_LANDED_STATE_ON_GROUND => LandedState::OnGround,
            MavLandedState::MAV_LANDED_STATE_IN_AIR => LandedState::InAir,
            MavLandedState::MAV_LANDED_STATE_TAKEOFF => LandedState::Takeoff,
            MavLandedState::MAV_LANDED_STATE_LANDING => LandedState::Landing,
        }
    }
}

/// Packet loss counted from MAVLink sequence numbers of one sender.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct LossCounter {
    /// Frames received.
    pub received: u64,
    /// Frames missing from the sequence.
    pub lost: u64,
    #[serde(skip)]
    last_seq: Option<u8>,
}

impl LossCounter {
    /// Counts a frame with sequence number `seq`.
    pub fn observe(&mut self, seq: u8) {
        if let Some(last) = self.last_seq {
            let gap = seq.wrapping_sub(last).wrapping_sub(1);
            // A gap of more than half the window is a duplicate or reordering, not 200 losses.
            if gap < 128 {
                self.lost += gap as u64;
            }
        }
        self.last_seq = Some(seq);
        self.received += 1;
    }

    /// Lost / (lost + received), in percent.
    pub fn loss_percent(&self) -> f64 {
        let total = self.lost + self.received;
        if total == 0 {
            0.0
        } else {
            100.0 * self.lost as f64 / total as f64
        }
    }
}

/// Everything the ground station knows about one vehicle.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct VehicleState {
    /// Index in the team (0-based).
    pub index: usize,
    /// MAVLink system id.
    pub system_id: u8,
    /// Link state.
    pub link: LinkState,
    /// Time of the last heartbeat (s, gateway clock).
    pub last_heartbeat_s: Option<f64>,
    /// Time of the last valid frame of any kind (s, gateway clock): the link's liveness.
    pub last_heard_s: Option<f64>,
    /// Armed flag from the heartbeat.
    pub armed: bool,
    /// Flight mode from the heartbeat.
    pub mode: Option<Px4Mode>,
    /// Mode name as PX4 ground stations show it.
    pub mode_name: String,
    /// Battery voltage (V), from SYS_STATUS.
    pub battery_v: Option<f64>,
    /// Battery remaining (%), from SYS_STATUS.
    pub battery_percent: Option<f64>,
    /// Attitude (roll, pitch, yaw) in the world frame (rad), from ATTITUDE_QUATERNION.
    pub attitude_rad: Option<[f64; 3]>,
    /// Position in the world frame (m), from LOCAL_POSITION_NED.
    pub position_m: Option<[f64; 3]>,
    /// Velocity in the world frame (m/s), from LOCAL_POSITION_NED.
    pub velocity_m_s: Option<[f64; 3]>,
    /// Last STATUSTEXT.
    pub status_text: Option<String>,
    /// Landed state from EXTENDED_SYS_STATE, when the vehicle sends it.
    pub landed_state: Option<LandedState>,
    /// Frames received and lost (sequence gaps) from this vehicle's autopilot.
    pub loss: LossCounter,
    /// Packet loss (%).
    pub loss_percent: f64,
    /// The PX4 parameters the lab checks, as far as the vehicle answered (PARAM_VALUE).
    pub params: VehicleParams,
    /// The last ESTIMATOR_STATUS, when the vehicle sent one.
    pub estimator: Option<EstimatorReport>,
}

impl VehicleState {
    /// A vehicle not heard from yet.
    pub fn new(index: usize, system_id: u8) -> VehicleState {
        VehicleState {
            index,
            system_id,
            link: LinkState::Waiting,
            last_heartbeat_s: None,
            last_heard_s: None,
            armed: false,
            mode: None,
            mode_name: "UNKNOWN".into(),
            battery_v: None,
            battery_percent: None,
            attitude_rad: None,
            position_m: None,
            velocity_m_s: None,
            status_text: None,
            landed_state: None,
            loss: LossCounter::default(),
            loss_percent: 0.0,
            params: VehicleParams::default(),
            estimator: None,
        }
    }

    /// Takes in one message from this vehicle (frames from other system ids are the caller's
    /// business and should not reach here).
    pub fn on_message(&mut self, header: &MavHeader, msg: &MavMessage, now_s: f64) {
        self.last_heard_s = Some(now_s);
        self.loss.observe(header.sequence);
        self.loss_percent = self.loss.loss_percent();
        match msg {
            MavMessage::HEARTBEAT(hb) => {
                self.last_heartbeat_s = Some(now_s);
                self.link = LinkState::Connected;
                let report = HeartbeatReport::from_heartbeat(hb);
                self.armed = report.armed;
                if let Some(mode) = report.mode {
                    self.mode = Some(mode);
                    self.mode_name = mode.name();
                }
            }
            MavMessage::SYS_STATUS(s) => {
                if s.voltage_battery != u16::MAX {
                    self.battery_v = Some(s.voltage_battery as f64 / 1000.0);
                }
                if s.battery_remaining >= 0 {
                    self.battery_percent = Some(s.battery_remaining as f64);
                }
            }
            MavMessage::ATTITUDE_QUATERNION(a) => {
                if let Some(r) = world_flu_from_q_ned_frd([a.q1, a.q2, a.q3, a.q4]) {
                    let (roll, pitch, yaw) = r.euler_angles();
                    self.attitude_rad = Some([roll, pitch, yaw]);
                }
            }
            MavMessage::LOCAL_POSITION_NED(p) => {
                let pos = world_from_ned(&Vec3::new(p.x as f64, p.y as f64, p.z as f64));
                let vel = world_from_ned(&Vec3::new(p.vx as f64, p.vy as f64, p.vz as f64));
                if pos.iter().chain(vel.iter()).all(|x| x.is_finite()) {
                    self.position_m = Some([pos.x, pos.y, pos.z]);
                    self.velocity_m_s = Some([vel.x, vel.y, vel.z]);
                }
            }
            MavMessage::EXTENDED_SYS_STATE(s) => {
                self.landed_state = Some(LandedState::from_mav(s.landed_state));
            }
            MavMessage::STATUSTEXT(t) => {
                let text = String::from_utf8_lossy(&t.text[..]);
                self.status_text = Some(text.trim_end_matches('\0').to_string());
            }
            MavMessage::PARAM_VALUE(p) => {
                self.params
                    .on_value(&p.param_id, p.param_value, p.param_type, now_s);
            }
            MavMessage::ESTIMATOR_STATUS(e) => {
                self.estimator = Some(EstimatorReport {
                    flags: e.flags.bits(),
                    at_s: now_s,
                });
            }
            _ => {}
        }
    }

    /// Updates the link state for `now_s`: lost when nothing valid was heard from the vehicle
    /// for longer than `timeout_s` (s). Returns true when the vehicle has just been lost.
    pub fn check_link(&mut self, now_s: f64, timeout_s: f64) -> bool {
        match (self.link, self.last_heard_s) {
            (LinkState::Connected, Some(t)) if now_s - t > timeout_s => {
                self.link = LinkState::Lost;
                true
            }
            _ => false,
        }
    }

    /// True when connected and in `mode`.
    pub fn is_in(&self, mode: Px4Mode) -> bool {
        self.link == LinkState::Connected && self.mode == Some(mode)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use mavlink::dialects::common::{
        ATTITUDE_QUATERNION_DATA, HEARTBEAT_DATA, MavAutopilot, MavModeFlag, MavState, MavType,
    };

    fn header(seq: u8) -> MavHeader {
        MavHeader {
            system_id: 1,
            component_id: 1,
            sequence: seq,
        }
    }

    #[test]
    fn loss_from_sequence_gaps_with_wraparound() {
        let mut c = LossCounter::default();
        for s in [250u8, 251, 253, 254, 255, 0, 1, 5] {
            c.observe(s);
        }
        assert_eq!(c.received, 8);
        assert_eq!(c.lost, 1 + 3);
        // A duplicate is not counted as 255 losses.
        c.observe(5);
        assert_eq!(c.lost, 4);
        assert!((c.loss_percent() - 100.0 * 4.0 / 13.0).abs() < 1e-9);
    }

    fn heartbeat() -> HEARTBEAT_DATA {
        HEARTBEAT_DATA {
            custom_mode: Px4Mode::Offboard.custom_mode(),
            mavtype: MavType::MAV_TYPE_QUADROTOR,
            autopilot: MavAutopilot::MAV_AUTOPILOT_PX4,
            base_mode: MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
                | MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED,
            system_status: MavState::MAV_STATE_ACTIVE,
            mavlink_version: 3,
        }
    }

    #[test]
    fn heartbeat_sets_mode_armed_and_link() {
        let mut v = VehicleState::new(0, 1);
        v.on_message(&header(0), &MavMessage::HEARTBEAT(heartbeat()), 1.0);
        assert_eq!(v.link, LinkState::Connected);
        assert!(v.armed);
        assert!(v.is_in(Px4Mode::Offboard));
        assert!(!v.check_link(3.5, 3.0));
        assert!(v.check_link(4.1, 3.0));
        assert_eq!(v.link, LinkState::Lost);
        assert!(!v.check_link(5.0, 3.0), "reported once");
    }

    fn attitude() -> MavMessage {
        MavMessage::ATTITUDE_QUATERNION(ATTITUDE_QUATERNION_DATA {
            q1: 1.0,
            ..ATTITUDE_QUATERNION_DATA::DEFAULT
        })
    }

    #[test]
    fn any_frame_keeps_the_link_alive_and_silence_loses_it() {
        let mut v = VehicleState::new(0, 1);
        // Telemetry before the first heartbeat does not bring the link up: the armed flag and
        // the mode are still unknown.
        v.on_message(&header(0), &attitude(), 0.5);
        assert_eq!(v.link, LinkState::Waiting);
        assert!(!v.check_link(10.0, 3.0));
        v.on_message(&header(1), &MavMessage::HEARTBEAT(heartbeat()), 1.0);
        assert_eq!(v.link, LinkState::Connected);
        // Ten seconds without a heartbeat but with 20 Hz telemetry: still connected.
        let mut t = 1.0;
        let mut seq = 2u8;
        while t < 11.0 {
            t += 0.05;
            seq = seq.wrapping_add(1);
            v.on_message(&header(seq), &attitude(), t);
            assert!(
                !v.check_link(t, 3.0),
                "lost at {t} s with telemetry arriving"
            );
        }
        assert_eq!(v.last_heartbeat_s, Some(1.0));
        assert_eq!(v.link, LinkState::Connected);
        // Then silence: lost just after the timeout, counted from the last frame.
        assert!(!v.check_link(t + 2.99, 3.0));
        assert!(v.check_link(t + 3.01, 3.0));
        // Telemetry alone does not bring a lost link back; the next heartbeat does.
        v.on_message(&header(seq.wrapping_add(1)), &attitude(), t + 4.0);
        assert_eq!(v.link, LinkState::Lost);
        v.on_message(
            &header(seq.wrapping_add(2)),
            &MavMessage::HEARTBEAT(heartbeat()),
            t + 4.1,
        );
        assert_eq!(v.link, LinkState::Connected);
    }

    #[test]
    fn landed_state_and_status_text() {
        use mavlink::dialects::common::{
            EXTENDED_SYS_STATE_DATA, MavSeverity, MavVtolState, STATUSTEXT_DATA,
        };
        let mut v = VehicleState::new(0, 1);
        assert_eq!(v.landed_state, None, "unknown until the vehicle says");
        for (mav, want) in [
            (MavLandedState::MAV_LANDED_STATE_IN_AIR, LandedState::InAir),
            (
                MavLandedState::MAV_LANDED_STATE_ON_GROUND,
                LandedState::OnGround,
            ),
            (
                MavLandedState::MAV_LANDED_STATE_LANDING,
                LandedState::Landing,
            ),
        ] {
            let msg = MavMessage::EXTENDED_SYS_STATE(EXTENDED_SYS_STATE_DATA {
                vtol_state: MavVtolState::MAV_VTOL_STATE_UNDEFINED,
                landed_state: mav,
            });
            v.on_message(&header(0), &msg, 1.0);
            assert_eq!(v.landed_state, Some(want));
        }
        let mut text = [0u8; 50];
        text[..9].copy_from_slice(b"Armed by ");
        let msg = MavMessage::STATUSTEXT(STATUSTEXT_DATA {
            severity: MavSeverity::MAV_SEVERITY_INFO,
            text: text.into(),
            id: 0,
            chunk_seq: 0,
        });
        v.on_message(&header(1), &msg, 1.0);
        assert_eq!(v.status_text.as_deref(), Some("Armed by "));
    }
}
