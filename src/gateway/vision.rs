//! Motion capture to the vehicles (DESIGN Sect. 10): indoors a PX4 vehicle has a position only
//! from external vision, so the ground station sends each vehicle its own motion-capture pose as
//! ODOMETRY on that vehicle's link, and the lab's geographic origin as its EKF origin.
//!
//! - **ODOMETRY** from the moment a vehicle connects (its first heartbeat), at `vision.rate_hz`:
//!   `frame_id` LOCAL_NED, `child_frame_id` BODY_FRD, `estimator_type` VISION (PX4 routes
//!   VISION / VIO / UNKNOWN odometry to `vehicle_visual_odometry`, which EKF2 fuses, and MOCAP to
//!   `vehicle_mocap_odometry`, which it does not: mavlink_receiver.cpp
//!   `handle_message_odometry`), the pose covariance from `vision.position_std_m` /
//!   `attitude_std_rad`, the velocity covariance from `vision.velocity_std_m_s`, quality 100,
//!   and a `reset_counter` that steps when forwarding resumes after a gap. The conversion to
//!   NED / FRD is [`crate::frames::odometry_ned_frd`]. Only a sample newer than the last one
//!   forwarded is sent, so the rate is at most the motion capture's.
//! - A body whose motion capture is **stale** (older than `mocap.timeout_s`) is not forwarded:
//!   a frozen pose sent as fresh would be fused as truth. PX4's EKF2 then stops fusing external
//!   vision once no sample arrived for `2 * EV_MAX_INTERVAL` = 400 ms and restarts only with
//!   samples less than `EV_MAX_INTERVAL` = 200 ms apart (ekf2
//!   `EKF/aid_sources/external_vision/ev_control.cpp`, `controlExternalVisionFusion`), so the
//!   vehicle falls back to its own failsafe rather than flying on a stale position.
//! - **SET_GPS_GLOBAL_ORIGIN** (`vision.origin_lat_deg` / `lon` / `alt`) once per connection,
//!   re-sent every `vision.origin_resend_s` until the vehicle's GPS_GLOBAL_ORIGIN reports the
//!   same origin or its HOME_POSITION lies in the lab (PX4 has a global home only once it has
//!   an origin), at most `vision.origin_max_sends` times. PX4 >= 1.14 needs the origin for a
//!   global position, which HOLD requires. PX4 turns the message into its
//!   `VEHICLE_CMD_SET_GPS_GLOBAL_ORIGIN` and answers with GPS_GLOBAL_ORIGIN
//!   (mavlink_receiver.cpp `handle_message_set_gps_global_origin`); MAVLink marks the message
//!   superseded by `MAV_CMD_DO_SET_GLOBAL_ORIGIN` (2025), which PX4 releases in the field do not
//!   all take yet, so the message is used (`#[allow(deprecated)]` where it is built).
//!
//! Pure: the station calls [`VisionForwarder::poll`] with the time, the link states and the
//! motion capture, sends what it returns on each vehicle's own link and logs the events.
//! A vehicle whose link is lost (no heartbeat for a while) keeps receiving its pose: its
//! downlink may be the part that failed, and its estimator still needs the position.

use crate::config::{MocapConfig, VisionConfig};
use crate::frames::odometry_ned_frd;
use crate::gateway::mocap::{BodySample, MocapState};
use crate::gateway::registry::LinkState;
#[allow(deprecated)]
use mavlink::dialects::common::{
    GPS_GLOBAL_ORIGIN_DATA, HOME_POSITION_DATA, MavEstimatorType, MavFrame, MavMessage,
    ODOMETRY_DATA, SET_GPS_GLOBAL_ORIGIN_DATA,
};
use serde::{Deserialize, Serialize};

/// ODOMETRY `quality` of a tracked body (0..100, 100 = best): motion capture either tracks a
/// body or it does not, and an untracked body is not forwarded at all.
pub const TRACKED_QUALITY: i8 = 100;

/// A GPS_GLOBAL_ORIGIN confirms the configured origin when it is within this many 1e-7 degrees
/// in latitude and longitude (about 2 cm) ...
pub const ORIGIN_MATCH_E7: i64 = 2;
/// ... and this many millimetres in altitude.
pub const ORIGIN_MATCH_ALT_MM: i64 = 100;
/// A HOME_POSITION confirms the origin when it lies within this horizontal distance of it (m):
/// home is the vehicle's own position, somewhere in the lab.
pub const HOME_IN_LAB_M: f64 = 100.0;

/// How a vehicle confirmed the origin.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum OriginConfirmation {
    /// Its GPS_GLOBAL_ORIGIN reported the configured origin.
    GpsGlobalOrigin,
    /// Its HOME_POSITION lies in the lab, which needs a global origin.
    HomePosition,
}

