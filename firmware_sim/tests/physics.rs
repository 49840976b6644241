//! Physics the simulator must get right: the identified attitude loop, hover thrust, slack
//! cables, disturbance rejection, energy bookkeeping of the integrator.

use firmware_sim::config::{DisturbanceConfig, PhysicsConfig};
use firmware_sim::physics::{
    Cable, Inputs, PayloadBody, PayloadModel, QuadModel, Quadrotor, RigidBody, World, WorldParams,
};
use firmware_sim::{Scenario, Sim, SimConfig};
use nalgebra::{UnitQuaternion, Vector3};
use skyhook_core::config::{Config, GRAVITY_M_S2};

/// One free-flying vehicle (no payload, floor far below) with the given inputs.
fn lone_vehicle(inputs: Inputs) -> World {
    let lab = Config::default();
    let model = QuadModel::from_config(&lab.vehicle);
    let mut v = Quadrotor::new(
        model,
        RigidBody::at_rest(Vector3::new(0.0, 0.0, 10.0), UnitQuaternion::identity()),
    );
    v.motors_on = true;
    v.set_inputs(inputs);
    let physics = PhysicsConfig {
        vehicle_drag_n_s_m: 0.0,
        ..PhysicsConfig::default()
    };
    let params = WorldParams::new(&physics, -1000.0, lab.vehicle.mass_kg);
    World::new(vec![v], None, Vec::new(), params, 1e-3)
}

/// Step response of `J th'' = -Kv th' - Kp (th - th_d)` from rest at 0, in closed form.
fn second_order_step(j: f64, kp: f64, kv: f64, th_d: f64, t: f64) -> f64 {
    let wn = (kp / j).sqrt();
    let zeta = kv / (2.0 * (kp * j).sqrt());
    assert!(zeta < 1.0, "the default loop is underdamped");
    let wd = wn * (1.0 - zeta * zeta).sqrt();
    th_d * (1.0
        - (-zeta * wn * t).exp()
            * ((wd * t).cos() + zeta / (1.0 - zeta * zeta).sqrt() * (wd * t).sin()))
}

#[test]
fn roll_and_pitch_steps_follow_the_identified_second_order_loop() {
    let lab = Config::default();
    let v = &lab.vehicle;
    let hover = v.mass_kg * GRAVITY_M_S2 / v.f_max_n;
    for axis in 0..2 {
        let cmd = 0.4;
        let inputs = if axis == 0 {
            Inputs {
                v1: cmd,
                v2: 0.0,
                v3: 0.0,
                v4: hover,
            }
        } else {
            Inputs {
                v1: 0.0,
                v2: cmd,
                v3: 0.0,
                v4: hover,
            }
        };
        let target = cmd
            * if axis == 0 {
                v.alpha_max_rad
            } else {
                v.beta_max_rad
            };
        let mut w = lone_vehicle(inputs);
        let mut max_err: f64 = 0.0;
        let mut peak: f64 = 0.0;
        for k in 1..=2000 {
            w.step();
            let (roll, pitch, yaw) = w.vehicles[0].body.attitude.euler_angles();
            let (angle, other) = if axis == 0 {
                (roll, pitch)
            } else {
                (pitch, roll)
            };
            let expect = second_order_step(
                v.inertia_kg_m2[axis],
                v.attitude_kp[axis],
                v.attitude_kv[axis],
                target,
                k as f64 * 1e-3,
            );
            max_err = max_err.max((angle - expect).abs());
            peak = peak.max(angle);
            assert!(
                other.abs() < 1e-9 && yaw.abs() < 1e-9,
                "single-axis step stays single-axis"
            );
        }
        // The semi-implicit Euler step at 1 kHz tracks the closed form within 1 % of the step.
        assert!(
            max_err < 0.01 * target,
            "axis {axis}: max error {max_err} rad of {target}"
        );
        // And the response really overshoots as the identified (underdamped) loop does.
        assert!(
            peak > 1.05 * target,
            "axis {axis}: peak {peak} for {target}"
        );
        let (roll, pitch, _) = w.vehicles[0].body.attitude.euler_angles();
        let end = if axis == 0 { roll } else { pitch };
        assert!((end - target).abs() < 1e-4 * target.abs().max(1.0));
    }
}

