//! Criterion bench of the VRPN decoder: one `vrpn_Tracker Pos_Quat` message framed and decoded
//! (header, payload), and the same through the client session (name lookup, the report).
//! Run: `cargo bench -p skyhook-core --bench vrpn`.

use criterion::{Criterion, criterion_group, criterion_main};
use skyhook_core::mocap::vrpn::codec::{self, Message, PosQuat, VrpnTime};
use skyhook_core::mocap::vrpn::fuzz::server_stream;
use skyhook_core::mocap::vrpn::{ClientEvent, VrpnClient};
use std::hint::black_box;

fn pos_quat_message() -> Vec<u8> {
    let pq = PosQuat {
        sensor: 0,
        position_m: [1.0, -0.5, 1.2],
        q_xyzw: [0.0, 0.0, 0.6, 0.8],
    };
    let payload = codec::encode_pos_quat(&pq);
    let mut out = Vec::new();
    let msg = Message {
        time: VrpnTime { sec: 12, usec: 345 },
        sender: 1,
        type_id: 0,
        payload: &payload,
    };
    codec::encode_message(&mut out, &msg, 0);
    out
}

fn bench(c: &mut Criterion) {
    let bytes = pos_quat_message();
    c.bench_function("vrpn decode Pos_Quat message", |b| {
        b.iter(|| {
            let (m, _) = codec::decode_message(black_box(&bytes)).unwrap().unwrap();
            black_box(codec::decode_pos_quat(m.payload).unwrap())
        })
    });
    let trackers = vec!["robot1".to_string(), "payload".to_string()];
    let mut client = VrpnClient::new(&trackers, None);
    let (mut tx, mut ev) = (Vec::new(), Vec::new());
    client
        .on_tcp(
            &server_stream(&trackers, 0),
            VrpnTime::default(),
            &mut tx,
            &mut ev,
        )
        .unwrap();
    c.bench_function("vrpn client Pos_Quat to CaptureReport", |b| {
        b.iter(|| {
            ev.clear();
            client.on_udp(black_box(&bytes), &mut ev).unwrap();
            assert!(matches!(ev[0], ClientEvent::Capture(_)));
        })
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
