#!/usr/bin/env bash
# The long fuzz run of every reader of a user's file (benches/fuzz_readers.rs, harness in
# tests/fuzz_util): a million mutated or random inputs per reader family, in sequence, each under
# catch_unwind, a 1 s per-input limit and a heap bound. Prints a line per family (inputs, time,
# panics, slowest input, peak heap) and exits non-zero on any panic, hang or input over the bound;
# such inputs are saved under target/fuzz-found/ (or $HOMER_FUZZ_FOUND).
# Usage: scripts/fuzz.sh [inputs per family (1000000)] [seconds per family (600)] [seed (1)]
#                        [families, comma-separated (all)]
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/env.sh
homer_cargo gpu bench --locked --profile dev --bench fuzz_readers -- "$@"
