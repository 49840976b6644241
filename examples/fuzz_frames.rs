//! Frame fuzzing at scale: random and mutated MAVLink frames through the codec and the ground
//! station's ingress, seeded and reproducible, kept out of the default test run.
//!
//! ```sh
//! cargo run --release --example fuzz_frames -- --frames 10000000 --seed 1
//! ```
//!
//! Two ground stations take the datagrams on every vehicle link and the motion-capture link,
//! each with a mission in preflight so that the executor sees whatever arrives: one unsigned,
//! one with MAVLink 2 signing (`network.signing_key_file`). Beside each link a twin decoder,
//! built the same way, decodes the same datagrams and counts why candidates were rejected; the
//! station's own counters must agree with it. Frames are valid ones (heartbeats, telemetry,
//! ACKs, motion capture, MAVLink 1 and 2, signed with the right key or a wrong one) and their
//! mutations: bit flips, truncations, length and flag bytes, message ids, splices, CRC-valid
//! garbage of every known message id, and plain random bytes. Every byte comes from the seed
//! (signatures too: see `Signer`), so a run repeats exactly. A panic anywhere is caught,
//! reported with the datagram (hex) and its index, and makes the exit status 1; so does a
//! disagreement between a station and its twins.

use clap::Parser;
use mavlink::Message;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use skyhook::config::Config;
use skyhook::gateway::station::{GroundStation, LinkCounters};
use skyhook::link::codec::{DecodeStats, Decoder, Encoder, link_codec};
use skyhook::link::common::{
    ATTITUDE_QUATERNION_DATA, COMMAND_ACK_DATA, HEARTBEAT_DATA, LOCAL_POSITION_NED_DATA,
    MavAutopilot, MavCmd, MavMessage, MavModeFlag, MavResult, MavState, MavType, ODOMETRY_DATA,
    STATUSTEXT_DATA, SYS_STATUS_DATA,
};
use skyhook::link::px4::Px4Mode;
use skyhook::link::transport::{MemoryTransport, Transport};
use skyhook::planning::{Metric, Plan, PlanOptions, Planner, Trajectory};
use std::collections::BTreeMap;
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::sync::Arc;
use std::time::Instant;

/// Command-line options.
#[derive(Parser)]
#[command(about = "Random and mutated MAVLink frames through the codec and the station's ingress")]
struct Args {
    /// Candidate frames to generate (each mutation or random run counts as one).
    #[arg(long, default_value_t = 10_000_000)]
    frames: u64,
    /// Seed of the generator: a run repeats exactly.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Stations are replaced (and their tlogs deleted) after this many frames.
    #[arg(long, default_value_t = 250_000)]
    station_frames: u64,
}

/// The secret of the signed station.
const KEY: [u8; 32] = *b"skyhook-fuzz-signing-key-32bytes";
/// Another secret: frames signed with it must all be rejected.
const WRONG_KEY: [u8; 32] = *b"not-the-key-of-the-station-32by!";
/// Motion capture's system id and the payload's component (config defaults).
const MOCAP_SYSTEM: u8 = 250;

/// One station under fuzz, with the far ends of its links and the twin decoders.
struct Target {
    station: GroundStation,
    wires: Vec<MemoryTransport>,
    mocap: MemoryTransport,
    twins: Vec<Decoder>,
    twin_mocap: Decoder,
    twin_frames: Vec<u64>,
    twin_errors: Vec<u64>,
    stats: Vec<DecodeStats>,
    /// Encoders of the vehicles, one per link (unsigned station).
    vehicles: Vec<Encoder>,
    /// The signed station's vehicles sign with [`KEY`] (see [`Signer`]).
    signer: Option<Signer>,
    now_s: f64,
}

/// MAVLink 2 signing with a timestamp of its own, so that a seed gives the same bytes on every
/// run: mavlink's `SigningData` stamps frames with the wall clock. The timestamps count up
/// from [`SIGNING_EPOCH`], years ahead, so the station's "new stream at most a minute old" rule
/// (which reads the wall clock) always lets a correctly signed frame in.
struct Signer {
    key: [u8; 32],
    timestamp: u64,
    sequence: u8,
}

