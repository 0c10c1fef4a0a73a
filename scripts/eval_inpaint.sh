#!/usr/bin/env bash
# Prints the inpainting evaluation: PSNR inside the mask against exact ground truth for per-view
# inpainting, warping propagation and propagation + background from other views, on generated
# scenes (planar with exact homographies; 3D with HoMM's estimates), and seconds per view.
# Uses the dev profile (the project's only profile). Usage: scripts/eval_inpaint.sh
set -euo pipefail
cd "$(dirname "$0")/.."
cargo bench --profile dev --bench inpaint
