#!/usr/bin/env python3
"""Every REST route and WebSocket endpoint of a real server with --auth,
asked with no token, a wrong one and each role's, and what each must
answer; then static-file traversal, SQL metacharacters in every parameter,
oversized headers and bodies; then connection floods, slow and idle
clients and many large messages at once against small limits. The routes come from the OpenAPI
document, so a new route is covered the day it is added. Standard library
only.

  tests/security/security_test.py [--build build]
"""

import argparse
import http.client
import json
import os
import socket
import subprocess
import sys
import tempfile
import time
import urllib.parse

sys.path.insert(0, os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "accuracy"))
import harness  # noqa: E402

TOKENS = {"agent": "sec-agent-r1-0123456789abcdef", "viewer": "sec-viewer-0123456789abcdef",
          "admin": "sec-admin-0123456789abcdef", "wrong": "sec-wrong-0123456789abcdef"}
OPEN = {("GET", "/api/v1/health"), ("POST", "/api/v1/login"), ("POST", "/api/v1/logout"), ("GET", "/api/v1/whoami")}
failures = []


def check(ok, message):
    print(("ok   " if ok else "FAIL ") + message, flush=True)
    if not ok:
        failures.append(message)


def request(port, method, target, token=None, headers=None, body=None, raw=None):
    """(status, body) of one request; `raw` sends those bytes as they are."""
    if raw is not None:
        with socket.create_connection(("127.0.0.1", port), timeout=10) as s:
            s.sendall(raw)
            data = b""
            while b"\r\n\r\n" not in data:
                chunk = s.recv(65536)
                if not chunk:
                    break
                data += chunk
            line = data.split(b"\r\n", 1)[0].split()
            return (int(line[1]) if len(line) > 1 else 0), data
    c = http.client.HTTPConnection("127.0.0.1", port, timeout=30)
    h = dict(headers or {})
    if token:
        h["Authorization"] = f"Bearer {token}"
    c.request(method, target, body=body, headers=h)
    r = c.getresponse()
    out = r.status, r.read()
    c.close()
    return out


def upgrade(port, path, token=None):
    headers = {"Connection": "Upgrade", "Upgrade": "websocket", "Sec-WebSocket-Version": "13",
               "Sec-WebSocket-Key": "dGhlIHNhbXBsZSBub25jZQ=="}
    if token:
        headers["Authorization"] = f"Bearer {token}"
    lines = [f"GET {path} HTTP/1.1", f"Host: 127.0.0.1:{port}"] + [f"{k}: {v}" for k, v in headers.items()]
    status, _ = request(port, None, None, raw=("\r\n".join(lines) + "\r\n\r\n").encode())
    return status


def connect(port, source="127.0.0.1"):
    s = socket.socket()
    s.settimeout(10)
    s.bind((source, 0))
    s.connect(("127.0.0.1", port))
    return s


def closed_within(s, seconds):
    """Whether the server closes `s` within `seconds` without answering (the seconds it took)."""
    start = time.monotonic()
    s.settimeout(seconds)
    try:
        data = s.recv(65536)
    except (socket.timeout, TimeoutError):
        return False, seconds
    except ConnectionResetError:
        data = b""
    return data == b"", time.monotonic() - start


def metric(port, name):
    text = request(port, "GET", "/metrics", TOKENS["admin"])[1].decode()
    return sum(float(line.split()[-1]) for line in text.splitlines() if line.startswith(name + " ") or line.startswith(name + "{"))


def rss_kb(pid):
    with open(f"/proc/{pid}/status") as f:
        return next(int(line.split()[1]) for line in f if line.startswith("VmRSS:"))


def ws_upgrade(port, token, source="127.0.0.1"):
    s = connect(port, source)
    s.sendall((f"GET /ws/agent HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nConnection: Upgrade\r\nUpgrade: websocket\r\n"
               f"Sec-WebSocket-Version: 13\r\nSec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\n"
               f"Authorization: Bearer {token}\r\n\r\n").encode())
    head = b""
    while b"\r\n\r\n" not in head:
        head += s.recv(4096)
    assert head.startswith(b"HTTP/1.1 101"), head
    return s


