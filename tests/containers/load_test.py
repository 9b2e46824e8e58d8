#!/usr/bin/env python3
"""Load through the container network: the server's container with auth on,
and in another container the ingest load generator (sonomap-bench-ingest
--server) driving 50 synthetic robots at 10 Hz and 20 viewer subscriptions
for 60 s. Nothing may be lost: every frame sent is acknowledged, and the
server's sessions hold exactly the frames sent. The p99 ack latency and the
viewers' lag are printed for the report. Standard library only.

  tests/containers/load_test.py [--build build] [--robots 50] [--viewers 20] [--seconds 60]

Exits 77 (skipped) with one line when Podman cannot run here.
"""

import json
import os
import sys
import tempfile
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import fleet_test  # noqa: E402  (its podman, logs, get, check and wait helpers)
from fleet_test import check, get, podman, wait  # noqa: E402

REPO = fleet_test.REPO
ADMIN = "load-admin-0123456789abcdef"


def main():
    def more(p):
        p.add_argument("--robots", type=int, default=50)
        p.add_argument("--viewers", type=int, default=20)
        p.add_argument("--seconds", type=int, default=60)

    args = fleet_test.arguments(__doc__, more)
    if isinstance(args, int):
        return args
    started = time.monotonic()
    fleet_test.build_image()
    tag = f"sonomap-load-{os.getpid()}"
    net, server, load, volume = f"{tag}-net", f"{tag}-server", f"{tag}-generator", f"{tag}-data"
    tmp = tempfile.mkdtemp(prefix="sonomap-load-")
    auth = os.path.join(tmp, "auth")
    with open(auth, "w") as f:
        f.write(f"{ADMIN} admin\n")
    os.chmod(auth, 0o644)
    os.chmod(tmp, 0o755)
    try:
        podman("network", "create", net)
        podman("volume", "create", volume)
        port = fleet_test.free_port()
        # Every synthetic robot and viewer comes from the generator's one address.
        podman("run", "-d", "--name", server, "--network", net, "--network-alias", "server", "-p", f"127.0.0.1:{port}:8080",
               "-v", f"{volume}:/var/lib/sonomap", "-v", f"{auth}:/etc/sonomap/auth:ro",
               "-e", f"SONOMAP_MAX_CONNECTIONS_PER_ADDRESS={args.robots + args.viewers + 16}", fleet_test.IMAGE)
        wait("the server's health", lambda: fleet_test.healthy(port), 60)
        out = podman("run", "--name", load, "--network", net, "--entrypoint", "/usr/local/bin/sonomap-bench-ingest",
                     fleet_test.IMAGE, "--server", "server:8080", "--token", ADMIN, "--viewers", str(args.viewers),
                     str(args.seconds), str(args.robots), timeout=args.seconds + 420)
        print(out, flush=True)
        lines = [line.split() for line in out.splitlines() if line.strip()]
        header = next(words for words in lines if words[:1] == ["robots"])
        row = dict(zip(header, next(words for words in lines if words[:1] == [str(args.robots)])))
        sent, lost = int(row["sent"]), int(row["lost"])
        check(sent >= args.robots * args.seconds * 10 * 0.9,
              f"{args.robots} robots at 10 Hz for {args.seconds} s through the container network sent {sent} frames")
        check(lost == 0 and row["errors"] == "0", f"none lost: every frame acknowledged ({lost} not; {row['errors']} errors)")
        stored = sum(s["frame_count"] for s in json.loads(get(port, "/api/v1/sites/load/sessions", token=ADMIN)[1]))
        check(stored == sent, f"the server's sessions hold the frames sent: {stored} of {sent}")
        check(int(row["deltas"]) > 0 and row["v_errors"] == "0",
              f"{args.viewers} viewers watched it live: {row['deltas']} layer deltas, none closed")
        print(f"load: {row['durable/s']} durable frames/s, ack p50 {row['p50_ms']} ms, p99 {row['p99_ms']} ms, "
              f"max {row['max_ms']} ms; viewer lag p50 {row['lag_p50_ms']} ms, p99 {row['lag_p99_ms']} ms", flush=True)
    except Exception:
        fleet_test.print_logs([server, load])
        raise
    finally:
        fleet_test.remove((load, server), [volume], [net])
    print(f"load test: {time.monotonic() - started:.0f} s in all")
    return fleet_test.result()


if __name__ == "__main__":
    sys.exit(main())
