//! The NatNet fuzzer shared by `examples/fuzz_natnet.rs` (10^6 packets) and
//! `tests/natnet_fuzz.rs` (10^4): random datagrams and mutations of real ones (this codec's
//! frames, MODELDEF and SERVERINFO of every version, the crates.io `natnet` crate's synthetic
//! frames) fed to every decoder and to connected clients. A panic is the failure; errors are
//! counted by kind.

use natnet::{PlannedBody, SyntheticServer, Version};
use skyhook_core::config::NatNetConfig;
use skyhook_core::mocap::natnet::NatNetClient;
use skyhook_core::mocap::natnet::codec::{self, Frame, NatNetVersion};
use std::collections::BTreeMap;

/// The versions decoded.
pub const VERSIONS: [NatNetVersion; 4] = [
    NatNetVersion::V3_0,
    NatNetVersion::V3_1,
    NatNetVersion::V4_0,
    NatNetVersion::V4_1,
];

/// xorshift64*: a small deterministic generator, so a failing seed repeats.
pub struct Rng(u64);

impl Rng {
    /// A generator from `seed` (0 is replaced).
    pub fn new(seed: u64) -> Self {
        Rng(seed.max(1))
    }

    /// The next 64 random bits.
    pub fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }

    /// Uniform in `0..n` (n > 0).
    pub fn below(&mut self, n: usize) -> usize {
        (self.next() % n as u64) as usize
    }
}

/// Real datagrams to mutate.
pub fn corpus() -> Vec<Vec<u8>> {
    let mut out = Vec::new();
    for v in VERSIONS {
        let mut f = codec::FrameOut {
            frame_number: 12,
            marker_sets: vec![("robot1".into(), vec![[1.0, 2.0, 3.0]; 3])],
            other_markers: vec![[0.1, 0.2, 0.3]],
            rigid_bodies: (1..=4)
                .map(|id| codec::FrameRigidBody {
                    id,
                    position_m: [id as f32, 0.5, 1.5],
                    q_xyzw: [0.0, 0.0, 0.0, 1.0],
                    mean_error_m: 0.001,
                    params: 1,
                })
                .collect(),
            labeled_markers: vec![codec::LabeledMarker::default(); 4],
            force_plates: vec![(1, vec![vec![1.0, 2.0]])],
            devices: vec![(2, vec![vec![3.0]])],
            ..codec::FrameOut::default()
        };
        f.skeletons = vec![(3, f.rigid_bodies.clone())];
        if v == NatNetVersion::V4_1 {
            f.assets = vec![(
                5,
                f.rigid_bodies.clone(),
                vec![codec::LabeledMarker::default()],
            )];
        }
        let mut b = Vec::new();
        codec::encode_frame(&f, v, &mut b).unwrap();
        out.push(b.clone());
        let d: Vec<_> = (1..=4)
            .map(|id| codec::RigidBodyDescription {
                name: format!("robot{id}"),
                id,
                parent_id: -1,
                offset_m: [0.0; 3],
                markers: vec![codec::MarkerDescription {
                    position_m: [0.01, 0.0, 0.0],
                    active_label: 0,
                    name: "m".into(),
                }],
            })
            .collect();
        codec::encode_model_def(&d, v, &mut b).unwrap();
        out.push(b.clone());
        let info = codec::ServerInfo {
            app_name: "Motive".into(),
            app_version: [3, 1, 0, 0],
            natnet_version: v,
            clock_frequency_hz: Some(10_000_000),
            connection: Some(codec::ConnectionInfo {
                data_port: 1511,
                multicast: true,
                multicast_group: [239, 255, 42, 99].into(),
            }),
        };
        codec::encode_server_info(&info, &mut b).unwrap();
        out.push(b.clone());
        let s = SyntheticServer::new(Version::new(v.0[0], v.0[1], 0, 0), 1_000_000);
        let bodies = [
            PlannedBody::tracked(1, [1.0, 2.0, 3.0], [0.0, 0.0, 0.0, 1.0]),
            PlannedBody::dropout(2),
        ];
        out.push(s.datagram(7, 0.5, &bodies).unwrap());
    }
    out
}

