#!/usr/bin/env bash
# Issue 14's generated-scene measurement: `homer demo` on a generated capture written without sparse
# points (synth.points = 0, so poses only), once with homer's triangulated points (gs.init = auto) and
# once with random points, and the training-view PSNR curve of each run (from run.json's history),
# then the held-out scores. Defaults: 60 views at 1008×567 (SPIn-NeRF's size), 2000 steps.
#
#   scripts/eval_init_synth.sh [OUT_DIR]   env: VIEWS=60 WIDTH=1008 HEIGHT=567 STEPS=2000 JOBS=2 EXTRA="--set ..."
set -euo pipefail
cd "$(dirname "$0")/.."
OUT=${1:-/tmp/homer_init_synth}
VIEWS=${VIEWS:-60}
WIDTH=${WIDTH:-1008}
HEIGHT=${HEIGHT:-567}
STEPS=${STEPS:-2000}
JOBS=${JOBS:-2}
source scripts/env.sh
BIN=${HOMER:-$(homer_bin gpu)}
[ -x "$BIN" ] || homer_cargo gpu build --bin homer
mkdir -p "$OUT"
for init in auto random; do
  rm -rf "$OUT/$init"
  # shellcheck disable=SC2086 # EXTRA carries several --set flags
  "$BIN" --set synth.points=0 --set gs.init="$init" --set gs.steps="$STEPS" ${EXTRA:-} demo \
    --out "$OUT/$init" --views "$VIEWS" --width "$WIDTH" --height "$HEIGHT" >"$OUT/$init.log" 2>&1 &
  while [ "$(jobs -rp | wc -l)" -ge "$JOBS" ]; do sleep 5; done
done
wait
python3 - "$OUT" <<'PY'
import json, os, sys
out = sys.argv[1]
runs = {}
for init in ("auto", "random"):
    run = json.load(open(os.path.join(out, init, "gs", "run.json")))["metrics"]
    runs[init] = run
    print(f"{init:7} init: {run.get('init')}; points: {run.get('points', {}).get('source', '-')}")
    print(f"        held-out PSNR {run['psnr']:.2f} dB, SSIM {run['ssim']:.3f}, splats {run['splats']}")
print("training-view PSNR (running mean over the logging interval):")
print(f"{'step':>6} {'triangulated':>13} {'random':>8}")
curves = {k: {h['step']: h['psnr'] for h in r['history']} for k, r in runs.items()}
steps = sorted(set(curves['auto']) & set(curves['random']))
shown = steps[::max(1, len(steps) // 20)] + steps[-1:]
for step in sorted(set(shown)):
    print(f"{step:>6} {curves['auto'][step]:>13.2f} {curves['random'][step]:>8.2f}")
PY
