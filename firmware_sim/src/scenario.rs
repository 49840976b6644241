//! Scenario starts: where the vehicles begin, how the payload comes to rest, where each
//! vehicle's external vision comes from and how its motors turn commands into thrust.
//!
//! `hover` (the default for tests and stock tools): the vehicles are armed in HOLD at the given
//! positions (world frame, z up). The payload is not put at a solution of the mechanics: it is
//! placed level below the vehicles (yaw and horizontal offset fitted to the vehicles' horizontal
//! positions by 2-D Procrustes, height such that every cable is at most at its free length and
//! the farthest is exactly taut, so nothing starts stretched) and the simulator's own physics
//! lets it settle with the vehicles pinned and extra damping on the payload until it is at rest
//! (see [`crate::physics::World::settle`]). Then each vehicle is set to the hover that carries its
//! cable's measured pull and the HOLD controller's integrator is preset to it, as if it had been
//! hovering with the load for a while. The vehicles see themselves through the simulator's own
//! motion capture (`--vision self`) with the lab's origin already set, and their motors are the
//! paper's linear identified model, so a standalone simulator flies for pymavlink, MAVProxy or
//! MAVSDK without a vision bridge.
//!
//! `ground` (as a lab starts): the payload rests level on the floor, the vehicles stand
//! disarmed in HOLD on the floor around it with every cable slack. Their estimators have
//! nothing until the ground station sends VISION ODOMETRY on each vehicle's own link
//! (`--vision link`) and an origin by SET_GPS_GLOBAL_ORIGIN, and their motors follow a
//! non-linear thrust curve with a hover thrust that differs per vehicle.

use crate::physics::{PayloadModel, RigidBody};
use nalgebra::{UnitQuaternion, Vector3};
use skyhook_core::config::Config;

/// How a run starts.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Start {
    /// Armed, holding position, payload at rest below.
    Hover,
    /// Disarmed on the floor, payload on the floor, cables slack.
    Ground,
}

/// Where a vehicle's external vision (VISION ODOMETRY for its EKF) comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum VisionSource {
    /// ODOMETRY received on the vehicle's own MAVLink link, as PX4 has it (`--vision link`).
    Link,
    /// The simulator's own motion capture, with its noise and latency, as if a bridge forwarded
    /// it (`--vision self`); the lab's origin is set from the start.
    Mocap,
}

/// The motors of a scenario, unless the configuration's `thrust` section says otherwise.
#[derive(Debug, Clone, PartialEq)]
pub struct ThrustProfile {
    /// PX4 `THR_MDL_FAC`-model curve factor k (0: linear).
    pub curve_factor: f64,
    /// Hover command of each vehicle alone, in vehicle order; `None`: from the lab's `f_max`.
    pub hover_thrust: Option<Vec<f64>>,
}

/// Hover commands of the ground scenario's vehicles, repeating: three airframes that differ.
pub const GROUND_HOVER_THRUST: [f64; 3] = [0.42, 0.46, 0.50];

/// Curve factor of the ground scenario's motors.
pub const GROUND_THRUST_CURVE: f64 = 0.3;

/// Horizontal distance of a ground vehicle from its attachment point, as a share of its cable
/// (the cable lies slack on the floor).
const GROUND_CABLE_SHARE: f64 = 0.6;

/// The initial configuration of a run.
#[derive(Debug, Clone, PartialEq)]
pub struct Scenario {
    /// The kind of start.
    pub start: Start,
    /// Vehicle positions (world, m), one per vehicle; on the floor for a ground start.
    pub robots_m: Vec<Vector3<f64>>,
    /// Initial yaw of every vehicle (rad; 0: body x along world x).
    pub yaw_rad: f64,
    /// Hang the payload on the first min(3, N) vehicles.
    pub payload: bool,
    /// Hover start: each vehicle in the hover that carries its cable's pull, with the HOLD
    /// integrator preset. `false`: level, hover thrust of the vehicle alone, integrators empty.
    pub preset_hover: bool,
    /// Where the vehicles' vision comes from.
    pub vision: VisionSource,
    /// The motors.
    pub thrust: ThrustProfile,
}

impl Scenario {
    /// A hover start at `robots_m`: payload, preset hover, vision from the simulator's motion
    /// capture, linear motors.
    pub fn hover(robots_m: Vec<Vector3<f64>>) -> Scenario {
        Scenario {
            start: Start::Hover,
            robots_m,
            yaw_rad: 0.0,
            payload: true,
            preset_hover: true,
            vision: VisionSource::Mocap,
            thrust: ThrustProfile {
                curve_factor: 0.0,
                hover_thrust: None,
            },
        }
    }

