#!/usr/bin/env bash
# The end-to-end box benchmark on real photographs (issue 27): for each scene, a phantom box is placed in 3D
# and painted into every training view (benches/phantom_scene.rs), `homer train --prompts` removes it from a
# prompt on one view (HoMM masks, fills, splats trained on the result), and the held-out views, which keep
# their photographs, are scored against them in both protocols: the full image and the box's mask box
# (PSNR, SSIM, LPIPS, FID/KID). Prints one row per scene and protocol; every run's files stay under OUT_DIR
# (no before/after video: `--no-video`, since 2026-12-24).
#
#   scripts/eval_removal_box.sh [OUT_DIR] [SCENE_DIR[@SIZE] ...]
#   env: STEPS=2000 MAX_SPLATS=30000 BACKEND=gs SIZE=0.25 EXTRA="--set ..." (e.g. --set inpaint.method=patchmatch)
#   The NeRF rows in docs/BENCHMARKS.md: BACKEND=nerf EXTRA="--config configs/fast.toml" (the NeRF's preset
#   for CPUs; its nerfacto-sized defaults do not converge in 2000 steps on dtu_scan24).
#   ORACLE=1: the bound instead: the same scenes with the training views' photographs left unpainted
#   (OUT/<scene>-oracle), trained without removal, scored the same way; then the box FID's floor
#   (benches/box_fid_floor.rs: held-out box crops against other photographs' box crops).
# SIZE is the box's side as a fraction of its depth (per scene after `@`). Default scenes (only read):
# ../shared/data/llff_fern@0.25 and ../shared/data/dtu_scan24@0.12 (there the box sits on the building itself,
# and at 0.25 it hides 43 % of every view: see docs/BENCHMARKS.md).
set -euo pipefail
cd "$(dirname "$0")/.."
OUT=${1:-/tmp/homer_removal_box}
shift || true
STEPS=${STEPS:-2000}
MAX_SPLATS=${MAX_SPLATS:-30000}
BACKEND=${BACKEND:-gs}
SIZE=${SIZE:-0.25}
ORACLE=${ORACLE:-0}
source scripts/env.sh
DATA="${DATA:-$(cd .. && pwd)/shared/data}"
scenes=("$@")
[[ ${#scenes[@]} -gt 0 ]] || scenes=("$DATA/llff_fern@0.25" "$DATA/dtu_scan24@0.12")
BIN=${HOMER:-$(homer_bin gpu)}
[ -x "$BIN" ] || homer_cargo gpu build --locked --bin homer
homer_cargo gpu build --locked --profile dev --bench phantom_scene
[ "$ORACLE" = 1 ] && homer_cargo gpu build --locked --profile dev --bench box_fid_floor
runs=()
for entry in "${scenes[@]}"; do
  scene=${entry%@*}
  size=$SIZE
  [ "$scene" = "$entry" ] || size=${entry##*@}
  name=$(basename "$scene")
  run="$OUT/$name"
  generate=(--size "$size")
  removal=()
  if [ "$ORACLE" = 1 ]; then
    run="$OUT/$name-oracle"
    generate+=(--oracle)
  fi
  if [ ! -f "$run/prompts.json" ]; then
    homer_cargo gpu bench --locked --profile dev --bench phantom_scene -- "$scene" "$run" "${generate[@]}"
  fi
  [ "$ORACLE" = 1 ] || removal=(--prompts "$run/prompts.json")
  start=$(date +%s)
  # shellcheck disable=SC2086 # EXTRA carries several flags
  "$BIN" --set gs.max_splats="$MAX_SPLATS" ${EXTRA:-} train --backend "$BACKEND" --scene "$run/scene" \
    "${removal[@]}" --steps "$STEPS" --no-video --out "$run/$BACKEND" >"$run/$BACKEND.log" 2>&1 \
    || { echo "training on $name failed: see $run/$BACKEND.log" >&2; exit 1; }
  echo "$name: $(( $(date +%s) - start )) s" >&2
  runs+=("$run/$BACKEND")
done
python3 - "${runs[@]}" <<'PY'
import json, os, sys
fmt = lambda v, d: "—" if v is None else f"{v:.{d}f}"
print(f"{'scene':14} {'protocol':9} {'PSNR':>6} {'SSIM':>6} {'LPIPS':>6} {'FID':>7} {'KID':>7}  steps")
for run in sys.argv[1:]:
    m = json.load(open(os.path.join(run, "metrics.json")))
    s = m["scores"]
    name = os.path.basename(os.path.dirname(run)).removesuffix("-oracle")
    print(f"{name:14} {'full':9} {fmt(s['mean_psnr'],2):>6} {fmt(s['mean_ssim'],4):>6} {fmt(s.get('mean_lpips'),4):>6} "
          f"{fmt(s['fid_full'].get('fid'),1):>7} {fmt(s['fid_full'].get('kid'),4):>7}  {m['steps']}")
    print(f"{'':14} {'box':9} {fmt(s.get('mean_bbox_psnr'),2):>6} {fmt(s.get('mean_bbox_ssim'),4):>6} "
          f"{fmt(s.get('mean_bbox_lpips'),4):>6} {fmt(s['fid_bbox'].get('fid'),1):>7} {fmt(s['fid_bbox'].get('kid'),4):>7}")
PY
if [ "$ORACLE" = 1 ]; then
  for run in "${runs[@]}"; do
    scene_dir="$(dirname "$run")/scene"
    echo "$(basename "$(dirname "$run")"): $(homer_cargo gpu bench --locked --profile dev --bench box_fid_floor \
      -- "$scene_dir" 2>/dev/null | tail -n 1)"
  done
fi
