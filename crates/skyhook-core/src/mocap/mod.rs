//! Motion capture as a lab's own system sends it, protocol by protocol, and the one report every
//! protocol decodes to.
//!
//! | module | what it holds |
//! |---|---|
//! | this one | [`CaptureReport`] / [`RigidBodyReport`] (one capture in the system's own frame), [`UpAxis`] and the conversion to the lab's world frame, [`MocapInput`] (a polled source), [`InputCounters`] |
//! | [`natnet`] | OptiTrack Motive's NatNet: the codec (3.0, 3.1, 4.0, 4.1), the sans-IO client and server, the UDP client input |
//! | [`vrpn`] | VRPN (Motive, Vicon Tracker): the codec, the sans-IO tracker client and server, the TCP client input |
//!
//! Both ends use this module: the station and the vision bridge read a lab's server through a
//! [`MocapInput`]; the simulator (`firmware-sim --mocap natnet|vrpn`) serves the same protocols
//! with the server halves. Independent peers check each half (docs/MOCAP.md lists them), so that
//! neither end can pass only because it shares the other's reading of the protocol.
//!
//! Frames: a motion-capture system reports positions and orientations in its own frame, whose up
//! axis is `z` (Vicon; Motive with "Up Axis: Z") or `y` (Motive's default). [`world_from_mocap`]
//! and [`world_from_mocap_rotation`] are the one place where that frame becomes the lab's world
//! frame W (z up; docs/DESIGN.md Sect. 1); nothing else reads the raw report's axes.

use nalgebra::{Matrix3, Quaternion, Rotation3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

pub mod natnet;
pub mod vrpn;

/// Which axis of the motion-capture system's frame points up.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, schemars::JsonSchema,
)]
#[serde(rename_all = "snake_case")]
pub enum UpAxis {
    /// z up (Vicon; Motive with Up Axis set to Z): the system's frame is W.
    #[default]
    Z,
    /// y up (Motive's default): x right, y up, z toward the viewer, right-handed. W's x is the
    /// system's x, W's y its -z, W's z its y.
    Y,
}

impl UpAxis {
    /// The rotation taking vectors in the motion-capture frame to W.
    pub fn world_from_mocap(self) -> Matrix3<f64> {
        match self {
            UpAxis::Z => Matrix3::identity(),
            UpAxis::Y => Matrix3::new(
                1.0, 0.0, 0.0, //
                0.0, 0.0, -1.0, //
                0.0, 1.0, 0.0,
            ),
        }
    }
}

/// A position reported by the motion-capture system (m, its frame) in W (m).
pub fn world_from_mocap(up: UpAxis, p_mocap_m: &Vector3<f64>) -> Vector3<f64> {
    up.world_from_mocap() * p_mocap_m
}

/// An orientation reported by the motion-capture system (its frame from the body's, as a
/// quaternion `[x, y, z, w]`, the order NatNet and VRPN send) as W from the body's FLU frame.
///
/// A rigid body's axes are those of the system's frame when the body was defined (Motive and
/// Tracker both do this), so with a y-up system the body's own axes are y-up too and the same
/// change of axes applies on both sides: `C R C^T` with `C` = [`UpAxis::world_from_mocap`].
/// `None` for a non-finite or zero quaternion.
pub fn world_from_mocap_rotation(up: UpAxis, q_xyzw: [f64; 4]) -> Option<Rotation3<f64>> {
    let [x, y, z, w] = q_xyzw;
    if !q_xyzw.iter().all(|v| v.is_finite()) {
        return None;
    }
    let q = Quaternion::new(w, x, y, z);
    if q.norm() < 1e-6 {
        return None;
    }
    let r = UnitQuaternion::from_quaternion(q).to_rotation_matrix();
    let c = up.world_from_mocap();
    Some(Rotation3::from_matrix_unchecked(
        c * r.matrix() * c.transpose(),
    ))
}