    /// A ground start with the vehicles at `robots_m` (on the floor): vision from each
    /// vehicle's link, non-linear motors with differing hover thrusts.
    pub fn ground(robots_m: Vec<Vector3<f64>>) -> Scenario {
        let n = robots_m.len();
        Scenario {
            start: Start::Ground,
            robots_m,
            yaw_rad: 0.0,
            payload: true,
            preset_hover: false,
            vision: VisionSource::Link,
            thrust: ThrustProfile {
                curve_factor: GROUND_THRUST_CURVE,
                hover_thrust: Some(
                    (0..n)
                        .map(|i| GROUND_HOVER_THRUST[i % GROUND_HOVER_THRUST.len()])
                        .collect(),
                ),
            },
        }
    }

    /// The default hover configuration for `n` vehicles. For three: the payload level with its
    /// centre of mass above the middle of the workspace floor at 1 m, each cable leaning 20 %
    /// of the attachment's distance from C outward (inside every cone of Proposition 1, so the
    /// equilibrium is unique), which puts the vehicles about 2 m up. Otherwise: a row along x,
    /// 1 m apart, at 2 m.
    pub fn default_robots(lab: &Config, n: usize) -> Vec<Vector3<f64>> {
        let (c, floor) = floor_centre(lab);
        if n == 3 {
            let model = PayloadModel::from_config(&lab.payload);
            let c = c + Vector3::new(0.0, 0.0, 1.0);
            (0..3)
                .map(|i| {
                    let r = model.attachments_from_com_m[i];
                    let lean = 0.2 * r.norm();
                    let l = model.cable_lengths_m[i];
                    let h = (l * l - lean * lean).max(0.0).sqrt();
                    c + r * 1.2 + Vector3::new(0.0, 0.0, h)
                })
                .collect()
        } else {
            row(c, n, floor + 2.0)
        }
    }

    /// The default ground layout for `n` vehicles. For three: the payload level on the floor in
    /// the middle of the workspace, each vehicle on the floor outward from its attachment point
    /// by 0.6 of its cable (slack). Otherwise: a row along x, 1 m apart, on the floor.
    pub fn default_ground_robots(lab: &Config, n: usize) -> Vec<Vector3<f64>> {
        let (c, floor) = floor_centre(lab);
        if n == 3 {
            let model = PayloadModel::from_config(&lab.payload);
            (0..3)
                .map(|i| {
                    let r = model.attachments_from_com_m[i];
                    let out = Vector3::new(r.x, r.y, 0.0).normalize();
                    c + r + out * (GROUND_CABLE_SHARE * model.cable_lengths_m[i])
                })
                .collect()
        } else {
            row(c, n, floor)
        }
    }
}

/// The middle of the workspace floor, and the floor height (m).
fn floor_centre(lab: &Config) -> (Vector3<f64>, f64) {
    let ws = &lab.workspace;
    let floor = ws.min_m[2];
    (
        Vector3::new(
            0.5 * (ws.min_m[0] + ws.max_m[0]),
            0.5 * (ws.min_m[1] + ws.max_m[1]),
            floor,
        ),
        floor,
    )
}

/// `n` points along x through `c`, 1 m apart, at height `z`.
fn row(c: Vector3<f64>, n: usize, z: f64) -> Vec<Vector3<f64>> {
    (0..n)
        .map(|i| Vector3::new(c.x + i as f64 - 0.5 * (n as f64 - 1.0), c.y, z))
        .collect()
}

/// Why the payload cannot be placed for the given vehicles.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PlacementError {
    /// Vehicle `i` is out of its cable's reach of its attachment point.
    OutOfReach(usize),
}

/// The 2-D Procrustes fit of the attachment points to the robots' horizontal positions: the
/// payload's yaw (rad) and the horizontal offset of its centre of mass.
fn fit_payload_yaw(model: &PayloadModel, robots: &[Vector3<f64>]) -> (f64, Vector3<f64>) {
    let n = robots.len().min(3);
    let r = &model.attachments_from_com_m;
    if n == 1 {
        return (
            0.0,
            Vector3::new(robots[0].x - r[0].x, robots[0].y - r[0].y, 0.0),
        );
    }
    let flat = |v: &Vector3<f64>| Vector3::new(v.x, v.y, 0.0);
    let qc = robots[..n].iter().map(flat).sum::<Vector3<f64>>() / n as f64;
    let rc = r[..n].iter().map(flat).sum::<Vector3<f64>>() / n as f64;
    let (mut dot, mut cross) = (0.0, 0.0);
    for i in 0..n {
        let a = flat(&r[i]) - rc;
        let b = flat(&robots[i]) - qc;
        dot += a.x * b.x + a.y * b.y;
        cross += a.x * b.y - a.y * b.x;
    }
    let yaw = cross.atan2(dot);
    let rot = UnitQuaternion::from_euler_angles(0.0, 0.0, yaw);
    (yaw, qc - rot * rc)
}

