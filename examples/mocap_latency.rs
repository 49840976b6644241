//! Motion capture's latency and rate over each protocol, on loopback: the simulator's server
//! publishes captures of `n + 1` bodies at 360 Hz (the issue's figure) on its own thread, and
//! the station's input reads them on another, polled every millisecond as the gateway thread
//! polls its sockets. Prints, per protocol, the time from a capture's publication to its
//! decoding by the station's input (median, p99, max) and the poses lost.
//!
//! ```sh
//! cargo run --release --example mocap_latency -- [seconds per protocol, default 10] [bodies, default 4]
//! ```
//!
//! The capture time of each frame is the publication time on one monotonic clock that both
//! ends share (one process), so the figure is the protocols' own cost on this machine: encoding,
//! the loopback socket, the polling period, decoding. Over a lab's network add the wire; to
//! the station's next setpoint add the wait for the next control step (up to one period of
//! `control.rate_hz`, 50 ms at its 20 Hz).

use firmware_sim::mocap::Capture;
use firmware_sim::mocap_server::natnet::NatNetServer;
use firmware_sim::mocap_server::vrpn::VrpnServer;
use firmware_sim::mocap_server::{CaptureServer, ServedBodies};
use firmware_sim::physics::RigidBody;
use nalgebra::{UnitQuaternion, Vector3};
use skyhook::config::{Config, NatNetTransport};
use skyhook::mocap::natnet::{NatNetInput, NatNetVersion};
use skyhook::mocap::vrpn::VrpnInput;
use skyhook::mocap::{CaptureReport, MocapInput};
use std::collections::HashSet;
use std::time::{Duration, Instant};

const RATE_HZ: f64 = 360.0;

struct Figures {
    latencies_s: Vec<f64>,
    published: u64,
    received: u64,
}

fn body(i: usize, t_s: f64) -> RigidBody {
    RigidBody::at_rest(
        Vector3::new(0.5 * i as f64, 0.1 * t_s.sin(), 1.0),
        UnitQuaternion::from_euler_angles(0.0, 0.0, 0.2 * t_s),
    )
}

fn run(
    mut server: Box<dyn CaptureServer>,
    mut input: Box<dyn MocapInput>,
    bodies: usize,
    seconds: f64,
) -> Figures {
    let epoch = Instant::now();
    let now = move || epoch.elapsed().as_secs_f64();
    // The server on its own thread, as the simulator's runner: it answers the client, then
    // publishes at RATE_HZ from `start_s` for `seconds`.
    let warm_s = 2.0;
    let (start_s, end_s) = (warm_s, warm_s + seconds);
    let server_thread = std::thread::spawn(move || {
        let mut frame = 0u64;
        let mut next = 0.0;
        let mut published = 0u64;
        while now() < end_s + 0.2 {
            let t = now();
            server.poll(t);
            if t >= next && t < end_s {
                frame += 1;
                let c = Capture {
                    frame,
                    capture_s: t,
                    bodies: (0..bodies).map(|i| Some(body(i, t))).collect(),
                };
                server.publish(&c, t);
                if t >= start_s {
                    published += bodies as u64;
                }
                next += 1.0 / RATE_HZ;
            }
            std::thread::sleep(Duration::from_micros(100));
        }
        published
    });
    // The station's input on this thread, polled every millisecond as the gateway does.
    let mut out: Vec<CaptureReport> = Vec::new();
    let mut log = Vec::new();
    let mut latencies_s = Vec::new();
    let mut seen: HashSet<(u64, String)> = HashSet::new();
    while now() < end_s + 0.2 {
        input.poll(now(), &mut out, &mut log);
        let at = now();
        for c in out.drain(..) {
            if c.capture_s < start_s {
                continue;
            }
            for b in &c.bodies {
                // VRPN has no frame number: the capture time names the capture.
                let key = ((c.capture_s * 1e6).round() as u64, b.name.clone());
                if seen.insert(key) {
                    latencies_s.push(at - c.capture_s);
                }
            }
        }
        std::thread::sleep(Duration::from_millis(1));
    }
    let published = server_thread.join().expect("the server thread");
    Figures {
        received: latencies_s.len() as u64,
        latencies_s,
        published,
    }
}

fn report(name: &str, mut f: Figures) {
    f.latencies_s.sort_by(f64::total_cmp);
    let q = |p: f64| {
        f.latencies_s
            .get(((f.latencies_s.len() as f64 - 1.0) * p).round() as usize)
            .copied()
            .unwrap_or(f64::NAN)
            * 1e3
    };
    println!(
        "{name:<28} published {:>6} poses, received {:>6} (lost {:>4}); latency ms: median {:.3}, p99 {:.3}, max {:.3}",
        f.published,
        f.received,
        f.published.saturating_sub(f.received),
        q(0.5),
        q(0.99),
        q(1.0)
    );
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let seconds: f64 = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(10.0);
    let bodies: usize = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(4);
    let names: Vec<String> = (0..bodies).map(|i| format!("body{}", i + 1)).collect();
    let served = ServedBodies {
        names: names.clone(),
        up_axis: skyhook::mocap::UpAxis::Y,
    };
    println!(
        "{bodies} bodies at {RATE_HZ} Hz for {seconds} s per protocol, station input polled every 1 ms"
    );
    for (name, transport, port) in [
        (
            "natnet 4.1 multicast",
            NatNetTransport::Multicast,
            17_510u16,
        ),
        ("natnet 4.1 unicast", NatNetTransport::Unicast, 17_520),
    ] {
        let mut cfg = Config::default().mocap.natnet;
        cfg.transport = transport;
        cfg.command_port = port;
        cfg.data_port = port + 1;
        cfg.multicast_group = "239.255.42.202".parse().unwrap();
        let server = NatNetServer::bind(&cfg, NatNetVersion::V4_1, served.clone())
            .expect("the NatNet server binds");
        let input = NatNetInput::new(&cfg).expect("the NatNet input binds");
        report(
            name,
            run(Box::new(server), Box::new(input), bodies, seconds),
        );
    }
    let mut cfg = Config::default().mocap.vrpn;
    cfg.server = ([127, 0, 0, 1], 17_883).into();
    for (name, udp) in [("vrpn tcp", false), ("vrpn udp channel", true)] {
        cfg.udp = udp;
        let server = VrpnServer::bind(cfg.server, served.clone()).expect("the VRPN server binds");
        let input = VrpnInput::new(&cfg, &names);
        report(
            name,
            run(Box::new(server), Box::new(input), bodies, seconds),
        );
    }
}
