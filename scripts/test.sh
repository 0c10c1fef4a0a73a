#!/usr/bin/env bash
# The test command (README): set-up, then the whole suite in the one (optimised dev) profile.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh
source scripts/env.sh
# The ONNX tests must run here, not skip: set-up fetched the runtime.
export HOMER_REQUIRE_ORT=1
# The browser tests (`homer prompt`, `homer view`) must run, not skip: .ci/run installs chromium, set-up
# playwright-core and the viewer's renderer (scripts/fetch_viewer.sh).
export HOMER_REQUIRE_BROWSER=1
# Likewise the LPIPS/FID reference tests: set-up fetched their weights.
export HOMER_REQUIRE_METRIC_WEIGHTS=1
# Likewise the export tests' independent reader (splat-transform on node): set-up fetched it.
export HOMER_REQUIRE_NODE_TOOLS=1
# Likewise the video tests' independent decoder (Debian's ffprobe/ffmpeg): set-up installed it.
export HOMER_REQUIRE_FFMPEG=1
# The GPU kernels (`--features gpu`) are built and checked wherever a Vulkan driver is installed
# (set-up installs Mesa's lavapipe, which runs them on the CPU): one build covers every test. That build
# is in $CARGO_TARGET_DIR (CI's cache); without a driver (or with HOMER_NO_GPU) the featureless one is in
# $CARGO_TARGET_DIR/cpu (scripts/features.sh). The tests run their own build's binary (CARGO_BIN_EXE_homer).
homer_test_features
if [ "$homer_feature_set" != gpu ]; then
  echo "test: $homer_feature_why: the GPU kernels are not built or tested (build in $(homer_target_dir cpu))" >&2
fi
homer_cargo "$homer_feature_set" test --locked "$@"
