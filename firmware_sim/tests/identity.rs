//! The vehicles' MAVLink identity and link signing come from the lab configuration, as the
//! ground station's do: `network.vehicles[i]` names vehicle i's system and component id (and
//! its motion-capture component), `network.signing_key_file` signs every vehicle link.

mod common;

use common::Gs;
use firmware_sim::{Destination, Outbound, Scenario, Sim, SimConfig, SimError};
use skyhook_core::config::Config;
use skyhook_core::link::common::{self as mav, MavCmd, MavResult};
use skyhook_core::link::{Decoder, Encoder, MavMessage, SigningOptions};
use std::path::PathBuf;

const KEY_HEX: &str = "00112233445566778899aabbccddeeff00112233445566778899aabbccddeeff";

/// A file under a per-test temporary directory holding `text`.
fn temp_file(name: &str, text: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("firmware-sim-identity-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join(name);
    std::fs::write(&path, text).unwrap();
    path
}

fn hover(lab: &Config) -> Result<Sim, SimError> {
    let robots = Scenario::default_robots(lab, 3);
    Sim::new(lab, &SimConfig::default(), &Scenario::hover(robots))
}

fn key(flip: u8) -> [u8; 32] {
    let mut k = skyhook_core::link::parse_signing_key_hex(KEY_HEX).unwrap();
    k[0] ^= flip;
    k
}

/// The signing of vehicle link `link` as the ground station has it.
fn signing(key: [u8; 32], link: u8) -> SigningOptions {
    SigningOptions {
        key,
        link_id: link,
        sign_outgoing: true,
        allow_unsigned: false,
    }
}

fn arm_request(system: u8) -> MavMessage {
    MavMessage::COMMAND_LONG(mav::COMMAND_LONG_DATA {
        command: MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
        param1: 1.0,
        target_system: system,
        target_component: 1,
        ..Default::default()
    })
}

#[test]
fn heartbeats_commands_and_motion_capture_use_the_configured_ids() {
    let mut lab = Config::default();
    lab.network.vehicles[0].system_id = 7;
    lab.network.vehicles[1].component_id = 2;
    lab.validate().unwrap();
    let mut gs = Gs::new(hover(&lab).unwrap());
    assert_eq!(gs.sim.system_id(0), 7);
    gs.idle(1.5);
    let header_ids = |gs: &Gs, i: usize| {
        let mut ids: Vec<(u32, u8)> = gs
            .rx(i)
            .map(|r| (r.frame.header.system_id, r.frame.header.component_id))
            .collect();
        ids.dedup();
        ids
    };
    assert_eq!(header_ids(&gs, 0), vec![(7, 1)]);
    assert_eq!(header_ids(&gs, 1), vec![(2, 2)]);
    assert_eq!(header_ids(&gs, 2), vec![(3, 1)]);
    assert!(gs.last_heartbeat(0).is_some());
    // MAV_SYS_ID says so too.
    gs.send(
        0,
        &MavMessage::PARAM_REQUEST_READ(mav::PARAM_REQUEST_READ_DATA {
            param_index: -1,
            target_system: 7,
            target_component: 1,
            param_id: "MAV_SYS_ID".into(),
        }),
    );
    gs.idle(0.05);
    let sys_id = gs.sent(0, |m| match m {
        MavMessage::PARAM_VALUE(p) => Some(p.param_value.to_bits()),
        _ => None,
    });
    assert_eq!(sys_id, vec![7]);
    // Commands to system 7 are vehicle 0's; system 1 is not this vehicle: FAILED, as PX4.
    assert_eq!(
        gs.command_ack(0, MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, [1.0; 7]),
        Some(MavResult::MAV_RESULT_ACCEPTED)
    );
    gs.clear();
    gs.send(0, &arm_request(1));
    gs.idle(0.1);
    let acks = gs.acks(0);
    assert_eq!(acks.len(), 1);
    assert_eq!(acks[0].result, MavResult::MAV_RESULT_FAILED);
    // Motion capture: robot 0 is component 7 (its system id), the payload component 100.
    gs.clear();
    gs.idle(0.5);
    let odometry_of = |component: u8| {
        gs.log
            .iter()
            .filter(|r| r.from == Destination::Mocap && r.frame.header.component_id == component)
            .filter_map(|r| match &r.frame.message {
                MavMessage::ODOMETRY(o) => Some(o.clone()),
                _ => None,
            })
            .next_back()
    };
    let robot0 = odometry_of(7).expect("robot 0 tracked as component 7");
    let p = gs.sim.vehicle(0).body.position_m;
    // NED: x north = world y, y east = world x.
    assert!((f64::from(robot0.x) - p.y).abs() < 1e-3 && (f64::from(robot0.y) - p.x).abs() < 1e-3);
    assert!(odometry_of(1).is_none(), "no body is component 1 any more");
    for c in [2, 3, 100] {
        assert!(odometry_of(c).is_some(), "component {c}");
    }
}

#[test]
fn a_signing_key_file_signs_every_vehicle_link_and_unsigned_commands_are_ignored() {
    let mut lab = Config::default();
    let path = temp_file("signing.key", &format!("{KEY_HEX}\n"));
    lab.network.signing_key_file = Some(path.display().to_string());
    lab.validate().unwrap();
    let mut sim = hover(&lab).unwrap();
    let step = |sim: &mut Sim, seconds: f64| {
        sim.step(seconds);
        let mut out: Vec<Outbound> = Vec::new();
        sim.poll_outbound(&mut out);
        out
    };
    let out = step(&mut sim, 1.5);

    // Every frame on vehicle i's link verifies with the key on link i, and with no other key.
    let mut verify: Vec<Decoder> = (0..3)
        .map(|i| Decoder::with_signing(&signing(key(0), i)))
        .collect();
    let mut heartbeats = [0usize; 3];
    for o in &out {
        let Destination::Vehicle(i) = o.to else {
            continue;
        };
        let mut wrong_key = Decoder::with_signing(&signing(key(1), i as u8));
        assert!(wrong_key.decode(&o.bytes).frames.is_empty());
        let d = verify[i].decode(&o.bytes);
        assert!(d.errors.is_empty(), "vehicle {i}: {:?}", d.errors);
        assert_eq!(d.frames.len(), 1);
        assert!(d.frames[0].signed);
        if matches!(d.frames[0].message, MavMessage::HEARTBEAT(_)) {
            heartbeats[i] += 1;
        }
    }
    assert!(heartbeats.iter().all(|&n| n >= 1), "{heartbeats:?}");

    let acks = |out: &[Outbound], verify: &mut Decoder| {
        out.iter()
            .filter(|o| o.to == Destination::Vehicle(0))
            .flat_map(|o| verify.decode(&o.bytes).frames)
            .filter_map(|f| match f.message {
                MavMessage::COMMAND_ACK(a) => Some(a.result),
                _ => None,
            })
            .collect::<Vec<_>>()
    };
    // Unsigned, or signed with another key: ignored (no ACK), counted as rejected.
    let rejected_before = sim.decode_stats(0).rejected_signing;
    sim.handle_datagram(0, &Encoder::new(255, 190).encode(&arm_request(1)));
    let mut wrong = Encoder::new(255, 190).with_signing(&signing(key(1), 0));
    sim.handle_datagram(0, &wrong.encode(&arm_request(1)));
    let o = step(&mut sim, 0.05);
    assert!(acks(&o, &mut verify[0]).is_empty());
    assert_eq!(sim.decode_stats(0).rejected_signing, rejected_before + 2);
    // Signed with the key: ACKed.
    let mut station = Encoder::new(255, 190).with_signing(&signing(key(0), 0));
    sim.handle_datagram(0, &station.encode(&arm_request(1)));
    let o = step(&mut sim, 0.05);
    assert_eq!(
        acks(&o, &mut verify[0]),
        vec![MavResult::MAV_RESULT_ACCEPTED]
    );
}

#[test]
fn a_bad_signing_key_file_is_an_error_naming_the_field() {
    let mut lab = Config::default();
    for (name, text, reason) in [
        ("missing.key", None, "No such file"),
        ("short.key", Some("0011"), "64 hexadecimal digits"),
    ] {
        let path = match text {
            Some(t) => temp_file(name, t),
            None => std::env::temp_dir()
                .join("firmware-sim-no-such-dir")
                .join(name),
        };
        lab.network.signing_key_file = Some(path.display().to_string());
        let e = hover(&lab).unwrap_err();
        assert!(matches!(e, SimError::SigningKey(_)), "{e:?}");
        let text = e.to_string();
        assert!(
            text.contains("network.signing_key_file") && text.contains(reason),
            "{text}"
        );
    }
}
