//! The client's transitions, one test each.

use super::*;
use crate::mocap::natnet::codec::{
    ConnectionInfo, FrameOut, FrameRigidBody, FrameTiming, RigidBodyDescription, TRACKING_VALID,
};
use std::net::Ipv4Addr;

fn config(transport: NatNetTransport) -> NatNetConfig {
    NatNetConfig {
        transport,
        keepalive_s: 1.0,
        modeldef_retry_s: 0.5,
        ..NatNetConfig::default()
    }
}

fn server_info(version: NatNetVersion, clock: Option<u64>) -> Vec<u8> {
    let info = ServerInfo {
        app_name: "Motive".into(),
        app_version: [3, 1, 0, 0],
        natnet_version: version,
        clock_frequency_hz: clock,
        connection: clock.map(|_| ConnectionInfo {
            data_port: 1511,
            multicast: true,
            multicast_group: Ipv4Addr::new(239, 255, 42, 99),
        }),
    };
    let mut out = Vec::new();
    codec::encode_server_info(&info, &mut out).unwrap();
    out
}

fn model_def(version: NatNetVersion, ids: &[(i32, &str)]) -> Vec<u8> {
    let d: Vec<_> = ids
        .iter()
        .map(|&(id, name)| RigidBodyDescription {
            name: name.into(),
            id,
            parent_id: -1,
            offset_m: [0.0; 3],
            markers: vec![],
        })
        .collect();
    let mut out = Vec::new();
    codec::encode_model_def(&d, version, &mut out).unwrap();
    out
}

fn frame(version: NatNetVersion, number: i32, ids: &[(i32, bool)]) -> Vec<u8> {
    let f = FrameOut {
        frame_number: number,
        rigid_bodies: ids
            .iter()
            .map(|&(id, tracked)| FrameRigidBody {
                id,
                position_m: [id as f32, 0.5, -0.25],
                q_xyzw: [0.0, 0.0, 0.0, 1.0],
                mean_error_m: 0.0,
                params: if tracked { TRACKING_VALID } else { 0 },
            })
            .collect(),
        timing: FrameTiming {
            timestamp_s: 99.0,
            mid_exposure_ticks: 25_000_000,
            ..FrameTiming::default()
        },
        ..FrameOut::default()
    };
    let mut out = Vec::new();
    codec::encode_frame(&f, version, &mut out).unwrap();
    out
}

fn due(c: &mut NatNetClient, now_s: f64) -> Vec<Request> {
    let mut r = Vec::new();
    c.poll(now_s, &mut r);
    r
}

#[test]
fn connects_at_once_and_retries_until_serverinfo_answers() {
    let mut c = NatNetClient::new(&config(NatNetTransport::Multicast));
    assert_eq!(due(&mut c, 0.0), vec![Request::Connect]);
    assert_eq!(due(&mut c, 0.5), vec![]);
    assert_eq!(due(&mut c, 1.0), vec![Request::Connect]);
    let e = c
        .on_datagram(&server_info(NatNetVersion::V4_1, Some(1000)), 1.2)
        .unwrap();
    assert!(matches!(e, ClientEvent::Connected(ref i) if i.natnet_version == NatNetVersion::V4_1));
    // Connected: MODELDEF asked at once, no more NAT_CONNECT, no keep-alive in multicast.
    assert_eq!(due(&mut c, 1.2), vec![Request::RequestModelDef]);
    assert_eq!(due(&mut c, 2.3), vec![Request::RequestModelDef]);
}

#[test]
fn modeldef_is_retried_until_it_answers_then_names_the_bodies() {
    let v = NatNetVersion::V4_0;
    let mut c = NatNetClient::new(&config(NatNetTransport::Multicast));
    due(&mut c, 0.0);
    c.on_datagram(&server_info(v, Some(10_000_000)), 0.0)
        .unwrap();
    assert_eq!(due(&mut c, 0.0), vec![Request::RequestModelDef]);
    assert_eq!(due(&mut c, 0.4), vec![]);
    assert_eq!(due(&mut c, 0.5), vec![Request::RequestModelDef]);
    let e = c
        .on_datagram(&model_def(v, &[(1, "robot1"), (2, "payload")]), 0.6)
        .unwrap();
    assert_eq!(e, ClientEvent::ModelDef { bodies: 2 });
    assert_eq!(due(&mut c, 2.0), vec![]);
    let ClientEvent::Capture(cap) = c
        .on_datagram(&frame(v, 5, &[(1, true), (2, false)]), 2.0)
        .unwrap()
    else {
        panic!()
    };
    assert_eq!(cap.frame, 5);
    assert_eq!(cap.bodies[0].name, "robot1");
    assert_eq!(cap.bodies[0].position_m, [1.0, 0.5, -0.25]);
    assert!(cap.bodies[0].tracked);
    assert_eq!(cap.bodies[1].name, "payload");
    assert!(!cap.bodies[1].tracked);
    // Mid-exposure ticks over the clock frequency, not the frame timestamp.
    assert!((cap.capture_s - 2.5).abs() < 1e-12);
}