/// Where SET_GPS_GLOBAL_ORIGIN stands with one vehicle, for its current connection.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(rename_all = "snake_case", tag = "state")]
pub enum OriginState {
    /// The vehicle has not connected yet: nothing sent.
    NotConnected,
    /// Sent `sends` times, the last at `last_sent_s` (s, gateway clock), not confirmed yet.
    Sending {
        /// Times sent in this connection.
        sends: u32,
        /// When it was last sent (s); `None` before the first send.
        last_sent_s: Option<f64>,
    },
    /// The vehicle reported the origin back.
    Confirmed {
        /// Which message confirmed it.
        by: OriginConfirmation,
        /// When (s, gateway clock).
        at_s: f64,
        /// Times it had been sent.
        sends: u32,
    },
    /// Sent `vision.origin_max_sends` times without a confirmation; not sent again before the
    /// next connection (a late confirmation still counts).
    Unconfirmed {
        /// Times sent.
        sends: u32,
    },
}

impl OriginState {
    /// True once the vehicle has confirmed the origin.
    pub fn confirmed(&self) -> bool {
        matches!(self, OriginState::Confirmed { .. })
    }
}

/// Whether a vehicle's own pose is being forwarded to it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(rename_all = "snake_case", tag = "state")]
pub enum Forwarding {
    /// The vehicle has not connected yet: nothing is sent.
    NotConnected,
    /// Connected, but motion capture has not seen this body yet.
    NoSample,
    /// Fresh samples are being forwarded.
    Active,
    /// The body's latest sample is older than `mocap.timeout_s`: nothing is forwarded since
    /// `since_s` (s, gateway clock).
    Stale {
        /// When forwarding stopped (s).
        since_s: f64,
    },
}

/// What the forwarder did for one vehicle.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct VisionStatus {
    /// Whether its pose is being forwarded.
    pub forwarding: Forwarding,
    /// The EKF origin for the current connection.
    pub origin: OriginState,
    /// ODOMETRY frames sent to it.
    pub odometry_sent: u64,
    /// When the last ODOMETRY was sent (s, gateway clock).
    pub last_sent_s: Option<f64>,
    /// The `reset_counter` of the ODOMETRY frames: steps on every resume after a stale gap.
    pub reset_counter: u8,
    /// Connections seen (first heartbeat, and every heartbeat after the link was lost).
    pub connections: u32,
}

impl VisionStatus {
    fn new() -> VisionStatus {
        VisionStatus {
            forwarding: Forwarding::NotConnected,
            origin: OriginState::NotConnected,
            odometry_sent: 0,
            last_sent_s: None,
            reset_counter: 0,
            connections: 0,
        }
    }
}

/// Something worth a log line. JSON: tagged by `event`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "event", rename_all = "snake_case")]
pub enum VisionEvent {
    /// The vehicle connected (its `connection`-th time): forwarding and the origin start.
    Connected {
        /// 1 for the first connection.
        connection: u32,
    },
    /// The vehicle confirmed the origin.
    OriginConfirmed {
        /// Which message confirmed it.
        by: OriginConfirmation,
    },
    /// The origin was sent `sends` times without confirmation.
    OriginUnconfirmed {
        /// Times sent.
        sends: u32,
    },
    /// The body's motion capture went stale: forwarding stopped.
    Stale,
    /// Fresh motion capture again: forwarding resumed with this `reset_counter`.
    Resumed {
        /// The new reset counter.
        reset_counter: u8,
    },
}

impl VisionEvent {
    /// True for what an operator should look at: an unconfirmed origin, stale motion capture.
    pub fn is_warning(&self) -> bool {
        matches!(
            self,
            VisionEvent::OriginUnconfirmed { .. } | VisionEvent::Stale
        )
    }
}

impl std::fmt::Display for VisionEvent {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            VisionEvent::Connected { connection } => write!(
                f,
                "connected (connection {connection}): forwarding motion capture, sending the origin"
            ),
            VisionEvent::OriginConfirmed {
                by: OriginConfirmation::GpsGlobalOrigin,
            } => write!(f, "origin confirmed by GPS_GLOBAL_ORIGIN"),
            VisionEvent::OriginConfirmed {
                by: OriginConfirmation::HomePosition,
            } => write!(f, "origin confirmed by HOME_POSITION"),
            VisionEvent::OriginUnconfirmed { sends } => write!(
                f,
                "origin not confirmed after {sends} SET_GPS_GLOBAL_ORIGIN: no global position, \
                 PX4 HOLD will be refused"
            ),
            VisionEvent::Stale => write!(
                f,
                "motion capture stale: not forwarded (PX4 stops fusing after 400 ms)"
            ),
            VisionEvent::Resumed { reset_counter } => write!(
                f,
                "motion capture fresh again: forwarding resumed (reset_counter {reset_counter})"
            ),
        }
    }
}

