//! The station's NatNet half against the crates.io `natnet` crate (code skyhook did not write):
//! its `SyntheticServer` frames decode to what it planned, its parser reads what our encoder
//! writes, and a `NatNetInput` fed over UDP by a server made of the crate's datagrams reports
//! the planned poses under the MODELDEF names.

use natnet::{DataSet, ModelDef, PlannedBody, RigidBodyDef, SyntheticServer, Version};
use skyhook_core::config::{NatNetConfig, NatNetTransport};
use skyhook_core::mocap::natnet::NatNetInput;
use skyhook_core::mocap::natnet::codec::{self, Frame, FrameOut, FrameRigidBody, NatNetVersion};
use skyhook_core::mocap::{CaptureReport, InputLog, MocapInput};
use std::net::UdpSocket;
use std::time::{Duration, Instant};

const VERSIONS: [(u8, u8); 4] = [(3, 0), (3, 1), (4, 0), (4, 1)];
const CLOCK_HZ: u64 = 1_000_000;

/// Noise-like poses: no two coordinates alike, none round.
fn planned(frame: i32) -> Vec<PlannedBody> {
    (1..=4)
        .map(|id| {
            let k = (frame * 7 + id) as f32;
            if (frame + id) % 5 == 0 {
                return PlannedBody::dropout(id);
            }
            let (s, c) = (0.013 * k).sin_cos();
            PlannedBody::tracked(
                id,
                [0.1234 * k, 1.0 + 0.0071 * k, -0.377 + 0.003 * k],
                [0.0, s * 0.6, s * 0.8, c],
            )
        })
        .collect()
}

fn ours(v: (u8, u8)) -> NatNetVersion {
    NatNetVersion([v.0, v.1, 0, 0])
}

fn theirs(v: (u8, u8)) -> Version {
    Version::new(v.0, v.1, 0, 0)
}

#[test]
fn synthetic_server_frames_decode_to_the_plan() {
    for v in VERSIONS {
        let server = SyntheticServer::new(theirs(v), CLOCK_HZ);
        let mut frame = Frame::default();
        for n in 1..50 {
            let t_s = 0.01 * f64::from(n) + 0.000_123;
            let bytes = server.datagram(n, t_s, &planned(n)).unwrap();
            let (id, payload) = codec::split_header(&bytes).unwrap();
            assert_eq!(id, codec::NAT_FRAMEOFDATA);
            codec::decode_frame(payload, ours(v), &mut frame).unwrap();
            assert_eq!(frame.frame_number, n);
            assert_eq!(frame.timing.timestamp_s, t_s);
            assert_eq!(
                frame.timing.mid_exposure_ticks,
                (t_s * CLOCK_HZ as f64).round() as u64
            );
            for (got, want) in frame.rigid_bodies.iter().zip(planned(n)) {
                assert_eq!(got.id, want.id);
                assert_eq!(got.tracking_valid(), want.tracking_valid, "{v:?} frame {n}");
                assert_eq!(got.position_m, want.position);
                assert_eq!(got.q_xyzw, want.orientation);
            }
            assert_eq!(frame.rigid_bodies.len(), 4);
        }
    }
}

#[test]
fn the_crate_parses_what_our_encoder_writes() {
    for v in VERSIONS {
        let out = FrameOut {
            frame_number: 77,
            rigid_bodies: planned(3)
                .iter()
                .map(|b| FrameRigidBody {
                    id: b.id,
                    position_m: b.position,
                    q_xyzw: b.orientation,
                    mean_error_m: 0.001,
                    params: u16::from(b.tracking_valid),
                })
                .collect(),
            labeled_markers: vec![codec::LabeledMarker::default(); 3],
            ..FrameOut::default()
        };
        let mut bytes = Vec::new();
        codec::encode_frame(&out, ours(v), &mut bytes).unwrap();
        let parsed =
            natnet::FrameOfData::parse_with_policy(&bytes, theirs(v), natnet::ParsePolicy::Strict)
                .unwrap();
        assert_eq!(parsed.frame_number, 77);
        assert_eq!(parsed.labeled_markers.len(), 3);
        for (p, o) in parsed.rigid_bodies.iter().zip(&out.rigid_bodies) {
            assert_eq!(
                (p.id, p.position, p.orientation),
                (o.id, o.position_m, o.q_xyzw)
            );
            assert_eq!(p.params, o.params);
        }
        let descriptions = vec![codec::RigidBodyDescription {
            name: "payload".into(),
            id: 5,
            parent_id: -1,
            offset_m: [0.0; 3],
            markers: vec![],
        }];
        codec::encode_model_def(&descriptions, ours(v), &mut bytes).unwrap();
        let m = ModelDef::parse(&bytes, theirs(v)).unwrap();
        assert_eq!(m.resolve_rigid_body("payload"), Some(5), "{v:?}");
    }
}

