//! The motion-capture source (the paper's Vicon at 100 Hz) as a MAVLink sender.
//!
//! System id `mocap.system_id` (250); one component per tracked body: vehicle i is the
//! component equal to its system id (`network.vehicles[i].system_id`, i + 1 by default), the
//! payload is `mocap.payload_component_id` (100).
//! Each capture is one ODOMETRY (#331) per body, one frame per datagram (GUIDE conventions):
//! frame_id MAV_FRAME_LOCAL_NED, child_frame_id MAV_FRAME_BODY_FRD, position NED (m),
//! q = [w, x, y, z] NED from FRD, velocity and rates in body FRD, time_usec the capture time on
//! the simulator's clock (us since start), estimator_type MAV_ESTIMATOR_TYPE_MOCAP. The payload's
//! body frame B (x toward P2, z up the plate's normal) is treated as an FLU body, so its FRD frame
//! is B with y and z flipped, and its position is that of the centre of mass C.
//!
//! Realism: Gaussian noise on position (per axis) and attitude (a small rotation about a random
//! body axis, per axis sigma), and a constant latency between capture and sending. Velocities
//! are reported noise-free. The pose covariance carries the noise variances (NaN in its first
//! entry when the noise is off, "unknown" per the message definition).

use crate::noise::normal;
use crate::physics::RigidBody;
use nalgebra::{Rotation3, UnitQuaternion, Vector3};
use rand::RngExt;
use rand_chacha::ChaCha8Rng;
use skyhook_core::frames::{ned_frd_from_world_flu, ned_from_world, q_ned_frd};
use skyhook_core::link::common::{self, MavEstimatorType, MavFrame};
use skyhook_core::link::{Encoder, MavMessage};
use std::collections::VecDeque;

/// A tracked body and its MAVLink identity.
#[derive(Debug)]
struct Tracker {
    encoder: Encoder,
    /// Untracked (a dropout) until this time (s).
    lost_until_s: f64,
}

/// What the source emits: MAVLink ODOMETRY datagrams (the default), or captures for a server
/// of the lab's own protocol (NatNet, VRPN) that the runner drives.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum MocapEmit {
    /// One ODOMETRY per tracked body, to the station's motion-capture address.
    #[default]
    Mavlink,
    /// [`Capture`]s, released after the latency to [`MocapSource::release_captures`].
    Captures,
}

/// One capture of every body, as measured (noise included), for a NatNet or VRPN server.
#[derive(Debug, Clone, PartialEq)]
pub struct Capture {
    /// The capture's number, from 1.
    pub frame: u64,
    /// The capture time on the simulator's clock (s since start).
    pub capture_s: f64,
    /// Each body as measured in the world frame, in tracker order (robots, then the payload);
    /// `None` while the body is untracked (a dropout).
    pub bodies: Vec<Option<RigidBody>>,
}

/// Dropouts: each body goes untracked at random, as markers are occluded.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Dropouts {
    /// Mean rate at which a body is lost (1/s, a Poisson process per body); 0: never.
    pub rate_hz: f64,
    /// How long a loss lasts (s).
    pub duration_s: f64,
}

/// The motion-capture system.
#[derive(Debug)]
pub struct MocapSource {
    trackers: Vec<Tracker>,
    period_s: f64,
    next_s: f64,
    latency_s: f64,
    noise_position_m: f64,
    noise_attitude_rad: f64,
    queue: VecDeque<(f64, Vec<u8>)>,
    emit: MocapEmit,
    dropouts: Dropouts,
    frame: u64,
    captures: VecDeque<(f64, Capture)>,
}

impl MocapSource {
    /// A source for `component_ids` (one per tracked body, in the order bodies are passed to
    /// [`MocapSource::capture`]) at `rate_hz`.
    pub fn new(
        system_id: u8,
        component_ids: &[u8],
        rate_hz: f64,
        latency_s: f64,
        noise_position_m: f64,
        noise_attitude_rad: f64,
    ) -> MocapSource {
        MocapSource {
            trackers: component_ids
                .iter()
                .map(|&c| Tracker {
                    encoder: Encoder::new(system_id, c),
                    lost_until_s: f64::NEG_INFINITY,
                })
                .collect(),
            period_s: 1.0 / rate_hz,
            next_s: 0.0,
            latency_s,
            noise_position_m,
            noise_attitude_rad,
            queue: VecDeque::new(),
            emit: MocapEmit::Mavlink,
            dropouts: Dropouts::default(),
            frame: 0,
            captures: VecDeque::new(),
        }
    }

    /// Emits `emit` from now on.
    pub fn set_emit(&mut self, emit: MocapEmit) {
        self.emit = emit;
    }

    /// Loses bodies at random as `dropouts` says (off by default).
    pub fn with_dropouts(mut self, dropouts: Dropouts) -> MocapSource {
        self.dropouts = dropouts;
        self
    }

    /// What the source emits.
    pub fn emit(&self) -> MocapEmit {
        self.emit
    }

