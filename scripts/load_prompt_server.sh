#!/usr/bin/env bash
# `homer prompt` under load and abuse (issue 28): builds homer, generates a small scene, starts the
# server on the loopback, runs scripts/load_prompt_server.py against it (200 clients for 60 s on the
# thumbnail and overlay endpoints, a one-byte-a-second client, bodies over the 1 MiB limit, clients
# that disconnect mid-reply) and prints its figures and the server's peak memory (VmHWM).
# Usage: scripts/load_prompt_server.sh [clients (200)] [seconds (60)]
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/env.sh
clients="${1:-200}"
seconds="${2:-60}"
homer_cargo gpu build --locked --bin homer
homer="$(homer_bin gpu)"
work="$(mktemp -d)"
trap 'kill "$pid" 2>/dev/null || true; rm -rf "$work"' EXIT
"$homer" synth --out "$work/scene" --views 6 --width 320 --height 240 --objects 1 --seed 3 >/dev/null
"$homer" prompt --scene "$work/scene" --out "$work/out" --port 0 >"$work/stdout" 2>"$work/log" &
pid=$!
for _ in $(seq 600); do
  grep -q '^open ' "$work/stdout" 2>/dev/null && break
  kill -0 "$pid" 2>/dev/null || { cat "$work/log" >&2; exit 1; }
  sleep 0.1
done
addr="$(sed -n 's#^open http://\([^/]*\)/.*#\1#p' "$work/stdout")"
echo "load: homer prompt on $addr (pid $pid), $(nproc) cores; $(head -1 "$work/stdout")"
status=0
python3 scripts/load_prompt_server.py "$addr" --clients "$clients" --seconds "$seconds" || status=$?
echo "load: server peak memory $(awk '/VmHWM/ {print $2, $3}' "/proc/$pid/status"), threads now $(awk '/Threads/ {print $2}' "/proc/$pid/status")"
kill -0 "$pid" 2>/dev/null || { echo "load: the server died" >&2; status=1; }
exit "$status"
