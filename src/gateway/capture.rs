//! A lab's own motion-capture protocol (NatNet, VRPN) as the station's and the bridge's
//! motion-capture input: every rigid body a capture reports becomes the ODOMETRY a MAVLink
//! source would have sent for it, so that one path ([`crate::gateway::mocap::MocapState`])
//! takes in every source, the tlog records it and a replay plays it back.
//!
//! The frames are those of system `mocap.system_id`, one component per body as for a MAVLink
//! source (robot i: its vehicle's system id; the payload: `mocap.payload_component_id`),
//! `time_usec` the capture time on the motion-capture system's clock, pose in LOCAL_NED after
//! the system's up axis ([`skyhook_core::mocap::world_from_mocap`]), velocities NaN ("unknown":
//! the state derives them). Bodies are matched by the name the operator gave them in the
//! motion-capture software ([`crate::config::Config::mocap_body_names`]); a body reported as not
//! tracked is counted and sends nothing (the staleness rules apply); a body nobody asked for
//! is counted by name and ignored.

use crate::config::{Config, MocapSourceKind};
use crate::frames::{ned_from_world, q_ned_frd};
use crate::gateway::mocap::{Body, MocapState};
use crate::link::codec::Encoder;
use crate::mocap::natnet::NatNetInput;
use crate::mocap::vrpn::VrpnInput;
use crate::mocap::{
    CaptureReport, InputCounters, InputLog, MocapInput, RigidBodyReport, UpAxis, world_from_mocap,
    world_from_mocap_rotation,
};
use mavlink::dialects::common::{MavEstimatorType, MavFrame, MavMessage, ODOMETRY_DATA};
use nalgebra::Vector3;
use serde::Serialize;
use std::collections::BTreeMap;

/// The most distinct unknown body names counted by name; more are counted together.
const MAX_IGNORED_NAMES: usize = 32;

/// What a capture feed counted, beside its input's own counters.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct CaptureCounters {
    /// The protocol's input: packets, captures, rejections by kind, connections.
    pub input: InputCounters,
    /// Bodies turned into ODOMETRY.
    pub poses: u64,
    /// Bodies the system reported as not tracked in their capture.
    pub untracked: u64,
    /// Bodies with a non-finite position or orientation (dropped).
    pub invalid: u64,
    /// Bodies nobody asked for, by name (the first [`MAX_IGNORED_NAMES`]; later names under
    /// `"(more)"`). A NatNet body whose model definition has not arrived yet counts as `""`.
    pub ignored: BTreeMap<String, u64>,
}

/// A protocol input turned into MAVLink motion-capture datagrams.
pub struct CaptureFeed {
    input: Box<dyn MocapInput>,
    up_axis: UpAxis,
    /// Per configured body: its name, the component its frames carry, their encoder.
    bodies: Vec<(String, Body, Encoder)>,
    counters: CaptureCounters,
    captures: Vec<CaptureReport>,
}

impl std::fmt::Debug for CaptureFeed {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("CaptureFeed")
            .field("bodies", &self.bodies.len())
            .field("counters", &self.counters)
            .finish_non_exhaustive()
    }
}

impl CaptureFeed {
    /// A feed of `input` for the bodies `config` names.
    pub fn new(config: &Config, input: Box<dyn MocapInput>) -> CaptureFeed {
        let state = MocapState::new(config);
        let n = config.network.vehicles.len();
        let bodies = (0..n)
            .map(Body::Robot)
            .chain([Body::Payload])
            .filter_map(|b| {
                let component = state.component_of(b)?;
                Some((
                    state.name_of(b).to_string(),
                    b,
                    Encoder::new(config.mocap.system_id, component),
                ))
            })
            .collect();
        CaptureFeed {
            input,
            up_axis: config.mocap.up_axis,
            bodies,
            counters: CaptureCounters::default(),
            captures: Vec::new(),
        }
    }

    /// Polls the input at `now_s` (the owner's clock, s) and appends one encoded datagram per
    /// body pose to `datagrams`, and what is worth logging to `log`.
    pub fn poll(&mut self, now_s: f64, datagrams: &mut Vec<Vec<u8>>, log: &mut Vec<InputLog>) {
        self.captures.clear();
        self.input.poll(now_s, &mut self.captures, log);
        let captures = std::mem::take(&mut self.captures);
        for capture in &captures {
            for body in &capture.bodies {
                if let Some(bytes) = self.translate(capture.capture_s, body) {
                    datagrams.push(bytes);
                }
            }
        }
        self.captures = captures;
        self.counters.input = self.input.counters().clone();
    }

