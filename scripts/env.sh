# Sourced by the other scripts: where the build goes and where the fetched libraries are.
# A persistent target directory outside the clone lets CI and repeated runs reuse the (long) burn build.
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$HOME/.cache/homer-target}"
if [ -z "${ORT_DYLIB_PATH:-}" ]; then
  for lib in "$ROOT"/.cache/onnxruntime/libonnxruntime.so*; do
    [ -f "$lib" ] && export ORT_DYLIB_PATH="$lib" && break
  done
fi
export XDG_RUNTIME_DIR="${XDG_RUNTIME_DIR:-/tmp}"
