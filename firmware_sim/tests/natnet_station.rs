//! The station's NatNet input (`skyhook_core::mocap::natnet::NatNetInput`) reading the
//! simulator's NatNet server over UDP, multicast and unicast, both up axes: bodies named from
//! MODELDEF, poses back in the world frame, dropouts untracked, capture times from the
//! mid-exposure ticks; and bad datagrams on the data port counted by kind, logged once per
//! kind, dropped, while the input keeps decoding.

use firmware_sim::mocap::Capture;
use firmware_sim::mocap_server::natnet::NatNetServer;
use firmware_sim::mocap_server::{CaptureServer, ServedBodies};
use firmware_sim::physics::RigidBody;
use nalgebra::{UnitQuaternion, Vector3};
use skyhook_core::config::{NatNetConfig, NatNetTransport};
use skyhook_core::mocap::natnet::NatNetInput;
use skyhook_core::mocap::natnet::codec::{self, FrameOut, NatNetVersion};
use skyhook_core::mocap::{
    CaptureReport, InputLog, MocapInput, UpAxis, world_from_mocap, world_from_mocap_rotation,
};
use std::net::{Ipv4Addr, UdpSocket};
use std::time::{Duration, Instant};

mod udp;
use udp::free_port;

const NAMES: [&str; 3] = ["robot1", "robot2", "payload"];

