#!/usr/bin/env bash
# The main job (README): set-up, build, and `homer demo` on the built-in generated scene, or on a scene
# folder given as the first argument. Outputs go to ./out/demo unless --out is given.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh
source scripts/env.sh
cargo build --locked --bin homer
exec "$CARGO_TARGET_DIR/debug/homer" demo "$@"
