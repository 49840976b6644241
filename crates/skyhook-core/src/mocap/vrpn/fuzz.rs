//! The fuzz harness of the VRPN decoder and both sessions: random byte streams and streams
//! mutated from well-formed ones (a server's session as the simulator sends it, a client's
//! as the station sends it), fed in random chunks to [`VrpnClient`] and [`ServerSession`],
//! and as datagrams to [`VrpnClient::on_udp`] and [`codec::decode_udp_request`]. A panic is
//! the failure; every refusal is counted by kind.
//!
//! Run: `cargo run --release -p skyhook-core --example fuzz_vrpn -- 1000000` (10^6 cases);
//! a test runs 10^4.

use super::client::{ClientEvent, UdpOffer, VrpnClient};
use super::codec::{self, PING_TYPE, PosQuat, SystemMessage, VrpnTime};
use super::server::ServerSession;
use std::collections::BTreeMap;

/// What a fuzz run did.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct FuzzSummary {
    /// Cases run.
    pub cases: u64,
    /// Bytes fed.
    pub bytes: u64,
    /// Captures the client decoded (mutated streams keep many poses intact).
    pub captures: u64,
    /// Refusals by kind (framing errors and rejected messages).
    pub errors: BTreeMap<&'static str, u64>,
}

/// A small deterministic generator (xorshift64*), so that a case is reproducible from its
/// seed without a dependency.
#[derive(Debug, Clone)]
pub struct Rng(u64);

impl Rng {
    /// A generator from `seed` (0 is mapped to a fixed non-zero state).
    pub fn new(seed: u64) -> Rng {
        Rng(seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1)
    }

    /// The next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }

    /// A number in `0..n` (`n` > 0).
    pub fn below(&mut self, n: usize) -> usize {
        (self.next_u64() % n as u64) as usize
    }
}

/// A well-formed server stream: cookie, descriptions of `trackers`, then `poses` Pos_Quats
/// per tracker.
pub fn server_stream(trackers: &[String], poses: usize) -> Vec<u8> {
    let mut s = ServerSession::new(trackers);
    let mut tx = Vec::new();
    s.start(&mut tx);
    let mut ev = Vec::new();
    let _ = s.on_tcp(
        &codec::encode_cookie(0),
        VrpnTime::default(),
        &mut tx,
        &mut ev,
    );
    let mut udp = Vec::new();
    for k in 0..poses {
        for i in 0..trackers.len() {
            let pq = PosQuat {
                sensor: 0,
                position_m: [k as f64 * 0.01, i as f64, 1.0],
                q_xyzw: [0.0, 0.0, 0.6, 0.8],
            };
            s.pos_quat(
                i,
                VrpnTime::from_secs(k as f64 * 0.01),
                &pq,
                &mut tx,
                &mut udp,
            );
        }
    }
    tx
}

/// A well-formed client stream: cookie, a UDP description, descriptions, a ping.
pub fn client_stream(trackers: &[String]) -> Vec<u8> {
    let offer = UdpOffer {
        host: "127.0.0.1".into(),
        port: 40_000,
    };
    let mut c = VrpnClient::new(trackers, Some(offer));
    let mut tx = Vec::new();
    c.start(&mut tx);
    let mut ev = Vec::new();
    let _ = c.on_tcp(
        &codec::encode_cookie(0),
        VrpnTime::default(),
        &mut tx,
        &mut ev,
    );
    let t = VrpnTime::default();
    codec::encode_system(
        &mut tx,
        t,
        &SystemMessage::TypeDescription {
            id: 9,
            name: PING_TYPE.into(),
        },
        0,
    );
    let ping = codec::Message {
        time: t,
        sender: 0,
        type_id: 9,
        payload: &[],
    };
    codec::encode_message(&mut tx, &ping, 0);
    tx
}

/// One of the mutations: flip bits, set bytes (often to 0x00/0xff/a length's neighbours),
/// cut, insert random bytes, duplicate a span.
fn mutate(rng: &mut Rng, mut b: Vec<u8>) -> Vec<u8> {
    let rounds = 1 + rng.below(8);
    for _ in 0..rounds {
        if b.is_empty() {
            b.push(rng.next_u64() as u8);
        }
        let at = rng.below(b.len());
        match rng.below(6) {
            0 => b[at] ^= 1 << rng.below(8),
            1 => b[at] = [0x00, 0xff, 0x7f, 0x80, 0x18, 0x17][rng.below(6)],
            2 => b.truncate(at),
            3 => {
                let n = 1 + rng.below(16);
                let ins: Vec<u8> = (0..n).map(|_| rng.next_u64() as u8).collect();
                b.splice(at..at, ins);
            }
            4 => {
                let end = (at + 1 + rng.below(64)).min(b.len());
                let span = b[at..end].to_vec();
                b.splice(at..at, span);
            }
            _ => b[at] = rng.next_u64() as u8,
        }
    }
    b
}

