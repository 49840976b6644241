//! Scenario starts: where the vehicles begin and how the payload comes to rest under them.
//!
//! `hover`: the vehicles are armed in HOLD at the given positions (world frame, z up). The
//! payload is not put at a solution of the mechanics: it is placed level below the vehicles
//! (yaw and horizontal offset fitted to the vehicles' horizontal positions by 2-D Procrustes,
//! height such that every cable is at most at its free length and the farthest is exactly taut,
//! so nothing starts stretched) and the simulator's own physics lets it settle with the vehicles
//! pinned and extra damping on the payload until it is at rest (see
//! [`crate::physics::World::settle`]). Then each vehicle is set to the hover that carries its
//! cable's measured pull: thrust vector `m g e3 - F_cable` through eq. (17), and the HOLD
//! controller's integrator preset to `-F_cable / m`, as if it had been hovering with the load
//! for a while. The vehicles are released and the clock restarts at 0.

use crate::physics::{PayloadModel, RigidBody};
use nalgebra::{UnitQuaternion, Vector3};
use skyhook_core::config::Config;

/// How a run starts.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Start {
    /// Armed, holding position, payload at rest.
    Hover,
}

/// The initial configuration of a run.
#[derive(Debug, Clone, PartialEq)]
pub struct Scenario {
    /// The kind of start.
    pub start: Start,
    /// Vehicle positions (world, m), one per vehicle.
    pub robots_m: Vec<Vector3<f64>>,
    /// Initial yaw of every vehicle (rad; 0: body x along world x).
    pub yaw_rad: f64,
    /// Hang the payload on the first min(3, N) vehicles.
    pub payload: bool,
    /// Start each vehicle in the hover that carries its cable's pull, with the HOLD
    /// integrator preset. `false`: level, hover thrust of the vehicle alone, integrators
    /// empty (the controller then has to find the load).
    pub preset_hover: bool,
}

impl Scenario {
    /// A hover start at `robots_m` with the payload and preset hover.
    pub fn hover(robots_m: Vec<Vector3<f64>>) -> Scenario {
        Scenario {
            start: Start::Hover,
            robots_m,
            yaw_rad: 0.0,
            payload: true,
            preset_hover: true,
        }
    }

    /// The default hover configuration for `n` vehicles. For three: the payload level with its
    /// centre of mass above the middle of the workspace floor at 1 m, each cable leaning 20 %
    /// of the attachment's distance from C outward (inside every cone of Proposition 1, so the
    /// equilibrium is unique), which puts the vehicles about 2 m up. Otherwise: a row along x,
    /// 1 m apart, at 2 m.
    pub fn default_robots(lab: &Config, n: usize) -> Vec<Vector3<f64>> {
        let ws = &lab.workspace;
        let cx = 0.5 * (ws.min_m[0] + ws.max_m[0]);
        let cy = 0.5 * (ws.min_m[1] + ws.max_m[1]);
        let floor = ws.min_m[2];
        if n == 3 {
            let model = PayloadModel::from_config(&lab.payload);
            let c = Vector3::new(cx, cy, floor + 1.0);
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
            (0..n)
                .map(|i| Vector3::new(cx + i as f64 - 0.5 * (n as f64 - 1.0), cy, floor + 2.0))
                .collect()
        }
    }
}

/// The level payload pose below `robots` (one per cable, in attachment order) with no cable
/// stretched and the farthest exactly taut, or the index of a robot that is too far from its
/// attachment point for its cable.
pub fn initial_payload_pose(
    model: &PayloadModel,
    robots: &[Vector3<f64>],
) -> Result<RigidBody, usize> {
    let n = robots.len().min(3);
    let r = &model.attachments_from_com_m;
    // 2-D Procrustes: yaw and offset mapping the attachment offsets onto the robots.
    let (yaw, offset) = if n == 1 {
        (
            0.0,
            Vector3::new(robots[0].x - r[0].x, robots[0].y - r[0].y, 0.0),
        )
    } else {
        let mut qc = Vector3::zeros();
        let mut rc = Vector3::zeros();
        for i in 0..n {
            qc += Vector3::new(robots[i].x, robots[i].y, 0.0);
            rc += Vector3::new(r[i].x, r[i].y, 0.0);
        }
        qc /= n as f64;
        rc /= n as f64;
        let (mut dot, mut cross) = (0.0, 0.0);
        for i in 0..n {
            let a = Vector3::new(r[i].x, r[i].y, 0.0) - rc;
            let b = Vector3::new(robots[i].x, robots[i].y, 0.0) - qc;
            dot += a.x * b.x + a.y * b.y;
            cross += a.x * b.y - a.y * b.x;
        }
        let yaw = cross.atan2(dot);
        let rot = UnitQuaternion::from_euler_angles(0.0, 0.0, yaw);
        (yaw, qc - rot * rc)
    };
    let rot = UnitQuaternion::from_euler_angles(0.0, 0.0, yaw);
    let mut z = f64::NEG_INFINITY;
    for i in 0..n {
        let p = offset + rot * r[i];
        let d = ((robots[i].x - p.x).powi(2) + (robots[i].y - p.y).powi(2)).sqrt();
        let l = model.cable_lengths_m[i];
        if d >= l {
            return Err(i);
        }
        // C at height z puts attachment i at z (level plate); the cable is slack or taut while
        // z >= q_z - sqrt(l^2 - d^2).
        z = z.max(robots[i].z - (l * l - d * d).sqrt());
    }
    Ok(RigidBody::at_rest(Vector3::new(offset.x, offset.y, z), rot))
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
    fn too_far_apart_is_reported() {
        let model = PayloadModel::from_config(&Config::default().payload);
        let robots = vec![
            Vector3::new(-3.0, 0.0, 2.0),
            Vector3::new(3.0, 0.0, 2.0),
            Vector3::new(0.0, 3.0, 2.0),
        ];
        assert!(initial_payload_pose(&model, &robots).is_err());
    }
}