/// 10 us units since 2015-01-01 (MAVLink's epoch): about 2097.
const SIGNING_EPOCH: u64 = 260_000_000_000_000;

impl Signer {
    fn new(key: [u8; 32]) -> Signer {
        Signer {
            key,
            timestamp: SIGNING_EPOCH,
            sequence: 0,
        }
    }

    fn sign(&mut self, system_id: u8, component_id: u8, link_id: u8, msg: &MavMessage) -> Vec<u8> {
        let header = mavlink::MavHeader {
            system_id: system_id.into(),
            component_id,
            sequence: self.sequence,
        };
        self.sequence = self.sequence.wrapping_add(1);
        self.timestamp += 1;
        let mut raw = mavlink::MAVLinkV2MessageRaw::new();
        raw.serialize_message_for_signing(header, msg);
        raw.signature_timestamp_bytes_mut()
            .copy_from_slice(&self.timestamp.to_le_bytes()[..6]);
        *raw.signature_link_id_mut() = link_id;
        let mut signature = [0u8; 6];
        raw.calculate_signature(&self.key, &mut signature);
        raw.signature_value_mut().copy_from_slice(&signature);
        raw.raw_bytes().to_vec()
    }
}

impl Target {
    fn new(config: &Arc<Config>, plan: &Arc<Plan>) -> Target {
        let (mut station, wires, mocap) =
            GroundStation::in_memory(config.clone()).expect("the station starts");
        station
            .start_mission("fuzz".into(), plan.clone())
            .expect("a mission starts");
        let signing = skyhook::link::codec::signing_options(config).expect("the key file reads");
        let n = config.network.vehicles.len();
        let net = &config.network;
        let twins = (0..n)
            .map(|i| {
                link_codec(
                    net.gcs_system_id,
                    net.gcs_component_id,
                    signing.as_ref(),
                    i as u8,
                )
                .1
            })
            .collect();
        let vehicles = net
            .vehicles
            .iter()
            .map(|v| Encoder::new(v.system_id, v.component_id))
            .collect();
        Target {
            station,
            wires,
            mocap,
            twins,
            twin_mocap: Decoder::new(),
            twin_frames: vec![0; n + 1],
            twin_errors: vec![0; n + 1],
            stats: vec![DecodeStats::default(); n + 1],
            vehicles,
            signer: signing.map(|s| Signer::new(s.key)),
            now_s: 0.0,
        }
    }

    /// A frame of vehicle `link` (signed on the signed station).
    fn vehicle_frame(&mut self, link: usize, msg: &MavMessage) -> Vec<u8> {
        let e = &mut self.vehicles[link];
        match &mut self.signer {
            Some(s) => s.sign(e.system_id(), e.component_id(), link as u8, msg),
            None => e.encode(msg),
        }
    }

    /// Delivers `datagram` on link `link` (vehicles 0..n, then motion capture) to the twin and
    /// the station, then lets the station poll.
    fn deliver(&mut self, link: usize, datagram: &[u8]) {
        let n = self.wires.len();
        let decoded = if link < n {
            self.twins[link].decode(datagram)
        } else {
            self.twin_mocap.decode(datagram)
        };
        self.twin_frames[link] += decoded.frames.len() as u64;
        self.twin_errors[link] += decoded.errors.len() as u64;
        let wire = if link < n {
            &mut self.wires[link]
        } else {
            &mut self.mocap
        };
        wire.send(datagram).expect("the station end is alive");
        self.now_s += 0.001;
        self.station.poll(
            self.now_s,
            1_765_000_000_000_000 + (self.now_s * 1e6) as u64,
        );
        // What the station sent back is dropped (heartbeats, commands, setpoints).
        let mut sink = Vec::new();
        for w in &mut self.wires {
            while w.try_recv(&mut sink).unwrap_or(false) {}
        }
    }

