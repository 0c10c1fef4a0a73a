#!/usr/bin/env bash
# Installs @playcanvas/splat-transform (npm, MIT) into .cache/splat-transform/ for the export tests
# (src/field/gs/export/, tests/export_cli.rs): an independent reader of .splat, .spz and compressed
# PLY that converts homer's files back to a plain PLY to compare against. Idempotent: does nothing when
# the pinned version is there. Without node/npm this step only warns; the tests then skip, or fail
# where HOMER_REQUIRE_NODE_TOOLS=1 (scripts/test.sh).
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
version="3.10.2"
dest="$root/.cache/splat-transform"
pkg="$dest/node_modules/@playcanvas/splat-transform/package.json"
if [[ -f "$pkg" ]] && grep -q "\"version\": \"$version\"" "$pkg"; then
    echo "splat-transform $version already at $dest"
    exit 0
fi
if ! command -v npm >/dev/null; then
    echo "fetch_splat_transform: npm not found; the export tests against splat-transform will not run" >&2
    exit 0
fi
mkdir -p "$dest"
# --engine-strict off: the package asks for node 22 but its readers and the CLI's conversion run on
# Debian's node 20 (checked by the export tests).
npm install --prefix "$dest" --no-save --no-audit --no-fund --no-package-lock --loglevel=error \
    "@playcanvas/splat-transform@$version"
echo "splat-transform $version installed at $dest"
