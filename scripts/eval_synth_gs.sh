#!/usr/bin/env bash
# 3DGS on a generated scene without objects (24 training + 8 held-out views, 320×240): trains
# with configs/fast.toml (1500 steps unless STEPS), then prints steps, wall time and held-out
# PSNR/SSIM from OUT/metrics.json.
#
#   scripts/eval_synth_gs.sh [OUT_DIR]     env: STEPS=1500 SEED=0
set -euo pipefail
cd "$(dirname "$0")/.."
# The shared build directory (CI and the other scripts build there; a plain target/ would rebuild burn).
source scripts/env.sh
OUT=${1:-/tmp/homer_synth_gs}
STEPS=${STEPS:-1500}
SEED=${SEED:-0}
BIN=${HOMER:-$(homer_bin gpu)}
[ -x "$BIN" ] || homer_cargo gpu build --bin homer
rm -rf "$OUT"
"$BIN" synth --out "$OUT/scene" --objects 0 --seed "$SEED"
start=$(date +%s)
"$BIN" --config configs/fast.toml train --backend gs --scene "$OUT/scene" --out "$OUT/gs" --steps "$STEPS"
end=$(date +%s)
python3 - "$OUT/gs/metrics.json" "$((end - start))" <<'PY'
import json, sys
m = json.load(open(sys.argv[1]))
print(f"generated 320x240: {m['steps']} steps, {m['splats']} splats, train {m['train_seconds']:.0f} s "
      f"(wall {sys.argv[2]} s, {m['seconds_per_step']*1000:.0f} ms/step), "
      f"held-out PSNR {m['psnr']:.2f} dB SSIM {m['ssim']:.4f} over {m['test_views']} views")
PY