/// A frame to send on one vehicle's link.
#[derive(Debug, Clone, PartialEq)]
pub struct Outgoing {
    /// Team index of the vehicle.
    pub vehicle: usize,
    /// The frame.
    pub message: MavMessage,
}

#[derive(Debug, Clone)]
struct VehicleVision {
    system_id: u8,
    status: VisionStatus,
    link: LinkState,
    last_forwarded_us: Option<u64>,
}

/// Which part of the vision feed a forwarder sends (`bridge.enabled` splits it in two).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum VisionRole {
    /// ODOMETRY and the EKF origin: the ground station forwarding vision itself.
    Station,
    /// The EKF origin only: the ground station while the vision bridge sends ODOMETRY (the
    /// origin needs the vehicle's answer, which only the station's link hears).
    OriginOnly,
    /// ODOMETRY only: the vision bridge, which hears none of the vehicles and so treats each as
    /// connected from the start (a vehicle that is not there drops the frames).
    Bridge,
}

impl VisionRole {
    fn sends_odometry(self) -> bool {
        matches!(self, VisionRole::Station | VisionRole::Bridge)
    }

    fn sends_origin(self) -> bool {
        matches!(self, VisionRole::Station | VisionRole::OriginOnly)
    }
}

/// Motion capture to the vehicles. See the module documentation.
#[derive(Debug, Clone)]
pub struct VisionForwarder {
    role: VisionRole,
    config: VisionConfig,
    stale_after_s: f64,
    vehicles: Vec<VehicleVision>,
    next_send_s: f64,
    pose_covariance: [f32; 21],
    velocity_covariance: [f32; 21],
}

/// Diagonal indices of a 6x6 covariance's upper-right triangle, row-major (MAVLink's URT form).
const URT_DIAGONAL: [usize; 6] = [0, 6, 11, 15, 18, 20];

/// A 6x6 URT covariance with variances `diag` on the diagonal and zeros elsewhere.
fn urt_diagonal(diag: [f32; 6]) -> [f32; 21] {
    let mut c = [0.0; 21];
    for (k, &i) in URT_DIAGONAL.iter().enumerate() {
        c[i] = diag[k];
    }
    c
}

impl VisionForwarder {
    /// A forwarder for the vehicles with these system ids, in team order; motion capture is
    /// stale after `mocap.timeout_s`.
    pub fn new(vision: &VisionConfig, mocap: &MocapConfig, system_ids: &[u8]) -> VisionForwarder {
        let p = (vision.position_std_m * vision.position_std_m) as f32;
        let a = (vision.attitude_std_rad * vision.attitude_std_rad) as f32;
        let v = (vision.velocity_std_m_s * vision.velocity_std_m_s) as f32;
        VisionForwarder {
            role: VisionRole::Station,
            config: vision.clone(),
            stale_after_s: mocap.timeout_s,
            vehicles: system_ids
                .iter()
                .map(|&system_id| VehicleVision {
                    system_id,
                    status: VisionStatus::new(),
                    link: LinkState::Waiting,
                    last_forwarded_us: None,
                })
                .collect(),
            next_send_s: 0.0,
            pose_covariance: urt_diagonal([p, p, p, a, a, a]),
            // Body rates are not sent: their variances are unknown (NaN).
            velocity_covariance: urt_diagonal([v, v, v, f32::NAN, f32::NAN, f32::NAN]),
        }
    }

    /// The same forwarder sending only its part of the feed (see [`VisionRole`]).
    pub fn with_role(mut self, role: VisionRole) -> VisionForwarder {
        self.role = role;
        self
    }

    /// What this forwarder sends.
    pub fn role(&self) -> VisionRole {
        self.role
    }

    /// What was done for vehicle `i`.
    pub fn status(&self, i: usize) -> Option<&VisionStatus> {
        self.vehicles.get(i).map(|v| &v.status)
    }

    /// Every vehicle's status, in team order.
    pub fn statuses(&self) -> Vec<VisionStatus> {
        self.vehicles.iter().map(|v| v.status).collect()
    }

    /// The earliest time (s) [`VisionForwarder::poll`] has something to send.
    pub fn next_deadline(&self) -> f64 {
        let mut t = if self.role.sends_odometry() {
            self.next_send_s
        } else {
            f64::INFINITY
        };
        if !self.role.sends_origin() {
            return t;
        }
        for v in &self.vehicles {
            if let OriginState::Sending { last_sent_s, .. } = v.status.origin
                && v.link == LinkState::Connected
            {
                t = t.min(
                    last_sent_s.map_or(f64::NEG_INFINITY, |s| s + self.config.origin_resend_s),
                );
            }
        }
        t
    }

