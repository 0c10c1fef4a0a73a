#!/usr/bin/env bash
# The prepared GPU check (device tool, or any machine with a GPU): builds with `--features gpu`,
# checks the GPU kernels against the CPU ones, times a NeRF step on the GPU against rays per batch,
# then trains the NeRF on LLFF fern (504×378, every 8th view held out) on the GPU and prints steps,
# s/step (forward, backward, Adam), held-out PSNR/SSIM/LPIPS and the adapter from the run record.
# What has GPU kernels today: the NeRF's hash encoding (and burn's own ops for its MLPs); the splat
# trainer runs on the CPU only, so it is not timed here.
#
#   scripts/gpu_bench.sh [FERN_DIR]      env: STEPS=5000 RAYS=4096 CONFIG=configs/default.toml
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/env.sh
FERN=${1:-../shared/data/llff_fern}
STEPS=${STEPS:-5000}
RAYS=${RAYS:-4096}
CONFIG=${CONFIG:-configs/default.toml}
start=$(date +%s)
cargo build --features gpu --bin homer
echo "build: $(( $(date +%s) - start )) s"
nvidia-smi --query-gpu=name,memory.total --format=csv,noheader 2>/dev/null || true
cargo test --features gpu --lib hash_gpu -- --nocapture 2>&1 | grep -E "gpu vs cpu|test result"
NERF_BENCH_QUICK=1 NERF_BENCH_DEVICE=gpu cargo bench --profile dev --features gpu --bench nerf_step
BIN=$CARGO_TARGET_DIR/debug/homer
OUT=$(mktemp -d)/fern
[ -d "$FERN" ] || { echo "gpu_bench: no fern at $FERN" >&2; exit 1; }
t0=$(date +%s)
"$BIN" --config "$CONFIG" --set nerf.rays_per_batch="$RAYS" \
  train --backend nerf --device gpu --scene "$FERN" --images images_8 --out "$OUT" --steps "$STEPS"
echo "fern: wall $(( $(date +%s) - t0 )) s"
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