    /// Checks the station's counters against the twins'; the differences, if any.
    fn disagreements(&mut self) -> Vec<String> {
        let n = self.wires.len();
        let mut out = Vec::new();
        for link in 0..=n {
            let c: LinkCounters = if link < n {
                self.station.link_counters(link).expect("a link")
            } else {
                self.station.mocap_counters()
            };
            let stats = if link < n {
                *self.twins[link].stats()
            } else {
                *self.twin_mocap.stats()
            };
            self.stats[link] = stats;
            // Motion capture counts the frames it took and those from a foreign system, not
            // the ones it ignored: at most the twin's.
            let station_frames = c.received + c.foreign;
            if c.rejected != self.twin_errors[link] {
                out.push(format!(
                    "link {link}: station rejected {}, twin {}",
                    c.rejected, self.twin_errors[link]
                ));
            }
            if link < n && station_frames != self.twin_frames[link] {
                out.push(format!(
                    "link {link}: station decoded {station_frames}, twin {}",
                    self.twin_frames[link]
                ));
            }
            if link == n && station_frames > self.twin_frames[link] {
                out.push(format!(
                    "motion capture: station counted {station_frames} of {} frames",
                    self.twin_frames[link]
                ));
            }
        }
        out
    }
}

/// How a candidate frame was made.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
enum Kind {
    Valid,
    ValidV1,
    SignedWrongKey,
    CrcValidGarbage,
    BitFlips,
    Truncated,
    LengthField,
    FlagsByte,
    MessageId,
    Spliced,
    RandomBytes,
}

fn float(rng: &mut ChaCha8Rng) -> f32 {
    match rng.random_range(0..20) {
        0 => f32::NAN,
        1 => f32::INFINITY,
        2 => f32::NEG_INFINITY,
        3 => f32::MAX,
        4 => 0.0,
        _ => rng.random_range(-10.0..10.0),
    }
}

/// A valid message a vehicle sends, with plausible or hostile values.
fn vehicle_message(rng: &mut ChaCha8Rng) -> MavMessage {
    match rng.random_range(0..7) {
        0 => {
            let mode = [
                Px4Mode::Hold,
                Px4Mode::Offboard,
                Px4Mode::Land,
                Px4Mode::Position,
            ][rng.random_range(0..4)];
            let mut base = MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED;
            if rng.random() {
                base |= MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED;
            }
            MavMessage::HEARTBEAT(HEARTBEAT_DATA {
                custom_mode: if rng.random_range(0..8) == 0 {
                    rng.random()
                } else {
                    mode.custom_mode()
                },
                mavtype: MavType::MAV_TYPE_QUADROTOR,
                autopilot: MavAutopilot::MAV_AUTOPILOT_PX4,
                base_mode: base,
                system_status: MavState::MAV_STATE_ACTIVE,
                mavlink_version: 3,
            })
        }
        1 => MavMessage::ATTITUDE_QUATERNION(ATTITUDE_QUATERNION_DATA {
            q1: float(rng),
            q2: float(rng),
            q3: float(rng),
            q4: float(rng),
            ..ATTITUDE_QUATERNION_DATA::DEFAULT
        }),
        2 => MavMessage::LOCAL_POSITION_NED(LOCAL_POSITION_NED_DATA {
            x: float(rng),
            y: float(rng),
            z: float(rng),
            vx: float(rng),
            vy: float(rng),
            vz: float(rng),
            ..LOCAL_POSITION_NED_DATA::DEFAULT
        }),
        3 => MavMessage::SYS_STATUS(SYS_STATUS_DATA {
            voltage_battery: rng.random(),
            battery_remaining: rng.random(),
            ..SYS_STATUS_DATA::DEFAULT
        }),
        4 => MavMessage::COMMAND_ACK(COMMAND_ACK_DATA {
            command: [
                MavCmd::MAV_CMD_DO_SET_MODE,
                MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
                MavCmd::MAV_CMD_NAV_LAND,
            ][rng.random_range(0..3)],
            result: [
                MavResult::MAV_RESULT_ACCEPTED,
                MavResult::MAV_RESULT_DENIED,
                MavResult::MAV_RESULT_IN_PROGRESS,
                MavResult::MAV_RESULT_FAILED,
            ][rng.random_range(0..4)],
            ..COMMAND_ACK_DATA::DEFAULT
        }),
        5 => {
            let mut text = [0u8; 50];
            rng.fill(&mut text[..]);
            MavMessage::STATUSTEXT(STATUSTEXT_DATA {
                text: text.into(),
                ..STATUSTEXT_DATA::DEFAULT
            })
        }
        _ => MavMessage::default_message_from_id(
            MavMessage::all_ids()[rng.random_range(0..MavMessage::all_ids().len())],
        )
        .unwrap_or(MavMessage::HEARTBEAT(HEARTBEAT_DATA::DEFAULT)),
    }
}

