//! The codec's round trips per version, its layouts against hand-built bytes, and bad input.

use super::*;

const VERSIONS: [NatNetVersion; 4] = [
    NatNetVersion::V3_0,
    NatNetVersion::V3_1,
    NatNetVersion::V4_0,
    NatNetVersion::V4_1,
];

fn body(id: i32, k: f32, tracked: bool) -> FrameRigidBody {
    FrameRigidBody {
        id,
        position_m: [0.1 * k, -0.2 * k, 1.5 + k],
        q_xyzw: [0.1, -0.2, 0.3 * k, 0.9],
        mean_error_m: 0.0004 * k,
        params: if tracked { TRACKING_VALID | 0x4 } else { 0x4 },
    }
}

fn marker(id: i32) -> LabeledMarker {
    LabeledMarker {
        id,
        position_m: [1.0, 2.0, 3.0],
        size_m: 0.014,
        params: 0x21,
        residual_m: 0.0002,
    }
}

/// A frame with something in every section (assets only for 4.1).
fn full_frame(version: NatNetVersion) -> FrameOut {
    FrameOut {
        frame_number: 4711,
        marker_sets: vec![
            ("robot1".into(), vec![[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]]),
            ("all".into(), vec![]),
        ],
        other_markers: vec![[0.5, 0.25, 0.125]],
        rigid_bodies: vec![body(1, 1.0, true), body(2, 2.0, false), body(7, 3.0, true)],
        skeletons: vec![(9, vec![body(0x0009_0001, 0.5, true)])],
        assets: if version == NatNetVersion::V4_1 {
            vec![(3, vec![body(4, 1.0, true)], vec![marker(5), marker(6)])]
        } else {
            vec![]
        },
        labeled_markers: vec![marker(0x0001_0002), marker(3)],
        force_plates: vec![(1, vec![vec![1.0, 2.0], vec![]])],
        devices: vec![(2, vec![vec![0.5]])],
        timing: FrameTiming {
            timecode: 0x0102_0304,
            timecode_subframe: 5,
            timestamp_s: 12.345_678,
            mid_exposure_ticks: 123_456_789,
            data_received_ticks: 123_466_789,
            transmit_ticks: 123_476_789,
            precision_s: if version == NatNetVersion::V4_1 {
                1_700_000_000
            } else {
                0
            },
            precision_fraction: if version == NatNetVersion::V4_1 {
                42
            } else {
                0
            },
        },
        params: 0x2,
    }
}

#[test]
fn frames_round_trip_in_every_version() {
    for v in VERSIONS {
        let f = full_frame(v);
        let mut bytes = Vec::new();
        encode_frame(&f, v, &mut bytes).unwrap();
        let (id, payload) = split_header(&bytes).unwrap();
        assert_eq!(id, NAT_FRAMEOFDATA);
        assert_eq!(
            usize::from(u16::from_le_bytes([bytes[2], bytes[3]])),
            payload.len()
        );
        let mut d = Frame::default();
        decode_frame(payload, v, &mut d).unwrap();
        assert_eq!(d.frame_number, 4711, "{v}");
        assert_eq!(d.rigid_bodies, f.rigid_bodies, "{v}");
        assert_eq!(d.timing, f.timing, "{v}");
        assert_eq!(d.params, 0x2);
        let want = SectionCounts {
            marker_sets: 2,
            other_markers: 1,
            skeletons: 1,
            assets: usize::from(v == NatNetVersion::V4_1),
            labeled_markers: 2,
            force_plates: 1,
            devices: 1,
        };
        assert_eq!(d.counts, want, "{v}");
        assert!(d.rigid_bodies[0].tracking_valid() && !d.rigid_bodies[1].tracking_valid());
    }
}

