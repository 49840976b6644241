//! The NatNet fuzzer's short run (10^4 packets, three seeds); the long one is
//! `cargo run --release -p skyhook-core --example fuzz_natnet -- 1000000`.

mod fuzz;

#[test]
fn ten_thousand_mutated_packets_are_counted_without_a_panic() {
    for seed in 1..=3 {
        let out = fuzz::run(10_000, seed);
        assert_eq!(out.packets, 10_000);
        // Mutations keep enough structure that some decode, and enough damage that each
        // main kind of refusal is reached.
        assert!(out.accepted > 0);
        for kind in [
            "truncated",
            "count_overrun",
            "unknown_message",
            "bad_version",
        ] {
            assert!(
                out.rejected.get(kind).copied().unwrap_or(0) > 0,
                "{kind}: {out:?}"
            );
        }
    }
}