#[test]
fn a_frame_naming_an_unknown_id_asks_for_modeldef_again() {
    let v = NatNetVersion::V4_1;
    let mut c = NatNetClient::new(&config(NatNetTransport::Multicast));
    c.on_datagram(&server_info(v, Some(1)), 0.0).unwrap();
    c.on_datagram(&model_def(v, &[(1, "robot1")]), 0.0).unwrap();
    assert_eq!(due(&mut c, 1.0), vec![]);
    let ClientEvent::Capture(cap) = c
        .on_datagram(&frame(v, 1, &[(1, true), (3, true)]), 1.0)
        .unwrap()
    else {
        panic!()
    };
    assert_eq!(cap.bodies[1].name, "");
    assert_eq!(due(&mut c, 1.0), vec![Request::RequestModelDef]);
    c.on_datagram(&model_def(v, &[(1, "robot1"), (3, "robot3")]), 1.1)
        .unwrap();
    assert_eq!(c.name_of(3), Some("robot3"));
    assert_eq!(due(&mut c, 5.0), vec![]);
}

#[test]
fn unicast_sends_keepalives_every_period() {
    let mut c = NatNetClient::new(&config(NatNetTransport::Unicast));
    due(&mut c, 0.0);
    c.on_datagram(&server_info(NatNetVersion::V3_1, Some(1)), 0.0)
        .unwrap();
    c.on_datagram(&model_def(NatNetVersion::V3_1, &[]), 0.0)
        .unwrap();
    assert_eq!(due(&mut c, 0.5), vec![]);
    assert_eq!(due(&mut c, 1.0), vec![Request::KeepAlive]);
    c.on_datagram(&frame(NatNetVersion::V3_1, 1, &[]), 1.5)
        .unwrap();
    assert_eq!(due(&mut c, 1.5), vec![]);
    assert_eq!(due(&mut c, 2.0), vec![Request::KeepAlive]);
}

#[test]
fn silence_loses_the_server_and_connects_again() {
    let mut c = NatNetClient::new(&config(NatNetTransport::Multicast));
    c.on_datagram(&server_info(NatNetVersion::V4_1, Some(1)), 0.0)
        .unwrap();
    c.on_datagram(&model_def(NatNetVersion::V4_1, &[]), 0.0)
        .unwrap();
    let mut r = Vec::new();
    assert_eq!(c.poll(4.9, &mut r), None);
    let lost = c.poll(5.1, &mut r);
    assert!(matches!(lost, Some(ClientEvent::Lost { .. })), "{lost:?}");
    assert_eq!(r, vec![Request::Connect]);
    assert!(c.server().is_none());
}

#[test]
fn frames_before_serverinfo_are_ignored_and_bad_ones_change_nothing() {
    let v = NatNetVersion::V4_1;
    let mut c = NatNetClient::new(&config(NatNetTransport::Multicast));
    assert_eq!(
        c.on_datagram(&frame(v, 1, &[(1, true)]), 0.0),
        Ok(ClientEvent::Ignored)
    );
    c.on_datagram(&server_info(v, None), 0.0).unwrap();
    let good = frame(v, 1, &[(1, true)]);
    assert_eq!(
        c.on_datagram(&good[..good.len() - 6], 0.0)
            .unwrap_err()
            .kind(),
        "truncated"
    );
    // Without a clock frequency the frame's timestamp is the capture time.
    let ClientEvent::Capture(cap) = c.on_datagram(&good, 0.0).unwrap() else {
        panic!()
    };
    assert_eq!(cap.capture_s, 99.0);
}

#[test]
fn a_server_of_an_undecoded_version_is_refused_at_its_first_frame() {
    let mut c = NatNetClient::new(&config(NatNetTransport::Multicast));
    c.on_datagram(&server_info(NatNetVersion([2, 9, 0, 0]), None), 0.0)
        .unwrap();
    let f = frame(NatNetVersion::V3_0, 1, &[]);
    assert_eq!(c.on_datagram(&f, 0.0).unwrap_err().kind(), "bad_version");
}