    /// Takes in a frame from vehicle `i` (its own system and component): GPS_GLOBAL_ORIGIN and
    /// HOME_POSITION may confirm the origin.
    pub fn on_message(&mut self, i: usize, msg: &MavMessage, now_s: f64) -> Option<VisionEvent> {
        let by = match msg {
            MavMessage::GPS_GLOBAL_ORIGIN(o) if self.origin_matches(o) => {
                OriginConfirmation::GpsGlobalOrigin
            }
            MavMessage::HOME_POSITION(h) if self.home_in_lab(h) => OriginConfirmation::HomePosition,
            _ => return None,
        };
        let v = self.vehicles.get_mut(i)?;
        let sends = match v.status.origin {
            OriginState::Sending { sends, .. } | OriginState::Unconfirmed { sends } => sends,
            OriginState::NotConnected | OriginState::Confirmed { .. } => return None,
        };
        v.status.origin = OriginState::Confirmed {
            by,
            at_s: now_s,
            sends,
        };
        Some(VisionEvent::OriginConfirmed { by })
    }

    fn origin_e7(&self) -> (i64, i64) {
        (
            (self.config.origin_lat_deg * 1e7).round() as i64,
            (self.config.origin_lon_deg * 1e7).round() as i64,
        )
    }

    fn origin_matches(&self, o: &GPS_GLOBAL_ORIGIN_DATA) -> bool {
        let (lat, lon) = self.origin_e7();
        let alt_mm = (self.config.origin_alt_m * 1000.0).round() as i64;
        (i64::from(o.latitude) - lat).abs() <= ORIGIN_MATCH_E7
            && (i64::from(o.longitude) - lon).abs() <= ORIGIN_MATCH_E7
            && (i64::from(o.altitude) - alt_mm).abs() <= ORIGIN_MATCH_ALT_MM
    }

    fn home_in_lab(&self, h: &HOME_POSITION_DATA) -> bool {
        // Equirectangular distance: exact enough over 100 m.
        const EARTH_RADIUS_M: f64 = 6_371_000.0;
        let lat0 = self.config.origin_lat_deg.to_radians();
        let dlat = (f64::from(h.latitude) * 1e-7).to_radians() - lat0;
        let dlon =
            (f64::from(h.longitude) * 1e-7 - self.config.origin_lon_deg).to_radians() * lat0.cos();
        EARTH_RADIUS_M * (dlat * dlat + dlon * dlon).sqrt() <= HOME_IN_LAB_M
    }

    /// Runs what is due at `now_s` (s, gateway clock) for vehicles whose links are in `links`
    /// (team order): connection changes, origin (re)sends, and one ODOMETRY per connected
    /// vehicle with fresh motion capture when the rate's period has come. Frames go to `out`,
    /// log-worthy changes to `events`.
    pub fn poll(
        &mut self,
        now_s: f64,
        links: &[LinkState],
        mocap: &MocapState,
        out: &mut Vec<Outgoing>,
        events: &mut Vec<(usize, VisionEvent)>,
    ) {
        for i in 0..self.vehicles.len() {
            let link = links.get(i).copied().unwrap_or(LinkState::Waiting);
            if let Some(e) = self.update_link(i, link) {
                events.push((i, e));
            }
            if self.role.sends_origin()
                && let Some(e) = self.origin_step(i, now_s, out)
            {
                events.push((i, e));
            }
        }
        if !self.role.sends_odometry() || now_s < self.next_send_s {
            return;
        }
        let period = 1.0 / self.config.rate_hz;
        // Keep the schedule's phase; after a stall, restart from now.
        self.next_send_s = if now_s - self.next_send_s > period {
            now_s + period
        } else {
            self.next_send_s + period
        };
        for i in 0..self.vehicles.len() {
            if let Some(e) = self.odometry_step(i, now_s, mocap.robot(i), out) {
                events.push((i, e));
            }
        }
    }

    /// A heartbeat after none (or after the link was lost) is a new connection: the origin is
    /// sent again.
    fn update_link(&mut self, i: usize, link: LinkState) -> Option<VisionEvent> {
        let v = &mut self.vehicles[i];
        let was = std::mem::replace(&mut v.link, link);
        if link != LinkState::Connected || was == LinkState::Connected {
            return None;
        }
        v.status.connections += 1;
        if self.role.sends_origin() {
            v.status.origin = OriginState::Sending {
                sends: 0,
                last_sent_s: None,
            };
        }
        if v.status.forwarding == Forwarding::NotConnected {
            v.status.forwarding = Forwarding::NoSample;
        }
        Some(VisionEvent::Connected {
            connection: v.status.connections,
        })
    }

