//! Network bytes never panic the ground station: random datagrams, and well-framed messages of
//! every id the dialect knows with random payloads (valid checksums, arbitrary contents), on
//! every vehicle link and the motion-capture link, mid-mission.

#[path = "common/lockstep.rs"]
mod lockstep;

use lockstep::plan_example;
use proptest::prelude::*;
use skyhook::config::Config;
use skyhook::gateway::mission::MissionPhase;
use skyhook::gateway::station::GroundStation;
use skyhook::link::Encoder;
use skyhook::link::MavMessage;
use skyhook::link::transport::{MemoryTransport, Transport};
use skyhook::planning::Metric;
use std::sync::{Arc, OnceLock};

fn plan() -> Arc<skyhook::planning::Plan> {
    static PLAN: OnceLock<Arc<skyhook::planning::Plan>> = OnceLock::new();
    PLAN.get_or_init(|| plan_example(&Config::default(), "circle", Metric::Distance))
        .clone()
}

fn station() -> (GroundStation, Vec<MemoryTransport>, MemoryTransport) {
    let mut config = Config::default();
    config.mission.tlog_dir = std::env::temp_dir()
        .join(format!("skyhook-fuzz-{}", std::process::id()))
        .display()
        .to_string();
    let (mut gs, wires, mocap) = GroundStation::in_memory(Arc::new(config)).unwrap();
    // A mission in preflight, so that the executor sees whatever arrives.
    gs.start_mission("fuzz".into(), plan()).unwrap();
    (gs, wires, mocap)
}

/// What an independent decoder makes of the same datagrams on one link: (frames, errors).
fn reference_decode(datagrams: &[(usize, Vec<u8>)], link: usize) -> (u64, u64) {
    let mut decoder = skyhook::link::Decoder::new();
    let (mut frames, mut errors) = (Vec::new(), Vec::new());
    for (_, bytes) in datagrams.iter().filter(|(l, _)| *l == link) {
        decoder.decode_into(bytes, &mut frames, &mut errors);
    }
    (frames.len() as u64, errors.len() as u64)
}

fn fuzz_config(cases: u32) -> ProptestConfig {
    ProptestConfig {
        cases,
        rng_algorithm: proptest::test_runner::RngAlgorithm::ChaCha,
        rng_seed: proptest::test_runner::RngSeed::Fixed(15),
        failure_persistence: None,
        ..ProptestConfig::default()
    }
}

proptest! {
    #![proptest_config(fuzz_config(64))]

    /// Random bytes are counted as rejected candidates (exactly what a second decoder finds in
    /// them) and change nothing: no link comes up, no motion capture, the mission stays in
    /// preflight without sending a command.
    #[test]
    fn random_datagrams_are_ignored(datagrams in prop::collection::vec((0usize..4, prop::collection::vec(any::<u8>(), 0..600)), 1..40)) {
        let (mut gs, mut wires, mut mocap) = station();
        gs.poll(0.0, 1_765_000_000_000_000);
        let before = gs.vehicles();
        let sent_before: Vec<u64> = (0..3).map(|i| gs.link_counters(i).unwrap().sent).collect();
        for (k, (link, bytes)) in datagrams.iter().enumerate() {
            match link {
                3 => mocap.send(bytes).unwrap(),
                i => wires[*i].send(bytes).unwrap(),
            }
            // Within one heartbeat period: the station sends nothing on its own schedule.
            gs.poll(0.001 * (k + 1) as f64, 1_765_000_000_000_000);
        }
        let mut valid = 0;
        for link in 0..4 {
            let (frames, errors) = reference_decode(&datagrams, link);
            let c = if link == 3 { gs.mocap_counters() } else { gs.link_counters(link).unwrap() };
            prop_assert_eq!(c.rejected, errors, "link {}: rejected", link);
            prop_assert_eq!(c.received + c.foreign, frames, "link {}: frames", link);
            valid += frames;
        }
        // Every non-empty datagram that holds no valid frame is at least one rejection.
        let rejected: u64 = (0..3).map(|i| gs.link_counters(i).unwrap().rejected).sum::<u64>()
            + gs.mocap_counters().rejected;
        let non_empty = datagrams.iter().filter(|(_, b)| !b.is_empty()).count() as u64;
        prop_assert!(rejected + valid >= non_empty, "{} rejected for {} datagrams", rejected, non_empty);
        if valid == 0 {
            // Nothing decoded, so nothing may have changed.
            prop_assert_eq!(gs.vehicles(), before);
            prop_assert!(!gs.all_connected());
            prop_assert!(gs.mocap().payload().is_none());
            prop_assert!((0..3).all(|i| gs.mocap().robot(i).is_none()));
            prop_assert_eq!(gs.mission_phase(), Some(MissionPhase::Preflight));
            for (i, &sent) in sent_before.iter().enumerate() {
                prop_assert_eq!(gs.link_counters(i).unwrap().sent, sent, "vehicle {}", i + 1);
            }
        }
    }

    #[test]
    fn well_framed_messages_with_random_payloads_are_survived(
        frames in prop::collection::vec((0usize..4, 0usize..1000, any::<u8>(), any::<u8>(), prop::collection::vec(any::<u8>(), 0..255)), 1..60)
    ) {
        let ids = MavMessage::all_ids();
        let (mut gs, mut wires, mut mocap) = station();
        for (k, (link, id, sys, comp, payload)) in frames.iter().enumerate() {
            let id = ids[id % ids.len()];
            // Often from the expected sender, sometimes not.
            let sys = if sys % 2 == 0 { if *link == 3 { 250 } else { *link as u8 + 1 } } else { *sys };
            let mut enc = Encoder::new(sys, *comp);
            let mut bytes = Vec::new();
            enc.encode_raw_into(id, payload, &mut bytes).unwrap();
            match link {
                3 => mocap.send(&bytes).unwrap(),
                i => wires[*i].send(&bytes).unwrap(),
            }
            gs.poll(0.05 * k as f64, 1_765_000_000_000_000);
        }
        let t = gs.telemetry();
        prop_assert_eq!(t.vehicles.len(), 3);
    }
}