/// Horizontal distance (m) of robot `i` from its attachment point when the payload's centre of
/// mass is at `offset` with yaw `rot`.
fn horizontal_reach(
    model: &PayloadModel,
    robots: &[Vector3<f64>],
    rot: &UnitQuaternion<f64>,
    offset: &Vector3<f64>,
    i: usize,
) -> f64 {
    let p = offset + rot * model.attachments_from_com_m[i];
    ((robots[i].x - p.x).powi(2) + (robots[i].y - p.y).powi(2)).sqrt()
}

/// The level payload pose below `robots` (one per cable, in attachment order) with no cable
/// stretched and the farthest exactly taut.
pub fn initial_payload_pose(
    model: &PayloadModel,
    robots: &[Vector3<f64>],
) -> Result<RigidBody, PlacementError> {
    let (yaw, offset) = fit_payload_yaw(model, robots);
    let rot = UnitQuaternion::from_euler_angles(0.0, 0.0, yaw);
    let mut z = f64::NEG_INFINITY;
    for i in 0..robots.len().min(3) {
        let d = horizontal_reach(model, robots, &rot, &offset, i);
        let l = model.cable_lengths_m[i];
        if d >= l {
            return Err(PlacementError::OutOfReach(i));
        }
        // C at height z puts attachment i at z (level plate); the cable is slack or taut while
        // z >= q_z - sqrt(l^2 - d^2).
        z = z.max(robots[i].z - (l * l - d * d).sqrt());
    }
    Ok(RigidBody::at_rest(Vector3::new(offset.x, offset.y, z), rot))
}

/// The level payload pose resting on the floor at `floor_z_m` among `robots` (standing on the
/// floor), every cable slack: each robot closer to its attachment point than its cable.
pub fn ground_payload_pose(
    model: &PayloadModel,
    robots: &[Vector3<f64>],
    floor_z_m: f64,
) -> Result<RigidBody, PlacementError> {
    let (yaw, offset) = fit_payload_yaw(model, robots);
    let rot = UnitQuaternion::from_euler_angles(0.0, 0.0, yaw);
    for i in 0..robots.len().min(3) {
        if horizontal_reach(model, robots, &rot, &offset, i) >= model.cable_lengths_m[i] {
            return Err(PlacementError::OutOfReach(i));
        }
    }
    Ok(RigidBody::at_rest(
        Vector3::new(offset.x, offset.y, floor_z_m),
        rot,
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn placement_leaves_every_cable_unstretched_and_one_taut() {
        let lab = Config::default();
        let model = PayloadModel::from_config(&lab.payload);
        let robots = Scenario::default_robots(&lab, 3);
        let b = initial_payload_pose(&model, &robots).unwrap();
        let mut longest = f64::NEG_INFINITY;
        for (i, q) in robots.iter().enumerate() {
            let p = b.point_world(&model.attachments_from_com_m[i]);
            let stretch = (q - p).norm() - model.cable_lengths_m[i];
            assert!(stretch <= 1e-12);
            longest = longest.max(stretch);
        }
        assert!(longest.abs() < 1e-12);
        // Symmetric default: C right below the robots' centroid, level at 1 m.
        let c: Vector3<f64> = robots.iter().sum::<Vector3<f64>>() / 3.0;
        assert!((b.position_m.xy() - c.xy()).norm() < 1e-9);
        assert!((b.position_m.z - 1.0).abs() < 1e-9);
    }

    #[test]
    fn the_ground_layout_leaves_every_cable_slack_and_the_vehicles_apart() {
        let lab = Config::default();
        let model = PayloadModel::from_config(&lab.payload);
        let robots = Scenario::default_ground_robots(&lab, 3);
        let floor = lab.workspace.min_m[2];
        let b = ground_payload_pose(&model, &robots, floor).unwrap();
        assert_eq!(b.position_m.z, floor);
        for (i, q) in robots.iter().enumerate() {
            assert_eq!(q.z, floor);
            let p = b.point_world(&model.attachments_from_com_m[i]);
            let slack = model.cable_lengths_m[i] - (q - p).norm();
            assert!(slack > 0.3, "cable {i} slack {slack}");
            for r in &robots[i + 1..] {
                assert!((q - r).norm() > lab.limits.min_separation_m);
            }
        }
        let far = vec![
            Vector3::new(-3.0, 0.0, floor),
            Vector3::new(3.0, 0.0, floor),
            Vector3::new(0.0, 3.0, floor),
        ];
        assert!(ground_payload_pose(&model, &far, floor).is_err());
    }

    #[test]
    fn too_far_apart_is_reported() {
        let model = PayloadModel::from_config(&Config::default().payload);
        let robots = vec![
            Vector3::new(-3.0, 0.0, 2.0),
            Vector3::new(3.0, 0.0, 2.0),
            Vector3::new(0.0, 3.0, 2.0),
        ];
        assert!(matches!(
            initial_payload_pose(&model, &robots),
            Err(PlacementError::OutOfReach(_))
        ));
    }
}