    #[allow(deprecated)] // SET_GPS_GLOBAL_ORIGIN: see the module documentation.
    fn origin_step(
        &mut self,
        i: usize,
        now_s: f64,
        out: &mut Vec<Outgoing>,
    ) -> Option<VisionEvent> {
        let v = &self.vehicles[i];
        let OriginState::Sending { sends, last_sent_s } = v.status.origin else {
            return None;
        };
        let due = last_sent_s.is_none_or(|t| now_s - t >= self.config.origin_resend_s);
        if v.link != LinkState::Connected || !due {
            return None;
        }
        if sends >= self.config.origin_max_sends {
            self.vehicles[i].status.origin = OriginState::Unconfirmed { sends };
            return Some(VisionEvent::OriginUnconfirmed { sends });
        }
        let (latitude, longitude) = self.origin_e7();
        out.push(Outgoing {
            vehicle: i,
            message: MavMessage::SET_GPS_GLOBAL_ORIGIN(SET_GPS_GLOBAL_ORIGIN_DATA {
                latitude: latitude as i32,
                longitude: longitude as i32,
                altitude: (self.config.origin_alt_m * 1000.0).round() as i32,
                target_system: v.system_id,
                time_usec: micros(now_s),
            }),
        });
        self.vehicles[i].status.origin = OriginState::Sending {
            sends: sends + 1,
            last_sent_s: Some(now_s),
        };
        None
    }

    fn odometry_step(
        &mut self,
        i: usize,
        now_s: f64,
        sample: Option<&BodySample>,
        out: &mut Vec<Outgoing>,
    ) -> Option<VisionEvent> {
        let stale_after_s = self.stale_after_s;
        let v = &mut self.vehicles[i];
        if v.status.connections == 0 {
            return None;
        }
        let Some(s) = sample else {
            v.status.forwarding = Forwarding::NoSample;
            return None;
        };
        if now_s - s.received_s > stale_after_s {
            if matches!(v.status.forwarding, Forwarding::Stale { .. }) {
                return None;
            }
            let was_active = v.status.forwarding == Forwarding::Active;
            v.status.forwarding = Forwarding::Stale { since_s: now_s };
            return was_active.then_some(VisionEvent::Stale);
        }
        if v.last_forwarded_us == Some(s.time_us) {
            // No new sample since the last one forwarded.
            return None;
        }
        let event = if matches!(v.status.forwarding, Forwarding::Stale { .. }) {
            v.status.reset_counter = v.status.reset_counter.wrapping_add(1);
            Some(VisionEvent::Resumed {
                reset_counter: v.status.reset_counter,
            })
        } else {
            None
        };
        v.status.forwarding = Forwarding::Active;
        v.last_forwarded_us = Some(s.time_us);
        v.status.odometry_sent += 1;
        v.status.last_sent_s = Some(now_s);
        let message = MavMessage::ODOMETRY(odometry(
            s,
            v.status.reset_counter,
            &self.pose_covariance,
            &self.velocity_covariance,
        ));
        out.push(Outgoing {
            vehicle: i,
            message,
        });
        event
    }
}

/// Seconds on the gateway clock to MAVLink microseconds (0 before the clock's start).
fn micros(t_s: f64) -> u64 {
    (t_s.max(0.0) * 1e6).round() as u64
}

/// The ODOMETRY frame of a motion-capture sample. `time_usec` is the sample's arrival on the
/// gateway clock: PX4 maps it onto its own clock through TIMESYNC and otherwise stamps the
/// frame on arrival (mavlink_receiver.cpp, `_mavlink_timesync.sync_stamp`).
pub fn odometry(
    sample: &BodySample,
    reset_counter: u8,
    pose_covariance: &[f32; 21],
    velocity_covariance: &[f32; 21],
) -> ODOMETRY_DATA {
    let o = odometry_ned_frd(
        &sample.position_m,
        &sample.world_from_body,
        &sample.velocity_m_s,
    );
    ODOMETRY_DATA {
        time_usec: micros(sample.received_s),
        x: o.position_ned_m.x as f32,
        y: o.position_ned_m.y as f32,
        z: o.position_ned_m.z as f32,
        q: o.q_ned_frd,
        vx: o.velocity_frd_m_s.x as f32,
        vy: o.velocity_frd_m_s.y as f32,
        vz: o.velocity_frd_m_s.z as f32,
        rollspeed: f32::NAN,
        pitchspeed: f32::NAN,
        yawspeed: f32::NAN,
        pose_covariance: *pose_covariance,
        velocity_covariance: *velocity_covariance,
        frame_id: MavFrame::MAV_FRAME_LOCAL_NED,
        child_frame_id: MavFrame::MAV_FRAME_BODY_FRD,
        reset_counter,
        estimator_type: MavEstimatorType::MAV_ESTIMATOR_TYPE_VISION,
        quality: TRACKED_QUALITY,
    }
}

