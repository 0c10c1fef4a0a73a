#!/usr/bin/env bash
# Times `homer synth` on the default scene (24 training + 8 test views, 320×240) and on a larger
# one, printing the generate and write stage times from each run record. Builds in the project's
# single (dev, optimised) profile.
set -euo pipefail
cd "$(dirname "$0")/.."
# The shared build directory (CI and the other scripts build there; a plain target/ would rebuild burn).
source scripts/env.sh
# The featureless build, in its own directory (scripts/features.sh): the tests' GPU build stays.
homer_cargo cpu build --quiet --bin homer
bin="$(homer_bin cpu)"
tmp="$(mktemp -d)"
trap 'rm -rf "$tmp"' EXIT
run() {
    local label="$1"
    shift
    # CPU time too: on a shared machine the wall time says more about the neighbours.
    local TIMEFORMAT="%U s user + %S s system CPU"
    local cpu
    cpu="$( { time "$bin" synth --out "$tmp/$label" "$@" 2>/dev/null; } 2>&1 )"
    python3 - "$tmp/$label/run.json" "$label" <<'PY'
import json, sys
record = json.load(open(sys.argv[1]))
t = {s["stage"]: s["seconds"] for s in record["timings"]}
c = record["config"]["synth"]
print(f"{sys.argv[2]:>10}: {c['views']}+{c['test_views']} views {c['width']}x{c['height']}, "
      f"{c['objects']} objects: generate {t['generate']:.2f} s, write {t['write']:.2f} s (wall)")
PY
    echo "            whole run: $cpu"
}
echo "cores: $(nproc), load average: $(cut -d" " -f1-3 /proc/loadavg)"
run default
run objects3 --objects 3 --seed 4
run large --views 40 --width 640 --height 480 --set synth.test_views=10