fn crate_model_def(version: Version) -> Vec<u8> {
    let datasets = [(1, "robot1"), (2, "robot2"), (3, "robot3"), (4, "payload")]
        .iter()
        .map(|&(id, name)| {
            DataSet::RigidBody(RigidBodyDef {
                name: name.into(),
                id,
                parent_id: -1,
                offset: [0.0; 3],
                tail: 0i32.to_le_bytes().to_vec(), // no markers (3.0+ layout)
            })
        })
        .collect();
    ModelDef { datasets }.to_datagram(version).unwrap()
}

fn crate_server_info(version: Version) -> Vec<u8> {
    natnet::ServerInfo {
        application_name: "natnet-crate".into(),
        server_version: Version::new(3, 1, 0, 0),
        protocol_version: version,
        high_res_clock_frequency: CLOCK_HZ,
        connection: natnet::ConnectionInfo {
            data_port: 1511,
            multicast: false,
            multicast_group: [239, 255, 42, 99],
        },
    }
    .to_datagram()
    .unwrap()
}

/// Polls `input` until `done` says so or 5 s pass.
fn poll_until(
    input: &mut NatNetInput,
    start: Instant,
    out: &mut Vec<CaptureReport>,
    log: &mut Vec<InputLog>,
    mut also: impl FnMut(&mut Vec<CaptureReport>) -> bool,
) {
    while start.elapsed() < Duration::from_secs(5) {
        input.poll(start.elapsed().as_secs_f64(), out, log);
        if also(out) {
            return;
        }
        std::thread::sleep(Duration::from_millis(2));
    }
}

/// A unicast server made of the crate's datagrams: answers NAT_CONNECT and MODELDEF requests,
/// then sends 20 synthetic frames to the client's command socket.
#[test]
fn natnet_input_reports_the_synthetic_servers_poses_by_name() {
    for v in VERSIONS {
        let server = UdpSocket::bind("127.0.0.1:0").unwrap();
        server.set_nonblocking(true).unwrap();
        let config = NatNetConfig {
            server: server.local_addr().unwrap().ip(),
            command_port: server.local_addr().unwrap().port(),
            transport: NatNetTransport::Unicast,
            local_interface: "127.0.0.1".parse().unwrap(),
            keepalive_s: 0.05,
            modeldef_retry_s: 0.05,
            ..NatNetConfig::default()
        };
        let mut input = NatNetInput::new(&config).unwrap();
        let synthetic = SyntheticServer::new(theirs(v), CLOCK_HZ);
        let (mut out, mut log) = (Vec::new(), Vec::new());
        let start = Instant::now();
        let mut sent = 0;
        let mut buf = [0u8; 2048];
        let client_at = input.command_address().unwrap();
        poll_until(&mut input, start, &mut out, &mut log, |out| {
            while let Ok((n, from)) = server.recv_from(&mut buf) {
                let reply = match u16::from_le_bytes([buf[0], buf[1]]) {
                    0 => crate_server_info(theirs(v)),
                    4 => crate_model_def(theirs(v)),
                    _ => continue,
                };
                assert!(n >= 4);
                server.send_to(&reply, from).unwrap();
            }
            let named = out
                .last()
                .is_some_and(|c| c.bodies.iter().all(|b| !b.name.is_empty()));
            if (named || !out.is_empty() || sent == 0) && sent < 20 {
                sent += 1;
                let t_s = 0.25 + 0.01 * f64::from(sent);
                let d = synthetic.datagram(sent, t_s, &planned(sent)).unwrap();
                server.send_to(&d, client_at).unwrap();
            }
            out.iter().any(|c| c.frame == 20)
        });
        assert!(
            out.iter().any(|c| c.frame == 20),
            "{v:?}: {:?} {log:?}",
            input.counters()
        );
        let names = ["robot1", "robot2", "robot3", "payload"];
        let mut checked = 0;
        for c in out
            .iter()
            .filter(|c| c.bodies.iter().all(|b| !b.name.is_empty()))
        {
            let n = c.frame as i32;
            assert!((c.capture_s - (0.25 + 0.01 * f64::from(n))).abs() < 1e-6);
            for (b, p) in c.bodies.iter().zip(planned(n)) {
                assert_eq!(b.name, names[(p.id - 1) as usize]);
                assert_eq!(b.tracked, p.tracking_valid);
                assert_eq!(b.position_m, p.position.map(f64::from));
                assert_eq!(b.q_xyzw, p.orientation.map(f64::from));
            }
            checked += 1;
        }
        assert!(checked >= 10, "{v:?}: only {checked} named captures");
        assert!(input.counters().connected);
        assert!(
            input.counters().rejected.is_empty(),
            "{:?}",
            input.counters()
        );
    }
}