fn capture(n: u64) -> Capture {
    let bodies = (0..3u64)
        .map(|i| {
            (n % 5 != i).then(|| RigidBody {
                position_m: Vector3::new(0.3 * i as f64, 0.01 * n as f64, 1.0 + 0.1 * i as f64),
                velocity_m_s: Vector3::zeros(),
                attitude: UnitQuaternion::from_euler_angles(0.1, -0.05 * i as f64, 0.02 * n as f64),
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

fn config(transport: NatNetTransport, command_port: u16, data_port: u16) -> NatNetConfig {
    NatNetConfig {
        server: "127.0.0.1".parse().unwrap(),
        command_port,
        data_port,
        transport,
        local_interface: Ipv4Addr::LOCALHOST,
        keepalive_s: 0.05,
        modeldef_retry_s: 0.05,
        ..NatNetConfig::default()
    }
}

struct Pair {
    data_port: u16,
    server: NatNetServer,
    input: NatNetInput,
    start: Instant,
    frame: u64,
    out: Vec<CaptureReport>,
    log: Vec<InputLog>,
}

impl Pair {
    fn new(transport: NatNetTransport, version: NatNetVersion, up: UpAxis) -> Pair {
        let data_port = free_port();
        let bodies = ServedBodies {
            names: NAMES.iter().map(|s| s.to_string()).collect(),
            up_axis: up,
        };
        let server = NatNetServer::bind(&config(transport, 0, data_port), version, bodies).unwrap();
        let port = server.command_address().unwrap().port();
        let input = NatNetInput::new(&config(transport, port, data_port)).unwrap();
        Pair {
            data_port,
            server,
            input,
            start: Instant::now(),
            frame: 0,
            out: Vec::new(),
            log: Vec::new(),
        }
    }

    /// Runs both ends, a frame every 5 ms, until `frames` more were published.
    fn run(&mut self, frames: u64) {
        let until = self.frame + frames;
        while self.frame < until && self.start.elapsed() < Duration::from_secs(10) {
            let now_s = self.start.elapsed().as_secs_f64();
            self.server.poll(now_s);
            self.frame += 1;
            self.server.publish(&capture(self.frame), now_s);
            std::thread::sleep(Duration::from_millis(5));
            self.input.poll(
                self.start.elapsed().as_secs_f64(),
                &mut self.out,
                &mut self.log,
            );
        }
    }
}

fn check_poses(out: &[CaptureReport], up: UpAxis) -> usize {
    let mut named = 0;
    for c in out
        .iter()
        .filter(|c| c.bodies.iter().all(|b| !b.name.is_empty()))
    {
        let want = capture(c.frame);
        assert!((c.capture_s - want.capture_s).abs() < 1e-6);
        for (i, b) in c.bodies.iter().enumerate() {
            assert_eq!(b.name, NAMES[i]);
            assert_eq!(b.id, i as i32 + 1);
            match &want.bodies[i] {
                None => assert!(!b.tracked),
                Some(w) => {
                    assert!(b.tracked);
                    let p = world_from_mocap(up, &Vector3::from(b.position_m));
                    assert!((p - w.position_m).amax() < 1e-6, "{p} {}", w.position_m);
                    let r = world_from_mocap_rotation(up, b.q_xyzw).unwrap();
                    let q = UnitQuaternion::from_rotation_matrix(&r).inverse() * w.attitude;
                    assert!(2.0 * q.imag().norm().atan2(q.w.abs()) < 1e-6);
                }
            }
        }
        named += 1;
    }
    named
}

#[test]
fn the_station_reads_the_simulator_in_multicast_and_unicast() {
    for (transport, version, up) in [
        (NatNetTransport::Multicast, NatNetVersion::V4_1, UpAxis::Y),
        (NatNetTransport::Unicast, NatNetVersion::V3_0, UpAxis::Z),
        (NatNetTransport::Unicast, NatNetVersion::V4_1, UpAxis::Y),
        (NatNetTransport::Multicast, NatNetVersion::V4_0, UpAxis::Z),
    ] {
        let mut pair = Pair::new(transport, version, up);
        pair.run(100);
        let named = check_poses(&pair.out, up);
        let c = pair.input.counters();
        assert!(
            named >= 80,
            "{transport:?} {version}: {named} named; {c:?} {:?}",
            pair.log
        );
        assert!(
            c.connected && c.connects == 1 && c.rejected.is_empty(),
            "{c:?}"
        );
        assert!(
            matches!(&pair.log[0], InputLog::Connected { server } if server.contains("firmware-sim"))
        );
        assert_eq!(pair.server.counters().clients, 1);
    }
}

#[test]
fn bad_datagrams_on_the_data_port_are_counted_by_kind_and_dropped() {
    let mut pair = Pair::new(NatNetTransport::Multicast, NatNetVersion::V4_1, UpAxis::Z);
    let data_port = pair.data_port;
    pair.run(20);
    let good_before = pair.out.len();
    let injector = UdpSocket::bind("127.0.0.1:0").unwrap();
    let s = socket2::SockRef::from(&injector);
    s.set_multicast_if_v4(&Ipv4Addr::LOCALHOST).unwrap();
    s.set_multicast_ttl_v4(0).unwrap();
    let group = ("239.255.42.99", data_port);
    let mut frame = Vec::new();
    codec::encode_frame(
        &FrameOut {
            frame_number: 1,
            ..FrameOut::default()
        },
        NatNetVersion::V4_1,
        &mut frame,
    )
    .unwrap();
    let truncated = frame[..frame.len() - 5].to_vec();
    let mut overrun = frame.clone();
    overrun[8..12].copy_from_slice(&i32::MAX.to_le_bytes());
    let unknown = codec::empty_message(55).to_vec();
    let mut v40 = Vec::new();
    codec::encode_frame(
        &FrameOut {
            frame_number: 1,
            rigid_bodies: vec![Default::default(); 2],
            ..FrameOut::default()
        },
        NatNetVersion::V4_0,
        &mut v40,
    )
    .unwrap();
    for _ in 0..3 {
        for d in [&truncated, &overrun, &unknown, &v40, &vec![1, 2]] {
            injector.send_to(d, group).unwrap();
        }
    }
    pair.run(20);
    let c = pair.input.counters().clone();
    assert_eq!(c.rejected.get("unknown_message"), Some(&3), "{c:?}");
    // The trimmed frame and the 2-byte datagram: truncated; the overrun count and the 4.0
    // frame read as 4.1 (its counts misread as 4.1 byte sizes): count_overrun.
    assert_eq!(c.rejected.get("count_overrun"), Some(&6), "{c:?}");
    assert_eq!(c.rejected.get("truncated"), Some(&6), "{c:?}");
    assert_eq!(c.rejected.len(), 3, "{c:?}");
    let rejected_logs = pair
        .log
        .iter()
        .filter(|l| matches!(l, InputLog::Rejected { .. }))
        .count();
    assert_eq!(rejected_logs, c.rejected.len(), "{:?}", pair.log);
    assert!(pair.out.len() >= good_before + 15, "decoding went on");
}

#[test]
fn the_server_answers_unknown_requests_and_counts_undecodable_ones() {
    let mut pair = Pair::new(NatNetTransport::Unicast, NatNetVersion::V4_1, UpAxis::Z);
    let at = pair.server.command_address().unwrap();
    let client = UdpSocket::bind("127.0.0.1:0").unwrap();
    client
        .set_read_timeout(Some(Duration::from_millis(50)))
        .unwrap();
    // NAT_REQUEST_FRAMEOFDATA (6) is not served, 999 is no request: NAT_UNRECOGNIZED_REQUEST
    // to each; a lone byte is no datagram at all: counted.
    client.send_to(&codec::empty_message(6), at).unwrap();
    client.send_to(&[9], at).unwrap();
    client.send_to(&codec::empty_message(999), at).unwrap();
    let mut buf = [0u8; 64];
    let start = Instant::now();
    let mut replies = 0;
    while replies < 2 && start.elapsed() < Duration::from_secs(5) {
        pair.server.poll(start.elapsed().as_secs_f64());
        if let Ok((n, _)) = client.recv_from(&mut buf) {
            assert_eq!(
                &buf[..n],
                &codec::empty_message(codec::NAT_UNRECOGNIZED_REQUEST)
            );
            replies += 1;
        }
    }
    assert_eq!(replies, 2, "{:?}", pair.server.counters());
    assert_eq!(pair.server.counters().bad_requests, 1);
    assert_eq!(pair.server.counters().clients, 0);
}

/// 360 frames of n + 1 = 3 bodies published at 360 Hz (paced by the clock, checked by frame
/// number only): every one decoded, none lost or rejected.
#[test]
fn three_hundred_sixty_hz_frames_arrive_without_loss() {
    let mut pair = Pair::new(NatNetTransport::Multicast, NatNetVersion::V4_1, UpAxis::Y);
    pair.run(30); // connected and named
    let first = pair.frame + 1;
    let start = Instant::now();
    for k in 0..360u64 {
        let due = Duration::from_secs_f64(k as f64 / 360.0);
        while start.elapsed() < due {
            std::thread::yield_now();
        }
        let now_s = pair.start.elapsed().as_secs_f64();
        pair.server.poll(now_s);
        pair.frame += 1;
        pair.server.publish(&capture(pair.frame), now_s);
        if k % 8 == 0 {
            pair.input.poll(now_s, &mut pair.out, &mut pair.log);
        }
    }
    let deadline = Instant::now() + Duration::from_secs(2);
    while !pair.out.iter().any(|c| c.frame == pair.frame) && Instant::now() < deadline {
        let now_s = pair.start.elapsed().as_secs_f64();
        pair.input.poll(now_s, &mut pair.out, &mut pair.log);
    }
    let got: std::collections::BTreeSet<u64> = pair
        .out
        .iter()
        .map(|c| c.frame)
        .filter(|&f| f >= first)
        .collect();
    assert_eq!(got.len(), 360, "lost {} frames", 360 - got.len());
    assert!(pair.input.counters().rejected.is_empty());
    let later: Vec<CaptureReport> = pair.out.into_iter().filter(|c| c.frame >= first).collect();
    assert_eq!(
        check_poses(&later, UpAxis::Y),
        360,
        "every one named and at its pose"
    );
}