    /// True when a capture is due at `now_s`.
    pub fn due(&self, now_s: f64) -> bool {
        now_s + 1e-9 >= self.next_s
    }

    /// The delay between capture and sending (s).
    pub fn latency_s(&self) -> f64 {
        self.latency_s
    }

    /// Captures every body if a sample is due at `now_s` (bodies in tracker order) and returns
    /// what was measured (with its noise), empty when no capture was due.
    pub fn capture(
        &mut self,
        now_s: f64,
        bodies: &[RigidBody],
        rng: &mut ChaCha8Rng,
    ) -> Vec<RigidBody> {
        let mut measured = Vec::new();
        if !self.due(now_s) {
            return measured;
        }
        self.next_s += self.period_s;
        if self.next_s <= now_s {
            self.next_s = now_s + self.period_s;
        }
        let release = now_s + self.latency_s;
        self.frame += 1;
        let mut capture = Capture {
            frame: self.frame,
            capture_s: now_s,
            bodies: Vec::with_capacity(bodies.len()),
        };
        for (tracker, body) in self.trackers.iter_mut().zip(bodies) {
            // Random draws only with dropouts on, so that runs without them keep their noise.
            if self.dropouts.rate_hz > 0.0
                && rng.random::<f64>() < self.dropouts.rate_hz * self.period_s
            {
                tracker.lost_until_s = now_s + self.dropouts.duration_s;
            }
            let mut b = *body;
            if self.noise_position_m > 0.0 {
                let s = self.noise_position_m;
                b.position_m += Vector3::new(normal(rng), normal(rng), normal(rng)) * s;
            }
            if self.noise_attitude_rad > 0.0 {
                let s = self.noise_attitude_rad;
                let d = Vector3::new(normal(rng), normal(rng), normal(rng)) * s;
                b.attitude *= UnitQuaternion::from_scaled_axis(d);
            }
            measured.push(b);
            let tracked = now_s >= tracker.lost_until_s;
            match self.emit {
                MocapEmit::Mavlink if tracked => {
                    let msg = odometry(now_s, &b, self.noise_position_m, self.noise_attitude_rad);
                    self.queue
                        .push_back((release, tracker.encoder.encode(&msg)));
                }
                MocapEmit::Mavlink => {}
                MocapEmit::Captures => capture.bodies.push(tracked.then_some(b)),
            }
        }
        if self.emit == MocapEmit::Captures {
            self.captures.push_back((release, capture));
        }
        measured
    }

    /// Moves every capture whose latency has passed at `now_s` to `out` (with
    /// [`MocapEmit::Captures`]).
    pub fn release_captures(&mut self, now_s: f64, out: &mut Vec<Capture>) {
        while let Some((t, _)) = self.captures.front() {
            if *t > now_s + 1e-9 {
                break;
            }
            if let Some((_, c)) = self.captures.pop_front() {
                out.push(c);
            }
        }
    }

    /// Moves every datagram whose latency has passed at `now_s` to `sink`.
    pub fn release(&mut self, now_s: f64, mut sink: impl FnMut(Vec<u8>)) {
        while let Some((t, _)) = self.queue.front() {
            if *t > now_s + 1e-9 {
                break;
            }
            if let Some((_, bytes)) = self.queue.pop_front() {
                sink(bytes);
            }
        }
    }
}

/// The ODOMETRY message of a body captured at `capture_s` (s since the simulator started).
pub fn odometry(
    capture_s: f64,
    body: &RigidBody,
    noise_position_m: f64,
    noise_attitude_rad: f64,
) -> MavMessage {
    let mut o = odometry_data(capture_s, body, MavEstimatorType::MAV_ESTIMATOR_TYPE_MOCAP);
    if noise_position_m != 0.0 || noise_attitude_rad != 0.0 {
        let vp = (noise_position_m * noise_position_m) as f32;
        let va = (noise_attitude_rad * noise_attitude_rad) as f32;
        // Upper triangle of the 6x6 covariance, row-major: diagonal at 0, 6, 11, 15, 18, 20.
        for (i, v) in [(0, vp), (6, vp), (11, vp), (15, va), (18, va), (20, va)] {
            o.pose_covariance[i] = v;
        }
    }
    MavMessage::ODOMETRY(o)
}