#[test]
fn a_frame_decoded_with_the_wrong_layout_is_refused_not_misread() {
    let mut bytes = Vec::new();
    encode_frame(
        &full_frame(NatNetVersion::V4_1),
        NatNetVersion::V4_1,
        &mut bytes,
    )
    .unwrap();
    let mut d = Frame::default();
    assert!(decode_frame(&bytes[4..], NatNetVersion::V4_0, &mut d).is_err());
    encode_frame(
        &full_frame(NatNetVersion::V4_0),
        NatNetVersion::V4_0,
        &mut bytes,
    )
    .unwrap();
    assert!(decode_frame(&bytes[4..], NatNetVersion::V4_1, &mut d).is_err());
}

/// The 4.1 layout byte by byte for a frame with one rigid body (natnet crate src/frame.rs
/// layout table; NatNetClient.py `__unpack_mocap_data`).
#[test]
fn a_4_1_frame_has_the_sdk_layout() {
    let f = FrameOut {
        frame_number: 3,
        rigid_bodies: vec![FrameRigidBody {
            id: 2,
            position_m: [1.0, 2.0, 3.0],
            q_xyzw: [0.0, 0.0, 0.0, 1.0],
            mean_error_m: 0.5,
            params: 1,
        }],
        timing: FrameTiming {
            timestamp_s: 2.0,
            mid_exposure_ticks: 7,
            ..FrameTiming::default()
        },
        ..FrameOut::default()
    };
    let mut bytes = Vec::new();
    encode_frame(&f, NatNetVersion::V4_1, &mut bytes).unwrap();
    let mut want: Vec<u8> = Vec::new();
    want.put_u16(7);
    want.put_u16(0);
    want.put_i32(3);
    for _ in 0..2 {
        want.put_i32(0); // marker sets, other markers: count, size
        want.put_i32(0);
    }
    want.put_i32(1);
    want.put_i32(38);
    want.put_i32(2);
    for x in [1.0f32, 2.0, 3.0, 0.0, 0.0, 0.0, 1.0, 0.5] {
        want.put_f32(x);
    }
    want.put_u16(1);
    for _ in 0..5 {
        want.put_i32(0); // skeletons, assets, labeled markers, force plates, devices
        want.put_i32(0);
    }
    want.put_u32(0);
    want.put_u32(0);
    want.put_f64(2.0);
    want.put_u64(7);
    want.put_u64(0);
    want.put_u64(0);
    want.put_u32(0);
    want.put_u32(0);
    want.put_u16(0);
    want.put_i32(0);
    let n = (want.len() - 4) as u16;
    want[2..4].copy_from_slice(&n.to_le_bytes());
    assert_eq!(bytes, want);
}

#[test]
fn server_info_round_trips_and_has_libmotioncaptures_offsets() {
    let info = ServerInfo {
        app_name: "Motive".into(),
        app_version: [3, 1, 2, 1],
        natnet_version: NatNetVersion::V4_1,
        clock_frequency_hz: Some(10_000_000),
        connection: Some(ConnectionInfo {
            data_port: 1511,
            multicast: true,
            multicast_group: Ipv4Addr::new(239, 255, 42, 99),
        }),
    };
    let mut bytes = Vec::new();
    encode_server_info(&info, &mut bytes).unwrap();
    // libmotioncapture src/optitrack.cpp sResponse: name at 4, versions at 260 and 264,
    // frequency at 268, data port at 276, multicast at 278, group at 279.
    assert_eq!(bytes.len(), 283);
    assert_eq!(&bytes[264..268], &[4, 1, 0, 0]);
    assert_eq!(
        u64::from_le_bytes(bytes[268..276].try_into().unwrap()),
        10_000_000
    );
    assert_eq!(u16::from_le_bytes([bytes[276], bytes[277]]), 1511);
    assert_eq!(bytes[278], 1);
    assert_eq!(&bytes[279..283], &[239, 255, 42, 99]);
    match decode_message(&bytes).unwrap() {
        Message::ServerInfo(d) => assert_eq!(d, info),
        other => panic!("{other:?}"),
    }
    // An old server stops after the versions.
    let short = ServerInfo {
        clock_frequency_hz: None,
        connection: None,
        natnet_version: NatNetVersion::V3_0,
        ..info
    };
    encode_server_info(&short, &mut bytes).unwrap();
    assert_eq!(decode_server_info(&bytes[4..]).unwrap(), short);
}

