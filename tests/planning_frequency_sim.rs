//! The planner's natural frequencies checked by physics (issue 12, item 2): the simulator's
//! world (rigid payload on stiff, lightly damped unilateral cables, integrated at 1 kHz: an
//! independent model) with the robots pinned kinematically at a planned configuration and the
//! cables and payload free. The payload settles, is displaced 1 cm along the lowest mode (the
//! mode shape of the generalized eigenproblem of (H, Z^T M Z), a pose displacement (dr, phi))
//! and released. The frequency measured from the zero crossings of the mode's coordinate over
//! at least 10 periods must be the predicted lowest natural frequency within 5 %, and the
//! motion must stay in that mode.

use firmware_sim::config::PhysicsConfig;
use firmware_sim::physics::{
    Cable, PayloadBody, PayloadModel, QuadModel, Quadrotor, RigidBody, World, WorldParams,
};
use nalgebra::{Matrix6, UnitQuaternion, Vector3, Vector6};
use skyhook::config::Config;
use skyhook::mechanics::stability::stability;
use skyhook::mechanics::{Payload, Pose, Vec3};
use skyhook::planning::{Metric, PlanOptions, PlannedWaypoint, Trajectory, plan};

/// Physics step (s): the simulator's default 1 kHz.
const DT_S: f64 = 0.001;
/// The largest displacement of the centre of mass or an attachment point at release (m).
const AMPLITUDE_M: f64 = 0.01;
/// Periods measured.
const PERIODS: usize = 12;
/// Cable transients after the release die out within this (s) before measuring.
const SKIP_S: f64 = 0.5;

/// The simulator's world with the vehicles pinned at `robots` and the payload at rest at `pose`.
fn pinned_world(lab: &Config, robots: &[Vec3; 3], pose: &Pose) -> World {
    let physics = PhysicsConfig::default();
    let model = QuadModel::from_config(&lab.vehicle);
    let vehicles = robots
        .iter()
        .map(|q| {
            let mut v = Quadrotor::new(
                model.clone(),
                RigidBody::at_rest(*q, UnitQuaternion::identity()),
            );
            v.pinned = true;
            v
        })
        .collect();
    let payload_model = PayloadModel::from_config(&lab.payload);
    let cables = (0..3)
        .map(|i| Cable {
            vehicle: i,
            attachment: i,
            length_m: payload_model.cable_lengths_m[i],
            stiffness_n_m: physics.cable_stiffness_n_m,
            damping_n_s_m: physics.cable_damping_n_s_m,
        })
        .collect();
    let body = RigidBody::at_rest(
        pose.position_m,
        UnitQuaternion::from_rotation_matrix(&pose.world_from_body),
    );
    let payload = PayloadBody {
        model: payload_model,
        body,
        floor_force_n: 0.0,
    };
    let params = WorldParams::new(&physics, lab.workspace.min_m[2], lab.vehicle.mass_kg);
    World::new(vehicles, Some(payload), cables, params, DT_S)
}

