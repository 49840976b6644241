//! firmware-sim's NatNet server against clients skyhook did not write (tests/natnet_peers.py):
//! PyPI `natnet` 0.3.0 (a pure-Python client after the SDK's NatNetClient.py), multicast and
//! unicast, and PyPI `motioncapture` 1.1 (libmotioncapture's optitrack backend, multicast
//! only, NatNet up to 4.0). The server runs in-process on free ports and publishes captures with
//! noise-like poses and dropouts, y up and z up; every body a peer decodes must match the pose
//! published (by frame number; for motioncapture, which reports none, one published frame must
//! match all its bodies) within 1e-6 m and 1e-6 rad after the axis convention, and untracked
//! bodies must arrive untracked. A missing Python package skips with a message, or fails with
//! `CI=true`.

use firmware_sim::mocap::Capture;
use firmware_sim::mocap_server::natnet::NatNetServer;
use firmware_sim::mocap_server::{CaptureServer, ServedBodies};
use firmware_sim::physics::RigidBody;
use nalgebra::{UnitQuaternion, Vector3};
use skyhook_core::config::{NatNetConfig, NatNetTransport};
use skyhook_core::mocap::natnet::NatNetVersion;
use skyhook_core::mocap::{UpAxis, world_from_mocap, world_from_mocap_rotation};
use std::io::{BufRead, BufReader};
use std::path::Path;
use std::process::{Command, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

mod udp;
use udp::free_port;

/// The script's exit status when its package is not importable.
const SKIP: i32 = 77;
const NAMES: [&str; 4] = ["robot1", "robot2", "robot3", "payload"];
const GROUP: &str = "239.255.42.99";
const TOL: f64 = 1e-6;

/// The published capture of frame `n`: noise-like poses, a body untracked now and then.
fn capture(n: u64) -> Capture {
    let bodies = (0..4u64)
        .map(|i| {
            if (n + 3 * i).is_multiple_of(7) {
                return None;
            }
            let k = (n * 4 + i) as f64;
            let noise = |a: f64| (k * a).sin() * 0.3;
            Some(RigidBody {
                position_m: Vector3::new(
                    0.5 * i as f64 + noise(0.731),
                    -0.4 + noise(1.37),
                    1.2 + noise(0.173),
                ),
                velocity_m_s: Vector3::zeros(),
                attitude: UnitQuaternion::from_euler_angles(
                    noise(0.91),
                    noise(1.13),
                    3.0 * noise(0.29),
                ),
                rates_body_rad_s: Vector3::zeros(),
            })
        })
        .collect();
    Capture {
        frame: n,
        capture_s: 0.01 * n as f64,
        bodies,
    }
}

/// One decoded body: position and `[x, y, z, w]` in the served frame.
#[derive(Debug, Clone, Copy)]
struct Decoded {
    tracked: bool,
    p: [f64; 3],
    q: [f64; 4],
}

/// Whether `d` is `want` after the axis convention (and, y up, Motive's axes by hand).
fn matches(up: UpAxis, d: &Decoded, want: &RigidBody) -> bool {
    let p = Vector3::from(d.p);
    let world = world_from_mocap(up, &p);
    let by_hand = match up {
        UpAxis::Z => p,
        UpAxis::Y => Vector3::new(p.x, -p.z, p.y),
    };
    let Some(r) = world_from_mocap_rotation(up, d.q) else {
        return false;
    };
    // 2 atan2(|v|, |w|) of the relative quaternion: exact near zero, where acos of the trace
    // is not (and can be NaN).
    let rel = UnitQuaternion::from_rotation_matrix(&r).inverse() * want.attitude;
    let angle = 2.0 * rel.imag().norm().atan2(rel.w.abs());
    (world - want.position_m).amax() < TOL
        && (by_hand - want.position_m).amax() < TOL
        && angle < TOL
}

fn floats(fields: &[&str]) -> Vec<f64> {
    fields.iter().map(|f| f.parse::<f64>().unwrap()).collect()
}

struct Run {
    version: NatNetVersion,
    transport: NatNetTransport,
    up: UpAxis,
}

/// Runs the peer script with `args` against a server of `run`; its stdout lines, or `None` when
/// it skipped.
fn drive(run: &Run, peer: &str, count: usize) -> Option<Vec<String>> {
    let data_port = free_port();
    let config = NatNetConfig {
        server: "127.0.0.1".parse().unwrap(),
        command_port: 0,
        data_port,
        transport: run.transport,
        multicast_group: GROUP.parse().unwrap(),
        ..NatNetConfig::default()
    };
    let bodies = ServedBodies {
        names: NAMES.iter().map(|s| s.to_string()).collect(),
        up_axis: run.up,
    };
    let mut server = NatNetServer::bind(&config, run.version, bodies).unwrap();
    let port = server.command_address().unwrap().port().to_string();
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/natnet_peers.py");
    let mut cmd = Command::new("python3");
    cmd.arg(&script).arg(peer).arg("127.0.0.1").arg(&port);
    let count_s = count.to_string();
    match peer {
        "natnet" => {
            let t = match run.transport {
                NatNetTransport::Multicast => "multicast",
                NatNetTransport::Unicast => "unicast",
            };
            cmd.args([&data_port.to_string(), GROUP, t, &count_s, "20"]);
        }
        _ => {
            cmd.args([GROUP, &count_s, "20"]);
        }
    }
    let mut child = match cmd.stdout(Stdio::piped()).stderr(Stdio::piped()).spawn() {
        Ok(c) => c,
        Err(e) => return skip_or_fail(&format!("python3 cannot run: {e}")),
    };
    let stdout = child.stdout.take().unwrap();
    let (tx, rx) = mpsc::channel();
    std::thread::spawn(move || {
        for line in BufReader::new(stdout).lines().map_while(Result::ok) {
            if tx.send(line).is_err() {
                return;
            }
        }
    });
    let start = Instant::now();
    let mut frame = 0;
    let mut next_publish_s = 0.0;
    let status = loop {
        let now_s = start.elapsed().as_secs_f64();
        server.poll(now_s);
        if now_s >= next_publish_s {
            frame += 1;
            server.publish(&capture(frame), now_s);
            next_publish_s = now_s + 0.01;
        }
        if let Some(status) = child.try_wait().unwrap() {
            break status;
        }
        if now_s > 30.0 {
            let _ = child.kill();
            panic!("{peer} did not finish in 30 s");
        }
        std::thread::sleep(Duration::from_millis(1));
    };
    let lines: Vec<String> = rx.iter().collect();
    let mut stderr = String::new();
    std::io::Read::read_to_string(&mut child.stderr.take().unwrap(), &mut stderr).unwrap();
    if status.code() == Some(SKIP) {
        return skip_or_fail(&lines.join("\n"));
    }
    assert!(
        status.success(),
        "{peer} failed ({status}); counters {:?}\n{}\n{stderr}",
        server.counters(),
        lines.join("\n")
    );
    Some(lines)
}

fn skip_or_fail(why: &str) -> Option<Vec<String>> {
    if std::env::var("CI").as_deref() == Ok("true") {
        panic!("CI=true and the peer is missing: {why}");
    }
    println!("skipping: {why}");
    None
}

fn check_natnet(run: Run) {
    let Some(lines) = drive(&run, "natnet", 60) else {
        return;
    };
    let mut frames = 0;
    let mut untracked = 0;
    for line in lines.iter().filter(|l| l.starts_with("frame ")) {
        let fields: Vec<&str> = line.split(' ').collect();
        let n: u64 = fields[1].parse().unwrap();
        let want = capture(n);
        assert_eq!(fields.len() - 2, 4, "{line}");
        for (i, body) in fields[2..].iter().enumerate() {
            let v = floats(&body.split(':').collect::<Vec<_>>());
            assert_eq!(v[0] as usize, i + 1, "{line}");
            let d = Decoded {
                tracked: v[1] == 1.0,
                p: [v[2], v[3], v[4]],
                q: [v[5], v[6], v[7], v[8]],
            };
            match &want.bodies[i] {
                Some(b) => assert!(
                    d.tracked && matches(run.up, &d, b),
                    "frame {n} body {i}: {d:?} vs {b:?}"
                ),
                None => {
                    assert!(!d.tracked, "frame {n} body {i} should be untracked");
                    untracked += 1;
                }
            }
        }
        frames += 1;
    }
    assert_eq!(frames, 60, "{lines:?}");
    assert!(untracked > 0);
    let server_line = lines.iter().find(|l| l.starts_with("server ")).unwrap();
    assert!(
        server_line.starts_with("server firmware-sim"),
        "{server_line}"
    );
    let [major, minor, ..] = run.version.0;
    assert!(
        server_line.contains(&format!("{major}.{minor}")),
        "{server_line}"
    );
}

fn check_motioncapture(run: Run) {
    let Some(lines) = drive(&run, "motioncapture", 40) else {
        return;
    };
    let mut checked = 0;
    for line in lines.iter().filter(|l| l.starts_with("bodies")) {
        let decoded: Vec<(String, Decoded)> = line
            .split(' ')
            .skip(1)
            .map(|b| {
                let parts: Vec<&str> = b.split(':').collect();
                let v = floats(&parts[1..]);
                let d = Decoded {
                    tracked: true,
                    p: [v[0], v[1], v[2]],
                    q: [v[3], v[4], v[5], v[6]],
                };
                (parts[0].to_string(), d)
            })
            .collect();
        // Some frame published so far carries exactly these bodies, tracked, at these poses.
        let found = (1..5000).map(capture).any(|c| {
            let tracked: Vec<usize> = (0..4).filter(|&i| c.bodies[i].is_some()).collect();
            tracked.len() == decoded.len()
                && decoded.iter().all(|(name, d)| {
                    NAMES.iter().position(|n| n == name).is_some_and(|i| {
                        c.bodies[i].as_ref().is_some_and(|b| matches(run.up, d, b))
                    })
                })
        });
        assert!(found, "no published frame matches {line}");
        checked += 1;
    }
    assert_eq!(checked, 40, "{lines:?}");
}

#[test]
fn pypi_natnet_decodes_multicast_4_1_y_up() {
    check_natnet(Run {
        version: NatNetVersion::V4_1,
        transport: NatNetTransport::Multicast,
        up: UpAxis::Y,
    });
}

#[test]
fn pypi_natnet_decodes_unicast_3_1_z_up() {
    check_natnet(Run {
        version: NatNetVersion::V3_1,
        transport: NatNetTransport::Unicast,
        up: UpAxis::Z,
    });
}

#[test]
fn pypi_natnet_decodes_unicast_4_0_y_up() {
    check_natnet(Run {
        version: NatNetVersion::V4_0,
        transport: NatNetTransport::Unicast,
        up: UpAxis::Y,
    });
}

#[test]
fn libmotioncapture_decodes_multicast_4_0_y_up() {
    check_motioncapture(Run {
        version: NatNetVersion::V4_0,
        transport: NatNetTransport::Multicast,
        up: UpAxis::Y,
    });
}

#[test]
fn libmotioncapture_decodes_multicast_4_0_z_up() {
    check_motioncapture(Run {
        version: NatNetVersion::V4_0,
        transport: NatNetTransport::Multicast,
        up: UpAxis::Z,
    });
}
