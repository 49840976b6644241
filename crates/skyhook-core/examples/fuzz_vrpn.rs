//! Fuzzes the VRPN decoder and sessions (`skyhook_core::mocap::vrpn::fuzz`):
//! `cargo run --release -p skyhook-core --example fuzz_vrpn -- [CASES] [SEED]`
//! (default 10^6 cases, seed 1). Prints what was fed and the refusals by kind; a panic fails.

fn main() {
    let mut args = std::env::args().skip(1);
    let parse = |a: Option<String>, default: u64, what: &str| -> u64 {
        match a {
            None => default,
            Some(s) => s.parse().unwrap_or_else(|_| {
                eprintln!("fuzz_vrpn: {what} must be a whole number, got {s:?}");
                std::process::exit(2)
            }),
        }
    };
    let cases = parse(args.next(), 1_000_000, "CASES");
    let seed = parse(args.next(), 1, "SEED");
    let start = std::time::Instant::now();
    let s = skyhook_core::mocap::vrpn::fuzz::run(cases, seed);
    println!(
        "fuzz_vrpn: {} cases ({} bytes) in {:.1} s, no panic; {} captures decoded",
        s.cases,
        s.bytes,
        start.elapsed().as_secs_f64(),
        s.captures
    );
    for (kind, n) in &s.errors {
        println!("  {kind}: {n}");
    }
}
