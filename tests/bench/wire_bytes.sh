#!/usr/bin/env bash
# Bytes on the agent link per frame, as the kernel counts them: a server and
# an agent in a network namespace of their own (root; `ip netns`), the agent
# streaming a simulated scenario, the namespace's loopback counting every
# byte both ways (TCP/IP headers and acks included). Two runs of different
# lengths on fresh sites; the difference of their bytes over the difference
# of their frames leaves out what a session costs once (upgrade, Hello with
# its map, end of session).
#
#   tests/bench/wire_bytes.sh [BUILD_DIR] [SCENARIO] [AGENT_BINARY]
#   e.g. tests/bench/wire_bytes.sh build robot_agent/scenarios/room-1src.json
# AGENT_BINARY: another agent (an older build) against this build's server.
set -euo pipefail
build=${1:-build}
scenario=${2:-robot_agent/scenarios/room-1src.json}
agent=${3:-$build/bin/sonomap-agent}
[[ $(id -u) == 0 ]] || { echo "wire_bytes: needs root (ip netns)" >&2; exit 2; }
ns=sonomap-wire-$$
dir=$(mktemp -d)
ip netns add "$ns"
cleanup() {
  ip netns pids "$ns" 2>/dev/null | xargs -r kill 2>/dev/null || true
  ip netns del "$ns" 2>/dev/null || true
  rm -rf "$dir"
}
trap cleanup EXIT
ip netns exec "$ns" ip link set lo up
ip netns exec "$ns" "$build/bin/sonomap-server" --db "$dir/sonomap.db" --listen 127.0.0.1:0 >"$dir/server.log" 2>&1 &
for _ in $(seq 1 100); do grep -q "listening on" "$dir/server.log" && break; sleep 0.1; done
port=$(sed -n 's|^listening on http://127.0.0.1:\([0-9]*\)$|\1|p' "$dir/server.log")
[[ -n $port ]] || { echo "wire_bytes: the server did not start:" >&2; cat "$dir/server.log" >&2; exit 1; }

lo_bytes() { ip netns exec "$ns" cat /sys/class/net/lo/statistics/tx_bytes; }
run() {  # seconds site -> "bytes frames"
  local before after frames
  before=$(lo_bytes)
  ip netns exec "$ns" "$agent" simulate --scenario "$scenario" --duration "$1" --server "ws://127.0.0.1:$port" \
    --site "$2" --robot r1 --spool "$dir/spool-$2.db" --quiet >"$dir/agent-$2.log" 2>&1
  after=$(lo_bytes)
  frames=$(sed -n 's|^\([0-9]*\) frames from .*|\1|p' "$dir/agent-$2.log")
  echo "$((after - before)) $frames"
}
read -r short_bytes short_frames < <(run 10 short)
read -r long_bytes long_frames < <(run 40 long)
frames=$((long_frames - short_frames))
printf 'agent %s, %s\n' "$("$agent" --version 2>/dev/null || echo "$agent")" "$(basename "$scenario")"
printf '%-28s %10s %8s\n' run bytes frames
printf '%-28s %10d %8d\n' "10 s" "$short_bytes" "$short_frames" "40 s" "$long_bytes" "$long_frames"
awk -v b=$((long_bytes - short_bytes)) -v f="$frames" 'BEGIN { printf "per frame on the wire: %.0f bytes (both directions, headers included)\n", b / f }'
