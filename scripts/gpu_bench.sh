#!/usr/bin/env bash
# What one would run on a GPU machine. The Gaussian rasteriser and loss are burn custom ops
# with flex (CPU, rayon) kernels only — there is no CubeCL kernel yet — so a GPU box measures
# the same CPU path on its (many) cores; `--features gpu` only builds burn-wgpu, which nothing uses yet.
#
#   scripts/gpu_bench.sh [SCENE_DIR]     (default: a generated 320×240 scene)
set -euo pipefail
export CARGO_TARGET_DIR=${CARGO_TARGET_DIR:-target}
cargo build --features gpu --bin homer
cargo bench --profile dev --features gpu --bench gs_step
BIN=$CARGO_TARGET_DIR/debug/homer
SCENE=${1:-}
if [ -z "$SCENE" ]; then
  SCENE=$(mktemp -d)/synth
  "$BIN" synth --out "$SCENE" --objects 0
fi
OUT=$(mktemp -d)
time "$BIN" --config configs/fast.toml train --backend gs --scene "$SCENE" --out "$OUT" --steps 3000
python3 -c "import json,sys; m=json.load(open(sys.argv[1])); print(m['steps'], 'steps', m['psnr'], 'dB', m['seconds_per_step'], 's/step')" "$OUT/metrics.json"