fn description(id: i32, markers: usize) -> RigidBodyDescription {
    RigidBodyDescription {
        name: format!("robot{id}"),
        id,
        parent_id: -1,
        offset_m: [0.0, 0.1, 0.2],
        markers: (0..markers)
            .map(|k| MarkerDescription {
                position_m: [k as f32, 0.0, 0.01],
                active_label: k as i32,
                name: format!("m{k}"),
            })
            .collect(),
    }
}

#[test]
fn model_defs_round_trip_in_every_version() {
    for v in VERSIONS {
        let bodies = vec![description(1, 3), description(2, 0), description(5, 1)];
        let mut bytes = Vec::new();
        encode_model_def(&bodies, v, &mut bytes).unwrap();
        let (id, payload) = split_header(&bytes).unwrap();
        assert_eq!(id, NAT_MODELDEF);
        let d = decode_model_def(payload, v).unwrap();
        let mut want = bodies.clone();
        if v.major() < 4 {
            // Marker names are 4.0+.
            want.iter_mut()
                .flat_map(|b| b.markers.iter_mut())
                .for_each(|m| m.name.clear());
        }
        assert_eq!(d.rigid_bodies, want, "{v}");
    }
}

/// A 4.1 MODELDEF with a camera (type 5) and a marker set before the rigid body: the first is
/// skipped by its size; before 4.1 an unknown type is refused.
#[test]
fn model_def_skips_other_datasets_by_size_in_4_1_only() {
    let mut p: Vec<u8> = Vec::new();
    p.put_i32(3);
    p.put_i32(5); // camera
    p.put_i32(6);
    p.extend_from_slice(b"cam\0\x01\x02");
    p.put_i32(0); // marker set
    let ms_at = p.len();
    p.put_i32(0);
    let ms_start = p.len();
    p.extend_from_slice(b"ms\0");
    p.put_i32(1);
    p.extend_from_slice(b"a\0");
    let n = (p.len() - ms_start) as i32;
    p[ms_at..ms_at + 4].copy_from_slice(&n.to_le_bytes());
    p.put_i32(1);
    let mut rb = Vec::new();
    put_rigid_body_description(&mut rb, &description(4, 2), Layout::V4_1).unwrap();
    p.put_i32(rb.len() as i32);
    p.extend_from_slice(&rb);
    let d = decode_model_def(&p, NatNetVersion::V4_1).unwrap();
    assert_eq!(d.rigid_bodies, vec![description(4, 2)]);
    assert_eq!(d.skipped, 2);

    let mut old: Vec<u8> = Vec::new();
    old.put_i32(1);
    old.put_i32(5);
    old.extend_from_slice(b"cam\0");
    assert_eq!(
        decode_model_def(&old, NatNetVersion::V4_0),
        Err(NatNetError::UnsupportedDataset { kind: 5 })
    );
}

#[test]
fn requests_and_replies_round_trip() {
    for id in [
        NAT_REQUEST_MODELDEF,
        NAT_KEEPALIVE,
        NAT_UNRECOGNIZED_REQUEST,
        NAT_CONNECT,
    ] {
        let bytes = empty_message(id);
        let m = decode_message(&bytes).unwrap();
        let want = match id {
            NAT_REQUEST_MODELDEF => Message::RequestModelDef,
            NAT_KEEPALIVE => Message::KeepAlive,
            NAT_UNRECOGNIZED_REQUEST => Message::Unrecognized,
            _ => Message::Connect(&[]),
        };
        assert_eq!(m, want);
    }
    assert_eq!(
        decode_message(&connect_request()).unwrap(),
        Message::Connect(b"Ping\0")
    );
}

