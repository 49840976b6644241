//! The simulator's VRPN server against clients: the station's own [`VrpnInput`] in-process
//! (TCP and the UDP data channel), a client reached through the UDP connection request and
//! the server's TCP callback, and the real VRPN library through libmotioncapture (PyPI
//! `motioncapture`, tests/vrpn_motioncapture.py), which every published pose must reach
//! unchanged (within 1e-6 m and 1e-6 rad, matched by the capture's sequence) while
//! dropped-out bodies are not reported. The peer test skips with a message when python3,
//! motioncapture or numpy is missing, and fails then with `CI=true`.

use firmware_sim::mocap::Capture;
use firmware_sim::mocap_server::{CaptureServer, ServedBodies, VrpnServer};
use firmware_sim::physics::RigidBody;
use nalgebra::{UnitQuaternion, Vector3};
use skyhook_core::config::VrpnConfig;
use skyhook_core::frames::rotation_angle_between;
use skyhook_core::mocap::vrpn::{VrpnClient, VrpnInput, VrpnTime, codec};
use skyhook_core::mocap::{
    CaptureReport, MocapInput, UpAxis, world_from_mocap, world_from_mocap_rotation,
};
use std::io::{BufRead, BufReader, Read, Write};
use std::net::{TcpListener, UdpSocket};
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

const NAMES: [&str; 3] = ["robot1", "robot2", "payload"];

/// The pose of body `i` in capture `k` (world frame): distinct per capture, so that a
/// reported position names its capture.
fn body(i: usize, k: u64) -> RigidBody {
    let kf = k as f64;
    RigidBody::at_rest(
        Vector3::new(
            0.5 * i as f64 + 0.001 * kf,
            -0.3 + 0.0007 * kf,
            1.0 + 0.1 * i as f64,
        ),
        UnitQuaternion::from_euler_angles(0.01 * kf % 0.5, -0.2 + 0.1 * i as f64, 0.02 * kf % 3.0),
    )
}

/// Capture `k`: body 1 drops out in every fifth capture.
fn capture(k: u64) -> Capture {
    Capture {
        frame: k,
        capture_s: 0.01 * k as f64,
        bodies: (0..NAMES.len())
            .map(|i| (!(i == 1 && k.is_multiple_of(5))).then(|| body(i, k)))
            .collect(),
    }
}

fn served(up_axis: UpAxis) -> ServedBodies {
    ServedBodies {
        names: NAMES.iter().map(|s| s.to_string()).collect(),
        up_axis,
    }
}

/// A reported body (its system's frame) agrees with body `i` of capture `k` in W.
fn agrees(up: UpAxis, i: usize, k: u64, p: [f64; 3], q_xyzw: [f64; 4], tol: f64) -> bool {
    let want = body(i, k);
    let p_w = world_from_mocap(up, &Vector3::from(p));
    let Some(r_w) = world_from_mocap_rotation(up, q_xyzw) else {
        return false;
    };
    (p_w - want.position_m).norm() < tol
        && rotation_angle_between(&r_w, &want.attitude.to_rotation_matrix()) < tol
}

/// Checks the station's reports against the published captures (by message time).
fn check_reports(up: UpAxis, reports: &[CaptureReport]) {
    for r in reports {
        assert_eq!(r.bodies.len(), 1);
        let b = &r.bodies[0];
        let i = NAMES
            .iter()
            .position(|n| *n == b.name)
            .expect("a served name");
        let k = (r.capture_s / 0.01).round() as u64;
        assert!(
            !(i == 1 && k.is_multiple_of(5)),
            "a dropped-out body was reported"
        );
        assert!(agrees(up, i, k, b.position_m, b.q_xyzw, 1e-9), "{r:?}");
    }
}

