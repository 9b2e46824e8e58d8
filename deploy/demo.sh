#!/usr/bin/env bash
# `make demo`: the whole system on its defaults, on this machine. A server on
# a free loopback port with a fresh database, the agent driving the simulated
# corridor and streaming its frames to it, then the session read back over
# REST, and the server stopped cleanly.
set -euo pipefail
BUILD=${1:-build}
OUT=$BUILD/demo
mkdir -p "$OUT"
rm -f "$OUT"/sonomap.db* "$OUT"/spool.db* "$OUT"/server.log

"$BUILD"/bin/sonomap-server --db "$OUT/sonomap.db" --listen 127.0.0.1:0 >"$OUT/server.log" 2>&1 &
server=$!
trap 'kill "$server" 2>/dev/null || true' EXIT
for _ in $(seq 1 100); do grep -q "listening on" "$OUT/server.log" && break; sleep 0.1; done
port=$(sed -n 's|^listening on http://127.0.0.1:\([0-9]*\)$|\1|p' "$OUT/server.log")
[[ -n $port ]] || { echo "demo: the server did not start:"; cat "$OUT/server.log"; exit 1; }
echo "demo: sonomap-server on http://127.0.0.1:$port (database $OUT/sonomap.db)"

"$BUILD"/bin/sonomap-agent simulate --scenario robot_agent/scenarios/corridor-3src.json \
  --server "ws://127.0.0.1:$port" --site corridor --robot demo-robot \
  --spool "$OUT/spool.db" --out "$OUT/frames.sonomap"

# A plain HTTP GET through bash's /dev/tcp (a fresh machine has no curl).
get() {
  exec 3<>"/dev/tcp/127.0.0.1/$port"
  printf 'GET %s HTTP/1.1\r\nHost: 127.0.0.1\r\nConnection: close\r\n\r\n' "$1" >&3
  sed '1,/^\r$/d' <&3
  exec 3<&-
}
echo "demo: GET /api/v1/sites/corridor/sessions"
get /api/v1/sites/corridor/sessions
echo "demo: the server's counters (GET /metrics):"
get /metrics | grep -E '^sonomap_(frames|sessions)_[a-z_]+ '
kill -TERM "$server"
wait "$server" || true
trap - EXIT
echo "demo: done. Frames also in $OUT/frames.sonomap (sonomap-agent frames --file ... --csv)."
