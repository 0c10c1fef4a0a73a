#!/usr/bin/env bash
# The prepared GPU check (device tool, or any machine with a GPU): builds with `--features gpu`,
# checks the GPU kernels against the CPU ones, times a splat step and a NeRF step on the GPU, then
#   1. trains 3DGS on LLFF fern (504×378, every 8th view held out) for 7000 steps on the GPU
#      (issue 12's target: ≤ 90 s, PSNR ≥ 26 dB),
#   2. runs the generated 60-view 1008×567 removal end to end (`homer demo`, whose splat training
#      takes the GPU by itself: `--device auto`) (target ≤ 3 min),
#   3. trains the NeRF on fern on the GPU,
# and prints steps, s/step, the stages' times, peak memory and the held-out scores.
#
#   scripts/gpu_bench.sh [FERN_DIR]
#   env: GS_STEPS=7000 NERF_STEPS=5000 RAYS=4096 VIEWS=60 ONLY="kernels gs demo nerf"
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/env.sh
FERN=${1:-../shared/data/llff_fern}
GS_STEPS=${GS_STEPS:-7000}
NERF_STEPS=${NERF_STEPS:-5000}
RAYS=${RAYS:-4096}
VIEWS=${VIEWS:-60}
ONLY=${ONLY:-kernels gs demo nerf}
want() { [[ " $ONLY " == *" $1 "* ]]; }
start=$(date +%s)
cargo build --features gpu --bin homer
echo "build: $(( $(date +%s) - start )) s"
nvidia-smi --query-gpu=name,memory.total --format=csv,noheader 2>/dev/null || true
BIN=$CARGO_TARGET_DIR/debug/homer
# Peak resident memory of a command (GNU time) where it is installed.
timed() { if [ -x /usr/bin/time ]; then /usr/bin/time -f "peak host memory %M KiB" "$@"; else "$@"; fi; }
gpu_peak() { nvidia-smi --query-gpu=memory.used --format=csv,noheader 2>/dev/null || true; }
if want kernels; then
  cargo test --features gpu --lib -- hash_gpu project_gpu sort_gpu loss_gpu --nocapture 2>&1 \
    | grep -E "gpu vs cpu|backward|statistic|native|relative error|test result"
  GS_BENCH_DEVICE=gpu cargo bench --profile dev --features gpu --bench gs_step
  GS_BENCH_RENDER=1 GS_BENCH_DEVICE=gpu cargo bench --profile dev --features gpu --bench gs_step
  GS_BENCH_LOSS=1 GS_BENCH_DEVICE=gpu cargo bench --profile dev --features gpu --bench gs_step
  NERF_BENCH_QUICK=1 NERF_BENCH_DEVICE=gpu cargo bench --profile dev --features gpu --bench nerf_step
fi
[ -d "$FERN" ] || { echo "gpu_bench: no fern at $FERN" >&2; exit 1; }
if want gs; then
  OUT=$(mktemp -d)/fern_gs
  DEVICE=gpu STEPS=$GS_STEPS HOMER=$BIN timed scripts/eval_fern.sh "$FERN" "$OUT"
  gpu_peak
fi
if want demo; then
  OUT=$(mktemp -d)/demo
  t0=$(date +%s)
  timed "$BIN" demo --out "$OUT" --views "$VIEWS" --width 1008 --height 567 >"$OUT.log" 2>&1 \
    || { tail -20 "$OUT.log"; exit 1; }
  echo "demo ${VIEWS} views 1008x567: wall $(( $(date +%s) - t0 )) s"
  tail -3 "$OUT.log"
  python3 - "$OUT/gs/run.json" <<'PY'
import json, sys
r = json.load(open(sys.argv[1]))
m = r["metrics"]
print(f"device: {m.get('device')}; held-out PSNR {m.get('psnr')}, SSIM {m.get('ssim')}, "
      f"LPIPS {m.get('lpips')}, splats {m.get('splats')}")
print("stages:", {s["stage"]: round(s["seconds"], 1) for s in r["timings"]})
PY
fi
if want nerf; then
  OUT=$(mktemp -d)/fern
  t0=$(date +%s)
  "$BIN" --config configs/default.toml --set nerf.rays_per_batch="$RAYS" \
    train --backend nerf --device gpu --scene "$FERN" --images images_8 --out "$OUT" --steps "$NERF_STEPS"
  echo "fern nerf: wall $(( $(date +%s) - t0 )) s"
  python3 - "$OUT" <<'PY'
import json, sys
m = json.load(open(sys.argv[1] + "/metrics.json"))
r = json.load(open(sys.argv[1] + "/run.json"))
t = m["step_times"]
print(f"device: {r['metrics'].get('device')}")
print(f"{m['steps']} steps of {m['rays_per_batch']} rays in {m['train_seconds']:.0f} s "
      f"({m['seconds_per_step']:.3f} s/step: forward {t['sample_and_forward']:.3f}, backward "
      f"{t['backward']:.3f}, Adam {t['optimizer']:.3f}); held-out PSNR {m['psnr']:.2f} dB, "
      f"SSIM {m['ssim']:.4f}, LPIPS {m.get('lpips')}")
print("stages:", {s["stage"]: round(s["seconds"], 1) for s in r["timings"]})
PY
fi
