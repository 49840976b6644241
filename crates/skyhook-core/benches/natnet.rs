//! NatNet decoding speed: one 4-body NatNet 4.1 frame (rigid bodies only, as Motive streams a
//! lab of three robots and a payload) into a reused [`Frame`], and the same frame through the
//! client (names and the capture report). Target (issue 27): decode < 1 us.
//!
//! Run: `cargo bench -p skyhook-core --bench natnet`.

use criterion::{Criterion, criterion_group, criterion_main};
use skyhook_core::config::NatNetConfig;
use skyhook_core::mocap::natnet::NatNetClient;
use skyhook_core::mocap::natnet::codec::{
    self, Frame, FrameOut, FrameRigidBody, FrameTiming, NatNetVersion, RigidBodyDescription,
    ServerInfo,
};
use std::hint::black_box;

fn four_body_frame() -> Vec<u8> {
    let f = FrameOut {
        frame_number: 123_456,
        rigid_bodies: (1..=4)
            .map(|id| FrameRigidBody {
                id,
                position_m: [0.1 * id as f32, 1.2, -0.3],
                q_xyzw: [0.0, 0.1, 0.0, 0.995],
                mean_error_m: 0.0003,
                params: 1,
            })
            .collect(),
        timing: FrameTiming {
            timestamp_s: 1234.5,
            mid_exposure_ticks: 12_345_000_000,
            data_received_ticks: 12_345_010_000,
            transmit_ticks: 12_345_020_000,
            ..FrameTiming::default()
        },
        ..FrameOut::default()
    };
    let mut out = Vec::new();
    codec::encode_frame(&f, NatNetVersion::V4_1, &mut out).expect("encodes");
    out
}

fn connected_client() -> NatNetClient {
    let mut c = NatNetClient::new(&NatNetConfig::default());
    let mut b = Vec::new();
    let info = ServerInfo {
        app_name: "Motive".into(),
        app_version: [3, 1, 0, 0],
        natnet_version: NatNetVersion::V4_1,
        clock_frequency_hz: Some(10_000_000),
        connection: None,
    };
    codec::encode_server_info(&info, &mut b).expect("encodes");
    c.on_datagram(&b, 0.0).expect("serverinfo");
    let names: Vec<_> = ["robot1", "robot2", "robot3", "payload"]
        .iter()
        .enumerate()
        .map(|(i, n)| RigidBodyDescription {
            name: n.to_string(),
            id: i as i32 + 1,
            parent_id: -1,
            offset_m: [0.0; 3],
            markers: vec![],
        })
        .collect();
    codec::encode_model_def(&names, NatNetVersion::V4_1, &mut b).expect("encodes");
    c.on_datagram(&b, 0.0).expect("modeldef");
    c
}

fn bench(c: &mut Criterion) {
    let datagram = four_body_frame();
    let mut frame = Frame::default();
    c.bench_function("natnet_decode_4_1_frame_4_bodies", |b| {
        b.iter(|| {
            let (_, payload) = codec::split_header(black_box(&datagram)).expect("header");
            codec::decode_frame(payload, NatNetVersion::V4_1, &mut frame).expect("frame");
            black_box(frame.rigid_bodies.len())
        })
    });
    let mut client = connected_client();
    c.bench_function("natnet_client_4_1_frame_4_bodies_to_report", |b| {
        b.iter(|| {
            black_box(
                client
                    .on_datagram(black_box(&datagram), 0.0)
                    .expect("frame"),
            )
        })
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
