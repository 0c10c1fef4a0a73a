#!/usr/bin/env bash
# HoMM on DTU scan24: prompts on one view only, built from that view's label mask (its box and a
# few interior points, `homer masks --prompt-from-mask`), propagated to all 49 views; prints the
# mean and worst IoU of the propagated masks against the other 48 views' label masks.
#
# Usage: scripts/eval_dtu_masks.sh [SCENE_DIR] [SOURCE_VIEW] [extra homer args, e.g. --set homm.matcher=xfeat]
# KEEP=DIR keeps the run's folder (masks, summary.json, log) there.
# Needs the `homer` binary: $HOMER, else $CARGO_TARGET_DIR/debug/homer, else target/debug/homer
# (build it with `cargo build`).
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
SCENE="${1:-/work/shared/data/dtu_scan24}"
SOURCE="${2:-000000.png}"
shift $(( $# > 2 ? 2 : $# ))
HOMER="${HOMER:-${CARGO_TARGET_DIR:-$ROOT/target}/debug/homer}"
if [[ ! -x "$HOMER" ]]; then
  echo "homer binary not found at $HOMER (cargo build, or set HOMER)" >&2
  exit 1
fi
OUT="$(mktemp -d)"
trap '[ -n "${KEEP:-}" ] && cp -r "$OUT" "$KEEP"; rm -rf "$OUT"' EXIT
start=$(date +%s.%N)
"$HOMER" masks --scene "$SCENE" --prompt-from-mask "$SOURCE" --all-views --evaluate --out "$OUT" "$@" \
  2> "$OUT/log.txt" | tee "$OUT/result.txt"
end=$(date +%s.%N)
python3 - "$OUT/masks/summary.json" "$start" "$end" <<'PY'
import json, sys
s = json.load(open(sys.argv[1]))
e = s["evaluation"]
views = s["views"]
flagged = [v["view"] for v in views if v["homography"].get("kind") == "fallback"]
print(f"source view {s['source_view']}, matcher {s['matcher']}, segmenter {s['segmenter']}")
print(f"IoU over {len(e['per_view'])} views: mean {e['mean']:.4f}, worst {e['worst']:.4f} ({e['worst_view']})")
low = sorted(e["per_view"], key=lambda p: p[1])[:5]
print("lowest:", ", ".join(f"{n} {v:.3f}" for n, v in low))
print(f"homography fallbacks: {len(flagged)} {flagged}")
n = len(views)
print(f"wall time {float(sys.argv[3]) - float(sys.argv[2]):.1f} s for {n} views; "
      f"mean matching {sum(v['matching_ms'] for v in views)/n:.0f} ms, segmentation {sum(v['segmentation_ms'] for v in views)/n:.0f} ms per view")
PY
