//! The real binary over real UDP on loopback: it binds one socket per vehicle, sends heartbeats
//! and motion capture to the configured addresses, answers commands to the configured
//! ground-station address (not to whoever sent them), prints status lines, and stops cleanly
//! with its closing report on Ctrl-C or SIGTERM.

use skyhook_core::link::common::{self, MavCmd, MavResult};
use skyhook_core::link::{Decoder, Encoder, MavMessage};
use std::io::{BufRead, BufReader};
use std::net::{SocketAddr, UdpSocket};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

mod udp;
use udp::{UdpLab, listener};

#[test]
fn the_binary_flies_three_vehicles_over_udp() {
    let lab = UdpLab::new("test");
    let (gs, mocap) = (&lab.gs, &lab.mocap);
    let child = lab
        .firmware_sim()
        .args(["--duration", "4", "--seed", "3"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();

    let mut decoders: Vec<Decoder> = (0..3).map(|_| Decoder::new()).collect();
    let mut mocap_dec = Decoder::new();
    let mut heartbeats = [0usize; 3];
    let mut odometry = 0usize;
    let mut version_acked = false;
    let mut version_seen = false;
    let mut buf = [0u8; 2048];
    // Send the command from a socket that is not the configured ground station: the reply
    // must still go to the configured address.
    let stranger = listener();
    let mut enc = Encoder::new(255, 190);
    let request = enc.encode(&MavMessage::COMMAND_LONG(common::COMMAND_LONG_DATA {
        param1: 148.0,
        command: MavCmd::MAV_CMD_REQUEST_MESSAGE,
        target_system: 1,
        target_component: 1,
        ..Default::default()
    }));
    let vehicle0 = lab.vehicle(0);
    let start = Instant::now();
    let mut next_request = Duration::from_millis(500);
    while start.elapsed() < Duration::from_millis(3000) {
        if start.elapsed() >= next_request && !version_acked {
            stranger.send_to(&request, vehicle0).unwrap();
            next_request += Duration::from_millis(300);
        }
        for (i, s) in gs.iter().enumerate() {
            while let Ok((n, _)) = s.recv_from(&mut buf) {
                for f in decoders[i].decode(&buf[..n]).frames {
                    assert_eq!(f.header.system_id, (i + 1) as u32);
                    match f.message {
                        MavMessage::HEARTBEAT(_) => heartbeats[i] += 1,
                        MavMessage::AUTOPILOT_VERSION(_) => version_seen = true,
                        MavMessage::COMMAND_ACK(a) => {
                            assert_eq!(a.command, MavCmd::MAV_CMD_REQUEST_MESSAGE);
                            assert_eq!(a.result, MavResult::MAV_RESULT_ACCEPTED);
                            version_acked = true;
                        }
                        _ => {}
                    }
                }
            }
        }
        while let Ok((n, _)) = mocap.recv_from(&mut buf) {
            for f in mocap_dec.decode(&buf[..n]).frames {
                assert_eq!(f.header.system_id, 250);
                if matches!(f.message, MavMessage::ODOMETRY(_)) {
                    odometry += 1;
                }
            }
        }
        let _ = stranger
            .recv_from(&mut buf)
            .map(|_| panic!("a reply went to the sender"));
        std::thread::sleep(Duration::from_millis(5));
    }
    let out = child.wait_with_output().unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    for (i, &n) in heartbeats.iter().enumerate() {
        assert!(n >= 2, "vehicle {i}: {n} heartbeats\n{stdout}");
    }
    assert!(odometry > 400, "{odometry} ODOMETRY frames");
    assert!(version_seen && version_acked);
    assert!(
        stdout.contains("1 ARMED HOLD") && stdout.contains("payload z="),
        "{stdout}"
    );
}

#[cfg(unix)]
#[test]
fn ctrl_c_and_sigterm_stop_the_run_cleanly_with_the_closing_report() {
    for signal in ["INT", "TERM"] {
        let lab = UdpLab::new(&format!("sig{signal}"));
        // No --duration: it runs until stopped.
        let mut child = lab
            .firmware_sim()
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn()
            .unwrap();
        let stdout = child.stdout.take().unwrap();
        let (tx, rx) = std::sync::mpsc::channel();
        let reader = std::thread::spawn(move || {
            for line in BufReader::new(stdout).lines().map_while(Result::ok) {
                if tx.send(line).is_err() {
                    break;
                }
            }
        });
        // The first status line: the real-time loop is running.
        let mut lines = Vec::new();
        while !lines.iter().any(|l: &String| l.starts_with("t=")) {
            match rx.recv_timeout(Duration::from_secs(60)) {
                Ok(line) => lines.push(line),
                Err(e) => {
                    let _ = child.kill();
                    panic!("no status line ({e}): {lines:?}");
                }
            }
        }
        let sent = Command::new("kill")
            .arg(format!("-{signal}"))
            .arg(child.id().to_string())
            .status()
            .unwrap();
        assert!(sent.success());
        // Without a handler the signal would kill it: no success, no report.
        let status = child.wait().unwrap();
        reader.join().unwrap();
        lines.extend(rx.try_iter());
        assert!(status.success(), "SIG{signal}: {status:?}\n{lines:#?}");
        assert!(
            lines
                .iter()
                .any(|l| l.starts_with("firmware-sim: stopped at t=")),
            "SIG{signal}: {lines:#?}"
        );
    }
}

#[test]
fn bad_arguments_are_clear_errors() {
    let run = |args: &[&str]| {
        let out = Command::new(env!("CARGO_BIN_EXE_firmware-sim"))
            .args(args)
            .output()
            .unwrap();
        assert!(!out.status.success());
        String::from_utf8_lossy(&out.stderr).to_string()
    };
    let e = run(&["--config", "/nonexistent/lab.toml"]);
    assert!(e.contains("--config"), "{e}");
    let e = run(&[
        "--config",
        "../config/default.toml",
        "--robots",
        "0,0,1;1,0",
    ]);
    assert!(e.contains("--robots"), "{e}");
    let e = run(&[
        "--config",
        "../config/default.toml",
        "--set",
        "physics.rate_hz=-5",
    ]);
    assert!(e.contains("physics.rate_hz"), "{e}");
    let e = run(&[
        "--config",
        "../config/default.toml",
        "--robots",
        "0,0,2;9,0,2;0,1,2",
    ]);
    assert!(e.contains("robots[1]"), "{e}");
}

/// A ground station over real UDP: one socket per vehicle (the addresses the lab file gives
/// the simulator to send to), sending to each vehicle's own port.
struct UdpGs {
    sockets: Vec<UdpSocket>,
    vehicles: Vec<SocketAddr>,
    decoders: Vec<Decoder>,
    enc: Encoder,
    buf: Vec<u8>,
}

impl UdpGs {
    fn send(&mut self, i: usize, msg: &MavMessage) {
        let bytes = self.enc.encode(msg);
        self.sockets[i].send_to(&bytes, self.vehicles[i]).unwrap();
    }

    /// Receives for `window`, calling `each(self)` every 20 ms; returns every frame's
    /// (vehicle index, message).
    fn pump(
        &mut self,
        window: Duration,
        mut each: impl FnMut(&mut UdpGs),
    ) -> Vec<(usize, MavMessage)> {
        let mut got = Vec::new();
        let start = Instant::now();
        let mut next = Duration::ZERO;
        while start.elapsed() < window {
            if start.elapsed() >= next {
                each(self);
                next += Duration::from_millis(20);
            }
            for i in 0..self.sockets.len() {
                while let Ok((n, _)) = self.sockets[i].recv_from(&mut self.buf) {
                    for f in self.decoders[i].decode(&self.buf[..n]).frames {
                        got.push((i, f.message));
                    }
                }
            }
            std::thread::sleep(Duration::from_millis(2));
        }
        got
    }
}

fn arm_result(got: &[(usize, MavMessage)], vehicle: usize) -> Option<MavResult> {
    got.iter().rev().find_map(|(i, m)| match m {
        MavMessage::COMMAND_ACK(a)
            if *i == vehicle && a.command == MavCmd::MAV_CMD_COMPONENT_ARM_DISARM =>
        {
            Some(a.result)
        }
        _ => None,
    })
}

#[test]
#[allow(deprecated)]
fn the_binary_starts_on_the_ground_and_arms_only_with_vision_and_an_origin() {
    use skyhook_core::link::common::{MavEstimatorType, MavLandedState};
    let mut lab = UdpLab::new("ground");
    let child = lab
        .firmware_sim()
        .args(["--scenario", "ground", "--duration", "6"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let robots =
        firmware_sim::Scenario::default_ground_robots(&skyhook_core::config::Config::default(), 3);
    let mut udp = UdpGs {
        vehicles: (0..3).map(|i| lab.vehicle(i)).collect(),
        sockets: std::mem::take(&mut lab.gs),
        decoders: (0..3).map(|_| Decoder::new()).collect(),
        enc: Encoder::new(255, 190),
        buf: vec![0u8; 4096],
    };
    let arm = MavMessage::COMMAND_LONG(common::COMMAND_LONG_DATA {
        param1: 1.0,
        command: MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
        target_system: 1,
        target_component: 1,
        ..Default::default()
    });
    // On the floor, disarmed: no position, ON_GROUND, and arming is refused.
    let got = udp.pump(Duration::from_millis(1500), |_| {});
    assert!(got.iter().any(|(i, m)| *i == 0
        && matches!(m, MavMessage::EXTENDED_SYS_STATE(s)
            if s.landed_state == MavLandedState::MAV_LANDED_STATE_ON_GROUND)));
    assert!(
        !got.iter()
            .any(|(_, m)| matches!(m, MavMessage::LOCAL_POSITION_NED(_)))
    );
    udp.send(0, &arm);
    let got = udp.pump(Duration::from_millis(300), |_| {});
    assert_eq!(
        arm_result(&got, 0),
        Some(MavResult::MAV_RESULT_TEMPORARILY_REJECTED)
    );
    // The origin and a second of 50 Hz VISION odometry, as the ground station will send it.
    let origin = MavMessage::SET_GPS_GLOBAL_ORIGIN(common::SET_GPS_GLOBAL_ORIGIN_DATA {
        latitude: 399_522_000,
        longitude: -751_915_000,
        altitude: 20_000,
        target_system: 1,
        time_usec: 0,
    });
    udp.send(0, &origin);
    let body =
        firmware_sim::physics::RigidBody::at_rest(robots[0], nalgebra::UnitQuaternion::identity());
    let vision = MavMessage::ODOMETRY(firmware_sim::mocap::odometry_data(
        0.0,
        &body,
        MavEstimatorType::MAV_ESTIMATOR_TYPE_VISION,
    ));
    let got = udp.pump(Duration::from_millis(1200), |g| g.send(0, &vision));
    assert!(
        got.iter()
            .any(|(i, m)| *i == 0 && matches!(m, MavMessage::LOCAL_POSITION_NED(_)))
    );
    udp.send(0, &arm);
    let got = udp.pump(Duration::from_millis(300), |g| g.send(0, &vision));
    assert_eq!(arm_result(&got, 0), Some(MavResult::MAV_RESULT_ACCEPTED));
    let out = child.wait_with_output().unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{stdout}");
    assert!(
        stdout.contains("Ground start") && stdout.contains("1 DISARMED HOLD"),
        "{stdout}"
    );
    assert!(stdout.contains("1 ARMED HOLD"), "{stdout}");
}