#[test]
fn the_stations_input_reads_the_simulators_server_over_tcp_and_udp() {
    for udp in [false, true] {
        let up = UpAxis::Y;
        let mut server = VrpnServer::bind("127.0.0.1:0".parse().unwrap(), served(up)).unwrap();
        let cfg = VrpnConfig {
            server: server.local_addr(),
            udp,
            reconnect_s: 0.2,
        };
        let names: Vec<String> = NAMES.iter().map(|s| s.to_string()).collect();
        let mut input = VrpnInput::new(&cfg, &names);
        let (mut out, mut log) = (Vec::new(), Vec::new());
        let mut k = 0;
        for step in 0..5000u32 {
            let t = step as f64 * 0.001;
            server.poll(t);
            input.poll(t, &mut out, &mut log);
            if input.counters().connected
                && server.sessions() == 1
                && step.is_multiple_of(5)
                && k < 60
            {
                k += 1;
                server.publish(&capture(k), t);
            }
            // 60 captures of 3 bodies, 12 dropouts.
            if out.len() == 60 * 3 - 12 {
                break;
            }
            std::thread::sleep(Duration::from_micros(300));
        }
        assert_eq!(
            out.len(),
            60 * 3 - 12,
            "udp {udp}: {:?} {log:?}",
            input.counters()
        );
        check_reports(up, &out);
        assert_eq!(input.udp_open(), udp);
        assert_eq!(
            server.udp_clients(),
            usize::from(udp),
            "poses not on the UDP channel"
        );
        assert!(input.counters().rejected.is_empty());
        assert_eq!(server.counters().clients, 1);
    }
}

#[test]
fn the_stations_input_reconnects_when_the_server_comes_back() {
    let up = UpAxis::Z;
    let server = VrpnServer::bind("127.0.0.1:0".parse().unwrap(), served(up)).unwrap();
    let addr = server.local_addr();
    let cfg = VrpnConfig {
        server: addr,
        udp: false,
        reconnect_s: 0.05,
    };
    let names: Vec<String> = NAMES.iter().map(|s| s.to_string()).collect();
    let mut input = VrpnInput::new(&cfg, &names);
    let (mut out, mut log) = (Vec::new(), Vec::new());
    let mut server = Some(server);
    let mut t = 0.0;
    let mut restarted = false;
    for _ in 0..5000 {
        t += 0.001;
        if let Some(s) = server.as_mut() {
            s.poll(t);
            if s.sessions() == 1 {
                s.publish(&capture(3), t);
            }
        }
        input.poll(t, &mut out, &mut log);
        if !restarted && !out.is_empty() {
            // The server goes away: the input notices, then finds it again.
            server = None;
            restarted = true;
        } else if restarted && server.is_none() && !input.counters().connected {
            server = Some(VrpnServer::bind(addr, served(up)).unwrap());
        }
        if input.counters().connects == 2 && out.len() >= 2 {
            break;
        }
        std::thread::sleep(Duration::from_micros(300));
    }
    assert_eq!(input.counters().connects, 2, "{log:?}");
    assert!(
        log.iter()
            .any(|l| matches!(l, skyhook_core::mocap::InputLog::Disconnected { .. }))
    );
    check_reports(up, &out);
}

#[test]
fn a_udp_connection_request_is_called_back_over_tcp() {
    let up = UpAxis::Z;
    let mut server = VrpnServer::bind("127.0.0.1:0".parse().unwrap(), served(up)).unwrap();
    // The client side of vrpn_udp_request_lob_packet: listen, lob "host port".
    let listener = TcpListener::bind("127.0.0.1:0").unwrap();
    listener.set_nonblocking(true).unwrap();
    let lob = UdpSocket::bind("127.0.0.1:0").unwrap();
    let request = codec::encode_udp_request("127.0.0.1", listener.local_addr().unwrap().port());
    lob.send_to(&request, server.local_addr()).unwrap();
    let mut tcp = None;
    for _ in 0..1000 {
        server.poll(0.0);
        if let Ok((s, _)) = listener.accept() {
            tcp = Some(s);
            break;
        }
        std::thread::sleep(Duration::from_millis(1));
    }
    let mut tcp = tcp.expect("the server did not call back");
    tcp.set_nonblocking(true).unwrap();
    let names = vec!["payload".to_string()];
    let mut client = VrpnClient::new(&names, None);
    let mut tx = Vec::new();
    client.start(&mut tx);
    tcp.write_all(&tx).unwrap();
    let (mut events, mut buf) = (Vec::new(), [0u8; 4096]);
    let mut reports = Vec::new();
    for step in 0..2000u32 {
        server.poll(0.0);
        if server.sessions() == 1 && step.is_multiple_of(10) {
            server.publish(&capture(7), 0.0);
        }
        if let Ok(n) = tcp.read(&mut buf) {
            tx.clear();
            client
                .on_tcp(&buf[..n], VrpnTime::default(), &mut tx, &mut events)
                .unwrap();
            tcp.write_all(&tx).unwrap();
        }
        reports.extend(events.drain(..).filter_map(|e| match e {
            skyhook_core::mocap::vrpn::ClientEvent::Capture(c) => Some(c),
            _ => None,
        }));
        if !reports.is_empty() {
            break;
        }
        std::thread::sleep(Duration::from_millis(1));
    }
    assert!(!reports.is_empty(), "no pose over the callback connection");
    check_reports(up, &reports);
    assert_eq!(server.callbacks(), 1);
}