    fn translate(&mut self, capture_s: f64, body: &RigidBodyReport) -> Option<Vec<u8>> {
        let Some(slot) = self.bodies.iter_mut().find(|(n, _, _)| *n == body.name) else {
            count_ignored(&mut self.counters.ignored, &body.name);
            return None;
        };
        if !body.tracked {
            self.counters.untracked += 1;
            return None;
        }
        let Some(odo) = odometry_from_report(self.up_axis, capture_s, body) else {
            self.counters.invalid += 1;
            return None;
        };
        self.counters.poses += 1;
        Some(slot.2.encode(&MavMessage::ODOMETRY(odo)))
    }

    /// What the feed counted.
    pub fn counters(&self) -> &CaptureCounters {
        &self.counters
    }
}

fn count_ignored(ignored: &mut BTreeMap<String, u64>, name: &str) {
    if let Some(n) = ignored.get_mut(name) {
        *n += 1;
    } else if ignored.len() < MAX_IGNORED_NAMES {
        ignored.insert(name.to_string(), 1);
    } else {
        *ignored.entry("(more)".to_string()).or_insert(0) += 1;
    }
}

/// The ODOMETRY a MAVLink motion-capture source would send for `body` captured at `capture_s`
/// (s, the system's clock): LOCAL_NED / BODY_FRD, velocities NaN (unknown); `None` for a
/// non-finite position or a zero or non-finite quaternion.
pub fn odometry_from_report(
    up_axis: UpAxis,
    capture_s: f64,
    body: &RigidBodyReport,
) -> Option<ODOMETRY_DATA> {
    let p = Vector3::from(body.position_m);
    if !p.iter().all(|x| x.is_finite()) {
        return None;
    }
    let world_from_body = world_from_mocap_rotation(up_axis, body.q_xyzw)?;
    let p_ned = ned_from_world(&world_from_mocap(up_axis, &p));
    Some(ODOMETRY_DATA {
        time_usec: micros(capture_s),
        x: p_ned.x as f32,
        y: p_ned.y as f32,
        z: p_ned.z as f32,
        q: q_ned_frd(&world_from_body),
        vx: f32::NAN,
        vy: f32::NAN,
        vz: f32::NAN,
        rollspeed: f32::NAN,
        pitchspeed: f32::NAN,
        yawspeed: f32::NAN,
        pose_covariance: unknown_covariance(),
        velocity_covariance: unknown_covariance(),
        frame_id: MavFrame::MAV_FRAME_LOCAL_NED,
        child_frame_id: MavFrame::MAV_FRAME_BODY_FRD,
        reset_counter: 0,
        estimator_type: MavEstimatorType::MAV_ESTIMATOR_TYPE_MOCAP,
        quality: 100,
    })
}

/// A covariance marked unknown: NaN in its first element (the message definition).
fn unknown_covariance() -> [f32; 21] {
    let mut c = [0.0; 21];
    c[0] = f32::NAN;
    c
}

/// Seconds on the capture clock to microseconds (0 before its start, saturating far beyond).
fn micros(t_s: f64) -> u64 {
    if t_s.is_finite() && t_s > 0.0 {
        (t_s * 1e6).round() as u64
    } else {
        0
    }
}

/// Why a motion-capture input could not be opened.
#[derive(Debug, thiserror::Error)]
pub enum OpenInputError {
    /// The source is MAVLink, which is read from a transport, not opened here.
    #[error("mocap.source is \"mavlink\": read from mocap.listen, not opened as an input")]
    Mavlink,
    /// The protocol's input could not bind or connect.
    #[error("{0}")]
    Open(String),
}

/// Opens the input of the configured protocol (`mocap.source`: NatNet or VRPN).
pub fn open_input(config: &Config) -> Result<Box<dyn MocapInput>, OpenInputError> {
    match config.mocap.source {
        MocapSourceKind::Mavlink => Err(OpenInputError::Mavlink),
        MocapSourceKind::Natnet => match NatNetInput::new(&config.mocap.natnet) {
            Ok(input) => Ok(Box::new(input)),
            Err(e) => Err(OpenInputError::Open(e.to_string())),
        },
        MocapSourceKind::Vrpn => {
            let names = config.mocap_body_names();
            let trackers: Vec<String> = names.robots.into_iter().chain([names.payload]).collect();
            Ok(Box::new(VrpnInput::new(&config.mocap.vrpn, &trackers)))
        }
    }
}

/// An input that hands out the captures pushed into it (tests of its owners).
#[cfg(test)]
#[derive(Default)]
pub(crate) struct Scripted {
    pub(crate) pending: std::sync::Arc<std::sync::Mutex<Vec<CaptureReport>>>,
    counters: InputCounters,
}

