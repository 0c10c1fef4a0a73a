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
# The GPU kernels (`--features gpu`) are built and checked wherever a Vulkan driver is installed
# (set-up installs Mesa's lavapipe, which runs them on the CPU): one build covers every test.
features=()
if [ -z "${HOMER_NO_GPU:-}" ] && compgen -G "/usr/share/vulkan/icd.d/*.json" >/dev/null; then
  features=(--features gpu)
else
  echo "test: no Vulkan driver (or HOMER_NO_GPU set): the GPU kernels are not built or tested" >&2
fi
cargo test --locked "${features[@]}" "$@"
