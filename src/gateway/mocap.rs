//! Motion capture input (the paper's Vicon, docs/DESIGN.md Sect. 10): MAVLink from the
//! motion-capture system (one component per tracked body: ODOMETRY in LOCAL_NED or LOCAL_FRD,
//! or ATT_POS_MOCAP, as MAVROS's mocap plugin sends it), converted to the world frame at the
//! boundary and kept as the latest sample per body.
//!
//! A lab's own protocols (NatNet, VRPN) reach this state through [`crate::gateway::capture`],
//! which turns each rigid body it is asked for into the ODOMETRY such a source would send, so
//! that one path takes in, logs and replays every source.
//!
//! Velocities: a source that sends none (ATT_POS_MOCAP, NatNet, VRPN) or sends them as unknown
//! (NaN, as MAVLink defines it) gets them derived here, per body, as the least-squares slope of
//! its positions over the last `mocap.velocity_window_s` on the capture clock ([`VelocityWindow`]).

use crate::config::{Config, MocapConfig, NetworkConfig};
use crate::frames::{flu_from_frd, world_flu_from_q_ned_frd, world_from_ned};
use crate::mechanics::{Pose, Vec3};
use mavlink::MavHeader;
use mavlink::dialects::common::{ATT_POS_MOCAP_DATA, MavFrame, MavMessage, ODOMETRY_DATA};
use nalgebra::Rotation3;
use std::collections::VecDeque;

/// Which body a motion-capture component tracks. JSON: `{"robot": 0}` or `"payload"`.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize, schemars::JsonSchema,
)]
#[serde(rename_all = "snake_case")]
pub enum Body {
    /// Robot `i` (0-based team index).
    Robot(usize),
    /// The payload (pose of frame B at the centre of mass).
    Payload,
}

impl std::fmt::Display for Body {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Body::Robot(i) => write!(f, "robot {}", i + 1),
            Body::Payload => write!(f, "payload"),
        }
    }
}

/// One motion-capture sample in the world frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BodySample {
    /// Capture time on the motion-capture clock (us).
    pub time_us: u64,
    /// When the gateway received it (s, gateway clock).
    pub received_s: f64,
    /// The capture time mapped onto the gateway clock (s): `time_us` plus the offset between
    /// the clocks that [`CaptureClock`] estimates (the source's fastest delivery taken as
    /// instantaneous), never after `received_s`.
    pub captured_s: f64,
    /// Position in W (m): the body origin (for the payload: its centre of mass).
    pub position_m: Vec3,
    /// Velocity in W (m/s): the source's, or derived from its positions when it sent none.
    pub velocity_m_s: Vec3,
    /// Attitude: world from body (FLU).
    pub world_from_body: Rotation3<f64>,
}

impl BodySample {
    /// The sample as a payload pose.
    pub fn pose(&self) -> Pose {
        Pose {
            position_m: self.position_m,
            world_from_body: self.world_from_body,
        }
    }
}

/// Why a motion-capture frame was not used.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MocapReject {
    /// Not from the motion-capture system id.
    WrongSystem,
    /// A component that tracks no configured body.
    UnknownBody,
    /// Neither ODOMETRY nor ATT_POS_MOCAP, or ODOMETRY in frames other than LOCAL_NED /
    /// LOCAL_FRD (pose) and BODY_FRD / LOCAL_NED / LOCAL_FRD (velocity).
    Unsupported,
    /// NaN, infinite or zero quaternion.
    Invalid,
    /// Older than (or as old as) the body's latest sample.
    Stale,
}

/// The latest sample of every tracked body.
#[derive(Debug, Clone)]
pub struct MocapState {
    system_id: u8,
    payload_component: u8,
    robot_components: Vec<u8>,
    robots: Vec<Option<BodySample>>,
    payload: Option<BodySample>,
    /// Per body (the robots, then the payload): the positions velocities are derived from.
    windows: Vec<VelocityWindow>,
    /// Per body (the robots, then the payload): its name in the motion-capture system.
    names: Vec<String>,
    /// The motion-capture clock against the gateway's.
    clock: CaptureClock,
    /// Frames accepted.
    pub accepted: u64,
    /// Frames rejected.
    pub rejected: u64,
}

