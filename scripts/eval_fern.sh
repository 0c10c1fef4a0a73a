#!/usr/bin/env bash
# LLFF fern at 504×378 (images_8), every 8th view held out (the scene loader's LLFF rule):
# trains 3DGS for STEPS steps (7000 by default) or until TIME_LIMIT seconds, then prints steps,
# wall time and held-out PSNR/SSIM from OUT/metrics.json.
#
#   scripts/eval_fern.sh [SCENE_DIR] [OUT_DIR]
#   env: STEPS=7000 TIME_LIMIT=0 MAX_SPLATS=150000 CONFIG=configs/default.toml DEVICE=auto (cpu|gpu)
# The splat cap keeps a 7k-step run near an hour on two CPU cores; 504×378 views need no more.
set -euo pipefail
# The shared build directory (CI and the other scripts build there; a plain target/ would rebuild burn).
source "$(dirname "$0")/env.sh"
SCENE=${1:-../shared/data/llff_fern}
OUT=${2:-/tmp/homer_fern}
STEPS=${STEPS:-7000}
TIME_LIMIT=${TIME_LIMIT:-0}
MAX_SPLATS=${MAX_SPLATS:-150000}
CONFIG=${CONFIG:-configs/default.toml}
DEVICE=${DEVICE:-auto}
BIN=${HOMER:-$(homer_bin gpu)}
[ -x "$BIN" ] || homer_cargo gpu build --bin homer
start=$(date +%s)
"$BIN" --config "$CONFIG" --set gs.time_limit_s="$TIME_LIMIT" --set gs.max_splats="$MAX_SPLATS" \
  train --backend gs --device "$DEVICE" --scene "$SCENE" --images images_8 --out "$OUT" --steps "$STEPS"
end=$(date +%s)
python3 - "$OUT/metrics.json" "$((end - start))" <<'PY'
import json, sys
m = json.load(open(sys.argv[1]))
print(f"fern 504x378: {m['steps']} steps, {m['splats']} splats, train {m['train_seconds']:.0f} s "
      f"(wall {sys.argv[2]} s, {m['seconds_per_step']*1000:.0f} ms/step), "
      f"held-out PSNR {m['psnr']:.2f} dB SSIM {m['ssim']:.4f} over {m['test_views']} views")
PY