#[test]
fn yaw_input_is_a_rate_command_through_the_onboard_yaw_setpoint() {
    let lab = Config::default();
    let v = &lab.vehicle;
    let hover = v.mass_kg * GRAVITY_M_S2 / v.f_max_n;
    let v3 = 0.5;
    let mut w = lone_vehicle(Inputs {
        v1: 0.0,
        v2: 0.0,
        v3,
        v4: hover,
    });
    for _ in 0..5000 {
        w.step();
    }
    let b = &w.vehicles[0];
    let rate = v3 * v.gamma_inc_rad_s;
    // Steady state of J psi'' = -Kv psi' - Kp (psi - psi_d), psi_d' = rate: psi' = rate and a
    // lag psi_d - psi = rate Kv / Kp.
    assert!(
        (b.body.rates_body_rad_s.z - rate).abs() < 1e-4 * rate,
        "yaw rate {} vs {rate}",
        b.body.rates_body_rad_s.z
    );
    let (_, _, yaw) = b.body.attitude.euler_angles();
    let lag = firmware_sim::physics::wrap_angle(b.yaw_setpoint_rad - yaw);
    let expect = rate * v.attitude_kv[2] / v.attitude_kp[2];
    assert!(
        (lag - expect).abs() < 1e-3 * expect,
        "lag {lag} vs {expect}"
    );
}

#[test]
fn hover_thrust_settles_to_weight_plus_the_cables_vertical_pull() {
    let lab = Config::default();
    let cfg = SimConfig::default();
    let robots = Scenario::default_robots(&lab, 3);
    let mut scenario = Scenario::hover(robots.clone());
    // Start level with each vehicle's own hover thrust and empty integrators: the HOLD
    // controller has to find the load.
    scenario.preset_hover = false;
    let mut sim = Sim::new(&lab, &cfg, &scenario).unwrap();
    let m = lab.vehicle.mass_kg;
    let f_max = lab.vehicle.f_max_n;
    sim.step(0.05);
    // At first the thrust is that of the vehicle alone: the test can tell.
    assert!((sim.vehicle(0).inputs.v4 * f_max - m * GRAVITY_M_S2).abs() < 0.2);
    sim.step(60.0);
    let forces = sim.world().cable_forces_on_vehicles();
    for i in 0..3 {
        let v = sim.vehicle(i);
        let thrust = v.inputs.v4 * f_max;
        let pull_down = -forces[i].z;
        assert!(
            pull_down > 0.7,
            "cable {i} carries a third of the payload: {pull_down} N"
        );
        let vertical = (v.body.attitude * Vector3::z()).z * thrust;
        let expect = m * GRAVITY_M_S2 + pull_down;
        assert!(
            (vertical - expect).abs() < 1e-3 * expect,
            "vehicle {i}: vertical thrust {vertical} N vs weight + pull {expect} N"
        );
        // The normalized thrust itself: (weight + vertical pull) / f_max up to the small tilt
        // that also carries the cable's horizontal pull.
        let total = (Vector3::new(0.0, 0.0, m * GRAVITY_M_S2) - forces[i]).norm();
        assert!((thrust - total).abs() < 1e-3 * total);
        assert!((v.inputs.v4 - expect / f_max).abs() < 0.005 * expect / f_max);
        assert!(
            (v.body.position_m - robots[i]).norm() < 0.01,
            "vehicle {i} held its position"
        );
        assert!(v.body.velocity_m_s.norm() < 1e-3);
    }
}

#[test]
fn moving_vehicles_closer_slackens_cables_without_instability() {
    let lab = Config::default();
    let cfg = SimConfig::default();
    let robots = Scenario::default_robots(&lab, 3);
    let mut sim = Sim::new(&lab, &cfg, &Scenario::hover(robots.clone())).unwrap();
    sim.step(0.5);
    assert!(
        sim.tensions_n().iter().all(|&t| t > 0.5),
        "{:?}",
        sim.tensions_n()
    );
    // A: vehicle 0 (carried, pinned) drops 0.3 m toward its attachment point in 0.1 s, faster
    // than the plate can follow: its cable goes slack (exactly zero tension), then snaps taut.
    let start = sim.vehicle(0).body.position_m;
    let toward = (sim.payload().unwrap().attachments_world()[0] - start).normalize();
    sim.world_mut().vehicles[0].pinned = true;
    let (mut slack_steps, mut peak_t, mut peak_speed) = (0, 0.0f64, 0.0f64);
    for k in 0..3000 {
        let s = (k as f64 / 100.0).min(1.0);
        sim.world_mut().vehicles[0].body.position_m = start + toward * (0.3 * s);
        sim.step(1e-3);
        if sim.tensions_n()[0] == 0.0 {
            slack_steps += 1;
        }
        peak_t = peak_t.max(sim.tensions_n()[0]);
        let p = sim.payload().unwrap();
        peak_speed = peak_speed.max(p.body.velocity_m_s.norm());
        assert!(p.body.position_m.iter().all(|x| x.is_finite()));
    }
    assert!(slack_steps >= 20, "cable 0 was slack for {slack_steps} ms");
    // A stiff cable snapping taut is a hard but finite jolt (about 30 N here); a numerical
    // instability would grow without bound.
    assert!(peak_t < 100.0, "the snap peaked at {peak_t} N");
    assert!(peak_speed < 2.0, "payload speed peaked at {peak_speed} m/s");
    assert!(
        sim.tensions_n()[0] > 0.3,
        "taut again: {:?}",
        sim.tensions_n()
    );
}