impl MocapState {
    /// Tracks the payload and one robot per configured vehicle, the bodies named as the
    /// configuration names them ([`Config::mocap_body_names`]).
    pub fn new(config: &Config) -> MocapState {
        let names = config.mocap_body_names();
        MocapState::with_names(
            &config.mocap,
            &config.network,
            names.robots.into_iter().chain([names.payload]).collect(),
        )
    }

    fn with_names(mocap: &MocapConfig, network: &NetworkConfig, names: Vec<String>) -> MocapState {
        let robot_components: Vec<u8> = network.vehicles.iter().map(|v| v.system_id).collect();
        let n = robot_components.len();
        MocapState {
            system_id: mocap.system_id,
            payload_component: mocap.payload_component_id,
            robots: vec![None; n],
            robot_components,
            payload: None,
            windows: vec![VelocityWindow::new(mocap.velocity_window_s); n + 1],
            names,
            clock: CaptureClock::default(),
            accepted: 0,
            rejected: 0,
        }
    }

    /// The name of `body` in the motion-capture system (`network.vehicles[i].mocap_body`,
    /// `payload.mocap_body`, or their defaults).
    pub fn name_of(&self, body: Body) -> &str {
        let i = match body {
            Body::Robot(i) => i,
            Body::Payload => self.robots.len(),
        };
        self.names.get(i).map_or("", String::as_str)
    }

    /// The MAVLink component id that carries `body`'s samples (the robot's vehicle system id,
    /// `mocap.payload_component_id` for the payload); `None` for a robot index out of range.
    pub fn component_of(&self, body: Body) -> Option<u8> {
        match body {
            Body::Payload => Some(self.payload_component),
            Body::Robot(i) => self.robot_components.get(i).copied(),
        }
    }

    /// The body named `name` in the motion-capture system, if the configuration asks for it.
    pub fn body_named(&self, name: &str) -> Option<Body> {
        let i = self.names.iter().position(|n| n == name)?;
        Some(if i == self.robots.len() {
            Body::Payload
        } else {
            Body::Robot(i)
        })
    }

    /// The bodies that have never had a sample (the names a preflight reports).
    pub fn never_seen(&self) -> Vec<Body> {
        let mut out: Vec<Body> = (0..self.robots.len())
            .filter(|&i| self.robots[i].is_none())
            .map(Body::Robot)
            .collect();
        if self.payload.is_none() {
            out.push(Body::Payload);
        }
        out
    }

    /// The body tracked by `component`.
    pub fn body_of(&self, component: u8) -> Option<Body> {
        if component == self.payload_component {
            return Some(Body::Payload);
        }
        self.robot_components
            .iter()
            .position(|&c| c == component)
            .map(Body::Robot)
    }

    /// Takes in one frame; returns the body it updated.
    pub fn on_message(
        &mut self,
        header: &MavHeader,
        msg: &MavMessage,
        received_s: f64,
    ) -> Result<Body, MocapReject> {
        let r = self.accept(header, msg, received_s);
        match r {
            Ok(_) => self.accepted += 1,
            Err(_) => self.rejected += 1,
        }
        r
    }

    fn accept(
        &mut self,
        header: &MavHeader,
        msg: &MavMessage,
        received_s: f64,
    ) -> Result<Body, MocapReject> {
        if header.system_id != u32::from(self.system_id) {
            return Err(MocapReject::WrongSystem);
        }
        let body = self
            .body_of(header.component_id)
            .ok_or(MocapReject::UnknownBody)?;
        let measured = match msg {
            MavMessage::ODOMETRY(odo) => measured_from_odometry(odo)?,
            MavMessage::ATT_POS_MOCAP(m) => measured_from_att_pos_mocap(m)?,
            _ => return Err(MocapReject::Unsupported),
        };
        let index = match body {
            Body::Robot(i) => i,
            Body::Payload => self.robots.len(),
        };
        let slot = match body {
            Body::Payload => &mut self.payload,
            Body::Robot(i) => &mut self.robots[i],
        };
        if slot.is_some_and(|s| s.time_us >= measured.time_us) {
            return Err(MocapReject::Stale);
        }
        let window = &mut self.windows[index];
        let t_s = measured.time_us as f64 * 1e-6;
        let derived = window.push(t_s, &measured.position_m);
        let captured_s = self.clock.map(t_s, received_s);
        *slot = Some(BodySample {
            time_us: measured.time_us,
            received_s,
            captured_s,
            position_m: measured.position_m,
            velocity_m_s: measured.velocity_m_s.unwrap_or(derived),
            world_from_body: measured.world_from_body,
        });
        Ok(body)
    }

