#!/usr/bin/env python3
"""Sites across machines, in real containers: deploy/shards/compose.yaml run
with podman-compose (three sonomap-server shards, HAProxy in front, six
sites across them, one simulated robot a site streaming through the proxy,
auth on), and from the host, through the proxy only:

- the site list gathered from every shard, each site with the shard that
  sites.map gives it, and every shard healthy in /api/v1/shards;
- a viewer's channel through the proxy (/ws/viewer?site=) gets its site's
  snapshot, and one browser sign-in through the proxy holds on every shard;
  the viewer itself, in Debian's Chromium (tests/browser/proxy_viewer.mjs),
  signs in once and opens a site on one shard, then one on another;
- one shard killed (SIGKILL) mid-session: its sites answer 503 naming it,
  the others' answer 200, the site list keeps its sites marked unreachable;
  started again on its volume, its agents resume from their spools and
  every session closes with every frame its agent made, once;
- a site moved from one shard to another: its sessions' frames exported
  (GET /api/v1/sessions/{id}/frames), sent to the new shard
  (sonomap-agent send), the route changed over HAProxy's runtime API; the
  proxy then answers the site's sources from the new shard, equal to the
  old ones (session ids aside: the new shard numbers its own).

Standard library only.

  tests/containers/shards_test.py [--build build]

Exits 77 (skipped) with one line when Podman cannot run here.
"""

import json
import os
import re
import shutil
import socket
import struct
import subprocess
import sys
import tempfile
import time
import urllib.error
import urllib.request

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import fleet_test  # noqa: E402  (its podman, logs, check and wait helpers)
from fleet_test import check, podman, wait  # noqa: E402

REPO = fleet_test.REPO
SHARDS_DIR = os.path.join(REPO, "deploy", "shards")
IMAGE, PROXY_IMAGE = "localhost/sonomap:test", "localhost/sonomap-proxy:test"
VIEWER = "replace-me-viewer-0123456789abcdef"  # deploy/shards/auth
ADMIN = "replace-me-admin-0123456789abcdef"


def read_sites_map(path):
    """sites.map as {site: shard}."""
    with open(path) as f:
        return dict(line.split()[:2] for line in f if line.strip() and not line.startswith("#"))


def viewer_snapshot(port, site, token, timeout_s=30):
    """Opens /ws/viewer?site=SITE through the proxy, subscribes to the site's
    default map and returns the first message's kind (1: a snapshot, 6: a
    status), or raises. A WebSocket client of a few lines: masked binary
    frames out, unmasked ones in (RFC 6455)."""
    s = socket.create_connection(("127.0.0.1", port), timeout=timeout_s)
    try:
        s.sendall((f"GET /ws/viewer?site={site} HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nConnection: Upgrade\r\n"
                   f"Upgrade: websocket\r\nSec-WebSocket-Version: 13\r\nSec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\n"
                   f"Authorization: Bearer {token}\r\n\r\n").encode())
        head = b""
        while b"\r\n\r\n" not in head:
            chunk = s.recv(4096)
            if not chunk:
                raise RuntimeError(f"the proxy closed the upgrade: {head[:200]!r}")
            head += chunk
        if not head.startswith(b"HTTP/1.1 101"):
            first_line = head.split(b"\r\n")[0]
            raise RuntimeError(f"upgrade refused: {first_line!r}")
        rest = head.split(b"\r\n\r\n", 1)[1]
        site_bytes = site.encode()
        subscribe = b"\x0a" + bytes([len(site_bytes)]) + site_bytes          # Subscribe.site
        request = b"\x0a" + bytes([len(subscribe)]) + subscribe             # ViewerRequest.subscribe
        mask = b"\x01\x02\x03\x04"
        s.sendall(bytes([0x82, 0x80 | len(request)]) + mask + bytes(b ^ mask[i % 4] for i, b in enumerate(request)))

        def need(n):
            nonlocal rest
            while len(rest) < n:
                chunk = s.recv(65536)
                if not chunk:
                    raise RuntimeError("the channel closed before a message")
                rest += chunk
            out, rest = rest[:n], rest[n:]
            return out
        b0, b1 = need(2)
        length = b1 & 0x7F
        if length == 126:
            length = struct.unpack(">H", need(2))[0]
        elif length == 127:
            length = struct.unpack(">Q", need(8))[0]
        payload = need(length)
        return payload[0] >> 3 if payload else 0
    finally:
        s.close()