#[test]
fn lowering_the_team_sets_the_payload_down_with_every_cable_slack() {
    let lab = Config::default();
    let cfg = SimConfig::default();
    let robots = Scenario::default_robots(&lab, 3);
    let mut sim = Sim::new(&lab, &cfg, &Scenario::hover(robots.clone())).unwrap();
    let pose0 = sim.payload().unwrap().body;
    // All three carried down 1.2 m over 6 s: the payload lands on the floor and every cable
    // goes slack, the vehicles now closer to their attachment points than the cable length.
    let starts: Vec<Vector3<f64>> = (0..3).map(|i| sim.vehicle(i).body.position_m).collect();
    for v in &mut sim.world_mut().vehicles {
        v.pinned = true;
    }
    let carry = |sim: &mut Sim, from: f64, to: f64, ms: usize| {
        for k in 0..=ms {
            let d = from + (to - from) * (k as f64 / ms as f64);
            for (i, s) in starts.iter().enumerate() {
                sim.world_mut().vehicles[i].body.position_m = s - Vector3::new(0.0, 0.0, d);
            }
            sim.step(1e-3);
            let p = sim.payload().unwrap();
            assert!(
                p.body.velocity_m_s.norm() < 1.0 && p.body.position_m.z > -0.01,
                "{d}: {:?} {:?} T {:?}",
                p.body.position_m,
                p.body.velocity_m_s,
                sim.tensions_n()
            );
        }
    };
    carry(&mut sim, 0.0, 1.2, 6000);
    sim.step(5.0);
    assert_eq!(sim.tensions_n(), &[0.0, 0.0, 0.0]);
    let p = sim.payload().unwrap();
    let weight = lab.payload.mass_kg * GRAVITY_M_S2;
    assert!(
        (p.floor_force_n - weight).abs() < 0.01 * weight,
        "floor carries it: {}",
        p.floor_force_n
    );
    assert!(p.body.velocity_m_s.norm() < 1e-3);
    for i in 0..3 {
        let d = (sim.vehicle(i).body.position_m - p.attachments_world()[i]).norm();
        assert!(
            d < lab.payload.cable_lengths_m[i] - 0.1,
            "vehicle {i} is {d} m from P{}",
            i + 1
        );
    }

    // And back up: taut, the payload lifted back to its hover pose.
    carry(&mut sim, 1.2, 0.0, 6000);
    sim.step(10.0);
    assert!(
        sim.tensions_n().iter().all(|&t| t > 0.5),
        "{:?}",
        sim.tensions_n()
    );
    let b = sim.payload().unwrap().body;
    assert!((b.position_m - pose0.position_m).norm() < 0.005);
    assert!(b.attitude.angle_to(&pose0.attitude) < 0.01);
}

#[test]
fn a_pulse_on_the_payload_is_rejected_by_the_holding_team() {
    let lab = Config::default();
    let mut cfg = SimConfig::default();
    cfg.disturbances.push(DisturbanceConfig {
        at_s: 1.0,
        duration_s: 0.1,
        force_n: [1.0, 0.5, 0.0],
        point_m: Some([0.8, 0.1]),
    });
    let robots = Scenario::default_robots(&lab, 3);
    let mut sim = Sim::new(&lab, &cfg, &Scenario::hover(robots)).unwrap();
    let p0 = sim.payload().unwrap().body;
    let mut max_disp: f64 = 0.0;
    let mut max_rot: f64 = 0.0;
    for _ in 0..30_000 {
        sim.step(1e-3);
        let b = sim.payload().unwrap().body;
        max_disp = max_disp.max((b.position_m - p0.position_m).norm());
        max_rot = max_rot.max(b.attitude.angle_to(&p0.attitude));
    }
    let b = sim.payload().unwrap().body;
    // The impulse of 0.11 N s moved the payload visibly ...
    assert!(max_disp > 0.02, "displacement {max_disp} m");
    assert!(max_rot > 0.01, "rotation {max_rot} rad");
    // ... and the HOLD controllers brought it back to rest.
    assert!((b.position_m - p0.position_m).norm() < 0.01);
    assert!(b.attitude.angle_to(&p0.attitude) < 0.01);
    assert!(b.velocity_m_s.norm() < 0.01);
}