    /// Latest payload sample.
    pub fn payload(&self) -> Option<&BodySample> {
        self.payload.as_ref()
    }

    /// Latest sample of robot `i`.
    pub fn robot(&self, i: usize) -> Option<&BodySample> {
        self.robots.get(i).and_then(|s| s.as_ref())
    }

    /// Every robot's latest sample.
    pub fn robots(&self) -> &[Option<BodySample>] {
        &self.robots
    }

    /// True when the payload and every robot have a sample received within `timeout_s` of `now_s`.
    pub fn fresh(&self, now_s: f64, timeout_s: f64) -> bool {
        let ok = |s: &Option<BodySample>| s.is_some_and(|s| now_s - s.received_s <= timeout_s);
        ok(&self.payload) && self.robots.iter().all(ok)
    }

    /// The bodies whose latest sample is older than `timeout_s` (or missing).
    pub fn stale_bodies(&self, now_s: f64, timeout_s: f64) -> Vec<Body> {
        let stale = |s: &Option<BodySample>| !s.is_some_and(|s| now_s - s.received_s <= timeout_s);
        let mut out: Vec<Body> = (0..self.robots.len())
            .filter(|&i| stale(&self.robots[i]))
            .map(Body::Robot)
            .collect();
        if stale(&self.payload) {
            out.push(Body::Payload);
        }
        out
    }
}

#[cfg(test)]
impl MocapState {
    /// Test helper: `sample` of `body` sent as the motion-capture system sends it (an ODOMETRY
    /// frame from its system id and the body's component, stamped `sample.time_us`), taken in
    /// through [`MocapState::on_message`] at `sample.received_s`.
    pub(crate) fn observe(&mut self, body: Body, sample: &BodySample) -> Result<Body, MocapReject> {
        let component_id = match body {
            Body::Payload => self.payload_component,
            Body::Robot(i) => self.robot_components[i],
        };
        let header = MavHeader {
            system_id: self.system_id.into(),
            component_id,
            sequence: 0,
        };
        let mut frame = crate::gateway::vision::odometry(sample, 0, &[0.0; 21], &[0.0; 21]);
        frame.time_usec = sample.time_us;
        self.on_message(&header, &MavMessage::ODOMETRY(frame), sample.received_s)
    }
}

/// One frame's measurement in W, before the state adds what the source did not send.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Measured {
    /// Capture time on the motion-capture clock (us).
    pub time_us: u64,
    /// Position in W (m).
    pub position_m: Vec3,
    /// Velocity in W (m/s); `None` when the source sent none or sent it as unknown (NaN).
    pub velocity_m_s: Option<Vec3>,
    /// Attitude: world from body (FLU).
    pub world_from_body: Rotation3<f64>,
}

/// ODOMETRY to a world-frame measurement.
///
/// Pose frames: LOCAL_NED, and LOCAL_FRD, a local frame whose x points wherever the
/// motion-capture system's x does (PX4 takes both as a vision frame: mavlink_receiver.cpp,
/// `handle_message_odometry`); skyhook's world frame W is the motion-capture frame, so an FRD
/// x axis is W's x as NED's north is. Velocity frames: BODY_FRD, LOCAL_NED, LOCAL_FRD; any
/// velocity component NaN means "unknown" (the message definition) and the state derives it.
pub fn measured_from_odometry(odo: &ODOMETRY_DATA) -> Result<Measured, MocapReject> {
    if !matches!(
        odo.frame_id,
        MavFrame::MAV_FRAME_LOCAL_NED | MavFrame::MAV_FRAME_LOCAL_FRD
    ) {
        return Err(MocapReject::Unsupported);
    }
    let world_from_body = world_flu_from_q_ned_frd(odo.q).ok_or(MocapReject::Invalid)?;
    let position_m = world_from_ned(&Vec3::new(odo.x as f64, odo.y as f64, odo.z as f64));
    let v = Vec3::new(odo.vx as f64, odo.vy as f64, odo.vz as f64);
    let velocity_m_s = if v.iter().any(|x| x.is_nan()) {
        None
    } else {
        Some(match odo.child_frame_id {
            MavFrame::MAV_FRAME_BODY_FRD => world_from_body * flu_from_frd(&v),
            MavFrame::MAV_FRAME_LOCAL_NED | MavFrame::MAV_FRAME_LOCAL_FRD => world_from_ned(&v),
            _ => return Err(MocapReject::Unsupported),
        })
    };
    let finite = position_m.iter().all(|x| x.is_finite())
        && velocity_m_s.is_none_or(|v| v.iter().all(|x| x.is_finite()));
    if !finite {
        return Err(MocapReject::Invalid);
    }
    Ok(Measured {
        time_us: odo.time_usec,
        position_m,
        velocity_m_s,
        world_from_body,
    })
}

