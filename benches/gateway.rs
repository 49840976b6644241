//! Gateway benchmarks: one control step for the whole team (motion capture in, three laws,
//! three setpoint controllers, feed-forward, SET_ATTITUDE_TARGET encoded for every vehicle),
//! and the MAVLink codec on the two messages that dominate the link.
//! Run: `cargo bench --bench gateway`.

use criterion::{Criterion, criterion_group, criterion_main};
use skyhook::config::Config;
use skyhook::frames::{ned_from_world, q_ned_frd, rotation_from_euler};
use skyhook::gateway::executor::{Action, MissionExecutor};
use skyhook::gateway::mission::MissionPhase;
use skyhook::gateway::mocap::MocapState;
use skyhook::gateway::registry::{LinkState, VehicleState};
use skyhook::link::common::{
    ATTITUDE_QUATERNION_DATA, AttitudeTargetTypemask, MavFrame, MavMessage, ODOMETRY_DATA,
    SET_ATTITUDE_TARGET_DATA,
};
use skyhook::link::px4::Px4Mode;
use skyhook::link::{Decoder, Encoder};
use skyhook::mechanics::Vec3;
use skyhook::planning::{Metric, PlanOptions, Planner, Trajectory};
use std::hint::black_box;
use std::sync::Arc;

fn odometry(t_us: u64, p_w: Vec3, q: [f32; 4]) -> MavMessage {
    let p = ned_from_world(&p_w);
    MavMessage::ODOMETRY(ODOMETRY_DATA {
        time_usec: t_us,
        x: p.x as f32,
        y: p.y as f32,
        z: p.z as f32,
        q,
        frame_id: MavFrame::MAV_FRAME_LOCAL_NED,
        child_frame_id: MavFrame::MAV_FRAME_BODY_FRD,
        ..ODOMETRY_DATA::DEFAULT
    })
}

fn bench(c: &mut Criterion) {
    let config = Arc::new(Config::default());
    let traj = Trajectory::example("circle").unwrap();
    let options = PlanOptions::from_config(&config.planner, Metric::Distance);
    let plan = Arc::new(Planner::new(&config).plan(&traj, &options).unwrap());
    let w0 = &plan.waypoints[0];
    let pose = w0.pose.to_pose();
    let robots = w0.robots.map(Vec3::from);

    let vehicles: Vec<VehicleState> = (0..3)
        .map(|i| {
            let mut v = VehicleState::new(i, i as u8 + 1);
            v.link = LinkState::Connected;
            v.armed = true;
            v.mode = Some(Px4Mode::Offboard);
            v.mode_name = "OFFBOARD".into();
            v
        })
        .collect();
    let mut mocap = MocapState::new(&config);
    let header = |c| mavlink::MavHeader {
        system_id: 250,
        component_id: c,
        sequence: 0,
    };
    let level = q_ned_frd(&rotation_from_euler(0.0, 0.0, 0.0));
    let q_payload = q_ned_frd(&pose.world_from_body);
    let mut t_us = 0u64;
    let feed = |mocap: &mut MocapState, now_s: f64, t_us: &mut u64| {
        *t_us += 10_000;
        for (i, r) in robots.iter().enumerate() {
            mocap
                .on_message(&header(i as u8 + 1), &odometry(*t_us, *r, level), now_s)
                .unwrap();
        }
        mocap
            .on_message(
                &header(100),
                &odometry(*t_us, pose.position_m, q_payload),
                now_s,
            )
            .unwrap();
    };
    let mut exec = MissionExecutor::new("bench".into(), plan.clone(), config.clone()).unwrap();
    let mut now = 0.0;
    let mut out = Vec::new();
    while exec.phase() != MissionPhase::Following {
        feed(&mut mocap, now, &mut t_us);
        exec.tick(now, &vehicles, &mocap, &mut out);
        out.clear();
        now += 0.05;
        assert!(
            now < 10.0,
            "the executor did not reach Following: {:?}",
            exec.phase()
        );
    }
    let mut encoders: Vec<Encoder> = (0..3).map(|_| Encoder::new(255, 190)).collect();
    let mut wire = Vec::with_capacity(256);
    c.bench_function("control_step_team_of_3_with_encoding", |b| {
        b.iter(|| {
            now += 0.05;
            exec.tick(now, &vehicles, &mocap, &mut out);
            for a in out.drain(..) {
                if let Action::Setpoint { vehicle, setpoint } = a {
                    let msg = MavMessage::SET_ATTITUDE_TARGET(SET_ATTITUDE_TARGET_DATA {
                        q: setpoint.q_ned_frd,
                        thrust: setpoint.thrust_normalized,
                        target_system: vehicle as u8 + 1,
                        target_component: 1,
                        type_mask: AttitudeTargetTypemask::from_bits_truncate(setpoint.type_mask),
                        ..SET_ATTITUDE_TARGET_DATA::DEFAULT
                    });
                    wire.clear();
                    encoders[vehicle].encode_into(&msg, &mut wire);
                    black_box(&wire);
                }
            }
            // Keep the motion capture fresh (not timed apart: it is 4 map updates).
            feed(&mut mocap, now, &mut t_us);
        })
    });
    assert_eq!(
        exec.phase(),
        MissionPhase::Following,
        "{:?}",
        exec.status().hold_reason
    );

    let setpoint = MavMessage::SET_ATTITUDE_TARGET(SET_ATTITUDE_TARGET_DATA {
        q: [0.70, 0.0, 0.0, 0.714_142_8],
        thrust: 0.55,
        target_system: 1,
        target_component: 1,
        type_mask: AttitudeTargetTypemask::from_bits_truncate(7),
        ..SET_ATTITUDE_TARGET_DATA::DEFAULT
    });
    let attitude = MavMessage::ATTITUDE_QUATERNION(ATTITUDE_QUATERNION_DATA {
        time_boot_ms: 123_456,
        q1: 0.70,
        q2: 0.01,
        q3: -0.02,
        q4: 0.713_8,
        rollspeed: 0.1,
        pitchspeed: -0.05,
        yawspeed: 0.0,
        ..ATTITUDE_QUATERNION_DATA::DEFAULT
    });
    let mut enc = Encoder::new(255, 190);
    let mut dec = Decoder::new();
    for (name, msg) in [
        ("set_attitude_target", &setpoint),
        ("attitude_quaternion", &attitude),
    ] {
        c.bench_function(&format!("encode_{name}"), |b| {
            b.iter(|| {
                wire.clear();
                enc.encode_into(black_box(msg), &mut wire)
            })
        });
        wire.clear();
        enc.encode_into(msg, &mut wire);
        let bytes = wire.clone();
        let mut frames = Vec::with_capacity(4);
        let mut errors = Vec::new();
        c.bench_function(&format!("decode_{name}"), |b| {
            b.iter(|| {
                frames.clear();
                dec.decode_into(black_box(&bytes), &mut frames, &mut errors)
            })
        });
    }
}

criterion_group!(benches, bench);
criterion_main!(benches);
