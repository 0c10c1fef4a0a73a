#!/usr/bin/env bash
# Splat initialisation on the real scenes (issue 14): llff_fern (504×378, every 8th view held out)
# from its COLMAP points, from homer's triangulated points and from random points, and dtu_scan24
# (400×300, poses only) triangulated vs random; each trained STEPS steps (default schedule, scaled
# to the run) under a MAX_SPLATS cap. Prints point counts, reprojection error, triangulation time
# and held-out PSNR/SSIM per run. Runs in parallel (JOBS at a time).
#
#   scripts/eval_init.sh [OUT_DIR]     env: STEPS=600 MAX_SPLATS=30000 JOBS=5 EXTRA="--set ..."
#                                      ONLY="fern_sparse dtu_random" (a subset of the runs)
set -euo pipefail
cd "$(dirname "$0")/.."
OUT=${1:-/tmp/homer_init}
STEPS=${STEPS:-600}
MAX_SPLATS=${MAX_SPLATS:-30000}
JOBS=${JOBS:-5}
source scripts/env.sh
BIN=${HOMER:-$(homer_bin gpu)}
[ -x "$BIN" ] || homer_cargo gpu build --bin homer
FERN="../shared/data/llff_fern --images images_8"
DTU="../shared/data/dtu_scan24"
runs=(
  "fern_sparse|$FERN|sparse"
  "fern_triangulate|$FERN|triangulate"
  "fern_random|$FERN|random"
  "dtu_triangulate|$DTU|triangulate"
  "dtu_random|$DTU|random"
)
if [ -n "${ONLY:-}" ]; then
  chosen=()
  for r in "${runs[@]}"; do
    for o in $ONLY; do [ "${r%%|*}" = "$o" ] && chosen+=("$r"); done
  done
  runs=("${chosen[@]}")
fi
mkdir -p "$OUT"
for r in "${runs[@]}"; do
  IFS='|' read -r name scene init <<<"$r"
  # shellcheck disable=SC2086 # the scene string carries its --images flag
  "$BIN" --set gs.init="$init" --set gs.max_splats="$MAX_SPLATS" ${EXTRA:-} train --backend gs \
    --scene $scene --out "$OUT/$name" --steps "$STEPS" >"$OUT/$name.log" 2>&1 &
  while [ "$(jobs -rp | wc -l)" -ge "$JOBS" ]; do sleep 5; done
done
wait
python3 - "$OUT" "${runs[@]}" <<'PY'
import json, sys, os
out = sys.argv[1]
print(f"{'run':18} {'points':>7} {'reproj px':>9} {'tri s':>6} {'splats':>7} {'PSNR':>6} {'SSIM':>6}")
for r in sys.argv[2:]:
    name = r.split('|')[0]
    run = json.load(open(os.path.join(out, name, 'run.json')))['metrics']
    p = run.get('points', {})
    st = p.get('stats', {})
    count = p.get('count', 0)
    print(f"{name:18} {count:>7} {st.get('mean_reprojection_px', float('nan')):>9.3f} "
          f"{st.get('seconds', float('nan')):>6.1f} {run['splats']:>7} {run['psnr']:>6.2f} {run['ssim']:>6.3f}")
PY