/// Interesting values to write over a 4-byte field (counts and sizes).
const INTERESTING: [i32; 8] = [0, 1, -1, 2, 255, 65_535, i32::MAX, i32::MIN];

/// One mutation of `base` (or a random datagram).
pub fn mutate(rng: &mut Rng, base: &[u8], out: &mut Vec<u8>) {
    out.clear();
    if rng.below(8) == 0 {
        let n = rng.below(600);
        out.extend((0..n).map(|_| rng.next() as u8));
        if n >= 4 && rng.below(2) == 0 {
            let ids = [0u16, 1, 4, 5, 7, 10, 100];
            out[..2].copy_from_slice(&ids[rng.below(ids.len())].to_le_bytes());
            out[2..4].copy_from_slice(&((n - 4) as u16).to_le_bytes());
        }
        return;
    }
    out.extend_from_slice(base);
    for _ in 0..1 + rng.below(4) {
        if out.is_empty() {
            return;
        }
        let at = rng.below(out.len());
        match rng.below(5) {
            0 => out[at] ^= 1 << rng.below(8),
            1 => out[at] = rng.next() as u8,
            2 => out.truncate(at),
            3 if at + 4 <= out.len() => {
                let v = INTERESTING[rng.below(INTERESTING.len())];
                out[at..at + 4].copy_from_slice(&v.to_le_bytes());
            }
            _ => {
                let extra = rng.below(16);
                let fill: Vec<u8> = (0..extra).map(|_| rng.next() as u8).collect();
                out.splice(at..at, fill);
            }
        }
    }
}

/// What a run counted.
#[derive(Debug, Default)]
pub struct Outcome {
    /// Packets fed.
    pub packets: u64,
    /// Decodes that succeeded (any decoder).
    pub accepted: u64,
    /// Errors by kind.
    pub rejected: BTreeMap<&'static str, u64>,
}

/// Feeds `packets` packets from `seed` to every decoder and to one connected client per
/// version; panics propagate (the failure).
pub fn run(packets: u64, seed: u64) -> Outcome {
    let corpus = corpus();
    let mut rng = Rng::new(seed);
    let mut clients: Vec<NatNetClient> = VERSIONS
        .iter()
        .map(|&v| {
            let mut c = NatNetClient::new(&NatNetConfig::default());
            let info = corpus
                .iter()
                .find(|d| {
                    d[0] == 1 && codec::decode_server_info(&d[4..]).unwrap().natnet_version == v
                })
                .unwrap();
            c.on_datagram(info, 0.0).unwrap();
            c
        })
        .collect();
    let mut frame = Frame::default();
    let mut buf = Vec::new();
    let mut out = Outcome::default();
    let book = |r: Result<(), codec::NatNetError>, out: &mut Outcome| match r {
        Ok(()) => out.accepted += 1,
        Err(e) => *out.rejected.entry(e.kind()).or_insert(0) += 1,
    };
    for i in 0..packets {
        let base = &corpus[rng.below(corpus.len())];
        mutate(&mut rng, base, &mut buf);
        out.packets += 1;
        book(codec::decode_message(&buf).map(drop), &mut out);
        if buf.len() >= 4 {
            let payload = &buf[4..];
            let v = VERSIONS[rng.below(VERSIONS.len())];
            book(codec::decode_frame(payload, v, &mut frame), &mut out);
            book(codec::decode_model_def(payload, v).map(drop), &mut out);
            book(codec::decode_server_info(payload).map(drop), &mut out);
        }
        let c = &mut clients[rng.below(VERSIONS.len())];
        // A mutated SERVERINFO may change the client's version: that is input too.
        book(c.on_datagram(&buf, i as f64 * 1e-4).map(drop), &mut out);
        let mut requests = Vec::new();
        c.poll(i as f64 * 1e-4, &mut requests);
    }
    out
}