def main():
    args = fleet_test.arguments(__doc__)
    if isinstance(args, int):
        return args
    started = time.monotonic()
    fleet_test.build_image(IMAGE)
    podman("build", "-q", "--format", "docker", "-f", "deploy/Containerfile", "--build-arg", "BASE=localhost/debian:bookworm",
           "--target", "proxy", "-t", PROXY_IMAGE, REPO, timeout=1800)
    print(f"images built in {time.monotonic() - started:.0f} s (cached layers reused)", flush=True)

    project = f"sonomap-shards-{os.getpid()}"
    tmp = tempfile.mkdtemp(prefix="sonomap-shards-")
    os.chmod(tmp, 0o755)
    sites_map = os.path.join(tmp, "sites.map")  # the route change edits a copy, never the repository's
    shutil.copy(os.path.join(SHARDS_DIR, "sites.map"), sites_map)
    os.chmod(sites_map, 0o644)
    routes = read_sites_map(sites_map)
    port = fleet_test.free_port()
    env = dict(os.environ, SONOMAP_IMAGE=IMAGE, SONOMAP_PROXY_IMAGE=PROXY_IMAGE, SONOMAP_PROXY_PORT=str(port),
               SONOMAP_SITES_MAP=sites_map)
    compose = ["podman-compose", "-p", project, "-f", os.path.join(SHARDS_DIR, "compose.yaml")]

    def container(service):
        return f"{project}_{service}_1"

    def get(path, token=VIEWER, timeout=10):
        req = urllib.request.Request(f"http://127.0.0.1:{port}{path}", headers={"Authorization": f"Bearer {token}"})
        with urllib.request.urlopen(req, timeout=timeout) as r:
            return r.status, r.read()

    def status_of(path):
        try:
            return get(path)[0], ""
        except urllib.error.HTTPError as e:
            return e.code, e.read().decode(errors="replace")

    def sessions(site):
        return json.loads(get(f"/api/v1/sites/{site}/sessions")[1])

    services = ["proxy", "sonomap-s1", "sonomap-s2", "sonomap-s3", *[f"agent-{site}" for site in routes]]
    try:
        up = subprocess.run([*compose, "up", "-d"], capture_output=True, text=True, timeout=600, env=env)
        if up.returncode != 0:
            raise RuntimeError(f"podman-compose up: {up.returncode}: {up.stderr.strip()[-800:]}")
        wait("the proxy and a shard", lambda: get("/api/v1/health", token="")[0] == 200, 90)

        def listed():
            sites = json.loads(get("/api/v1/sites")[1])
            return len(sites) == len(routes) and sites
        sites = wait("every site listed through the proxy", listed, 120, every_s=1)
        sites = json.loads(get("/api/v1/sites")[1])
        shards_of = {s["name"]: s["shard"] for s in sites}
        check(shards_of == routes, f"GET /api/v1/sites gathers every shard's sites, each on its sites.map shard ({shards_of})")
        health = json.loads(get("/api/v1/shards")[1])
        check(len(health) == 3 and all(h["reachable"] for h in health),
              f"GET /api/v1/shards: three shards, all reachable ({[(h['name'], h['reachable']) for h in health]})")
        kind = wait("a viewer's snapshot through the proxy", lambda: viewer_snapshot(port, "hall", VIEWER) == 1, 60, every_s=2)
        check(kind, "a viewer's channel through the proxy (/ws/viewer?site=hall) gets its site's snapshot")
        with socket.create_connection(("127.0.0.1", port), timeout=10) as s:
            s.sendall((f"GET /ws/agent HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nConnection: Upgrade\r\nUpgrade: websocket\r\n"
                       f"Sec-WebSocket-Version: 13\r\nSec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\n\r\n").encode())
            answer = s.recv(4096).decode(errors="replace")
        check(answer.startswith("HTTP/1.1 400") and "name the site" in answer,
              f"an agent's stream without ?site= is refused by the proxy: {answer.splitlines()[0] if answer else '(nothing)'}")
        # A browser's sign-in through the proxy (to any shard) holds on every shard.
        login = urllib.request.Request(f"http://127.0.0.1:{port}/api/v1/login", method="POST",
                                       data=json.dumps({"token": VIEWER}).encode(), headers={"Content-Type": "application/json"})
        with urllib.request.urlopen(login, timeout=10) as r:
            cookie = r.headers["Set-Cookie"].split(";")[0]
        held = {}
        for site in routes:
            req = urllib.request.Request(f"http://127.0.0.1:{port}/api/v1/sites/{site}/sessions", headers={"Cookie": cookie})
            with urllib.request.urlopen(req, timeout=10) as r:
                held[routes[site]] = r.status
        check(held == {"s1": 200, "s2": 200, "s3": 200}, f"one sign-in through the proxy holds on every shard ({held})")

        # The viewer in Chromium through the proxy: one sign-in, a site on s2, then one on s3.
        node, chromium = shutil.which("node"), os.path.exists("/usr/bin/chromium")
        if node and chromium and os.path.isdir(os.path.join(REPO, "web", "node_modules", "playwright-core")):
            seen = subprocess.run([node, os.path.join(REPO, "tests", "browser", "proxy_viewer.mjs"), "--url",
                                   f"http://127.0.0.1:{port}", "--token", VIEWER, "--sites", "hall,yard"],
                                  capture_output=True, text=True, timeout=300)
            print(seen.stdout.strip(), flush=True)
            check(seen.returncode == 0, f"the viewer in Chromium through the proxy (tests/browser/proxy_viewer.mjs): "
                                        f"exit {seen.returncode}{' ' + seen.stderr.strip()[-300:] if seen.returncode else ''}")
        else:
            print("skip the viewer in Chromium: no node, /usr/bin/chromium or web/node_modules here", flush=True)

        # One shard killed mid-session, then started again on its volume.
        victim = "s2"
        down_sites = [site for site, shard in routes.items() if shard == victim]
        up_sites = [site for site, shard in routes.items() if shard != victim]
        wait("every site's session streaming", lambda: all(len(sessions(site)) >= 1 for site in routes), 60)
        podman("kill", "-s", "KILL", container(f"sonomap-{victim}"))
        podman("wait", container(f"sonomap-{victim}"), check_rc=False, timeout=30)

        def refused():
            return all(status_of(f"/api/v1/sites/{site}/sources")[0] == 503 for site in down_sites)
        wait(f"the proxy to see {victim} down", refused, 30)
        code, body = status_of(f"/api/v1/sites/{down_sites[0]}/sources")
        check(code == 503 and f"shard {victim} is down" in body,
              f"{victim} killed: its site {down_sites[0]} answers {code}, naming it: {body.strip()[:110]}")
        others = {site: status_of(f"/api/v1/sites/{site}/sessions")[0] for site in up_sites}
        check(all(c == 200 for c in others.values()), f"the other shards' sites carry on ({others})")

        def marked():
            listed = {s["name"]: s for s in json.loads(get("/api/v1/sites")[1])}
            return all(listed.get(site, {}).get("shard_unreachable") for site in down_sites) and listed
        listed = wait("the site list to mark the dead shard's sites", marked, 30)
        check(bool(listed), f"the site list keeps {down_sites} listed, marked unreachable")
        time.sleep(8)
        podman("start", container(f"sonomap-{victim}"))
        wait(f"{victim} again", lambda: status_of(f"/api/v1/sites/{down_sites[0]}/sessions")[0] == 200, 90)
        check(True, f"{victim} started again on its volume: its sites answer through the proxy")

        sent = {}
        for site in routes:
            name = container(f"agent-{site}")
            rc = int(podman("wait", name, timeout=400) or 1)
            found = re.findall(r"(\d+) frames from", fleet_test.logs(name))
            sent[site] = int(found[-1]) if found else None
            check(rc == 0 and sent[site], f"agent of {site} streamed its scenario through the proxy and exited {rc} ({sent[site]} frames)")
        wait("every session closed", lambda: all(s["status"] == "closed" for site in routes for s in sessions(site)), 90)
        stored = {site: sum(s["frame_count"] for s in sessions(site)) for site in routes}
        check(stored == sent, f"every frame sent is stored once, the dead shard's too: sent {sent}, stored {stored}")

        # A site moved: office from s3 to s1.
        moving, old, new = "office", routes["office"], "s1"
        before = json.loads(get(f"/api/v1/sites/{moving}/sources")[1])
        exported = []
        for s in sorted(sessions(moving), key=lambda s: s["id"]):
            frames = get(f"/api/v1/sessions/{s['id']}/frames?site={moving}", token=ADMIN, timeout=120)[1]
            path = os.path.join(tmp, f"{moving}-{s['id']}.frames.zst")
            with open(path, "wb") as f:
                f.write(frames)
            os.chmod(path, 0o644)
            exported.append(os.path.basename(path))
        check(exported, f"{moving}'s {len(exported)} session(s) exported from {old} as frames files "
                        f"({sum(os.path.getsize(os.path.join(tmp, e)) for e in exported)} bytes)")
        network = podman("inspect", "-f", "{{range $k, $v := .NetworkSettings.Networks}}{{$k}} {{end}}",
                         container("proxy")).split()[0]
        for name in exported:
            out = podman("run", "--rm", "--network", network, "-v", f"{tmp}:/move:ro", "-e", f"SONOMAP_TOKEN={ADMIN}",
                         IMAGE, "agent", "send", f"/move/{name}", "--server", f"ws://sonomap-{new}:8080", "--site", moving,
                         "--spool", "/tmp/spool.db", timeout=300)
            said = [line for line in out.splitlines() if "frames sent" in line]
            check(bool(said), f"{name} sent to {new} (sonomap-agent send): {said[0] if said else out[-200:]}")
        with open(sites_map) as f:
            text = f.read()
        with open(sites_map, "w") as f:
            f.write(re.sub(rf"^{moving}\s+{old}$", f"{moving}    {new}", text, flags=re.M))
        said = podman("exec", container("proxy"), "sh", "-c",
                      f"echo 'set map /etc/haproxy/sites.map {moving} {new}' | socat stdio /run/haproxy/admin.sock")
        check(said.strip() == "", f"the route changed over HAProxy's runtime API (and in the mounted sites.map): {moving} -> {new}")

        def moved():
            return [s["shard"] for s in json.loads(get("/api/v1/sites")[1]) if s["name"] == moving]
        wait(f"{moving} on {new}", lambda: new in moved(), 30)

        def same_sources():
            after = json.loads(get(f"/api/v1/sites/{moving}/sources")[1])
            strip = [{k: v for k, v in s.items() if k not in ("first_session", "last_session")} for s in after]
            return strip == [{k: v for k, v in s.items() if k not in ("first_session", "last_session")} for s in before] and after
        after = wait(f"{moving}'s map on {new}", same_sources, 60, every_s=1)
        check(bool(after) and len(before) > 0,
              f"through the proxy {moving} is answered by {new}, its {len(before)} sources as they were on {old}")
    except Exception:
        fleet_test.print_logs([container(s) for s in services])
        raise
    finally:
        subprocess.run([*compose, "down", "-v"], capture_output=True, text=True, timeout=600, env=env)
        shutil.rmtree(tmp, ignore_errors=True)
    print(f"shards test: {time.monotonic() - started:.0f} s in all")
    return fleet_test.result()


if __name__ == "__main__":
    sys.exit(main())