#[cfg(test)]
#[allow(deprecated)] // SET_GPS_GLOBAL_ORIGIN_DATA.
mod tests {
    use super::*;
    use crate::config::Config;
    use crate::frames::rotation_from_euler;
    use crate::gateway::mocap::{Body, sample_from_odometry};
    use crate::mechanics::Vec3;

    struct Rig {
        cfg: Config,
        fwd: VisionForwarder,
        mocap: MocapState,
        out: Vec<Outgoing>,
        events: Vec<(usize, VisionEvent)>,
        t_us: u64,
    }

    impl Rig {
        fn new() -> Rig {
            let cfg = Config::default();
            let ids: Vec<u8> = cfg.network.vehicles.iter().map(|v| v.system_id).collect();
            Rig {
                fwd: VisionForwarder::new(&cfg.vision, &cfg.mocap, &ids),
                mocap: MocapState::new(&cfg),
                cfg,
                out: Vec::new(),
                events: Vec::new(),
                t_us: 0,
            }
        }

        /// Motion capture of robot `i` at `p`, received at `now_s`.
        fn capture(&mut self, i: usize, p: Vec3, now_s: f64) {
            self.t_us += 10_000;
            let sample = BodySample {
                time_us: self.t_us,
                received_s: now_s,
                captured_s: now_s,
                position_m: p,
                velocity_m_s: Vec3::zeros(),
                world_from_body: rotation_from_euler(0.05, -0.02, 0.7),
            };
            self.mocap.observe(Body::Robot(i), &sample).unwrap();
        }

        fn poll(&mut self, now_s: f64, links: [LinkState; 3]) {
            self.fwd
                .poll(now_s, &links, &self.mocap, &mut self.out, &mut self.events);
        }

        fn sent(&mut self) -> Vec<Outgoing> {
            std::mem::take(&mut self.out)
        }
    }

    use LinkState::{Connected, Lost, Waiting};

    #[test]
    fn each_role_sends_only_its_part_of_the_feed() {
        let kinds = |role: VisionRole| {
            let mut rig = Rig::new();
            rig.fwd = rig.fwd.clone().with_role(role);
            let mut odometry = 0;
            let mut origins = 0;
            for k in 0..200 {
                let t = k as f64 * 0.01;
                rig.capture(0, Vec3::new(0.1, 0.2, 1.0), t);
                rig.poll(t, [Connected, Waiting, Waiting]);
                for o in rig.sent() {
                    match o.message {
                        MavMessage::ODOMETRY(_) => odometry += 1,
                        MavMessage::SET_GPS_GLOBAL_ORIGIN(_) => origins += 1,
                        m => panic!("{role:?} sent {m:?}"),
                    }
                }
            }
            let deadline = rig.fwd.next_deadline();
            (odometry, origins, deadline)
        };
        let (odometry, origins, _) = kinds(VisionRole::Station);
        assert!(odometry >= 55 && origins >= 2, "{odometry} {origins}");
        let (odometry, origins, deadline) = kinds(VisionRole::OriginOnly);
        assert_eq!(odometry, 0);
        assert!(origins >= 2);
        assert!(deadline.is_finite(), "the origin's resend is its deadline");
        let (odometry, origins, deadline) = kinds(VisionRole::Bridge);
        assert!(odometry >= 55, "{odometry}");
        assert_eq!(origins, 0);
        assert!(deadline > 1.9, "no origin resend due: {deadline}");
    }