#[cfg(test)]
impl MocapInput for Scripted {
    fn poll(&mut self, _now_s: f64, out: &mut Vec<CaptureReport>, _log: &mut Vec<InputLog>) {
        let mut pending = self.pending.lock().unwrap();
        self.counters.captures += pending.len() as u64;
        out.append(&mut pending);
    }
    fn counters(&self) -> &InputCounters {
        &self.counters
    }
}

/// A body of a capture at `p_w` (m, in W) with attitude `r`, as a system with `up` reports it.
#[cfg(test)]
pub(crate) fn report_of(
    name: &str,
    p_w: [f64; 3],
    r: &nalgebra::Rotation3<f64>,
    up: UpAxis,
    tracked: bool,
) -> RigidBodyReport {
    let p = skyhook_core::mocap::mocap_from_world(up, &Vector3::from(p_w));
    RigidBodyReport {
        name: name.into(),
        id: 1,
        position_m: [p.x, p.y, p.z],
        q_xyzw: skyhook_core::mocap::mocap_q_from_world(up, r),
        tracked,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::frames::rotation_from_euler;
    use crate::link::codec::Decoder;

    fn body(name: &str, p_w: [f64; 3], up: UpAxis, tracked: bool) -> RigidBodyReport {
        report_of(name, p_w, &rotation_from_euler(0.1, -0.2, 0.8), up, tracked)
    }

    fn feed_with(up: UpAxis, bodies: Vec<RigidBodyReport>) -> (Config, CaptureFeed) {
        let mut config = Config::default();
        config.mocap.up_axis = up;
        let input = Scripted::default();
        input.pending.lock().unwrap().push(CaptureReport {
            frame: 7,
            capture_s: 12.5,
            bodies,
        });
        let feed = CaptureFeed::new(&config, Box::new(input));
        (config, feed)
    }

    #[test]
    fn named_bodies_become_odometry_that_the_state_takes_in_both_axes() {
        for up in [UpAxis::Z, UpAxis::Y] {
            let (config, mut feed) = feed_with(
                up,
                vec![
                    body("robot2", [0.5, -0.3, 1.2], up, true),
                    body("payload", [0.1, 0.2, 0.9], up, true),
                ],
            );
            let (mut datagrams, mut log) = (Vec::new(), Vec::new());
            feed.poll(1.0, &mut datagrams, &mut log);
            assert_eq!(datagrams.len(), 2);
            let mut state = MocapState::new(&config);
            let mut decoder = Decoder::new();
            for d in &datagrams {
                let (mut frames, mut errors) = (Vec::new(), Vec::new());
                decoder.decode_into(d, &mut frames, &mut errors);
                assert!(errors.is_empty());
                for f in &frames {
                    state.on_message(&f.header, &f.message, 1.0).unwrap();
                }
            }
            let r = state.robot(1).expect("robot2 is robot index 1");
            assert!((r.position_m - Vector3::new(0.5, -0.3, 1.2)).norm() < 1e-6);
            assert_eq!(r.time_us, 12_500_000);
            let want = rotation_from_euler(0.1, -0.2, 0.8);
            assert!(crate::frames::rotation_angle_between(&r.world_from_body, &want) < 1e-6);
            let p = state.payload().unwrap();
            assert!((p.position_m - Vector3::new(0.1, 0.2, 0.9)).norm() < 1e-6);
            assert!(state.robot(0).is_none());
        }
    }

    #[test]
    fn untracked_unknown_and_invalid_bodies_send_nothing_and_are_counted() {
        let mut bad = body("robot1", [0.0, 0.0, 1.0], UpAxis::Z, true);
        bad.q_xyzw = [0.0; 4];
        let (_, mut feed) = feed_with(
            UpAxis::Z,
            vec![
                body("robot3", [0.0, 0.0, 1.0], UpAxis::Z, false),
                body("wand", [0.0, 0.0, 1.0], UpAxis::Z, true),
                bad,
            ],
        );
        let (mut datagrams, mut log) = (Vec::new(), Vec::new());
        feed.poll(1.0, &mut datagrams, &mut log);
        assert!(datagrams.is_empty());
        let c = feed.counters();
        assert_eq!((c.poses, c.untracked, c.invalid), (0, 1, 1));
        assert_eq!(c.ignored.get("wand"), Some(&1));
        assert_eq!(c.input.captures, 1);
    }

    #[test]
    fn ignored_names_are_bounded() {
        let mut ignored = BTreeMap::new();
        for i in 0..100 {
            count_ignored(&mut ignored, &format!("b{i}"));
        }
        assert_eq!(ignored.len(), MAX_IGNORED_NAMES + 1);
        assert_eq!(ignored["(more)"], 100 - MAX_IGNORED_NAMES as u64);
    }
}
