//! The station's motion capture over each protocol a lab has, against the simulator's servers
//! in real time on loopback: MAVLink ODOMETRY, NatNet (multicast with Motive's y-up frame, and
//! unicast), VRPN. The station is started before the server (as on a lab's first start, the
//! client retries until the server answers); once every body is seen, the poses it holds are
//! those of the simulator's hovering team.
//!
//! The servers and the station share the axis conversion of `skyhook_core::mocap`, so this
//! test alone cannot show that conversion right: the peer tests (firmware_sim/tests/
//! natnet_peers.rs, vrpn_peers.rs) read the same servers with libmotioncapture and a Python
//! NatNet client, which convert nothing of ours.

#[path = "common/lockstep.rs"]
mod lockstep;
#[path = "common/sim_process.rs"]
mod sim_process;

use firmware_sim::mocap_server::natnet::NatNetServer;
use firmware_sim::mocap_server::vrpn::VrpnServer;
use firmware_sim::mocap_server::{CaptureServer, ServedBodies};
use firmware_sim::runner::{Endpoints, RunOptions, run_realtime};
use firmware_sim::{Scenario, Sim};
use lockstep::lab_sim;
use sim_process::lab_on_ports;
use skyhook::config::{Config, MocapSourceKind, NatNetTransport};
use skyhook::gateway::mission::MissionControl;
use skyhook::gateway::runtime::start_udp;
use skyhook::mechanics::Vec3;
use skyhook::mocap::UpAxis;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

/// How far the station's pose of a body may be from the simulator's (m): the lab's 1 mm of
/// noise, and the hover's own wander while the poses cross the link (sim-lab's 10 ms latency).
const POSE_TOLERANCE_M: f64 = 0.02;

/// The lab on its own ports: test `slot` (0..4) of this process, below the ranges the other
/// live tests draw from (20,000 and up).
fn lab(slot: u16, source: MocapSourceKind) -> Config {
    let base = 10_000 + (std::process::id() % 35) as u16 * 256 + slot * 64;
    let mut lab = lab_on_ports(base);
    lab.mocap.source = source;
    lab.mocap.natnet.command_port = base + 62;
    lab.mocap.natnet.data_port = base + 63;
    lab.mocap.vrpn.server = ([127, 0, 0, 1], base + 64).into();
    lab.validate().expect("the test lab is valid");
    lab
}

fn server(lab: &Config) -> Option<Box<dyn CaptureServer>> {
    let names = lab.mocap_body_names();
    let bodies = ServedBodies {
        names: names.robots.into_iter().chain([names.payload]).collect(),
        up_axis: lab.mocap.up_axis,
    };
    match lab.mocap.source {
        MocapSourceKind::Mavlink => None,
        MocapSourceKind::Natnet => Some(Box::new(
            NatNetServer::bind(&lab.mocap.natnet, lab_sim().mocap.natnet_version, bodies)
                .expect("the NatNet server binds"),
        )),
        MocapSourceKind::Vrpn => Some(Box::new(
            VrpnServer::bind(lab.mocap.vrpn.server, bodies).expect("the VRPN server binds"),
        )),
    }
}

/// Hovers the simulated team, serving motion capture as `lab.mocap.source` says, with the
/// station reading it; returns the largest distance between the station's and the
/// simulator's bodies over one second once all are seen.
fn station_sees_the_team(lab: Config) {
    let lab = Arc::new(lab);
    let (gateway, gateway_thread) = start_udp(lab.clone()).expect("the station starts");
    // The server comes up after the station, as on a lab's first start.
    std::thread::sleep(Duration::from_millis(300));
    let cfg = lab_sim();
    let robots = Scenario::default_robots(&lab, 3);
    let mut sim = Sim::new(&lab, &cfg, &Scenario::hover(robots.clone())).unwrap();
    let payload_m = sim.payload().unwrap().body.position_m;
    let stop = Arc::new(AtomicBool::new(false));
    let sim_thread = std::thread::spawn({
        let (lab, stop) = (lab.clone(), stop.clone());
        move || {
            let mut server = server(&lab);
            let endpoints = Endpoints::from_configs(&lab, &cfg, 3);
            let options = RunOptions {
                status_period_s: 0.0,
                ..RunOptions::default()
            };
            run_realtime(
                &mut sim,
                &endpoints,
                &options,
                &stop,
                server.as_deref_mut(),
                |_| {},
            )
            .unwrap();
        }
    });
    let start = Instant::now();
    let seen = |t: &skyhook::gateway::mission::Telemetry| {
        t.robots_m.iter().all(Option::is_some) && t.payload.measured.is_some()
    };
    while !seen(&gateway.telemetry()) {
        assert!(
            start.elapsed() < Duration::from_secs(15),
            "{}: the station never saw every body: {:?}",
            lab.mocap.source,
            gateway.telemetry().robots_m
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    let mut worst = 0.0f64;
    let until = Instant::now() + Duration::from_secs(1);
    while Instant::now() < until {
        let t = gateway.telemetry();
        for (i, r) in t.robots_m.iter().enumerate() {
            let r = r.expect("robots stay seen");
            worst = worst.max((Vec3::from(r) - robots[i]).norm());
        }
        let p = t.payload.measured.expect("the payload stays seen");
        worst = worst.max((Vec3::from(p.position) - payload_m).norm());
        assert!(p.roll.abs() < 0.05 && p.pitch.abs() < 0.05, "{p:?}");
        std::thread::sleep(Duration::from_millis(20));
    }
    stop.store(true, Ordering::SeqCst);
    sim_thread.join().unwrap();
    gateway.stop();
    gateway_thread.join().unwrap();
    assert!(
        worst < POSE_TOLERANCE_M,
        "{}: the station's bodies are {worst:.4} m from the simulator's",
        lab.mocap.source
    );
}

#[test]
fn mavlink_odometry() {
    station_sees_the_team(lab(0, MocapSourceKind::Mavlink));
}

#[test]
fn natnet_multicast_with_motives_y_up_frame() {
    let mut lab = lab(1, MocapSourceKind::Natnet);
    lab.mocap.up_axis = UpAxis::Y;
    // Each test its own group: tests run at once, and a group is per host.
    lab.mocap.natnet.multicast_group = "239.255.42.201".parse().unwrap();
    station_sees_the_team(lab);
}

#[test]
fn natnet_unicast() {
    let mut lab = lab(2, MocapSourceKind::Natnet);
    lab.mocap.natnet.transport = NatNetTransport::Unicast;
    station_sees_the_team(lab);
}

#[test]
fn vrpn_with_named_bodies() {
    let mut lab = lab(3, MocapSourceKind::Vrpn);
    lab.network.vehicles[0].mocap_body = Some("hb_red".into());
    lab.payload.mocap_body = Some("plate".into());
    station_sees_the_team(lab);
}