    #[test]
    fn nothing_before_connection_then_odometry_at_the_rate_in_ned_frd_vision() {
        let mut rig = Rig::new();
        let p = Vec3::new(0.4, -0.3, 1.5);
        // 100 Hz motion capture, robot 0 only; nobody connected for the first second.
        let mut odometry_at = Vec::new();
        for k in 0..300 {
            let t = k as f64 * 0.01;
            rig.capture(0, p, t);
            let link = if t < 1.0 { Waiting } else { Connected };
            rig.poll(t, [link, Waiting, Waiting]);
            for o in rig.sent() {
                assert_eq!(o.vehicle, 0, "{o:?}");
                if let MavMessage::ODOMETRY(d) = &o.message {
                    odometry_at.push(t);
                    assert_eq!(d.frame_id, MavFrame::MAV_FRAME_LOCAL_NED);
                    assert_eq!(d.child_frame_id, MavFrame::MAV_FRAME_BODY_FRD);
                    assert_eq!(
                        d.estimator_type,
                        MavEstimatorType::MAV_ESTIMATOR_TYPE_VISION
                    );
                    assert_eq!(d.quality, TRACKED_QUALITY);
                    assert_eq!(d.reset_counter, 0);
                    // Its own pose, through the frames module, back to the world.
                    let back = sample_from_odometry(d, t).unwrap();
                    assert!((back.position_m - p).norm() < 1e-6);
                    // Covariances from the config: std^2 on the diagonal.
                    let ps = rig.cfg.vision.position_std_m as f32;
                    assert!((d.pose_covariance[0] - ps * ps).abs() < 1e-9);
                    assert!((d.pose_covariance[11] - ps * ps).abs() < 1e-9);
                    let a = rig.cfg.vision.attitude_std_rad as f32;
                    assert!((d.pose_covariance[20] - a * a).abs() < 1e-9);
                    assert_eq!(d.pose_covariance[1], 0.0);
                    let v = rig.cfg.vision.velocity_std_m_s as f32;
                    assert!((d.velocity_covariance[6] - v * v).abs() < 1e-9);
                }
            }
        }
        assert!(odometry_at[0] >= 1.0, "nothing before the connection");
        // 30 Hz over the two connected seconds (the 100 Hz samples quantize the period).
        let n = odometry_at.len() as f64;
        assert!((n / 2.0 - 30.0).abs() <= 1.0, "{n} frames in 2 s");
        let max_gap = odometry_at
            .windows(2)
            .map(|w| w[1] - w[0])
            .fold(0.0, f64::max);
        assert!(max_gap <= 0.04 + 1e-9, "gap {max_gap}");
        assert_eq!(rig.fwd.status(0).unwrap().forwarding, Forwarding::Active);
        assert_eq!(
            rig.fwd.status(1).unwrap().forwarding,
            Forwarding::NotConnected
        );
    }

    #[test]
    fn the_same_sample_is_never_sent_twice() {
        let mut rig = Rig::new();
        rig.capture(0, Vec3::new(0.0, 0.0, 1.0), 0.0);
        let mut count = 0;
        for k in 0..10 {
            // 30 Hz polling for 0.2 s (within the stale timeout), one sample only.
            rig.poll(k as f64 / 30.0 * 0.6, [Connected, Waiting, Waiting]);
            count += rig
                .sent()
                .iter()
                .filter(|o| matches!(o.message, MavMessage::ODOMETRY(_)))
                .count();
        }
        assert_eq!(count, 1);
    }

    #[test]
    fn stale_motion_capture_stops_forwarding_and_a_resume_steps_the_reset_counter() {
        let mut rig = Rig::new();
        let p = Vec3::new(1.0, 0.5, 0.2);
        let mut last_odometry = None;
        let mut resets = Vec::new();
        for k in 0..400 {
            let t = k as f64 * 0.01;
            // Motion capture loses the body between 1.0 s and 2.0 s.
            if !(1.0..2.0).contains(&t) {
                rig.capture(0, p, t);
            }
            rig.poll(t, [Connected, Waiting, Waiting]);
            for o in rig.sent() {
                if let MavMessage::ODOMETRY(d) = &o.message {
                    if (1.0 + rig.cfg.mocap.timeout_s + 0.01..2.0).contains(&t) {
                        panic!("forwarded stale motion capture at {t}");
                    }
                    last_odometry = Some(t);
                    resets.push(d.reset_counter);
                }
            }
            if (1.3..2.0).contains(&t) {
                assert!(matches!(
                    rig.fwd.status(0).unwrap().forwarding,
                    Forwarding::Stale { .. }
                ));
            }
        }
        assert!(last_odometry.unwrap() > 3.9);
        assert_eq!(resets.first(), Some(&0));
        assert_eq!(resets.last(), Some(&1));
        let ev: Vec<_> = rig.events.iter().map(|e| e.1).collect();
        assert!(ev.contains(&VisionEvent::Stale), "{ev:?}");
        assert!(
            ev.contains(&VisionEvent::Resumed { reset_counter: 1 }),
            "{ev:?}"
        );
    }

    #[allow(deprecated)]
    fn origin_sends(out: &[Outgoing]) -> Vec<SET_GPS_GLOBAL_ORIGIN_DATA> {
        out.iter()
            .filter_map(|o| match &o.message {
                MavMessage::SET_GPS_GLOBAL_ORIGIN(d) => Some(d.clone()),
                _ => None,
            })
            .collect()
    }

