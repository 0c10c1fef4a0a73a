//! Every reader of a user's file under mutated and random inputs (the harness is
//! `tests/fuzz_util`): no panic, no input slower than the limit, no heap beyond the bound. The
//! suite runs a few thousand inputs per family; `scripts/fuzz.sh` runs a million
//! (`benches/fuzz_readers.rs`).

mod fuzz_util;

use std::time::Duration;

#[global_allocator]
static ALLOC: fuzz_util::CountingAlloc = fuzz_util::CountingAlloc;

#[test]
fn readers_survive_mutated_and_random_inputs() {
    let dir = tempfile::tempdir().unwrap();
    let count: u64 = std::env::var("HOMER_FUZZ_INPUTS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(3_000);
    let mut failed = Vec::new();
    for family in fuzz_util::families(dir.path()) {
        // A fixed seed: the suite must give the same verdict on the same code (CI lands or not on
        // it); exploring is `scripts/fuzz.sh`'s job, and HOMER_FUZZ_SEED replays any of its seeds.
        let seed: u64 = std::env::var("HOMER_FUZZ_SEED")
            .ok()
            .and_then(|v| v.parse().ok())
            .unwrap_or(1);
        let out = fuzz_util::run(
            &family,
            count,
            Duration::from_secs(20),
            seed,
            Duration::from_secs(5),
            &dir.path().join("found"),
        );
        println!("{} (seed {seed})", out.line());
        if !out.ok() {
            failed.push(format!("{out:?}"));
        }
    }
    assert!(failed.is_empty(), "{failed:#?}");
}