#[test]
fn versions_parse_and_refuse() {
    assert_eq!("4.1".parse::<NatNetVersion>(), Ok(NatNetVersion::V4_1));
    assert_eq!("3.0.0.0".parse::<NatNetVersion>(), Ok(NatNetVersion::V3_0));
    assert!("2.9".parse::<NatNetVersion>().is_err());
    assert!("4.2".parse::<NatNetVersion>().is_err());
    assert!("four".parse::<NatNetVersion>().is_err());
    assert_eq!(
        NatNetVersion([2, 9, 0, 0]).layout().unwrap_err().kind(),
        "bad_version"
    );
}

// --- Bad input --------------------------------------------------------------------------------

fn encoded(v: NatNetVersion) -> Vec<u8> {
    let mut b = Vec::new();
    encode_frame(&full_frame(v), v, &mut b).unwrap();
    b
}

#[test]
fn every_truncation_of_a_frame_is_an_error() {
    for v in VERSIONS {
        let b = encoded(v);
        let mut d = Frame::default();
        for n in 4..b.len() {
            let e = decode_frame(&b[4..n], v, &mut d).unwrap_err();
            assert!(
                matches!(
                    e.kind(),
                    "truncated" | "count_overrun" | "bad_string" | "size_mismatch"
                ),
                "{v} at {n}: {e}"
            );
        }
        for n in 0..4 {
            assert_eq!(split_header(&b[..n]).unwrap_err().kind(), "truncated");
        }
    }
}

#[test]
fn a_count_overrunning_the_packet_is_refused() {
    for v in VERSIONS {
        let mut b = encoded(v);
        // The marker-set count, right after the frame number.
        b[8..12].copy_from_slice(&i32::MAX.to_le_bytes());
        let mut d = Frame::default();
        assert_eq!(
            decode_frame(&b[4..], v, &mut d).unwrap_err().kind(),
            "count_overrun",
            "{v}"
        );
        b[8..12].copy_from_slice(&(-1i32).to_le_bytes());
        assert_eq!(
            decode_frame(&b[4..], v, &mut d).unwrap_err().kind(),
            "count_overrun"
        );
    }
}

#[test]
fn unknown_messages_and_lying_headers_are_refused() {
    assert_eq!(
        decode_message(&empty_message(42)).unwrap_err(),
        NatNetError::UnknownMessage { id: 42 }
    );
    let mut b = encoded(NatNetVersion::V4_1);
    let n = b.len();
    b[2..4].copy_from_slice(&((n - 3) as u16).to_le_bytes());
    assert_eq!(split_header(&b).unwrap_err().kind(), "truncated");
    let mut d = Frame::default();
    let mut b = encoded(NatNetVersion::V4_0);
    let n = b.len();
    b[n - 4] = 1;
    assert_eq!(
        decode_frame(&b[4..], NatNetVersion::V4_0, &mut d)
            .unwrap_err()
            .kind(),
        "bad_end"
    );
    assert_eq!(
        decode_frame(&b[4..], NatNetVersion([5, 0, 0, 0]), &mut d)
            .unwrap_err()
            .kind(),
        "bad_version"
    );
}

#[test]
fn encoders_refuse_what_the_wire_cannot_carry() {
    let mut out = Vec::new();
    let mut f = full_frame(NatNetVersion::V4_1);
    assert_eq!(
        encode_frame(&f, NatNetVersion::V4_0, &mut out)
            .unwrap_err()
            .kind(),
        "unencodable"
    );
    f.marker_sets[0].0 = "a\0b".into();
    assert!(encode_frame(&f, NatNetVersion::V4_1, &mut out).is_err());
    f.marker_sets.clear();
    f.labeled_markers = vec![marker(1); 3000];
    assert_eq!(
        encode_frame(&f, NatNetVersion::V4_1, &mut out)
            .unwrap_err()
            .kind(),
        "too_large"
    );
}
