#!/usr/bin/env bash
# `make demo`: the whole system on its defaults, on this machine. A server on
# a free loopback port with a fresh database, the agent driving the simulated
# corridor and streaming its frames to it; then the site's fused sources, those of the intensity
# map and of the three-layered ray tracing over REST, their renders written
# beside. The browser viewer (web/, built into $BUILD/web) is served by the
# same server: its URL is printed first, and the server stays up for it
# until Ctrl-C (under CI=true it is stopped at once).
set -euo pipefail
BUILD=${1:-build}
OUT=$BUILD/demo
mkdir -p "$OUT"
rm -f "$OUT"/sonomap.db* "$OUT"/spool.db* "$OUT"/server.log "$OUT"/*.png

"$BUILD"/bin/sonomap-server --db "$OUT/sonomap.db" --listen 127.0.0.1:0 >"$OUT/server.log" 2>&1 &
server=$!
trap 'kill "$server" 2>/dev/null || true' EXIT
for _ in $(seq 1 100); do grep -q "listening on" "$OUT/server.log" && break; sleep 0.1; done
port=$(sed -n 's|^listening on http://127.0.0.1:\([0-9]*\)$|\1|p' "$OUT/server.log")
[[ -n $port ]] || { echo "demo: the server did not start:"; cat "$OUT/server.log"; exit 1; }
echo "demo: sonomap-server on http://127.0.0.1:$port (database $OUT/sonomap.db)"
viewer=""
if grep -q "^viewer: " "$OUT/server.log"; then
  viewer="http://127.0.0.1:$port/#site=corridor"
  echo "demo: the viewer: $viewer (open it to watch the maps being made)"
fi

"$BUILD"/bin/sonomap-agent simulate --scenario robot_agent/scenarios/corridor-3src.json \
  --server "ws://127.0.0.1:$port" --site corridor --robot demo-robot \
  --spool "$OUT/spool.db" --out "$OUT/frames.sonomap"

# The session, the sources and the renders, over REST.
/usr/bin/python3 - "$port" "$OUT" <<'PY'
import json, sys, urllib.request
port, out = sys.argv[1], sys.argv[2]
def get(path):
    with urllib.request.urlopen(f"http://127.0.0.1:{port}{path}", timeout=60) as r:
        return r.read()
sessions = json.loads(get("/api/v1/sites/corridor/sessions"))
for s in sessions:
    print(f"demo: session {s['id']} of {s['robot']}: {s['status']}, {s['frame_count']} frames")
# The site's one answer: every engine's sources fused.
# It lists the sources more likely right than not; min_confidence=0 adds the
# doubtful ones, printed after them.
sources = json.loads(get("/api/v1/sites/corridor/sources?min_confidence=0"))
confident = len(json.loads(get("/api/v1/sites/corridor/sources")))
print(f"demo: {confident} sources, the engines fused (GET /api/v1/sites/corridor/sources), most confident first; "
      f"then {len(sources) - confident} doubtful ones (?min_confidence=0):")
print("  id          x (m)   y (m)   +- (m)  confidence  placement      level   found by")
for k, s in enumerate(sources):
    if k == confident:
        print("  -- doubtful: under confidence 0.5, more likely false than there --")
    level = "-" if s["level_db"] is None else f"{s['level_db']:.1f}"
    print(f"  {s['id']:<10} {s['x']:6.2f}  {s['y']:6.2f}   {s['uncertainty_m']:5.2f}   {s['confidence']:6.2f}      "
          f"{s['placement']:<13} {level:>6}   {', '.join(s['engines'])}")
sources = json.loads(get("/api/v1/sites/corridor/sources?method=intensity"))
print(f"demo: intensity: {len(sources)} sources (GET /api/v1/sites/corridor/sources?method=intensity), strongest first:")
print("  id            x (m)   y (m)   level (dB re 1 m)   faces (deg)   sectors seen")
for s in sources:
    seen = sum(1 for t in s["sectors"] if t["count"])
    facing = "-" if s["direction_deg"] is None else f"{s['direction_deg'] % 360:.0f}"
    print(f"  {s['id']:<12} {s['x']:6.2f}  {s['y']:6.2f}   {s['level_db']:8.1f}            {facing:>5}         {seen} of {len(s['sectors'])}")
# The same frames through paper 2's three-layered ray tracing (MUSIC rays).
rays = json.loads(get("/api/v1/sites/corridor/rays?method=raytrace"))["counts"]
sources = json.loads(get("/api/v1/sites/corridor/sources?method=raytrace"))
print(f"demo: raytrace: {len(sources)} sources (GET /api/v1/sites/corridor/sources?method=raytrace); rays "
      + ", ".join(f"{k} {v}" for k, v in sorted(rays.items())))
print("  id            x (m)   y (m)   probability   on wall")
for s in sources:
    print(f"  {s['id']:<12} {s['x']:6.2f}  {s['y']:6.2f}   {s['probability']:8.2f}      {'yes' if s['on_wall'] else 'no'}")
for name, path in (("intensity-max.png", "intensity.png?sector=max"), ("intensity-sector1.png", "intensity.png?sector=1"),
                   ("raytrace.png", "raytrace.png?rays=all")):
    with open(f"{out}/{name}", "wb") as f:
        f.write(get(f"/api/v1/sites/corridor/layers/{path}"))
    print(f"demo: wrote {out}/{name} (GET /api/v1/sites/corridor/layers/{path})")
PY

# The same frames mapped offline, without the server (the same engines, REST's answers byte for
# byte), and a world nobody tuned for: drawn at random, simulated, mapped by every engine.
"$BUILD"/bin/sonomap-agent sources "$OUT/frames.sonomap" --out "$OUT/offline" --site corridor --robot demo-robot --quiet |
  sed 's/^/demo: offline: /'
"$BUILD"/bin/sonomap-agent world --seed 7 --out "$OUT/world-7.json" | sed 's/^/demo: /'
"$BUILD"/bin/sonomap-agent simulate --quiet --scenario "$OUT/world-7.json" --out "$OUT/world-7.frames" | head -1 | sed 's/^/demo: /'
"$BUILD"/bin/sonomap-agent sources "$OUT/world-7.frames" --out "$OUT/world-7" --quiet | sed 's/^/demo: world 7: /'
/usr/bin/python3 - "$OUT" <<'PY'
import json, math, sys
out = sys.argv[1]
world = json.load(open(f"{out}/world-7.json"))
print(f"demo: world 7 ({world['description']}); its audible sources and what each engine found within 0.5 m:")
for s in world["sources"]:
    found = [e for e in ("intensity", "raytrace", "raytrace_plain", "triangulation", "fused")
             if any(math.hypot(d["x"] - s["position"][0], d["y"] - s["position"][1]) <= 0.5
                    for d in json.load(open(f"{out}/world-7/{e}.sources.json")))]
    print(f"  {s['id']:<4} ({s['position'][0]:5.2f}, {s['position'][1]:5.2f})  audible: {'yes' if s['audible'] else 'no '}"
          f"  found by: {', '.join(found) or 'none'}")
PY
if [[ -n $viewer && ${CI:-} != true ]]; then
  echo "demo: the viewer stays at $viewer; Ctrl-C stops the server"
  trap 'kill -TERM "$server" 2>/dev/null || true' INT TERM
  wait "$server" || true
else
  kill -TERM "$server"
  wait "$server" || true
fi
trap - EXIT
echo "demo: done. Frames also in $OUT/frames.sonomap (sonomap-agent frames --file ... --csv)."