/// ODOMETRY to a world-frame sample received at `received_s`, without the derivation of
/// unknown velocities that [`MocapState`] adds (they are zero here).
pub fn sample_from_odometry(
    odo: &ODOMETRY_DATA,
    received_s: f64,
) -> Result<BodySample, MocapReject> {
    let m = measured_from_odometry(odo)?;
    Ok(BodySample {
        time_us: m.time_us,
        received_s,
        captured_s: received_s,
        position_m: m.position_m,
        velocity_m_s: m.velocity_m_s.unwrap_or_else(Vec3::zeros),
        world_from_body: m.world_from_body,
    })
}

/// ATT_POS_MOCAP (as MAVROS's mocap plugin sends it: position NED, q = [w, x, y, z] NED from
/// FRD, no velocity) to a world-frame measurement.
pub fn measured_from_att_pos_mocap(m: &ATT_POS_MOCAP_DATA) -> Result<Measured, MocapReject> {
    let world_from_body = world_flu_from_q_ned_frd(m.q).ok_or(MocapReject::Invalid)?;
    let position_m = world_from_ned(&Vec3::new(m.x as f64, m.y as f64, m.z as f64));
    if !position_m.iter().all(|x| x.is_finite()) {
        return Err(MocapReject::Invalid);
    }
    Ok(Measured {
        time_us: m.time_usec,
        position_m,
        velocity_m_s: None,
        world_from_body,
    })
}

/// How fast the estimated offset between the clocks may grow (s per s of the gateway clock):
/// 100 ppm, well above a crystal's drift (tens of ppm), so that a drifting clock is followed
/// while one late sample moves the estimate by no more than this over its gap.
const CLOCK_DRIFT_S_PER_S: f64 = 1e-4;

/// A jump of the offset larger than this (s) is a restarted clock: the estimate starts again.
const CLOCK_RESET_S: f64 = 1.0;

/// The offset from a motion-capture clock to the gateway's: the least `received - captured`
/// seen, allowed to grow at [`CLOCK_DRIFT_S_PER_S`] so that it follows a drifting clock, and
/// restarted when the source's clock jumps back by more than [`CLOCK_RESET_S`].
///
/// A capture mapped with it lands at most at its receipt; the latency of the fastest delivery
/// is folded into the offset (one-way delay cannot be measured from one side).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct CaptureClock {
    offset_s: Option<f64>,
    last_received_s: f64,
}

impl CaptureClock {
    /// Maps `capture_s` (s, the source's clock) received at `received_s` (s, the gateway's)
    /// onto the gateway's clock, updating the estimate.
    pub fn map(&mut self, capture_s: f64, received_s: f64) -> f64 {
        let d = received_s - capture_s;
        let offset = match self.offset_s {
            Some(o) if d - o <= CLOCK_RESET_S => {
                let aged = o + CLOCK_DRIFT_S_PER_S * (received_s - self.last_received_s).max(0.0);
                d.min(aged)
            }
            _ => d,
        };
        self.offset_s = Some(offset);
        self.last_received_s = received_s;
        capture_s + offset
    }

    /// The current estimate (s): gateway time minus source time; `None` before a sample.
    pub fn offset_s(&self) -> Option<f64> {
        self.offset_s
    }
}

/// The most samples a [`VelocityWindow`] keeps, whatever its length (at 360 Hz, 60 ms).
const WINDOW_MAX_SAMPLES: usize = 24;

