#!/usr/bin/env bash
# Removal on real photographs against their true background: a "phantom object" (a 3D box placed in the
# scene and projected into every view through the poses) is painted in and removed again; the photograph is
# the ground truth (benches/phantom.rs has the protocol). Prints, per inpainter (PatchMatch, MI-GAN) and fill
# mode (per-view, warping propagation, + background from other views), PSNR inside the mask, SSIM inside its
# bounding box and seconds per view, for ../shared/data/llff_fern and ../shared/data/dtu_scan24.
# Usage: scripts/eval_phantom.sh [SCENE_DIR ...]   (extra: PHANTOM_ARGS="--views 24 --size 0.25")
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/env.sh
DATA="${DATA:-$(cd .. && pwd)/shared/data}"
scenes=("$@")
[[ ${#scenes[@]} -gt 0 ]] || scenes=("$DATA/llff_fern" "$DATA/dtu_scan24")
# In the tests' build (scripts/features.sh): a benchmark target replaces no binary, and the burn build is reused.
homer_cargo gpu build --profile dev --bench phantom --locked
for scene in "${scenes[@]}"; do
  # shellcheck disable=SC2086
  homer_cargo gpu bench --profile dev --bench phantom --locked -- "$scene" ${PHANTOM_ARGS:-}
  echo
done