fn random_bytes(rng: &mut Rng, max: usize) -> Vec<u8> {
    let n = rng.below(max + 1);
    (0..n).map(|_| rng.next_u64() as u8).collect()
}

/// Feeds `bytes` in random chunks to a fresh client, then as one datagram.
fn feed_client(rng: &mut Rng, trackers: &[String], bytes: &[u8], sum: &mut FuzzSummary) {
    let mut c = VrpnClient::new(trackers, None);
    let (mut tx, mut ev) = (Vec::new(), Vec::new());
    let mut at = 0;
    while at < bytes.len() {
        let n = (1 + rng.below(200)).min(bytes.len() - at);
        if let Err(e) = c.on_tcp(&bytes[at..at + n], VrpnTime::default(), &mut tx, &mut ev) {
            *sum.errors.entry(e.kind()).or_insert(0) += 1;
            break;
        }
        at += n;
    }
    // The same bytes after the cookie, as a UDP datagram.
    let body = bytes.get(codec::COOKIE_LEN..).unwrap_or(&[]);
    if let Err(e) = c.on_udp(body, &mut ev) {
        *sum.errors.entry(e.kind()).or_insert(0) += 1;
    }
    for e in ev {
        match e {
            ClientEvent::Capture(_) => sum.captures += 1,
            ClientEvent::Rejected(e) => *sum.errors.entry(e.kind()).or_insert(0) += 1,
            _ => {}
        }
    }
}

/// Feeds `bytes` in random chunks to a fresh server session, publishing between chunks.
fn feed_server(rng: &mut Rng, trackers: &[String], bytes: &[u8], sum: &mut FuzzSummary) {
    let mut s = ServerSession::new(trackers);
    let (mut tx, mut ev, mut udp) = (Vec::new(), Vec::new(), Vec::new());
    let mut at = 0;
    let pq = PosQuat {
        sensor: 0,
        position_m: [0.0; 3],
        q_xyzw: [0.0, 0.0, 0.0, 1.0],
    };
    while at < bytes.len() {
        let n = (1 + rng.below(200)).min(bytes.len() - at);
        if let Err(e) = s.on_tcp(&bytes[at..at + n], VrpnTime::default(), &mut tx, &mut ev) {
            *sum.errors.entry(e.kind()).or_insert(0) += 1;
            break;
        }
        s.pos_quat(
            rng.below(trackers.len() + 1),
            VrpnTime::default(),
            &pq,
            &mut tx,
            &mut udp,
        );
        at += n;
    }
    if let Err(e) = codec::decode_udp_request(bytes) {
        *sum.errors.entry(e.kind()).or_insert(0) += 1;
    }
}

/// Runs `cases` fuzz cases from `seed`.
pub fn run(cases: u64, seed: u64) -> FuzzSummary {
    let trackers: Vec<String> = ["robot1", "robot2", "robot3", "payload"]
        .iter()
        .map(|s| s.to_string())
        .collect();
    let server = server_stream(&trackers, 6);
    let client = client_stream(&trackers);
    let request = codec::encode_udp_request("127.0.0.1", 41_234);
    let mut rng = Rng::new(seed);
    let mut sum = FuzzSummary::default();
    for _ in 0..cases {
        let bytes = match rng.below(5) {
            0 => random_bytes(&mut rng, 600),
            1 => {
                // A valid cookie, then noise: reaches the message decoder.
                let mut b = codec::encode_cookie(0).to_vec();
                b.extend(random_bytes(&mut rng, 600));
                b
            }
            2 | 3 => mutate(&mut rng, server.clone()),
            _ => {
                let base = if rng.below(2) == 0 { &client } else { &request };
                mutate(&mut rng, base.clone())
            }
        };
        sum.cases += 1;
        sum.bytes += bytes.len() as u64;
        feed_client(&mut rng, &trackers, &bytes, &mut sum);
        feed_server(&mut rng, &trackers, &bytes, &mut sum);
    }
    sum
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ten_thousand_cases_do_not_panic_and_reach_the_decoders() {
        let s = run(10_000, 27);
        assert_eq!(s.cases, 10_000);
        // The mutated streams keep most poses: the decoder was reached past the cookie.
        assert!(s.captures > 10_000, "{s:?}");
        for kind in ["truncated", "bad_cookie", "bad_length", "bad_udp_request"] {
            assert!(
                s.errors.get(kind).copied().unwrap_or(0) > 0,
                "{kind} never seen: {s:?}"
            );
        }
    }

    #[test]
    fn the_unmutated_streams_decode_whole() {
        let trackers: Vec<String> = vec!["a".into(), "b".into()];
        let mut sum = FuzzSummary::default();
        let mut rng = Rng::new(1);
        feed_client(&mut rng, &trackers, &server_stream(&trackers, 5), &mut sum);
        // 10 poses over TCP; the UDP replay of the same bytes starts with descriptions, which
        // are not UDP's business but decode too, so 10 more poses.
        assert_eq!(sum.captures, 20);
    }
}