/// A body's recent positions on the capture clock, and their least-squares slope: the velocity
/// of a source that sends none.
///
/// The slope of a line fitted to N positions h apart, each with noise sigma, has the standard
/// deviation sigma * sqrt(12 / (N (N^2 - 1))) / h and lags by half the window: 1 mm at 100 Hz
/// over 50 ms (N = 6) gives 0.024 m/s and 25 ms.
#[derive(Debug, Clone)]
pub struct VelocityWindow {
    window_s: f64,
    samples: VecDeque<(f64, Vec3)>,
}

impl VelocityWindow {
    /// A window `window_s` long (s).
    pub fn new(window_s: f64) -> VelocityWindow {
        VelocityWindow {
            window_s,
            samples: VecDeque::with_capacity(WINDOW_MAX_SAMPLES),
        }
    }

    /// Adds the position `p_m` captured at `t_s` (s) and returns the slope over the window
    /// (m/s); zero with fewer than two samples. A time not after the last one restarts the
    /// window (a source restarted its clock).
    pub fn push(&mut self, t_s: f64, p_m: &Vec3) -> Vec3 {
        if self.samples.back().is_some_and(|(t, _)| *t >= t_s) {
            self.samples.clear();
        }
        while self
            .samples
            .front()
            .is_some_and(|(t, _)| t_s - t > self.window_s)
            || self.samples.len() >= WINDOW_MAX_SAMPLES
        {
            self.samples.pop_front();
        }
        self.samples.push_back((t_s, *p_m));
        self.slope()
    }