def limits(build, tmp):
    """Connection floods, slow and idle clients, and many large messages at once, against small limits."""
    auth = os.path.join(tmp, "auth")
    per_address, total, timeout_s, budget = 8, 12, 2, 2 << 20
    with harness.Server(build, os.path.join(tmp, "limits.db"),
                        ["--auth", auth, "--max-connections", str(total), "--max-connections-per-address", str(per_address),
                         "--http-timeout", str(timeout_s), "--hello-timeout", str(timeout_s),
                         "--message-memory", str(budget)]) as server:
        port = server.port
        # Floods: per address, then in all. The one over a cap is closed at accept.
        held = [connect(port) for _ in range(per_address)]
        time.sleep(0.3)
        refused, _ = closed_within(connect(port), 2)
        check(refused, f"connection {per_address + 1} from one address is closed at once (--max-connections-per-address {per_address})")
        held += [connect(port, "127.0.0.2") for _ in range(total - per_address)]
        time.sleep(0.3)
        refused, _ = closed_within(connect(port, "127.0.0.3"), 2)
        check(refused, f"connection {total + 1} in all, from a third address, is closed at once (--max-connections {total})")
        for h in held:
            h.close()
        time.sleep(0.5)
        check(request(port, "GET", "/api/v1/health")[0] == 200, "once they close, their slots are free again")
        check(metric(port, "sonomap_connections_refused_total") >= 2, "the refusals are counted")
        # A request's headers trickled a byte at a time: the deadline is the request's, not per byte.
        s = connect(port)
        s.sendall(b"GET /api/v1/health HTTP/1.1\r\nHost: 127.0.0.1\r\n")
        start, cut = time.monotonic(), False
        while time.monotonic() - start < timeout_s + 4:
            try:
                s.sendall(b"X")
            except (BrokenPipeError, ConnectionResetError):
                cut = True
                break
            s.settimeout(0.25)
            try:
                if s.recv(4096) == b"":
                    cut = True
                    break
            except (socket.timeout, TimeoutError):
                pass
        took = time.monotonic() - start
        check(cut and took < timeout_s + 2, f"headers trickled a byte each 0.25 s: cut after {took:.1f} s (--http-timeout {timeout_s})")
        s.close()
        # Idle: a connection that sends nothing, and one that stays after its answer.
        ok, took = closed_within(connect(port), timeout_s + 3)
        check(ok and took < timeout_s + 2, f"a connection that sends nothing is closed after {took:.1f} s")
        s = connect(port)
        s.sendall(b"GET /api/v1/health HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n")
        answer = s.recv(65536)
        ok, took = closed_within(s, timeout_s + 3)
        check(answer.startswith(b"HTTP/1.1 200") and ok and took < timeout_s + 2,
              f"a kept-alive connection idle after its answer is closed after {took:.1f} s")
        # An agent's upgrade with no Hello: the Hello's deadline.
        ok, took = closed_within(ws_upgrade(port, TOKENS["agent"]), timeout_s + 4)
        check(ok and took < timeout_s + 3, f"an agent upgrade that sends no Hello is closed after {took:.1f} s (--hello-timeout)")
        # Many clients each sending a message near what they are allowed (an
        # authenticated upgrade may send a map-sized Hello): together they may
        # hold no more than --message-memory, whatever their number.
        before = rss_kb(server.process.pid)
        size, clients = 3 << 20, 8  # 24 MiB in all: over the 2 MiB budget, each one too
        header = bytes([0x82, 0x80 | 127]) + size.to_bytes(8, "big") + b"\0\0\0\0"  # one binary frame, zero mask
        senders = []
        for i in range(clients):
            s = ws_upgrade(port, TOKENS["agent"], "127.0.0.%d" % (10 + i))
            try:
                s.sendall(header + b"\x0a" * (size - 1))  # all but the last byte: the message stays open
            except (BrokenPipeError, ConnectionResetError, socket.timeout, TimeoutError):
                pass  # refused: the server closed it mid-message
            senders.append(s)
        time.sleep(0.5)
        grew_mb = (rss_kb(server.process.pid) - before) / 1024
        refusals = metric(port, "sonomap_message_memory_refusals_total")
        check(refusals >= clients - budget // size,
              f"{clients} clients each sending a {size >> 20} MiB message, --message-memory {budget >> 20} MiB: "
              f"{int(refusals)} refused as overloaded (retry later)")
        check(grew_mb < budget / (1 << 20) + 8,
              f"the server's memory grew by {grew_mb:.1f} MB, within the budget and 8 MB (unbounded: {clients * size >> 20} MiB)")
        for s in senders:
            s.close()
        time.sleep(0.5)
        out = harness.run_agent(build, server, harness.scenario_path("room-1src"), "lab", "r1",
                                os.path.join(tmp, "spool-limits.db"), duration=2, extra=("--token", TOKENS["agent"]))
        check("closed with" in out, "after they go, the budget is free: an agent streams its session")


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--build", default=os.path.join(harness.REPO, "build"))
    args = parser.parse_args()
    with tempfile.TemporaryDirectory(prefix="sonomap-security-") as tmp:
        with open(os.path.join(tmp, "auth"), "w") as f:
            f.write(f"{TOKENS['agent']} agent r1\n{TOKENS['viewer']} viewer\n{TOKENS['admin']} admin\n")
        web = os.path.join(tmp, "web")
        os.makedirs(web)
        with open(os.path.join(web, "index.html"), "w") as f:
            f.write("<h1>viewer</h1>")
        with open(os.path.join(tmp, "secret"), "w") as f:
            f.write("not for the web")
        os.symlink(os.path.join(tmp, "secret"), os.path.join(web, "link"))
        with harness.Server(args.build, os.path.join(tmp, "db"), ["--auth", os.path.join(tmp, "auth"), "--web", web]) as server:
            port = server.port
            out = harness.run_agent(args.build, server, harness.scenario_path("room-1src"), "lab", "r1",
                                    os.path.join(tmp, "spool.db"), duration=3, extra=("--token", TOKENS["agent"]))
            check("closed with" in out, "an agent with its token streams a session")
            other = subprocess.run([harness.binary(args.build, "sonomap-agent"), "simulate", "--scenario",
                                    harness.scenario_path("room-1src"), "--duration", "1", "--server", server.ws_url,
                                    "--site", "lab", "--robot", "r2", "--token", TOKENS["agent"], "--quiet",
                                    "--spool", os.path.join(tmp, "spool-r2.db")], capture_output=True, text=True, timeout=120)
            check(other.returncode == 1 and 'may not speak for robot "r2"' in other.stderr,
                  f"r1's agent token cannot stream as r2: {other.stderr.strip()!r}")
            doc = json.loads(request(port, "GET", "/api/v1/openapi.json", TOKENS["viewer"])[1])
            fill = {"{site}": "lab", "{id}": "1", "{layer}": "intensity"}
            routes = 0
            for path, item in doc["paths"].items():
                for verb in item:
                    method = verb.upper()
                    target = path
                    for k, v in fill.items():
                        target = target.replace(k, v)
                    body = b"{}" if method == "POST" else None
                    routes += 1
                    answers = {who: request(port, method, target, TOKENS.get(who), body=body)[0]
                               for who in ("none", "wrong", "agent", "viewer", "admin")}
                    if (method, path) in OPEN:
                        check(all(s != 401 for w, s in answers.items() if w in ("none", "viewer", "admin")),
                              f"{method} {path} answers without a token: {answers}")
                        continue
                    ok = answers["none"] == 401 and answers["wrong"] == 401 and answers["agent"] == 401
                    # A route that says it answers 403 is an admin's (the OpenAPI test holds it to the route table).
                    admin_only = "403" in item[verb].get("responses", {})
                    if method == "GET" and not admin_only:
                        ok = ok and answers["viewer"] not in (401, 403) and answers["admin"] not in (401, 403)
                    else:
                        ok = ok and answers["viewer"] == 403 and answers["admin"] not in (401, 403)
                    check(ok, f"{method} {path}: {answers}")
            check(routes >= 19, f"every documented route asked ({routes})")
            check(upgrade(port, "/ws/viewer") == 401 and upgrade(port, "/ws/viewer", TOKENS["wrong"]) == 401
                  and upgrade(port, "/ws/viewer", TOKENS["agent"]) == 401 and upgrade(port, "/ws/viewer", TOKENS["viewer"]) == 101,
                  "/ws/viewer: no, wrong or agent token 401; a viewer's 101")
            check(upgrade(port, "/ws/agent", TOKENS["viewer"]) == 401 and upgrade(port, "/ws/agent", TOKENS["wrong"]) == 401
                  and upgrade(port, "/ws/agent", TOKENS["agent"]) == 101,
                  "/ws/agent: a viewer's or a wrong token 401 on the upgrade; an agent's 101")
            # Static files: nothing outside the web root, however asked.
            for target in ("/../secret", "/%2e%2e/secret", "/..%2fsecret", "/link", "/./../secret", "//etc/passwd"):
                status, body = request(port, "GET", target)
                check(status in (400, 404) and b"not for the web" not in body and b"root:" not in body,
                      f"static {target!r}: {status}")
            status, body = request(port, None, None, raw=b"GET secret HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n")
            check(status in (400, 404) and b"not for the web" not in body, f"a target without its leading '/': {status}")
            # SQL metacharacters in every parameter: refused or not found, never a 500, and the data intact.
            evil = ["' OR '1'='1", "1; DROP TABLE frames; --", "\" OR 1=1 --", "%00", "lab'--"]
            params = ["method", "session", "min_level_db", "bbox", "sector", "from_session", "to_session", "level_db",
                      "moved_m", "rays", "format"]
            worst = 0
            for e in evil:
                q = urllib.parse.quote(e, safe="")
                for target in [f"/api/v1/sites/{q}", f"/api/v1/sites/{q}/sources", f"/api/v1/sessions/{q}", f"/api/v1/jobs/{q}"] + \
                              [f"/api/v1/sites/lab/sources?{p}={q}" for p in params] + \
                              [f"/api/v1/sites/lab/changes?from_session=1&to_session=1&{p}={q}" for p in params] + \
                              [f"/api/v1/sites/lab/layers/intensity?{p}={q}" for p in params]:
                    worst = max(worst, request(port, "GET", target, TOKENS["admin"])[0])
            check(worst < 500, f"SQL metacharacters in every parameter: the worst answer {worst}")
            sessions = json.loads(request(port, "GET", "/api/v1/sites/lab/sessions", TOKENS["viewer"])[1])
            check(len(sessions) == 1 and sessions[0]["frame_count"] > 0, f"and the data is intact ({sessions[0]['frame_count']} frames)")
            # Oversized headers and bodies.
            check(request(port, "GET", "/api/v1/sites", TOKENS["viewer"], headers={"X-Pad": "a" * 20000})[0] == 431,
                  "a 20 kB header: 431")
            check(request(port, "POST", "/api/v1/sites/lab/rebuild", TOKENS["admin"], body=b"{" + b" " * 100000 + b"}")[0] == 413,
                  "a 100 kB body: 413")
            check(request(port, "GET", "/api/v1/health")[0] == 200, "and the server still answers")
        limits(args.build, tmp)
    if failures:
        print(f"{len(failures)} check(s) failed")
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