/// The inverse of [`world_from_mocap_rotation`], for the servers of the simulator: W from the
/// body's FLU frame to the system's `[x, y, z, w]`.
pub fn mocap_q_from_world(up: UpAxis, world_from_body: &Rotation3<f64>) -> [f64; 4] {
    let c = up.world_from_mocap();
    let r = Rotation3::from_matrix_unchecked(c.transpose() * world_from_body.matrix() * c);
    let q = UnitQuaternion::from_rotation_matrix(&r);
    [q.i, q.j, q.k, q.w]
}

/// The inverse of [`world_from_mocap`]: a position in W (m) in the system's frame (m).
pub fn mocap_from_world(up: UpAxis, p_world_m: &Vector3<f64>) -> Vector3<f64> {
    up.world_from_mocap().transpose() * p_world_m
}

/// One rigid body in one capture, as the motion-capture system reported it (its own frame).
#[derive(Debug, Clone, PartialEq)]
pub struct RigidBodyReport {
    /// The name the operator gave the body in the motion-capture software (Motive's asset name
    /// from MODELDEF, the VRPN tracker's name before `@`). Empty while a NatNet client has not
    /// yet received the model definitions naming this body's id.
    pub name: String,
    /// The system's id for the body: NatNet's streaming id, VRPN's sensor number.
    pub id: i32,
    /// Position in the system's frame (m).
    pub position_m: [f64; 3],
    /// Orientation, the system's frame from the body's, as `[x, y, z, w]`.
    pub q_xyzw: [f64; 4],
    /// False when the system reports the body as not tracked in this capture (NatNet's
    /// tracking-valid flag clear); such a report carries no pose to use.
    pub tracked: bool,
}

/// One capture: every rigid body the system reported at one instant.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct CaptureReport {
    /// The system's frame number (NatNet); VRPN has none (0).
    pub frame: u64,
    /// The capture time on the motion-capture system's own clock (s): NatNet's mid-exposure
    /// timestamp (ticks over SERVERINFO's clock frequency) or, before NatNet 3.0 servers send
    /// one, the frame's timestamp; VRPN's message time. Only differences and the offset to the
    /// receiver's clock mean anything.
    pub capture_s: f64,
    /// The bodies of this capture.
    pub bodies: Vec<RigidBodyReport>,
}

/// What a motion-capture input counted since it started.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct InputCounters {
    /// Datagrams (NatNet) or messages (VRPN) received.
    pub packets: u64,
    /// Captures decoded and handed on.
    pub captures: u64,
    /// Packets rejected, by the decoder's kind of error (e.g. `truncated`).
    pub rejected: std::collections::BTreeMap<&'static str, u64>,
    /// Packets of kinds the client does not use (counted, ignored).
    pub ignored: u64,
    /// Times the input (re)connected to its server.
    pub connects: u64,
    /// True while the input has a live session with its server (NatNet: SERVERINFO answered
    /// and data arriving; VRPN: the TCP session past the cookie exchange).
    pub connected: bool,
}

impl InputCounters {
    /// Counts one rejected packet of `kind`; true the first time this kind is seen (so the
    /// caller logs each kind once).
    pub fn reject(&mut self, kind: &'static str) -> bool {
        let n = self.rejected.entry(kind).or_insert(0);
        *n += 1;
        *n == 1
    }
}

/// Something an input reports for the log, once per kind.
#[derive(Debug, Clone, PartialEq)]
pub enum InputLog {
    /// Connected to the server (NatNet: its SERVERINFO with the application and NatNet version;
    /// VRPN: the version the server announced).
    Connected {
        /// What the server said of itself.
        server: String,
    },
    /// The connection was lost or closed; the input tries again.
    Disconnected {
        /// Why.
        reason: String,
    },
    /// The first packet of a kind of bad input (later ones are only counted).
    Rejected {
        /// The decoder's kind of error.
        kind: &'static str,
        /// The error's text.
        detail: String,
    },
    /// A socket error the input carried on from.
    Io {
        /// What was being done and the operating system's error.
        detail: String,
    },
}

impl InputLog {
    /// True for what an operator should look at: a lost server, bad input, a socket error.
    pub fn is_warning(&self) -> bool {
        !matches!(self, InputLog::Connected { .. })
    }
}

