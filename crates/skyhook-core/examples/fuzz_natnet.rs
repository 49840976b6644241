//! Fuzzes the NatNet decoders and client: `cargo run --release -p skyhook-core --example
//! fuzz_natnet -- [PACKETS] [SEED]` (defaults 1000000 and 1). Random datagrams and mutations of
//! real frames (this codec's and the crates.io `natnet` crate's), MODELDEF and SERVERINFO of
//! NatNet 3.0 to 4.1; prints the counts by outcome. A panic aborts with the seed to repeat.

#[path = "../tests/fuzz/natnet.rs"]
#[allow(dead_code)]
mod fuzz;

fn main() {
    let mut args = std::env::args().skip(1);
    let packets: u64 = args
        .next()
        .map(|a| a.parse().expect("PACKETS: a whole number"))
        .unwrap_or(1_000_000);
    let seed: u64 = args
        .next()
        .map(|a| a.parse().expect("SEED: a whole number"))
        .unwrap_or(1);
    let start = std::time::Instant::now();
    let out = fuzz::run(packets, seed);
    println!(
        "fuzz_natnet: {} packets (seed {seed}) in {:.1} s, no panic; {} decodes accepted",
        out.packets,
        start.elapsed().as_secs_f64(),
        out.accepted
    );
    for (kind, n) in &out.rejected {
        println!("  rejected {kind}: {n}");
    }
}
