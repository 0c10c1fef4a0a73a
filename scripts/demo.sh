#!/usr/bin/env bash
# The main job (README): set-up, build, and `homer demo` on the built-in generated scene, or on a scene
# folder given as the first argument. Outputs go to ./out/demo unless --out is given.
# The build has `--features gpu` where the machine has a hardware GPU with a Vulkan driver (then `homer demo`
# trains on it: `--device auto`), none otherwise; each feature set has its own build directory
# (scripts/features.sh), so this build never replaces the tests' binary. HOMER_NO_GPU=1 / HOMER_GPU=1 force it.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh
source scripts/env.sh
homer_demo_features
if [ "$homer_feature_set" = gpu ]; then
  echo "demo: building with --features gpu (in $(homer_target_dir gpu)): $homer_feature_why" >&2
else
  echo "demo: building without the gpu feature (in $(homer_target_dir cpu)): $homer_feature_why" >&2
fi
homer_cargo "$homer_feature_set" build --locked --bin homer
exec "$(homer_bin "$homer_feature_set")" demo "$@"
