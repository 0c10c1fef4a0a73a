# Sourced by the other scripts: where the build goes and where the fetched libraries are.
# A persistent target directory outside the clone lets CI and repeated runs reuse the (long) burn build.
# $CARGO_TARGET_DIR is the `--features gpu` build's (the tests', CI's); the featureless build goes in
# $CARGO_TARGET_DIR/cpu (scripts/features.sh decides which feature set a script builds).
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$HOME/.cache/homer-target}"
source "$ROOT/scripts/features.sh"
if [ -z "${ORT_DYLIB_PATH:-}" ]; then
  for lib in "$ROOT"/.cache/onnxruntime/libonnxruntime.so*; do
    [ -f "$lib" ] && export ORT_DYLIB_PATH="$lib" && break
  done
fi
export XDG_RUNTIME_DIR="${XDG_RUNTIME_DIR:-/tmp}"
