#!/usr/bin/env bash
# Prints the inpainting evaluation: PSNR inside the mask against exact ground truth for per-view
# inpainting, warping propagation and propagation + background from other views, on generated
# scenes (planar with exact homographies; 3D with HoMM's estimates), and seconds per view.
# Uses the dev profile (the project's only profile). Usage: scripts/eval_inpaint.sh
set -euo pipefail
cd "$(dirname "$0")/.."
# The shared build directory's featureless build (scripts/features.sh): the tests' GPU build stays.
source scripts/env.sh
homer_cargo gpu bench --profile dev --bench inpaint
