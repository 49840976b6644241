//! Network bytes never panic the ground station: random datagrams, and well-framed messages of
//! every id the dialect knows with random payloads (valid checksums, arbitrary contents), on
//! every vehicle link and the motion-capture link, mid-mission.

#[path = "common/lockstep.rs"]
mod lockstep;

use lockstep::plan_example;
use proptest::prelude::*;
use skyhook::config::Config;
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

proptest! {
    #![proptest_config(ProptestConfig { cases: 64, .. ProptestConfig::default() })]

    #[test]
    fn random_datagrams_are_ignored(datagrams in prop::collection::vec((0usize..4, prop::collection::vec(any::<u8>(), 0..600)), 1..40)) {
        let (mut gs, mut wires, mut mocap) = station();
        for (k, (link, bytes)) in datagrams.iter().enumerate() {
            match link {
                3 => mocap.send(bytes).unwrap(),
                i => wires[*i].send(bytes).unwrap(),
            }
            gs.poll(0.01 * k as f64, 1_765_000_000_000_000);
        }
        let _ = gs.telemetry();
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