#[test]
fn undamped_swing_keeps_its_energy() {
    // Pinned vehicles, no drag, no cable damping: the payload's mechanical energy (kinetic,
    // gravity, cable springs) is conserved by the symplectic step up to a small bounded error.
    let lab = Config::default();
    let physics = PhysicsConfig {
        cable_damping_n_s_m: 0.0,
        payload_drag_n_s_m: 0.0,
        payload_angular_drag_n_m_s: 0.0,
        ..PhysicsConfig::default()
    };
    let cfg = SimConfig {
        physics: physics.clone(),
        ..SimConfig::default()
    };
    let robots = Scenario::default_robots(&lab, 3);
    let sim = Sim::new(&lab, &cfg, &Scenario::hover(robots.clone())).unwrap();
    let mut world = sim.world().clone();
    for v in &mut world.vehicles {
        v.pinned = true;
    }
    let model = PayloadModel::from_config(&lab.payload);
    // Kick it: sideways and spinning.
    let pl: &mut PayloadBody = world.payload.as_mut().unwrap();
    pl.body.velocity_m_s = Vector3::new(0.4, -0.2, 0.1);
    pl.body.rates_body_rad_s = Vector3::new(0.3, -0.2, 0.5);
    let energy = |w: &World| {
        let p = w.payload.as_ref().unwrap();
        let b = &p.body;
        let kinetic = 0.5 * model.mass_kg * b.velocity_m_s.norm_squared()
            + 0.5
                * b.rates_body_rad_s
                    .dot(&(model.inertia_body * b.rates_body_rad_s));
        let potential = model.mass_kg * GRAVITY_M_S2 * b.position_m.z;
        let springs: f64 = w
            .cables
            .iter()
            .map(|c: &Cable| {
                let a = p.attachments_world()[c.attachment];
                let s = (w.vehicles[c.vehicle].body.position_m - a).norm() - c.length_m;
                if s > 0.0 {
                    0.5 * c.stiffness_n_m * s * s
                } else {
                    0.0
                }
            })
            .sum();
        kinetic + potential + springs
    };
    let e0 = energy(&world);
    let kinetic0 = 0.5 * model.mass_kg * 0.21;
    let mut worst: f64 = 0.0;
    let (mut first, mut last) = (0.0, 0.0);
    for k in 0..20_000 {
        world.step();
        let err = energy(&world) - e0;
        worst = worst.max(err.abs());
        if k < 2000 {
            first += err / 2000.0;
        } else if k >= 18_000 {
            last += err / 2000.0;
        }
    }
    println!("worst {worst} first {first} last {last} kinetic {kinetic0}");
    // The symplectic step's energy error oscillates with the stiff cable modes (bounded) ...
    assert!(
        worst < 0.05 * kinetic0,
        "energy error {worst} J against {kinetic0} J of kinetic energy"
    );
    // ... and does not drift.
    assert!(
        (last - first).abs() < 0.005 * kinetic0,
        "drift {first} -> {last} J"
    );
}

#[test]
fn wind_and_thrust_noise_act_and_runs_repeat_with_their_seed() {
    let lab = Config::default();
    let robots = Scenario::default_robots(&lab, 3);
    let run = |wind: f64, seed: u64| {
        let mut cfg = SimConfig {
            seed,
            ..SimConfig::default()
        };
        cfg.wind.mean_m_s = [wind, 0.0, 0.0];
        cfg.wind.gust_sigma_m_s = 0.3;
        cfg.thrust_noise.sigma_n = 0.1;
        let mut sim = Sim::new(&lab, &cfg, &Scenario::hover(robots.clone())).unwrap();
        let z0 = sim.vehicle(0).body.position_m.z;
        let (mut x_sum, mut z_dev) = (0.0, 0.0f64);
        let n = 15_000;
        for k in 0..n {
            sim.step(1e-3);
            if k >= 5000 {
                x_sum += sim.payload().unwrap().body.position_m.x;
                z_dev = z_dev.max((sim.vehicle(0).body.position_m.z - z0).abs());
            }
        }
        (
            x_sum / (n - 5000) as f64,
            z_dev,
            sim.payload().unwrap().body,
        )
    };
    let (x_calm, z_dev, a) = run(0.0, 5);
    let (_, _, b) = run(0.0, 5);
    let (_, _, c) = run(0.0, 6);
    assert_eq!(a, b, "the same seed gives the same run");
    assert_ne!(a, c, "another seed gives another run");
    // Thrust noise makes the vehicles bob a little, the HOLD loop keeps it small.
    assert!(z_dev > 1e-4 && z_dev < 0.05, "altitude deviation {z_dev} m");
    // A 1.5 m/s breeze along +x pushes the hanging payload downwind.
    let (x_windy, _, _) = run(1.5, 5);
    assert!(x_windy - x_calm > 0.005, "{x_calm} -> {x_windy}");
}