impl std::fmt::Display for InputLog {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            InputLog::Connected { server } => write!(f, "connected to {server}"),
            InputLog::Disconnected { reason } => write!(f, "disconnected ({reason}); retrying"),
            InputLog::Rejected { kind, detail } => {
                write!(f, "bad input ({kind}): {detail}; later ones only counted")
            }
            InputLog::Io { detail } => write!(f, "socket error: {detail}"),
        }
    }
}

/// A motion-capture source the owner polls from its own loop, never blocking: it reads whatever
/// its sockets hold, answers its server (keep-alives, model-definition requests), reconnects
/// when it must, and hands on every capture decoded.
pub trait MocapInput: Send {
    /// Reads and answers without blocking at `now_s` (the owner's clock, s); appends every
    /// capture decoded since the last call to `out` and what is worth logging to `log`.
    fn poll(&mut self, now_s: f64, out: &mut Vec<CaptureReport>, log: &mut Vec<InputLog>);
    /// The counters so far.
    fn counters(&self) -> &InputCounters;
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::frames::rotation_from_euler;

    #[test]
    fn z_up_is_the_world_frame() {
        let p = Vector3::new(0.1, -0.2, 1.5);
        assert_eq!(world_from_mocap(UpAxis::Z, &p), p);
        let r = rotation_from_euler(0.1, -0.2, 0.7);
        let q = mocap_q_from_world(UpAxis::Z, &r);
        let back = world_from_mocap_rotation(UpAxis::Z, q).unwrap();
        assert!((back.matrix() - r.matrix()).norm() < 1e-12);
    }

    #[test]
    fn y_up_puts_the_systems_y_up_and_its_z_south() {
        // Motive's y-up frame: x right (east), y up, z toward the viewer (south).
        let up = world_from_mocap(UpAxis::Y, &Vector3::new(0.0, 1.0, 0.0));
        assert!((up - Vector3::z()).norm() < 1e-15);
        let z = world_from_mocap(UpAxis::Y, &Vector3::new(0.0, 0.0, 1.0));
        assert!((z + Vector3::y()).norm() < 1e-15);
        // A body yawed +90 deg about W's z is, in the y-up frame, turned +90 deg about y.
        let s = std::f64::consts::FRAC_1_SQRT_2;
        let r = world_from_mocap_rotation(UpAxis::Y, [0.0, s, 0.0, s]).unwrap();
        let want = rotation_from_euler(0.0, 0.0, std::f64::consts::FRAC_PI_2);
        assert!((r.matrix() - want.matrix()).norm() < 1e-12, "{r}");
    }

    #[test]
    fn positions_and_rotations_round_trip_in_both_axes() {
        for up in [UpAxis::Z, UpAxis::Y] {
            let p = Vector3::new(0.3, 1.2, -0.4);
            let back = world_from_mocap(up, &mocap_from_world(up, &p));
            assert!((back - p).norm() < 1e-15);
            let r = rotation_from_euler(0.3, 0.2, -2.5);
            let back = world_from_mocap_rotation(up, mocap_q_from_world(up, &r)).unwrap();
            assert!((back.matrix() - r.matrix()).norm() < 1e-12);
        }
    }

    #[test]
    fn bad_quaternions_are_refused() {
        assert!(world_from_mocap_rotation(UpAxis::Z, [0.0; 4]).is_none());
        assert!(world_from_mocap_rotation(UpAxis::Z, [f64::NAN, 0.0, 0.0, 1.0]).is_none());
        assert!(world_from_mocap_rotation(UpAxis::Y, [0.0, 0.0, f64::INFINITY, 1.0]).is_none());
    }

    #[test]
    fn each_rejected_kind_is_logged_once() {
        let mut c = InputCounters::default();
        assert!(c.reject("truncated"));
        assert!(!c.reject("truncated"));
        assert!(c.reject("unknown_message"));
        assert_eq!(c.rejected["truncated"], 2);
    }
}
