#!/usr/bin/env bash
# The NeRF backend on a generated scene (24 training + 8 held-out views, 320×240, no objects)
# or on LLFF fern at 504×378 (images_8, every 8th view held out): trains with CONFIG for STEPS
# steps or until TIME_LIMIT seconds, then prints steps, wall time, per-phase step time and
# held-out PSNR/SSIM from OUT/metrics.json, and the training curve from OUT/run.json.
#
#   scripts/eval_nerf.sh synth|fern [OUT_DIR]
#   env: STEPS=2000 TIME_LIMIT=0 CONFIG=configs/fast.toml SEED=0 FERN=../shared/data/llff_fern
set -euo pipefail
cd "$(dirname "$0")/.."
# The shared build directory (CI and the other scripts build there; a plain target/ would rebuild burn).
source scripts/env.sh
WHAT=${1:?usage: scripts/eval_nerf.sh synth|fern [OUT_DIR]}
OUT=${2:-/tmp/homer_nerf_$WHAT}
STEPS=${STEPS:-2000}
TIME_LIMIT=${TIME_LIMIT:-0}
CONFIG=${CONFIG:-configs/fast.toml}
SEED=${SEED:-0}
BIN=${HOMER:-$(homer_bin gpu)}
[ -x "$BIN" ] || homer_cargo gpu build --bin homer
rm -rf "$OUT"
case "$WHAT" in
  synth)
    "$BIN" synth --out "$OUT/scene" --objects 0 --seed "$SEED"
    SCENE=("--scene" "$OUT/scene") ;;
  fern) SCENE=("--scene" "${FERN:-../shared/data/llff_fern}" "--images" "images_8") ;;
  *) echo "unknown scene $WHAT (synth or fern)" >&2; exit 2 ;;
esac
start=$(date +%s)
"$BIN" --config "$CONFIG" --set nerf.time_limit_s="$TIME_LIMIT" \
  train --backend nerf "${SCENE[@]}" --out "$OUT/nerf" --steps "$STEPS"
end=$(date +%s)
python3 - "$OUT/nerf" "$((end - start))" "$WHAT" <<'PY'
import json, sys
m = json.load(open(sys.argv[1] + "/metrics.json"))
r = json.load(open(sys.argv[1] + "/run.json"))
t = m["step_times"]
print(f"{sys.argv[3]}: {m['steps']} steps of {m['rays_per_batch']} rays, train {m['train_seconds']:.0f} s "
      f"(wall {sys.argv[2]} s incl. test renders; {m['seconds_per_step']:.2f} s/step: forward "
      f"{t['sample_and_forward']:.2f}, backward {t['backward']:.2f}, Adam {t['optimizer']:.2f}), "
      f"held-out PSNR {m['psnr']:.2f} dB SSIM {m['ssim']:.4f} over {m['test_views']} views")
h = r["metrics"]["history"]
print("training-batch PSNR (EMA):", " ".join(f"{e['step']}:{e['psnr']:.1f}" for e in h if e["step"] % 200 == 0))
PY
