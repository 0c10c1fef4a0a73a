#!/usr/bin/env bash
# Fetches the ONNX Runtime shared library that `ort` (load-dynamic) needs, from the PyPI wheel
# onnxruntime==1.32.0, into <repo>/.cache/onnxruntime/. Idempotent: does nothing when the library
# is already there. Debian ships no ONNX Runtime; the wheel needs only glibc >= 2.28 and libstdc++.
#
# Usage: scripts/fetch_onnxruntime.sh            (then homer finds it without ORT_DYLIB_PATH)
set -euo pipefail
VERSION=1.32.0
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
DEST="$ROOT/.cache/onnxruntime"
LIB="$DEST/libonnxruntime.so.$VERSION"
if [[ -f "$LIB" ]]; then
  echo "$LIB"
  exit 0
fi
mkdir -p "$DEST"
WORK="$(mktemp -d)"
trap 'rm -rf "$WORK"' EXIT
python3 -m pip download --quiet --no-deps --only-binary=:all: \
  --platform manylinux_2_28_x86_64 --python-version 3.11 \
  "onnxruntime==$VERSION" -d "$WORK"
WHEEL="$(ls "$WORK"/onnxruntime-"$VERSION"-*.whl | head -n1)"
python3 - "$WHEEL" "$WORK" <<'PY'
import sys, zipfile
wheel, out = sys.argv[1], sys.argv[2]
with zipfile.ZipFile(wheel) as z:
    names = [n for n in z.namelist() if n.startswith("onnxruntime/capi/libonnxruntime.so")]
    if not names:
        sys.exit(f"{wheel}: no onnxruntime/capi/libonnxruntime.so* inside")
    for n in names:
        z.extract(n, out)
PY
cp "$WORK/onnxruntime/capi/libonnxruntime.so.$VERSION" "$DEST/.tmp-lib"
mv "$DEST/.tmp-lib" "$LIB"
ln -sf "libonnxruntime.so.$VERSION" "$DEST/libonnxruntime.so"
echo "$LIB"