/// A valid ODOMETRY of motion capture.
fn mocap_message(rng: &mut ChaCha8Rng) -> MavMessage {
    let mut q = [1.0, 0.0, 0.0, 0.0];
    if rng.random_range(0..4) == 0 {
        q = [float(rng), float(rng), float(rng), float(rng)];
    }
    MavMessage::ODOMETRY(ODOMETRY_DATA {
        time_usec: rng.random(),
        x: float(rng),
        y: float(rng),
        z: float(rng),
        q,
        ..ODOMETRY_DATA::DEFAULT
    })
}

/// The generator: every candidate frame and its mutations.
struct Generator {
    rng: ChaCha8Rng,
    wrong_key: Signer,
    mocap: Vec<Encoder>,
    kinds: BTreeMap<Kind, u64>,
}

impl Generator {
    fn new(seed: u64) -> Generator {
        Generator {
            rng: ChaCha8Rng::seed_from_u64(seed),
            wrong_key: Signer::new(WRONG_KEY),
            mocap: (1..=4).map(|c| Encoder::new(MOCAP_SYSTEM, c)).collect(),
            kinds: BTreeMap::new(),
        }
    }

    /// One candidate frame for `link` (`n` = motion capture) of `target`; its kind is counted.
    fn frame(&mut self, target: &mut Target, link: usize) -> Vec<u8> {
        let n = target.wires.len();
        let rng = &mut self.rng;
        let valid = |rng: &mut ChaCha8Rng, target: &mut Target, mocap: &mut [Encoder]| {
            if link < n {
                target.vehicle_frame(link, &vehicle_message(rng))
            } else {
                let c = rng.random_range(0..mocap.len());
                mocap[c].encode(&mocap_message(rng))
            }
        };
        let kind = match rng.random_range(0..100) {
            0..20 => Kind::Valid,
            20..24 => Kind::ValidV1,
            24..28 => Kind::SignedWrongKey,
            28..40 => Kind::CrcValidGarbage,
            40..55 => Kind::BitFlips,
            55..63 => Kind::Truncated,
            63..70 => Kind::LengthField,
            70..76 => Kind::FlagsByte,
            76..82 => Kind::MessageId,
            82..92 => Kind::Spliced,
            _ => Kind::RandomBytes,
        };
        *self.kinds.entry(kind).or_default() += 1;
        let mut bytes = match kind {
            Kind::ValidV1 => {
                let header = mavlink::MavHeader {
                    system_id: u32::from(if link < n {
                        link as u8 + 1
                    } else {
                        MOCAP_SYSTEM
                    }),
                    component_id: 1,
                    sequence: rng.random(),
                };
                let msg = if link < n {
                    vehicle_message(rng)
                } else {
                    mocap_message(rng)
                };
                let mut out = Vec::new();
                // Ids above 255 have no MAVLink 1 form: then the frame is MAVLink 2.
                if mavlink::write_v1_msg(&mut out, header, &msg).is_err() {
                    out = target.vehicle_frame(link.min(n - 1), &msg);
                }
                out
            }
            Kind::SignedWrongKey => {
                let link_id = link.min(n - 1) as u8;
                self.wrong_key
                    .sign(link_id + 1, 1, link_id, &vehicle_message(rng))
            }
            Kind::CrcValidGarbage => {
                let ids = MavMessage::all_ids();
                let id = ids[rng.random_range(0..ids.len())];
                let mut payload = vec![0u8; rng.random_range(0..=255)];
                rng.fill(&mut payload[..]);
                let (sys, comp) = if rng.random() {
                    (
                        if link < n {
                            link as u8 + 1
                        } else {
                            MOCAP_SYSTEM
                        },
                        1,
                    )
                } else {
                    (rng.random(), rng.random())
                };
                let mut out = Vec::new();
                Encoder::new(sys, comp)
                    .encode_raw_into(id, &payload, &mut out)
                    .expect("a known id and a short payload encode");
                out
            }
            Kind::RandomBytes => {
                let mut out = vec![0u8; rng.random_range(0..300)];
                rng.fill(&mut out[..]);
                // Often with a frame marker up front.
                if !out.is_empty() && rng.random() {
                    out[0] = if rng.random() { 0xFD } else { 0xFE };
                }
                out
            }
            _ => valid(rng, target, &mut self.mocap),
        };
        let len = bytes.len();
        match kind {
            Kind::BitFlips => {
                for _ in 0..rng.random_range(1..=4) {
                    let bit = rng.random_range(0..len * 8);
                    bytes[bit / 8] ^= 1 << (bit % 8);
                }
            }
            Kind::Truncated => bytes.truncate(rng.random_range(0..len)),
            Kind::LengthField => bytes[1] = rng.random(),
            Kind::FlagsByte => bytes[2] = rng.random(),
            Kind::MessageId if bytes[0] == 0xFD && len >= 10 => {
                let ids = MavMessage::all_ids();
                let id = ids[rng.random_range(0..ids.len())].to_le_bytes();
                bytes[7..10].copy_from_slice(&id[..3]);
            }
            Kind::Spliced => {
                let other = valid(rng, target, &mut self.mocap);
                let cut = rng.random_range(0..=len);
                let from = rng.random_range(0..=other.len());
                bytes.truncate(cut);
                bytes.extend_from_slice(&other[from..]);
            }
            _ => {}
        }
        bytes
    }
}

fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

fn plan(config: &Config) -> Arc<Plan> {
    let traj = Trajectory::example("circle").expect("a built-in example");
    let options = PlanOptions::from_config(&config.planner, Metric::Distance);
    Arc::new(
        Planner::new(config)
            .plan(&traj, &options)
            .expect("the example plans"),
    )
}

/// The unsigned and the signed configuration, their tlogs under `dir`.
fn configs(dir: &std::path::Path) -> [Arc<Config>; 2] {
    let mut plain = Config::default();
    plain.mission.tlog_dir = dir.join("plain").display().to_string();
    let key_file = dir.join("signing.key");
    std::fs::write(&key_file, hex(&KEY)).expect("a writable temporary directory");
    let mut signed = plain.clone();
    signed.mission.tlog_dir = dir.join("signed").display().to_string();
    signed.network.signing_key_file = Some(key_file.display().to_string());
    [Arc::new(plain), Arc::new(signed)]
}

fn main() -> std::process::ExitCode {
    let args = Args::parse();
    let dir = std::env::temp_dir().join(format!("skyhook-fuzz-frames-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("a writable temporary directory");
    let configs = configs(&dir);
    let plan = plan(&configs[0]);
    let mut targets = configs.clone().map(|c| Target::new(&c, &plan));
    let mut generator = Generator::new(args.seed);
    let started = Instant::now();
    let (mut datagrams, mut panics, mut restarts) = (0u64, 0u64, 0u64);
    let mut disagreements = Vec::new();
    let mut totals = DecodeStats::default();
    let mut decoded = 0u64;
    let mut station_counts = [0u64; 3];
    let mut accumulate = |t: &mut Target, disagreements: &mut Vec<String>| {
        disagreements.extend(t.disagreements());
        for s in &t.stats {
            totals.datagrams += s.datagrams;
            totals.frames += s.frames;
            totals.garbage_bytes += s.garbage_bytes;
            totals.truncated += s.truncated;
            totals.bad_crc += s.bad_crc;
            totals.unknown_message += s.unknown_message;
            totals.bad_payload += s.bad_payload;
            totals.unsupported_flags += s.unsupported_flags;
            totals.rejected_signing += s.rejected_signing;
        }
        decoded += t.twin_frames.iter().sum::<u64>();
        let n = t.wires.len();
        for link in 0..=n {
            let c = if link < n {
                t.station.link_counters(link).expect("a link")
            } else {
                t.station.mocap_counters()
            };
            station_counts[0] += c.received;
            station_counts[1] += c.foreign;
            station_counts[2] += c.rejected;
        }
    };
    let mut frames = 0u64;
    let mut since_restart = 0u64;
    while frames < args.frames {
        let which = generator.rng.random_range(0..2);
        let n = targets[which].wires.len();
        let link = generator.rng.random_range(0..=n);
        // One to three candidates in a datagram.
        let count = [1, 1, 1, 2, 3][generator.rng.random_range(0..5)];
        let mut datagram = Vec::new();
        for _ in 0..count {
            datagram.extend(generator.frame(&mut targets[which], link));
        }
        frames += count;
        since_restart += count;
        datagrams += 1;
        let t = &mut targets[which];
        if catch_unwind(AssertUnwindSafe(|| t.deliver(link, &datagram))).is_err() {
            panics += 1;
            eprintln!(
                "PANIC at datagram {datagrams} (seed {}, station {which}, link {link}): {}",
                args.seed,
                hex(&datagram)
            );
            targets[which] = Target::new(&configs[which], &plan);
        }
        if since_restart >= args.station_frames {
            since_restart = 0;
            for (k, t) in targets.iter_mut().enumerate() {
                accumulate(t, &mut disagreements);
                *t = Target::new(&configs[k], &plan);
            }
            restarts += 1;
            let _ = std::fs::remove_dir_all(dir.join("plain"));
            let _ = std::fs::remove_dir_all(dir.join("signed"));
        }
    }
    for t in &mut targets {
        accumulate(t, &mut disagreements);
    }
    let _ = std::fs::remove_dir_all(&dir);
    let elapsed = started.elapsed().as_secs_f64();
    println!(
        "fuzz_frames: seed {}, {frames} candidate frames in {datagrams} datagrams, {elapsed:.1} s \
         ({:.0} frames/s), stations replaced {restarts} times",
        args.seed,
        frames as f64 / elapsed
    );
    println!("generated:");
    for (kind, count) in &generator.kinds {
        println!("  {:<18} {count}", format!("{kind:?}"));
    }
    println!("decoded (valid frames returned by the decoders): {decoded}");
    println!("rejected, by reason:");
    for (reason, count) in [
        ("truncated", totals.truncated),
        ("bad_crc", totals.bad_crc),
        ("unknown_message", totals.unknown_message),
        ("bad_payload", totals.bad_payload),
        ("unsupported_flags", totals.unsupported_flags),
        ("rejected_signing", totals.rejected_signing),
    ] {
        println!("  {reason:<18} {count}");
    }
    println!(
        "  garbage bytes      {} (skipped outside frames)",
        totals.garbage_bytes
    );
    println!(
        "stations: {} frames taken, {} from a foreign system, {} rejected entries",
        station_counts[0], station_counts[1], station_counts[2]
    );
    println!(
        "disagreements between stations and twins: {}",
        disagreements.len()
    );
    for d in disagreements.iter().take(20) {
        println!("  {d}");
    }
    println!("panics: {panics}");
    if panics == 0 && disagreements.is_empty() {
        std::process::ExitCode::SUCCESS
    } else {
        std::process::ExitCode::FAILURE
    }
}
