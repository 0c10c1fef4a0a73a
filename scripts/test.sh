#!/usr/bin/env bash
# The test command (README): set-up, then the whole suite in the one (optimised dev) profile.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh
source scripts/env.sh
# The ONNX tests must run here, not skip: set-up fetched the runtime.
export HOMER_REQUIRE_ORT=1
# The browser test of `homer prompt` must run, not skip: .ci/run installs chromium, set-up playwright-core.
export HOMER_REQUIRE_BROWSER=1
# Likewise the LPIPS/FID reference tests: set-up fetched their weights.
export HOMER_REQUIRE_METRIC_WEIGHTS=1
cargo test --locked "$@"
