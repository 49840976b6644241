//! Motion capture input (the paper's Vicon, docs/DESIGN.md Sect. 10): ODOMETRY from the motion-capture
//! system (one MAVLink component per tracked body), converted to the world frame at the boundary
//! and kept as the latest sample per body.

use crate::config::{MocapConfig, NetworkConfig};
use crate::frames::{flu_from_frd, world_flu_from_q_ned_frd, world_from_ned};
use crate::mechanics::{Pose, Vec3};
use mavlink::MavHeader;
use mavlink::dialects::common::{MavFrame, MavMessage, ODOMETRY_DATA};
use nalgebra::Rotation3;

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
    /// Position in W (m): the body origin (for the payload: its centre of mass).
    pub position_m: Vec3,
    /// Velocity in W (m/s).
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
    /// Not ODOMETRY, or in frames other than LOCAL_NED / BODY_FRD.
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
    /// Frames accepted.
    pub accepted: u64,
    /// Frames rejected.
    pub rejected: u64,
}

impl MocapState {
    /// Tracks the payload and one robot per configured vehicle.
    pub fn new(mocap: &MocapConfig, network: &NetworkConfig) -> MocapState {
        let robot_components: Vec<u8> = network.vehicles.iter().map(|v| v.system_id).collect();
        MocapState {
            system_id: mocap.system_id,
            payload_component: mocap.payload_component_id,
            robots: vec![None; robot_components.len()],
            robot_components,
            payload: None,
            accepted: 0,
            rejected: 0,
        }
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
        let MavMessage::ODOMETRY(odo) = msg else {
            return Err(MocapReject::Unsupported);
        };
        let sample = sample_from_odometry(odo, received_s)?;
        let slot = match body {
            Body::Payload => &mut self.payload,
            Body::Robot(i) => &mut self.robots[i],
        };
        if slot.is_some_and(|s| s.time_us >= sample.time_us) {
            return Err(MocapReject::Stale);
        }
        *slot = Some(sample);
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

/// ODOMETRY (frame LOCAL_NED, child BODY_FRD) to a world-frame sample.
pub fn sample_from_odometry(
    odo: &ODOMETRY_DATA,
    received_s: f64,
) -> Result<BodySample, MocapReject> {
    if odo.frame_id != MavFrame::MAV_FRAME_LOCAL_NED {
        return Err(MocapReject::Unsupported);
    }
    let world_from_body = world_flu_from_q_ned_frd(odo.q).ok_or(MocapReject::Invalid)?;
    let position_m = world_from_ned(&Vec3::new(odo.x as f64, odo.y as f64, odo.z as f64));
    let v = Vec3::new(odo.vx as f64, odo.vy as f64, odo.vz as f64);
    let velocity_m_s = match odo.child_frame_id {
        MavFrame::MAV_FRAME_BODY_FRD => world_from_body * flu_from_frd(&v),
        MavFrame::MAV_FRAME_LOCAL_NED => world_from_ned(&v),
        _ => return Err(MocapReject::Unsupported),
    };
    if !(position_m
        .iter()
        .chain(velocity_m_s.iter())
        .all(|x| x.is_finite()))
    {
        return Err(MocapReject::Invalid);
    }
    Ok(BodySample {
        time_us: odo.time_usec,
        received_s,
        position_m,
        velocity_m_s,
        world_from_body,
    })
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
        let mut m = MocapState::new(&cfg.mocap, &cfg.network);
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
}