/// The ODOMETRY fields of a body state at `time_s` (s since the simulator started), in the
/// GUIDE conventions above, from an estimator of kind `estimator_type`; both covariances
/// "unknown" (NaN in their first entry).
pub fn odometry_data(
    time_s: f64,
    body: &RigidBody,
    estimator_type: MavEstimatorType,
) -> common::ODOMETRY_DATA {
    let rot: Rotation3<f64> = body.attitude.to_rotation_matrix();
    let p = ned_from_world(&body.position_m);
    let ned_from_frd = ned_frd_from_world_flu(&rot);
    let v_frd = ned_from_frd.inverse() * ned_from_world(&body.velocity_m_s);
    let w_frd = skyhook_core::frames::frd_from_flu(&body.rates_body_rad_s);
    let mut unknown = [0.0f32; 21];
    unknown[0] = f32::NAN;
    common::ODOMETRY_DATA {
        time_usec: (time_s.max(0.0) * 1e6).round() as u64,
        x: p.x as f32,
        y: p.y as f32,
        z: p.z as f32,
        q: q_ned_frd(&rot),
        vx: v_frd.x as f32,
        vy: v_frd.y as f32,
        vz: v_frd.z as f32,
        rollspeed: w_frd.x as f32,
        pitchspeed: w_frd.y as f32,
        yawspeed: w_frd.z as f32,
        pose_covariance: unknown,
        velocity_covariance: unknown,
        frame_id: MavFrame::MAV_FRAME_LOCAL_NED,
        child_frame_id: MavFrame::MAV_FRAME_BODY_FRD,
        reset_counter: 0,
        estimator_type,
        quality: 100,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use skyhook_core::frames::{rotation_angle_between, world_flu_from_q_ned_frd, world_from_ned};

    #[test]
    fn odometry_round_trips_through_the_frames() {
        let mut b = RigidBody::at_rest(
            Vector3::new(1.0, -2.0, 1.5),
            UnitQuaternion::from_euler_angles(0.1, -0.2, 0.7),
        );
        b.velocity_m_s = Vector3::new(0.3, 0.2, -0.1);
        b.rates_body_rad_s = Vector3::new(0.05, 0.1, -0.2);
        let MavMessage::ODOMETRY(o) = odometry(1.25, &b, 0.0, 0.0) else {
            panic!()
        };
        assert_eq!(o.time_usec, 1_250_000);
        let p = world_from_ned(&Vector3::new(o.x as f64, o.y as f64, o.z as f64));
        assert!((p - b.position_m).norm() < 1e-6);
        let r = world_flu_from_q_ned_frd(o.q).unwrap();
        assert!(rotation_angle_between(&r, &b.attitude.to_rotation_matrix()) < 1e-6);
        // Body FRD velocity back to world.
        let v_frd = Vector3::new(o.vx as f64, o.vy as f64, o.vz as f64);
        let v_w = world_from_ned(&(ned_frd_from_world_flu(&r) * v_frd));
        assert!((v_w - b.velocity_m_s).norm() < 1e-6);
        assert!(o.pose_covariance[0].is_nan());
        assert_eq!(o.estimator_type, MavEstimatorType::MAV_ESTIMATOR_TYPE_MOCAP);
    }

    #[test]
    fn latency_delays_and_rate_paces() {
        use rand::SeedableRng;
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let mut m = MocapSource::new(250, &[1, 100], 100.0, 0.02, 0.0, 0.0);
        let b = RigidBody::at_rest(Vector3::zeros(), UnitQuaternion::identity());
        let mut sent = Vec::new();
        let dt = 0.001;
        for k in 0..1000 {
            let t = k as f64 * dt;
            m.capture(t, &[b, b], &mut rng);
            m.release(t, |d| sent.push((t, d)));
        }
        // 100 captures of 2 bodies in 1 s, minus the two still in flight at the end.
        assert_eq!(sent.len(), 2 * 98);
        assert!((sent[0].0 - 0.02).abs() < 1e-9);
    }

    #[test]
    fn captures_for_a_server_come_after_the_latency_and_dropouts_leave_gaps() {
        use rand::SeedableRng;
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let mut m =
            MocapSource::new(250, &[1, 100], 100.0, 0.02, 0.0, 0.0).with_dropouts(Dropouts {
                rate_hz: 2.0,
                duration_s: 0.1,
            });
        m.set_emit(MocapEmit::Captures);
        let b = RigidBody::at_rest(Vector3::new(0.1, 0.2, 1.0), UnitQuaternion::identity());
        let (mut captures, mut datagrams) = (Vec::new(), 0);
        for k in 0..10_000 {
            let t = k as f64 * 1e-3;
            m.capture(t, &[b, b], &mut rng);
            m.release_captures(t, &mut captures);
            m.release(t, |_| datagrams += 1);
        }
        assert_eq!(datagrams, 0, "no ODOMETRY while serving captures");
        // 1000 captures in 10 s, minus the two still in flight; numbered from 1, in order.
        assert_eq!(captures.len(), 998);
        assert!(captures.windows(2).all(|w| w[1].frame == w[0].frame + 1));
        assert_eq!(captures[0].frame, 1);
        // About 2 losses per second per body of 0.1 s each: some 20 % of the bodies untracked,
        // in runs of 10 captures or more, and the tracked ones where the body is.
        let lost = captures
            .iter()
            .flat_map(|c| &c.bodies)
            .filter(|b| b.is_none())
            .count();
        let share = lost as f64 / (2.0 * captures.len() as f64);
        assert!((0.08..0.35).contains(&share), "{share}");
        for c in &captures {
            for body in c.bodies.iter().flatten() {
                assert!((body.position_m - b.position_m).norm() < 1e-12);
            }
        }
    }
}