/// The reported lines of the Python peer: (name, position, q [x, y, z, w]).
fn parse_line(line: &str) -> Option<(String, [f64; 3], [f64; 4])> {
    let mut it = line.split_whitespace();
    if it.next()? != "body" {
        return None;
    }
    let name = it.next()?.to_string();
    let v: Vec<f64> = it.map(|s| s.parse().ok()).collect::<Option<_>>()?;
    let [px, py, pz, qw, qx, qy, qz] = v.as_slice().try_into().ok()?;
    Some((name, [px, py, pz], [qx, qy, qz, qw]))
}

fn skip_or_fail(why: &str) {
    if std::env::var("CI").as_deref() == Ok("true") {
        panic!("CI=true and the VRPN peer is missing: {why}");
    }
    println!("skipping: {why} (pip install motioncapture==1.1 numpy)");
}

#[test]
fn libmotioncapture_reads_every_pose_the_simulator_publishes() {
    let up = UpAxis::Y;
    let mut server = VrpnServer::bind("127.0.0.1:0".parse().unwrap(), served(up)).unwrap();
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/vrpn_motioncapture.py");
    let child = Command::new("python3")
        .arg(&script)
        .arg(server.local_addr().port().to_string())
        .args(["20", "20"])
        .args(NAMES)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn();
    let Ok(mut child) = child else {
        return skip_or_fail("python3 is not installed");
    };
    let stdout = child.stdout.take().unwrap();
    let (lines_tx, lines) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        for line in BufReader::new(stdout).lines().map_while(Result::ok) {
            if lines_tx.send(line).is_err() {
                break;
            }
        }
    });
    let start = Instant::now();
    let mut printed = Vec::new();
    let mut k = 0u64;
    let mut next_publish = Instant::now();
    let mut udp_clients = 0;
    let status = loop {
        server.poll(start.elapsed().as_secs_f64());
        udp_clients = udp_clients.max(server.udp_clients());
        if server.sessions() > 0 && Instant::now() >= next_publish {
            k += 1;
            server.publish(&capture(k), start.elapsed().as_secs_f64());
            next_publish += Duration::from_millis(15);
        }
        printed.extend(lines.try_iter());
        if let Some(s) = child.try_wait().unwrap() {
            break s;
        }
        assert!(start.elapsed() < Duration::from_secs(40), "the peer hung");
        std::thread::sleep(Duration::from_millis(1));
    };
    std::thread::sleep(Duration::from_millis(50));
    printed.extend(lines.try_iter());
    let mut stderr = String::new();
    child
        .stderr
        .take()
        .unwrap()
        .read_to_string(&mut stderr)
        .unwrap();
    if status.code() == Some(77) {
        return skip_or_fail(&printed.join("; "));
    }
    assert!(status.success(), "the peer failed: {printed:?}\n{stderr}");
    let published = k;
    let mut matched = [0usize; 3];
    for (name, p, q) in printed.iter().filter_map(|l| parse_line(l)) {
        let i = NAMES
            .iter()
            .position(|n| *n == name)
            .unwrap_or_else(|| panic!("unknown body {name}"));
        // The capture is named by the position (distinct per capture); its attitude must match
        // too. libmotioncapture hands positions and quaternions on as f32.
        let k = (1..=published)
            .find(|&k| agrees(up, i, k, p, q, 1e-6))
            .unwrap_or_else(|| panic!("{name} {p:?} {q:?} matches no published capture of it"));
        assert!(
            !(i == 1 && k.is_multiple_of(5)),
            "{name}: reported in its dropout (capture {k})"
        );
        matched[i] += 1;
    }
    assert!(
        matched.iter().all(|&m| m >= 20),
        "matched {matched:?} of {published} captures: {printed:?}\n{stderr}"
    );
    // The VRPN library's default path: the UDP connection request, the TCP callback, and the
    // poses on the UDP channel it offered.
    assert_eq!(
        server.callbacks(),
        1,
        "not connected through the UDP request"
    );
    assert_eq!(udp_clients, 1, "the library offered no UDP channel");
    println!("libmotioncapture: {matched:?} poses matched, {published} captures published");
}