    #[test]
    fn the_origin_is_resent_until_confirmed_and_bounded_per_connection() {
        let mut rig = Rig::new();
        let mut sent = Vec::new();
        // Vehicle 1 never confirms: origin_max_sends, one per origin_resend_s.
        for k in 0..2000 {
            let t = k as f64 * 0.01;
            rig.poll(t, [Waiting, Connected, Waiting]);
            sent.extend(origin_sends(&rig.sent()).into_iter().map(|d| (t, d)));
        }
        let max = rig.cfg.vision.origin_max_sends;
        assert_eq!(sent.len(), max as usize);
        let (lat, lon, alt) = (sent[0].1.latitude, sent[0].1.longitude, sent[0].1.altitude);
        assert_eq!(lat, (rig.cfg.vision.origin_lat_deg * 1e7).round() as i32);
        assert_eq!(lon, (rig.cfg.vision.origin_lon_deg * 1e7).round() as i32);
        assert_eq!(alt, (rig.cfg.vision.origin_alt_m * 1000.0).round() as i32);
        assert_eq!(sent[0].1.target_system, 2);
        for w in sent.windows(2) {
            assert!((w[1].0 - w[0].0 - rig.cfg.vision.origin_resend_s).abs() < 0.011);
        }
        assert_eq!(
            rig.fwd.status(1).unwrap().origin,
            OriginState::Unconfirmed { sends: max }
        );
        // The link is lost and comes back: a new connection sends the origin again ...
        rig.poll(20.0, [Waiting, Lost, Waiting]);
        rig.poll(21.0, [Waiting, Connected, Waiting]);
        assert_eq!(origin_sends(&rig.sent()).len(), 1);
        assert_eq!(rig.fwd.status(1).unwrap().connections, 2);
        // ... until GPS_GLOBAL_ORIGIN reports it back: then never again.
        let echo = MavMessage::GPS_GLOBAL_ORIGIN(GPS_GLOBAL_ORIGIN_DATA {
            latitude: lat + 1,
            longitude: lon,
            altitude: alt + 40,
            time_usec: 0,
        });
        // Another origin does not confirm.
        let elsewhere = MavMessage::GPS_GLOBAL_ORIGIN(GPS_GLOBAL_ORIGIN_DATA {
            latitude: lat + 1000,
            ..GPS_GLOBAL_ORIGIN_DATA::DEFAULT
        });
        assert_eq!(rig.fwd.on_message(1, &elsewhere, 21.2), None);
        assert_eq!(
            rig.fwd.on_message(1, &echo, 21.3),
            Some(VisionEvent::OriginConfirmed {
                by: OriginConfirmation::GpsGlobalOrigin
            })
        );
        assert!(rig.fwd.status(1).unwrap().origin.confirmed());
        for k in 0..500 {
            rig.poll(21.3 + k as f64 * 0.01, [Waiting, Connected, Waiting]);
        }
        assert!(origin_sends(&rig.sent()).is_empty());
    }

    #[test]
    fn a_home_position_in_the_lab_confirms_the_origin() {
        let mut rig = Rig::new();
        rig.poll(0.0, [Connected, Connected, Waiting]);
        assert_eq!(origin_sends(&rig.sent()).len(), 2);
        let (lat, lon) = rig.fwd.origin_e7();
        // 3 m north and 2 m east of the origin: in the lab.
        let near = HOME_POSITION_DATA {
            latitude: (lat + 270) as i32,
            longitude: (lon + 234) as i32,
            ..HOME_POSITION_DATA::DEFAULT
        };
        // A home that is not in the lab (no origin yet: PX4 reports zeros).
        let far = HOME_POSITION_DATA::DEFAULT;
        assert_eq!(
            rig.fwd.on_message(0, &MavMessage::HOME_POSITION(far), 0.5),
            None
        );
        assert_eq!(
            rig.fwd.on_message(0, &MavMessage::HOME_POSITION(near), 0.5),
            Some(VisionEvent::OriginConfirmed {
                by: OriginConfirmation::HomePosition
            })
        );
        match rig.fwd.status(0).unwrap().origin {
            OriginState::Confirmed { by, sends, .. } => {
                assert_eq!((by, sends), (OriginConfirmation::HomePosition, 1));
            }
            other => panic!("{other:?}"),
        }
        assert!(!rig.fwd.status(1).unwrap().origin.confirmed());
    }

    #[test]
    fn next_deadline_covers_the_rate_and_the_origin() {
        let mut rig = Rig::new();
        rig.poll(0.0, [Connected, Waiting, Waiting]);
        rig.sent();
        let period = 1.0 / rig.cfg.vision.rate_hz;
        assert!((rig.fwd.next_deadline() - period).abs() < 1e-12);
        // A vehicle connecting makes its first origin send due at once.
        rig.fwd.update_link(1, Connected);
        assert_eq!(rig.fwd.next_deadline(), f64::NEG_INFINITY);
    }
}
