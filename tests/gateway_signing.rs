//! MAVLink 2 signing on the gateway's links: with `network.signing_key_file` set, every frame the
//! ground station sends is signed, and unsigned or badly signed frames from a vehicle are
//! rejected and counted. The simulator reads the same configuration, so the two fly together
//! over signed links.

#[path = "common/lockstep.rs"]
mod lockstep;

use firmware_sim::{Scenario, SimConfig};
use lockstep::Lockstep;
use skyhook::config::Config;
use skyhook::gateway::commands::{CommandOutcome, CommandRequest};
use skyhook::gateway::registry::LinkState;
use skyhook::gateway::station::GroundStation;
use skyhook::link::common::{
    HEARTBEAT_DATA, MavAutopilot, MavMessage, MavModeFlag, MavState, MavType,
};
use skyhook::link::px4::Px4Mode;
use skyhook::link::transport::{MemoryTransport, Transport};
use skyhook::link::{Decoder, Encoder, SigningOptions};
use std::sync::Arc;

const KEY_HEX: &str = "00112233445566778899aabbccddeeff00112233445566778899aabbccddeeff";

fn key(byte_flip: u8) -> [u8; 32] {
    let mut k = skyhook::link::parse_signing_key_hex(KEY_HEX).unwrap();
    k[0] ^= byte_flip;
    k
}

fn signing(key: [u8; 32]) -> SigningOptions {
    SigningOptions {
        key,
        link_id: 0,
        sign_outgoing: true,
        allow_unsigned: false,
    }
}

fn heartbeat() -> MavMessage {
    MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        custom_mode: 0,
        mavtype: MavType::MAV_TYPE_QUADROTOR,
        autopilot: MavAutopilot::MAV_AUTOPILOT_PX4,
        base_mode: MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
        system_status: MavState::MAV_STATE_STANDBY,
        mavlink_version: 3,
    })
}

/// The default lab with a signing key file in a temporary directory.
fn signed_lab() -> (Config, tempfile::TempDir) {
    let dir = tempfile::tempdir().unwrap();
    let key_file = dir.path().join("signing.key");
    std::fs::write(&key_file, format!("{KEY_HEX}\n")).unwrap();
    let mut config = Config::default();
    config.network.signing_key_file = Some(key_file.display().to_string());
    config.validate().unwrap();
    (config, dir)
}

fn station() -> (GroundStation, Vec<MemoryTransport>, tempfile::TempDir) {
    let (config, dir) = signed_lab();
    let (gs, wires, _mocap) = GroundStation::in_memory(Arc::new(config)).unwrap();
    (gs, wires, dir)
}

#[test]
fn unsigned_and_badly_signed_frames_are_rejected_and_counted() {
    let (mut gs, mut wires, _dir) = station();
    let mut t = 0.0;
    let mut poll = |gs: &mut GroundStation| {
        t += 0.01;
        gs.poll(t, 1_765_000_000_000_000 + (t * 1e6) as u64);
    };
    // Unsigned: rejected.
    let mut plain = Encoder::new(1, 1);
    wires[0].send(&plain.encode(&heartbeat())).unwrap();
    poll(&mut gs);
    assert_eq!(gs.vehicles()[0].link, LinkState::Waiting);
    assert_eq!(gs.link_counters(0).unwrap().rejected, 1);
    // Signed with another key: rejected.
    let mut wrong = Encoder::new(1, 1).with_signing(&signing(key(0xff)));
    wires[0].send(&wrong.encode(&heartbeat())).unwrap();
    poll(&mut gs);
    assert_eq!(gs.vehicles()[0].link, LinkState::Waiting);
    assert_eq!(gs.link_counters(0).unwrap().rejected, 2);
    // Signed with the link's key: accepted.
    let mut right = Encoder::new(1, 1).with_signing(&signing(key(0)));
    wires[0].send(&right.encode(&heartbeat())).unwrap();
    poll(&mut gs);
    assert_eq!(gs.vehicles()[0].link, LinkState::Connected);
    assert_eq!(gs.link_counters(0).unwrap().rejected, 2);
    assert_eq!(gs.link_counters(0).unwrap().received, 1);
}

#[test]
fn everything_the_station_sends_is_signed() {
    let (mut gs, mut wires, _dir) = station();
    gs.poll(0.0, 1_765_000_000_000_000);
    let mut buf = Vec::new();
    assert!(
        wires[1].try_recv(&mut buf).unwrap(),
        "a heartbeat to vehicle 2"
    );
    let mut verifying = Decoder::with_signing(&signing(key(0)));
    let good = verifying.decode(&buf);
    assert_eq!(good.frames.len(), 1, "{:?}", good.errors);
    assert!(good.frames[0].signed);
    let mut other_key = Decoder::with_signing(&signing(key(1)));
    let bad = other_key.decode(&buf);
    assert!(bad.frames.is_empty(), "verified with the wrong key");
}

#[test]
fn the_simulator_flies_with_the_station_over_signed_links_and_configured_ids() {
    let (mut lab, dir) = signed_lab();
    for (v, id) in lab.network.vehicles.iter_mut().zip([7, 8, 9]) {
        v.system_id = id;
    }
    lab.validate().unwrap();
    let robots = Scenario::default_robots(&lab, 3);
    let tlog = dir.path().join("tlog").display().to_string();
    let mut ls =
        Lockstep::new(lab, SimConfig::default(), robots, &tlog).expect("the lockstep loop starts");
    ls.connect(3.0).expect("the links come up");
    // Motion capture: every robot found under its system id's component.
    ls.run(0.5, |_| true);
    let t = ls.station.telemetry();
    for (i, p) in t.robots_m.iter().enumerate() {
        let p = p.unwrap_or_else(|| panic!("robot {i} not tracked"));
        let truth = ls.sim.vehicle(i).body.position_m;
        assert!(
            (nalgebra::Vector3::from(p) - truth).norm() < 1e-3,
            "robot {i}"
        );
    }
    // A command to system 8 is acknowledged over the signed link.
    ls.station
        .command(1, CommandRequest::set_mode(Px4Mode::Hold, 8, 1))
        .unwrap();
    let mut outcomes = Vec::new();
    ls.run(2.0, |l| {
        outcomes.extend(l.station.take_command_outcomes());
        outcomes.is_empty()
    });
    assert_eq!(outcomes.len(), 1);
    assert_eq!(outcomes[0].outcome, CommandOutcome::Accepted);
    for i in 0..3 {
        assert_eq!(ls.station.link_counters(i).unwrap().rejected, 0, "link {i}");
        assert_eq!(ls.sim.decode_stats(i).rejected_signing, 0, "vehicle {i}");
    }
}