/// Predicted and measured lowest frequency (Hz) and the largest share of another mode in the
/// motion, for the planned configuration `w`.
fn ring(lab: &Config, w: &PlannedWaypoint) -> (f64, f64, f64) {
    let payload = Payload::from_config(&lab.payload);
    let pose = w.pose.to_pose();
    let robots = w.robots.map(Vec3::from);
    let st = stability(&payload, &pose, &robots, &w.tensions);
    let predicted = st.natural_frequencies_hz[0];
    assert!((predicted - w.natural_frequencies_hz[0]).abs() < 1e-9);

    // Settle with extra damping near critical for a pendulum of the mean cable length (the
    // simulator's own hover start does the same), then free.
    let mut world = pinned_world(lab, &robots, &pose);
    let mean_l = payload.cable_lengths_m().iter().sum::<f64>() / 3.0;
    let omega = (world.params.gravity_m_s2 / mean_l).sqrt();
    let j_max = payload.inertia_body().symmetric_eigenvalues().max();
    let report = world.settle((2.0 * payload.mass_kg() * omega, 2.0 * j_max * omega), 60.0);
    assert!(report.converged, "{report:?}");
    let rest = world.payload.as_ref().unwrap().body;
    // The simulator's equilibrium is the planned pose, up to the cables' stretch.
    assert!((rest.position_m - pose.position_m).norm() < 2e-3);

    // Displace along the lowest mode, scaled to AMPLITUDE_M at the point that moves most.
    let x = st.mode_shape(0);
    let (dr, phi) = (
        x.fixed_rows::<3>(0).into_owned(),
        x.fixed_rows::<3>(3).into_owned(),
    );
    let arms = payload
        .attachments_world(&pose)
        .map(|p| p - pose.position_m);
    let largest = arms
        .iter()
        .map(|d| (dr + phi.cross(d)).norm())
        .fold(dr.norm(), f64::max);
    let scale = AMPLITUDE_M / largest;
    {
        let b = &mut world.payload.as_mut().unwrap().body;
        b.position_m = rest.position_m + dr * scale;
        b.attitude = UnitQuaternion::from_scaled_axis(phi * scale) * rest.attitude;
    }

    // Modal coordinates a_k = x_k^T M (deviation), the mode shapes being M-orthonormal.
    let mut mass = Matrix6::zeros();
    mass.fixed_view_mut::<3, 3>(0, 0)
        .copy_from(&(nalgebra::Matrix3::identity() * payload.mass_kg()));
    mass.fixed_view_mut::<3, 3>(3, 3)
        .copy_from(&payload.inertia_world(&pose));
    let modal = |b: &RigidBody| -> [f64; 3] {
        let dr = b.position_m - rest.position_m;
        let phi: Vector3<f64> = (b.attitude * rest.attitude.inverse()).scaled_axis();
        let dev = Vector6::new(dr.x, dr.y, dr.z, phi.x, phi.y, phi.z);
        [0, 1, 2].map(|k| (st.mode_shape(k).transpose() * mass * dev)[0])
    };
    let duration = SKIP_S + (PERIODS as f64 + 1.5) / predicted;
    let steps = (duration / DT_S).ceil() as usize;
    let mut crossings: Vec<f64> = Vec::new();
    let mut prev = modal(&world.payload.as_ref().unwrap().body)[0];
    let (mut peak, mut other) = (0.0f64, 0.0f64);
    for i in 1..=steps {
        world.step();
        let a = modal(&world.payload.as_ref().unwrap().body);
        let t = i as f64 * DT_S;
        if t >= SKIP_S {
            if prev < 0.0 && a[0] >= 0.0 {
                crossings.push(t - DT_S * a[0] / (a[0] - prev));
            }
            peak = peak.max(a[0].abs());
            other = other.max(a[1].abs()).max(a[2].abs());
        }
        prev = a[0];
    }
    assert!(
        crossings.len() > PERIODS,
        "{} upward zero crossings in {duration:.1} s",
        crossings.len()
    );
    let span = crossings.last().unwrap() - crossings[0];
    let measured = (crossings.len() - 1) as f64 / span;
    (predicted, measured, other / peak)
}

#[test]
fn the_lowest_natural_frequency_is_the_one_the_physics_rings_at() {
    let lab = Config::default();
    let options = |metric| PlanOptions {
        metric,
        samples: 2000,
        seed: 1,
    };
    let mut cases = Vec::new();
    for (example, metric, pose) in [
        ("line", Metric::Distance, 0),
        ("line", Metric::Frequency, 0),
        ("circle", Metric::Distance, 8),
        ("circle", Metric::Frequency, 8),
    ] {
        let t = Trajectory::example(example).unwrap();
        let p = plan(&lab, &t, &options(metric)).unwrap();
        cases.push((
            format!("{example} {} pose {pose}", metric.name()),
            p.waypoints[pose].clone(),
        ));
    }
    for (name, w) in &cases {
        let (predicted, measured, other) = ring(&lab, w);
        println!(
            "{name}: predicted {predicted:.4} Hz, measured {measured:.4} Hz ({:+.2} %), other \
             modes at most {:.1} % of the lowest",
            100.0 * (measured / predicted - 1.0),
            100.0 * other
        );
        assert!(
            (measured / predicted - 1.0).abs() < 0.05,
            "{name}: predicted {predicted} Hz, measured {measured} Hz"
        );
        // The displacement excited the lowest mode, not the others.
        assert!(other < 0.1, "{name}: other modes at {other} of the lowest");
    }
}
