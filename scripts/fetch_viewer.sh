#!/usr/bin/env bash
# Installs the splat renderer `homer view` serves into .cache/viewer/: Spark (@sparkjsdev/spark, npm,
# MIT, World Labs' three.js Gaussian-splat renderer; reads .ply, .spz and .splat) and its peer
# dependency three.js (npm, MIT). The page loads both from the homer server itself (an import map
# pointing at /vendor/...), so viewing works offline: Spark's bundle inlines its WebAssembly and
# workers and imports nothing but `three`. Idempotent: does nothing when the pinned versions are
# there. Without node/npm this step only warns; `homer view` then says to run scripts/setup.sh and
# the viewer's browser test skips, or fails where HOMER_REQUIRE_BROWSER=1 (scripts/test.sh).
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
spark="2.4.0"
three="0.187.0"
dest="${HOMER_VIEWER_DIR:-$root/.cache/viewer}"
have() { [[ -f "$dest/node_modules/$1/package.json" ]] && grep -q "\"version\": \"$2\"" "$dest/node_modules/$1/package.json"; }
if have @sparkjsdev/spark "$spark" && have three "$three"; then
    echo "viewer (spark $spark, three $three) already at $dest"
    exit 0
fi
if ! command -v npm >/dev/null; then
    echo "fetch_viewer: npm not found; homer view will not run (needs $dest)" >&2
    exit 0
fi
mkdir -p "$dest"
npm install --prefix "$dest" --no-save --no-audit --no-fund --no-package-lock --loglevel=error \
    "@sparkjsdev/spark@$spark" "three@$three"
echo "viewer (spark $spark, three $three) installed at $dest"