    fn slope(&self) -> Vec3 {
        let n = self.samples.len();
        if n < 2 {
            return Vec3::zeros();
        }
        let t_mean = self.samples.iter().map(|(t, _)| t).sum::<f64>() / n as f64;
        let p_mean = self.samples.iter().map(|(_, p)| p).sum::<Vec3>() / n as f64;
        let (mut stt, mut stp) = (0.0, Vec3::zeros());
        for (t, p) in &self.samples {
            let dt = t - t_mean;
            stt += dt * dt;
            stp += (p - p_mean) * dt;
        }
        if stt <= 0.0 {
            return Vec3::zeros();
        }
        stp / stt
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::Config;
    use crate::frames::{ned_from_world, q_ned_frd, rotation_from_euler};

    fn odometry(t_us: u64, p_w: Vec3, v_w: Vec3, r: &Rotation3<f64>) -> ODOMETRY_DATA {
        let p = ned_from_world(&p_w);
        // Velocity in body FRD.
        let v_frd = crate::frames::frd_from_flu(&(r.inverse() * v_w));
        ODOMETRY_DATA {
            time_usec: t_us,
            x: p.x as f32,
            y: p.y as f32,
            z: p.z as f32,
            q: q_ned_frd(r),
            vx: v_frd.x as f32,
            vy: v_frd.y as f32,
            vz: v_frd.z as f32,
            frame_id: MavFrame::MAV_FRAME_LOCAL_NED,
            child_frame_id: MavFrame::MAV_FRAME_BODY_FRD,
            ..ODOMETRY_DATA::DEFAULT
        }
    }

    #[test]
    fn odometry_round_trips_to_world_and_rejects_junk() {
        let cfg = Config::default();
        let mut m = MocapState::new(&cfg);
        let r = rotation_from_euler(0.2, -0.1, 0.7);
        let p = Vec3::new(0.5, -0.3, 1.2);
        let v = Vec3::new(0.1, 0.2, -0.05);
        let h = |c| MavHeader {
            system_id: 250,
            component_id: c,
            sequence: 0,
        };
        let msg = MavMessage::ODOMETRY(odometry(1000, p, v, &r));
        assert_eq!(m.on_message(&h(100), &msg, 0.5), Ok(Body::Payload));
        assert_eq!(m.on_message(&h(2), &msg, 0.5), Ok(Body::Robot(1)));
        let s = m.payload().unwrap();
        assert!((s.position_m - p).norm() < 1e-6);
        assert!((s.velocity_m_s - v).norm() < 1e-6);
        assert!(crate::frames::rotation_angle_between(&s.world_from_body, &r) < 1e-6);
        // Same timestamp again: stale. Unknown component, other system: rejected.
        assert_eq!(m.on_message(&h(100), &msg, 0.6), Err(MocapReject::Stale));
        assert_eq!(
            m.on_message(&h(77), &msg, 0.6),
            Err(MocapReject::UnknownBody)
        );
        let other = MavHeader {
            system_id: 1,
            component_id: 100,
            sequence: 0,
        };
        assert_eq!(
            m.on_message(&other, &msg, 0.6),
            Err(MocapReject::WrongSystem)
        );
        let mut bad = odometry(2000, p, v, &r);
        bad.q = [0.0; 4];
        assert_eq!(
            m.on_message(&h(100), &MavMessage::ODOMETRY(bad), 0.6),
            Err(MocapReject::Invalid)
        );
        assert!(!m.fresh(0.6, 0.25), "robots 0 and 2 never seen");
        assert_eq!(
            m.stale_bodies(0.6, 0.25),
            vec![Body::Robot(0), Body::Robot(2)]
        );
    }

    fn header(component_id: u8) -> MavHeader {
        MavHeader {
            system_id: 250,
            component_id,
            sequence: 0,
        }
    }

    #[test]
    fn unknown_velocities_are_derived_from_the_positions_on_the_capture_clock() {
        let cfg = Config::default();
        let mut m = MocapState::new(&cfg);
        let r = rotation_from_euler(0.0, 0.0, 0.3);
        let v = Vec3::new(0.4, -0.2, 0.1);
        // Captured every 10 ms, received with jitter: the slope follows the capture clock.
        for k in 0..10u64 {
            let t_s = k as f64 * 0.01;
            let p = Vec3::new(0.1, 0.2, 1.0) + v * t_s;
            let mut odo = odometry(k * 10_000, p, Vec3::zeros(), &r);
            (odo.vx, odo.vy, odo.vz) = (f32::NAN, f32::NAN, f32::NAN);
            let received_s = t_s + 0.02 + if k % 2 == 0 { 0.004 } else { 0.0 };
            m.on_message(&header(100), &MavMessage::ODOMETRY(odo), received_s)
                .unwrap();
        }
        let s = m.payload().unwrap();
        assert!((s.velocity_m_s - v).norm() < 1e-4, "{}", s.velocity_m_s);
        // A source that sends velocities keeps its own.
        let sent = Vec3::new(1.0, 0.0, 0.0);
        let odo = odometry(200_000, Vec3::new(0.1, 0.2, 1.0), sent, &r);
        m.on_message(&header(1), &MavMessage::ODOMETRY(odo), 0.3)
            .unwrap();
        assert!((m.robot(0).unwrap().velocity_m_s - sent).norm() < 1e-5);
    }

    #[test]
    fn capture_times_map_onto_the_gateway_clock_through_the_fastest_delivery() {
        let mut c = CaptureClock::default();
        // Source clock 100 s ahead; latencies 12, 10, 15 ms.
        assert!((c.map(100.0, 0.012) - 0.012).abs() < 1e-12);
        assert!((c.map(100.01, 0.020) - 0.020).abs() < 1e-12);
        // 15 ms late: mapped 10 ms (the fastest delivery) before its receipt.
        let late = c.map(100.02, 0.035);
        assert!((late - 0.030).abs() < 1e-5, "{late}");
        assert!(
            (c.offset_s().unwrap() + 99.99).abs() < 1e-5,
            "aged by 100 ppm of 15 ms"
        );
        // A drifting source: its samples arrive later and later; the estimate follows at
        // 100 ppm at most, and no capture maps after its receipt.
        let mut t = 0.035;
        for k in 3..1000 {
            t += 0.01 + 5e-7;
            let mapped = c.map(100.0 + k as f64 * 0.01, t);
            assert!(mapped <= t + 1e-12);
        }
        // A restarted source clock (back to 0) starts the estimate again.
        let mapped = c.map(0.5, t + 0.02);
        assert!((mapped - (t + 0.02)).abs() < 1e-9);
    }

    #[test]
    fn the_velocity_window_fits_a_line_and_restarts_when_the_clock_goes_back() {
        let mut w = VelocityWindow::new(0.05);
        assert_eq!(w.push(1.0, &Vec3::new(1.0, 0.0, 0.0)), Vec3::zeros());
        let v = w.push(1.01, &Vec3::new(1.02, 0.0, 0.0));
        assert!((v.x - 2.0).abs() < 1e-9);
        // Samples older than the window leave it: a step long ago no longer counts.
        for k in 2..20 {
            w.push(1.0 + k as f64 * 0.01, &Vec3::new(5.0, 0.0, 0.0));
        }
        assert!(w.push(1.2, &Vec3::new(5.0, 0.0, 0.0)).norm() < 1e-9);
        // A capture clock that restarts (a server restarted) restarts the window.
        assert_eq!(w.push(0.5, &Vec3::new(9.0, 0.0, 0.0)), Vec3::zeros());
        // The window keeps at most WINDOW_MAX_SAMPLES, however fast the source.
        let mut fast = VelocityWindow::new(1.0);
        for k in 0..100 {
            fast.push(k as f64 * 1e-3, &Vec3::new(k as f64 * 1e-3, 0.0, 0.0));
        }
        assert_eq!(fast.samples.len(), WINDOW_MAX_SAMPLES);
        assert!((fast.slope().x - 1.0).abs() < 1e-9);
    }

    #[test]
    fn local_frd_odometry_and_att_pos_mocap_are_taken_in() {
        let cfg = Config::default();
        let mut m = MocapState::new(&cfg);
        let r = rotation_from_euler(0.1, 0.2, -0.4);
        let p = Vec3::new(0.3, -0.1, 0.8);
        let mut odo = odometry(1000, p, Vec3::new(0.1, 0.0, 0.0), &r);
        odo.frame_id = MavFrame::MAV_FRAME_LOCAL_FRD;
        assert_eq!(
            m.on_message(&header(2), &MavMessage::ODOMETRY(odo), 0.1),
            Ok(Body::Robot(1))
        );
        assert!((m.robot(1).unwrap().position_m - p).norm() < 1e-6);
        // A body frame for the pose is not a pose.
        let mut body = odometry(2000, p, Vec3::zeros(), &r);
        body.frame_id = MavFrame::MAV_FRAME_BODY_FRD;
        assert_eq!(
            m.on_message(&header(2), &MavMessage::ODOMETRY(body), 0.1),
            Err(MocapReject::Unsupported)
        );
        // ATT_POS_MOCAP, as MAVROS's mocap plugin sends it: NED position, q NED from FRD.
        let pn = ned_from_world(&p);
        let apm = ATT_POS_MOCAP_DATA {
            time_usec: 5000,
            q: q_ned_frd(&r),
            x: pn.x as f32,
            y: pn.y as f32,
            z: pn.z as f32,
            ..ATT_POS_MOCAP_DATA::DEFAULT
        };
        assert_eq!(
            m.on_message(&header(100), &MavMessage::ATT_POS_MOCAP(apm.clone()), 0.2),
            Ok(Body::Payload)
        );
        let s = m.payload().unwrap();
        assert!((s.position_m - p).norm() < 1e-6);
        assert!(crate::frames::rotation_angle_between(&s.world_from_body, &r) < 1e-6);
        assert_eq!(s.velocity_m_s, Vec3::zeros(), "one sample: no slope yet");
        let mut nan = apm;
        nan.time_usec = 6000;
        nan.x = f32::NAN;
        assert_eq!(
            m.on_message(&header(100), &MavMessage::ATT_POS_MOCAP(nan), 0.2),
            Err(MocapReject::Invalid)
        );
    }

    #[test]
    fn bodies_are_named_as_the_config_names_them() {
        let mut cfg = Config::default();
        cfg.network.vehicles[1].mocap_body = Some("hummingbird_b".into());
        cfg.payload.mocap_body = Some("plate".into());
        let m = MocapState::new(&cfg);
        assert_eq!(m.name_of(Body::Robot(0)), "robot1");
        assert_eq!(m.name_of(Body::Robot(1)), "hummingbird_b");
        assert_eq!(m.name_of(Body::Payload), "plate");
        assert_eq!(m.body_named("plate"), Some(Body::Payload));
        assert_eq!(m.body_named("robot3"), Some(Body::Robot(2)));
        assert_eq!(m.body_named("payload"), None);
        assert_eq!(m.never_seen().len(), 4);
    }
}
