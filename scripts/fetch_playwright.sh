#!/usr/bin/env bash
# Installs playwright-core (npm, Apache-2.0) into .cache/playwright/ for the browser test of
# `homer prompt` (tests/browser/). Idempotent: does nothing when the pinned version is there.
# playwright-core brings no browser of its own: the test drives Debian's chromium (/usr/bin/chromium,
# installed by .ci/run). Without node/npm this step only warns; the browser test then skips, or fails
# where HOMER_REQUIRE_BROWSER=1 (scripts/test.sh).
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
version="1.65.2"
dest="$root/.cache/playwright"
pkg="$dest/node_modules/playwright-core/package.json"
if [[ -f "$pkg" ]] && grep -q "\"version\": \"$version\"" "$pkg"; then
    echo "playwright-core $version already at $dest"
    exit 0
fi
if ! command -v npm >/dev/null; then
    echo "fetch_playwright: npm not found; the browser test of homer prompt will not run" >&2
    exit 0
fi
mkdir -p "$dest"
npm install --prefix "$dest" --no-save --no-audit --no-fund --no-package-lock --loglevel=error \
    "playwright-core@$version"
echo "playwright-core $version installed at $dest"
